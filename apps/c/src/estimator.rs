//! The live estimator behind an opaque handle: the points of a SETUP.toml's camera on its
//! robot, integrated by its scheme, for a C control loop.

use crate::error::{self, BindingError, VislinkStatus, fail};
use crate::handles::{self, Handles};
use crate::pointers::{self, expect_len, write_values};
use std::ffi::c_char;
use vislink_core::text::ShortNumber;
use vislink_core::{CoreError, EstimateStatus, Estimator, Reconstructor};
use vislink_registry::Registry;
use vislink_replay::{LiveArgument, LivePoints, ReplayError, ReplaySetup, live_points};

/// A live estimator of `points` image points with their depths (opaque to C).
///
/// Created by `vislink_estimator_new`, owned by the caller from then on and freed by
/// `vislink_estimator_free`. What the caller holds is a tagged token of the binding's
/// registry of live handles, never dereferenced: a freed, doubly freed or made-up handle is
/// refused with `VISLINK_STATUS_INVALID_HANDLE`. Calls on one handle from several threads are
/// serialized by its own lock. The calls of a control period allocate nothing.
pub struct VislinkEstimator {
    /// Set when a call panicked: the estimator may be half-updated, so it is not used again.
    poisoned: bool,
    live: LiveEstimator,
}

// A handle may move between threads (one at a time): the feature, robot and scheme traits
// require `Send`, and this fails to compile if the handle ever stops being `Send`.
const _: fn() = || {
    fn movable_between_threads<T: Send>() {}
    movable_between_threads::<VislinkEstimator>();
};

/// The live handles.
static ESTIMATORS: Handles<VislinkEstimator> = Handles::new();

/// The estimator and the buffers its calls reuse.
struct LiveEstimator {
    estimator: Estimator,
    points: usize,
    /// The setup robot's starting configuration, for an initialization that gives none.
    start: Vec<f64>,
    /// A measurement's values and mask, in the state's layout (`X1, Y1, Z1, X2, ...`).
    values: Vec<f64>,
    mask: Vec<bool>,
    /// The state, configuration and time before a prediction, to restore when its end
    /// state is refused.
    before: Vec<f64>,
    before_configuration: Vec<f64>,
    /// The interaction matrix at a predicted state (`3 n x 6`), to check that the link can
    /// still be evaluated there.
    interaction: Vec<f64>,
    /// Set when a prediction was refused for its end state: since when, and why. The
    /// estimate is invalid until the next initialization, as after a failed integration.
    refused: Option<(f64, String)>,
}

/// The health of the live estimate (`VislinkEstimateStatus::health`).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VislinkHealth {
    /// The estimate is valid and every reconstructed point is in the image.
    Valid = 0,
    /// The estimate is valid but a reconstructed point is outside the image (only with the
    /// setup's `[camera] image_size`): the real point would not be seen there either.
    OutOfView = 1,
    /// A prediction failed (a point crossed `z = 0`, a scheme did not converge): the
    /// estimate is invalid until the next `vislink_estimator_initialize`.
    Invalid = 2,
}

/// The live estimate's health, as `vislink_estimator_status` writes it.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VislinkEstimateStatus {
    /// Valid, out of view or invalid.
    pub health: VislinkHealth,
    /// Out of view: the first point outside the image, from 0; otherwise 0.
    pub point: usize,
    /// Out of view: since when (s) some point has been outside the image. Invalid: the time
    /// (s) of the period whose prediction failed. Valid: NaN.
    pub since: f64,
}

/// The sizes of a live estimator's buffers (`vislink_estimator_info`).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct VislinkEstimatorInfo {
    /// Points `n`: `features` buffers hold `2 n` values, `depths` buffers `n`, the state
    /// `3 n`.
    pub points: usize,
    /// The robot's inputs per control period (Super-Scout: 3, `v, omega, varpi`; free
    /// camera: 6, `vx, vy, vz, wx, wy, wz`).
    pub inputs: usize,
    /// The robot's configuration (Super-Scout: 4, `x, y, theta, pan`; free camera: 7,
    /// `tx, ty, tz, qw, qx, qy, qz`).
    pub configuration: usize,
    /// Sub-steps per control period.
    pub substeps: usize,
}

