//! Noisy measurements and the `ekf` scheme (issue 11): the `[noise]` table shared by
//! scenario and setup files, a seeded noise generator, and the extended Kalman filter of
//! [`vislink_filter`] built by scheme name.
//!
//! The table (every key but `features_px` optional):
//!
//! ```toml
//! [noise]
//! features_px = 0.5     # image noise, standard deviation of every X, Y, px (> 0)
//! inputs_rel = 0.02     # odometry noise: each input off by inputs_rel |q_dot_i| over a period
//! depth_rel = 0.5       # initial depth uncertainty, relative (absent: depth known at the start)
//! seed = 7              # simulation only: the noise generator's seed (default 0)
//! false_alarm = 1e-6    # fault gate: false-alarm probability per point and image (default 1e-6)
//! depth_guess = 1.5     # simulation only: initial depths = depth_guess x the true ones
//!                       # (needs depth_rel; default 1 + depth_rel)
//! ```
//!
//! A replay's SETUP.toml takes the same table without `seed`, which it refuses (a replay
//! adds no noise to logged data; see [`ReplaySetup`](crate::replay::ReplaySetup)).
//!
//! Scheme names: `ekf` is the filter with its mean predicted by `rk4`; `ekf:<scheme>` by any
//! scheme of [`schemes::NAMES`] or
//! [`schemes::VARIANTS`] (e.g. `ekf:exact`). The other schemes
//! ignore the table's filter settings; in a simulation they see the same noisy images and
//! odometry.

use crate::SimError;
use crate::schemes;
use crate::toml_values::Exactly;
use serde::Deserialize;
use vislink_core::{Feature, Kinematics, TwistMode};
use vislink_filter::{Ekf, EkfConfig, NoiseModel, chi_square_2dof};

/// The scheme given when `ekf` is named without one: the mean is predicted by RK4.
pub const DEFAULT_PREDICTOR: &str = "rk4";

/// The filter's scheme name, `ekf`; `ekf:<scheme>` names its predictor too.
pub const FILTER: &str = "ekf";

/// The default fault gate's false-alarm probability per point and image: `1e-6`, the gate
/// `d² = 27.6` of a 2-dof test, so that 100 runs of 50 images of 10 points expect 0.05 false
/// alarms (tested).
pub const DEFAULT_FALSE_ALARM: f64 = 1e-6;

/// If `name` names the filter (`ekf` or `ekf:<scheme>`), the name of the scheme that predicts
/// its mean (`rk4` for a bare `ekf`); `None` for any other name. The predictor's own name is
/// not checked here ([`filter`] does).
///
/// ```
/// use vislink_sim::noise::predictor;
/// assert_eq!(predictor("ekf"), Some("rk4"));
/// assert_eq!(predictor("ekf:exact"), Some("exact"));
/// assert_eq!(predictor("rk4"), None);
/// ```
pub fn predictor(name: &str) -> Option<&str> {
    match name.strip_prefix(FILTER) {
        Some("") => Some(DEFAULT_PREDICTOR),
        Some(rest) => rest.strip_prefix(':'),
        None => None,
    }
}

/// Checks a scheme name: one of [`schemes::NAMES`] or [`schemes::VARIANTS`], `ekf`, or
/// `ekf:<scheme>` with a known scheme.
///
/// # Errors
/// [`SimError::UnknownScheme`] listing the known names.
pub fn check_scheme(name: &str) -> Result<(), SimError> {
    let inner = predictor(name).unwrap_or(name);
    if predictor(inner).is_some() {
        // `ekf:ekf`: a filter cannot predict a filter.
        return Err(unknown(name));
    }
    match schemes::by_name(inner) {
        Ok(_) => Ok(()),
        Err(SimError::UnknownScheme { .. }) => Err(unknown(name)),
        Err(e) => Err(e),
    }
}

