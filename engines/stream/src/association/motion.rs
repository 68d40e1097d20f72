//! The common image motion of the predictions: hypotheses, their scores, the choice.
//!
//! Each hypothesis `H` is scored by a robust negative log-likelihood (MSAC) over the
//! detections: a detection whose nearest prediction corrected by `H` is `eⱼ` pixels away,
//! within the gate `g` and unambiguous (every other corrected prediction farther than
//! `eⱼ / ambiguity_ratio`), costs `½ eⱼ²/σₑ²` with `g = 3σₑ`; any other detection costs the
//! gate's 4.5. Counted per detection and only where unambiguous, a hypothesis gains nothing
//! from pushing many stale predictions into the detections' neighbourhood (a shrinking
//! map over a dense cloud of predictions would otherwise find many inliers). The correction
//! itself costs `½ mean_i sᵢᵀ Wᵢ sᵢ`, `sᵢ = H pᵢ − pᵢ` its shift at prediction `i` and `Wᵢ`
//! the inverse covariance of what the drift can be there: with the filter `(S + σᵢ² I)⁻¹`,
//! else `I / σᵢ²`, with the drift prior `σᵢ = drift_px + drift_px_per_s · ageᵢ` (`ageᵢ` the
//! time since track `i` was last seen).
//! The identity is always a hypothesis, scored the same way (its shift is zero); the best
//! correction replaces it only if its score is lower by [`AssociationConfig::margin`].
//!
//! With the focal length ([`AssociationConfig::focal_px`]) the hypotheses include the image
//! motions of pure camera rotations, `H = K R K⁻¹` (`K = diag(f, f, 1)` on centred pixels):
//! the smallest turn of one pair, and Kabsch's rotation of two, refined by Kabsch on the
//! inliers. A biased gyro drifts every prediction by such a rotation; a similarity only
//! approximates it, off by tens of pixels at the image's edges after a turn of a few degrees.
//!
//! The assignment's pixel gate is then three standard deviations of the winner's residual
//! (estimated from the median distance of its unambiguous matches, between [`MIN_GATE_PX`]
//! and [`AssociationConfig::gate_px`], from at least [`RESIDUAL_MATCHES`] of them): where the
//! corrected predictions are precise, a detection far from every one of them, clutter or a
//! point whose track is stale, is not given a label by the chance of a wide gate.

use super::grid::Grid;
use super::{AssociationConfig, CommonMotion};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// The largest roll about the optical axis a common-motion hypothesis may have, rad (60°):
/// a blackout long enough for the camera to roll farther is not a re-acquisition problem, and
/// a constellation symmetric under a half turn would otherwise match itself turned over.
pub const MAX_ROLL: f64 = std::f64::consts::FRAC_PI_3;

/// The common image motion found, as a homography `H` (row-major, `h[8] = 1` up to scale):
/// a predicted point `p` is corrected to `H (p, 1)`, dehomogenized. A translation and a
/// similarity are its special cases.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Correction {
    /// `H`, row-major.
    pub h: [f64; 9],
    /// Predictions with a detection within the gate after the correction.
    pub inliers: usize,
    /// Whether a correction was applied: it beat the identity by the margin
    /// ([`AssociationConfig::margin`]); `false` means `h` is the identity.
    pub corrected: bool,
    /// The score of the identity (no correction), and of the best correction found, even
    /// when it lost ([`Scores`]).
    pub scores: Scores,
}

/// The scores of the common-motion hypotheses (lower is better): the negative
/// log-likelihood `Σᵢ ½ min(eᵢ², g²)/σₑ² + ½ mean_i sᵢᵀ Wᵢ sᵢ` (see the module's
/// documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scores {
    /// The identity's score.
    pub identity: f64,
    /// The best correction's score (NaN if no hypothesis was tried).
    pub correction: f64,
}

impl Scores {
    /// No scores: no hypothesis was tried.
    pub const NONE: Scores = Scores {
        identity: f64::NAN,
        correction: f64::NAN,
    };
}

impl Correction {
    /// No correction.
    pub const IDENTITY: Correction = Correction {
        h: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        inliers: 0,
        corrected: false,
        scores: Scores::NONE,
    };

