"""The cost of a feature written in Python against the built-in one: `predict` of 100 image
points on the Super-Scout, RK4 with N = 10 sub-steps (40 evaluations of the rate a period,
each one Python call for the whole feature), median of several runs.

    python3 python/examples/feature_benchmark.py [POINTS]     # default 100
"""

import sys
import time

import numpy as np

import vislink
from numpy_feature import NumpyPoints

ROBOT = dict(dx=0.1, cx=0.05, cy=0.02, height=0.5)


def state(n):
    """n points on an ellipse 5 to 6 m ahead."""
    angles = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    s = np.empty(3 * n)
    s[0::3] = 120.0 * np.cos(angles)
    s[1::3] = 40.0 * np.sin(angles) - 30.0
    s[2::3] = 5.5 + 0.4 * np.sin(angles)
    return s


def per_predict(e, periods, repeats=7):
    """Seconds per `predict`, the least over `repeats` runs of `periods` calls (restarted)."""
    samples = []
    inputs = np.array([0.05, 0.01, 0.0])
    for _ in range(repeats):
        e.initialize(0.0, state(e.points), [0.0, 0.0, 0.0, 0.0])
        started = time.perf_counter()
        for _ in range(periods):
            e.predict(inputs, 0.01)
        samples.append((time.perf_counter() - started) / periods)
    # The least of the runs: the machine is shared, and a run preempted by another process
    # says nothing about the cost.
    return min(samples)


class Still(NumpyPoints):
    """The points with a rate computed by no numpy work (all zeros, a prepared array): what
    is left of a period is the binding's own cost (arrays made, the call, the result read)."""

    def __init__(self, n):
        super().__init__(n)
        self.zeros = np.zeros(3 * n)

    def rate(self, state, twist):
        return self.zeros


def per_call(f, calls):
    """Seconds per call of `f()` over `calls` calls."""
    started = time.perf_counter()
    for _ in range(calls):
        f()
    return (time.perf_counter() - started) / calls


def main():
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 100
    built_in = vislink.Estimator.from_names("superscout", n, "rk4", 800.0, substeps=10, **ROBOT)
    python = vislink.Estimator.with_feature(NumpyPoints(n), "superscout", "rk4", substeps=10, **ROBOT)
    still = vislink.Estimator.with_feature(Still(n), "superscout", "rk4", substeps=10, **ROBOT)
    rust = per_predict(built_in, 2000)
    numpy = per_predict(python, 100)
    binding = per_predict(still, 500)
    one = NumpyPoints(n)
    s, twist = state(n), np.array([0.05, 0.0, 0.0, 0.0, 0.0, 0.01])
    rate = min(per_call(lambda: one.rate(s, twist), 200) for _ in range(5))
    print(f"{n} points, RK4, N = 10 (40 rates a period):")
    print(f"  built-in predict            {rust * 1e6:9.1f} us")
    print(f"  numpy feature predict       {numpy * 1e6:9.1f} us  ({numpy / rust:.1f}x the built-in)")
    print(f"  the binding alone (40 calls) {binding * 1e6:8.1f} us  ({binding / rust:.1f}x)")
    print(f"  one numpy rate in Python    {rate * 1e6:9.1f} us  (x 40 = {40 * rate * 1e6:.0f} us)")


if __name__ == "__main__":
    main()