fn unknown(name: &str) -> SimError {
    SimError::UnknownScheme {
        name: name.into(),
        known: format!(
            "{}, {FILTER}, {FILTER}:<scheme>",
            schemes::NAMES
                .iter()
                .chain(&schemes::VARIANTS)
                .copied()
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// The noise of a scenario or setup, from its `[noise]` table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Noise {
    /// The levels: image, odometry, initial depth.
    pub model: NoiseModel,
    /// The simulation's noise seed (a replay does not add noise).
    pub seed: u64,
    /// The fault gate's false-alarm probability per point and image, in `(0, 1)`.
    pub false_alarm: f64,
    /// Simulation only: the initial depth guess is `depth_guess` times the true depth when
    /// [`NoiseModel::depth_rel`] is given (default `1 + depth_rel`: one standard deviation
    /// too far); `None` when the depth is known.
    pub depth_guess: Option<f64>,
}

impl Noise {
    /// The fault gate: the 2-dof chi-square threshold of [`false_alarm`](Noise::false_alarm)
    /// ([`chi_square_2dof`]).
    pub fn gate(&self) -> f64 {
        chi_square_2dof(self.false_alarm)
    }

    /// The filter's settings for `substeps` sub-steps in `twist_mode`: this noise's gate,
    /// the other settings as [`EkfConfig::default`].
    pub fn filter_config(&self, substeps: usize, twist_mode: TwistMode) -> EkfConfig {
        EkfConfig {
            substeps,
            twist_mode,
            gate: self.gate(),
            ..EkfConfig::default()
        }
    }
}

/// The `[noise]` table as written (the architecture chapter's names, `deny_unknown_fields`).
#[derive(Deserialize, Debug, Clone, Copy)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawNoise {
    pub(crate) features_px: f64,
    #[serde(default)]
    pub(crate) inputs_rel: f64,
    pub(crate) depth_rel: Option<f64>,
    pub(crate) seed: Option<i64>,
    pub(crate) false_alarm: Option<f64>,
    pub(crate) depth_guess: Option<f64>,
}

/// A key of the `[noise]` table and what is wrong with its value.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct NoiseProblem {
    pub(crate) key: &'static str,
    pub(crate) message: String,
}

impl RawNoise {
    /// Validates the table: `features_px` in `[1e-6, 1e4]` (the filter needs a
    /// measurement noise it can represent), `inputs_rel` finite and non-negative, `depth_rel` finite and in
    /// `(0, 10]`, `seed` non-negative, `false_alarm` in `(0, 1)`.
    pub(crate) fn validate(&self) -> Result<Noise, NoiseProblem> {
        let problem = |key, message: String| Err(NoiseProblem { key, message });
        let f = self.features_px;
        if !(f.is_finite() && (1e-6..=1e4).contains(&f)) {
            return problem(
                "features_px",
                format!(
                    "{f} is out of range: the image noise must be in [1e-6, 1e4] px (below \
                     1e-6 px the filter's innovation covariance is singular at rounding; \
                     leave the table out for noiseless images)"
                ),
            );
        }
        let i = self.inputs_rel;
        if !(i.is_finite() && (0.0..=10.0).contains(&i)) {
            return problem(
                "inputs_rel",
                format!("{i} is out of range: the relative input noise must be in [0, 10]"),
            );
        }
        if let Some(d) = self.depth_rel
            && !(d.is_finite() && d > 0.0 && d <= 10.0)
        {
            return problem(
                "depth_rel",
                format!(
                    "{d} is out of range: the relative depth uncertainty must be in (0, 10] \
                     (leave it out when the depth is known)"
                ),
            );
        }
        let seed = match self.seed {
            None => 0,
            Some(s) if s >= 0 => s as u64,
            Some(s) => return problem("seed", format!("{s} is out of range: must be >= 0")),
        };
        let false_alarm = self.false_alarm.unwrap_or(DEFAULT_FALSE_ALARM);
        if !(false_alarm.is_finite() && false_alarm > 0.0 && false_alarm < 1.0) {
            return problem(
                "false_alarm",
                format!("{false_alarm} is out of range: a probability in (0, 1)"),
            );
        }
        let depth_guess = match (self.depth_rel, self.depth_guess) {
            (None, Some(g)) => {
                return problem(
                    "depth_guess",
                    format!("{g}: a depth guess needs `depth_rel`, the depth's uncertainty"),
                );
            }
            (None, None) => None,
            (Some(d), None) => Some(1.0 + d),
            (Some(_), Some(g)) if g.is_finite() && g > 0.0 && g <= 100.0 => Some(g),
            (Some(_), Some(g)) => {
                return problem(
                    "depth_guess",
                    format!("{g} is out of range: the guess's factor must be in (0, 100]"),
                );
            }
        };
        Ok(Noise {
            depth_guess,
            model: NoiseModel {
                features_px: f,
                inputs_rel: i,
                depth_rel: self.depth_rel,
            },
            seed,
            false_alarm,
        })
    }
}

