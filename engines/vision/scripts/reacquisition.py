#!/usr/bin/env python3
"""Re-acquisition after blackouts, judged by an independent OpenCV track of each point.

reacquisition.py VISLINK DIR [--blackout 1.0] [--starts 0.5,1.5,2.5,3.5] [--tol 3.0]
                 [--setup SETUP.toml] [--keep OUTDIR]

Runs `VISLINK track --tum DIR --drop +A:+B` once per blackout start A (B = A + blackout,
seconds after the first frame) and judges its TRACKS.csv against OpenCV: every track seen
(`tracked` or `reacquired`) in the last frame before the blackout is followed by OpenCV's
pyramidal Lucas-Kanade frame by frame through every frame of the recording, the dropped
ones included (21 x 21 windows, 3 levels, 30 iterations, a forward-backward check of
1 px), to the first frame after the blackout. A track chained over 15-30 frames of fast
motion drifts by a few pixels, so its end is then anchored to the last sight: OpenCV's
Lucas-Kanade from the image before the blackout straight to the image after, started at
the chained end, kept when its own forward-backward round trip is within 1 px (else the
chained end stands). A point OpenCV keeps and finds in view (10 px from the borders) is
"back in view"; its label is

- right when vislink's row of the same label at that frame is `reacquired` (or `tracked`)
  within `tol` px of OpenCV's position;
- wrong when vislink observes the same label more than `tol` px away, or observes another
  label of a track seen before the blackout within `tol` px of it;
- not found otherwise (the track stays predicted).

With `--detail`, the not-found are split into tracks vislink no longer has at that frame
(ended during the blackout) and tracks it still predicts, with the distance of the
prediction from OpenCV's position (median, 90th percentile), on standard error.

Prints one line per blackout and the totals. The setup defaults to the minimal one of the
folder's camera_info.yaml with the exact scheme.
"""
import argparse
import os
import subprocess
import sys
import tempfile

import cv2
import numpy as np

LK = dict(
    winSize=(21, 21),
    maxLevel=2,
    criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.01),
)


def frames_of(folder):
    """The (t, grey file) of the folder's associations.txt, in order."""
    out = []
    with open(os.path.join(folder, "associations.txt")) as f:
        for line in f:
            if line.startswith("#") or not line.strip():
                continue
            p = line.split()
            out.append((float(p[0]), os.path.join(folder, p[1])))
    return out


def read_tracks(path):
    """{frame time: {label: (u, v, source)}}."""
    rows = {}
    with open(path) as f:
        header = f.readline().strip().split(",")
        assert header[:6] == ["t", "id", "u", "v", "z", "source"], header
        for line in f:
            t, label, u, v, _, source = line.strip().split(",")[:6]
            rows.setdefault(float(t), {})[label] = (float(u), float(v), source)
    return rows


def nearest(times, t):
    i = int(np.argmin(np.abs(np.asarray(times) - t)))
    return times[i]


