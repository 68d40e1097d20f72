"""Real tracker output for a stream replay: OpenCV KLT tracks and the camera's twist from the
motion capture, on a TUM RGB-D recording (the layout of the repository's excerpt
data/tum-fr1-rpy: associations.txt, gray/, depth/, groundtruth.txt).

Writes, into OUT:
- TRACKS.csv: t,id,u,v,z - every KLT track point in raw (distorted) pixels, z the registered
  depth image at the rounded pixel / 5000 (m), empty where the sensor has none (0);
- INPUTS.csv: t,vx,vy,vz,wx,wy,wz - the free camera's body twist (camera frame), held from each
  motion-capture sample to the next: the SE(3) logarithm of T(t_k)^-1 T(t_k+1) over the step
  (math section 3.5);
- and prints the tracks' statistics: lifetimes, observations without depth, labels seen
  again after a gap (KLT never gives a lost label back), and how soon a re-detection finds a
  point within 3 px of where a lost track was last (the same feature, under a new label).

Times are seconds from the first frame. Tracking: goodFeaturesToTrack (up to --max-corners,
quality 0.01, 10 px apart), pyramidal Lucas-Kanade (21 x 21, 3 levels), a forward-backward
check (a point tracked back more than 1 px from where it started is dropped), and
re-detection every frame away from the live tracks.

    python3 python/examples/klt_tracks.py data/tum-fr1-rpy OUT [--frames N] [--max-corners K]
"""

from __future__ import annotations

import argparse
import math
import pathlib
import sys

import cv2
import numpy as np


def frames(root: pathlib.Path) -> list[tuple[float, pathlib.Path, pathlib.Path]]:
    """The (time, grey image, depth image) of every frame pair of associations.txt."""
    pairs = []
    for line in (root / "associations.txt").read_text().splitlines():
        if line.startswith("#") or not line.strip():
            continue
        t, gray, _, depth = line.split()
        pairs.append((float(t), root / gray, root / depth))
    return pairs


def poses(root: pathlib.Path) -> list[tuple[float, np.ndarray]]:
    """The motion capture's (time, 4 x 4 pose of the camera in the world)."""
    out = []
    for line in (root / "groundtruth.txt").read_text().splitlines():
        if line.startswith("#") or not line.strip():
            continue
        t, tx, ty, tz, qx, qy, qz, qw = (float(v) for v in line.split())
        q = np.array([qw, qx, qy, qz])
        w, x, y, z = q / np.linalg.norm(q)
        rot = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
            ]
        )
        pose = np.eye(4)
        pose[:3, :3] = rot
        pose[:3, 3] = [tx, ty, tz]
        out.append((t, pose))
    return out


def se3_log(m: np.ndarray) -> np.ndarray:
    """The twist (v, w) whose exponential is the rigid motion m (math section 3.5)."""
    rot, trans = m[:3, :3], m[:3, 3]
    cos = max(-1.0, min(1.0, (np.trace(rot) - 1.0) / 2.0))
    theta = math.acos(cos)
    skew = (rot - rot.T) / 2.0
    if theta < 1e-8:
        w_hat = skew
    else:
        w_hat = skew * theta / math.sin(theta)
    w = np.array([w_hat[2, 1], w_hat[0, 2], w_hat[1, 0]])
    if theta < 1e-8:
        v_inv = np.eye(3) - 0.5 * w_hat + w_hat @ w_hat / 12.0
    else:
        a = (1.0 - cos) / theta**2
        b = (theta - math.sin(theta)) / theta**3
        v = np.eye(3) + a * w_hat + b * (w_hat @ w_hat)
        v_inv = np.linalg.inv(v)
    return np.concatenate([v_inv @ trans, w])


def track(pairs, max_corners: int):
    """KLT over the frames: per frame, the list of (id, u, v, z)."""
    lk = dict(
        winSize=(21, 21),
        maxLevel=3,
        criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01),
    )
    previous = None
    points = np.zeros((0, 2), np.float32)
    ids: list[int] = []
    next_id = 0
    out = []
    for _, gray_path, depth_path in pairs:
        gray = cv2.imread(str(gray_path), cv2.IMREAD_GRAYSCALE)
        depth = cv2.imread(str(depth_path), cv2.IMREAD_UNCHANGED)
        h, w = gray.shape
        if previous is not None and len(points):
            p0 = points.reshape(-1, 1, 2)
            p1, st1, _ = cv2.calcOpticalFlowPyrLK(previous, gray, p0, None, **lk)
            back, st2, _ = cv2.calcOpticalFlowPyrLK(gray, previous, p1, None, **lk)
            fb = np.linalg.norm((back - p0).reshape(-1, 2), axis=1)
            p1 = p1.reshape(-1, 2)
            inside = (p1[:, 0] >= 0) & (p1[:, 0] < w) & (p1[:, 1] >= 0) & (p1[:, 1] < h)
            good = (st1.ravel() == 1) & (st2.ravel() == 1) & (fb < 1.0) & inside
            points = p1[good]
            ids = [i for i, g in zip(ids, good) if g]
        if len(points) < max_corners:
            mask = np.full((h, w), 255, np.uint8)
            for u, v in points:
                cv2.circle(mask, (int(round(u)), int(round(v))), 10, 0, -1)
            new = cv2.goodFeaturesToTrack(
                gray, max_corners - len(points), 0.01, 10, mask=mask
            )
            if new is not None:
                new = new.reshape(-1, 2)
                points = np.vstack([points, new]).astype(np.float32)
                ids += list(range(next_id, next_id + len(new)))
                next_id += len(new)
        rows = []
        for i, (u, v) in zip(ids, points):
            c, r = int(round(float(u))), int(round(float(v)))
            raw = int(depth[min(r, h - 1), min(c, w - 1)])
            rows.append((i, float(u), float(v), raw / 5000.0 if raw > 0 else None))
        out.append(rows)
        previous = gray
    return out


