#!/usr/bin/env python3
"""Reads every message of a rosbag2 bag with the `rosbags` package and deserializes it (the
images too): the Python side of vislink-bag's read benchmark.

    python3 read_bag.py BAG

Prints the bag's size, the time taken and the throughput in MB/s, of the wall time and of
the process's CPU time (the machine may be shared).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore


def main() -> None:
    bag = Path(sys.argv[1])
    size = sum(f.stat().st_size for f in bag.iterdir()) if bag.is_dir() else bag.stat().st_size
    ts = get_typestore(Stores.ROS2_HUMBLE)
    started = time.perf_counter()
    cpu = time.process_time()
    count = 0
    with Reader(bag) as reader:
        for connection, _, raw in reader.messages():
            msg = ts.deserialize_cdr(raw, connection.msgtype)
            count += 1 if msg is not None else 0
    seconds = time.perf_counter() - started
    cpu = time.process_time() - cpu
    print(
        f"{count} messages, {size / 1e6:.1f} MB in {seconds:.2f} s: {size / 1e6 / seconds:.1f} MB/s,"
        f" {size / 1e6 / cpu:.1f} MB per CPU second ({cpu:.2f} s of CPU)"
    )


if __name__ == "__main__":
    main()
