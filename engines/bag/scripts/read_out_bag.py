#!/usr/bin/env python3
"""Reads an output bag of `vislink replay --out-bag` with the `rosbags` package and prints
every message as one JSON line (topic, log time, and the decoded fields): how vislink-bag's
tests check its output bags with an independent reader.

    python3 read_out_bag.py BAG

The foxglove_msgs types are not in rosbags' store: they are registered from the definitions
the bag carries. A PointCloud2's points are unpacked from its data by its fields.
"""

from __future__ import annotations

import json
import sys

import numpy as np
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore


def plain(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if hasattr(value, "__dataclass_fields__"):
        return {k: plain(getattr(value, k)) for k in value.__dataclass_fields__}
    if isinstance(value, (np.integer, np.floating)):
        return value.item()
    return value


def main() -> None:
    ts = get_typestore(Stores.ROS2_HUMBLE)
    with Reader(sys.argv[1]) as reader:
        for c in reader.connections:
            if c.msgtype not in ts.types:
                ts.register(get_types_from_msg(c.msgdef.data, c.msgtype))
        for c, t, raw in reader.messages():
            msg = ts.deserialize_cdr(raw, c.msgtype)
            out = {"topic": c.topic, "type": c.msgtype, "log_time": t}
            if c.msgtype == "sensor_msgs/msg/PointCloud2":
                names = [f.name for f in msg.fields]
                offsets = [f.offset for f in msg.fields]
                types = [f.datatype for f in msg.fields]
                assert types == [7, 7, 7] and offsets == [0, 4, 8], (names, offsets, types)
                xyz = np.frombuffer(bytes(msg.data), dtype="<f4").reshape(-1, 3)
                out["header"] = plain(msg.header)
                out["fields"] = names
                out["size"] = [msg.height, msg.width, msg.point_step, msg.row_step]
                out["points"] = xyz.astype(float).tolist()
            elif c.msgtype == "sensor_msgs/msg/Image":
                out["header"] = plain(msg.header)
                out["image"] = [msg.height, msg.width, msg.encoding, msg.step, len(msg.data)]
            else:
                out["message"] = plain(msg)
            print(json.dumps(out))


if __name__ == "__main__":
    main()