def follow(images, first, last, points):
    """OpenCV's track of `points` from image `first` to image `last`, frame by frame with the
    forward-backward check; the final positions and whether each survived."""
    pts = np.asarray(points, np.float32).reshape(-1, 1, 2)
    alive = np.ones(len(points), bool)
    for k in range(first, last):
        a, b = images[k], images[k + 1]
        nxt, st, _ = cv2.calcOpticalFlowPyrLK(a, b, pts, None, **LK)
        back, st2, _ = cv2.calcOpticalFlowPyrLK(b, a, nxt, None, **LK)
        fb = np.linalg.norm((back - pts).reshape(-1, 2), axis=1)
        alive &= (st.reshape(-1) == 1) & (st2.reshape(-1) == 1) & (fb < 1.0)
        pts = nxt
    start = np.asarray(points, np.float32).reshape(-1, 1, 2)
    flags = dict(LK, maxLevel=1, flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
    a, b = images[first], images[last]
    anchored, st, _ = cv2.calcOpticalFlowPyrLK(a, b, start, pts.copy(), **flags)
    back, st2, _ = cv2.calcOpticalFlowPyrLK(b, a, anchored, start.copy(), **flags)
    ok = (st.reshape(-1) == 1) & (st2.reshape(-1) == 1)
    ok &= np.linalg.norm((back - start).reshape(-1, 2), axis=1) < 1.0
    ok &= np.linalg.norm((anchored - pts).reshape(-1, 2), axis=1) < 8.0
    pts = np.where(ok.reshape(-1, 1, 1), anchored, pts)
    return pts.reshape(-1, 2), alive


def judge(frames, images, tracks, a, b, tol):
    """Counts for the blackout a <= t - t0 < b."""
    # `+A:+B` counts from the first frame the tracker was given (the first row's time).
    t0 = min(tracks)
    times = [t for t, _ in frames]
    before = max(k for k, t in enumerate(times) if t - t0 < a)
    after = min(k for k, t in enumerate(times) if t - t0 >= b)
    rows_before = tracks[nearest(list(tracks), times[before])]
    rows_after = tracks[nearest(list(tracks), times[after])]
    seen = {l: r for l, r in rows_before.items() if r[2] in ("tracked", "reacquired")}
    labels = list(seen)
    if not labels:
        return dict(back=0, right=0, wrong=0, missing=0)
    ends, alive = follow(images, before, after, [seen[l][:2] for l in labels])
    h, w = images[0].shape
    observed = {l: r for l, r in rows_after.items() if r[2] != "predicted" and l in seen}
    c = dict(back=0, right=0, wrong=0, missing=0, ended=0, miss_err=[])
    for label, q, ok in zip(labels, ends, alive):
        if not ok or not (10 <= q[0] < w - 10 and 10 <= q[1] < h - 10):
            continue
        c["back"] += 1
        own = observed.get(label)
        others = [
            l
            for l, r in observed.items()
            if l != label and np.hypot(r[0] - q[0], r[1] - q[1]) < tol
        ]
        row = rows_after.get(label)
        err = None if row is None else float(np.hypot(row[0] - q[0], row[1] - q[1]))
        if own is not None and np.hypot(own[0] - q[0], own[1] - q[1]) < tol:
            c["right"] += 1
        elif own is not None or others:
            c["wrong"] += 1
        else:
            c["missing"] += 1
            if row is None:
                c["ended"] += 1
            else:
                c["miss_err"].append(err)
    return c


def detail(c):
    """The breakdown of the not-found (see --detail)."""
    e = np.asarray(c["miss_err"])
    spread = f"median {np.median(e):.1f} px, p90 {np.percentile(e, 90):.1f} px" if len(e) else "-"
    return f"  not found: {c['ended']} ended, {len(e)} predicted ({spread} from OpenCV)"


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("vislink")
    p.add_argument("dir")
    p.add_argument("--blackout", type=float, default=1.0)
    p.add_argument("--starts", default="0.5,1.5,2.5,3.5")
    p.add_argument("--tol", type=float, default=3.0)
    p.add_argument("--setup")
    p.add_argument("--keep")
    p.add_argument("--detail", action="store_true")
    o = p.parse_args()
    cv2.setNumThreads(1)
    frames = frames_of(o.dir)
    images = [cv2.imread(f, cv2.IMREAD_GRAYSCALE) for _, f in frames]
    work = o.keep or tempfile.mkdtemp(prefix="vislink-reacq-")
    os.makedirs(work, exist_ok=True)
    setup = o.setup
    if setup is None:
        setup = os.path.join(work, "setup.toml")
        with open(setup, "w") as f:
            cal = os.path.abspath(os.path.join(o.dir, "camera_info.yaml"))
            f.write(
                f'[robot]\nkind = "camera"\n[camera]\ncalibration = "{cal}"\n'
                '[estimator]\nscheme = "exact"\n'
            )
    total = dict(back=0, right=0, wrong=0, missing=0, ended=0, miss_err=[])
    print(f"| blackout (s after the first frame) | back in view | own label | wrong | not found |")
    print("|---|---:|---:|---:|---:|")
    for a in [float(s) for s in o.starts.split(",")]:
        b = a + o.blackout
        out = os.path.join(work, f"tracks-{a:g}.csv")
        cmd = [o.vislink, "track", "--setup", setup, "--tum", o.dir, "--out", out,
               "--drop", f"+{a}:+{b}"]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        c = judge(frames, images, read_tracks(out), a, b, o.tol)
        for k in total:
            total[k] += c[k]
        n = max(c["back"], 1)
        print(f"| {a:g} to {b:g} | {c['back']} | {c['right']} ({100 * c['right'] / n:.1f} %) "
              f"| {c['wrong']} ({100 * c['wrong'] / n:.1f} %) | {c['missing']} |")
        if o.detail:
            print(detail(c), file=sys.stderr)
    n = max(total["back"], 1)
    print(f"| all | {total['back']} | {total['right']} ({100 * total['right'] / n:.1f} %) "
          f"| {total['wrong']} ({100 * total['wrong'] / n:.1f} %) | {total['missing']} |")
    if o.detail:
        print(detail(total), file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
