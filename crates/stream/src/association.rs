//! Re-acquisition: unlabelled detections given the labels of the live tracks they are.
//!
//! After a blackout every reconstructed point has drifted with the odometry's error, by about
//! the same image motion, often by more than the distance between two features: matching each
//! detection to its nearest prediction would swap features. So the common image motion of
//! the constellation is estimated first, robustly (RANSAC over candidate pairs: a
//! translation, a similarity, or a homography refined from the best similarity), the
//! predictions are corrected by it, and the detections are
//! then assigned to the tracks **globally** (the optimal assignment over the whole image,
//! Hungarian algorithm) within a gate: a pixel radius for the plain schemes, or, with the
//! filter, the Mahalanobis distance of each detection to its track's corrected prediction
//! under the track's own uncertainty ([`Gate::Mahalanobis`]). A detection outside the gate
//! of every corrected prediction stays unassigned (clutter), a track without a detection
//! stays predicted.
//!
//! The assignment is written here rather than taken from a crate: the well-kept assignment
//! crates solve integer or `Ord` costs, and the gate needs a rectangular problem with a
//! "none" option on both sides; the O(n³) shortest-augmenting-path form of the Hungarian
//! algorithm below is 60 lines and tested against brute force.

/// The model of the common image motion estimated before the assignment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CommonMotion {
    /// None: detections are assigned to the predictions as they are.
    None,
    /// A translation of the whole image.
    Translation,
    /// A similarity: a rotation about the optical axis, a scale and a translation (it also
    /// absorbs a depth error along the optical axis).
    Similarity,
    /// A homography: the image motion of a rotation of the camera exactly, and of a planar
    /// constellation's motion; started from the best similarity and refined on its inliers
    /// (direct linear transform on normalized coordinates). The default.
    #[default]
    Homography,
}

/// The settings of the association.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AssociationConfig {
    /// The gate, pixels: a detection is given to a track only within this distance of its
    /// prediction corrected by the common motion (also the inlier radius of the motion's
    /// estimation). Default 15 px.
    pub gate_px: f64,
    /// The common-motion model. Default [`CommonMotion::Homography`].
    pub motion: CommonMotion,
    /// The most motion hypotheses tried (all of them when the candidate pairs are fewer).
    /// Default 4000.
    pub hypotheses: usize,
    /// With the filter: the probability that a feature's detection falls inside its
    /// track's gate, the chi-square quantile of 2 degrees of freedom of the squared
    /// Mahalanobis distance, `d² ≤ −2 ln(1 − p)` ([`chi_square_gate`]). Default 0.999
    /// (`d² ≤ 13.8`).
    pub gate_probability: f64,
}

impl Default for AssociationConfig {
    fn default() -> Self {
        AssociationConfig {
            gate_px: 15.0,
            motion: CommonMotion::Homography,
            hypotheses: 4000,
            gate_probability: 0.999,
        }
    }
}

/// The squared Mahalanobis distance within which a 2-dof Gaussian falls with probability
/// `p`: `−2 ln(1 − p)` (the chi-square distribution of 2 degrees of freedom is exponential
/// with mean 2).
pub fn chi_square_gate(p: f64) -> f64 {
    -2.0 * (-p).ln_1p()
}

/// How a detection is tested against a track's corrected prediction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Gate<'a> {
    /// Within [`AssociationConfig::gate_px`] pixels (the plain schemes).
    Pixels,
    /// Within the chi-square gate of [`AssociationConfig::gate_probability`] of the squared
    /// Mahalanobis distance `d² = νᵀ S⁻¹ ν`, `ν` the detection minus the corrected
    /// prediction and `S` the prediction's covariance plus the image noise (the filter).
    /// `inverse[i] = [a, b, c]` is `S⁻¹ = [[a, b], [b, c]]` of prediction `i`.
    Mahalanobis {
        /// `S⁻¹` of every prediction.
        inverse: &'a [[f64; 3]],
    },
}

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
}

impl Correction {
    /// No correction.
    pub const IDENTITY: Correction = Correction {
        h: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        inliers: 0,
    };

    /// The translation by `(dx, dy)`.
    pub fn translation(dx: f64, dy: f64) -> Self {
        Correction {
            h: [1.0, 0.0, dx, 0.0, 1.0, dy, 0.0, 0.0, 1.0],
            inliers: 0,
        }
    }

