"""Re-acquisition on a real recording (TUM RGB-D fr1/rpy): KLT tracks, 0.5 s blackouts.

Tracks come from OpenCV (goodFeaturesToTrack, then calcOpticalFlowPyrLK with a
forward-backward check), undistorted to the ideal camera of the colour camera's focal
length; depths from the registered depth images (/5000); the camera's twist from
consecutive motion-capture poses by the SE(3) logarithm. Every second a blackout of
`--blackout` s starts: the replay sees the tracks of the last image before it for
`--before` s (labelled), then the first image after it with every KLT point unlabelled.
KLT followed the points through the blackout, so its labels are the truth. Printed: per
blackout and in total, the candidates found again by KLT, the detections given their right
label, the wrong labels among those, and the labels given to points KLT lost and found again
under a new label (their truth is unknown).

    python3 python/examples/reacquire_tum.py [DATA_DIR] [--vislink PATH]

DATA_DIR defaults to the repository's excerpt data/tum-fr1-rpy (40 frames, one blackout);
the full 150-frame sample gives more.
"""

import argparse
import csv
import os
import shutil
import subprocess
import sys
import tempfile

import cv2
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT_DATA = os.path.join(HERE, "..", "..", "data", "tum-fr1-rpy")


def read_frames(data):
    frames = []
    with open(os.path.join(data, "associations.txt")) as f:
        for line in f:
            if line.startswith("#") or not line.strip():
                continue
            t, gray, _, depth = line.split()
            frames.append((float(t), os.path.join(data, gray), os.path.join(data, depth)))
    return frames


def read_calibration(data):
    text = open(os.path.join(data, "camera_info.yaml")).read()

    def numbers(key):
        block = text[text.index(key):]
        inside = block[block.index("[") + 1:block.index("]")]
        return [float(v) for v in inside.split(",")]

    k = np.array(numbers("camera_matrix")).reshape(3, 3)
    d = np.array(numbers("distortion_coefficients"))
    return k, d


def read_poses(data):
    """(t, R, p) of the camera's optical frame in the world, quaternions normalized and
    kept in one hemisphere."""
    rows = []
    last = None
    with open(os.path.join(data, "groundtruth.txt")) as f:
        for line in f:
            if line.startswith("#") or not line.strip():
                continue
            t, tx, ty, tz, qx, qy, qz, qw = map(float, line.split())
            q = np.array([qw, qx, qy, qz])
            q /= np.linalg.norm(q)
            if last is not None and np.dot(q, last) < 0:
                q = -q
            last = q
            w, x, y, z = q
            r = np.array([
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ])
            rows.append((t, r, np.array([tx, ty, tz])))
    return rows


def se3_log(r, p, tau):
    """The body twist (v, w) that moves a pose by (r, p) in tau seconds (math 3.5)."""
    rv, _ = cv2.Rodrigues(r)
    w = rv.ravel()
    theta = np.linalg.norm(w)
    wx = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    if theta < 1e-6:
        c = 1.0 / 12.0
    else:
        c = (1 - theta * np.sin(theta) / (2 * (1 - np.cos(theta)))) / theta**2
    v = (np.eye(3) - 0.5 * wx + c * wx @ wx) @ p
    return v / tau, w / tau


def klt_tracks(frames):
    """Per frame, {id: (u, v)} raw pixels."""
    out, prev, points, ids, next_id = [], None, np.zeros((0, 1, 2), np.float32), [], 0
    for _, gray_path, _ in frames:
        gray = cv2.imread(gray_path, cv2.IMREAD_GRAYSCALE)
        if prev is not None and len(ids):
            fwd, st, _ = cv2.calcOpticalFlowPyrLK(prev, gray, points, None)
            back, st2, _ = cv2.calcOpticalFlowPyrLK(gray, prev, fwd, None)
            good = (st.ravel() == 1) & (st2.ravel() == 1)
            good &= np.linalg.norm((back - points).reshape(-1, 2), axis=1) < 1.0
            points = fwd[good].reshape(-1, 1, 2)
            ids = [i for i, g in zip(ids, good) if g]
        if len(ids) < 150:
            mask = np.full(gray.shape, 255, np.uint8)
            for (u, v) in points.reshape(-1, 2):
                cv2.circle(mask, (int(u), int(v)), 10, 0, -1)
            new = cv2.goodFeaturesToTrack(gray, 200 - len(ids), 0.01, 10, mask=mask)
            if new is not None:
                points = np.concatenate([points, new.astype(np.float32)])
                ids += list(range(next_id, next_id + len(new)))
                next_id += len(new)
        out.append({f"k{i}": (float(u), float(v)) for i, (u, v) in zip(ids, points.reshape(-1, 2))})
        prev = gray
    return out


def ideal(k, d, uv):
    """Raw pixels to ideal pixels (X, Y) relative to the principal point, f = fx."""
    n = cv2.undistortPoints(np.array([uv], np.float64).reshape(-1, 1, 2), k, d).reshape(-1, 2)
    return k[0, 0] * n[:, 0], k[0, 0] * n[:, 1]


