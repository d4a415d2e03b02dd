//! Fixed-point decimals for the simulated recordings, byte for byte what `format!("{x:.d$}")`
//! writes, about three times faster: a recording is millions of numbers, and the standard
//! library's exact conversion of each was about 40 % of an eq 10 calibration's time.
//!
//! The value is scaled by `10^d` in one multiplication, whose result is within half an ulp of
//! the exact product, and rounded to an integer. That integer is the standard library's, whose
//! rounding is of the exact binary value (half to even), except where the product lies within
//! its rounding error of a half: those values, and any too large or not finite, take the
//! standard library's path.

use std::fmt::Write;

/// Largest number of decimals with a fast path: `10^d` and the scaled values stay exact
/// integers in a `u64` and an `f64` below [`FAST_LIMIT`].
pub const MAX_FAST_DECIMALS: usize = 9;

/// Scaled values from here on take the standard library's path (below 2^53, where every
/// integer is an `f64`).
const FAST_LIMIT: f64 = 4.0e15;

const POW10: [f64; MAX_FAST_DECIMALS + 1] = [1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9];

/// Appends `x` with `decimals` digits after the point, as `write!(out, "{x:.decimals$}")`.
pub fn push_fixed(out: &mut String, x: f64, decimals: usize) {
    if let Some(scaled) = fast_scaled(x, decimals) {
        if x.is_sign_negative() {
            out.push('-');
        }
        let unit = 10u64.pow(decimals as u32);
        push_digits(out, scaled / unit, 1);
        if decimals > 0 {
            out.push('.');
            push_digits(out, scaled % unit, decimals);
        }
    } else {
        // Writing into a String does not fail.
        let _ = write!(out, "{x:.decimals$}");
    }
}

/// `|x| 10^decimals` rounded as the standard library rounds it, where that is certain from
/// the product in floating point.
fn fast_scaled(x: f64, decimals: usize) -> Option<u64> {
    let scale = *POW10.get(decimals)?;
    let y = x.abs() * scale;
    if y.is_nan() || y >= FAST_LIMIT {
        return None;
    }
    let floor = y.floor();
    let fraction = y - floor;
    // The product is within half an ulp, at most 2^-53 y, of the exact one: a fraction
    // within twice that of a half leaves the exact path to decide.
    if (fraction - 0.5).abs() <= y * f64::EPSILON {
        return None;
    }
    Some(floor as u64 + u64::from(fraction > 0.5))
}

/// Appends `n` in decimal, zero-padded to at least `width` digits.
fn push_digits(out: &mut String, mut n: u64, width: usize) {
    // u64::MAX has 20 digits; widths are at most MAX_FAST_DECIMALS.
    let mut digits = [b'0'; 20];
    let mut start = digits.len();
    while n > 0 || digits.len() - start < width {
        start -= 1;
        digits[start] = b'0' + (n % 10) as u8;
        n /= 10;
    }
    // ASCII digits are UTF-8.
    if let Ok(text) = std::str::from_utf8(&digits[start..]) {
        out.push_str(text);
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use crate::rng::Rng;

    fn check(x: f64, decimals: usize) {
        let mut ours = String::new();
        push_fixed(&mut ours, x, decimals);
        assert_eq!(ours, format!("{x:.decimals$}"), "x = {x:e} ({:#018x}), {decimals} decimals", x.to_bits());
    }

    #[test]
    fn ties_and_edges_are_the_standard_librarys() {
        let values = [
            0.0, -0.0, 0.5, 1.5, 2.5, -2.5, 0.125, 0.375, -0.125, 0.05, 0.15, 0.25, 0.35, 1.0005, 2.675, 1.005,
            0.0004999, 0.0005, 0.0015, 9.9995, 99.95, 999.5, 0.45, 1e-300, -1e-300, 5e-324, 1e9, 123_456_789.987_654_33,
            4.0e15, 3.999_999_999_999_999e15, 1e16, 1e300, f64::MAX, f64::MIN, f64::MIN_POSITIVE, f64::INFINITY,
            f64::NEG_INFINITY, f64::NAN, -f64::NAN,
        ];
        for x in values {
            for decimals in 0..=12 {
                check(x, decimals);
                check(-x, decimals);
            }
        }
    }

    #[test]
    fn every_decimal_of_a_recordings_resolutions_rounds_as_the_standard_library() {
        // Short decimals and the halves between them, at the resolutions recordings use, and
        // their neighbouring floats.
        for decimals in [1, 3, 4, 5] {
            let step = 10f64.powi(-(decimals as i32) - 1);
            for k in -200_000i64..200_000 {
                let x = k as f64 * step;
                for y in [x, x.next_up(), x.next_down()] {
                    check(y, decimals);
                }
            }
        }
    }

    #[test]
    fn random_values_of_every_magnitude_are_the_standard_librarys() {
        let mut rng = Rng::new(7);
        for _ in 0..400_000 {
            let bits = rng.next_u64();
            let x = f64::from_bits(bits);
            let decimals = (bits % 11) as usize;
            check(x, decimals);
            // Magnitudes a recording has: uniform exponents from 1e-6 to 1e6.
            let y = (rng.uniform() - 0.5) * 10f64.powf(12.0 * rng.uniform() - 6.0);
            check(y, decimals);
        }
    }
}
