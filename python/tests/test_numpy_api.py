"""What a numpy user expects: shapes as numpy gives them, batch calls, warnings through
`warnings.warn`, chained exceptions, per-point masks, timestamps checked, errors in the
arguments' terms, and Python features on par with the built-in ones (exact, held-twist, the
filter, check_feature)."""

import sys
import traceback
import warnings
from pathlib import Path

import numpy as np
import pytest

import vislink
from conftest import EXAMPLE, read_csv

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
from numpy_feature import NumpyPoints  # noqa: E402

SETUP = EXAMPLE / "setup.toml"
ROBOT = dict(dx=0.1, cx=0.05, cy=0.02, height=0.5)
STATE = np.array([-60.0, 25.0, 3.0, 40.0, 15.0, 3.5, 5.0, -30.0, 4.0])


def test_a_single_point_is_shape_2_and_an_empty_image_is_a_list():
    s = vislink.StreamEstimator(SETUP)
    s.start(0.0)
    born = s.image(0.0, ["a"], np.array([10.0, 5.0]), [3.0])
    assert born["born"] == 1 and s.state.shape == (1, 3)
    assert s.image(0.0, "b", [20.0, 5.0], 3.0)["born"] == 1
    s.input(0.0, [0.1, 0.0, 0.0])
    report = s.image(0.1, [], [])
    assert report["born"] == 0 and s.time == 0.1 and s.state.shape == (2, 3)


def test_predict_many_is_predict_in_a_loop():
    inputs = np.array([[0.4, 0.1 * np.sin(k), -0.05] for k in range(25)])
    periods = np.full(25, 0.04)
    one, many = (vislink.Estimator(SETUP, 3) for _ in range(2))
    for e in (one, many):
        e.initialize(0.0, STATE, [0.0, 0.0, 0.0, 0.1])
    states = many.predict_many(inputs, periods)
    assert states.shape == (25, 9)
    for k, row in enumerate(inputs):
        one.predict(row, periods[k])
        assert np.array_equal(states[k], one.state), k
    assert many.time == one.time
    # One duration for every row, and one row as (m,).
    again = vislink.Estimator(SETUP, 3)
    again.initialize(0.0, STATE, [0.0, 0.0, 0.0, 0.1])
    assert np.array_equal(again.predict_many(inputs, 0.04)[-1], one.state)
    assert again.predict_many(inputs[0], 0.04).shape == (1, 9)
    with pytest.raises(ValueError, match=r"`periods` must be one duration or 25"):
        again.predict_many(inputs, [0.1, 0.2])


def test_stream_inputs_in_one_call_are_input_in_a_loop():
    table = np.array([[0.05 * k, 0.3, 0.1, 0.0] for k in range(10)])
    one, many = vislink.StreamEstimator(SETUP), vislink.StreamEstimator(SETUP)
    for s in (one, many):
        s.start(0.0)
        s.image(0.0, ["a", "b"], [[10.0, 5.0], [-40.0, 20.0]], [3.0, 4.0])
    many.inputs(table)
    for row in table:
        one.input(row[0], row[1:])
    for s in (one, many):
        s.advance(0.5)
    assert np.array_equal(one.state, many.state)
    with pytest.raises(ValueError, match=r"`table` must have shape \(k, 4\)"):
        many.inputs(np.zeros((2, 3)))


def test_timestamps_before_the_start_or_not_finite_are_refused():
    s = vislink.StreamEstimator(SETUP)
    s.start(1.0)
    with pytest.raises(ValueError, match=r"before the start t0 = 1 s"):
        s.image(0.5, ["a"], [10.0, 5.0], [3.0])
    with pytest.raises(ValueError, match="not a finite time"):
        s.image(float("nan"), ["a"], [10.0, 5.0], [3.0])
    with pytest.raises(ValueError, match="not a finite time"):
        s.input(float("inf"), [0.0, 0.0, 0.0])
    assert s.counters["images"] == 0


