"""Measures the binding's costs: the Python call overhead per control period of the live
estimator (10 points, RK4) and the replay throughput of a large log generated on the fly.

    python3 python/examples/benchmark.py [ROWS]      # default 200000 rows

The Rust share of a period is taken from the same estimator: a period of N = 10 sub-steps
costs `overhead + 10 s` and one of N = 1 costs `overhead + s`, so the difference gives the
sub-step's cost `s` and what is left is the Python side (argument conversion, the call, the
lock, the error check). Numbers are medians of several repetitions.
"""

import pathlib
import statistics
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


def period_costs(periods=2000):
    inputs = np.array([0.1, 0.05, -0.05])
    image = initial_state()
    results = {}
    for substeps in (1, 10):
        e = estimator(substeps)

        def step():
            # One period: predict, re-anchor to the image (back to the start, so the run
            # does not drift out of view), read the state.
            e.predict(inputs, PERIOD)
            e.measure(image)
            return e.state

        results[substeps] = {
            "predict": per_call(lambda: e.predict(inputs, PERIOD) or e.measure(image), periods),
            "period": per_call(step, periods),
        }
    e = estimator(10)
    results["getter"] = per_call(lambda: e.time, 20 * periods)
    results["state"] = per_call(lambda: e.state, 20 * periods)
    results["measure"] = per_call(lambda: e.measure(image), periods)
    listed = [0.1, 0.05, -0.05]
    results["predict_list"] = per_call(lambda: e.predict(listed, PERIOD) or e.measure(image), periods)
    return results


def write_log(path, rows):
    """A Super-Scout log of 10 points: images in blocks of 20 rows, lost in the next 20."""
    state = initial_state()
    names = [f"{a}{i}" for i in range(1, POINTS + 1) for a in "XYZ"]
    seen = ",".join(repr(float(v)) if k % 3 != 2 or k < 3 * POINTS else "" for k, v in enumerate(state))
    seen = ",".join(repr(float(v)) if k % 3 != 2 else "" for k, v in enumerate(state))
    lost = "," * (3 * POINTS - 1)
    first = ",".join(repr(float(v)) for v in state)
    with open(path, "w") as f:
        f.write("t,v,omega,varpi,pan," + ",".join(names) + "\n")
        for k in range(rows):
            cells = first if k == 0 else (seen if (k // 20) % 2 == 0 else lost)
            f.write(f"{k * PERIOD!r},0.1,0.05,0,0,{cells}\n")


def replay_throughput(rows):
    with tempfile.TemporaryDirectory() as d:
        log = pathlib.Path(d) / "log.csv"
        started = time.perf_counter()
        write_log(log, rows)
        written = time.perf_counter() - started
        samples = []
        for _ in range(3):
            started = time.perf_counter()
            est = vislink.replay(SETUP, log)
            samples.append(time.perf_counter() - started)
        assert len(est["t"]) == rows
        return written, min(samples), log.stat().st_size if log.exists() else 0


def main(argv):
    rows = int(argv[1]) if len(argv) > 1 else 200_000
    c = period_costs()
    substep = (c[10]["predict"] - c[1]["predict"]) / 9.0
    rust = 10.0 * substep
    us = 1e6
    print(f"10 points, RK4, N = 10 sub-steps (superscout, varying twist):")
    print(f"  predict + measure from Python:        {c[10]['predict'] * us:7.2f} us/period")
    print(f"  period with state read:               {c[10]['period'] * us:7.2f} us/period")
    print(f"  of which Rust (10 sub-steps):         {rust * us:7.2f} us")
    print(f"  Python side of predict + measure:     {(c[10]['predict'] - rust) * us:7.2f} us")
    print(f"  Python side of a whole period:        {(c[10]['period'] - rust) * us:7.2f} us")
    print(f"  an empty getter (e.time):             {c['getter'] * us:7.3f} us")
    print(f"  reading e.state (new array):          {c['state'] * us:7.3f} us")
    print(f"  measure alone:                        {c['measure'] * us:7.3f} us")
    print(f"  predict + measure, inputs as a list:  {c['predict_list'] * us:7.2f} us")
    written, seconds, _ = replay_throughput(rows)
    print(f"replay of {rows} rows x 10 points: {seconds:.3f} s, {rows / seconds:,.0f} rows/s "
          f"(log written in {written:.2f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
