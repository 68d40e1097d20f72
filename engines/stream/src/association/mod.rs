//! Re-acquisition: unlabelled detections given the labels of the live tracks they are.
//!
//! After a blackout every reconstructed point has drifted with the odometry's error, by about
//! the same image motion, sometimes by more than the distance between two features: matching
//! each detection to its nearest prediction would swap features. So the common image motion
//! of the constellation is estimated first, robustly (RANSAC over candidate pairs: a
//! translation, a similarity, or a homography refined from the best similarity), and the
//! identity (no correction) is always one of the hypotheses: each is scored by its residuals
//! and by how large a correction it needs against what the drift can be ([`motion`]), so that
//! "no correction" wins where the predictions are good, and a correction must beat it by a
//! margin. The predictions are corrected by the winner, and the detections are then assigned
//! to the tracks **optimally** within a gate: a pixel radius for the plain schemes, or, with
//! the filter, the Mahalanobis distance of each detection to its track's corrected prediction
//! under the track's own uncertainty ([`Gate::Mahalanobis`]). A detection outside the gate
//! of every corrected prediction stays unassigned (clutter), a track without a detection
//! stays predicted, and an ambiguous pair (another detection in the gate of the same
//! prediction at a similar cost, or another prediction for the same detection) is left
//! unassigned rather than guessed (the ratio test, [`AssociationConfig::ambiguity_ratio`]).
//!
//! The work is O((n + m) log(n + m)) in the predictions `n` and detections `m` for sparse
//! images: the gated pairs are found through a uniform grid of the detections (each
//! prediction's [`MAX_CANDIDATES`] nearest within its gate), the assignment is solved per
//! connected component of the gate graph (union-find; [`pathfinding`]'s Kuhn–Munkres on
//! each, see [`assign`](self#the-assignment)), and the motion's hypotheses are bounded in
//! number and each scored on at most [`SCORED_PREDICTIONS`] predictions through the grid.
//! Nothing is done when there are no detections or no predictions.
//!
//! # The assignment
//!
//! The optimal assignment is [`pathfinding::kuhn_munkres`] (a maintained crate, its releases
//! regular, with the algorithm's own tests), on each connected component of at most
//! [`MAX_COMPONENT`] points: the gated problem with "none" allowed on both sides at the
//! gate's cost is rewritten as its maximum-weight form on integer weights (`2g − c` on a
//! gated pair of cost `c`, 0 elsewhere, scaled to a resolution of `g/10⁹`). A larger
//! component, a crowd of points all mutually gated, is left unassigned and counted: its
//! pairs are ambiguous by construction.

mod assign;
mod grid;
pub mod motion;

pub use assign::MAX_COMPONENT;
pub use motion::{Correction, MAX_ROLL, MIN_GATE_PX, RESIDUAL_MATCHES, SCORED_PREDICTIONS, Scores};

use assign::Edge;
use grid::Grid;
use motion::{Drift, Search};

/// The minimum-cost assignment of `detections` to `predictions` over the gated `pairs`
/// `(prediction, detection, cost)`: a pair of cost above `gate` is no candidate, and leaving
/// a prediction or a detection unassigned costs `gate` each. Solved per connected component
/// of the gate graph, as the re-acquisition does. Returns, for each prediction, the
/// detection it was given.
pub fn assign_pairs(
    predictions: usize,
    detections: usize,
    pairs: &[(usize, usize, f64)],
    gate: f64,
) -> Vec<Option<usize>> {
    let edges: Vec<assign::Edge> = pairs
        .iter()
        .copied()
        .filter(|&(i, j, c)| i < predictions && j < detections && c.is_finite() && c <= gate)
        .collect();
    let assigned = assign::assign_sparse(predictions, detections, &edges, gate, 1.0);
    let mut of_prediction = vec![None; predictions];
    for (j, i) in assigned.of_detection.iter().enumerate() {
        if let Some(i) = *i {
            of_prediction[i] = Some(j);
        }
    }
    of_prediction
}

