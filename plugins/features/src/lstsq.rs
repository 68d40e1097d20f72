//! Allocation-free linear least squares with few columns: a streaming Givens QR.
//!
//! Rows are rotated one at a time into an upper-triangular `N × N` factor `R` (and `Qᵀ b`), so
//! a fit over any number of rows needs `O(N²)` memory on the stack and no allocation. `R` has
//! the singular values of the design matrix, so its condition number is that of the fit.

use nalgebra::SMatrix;

/// `σ_max/σ_min` of the design matrix (that of `R`); infinite if rank-deficient.
pub(crate) trait Condition {
    fn condition(&self) -> f64;
}

/// `sqrt(a² + b²)`, through [`f64::hypot`] only where the squares would overflow or
/// underflow (a sum of squares that is zero, subnormal, infinite or NaN): within an ulp of
/// `hypot` elsewhere, and several times cheaper.
#[inline]
fn hypot(a: f64, b: f64) -> f64 {
    let s = a * a + b * b;
    if s.is_normal() { s.sqrt() } else { a.hypot(b) }
}

impl StreamingQr<3> {
    /// Whether the condition number is at most `max`, decided without an SVD when the
    /// Frobenius bound `‖R‖_F ‖R⁻¹‖_F ≥ κ₂` already proves it (the same decision as
    /// comparing [`Condition::condition`] with `max`, which is computed only otherwise).
    pub(crate) fn condition_at_most(&self, max: f64) -> bool {
        let r = &self.r;
        let (d0, d1, d2) = (r[0][0], r[1][1], r[2][2]);
        // R⁻¹ of the upper-triangular R, by back substitution.
        let (i00, i11, i22) = (1.0 / d0, 1.0 / d1, 1.0 / d2);
        let i01 = -r[0][1] * i00 * i11;
        let i12 = -r[1][2] * i11 * i22;
        let i02 = -(r[0][1] * i12 + r[0][2] * i22) * i00;
        let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        let bound =
            norm(&[d0, r[0][1], r[0][2], d1, r[1][2], d2]) * norm(&[i00, i01, i02, i11, i12, i22]);
        if bound <= max {
            return true;
        }
        let condition = self.condition();
        !condition.is_nan() && condition <= max
    }
}

macro_rules! condition_for {
    ($n:literal) => {
        impl Condition for StreamingQr<$n> {
            fn condition(&self) -> f64 {
                let r = SMatrix::<f64, $n, $n>::from_fn(|i, j| self.r[i][j]);
                let s = r.singular_values();
                let (max, min) = s
                    .iter()
                    .fold((0.0f64, f64::INFINITY), |(a, b), &v| (a.max(v), b.min(v)));
                if min > 0.0 { max / min } else { f64::INFINITY }
            }
        }
    };
}

condition_for!(3);
condition_for!(5);

/// The triangular factor of a least-squares problem `min ‖M x − b‖` accumulated row by row.
#[derive(Debug, Clone, Copy)]
pub(crate) struct StreamingQr<const N: usize> {
    r: [[f64; N]; N],
    qtb: [f64; N],
    rows: usize,
}

impl<const N: usize> StreamingQr<N> {
    pub(crate) fn new() -> Self {
        StreamingQr {
            r: [[0.0; N]; N],
            qtb: [0.0; N],
            rows: 0,
        }
    }

    pub(crate) fn rows(&self) -> usize {
        self.rows
    }

    /// Adds the row `m · x = b`.
    pub(crate) fn push(&mut self, mut m: [f64; N], mut b: f64) {
        self.rows += 1;
        for k in 0..N {
            if m[k] == 0.0 {
                continue;
            }
            let (rk, mk) = (self.r[k][k], m[k]);
            let h = hypot(rk, mk);
            let (c, s) = (rk / h, mk / h);
            self.r[k][k] = h;
            m[k] = 0.0;
            for (r, v) in self.r[k][k + 1..].iter_mut().zip(&mut m[k + 1..]) {
                let (a, b) = (*r, *v);
                *r = c * a + s * b;
                *v = c * b - s * a;
            }
            let (a, v) = (self.qtb[k], b);
            self.qtb[k] = c * a + s * v;
            b = c * v - s * a;
        }
    }

    /// The least-squares solution by back substitution (call after checking `condition`).
    pub(crate) fn solve(&self) -> [f64; N] {
        let mut x = [0.0; N];
        for i in (0..N).rev() {
            let mut acc = self.qtb[i];
            for (r, v) in self.r[i][i + 1..].iter().zip(&x[i + 1..]) {
                acc -= r * v;
            }
            x[i] = acc / self.r[i][i];
        }
        x
    }
}
