//! The structured prediction of the covariance: `Φ` is block-diagonal and the input term
//! has rank `m`, so every block pair of the predicted covariance is formed from its own
//! blocks, once per unordered pair.

/// `next ← Φ P Φᵀ + (Γ Σ_u) Γᵀ` (`n × n`, row-major), block pair by block pair of the upper
/// triangle and mirrored:
///
/// ```text
/// next_IJ = Φ_I P_IJ Φ_Jᵀ + (Γ_I Σ_u) Γ_Jᵀ,   next_JI = next_IJᵀ   (I < J),
/// next_II = sym(Φ_I P_II Φ_Iᵀ + (Γ_I Σ_u) Γ_Iᵀ),   sym(X) = (X + Xᵀ)/2,
/// ```
///
/// `Φ_I` the `b_I × b_I` block of `I` (`blocks[I] = (offset, size, at)`, stored row-major at
/// `inputs.phi[at..]`), `Γ_I` its `b_I × m` rows of `inputs.gamma` (`n × m`), `Σ_u = diag(variance)`.
/// Each pair costs `b_I b_J (b_I + b_J + m)` multiply-adds, `O(n² (b + m) / 2)` in all, and
/// reads and writes only its own blocks (the hand-written order's column passes stride
/// over the whole matrix). `inputs.weighted` is `Γ Σ_u` ([`weight_inputs`]), `pair` (`2 b_max²`) the
/// products of one pair. `p` must be symmetric; the result is symmetric exactly. With
/// `state = Some((out, inverse_scale))` the same covariance in the state's coordinates is
/// written to `out` on the way, `out_ij = next_ij t_i t_j` with `t = inverse_scale`
/// (`T⁻¹ next T⁻¹`, see [`Ekf`](crate::Ekf)). Returns whether every entry is finite
/// (checked on the way, not by another pass).
#[allow(clippy::too_many_arguments)]
pub(crate) fn predict_covariance(
    n: usize,
    m: usize,
    blocks: &[(usize, usize, usize)],
    inputs: Inputs<'_>,
    p: &[f64],
    next: &mut [f64],
    pair: &mut [f64],
    state: Option<(&mut [f64], &[f64])>,
) -> bool {
    // The points' 3 × 3 blocks under 3 inputs: fixed-size arrays, kept in registers.
    if m == 3 && blocks.iter().all(|b| b.1 == 3) {
        return predict_covariance3(n, blocks, &inputs, p, next, state);
    }
    let ctx = Pair {
        n,
        p,
        gamma: inputs.gamma,
        weighted: inputs.weighted,
    };
    for (index, &(oi, si, ai)) in blocks.iter().enumerate() {
        let rows = Block {
            offset: oi,
            phi: &inputs.phi[ai..ai + si * si],
        };
        for &(oj, sj, aj) in &blocks[index..] {
            let cols = Block {
                offset: oj,
                phi: &inputs.phi[aj..aj + sj * sj],
            };
            form_pair(&ctx, &rows, &cols, si, sj, m, pair, next);
        }
    }
    if let Some((out, inverse_scale)) = state {
        for ((out_row, row), ti) in out
            .chunks_exact_mut(n)
            .zip(next.chunks_exact(n))
            .zip(inverse_scale)
        {
            for ((o, v), tj) in out_row.iter_mut().zip(row).zip(inverse_scale) {
                *o = v * (ti * tj);
            }
        }
    }
    next.iter().all(|v| v.is_finite())
}

/// The linearized period's transition and input terms a covariance prediction reads: `Φ`'s
/// diagonal blocks (stored one after the other), `Γ` (`n × m`) and `Γ Σ_u` (`n × m`, from
/// [`weight_inputs`]).
pub(crate) struct Inputs<'a> {
    pub(crate) phi: &'a [f64],
    pub(crate) gamma: &'a [f64],
    pub(crate) weighted: &'a [f64],
}

/// `weighted ← Γ Σ_u` (`n × m`, row-major), `Σ_u = diag(variance)`: the input term's left
/// factor, shared by the structured and the hand-written prediction.
pub(crate) fn weight_inputs(m: usize, gamma: &[f64], variance: &[f64], weighted: &mut [f64]) {
    for (w_row, g_row) in weighted.chunks_exact_mut(m).zip(gamma.chunks_exact(m)) {
        for ((w, g), v) in w_row.iter_mut().zip(g_row).zip(variance) {
            *w = g * v;
        }
    }
}

