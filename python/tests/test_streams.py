"""vislink.replay_streams gives the command line's long EST.csv (and associations table) bit
for bit; its errors raise."""

import numpy as np
import pytest

import vislink
from conftest import EXAMPLE, ROOT, read_csv, run_cli
from test_replay import bits

CALIBRATED = ROOT / "scenarios" / "calibrated-example"


def streams_of(tmp_path, directory, inputs, coordinates, unlabelled=False):
    """INPUTS.csv and TRACKS.csv cut from a one-table log: the input columns `inputs` at
    every row, and one observation per point and row where the log measured it (labelled
    `p<i>`, depth where the log gives it), until an image measures others without it (the
    point left the view and its track died: a new one would need a depth the log does not
    give). `coordinates` is the log's three column prefixes and TRACKS.csv's three names.
    With `unlabelled`, the last point comes without its label in every image after the
    first."""
    header, rows = read_csv(directory / "log.csv")
    (a, b, z), names = coordinates
    inputs_path, tracks_path = tmp_path / "inputs.csv", tmp_path / "tracks.csv"
    columns = [header.index(name) for name in ["t"] + inputs]
    inputs_path.write_text(
        "\n".join([",".join(["t"] + inputs)] + [",".join(r[c] for c in columns) for r in rows])
        + "\n"
    )
    points = sum(1 for name in header if name.startswith(a) and name[1:].isdigit())
    lines = ["t,id," + ",".join(names)]
    gone = set()
    for r, row in enumerate(rows):
        seen = [row[header.index(f"{a}{i}")] != "" for i in range(1, points + 1)]
        for i in range(1, points + 1):
            cells = [row[header.index(f"{name}{i}")] for name in (a, b, z)]
            if not seen[i - 1]:
                if any(seen):
                    gone.add(i)
                continue
            if i in gone:
                continue
            if unlabelled and r > 0 and i == points:
                lines.append(",".join([row[0], "", cells[0], cells[1], ""]))
            else:
                lines.append(",".join([row[0], f"p{i}"] + cells))
    tracks_path.write_text("\n".join(lines) + "\n")
    return inputs_path, tracks_path


def example_streams(tmp_path, unlabelled=False):
    return streams_of(
        tmp_path, EXAMPLE, ["v", "omega", "varpi", "pan"], ("XYZ", "XYZ"), unlabelled
    )


def calibrated_streams(tmp_path):
    return streams_of(
        tmp_path, CALIBRATED, ["vx", "vy", "vz", "wx", "wy", "wz"], (("u", "v", "Z"), "uvz")
    )


def assert_same(columns, path):
    """`columns` is the CSV file at `path`, cell for cell (numbers by their bits)."""
    header, rows = read_csv(path)
    assert list(columns) == header
    for name, array in columns.items():
        assert array.shape == (len(rows),), name
        c = header.index(name)
        if name in ("id", "track"):
            assert array.dtype.kind == "U", name
            assert array.tolist() == [row[c] for row in rows], name
            continue
        assert array.dtype == np.float64
        for r, row in enumerate(rows):
            expected = float(row[c]) if row[c] else float("nan")
            assert bits(array[r]) == bits(expected), (name, r, array[r], row[c])


@pytest.mark.parametrize("extra", [(), ("--scheme", "euler", "--substeps", "3")])
def test_equal_to_the_cli_bit_for_bit(tmp_path, extra):
    inputs, tracks = example_streams(tmp_path)
    out = tmp_path / "est.csv"
    setup = EXAMPLE / "setup.toml"
    done = run_cli("replay", "--setup", setup, "--inputs", inputs, "--tracks", tracks,
                   "--out", out, *extra)
    assert done.returncode == 0, done.stderr
    overrides = {"scheme": extra[1], "substeps": int(extra[3])} if extra else {}
    est = vislink.replay_streams(setup, inputs, tracks, **overrides)
    assert list(est)[:2] == ["t", "id"]
    assert set(est["id"]) == {f"p{i}" for i in range(1, 7)}
    assert_same(est, out)


