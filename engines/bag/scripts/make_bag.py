#!/usr/bin/env python3
"""Writes a ROS 2 bag (rosbag2, MCAP or SQLite3 storage) from a TUM RGB-D directory with the
`rosbags` package, without ROS: the way vislink's tests, its benchmark and the book's example
make their bags.

    python3 make_bag.py TUM_DIR OUT_BAG [--storage mcap|sqlite3] [--frames N]
        [--depth 16UC1|32FC1] [--tf chain|direct]

TUM_DIR is laid out as the dataset ships it (here the committed excerpt data/tum-fr1-rpy):
associations.txt (t_grey gray/FILE t_depth depth/FILE), grey and depth PNGs (depth in metres
x 5000), groundtruth.txt (t tx ty tz qx qy qz qw: the optical frame's pose in the mocap
world) and camera_info.yaml. The bag holds:

- /camera/rgb/image_raw          sensor_msgs/msg/Image mono8, frame camera_rgb_optical_frame
- /camera/depth_registered/image_raw  sensor_msgs/msg/Image 16UC1, millimetres (the TUM
  value / 5, rounded); with --depth 32FC1, metres (the TUM value / 5000 as float32)
- /camera/rgb/camera_info        sensor_msgs/msg/CameraInfo at every grey image
- /tf_static                     camera_link -> camera_rgb_optical_frame (the ROS optical
  rotation and a 2.5 cm offset)
- /tf                            world -> camera_link at every ground-truth pose
  (with --tf direct: /tf is world -> camera_rgb_optical_frame, the ground-truth line's
  numbers as they are, and /tf_static the inverse link, camera_rgb_optical_frame ->
  camera_link)
- /camera/twist                  geometry_msgs/msg/TwistStamped in camera_link: the body
  twist between consecutive ground-truth poses (SE(3) logarithm, computed here with numpy),
  stamped at the first of the two, carried from the optical frame to camera_link by the
  adjoint of the static transform

Stamps are the TUM times; log times are the header stamps.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
from PIL import Image as PilImage
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

OPTICAL = "camera_rgb_optical_frame"
LINK = "camera_link"
WORLD = "world"
# camera_link -> optical frame: x forward, y left, z up to x right, y down, z forward.
LINK_TO_OPTICAL_Q = np.array([-0.5, 0.5, -0.5, 0.5])  # x, y, z, w
LINK_TO_OPTICAL_T = np.array([0.0, -0.025, 0.0])


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(r: np.ndarray) -> np.ndarray:
    # Shepperd's method on the largest diagonal term.
    t = np.trace(r)
    if t > 0:
        s = math.sqrt(t + 1.0) * 2
        q = [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, s / 4]
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2]) * 2
        q = [s / 4, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s, (r[2, 1] - r[1, 2]) / s]
    elif r[1, 1] > r[2, 2]:
        s = math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2]) * 2
        q = [(r[0, 1] + r[1, 0]) / s, s / 4, (r[1, 2] + r[2, 1]) / s, (r[0, 2] - r[2, 0]) / s]
    else:
        s = math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1]) * 2
        q = [(r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, s / 4, (r[1, 0] - r[0, 1]) / s]
    return np.array(q)


def pose(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = quat_to_matrix(q)
    m[:3, 3] = t
    return m


def skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def se3_log(m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(v, w) with exp([v; w]) = m: the rotation's axis-angle, then V^-1 t."""
    r, t = m[:3, :3], m[:3, 3]
    cos = max(-1.0, min(1.0, (np.trace(r) - 1) / 2))
    theta = math.acos(cos)
    if theta < 1e-9:
        w = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]) / 2
        return t.copy(), w
    w = theta / (2 * math.sin(theta)) * np.array(
        [r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]
    )
    wx = skew(w)
    c = (1 - theta * math.sin(theta) / (2 * (1 - math.cos(theta)))) / theta**2
    v_inv = np.eye(3) - wx / 2 + c * wx @ wx
    return v_inv @ t, w


