"""The stream filter against the plain scheme on a real recording (TUM RGB-D fr1/rpy).

OpenCV's KLT tracks the raw grey images (corners re-detected to keep about 300 tracks,
a forward-backward check drops the lost ones), the registered depth image gives each
track's depth where it has one, the motion capture's poses give the camera's body twist
(the SE(3) logarithm of consecutive poses over their interval) as INPUTS.csv. Every
`--period` seconds the images of `--blackout` seconds are withheld from vislink (KLT keeps
tracking): the error of a track is the distance, at the first image after the blackout,
between vislink's reconstruction (raw pixels, through the calibrated lens) and where KLT
found the point. Observations without a depth are left out, so that the plain scheme gets a
depth at every birth; the filter gets each label's depth only at its first observation.

    python3 python/examples/tum_blackouts.py [DATA] [--vislink PATH] [--schemes rk4,exact]
        [--noise PX,REL ...] [--readout S]

DATA defaults to the repository's excerpt `data/tum-fr1-rpy` (1.3 s); give the full sample's
folder for the figures of the book. It prints, per scheme (`--schemes`, the plain ones, and
the filter per noise setting), the median and 90th percentile of the blackout error, the
share of observations the filter's fault test flagged, the replay's CPU time (user + system)
and largest resident set, and the error of holding each track's last pixel before the
blackout (what a consumer without a reconstruction has). With `--readout S` the setup gets
`[camera] readout = S` (a rolling shutter, rows read top to bottom over S seconds) and each
track is checked at its own row's instant. With `--plot
OUT.svg` it draws the sorted errors of the plain scheme and of holding (matplotlib).
"""

import argparse
import functools
import os
import pathlib
import re
import shutil
import subprocess
import sys
import tempfile

import cv2
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]


def camera_matrix(folder):
    """The calibration's `K` and distortion from the ROS camera_info file."""
    text = (folder / "camera_info.yaml").read_text()

    def data(key):
        block = text[text.index(key) :]
        numbers = re.search(r"data:\s*\[([^\]]*)\]", block).group(1)
        return np.array([float(v) for v in numbers.split(",")])

    return data("camera_matrix").reshape(3, 3), data("distortion_coefficients")


def quaternion_matrix(q):
    """Rotation of the unit quaternion `(qx, qy, qz, qw)`."""
    x, y, z, w = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def se3_log(r, t):
    """The twist `(v, w)` with `exp([v, w]^) = (r, t)` (the SE(3) logarithm)."""
    cos = np.clip((np.trace(r) - 1) / 2, -1.0, 1.0)
    theta = np.arccos(cos)
    skew = (r - r.T) / 2
    if theta < 1e-9:
        w_hat = skew
    else:
        w_hat = skew * theta / np.sin(theta)
    w = np.array([w_hat[2, 1], w_hat[0, 2], w_hat[1, 0]])
    if theta < 1e-9:
        v_inv = np.eye(3) - w_hat / 2
    else:
        a = (1 - theta * np.sin(theta) / (2 * (1 - np.cos(theta)))) / theta**2
        v_inv = np.eye(3) - w_hat / 2 + a * (w_hat @ w_hat)
    return np.concatenate([v_inv @ t, w])


def inputs_rows(folder, times, extra=()):
    """INPUTS.csv rows: the body twist between consecutive poses, held from the first; a
    row also just before every image time and at every `extra` time (same twist) so that
    EST.csv has a row there."""
    poses = np.loadtxt(folder / "groundtruth.txt", comments="#")
    rows = []
    for a, b in zip(poses[:-1], poses[1:]):
        ra, rb = quaternion_matrix(a[4:8]), quaternion_matrix(b[4:8])
        rel_r = ra.T @ rb
        rel_t = ra.T @ (b[1:4] - a[1:4])
        twist = se3_log(rel_r, rel_t) / (b[0] - a[0])
        rows.append((a[0], twist))
    out = []
    # Just before each image: the estimate before it is fused.
    marks = sorted({t - 1e-4 for t in times} | set(extra))
    k = 0
    for i, (t, twist) in enumerate(rows):
        end = rows[i + 1][0] if i + 1 < len(rows) else t + 0.01
        out.append((t, twist))
        while k < len(marks) and marks[k] < end:
            if marks[k] > t:
                out.append((marks[k], twist))
            k += 1
    return out


