//! Small dense row-major routines on caller-owned buffers (no allocation).

/// `out (r × c) = a (r × k) · b (k × c)`.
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

/// In-place Cholesky factorization `S = L Lᵀ` of the symmetric `n × n` matrix `s` (its lower
/// triangle is read; `L` is written there). `Err((row, pivot))` if a pivot is not positive.
pub(crate) fn cholesky(s: &mut [f64], n: usize) -> Result<(), (usize, f64)> {
    for j in 0..n {
        let mut d = s[j * n + j];
        for k in 0..j {
            d -= s[j * n + k] * s[j * n + k];
        }
        if !(d > 0.0 && d.is_finite()) {
            return Err((j, d));
        }
        let d = d.sqrt();
        s[j * n + j] = d;
        for i in j + 1..n {
            let mut v = s[i * n + j];
            for k in 0..j {
                v -= s[i * n + k] * s[j * n + k];
            }
            s[i * n + j] = v / d;
        }
    }
    Ok(())
}

/// Solves `L Lᵀ X = B` in place for `B` (`n × c`, row-major), `L` from [`cholesky`].
pub(crate) fn cholesky_solve(l: &[f64], b: &mut [f64], n: usize, c: usize) {
    for col in 0..c {
        for i in 0..n {
            let mut v = b[i * c + col];
            for k in 0..i {
                v -= l[i * n + k] * b[k * c + col];
            }
            b[i * c + col] = v / l[i * n + i];
        }
        for i in (0..n).rev() {
            let mut v = b[i * c + col];
            for k in i + 1..n {
                v -= l[k * n + i] * b[k * c + col];
            }
            b[i * c + col] = v / l[i * n + i];
        }
    }
}
