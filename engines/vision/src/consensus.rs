//! The common image motion of a re-acquisition: how the best appearance candidates of the
//! tracks sit relative to their predictions, as one map of the image, so that what is left
//! per track (its residual) tells the right candidate from a look-alike nearby.
//!
//! After a blackout the predictions share most of their error (a clock offset between
//! images and inputs, an error in the integrated rotation): under a fast roll that error is
//! a rotation of the image, not a shift, so the map is affine (`c = A p + b`), fitted by
//! least squares on the pairs it explains, trimmed in rounds (a robust fit: most tracks'
//! best candidate is right, a few are look-alikes). With few pairs it is the median shift.

/// An affine map of raw pixels, `(u, v) ↦ A (u, v) + b`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImageMotion {
    /// Row-major `[a11, a12, b1, a21, a22, b2]`.
    pub m: [f64; 6],
}

/// A prediction and its best candidate, raw pixels.
pub type Pair = ((f64, f64), (f64, f64));

/// Pairs a residual must be under to count as explained, px.
const INLIER_PX: f64 = 2.0;
/// The least number of pairs for an affine fit (three determine it; more to trim).
const AFFINE_MIN: usize = 8;

impl ImageMotion {
    /// The map `(u, v) ↦ (u + dx, v + dy)`.
    pub fn shift(dx: f64, dy: f64) -> Self {
        ImageMotion {
            m: [1.0, 0.0, dx, 0.0, 1.0, dy],
        }
    }

    /// The map of `p`.
    pub fn apply(&self, (u, v): (f64, f64)) -> (f64, f64) {
        let m = &self.m;
        (m[0] * u + m[1] * v + m[2], m[3] * u + m[4] * v + m[5])
    }

    fn residual(&self, (p, c): Pair) -> f64 {
        let q = self.apply(p);
        (q.0 - c.0).hypot(q.1 - c.1)
    }

    fn inliers(&self, pairs: &[Pair]) -> usize {
        pairs
            .iter()
            .filter(|&&pc| self.residual(pc) < INLIER_PX)
            .count()
    }

    /// The common motion taking each prediction `p` to its best candidate `c` of `pairs`:
    /// the identity below 3 pairs, the median shift below 8 pairs, else the trimmed
    /// affine fit when it explains more pairs (within 2 px) than the median shift.
    pub fn fit(pairs: &[Pair]) -> Self {
        if pairs.len() < 3 {
            return ImageMotion::shift(0.0, 0.0);
        }
        let median = |mut v: Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let shift = ImageMotion::shift(
            median(pairs.iter().map(|(p, c)| c.0 - p.0).collect()),
            median(pairs.iter().map(|(p, c)| c.1 - p.1).collect()),
        );
        if pairs.len() < AFFINE_MIN {
            return shift;
        }
        // From the shift on, each round refits on the pairs within a gate that halves.
        let mut model = shift;
        for gate in [32.0, 16.0, 8.0, 4.0, INLIER_PX] {
            let kept: Vec<_> = pairs
                .iter()
                .copied()
                .filter(|&pc| model.residual(pc) < gate)
                .collect();
            match affine_least_squares(&kept) {
                Some(m) if kept.len() >= AFFINE_MIN => model = m,
                _ => break,
            }
        }
        if model.inliers(pairs) > shift.inliers(pairs) {
            model
        } else {
            shift
        }
    }
}

/// The least-squares affine map of `pairs` (the normal equations of `[u v 1]`, solved for
/// both output coordinates; coordinates centred for conditioning); `None` if degenerate
/// (the points on a line).
fn affine_least_squares(pairs: &[Pair]) -> Option<ImageMotion> {
    let n = pairs.len() as f64;
    if pairs.len() < 3 {
        return None;
    }
    let (mu, mv) = pairs
        .iter()
        .fold((0.0, 0.0), |a, (p, _)| (a.0 + p.0 / n, a.1 + p.1 / n));
    let mut ata = nalgebra::Matrix3::<f64>::zeros();
    let mut atx = nalgebra::Vector3::<f64>::zeros();
    let mut aty = nalgebra::Vector3::<f64>::zeros();
    for &(p, c) in pairs {
        let a = nalgebra::Vector3::new(p.0 - mu, p.1 - mv, 1.0);
        ata += a * a.transpose();
        atx += a * c.0;
        aty += a * c.1;
    }
    let inv = ata.try_inverse()?;
    let (x, y) = (inv * atx, inv * aty);
    // Back from centred coordinates: c = A (p − μ) + b' = A p + (b' − A μ).
    let m = [
        x[0],
        x[1],
        x[2] - x[0] * mu - x[1] * mv,
        y[0],
        y[1],
        y[2] - y[0] * mu - y[1] * mv,
    ];
    m.iter().all(|v| v.is_finite()).then_some(ImageMotion { m })
}

