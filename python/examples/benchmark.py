"""Measures the binding's costs: the Python call overhead per control period of the live
estimator (10 points, RK4) and the replay throughput of a large log generated on the fly.

    python3 python/examples/benchmark.py [ROWS]      # default 200000 rows

The Rust share of a period is taken from the same estimator: a period of N = 10 sub-steps
costs `overhead + 10 s` and one of N = 1 costs `overhead + s`, so the difference gives the
sub-step's cost `s` and what is left is the Python side (argument conversion, the call, the
lock, the error check). Numbers are medians of several repetitions.
"""

import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

import vislink

ROOT = pathlib.Path(__file__).resolve().parents[2]
SETUP = ROOT / "scenarios" / "replay-example" / "setup.toml"
POINTS = 10
PERIOD = 0.05


def initial_state():
    """10 points on an ellipse 5 to 6 m ahead, in pixels relative to the principal point."""
    angles = np.linspace(0.0, 2.0 * np.pi, POINTS, endpoint=False)
    state = np.empty(3 * POINTS)
    state[0::3] = 120.0 * np.cos(angles)
    state[1::3] = 40.0 * np.sin(angles) - 30.0
    state[2::3] = 5.5 + 0.4 * np.sin(angles)
    return state


def per_call(f, periods, repeats=7):
    """Median seconds per call of `f()` over `repeats` runs of `periods` calls."""
    samples = []
    for _ in range(repeats):
        started = time.perf_counter()
        for _ in range(periods):
            f()
        samples.append((time.perf_counter() - started) / periods)
    return statistics.median(samples)


def estimator(substeps):
    e = vislink.Estimator(SETUP, POINTS, scheme="rk4", substeps=substeps)
    e.initialize(0.0, initial_state(), [0.0, 0.0, 0.0, 0.0])
    return e


def period_costs(periods=5000):
    """Seconds per call of the calls of a control period, and of calls that do (almost)
    nothing in Rust, which is the Python side's cost."""
    image = initial_state()
    still = np.array([1e-4, 1e-4, 0.0])
    moving = np.array([0.1, 0.05, -0.05])
    q = np.zeros(4)
    e = estimator(10)
    costs = {
        # A call whose Rust side is a length check and a copy of 4 numbers: the binding's
        # own cost for one numpy argument (conversion, lock, error check, return).
        "call": per_call(lambda: e.set_configuration(q), 20 * periods),
        "getter": per_call(lambda: e.time, 20 * periods),
        "state": per_call(lambda: e.state, 20 * periods),
        # Prediction alone, under inputs so small that the points stay in view.
        "predict": per_call(lambda: e.predict(still, PERIOD), periods),
    }

    def period():
        # One period: predict, re-anchor to the image (back to the start, so the run does
        # not drift out of view), read the state.
        e.predict(moving, PERIOD)
        e.measure(image)
        return e.state

    e = estimator(10)
    costs["period"] = per_call(period, periods)
    listed = [0.1, 0.05, -0.05]
    costs["period_list"] = per_call(lambda: e.predict(listed, PERIOD) or e.measure(image) or e.state, periods)
    # The same points written in numpy (examples/numpy_feature.py): 40 Python rate calls a
    # period (RK4's 4 stages times N = 10).
    from numpy_feature import NumpyPoints

    p = vislink.Estimator.with_feature(
        NumpyPoints(POINTS), "superscout", "rk4", substeps=10, dx=0.1, cx=0.05, cy=0.02, height=0.5
    )
    p.initialize(0.0, initial_state(), [0.0, 0.0, 0.0, 0.0])
    costs["python_feature"] = per_call(lambda: p.predict(still, PERIOD), periods // 10)
    return costs


def write_log(path, rows):
    """A Super-Scout log of 10 points: an image (with depths) in blocks of 20 rows, lost
    in the next 20."""
    state = initial_state()
    names = [f"{a}{i}" for i in range(1, POINTS + 1) for a in "XYZ"]
    seen = ",".join(repr(float(v)) for v in state)
    lost = "," * (3 * POINTS - 1)
    with open(path, "w") as f:
        f.write("t,v,omega,varpi,pan," + ",".join(names) + "\n")
        for k in range(rows):
            cells = seen if (k // 20) % 2 == 0 else lost
            f.write(f"{k * PERIOD!r},0.1,0.05,0,0,{cells}\n")


def replay_throughput(rows):
    """Seconds to write the log, to replay it from Python (best of 3), and with the command
    line named by $VISLINK_CLI if set (best of 3, its EST.csv written to a file)."""
    with tempfile.TemporaryDirectory() as d:
        log = pathlib.Path(d) / "log.csv"
        started = time.perf_counter()
        write_log(log, rows)
        written = time.perf_counter() - started
        python = []
        for _ in range(3):
            started = time.perf_counter()
            est = vislink.replay(SETUP, log)
            python.append(time.perf_counter() - started)
        assert len(est["t"]) == rows
        del est
        cli = []
        if os.environ.get("VISLINK_CLI"):
            for _ in range(3):
                started = time.perf_counter()
                subprocess.run(
                    [os.environ["VISLINK_CLI"], "replay", "--setup", SETUP, "--log", log,
                     "--out", pathlib.Path(d) / "est.csv"],
                    check=True, capture_output=True,
                )
                cli.append(time.perf_counter() - started)
        return written, min(python), min(cli) if cli else None, log.stat().st_size


def main(argv):
    rows = int(argv[1]) if len(argv) > 1 else 200_000
    c = period_costs()
    us = 1e6
    print("10 points, RK4, N = 10 sub-steps (superscout, varying twist), from Python:")
    print(f"  a call with one numpy argument (set_configuration): {c['call'] * us:6.3f} us")
    print(f"  a getter (e.time):                                  {c['getter'] * us:6.3f} us")
    print(f"  reading e.state (a new array):                      {c['state'] * us:6.3f} us")
    print(f"  predict alone:                                      {c['predict'] * us:6.3f} us")
    print(f"  a period (predict, measure, state):                 {c['period'] * us:6.3f} us")
    print(f"  the same, inputs as a list:                         {c['period_list'] * us:6.3f} us")
    print(f"  predict with the points written in numpy:           {c['python_feature'] * us:6.3f} us")
    python_side = 2 * c["call"] + c["state"]
    print(f"  Python side of a period (2 calls + state read):     {python_side * us:6.3f} us")
    written, python, cli, size = replay_throughput(rows)
    print(f"replay of {rows} rows x 10 points ({size / 1e6:.0f} MB, written in {written:.1f} s):")
    print(f"  vislink.replay: {python:.3f} s, {rows / python:,.0f} rows/s")
    if cli is not None:
        print(f"  command line:   {cli:.3f} s, {rows / cli:,.0f} rows/s")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
