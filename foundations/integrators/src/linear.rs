//! Dense linear solves without allocation, block by block for block-diagonal matrices
//! (BDF4's Newton matrix, math §7.2), by LU with partial pivoting from the workspace's
//! linear-algebra crates: the points' 3 × 3 blocks by nalgebra's fixed-size LU (on the stack,
//! unrolled by the compiler), every other block by faer's blocked LU ([`FaerLu`], on storage
//! reserved once). Both apply one singularity test: a pivot within `n ε max(reference, max|a_ij|)`.

use vislink_core::CoreError;

/// The pivot magnitude at or below which an `n × n` block is judged singular:
/// `n ε max(reference, max|a_ij|)`, `None` for a non-finite entry or an all-zero scale (both
/// singular too). `reference` is the magnitude of the terms the matrix was formed from (e.g.
/// `1 + β h max|J|` for `I − β h J`, whose entries can cancel to rounding), `0` to judge by
/// the entries alone.
fn singularity_threshold(a: &[f64], n: usize, reference: f64) -> Option<f64> {
    let mut scale = reference.abs();
    for v in a {
        if !v.is_finite() {
            return None;
        }
        scale = scale.max(v.abs());
    }
    (scale > 0.0).then_some(n as f64 * f64::EPSILON * scale)
}

/// Solves one 3 × 3 block `a x = rhs` in place (`a` row-major, read) by nalgebra's LU with
/// partial pivoting, refusing a pivot within [`singularity_threshold`].
fn solve3(
    a: &[f64],
    rhs: &mut [f64],
    reference: f64,
    context: &'static str,
) -> Result<(), CoreError> {
    let singular = CoreError::Singular { size: 3, context };
    let threshold = singularity_threshold(&a[..9], 3, reference).ok_or(singular.clone())?;
    let lu = nalgebra::Matrix3::from_row_slice(&a[..9]).lu();
    if lu
        .u()
        .diagonal()
        .iter()
        .any(|p| p.is_nan() || p.abs() <= threshold)
    {
        return Err(singular);
    }
    let mut x = nalgebra::Vector3::from_column_slice(&rhs[..3]);
    lu.solve_mut(&mut x);
    rhs[..3].copy_from_slice(x.as_slice());
    Ok(())
}

/// Solves a block-diagonal system in place: the blocks have the sizes `blocks` (adding up to
/// `rhs.len()`), stored one after the other in `matrix`, each row-major (the layout of
/// [`vislink_core::BlockLayout`]). 3 × 3 blocks go through nalgebra's fixed-size LU, the
/// others through `lu` ([`FaerLu`], grown to the largest block at the first solve that needs
/// it). `matrix` is read, not changed.
///
/// ```
/// use vislink_integrators::linear::{FaerLu, solve_block_diagonal};
/// // diag([[2]], [[0, 1], [1, 0]]) x = [4, 5, 6]  →  x = [2, 6, 5] (a row interchange).
/// let mut rhs = [4.0, 5.0, 6.0];
/// let matrix = [2.0, 0.0, 1.0, 1.0, 0.0];
/// solve_block_diagonal(&[1, 2], &matrix, &mut FaerLu::new(), &mut rhs, 0.0, "example")?;
/// assert_eq!(rhs, [2.0, 6.0, 5.0]);
/// # Ok::<(), vislink_core::CoreError>(())
/// ```
///
/// # Errors
/// [`CoreError::Singular`] with `context` for the first (numerically) singular block: a
/// pivot not larger than `b ε max(reference, max|a_ij|)`, or a non-finite entry; sizes that
/// do not add up are a [`CoreError::DimensionMismatch`].
pub fn solve_block_diagonal(
    blocks: &[usize],
    matrix: &[f64],
    lu: &mut FaerLu,
    rhs: &mut [f64],
    reference: f64,
    context: &'static str,
) -> Result<(), CoreError> {
    let covered: usize = blocks.iter().sum();
    CoreError::check_len("block-diagonal right-hand side", covered, rhs)?;
    let (mut offset, mut start) = (0, 0);
    for &b in blocks {
        let end = start + b * b;
        if matrix.len() < end {
            return Err(CoreError::DimensionMismatch {
                what: "block-diagonal matrix storage",
                expected: end,
                got: matrix.len(),
            });
        }
        let (block, x) = (&matrix[start..end], &mut rhs[offset..offset + b]);
        if b == 3 {
            solve3(block, x, reference, context)?;
        } else {
            lu.solve(block, b, x, reference, context)?;
        }
        offset += b;
        start = end;
    }
    Ok(())
}