def test_an_image_from_the_future_advances_or_is_refused_by_the_policy():
    advancing = vislink.StreamEstimator(SETUP)
    advancing.start(0.0)
    advancing.image(0.5, ["a"], [10.0, 5.0], [3.0])
    assert advancing.time == 0.5
    strict = vislink.StreamEstimator(SETUP, future="refuse")
    strict.start(0.0)
    with pytest.raises(ValueError, match="from the future"):
        strict.image(0.5, ["a"], [10.0, 5.0], [3.0])
    strict.input(0.5, [0.0, 0.0, 0.0])
    assert strict.image(0.5, ["a"], [10.0, 5.0], [3.0])["born"] == 1
    with pytest.raises(ValueError, match="`future`"):
        vislink.StreamEstimator(SETUP, future="later")


class Boom(NumpyPoints):
    def rate(self, state, twist):
        return {}["deep inside"]


def test_a_callback_exception_is_the_cause_with_its_traceback():
    e = vislink.Estimator.with_feature(Boom(1), "superscout", "rk4", **ROBOT)
    e.initialize(0.0, [10.0, 5.0, 2.0], [0.0, 0.0, 0.0, 0.0])
    with pytest.raises(vislink.VislinkError, match="KeyError") as raised:
        e.predict([0.3, 0.0, 0.0], 0.05)
    cause = raised.value.__cause__
    assert isinstance(cause, KeyError) and cause.args == ("deep inside",)
    frames = traceback.extract_tb(cause.__traceback__)
    assert any(frame.name == "rate" for frame in frames), frames


def test_what_the_command_line_warns_about_is_a_vislink_warning(tmp_path):
    setup = tmp_path / "setup.toml"
    setup.write_text(
        '[robot]\nkind = "camera"\n[camera]\nf = 800.0\nprincipal_point = [320.0, 240.0]\n'
        'image_size = [640.0, 480.0]\n[estimator]\nscheme = "rk4"\nsubsteps = 4\n'
    )
    log = tmp_path / "log.csv"
    log.write_text(
        "t,vx,vy,vz,wx,wy,wz,X1,Y1,Z1\n0,0,0,0,0,-0.5,0,300,0,2\n0.5,0,0,0,0,0,0,,,\n"
        "1,0,0,0,0,0,0,,,\n"
    )
    with pytest.warns(vislink.VislinkWarning, match=r"X1 = .* left the image at t = 0.5 s"):
        est = vislink.replay(setup, log)
    assert list(est["out_of_view"]) == [0.0, 1.0, 1.0]
    assert issubclass(vislink.VislinkWarning, UserWarning)
    with warnings.catch_warnings():
        warnings.simplefilter("error", vislink.VislinkWarning)
        with pytest.raises(vislink.VislinkWarning):
            vislink.replay(setup, log)


@pytest.mark.filterwarnings("ignore::vislink.VislinkWarning")
def test_the_per_point_mask_is_the_logs_cells(tmp_path):
    log = EXAMPLE / "log.csv"
    est = vislink.replay(SETUP, log)
    header, rows = read_csv(log)
    mask = est["measured_points"]
    assert mask.dtype == np.bool_ and mask.shape == (len(rows), 6)
    expected = np.array([[row[header.index(f"X{i}")] != "" for i in range(1, 7)] for row in rows])
    assert np.array_equal(mask, expected)
    assert np.array_equal(est["measured"] == 1.0, mask.all(axis=1))
    # A partial image: a row that measures some points, not all.
    partial = tmp_path / "partial.csv"
    text = log.read_text().splitlines()
    cells = text[2].split(",")
    for name in ("X2", "Y2", "Z2"):
        cells[header.index(name)] = ""
    cells[header.index("X1")], cells[header.index("Y1")] = "1.5", "-2.5"
    text[2] = ",".join(cells)
    partial.write_text("\n".join(text) + "\n")
    mask = vislink.replay(SETUP, partial)["measured_points"]
    assert mask[1, 0] and not mask[1, 1]


def test_errors_name_arguments_not_flags_or_hidden_files():
    with pytest.raises(vislink.VislinkError) as raised:
        vislink.Estimator.from_names("superscout", 2, "rk4", 800.0, cx=0.05, cy=0.02)
    message = str(raised.value)
    assert "robot parameter `dx`" in message and "<" not in message, message
    with pytest.raises(vislink.VislinkError) as raised:
        vislink.replay(SETUP, EXAMPLE / "log.csv", scheme="rk5")
    message = str(raised.value)
    assert "--scheme" not in message and "`scheme`" in message, message