    /// The translation by `(dx, dy)`.
    pub fn translation(dx: f64, dy: f64) -> Self {
        Correction {
            h: [1.0, 0.0, dx, 0.0, 1.0, dy, 0.0, 0.0, 1.0],
            ..Correction::IDENTITY
        }
    }

    /// The similarity `p ↦ z p + t` in the complex plane, `z = zr + i zi`.
    pub fn similarity(zr: f64, zi: f64, tx: f64, ty: f64) -> Self {
        Correction {
            h: [zr, -zi, tx, zi, zr, ty, 0.0, 0.0, 1.0],
            ..Correction::IDENTITY
        }
    }

    /// The corrected point.
    pub fn apply(&self, (x, y): (f64, f64)) -> (f64, f64) {
        let h = &self.h;
        let w = h[6] * x + h[7] * y + h[8];
        (
            (h[0] * x + h[1] * y + h[2]) / w,
            (h[3] * x + h[4] * y + h[5]) / w,
        )
    }

    /// The inverse map, if `H` is invertible.
    pub fn inverse(&self) -> Option<Correction> {
        let h = nalgebra::Matrix3::from_row_slice(&self.h).try_inverse()?;
        let scale = h[(2, 2)];
        if !scale.is_finite() || scale.abs() < 1e-15 {
            return None;
        }
        let mut out = [0.0; 9];
        for (k, o) in out.iter_mut().enumerate() {
            *o = h[(k / 3, k % 3)] / scale;
        }
        Some(Correction {
            h: out,
            ..Correction::IDENTITY
        })
    }

    /// How far the correction moves the point `p`, pixels.
    pub fn shift(&self, p: (f64, f64)) -> f64 {
        let q = self.apply(p);
        (q.0 - p.0).hypot(q.1 - p.1)
    }

    /// The similarity mapping `(p1, p2)` to `(d1, d2)` (`p1 ≠ p2`), as complex numbers:
    /// `z = (d2 − d1)/(p2 − p1)`, `t = d1 − z p1`.
    pub(crate) fn through(
        p1: (f64, f64),
        p2: (f64, f64),
        d1: (f64, f64),
        d2: (f64, f64),
    ) -> Option<Self> {
        let (ax, ay) = (p2.0 - p1.0, p2.1 - p1.1);
        let (bx, by) = (d2.0 - d1.0, d2.1 - d1.1);
        let n = ax * ax + ay * ay;
        if n < 1e-12 {
            return None;
        }
        let (zr, zi) = ((bx * ax + by * ay) / n, (by * ax - bx * ay) / n);
        // A plausible image motion: a bounded zoom and roll (a constellation symmetric
        // under a half turn would otherwise match itself turned over).
        if !(0.25..4.0).contains(&(zr * zr + zi * zi)) || zi.atan2(zr).abs() > MAX_ROLL {
            return None;
        }
        Some(Correction::similarity(
            zr,
            zi,
            d1.0 - (zr * p1.0 - zi * p1.1),
            d1.1 - (zi * p1.0 + zr * p1.1),
        ))
    }

    /// The least-squares correction of `model` mapping each `p` to its `d` (the homography
    /// by the normalized direct linear transform, which is exact for four pairs).
    pub(crate) fn fit(model: CommonMotion, pairs: &[Pair]) -> Option<Self> {
        let n = pairs.len() as f64;
        if pairs.is_empty() || model == CommonMotion::None {
            return Some(Correction::IDENTITY);
        }
        let mean = |f: &dyn Fn(&Pair) -> f64| pairs.iter().map(f).sum::<f64>() / n;
        let (px, py, dx, dy) = (
            mean(&|q| q.0.0),
            mean(&|q| q.0.1),
            mean(&|q| q.1.0),
            mean(&|q| q.1.1),
        );
        let translation = Correction::translation(dx - px, dy - py);
        match model {
            CommonMotion::None => Some(Correction::IDENTITY),
            CommonMotion::Translation => Some(translation),
            _ if pairs.len() < 2 => Some(translation),
            CommonMotion::Homography if pairs.len() >= 4 => homography(pairs),
            _ => {
                // Procrustes in the complex plane: z = Σ (d − d̄)(p − p̄)* / Σ |p − p̄|².
                let (mut zr, mut zi, mut norm) = (0.0, 0.0, 0.0);
                for ((x, y), (u, v)) in pairs {
                    let (ax, ay, bx, by) = (x - px, y - py, u - dx, v - dy);
                    zr += bx * ax + by * ay;
                    zi += by * ax - bx * ay;
                    norm += ax * ax + ay * ay;
                }
                if norm < 1e-12 {
                    return Some(translation);
                }
                let (zr, zi) = (zr / norm, zi / norm);
                Some(Correction::similarity(
                    zr,
                    zi,
                    dx - (zr * px - zi * py),
                    dy - (zi * px + zr * py),
                ))
            }
        }
    }
}

