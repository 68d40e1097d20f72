//! Dense linear solves without allocation: LU with partial pivoting on caller-owned
//! storage, block by block for block-diagonal matrices (BDF4's Newton matrix, math §7.2).
//! Small blocks go through the hand-written [`lu_solve`]; a block larger than
//! [`FAER_LU_FROM`] components (with `std`) through faer's blocked LU ([`FaerLu`]), `O(n³/3)`
//! either way but at the speed of matrix products.

#[allow(unused_imports)]
use crate::prelude::*;

use vislink_core::CoreError;

/// Solves `A x = b` in place for one dense `n × n` block: `a` (row-major, at least `n²`
/// numbers) is overwritten by its LU factors with partial pivoting, `rhs` (length `n`) by
/// the solution `x`, and `pivots` (at least `n`) by the row interchanges.
///
/// A pivot not larger than `n ε max(reference, max|a_ij|)` (or a non-finite entry) is
/// reported as [`CoreError::Singular`] with `context`; `reference` is the magnitude of the
/// terms the matrix was formed from (e.g. `1 + β h max|J|` for `I − β h J`, where the entries
/// can cancel to rounding), `0` to judge by the entries alone. Nothing is allocated.
///
/// ```
/// use vislink_integrators::linear::lu_solve;
/// // [[0, 2], [1, 1]] x = [2, 3]  →  x = [2, 1] (needs a row interchange).
/// let mut a = [0.0, 2.0, 1.0, 1.0];
/// let mut b = [2.0, 3.0];
/// lu_solve(&mut a, 2, &mut [0; 2], &mut b, 0.0, "example")?;
/// assert_eq!(b, [2.0, 1.0]);
/// # Ok::<(), vislink_core::CoreError>(())
/// ```
///
/// # Errors
/// [`CoreError::DimensionMismatch`] for too short buffers, [`CoreError::Singular`] for a
/// (numerically) singular block.
pub fn lu_solve(
    a: &mut [f64],
    n: usize,
    pivots: &mut [usize],
    rhs: &mut [f64],
    reference: f64,
    context: &'static str,
) -> Result<(), CoreError> {
    lu_core(a, n, pivots, rhs, reference, context)
}

/// [`lu_solve`]'s body, inlined so that a constant `n` unrolls it
/// ([`solve_uniform_blocks`]): the same operations in the same order either way.
#[inline(always)]
fn lu_core(
    a: &mut [f64],
    n: usize,
    pivots: &mut [usize],
    rhs: &mut [f64],
    reference: f64,
    context: &'static str,
) -> Result<(), CoreError> {
    if a.len() < n * n {
        return Err(CoreError::DimensionMismatch {
            what: "LU block storage",
            expected: n * n,
            got: a.len(),
        });
    }
    if pivots.len() < n {
        return Err(CoreError::DimensionMismatch {
            what: "LU pivot storage",
            expected: n,
            got: pivots.len(),
        });
    }
    CoreError::check_len("LU right-hand side", n, rhs)?;
    let a = &mut a[..n * n];
    let mut scale = reference.abs();
    for v in a.iter() {
        if !v.is_finite() {
            return Err(CoreError::Singular { size: n, context });
        }
        scale = scale.max(v.abs());
    }
    let threshold = n as f64 * f64::EPSILON * scale;
    for k in 0..n {
        let mut p = k;
        for i in k + 1..n {
            if a[i * n + k].abs() > a[p * n + k].abs() {
                p = i;
            }
        }
        let pivot = a[p * n + k];
        if scale == 0.0 || pivot.abs() <= threshold {
            return Err(CoreError::Singular { size: n, context });
        }
        pivots[k] = p;
        if p != k {
            for j in 0..n {
                a.swap(k * n + j, p * n + j);
            }
        }
        for i in k + 1..n {
            let l = a[i * n + k] / pivot;
            a[i * n + k] = l;
            for j in k + 1..n {
                a[i * n + j] -= l * a[k * n + j];
            }
        }
    }
    for (k, &p) in pivots[..n].iter().enumerate() {
        rhs.swap(k, p);
    }
    for i in 1..n {
        let s: f64 = (0..i).map(|j| a[i * n + j] * rhs[j]).sum();
        rhs[i] -= s;
    }
    for i in (0..n).rev() {
        let s: f64 = (i + 1..n).map(|j| a[i * n + j] * rhs[j]).sum();
        rhs[i] = (rhs[i] - s) / a[i * n + i];
    }
    Ok(())
}

