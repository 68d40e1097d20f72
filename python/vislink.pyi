"""vislink: keeps a vision-based robot task running when the camera image is lost, by
integrating the vision/motion link. The replay of a recorded log (one table or two
streams), the simulations, the live estimator and the calibrated cameras, with numpy arrays
in and out; the same Rust functions as the command line, so the same numbers bit for bit."""

import os
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union, final

import numpy as np
import numpy.typing as npt

__version__: str
__all__ = [
    "__version__",
    "VislinkError",
    "VislinkWarning",
    "NotInitializedError",
    "schemes",
    "robots",
    "features",
    "replay",
    "replay_streams",
    "simulate",
    "check_feature",
    "data_path",
    "read_log",
    "write_log",
    "read_tracks",
    "write_tracks",
    "Estimator",
    "DenseOutput",
    "Filter",
    "CalibratedCamera",
    "StreamEstimator",
    "Tracker",
]

_Path = Union[str, "os.PathLike[str]"]
_Floats = Union[npt.ArrayLike, Sequence[float]]

class VislinkError(ValueError):
    """A vislink call failed: an unreadable or invalid setup, log or scenario (the message
    names the file, line, column or key), an unknown name, a wrong shape or dtype (named
    with the argument), or an estimator that refused a call. Its message is the Rust
    error's text, as the command line prints it, the command line's flags named as the
    arguments. An exception raised by a Python feature or robot is its `__cause__`."""

class NotInitializedError(VislinkError, RuntimeError):
    """A call that needs the estimator started first (`initialize`, `start`)."""

class VislinkWarning(UserWarning):
    """What the command line warns about on its standard error (a reconstructed feature
    that left the image), given to `warnings.warn` with this category."""

@final
class DenseOutput:
    """The estimates of a replay at any time between its first and last rows (`replay(...,
    dense=True)`): at a row's time, that row's estimate bit for bit; between rows, the
    scheme's prediction from the previous row's estimate under its held inputs."""

    def __call__(self, t: _Floats) -> Dict[str, npt.NDArray[np.float64]]:
        """`t` and the state's columns (`X1, Y1, Z1, ...`) at the times `t`."""
    @property
    def interval(self) -> Tuple[float, float]:
        """The log's first and last times."""

def data_path(example: str = "replay-example") -> "os.PathLike[str]":
    """The folder of a bundled example ("replay-example": the Super-Scout log and setup,
    and the noisy pair for the filter; "calibrated-example": a free camera in raw pixels
    with its camera.yaml), written on the first call under the user's cache folder, so that
    examples run from any directory. A pathlib.Path."""

def check_feature(
    feature: Any,
    state: _Floats,
    twists: int = 20,
    seed: int = 0,
    step: float = 1e-6,
    tolerance: float = 1e-6,
) -> Dict[str, Optional[float]]:
    """Checks a feature written in Python at `state`: `rate(state, v)` against
    `interaction(state) @ v` for `twists` random twists, and, when it has `displace`, every
    column of `interaction` against central differences of `displace` under the basis
    motions. Returns the worst relative differences (`rate`, `interaction`, None without
    `displace`); raises VislinkError naming the worst component over `tolerance`."""

def read_log(path: _Path, setup: _Path) -> Dict[str, npt.NDArray[np.float64]]:
    """Reads LOG.csv for SETUP.toml with the checks of `vislink replay`: its columns in the
    file's order (`t`, the robot's inputs and logged configuration entries, the feature's
    columns; raw pixels as written) as 1-D float64 arrays, NaN for an empty cell. Raises
    VislinkError with the command line's message (file, line, column)."""

def write_log(
    path: _Path, setup: _Path, columns: Dict[str, _Floats]
) -> None:
    """Writes `columns` (1-D arrays of one length, in the header's order; NaN for an empty
    cell) as LOG.csv for SETUP.toml, numbers in the shortest form that reads back to the
    same float64. Checked as `read_log` checks a log before the file is written (raises
    VislinkError at the line and column it would have); the file appears only complete."""

