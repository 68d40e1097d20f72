//! Small dense routines on caller-owned buffers (no allocation): the Cholesky factorization
//! and its solves on faer, the matrix products of the prediction as plain loops.
//!
//! The products stay plain loops because their operands are tiny (a feature's `b × b`
//! Jacobian blocks, the `n × 6` interaction matrix times the `6 × m` robot Jacobian) and
//! often sparse (a robot Jacobian's zero rows are skipped); the large products of the fast
//! algebra are faer's ([`crate::update`], [`crate::structured`]).

use faer::dyn_stack::MemStack;
use faer::linalg::cholesky::llt;
use faer::linalg::triangular_solve::solve_lower_triangular_in_place;
use faer::reborrow::{Reborrow, ReborrowMut};
use faer::{MatMut, MatRef, Par};

/// `out (r × c) = a (r × k) · b (k × c)`, all row-major.
pub(crate) fn mul(a: &[f64], b: &[f64], out: &mut [f64], r: usize, k: usize, c: usize) {
    for i in 0..r {
        let row = &mut out[i * c..(i + 1) * c];
        row.fill(0.0);
        for l in 0..k {
            let x = a[i * k + l];
            if x != 0.0 {
                for (o, y) in row.iter_mut().zip(&b[l * c..(l + 1) * c]) {
                    *o += x * y;
                }
            }
        }
    }
}

/// Writes the `n × n` identity.
pub(crate) fn identity(out: &mut [f64], n: usize) {
    out.fill(0.0);
    for i in 0..n {
        out[i * n + i] = 1.0;
    }
}

/// Factors the symmetric positive definite `n × n` matrix `s` in place, `S = L Lᵀ` by faer's
/// blocked Cholesky (`L` in the lower triangle of `s` read column-major; a symmetric matrix
/// is the same row- or column-major). `Err(j)` names the first pivot that is not positive;
/// [`failed_pivot`] gives its value. `stack` needs faer's
/// `cholesky_in_place_scratch(n)`.
pub(crate) fn cholesky(s: &mut [f64], n: usize, stack: &mut MemStack) -> Result<(), usize> {
    let s = MatMut::from_column_major_slice_mut(&mut s[..n * n], n, n);
    llt::factor::cholesky_in_place(s, Default::default(), Par::Seq, stack, Default::default())
        .map(|_| ())
        .map_err(|llt::factor::LltError::NonPositivePivot { index }| index)
}

/// Solves `L Lᵀ X = B` in place for `B` (`n × c`, row-major), `L` from [`cholesky`].
pub(crate) fn cholesky_solve(l: &[f64], b: &mut [f64], n: usize, c: usize, stack: &mut MemStack) {
    let l = MatRef::from_column_major_slice(&l[..n * n], n, n);
    let b = MatMut::from_row_major_slice_mut(&mut b[..n * c], n, c);
    llt::solve::solve_in_place(l, b, Par::Seq, stack);
}

/// The pivot `d_j = S_jj − ‖L_<j⁻¹ s_j‖²` at which the Cholesky factorization of the
/// symmetric `n × n` matrix `s` (row-major, overwritten) stops at `j`: the Schur complement
/// of its leading `j × j` block `S_<j = L_<j L_<jᵀ` (positive definite, since the
/// factorization reached `j`), `s_j` the column above the diagonal. The value a failing
/// factorization reports; `work` needs `j` numbers, `stack` as [`cholesky`].
pub(crate) fn failed_pivot(
    s: &mut [f64],
    n: usize,
    j: usize,
    work: &mut [f64],
    stack: &mut MemStack,
) -> f64 {
    let diagonal = s[j * n + j];
    let column = &mut work[..j];
    for (k, v) in column.iter_mut().enumerate() {
        *v = s[k * n + j];
    }
    let mut leading = MatMut::from_column_major_slice_with_stride_mut(s, j, j, n);
    let factored = llt::factor::cholesky_in_place(
        leading.rb_mut(),
        Default::default(),
        Par::Seq,
        stack,
        Default::default(),
    );
    if factored.is_err() {
        return f64::NAN;
    }
    solve_lower_triangular_in_place(
        leading.rb(),
        MatMut::from_column_major_slice_mut(&mut *column, j, 1),
        Par::Seq,
    );
    diagonal - column.iter().map(|v| v * v).sum::<f64>()
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::dyn_stack::MemBuffer;

    /// `S = [[4, 2, 1], [2, 5, 3], [1, 3, 1]]`: the leading block is positive definite, the
    /// third pivot `1 − sᵀ S₂⁻¹ s = 1 − 29/16 = −13/16` (closed form, `s = (1, 3)`).
    #[test]
    fn a_failing_factorization_names_its_pivot() {
        let matrix = [4.0, 2.0, 1.0, 2.0, 5.0, 3.0, 1.0, 3.0, 1.0];
        let mut buffer = MemBuffer::new(llt::factor::cholesky_in_place_scratch::<f64>(
            3,
            Par::Seq,
            Default::default(),
        ));
        let mut s = matrix;
        let j = cholesky(&mut s, 3, MemStack::new(&mut buffer)).unwrap_err();
        assert_eq!(j, 2);
        let mut s = matrix;
        let pivot = failed_pivot(&mut s, 3, j, &mut [0.0; 3], MemStack::new(&mut buffer));
        assert!((pivot + 13.0 / 16.0).abs() < 1e-14, "{pivot}");
    }

    /// `L Lᵀ x = b` reproduces `b` through `S` (an exact product check).
    #[test]
    fn the_solve_inverts_the_factored_matrix() {
        let matrix = [4.0, 2.0, 1.0, 2.0, 5.0, 3.0, 1.0, 3.0, 6.0];
        let mut buffer = MemBuffer::new(llt::factor::cholesky_in_place_scratch::<f64>(
            3,
            Par::Seq,
            Default::default(),
        ));
        let mut l = matrix;
        cholesky(&mut l, 3, MemStack::new(&mut buffer)).unwrap();
        let b = [1.0, -2.0, 0.5, 3.0, 0.0, 1.0];
        let mut x = b;
        cholesky_solve(&l, &mut x, 3, 2, MemStack::new(&mut buffer));
        let mut back = [0.0; 6];
        mul(&matrix, &x, &mut back, 3, 3, 2);
        for (u, v) in back.iter().zip(&b) {
            assert!((u - v).abs() < 1e-14, "{u} {v}");
        }
    }
}