/// The common motion a re-acquisition corrects its predictions by (`[tracker]
/// common_motion`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommonMotion {
    /// An affine map of the image ([`ImageMotion`]): it also follows the shear of a
    /// rolling shutter under rotation, which a rigid correction cannot.
    Image,
    /// A camera pose correction ([`PoseCorrection`], each point with its parallax), used
    /// when it explains (within 2 px) at least as many best candidates as the image map,
    /// else the map: for a global-shutter camera with good depths.
    Pose,
}

/// A prediction with its depth and a candidate, in undistorted normalized coordinates:
/// the predicted point `p`, its predicted depth `z` (m), the candidate `c`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthPair {
    /// The predicted point, normalized.
    pub p: (f64, f64),
    /// The predicted depth, m.
    pub z: f64,
    /// The candidate, normalized.
    pub c: (f64, f64),
}

/// A small correction `δ = (δv, δω)` (m, rad; the new camera's frame) of the camera pose
/// predicted through a blackout: the camera is really at the predicted pose moved by
/// `exp(δ)`, so to first order each point's normalized image moves by `L(x, y, z) δ` with
/// the point's own depth (the interaction matrix, math §1.2, normalized rows
/// `[−1/z, 0, x/z, xy, −(1+x²), y]`, `[0, −1/z, y/z, 1+y², −xy, −x]`). After a blackout
/// the predictions' error is mostly that of the integrated camera motion, shared by every
/// point but with the parallax of its depth, which no map of the image has.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseCorrection {
    /// `[δvx, δvy, δvz, δωx, δωy, δωz]`.
    pub delta: [f64; 6],
}

/// The least number of pairs for a pose fit (six unknowns; more to trim).
const POSE_MIN: usize = 10;

/// The two normalized interaction rows of the point `(x, y)` at depth `z` (math §1.2).
fn interaction((x, y): (f64, f64), z: f64) -> [[f64; 6]; 2] {
    [
        [-1.0 / z, 0.0, x / z, x * y, -(1.0 + x * x), y],
        [0.0, -1.0 / z, y / z, 1.0 + y * y, -x * y, -x],
    ]
}

impl PoseCorrection {
    /// No correction.
    pub fn none() -> Self {
        PoseCorrection { delta: [0.0; 6] }
    }

    /// The corrected normalized point of the prediction `p` at depth `z`: `p + L(p, z) δ`.
    pub fn apply(&self, p: (f64, f64), z: f64) -> (f64, f64) {
        let l = interaction(p, z);
        let dot = |row: &[f64; 6]| row.iter().zip(&self.delta).map(|(a, b)| a * b).sum::<f64>();
        (p.0 + dot(&l[0]), p.1 + dot(&l[1]))
    }

    /// The residual of a pair, px (normalized distance times `focal`).
    fn residual(&self, pair: &DepthPair, focal: f64) -> f64 {
        let q = self.apply(pair.p, pair.z);
        focal * (q.0 - pair.c.0).hypot(q.1 - pair.c.1)
    }

    /// The robust fit of the correction taking each prediction to its candidate: from the
    /// residuals `start` (px) of a first model, rounds of least squares on the pairs within
    /// a gate that halves from 32 px to 2 px, each round's gate on the previous round's
    /// residuals. `None` with fewer than 10 pairs in a round, or a degenerate geometry.
    pub fn fit(pairs: &[DepthPair], start: &[f64], focal: f64) -> Option<Self> {
        let mut residuals = start.to_vec();
        let mut model = None;
        for gate in [32.0, 16.0, 8.0, 4.0, INLIER_PX] {
            let kept: Vec<DepthPair> = pairs
                .iter()
                .zip(&residuals)
                .filter(|(_, r)| **r < gate)
                .map(|(p, _)| *p)
                .collect();
            if kept.len() < POSE_MIN {
                break;
            }
            let m = pose_least_squares(&kept)?;
            residuals = pairs.iter().map(|p| m.residual(p, focal)).collect();
            model = Some(m);
        }
        model
    }

    /// How many of `pairs` the correction explains within 2 px.
    pub fn inliers(&self, pairs: &[DepthPair], focal: f64) -> usize {
        pairs
            .iter()
            .filter(|p| self.residual(p, focal) < INLIER_PX)
            .count()
    }
}

