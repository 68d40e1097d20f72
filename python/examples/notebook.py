"""A notebook-style walk-through of the binding, runnable from any directory (the data is the
bundled example, `vislink.data_path()`); each cell is a paragraph of the book's Python
chapter.

    python3 python/examples/notebook.py OUT.png
"""

import sys
import warnings

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import vislink  # noqa: E402

# %% The bundled Super-Scout example: a log of 6 points through a blackout.
example = vislink.data_path()
setup, log = example / "setup.toml", example / "log.csv"

# %% The replay, EST.csv's columns; the command line's warnings come as VislinkWarning.
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always", vislink.VislinkWarning)
    est, sol = vislink.replay(setup, log, dense=True)
for w in caught:
    print("warning:", w.message)

# %% Which points each row measured: a rows x 6 boolean mask.
mask = est["measured_points"]
print("rows:", len(est["t"]), "points measured per row:", mask.sum(axis=1))

# %% The estimate between the rows, at 400 instants (the scheme's own dense output).
first, last = sol.interval
t = np.linspace(first, last, 400)
curve = sol(t)


# %% A feature written in numpy passes the same checks as the Rust ones.
sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parent))
from numpy_feature import NumpyPoints  # noqa: E402

state0 = np.array([est[f"{a}{i}"][0] for i in range(1, 7) for a in "XYZ"])
print("check_feature:", vislink.check_feature(NumpyPoints(6), state0))


def main(out):
    figure, (image, depth) = plt.subplots(1, 2, figsize=(11, 4.5))
    for i in range(1, 7):
        seen = mask[:, i - 1]
        (line,) = image.plot(curve[f"X{i}"], curve[f"Y{i}"], "--", lw=1, label=f"point {i}")
        image.plot(est[f"X{i}"][seen], est[f"Y{i}"][seen], "o", ms=4, color=line.get_color())
        depth.plot(curve["t"], curve[f"Z{i}"], color=line.get_color())
    image.invert_yaxis()
    image.set(xlabel="X (px, from the principal point)", ylabel="Y (px)",
              title="measured (dots), reconstructed between and after (dashed)")
    image.legend(fontsize=7)
    blind = est["t"][~mask.any(axis=1)]
    if blind.size:
        depth.axvspan(blind.min(), blind.max(), color="0.9", label="no image")
        depth.legend(fontsize=7)
    depth.set(xlabel="t (s)", ylabel="depth Z (m)", title="depths, dense output")
    figure.tight_layout()
    figure.savefig(out, dpi=90)
    print("wrote", out)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "notebook.png")