/// [`predict_covariance`] for the points' 3 × 3 blocks under 3 inputs, on fixed-size
/// arrays, in tiles of block pairs.
fn predict_covariance3(
    n: usize,
    blocks: &[(usize, usize, usize)],
    inputs: &Inputs<'_>,
    p: &[f64],
    next: &mut [f64],
    mut state: Option<(&mut [f64], &[f64])>,
) -> bool {
    let Inputs {
        phi,
        gamma,
        weighted,
    } = *inputs;
    // `0 x` is 0 for a finite `x`, NaN otherwise: the sum says whether all are finite.
    let mut finite = 0.0;
    // Tiles of TILE × TILE block pairs: the mirrored writes of a tile stay within
    // `3 TILE` rows (a few pages), where a whole column of blocks would stride over
    // the matrix.
    const TILE: usize = 16;
    let count = blocks.len();
    for ti in (0..count).step_by(TILE) {
        for tj in (ti..count).step_by(TILE) {
            for index in ti..(ti + TILE).min(count) {
                let (oi, _, ai) = blocks[index];
                let phi_i = block3(&phi[ai..ai + 9]);
                let w_i = block3(&weighted[oi * 3..oi * 3 + 9]);
                for &(oj, _, aj) in &blocks[index.max(tj)..(tj + TILE).min(count)] {
                    let phi_j = block3(&phi[aj..aj + 9]);
                    let g_j = block3(&gamma[oj * 3..oj * 3 + 9]);
                    let mut p_ij = [[0.0; 3]; 3];
                    for (l, row) in p_ij.iter_mut().enumerate() {
                        let at = (oi + l) * n + oj;
                        row.copy_from_slice(&p[at..at + 3]);
                    }
                    let mut x = pair3(&phi_i, &p_ij, &phi_j, &w_i, &g_j);
                    if oi == oj {
                        let y = x;
                        for r in 0..3 {
                            for c in 0..3 {
                                x[r][c] = 0.5 * (y[r][c] + y[c][r]);
                            }
                        }
                    }
                    for row in &x {
                        finite += row[0] * 0.0 + row[1] * 0.0 + row[2] * 0.0;
                    }
                    put3(next, n, oi, oj, &x);
                    if let Some((out, inverse_scale)) = state.as_mut() {
                        let inv_i = &inverse_scale[oi..oi + 3];
                        let inv_j = &inverse_scale[oj..oj + 3];
                        for (r, row) in x.iter_mut().enumerate() {
                            for (c, v) in row.iter_mut().enumerate() {
                                *v *= inv_i[r] * inv_j[c];
                            }
                        }
                        put3(out, n, oi, oj, &x);
                    }
                }
            }
        }
    }
    finite == 0.0
}

/// Writes the 3 × 3 block `x` at `(oi, oj)` of the `n × n` row-major `to`, and its
/// transpose at `(oj, oi)`.
#[inline(always)]
fn put3(to: &mut [f64], n: usize, oi: usize, oj: usize, x: &[[f64; 3]; 3]) {
    for (r, row) in x.iter().enumerate() {
        to[(oi + r) * n + oj..(oi + r) * n + oj + 3].copy_from_slice(row);
    }
    if oi != oj {
        let [a, b, c] = x;
        for (k, ((&a, &b), &c)) in a.iter().zip(b).zip(c).enumerate() {
            let at = (oj + k) * n + oi;
            to[at..at + 3].copy_from_slice(&[a, b, c]);
        }
    }
}

/// A row-major 3 × 3 block as an array.
#[inline(always)]
pub(crate) fn block3(v: &[f64]) -> [[f64; 3]; 3] {
    [[v[0], v[1], v[2]], [v[3], v[4], v[5]], [v[6], v[7], v[8]]]
}