def blackout(data, frames, tracks, poses, k, d, start, args, work):
    t0 = frames[0][0]
    times = [f[0] for f in frames]
    before = [i for i, t in enumerate(times) if start - args.before <= t < start]
    back = next((i for i, t in enumerate(times) if t >= start + args.blackout), None)
    if not before or back is None:
        return None
    candidates = set(tracks[before[-1]])
    rows, born = [], set()
    for i in before:
        depth = cv2.imread(frames[i][2], cv2.IMREAD_UNCHANGED)
        for label in sorted(candidates & set(tracks[i])):
            u, v = tracks[i][label]
            x, y = ideal(k, d, (u, v))
            z = ""
            if label not in born:
                raw = depth[min(int(round(v)), 479), min(int(round(u)), 639)]
                if raw == 0:
                    continue
                z = raw / 5000.0
                born.add(label)
            rows.append((times[i] - t0, label, x[0], y[0], z))
    candidates &= born
    truth = []
    for label, (u, v) in sorted(tracks[back].items()):
        x, y = ideal(k, d, (u, v))
        rows.append((times[back] - t0, "", x[0], y[0], ""))
        truth.append(label if label in candidates else None)
    first = max(j for j, p in enumerate(poses) if p[0] <= times[before[0]])
    last = min(j for j, p in enumerate(poses) if p[0] >= times[back])
    with open(os.path.join(work, "INPUTS.csv"), "w") as f:
        f.write("t,vx,vy,vz,wx,wy,wz\n")
        for j in range(first, last + 1):
            (ta, ra, pa), (tb, rb, pb) = poses[j], poses[min(j + 1, len(poses) - 1)]
            if tb <= ta:
                vel, ang = np.zeros(3), np.zeros(3)
            else:
                vel, ang = se3_log(ra.T @ rb, ra.T @ (pb - pa), tb - ta)
            f.write(",".join(f"{x:.9g}" for x in [ta - t0, *vel, *ang]) + "\n")
    with open(os.path.join(work, "TRACKS.csv"), "w") as f:
        f.write("t,id,X,Y,Z\n")
        for t, label, x, y, z in rows:
            f.write(f"{t:.6f},{label},{x:.4f},{y:.4f},{z}\n")
    with open(os.path.join(work, "setup.toml"), "w") as f:
        f.write(f'[robot]\nkind = "camera"\n[camera]\nf = {k[0, 0]}\n'
                '[estimator]\nscheme = "rk4"\nsubsteps = 4\n')
    subprocess.run([args.vislink, "replay", "--setup", "setup.toml", "--inputs", "INPUTS.csv",
                    "--tracks", "TRACKS.csv", "--out", "EST.csv", "--associations", "A.csv"],
                   cwd=work, check=True, stdout=subprocess.DEVNULL)
    with open(os.path.join(work, "A.csv")) as f:
        audit = list(csv.DictReader(f))
    given = [r["track"] for r in audit]
    if audit:
        a = audit[0]
        print(f"  corrected {a['corrected']}: identity score {a['identity_score']}, best "
              f"correction {a['correction_score'] or '-'}, largest shift "
              f"{max(float(r['correction_px']) for r in audit):.1f} px")
    found = sum(1 for e in truth if e is not None)
    right = sum(1 for e, g in zip(truth, given) if g and g == e)
    wrong = sum(1 for e, g in zip(truth, given) if g and e is not None and g != e)
    # A point KLT lost and found again under a new label has no known truth: it may well be
    # the candidate it was given.
    unknown = sum(1 for e, g in zip(truth, given) if g and e is None)
    return len(candidates), found, right, wrong, sum(1 for g in given if g), unknown


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("data", nargs="?", default=DEFAULT_DATA)
    parser.add_argument("--vislink", default=shutil.which("vislink") or "vislink")
    parser.add_argument("--blackout", type=float, default=0.5)
    parser.add_argument("--before", type=float, default=0.3)
    args = parser.parse_args()
    frames = read_frames(args.data)
    k, d = read_calibration(args.data)
    poses = read_poses(args.data)
    tracks = klt_tracks(frames)
    total = np.zeros(6, int)
    start = frames[0][0] + args.before + 0.05
    with tempfile.TemporaryDirectory() as work:
        while start + args.blackout < frames[-1][0]:
            c = blackout(args.data, frames, tracks, poses, k, d, start, args, work)
            if c is not None:
                print(f"blackout at {start - frames[0][0]:.2f} s: {c[0]} candidates, "
                      f"{c[1]} found again by KLT, {c[2]} right, {c[3]} wrong of {c[4]} given, "
                      f"{c[5]} given to points KLT relabelled")
                total += c
            start += 1.0
    cand, found, right, wrong, given, unknown = total
    known = given - unknown
    print(f"total: {right} of the {found} candidates KLT found again given their right label "
          f"({100 * right / max(found, 1):.0f} %; {cand} candidates), {wrong} of the {known} "
          f"labels given to them wrong ({100 * wrong / max(known, 1):.1f} %); {unknown} labels "
          f"given to points KLT relabelled (truth unknown)")


if __name__ == "__main__":
    sys.exit(main())