/// Solves a block-diagonal system in place: the blocks have the sizes `blocks` (adding up to
/// `rhs.len()`), stored one after the other in `matrix`, each row-major (the layout of
/// [`vislink_core::BlockLayout`]). Each block is solved by [`lu_solve`]; `pivots` needs the
/// largest block size.
///
/// # Errors
/// As [`lu_solve`], for the first failing block; sizes that do not add up are a
/// [`CoreError::DimensionMismatch`].
pub fn solve_block_diagonal(
    blocks: &[usize],
    matrix: &mut [f64],
    pivots: &mut [usize],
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
        lu_solve(
            &mut matrix[start..end],
            b,
            pivots,
            &mut rhs[offset..offset + b],
            reference,
            context,
        )?;
        offset += b;
        start = end;
    }
    Ok(())
}

/// Solves a block-diagonal system of equal `b × b` blocks in place (the layout
/// [`vislink_core::BlockLayout::Uniform`]`(b)`), each by [`lu_solve`]'s algorithm, with the
/// 3×3 blocks of points unrolled; the result equals [`solve_block_diagonal`]'s bit for bit.
///
/// # Errors
/// As [`solve_block_diagonal`].
pub fn solve_uniform_blocks(
    b: usize,
    matrix: &mut [f64],
    pivots: &mut [usize],
    rhs: &mut [f64],
    reference: f64,
    context: &'static str,
) -> Result<(), CoreError> {
    if b == 0 || !rhs.len().is_multiple_of(b) || matrix.len() < rhs.len() * b {
        return Err(CoreError::DimensionMismatch {
            what: "uniform block-diagonal matrix storage",
            expected: rhs.len() * b,
            got: matrix.len(),
        });
    }
    let blocks = matrix.chunks_exact_mut(b * b).zip(rhs.chunks_exact_mut(b));
    if b == 3 {
        for (m, r) in blocks {
            lu_core(m, 3, &mut [0; 3], r, reference, context)?;
        }
    } else {
        for (m, r) in blocks {
            lu_core(m, b, pivots, r, reference, context)?;
        }
    }
    Ok(())
}

/// Blocks of more components than this are solved by [`FaerLu`] in BDF4's Newton steps;
/// smaller ones by [`lu_solve`], whose plain loops are faster there (and whose results the
/// small systems keep bit for bit).
#[cfg(feature = "std")]
pub const FAER_LU_FROM: usize = 64;

/// LU with partial pivoting of one dense `n × n` block on faer, with its workspace: the
/// block copied to column-major storage, factored `P A = L U` by faer's blocked recursive
/// algorithm, `A x = b` solved by the permutation and the two triangular solves. The same
/// singularity test as [`lu_solve`]: a pivot `|U_kk|` not larger than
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
#[cfg(feature = "std")]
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

#[cfg(feature = "std")]
impl Default for FaerLu {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(feature = "std")]
impl Clone for FaerLu {
    /// A workspace of the same capacity (the contents are scratch).
    fn clone(&self) -> Self {
        let mut lu = Self::new();
        lu.reserve(self.capacity);
        lu
    }
}

#[cfg(feature = "std")]
impl core::fmt::Debug for FaerLu {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("FaerLu")
            .field("capacity", &self.capacity)
            .finish_non_exhaustive()
    }
}