def statistics(times, per_frame) -> None:
    """Lifetimes, depth holes, gaps, and how soon a lost point is re-detected."""
    seen: dict[int, list[int]] = {}
    for k, rows in enumerate(per_frame):
        for i, *_ in rows:
            seen.setdefault(i, []).append(k)
    gaps = sum(1 for ks in seen.values() if ks[-1] - ks[0] + 1 != len(ks))
    lifetimes = sorted(len(ks) for ks in seen.values())
    observations = sum(len(r) for r in per_frame)
    holes = sum(1 for r in per_frame for (_, _, _, z) in r if z is None)
    births = [per_frame[ks[0]] for ks in seen.values()]
    first = {i: ks[0] for i, ks in seen.items()}
    born_without = sum(
        1
        for i, ks in seen.items()
        for (j, _, _, z) in per_frame[ks[0]]
        if j == i and z is None
    )
    del births
    # A lost track's last point, and the first later track born within 3 px of it.
    last = {i: per_frame[ks[-1]] for i, ks in seen.items()}
    delays = []
    for i, ks in seen.items():
        end = ks[-1]
        if end == len(per_frame) - 1:
            continue
        u, v = next((u, v) for (j, u, v, _) in last[i] if j == i)
        for k in range(end + 1, min(end + 31, len(per_frame))):
            found = any(
                first[j] == k and math.hypot(a - u, b - v) < 3.0
                for (j, a, b, _) in per_frame[k]
            )
            if found:
                delays.append(times[k] - times[end])
                break
    ended = sum(1 for ks in seen.values() if ks[-1] != len(per_frame) - 1)
    frame_dt = np.diff(times)
    print(f"{len(per_frame)} frames ({times[-1] - times[0]:.2f} s, median frame interval "
          f"{1e3 * float(np.median(frame_dt)):.1f} ms), {len(seen)} tracks, "
          f"{observations} observations")
    print(f"lifetime (frames): median {lifetimes[len(lifetimes) // 2]}, "
          f"max {lifetimes[-1]}")
    print(f"observations without a depth: {holes} ({100 * holes / observations:.1f} %); "
          f"tracks born without one: {born_without}")
    print(f"labels seen again after a gap: {gaps}")
    if delays:
        d = sorted(delays)
        print(f"tracks lost before the end: {ended}; re-detected within 3 px (a new label) "
              f"within 1 s: {len(d)}, after median {1e3 * d[len(d) // 2]:.0f} ms, "
              f"90th percentile {1e3 * d[int(0.9 * (len(d) - 1))]:.0f} ms")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("root", type=pathlib.Path)
    parser.add_argument("out", type=pathlib.Path)
    parser.add_argument("--frames", type=int, default=0, help="the first N frames (0: all)")
    parser.add_argument("--max-corners", type=int, default=150)
    args = parser.parse_args()
    pairs = frames(args.root)
    if args.frames:
        pairs = pairs[: args.frames]
    t0 = pairs[0][0]
    times = [t - t0 for t, _, _ in pairs]
    per_frame = track(pairs, args.max_corners)
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "TRACKS.csv", "w") as f:
        f.write("t,id,u,v,z\n")
        for t, rows in zip(times, per_frame):
            for i, u, v, z in rows:
                depth = "" if z is None else f"{z:.4f}"
                f.write(f"{t:.6f},k{i},{u:.3f},{v:.3f},{depth}\n")
    # The mocap samples from just before the first frame to just after the last.
    gt = [(t - t0, m) for t, m in poses(args.root)]
    span = [k for k, (t, _) in enumerate(gt) if times[0] - 0.02 <= t <= times[-1] + 0.02]
    gt = gt[span[0] : span[-1] + 1]
    with open(args.out / "INPUTS.csv", "w") as f:
        f.write("t,vx,vy,vz,wx,wy,wz\n")
        twist = np.zeros(6)
        for k, (t, m) in enumerate(gt):
            if k + 1 < len(gt):
                t1, m1 = gt[k + 1]
                twist = se3_log(np.linalg.inv(m) @ m1) / (t1 - t)
            f.write(f"{t:.6f}," + ",".join(f"{x:.6f}" for x in twist) + "\n")
    statistics(times, per_frame)
    return 0


if __name__ == "__main__":
    sys.exit(main())