def read_tracks(path: _Path, setup: _Path) -> Dict[str, Any]:
    """Reads TRACKS.csv for SETUP.toml with the checks of `vislink replay --tracks`: its
    columns in the file's order, `id` (and `source`) as lists of str, the others (`t`,
    `X, Y` or `u, v`, the depth, `arrival`) 1-D float64 arrays, NaN for an empty cell.
    Raises VislinkError with the command line's message (file, line, column)."""

def write_tracks(path: _Path, setup: _Path, tracks: Dict[str, Any]) -> None:
    """Writes `tracks` (as `read_tracks` returns: `id`, `source` sequences of str, the
    other columns 1-D arrays, in the header's order) as TRACKS.csv for SETUP.toml, numbers
    in the shortest form that reads back to the same float64; checked as `read_tracks`
    checks it before the file is written; the file appears only complete."""

def schemes() -> List[str]:
    """The built-in schemes' names (`euler`, `rk4`, `abm4`, `bdf4`, `held-twist`, `exact`,
    ...); the filter is `ekf` or `ekf:<scheme>`."""

def robots() -> List[str]:
    """The built-in robot kinds (`superscout`, `camera`, `arm`)."""

def features() -> List[str]:
    """The built-in feature kinds (`points`, `lines`, `inverse-depth-points`)."""

def replay(
    setup: _Path,
    log: _Path,
    scheme: Optional[str] = None,
    substeps: Optional[int] = None,
    t_eval: Optional[_Floats] = None,
    dense: bool = False,
) -> Any:
    """Replays LOG.csv with SETUP.toml: EST.csv's columns (`t`, `X1`, `Y1`, `Z1`, ...,
    `measured`, the filter's and the image's columns, `measured1 ... measuredn`) as 1-D
    float64 arrays, in the file's column order, equal bit for bit to what `vislink replay`
    writes, and `measured_points`, the per-point mask (a rows x n bool array). An empty
    cell is NaN. `scheme` and `substeps` override the setup's `[estimator]`. With `t_eval`,
    returns instead `t` and the state's columns at those times; with `dense`, a pair
    `(estimates, DenseOutput)`. Warns (VislinkWarning) where the command line warns.
    Releases the GIL. Raises VislinkError with the command line's message."""

def replay_streams(
    setup: _Path,
    inputs: _Path,
    tracks: _Path,
    scheme: Optional[str] = None,
    substeps: Optional[int] = None,
    associations: bool = False,
) -> Union[
    Dict[str, npt.NDArray[Any]],
    Tuple[Dict[str, npt.NDArray[Any]], Dict[str, npt.NDArray[Any]]],
]:
    """Replays a recording as two streams, the robot's INPUTS.csv and the image
    observations TRACKS.csv (`t,id,X,Y[,Z]` or raw pixels `t,id,u,v[,z]`, an optional
    `arrival`), with SETUP.toml, as `vislink replay --inputs --tracks` does: the long
    EST.csv's columns (`t, id, X, Y, Z, measured, associated`, or `t, id, u, v, z, ...` for
    raw pixels; one row per live track at every input row) as a dict, `id` a numpy array of
    str and every other column a 1-D float64 array, equal bit for bit to the file the
    command line writes. An empty cell is NaN. With `associations`, returns `(estimates,
    associations)`, the second the table of `--associations` (`line, t, track,
    distance_px, correction_px`, and with the filter `mahalanobis2`; `track` str). `scheme`
    and `substeps` override the setup's `[estimator]`; with the filter (`ekf`,
    `ekf:<scheme>`) EST.csv has `sigma_X, sigma_Y, sigma_Z` too. Releases the GIL. Raises VislinkError with
    the command line's message (file, line, column)."""