/// A refusal of the shared builder in the C declaration's terms: its argument names, the
/// unsupported setups as `VISLINK_STATUS_UNSUPPORTED`.
fn live_error(error: ReplayError) -> BindingError {
    match error {
        ReplayError::LiveArgument { argument, message } => BindingError::invalid(
            match argument {
                LiveArgument::Points => "points",
                LiveArgument::Scheme => "scheme_or_null",
                LiveArgument::Substeps => "substeps_or_0",
            },
            message,
        ),
        ReplayError::LiveUnsupported(message) => BindingError::Unsupported(message),
        other => BindingError::Replay(other),
    }
}

impl LiveEstimator {
    /// The estimator of the setup at `setup_path` for `points` points.
    fn create(
        setup_path: &std::path::Path,
        points: usize,
        scheme: Option<String>,
        substeps: usize,
    ) -> Result<LiveEstimator, BindingError> {
        // The sizes are refused before the setup is read; 0 sub-steps are the setup's.
        let substeps = (substeps != 0).then_some(substeps);
        vislink_replay::check_live_points(points).map_err(live_error)?;
        vislink_replay::check_live_substeps(substeps).map_err(live_error)?;
        let setup = ReplaySetup::from_file_with(setup_path, &Registry::builtin())?;
        let LivePoints {
            estimator, start, ..
        } = live_points(&setup, points, scheme.as_deref(), substeps).map_err(live_error)?;
        let configuration = start.len();
        Ok(LiveEstimator {
            estimator,
            points,
            start,
            values: vec![0.0; 3 * points],
            mask: vec![false; 3 * points],
            before: vec![0.0; 3 * points],
            before_configuration: vec![0.0; configuration],
            interaction: vec![0.0; 18 * points],
            refused: None,
        })
    }

    /// Refuses a getter before the first initialization.
    fn initialized(&self) -> Result<(), BindingError> {
        if self.estimator.is_initialized() {
            Ok(())
        } else {
            Err(self.refused(CoreError::NotInitialized))
        }
    }

    /// Refuses a prediction or a measurement while a refused prediction has left the
    /// estimate invalid.
    fn usable(&self) -> Result<(), BindingError> {
        match &self.refused {
            None => Ok(()),
            Some((since, reason)) => Err(self.refused(CoreError::EstimateInvalid {
                since: *since,
                reason: reason.clone(),
            })),
        }
    }

    /// Predicts one period and refuses an end state the link cannot go on from: a state or
    /// configuration that is not finite, or one whose interaction matrix is not (a point
    /// pushed to `X = 1e301` px by an input of `1e300` m/s, whose `X²` overflows). The
    /// estimate is then restored to where it was and marked invalid since the period's
    /// start, as after a failed integration.
    fn predict(&mut self, inputs: &[f64], period: f64) -> Result<(), BindingError> {
        self.usable()?;
        let start = self.estimator.time();
        if self.estimator.is_initialized() {
            self.before.copy_from_slice(self.estimator.state());
            self.before_configuration
                .copy_from_slice(self.estimator.configuration());
        }
        self.estimator
            .predict(inputs, period)
            .map_err(|e| self.refused(e))?;
        let Err(reason) = self.check_end_state() else {
            return Ok(());
        };
        let message = reason.describe(self.estimator.feature());
        self.estimator
            .initialize(start, &self.before, &self.before_configuration)
            .map_err(|e| self.refused(e))?;
        let text = format!(
            "the prediction from t = {} s would leave the estimate where the link cannot be \
             evaluated ({message}); the estimate is restored to t = {} s and invalid until \
             the next vislink_estimator_initialize",
            ShortNumber(start),
            ShortNumber(start)
        );
        self.refused = Some((start, message));
        Err(BindingError::Estimator {
            source: reason,
            message: text,
        })
    }

    /// Whether the link can go on from the estimator's state: state and configuration
    /// finite, and the interaction matrix there finite.
    fn check_end_state(&mut self) -> Result<(), CoreError> {
        let non_finite = |what, values: &[f64]| {
            values
                .iter()
                .position(|v| !v.is_finite())
                .map_or(Ok(()), |index| {
                    Err(CoreError::NonFinite {
                        what,
                        index,
                        value: values[index],
                    })
                })
        };
        non_finite("state", self.estimator.state())?;
        non_finite("configuration", self.estimator.configuration())?;
        self.estimator
            .feature()
            .interaction(self.estimator.state(), &mut self.interaction)?;
        non_finite("interaction matrix", &self.interaction)
    }

