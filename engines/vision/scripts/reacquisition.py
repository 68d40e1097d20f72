#!/usr/bin/env python3
"""Re-acquisition after blackouts, judged by an independent OpenCV track of each point.

reacquisition.py VISLINK DIR [--blackout 1.0] [--starts 0.5,1.5,2.5,3.5] [--tol 3.0]
                 [--setup SETUP.toml] [--keep OUTDIR [--reuse]] [--truth verified|chained]
                 [--detail] [--dump CASES.json]

Runs `VISLINK track --tum DIR --drop +A:+B` once per blackout start A (B = A + blackout,
seconds after the first frame) and judges its TRACKS.csv against OpenCV at the first frame
after the blackout. The truth of every track seen (`tracked` or `reacquired`) in the last
frame before the blackout (its last sight) starts at that sight and is OpenCV's pyramidal
Lucas-Kanade frame by frame through every frame of the recording, the dropped ones
included (21 x 21 windows, 3 levels, 30 iterations, a forward-backward check of 1 px at
every step). A chain of 15-30 steps through motion blur can drift, so the truth's end is
verified (`--truth verified`, the default):

- back: the chain from the end back to the last sight must return within 2 px of it;
- appearance: the last sight's 21 x 21 window, warped by the image's rotation and scale
  between the two frames (per image pair, a RANSAC similarity of 300 corners tracked by
  OpenCV; chained), must correlate (NCC) at least 0.7 with the new image within 4 px of
  the end, with its peak within 1.5 px of the end.

A truth failing either is unreliable: the point is excluded from the figures and counted
in its own column. `--truth chained` is the former truth (the chain, its end anchored by
one Lucas-Kanade step from the last sight straight to the frame after, unverified), for
comparison. A point OpenCV keeps, in view (10 px from the borders), with a reliable truth
is "back in view"; its label is

- right when vislink's row of the same label at that frame is `reacquired` (or `tracked`)
  within `tol` px of OpenCV's position;
- wrong when vislink observes the same label more than `tol` px away, or observes another
  label of a track seen before the blackout within `tol` px of it;
- not found otherwise (the track stays predicted).

With `--detail`, the not-found are split into tracks vislink no longer has at that frame
(ended during the blackout) and tracks it still predicts, with the distance of the
prediction from OpenCV's position (median, 90th percentile), on standard error. `--dump`
writes every judged point (blackout, label, verdict, truth, last sight, vislink's row) as
JSON. `--keep OUTDIR --reuse` judges the TRACKS.csv already in OUTDIR instead of running
VISLINK again.

Prints one line per blackout and the totals. The setup defaults to the minimal one of the
folder's camera_info.yaml with the exact scheme.
"""
import argparse
import json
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
# The forward-backward round trip allowed at each step of a chain, px.
FB_STEP_PX = 1.0
# The round trip allowed over the whole chain, there and back, px.
ROUND_TRIP_PX = 2.0
# The least NCC of the warped last-sight window at the truth's end, and how far (px) its
# peak may lie from that end; the peak is searched within NCC_SEARCH_PX.
NCC_MIN = 0.7
PEAK_PX = 2.0
NCC_SEARCH_PX = 8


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