    /// The similarity `p ↦ z p + t` in the complex plane, `z = zr + i zi`.
    pub fn similarity(zr: f64, zi: f64, tx: f64, ty: f64) -> Self {
        Correction {
            h: [zr, -zi, tx, zi, zr, ty, 0.0, 0.0, 1.0],
            inliers: 0,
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

    /// How far the correction moves the point `p`, pixels.
    pub fn shift(&self, p: (f64, f64)) -> f64 {
        let q = self.apply(p);
        (q.0 - p.0).hypot(q.1 - p.1)
    }

    /// The similarity mapping `(p1, p2)` to `(d1, d2)` (`p1 ≠ p2`), as complex numbers:
    /// `z = (d2 − d1)/(p2 − p1)`, `t = d1 − z p1`.
    fn through(p1: (f64, f64), p2: (f64, f64), d1: (f64, f64), d2: (f64, f64)) -> Option<Self> {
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
    fn fit(model: CommonMotion, pairs: &[Pair]) -> Option<Self> {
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
    Some(Correction { h: out, inliers: 0 })
}

/// A prediction and the detection matched to it.
type Pair = ((f64, f64), (f64, f64));

/// The outcome of one association.
#[derive(Debug, Clone, PartialEq)]
pub struct Association {
    /// The common motion found.
    pub correction: Correction,
    /// For each detection, in order: the index of the prediction it was given and its
    /// distance after the correction (pixels), or `None`.
    pub assigned: Vec<Option<(usize, f64)>>,
    /// For each detection, with [`Gate::Mahalanobis`]: its squared Mahalanobis distance to
    /// the corrected prediction it was given (`None` when unassigned or with the pixel
    /// gate).
    pub mahalanobis: Vec<Option<f64>>,
}

/// A small deterministic generator for the hypotheses' samples (xorshift64*).
struct Sampler(u64);

impl Sampler {
    fn below(&mut self, n: usize) -> usize {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as usize % n.max(1)
    }
}

/// Assigns `detections` to `predicted` points: the common motion first (see the module's
/// documentation), then the optimal assignment within the gate.
pub fn associate(
    predicted: &[(f64, f64)],
    detections: &[(f64, f64)],
    config: &AssociationConfig,
) -> Association {
    associate_gated(predicted, detections, config, Gate::Pixels)
}

/// [`associate`] with the gate `gate`: with [`Gate::Mahalanobis`] the assignment minimizes
/// the sum of the Mahalanobis distances `d` (each within `sqrt` of the chi-square gate), the
/// common motion is estimated as with the pixel gate.
pub fn associate_gated(
    predicted: &[(f64, f64)],
    detections: &[(f64, f64)],
    config: &AssociationConfig,
    gate: Gate<'_>,
) -> Association {
    let correction = common_motion(predicted, detections, config);
    let corrected: Vec<(f64, f64)> = predicted.iter().map(|&p| correction.apply(p)).collect();
    let pixels = |i: usize, j: usize| {
        let (p, d) = (corrected[i], detections[j]);
        (p.0 - d.0).hypot(p.1 - d.1)
    };
    let squared = |i: usize, j: usize, inverse: &[[f64; 3]]| {
        let (p, d) = (corrected[i], detections[j]);
        let (dx, dy) = (d.0 - p.0, d.1 - p.1);
        let [a, b, c] = inverse[i];
        a * dx * dx + 2.0 * b * dx * dy + c * dy * dy
    };
    let rows = match gate {
        Gate::Pixels => assign(predicted.len(), detections.len(), config.gate_px, &pixels),
        Gate::Mahalanobis { inverse } => {
            let limit = chi_square_gate(config.gate_probability).sqrt();
            // A distance that is not a number (a degenerate covariance) is out of the gate.
            let cost = |i: usize, j: usize| match squared(i, j, inverse) {
                d if d >= 0.0 => d.sqrt(),
                _ => f64::INFINITY,
            };
            assign(predicted.len(), detections.len(), limit, &cost)
        }
    };
    let mut assigned = vec![None; detections.len()];
    let mut mahalanobis = vec![None; detections.len()];
    for (i, j) in rows.into_iter().enumerate() {
        if let Some(j) = j {
            assigned[j] = Some((i, pixels(i, j)));
            if let Gate::Mahalanobis { inverse } = gate {
                mahalanobis[j] = Some(squared(i, j, inverse));
            }
        }
    }
    Association {
        correction,
        assigned,
        mahalanobis,
    }
}

/// The inliers of `c`: every prediction whose nearest detection after `c` is within the
/// gate, and the sum of those distances.
fn score(
    c: &Correction,
    predicted: &[(f64, f64)],
    detections: &[(f64, f64)],
    gate: f64,
) -> (usize, f64) {
    let mut inliers = 0;
    let mut residual = 0.0;
    for &p in predicted {
        let q = c.apply(p);
        let nearest = detections
            .iter()
            .map(|d| (q.0 - d.0).hypot(q.1 - d.1))
            .fold(f64::INFINITY, f64::min);
        if nearest <= gate {
            inliers += 1;
            residual += nearest;
        }
    }
    (inliers, residual)
}

/// The common motion: the hypothesis with the most inliers (then the least residual), among
/// no motion and the model's hypotheses from candidate pairs, refined by least squares on
/// its inliers.
fn common_motion(
    predicted: &[(f64, f64)],
    detections: &[(f64, f64)],
    config: &AssociationConfig,
) -> Correction {
    let gate = config.gate_px;
    let better = |a: (usize, f64), b: (usize, f64)| a.0 > b.0 || (a.0 == b.0 && a.1 < b.1);
    let mut best = Correction::IDENTITY;
    let mut best_score = score(&best, predicted, detections, gate);
    let (n, m) = (predicted.len(), detections.len());
    if config.motion != CommonMotion::None && n > 0 && m > 0 {
        let mut sampler = Sampler(0x9E37_79B9_7F4A_7C15 ^ (n as u64) << 32 ^ m as u64);
        let mut consider = |c: Correction| {
            let s = score(&c, predicted, detections, gate);
            if better(s, best_score) {
                best = c;
                best_score = s;
            }
        };
        match config.motion {
            CommonMotion::Translation if n * m <= config.hypotheses => {
                for p in predicted {
                    for d in detections {
                        consider(Correction::translation(d.0 - p.0, d.1 - p.1));
                    }
                }
            }
            CommonMotion::Translation => {
                for _ in 0..config.hypotheses {
                    let (p, d) = (predicted[sampler.below(n)], detections[sampler.below(m)]);
                    consider(Correction::translation(d.0 - p.0, d.1 - p.1));
                }
            }
            // A homography needs four right pairs at once, which random samples of the
            // candidate pairs rarely give: it starts from the best similarity (two pairs)
            // and is refined on the inliers below.
            CommonMotion::Similarity | CommonMotion::Homography if n >= 2 && m >= 2 => {
                for _ in 0..config.hypotheses {
                    let (i1, i2) = (sampler.below(n), sampler.below(n));
                    let (j1, j2) = (sampler.below(m), sampler.below(m));
                    if i1 == i2 || j1 == j2 {
                        continue;
                    }
                    let (p1, p2) = (predicted[i1], predicted[i2]);
                    if let Some(c) = Correction::through(p1, p2, detections[j1], detections[j2]) {
                        consider(c);
                    }
                }
            }
            _ => {}
        }
        // Refinement: least squares on the inliers, twice (a homography, whose inliers grow
        // as it bends to the constellation, up to six times).
        let rounds = if config.motion == CommonMotion::Homography {
            6
        } else {
            2
        };
        for _ in 0..rounds {
            let pairs: Vec<Pair> = predicted
                .iter()
                .filter_map(|&p| {
                    let q = best.apply(p);
                    detections
                        .iter()
                        .map(|&d| (d, (q.0 - d.0).hypot(q.1 - d.1)))
                        .filter(|(_, e)| *e <= gate)
                        .min_by(|a, b| a.1.total_cmp(&b.1))
                        .map(|(d, _)| (p, d))
                })
                .collect();
            let Some(refined) = Correction::fit(config.motion, &pairs) else {
                break;
            };
            let s = score(&refined, predicted, detections, gate);
            if !better(best_score, s) {
                best = refined;
                best_score = s;
            }
        }
    }
    Correction {
        inliers: best_score.0,
        ..best
    }
}

/// The optimal assignment of `n` rows to `m` columns of cost `cost(i, j)`, a pair allowed
/// only within `gate`, each row and column also free to stay unassigned at cost `gate`:
/// `out[i]` is row `i`'s column. The square problem of size `n + m` (rows, then one "none"
/// row per column; columns, then one "none" column per row) is solved by the shortest
/// augmenting path form of the Hungarian algorithm with potentials, O((n + m)³).
pub fn assign(
    n: usize,
    m: usize,
    gate: f64,
    cost: &dyn Fn(usize, usize) -> f64,
) -> Vec<Option<usize>> {
    let size = n + m;
    // Forbidden pairs cost more than any solution that leaves everything unassigned.
    let forbidden = 1.0 + 2.0 * gate * size as f64;
    let c = |i: usize, j: usize| -> f64 {
        match (i < n, j < m) {
            (true, true) => {
                let d = cost(i, j);
                if d <= gate { d } else { forbidden }
            }
            (true, false) | (false, true) => gate,
            (false, false) => 0.0,
        }
    };
    // 1-based arrays, column 0 the virtual start (the classic formulation).
    let mut u = vec![0.0; size + 1];
    let mut v = vec![0.0; size + 1];
    let mut row_of = vec![0usize; size + 1];
    let mut way = vec![0usize; size + 1];
    for i in 1..=size {
        row_of[0] = i;
        let mut j0 = 0;
        let mut min_to = vec![f64::INFINITY; size + 1];
        let mut used = vec![false; size + 1];
        loop {
            used[j0] = true;
            let i0 = row_of[j0];
            let (mut delta, mut j1) = (f64::INFINITY, 0);
            for j in 1..=size {
                if !used[j] {
                    let reduced = c(i0 - 1, j - 1) - u[i0] - v[j];
                    if reduced < min_to[j] {
                        min_to[j] = reduced;
                        way[j] = j0;
                    }
                    if min_to[j] < delta {
                        delta = min_to[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=size {
                if used[j] {
                    u[row_of[j]] += delta;
                    v[j] -= delta;
                } else {
                    min_to[j] -= delta;
                }
            }
            j0 = j1;
            if row_of[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            row_of[j0] = row_of[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut out = vec![None; n];
    for (j, &i) in row_of.iter().enumerate().take(m + 1).skip(1) {
        if (1..=n).contains(&i) && cost(i - 1, j - 1) <= gate {
            out[i - 1] = Some(j - 1);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every assignment of the rows (each to a column or none, columns used once), by brute
    /// force: the least total cost, a pair within the gate, "none" costing the gate on both
    /// sides.
    fn brute(n: usize, m: usize, gate: f64, cost: &dyn Fn(usize, usize) -> f64) -> f64 {
        fn go(
            i: usize,
            n: usize,
            m: usize,
            used: &mut Vec<bool>,
            gate: f64,
            cost: &dyn Fn(usize, usize) -> f64,
        ) -> f64 {
            if i == n {
                return gate * used.iter().filter(|u| !**u).count() as f64;
            }
            let mut best = gate + go(i + 1, n, m, used, gate, cost);
            for j in 0..m {
                if !used[j] && cost(i, j) <= gate {
                    used[j] = true;
                    best = best.min(cost(i, j) + go(i + 1, n, m, used, gate, cost));
                    used[j] = false;
                }
            }
            best
        }
        go(0, n, m, &mut vec![false; m], gate, cost)
    }

    #[test]
    fn the_assignment_is_optimal() {
        let mut s = Sampler(7);
        for case in 0..200 {
            let (n, m) = (1 + case % 5, 1 + (case / 5) % 6);
            let costs: Vec<f64> = (0..n * m).map(|_| s.below(1000) as f64 / 50.0).collect();
            let cost = |i: usize, j: usize| costs[i * m + j];
            let gate = 8.0;
            let out = assign(n, m, gate, &cost);
            let mut used = vec![false; m];
            let mut total = 0.0;
            for (i, j) in out.iter().enumerate() {
                match j {
                    Some(j) => {
                        assert!(!used[*j] && cost(i, *j) <= gate);
                        used[*j] = true;
                        total += cost(i, *j);
                    }
                    None => total += gate,
                }
            }
            total += gate * used.iter().filter(|u| !**u).count() as f64;
            let best = brute(n, m, gate, &cost);
            assert!(
                (total - best).abs() < 1e-9,
                "case {case}: {total} vs {best}"
            );
        }
    }

    /// A camera's rotation moves the image by a homography: started from the best
    /// similarity and refined on its inliers, it is found exactly among clutter, and the
    /// assignment follows, where the similarity alone mislabels points.
    #[test]
    fn a_homography_is_recovered_among_clutter() {
        let f = 800.0;
        let predicted: Vec<(f64, f64)> = (0..10)
            .map(|k| {
                (
                    -250.0 + 55.0 * k as f64,
                    -150.0 + 33.0 * ((k * 7) % 10) as f64,
                )
            })
            .collect();
        // The image motion of a rotation of 0.3 rad about the camera's y axis: a
        // homography K R K⁻¹, not a similarity.
        let (c, s) = (0.3f64.cos(), 0.3f64.sin());
        let rotate = |(x, y): (f64, f64)| {
            let (px, py, pz) = (x / f, y / f, 1.0);
            let (qx, qz) = (c * px + s * pz, -s * px + c * pz);
            (f * qx / qz, f * py / qz)
        };
        let mut detections: Vec<(f64, f64)> = predicted.iter().map(|&p| rotate(p)).collect();
        detections.reverse();
        detections.extend([(100.0, 100.0), (-200.0, 30.0), (40.0, -180.0)]);
        let similarity = associate(
            &predicted,
            &detections,
            &AssociationConfig {
                motion: CommonMotion::Similarity,
                ..AssociationConfig::default()
            },
        );
        let homography = associate(&predicted, &detections, &AssociationConfig::default());
        let right = |a: &Association| {
            (0..10)
                .filter(|&j| a.assigned[j].map(|g| g.0) == Some(9 - j))
                .count()
        };
        assert_eq!(right(&homography), 10);
        assert!(homography.assigned[10..].iter().all(Option::is_none));
        for p in &predicted {
            let (got, want) = (homography.correction.apply(*p), rotate(*p));
            assert!((got.0 - want.0).hypot(got.1 - want.1) < 1e-6);
        }
        assert!(
            right(&similarity) < 10,
            "a similarity cannot match a 0.3 rad turn"
        );
    }

    #[test]
    fn a_shifted_rotated_constellation_is_recovered_with_clutter() {
        // A grid of points 40 px apart, moved by a similarity of 90 px: nearest neighbours
        // would swap them all.
        let predicted: Vec<(f64, f64)> = (0..12)
            .map(|k| {
                (
                    -100.0 + 40.0 * (k % 4) as f64,
                    -60.0 + 40.0 * (k / 4) as f64,
                )
            })
            .collect();
        let (scale, rotation) = (1.04f64, 0.05f64);
        let truth =
            Correction::similarity(scale * rotation.cos(), scale * rotation.sin(), 70.0, -55.0);
        let mut detections: Vec<(f64, f64)> =
            predicted.iter().rev().map(|&p| truth.apply(p)).collect();
        detections.extend([(200.0, 150.0), (-250.0, 10.0), (5.0, 190.0)]);
        let a = associate(&predicted, &detections, &AssociationConfig::default());
        for (j, got) in a.assigned.iter().enumerate() {
            match j {
                0..12 => assert_eq!(got.map(|g| g.0), Some(11 - j), "detection {j}"),
                _ => assert_eq!(*got, None, "clutter {j}"),
            }
        }
        for p in &predicted {
            let (got, want) = (a.correction.apply(*p), truth.apply(*p));
            assert!((got.0 - want.0).hypot(got.1 - want.1) < 1e-9);
        }
        // Nearest neighbours alone would not do.
        let plain = AssociationConfig {
            motion: CommonMotion::None,
            ..AssociationConfig::default()
        };
        let a = associate(&predicted, &detections, &plain);
        assert!(
            a.assigned[..12]
                .iter()
                .enumerate()
                .any(|(j, g)| g.map(|g| g.0) != Some(11 - j))
        );
    }
}
