"""The log formats from Python: `read_log`/`write_log` and `read_tracks`/`write_tracks`
round-trip every bundled log bit for bit (write(read(f)) has f's bytes) and the bundled
TRACKS.csv to the same numbers (its text has fixed decimals, `0.000000`, which the writer's
shortest form writes `0`: the second round trip is then bit for bit), and refuse a bad cell
at its file, line and column as the command line does."""

import math

import numpy as np
import pytest

import vislink
from conftest import ROOT

LOGS = [
    ("scenarios/replay-example/setup.toml", "scenarios/replay-example/log.csv"),
    ("scenarios/replay-example/noisy-setup.toml", "scenarios/replay-example/noisy-log.csv"),
    ("scenarios/calibrated-example/setup.toml", "scenarios/calibrated-example/log.csv"),
]
TRACKS = ROOT / "engines/replay/tests/data/tum-fr1-rpy-klt"


@pytest.mark.parametrize("setup,log", LOGS)
def test_every_bundled_log_round_trips_bit_for_bit(tmp_path, setup, log):
    columns = vislink.read_log(ROOT / log, ROOT / setup)
    assert list(columns)[0] == "t"
    assert all(isinstance(c, np.ndarray) and c.dtype == np.float64 for c in columns.values())
    out = tmp_path / "log.csv"
    vislink.write_log(out, ROOT / setup, columns)
    assert out.read_bytes() == (ROOT / log).read_bytes()


def test_the_bundled_tracks_round_trip_to_the_same_numbers(tmp_path):
    setup = TRACKS / "setup.toml"
    tracks = vislink.read_tracks(TRACKS / "TRACKS.csv", setup)
    assert list(tracks) == ["t", "id", "u", "v", "z"]
    rows = len((TRACKS / "TRACKS.csv").read_text().splitlines()) - 1
    assert len(tracks["id"]) == rows and tracks["t"].shape == (rows,)
    once = tmp_path / "once.csv"
    vislink.write_tracks(once, setup, tracks)
    again = vislink.read_tracks(once, setup)
    assert again["id"] == tracks["id"]
    for name in ["t", "u", "v", "z"]:
        # The same float64 bit for bit, NaN where a depth is missing.
        assert again[name].tobytes() == tracks[name].tobytes(), name
    twice = tmp_path / "twice.csv"
    vislink.write_tracks(twice, setup, again)
    assert twice.read_bytes() == once.read_bytes()


def test_bad_cells_are_refused_at_their_file_line_and_column(tmp_path):
    setup = ROOT / "scenarios/replay-example/setup.toml"
    text = (ROOT / "scenarios/replay-example/log.csv").read_text().splitlines()
    cells = text[2].split(",")
    cells[1] = "abc"
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join([text[0], text[1], ",".join(cells)] + text[3:]) + "\n")
    with pytest.raises(vislink.VislinkError, match=r"bad\.csv: line 3, column 2 `v`"):
        vislink.read_log(bad, setup)
    tracks = tmp_path / "tracks.csv"
    tracks.write_text("t,id,u,v,z\n0,a,1,2,3\n0.1,a,1e300,2,\n")
    with pytest.raises(vislink.VislinkError, match=r"tracks\.csv: line 3, column 3 `u`"):
        vislink.read_tracks(tracks, TRACKS / "setup.toml")
    # Writing: a time that goes back is refused where it would be, and nothing is written.
    columns = vislink.read_log(ROOT / "scenarios/replay-example/log.csv", setup)
    columns["t"][1] = -1.0
    out = tmp_path / "out.csv"
    with pytest.raises(vislink.VislinkError, match=r"line 3, column 1 `t`"):
        vislink.write_log(out, setup, columns)
    assert not out.exists()
    columns["t"] = columns["t"][:2]
    with pytest.raises(vislink.VislinkError, match="same length"):
        vislink.write_log(out, setup, columns)
    assert math.isnan(vislink.read_log(ROOT / "scenarios/replay-example/log.csv", setup)["Z1"][1])