def python_and_built_in(scheme, n=3):
    python = vislink.Estimator.with_feature(NumpyPoints(n), "superscout", scheme, substeps=10, **ROBOT)
    built_in = vislink.Estimator.from_names("superscout", n, scheme, 800.0, substeps=10, **ROBOT)
    for e in (python, built_in):
        e.initialize(0.0, STATE[: 3 * n], [0.0, 0.0, 0.0, 0.1])
        for k in range(20):
            e.predict([0.4, 0.1 * np.sin(k), -0.05], 0.05)
    return python.state, built_in.state


@pytest.mark.parametrize("scheme", ["exact", "held-twist"])
def test_a_python_feature_with_displace_runs_under_the_closed_form_schemes(scheme):
    python, built_in = python_and_built_in(scheme)
    np.testing.assert_allclose(python, built_in, rtol=1e-10, atol=1e-9)
    assert not np.allclose(python, STATE)


class RatesOnly(NumpyPoints):
    """The numpy points without `displace`: no exact rigid move."""

    displace = property(lambda self: (_ for _ in ()).throw(AttributeError("displace")))


@pytest.mark.parametrize("scheme", ["exact", "held-twist"])
def test_a_python_feature_without_displace_is_refused_when_the_estimator_is_built(scheme):
    assert not hasattr(RatesOnly(1), "displace")
    with pytest.raises(vislink.VislinkError) as raised:
        vislink.Estimator.with_feature(RatesOnly(1), "superscout", scheme, **ROBOT)
    message = str(raised.value)
    assert "does not offer exact rigid displacement" in message, message
    assert f"which the `{scheme}` scheme needs" in message, message
    vislink.Estimator.with_feature(RatesOnly(1), "superscout", "rk4", **ROBOT)


def test_the_filter_over_a_python_feature_is_the_built_in_filter(tmp_path):
    noise = dict(features_px=0.5, inputs_rel=0.02, depth_rel=0.05)
    setup = tmp_path / "noisy.toml"
    setup.write_text(SETUP.read_text() + "\n[noise]\nfeatures_px = 0.5\ninputs_rel = 0.02\ndepth_rel = 0.05\n")
    python = vislink.Filter.with_feature(NumpyPoints(3), "superscout", "ekf", substeps=10, noise=noise, **ROBOT)
    built_in = vislink.Filter(setup, 3, scheme="ekf")
    image = STATE.copy()
    image[2::3] = np.nan
    for f in (python, built_in):
        f.initialize(0.0, STATE, [0.0, 0.0, 0.0, 0.1])
        for k in range(10):
            f.predict([0.4, 0.1, -0.05], 0.05)
        f.measure(image + 0.3)
    np.testing.assert_allclose(python.state, built_in.state, rtol=1e-9, atol=1e-7)
    np.testing.assert_allclose(python.sigma, built_in.sigma, rtol=1e-6)
    with pytest.raises(vislink.VislinkError, match="noise"):
        vislink.Filter.with_feature(NumpyPoints(1), "superscout", "ekf", **ROBOT)


def test_check_feature_passes_the_numpy_points():
    report = vislink.check_feature(NumpyPoints(3), STATE)
    assert report["rate"] < 1e-12 and report["interaction"] < 1e-6


class WrongRate(NumpyPoints):
    def rate(self, state, twist):
        out = super().rate(state, twist)
        out[4] *= 1.01
        return out


class WrongInteraction(NumpyPoints):
    """rate and interaction agree with each other, both wrong in Ωz against the motion."""

    def interaction(self, state):
        rows = super().interaction(state)
        rows[:, 5] *= 1.5
        return rows

    def rate(self, state, twist):
        return self.interaction(state) @ np.asarray(twist)


class FiveColumns(NumpyPoints):
    def interaction(self, state):
        return super().interaction(state)[:, :5]