#[cfg(feature = "std")]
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
    /// [`lu_solve`].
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
        let mut scale = reference.abs();
        for v in &a[..n * n] {
            if !v.is_finite() {
                return Err(CoreError::Singular { size: n, context });
            }
            scale = scale.max(v.abs());
        }
        let threshold = n as f64 * f64::EPSILON * scale;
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
        if scale == 0.0 || (0..n).any(small) {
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

    /// A 4×4 system with a known integer solution; every column needs pivoting thought.
    #[test]
    fn solves_a_system_with_a_known_solution() {
        let m = [
            [1e-14, 2.0, -1.0, 3.0],
            [4.0, 1.0, 0.0, -2.0],
            [-2.0, 5.0, 3.0, 1.0],
            [1.0, -1.0, 2.0, 7.0],
        ];
        let x = [1.0, -2.0, 3.0, 0.5];
        let mut b: Vec<f64> = m
            .iter()
            .map(|row| row.iter().zip(&x).map(|(a, x)| a * x).sum())
            .collect();
        let mut a: Vec<f64> = m.iter().flatten().copied().collect();
        lu_solve(&mut a, 4, &mut [0; 4], &mut b, 0.0, "test").unwrap();
        for (got, want) in b.iter().zip(&x) {
            assert!((got - want).abs() < 1e-13, "{got} vs {want}");
        }
    }

    #[test]
    fn a_singular_block_is_a_typed_error() {
        // Rank 2: the third row is the sum of the first two.
        let mut a = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 5.0, 7.0, 9.0];
        let err = lu_solve(&mut a, 3, &mut [0; 3], &mut [1.0, 2.0, 3.0], 0.0, "test").unwrap_err();
        assert_eq!(
            err,
            CoreError::Singular {
                size: 3,
                context: "test"
            }
        );
        let mut zero = [0.0; 4];
        // 1 − 0.1 · 10 cancels to rounding: singular against the reference magnitude 2.
        let mut cancelled = [1.0 - 0.1 * (1.0 / 0.1 + 1e-15)];
        assert!(lu_solve(&mut cancelled, 1, &mut [0], &mut [1.0], 2.0, "test").is_err());
        assert!(lu_solve(&mut zero, 2, &mut [0; 2], &mut [1.0, 1.0], 0.0, "test").is_err());
    }

    #[test]
    fn uniform_blocks_equal_the_general_solve() {
        // Three 3×3 blocks, one needing a row interchange.
        let m = [
            4.0, 1.0, -2.0, 0.5, 3.0, 1.0, -1.0, 2.0, 5.0, //
            1e-3, 2.0, 1.0, 3.0, -1.0, 0.5, 2.0, 1.0, 4.0, //
            2.0, 0.0, 0.0, 0.0, 3.0, 0.0, 1.0, 1.0, 1.0,
        ];
        let rhs = [1.0, -2.0, 0.5, 3.0, 1.0, -4.0, 2.0, 6.0, 1.0];
        let (mut a, mut x) = (m, rhs);
        solve_block_diagonal(&[3, 3, 3], &mut a, &mut [0; 3], &mut x, 0.0, "test").unwrap();
        let (mut b, mut y) = (m, rhs);
        solve_uniform_blocks(3, &mut b, &mut [0; 3], &mut y, 0.0, "test").unwrap();
        assert_eq!(x, y);
        assert_eq!(a, b);
        for (k, block) in m.chunks(9).enumerate() {
            for row in 0..3 {
                let lhs: f64 = (0..3).map(|j| block[3 * row + j] * x[3 * k + j]).sum();
                assert!((lhs - rhs[3 * k + row]).abs() < 1e-12);
            }
        }
    }

    /// faer's LU against the hand-written one on a 150 × 150 system, and the same
    /// singularity verdict.
    #[cfg(feature = "std")]
    #[test]
    fn faer_lu_agrees_with_the_hand_written_lu() {
        let n = 150;
        let a: Vec<f64> = (0..n * n)
            .map(|k| {
                let (i, j) = (k / n, k % n);
                ((i * 37 + j * 11) % 101) as f64 / 50.0 - 1.0 + if i == j { 3.0 } else { 0.0 }
            })
            .collect();
        let b: Vec<f64> = (0..n).map(|i| (i as f64 * 0.3).sin()).collect();
        let (mut x, mut y) = (b.clone(), b.clone());
        lu_solve(&mut a.clone(), n, &mut vec![0; n], &mut x, 0.0, "test").unwrap();
        let mut lu = FaerLu::new();
        lu.solve(&a, n, &mut y, 0.0, "test").unwrap();
        for (u, v) in x.iter().zip(&y) {
            assert!((u - v).abs() < 1e-11 * u.abs().max(1.0), "{u} vs {v}");
        }
        // A repeated row: singular for both.
        let mut s = a.clone();
        let row: Vec<f64> = s[..n].to_vec();
        s[n..2 * n].copy_from_slice(&row);
        let expected = Err(CoreError::Singular {
            size: n,
            context: "test",
        });
        assert_eq!(lu.solve(&s, n, &mut y, 0.0, "test"), expected);
        assert_eq!(
            lu_solve(&mut s, n, &mut vec![0; n], &mut x, 0.0, "test"),
            expected
        );
    }

    #[test]
    fn block_diagonal_solve_is_blockwise() {
        // diag([[2]], [[0, 1], [1, 0]]) x = [4, 5, 6]  →  x = [2, 6, 5].
        let mut m = [2.0, 0.0, 1.0, 1.0, 0.0];
        let mut rhs = [4.0, 5.0, 6.0];
        solve_block_diagonal(&[1, 2], &mut m, &mut [0; 2], &mut rhs, 0.0, "test").unwrap();
        assert_eq!(rhs, [2.0, 6.0, 5.0]);
    }
}