    /// The estimator's error, in the feature's terms.
    fn refused(&self, source: CoreError) -> BindingError {
        let message = source.describe(self.estimator.feature());
        BindingError::Estimator { source, message }
    }

    fn initialize(
        &mut self,
        t: f64,
        features: &[f64],
        depths: &[f64],
        configuration: Option<&[f64]>,
    ) -> Result<(), BindingError> {
        expect_len("features_length", 2 * self.points, features.len())?;
        expect_len("depths_length", self.points, depths.len())?;
        let configuration = configuration.unwrap_or(&self.start);
        let expected = self.estimator.kinematics().configuration_dim();
        expect_len("configuration_length", expected, configuration.len())?;
        self.refused = None;
        for ((state, xy), z) in self
            .values
            .chunks_exact_mut(3)
            .zip(features.chunks_exact(2))
            .zip(depths)
        {
            state.copy_from_slice(&[xy[0], xy[1], *z]);
        }
        self.estimator
            .initialize(t, &self.values, configuration)
            .map_err(|e| self.refused(e))
    }

    /// Re-anchors the components `offset..offset + width` of every point flagged in
    /// `flags` (every point without flags) to `values` (`width` per point).
    fn reanchor(
        &mut self,
        values: &[f64],
        flags: Option<&[u8]>,
        (offset, width): (usize, usize),
        (values_what, flags_what): (&'static str, &'static str),
    ) -> Result<(), BindingError> {
        expect_len(values_what, width * self.points, values.len())?;
        if let Some(flags) = flags {
            expect_len(flags_what, self.points, flags.len())?;
        }
        self.usable()?;
        self.values.copy_from_slice(self.estimator.state());
        self.mask.fill(false);
        let mut any = false;
        for (i, given) in values.chunks_exact(width).enumerate() {
            let seen = flags.is_none_or(|f| f[i] != 0);
            any |= seen;
            for (k, v) in given.iter().enumerate() {
                self.values[3 * i + offset + k] = *v;
                self.mask[3 * i + offset + k] = seen;
            }
        }
        if !any {
            // Nothing given: nothing to re-anchor (a multistep scheme keeps its history).
            return match self.estimator.is_initialized() {
                true => Ok(()),
                false => Err(self.refused(CoreError::NotInitialized)),
            };
        }
        self.estimator
            .reanchor(&self.values, &self.mask)
            .map_err(|e| self.refused(e))
    }
}

/// Finds the live handle `handle` in the registry and runs `body` on its estimator inside
/// the boundary's guard, under the handle's lock.
fn with_live(
    handle: *const VislinkEstimator,
    body: impl FnOnce(&mut LiveEstimator) -> Result<(), BindingError>,
) -> VislinkStatus {
    if handle.is_null() {
        return fail(&BindingError::NullPointer("estimator"));
    }
    let slot = match ESTIMATORS.get(handle.addr(), "estimator") {
        Ok(slot) => slot,
        Err(error) => return fail(&error),
    };
    handles::with(&slot, |VislinkEstimator { poisoned, live }| {
        error::guard_poisoning(poisoned, || body(live))
    })
}

/// Like [`with_live`] for a call that only reads the estimator.
fn with_live_ref(
    handle: *const VislinkEstimator,
    body: impl FnOnce(&LiveEstimator) -> Result<(), BindingError>,
) -> VislinkStatus {
    with_live(handle, |live| body(live))
}