/// Builds the filter `name` (`ekf` or `ekf:<scheme>`) of `feature` seen from `kinematics`,
/// its mean predicted by its scheme in `substeps` sub-steps.
///
/// # Errors
/// [`SimError::UnknownScheme`] if `name` is not a filter name with a known scheme, or the
/// filter's own error (wrapped in [`SimError::Filter`]).
pub fn filter(
    name: &str,
    feature: Box<dyn Feature>,
    kinematics: Box<dyn Kinematics>,
    substeps: usize,
    twist_mode: TwistMode,
    noise: &Noise,
) -> Result<Ekf, SimError> {
    check_scheme(name)?;
    let predictor = predictor(name).ok_or_else(|| unknown(name))?;
    let scheme = schemes::by_name(predictor)?;
    Ok(Ekf::new(
        feature,
        kinematics,
        scheme,
        noise.filter_config(substeps, twist_mode),
        noise.model,
    )?)
}

/// A small deterministic noise generator: xorshift64* for uniforms, Box–Muller for normals.
/// The same seed gives the same sequence on every machine.
///
/// ```
/// use vislink_sim::noise::Rng;
/// let (mut a, mut b) = (Rng::new(3), Rng::new(3));
/// assert_eq!(a.normal(), b.normal());
/// let u = a.uniform();
/// assert!(u > 0.0 && u < 1.0);
/// ```
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    /// The generator of `seed` (any value, 0 included).
    pub fn new(seed: u64) -> Rng {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }

    /// A uniform number in the open interval `(0, 1)`.
    pub fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let x = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D);
        ((x >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    /// A standard normal number (mean 0, variance 1), Box–Muller.
    pub fn normal(&mut self) -> f64 {
        let (u1, u2) = (self.uniform(), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// An image-processing fault injected into a simulated image (scenario `[[fault]]`): the
/// paper's suggested application of the innovation test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ImageFault {
    /// At control step `step`, points `a` and `b` (0-based) have their image positions
    /// swapped: a data-association error.
    Swap {
        /// The control step `k` whose image is faulty.
        step: usize,
        /// One point (0-based).
        a: usize,
        /// The other point (0-based).
        b: usize,
    },
    /// At control step `step`, point `point`'s image position jumps by `offset` (px): a
    /// tracking glitch.
    Jump {
        /// The control step `k` whose image is faulty.
        step: usize,
        /// The point (0-based).
        point: usize,
        /// `(ΔX, ΔY)`, pixels.
        offset: [f64; 2],
    },
}

impl ImageFault {
    /// The control step whose image is faulty.
    pub fn step(&self) -> usize {
        match *self {
            ImageFault::Swap { step, .. } | ImageFault::Jump { step, .. } => step,
        }
    }

    /// Applies the fault to an image `frame` of points (`X, Y, z` per point, pixels and
    /// metres); a point index beyond the frame is ignored (the scenario checks them).
    pub fn apply(&self, frame: &mut [f64]) {
        let n = frame.len() / 3;
        match *self {
            ImageFault::Swap { a, b, .. } if a < n && b < n => {
                for c in 0..2 {
                    frame.swap(3 * a + c, 3 * b + c);
                }
            }
            ImageFault::Jump { point, offset, .. } if point < n => {
                frame[3 * point] += offset[0];
                frame[3 * point + 1] += offset[1];
            }
            _ => {}
        }
    }
}

/// A `[[fault]]` table as written: `step`, and either `swap = [a, b]` or `point` and
/// `offset = [dX, dY]`.
#[derive(Deserialize, Debug, Clone, Copy)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawFault {
    pub(crate) step: i64,
    pub(crate) swap: Option<Exactly<2, i64>>,
    pub(crate) point: Option<i64>,
    pub(crate) offset: Option<Exactly<2>>,
}

impl RawFault {
    /// Validates the table against `steps` control steps and `points` points.
    pub(crate) fn validate(&self, steps: usize, points: usize) -> Result<ImageFault, NoiseProblem> {
        let problem = |key, message: String| Err(NoiseProblem { key, message });
        if !(1..=steps as i64).contains(&self.step) {
            return problem(
                "step",
                format!(
                    "{} is out of range: a fault needs an image step in 1..={steps}",
                    self.step
                ),
            );
        }
        let step = self.step as usize;
        let index = |key, i: i64| {
            if (0..points as i64).contains(&i) {
                Ok(i as usize)
            } else {
                Err(NoiseProblem {
                    key,
                    message: format!(
                        "{i} is out of range: points are numbered 0..{} (0-based)",
                        points.saturating_sub(1)
                    ),
                })
            }
        };
        match (self.swap.map(|e| e.0), self.point, self.offset.map(|e| e.0)) {
            (Some([a, b]), None, None) => {
                let (a, b) = (index("swap", a)?, index("swap", b)?);
                if a == b {
                    return problem("swap", format!("swaps point {a} with itself"));
                }
                Ok(ImageFault::Swap { step, a, b })
            }
            (None, Some(point), Some(offset)) => {
                let point = index("point", point)?;
                if !offset.iter().all(|o| o.is_finite()) {
                    return problem("offset", format!("{offset:?} is not finite"));
                }
                Ok(ImageFault::Jump {
                    step,
                    point,
                    offset,
                })
            }
            _ => problem(
                "swap",
                "a fault is either `swap = [a, b]` or `point = i` with `offset = [dX, dY]`".into(),
            ),
        }
    }
}

/// The outline (33 points, closed) of the 1-σ ellipse `{p : (p − c)ᵀ Σ⁻¹ (p − c) = 1}` of
/// the covariance `Σ = [[sxx, sxy], [sxy, syy]]` (px²) about `centre`, its axes scaled by
/// `magnify`: the semi-axes are `√λ` along the eigenvectors of `Σ` (what the plots draw
/// for the `ekf` schemes, from a trace's `sigmaX<i>`, `sigmaY<i>`, `covXY<i>`).
///
/// ```
/// // Σ = diag(4, 1): semi-axes 2 along X and 1 along Y.
/// let outline = vislink_sim::noise::sigma_ellipse((10.0, 20.0), [4.0, 0.0, 1.0], 1.0);
/// assert_eq!(outline.len(), 33);
/// assert!((outline[0].0 - 12.0).abs() < 1e-12 && (outline[0].1 - 20.0).abs() < 1e-12);
/// assert!((outline[8].1 - 21.0).abs() < 1e-12);
/// ```
pub fn sigma_ellipse(
    centre: (f64, f64),
    [sxx, sxy, syy]: [f64; 3],
    magnify: f64,
) -> Vec<(f64, f64)> {
    let mean = 0.5 * (sxx + syy);
    let radius = (0.25 * (sxx - syy).powi(2) + sxy * sxy).sqrt();
    let (l1, l2) = ((mean + radius).max(0.0), (mean - radius).max(0.0));
    let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let (a, b) = (magnify * l1.sqrt(), magnify * l2.sqrt());
    let (c, s) = (angle.cos(), angle.sin());
    (0..=32)
        .map(|j| {
            let t = std::f64::consts::TAU * j as f64 / 32.0;
            let (u, v) = (a * t.cos(), b * t.sin());
            (centre.0 + c * u - s * v, centre.1 + s * u + c * v)
        })
        .collect()
}