def klt(folder, frames):
    """KLT tracks: per frame `{label: (u, v)}` of raw pixels."""
    tracks, previous, points, labels, next_label = [], None, None, [], 0
    for path in frames:
        grey = cv2.imread(str(folder / path), cv2.IMREAD_GRAYSCALE)
        if previous is not None and len(labels):
            moved, ok, _ = cv2.calcOpticalFlowPyrLK(previous, grey, points, None)
            back, ok_back, _ = cv2.calcOpticalFlowPyrLK(grey, previous, moved, None)
            good = (
                (ok[:, 0] == 1)
                & (ok_back[:, 0] == 1)
                & (np.linalg.norm((back - points).reshape(-1, 2), axis=1) < 1.0)
            )
            points = moved[good]
            labels = [label for label, g in zip(labels, good) if g]
        if len(labels) < 250:
            mask = np.full(grey.shape, 255, np.uint8)
            for u, v in (points.reshape(-1, 2) if len(labels) else []):
                cv2.circle(mask, (int(u), int(v)), 10, 0, -1)
            found = cv2.goodFeaturesToTrack(grey, 300 - len(labels), 0.01, 10, mask=mask)
            if found is not None:
                points = found if not len(labels) else np.vstack([points, found])
                labels = labels + list(range(next_label, next_label + len(found)))
                next_label += len(found)
        tracks.append({label: tuple(p) for label, p in zip(labels, points.reshape(-1, 2))})
        previous = grey
    return tracks


@functools.lru_cache(maxsize=2)
def depth_image(path):
    """The depth image at `path`, read once for all of its frame's tracks."""
    return cv2.imread(str(path), cv2.IMREAD_UNCHANGED)


def depth_at(folder, path, u, v):
    depth = depth_image(folder / path)
    r, c = int(round(v)), int(round(u))
    if 0 <= r < depth.shape[0] and 0 <= c < depth.shape[1] and depth[r, c] > 0:
        return depth[r, c] / 5000.0
    return None


def gnu_time():
    """The path of GNU time, if this machine has it."""
    path = shutil.which("time") or "/usr/bin/time"
    try:
        version = subprocess.run([path, "--version"], capture_output=True, text=True)
    except OSError:
        return None
    return path if "GNU" in version.stdout + version.stderr else None


GNU_TIME = gnu_time()


def replay(vislink, work, setup, scheme, tracks):
    """The estimates `{(t, id): (u, v)}`, the observations flagged, and the replay's CPU
    time (user + system, s) and largest resident set (MB, `None` without GNU time).

    The figures are GNU time's (`/usr/bin/time`), a small process of its own: a child forked
    from this script would count this script's pages in its `ru_maxrss`, since the kernel keeps
    the largest resident set across `exec`. Without GNU time, the CPU time comes from `wait4`
    and the resident set is not reported."""
    est = work / f"est-{scheme}.csv"
    usage_file = work / "usage.txt"
    command = [vislink, "replay", "--setup", str(setup), "--inputs", str(work / "inputs.csv"),
               "--tracks", str(work / tracks), "--out", str(est), "--scheme", scheme]
    if GNU_TIME:
        command = [GNU_TIME, "-f", "%U %S %M", "-o", str(usage_file)] + command
    log = tempfile.TemporaryFile()
    child = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT)
    # Reaped here, not by Popen, to read the child's own CPU time.
    _, status, usage = os.wait4(child.pid, 0)
    child.returncode = os.waitstatus_to_exitcode(status)
    log.seek(0)
    output = log.read().decode()
    if child.returncode != 0:
        sys.exit(f"vislink replay --scheme {scheme} failed:\n{output}")
    estimates = {}
    with open(est) as rows:
        next(rows)
        for line in rows:
            c = line.split(",")
            if c[2] and c[3]:
                estimates[(round(float(c[0]), 6), c[1])] = (float(c[2]), float(c[3]))
    flagged = re.search(r"(\d+) observations flagged", output)
    if GNU_TIME:
        user, system, kb = usage_file.read_text().split()[-3:]
        cpu, rss = float(user) + float(system), int(kb) / 1024
    else:
        cpu, rss = usage.ru_utime + usage.ru_stime, None
    return estimates, int(flagged.group(1)) if flagged else 0, cpu, rss


