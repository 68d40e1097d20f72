"""The live Filter, driven row by row, gives the replay's filter estimates, 1-sigma and
innovations bit for bit."""

import math

import numpy as np
import pytest

import vislink
from conftest import read_csv
from test_replay import depths_first_row_only, noisy


def cell(header, row, name):
    text = row[header.index(name)]
    return float(text) if text else math.nan


def test_the_filter_row_by_row_is_the_replays(tmp_path):
    setup, log = noisy(tmp_path), depths_first_row_only(tmp_path)
    replayed = vislink.replay(setup, log, scheme="ekf")
    header, rows = read_csv(log)
    n = 6
    names = [f"{a}{i}" for i in range(1, n + 1) for a in "XYZ"]
    f = vislink.Filter(setup, n, scheme="ekf")
    for r, row in enumerate(rows):
        t = cell(header, row, "t")
        values = [cell(header, row, c) for c in names]
        report = None
        if r == 0:
            f.initialize(t, values, [0.0, 0.0, 0.0, cell(header, row, "pan")])
        else:
            previous = rows[r - 1]
            f.predict([cell(header, previous, c) for c in ("v", "omega", "varpi")],
                      t - cell(header, previous, "t"))
            q = f.configuration
            q[3] = cell(header, row, "pan")
            f.set_configuration(q)
            report = f.measure(values)
        assert np.array_equal(f.state, [replayed[c][r] for c in names]), r
        assert np.array_equal(f.sigma, [replayed["sigma" + c][r] for c in names]), r
        nis = replayed["nis"][r]
        if report is None or report["nis"] is None:
            assert math.isnan(nis)
        else:
            assert report["nis"] == nis
            assert report["flagged"] == replayed["flagged"][r]
    assert f.covariance.shape == (3 * n, 3 * n)


def test_the_filter_needs_noise_and_refuses_a_late_depth(tmp_path, example):
    setup, _ = example
    with pytest.raises(vislink.VislinkError, match="noise"):
        vislink.Filter(setup, 2, scheme="ekf")
    f = vislink.Filter(noisy(tmp_path), 1, scheme="ekf")
    f.initialize(0.0, [10.0, 5.0, 3.0])
    f.predict([0.1, 0.0, 0.0], 0.1)
    with pytest.raises(vislink.VislinkError):
        f.measure([10.0, 5.0, 2.9])
    assert f.measure([math.nan] * 3) == {"flagged": 0, "nis": None}
    plain = vislink.Filter(setup, 1, scheme="rk4")
    plain.initialize(0.0, [10.0, 5.0, 3.0])
    assert plain.covariance is None