def test_associations_equal_to_the_cli(tmp_path):
    inputs, tracks = example_streams(tmp_path, unlabelled=True)
    out, audit = tmp_path / "est.csv", tmp_path / "associations.csv"
    setup = EXAMPLE / "setup.toml"
    done = run_cli("replay", "--setup", setup, "--inputs", inputs, "--tracks", tracks,
                   "--out", out, "--associations", audit)
    assert done.returncode == 0, done.stderr
    est, associations = vislink.replay_streams(setup, inputs, tracks, associations=True)
    assert_same(est, out)
    assert_same(associations, audit)
    assert len(associations["line"]) > 0


def test_raw_pixels_of_a_calibrated_camera_equal_the_cli(tmp_path):
    inputs, tracks = calibrated_streams(tmp_path)
    out = tmp_path / "est.csv"
    setup = CALIBRATED / "setup.toml"
    done = run_cli("replay", "--setup", setup, "--inputs", inputs, "--tracks", tracks,
                   "--out", out)
    assert done.returncode == 0, done.stderr
    est = vislink.replay_streams(setup, inputs, tracks)
    assert list(est)[:5] == ["t", "id", "u", "v", "z"]
    assert_same(est, out)


def test_errors_raise_with_the_file_and_line(tmp_path):
    inputs, tracks = example_streams(tmp_path)
    setup = EXAMPLE / "setup.toml"
    with pytest.raises(vislink.VislinkError, match="missing.csv"):
        vislink.replay_streams(setup, inputs, tmp_path / "missing.csv")
    with pytest.raises(vislink.VislinkError, match=r"needs a \[noise\] table"):
        vislink.replay_streams(setup, inputs, tracks, scheme="ekf")
    # A malformed number is refused at its line and column.
    text = tracks.read_text().splitlines()
    cells = text[1].split(",")
    text[1] = ",".join(cells[:2] + ["1.2.3"] + cells[3:])
    tracks.write_text("\n".join(text) + "\n")
    with pytest.raises(vislink.VislinkError, match=r"tracks\.csv.*line 2"):
        vislink.replay_streams(setup, inputs, tracks)


def drive(setup, inputs, tracks, input_names, logged_names):
    """Drives a vislink.StreamEstimator over INPUTS.csv and TRACKS.csv (no `arrival`) as the
    stream replay does: before each input row, the images taken by then; after it, one
    estimate row per live track (`t, id, X, Y, Z, measured, associated`)."""
    header, rows = read_csv(inputs)
    theader, trows = read_csv(tracks)
    images = {}
    for row in trows:
        images.setdefault(float(row[0]), []).append(row)
    times = sorted(images)
    e = vislink.StreamEstimator(setup)
    out = {name: [] for name in ["t", "id", "X", "Y", "Z", "measured", "associated"]}
    filtered = e.sigma is not None
    if filtered:
        out.update({name: [] for name in ["sigma_X", "sigma_Y", "sigma_Z"]})
    previous = None
    for row in rows:
        t = float(row[0])
        values = {name: float(row[header.index(name)]) for name in input_names + logged_names}
        logged = {n: values[n] for n in logged_names}
        if previous is None:
            e.start(t, logged=logged)
        while times and times[0] <= t:
            image = images[times.pop(0)]
            ids = [r[1] for r in image]
            xy = np.array([[float(r[2]), float(r[3])] for r in image])
            z = np.array([float(r[4]) if r[4] else np.nan for r in image])
            e.image(float(image[0][0]), ids, xy, z)
        e.input(t, [values[n] for n in input_names], logged)
        for track, state in zip(e.tracks, e.state):
            seen = track["last_seen"] > previous if previous is not None else track["last_seen"] == t
            out["t"].append(t)
            out["id"].append(track["id"])
            out["X"].append(state[0])
            out["Y"].append(state[1])
            out["Z"].append(state[2])
            out["measured"].append(1.0 if seen else 0.0)
            out["associated"].append(1.0 if seen and track["associated"] else 0.0)
        if filtered:
            for sigma in e.sigma:
                for name, value in zip(["sigma_X", "sigma_Y", "sigma_Z"], sigma):
                    out[name].append(value)
        previous = t
    return out


