//! Noisy measurements and the filter: the `[noise]` table shared by scenario and setup
//! files, the filter's scheme names `ekf` and `ekf:<scheme>`, and [`reconstructor`]: the
//! plain estimator or the extended Kalman filter of [`vislink_filter`] of a scheme name.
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
//! A replay's SETUP.toml takes the same table without `seed` and `depth_guess`, which it
//! refuses (a replay adds no noise to logged data).
//!
//! Scheme names: `ekf` is the filter with its mean predicted by `rk4`; `ekf:<scheme>` by any
//! registered scheme (e.g. `ekf:exact`, or a plug-in's). The other schemes ignore the
//! table's filter settings; in a simulation they see the same noisy images and odometry.

use crate::{Registry, RegistryError};
use serde::Deserialize;
use vislink_core::text::ShortNumber;
use vislink_core::{Estimator, EstimatorConfig, Feature, Kinematics, Reconstructor, TwistMode};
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
/// not checked here ([`reconstructor`] does).
///
/// ```
/// use vislink_registry::noise::predictor;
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

/// Checks a scheme name: a registered scheme, `ekf`, or `ekf:<scheme>` with a registered
/// scheme.
///
/// # Errors
/// [`RegistryError::UnknownName`] listing the known names.
pub fn check_scheme(registry: &Registry, name: &str) -> Result<(), RegistryError> {
    let inner = predictor(name).unwrap_or(name);
    // `ekf:ekf`: a filter cannot predict a filter.
    if predictor(inner).is_some() || !registry.has_scheme(inner) {
        return Err(registry.unknown_scheme(name));
    }
    Ok(())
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
pub struct RawNoise {
    /// `features_px`.
    pub features_px: f64,
    /// `inputs_rel` (default 0).
    #[serde(default)]
    pub inputs_rel: f64,
    /// `depth_rel`.
    pub depth_rel: Option<f64>,
    /// `seed` (a simulation's).
    pub seed: Option<i64>,
    /// `false_alarm`.
    pub false_alarm: Option<f64>,
    /// `depth_guess` (a simulation's).
    pub depth_guess: Option<f64>,
}

/// A key of the `[noise]` table and what is wrong with its value.
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseProblem {
    /// The key.
    pub key: &'static str,
    /// What is wrong with its value.
    pub message: String,
}

impl RawNoise {
    /// Validates the table: `features_px` in `[1e-6, 1e4]` (the filter needs a
    /// measurement noise it can represent), `inputs_rel` finite and non-negative, `depth_rel` finite and in
    /// `(0, 10]`, `seed` non-negative, `false_alarm` in `(0, 1)`.
    ///
    /// # Errors
    /// The first key out of its range.
    pub fn validate(&self) -> Result<Noise, NoiseProblem> {
        let f = in_range(
            "features_px",
            self.features_px,
            |f| (1e-6..=1e4).contains(&f),
            "the image noise must be in [1e-6, 1e4] px (below 1e-6 px the filter's \
             innovation covariance is singular at rounding; leave the table out for \
             noiseless images)",
        )?;
        let i = in_range(
            "inputs_rel",
            self.inputs_rel,
            |i| (0.0..=10.0).contains(&i),
            "the relative input noise must be in [0, 10]",
        )?;
        if let Some(d) = self.depth_rel {
            in_range(
                "depth_rel",
                d,
                |d| d > 0.0 && d <= 10.0,
                "the relative depth uncertainty must be in (0, 10] (leave it out when the \
                 depth is known)",
            )?;
        }
        let seed = match self.seed {
            None => 0,
            Some(s) if s >= 0 => s as u64,
            Some(s) => {
                let message = format!("{s} is out of range: must be >= 0");
                return Err(NoiseProblem {
                    key: "seed",
                    message,
                });
            }
        };
        let false_alarm = in_range(
            "false_alarm",
            self.false_alarm.unwrap_or(DEFAULT_FALSE_ALARM),
            |p| p > 0.0 && p < 1.0,
            "a probability in (0, 1)",
        )?;
        Ok(Noise {
            depth_guess: self.depth_guess()?,
            model: NoiseModel {
                features_px: f,
                inputs_rel: i,
                depth_rel: self.depth_rel,
            },
            seed,
            false_alarm,
        })
    }

    /// The depth guess's factor: `depth_guess`, or `1 + depth_rel` by default.
    fn depth_guess(&self) -> Result<Option<f64>, NoiseProblem> {
        match (self.depth_rel, self.depth_guess) {
            (None, Some(g)) => Err(NoiseProblem {
                key: "depth_guess",
                message: format!(
                    "{}: a depth guess needs `depth_rel`, the depth's uncertainty",
                    ShortNumber(g)
                ),
            }),
            (None, None) => Ok(None),
            (Some(d), None) => Ok(Some(1.0 + d)),
            (Some(_), Some(g)) => in_range(
                "depth_guess",
                g,
                |g| g > 0.0 && g <= 100.0,
                "the guess's factor must be in (0, 100]",
            )
            .map(Some),
        }
    }
}

/// `value` if it is finite and `ok` accepts it, else "`value` is out of range:
/// `requirement`" about `key`.
fn in_range(
    key: &'static str,
    value: f64,
    ok: impl Fn(f64) -> bool,
    requirement: &str,
) -> Result<f64, NoiseProblem> {
    if value.is_finite() && ok(value) {
        return Ok(value);
    }
    let message = format!("{} is out of range: {requirement}", ShortNumber(value));
    Err(NoiseProblem { key, message })
}

/// The reconstructor of scheme `name` for `feature` seen from `kinematics`: the plain
/// [`Estimator`] of a registered scheme, or the extended Kalman filter of `ekf` /
/// `ekf:<scheme>` (its mean predicted by that scheme, its settings from `noise`).
///
/// # Errors
/// [`RegistryError::UnknownName`] for a name not registered, [`RegistryError::FilterNeedsNoise`]
/// for a filter without `noise`, the estimator's or filter's own refusal.
pub fn reconstructor(
    registry: &Registry,
    name: &str,
    feature: Box<dyn Feature>,
    kinematics: Box<dyn Kinematics>,
    config: EstimatorConfig,
    noise: Option<&Noise>,
) -> Result<Box<dyn Reconstructor>, RegistryError> {
    check_scheme(registry, name)?;
    match predictor(name) {
        None => Ok(Box::new(Estimator::new(
            feature,
            kinematics,
            registry.scheme(name)?,
            config,
        )?)),
        Some(scheme) => {
            let noise = noise.ok_or_else(|| RegistryError::FilterNeedsNoise {
                name: name.to_string(),
            })?;
            Ok(Box::new(Ekf::new(
                feature,
                kinematics,
                registry.scheme(scheme)?,
                noise.filter_config(config.substeps, config.twist_mode),
                noise.model,
            )?))
        }
    }
}