/// The bearing of the centred pixel `(x, y)` of a camera of focal length `f`: the unit
/// vector along `(x/f, y/f, 1)`.
fn bearing((x, y): (f64, f64), f: f64) -> nalgebra::Vector3<f64> {
    nalgebra::Vector3::new(x / f, y / f, 1.0).normalize()
}

impl Correction {
    /// The image motion of a pure rotation `R` of a camera of focal length `f` (centred
    /// pixels): the homography `H = K R K⁻¹`, `K = diag(f, f, 1)`, scaled to `h[8] = 1`. `None`
    /// if the rotation turns the optical axis by 90° or more (`r₂₂ ≤ 0`), or by more than
    /// [`MAX_ROLL`] in all (no re-acquisition after so large a turn).
    pub fn rotation(r: &nalgebra::Rotation3<f64>, f: f64) -> Option<Self> {
        let m = r.matrix();
        if m[(2, 2)] < 1e-6 || r.angle() > MAX_ROLL || !(f.is_finite() && f > 0.0) {
            return None;
        }
        let h = [
            m[(0, 0)],
            m[(0, 1)],
            f * m[(0, 2)],
            m[(1, 0)],
            m[(1, 1)],
            f * m[(1, 2)],
            m[(2, 0)] / f,
            m[(2, 1)] / f,
            m[(2, 2)],
        ];
        Some(Correction {
            h: h.map(|v| v / m[(2, 2)]),
            ..Correction::IDENTITY
        })
    }

    /// The smallest rotation (about `a × b`) turning the bearing of `p` onto that of `d`.
    pub(crate) fn turning(p: (f64, f64), d: (f64, f64), f: f64) -> Option<Self> {
        let r = nalgebra::Rotation3::rotation_between(&bearing(p, f), &bearing(d, f))?;
        Correction::rotation(&r, f)
    }

    /// The rotation whose image motion best maps each `p` of `pairs` (at least 2 not on one
    /// ray) to its `d`: Kabsch's least squares on the bearings, `R = U diag(1, 1, det(U Vᵀ))
    /// Vᵀ` from the SVD `U Σ Vᵀ = Σₖ bₖ aₖᵀ` (exact for two pairs whose bearings keep their
    /// angle, as a rotation does).
    pub(crate) fn rotation_fit(pairs: &[Pair], f: f64) -> Option<Self> {
        if pairs.len() < 2 {
            return None;
        }
        let m: nalgebra::Matrix3<f64> = pairs
            .iter()
            .map(|&(p, d)| bearing(d, f) * bearing(p, f).transpose())
            .sum();
        let svd = m.svd(true, true);
        let (u, v_t) = (svd.u?, svd.v_t?);
        // Two bearings span a plane only: the third singular value is then zero, and the
        // sign fixes the third axis.
        if svd.singular_values[1] < 1e-12 {
            return None;
        }
        let sign = (u * v_t).determinant().signum();
        let r = u * nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(1.0, 1.0, sign)) * v_t;
        Correction::rotation(&nalgebra::Rotation3::from_matrix_unchecked(r), f)
    }
}