/// LU with partial pivoting of one dense `n × n` block on faer, with its workspace: the
/// block copied to column-major storage, factored `P A = L U` by faer's blocked recursive
/// algorithm, `A x = b` solved by the permutation and the two triangular solves. The same
/// singularity test as the 3 × 3 blocks': a pivot `|U_kk|` not larger than
/// `n ε max(reference, max|a_ij|)`, or a non-finite entry, is [`CoreError::Singular`].
///
/// The storage grows to the largest block seen (once), and is reused: a solve of a block no
/// larger allocates nothing.
///
/// ```
/// use vislink_integrators::linear::FaerLu;
/// // [[0, 2], [1, 1]] x = [2, 3]  →  x = [2, 1] (needs a row interchange).
/// let mut lu = FaerLu::new();
/// let mut b = [2.0, 3.0];
/// lu.solve(&[0.0, 2.0, 1.0, 1.0], 2, &mut b, 0.0, "example")?;
/// assert!((b[0] - 2.0).abs() < 1e-15 && (b[1] - 1.0).abs() < 1e-15);
/// # Ok::<(), vislink_core::CoreError>(())
/// ```
pub struct FaerLu {
    /// The largest block the storage holds.
    capacity: usize,
    /// The block, column-major, overwritten by `L` (strictly below the diagonal) and `U`.
    factors: Vec<f64>,
    /// The row permutation and its inverse.
    perm: Vec<usize>,
    perm_inv: Vec<usize>,
    /// faer's workspace for the factorization and the solve.
    stack: faer::dyn_stack::MemBuffer,
}

impl Default for FaerLu {
    fn default() -> Self {
        Self::new()
    }
}

impl Clone for FaerLu {
    /// A workspace of the same capacity (the contents are scratch).
    fn clone(&self) -> Self {
        let mut lu = Self::new();
        lu.reserve(self.capacity);
        lu
    }
}

impl core::fmt::Debug for FaerLu {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("FaerLu")
            .field("capacity", &self.capacity)
            .finish_non_exhaustive()
    }
}

impl FaerLu {
    /// An empty workspace (it grows at the first solve).
    pub fn new() -> Self {
        FaerLu {
            capacity: 0,
            factors: Vec::new(),
            perm: Vec::new(),
            perm_inv: Vec::new(),
            stack: faer::dyn_stack::MemBuffer::new(faer::dyn_stack::StackReq::EMPTY),
        }
    }

    /// Grows the storage to blocks of `n` components (nothing if it is large enough).
    pub fn reserve(&mut self, n: usize) {
        use faer::Par;
        use faer::linalg::lu::partial_pivoting::{factor, solve};
        if n <= self.capacity {
            return;
        }
        self.capacity = n;
        self.factors.resize(n * n, 0.0);
        self.perm.resize(n, 0);
        self.perm_inv.resize(n, 0);
        let req = factor::lu_in_place_scratch::<usize, f64>(n, n, Par::Seq, Default::default())
            .or(solve::solve_in_place_scratch::<usize, f64>(n, 1, Par::Seq));
        self.stack = faer::dyn_stack::MemBuffer::new(req);
    }