/// The least-squares correction of `pairs`: the normal equations `Σ LᵀL δ = Σ Lᵀ (c − p)`,
/// with a ridge of 1e-6 of their mean diagonal so that a combination the points cannot
/// tell apart (a sideways translation and a pan, for points at one depth) stays small
/// rather than large and opposite; `None` if singular or not finite.
fn pose_least_squares(pairs: &[DepthPair]) -> Option<PoseCorrection> {
    let mut ata = nalgebra::Matrix6::<f64>::zeros();
    let mut atb = nalgebra::Vector6::<f64>::zeros();
    for pair in pairs {
        let l = interaction(pair.p, pair.z);
        let r = [pair.c.0 - pair.p.0, pair.c.1 - pair.p.1];
        for (row, e) in l.iter().zip(r) {
            let a = nalgebra::Vector6::from_row_slice(row);
            ata += a * a.transpose();
            atb += a * e;
        }
    }
    let ridge = 1e-6 * ata.trace() / 6.0;
    ata += nalgebra::Matrix6::identity() * ridge;
    let delta = ata.cholesky()?.solve(&atb);
    delta.iter().all(|v| v.is_finite()).then(|| PoseCorrection {
        delta: [delta[0], delta[1], delta[2], delta[3], delta[4], delta[5]],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A rotation of the image by 5° about its centre with a shift, seen by 40 tracks of
    /// which 10 picked a look-alike 6 px off: the fit recovers the rotation, the median
    /// shift cannot.
    #[test]
    fn a_rotation_of_the_image_is_recovered_despite_look_alikes() {
        let (s, c) = 5f64.to_radians().sin_cos();
        let truth = ImageMotion {
            m: [
                c,
                -s,
                320.0 - c * 320.0 + s * 240.0 + 3.0,
                s,
                c,
                240.0 - s * 320.0 - c * 240.0 - 2.0,
            ],
        };
        let pairs: Vec<_> = (0..40)
            .map(|k| {
                let p = (
                    40.0 + 13.0 * f64::from(k % 8) * 7.0,
                    30.0 + 80.0 * f64::from(k / 8),
                );
                let mut q = truth.apply(p);
                if k % 4 == 1 {
                    q.0 += 6.0;
                }
                (p, q)
            })
            .collect();
        let fit = ImageMotion::fit(&pairs);
        for &(p, _) in &pairs {
            let (a, b) = (fit.apply(p), truth.apply(p));
            assert!((a.0 - b.0).hypot(a.1 - b.1) < 1e-6, "{a:?} {b:?}");
        }
        let med = ImageMotion::fit(&pairs[..7]);
        assert_eq!(med.m[0], 1.0, "below the affine minimum: a shift");
        assert_eq!(ImageMotion::fit(&pairs[..2]), ImageMotion::shift(0.0, 0.0));
    }
    /// A camera whose pose after a blackout is off by a known small twist, over points at
    /// depths from 0.8 m to 4 m: the true images are the exact rigid-body reprojections
    /// (the points moved by `exp(δ)⁻¹`), a quarter of the candidates are look-alikes 7 px
    /// off. The pose fit recovers the twist and puts every right candidate within 0.25 px
    /// (the first-order model's remainder, of errors up to 30 px); the affine map of the
    /// image cannot follow the parallax and leaves some over 1 px.
    #[test]
    fn a_camera_pose_error_is_recovered_with_parallax() {
        use vislink_core::{Twist, se3_exp};
        let f = 525.0;
        let truth = [0.03, -0.02, 0.025, 0.012, -0.009, 0.015];
        let motion = se3_exp(
            &Twist {
                linear: nalgebra::Vector3::new(truth[0], truth[1], truth[2]),
                angular: nalgebra::Vector3::new(truth[3], truth[4], truth[5]),
            },
            1.0,
        );
        let mut pairs = Vec::new();
        let mut right = Vec::new();
        for k in 0..60 {
            let p = (
                -0.5 + 0.13 * f64::from(k % 8),
                -0.38 + 0.1 * f64::from(k / 8),
            );
            let z = 0.8 + 3.2 * f64::from((k * 7) % 11) / 10.0;
            let moved = motion.inverse_transform_point(&nalgebra::Point3::new(p.0 * z, p.1 * z, z));
            let mut c = (moved.x / moved.z, moved.y / moved.z);
            let look_alike = k % 4 == 1;
            if look_alike {
                c.0 += 7.0 / f;
            }
            pairs.push(DepthPair { p, z, c });
            right.push(!look_alike);
        }
        let start: Vec<f64> = pairs
            .iter()
            .map(|q| f * (q.c.0 - q.p.0).hypot(q.c.1 - q.p.1))
            .collect();
        assert!(
            start.iter().cloned().fold(0.0, f64::max) > 20.0,
            "a large error to correct"
        );
        let fit = PoseCorrection::fit(&pairs, &start, f).unwrap();
        for (a, b) in fit.delta.iter().zip(&truth) {
            assert!((a - b).abs() < 2e-3, "{:?} against {truth:?}", fit.delta);
        }
        let worst = pairs
            .iter()
            .zip(&right)
            .filter(|(_, r)| **r)
            .map(|(q, _)| fit.residual(q, f))
            .fold(0.0, f64::max);
        assert!(worst < 0.25, "worst right residual {worst} px");
        assert_eq!(fit.inliers(&pairs, f), 45);
        let raw: Vec<Pair> = pairs
            .iter()
            .map(|q| ((f * q.p.0, f * q.p.1), (f * q.c.0, f * q.c.1)))
            .collect();
        let affine = ImageMotion::fit(&raw);
        let affine_worst = raw
            .iter()
            .zip(&right)
            .filter(|(_, r)| **r)
            .map(|(&pc, _)| affine.residual(pc))
            .fold(0.0, f64::max);
        assert!(
            affine_worst > 1.0,
            "the affine map's worst right residual {affine_worst} px"
        );
    }
}