/// The homography mapping each `p` of `pairs` (at least 4) to its `d` in the least-squares
/// sense of the normalized direct linear transform: both point sets centred and scaled to a
/// mean distance of √2, the stacked constraints' null vector by SVD, then denormalized.
/// `None` for a degenerate configuration (collinear points) or a map that reverses the
/// image (no camera motion does).
fn homography(pairs: &[Pair]) -> Option<Correction> {
    let normalizer = |points: &mut dyn Iterator<Item = (f64, f64)>| -> [f64; 9] {
        let points: Vec<(f64, f64)> = points.collect();
        let n = points.len() as f64;
        let (cx, cy) = points
            .iter()
            .fold((0.0, 0.0), |(a, b), p| (a + p.0 / n, b + p.1 / n));
        let spread = points
            .iter()
            .map(|p| (p.0 - cx).hypot(p.1 - cy))
            .sum::<f64>()
            / n;
        let s = if spread > 1e-12 {
            std::f64::consts::SQRT_2 / spread
        } else {
            1.0
        };
        [s, 0.0, -s * cx, 0.0, s, -s * cy, 0.0, 0.0, 1.0]
    };
    let tp = normalizer(&mut pairs.iter().map(|q| q.0));
    let td = normalizer(&mut pairs.iter().map(|q| q.1));
    let at = |t: &[f64; 9], (x, y): (f64, f64)| (t[0] * x + t[2], t[4] * y + t[5]);
    let mut a = nalgebra::DMatrix::<f64>::zeros(2 * pairs.len().max(5), 9);
    for (k, &(p, d)) in pairs.iter().enumerate() {
        let ((x, y), (u, v)) = (at(&tp, p), at(&td, d));
        let rows = [
            [-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u],
            [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v],
        ];
        for (r, row) in rows.iter().enumerate() {
            for (c, value) in row.iter().enumerate() {
                a[(2 * k + r, c)] = *value;
            }
        }
    }
    let svd = a.svd(false, true);
    let v_t = svd.v_t?;
    let (smallest, _) = svd
        .singular_values
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.total_cmp(y.1))?;
    let hn: Vec<f64> = v_t.row(smallest).iter().copied().collect();
    // H = Td⁻¹ Hn Tp.
    let mat = |m: &[f64]| nalgebra::Matrix3::from_row_slice(m);
    let h = mat(&td).try_inverse()? * mat(&hn) * mat(&tp);
    let scale = h[(2, 2)];
    if !scale.is_finite() || scale.abs() < 1e-15 {
        return None;
    }
    let h = h / scale;
    let linear = h[(0, 0)] * h[(1, 1)] - h[(0, 1)] * h[(1, 0)];
    let roll = (h[(1, 0)] - h[(0, 1)]).atan2(h[(0, 0)] + h[(1, 1)]);
    if !(linear.is_finite() && (0.0625..16.0).contains(&linear)) || roll.abs() > MAX_ROLL {
        return None;
    }
    let mut out = [0.0; 9];
    for (k, o) in out.iter_mut().enumerate() {
        *o = h[(k / 3, k % 3)];
    }
    Some(Correction {
        h: out,
        ..Correction::IDENTITY
    })
}

/// A prediction and the detection matched to it.
pub(crate) type Pair = ((f64, f64), (f64, f64));

/// The most predictions a hypothesis is scored on while sampling (a fixed stride through
/// them); the identity and the refined best are then scored on all of them.
pub const SCORED_PREDICTIONS: usize = 256;

/// The inverse covariance of the drift at each prediction (see the module's documentation).
#[derive(Debug, Clone, Copy)]
pub(crate) enum Drift<'a> {
    /// `W = I / σᵢ²`, `σᵢ` given per prediction, pixels.
    Isotropic(&'a [f64]),
    /// `W = S⁻¹ = [[a, b], [b, c]]` per prediction.
    Inverse(&'a [[f64; 3]]),
}

impl Drift<'_> {
    /// `sᵀ Wᵢ s` (infinite where the weight is not a number).
    fn mahalanobis2(&self, i: usize, (dx, dy): (f64, f64)) -> f64 {
        let d2 = match self {
            Drift::Isotropic(sigma) => (dx * dx + dy * dy) / (sigma[i] * sigma[i]),
            Drift::Inverse(w) => super::squared_mahalanobis(w[i], (0.0, 0.0), (dx, dy)),
        };
        if d2 >= 0.0 { d2 } else { f64::INFINITY }
    }

    /// The standard deviation of the drift along its widest direction at prediction `i`,
    /// pixels (`1/√λ_min(W)`), infinite for a degenerate weight.
    pub(crate) fn widest(&self, i: usize) -> f64 {
        let s = match self {
            Drift::Isotropic(sigma) => sigma[i],
            Drift::Inverse(w) => {
                let [a, b, c] = w[i];
                let smallest = 0.5 * (a + c) - (0.25 * (a - c) * (a - c) + b * b).sqrt();
                1.0 / smallest.sqrt()
            }
        };
        if s.is_finite() && s > 0.0 {
            s
        } else {
            f64::INFINITY
        }
    }
}