/// The most gated detections kept per prediction (its nearest): beyond a few, more
/// candidates in one gate only make the pair ambiguous.
pub const MAX_CANDIDATES: usize = 8;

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
    /// estimation, three standard deviations of its residual). Default 15 px.
    pub gate_px: f64,
    /// The common-motion model. Default [`CommonMotion::Homography`].
    pub motion: CommonMotion,
    /// The most motion hypotheses tried. Default 4000.
    pub hypotheses: usize,
    /// With the filter: the probability that a feature's detection falls inside its
    /// track's gate, the chi-square quantile of 2 degrees of freedom of the squared
    /// Mahalanobis distance, `d² ≤ −2 ln(1 − p)` (the filter's
    /// [`chi_square_2dof`](vislink_filter::chi_square_2dof) of `1 − p`). Default 0.999
    /// (`d² ≤ 13.8`).
    pub gate_probability: f64,
    /// The drift prior of the plain schemes: the standard deviation of a prediction's
    /// image drift, pixels, is `drift_px + drift_px_per_s · age` (`age` the time since the
    /// track was last seen). Default 10 px.
    pub drift_px: f64,
    /// The drift prior's growth with the time since a track was last seen, pixels per
    /// second. Default 50 px/s.
    pub drift_px_per_s: f64,
    /// How much lower (better) than the identity's a correction's score must be to be
    /// applied, in units of the negative log-likelihood ([`motion`]). Default 3.
    pub margin: f64,
    /// The ratio test: an assigned pair of cost `c` is left unassigned if another gated
    /// detection of its prediction, or another gated prediction of its detection, costs
    /// less than `c / ambiguity_ratio`. 1 turns the test off. Default 0.8.
    pub ambiguity_ratio: f64,
    /// The focal length, pixels, of the camera the predictions and detections are written
    /// in (centred pixels, math §1.1). With it, the homography model also tries the image
    /// motion of a pure camera rotation, `H = K R K⁻¹`, from one pair (the smallest turn)
    /// and from two (Kabsch), and refines it as a rotation: the drift of a biased gyro,
    /// which a similarity does not reach and a homography's eight parameters fit only from
    /// many right pairs. The stream estimator sets its camera's when this is `None`.
    /// Default `None`.
    pub focal_px: Option<f64>,
}

impl Default for AssociationConfig {
    fn default() -> Self {
        AssociationConfig {
            gate_px: 15.0,
            motion: CommonMotion::Homography,
            hypotheses: 4000,
            gate_probability: 0.999,
            drift_px: 10.0,
            drift_px_per_s: 50.0,
            margin: 3.0,
            ambiguity_ratio: 0.8,
            focal_px: None,
        }
    }
}

/// How a detection is tested against a track's corrected prediction, and what the drift
/// can be.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Gate<'a> {
    /// Within [`AssociationConfig::gate_px`] pixels (the plain schemes); the drift prior is
    /// [`AssociationConfig::drift_px`] at every prediction.
    Pixels,
    /// Within [`AssociationConfig::gate_px`] pixels; `age_s[i]` is the time since the track
    /// of prediction `i` was last seen, s, and its drift prior
    /// `drift_px + drift_px_per_s · age_s[i]`.
    Aged {
        /// The age of every prediction, s.
        age_s: &'a [f64],
    },
    /// Within the chi-square gate of [`AssociationConfig::gate_probability`] of the squared
    /// Mahalanobis distance `d² = νᵀ S⁻¹ ν`, `ν` the detection minus the corrected
    /// prediction and `S` the prediction's covariance plus the image noise (the filter).
    /// `inverse[i] = [a, b, c]` is `S⁻¹ = [[a, b], [b, c]]` of prediction `i`. The drift's
    /// covariance of the correction's prior is `S + σᵢ² I`, `σᵢ` the drift prior of
    /// [`Gate::Aged`] (the common drift of a biased odometry, which the filter's white
    /// noise does not model).
    Mahalanobis {
        /// `S⁻¹` of every prediction.
        inverse: &'a [[f64; 3]],
        /// The age of every prediction, s (as [`Gate::Aged`]).
        age_s: &'a [f64],
    },
}

/// The outcome of one association.
#[derive(Debug, Clone, PartialEq)]
pub struct Association {
    /// The common motion found, with the scores that chose it.
    pub correction: Correction,
    /// For each detection, in order: the index of the prediction it was given and its
    /// distance after the correction (pixels), or `None`.
    pub assigned: Vec<Option<(usize, f64)>>,
    /// For each detection, with [`Gate::Mahalanobis`]: its squared Mahalanobis distance to
    /// the corrected prediction it was given (`None` when unassigned or with the pixel
    /// gate).
    pub mahalanobis: Vec<Option<f64>>,
    /// Pairs of the optimal assignment left unassigned by the ratio test.
    pub ambiguous: usize,
    /// Detections left unassigned because their component of the gate graph had more than
    /// [`MAX_COMPONENT`] points.
    pub crowded: usize,
    /// The pixel gate the assignment used: [`AssociationConfig::gate_px`], or tighter where
    /// the common motion's residuals show more precise predictions
    /// (see [`motion`]).
    pub gate_px: f64,
}

