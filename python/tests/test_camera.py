"""vislink.CalibratedCamera: OpenCV's projections and undistortions, the round trips, the
camera_info reader and the refusals."""

import numpy as np
import pytest

import vislink
from conftest import ROOT

CALIBRATION = ROOT / "scenarios" / "calibrated-example" / "camera.yaml"
FX, FY, U0, V0 = 812.4, 809.1, 331.7, 244.2
PLUMB_BOB = [-0.28, 0.09, 0.001, -0.0005, -0.01]
FISHEYE = [0.05, -0.01, 0.002, -0.0003]


def plumb_bob():
    return vislink.CalibratedCamera(FX, FY, U0, V0, "plumb_bob", PLUMB_BOB, 640, 480)


def fisheye():
    return vislink.CalibratedCamera(FX, FY, U0, V0, "equidistant", FISHEYE, 640, 480)


def points_in_view(camera, n=500, seed=7):
    """Camera-frame points (n x 3) whose undistorted normalized points fill the disc the
    image's corners reach, at depths 0.5 to 5 m."""
    rng = np.random.default_rng(seed)
    corners = np.array([[0, 0], [640, 0], [0, 480], [640, 480]], dtype=float)
    radius = np.hypot(*camera.undistort(corners).T).max()
    r = radius * np.sqrt(rng.uniform(0, 1, n)) * 0.999
    a = rng.uniform(0, 2 * np.pi, n)
    z = rng.uniform(0.5, 5.0, n)
    return np.column_stack([r * np.cos(a) * z, r * np.sin(a) * z, z])


def test_properties_and_the_camera_info_file():
    camera = vislink.CalibratedCamera.from_camera_info(CALIBRATION)
    assert (camera.fx, camera.fy, camera.u0, camera.v0) == (FX, FY, U0, V0)
    assert camera.model == "plumb_bob"
    assert camera.coefficients.tolist() == PLUMB_BOB
    assert camera.image_size == (640.0, 480.0)
    # The file's camera is the constructor's of the same numbers.
    points = points_in_view(camera)
    assert np.array_equal(camera.project(points), plumb_bob().project(points))
    plain = vislink.CalibratedCamera(800, 800, 320, 240)
    assert plain.model == "none" and plain.coefficients.shape == (0,)
    assert plain.image_size is None
    assert "plumb_bob" in repr(camera)


@pytest.mark.parametrize("make", [plumb_bob, fisheye])
def test_round_trips(make):
    camera = make()
    points = points_in_view(camera)
    uv = camera.project(points)
    assert uv.shape == (len(points), 2) and uv.dtype == np.float64
    xy = camera.undistort(uv)
    assert np.abs(xy - points[:, :2] / points[:, 2:]).max() <= 1e-12
    assert np.abs(camera.distort(xy) - uv).max() <= 1e-9
    states = camera.raw_to_state(uv)
    assert np.array_equal(states, camera.fx * xy)
    assert np.abs(camera.state_to_raw(states) - uv).max() <= 1e-9
    # One point in, one point out; lists are taken too.
    one = camera.project(list(points[0]))
    assert one.shape == (2,) and np.array_equal(one, uv[0])


def test_visibility():
    camera = plumb_bob()
    uv = np.array([[0, 0], [639.9, 479.9], [640, 10], [10, -0.1], [np.nan, 1]])
    visible = camera.is_visible(uv)
    assert visible.dtype == np.bool_
    assert visible.tolist() == [True, True, False, False, False]
    assert vislink.CalibratedCamera(800, 800, 320, 240).is_visible([1e6, -1e6]).item()


def opencv_reference(camera, points, uv):
    """OpenCV's projections of `points` and undistortions of `uv`, and whether the
    undistortion ran with a tight termination criterion (else its few default iterations
    leave about 1e-6 at the image's corners)."""
    cv2 = pytest.importorskip("cv2")
    K = np.array([[camera.fx, 0, camera.u0], [0, camera.fy, camera.v0], [0, 0, 1]])
    d = camera.coefficients
    zero = np.zeros(3)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)
    if camera.model == "plumb_bob":
        projected, _ = cv2.projectPoints(points.reshape(-1, 1, 3), zero, zero, K, d)
        undistort = cv2.undistortPoints
        src = uv.reshape(-1, 1, 2)
    else:
        projected, _ = cv2.fisheye.projectPoints(points.reshape(1, -1, 3), zero, zero, K, d)
        undistort = cv2.fisheye.undistortPoints
        src = uv.reshape(1, -1, 2)
    try:
        undistorted, tight = undistort(src, K, d, criteria=criteria), True
    except (TypeError, cv2.error):
        undistorted, tight = undistort(src, K, d), False
    return projected.reshape(-1, 2), undistorted.reshape(-1, 2), tight


@pytest.mark.parametrize("make", [plumb_bob, fisheye])
def test_agrees_with_opencv(make):
    camera = make()
    points = points_in_view(camera, n=2000)
    uv = camera.project(points)
    projected, undistorted, tight = opencv_reference(camera, points, uv)
    assert np.abs(uv - projected).max() <= 1e-9
    assert np.abs(camera.undistort(uv) - undistorted).max() <= (1e-12 if tight else 1e-5)


def test_refusals_name_the_point():
    camera = plumb_bob()
    with pytest.raises(vislink.VislinkError, match=r"point 1 of `points`.*in front"):
        camera.project([[0, 0, 1], [0, 0, -1]])
    # Far outside the image: beyond the region the calibration saw.
    with pytest.raises(vislink.VislinkError, match=r"point 2 of `uv`, \(u, v\) = \(5000, -4000\)"):
        camera.undistort([[320, 240], [330, 250], [5000, -4000]])
    with pytest.raises(vislink.VislinkError, match="outside the invertible region"):
        camera.raw_to_state([5000, -4000])
    with pytest.raises(vislink.VislinkError, match="must be finite"):
        camera.undistort([np.nan, 0])
    with pytest.raises(vislink.VislinkError, match=r"N × 2 array"):
        camera.undistort(np.zeros((4, 3)))


@pytest.mark.parametrize(
    "args, message",
    [
        ((-800, 800, 320, 240), "fx"),
        ((800, 800, 320, 240, "plumb_bob", [0.1, 0.2]), "takes 5 coefficients"),
        ((800, 800, 320, 240, "equidistant", [0.1] * 5), "takes 4 coefficients"),
        ((800, 800, 320, 240, "rational_polynomial", []), "unknown lens model"),
        ((800, 800, 320, 240, "plumb_bob", [np.inf, 0, 0, 0, 0]), "finite"),
        ((800, 800, 320, 240, "none", [], 640, None), "both `width` and `height`"),
        ((800, 800, 320, 240, "none", [], 0, 480), "image width"),
    ],
)
def test_bad_calibrations_raise(args, message):
    with pytest.raises(vislink.VislinkError, match=message):
        vislink.CalibratedCamera(*args)


def test_a_bad_camera_info_file_names_its_line_and_key(tmp_path):
    text = CALIBRATION.read_text().replace("plumb_bob", "rational_polynomial")
    path = tmp_path / "camera.yaml"
    path.write_text(text)
    with pytest.raises(vislink.VislinkError, match=r"camera\.yaml: line \d+: `distortion_model`"):
        vislink.CalibratedCamera.from_camera_info(path)
    with pytest.raises(vislink.VislinkError, match="missing.yaml"):
        vislink.CalibratedCamera.from_camera_info(tmp_path / "missing.yaml")