def tile(work, names, times, t0, copies):
    """Writes each CSV of `names` (in `work`) `copies` times end to end, as a recording
    `copies` times as long: copy `k` shifted by `k` times the sample's length, its labels
    renamed (`k12` becomes `k12.3`), so that every copy's tracks are born anew and the last
    copy's die of their misses. The error checks stay on the first copy."""
    length = round(times[-1] - t0 + 2 * (times[-1] - times[0]) / (len(times) - 1), 6)
    for name in names:
        lines = (work / name).read_text().splitlines()
        with open(work / name, "w") as out:
            out.write(lines[0] + "\n")
            for k in range(copies):
                for line in lines[1:]:
                    t, rest = line.split(",", 1)
                    if k and name.startswith("tracks"):
                        label, rest = rest.split(",", 1)
                        rest = f"{label}.{k},{rest}"
                    out.write(f"{float(t) + k * length:.6f},{rest}\n")
    return length * copies


def plot(path, reconstructed, held, blackout):
    """The sorted blackout errors of the reconstruction and of holding the last pixel."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams["svg.hashsalt"] = "vislink"
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for e, label in [(reconstructed, "vislink rk4"), (held, "holding the last pixel")]:
        e = np.sort(e)
        ax.plot(e, np.arange(1, len(e) + 1) / len(e), label=f"{label} (median {np.median(e):.1f} px)")
    ax.set_xscale("log")
    ax.set_xlabel(f"distance to where KLT found the point after a {blackout} s blackout, px")
    ax.set_ylabel("share of the tracks")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path, metadata={"Date": None})
    print(f"wrote {path}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", nargs="?", default=ROOT / "data" / "tum-fr1-rpy")
    parser.add_argument("--vislink", default="vislink")
    parser.add_argument("--blackout", type=float, default=0.5)
    parser.add_argument("--period", type=float, default=1.0)
    parser.add_argument("--noise", nargs="*", default=["1,0.05", "2,0.1", "3,0.2"])
    parser.add_argument("--schemes", default="rk4,exact", help="the plain schemes run")
    parser.add_argument("--plot", help="write the sorted errors of rk4 and holding, SVG")
    parser.add_argument(
        "--readout",
        type=float,
        default=0.0,
        help="[camera] readout, s: each row fused, and each check made, at its own instant",
    )
    parser.add_argument(
        "--tile",
        type=int,
        default=1,
        help="replay the sample this many times end to end (labels renamed per copy), to "
        "measure time and memory over a longer recording",
    )
    args = parser.parse_args()
    folder = pathlib.Path(args.data)
    pairs = [
        line.split()
        for line in (folder / "associations.txt").read_text().splitlines()
        if line and not line.startswith("#")
    ]
    times = [float(p[0]) for p in pairs]
    t0 = times[0]
    tracks = klt(folder, [p[1] for p in pairs])
    starts = np.arange(0.3, times[-1] - t0 - args.blackout, args.period)
    lost = lambda t: any(s < t - t0 <= s + args.blackout for s in starts)
    work = pathlib.Path(tempfile.mkdtemp(prefix="tum-blackouts-"))
    height = float(re.search(r"image_height:\s*(\d+)", (folder / "camera_info.yaml").read_text())[1])
    # With a rolling shutter, a point at row v of the image of time t was seen at
    # t + (v/height - 1/2) readout: the reconstruction is checked there, just before.
    # (KLT's pixels are float32: in float64 first, so that the Unix times keep their digits.)
    at = lambda t, v: float(f"{t + (float(v) / height - 0.5) * args.readout - 1e-4 - t0:.6f}")
    # The KLT positions at the first image after each blackout, of tracks seen before it.
    checks, held = [], []
    for s in starts:
        before = [k for k, t in enumerate(times) if t - t0 <= s]
        after = [k for k, t in enumerate(times) if t - t0 > s + args.blackout]
        if not before or not after:
            continue
        kb, ka = before[-1], after[0]
        for label in tracks[kb].keys() & tracks[ka].keys():
            u, v = tracks[ka][label]
            checks.append((at(times[ka], v), f"k{label}", (u, v)))
            held.append(np.hypot(*(np.array(tracks[kb][label]) - tracks[ka][label])))
    with open(work / "inputs.csv", "w") as out:
        out.write("t,vx,vy,vz,wx,wy,wz\n")
        written = None
        for t, w in inputs_rows(folder, times, [c[0] + t0 for c in checks]):
            # A check's row that rounds onto another row's time is that row.
            if t >= t0 - 1e-3 and f"{t - t0:.6f}" != written:
                written = f"{t - t0:.6f}"
                out.write(f"{written}," + ",".join(f"{x:.9g}" for x in w) + "\n")
    observations = 0
    born = set()
    with open(work / "tracks-plain.csv", "w") as plain, open(work / "tracks-ekf.csv", "w") as ekf:
        plain.write("t,id,u,v,z\n")
        ekf.write("t,id,u,v,z\n")
        for (t, seen), pair in zip(zip(times, tracks), pairs):
            if lost(t):
                continue
            for label, (u, v) in seen.items():
                z = depth_at(folder, pair[3], u, v)
                if z is None:
                    continue
                observations += 1
                plain.write(f"{t - t0:.6f},k{label},{u:.4f},{v:.4f},{z:.4f}\n")
                first = label not in born
                born.add(label)
                ekf.write(f"{t - t0:.6f},k{label},{u:.4f},{v:.4f},{z if first else ''}\n")
    duration = times[-1] - t0
    if args.tile > 1:
        names = ["inputs.csv", "tracks-plain.csv", "tracks-ekf.csv"]
        duration = tile(work, names, times, t0, args.tile)
    setup = work / "setup.toml"
    calibration = (folder / "camera_info.yaml").resolve()
    base = f'[robot]\nkind = "camera"\n[camera]\ncalibration = "{calibration}"\n'
    if args.readout:
        base += f"readout = {args.readout}\n"

    def errors(estimates):
        """The reconstruction's errors, and holding's on the same tracks."""
        kept = [k for k, (t, id, _) in enumerate(checks) if (t, id) in estimates]
        e = [np.hypot(*(np.array(estimates[checks[k][:2]]) - checks[k][2])) for k in kept]
        return np.array(e), np.array([held[k] for k in kept])

    setup.write_text(base)
    runs = [(s, None) for s in args.schemes.split(",")] + [("ekf", n) for n in args.noise]
    print(f"{len(times)} images, {observations} observations with depth, "
          f"{len(starts)} blackouts of {args.blackout} s, {len(checks)} checks, "
          f"readout {args.readout} s")
    for scheme, noise in runs:
        if noise:
            px, rel = noise.split(",")
            setup.write_text(
                base + f"[noise]\nfeatures_px = {px}\ninputs_rel = {rel}\ndepth_rel = 0.3\n"
            )
        tracks = "tracks-ekf.csv" if scheme == "ekf" else "tracks-plain.csv"
        estimates, flagged, cpu, rss = replay(args.vislink, work, setup, scheme, tracks)
        e, h = errors(estimates)
        label = scheme if not noise else f"ekf (features_px = {px}, inputs_rel = {rel})"
        print(
            f"{label}: blackout error median {np.median(e):.2f} px, p90 "
            f"{np.percentile(e, 90):.2f} px over {len(e)} tracks; flagged {flagged} of "
            f"{args.tile * observations} observations "
            f"({100 * flagged / (args.tile * observations):.1f} %); {cpu:.2f} s CPU for "
            f"{duration:.2f} s of recording, "
            + (f"{rss:.1f} MB resident" if rss is not None else "resident set unknown")
        )
        if scheme == "rk4":
            print(f"holding the last pixel, the same tracks: median {np.median(h):.2f} px, "
                  f"p90 {np.percentile(h, 90):.2f} px")
            if args.plot:
                plot(args.plot, e, h, args.blackout)


if __name__ == "__main__":
    main()
