//! The camera's motion between two instants from its held inputs.

use crate::source::InputSample;
use nalgebra::{Isometry3, Vector3};
use vislink_core::{Twist, se3_exp};

/// The camera's displacement from `ta` to `tb` (`D = T_wc(ta)⁻¹ T_wc(tb)`, the new pose in
/// the old camera frame) under the held twists `inputs` (each from its time to the next's;
/// zero before the first): the product of `exp(ξ_k τ_k)` over the pieces of `[ta, tb]`
/// (math §3.5).
pub fn camera_motion(inputs: &[InputSample], ta: f64, tb: f64) -> Isometry3<f64> {
    let mut d = Isometry3::identity();
    if tb <= ta {
        return d;
    }
    for (k, s) in inputs.iter().enumerate() {
        let end = inputs.get(k + 1).map_or(f64::INFINITY, |n| n.t);
        let (a, b) = (s.t.max(ta), end.min(tb));
        if b <= a {
            continue;
        }
        let w = s.twist;
        let xi = Twist {
            linear: Vector3::new(w[0], w[1], w[2]),
            angular: Vector3::new(w[3], w[4], w[5]),
        };
        d *= se3_exp(&xi, b - a);
    }
    d
}
