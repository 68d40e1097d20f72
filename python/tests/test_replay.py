"""vislink.replay gives the command line's EST.csv bit for bit; its errors raise."""

import struct

import numpy as np
import pytest

import vislink
from conftest import EXAMPLE, read_csv, run_cli


def bits(x):
    """The 64 bits of a float (NaN compares by its bits too)."""
    return struct.unpack("<q", struct.pack("<d", x))[0]


def cli_estimates(tmp_path, setup, log, *extra):
    out = tmp_path / "est.csv"
    done = run_cli("replay", "--setup", setup, "--log", log, "--out", out, *extra)
    assert done.returncode == 0, done.stderr
    return read_csv(out)


def assert_same(columns, header, rows):
    columns = {name: array for name, array in columns.items() if name != "measured_points"}
    assert list(columns) == header
    for name, array in columns.items():
        assert array.dtype == np.float64 and array.shape == (len(rows),)
        column = header.index(name)
        for r, row in enumerate(rows):
            # The CLI writes the shortest decimal that reads back to the same float, and
            # Python's float() rounds correctly: equal bits mean the same estimate.
            expected = float(row[column]) if row[column] else float("nan")
            assert bits(array[r]) == bits(expected), (name, r, array[r], row[column])


def noisy(tmp_path):
    """The example's setup with a [noise] table, which the filter needs."""
    setup = tmp_path / "noisy.toml"
    text = (EXAMPLE / "setup.toml").read_text()
    setup.write_text(text + "\n[noise]\nfeatures_px = 0.5\ninputs_rel = 0.02\ndepth_rel = 0.05\n")
    return setup


def depths_first_row_only(tmp_path):
    """The example's log with the depths of the first row only: the filter estimates them
    afterwards (a depth on a later row is refused, not silently dropped)."""
    header, rows = read_csv(EXAMPLE / "log.csv")
    depth = [c for c, name in enumerate(header) if name.startswith("Z")]
    lines = [",".join(header)]
    for r, row in enumerate(rows):
        lines.append(",".join("" if r > 0 and c in depth else v for c, v in enumerate(row)))
    log = tmp_path / "filter-log.csv"
    log.write_text("\n".join(lines) + "\n")
    return log


@pytest.mark.parametrize(
    "extra",
    [(), ("--scheme", "euler", "--substeps", "3"), ("--scheme", "abm4"), ("--scheme", "ekf")],
)
def test_replay_equals_the_command_lines_file_bit_for_bit(tmp_path, example, extra):
    setup, log = example
    if "ekf" in extra:
        setup, log = noisy(tmp_path), depths_first_row_only(tmp_path)
    header, rows = cli_estimates(tmp_path, setup, log, *extra)
    options = dict(zip(extra[::2], extra[1::2]))
    columns = vislink.replay(
        setup,
        log,
        scheme=options.get("--scheme"),
        substeps=int(options["--substeps"]) if "--substeps" in options else None,
    )
    assert_same(columns, header, rows)
    assert columns["measured"].sum() > 0 and columns["measured"].sum() < len(rows)


def test_the_filter_adds_its_columns(tmp_path, example):
    columns = vislink.replay(noisy(tmp_path), depths_first_row_only(tmp_path), scheme="ekf")
    assert "sigmaX1" in columns and "nis" in columns and "fault" in columns
    # Nothing is measured on the first row: its nis is empty, NaN here.
    assert np.isnan(columns["nis"][0])


def test_paths_may_be_strings(example):
    setup, log = example
    a = vislink.replay(str(setup), str(log))
    b = vislink.replay(setup, log)
    assert all(np.array_equal(a[k], b[k]) for k in a)


def test_a_bad_log_raises_the_command_lines_message(tmp_path, example):
    setup, _ = example
    bad = tmp_path / "bad.csv"
    bad.write_text("t,v,omega,varpi,pan,X1,Y1,Z1\n0,0.1,0,0,0,1,2,abc\n")
    done = run_cli("replay", "--setup", setup, "--log", bad, "--out", tmp_path / "e.csv")
    assert done.returncode != 0
    with pytest.raises(vislink.VislinkError) as raised:
        vislink.replay(setup, bad)
    message = str(raised.value)
    assert "bad.csv" in message and "line 2" in message, message
    assert message in done.stderr, (message, done.stderr)
    assert isinstance(raised.value, ValueError)


def test_a_missing_file_and_an_unknown_scheme_raise(example):
    setup, log = example
    with pytest.raises(vislink.VislinkError, match="nowhere.csv"):
        vislink.replay(setup, EXAMPLE / "nowhere.csv")
    with pytest.raises(vislink.VislinkError, match="no-such-scheme"):
        vislink.replay(setup, log, scheme="no-such-scheme")
    with pytest.raises(vislink.VislinkError, match="substeps"):
        vislink.replay(setup, log, substeps=0)
