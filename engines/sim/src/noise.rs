//! A simulation's noise: the seeded generator of its noisy images and odometry, the image
//! faults of a scenario's `[[fault]]` tables, and the outline of a 1-σ ellipse for plots.
//! The `[noise]` table itself and the filter are [`vislink_registry::noise`]'s.

use rand::{RngExt, SeedableRng};
use rand_distr::{Open01, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::Deserialize;
use vislink_registry::noise::NoiseProblem;
use vislink_registry::toml_values::Exactly;

/// The simulation's seeded generator: xoshiro256++ ([`rand_xoshiro`], seeded through
/// SplitMix64) for uniforms, [`rand_distr::StandardNormal`] (ziggurat) for normals. The
/// algorithms are fixed and portable, so the same seed gives the same sequence on every
/// machine while these crates keep their minor versions.
///
/// A thin wrapper rather than the crate's type: the simulator's public API (and its
/// scenarios' `[noise] seed`) names no version of `rand`, and its callers draw the two
/// numbers a simulation needs without importing `rand`'s traits. Code that does not go
/// through the simulator calls the same crates directly.
///
/// ```
/// use vislink_sim::noise::Rng;
/// let (mut a, mut b) = (Rng::new(3), Rng::new(3));
/// assert_eq!(a.normal(), b.normal());
/// let u = a.uniform();
/// assert!(u > 0.0 && u < 1.0);
/// ```
#[derive(Debug, Clone)]
pub struct Rng(Xoshiro256PlusPlus);

impl Rng {
    /// The generator of `seed` (any value, 0 included).
    pub fn new(seed: u64) -> Rng {
        Rng(Xoshiro256PlusPlus::seed_from_u64(seed))
    }

    /// A uniform number in the open interval `(0, 1)` ([`Open01`]).
    pub fn uniform(&mut self) -> f64 {
        self.0.sample(Open01)
    }

    /// A standard normal number (mean 0, variance 1).
    pub fn normal(&mut self) -> f64 {
        self.0.sample(StandardNormal)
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
