"""Replays the bundled log and plots the reconstruction against the measurements.

    python3 python/examples/replay_plot.py OUT.png [SETUP.toml LOG.csv]

Every point's image coordinates: the line is what vislink estimated at each row (the
measurement itself where the image came, the reconstruction through the blackout), the dots
are what the camera measured. Runs without a display (matplotlib's Agg backend).
"""

# %% Imports: Agg before pyplot, so no display is needed.
import csv
import math
import pathlib
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import vislink  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "scenarios" / "replay-example"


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
    if len(argv) not in (2, 4):
        print(__doc__, file=sys.stderr)
        return 2
    out = pathlib.Path(argv[1])
    setup, log = (argv[2], argv[3]) if len(argv) == 4 else (EXAMPLE / "setup.toml", EXAMPLE / "log.csv")

    # %% Replay: EST.csv's columns as numpy arrays.
    est = vislink.replay(setup, log)
    logged = measurements(log)
    points = sum(1 for name in est if name.startswith("X"))

    # %% Plot X and Y of every point against time.
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    for axis, coordinate in zip(axes, "XY"):
        for i in range(1, points + 1):
            name = f"{coordinate}{i}"
            (line,) = axis.plot(est["t"], est[name], label=f"point {i}")
            axis.plot(logged["t"], logged[name], "o", color=line.get_color(), markersize=4)
        axis.set_ylabel(f"{coordinate} (px)")
        axis.grid(True, alpha=0.3)
    lost = est["t"][est["measured"] == 0]
    if len(lost):
        for axis in axes:
            axis.axvspan(lost.min(), lost.max(), color="grey", alpha=0.15, label="image lost")
    axes[0].legend(fontsize=7, ncol=4)
    axes[0].set_title("vislink replay: reconstruction (lines) and measurements (dots)")
    axes[1].set_xlabel("t (s)")
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