def read_groundtruth(path: Path) -> list[tuple[float, np.ndarray, list[float]]]:
    """(t, pose, [tx ty tz qx qy qz qw] as written) per line."""
    out = []
    for line in path.read_text().splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        f = [float(x) for x in line.split()]
        out.append((f[0], pose(np.array(f[1:4]), np.array(f[4:8])), f[1:8]))
    return out


def read_camera_info(path: Path) -> dict:
    info: dict = {}
    key = None
    for line in path.read_text().splitlines():
        if ":" not in line:
            continue
        k, _, v = line.partition(":")
        k, v = k.strip(), v.strip()
        if not line.startswith(" "):
            key = k
            if v:
                info[k] = v
        elif k == "data":
            info[key] = [float(x) for x in v.strip("[]").split(",")]
    return info


def stamp(ts, t: float):
    sec = math.floor(t)
    nanosec = int(round((t - sec) * 1e9))
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return ts.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)


def ns(t: float) -> int:
    sec = math.floor(t)
    return sec * 1_000_000_000 + int(round((t - sec) * 1e9))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("tum", type=Path)
    p.add_argument("out", type=Path)
    p.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap")
    p.add_argument("--frames", type=int, default=0, help="the first N frames only (0: all)")
    p.add_argument("--depth", choices=["16UC1", "32FC1"], default="16UC1")
    p.add_argument("--tf", choices=["chain", "direct"], default="chain")
    a = p.parse_args()

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    Header, Image, CameraInfo = (
        T["std_msgs/msg/Header"],
        T["sensor_msgs/msg/Image"],
        T["sensor_msgs/msg/CameraInfo"],
    )
    Vector3, Quaternion, Transform = (
        T["geometry_msgs/msg/Vector3"],
        T["geometry_msgs/msg/Quaternion"],
        T["geometry_msgs/msg/Transform"],
    )
    TransformStamped, TFMessage = T["geometry_msgs/msg/TransformStamped"], T["tf2_msgs/msg/TFMessage"]
    Twist, TwistStamped = T["geometry_msgs/msg/Twist"], T["geometry_msgs/msg/TwistStamped"]
    RegionOfInterest = T["sensor_msgs/msg/RegionOfInterest"]

    frames = [
        line.split()
        for line in (a.tum / "associations.txt").read_text().splitlines()
        if line.strip() and not line.startswith("#")
    ]
    if a.frames:
        frames = frames[: a.frames]
    gt = read_groundtruth(a.tum / "groundtruth.txt")
    ci = read_camera_info(a.tum / "camera_info.yaml")
    link_optical = pose(LINK_TO_OPTICAL_T, LINK_TO_OPTICAL_Q)
    optical_link = np.linalg.inv(link_optical)

    def transform(m: np.ndarray):
        q = matrix_to_quat(m[:3, :3])
        return Transform(
            translation=Vector3(x=m[0, 3], y=m[1, 3], z=m[2, 3]),
            rotation=Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]),
        )

    messages = []  # (log time ns, connection name, message)
    for f in frames:
        t_grey, grey_file, t_depth, depth_file = float(f[0]), f[1], float(f[2]), f[3]
        grey = np.asarray(PilImage.open(a.tum / grey_file).convert("L"), dtype=np.uint8)
        depth = np.asarray(PilImage.open(a.tum / depth_file), dtype=np.uint16)
        if a.depth == "32FC1":
            depth_data = (depth.astype(np.float64) / 5000.0).astype("<f4")
            step_depth = 4 * depth.shape[1]
        else:
            depth_data = np.round(depth.astype(np.float64) / 5.0).astype("<u2")
            step_depth = 2 * depth.shape[1]
        h, w = grey.shape
        messages.append(
            (ns(t_grey), "image", Image(
                header=Header(stamp=stamp(ts, t_grey), frame_id=OPTICAL),
                height=h, width=w, encoding="mono8", is_bigendian=0, step=w,
                data=grey.reshape(-1)))
        )
        messages.append(
            (ns(t_depth), "depth", Image(
                header=Header(stamp=stamp(ts, t_depth), frame_id=OPTICAL),
                height=h, width=w, encoding=a.depth, is_bigendian=0, step=step_depth,
                data=depth_data.reshape(-1).view(np.uint8)))
        )
        messages.append(
            (ns(t_grey), "info", CameraInfo(
                header=Header(stamp=stamp(ts, t_grey), frame_id=OPTICAL),
                height=int(ci["image_height"]), width=int(ci["image_width"]),
                distortion_model=ci["distortion_model"],
                d=np.array(ci["distortion_coefficients"]),
                k=np.array(ci["camera_matrix"]),
                r=np.eye(3).reshape(-1),
                p=np.array([ci["camera_matrix"][0], 0, ci["camera_matrix"][2], 0,
                            0, ci["camera_matrix"][4], ci["camera_matrix"][5], 0, 0, 0, 1, 0],
                           dtype=np.float64),
                binning_x=0, binning_y=0,
                roi=RegionOfInterest(x_offset=0, y_offset=0, height=0, width=0,
                                     do_rectify=False)))
        )
    for k, (t, world_optical, written) in enumerate(gt):
        if a.tf == "direct":
            tx, ty, tz, qx, qy, qz, qw = written
            tf = TransformStamped(
                header=Header(stamp=stamp(ts, t), frame_id=WORLD), child_frame_id=OPTICAL,
                transform=Transform(translation=Vector3(x=tx, y=ty, z=tz),
                                    rotation=Quaternion(x=qx, y=qy, z=qz, w=qw)))
        else:
            tf = TransformStamped(
                header=Header(stamp=stamp(ts, t), frame_id=WORLD), child_frame_id=LINK,
                transform=transform(world_optical @ optical_link))
        messages.append((ns(t), "tf", TFMessage(transforms=[tf])))
        if k + 1 < len(gt):
            t1, world_optical1, _ = gt[k + 1]
            v, wv = se3_log(np.linalg.inv(world_optical) @ world_optical1)
            tau = t1 - t
            v, wv = v / tau, wv / tau
            # The optical frame's body twist carried to camera_link (adjoint of T_link_optical).
            r, pp = link_optical[:3, :3], link_optical[:3, 3]
            w_l = r @ wv
            v_l = r @ v + np.cross(pp, w_l)
            messages.append(
                (ns(t), "twist", TwistStamped(
                    header=Header(stamp=stamp(ts, t), frame_id=LINK),
                    twist=Twist(linear=Vector3(x=v_l[0], y=v_l[1], z=v_l[2]),
                                angular=Vector3(x=w_l[0], y=w_l[1], z=w_l[2]))))
            )
    t0 = min(m[0] for m in messages)
    if a.tf == "direct":
        static_link = TransformStamped(
            header=Header(stamp=stamp(ts, t0 * 1e-9), frame_id=OPTICAL),
            child_frame_id=LINK, transform=transform(optical_link))
    else:
        static_link = TransformStamped(
            header=Header(stamp=stamp(ts, t0 * 1e-9), frame_id=LINK),
            child_frame_id=OPTICAL, transform=transform(link_optical))
    static = TFMessage(transforms=[static_link])

    storage = StoragePlugin.MCAP if a.storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(a.out, version=8, storage_plugin=storage) as w:
        conns = {
            "image": w.add_connection("/camera/rgb/image_raw", Image.__msgtype__, typestore=ts),
            "depth": w.add_connection("/camera/depth_registered/image_raw", Image.__msgtype__,
                                      typestore=ts),
            "info": w.add_connection("/camera/rgb/camera_info", CameraInfo.__msgtype__,
                                     typestore=ts),
            "tf": w.add_connection("/tf", TFMessage.__msgtype__, typestore=ts),
            "static": w.add_connection("/tf_static", TFMessage.__msgtype__, typestore=ts),
            "twist": w.add_connection("/camera/twist", TwistStamped.__msgtype__, typestore=ts),
        }
        w.write(conns["static"], t0, ts.serialize_cdr(static, TFMessage.__msgtype__))
        for t, name, msg in sorted(messages, key=lambda m: m[0]):
            w.write(conns[name], t, ts.serialize_cdr(msg, msg.__msgtype__))


if __name__ == "__main__":
    main()