@pytest.mark.parametrize("unlabelled", [False, True])
def test_the_live_stream_estimator_gives_the_replay(tmp_path, unlabelled):
    inputs, tracks = example_streams(tmp_path, unlabelled)
    setup = EXAMPLE / "setup.toml"
    est = vislink.replay_streams(setup, inputs, tracks)
    live = drive(setup, inputs, tracks, ["v", "omega", "varpi"], ["pan"])
    assert list(est) == list(live)
    assert est["id"].tolist() == live["id"]
    for name in ["t", "X", "Y", "Z", "measured", "associated"]:
        assert [bits(x) for x in est[name]] == [bits(x) for x in live[name]], name


def test_the_live_stream_estimator_refuses_with_the_reason():
    e = vislink.StreamEstimator(EXAMPLE / "setup.toml")
    with pytest.raises(vislink.VislinkError, match="not started"):
        e.image(0.0, ["a"], [[1.0, 2.0]], [3.0])
    e.start(0.0)
    assert e.ids == [] and e.state.shape == (0, 3) and e.track("a") is None
    # A birth without a depth waits for an observation that has one.
    report = e.image(0.0, ["a"], [[1.0, 2.0]])
    assert report["born"] == 0 and e.ids == []
    report = e.image(0.0, ["a"], [[1.0, 2.0]], [3.0])
    assert report["born"] == 1 and e.ids == ["a"]
    assert e.track("a").tolist() == [1.0, 2.0, 3.0]
    with pytest.raises(vislink.VislinkError, match="not a configuration entry"):
        e.input(0.1, [0.1, 0.0, 0.0], {"tilt": 0.0})
    e.input(0.1, [0.1, 0.0, 0.0], {"pan": 0.0})
    e.advance(0.5)
    assert e.time == 0.5 and e.counters["births"] == 1
    with pytest.raises(vislink.VislinkError, match=r"needs a \[noise\] table"):
        vislink.StreamEstimator(EXAMPLE / "setup.toml", scheme="ekf")
    assert e.sigma is None and e.covariance is None


def test_the_filter_streams_equal_to_the_cli_and_to_the_live_estimator(tmp_path):
    inputs, tracks = example_streams(tmp_path)
    out = tmp_path / "est.csv"
    setup = EXAMPLE / "noisy-setup.toml"
    done = run_cli("replay", "--setup", setup, "--inputs", inputs, "--tracks", tracks,
                   "--out", out)
    assert done.returncode == 0, done.stderr
    est = vislink.replay_streams(setup, inputs, tracks)
    assert list(est)[-3:] == ["sigma_X", "sigma_Y", "sigma_Z"]
    assert_same(est, out)
    assert np.all(est["sigma_X"] > 0) and np.all(est["sigma_Z"] > 0)
    live = drive(setup, inputs, tracks, ["v", "omega", "varpi"], ["pan"])
    assert list(est) == list(live)
    for name in ["t", "X", "Y", "Z", "sigma_X", "sigma_Y", "sigma_Z"]:
        assert [bits(x) for x in est[name]] == [bits(x) for x in live[name]], name
    e = vislink.StreamEstimator(setup)
    e.start(0.0)
    e.image(0.0, ["a"], [[10.0, -5.0]], [3.0])
    assert e.sigma.shape == (1, 3) and e.covariance.shape == (3, 3)
    assert abs(e.sigma[0, 0] - 0.5) < 1e-12 and abs(e.sigma[0, 2] - 0.6) < 1e-12