def test_check_feature_names_the_worst_component():
    with pytest.raises(vislink.VislinkError, match=r"`rate` differs .* component 4 \(`Y2`\)"):
        vislink.check_feature(WrongRate(3), STATE)
    with pytest.raises(vislink.VislinkError, match=r"`interaction`\[\d+, 5\] .* by Ωz"):
        vislink.check_feature(WrongInteraction(3), STATE)
    with pytest.raises(vislink.VislinkError, match=r"returned shape \[9, 5\], \(9, 6\) expected"):
        vislink.check_feature(FiveColumns(3), STATE)


def free_camera_log(tmp_path, scheme):
    """A free camera translating at a constant velocity past 3 points, an image every 0.5 s
    up to 1 s, then 1 s without; the exact world is numpy's: p(t) = p0 - v t."""
    setup = tmp_path / "free.toml"
    setup.write_text(
        f'[robot]\nkind = "camera"\n[camera]\nf = 800.0\n[estimator]\nscheme = "{scheme}"\n'
        "substeps = 4\n"
    )
    p0 = np.array([[0.3, -0.2, 3.0], [-0.5, 0.1, 4.0], [0.1, 0.4, 2.5]])
    v = np.array([0.2, -0.1, 0.4])
    times = [0.0, 0.5, 1.0, 1.5, 2.0]
    lines = ["t,vx,vy,vz,wx,wy,wz," + ",".join(f"X{i},Y{i},Z{i}" for i in (1, 2, 3))]
    for t in times:
        cells = []
        for p in p0 - v * t:
            seen = t <= 1.0
            x, y, z = (float(c) for c in (800.0 * p[0] / p[2], 800.0 * p[1] / p[2], p[2]))
            cells += [repr(x), repr(y), repr(z) if t == 0 else ""] if seen else ["", "", ""]
        lines.append(",".join([repr(t)] + [repr(float(c)) for c in v] + ["0", "0", "0"] + cells))
    log = tmp_path / "free.csv"
    log.write_text("\n".join(lines) + "\n")
    return setup, log, p0, v


def exact_world(p0, v, t):
    p = p0 - v * t
    return np.column_stack([800.0 * p[:, 0] / p[:, 2], 800.0 * p[:, 1] / p[:, 2], p[:, 2]]).ravel()


def test_t_eval_is_the_replay_at_the_rows_and_the_exact_world_between(tmp_path):
    setup, log, p0, v = free_camera_log(tmp_path, "exact")
    rows = vislink.replay(setup, log)
    t_eval = np.linspace(0.0, 2.0, 41)
    est = vislink.replay(setup, log, t_eval=t_eval)
    names = [f"{a}{i}" for i in (1, 2, 3) for a in "XYZ"]
    assert list(est) == ["t"] + names and np.array_equal(est["t"], t_eval)
    for r, t in enumerate(rows["t"]):
        k = int(np.flatnonzero(t_eval == t)[0])
        for name in names:
            assert est[name][k] == rows[name][r], (name, t)
    for k, t in enumerate(t_eval):
        got = np.array([est[name][k] for name in names])
        np.testing.assert_allclose(got, exact_world(p0, v, t), rtol=1e-11, atol=1e-9)


def test_dense_output_follows_the_scheme_between_rows(tmp_path):
    setup, log, p0, v = free_camera_log(tmp_path, "rk4")
    est, sol = vislink.replay(setup, log, dense=True)
    assert sol.interval == (0.0, 2.0)
    assert "measured_points" in est
    at = sol(np.array([1.25, 1.75]))
    for k, t in enumerate([1.25, 1.75]):
        got = np.array([at[f"{a}{i}"][k] for i in (1, 2, 3) for a in "XYZ"])
        # RK4 with 4 sub-steps over 0.25 s of a smooth motion: close to exact.
        np.testing.assert_allclose(got, exact_world(p0, v, t), rtol=1e-6)
    with pytest.raises(vislink.VislinkError, match=r"outside the log's times"):
        sol(2.5)
    noisy = tmp_path / "noisy.toml"
    noisy.write_text(setup.read_text() + "[noise]\nfeatures_px = 0.5\n")
    with pytest.raises(vislink.VislinkError, match="plain scheme"):
        vislink.replay(noisy, log, scheme="ekf", t_eval=[0.5])