@final
class StreamEstimator:
    """The live estimator of a SETUP.toml's labelled tracks fed by events, the core of
    `replay_streams`, for a Python control loop: `start(t0)`, then, in the order they reach
    the controller, `input(t, inputs)` (the inputs held from `t` on) and `image(t, ids, xy,
    z)` (an image taken at `t`, fused at its exposure time even when it comes late, through
    `[estimator] history`). A track is born at its first observation (which needs a depth),
    goes on predicted while occluded, dies when reconstructed out of the image; an empty
    label is an unlabelled detection given to a live track by re-acquisition
    (`[association]`). Driven over a recording's streams as the replay does, it gives
    `replay_streams`'s estimates bit for bit. With the filter (`ekf`, `ekf:<scheme>`, the
    setup's `[noise]`), every track has a covariance (`sigma`, `covariance`), may be born
    without a depth (at `[noise] birth_depth`), and re-acquisition gates by the Mahalanobis
    distance. Raises VislinkError with the reason (the track's label, the time)."""

    def __new__(
        cls,
        setup: _Path,
        scheme: Optional[str] = None,
        substeps: Optional[int] = None,
        future: str = "advance",
    ) -> "StreamEstimator":
        """The estimator of the setup's robot, camera (a calibrated camera's raw image
        decides what is in view), scheme, sub-steps per stretch, twist mode, history and
        association settings; `scheme` and `substeps` override the setup's. `future` is the
        policy for an image stamped after the present: "advance" (integrate the held inputs
        up to it, as the stream replay does) or "refuse" (raise). An event before `start`'s
        `t0` or at a non-finite time is refused; reads before `start` raise
        NotInitializedError."""
    def start(
        self,
        t0: float,
        configuration: Optional[_Floats] = None,
        logged: Optional[Dict[str, float]] = None,
    ) -> None:
        """Starts at `t0` with no track and zero inputs, in `configuration` (None: the
        setup robot's start), the entries named in `logged` replaced (`{"pan": 0.1}`)."""
    def input(
        self, t: float, inputs: _Floats, logged: Optional[Dict[str, float]] = None
    ) -> None:
        """The robot's inputs from `t` on (the held ones are integrated up to `t` first);
        `logged` re-anchors configuration entries by name, as INPUTS.csv's `pan`."""
    def image(
        self,
        t: float,
        ids: Union[str, Sequence[str]],
        xy: npt.ArrayLike,
        z: Optional[_Floats] = None,
    ) -> Dict[str, Any]:
        """The image taken at `t`: labels `ids` (empty: unlabelled; one label as a str),
        feature states `xy` ((N, 2), one point as (2,), none as []; pixels relative to the
        principal point; a calibrated camera's `raw_to_state`), depths `z` (N, NaN where
        unknown). Returns `{"fused", "born",
        "late", "too_old", "associated", "unassigned", "flagged"}`. A failed image changes nothing."""
    def inputs(self, table: _Floats) -> None:
        """Input events in one call: rows `[t, u_1, ..., u_m]`, as `input` in a loop."""
    def advance(self, t: float) -> None:
        """Integrates the held inputs up to `t`, to read the estimate there."""
    @property
    def ids(self) -> List[str]:
        """The live tracks' labels, in birth order (the rows of `state`)."""
    @property
    def state(self) -> npt.NDArray[np.float64]:
        """The live tracks' `(X, Y, z)`, one row per track (a new N x 3 array)."""
    def track(self, id: str) -> Optional[npt.NDArray[np.float64]]:
        """The state `[X, Y, z]` of the live track `id`, or None."""
    @property
    def tracks(self) -> List[Dict[str, Any]]:
        """The live tracks: `{"id", "born", "last_seen", "associated"}` each, in birth
        order. EST.csv's `measured` at an input row is `last_seen` after the previous row."""
    @property
    def time(self) -> float:
        """The estimator's present, s."""
    @property
    def configuration(self) -> npt.NDArray[np.float64]:
        """The robot's configuration at the present (a new array)."""
    @property
    def sigma(self) -> Optional[npt.NDArray[np.float64]]:
        """With the filter, every live track's 1-sigma `[σ_X, σ_Y, σ_z]` (px, px, m), one
        row per track in birth order; None for the plain schemes."""
    @property
    def covariance(self) -> Optional[npt.NDArray[np.float64]]:
        """With the filter, the covariance of `state` flattened by track (3N x 3N); None
        for the plain schemes."""
    @property
    def counters(self) -> Dict[str, int]:
        """`images`, `late_images`, `too_old_images`, `births`, `deaths`, `associated`,
        `unassigned`, `flagged` (the filter's fault test) so far."""
    @property
    def last_association(self) -> Dict[str, Any]:
        """The last image with unlabelled detections: `{"t": t, "detections": [(label,
        distance_px) or None, ...]}`, one entry per unlabelled detection in order."""