/// The data of one common-motion search.
pub(crate) struct Search<'a> {
    pub(crate) predicted: &'a [(f64, f64)],
    pub(crate) detections: &'a [(f64, f64)],
    /// The predictions' grid, cells of the gate.
    pub(crate) grid: &'a Grid,
    pub(crate) drift: Drift<'a>,
    pub(crate) config: &'a AssociationConfig,
}

/// A hypothesis's score and inliers.
#[derive(Debug, Clone, Copy)]
struct Scored {
    score: f64,
    inliers: usize,
}

/// The fewest unambiguous matches the assignment's gate is estimated from (see the
/// module's documentation).
pub const RESIDUAL_MATCHES: usize = 8;

/// The tightest assignment gate the residuals may set, pixels: a detector's own error.
pub const MIN_GATE_PX: f64 = 2.0;

/// The most a hypothesis may shrink the image locally (the similarities' zoom is at least
/// 1/2): a detection's predictions are searched within `2 × gate / ambiguity_ratio` of its
/// back-projection `H⁻¹ d`.
const SHRINK: f64 = 2.0;

impl Search<'_> {
    /// The unambiguous match of detection `j` under `c` (`inverse` = `c⁻¹`): its nearest
    /// corrected prediction `i` and their distance `e`, if `e` is within the gate and every
    /// other corrected prediction is farther than `e / ambiguity_ratio`.
    fn matched(&self, c: &Correction, inverse: &Correction, j: usize) -> Option<(usize, f64)> {
        let g = self.config.gate_px;
        let ratio = self.config.ambiguity_ratio;
        let d = self.detections[j];
        // Squared distances in the scan (the order is the same), one root at the end.
        let (mut first, mut second) = ((usize::MAX, f64::INFINITY), f64::INFINITY);
        self.grid
            .within(inverse.apply(d), SHRINK * g / ratio, |i, _| {
                let q = c.apply(self.predicted[i]);
                let e2 = (q.0 - d.0).powi(2) + (q.1 - d.1).powi(2);
                if e2 < first.1 {
                    second = first.1;
                    first = (i, e2);
                } else if e2 < second {
                    second = e2;
                }
            });
        let (e, second) = (first.1.sqrt(), second.sqrt());
        (e <= g && (ratio >= 1.0 || e < ratio * second)).then_some((first.0, e))
    }

    /// The score of `c` over the detections `which` (see the module's documentation): each
    /// detection unambiguously matched costs `4.5 e²/g²`, any other 4.5, plus the prior
    /// over the predictions.
    fn score(&self, c: &Correction, which: impl Iterator<Item = usize>) -> Scored {
        self.score_below(c, which, f64::INFINITY)
    }

    /// [`Search::score`], abandoned as soon as the partial score reaches `bound`: every
    /// term is non-negative, so the detections scored so far are a lower bound of the full
    /// score, and a hypothesis abandoned cannot score below `bound` (branch and bound: the
    /// best hypothesis found is the same, and a hopeless one costs a few detections instead
    /// of all, and no prior). An abandoned score is at least `bound`; its inliers are those
    /// counted when it was abandoned.
    fn score_below(
        &self,
        c: &Correction,
        which: impl Iterator<Item = usize>,
        bound: f64,
    ) -> Scored {
        let g = self.config.gate_px;
        let outlier = 4.5;
        let Some(inverse) = c.inverse() else {
            return Scored {
                score: f64::INFINITY,
                inliers: 0,
            };
        };
        // The data term summed first and the prior added after, as the full score is: the
        // partial sum is then a lower bound of it in floating point too.
        let (mut data, mut inliers) = (0.0, 0usize);
        for j in which {
            if data >= bound {
                break;
            }
            data += match self.matched(c, &inverse, j) {
                Some((_, e)) => {
                    inliers += 1;
                    outlier * (e / g).powi(2)
                }
                None => outlier,
            };
        }
        let score = if data >= bound {
            data
        } else {
            data + self.prior(c)
        };
        Scored {
            score: if score.is_nan() { f64::INFINITY } else { score },
            inliers,
        }
    }

    /// `½ mean_i sᵢᵀ Wᵢ sᵢ` over at most [`SCORED_PREDICTIONS`] predictions (a stride).
    fn prior(&self, c: &Correction) -> f64 {
        if c.h == Correction::IDENTITY.h {
            return 0.0;
        }
        let n = self.predicted.len();
        let k = n.min(SCORED_PREDICTIONS);
        let sum: f64 = (0..k)
            .map(|s| {
                let i = s * n / k;
                let p = self.predicted[i];
                let q = c.apply(p);
                self.drift.mahalanobis2(i, (q.0 - p.0, q.1 - p.1))
            })
            .sum();
        0.5 * sum / k.max(1) as f64
    }

    fn score_all(&self, c: &Correction) -> Scored {
        self.score(c, 0..self.detections.len())
    }

    /// The detections scored while sampling: at most [`SCORED_PREDICTIONS`], a stride.
    fn subset(&self) -> impl Iterator<Item = usize> + Clone {
        let m = self.detections.len();
        let k = m.min(SCORED_PREDICTIONS);
        (0..k).map(move |s| s * m / k)
    }

    /// The unambiguous pairs of `c`, (prediction, detection) points, whose distance is at
    /// most three times their median (at least 1 px): the fit's inliers, with the pairs a
    /// rough hypothesis matched by chance among dense predictions left out.
    fn pairs(&self, c: &Correction) -> Vec<Pair> {
        let Some(inverse) = c.inverse() else {
            return Vec::new();
        };
        let matched: Vec<(usize, usize, f64)> = (0..self.detections.len())
            .filter_map(|j| self.matched(c, &inverse, j).map(|(i, e)| (i, j, e)))
            .collect();
        let mut distances: Vec<f64> = matched.iter().map(|m| m.2).collect();
        distances.sort_unstable_by(f64::total_cmp);
        let limit = distances
            .get(distances.len() / 2)
            .map_or(0.0, |median| (3.0 * median).max(1.0));
        matched
            .iter()
            .filter(|m| m.2 <= limit)
            .map(|&(i, j, _)| (self.predicted[i], self.detections[j]))
            .collect()
    }

    /// The pixel gate of the assignment after the correction `c`: three standard deviations
    /// of its residual, `σ̂ = median(eⱼ) / √(2 ln 2)` over the detections it matches
    /// unambiguously (the median of a 2-D Gaussian's distance is `σ √(2 ln 2)`), at least
    /// [`MIN_GATE_PX`] and at most the configured gate; the configured gate with fewer than
    /// [`RESIDUAL_MATCHES`] matches. Precise predictions thus gate out the clutter and the
    /// stale predictions that a wide gate would give a detection by chance.
    pub(crate) fn residual_gate(&self, c: &Correction) -> f64 {
        let g = self.config.gate_px;
        let Some(inverse) = c.inverse() else {
            return g;
        };
        let mut e: Vec<f64> = (0..self.detections.len())
            .filter_map(|j| self.matched(c, &inverse, j).map(|m| m.1))
            .collect();
        if e.len() < RESIDUAL_MATCHES {
            return g;
        }
        let half = e.len() / 2;
        let (_, median, _) = e.select_nth_unstable_by(half, f64::total_cmp);
        let sigma = *median / (2.0 * std::f64::consts::LN_2).sqrt();
        (3.0 * sigma).clamp(MIN_GATE_PX.min(g), g)
    }

    /// Least squares on the unambiguous pairs of `start`, repeated (a homography, whose
    /// pairs grow as it bends to the constellation, up to six times), each kept if its full
    /// score is lower; the best and its score.
    fn refine(&self, start: Correction) -> (Correction, Scored) {
        let mut best = start;
        let mut best_score = self.score_all(&best);
        let rounds = if self.config.motion == CommonMotion::Homography {
            6
        } else {
            2
        };
        let focal = self
            .config
            .focal_px
            .filter(|_| self.config.motion == CommonMotion::Homography);
        let mut current = start;
        for _ in 0..rounds {
            let pairs = self.pairs(&current);
            // The model's fit and, with the focal length, the rotation's: the better one
            // is refined on.
            let fits = [
                Correction::fit(self.config.motion, &pairs),
                focal.and_then(|f| Correction::rotation_fit(&pairs, f)),
            ];
            let Some((refined, s)) = fits
                .into_iter()
                .flatten()
                .map(|c| (c, self.score_all(&c)))
                .min_by(|a, b| a.1.score.total_cmp(&b.1.score))
            else {
                break;
            };
            if s.score < best_score.score {
                best = refined;
                best_score = s;
            }
            current = refined;
        }
        (best, best_score)
    }
}