/// Assigns `detections` to `predicted` points with the pixel gate: the common motion first
/// (see the module's documentation), then the optimal assignment within the gate.
pub fn associate(
    predicted: &[(f64, f64)],
    detections: &[(f64, f64)],
    config: &AssociationConfig,
) -> Association {
    associate_gated(predicted, detections, config, Gate::Pixels)
}

/// [`associate`] with the gate `gate`: with [`Gate::Mahalanobis`] the assignment minimizes
/// the sum of the Mahalanobis distances `d` (each within `sqrt` of the chi-square gate), the
/// common motion is estimated with the pixel gate as its inlier radius and the filter's
/// covariance as its drift prior.
pub fn associate_gated(
    predicted: &[(f64, f64)],
    detections: &[(f64, f64)],
    config: &AssociationConfig,
    gate: Gate<'_>,
) -> Association {
    let (n, m) = (predicted.len(), detections.len());
    let mut out = Association {
        correction: Correction::IDENTITY,
        assigned: vec![None; m],
        mahalanobis: vec![None; m],
        ambiguous: 0,
        crowded: 0,
        gate_px: config.gate_px,
    };
    if n == 0 || m == 0 {
        return out;
    }
    let ages = match gate {
        Gate::Pixels => &[][..],
        Gate::Aged { age_s } | Gate::Mahalanobis { age_s, .. } => age_s,
    };
    let sigma: Vec<f64> = (0..n)
        .map(|i| config.drift_px + config.drift_px_per_s * ages.get(i).map_or(0.0, |a| a.max(0.0)))
        .collect();
    let combined: Vec<[f64; 3]>;
    let drift = match gate {
        Gate::Mahalanobis { inverse, .. } => {
            combined = (0..n)
                .map(|i| drift_inverse(inverse[i], sigma[i]))
                .collect();
            Drift::Inverse(&combined)
        }
        _ => Drift::Isotropic(&sigma),
    };
    let search = Search {
        predicted,
        detections,
        grid: &Grid::new(predicted, config.gate_px),
        drift,
        config,
    };
    out.correction = motion::common_motion(&search);
    if !matches!(gate, Gate::Mahalanobis { .. }) {
        out.gate_px = search.residual_gate(&out.correction);
    }
    let config = &AssociationConfig {
        gate_px: out.gate_px,
        ..*config
    };
    let grid = Grid::new(detections, config.gate_px);
    let corrected: Vec<(f64, f64)> = predicted.iter().map(|&p| out.correction.apply(p)).collect();
    let (edges, limit) = gated_pairs(&corrected, &grid, config, gate);
    let assigned = assign::assign_sparse(n, m, &edges, limit, config.ambiguity_ratio);
    out.ambiguous = assigned.ambiguous;
    out.crowded = assigned.crowded;
    for (j, i) in assigned.of_detection.iter().enumerate() {
        if let Some(i) = *i {
            let (p, d) = (corrected[i], detections[j]);
            out.assigned[j] = Some((i, (p.0 - d.0).hypot(p.1 - d.1)));
            if let Gate::Mahalanobis { inverse, .. } = gate {
                out.mahalanobis[j] = Some(squared_mahalanobis(inverse[i], p, d));
            }
        }
    }
    out
}

/// `(S + σ² I)⁻¹` from `S⁻¹ = [[a, b], [b, c]]`: the drift's covariance is the filter's
/// own plus the prior's (the common drift of a biased odometry the filter does not model);
/// `I / σ²` if `S⁻¹` is degenerate.
fn drift_inverse([a, b, c]: [f64; 3], sigma: f64) -> [f64; 3] {
    let det = a * c - b * b;
    let (sa, sb, sc) = (c / det + sigma * sigma, -b / det, a / det + sigma * sigma);
    let d = sa * sc - sb * sb;
    let w = [sc / d, -sb / d, sa / d];
    match w.iter().all(|v| v.is_finite()) && d > 0.0 {
        true => w,
        false => [1.0 / (sigma * sigma), 0.0, 1.0 / (sigma * sigma)],
    }
}

/// `νᵀ S⁻¹ ν`, `ν = d − p`, `S⁻¹ = [[a, b], [b, c]]`: the squared Mahalanobis distance that
/// the gate tests, and the drift prior's weight ([`Drift`]).
pub(crate) fn squared_mahalanobis([a, b, c]: [f64; 3], p: (f64, f64), d: (f64, f64)) -> f64 {
    let (dx, dy) = (d.0 - p.0, d.1 - p.1);
    a * dx * dx + 2.0 * b * dx * dy + c * dy * dy
}