@final
class CalibratedCamera:
    """A calibrated camera: focal lengths `fx, fy` and principal point `u0, v0` (pixels;
    OpenCV's and ROS's `fx, fy, cx, cy`), a lens model and optionally the image size.

    Lens models (`d`, the coefficients in OpenCV's and ROS's order): `"none"` (no
    coefficients), `"plumb_bob"` (`[k1, k2, p1, p2, k3]`, OpenCV's default model) and
    `"equidistant"` (`[k1, k2, k3, k4]`, OpenCV's fisheye).

    Coordinates: raw pixels `(u, v)` as the camera records them; undistorted normalized
    `(x, y) = (X/Z, Y/Z)`; the feature state `(X, Y) = (fx x, fx y)` that vislink's
    estimates are written in. Every conversion takes an N x 2 (or N x 3) array, or one point
    of 2 (or 3) values, and returns the same shape. A point the model cannot handle (behind
    the camera, outside the region where the lens is invertible, not finite) raises
    VislinkError naming the point (its row index, from 0, and its coordinates) and the
    reason."""

    def __new__(
        cls,
        fx: float,
        fy: float,
        u0: float,
        v0: float,
        model: str = "none",
        d: Sequence[float] = ...,
        width: Optional[float] = None,
        height: Optional[float] = None,
    ) -> "CalibratedCamera":
        """A camera of these intrinsics and lens, with the image `[0, width) x [0, height)`
        if both are given (the lens's trusted region is then cut at the farthest image
        corner). Raises VislinkError for a non-positive focal length, a coefficient that is
        not finite, the wrong number of coefficients or an unknown model."""
    @staticmethod
    def from_camera_info(path: _Path) -> "CalibratedCamera":
        """The camera of a ROS camera_info YAML file (`camera_calibration`'s format, as a
        setup's `[camera] calibration` reads it). Raises VislinkError with the file, line
        and key of what is wrong."""
    @property
    def fx(self) -> float:
        """The horizontal focal length, pixels."""
    @property
    def fy(self) -> float:
        """The vertical focal length, pixels."""
    @property
    def u0(self) -> float:
        """The principal point's column, pixels."""
    @property
    def v0(self) -> float:
        """The principal point's row, pixels."""
    @property
    def model(self) -> str:
        """The lens model: `"none"`, `"plumb_bob"` or `"equidistant"`."""
    @property
    def coefficients(self) -> npt.NDArray[np.float64]:
        """The lens's coefficients, in the order of `d`."""
    @property
    def image_size(self) -> Optional[Tuple[float, float]]:
        """`(width, height)`, pixels, or None if unknown."""
    def project(self, points: _Floats) -> npt.NDArray[np.float64]:
        """Raw pixels `(u, v)` (N x 2) of camera-frame points `(X, Y, Z)` (N x 3, metres,
        `Z > 0`), through the lens: OpenCV's `projectPoints` with zero pose."""
    def undistort(self, uv: _Floats) -> npt.NDArray[np.float64]:
        """Undistorted normalized coordinates `(x, y)` (N x 2) of raw pixels `(u, v)`:
        OpenCV's `undistortPoints` (a Newton inverse converged to about 1e-15)."""
    def distort(self, xy: _Floats) -> npt.NDArray[np.float64]:
        """Raw pixels `(u, v)` (N x 2) of undistorted normalized coordinates `(x, y)`."""
    def raw_to_state(self, uv: _Floats) -> npt.NDArray[np.float64]:
        """Feature states `(X, Y) = (fx x, fx y)` (N x 2) of raw pixels `(u, v)`."""
    def state_to_raw(self, states: _Floats) -> npt.NDArray[np.float64]:
        """Raw pixels `(u, v)` (N x 2) of feature states `(X, Y)`."""
    def is_visible(self, uv: _Floats) -> npt.NDArray[np.bool_]:
        """Whether each raw pixel is inside the image `[0, width) x [0, height)` (always
        True for finite pixels when the image size is unknown): N bools."""

