"""A feature implemented in Python (numpy) is integrated like a built-in one: the same
points written in numpy follow the built-in `points` feature through a blackout; its
errors reach the caller as VislinkError with the Python message."""

import sys
from pathlib import Path

import numpy as np
import pytest

import vislink

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
from numpy_feature import NumpyPoints, NumpySuperScout  # noqa: E402

F = 800.0
ROBOT = dict(dx=0.1, cx=0.05, cy=0.02, height=0.5)


def test_a_numpy_feature_follows_the_built_in_points():
    n = 4
    state = np.array([[40.0 * i - 60, 25.0 - 10 * i, 3.0 + 0.5 * i] for i in range(n)]).ravel()
    built_in = vislink.Estimator.from_names("superscout", n, "rk4", F, substeps=10, **ROBOT)
    python = vislink.Estimator.with_feature(NumpyPoints(n), "superscout", "rk4", substeps=10, **ROBOT)
    assert python.dim == 3 * n
    for e in (built_in, python):
        e.initialize(0.0, state, [0.0, 0.0, 0.0, 0.1])
    for k in range(20):
        inputs = [0.4, 0.1 * np.sin(k), -0.05]
        built_in.predict(inputs, 0.05)
        python.predict(inputs, 0.05)
    a, b = built_in.state, python.state
    # The same equations in another order of operations: equal to rounding.
    np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-9)
    assert not np.array_equal(a, state)
    # An image re-anchors the measured components (X, Y), not the hidden depths.
    image = a.copy()
    image[0] += 1.0
    image[2] = np.nan
    python.measure(image)
    assert python.state[0] == image[0]


class InteractionOnly:
    """The numpy points without `rate`: the binding forms the rate `L v`."""

    def __init__(self, n):
        self.points = NumpyPoints(n)
        self.dim, self.hidden = self.points.dim, self.points.hidden

    def interaction(self, state):
        return self.points.interaction(state)


def test_a_feature_with_interaction_only_follows_the_built_in_points():
    n = 3
    state = np.array([[40.0 * i - 60, 25.0 - 10 * i, 3.0 + 0.5 * i] for i in range(n)]).ravel()
    built_in = vislink.Estimator.from_names("superscout", n, "rk4", F, substeps=10, **ROBOT)
    python = vislink.Estimator.with_feature(InteractionOnly(n), "superscout", "rk4", substeps=10, **ROBOT)
    for e in (built_in, python):
        e.initialize(0.0, state, [0.0, 0.0, 0.0, 0.1])
        for k in range(20):
            e.predict([0.4, 0.1 * np.sin(k), -0.05], 0.05)
    np.testing.assert_allclose(python.state, built_in.state, rtol=1e-12, atol=1e-9)
    assert vislink.check_feature(InteractionOnly(n), state)["rate"] == 0.0


class Keeping(NumpyPoints):
    """Keeps the arrays it is handed (and a view of one) with a copy of their values."""

    def __init__(self, n):
        super().__init__(n)
        self.kept = []

    def rate(self, state, twist):
        if len(self.kept) < 6:
            self.kept.append((state, state.copy(), twist, twist.copy(), state[2::3], state[2::3].copy()))
        return super().rate(state, twist)


def test_arrays_a_callback_keeps_are_never_written_over():
    keeping, plain = Keeping(2), NumpyPoints(2)
    finals = []
    for feature in (keeping, plain):
        e = vislink.Estimator.with_feature(feature, "superscout", "rk4", **ROBOT)
        e.initialize(0.0, [-60.0, 25.0, 3.0, 40.0, 15.0, 3.5], [0.0, 0.0, 0.0, 0.0])
        for _ in range(3):
            e.predict([0.4, 0.1, -0.05], 0.05)
        finals.append(e.state)
    assert len(keeping.kept) == 6
    for state, state_then, twist, twist_then, depths, depths_then in keeping.kept:
        assert np.array_equal(state, state_then) and np.array_equal(twist, twist_then)
        assert np.array_equal(depths, depths_then)
    # Six distinct stage states were kept, each in its own array.
    assert len({s.tobytes() for s, *_ in keeping.kept}) == 6
    assert len({id(s) for s, *_ in keeping.kept}) == 6
    # Keeping the arrays changes nothing in the integration.
    assert np.array_equal(finals[0], finals[1])


class Returning(NumpyPoints):
    """A rate returned as another type or shape than a 1-D float64 array."""

    def __init__(self, n, how):
        super().__init__(n)
        self.how = how

    def rate(self, state, twist):
        return self.how(super().rate(state, twist))