/// The 3 × 3 product `a b`, summed in the order of [`crate::linalg::mul`].
#[inline(always)]
pub(crate) fn mul3(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut x = [[0.0; 3]; 3];
    for r in 0..3 {
        for c in 0..3 {
            x[r][c] = a[r][0] * b[0][c] + a[r][1] * b[1][c] + a[r][2] * b[2][c];
        }
    }
    x
}

/// `Φ_I P_IJ Φ_Jᵀ + W_I G_Jᵀ` for 3 × 3 blocks (`W_I = Γ_I Σ_u`, `G_J = Γ_J`, 3 inputs).
#[inline(always)]
fn pair3(
    phi_i: &[[f64; 3]; 3],
    p: &[[f64; 3]; 3],
    phi_j: &[[f64; 3]; 3],
    w_i: &[[f64; 3]; 3],
    g_j: &[[f64; 3]; 3],
) -> [[f64; 3]; 3] {
    let t = mul3(phi_i, p);
    let mut x = [[0.0; 3]; 3];
    for r in 0..3 {
        for c in 0..3 {
            x[r][c] = t[r][0] * phi_j[c][0]
                + t[r][1] * phi_j[c][1]
                + t[r][2] * phi_j[c][2]
                + (w_i[r][0] * g_j[c][0] + w_i[r][1] * g_j[c][1] + w_i[r][2] * g_j[c][2]);
        }
    }
    x
}

/// One diagonal block of `Φ`: its first state component and its entries.
struct Block<'a> {
    offset: usize,
    phi: &'a [f64],
}

/// What every block pair reads: `P`, `Γ` and `Γ Σ_u`.
struct Pair<'a> {
    n: usize,
    p: &'a [f64],
    gamma: &'a [f64],
    weighted: &'a [f64],
}

/// `next_IJ` (and its mirror) for the rows of block `I` (`si` components) and the columns
/// of block `J` (`sj`), under `m` inputs: blocks of any size.
#[inline]
#[allow(clippy::too_many_arguments)]
fn form_pair(
    ctx: &Pair<'_>,
    rows: &Block<'_>,
    cols: &Block<'_>,
    si: usize,
    sj: usize,
    m: usize,
    pair: &mut [f64],
    next: &mut [f64],
) {
    let (n, oi, oj) = (ctx.n, rows.offset, cols.offset);
    let (t, x) = pair.split_at_mut(si * sj);
    let (t, x) = (&mut t[..si * sj], &mut x[..si * sj]);
    let (phi_i, phi_j) = (&rows.phi[..si * si], &cols.phi[..sj * sj]);
    // t = Φ_I P_IJ.
    t.fill(0.0);
    for l in 0..si {
        let p_row = &ctx.p[(oi + l) * n + oj..(oi + l) * n + oj + sj];
        for r in 0..si {
            let f = phi_i[r * si + l];
            for (tv, pv) in t[r * sj..(r + 1) * sj].iter_mut().zip(p_row) {
                *tv += f * pv;
            }
        }
    }
    // x = t Φ_Jᵀ + (Γ_I Σ_u) Γ_Jᵀ.
    for r in 0..si {
        let t_row = &t[r * sj..(r + 1) * sj];
        let w_row = &ctx.weighted[(oi + r) * m..(oi + r + 1) * m];
        for c in 0..sj {
            let phi_row = &phi_j[c * sj..(c + 1) * sj];
            let g_row = &ctx.gamma[(oj + c) * m..(oj + c + 1) * m];
            let mut v = 0.0;
            for (a, b) in t_row.iter().zip(phi_row) {
                v += a * b;
            }
            for (a, b) in w_row.iter().zip(g_row) {
                v += a * b;
            }
            x[r * sj + c] = v;
        }
    }
    if oi == oj {
        for r in 0..si {
            for c in r..si {
                let v = 0.5 * (x[r * si + c] + x[c * si + r]);
                next[(oi + r) * n + oi + c] = v;
                next[(oi + c) * n + oi + r] = v;
            }
        }
    } else {
        for r in 0..si {
            next[(oi + r) * n + oj..(oi + r) * n + oj + sj]
                .copy_from_slice(&x[r * sj..(r + 1) * sj]);
            for c in 0..sj {
                next[(oj + c) * n + oi + r] = x[r * sj + c];
            }
        }
    }
}