impl Search<'_> {
    /// The hypotheses of the pair (prediction `i1`, detection `d1`): its translation and,
    /// with the focal length, its smallest camera turn; with a second detection `d2`, a
    /// second pair for each (the prediction nearest to where that motion puts `d2` back)
    /// and the similarity and the rotation through both pairs.
    fn hypotheses(
        &self,
        (i1, d1): (usize, (f64, f64)),
        d2: Option<(f64, f64)>,
    ) -> [Option<Correction>; 4] {
        let gate = self.config.gate_px;
        let p1 = self.predicted[i1];
        let focal = self
            .config
            .focal_px
            .filter(|_| self.config.motion == CommonMotion::Homography);
        let shift = Correction::translation(d1.0 - p1.0, d1.1 - p1.1);
        let turn = focal.and_then(|f| Correction::turning(p1, d1, f));
        let mut out = [Some(shift), None, turn, None];
        let Some(d2) = d2 else {
            return out;
        };
        let base = (d2.0 - d1.0).hypot(d2.1 - d1.1);
        let second = |c: &Correction| {
            let back = c.inverse()?.apply(d2);
            let (i2, _) = self.grid.nearest(back, gate + 0.3 * base)?;
            (base > gate && i2 != i1).then_some(self.predicted[i2])
        };
        out[1] = second(&shift).and_then(|p2| Correction::through(p1, p2, d1, d2));
        if let (Some(f), Some(turn)) = (focal, turn) {
            out[3] =
                second(&turn).and_then(|p2| Correction::rotation_fit(&[(p1, d1), (p2, d2)], f));
        }
        out
    }
}