/// The gated pairs of the corrected predictions and the detections (each prediction's
/// [`MAX_CANDIDATES`] nearest within its gate, found through the grid) and the gate on
/// their cost: the pixel distance within `gate_px`, or with the filter the Mahalanobis
/// distance `d` within the chi-square gate's `sqrt`, searched within the pixel radius of
/// the gate's ellipse (`√(χ² / λ_min(S⁻¹))`). A distance that is not a number (a degenerate
/// covariance) is out of the gate.
fn gated_pairs(
    corrected: &[(f64, f64)],
    grid: &Grid,
    config: &AssociationConfig,
    gate: Gate<'_>,
) -> (Vec<Edge>, f64) {
    let chi_square = vislink_filter::chi_square_2dof(1.0 - config.gate_probability);
    let limit = match gate {
        Gate::Mahalanobis { .. } => chi_square.sqrt(),
        _ => config.gate_px,
    };
    let mut edges = Vec::new();
    let mut near: Vec<(f64, usize)> = Vec::new();
    for (i, &p) in corrected.iter().enumerate() {
        near.clear();
        match gate {
            Gate::Mahalanobis { inverse, .. } => {
                let radius = limit * Drift::Inverse(inverse).widest(i);
                grid.within(p, radius, |j, _| {
                    let d2 = squared_mahalanobis(inverse[i], p, grid.point(j));
                    if vislink_filter::within_gate(d2, chi_square) {
                        near.push((d2.sqrt(), j));
                    }
                });
            }
            _ => grid.within(p, limit, |j, d2| near.push((d2.sqrt(), j))),
        }
        near.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        edges.extend(near.iter().take(MAX_CANDIDATES).map(|&(c, j)| (i, j, c)));
    }
    (edges, limit)
}

#[cfg(test)]
mod tests {
    use super::*;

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
        // The turn moves the points by up to 280 px: a drift prior that allows it.
        let wide = AssociationConfig {
            drift_px: 300.0,
            ..AssociationConfig::default()
        };
        let similarity = associate(
            &predicted,
            &detections,
            &AssociationConfig {
                motion: CommonMotion::Similarity,
                ..wide
            },
        );
        let homography = associate(&predicted, &detections, &wide);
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

    /// A camera turned by `R` sees the camera-frame point `c` at `R c`: its image motion is
    /// [`Correction::rotation`] exactly, recovered by Kabsch from two pairs, and the
    /// smallest turn maps its pair exactly.
    #[test]
    fn a_pure_rotation_is_recovered_from_two_pairs() {
        let f = 500.0;
        let r = nalgebra::Rotation3::from_euler_angles(0.04, 0.13, -0.03);
        let points = [
            nalgebra::Point3::new(-1.2, 0.4, 3.5),
            nalgebra::Point3::new(0.9, -0.7, 5.0),
            nalgebra::Point3::new(0.2, 0.8, 4.2),
            nalgebra::Point3::new(-0.3, -1.1, 6.1),
        ];
        let image = |c: &nalgebra::Point3<f64>| (f * c.x / c.z, f * c.y / c.z);
        let pairs: Vec<motion::Pair> = points.iter().map(|c| (image(c), image(&(r * c)))).collect();
        let exact = Correction::rotation(&r, f).unwrap();
        let fitted = Correction::rotation_fit(&pairs[..2], f).unwrap();
        for &(p, d) in &pairs {
            for c in [exact, fitted] {
                let q = c.apply(p);
                assert!((q.0 - d.0).hypot(q.1 - d.1) < 1e-9, "{q:?} against {d:?}");
            }
        }
        let (p, d) = pairs[2];
        let q = Correction::turning(p, d, f).unwrap().apply(p);
        assert!((q.0 - d.0).hypot(q.1 - d.1) < 1e-9);
        // One pair does not fix a rotation, and a half turn is no re-acquisition.
        assert_eq!(Correction::rotation_fit(&pairs[..1], f), None);
        let half = nalgebra::Rotation3::from_euler_angles(0.0, 1.7, 0.0);
        assert_eq!(Correction::rotation(&half, f), None);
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
        // A drift prior that allows the 90 px motion.
        let wide = AssociationConfig {
            drift_px: 100.0,
            ..AssociationConfig::default()
        };
        let a = associate(&predicted, &detections, &wide);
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
            ..wide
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