    /// Solves `A x = b` in place for the row-major `n × n` block `a` (read, not changed)
    /// and `rhs` (length `n`, overwritten by `x`), `reference` and `context` as in
    /// [`solve_block_diagonal`].
    ///
    /// # Errors
    /// [`CoreError::DimensionMismatch`] for too short buffers, [`CoreError::Singular`] for
    /// a (numerically) singular block.
    pub fn solve(
        &mut self,
        a: &[f64],
        n: usize,
        rhs: &mut [f64],
        reference: f64,
        context: &'static str,
    ) -> Result<(), CoreError> {
        use faer::linalg::lu::partial_pivoting::{factor, solve};
        use faer::{MatMut, MatRef, Par};
        if a.len() < n * n {
            return Err(CoreError::DimensionMismatch {
                what: "LU block storage",
                expected: n * n,
                got: a.len(),
            });
        }
        CoreError::check_len("LU right-hand side", n, rhs)?;
        self.reserve(n);
        let Some(threshold) = singularity_threshold(&a[..n * n], n, reference) else {
            return Err(CoreError::Singular { size: n, context });
        };
        // The transpose of the row-major block is its column-major storage: copy it across.
        let factors = &mut self.factors[..n * n];
        for (i, row) in a[..n * n].chunks_exact(n).enumerate() {
            for (j, &v) in row.iter().enumerate() {
                factors[j * n + i] = v;
            }
        }
        let stack = faer::dyn_stack::MemStack::new(&mut self.stack);
        let (_, perm) = factor::lu_in_place(
            MatMut::from_column_major_slice_mut(&mut *factors, n, n),
            &mut self.perm[..n],
            &mut self.perm_inv[..n],
            Par::Seq,
            &mut *stack,
            Default::default(),
        );
        // A zero pivot left NaN or infinite factors behind it: not a number is singular too.
        let small = |k: usize| {
            let pivot = factors[k * n + k].abs();
            pivot.is_nan() || pivot <= threshold
        };
        if (0..n).any(small) {
            return Err(CoreError::Singular { size: n, context });
        }
        let lu = MatRef::from_column_major_slice(&*factors, n, n);
        solve::solve_in_place(
            lu,
            lu,
            perm,
            MatMut::from_column_major_slice_mut(rhs, n, 1),
            Par::Seq,
            stack,
        );
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `A x` for a row-major `n × n` block.
    fn product(a: &[f64], x: &[f64]) -> Vec<f64> {
        a.chunks_exact(x.len())
            .map(|row| row.iter().zip(x).map(|(a, x)| a * x).sum())
            .collect()
    }

    /// A 4×4 system with a known solution whose first pivot needs an interchange, and three
    /// 3×3 blocks (one needing an interchange) beside it: each block solved to rounding.
    #[test]
    fn solves_blocks_with_a_known_solution() {
        let four = [
            1e-14, 2.0, -1.0, 3.0, 4.0, 1.0, 0.0, -2.0, -2.0, 5.0, 3.0, 1.0, 1.0, -1.0, 2.0, 7.0,
        ];
        let threes = [
            4.0, 1.0, -2.0, 0.5, 3.0, 1.0, -1.0, 2.0, 5.0, //
            1e-3, 2.0, 1.0, 3.0, -1.0, 0.5, 2.0, 1.0, 4.0, //
            0.0, 2.0, 0.0, 3.0, 0.0, 0.0, 1.0, 1.0, 1.0,
        ];
        let x = [
            1.0, -2.0, 3.0, 0.5, 1.0, -2.0, 0.5, 3.0, 1.0, -4.0, 2.0, 6.0, 1.0,
        ];
        let mut rhs = product(&four, &x[..4]);
        for (k, block) in threes.chunks(9).enumerate() {
            rhs.extend(product(block, &x[4 + 3 * k..7 + 3 * k]));
        }
        let matrix: Vec<f64> = four.iter().chain(&threes).copied().collect();
        let mut lu = FaerLu::new();
        solve_block_diagonal(&[4, 3, 3, 3], &matrix, &mut lu, &mut rhs, 0.0, "test").unwrap();
        for (got, want) in rhs.iter().zip(&x) {
            assert!((got - want).abs() < 1e-13, "{got} vs {want}");
        }
    }

    #[test]
    fn a_singular_block_is_a_typed_error() {
        let mut lu = FaerLu::new();
        // Rank 2: the third row is the sum of the first two (both solvers).
        let rank2 = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 5.0, 7.0, 9.0];
        let singular = |size| {
            Err(CoreError::Singular {
                size,
                context: "test",
            })
        };
        let mut rhs = [1.0, 2.0, 3.0];
        assert_eq!(solve3(&rank2, &mut rhs, 0.0, "test"), singular(3));
        assert_eq!(lu.solve(&rank2, 3, &mut rhs, 0.0, "test"), singular(3));
        // 1 − 0.1 · 10 cancels to rounding: singular against the reference magnitude 2.
        let cancelled = [1.0 - 0.1 * (1.0 / 0.1 + 1e-15)];
        assert!(lu.solve(&cancelled, 1, &mut [1.0], 2.0, "test").is_err());
        assert!(
            lu.solve(&[0.0; 4], 2, &mut [1.0, 1.0], 0.0, "test")
                .is_err()
        );
        let mut nan = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, f64::NAN];
        assert_eq!(solve3(&nan, &mut rhs, 0.0, "test"), singular(3));
        nan[8] = 1.0;
        assert!(solve3(&nan, &mut rhs, 0.0, "test").is_ok());
    }

    /// nalgebra's 3 × 3 LU and faer's agree on the same block, and a 150 × 150 system is
    /// solved to rounding (checked by its residual); a repeated row is singular.
    #[test]
    fn the_two_solvers_agree_and_solve_large_blocks() {
        let block = [4.0, 1.0, -2.0, 0.5, 3.0, 1.0, -1.0, 2.0, 5.0];
        let (mut x, mut y) = ([1.0, -2.0, 0.5], [1.0, -2.0, 0.5]);
        let mut lu = FaerLu::new();
        solve3(&block, &mut x, 0.0, "test").unwrap();
        lu.solve(&block, 3, &mut y, 0.0, "test").unwrap();
        for (u, v) in x.iter().zip(&y) {
            assert!((u - v).abs() < 1e-15, "{u} vs {v}");
        }
        let n = 150;
        let a: Vec<f64> = (0..n * n)
            .map(|k| {
                let (i, j) = (k / n, k % n);
                ((i * 37 + j * 11) % 101) as f64 / 50.0 - 1.0 + if i == j { 3.0 } else { 0.0 }
            })
            .collect();
        let b: Vec<f64> = (0..n).map(|i| (i as f64 * 0.3).sin()).collect();
        let mut x = b.clone();
        lu.solve(&a, n, &mut x, 0.0, "test").unwrap();
        for (u, v) in product(&a, &x).iter().zip(&b) {
            assert!((u - v).abs() < 1e-12, "{u} vs {v}");
        }
        let mut s = a.clone();
        let row: Vec<f64> = s[..n].to_vec();
        s[n..2 * n].copy_from_slice(&row);
        assert_eq!(
            lu.solve(&s, n, &mut x, 0.0, "test"),
            Err(CoreError::Singular {
                size: n,
                context: "test"
            })
        );
    }
}