/// The common motion: the identity, or the best correction if it beats the identity by the
/// margin. Hypotheses come from candidate pairs found through the predictions' grid (a
/// detection and a prediction within three drift deviations of it give a translation; for a
/// similarity, a second detection and the prediction nearest to where that translation puts
/// it back give a similarity too), at most
/// [`AssociationConfig::hypotheses`] of them, each scored on at most
/// [`SCORED_PREDICTIONS`] predictions; the best and the identity are then refined by least
/// squares on their inliers (so a small consistent correction can win too).
pub(crate) fn common_motion(search: &Search<'_>) -> Correction {
    let (n, m) = (search.predicted.len(), search.detections.len());
    let identity = search.score_all(&Correction::IDENTITY);
    if search.config.motion == CommonMotion::None || n == 0 || m == 0 {
        return Correction {
            inliers: identity.inliers,
            scores: Scores {
                identity: identity.score,
                correction: f64::NAN,
            },
            ..Correction::IDENTITY
        };
    }
    let sampled = sample(search);
    let (mut best, mut best_score) = search.refine(Correction::IDENTITY);
    if best.h == Correction::IDENTITY.h {
        best_score.score = f64::INFINITY;
    }
    if let Some(c) = sampled {
        let (c, s) = search.refine(c);
        if s.score < best_score.score {
            (best, best_score) = (c, s);
        }
    }
    let scores = Scores {
        identity: identity.score,
        correction: best_score.score,
    };
    if best_score.score + search.config.margin < identity.score {
        Correction {
            inliers: best_score.inliers,
            corrected: true,
            scores,
            ..best
        }
    } else {
        Correction {
            inliers: identity.inliers,
            scores,
            ..Correction::IDENTITY
        }
    }
}