def simulate(
    scenario: Optional[_Path] = None, bundled: Optional[str] = None
) -> List[Dict[str, Any]]:
    """Runs every scheme and baseline of a scenario (a file, a bundled name, or by default
    the bundled `paper`) in closed loop, as `vislink simulate` does: one dict per run, the
    objects of its `summary.json` (NaN metrics are None). Releases the GIL."""

@final
class Estimator:
    """The live estimator of a SETUP.toml's image points with their depths. The state is
    `X1, Y1, Z1, X2, ...` (pixels relative to the principal point, depths in metres).
    Every control period: `predict(inputs, period)`, then, when an image came,
    `measure(state)` with NaN where nothing was measured."""

    def __new__(
        cls,
        setup: _Path,
        points: int,
        scheme: Optional[str] = None,
        substeps: Optional[int] = None,
    ) -> "Estimator": ...
    @staticmethod
    def with_feature(
        feature: Any,
        robot: Any,
        scheme: str,
        substeps: int = 10,
        twist: str = "varying",
        **robot_params: Any,
    ) -> "Estimator":
        """The estimator of a feature written in Python: an object with `dim` (int) and
        `interaction(state)` (a dim x 6 array); optionally `rate(state, twist)` (dim
        values; twist = [Vx, Vy, Vz, Wx, Wy, Wz], camera frame; without it the rate is
        `interaction(state) @ twist`, formed by the binding), `hidden` (indices of the
        components the image does not measure), `names` and `check_state(state)` (raising
        on a state outside the feature's domain) and `displace(state, motion)` (the state
        after the camera's rigid motion `motion`, a 4 x 4 matrix: the new camera pose in the
        old camera frame; what `exact` and `held-twist` need). `robot` is a robot kind's
        name with its parameters, or a robot written in Python: `inputs` and
        `configuration` (lists of names), `jacobian(q)` (the 6 x m camera Jacobian),
        `advance(q, q_dot, dt)`, and optionally `camera_pose(q)` (a 4 x 4 matrix). Each
        evaluation of the rate is one Python call for the whole feature, numpy arrays in
        and out (see examples/numpy_feature.py); the methods are looked up once, when the
        estimator is built, and each call gets new arrays (a method may keep them). An exception raised there is the
        `__cause__` of the VislinkError raised."""
    @property
    def dim(self) -> int:
        """The state's dimension (3 n for points; a Python feature's dim)."""
    @staticmethod
    def from_names(
        robot: str,
        points: int,
        scheme: str,
        f: float,
        substeps: int = 1,
        twist: str = "varying",
        **robot_params: Any,
    ) -> "Estimator":
        """The estimator of `points` points on the robot kind `robot` with its `[robot]`
        parameters, a camera of focal length `f` (px) and the scheme `scheme`, without a
        setup file."""
    def initialize(
        self, t: float, state: _Floats, configuration: Optional[_Floats] = None
    ) -> None:
        """Starts at time `t` from a full state (`3 n` values); `configuration` None is the
        setup robot's start."""
    def predict(self, inputs: _Floats, period: float) -> None:
        """One control period of `period` s under the robot's `inputs`."""
    def predict_many(
        self, inputs: _Floats, periods: Union[float, _Floats]
    ) -> npt.NDArray[np.float64]:
        """`k` control periods in one call: `inputs` k x m (one row per period), `periods`
        k durations or one; returns the states after each period, k x dim."""
    def measure(self, state: _Floats) -> None:
        """Re-anchors the given components (`3 n` values, NaN where not measured)."""
    def set_configuration(self, configuration: _Floats) -> None:
        """Replaces the robot's configuration by a measured one."""
    @property
    def state(self) -> npt.NDArray[np.float64]:
        """The state at the current time (a copy); NotInitializedError before
        `initialize`."""
    @property
    def configuration(self) -> npt.NDArray[np.float64]:
        """The robot's configuration at the current time (a copy)."""
    @property
    def time(self) -> float:
        """The current time (s)."""
    @property
    def initialized(self) -> bool: ...
    @property
    def points(self) -> int: ...
    @property
    def inputs(self) -> int:
        """The robot's inputs per period."""
    @property
    def substeps(self) -> int: ...
    @property
    def status(self) -> Dict[str, Any]:
        """`{"health": "valid"}`, `{"health": "out-of-view", "point": i, "since": t}` or
        `{"health": "invalid", "since": t, "reason": text}`."""

