"""The live classes under attack: no deadlock when shared between threads, a refused image
changes nothing, a Filter usable from any thread, no read before the start, and bad shapes
and dtypes refused with messages that name them."""

import math
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

import vislink
from conftest import EXAMPLE

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
from numpy_feature import NumpyPoints  # noqa: E402

SETUP = EXAMPLE / "setup.toml"
ROBOT = dict(dx=0.1, cx=0.05, cy=0.02, height=0.5)


def points(n):
    """n points 3 to 4 m ahead, well inside the image: (ids, xy (n, 2), z (n,))."""
    ids = [f"p{i}" for i in range(n)]
    xy = np.array([[10.0 * (i % 20) - 100, 5.0 * (i // 20) - 50] for i in range(n)])
    return ids, xy, 3.0 + 0.01 * np.arange(n)


def hammer(work, read, seconds_of_reads=4000):
    """Runs `work` in a thread while this one calls `read` until it ends; the thread's
    exception, if any, is raised here."""
    failures = []

    def run():
        try:
            work()
        except BaseException as e:  # noqa: BLE001 - reraised in the main thread
            failures.append(e)

    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-5)
    try:
        thread = threading.Thread(target=run)
        thread.start()
        reads = 0
        while thread.is_alive():
            read()
            reads += 1
        thread.join()
    finally:
        sys.setswitchinterval(old)
    if failures:
        raise failures[0]
    return reads


@pytest.mark.timeout(120)
def test_a_stream_estimator_shared_by_two_threads_does_not_deadlock():
    s = vislink.StreamEstimator(SETUP)
    s.start(0.0, [0.0, 0.0, 0.0, 0.0])
    ids, xy, z = points(200)

    def work():
        for k in range(40):
            t = 0.01 * (k + 1)
            s.input(t - 0.005, [0.01, 0.0, 0.0])
            s.image(t, ids, xy, z if k == 0 else None)

    reads = hammer(work, lambda: s.time)
    assert reads > 0 and s.time == pytest.approx(0.4)
    assert s.counters["images"] == 40


@pytest.mark.timeout(120)
def test_an_estimator_over_a_python_feature_shared_by_two_threads_does_not_deadlock():
    e = vislink.Estimator.with_feature(NumpyPoints(20), "superscout", "rk4", **ROBOT)
    _, xy, z = points(20)
    state = np.column_stack([xy, z]).ravel()
    e.initialize(0.0, state, [0.0, 0.0, 0.0, 0.0])

    def work():
        for _ in range(60):
            e.predict([0.05, 0.01, 0.0], 0.01)

    reads = hammer(work, lambda: e.time)
    assert reads > 0 and e.time == pytest.approx(0.6)


@pytest.mark.timeout(120)
def test_a_filter_works_from_another_thread():
    f = vislink.Filter(SETUP, 1, scheme="rk4")
    results = []

    def work():
        f.initialize(0.0, [10.0, 5.0, 3.0], [0.0, 0.0, 0.0, 0.0])
        f.predict([0.1, 0.0, 0.0], 0.1)
        results.append(f.state)

    thread = threading.Thread(target=work)
    thread.start()
    thread.join()
    g = vislink.Filter(SETUP, 1, scheme="rk4")
    g.initialize(0.0, [10.0, 5.0, 3.0], [0.0, 0.0, 0.0, 0.0])
    g.predict([0.1, 0.0, 0.0], 0.1)
    assert np.array_equal(results[0], g.state)
    # And back in this thread: the object is shared, not tied to its creator.
    assert np.array_equal(f.state, g.state)


def test_a_refused_image_changes_nothing(tmp_path):
    # The filter refuses a depth given for a live track, after it has integrated to the image.
    setup = tmp_path / "setup.toml"
    setup.write_text(SETUP.read_text() + "\n[noise]\nfeatures_px = 1.0\n")
    s = vislink.StreamEstimator(setup, scheme="ekf")
    s.start(0.0, [0.0, 0.0, 0.0, 0.0])
    s.image(0.0, ["a"], [10.0, 5.0], [3.0])
    s.input(0.0, [0.2, 0.05, 0.0])
    s.input(0.2, [0.2, 0.05, 0.0])
    before = (s.time, s.state.copy(), s.counters, s.configuration.copy())
    with pytest.raises(vislink.VislinkError, match="does not"):
        s.image(0.3, ["a"], [[11.0, 5.0]], [3.0])
    after = (s.time, s.state, s.counters, s.configuration)
    assert after[0] == before[0] and after[2] == before[2]
    assert np.array_equal(after[1], before[1]) and np.array_equal(after[3], before[3])
    # An input before the refused image's time is still taken.
    s.input(0.25, [0.2, 0.05, 0.0])


@pytest.mark.parametrize("name", ["state", "sigma", "covariance", "configuration", "time"])
def test_the_filter_refuses_reads_before_initialize(name):
    f = vislink.Filter(SETUP, 2, scheme="rk4")
    with pytest.raises(vislink.NotInitializedError, match="initialize"):
        getattr(f, name)
    assert issubclass(vislink.NotInitializedError, RuntimeError)
    assert issubclass(vislink.NotInitializedError, vislink.VislinkError)


@pytest.mark.parametrize("name", ["state", "configuration", "time"])
def test_the_estimator_refuses_reads_before_initialize(name):
    e = vislink.Estimator(SETUP, 2)
    with pytest.raises(RuntimeError, match="initialize"):
        getattr(e, name)
    with pytest.raises(vislink.NotInitializedError):
        e.predict([0.1, 0.0, 0.0], 0.1)


@pytest.mark.parametrize("name", ["state", "time", "configuration"])
def test_the_stream_estimator_refuses_reads_before_start(name):
    s = vislink.StreamEstimator(SETUP)
    with pytest.raises(vislink.NotInitializedError, match="start"):
        getattr(s, name)


def test_complex_arrays_are_refused_not_truncated():
    e = vislink.Estimator(SETUP, 1)
    with pytest.raises(ValueError, match=r"`state` must hold real numbers.*complex128"):
        e.initialize(0.0, np.array([10.0, 5.0, 3.0 + 1j]))
    s = vislink.StreamEstimator(SETUP)
    s.start(0.0)
    with pytest.raises(ValueError, match=r"`xy` .*complex128 \(shape \(1, 2\)\)"):
        s.image(0.0, ["a"], np.array([[1.0 + 2j, 3.0]]), [2.0])
    with pytest.raises(ValueError, match=r"`inputs` .*dtype <U"):
        s.input(0.0, ["fast", "left", "up"])


def test_wrong_shapes_are_named():
    e = vislink.Estimator(SETUP, 2)
    with pytest.raises(ValueError, match=r"`state` must have shape \(6,\), got shape \(2, 3\)"):
        e.initialize(0.0, np.zeros((2, 3)))
    s = vislink.StreamEstimator(SETUP)
    s.start(0.0)
    with pytest.raises(ValueError, match=r"`xy` must have shape \(n, 2\).*got shape \(3,\)"):
        s.image(0.0, ["a"], [1.0, 2.0, 3.0], [2.0])
    with pytest.raises(ValueError, match=r"`ids` has 2 label\(s\) and `xy` 3 point\(s\)"):
        s.image(0.0, ["a", "b"], np.zeros((3, 2)), [2.0, 2.0])
    with pytest.raises(ValueError, match=r"`z` must have shape \(2,\)"):
        s.image(0.0, ["a", "b"], np.zeros((2, 2)), [2.0])


def test_every_refusal_is_a_value_error_or_a_runtime_error():
    s = vislink.StreamEstimator(SETUP)
    s.start(0.0)
    with pytest.raises(ValueError):
        s.input(-1.0, [0.0, 0.0, 0.0])
    with pytest.raises(RuntimeError):
        vislink.Filter(SETUP, 1).time
    assert math.isfinite(s.time)
