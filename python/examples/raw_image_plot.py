"""Replays the calibrated example's raw-pixel log and draws the reconstruction on the raw
image.

    python3 python/examples/raw_image_plot.py OUT.png

EST.csv's `u<i>, v<i>` are raw pixels of the calibrated camera (lens distortion included),
so they can be drawn straight over the camera's own frames: the lines are where vislink put
every point, row by row, the dots where the camera measured it. The dashed curves are
straight lines of the scene (the undistorted image's grid) as this lens bends them, drawn
with `vislink.CalibratedCamera`. Runs without a display (matplotlib's Agg backend).
"""

# %% Imports: Agg before pyplot, so no display is needed.
import csv
import math
import pathlib
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import vislink  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "scenarios" / "calibrated-example"


def measurements(log):
    """The log's columns as lists of floats, NaN where a cell is empty (image lost)."""
    with open(log, newline="") as f:
        rows = list(csv.reader(f))
    header, rows = rows[0], rows[1:]
    return {
        name: [float(row[c]) if row[c] else math.nan for row in rows]
        for c, name in enumerate(header)
    }


def main(argv):
    if len(argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    out = pathlib.Path(argv[1])
    setup, log = EXAMPLE / "setup.toml", EXAMPLE / "log.csv"

    # %% Replay: EST.csv's columns as numpy arrays, raw pixels for a calibrated camera.
    est = vislink.replay(setup, log)
    logged = measurements(log)
    camera = vislink.CalibratedCamera.from_camera_info(EXAMPLE / "camera.yaml")
    width, height = camera.image_size
    points = sum(1 for name in est if name.startswith("u") and name[1:].isdigit())

    fig, ax = plt.subplots(figsize=(8, 6))
    # %% The lens: the undistorted image's grid lines, distorted into the raw image.
    # The grid stays a little inside the undistorted image corners: the lens model is
    # trusted (and invertible) only within them.
    corners = 0.97 * camera.undistort([[0, 0], [width, 0], [0, height], [width, height]])
    (x0, y0), (x1, y1) = corners.min(axis=0), corners.max(axis=0)
    s = np.linspace(0, 1, 100)
    for k in np.linspace(0, 1, 9):
        for xy in (
            np.column_stack([x0 + k * (x1 - x0) + 0 * s, y0 + s * (y1 - y0)]),
            np.column_stack([x0 + s * (x1 - x0), y0 + k * (y1 - y0) + 0 * s]),
        ):
            uv = camera.distort(xy)
            ax.plot(uv[:, 0], uv[:, 1], "--", color="grey", linewidth=0.5)

    # %% The reconstruction (lines) and the measurements (dots), in raw pixels.
    for i in range(1, points + 1):
        (line,) = ax.plot(est[f"u{i}"], est[f"v{i}"], ".-", label=f"point {i}")
        ax.plot(logged[f"u{i}"], logged[f"v{i}"], "o", color=line.get_color(), markersize=6)
    ax.plot([camera.u0], [camera.v0], "k+", markersize=10, label="principal point")
    ax.set_xlim(0, width)
    ax.set_ylim(height, 0)  # raw pixels: v grows downwards
    ax.set_aspect("equal")
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title("vislink replay on the raw image: reconstruction (lines), measurements (dots)")
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
