"""The cost of a feature written in Python against the built-in one: `predict` of image points
on the Super-Scout, N = 10 sub-steps, for each scheme and number of points asked.

    python3 python/examples/feature_benchmark.py [POINTS ...] [--schemes rk4 abm4] [--profile]

Times are CPU time of the calling thread (`time.thread_time`), the least of several runs: on a
shared machine the wall time counts the other processes' turns, the CPU time much less so.
Every row integrates the same points with the same scheme and sub-steps, so each makes the
same number of evaluations of the rate; the Python calls per `predict` are counted.

- built-in: the Rust `points` feature.
- numpy feature: `NumpyPoints` (numpy_feature.py), one `rate` call per stage.
- interaction only: the same feature without `rate`: one `interaction` call per stage, and
  the binding forms the rate `L v`.
- empty callback: a `rate` returning a prepared array, no numpy work: the binding's own cost
  (the call, the arrays handed over, the result read).
- `--profile` prints cProfile's table of the Python side of the numpy feature's predicts.
"""

import argparse
import cProfile
import pstats
import time
from types import SimpleNamespace

import numpy as np

import vislink
from numpy_feature import NumpyPoints

ROBOT = dict(dx=0.1, cx=0.05, cy=0.02, height=0.5)
SUBSTEPS = 10
INPUTS = np.array([0.05, 0.01, 0.0])


def state(n):
    """n points on an ellipse 5 to 6 m ahead."""
    angles = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    s = np.empty(3 * n)
    s[0::3] = 120.0 * np.cos(angles)
    s[1::3] = 40.0 * np.sin(angles) - 30.0
    s[2::3] = 5.5 + 0.4 * np.sin(angles)
    return s


def per_predict(e, periods, repeats=7):
    """(CPU, wall) seconds per `predict`, each the least over `repeats` runs of `periods`
    calls (restarted from the same state)."""
    cpu, wall = [], []
    for _ in range(repeats):
        e.initialize(0.0, state(e.points), [0.0, 0.0, 0.0, 0.0])
        c, w = time.thread_time(), time.perf_counter()
        for _ in range(periods):
            e.predict(INPUTS, 0.01)
        cpu.append((time.thread_time() - c) / periods)
        wall.append((time.perf_counter() - w) / periods)
    return min(cpu), min(wall)


def like(points, **methods):
    """A feature with the description (`dim`, `hidden`, `names`) of `points` and only the
    methods given."""
    return SimpleNamespace(dim=points.dim, hidden=points.hidden, names=points.names, **methods)


def interaction_only(n):
    """The points without `rate`: the binding forms `L v` from `interaction`."""
    points = NumpyPoints(n)
    return like(points, interaction=points.interaction, check_state=points.check_state)


def empty_callback(n):
    """The points with a rate computed by no numpy work (a prepared array of zeros) and no
    state check: what is left of a period is the binding's own cost."""
    points, zeros = NumpyPoints(n), np.zeros(3 * n)
    return like(points, interaction=points.interaction, rate=lambda state, twist: zeros)


class Counting:
    """Wraps a feature and counts the calls of each method."""

    def __init__(self, feature):
        self.inner, self.calls = feature, {}
        for attr in ("dim", "hidden", "names"):
            setattr(self, attr, getattr(feature, attr))
        for method in ("rate", "interaction", "check_state"):
            if callable(getattr(feature, method, None)):
                setattr(self, method, self.counted(method))

    def counted(self, method):
        inner = getattr(self.inner, method)

        def call(*args):
            self.calls[method] = self.calls.get(method, 0) + 1
            return inner(*args)

        return call


def estimator(feature, scheme):
    return vislink.Estimator.with_feature(feature, "superscout", scheme, substeps=SUBSTEPS, **ROBOT)


def calls_per_predict(feature, scheme, n):
    counting = Counting(feature)
    e = estimator(counting, scheme)
    e.initialize(0.0, state(n), [0.0, 0.0, 0.0, 0.0])
    counting.calls.clear()
    e.predict(INPUTS, 0.01)
    return dict(counting.calls)


def table(scheme, n):
    periods = max(20, 20000 // (n + 50))
    built_in = vislink.Estimator.from_names("superscout", n, scheme, 800.0, substeps=SUBSTEPS, **ROBOT)
    rust, rust_wall = per_predict(built_in, 20 * periods)
    print(f"{n} points, {scheme}, N = {SUBSTEPS}: CPU us per predict (wall), ratio to the built-in")
    print(f"  {'built-in':30s} {rust * 1e6:9.1f} ({rust_wall * 1e6:.1f})")
    rows = [
        ("numpy feature", NumpyPoints(n)),
        ("interaction only", interaction_only(n)),
        ("empty callback", empty_callback(n)),
    ]
    stages = None
    for label, feature in rows:
        try:
            e = estimator(feature, scheme)
        except vislink.VislinkError as refused:
            print(f"  {label:30s} refused: {refused}")
            continue
        cpu, wall = per_predict(e, periods)
        calls = calls_per_predict(feature, scheme, n)
        stages = stages or calls.get("rate")
        listed = ", ".join(f"{count} {method}" for method, count in sorted(calls.items()))
        print(f"  {label:30s} {cpu * 1e6:9.1f} ({wall * 1e6:.1f})  {cpu / rust:6.1f}x   [{listed}]")
    floor(n, rust, stages)


def per_call(f, calls=200, repeats=7):
    """CPU seconds per call of `f()`, the least over `repeats` runs of `calls` calls."""
    best = float("inf")
    for _ in range(repeats):
        started = time.thread_time()
        for _ in range(calls):
            f()
        best = min(best, (time.thread_time() - started) / calls)
    return best


def floor(n, rust, stages):
    """The numpy feature's own cost outside any binding: `stages` calls of its `rate` from
    Python, and one numpy operation on a column of n values."""
    points, s = NumpyPoints(n), state(n)
    twist = np.array([0.05, 0.0, 0.0, 0.0, 0.0, 0.01])
    rate = per_call(lambda: points.rate(s, twist))
    x = s[0::3]
    op = per_call(lambda: x * x, calls=2000)
    print(f"  {'rate alone, from Python':30s} {rate * 1e6:9.1f} x {stages} = {rate * stages * 1e6:.0f}"
          f"  {rate * stages / rust:6.1f}x   [one numpy operation on {n} values: {op * 1e6:.2f} us]")


def profile(scheme, n):
    e = estimator(NumpyPoints(n), scheme)
    e.initialize(0.0, state(n), [0.0, 0.0, 0.0, 0.0])
    profiler = cProfile.Profile(time.thread_time)
    profiler.enable()
    for _ in range(200):
        e.predict(INPUTS, 0.01)
    profiler.disable()
    pstats.Stats(profiler).sort_stats("tottime").print_stats(8)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("points", nargs="*", type=int, default=[100])
    parser.add_argument("--schemes", nargs="+", default=["rk4"])
    parser.add_argument("--profile", action="store_true")
    args = parser.parse_args()
    for scheme in args.schemes:
        for n in args.points:
            table(scheme, n)
            if args.profile:
                profile(scheme, n)


if __name__ == "__main__":
    main()
