#!/usr/bin/env python3
"""OpenCV's pyramidal Lucas-Kanade as the front end's reference, on one thread.

track FRAMES.txt POINTS.csv OUT.csv [--window 21] [--levels 3] [--iterations 30]
    FRAMES.txt lists image files, one a line; POINTS.csv has rows `pair,x,y`: points of
    frame `pair` to track into frame `pair + 1`. Writes `pair,x,y,status` (the tracked
    positions, OpenCV's status) in the same order.

time FRAMES.txt [--points 150] [--window 21] [--levels 3] [--iterations 30] [--repeat 5]
    Per frame, as a front end runs: goodFeaturesToTrack (the strongest `points` corners,
    quality 0.01, 10 px apart) on the last frame; calcOpticalFlowPyrLK forward and back
    (the forward-backward check) on the two images (OpenCV's Python binding takes no
    prebuilt pyramid: each call builds both). Prints the median wall-clock milliseconds
    per frame of the tracking alone and of detection plus tracking, and the mean CPU time
    of the calling thread (the figure a loaded machine does not inflate).

`levels` counts the full-resolution image: OpenCV's maxLevel is levels - 1.
"""
import sys
import time

import cv2
import numpy as np


def options(argv, defaults):
    out = dict(defaults)
    rest = []
    i = 0
    while i < len(argv):
        if argv[i].startswith("--"):
            out[argv[i][2:]] = int(argv[i + 1])
            i += 2
        else:
            rest.append(argv[i])
            i += 1
    return rest, out


def frames(path):
    with open(path) as f:
        names = [line.strip() for line in f if line.strip()]
    return [cv2.imread(n, cv2.IMREAD_GRAYSCALE) for n in names]


def lk_params(o):
    return dict(
        winSize=(o["window"], o["window"]),
        maxLevel=o["levels"] - 1,
        criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, o["iterations"], 0.01),
    )


def track(argv):
    rest, o = options(argv, {"window": 21, "levels": 3, "iterations": 30})
    images = frames(rest[0])
    rows = np.loadtxt(rest[1], delimiter=",", skiprows=1, ndmin=2)
    out = []
    for pair in np.unique(rows[:, 0]).astype(int):
        pts = rows[rows[:, 0] == pair][:, 1:3].astype(np.float32).reshape(-1, 1, 2)
        nxt, status, _ = cv2.calcOpticalFlowPyrLK(images[pair], images[pair + 1], pts, None, **lk_params(o))
        for p, s in zip(nxt.reshape(-1, 2), status.reshape(-1)):
            out.append((pair, p[0], p[1], int(s)))
    with open(rest[2], "w") as f:
        f.write("pair,x,y,status\n")
        for pair, x, y, s in out:
            f.write(f"{pair},{x:.6f},{y:.6f},{s}\n")


def timing(argv):
    rest, o = options(argv, {"window": 21, "levels": 3, "iterations": 30, "points": 150, "repeat": 5})
    cv2.setNumThreads(1)
    images = frames(rest[0])
    params = lk_params(o)
    # Wall-clock and this thread's CPU time (the figure that a loaded machine does not
    # inflate; OpenCV runs on the calling thread with one thread set).
    wall = {"track": [], "total": []}
    cpu = {"track": [], "total": []}
    for _ in range(o["repeat"]):
        for a, b in zip(images[:-1], images[1:]):
            t0, c0 = time.perf_counter(), time.thread_time()
            pts = cv2.goodFeaturesToTrack(a, o["points"], 0.01, 10)
            t1, c1 = time.perf_counter(), time.thread_time()
            nxt, st, _ = cv2.calcOpticalFlowPyrLK(a, b, pts, None, **params)
            back, st2, _ = cv2.calcOpticalFlowPyrLK(
                b, a, nxt, pts.copy(), flags=cv2.OPTFLOW_USE_INITIAL_FLOW, **params)
            t2, c2 = time.perf_counter(), time.thread_time()
            wall["track"].append((t2 - t1) * 1e3)
            wall["total"].append((t2 - t0) * 1e3)
            cpu["track"].append((c2 - c1) * 1e3)
            cpu["total"].append((c2 - c0) * 1e3)
    n = len(wall["track"])
    print(f"opencv {cv2.__version__} threads {cv2.getNumThreads()}: "
          f"track {np.median(wall['track']):.3f} ms, detect+track {np.median(wall['total']):.3f} ms "
          f"per frame pair, wall-clock median ({n} pairs, {o['points']} points, window {o['window']}, "
          f"levels {o['levels']}, iterations {o['iterations']})")
    print(f"opencv CPU time: track {np.mean(cpu['track']):.3f} ms, detect+track "
          f"{np.mean(cpu['total']):.3f} ms per frame pair (mean of this thread's CPU time)")


if __name__ == "__main__":
    {"track": track, "time": timing}[sys.argv[1]](sys.argv[2:])