/// The best sampled hypothesis by its score on the subset, if any was formed.
fn sample(search: &Search<'_>) -> Option<Correction> {
    let (predicted, detections) = (search.predicted, search.detections);
    let (n, m) = (predicted.len(), detections.len());
    let config = search.config;
    let predictions = search.grid;
    let reach = 3.0
        * (0..n)
            .map(|i| search.drift.widest(i))
            .fold(0.0, f64::max)
            .min(1e6);
    // The hypotheses' samples: seeded by the problem's size, so that a run is reproducible.
    let mut sampler = Xoshiro256PlusPlus::seed_from_u64(((n as u64) << 32) ^ m as u64);
    let mut near = Vec::new();
    let mut best: Option<(Correction, f64)> = None;
    let mut pick = |around: (f64, f64), radius: f64, except: usize, s: &mut Xoshiro256PlusPlus| {
        near.clear();
        predictions.within(around, radius, |i, _| {
            if i != except {
                near.push(i);
            }
        });
        (!near.is_empty()).then(|| near[s.random_range(0..near.len())])
    };
    for _ in 0..config.hypotheses {
        let j1 = sampler.random_range(0..m);
        let d1 = detections[j1];
        let Some(i1) = pick(d1, reach, usize::MAX, &mut sampler) else {
            continue;
        };
        let d2 = (config.motion != CommonMotion::Translation && m >= 2 && n >= 2)
            .then(|| detections[sampler.random_range(0..m)]);
        for c in search.hypotheses((i1, d1), d2).into_iter().flatten() {
            let bound = best.map_or(f64::INFINITY, |b| b.1);
            let s = search.score_below(&c, search.subset(), bound).score;
            if best.is_none_or(|b| s < b.1) {
                best = Some((c, s));
            }
        }
    }
    best.map(|b| b.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bounded score is the full score bit for bit wherever the full score is below the
    /// bound, and at least the bound elsewhere: the best hypothesis of the branch and bound
    /// is the one of scoring every hypothesis in full.
    #[test]
    fn bounded_scores_are_exact_below_the_bound() {
        let mut s = Xoshiro256PlusPlus::seed_from_u64(0x0DDB_1A5E_5BAD_5EED);
        let mut uniform = |scale: f64| s.random_range(-0.5..0.5) * scale;
        let predicted: Vec<(f64, f64)> =
            (0..300).map(|_| (uniform(640.0), uniform(480.0))).collect();
        let truth = Correction::similarity(0.999, 0.035, 30.0, -12.0);
        let mut detections: Vec<(f64, f64)> = predicted
            .iter()
            .step_by(2)
            .map(|&p| truth.apply(p))
            .map(|(x, y)| (x + uniform(1.0), y + uniform(1.0)))
            .collect();
        detections.extend((0..40).map(|_| (uniform(640.0), uniform(480.0))));
        let config = AssociationConfig::default();
        let sigma = vec![25.0; predicted.len()];
        let search = Search {
            predicted: &predicted,
            detections: &detections,
            grid: &Grid::new(&predicted, config.gate_px),
            drift: Drift::Isotropic(&sigma),
            config: &config,
        };
        let (mut below, mut above) = (0, 0);
        for k in 0..200 {
            // Hypotheses near the truth (scores low) and far from it (scores high).
            let spread = if k % 2 == 0 { 2.0 } else { 80.0 };
            let c = Correction::similarity(
                0.999 + uniform(0.01),
                0.035 + uniform(0.01),
                30.0 + uniform(spread),
                -12.0 + uniform(spread),
            );
            let full = search.score(&c, search.subset());
            for bound in [
                0.0,
                0.5 * full.score,
                full.score,
                1.5 * full.score,
                40.0,
                400.0,
            ] {
                let bounded = search.score_below(&c, search.subset(), bound);
                if full.score < bound {
                    below += 1;
                    assert_eq!(
                        bounded.score.to_bits(),
                        full.score.to_bits(),
                        "{c:?} {bound}"
                    );
                    assert_eq!(bounded.inliers, full.inliers);
                } else {
                    above += 1;
                    assert!(bounded.score >= bound, "{c:?}: {} < {bound}", bounded.score);
                }
            }
        }
        assert!(below > 200 && above > 200, "{below} below, {above} above");
    }
}
