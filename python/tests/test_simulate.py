"""vislink.simulate gives the summary rows of `vislink simulate`."""

import json

import pytest

import vislink
from conftest import ROOT, run_cli


def test_simulate_gives_the_command_lines_summary(tmp_path):
    rows = vislink.simulate(bundled="four-points")
    done = run_cli("simulate", "--bundled", "four-points", "--out", tmp_path)
    assert done.returncode == 0, done.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert [r["scheme"] for r in rows] == [r["scheme"] for r in summary]
    for ours, theirs in zip(rows, summary):
        theirs.pop("trace", None)
        assert ours == theirs


def test_simulate_reads_a_file_and_raises_on_a_bad_one(tmp_path):
    rows = vislink.simulate(ROOT / "scenarios" / "paper.toml")
    assert any(r["scheme"] == "rk4" for r in rows)
    bad = tmp_path / "bad.toml"
    bad.write_text("steps = [\n")
    with pytest.raises(vislink.VislinkError, match="bad.toml"):
        vislink.simulate(bad)
    with pytest.raises(vislink.VislinkError, match="nope"):
        vislink.simulate(bundled="nope")
