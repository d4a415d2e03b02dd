//! Small dense kernels for the hot path: dot products and packed triangular solves; checks of
//! the arrays they read.

use crate::error::GprError;

/// Number of entries of a packed lower triangle of order `n`.
#[inline(always)]
pub(crate) const fn packed_len(n: usize) -> usize {
    n * (n + 1) / 2
}

/// Dot product with eight independent accumulators (lets the compiler use SIMD; the rounding
/// differs from a sequential sum only in the last bits).
#[inline(always)]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0; 8];
    let chunks = n / 8;
    for c in 0..chunks {
        let (x, y) = (&a[c * 8..c * 8 + 8], &b[c * 8..c * 8 + 8]);
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    let mut tail = 0.0;
    for k in chunks * 8..n {
        tail += a[k] * b[k];
    }
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7])) + tail
}

/// Solves `L v = b` in place for a packed row-major lower triangle `L` of order `b.len()`.
/// Returns `v . v`.
#[inline(always)]
pub(crate) fn forward_substitute(l: &[f64], b: &mut [f64]) -> f64 {
    let mut offset = 0;
    let mut vv = 0.0;
    for i in 0..b.len() {
        let vi = (b[i] - dot(&l[offset..offset + i], &b[..i])) / l[offset + i];
        b[i] = vi;
        vv += vi * vi;
        offset += i + 1;
    }
    vv
}

/// Fails with the field name and index of the first non-finite value.
pub(crate) fn check_finite(field: &'static str, v: &[f64]) -> Result<(), GprError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(GprError::NonFinite {
            field,
            index,
            value: v[index],
        }),
        None => Ok(()),
    }
}

/// Fails unless `value` (the model part `field`) is finite and `>= 0`.
pub(crate) fn check_non_negative(field: &'static str, value: f64) -> Result<(), GprError> {
    if !value.is_finite() {
        return Err(GprError::NonFiniteValue { field, value });
    }
    if value < 0.0 {
        return Err(GprError::Negative { field, value });
    }
    Ok(())
}

/// Checks a packed lower Cholesky factor of order `n` (the model part `field`): its length,
/// finiteness and positive diagonal.
pub(crate) fn check_packed_factor(
    field: &'static str,
    l: &[f64],
    n: usize,
) -> Result<(), GprError> {
    if l.len() != packed_len(n) {
        return Err(GprError::Length {
            field,
            expected: packed_len(n),
            found: l.len(),
        });
    }
    check_finite(field, l)?;
    for i in 0..n {
        let diag = l[packed_len(i) + i];
        if diag <= 0.0 {
            return Err(GprError::CholeskyDiagonal {
                index: i,
                value: diag,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dot_matches_sequential_sum() {
        let a: Vec<f64> = (0..37).map(|i| (i as f64 * 0.37).sin()).collect();
        let b: Vec<f64> = (0..37).map(|i| (i as f64 * 0.11).cos()).collect();
        let s: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
        assert!((dot(&a, &b) - s).abs() < 1e-14);
    }

    #[test]
    fn forward_substitution_solves() {
        // L = [[2, 0, 0], [1, 3, 0], [-1, 0.5, 4]] packed.
        let l = [2.0, 1.0, 3.0, -1.0, 0.5, 4.0];
        let v = [0.5, -1.0, 2.0];
        let mut b = [
            2.0 * v[0],
            v[0] + 3.0 * v[1],
            -v[0] + 0.5 * v[1] + 4.0 * v[2],
        ];
        let vv = forward_substitute(&l, &mut b);
        for k in 0..3 {
            assert!((b[k] - v[k]).abs() < 1e-15);
        }
        assert!((vv - 5.25).abs() < 1e-14);
    }
}
