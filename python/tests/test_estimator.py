"""The live Estimator, driven row by row over the bundled log through its blackout, gives
the replay's estimates bit for bit; bad calls raise with the estimator's message."""

import math

import numpy as np
import pytest

import vislink
from conftest import read_csv


def cell(header, row, name):
    text = row[header.index(name)]
    return float(text) if text else math.nan


def test_the_estimator_through_a_blackout_matches_the_replay(example):
    setup, log = example
    replayed = vislink.replay(setup, log)
    header, rows = read_csv(log)
    n = sum(1 for h in header if h.startswith("X"))
    estimator = vislink.Estimator(setup, n)
    assert (estimator.points, estimator.inputs, estimator.substeps) == (n, 3, 10)
    names = [f"{a}{i}" for i in range(1, n + 1) for a in "XYZ"]
    blackout = 0
    for r, row in enumerate(rows):
        t = cell(header, row, "t")
        pan = cell(header, row, "pan")
        values = np.array([cell(header, row, c) for c in names])
        if r == 0:
            estimator.initialize(t, values, [0.0, 0.0, 0.0, pan])
        else:
            previous = rows[r - 1]
            inputs = [cell(header, previous, c) for c in ("v", "omega", "varpi")]
            estimator.predict(inputs, t - cell(header, previous, "t"))
            q = estimator.configuration
            q[3] = pan
            estimator.set_configuration(q)
            estimator.measure(values)
            blackout += bool(np.isnan(values).all())
        state = estimator.state
        expected = np.array([replayed[c][r] for c in names])
        assert np.array_equal(state, expected), (r, state - expected)
        assert estimator.time == t
    assert blackout > 0, "the log has rows without an image"
    assert estimator.status == {"health": "valid"}


def test_an_estimator_from_names_is_the_setups(example):
    setup, log = example
    header, rows = read_csv(log)
    names = [f"{a}{i}" for i in range(1, 7) for a in "XYZ"]
    a = vislink.Estimator(setup, 6)
    b = vislink.Estimator.from_names(
        "superscout", 6, "rk4", 800.0, substeps=10, dx=0.1, cx=0.05, cy=0.02, height=0.5
    )
    for e in (a, b):
        row = rows[0]
        e.initialize(0.0, [cell(header, row, c) for c in names], [0, 0, 0, cell(header, row, "pan")])
        e.predict([cell(header, row, c) for c in ("v", "omega", "varpi")], 0.5)
    assert np.array_equal(a.state, b.state)
    with pytest.raises(vislink.VislinkError, match="no-such-robot"):
        vislink.Estimator.from_names("no-such-robot", 1, "rk4", 800.0)
    with pytest.raises(vislink.VislinkError, match="wheelbase"):
        vislink.Estimator.from_names("superscout", 1, "rk4", 800.0, wheelbase=0.3)


def test_bad_calls_raise_with_the_estimators_message(example):
    setup, _ = example
    with pytest.raises(vislink.VislinkError, match="filter"):
        vislink.Estimator(setup, 2, scheme="ekf")
    with pytest.raises(vislink.VislinkError, match="points"):
        vislink.Estimator(setup, 0)
    estimator = vislink.Estimator(setup, 2, scheme="rk4")
    with pytest.raises(vislink.VislinkError, match="initialize|initialized"):
        estimator.predict([0.1, 0.0, 0.0], 0.1)
    with pytest.raises(vislink.VislinkError, match=r"must have shape \(6,\), got shape \(3,\)"):
        estimator.initialize(0.0, [0.0, 0.0, 2.0])
    with pytest.raises(vislink.VislinkError, match="point 2: depth z = -1 m"):
        estimator.initialize(0.0, [0.0, 0.0, 2.0, 10.0, 5.0, -1.0])
    estimator.initialize(0.0, [0.0, 0.0, 2.0, 10.0, 5.0, 3.0])
    with pytest.raises(vislink.VislinkError, match="inputs"):
        estimator.predict([0.1, 0.0], 0.1)
    before = estimator.state
    estimator.measure([math.nan] * 6)
    assert np.array_equal(estimator.state, before)
    estimator.predict(np.array([0.2, 0.1, 0.0]), 0.1)
    assert estimator.time == pytest.approx(0.1)
    assert "rk4" in repr(estimator)


def test_the_names_are_the_registrys():
    assert "rk4" in vislink.schemes() and "held-twist" in vislink.schemes()
    assert vislink.robots()[:2] == ["superscout", "camera"]
    assert "points" in vislink.features()
    assert issubclass(vislink.VislinkError, ValueError)