/// Creates a live estimator of `points` image points (with their depths) from the setup at
/// `setup_path` (a SETUP.toml, as `vislink replay` reads it: its `[robot]`, `[camera]` and
/// `[estimator]` scheme, sub-steps and twist mode; its `[feature]` must be `points`, the
/// default). `scheme_or_null` replaces the setup's scheme when not null (a plain scheme:
/// `euler`, `rk4`, `abm4`, `bdf4`, `held-twist`, `exact`, ...); `substeps_or_0` replaces its
/// sub-steps when not 0.
///
/// On success `*out` is the new handle, owned by the caller, to be freed once with
/// `vislink_estimator_free`; on failure `*out` is NULL. This call allocates (once); the
/// calls of a control period do not. The handle is not yet initialized.
///
/// # Safety
/// `setup_path` is null or a NUL-terminated string; `scheme_or_null` is null or a
/// NUL-terminated string; `out` is null or points to a writable `VislinkEstimator *`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vislink_estimator_new(
    setup_path: *const c_char,
    points: usize,
    scheme_or_null: *const c_char,
    substeps_or_0: usize,
    out: *mut *mut VislinkEstimator,
) -> VislinkStatus {
    if out.is_null() || !out.is_aligned() {
        return fail(&BindingError::NullPointer("out"));
    }
    // SAFETY: `out` is non-null, aligned and (the caller guarantees) writable.
    unsafe { out.write(std::ptr::null_mut()) };
    error::guard(|| {
        // SAFETY: forwarded from this function's contract.
        let (path, scheme) = unsafe {
            (
                pointers::path(setup_path, "setup_path")?,
                pointers::optional_name(scheme_or_null, "scheme_or_null")?,
            )
        };
        let live = LiveEstimator::create(&path, points, scheme, substeps_or_0)?;
        let token = ESTIMATORS.insert(VislinkEstimator {
            poisoned: false,
            live,
        })?;
        // SAFETY: as above; the handle (a token, never dereferenced) passes to the caller.
        unsafe { out.write(std::ptr::without_provenance_mut(token)) };
        Ok(())
    })
}

/// Frees a handle from `vislink_estimator_new`; NULL is ignored (`VISLINK_STATUS_OK`). A
/// handle already freed (a double free), or one `vislink_estimator_new` did not create, is
/// refused with `VISLINK_STATUS_INVALID_HANDLE` and nothing happens; so is any later call
/// with a freed handle.
///
/// # Safety
/// None beyond the C types: the handle is looked up in the binding's registry, never
/// dereferenced.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vislink_estimator_free(estimator: *mut VislinkEstimator) -> VislinkStatus {
    if estimator.is_null() {
        return VislinkStatus::Ok;
    }
    error::guard(|| {
        let slot = ESTIMATORS.remove(estimator.addr(), "estimator")?;
        // Dropped outside the registry's lock; another thread still in a call on this
        // handle holds its own share, and the estimator is dropped when that call ends.
        drop(slot);
        Ok(())
    })
}

/// Writes the sizes of the estimator's buffers to `*info`.
///
/// # Safety
/// `estimator` may be any value (it is looked up, never dereferenced); `info` is null or points to a writable
/// `VislinkEstimatorInfo`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vislink_estimator_info(
    estimator: *const VislinkEstimator,
    info: *mut VislinkEstimatorInfo,
) -> VislinkStatus {
    // SAFETY: forwarded from this function's contract.
    unsafe {
        with_live_ref(estimator, |live| {
            if info.is_null() || !info.is_aligned() {
                return Err(BindingError::NullPointer("info"));
            }
            let kinematics = live.estimator.kinematics();
            let value = VislinkEstimatorInfo {
                points: live.points,
                inputs: kinematics.input_dim(),
                configuration: kinematics.configuration_dim(),
                substeps: live.estimator.config().substeps,
            };
            // SAFETY: non-null, aligned and (the caller guarantees) writable.
            info.write(value);
            Ok(())
        })
    }
}

/// Starts (or restarts) the estimation at time `t` (s) from a full image: `features` holds
/// the `2 n` pixel coordinates `X1, Y1, X2, Y2, ...` (relative to the principal point) and
/// `depths` the `n` depths `Z1, Z2, ...` (m, positive). `configuration_or_null` is the
/// robot's configuration (`configuration_length` values, see `VislinkEstimatorInfo`); NULL
/// starts from the setup robot's own start (zeros for the Super-Scout, the identity pose for
/// the free camera) and then `configuration_length` must be 0.
///
/// # Safety
/// `estimator` may be any value (it is looked up, never dereferenced); every pointer is null or points to as many
/// doubles as its length says.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vislink_estimator_initialize(
    estimator: *mut VislinkEstimator,
    t: f64,
    features: *const f64,
    features_length: usize,
    depths: *const f64,
    depths_length: usize,
    configuration_or_null: *const f64,
    configuration_length: usize,
) -> VislinkStatus {
    // SAFETY: forwarded from this function's contract.
    unsafe {
        with_live(estimator, |live| {
            let features = pointers::input(features, features_length, "features")?;
            let depths = pointers::input(depths, depths_length, "depths")?;
            let configuration = if configuration_or_null.is_null() {
                expect_len("configuration_length", 0, configuration_length)?;
                None
            } else {
                Some(pointers::input(
                    configuration_or_null,
                    configuration_length,
                    "configuration_or_null",
                )?)
            };
            live.initialize(t, features, depths, configuration)
        })
    }
}