@final
class Filter:
    """The live filter of a SETUP.toml's points (`ekf`, `ekf:<scheme>`, or any plain
    scheme), with the setup's `[noise]` table, as `vislink replay --scheme ekf` runs it.
    May be shared between threads (its calls are serialized by a lock); every read before
    `initialize` raises NotInitializedError."""

    def __new__(
        cls,
        setup: _Path,
        points: int,
        scheme: Optional[str] = None,
        substeps: Optional[int] = None,
    ) -> "Filter": ...
    @staticmethod
    def with_feature(
        feature: Any,
        robot: Any,
        scheme: str = "ekf",
        substeps: int = 10,
        twist: str = "varying",
        noise: Optional[Dict[str, Any]] = None,
        **robot_params: Any,
    ) -> "Filter":
        """The filter of a feature written in Python (the contract of
        `Estimator.with_feature`); `noise` holds a setup's `[noise]` keys (`features_px`,
        `inputs_rel`, `depth_rel`, `false_alarm`), required for the filter."""
    def initialize(
        self, t: float, state: _Floats, configuration: Optional[_Floats] = None
    ) -> None: ...
    def predict(self, inputs: _Floats, period: float) -> None: ...
    def measure(self, state: _Floats) -> Dict[str, Any]:
        """Fuses the given components (NaN where not measured): `{"flagged": k, "nis": x}`."""
    def set_configuration(self, configuration: _Floats) -> None: ...
    @property
    def state(self) -> npt.NDArray[np.float64]: ...
    @property
    def sigma(self) -> npt.NDArray[np.float64]:
        """The 1-sigma of every component, EST.csv's `sigma...` columns."""
    @property
    def covariance(self) -> Optional[npt.NDArray[np.float64]]: ...
    @property
    def configuration(self) -> npt.NDArray[np.float64]: ...
    @property
    def time(self) -> float: ...
    @property
    def initialized(self) -> bool: ...
    @property
    def points(self) -> int: ...

@final
class Tracker:
    """The image front end of a SETUP.toml's camera (`vislink track` live): `input(t,
    twist)` (the camera's body twist held from `t` on), then `frame(t, image, depth)` at
    each image and `missing_frame(t)` for one that does not come. Each Lucas-Kanade search
    starts where the reconstruction predicts the point; a blackout's tracks are
    reconstructed, and given their labels back by appearance when the image returns.
    Raises VislinkError with the reason (the argument, the key, the time)."""

    def __new__(cls, setup: _Path) -> "Tracker":
        """The front end of the setup's camera (`[robot] kind = "camera"`, `[camera]`, its
        scheme), its `[tracker]` table over the defaults (depth in millimetres unless
        `depth_scale` says otherwise)."""
    def input(self, t: float, twist: _Floats) -> None:
        """The camera's body twist `[vx, vy, vz, wx, wy, wz]` (m/s, rad/s, its optical frame)
        from `t` on."""
    def frame(
        self,
        t: float,
        image: npt.NDArray[np.uint8],
        depth: Optional[npt.NDArray[np.uint16]] = None,
    ) -> Dict[str, Any]:
        """The image taken at `t` (height x width, uint8 grey) with its registered depth
        (the same shape, uint16, the sensor's unit, 0 where unknown): every live track's
        row at `t`, as columns "id" and "source" ("tracked", "predicted", "reacquired";
        lists of str), "u", "v" (raw pixels), "z" (m), "sigma_u", "sigma_v" (px, NaN
        without the filter; float64 arrays)."""
    def image_instant(self, t: float) -> float:
        """The instant, on the inputs' clock, at which the frame stamped `t` is whole:
        `t + time_offset + readout/2` (the setup's `[camera]`). Give the inputs up to it
        before the frame."""
    def missing_frame(self, t: float) -> Dict[str, Any]:
        """A frame that does not come at `t`: every live track reconstructed there, as
        `frame`'s columns."""
    def counters(self) -> Dict[str, int]:
        """The counts so far: frames, blackout_frames, blank, frozen, gaps, births, tracked,
        lost_in_view, reacquired, retired."""
