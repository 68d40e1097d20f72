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
}