/// Predicts one control period of `period` seconds under the robot's `inputs` held over it
/// (`inputs_length` values, see `VislinkEstimatorInfo`): the points and their depths move
/// from `t_k` to `t_k + period`. Call it every period, image or not; then, when an image
/// came, `vislink_estimator_measure`. Allocates nothing. On failure nothing changes; a
/// failure inside the integration marks the estimate invalid (see
/// `vislink_estimator_status`), and so does an end state the link cannot go on from (a
/// state, configuration or interaction matrix that is not finite, e.g. a point pushed to
/// `X = 4e301` px by `vx = 1e300`): refused at this call with `VISLINK_STATUS_ESTIMATOR`, the
/// state left as it was, invalid until the next `vislink_estimator_initialize`.
///
/// # Safety
/// `estimator` may be any value (it is looked up, never dereferenced); `inputs` is null or points to `inputs_length`
/// doubles.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vislink_estimator_predict(
    estimator: *mut VislinkEstimator,
    inputs: *const f64,
    inputs_length: usize,
    period: f64,
) -> VislinkStatus {
    // SAFETY: forwarded from this function's contract.
    unsafe {
        with_live(estimator, |live| {
            let inputs = pointers::input(inputs, inputs_length, "inputs")?;
            let expected = live.estimator.kinematics().input_dim();
            expect_len("inputs_length", expected, inputs_length)?;
            live.predict(inputs, period)
        })
    }
}

/// Re-anchors the points seen in an image: `features` holds the `2 n` measured pixel
/// coordinates `X1, Y1, X2, Y2, ...`; `visible_or_null`, when not NULL, holds `n` flags
/// (non-zero: point `i` was seen; the coordinates of an unseen point are ignored), and then
/// `visible_length` is `n`; NULL means every point was seen (`visible_length` 0). The depths
/// keep their reconstructed values. An image where no point was seen changes nothing.
/// Allocates nothing.
///
/// # Safety
/// `estimator` may be any value (it is looked up, never dereferenced); `features` is null or points to `features_length`
/// doubles; `visible_or_null` is null or points to `visible_length` bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vislink_estimator_measure(
    estimator: *mut VislinkEstimator,
    features: *const f64,
    features_length: usize,
    visible_or_null: *const u8,
    visible_length: usize,
) -> VislinkStatus {
    // SAFETY: forwarded from this function's contract.
    unsafe {
        with_live(estimator, |live| {
            let features = pointers::input(features, features_length, "features")?;
            let visible = if visible_or_null.is_null() {
                expect_len("visible_length", 0, visible_length)?;
                None
            } else {
                Some(pointers::input(
                    visible_or_null,
                    visible_length,
                    "visible_or_null",
                )?)
            };
            live.reanchor(
                features,
                visible,
                (0, 2),
                ("features_length", "visible_length"),
            )
        })
    }
}

/// Re-anchors measured depths (a depth sensor, a pose estimate): `depths` holds the `n`
/// depths `Z1, Z2, ...` (m); `known_or_null`, when not NULL, holds `n` flags (non-zero:
/// depth `i` was measured; the others are ignored), and then `known_length` is `n`; NULL
/// means every depth was measured (`known_length` 0). The image coordinates keep their
/// values. Call it after `vislink_estimator_measure` when both came at the same instant.
/// Allocates nothing.
///
/// # Safety
/// `estimator` may be any value (it is looked up, never dereferenced); `depths` is null or points to `depths_length`
/// doubles; `known_or_null` is null or points to `known_length` bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vislink_estimator_measure_depths(
    estimator: *mut VislinkEstimator,
    depths: *const f64,
    depths_length: usize,
    known_or_null: *const u8,
    known_length: usize,
) -> VislinkStatus {
    // SAFETY: forwarded from this function's contract.
    unsafe {
        with_live(estimator, |live| {
            let depths = pointers::input(depths, depths_length, "depths")?;
            let known = if known_or_null.is_null() {
                expect_len("known_length", 0, known_length)?;
                None
            } else {
                Some(pointers::input(
                    known_or_null,
                    known_length,
                    "known_or_null",
                )?)
            };
            live.reanchor(depths, known, (2, 1), ("depths_length", "known_length"))
        })
    }
}