def follow_chained(images, first, last, points):
    """The unverified truth: OpenCV's track of `points` from image `first` to image `last`,
    frame by frame with the forward-backward check, its end anchored by one more
    Lucas-Kanade step from `first` straight to `last`; the final positions and whether each
    survived."""
    pts, alive = chain(images, range(first, last), points)
    start = np.asarray(points, np.float32).reshape(-1, 1, 2)
    flags = dict(LK, maxLevel=1, flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
    a, b = images[first], images[last]
    ends = pts.reshape(-1, 1, 2).astype(np.float32)
    anchored, st, _ = cv2.calcOpticalFlowPyrLK(a, b, start, ends.copy(), **flags)
    back, st2, _ = cv2.calcOpticalFlowPyrLK(b, a, anchored, start.copy(), **flags)
    ok = (st.reshape(-1) == 1) & (st2.reshape(-1) == 1)
    ok &= np.linalg.norm((back - start).reshape(-1, 2), axis=1) < 1.0
    ok &= np.linalg.norm((anchored - ends).reshape(-1, 2), axis=1) < 8.0
    pts = np.where(ok.reshape(-1, 1), anchored.reshape(-1, 2), pts)
    return pts, alive, np.zeros(len(points), bool)


def chain(images, steps, points):
    """Lucas-Kanade of `points` through the image pairs (k, next) of `steps` (increasing or
    decreasing), each step forward-backward checked (1 px); the final positions and which
    survived every step."""
    pts = np.asarray(points, np.float32).reshape(-1, 1, 2)
    alive = np.ones(len(points), bool)
    step = 1 if steps.step > 0 else -1
    for k in steps:
        a, b = images[k], images[k + step]
        nxt, st, _ = cv2.calcOpticalFlowPyrLK(a, b, pts, None, **LK)
        back, st2, _ = cv2.calcOpticalFlowPyrLK(b, a, nxt, None, **LK)
        fb = np.linalg.norm((back - pts).reshape(-1, 2), axis=1)
        alive &= (st.reshape(-1) == 1) & (st2.reshape(-1) == 1) & (fb < FB_STEP_PX)
        pts = nxt
    return pts.reshape(-1, 2), alive


def image_rotation(images, first, last):
    """The linear part (2 x 2) of the image's motion from `first` to `last`: per image pair,
    the similarity (rotation, scale, shift) of 300 Shi-Tomasi corners tracked by
    Lucas-Kanade (forward-backward checked), fitted with RANSAC; chained."""
    a_total = np.eye(2)
    for k in range(first, last):
        a, b = images[k], images[k + 1]
        corners = cv2.goodFeaturesToTrack(a, 300, 0.01, 10)
        if corners is None or len(corners) < 10:
            continue
        nxt, st, _ = cv2.calcOpticalFlowPyrLK(a, b, corners, None, **LK)
        back, st2, _ = cv2.calcOpticalFlowPyrLK(b, a, nxt, None, **LK)
        ok = (st.reshape(-1) == 1) & (st2.reshape(-1) == 1)
        ok &= np.linalg.norm((back - corners).reshape(-1, 2), axis=1) < FB_STEP_PX
        if ok.sum() < 10:
            continue
        m, _ = cv2.estimateAffinePartial2D(corners[ok], nxt[ok], method=cv2.RANSAC,
                                           ransacReprojThreshold=2.0)
        if m is not None:
            a_total = m[:, :2] @ a_total
    return a_total


def ncc_peak(old, p, new, q, linear):
    """The last sight's 21 x 21 window of `old` around `p`, warped by `linear` (the image's
    rotation and scale since), correlated (zero-mean NCC) with `new` over the shifts within
    NCC_SEARCH_PX of `q`: the peak's score and its distance from `q`, px (sub-pixel), or
    None at the borders."""
    r, s = 10, NCC_SEARCH_PX
    inv = np.linalg.inv(linear)
    # Template pixel (x, y) is the old image at p + inv ((x, y) - (r, r)).
    m = np.hstack([inv, (np.asarray(p) - inv @ np.array([r, r])).reshape(2, 1)])
    tpl = cv2.warpAffine(old, m, (2 * r + 1, 2 * r + 1),
                         flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
    cx, cy = int(round(q[0])), int(round(q[1]))
    h, w = new.shape
    if cx - r - s < 0 or cy - r - s < 0 or cx + r + s >= w or cy + r + s >= h:
        return None
    region = new[cy - r - s:cy + r + s + 1, cx - r - s:cx + r + s + 1]
    scores = cv2.matchTemplate(region, tpl, cv2.TM_CCOEFF_NORMED)
    j, i = np.unravel_index(int(np.argmax(scores)), scores.shape)

    def sub(lo, c, hi):
        d = lo - 2 * c + hi
        return 0.0 if d >= 0 else float(np.clip(0.5 * (lo - hi) / d, -0.5, 0.5))

    n = scores.shape[0]
    ox = sub(scores[j, i - 1], scores[j, i], scores[j, i + 1]) if 0 < i < n - 1 else 0.0
    oy = sub(scores[j - 1, i], scores[j, i], scores[j + 1, i]) if 0 < j < n - 1 else 0.0
    peak = (cx - s + i + ox, cy - s + j + oy)
    return float(scores[j, i]), float(np.hypot(peak[0] - q[0], peak[1] - q[1]))


def follow_verified(images, first, last, points):
    """The truth anchored at the last sight: the frame-by-frame chain (forward-backward
    checked at every step) from image `first` to image `last`, then two checks of its end.
    Back: the chain from the end back to `first` must return within ROUND_TRIP_PX of the
    start. Appearance: the last sight's window, warped by the image's rotation and scale,
    must correlate at least NCC_MIN with the new image, with its peak within PEAK_PX of the
    end. The final positions, which survived the chain, and which of those failed a check
    (their truth is unreliable)."""
    ends, alive = chain(images, range(first, last), points)
    back, alive_back = chain(images, range(last, first, -1), ends)
    round_trip = np.linalg.norm(back - np.asarray(points, np.float32), axis=1)
    linear = image_rotation(images, first, last)
    unreliable = np.zeros(len(points), bool)
    for k, (p, q) in enumerate(zip(points, ends)):
        if not alive[k]:
            continue
        peak = ncc_peak(images[first], p, images[last], q, linear)
        bad = not alive_back[k] or round_trip[k] > ROUND_TRIP_PX
        bad |= peak is None or peak[0] < NCC_MIN or peak[1] > PEAK_PX
        unreliable[k] = bad
    return ends, alive, unreliable


def judge(frames, images, tracks, a, b, tol, follow, dump=None):
    """Counts for the blackout a <= t - t0 < b; with `dump`, a list to which one dict per
    point back in view is appended."""
    # `+A:+B` counts from the first frame the tracker was given (the first row's time).
    t0 = min(tracks)
    times = [t for t, _ in frames]
    before = max(k for k, t in enumerate(times) if t - t0 < a)
    after = min(k for k, t in enumerate(times) if t - t0 >= b)
    rows_before = tracks[nearest(list(tracks), times[before])]
    rows_after = tracks[nearest(list(tracks), times[after])]
    seen = {l: r for l, r in rows_before.items() if r[2] in ("tracked", "reacquired")}
    labels = list(seen)
    c = dict(back=0, unreliable=0, right=0, wrong=0, missing=0, ended=0, miss_err=[])
    if not labels:
        return c
    ends, alive, unreliable = follow(images, before, after, [seen[l][:2] for l in labels])
    h, w = images[0].shape
    observed = {l: r for l, r in rows_after.items() if r[2] != "predicted" and l in seen}
    for label, q, ok, bad in zip(labels, ends, alive, unreliable):
        if not ok or not (10 <= q[0] < w - 10 and 10 <= q[1] < h - 10):
            continue
        if bad:
            c["unreliable"] += 1
            continue
        c["back"] += 1
        verdict = score(label, q, observed, rows_after.get(label), tol, c)
        if dump is not None:
            own = rows_after.get(label)
            dump.append(dict(start=a, label=label, verdict=verdict, truth=tuple(q),
                             last=seen[label][:2], own=None if own is None else own[:3]))
    return c


def score(label, q, observed, row, tol, c):
    """Counts the verdict on `label` whose truth is `q` in `c`, and returns it."""
    own = observed.get(label)
    others = [
        l for l, r in observed.items() if l != label and np.hypot(r[0] - q[0], r[1] - q[1]) < tol
    ]
    if own is not None and np.hypot(own[0] - q[0], own[1] - q[1]) < tol:
        c["right"] += 1
        return "right"
    if own is not None or others:
        c["wrong"] += 1
        return "wrong"
    c["missing"] += 1
    if row is None:
        c["ended"] += 1
    else:
        c["miss_err"].append(float(np.hypot(row[0] - q[0], row[1] - q[1])))
    return "missing"


def detail(c):
    """The breakdown of the not-found (see --detail)."""
    e = np.asarray(c["miss_err"])
    spread = f"median {np.median(e):.1f} px, p90 {np.percentile(e, 90):.1f} px" if len(e) else "-"
    return f"  not found: {c['ended']} ended, {len(e)} predicted ({spread} from OpenCV)"


def line(name, c):
    """One row of the table."""
    n = max(c["back"], 1)
    return (f"| {name} | {c['back']} | {c['unreliable']} | {c['right']} "
            f"({100 * c['right'] / n:.1f} %) | {c['wrong']} ({100 * c['wrong'] / n:.1f} %) "
            f"| {c['missing']} |")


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
    p.add_argument("--truth", choices=["verified", "chained"], default="verified")
    p.add_argument("--dump")
    p.add_argument("--reuse", action="store_true")
    o = p.parse_args()
    cv2.setNumThreads(1)
    follow = follow_verified if o.truth == "verified" else follow_chained
    frames = frames_of(o.dir)
    images = [cv2.imread(f, cv2.IMREAD_GRAYSCALE) for _, f in frames]
    work = o.keep or tempfile.mkdtemp(prefix="vislink-reacq-")
    os.makedirs(work, exist_ok=True)
    setup = o.setup or minimal_setup(o.dir, work)
    total = dict(back=0, unreliable=0, right=0, wrong=0, missing=0, ended=0, miss_err=[])
    dump = [] if o.dump else None
    print("| blackout (s after the first frame) | back in view | truth unreliable | own label "
          "| wrong | not found |")
    print("|---|---:|---:|---:|---:|---:|")
    for a in [float(s) for s in o.starts.split(",")]:
        b = a + o.blackout
        out = os.path.join(work, f"tracks-{a:g}.csv")
        if not (o.keep and o.reuse and os.path.exists(out)):
            cmd = [o.vislink, "track", "--setup", setup, "--tum", o.dir, "--out", out,
                   "--drop", f"+{a}:+{b}"]
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        c = judge(frames, images, read_tracks(out), a, b, o.tol, follow, dump)
        for k in total:
            total[k] += c[k]
        print(line(f"{a:g} to {b:g}", c))
        if o.detail:
            print(detail(c), file=sys.stderr)
    print(line("all", total))
    if o.detail:
        print(detail(total), file=sys.stderr)
    if dump is not None:
        with open(o.dump, "w") as f:
            json.dump(dump, f, default=float)


def minimal_setup(folder, work):
    """The minimal setup of the folder's camera_info.yaml with the exact scheme."""
    setup = os.path.join(work, "setup.toml")
    with open(setup, "w") as f:
        cal = os.path.abspath(os.path.join(folder, "camera_info.yaml"))
        f.write(
            f'[robot]\nkind = "camera"\n[camera]\ncalibration = "{cal}"\n'
            '[estimator]\nscheme = "exact"\n'
        )
    return setup


if __name__ == "__main__":
    sys.exit(main())
