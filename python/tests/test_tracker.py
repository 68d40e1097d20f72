"""vislink.Tracker on the committed recording (TUM RGB-D fr1/rpy, 40 frames): numpy images
read with PIL in, tracks out that agree with OpenCV's Lucas-Kanade, a blackout
reconstructed and re-acquired, and clear errors for wrong arrays."""

import numpy as np
import pytest
from PIL import Image

import vislink
from conftest import ROOT

DATA = ROOT / "data" / "tum-fr1-rpy"


def frames():
    """(t, grey file, depth file) of the recording, in order."""
    out = []
    for line in (DATA / "associations.txt").read_text().splitlines():
        if line.startswith("#") or not line.strip():
            continue
        t, grey, _, depth = line.split()
        out.append((float(t), DATA / grey, DATA / depth))
    return out


def rotation(q):
    x, y, z, w = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def skew(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def twists():
    """(t, body twist) between consecutive motion-capture poses: the SE(3) logarithm of
    T(t_k)^-1 T(t_k+1) over the interval, held from t_k (each reproduces the next pose)."""
    poses = []
    for line in (DATA / "groundtruth.txt").read_text().splitlines():
        if line.startswith("#") or not line.strip():
            continue
        v = np.array([float(s) for s in line.split()])
        poses.append((v[0], rotation(v[4:8]), v[1:4]))
    out = []
    for (t0, r0, p0), (t1, r1, p1) in zip(poses, poses[1:]):
        r, t = r0.T @ r1, r0.T @ (p1 - p0)
        theta = np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1))
        axis = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
        w = axis * (0.5 if theta < 1e-9 else theta / (2 * np.sin(theta)))
        big_w = skew(w)
        c = 1 / 12 if theta < 1e-4 else (1 - (theta / 2) / np.tan(theta / 2)) / theta**2
        v = (np.eye(3) - big_w / 2 + c * big_w @ big_w) @ t
        out.append((t0, np.concatenate([v, w]) / (t1 - t0)))
    return out


@pytest.fixture
def tracker(tmp_path):
    setup = tmp_path / "setup.toml"
    setup.write_text(
        '[robot]\nkind = "camera"\n[camera]\ncalibration = "'
        + str(DATA / "camera_info.yaml")
        + '"\n[estimator]\nscheme = "exact"\n[tracker]\ndepth_scale = 5000.0\n'
    )
    return vislink.Tracker(setup)


def feed(tracker, inputs, t):
    """Gives the tracker the inputs up to `t`."""
    while inputs and inputs[0][0] <= t:
        s, w = inputs.pop(0)
        tracker.input(s, w)


def test_tracks_agree_with_opencv_lucas_kanade(tracker):
    cv2 = pytest.importorskip("cv2")
    inputs = twists()
    params = dict(
        winSize=(21, 21),
        maxLevel=2,
        criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.01),
    )
    previous, errors = None, []
    for t, grey, depth in frames()[:15]:
        feed(tracker, inputs, t)
        image = np.asarray(Image.open(grey).convert("L"))
        rows = tracker.frame(t, image, np.asarray(Image.open(depth)).astype(np.uint16))
        assert set(rows) == {"id", "source", "u", "v", "z", "sigma_u", "sigma_v"}
        assert np.all(np.isnan(rows["sigma_u"])), "no filter: no sigma"
        if previous is not None:
            old_image, old = previous
            here = {i: k for k, i in enumerate(rows["id"])}
            pairs = [
                (old["u"][k], old["v"][k], rows["u"][here[i]], rows["v"][here[i]])
                for k, i in enumerate(old["id"])
                if i in here and rows["source"][here[i]] == "tracked"
            ]
            p = np.array(pairs, np.float32)
            found, status, _ = cv2.calcOpticalFlowPyrLK(
                old_image, image, p[:, :2].reshape(-1, 1, 2).copy(), None, **params
            )
            ok = status.reshape(-1) == 1
            errors.extend(np.linalg.norm(found.reshape(-1, 2)[ok] - p[ok, 2:], axis=1))
        previous = (image, rows)
    assert len(errors) > 500
    assert np.median(errors) < 0.1, np.median(errors)
    counters = tracker.counters()
    assert counters["frames"] == 15 and counters["births"] >= 100


def test_a_blackout_is_reconstructed_and_reacquired(tracker):
    inputs = twists()
    listed = frames()[:25]
    before = None
    for k, (t, grey, depth) in enumerate(listed):
        feed(tracker, inputs, t)
        if 8 <= k < 16:
            rows = tracker.missing_frame(t)
            assert set(rows["source"]) == {"predicted"}
            assert set(rows["id"]) <= before
            continue
        rows = tracker.frame(
            t,
            np.asarray(Image.open(grey).convert("L")),
            np.asarray(Image.open(depth)).astype(np.uint16),
        )
        if k == 7:
            before = set(rows["id"])
        if k == 16:
            back = {i for i, s in zip(rows["id"], rows["source"]) if s == "reacquired"}
            assert len(back) >= 20 and back <= before, (len(back), back - before)
    assert tracker.counters()["blackout_frames"] == 8


def test_wrong_arrays_are_refused_with_their_argument(tracker, tmp_path):
    image = np.zeros((480, 640), np.uint8)
    with pytest.raises(vislink.VislinkError, match="`image` must be a 2-D uint8"):
        tracker.frame(0.0, image.astype(np.float64))
    with pytest.raises(vislink.VislinkError, match="shape \\(480, 640, 3\\)"):
        tracker.frame(0.0, np.zeros((480, 640, 3), np.uint8))
    with pytest.raises(vislink.VislinkError, match="`depth` must be a 2-D uint16"):
        tracker.frame(0.0, image, np.zeros((480, 640), np.float32))
    with pytest.raises(vislink.VislinkError, match="has the image's size"):
        tracker.frame(0.0, image, np.zeros((240, 320), np.uint16))
    with pytest.raises(vislink.VislinkError, match="twist"):
        tracker.input(0.0, [1.0, 2.0])
    with pytest.raises(vislink.VislinkError, match="no-such-setup.toml"):
        vislink.Tracker(tmp_path / "no-such-setup.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text(
        '[robot]\nkind = "camera"\n[camera]\ncalibration = "'
        + str(DATA / "camera_info.yaml")
        + '"\n[estimator]\nscheme = "exact"\n[tracker]\nwindow = 20\n'
    )
    with pytest.raises(vislink.VislinkError, match="window"):
        vislink.Tracker(bad)


def test_the_image_instant_is_on_the_inputs_clock(tmp_path):
    # A frame stamped t is whole at t + time_offset + readout/2 on the inputs' clock.
    calibration = (DATA / "camera_info.yaml").resolve()
    setup = tmp_path / "rolling.toml"
    setup.write_text(
        '[robot]\nkind = "camera"\n'
        f'[camera]\ncalibration = "{calibration}"\nreadout = 0.03\ntime_offset = -0.011\n'
        '[estimator]\nscheme = "exact"\n'
    )
    rolling = vislink.Tracker(setup)
    assert rolling.image_instant(10.0) == pytest.approx(10.0 - 0.011 + 0.015, abs=1e-12)