/// Replaces the robot's configuration by a measured one (`configuration_length` values, see
/// `VislinkEstimatorInfo`; e.g. the Super-Scout's `x, y, theta, pan` with the pan encoder's
/// reading). Read the current one with `vislink_estimator_configuration` to change a single
/// entry. Allocates nothing.
///
/// # Safety
/// `estimator` may be any value (it is looked up, never dereferenced); `configuration` is null or points to
/// `configuration_length` doubles.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vislink_estimator_set_configuration(
    estimator: *mut VislinkEstimator,
    configuration: *const f64,
    configuration_length: usize,
) -> VislinkStatus {
    // SAFETY: forwarded from this function's contract.
    unsafe {
        with_live(estimator, |live| {
            let q = pointers::input(configuration, configuration_length, "configuration")?;
            let expected = live.estimator.kinematics().configuration_dim();
            expect_len("configuration_length", expected, q.len())?;
            live.estimator
                .set_configuration(q)
                .map_err(|e| live.refused(e))
        })
    }
}

/// What a reader of the estimate writes: the image points' `X, Y`, their depths, the whole
/// state or the robot's configuration. The one home of the state's layout
/// (`X1, Y1, Z1, X2, ...`) for the readers.
#[derive(Debug, Clone, Copy)]
enum Reading {
    /// `X1, Y1, X2, Y2, ...` (`2 n` values).
    Features,
    /// `Z1, Z2, ...` (`n` values).
    Depths,
    /// `X1, Y1, Z1, X2, ...` (`3 n` values).
    State,
    /// The robot's configuration.
    Configuration,
}

impl Reading {
    /// The values this reading picks from the estimator, in order.
    fn values(self, live: &LiveEstimator) -> impl ExactSizeIterator<Item = f64> + '_ {
        let state = live.estimator.state();
        let (source, count, index): (&[f64], usize, fn(usize) -> usize) = match self {
            Reading::Features => (state, 2 * live.points, |i| 3 * (i / 2) + i % 2),
            Reading::Depths => (state, live.points, |i| 3 * i + 2),
            Reading::State => (state, state.len(), |i| i),
            Reading::Configuration => {
                let q = live.estimator.configuration();
                (q, q.len(), |i| i)
            }
        };
        (0..count).map(move |i| source[index(i)])
    }
}

/// Writes the reading `what` of the estimator to the caller's `out` buffer of `out_length`
/// doubles, after the first initialization.
///
/// # Safety
/// As every reader: `estimator` may be any value; `out` is null or points to
/// `out_length` writable doubles.
unsafe fn read_into(
    estimator: *const VislinkEstimator,
    what: Reading,
    out: *mut f64,
    out_length: usize,
) -> VislinkStatus {
    // SAFETY: forwarded from this function's contract.
    unsafe {
        with_live_ref(estimator, |live| {
            live.initialized()?;
            write_values(out, out_length, "out", what.values(live))
        })
    }
}

/// Writes the reconstructed (or last measured) pixel coordinates `X1, Y1, X2, Y2, ...`
/// (`2 n` values, relative to the principal point) at the estimator's current time to
/// `out` (`out_length` must be `2 n`). Allocates nothing. Before the first
/// `vislink_estimator_initialize` (as every getter of the estimate):
/// `VISLINK_STATUS_NOT_INITIALIZED`, nothing written.
///
/// # Safety
/// `estimator` may be any value (it is looked up, never dereferenced); `out` is null or points to `out_length` writable
/// doubles.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vislink_estimator_features(
    estimator: *const VislinkEstimator,
    out: *mut f64,
    out_length: usize,
) -> VislinkStatus {
    // SAFETY: forwarded from this function's contract.
    unsafe { read_into(estimator, Reading::Features, out, out_length) }
}