def test_a_rate_of_another_type_is_read_and_a_wrong_shape_refused():
    state = [-60.0, 25.0, 3.0, 40.0, 15.0, 3.5]
    finals = []
    for how in (lambda r: r, list, lambda r: r.astype(np.float32).astype(np.float64), lambda r: r[::-1][::-1]):
        e = vislink.Estimator.with_feature(Returning(2, how), "superscout", "rk4", **ROBOT)
        e.initialize(0.0, state, [0.0, 0.0, 0.0, 0.0])
        e.predict([0.4, 0.1, -0.05], 0.05)
        finals.append(e.state)
    assert np.array_equal(finals[0], finals[1]) and np.array_equal(finals[0], finals[3])
    np.testing.assert_allclose(finals[2], finals[0], rtol=1e-6)
    for how, message in ((lambda r: r.reshape(-1, 3), r"returned shape \[2, 3\], \(6,\) expected"),
                         (lambda r: r[:4], "returned 4 values for 6 components")):
        e = vislink.Estimator.with_feature(Returning(2, how), "superscout", "rk4", **ROBOT)
        e.initialize(0.0, state, [0.0, 0.0, 0.0, 0.0])
        with pytest.raises(vislink.VislinkError, match=message):
            e.predict([0.4, 0.1, -0.05], 0.05)


class Failing(NumpyPoints):
    def rate(self, state, twist):
        raise RuntimeError("the tracker model diverged")


def test_a_python_error_reaches_the_caller():
    e = vislink.Estimator.with_feature(Failing(1), "superscout", "rk4", **ROBOT)
    e.initialize(0.0, [10.0, 5.0, 2.0], [0.0, 0.0, 0.0, 0.0])
    with pytest.raises(vislink.VislinkError, match="the tracker model diverged"):
        e.predict([0.3, 0.0, 0.0], 0.05)
    assert e.status["health"] == "invalid"


def test_a_state_outside_the_python_domain_is_refused():
    e = vislink.Estimator.with_feature(NumpyPoints(1), "superscout", "rk4", **ROBOT)
    with pytest.raises(vislink.VislinkError, match="behind the camera"):
        e.initialize(0.0, [10.0, 5.0, -2.0], [0.0, 0.0, 0.0, 0.0])


def test_an_object_that_is_not_a_feature_is_refused():
    class NoInteraction:
        dim = 3

        def rate(self, state, twist):
            return state

    with pytest.raises(vislink.VislinkError, match="no method `interaction`"):
        vislink.Estimator.with_feature(NoInteraction(), "superscout", "rk4", **ROBOT)
    with pytest.raises(vislink.VislinkError, match="integer `dim`"):
        vislink.Estimator.with_feature(object(), "superscout", "rk4", **ROBOT)


def test_a_numpy_robot_follows_the_built_in_superscout():
    n = 3
    state = np.array([[30.0 * i - 40, 20.0 - 5 * i, 2.5 + 0.4 * i] for i in range(n)]).ravel()
    built_in = vislink.Estimator.with_feature(NumpyPoints(n), "superscout", "rk4", dx=0.1, cx=0.05, cy=0.02)
    python = vislink.Estimator.with_feature(NumpyPoints(n), NumpySuperScout(0.1, 0.05, 0.02), "rk4")
    for e in (built_in, python):
        e.initialize(0.0, state, [0.0, 0.0, 0.0, 0.2])
    for k in range(20):
        inputs = [0.3, 0.2 * np.cos(k), 0.1]
        built_in.predict(inputs, 0.05)
        python.predict(inputs, 0.05)
    np.testing.assert_allclose(python.state, built_in.state, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(python.configuration, built_in.configuration, rtol=1e-12, atol=1e-12)


def test_a_python_robot_is_checked():
    class NoAdvance:
        inputs = ["v"]
        configuration = ["s"]

        def jacobian(self, q):
            return np.zeros((6, 1))

    with pytest.raises(vislink.VislinkError, match="no method `advance`"):
        vislink.Estimator.with_feature(NumpyPoints(1), NoAdvance(), "rk4")
    with pytest.raises(vislink.VislinkError, match="no robot parameters"):
        vislink.Estimator.with_feature(NumpyPoints(1), NumpySuperScout(0.1, 0, 0), "rk4", dx=0.2)

    class WrongJacobian(NumpySuperScout):
        def jacobian(self, q):
            return np.zeros((6, 2))

    e = vislink.Estimator.with_feature(NumpyPoints(1), WrongJacobian(0.1, 0.0, 0.0), "rk4")
    e.initialize(0.0, [10.0, 5.0, 2.0], [0.0, 0.0, 0.0, 0.0])
    with pytest.raises(vislink.VislinkError, match="returned 12 values, 18 expected"):
        e.predict([0.3, 0.0, 0.0], 0.05)


def test_the_benchmark_counts_one_python_call_per_stage():
    """RK4 with N = 10 evaluates the rate 4 N times a period: one Python call each, whether
    the feature gives `rate` or only `interaction`, and one state check at the period's end."""
    import feature_benchmark as bench

    assert bench.calls_per_predict(NumpyPoints(3), "rk4", 3) == {"rate": 40, "check_state": 1}
    assert bench.calls_per_predict(bench.interaction_only(3), "rk4", 3) == {
        "interaction": 40,
        "check_state": 1,
    }
    assert bench.calls_per_predict(bench.empty_callback(3), "rk4", 3) == {"rate": 40}