/// Writes the reconstructed depths `Z1, Z2, ...` (`n` values, m) to `out` (`out_length`
/// must be `n`). Allocates nothing. `VISLINK_STATUS_NOT_INITIALIZED` before the first
/// initialization.
///
/// # Safety
/// `estimator` may be any value (it is looked up, never dereferenced); `out` is null or points to `out_length` writable
/// doubles.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vislink_estimator_depths(
    estimator: *const VislinkEstimator,
    out: *mut f64,
    out_length: usize,
) -> VislinkStatus {
    // SAFETY: forwarded from this function's contract.
    unsafe { read_into(estimator, Reading::Depths, out, out_length) }
}

/// Writes the whole state `X1, Y1, Z1, X2, Y2, Z2, ...` (`3 n` values) to `out`
/// (`out_length` must be `3 n`). Allocates nothing. `VISLINK_STATUS_NOT_INITIALIZED` before
/// the first initialization.
///
/// # Safety
/// `estimator` may be any value (it is looked up, never dereferenced); `out` is null or points to `out_length` writable
/// doubles.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vislink_estimator_state(
    estimator: *const VislinkEstimator,
    out: *mut f64,
    out_length: usize,
) -> VislinkStatus {
    // SAFETY: forwarded from this function's contract.
    unsafe { read_into(estimator, Reading::State, out, out_length) }
}

/// Writes the robot's configuration at the estimator's current time to `out`
/// (`out_length` must be `VislinkEstimatorInfo::configuration`). Allocates nothing.
/// `VISLINK_STATUS_NOT_INITIALIZED` before the first initialization.
///
/// # Safety
/// `estimator` may be any value (it is looked up, never dereferenced); `out` is null or points to `out_length` writable
/// doubles.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vislink_estimator_configuration(
    estimator: *const VislinkEstimator,
    out: *mut f64,
    out_length: usize,
) -> VislinkStatus {
    // SAFETY: forwarded from this function's contract.
    unsafe { read_into(estimator, Reading::Configuration, out, out_length) }
}

/// Writes the estimator's current time `t_k` (s) to `*t`; `VISLINK_STATUS_NOT_INITIALIZED`
/// before the first initialization.
///
/// # Safety
/// `estimator` may be any value (it is looked up, never dereferenced); `t` is null or points to a writable double.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vislink_estimator_time(
    estimator: *const VislinkEstimator,
    t: *mut f64,
) -> VislinkStatus {
    // SAFETY: forwarded from this function's contract.
    unsafe {
        with_live_ref(estimator, |live| {
            live.initialized()?;
            write_values(t, 1, "t", std::iter::once(live.estimator.time()))
        })
    }
}

/// Writes the estimate's health to `*status`: valid, a point out of the image (which, since
/// when), or invalid since a failed or refused prediction; `VISLINK_STATUS_NOT_INITIALIZED`
/// before the first initialization.
///
/// # Safety
/// `estimator` may be any value (it is looked up, never dereferenced); `status` is null or points to a writable
/// `VislinkEstimateStatus`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vislink_estimator_status(
    estimator: *const VislinkEstimator,
    status: *mut VislinkEstimateStatus,
) -> VislinkStatus {
    // SAFETY: forwarded from this function's contract.
    unsafe {
        with_live_ref(estimator, |live| {
            if status.is_null() || !status.is_aligned() {
                return Err(BindingError::NullPointer("status"));
            }
            live.initialized()?;
            let value = match (&live.refused, live.estimator.status()) {
                (Some((since, _)), _) => VislinkEstimateStatus {
                    health: VislinkHealth::Invalid,
                    point: 0,
                    since: *since,
                },
                (None, status) => match status {
                    EstimateStatus::Valid => VislinkEstimateStatus {
                        health: VislinkHealth::Valid,
                        point: 0,
                        since: f64::NAN,
                    },
                    EstimateStatus::OutOfView { component, since } => VislinkEstimateStatus {
                        health: VislinkHealth::OutOfView,
                        point: component / 3,
                        since: *since,
                    },
                    EstimateStatus::Invalid { since, .. } => VislinkEstimateStatus {
                        health: VislinkHealth::Invalid,
                        point: 0,
                        since: *since,
                    },
                },
            };
            // SAFETY: non-null, aligned and (the caller guarantees) writable.
            status.write(value);
            Ok(())
        })
    }
}
