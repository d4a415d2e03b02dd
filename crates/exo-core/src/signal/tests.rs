//! Unit tests of properties that follow from the definitions (no SciPy numbers here; the
//! call-for-call comparison with SciPy is in tests/python/test_signal.py).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use super::*;

const SQRT_HALF: f64 = std::f64::consts::FRAC_1_SQRT_2;

fn noise(n: usize, seed: u64) -> Vec<f64> {
    // xorshift64*: deterministic, dependency-free test input.
    let mut s = seed.max(1);
    (0..n)
        .map(|_| {
            s ^= s >> 12;
            s ^= s << 25;
            s ^= s >> 27;
            (s.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        })
        .collect()
}

#[test]
fn butterworth_gains_follow_the_definition() {
    // |H| = 1/sqrt(2) at every cutoff (bilinear prewarping makes it exact), 1 in the passband
    // extreme (DC or Nyquist or geometric warped centre), 0 at the stopband extreme.
    let fs = 1000.0;
    for order in 1..=10 {
        let lp = butter(order, Band::LowPass(100.0), Some(fs)).unwrap();
        assert_eq!(lp.n_sections(), order.div_ceil(2));
        assert!((lp.gain_at(0.0, fs) - 1.0).abs() < 1e-12);
        assert!((lp.gain_at(100.0, fs) - SQRT_HALF).abs() < 1e-12);
        assert!(lp.gain_at(500.0, fs) < 1e-12);

        let hp = butter(order, Band::HighPass(30.0), Some(fs)).unwrap();
        assert!(hp.gain_at(0.0, fs) < 1e-12);
        assert!((hp.gain_at(30.0, fs) - SQRT_HALF).abs() < 1e-12);
        assert!((hp.gain_at(500.0, fs) - 1.0).abs() < 1e-12);

        let bp = butter(order, Band::BandPass(20.0, 450.0), Some(fs)).unwrap();
        assert_eq!(bp.n_sections(), order);
        assert!((bp.gain_at(20.0, fs) - SQRT_HALF).abs() < 1e-9);
        assert!((bp.gain_at(450.0, fs) - SQRT_HALF).abs() < 1e-9);
        // Analog centre sqrt(w0 w1) of the warped edges maps back to this digital frequency.
        let warp = |f: f64| (std::f64::consts::PI * f / fs).tan();
        let centre = (warp(20.0) * warp(450.0)).sqrt().atan() * fs / std::f64::consts::PI;
        assert!((bp.gain_at(centre, fs) - 1.0).abs() < 1e-9);
        assert!(bp.gain_at(0.0, fs) < 1e-12 && bp.gain_at(500.0, fs) < 1e-12);

        let bs = butter(order, Band::BandStop(40.0, 60.0), Some(fs)).unwrap();
        assert!((bs.gain_at(0.0, fs) - 1.0).abs() < 1e-9);
        assert!((bs.gain_at(40.0, fs) - SQRT_HALF).abs() < 1e-9);
        assert!((bs.gain_at(60.0, fs) - SQRT_HALF).abs() < 1e-9);
    }
}

#[test]
fn normalized_frequencies_equal_hz_over_nyquist() {
    let a = butter(4, Band::BandPass(20.0, 450.0), Some(1000.0)).unwrap();
    let b = butter(4, Band::BandPass(0.04, 0.9), None).unwrap();
    for (ra, rb) in a.sections().iter().zip(b.sections()) {
        for (x, y) in ra.iter().zip(rb) {
            assert!((x - y).abs() < 1e-12, "{ra:?} vs {rb:?}");
        }
    }
}

/// Direct-form transfer function b(z)/a(z) from multiplying the section polynomials, run as a
/// plain difference equation: an independent implementation of the cascade.
fn direct_form(sos: &Sos, x: &[f64]) -> Vec<f64> {
    let mul = |p: &[f64], q: &[f64]| {
        let mut r = vec![0.0; p.len() + q.len() - 1];
        for (i, a) in p.iter().enumerate() {
            for (j, b) in q.iter().enumerate() {
                r[i + j] += a * b;
            }
        }
        r
    };
    let (mut b, mut a) = (vec![1.0], vec![1.0]);
    for s in sos.sections() {
        b = mul(&b, &s[..3]);
        a = mul(&a, &s[3..]);
    }
    let mut y = vec![0.0; x.len()];
    for n in 0..x.len() {
        let mut acc = 0.0;
        for (k, bk) in b.iter().enumerate().take(n + 1) {
            acc += bk * x[n - k];
        }
        for (k, ak) in a.iter().enumerate().skip(1).take(n) {
            acc -= ak * y[n - k];
        }
        y[n] = acc;
    }
    y
}

#[test]
fn sosfilt_equals_the_direct_form_difference_equation() {
    let x = noise(400, 7);
    for sos in [
        butter(3, Band::LowPass(0.2), None).unwrap(),
        butter(2, Band::BandPass(0.1, 0.4), None).unwrap(),
        butter(4, Band::HighPass(0.3), None).unwrap(),
    ] {
        let y = sosfilt(&sos, &x).unwrap();
        let d = direct_form(&sos, &x);
        for (a, b) in y.iter().zip(&d) {
            assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        }
        // Sample by sample equals the batch.
        let mut f = SosFilter::new(&sos);
        for (xi, yi) in x.iter().zip(&y) {
            assert_eq!(f.step(*xi).unwrap(), *yi);
        }
    }
}

#[test]
fn steady_state_removes_the_transient_and_filtfilt_keeps_constants() {
    let sos = butter(2, Band::LowPass(1.0), Some(1000.0)).unwrap();
    let mut f = SosFilter::new(&sos);
    f.settle(3.5).unwrap();
    for _ in 0..100 {
        assert!((f.step(3.5).unwrap() - 3.5).abs() < 1e-9);
    }
    for order in 1..=6 {
        let sos = butter(order, Band::LowPass(50.0), Some(1000.0)).unwrap();
        let x = vec![-2.25; 300];
        for y in sosfiltfilt(&sos, &x).unwrap() {
            assert!((y + 2.25).abs() < 1e-9, "order {order}: {y}");
        }
        // A high-pass has zero DC gain: a constant filters to zero, edges included.
        let hp = butter(order, Band::HighPass(50.0), Some(1000.0)).unwrap();
        for y in sosfiltfilt(&hp, &x).unwrap() {
            assert!(y.abs() < 1e-9);
        }
    }
}

#[test]
fn padlen_is_scipys_formula() {
    // Odd low-pass order: the last section is first order (b2 = a2 = 0), one tap less.
    let lp3 = butter(3, Band::LowPass(0.2), None).unwrap();
    assert_eq!(lp3.padlen(), 3 * (2 * 2 + 1 - 1));
    let lp4 = butter(4, Band::LowPass(0.2), None).unwrap();
    assert_eq!(lp4.padlen(), 3 * (2 * 2 + 1));
    let x = vec![1.0; lp4.padlen()];
    let err = sosfiltfilt(&lp4, &x).unwrap_err();
    assert_eq!(
        err.to_string(),
        "x has 15 samples; sosfiltfilt needs more than padlen = 15 samples for this 2-section filter"
    );
    assert!(sosfiltfilt(&lp4, &vec![1.0; lp4.padlen() + 1]).is_ok());
}

#[test]
fn design_errors_name_the_argument() {
    let msg = |r: Result<Sos, SignalError>| r.unwrap_err().to_string();
    assert_eq!(
        msg(butter(0, Band::LowPass(0.5), None)),
        "filter order N must satisfy 1 <= N <= 500, got 0"
    );
    assert_eq!(
        msg(butter(2, Band::LowPass(500.0), Some(1000.0))),
        "Wn = 500 must satisfy 0 < Wn < fs/2 = 500"
    );
    assert_eq!(
        msg(butter(2, Band::LowPass(1.5), None)),
        "Wn = 1.5 must satisfy 0 < Wn < fs/2 = 1"
    );
    assert_eq!(
        msg(butter(2, Band::HighPass(f64::NAN), None)),
        "Wn = NaN must satisfy 0 < Wn < fs/2 = 1"
    );
    assert_eq!(
        msg(butter(2, Band::BandPass(0.0, 450.0), Some(1000.0))),
        "Wn[0] = 0 must satisfy 0 < Wn[0] < fs/2 = 500"
    );
    assert_eq!(
        msg(butter(2, Band::BandPass(20.0, 600.0), Some(1000.0))),
        "Wn[1] = 600 must satisfy 0 < Wn[1] < fs/2 = 500"
    );
    assert_eq!(
        msg(butter(2, Band::BandStop(300.0, 20.0), Some(1000.0))),
        "band edges must satisfy Wn[0] < Wn[1], got Wn = [300, 20]"
    );
    assert_eq!(
        msg(butter(2, Band::LowPass(1.0), Some(-5.0))),
        "fs = -5 is invalid: must be finite and > 0"
    );
}

#[test]
fn sos_validation_and_online_errors() {
    assert_eq!(
        Sos::new(vec![[1.0, 0.0, 0.0, 2.0, 0.0, 0.0]])
            .unwrap_err()
            .to_string(),
        "sos section 0: a0 = sos[0][3] must be 1, got 2"
    );
    assert_eq!(
        Sos::new(vec![]).unwrap_err().to_string(),
        "n_sections = 0 is invalid: sos must have at least one section"
    );
    assert_eq!(
        Sos::from_flat(&[1.0; 7]).unwrap_err().to_string(),
        "sos.len() = 7 is invalid: must be a multiple of 6 (rows [b0, b1, b2, a0, a1, a2])"
    );
    assert_eq!(
        Sos::new(vec![[1.0, f64::INFINITY, 0.0, 1.0, 0.0, 0.0]])
            .unwrap_err()
            .to_string(),
        "sos section 0: coefficient 1 = inf is not finite"
    );
    // An integrator has a pole at z = 1: no steady state.
    let integ = Sos::new(vec![[1.0, 0.0, 0.0, 1.0, -1.0, 0.0]]).unwrap();
    assert_eq!(
        sosfilt_zi(&integ).unwrap_err().to_string(),
        "sos section 0: a pole at z = 1 (1 + a1 + a2 = 0): no steady state exists"
    );
    assert!(SosFilter::new(&integ).settle(1.0).is_err());

    let sos = butter(2, Band::LowPass(0.1), None).unwrap();
    let mut f = SosFilter::new(&sos);
    f.step(1.0).unwrap();
    let before = f.state().to_vec();
    assert_eq!(
        f.step(f64::NAN).unwrap_err().to_string(),
        "x = NaN is not finite"
    );
    assert_eq!(f.state(), &before[..]);
    let mut block = vec![0.0, 1.0, f64::INFINITY];
    assert_eq!(
        f.process_in_place(&mut block).unwrap_err().to_string(),
        "x[2] = inf is not finite"
    );
    assert_eq!(block, vec![0.0, 1.0, f64::INFINITY]);
    assert_eq!(f.state(), &before[..]);
    assert_eq!(
        f.set_state(&[[0.0; 2]; 2]).unwrap_err().to_string(),
        "zi.len() = 2 is invalid: must equal n_sections = 1"
    );
}

#[test]
fn welch_of_a_bin_centred_tone_integrates_to_its_power() {
    // Parseval with the periodic Hann window: a tone of amplitude A on a bin (away from DC and
    // Nyquist) has sum(Pxx) * df = A^2 / 2 exactly, whatever the segment overlap.
    let fs = 1000.0;
    for (nperseg, noverlap) in [
        (256, None),
        (500, Some(250)),
        (1000, Some(0)),
        (255, Some(100)),
    ] {
        let bin = 37.0;
        let f0 = bin * fs / nperseg as f64;
        let amp = 1.7;
        let x: Vec<f64> = (0..4000)
            .map(|n| amp * (2.0 * std::f64::consts::PI * f0 * n as f64 / fs).sin() + 0.25)
            .collect();
        let psd = welch(&x, fs, nperseg, noverlap).unwrap();
        assert_eq!(psd.frequencies.len(), nperseg / 2 + 1);
        let df = fs / nperseg as f64;
        let power: f64 = psd.density.iter().sum::<f64>() * df;
        assert!(
            (power - amp * amp / 2.0).abs() < 1e-9,
            "nperseg {nperseg}: {power}"
        );
        // Constant detrending removes the offset from DC.
        assert!(psd.density[0] < 1e-20);
        let peak = psd
            .density
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .unwrap()
            .0;
        assert_eq!(peak, 37);
    }
}

#[test]
fn welch_errors() {
    let x = noise(100, 3);
    let e = |r: Result<Psd, SignalError>| r.unwrap_err().to_string();
    assert_eq!(
        e(welch(&x, 1000.0, 0, None)),
        "nperseg = 0 is invalid: must be >= 1"
    );
    assert_eq!(
        e(welch(&x, 1000.0, 256, None)),
        "x has 100 samples; welch needs at least nperseg = 256 samples"
    );
    assert_eq!(
        e(welch(&x, 1000.0, 50, Some(50))),
        "noverlap = 50 is invalid: must be < nperseg = 50"
    );
    assert_eq!(
        e(welch(&x, 0.0, 50, None)),
        "fs = 0 is invalid: must be finite and > 0"
    );
    let mut bad = x.clone();
    bad[10] = f64::NAN;
    assert_eq!(e(welch(&bad, 1.0, 50, None)), "x[10] = NaN is not finite");
}

#[test]
fn median_frequency_of_known_spectra() {
    // Flat spectrum on [0, 100]: median at 50 exactly; restricted to [20, 60]: 40.
    let f: Vec<f64> = (0..=100).map(f64::from).collect();
    let flat = vec![2.0; f.len()];
    assert!((median_frequency(&f, &flat, None).unwrap() - 50.0).abs() < 1e-12);
    assert!((median_frequency(&f, &flat, Some((20.0, 60.0))).unwrap() - 40.0).abs() < 1e-12);
    // A plateau symmetric about 50 Hz has a cumulative symmetric about 50: median 50.
    let plateau: Vec<f64> = f
        .iter()
        .map(|&v| if (40.0..=60.0).contains(&v) { 1.0 } else { 0.0 })
        .collect();
    assert!((median_frequency(&f, &plateau, None).unwrap() - 50.0).abs() < 1e-12);
    // Two equal spikes: the power is split at the end of the first, the first crossing.
    let mut two = vec![0.0; f.len()];
    two[10] = 1.0;
    two[30] = 1.0;
    assert!((median_frequency(&f, &two, None).unwrap() - 11.0).abs() < 1e-12);
    // Linear density P = f: exact median 100/sqrt(2); the interpolated cumulative is within a bin.
    let m = median_frequency(&f, &f, None).unwrap();
    assert!((m - 100.0 / 2f64.sqrt()).abs() < 1.0);
}

#[test]
fn median_frequency_errors() {
    let f = [0.0, 1.0, 2.0, 3.0];
    let p = [1.0, 1.0, 1.0, 1.0];
    let e = |r: Result<f64, SignalError>| r.unwrap_err().to_string();
    assert_eq!(
        e(median_frequency(&f, &p[..3], None)),
        "f has 4 samples but pxx has 3 samples; they must match"
    );
    assert_eq!(
        e(median_frequency(&[0.0, 2.0, 1.0, 3.0], &p, None)),
        "f must be strictly increasing, but f[2] = 1 follows f[1] = 2"
    );
    assert_eq!(
        e(median_frequency(&f, &[1.0, -1.0, 1.0, 1.0], None)),
        "pxx = -1 is invalid: must be non-negative (a power density)"
    );
    assert_eq!(
        e(median_frequency(&f, &[0.0; 4], None)),
        "pxx has zero total power in the band [0, 3]; the median frequency is undefined"
    );
    assert_eq!(
        e(median_frequency(&f, &p, Some((0.5, 1.5)))),
        "f has 1 samples; the band [0.5, 1.5] must contain at least 2 frequency bins"
    );
    assert_eq!(
        e(median_frequency(&f, &p, Some((2.0, 1.0)))),
        "band[1] = 1 is invalid: must be greater than band[0]"
    );
}

#[test]
fn envelope_and_normalization() {
    let lp = butter(2, Band::LowPass(1.0), Some(1000.0)).unwrap();
    // A symmetric square wave of amplitude 2 rectifies to the constant 2.
    let x: Vec<f64> = (0..3000)
        .map(|n| if (n / 5) % 2 == 0 { 2.0 } else { -2.0 })
        .collect();
    for v in envelope(&x, &lp, Phase::Zero).unwrap() {
        assert!((v - 2.0).abs() < 1e-9);
    }
    let causal = envelope(&x, &lp, Phase::Causal).unwrap();
    let mut online = EnvelopeFilter::new(&lp);
    for (xi, ci) in x.iter().zip(&causal) {
        assert_eq!(online.step(*xi).unwrap(), *ci);
    }
    let close = |a: Vec<f64>, b: &[f64]| {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-15) && a.len() == b.len()
    };
    assert!(close(
        normalize_mvc(&[0.1, 0.3, 0.5, 0.9], 0.5, 0.1, false).unwrap(),
        &[0.0, 0.5, 1.0, 2.0]
    ));
    assert!(close(
        normalize_mvc(&[-0.5, 0.3, 0.9], 0.5, 0.1, true).unwrap(),
        &[0.0, 0.5, 1.0]
    ));
    // Power subtraction: a signal s with noise n of rest level r reads sqrt(s^2 + r^2) and is
    // recovered exactly; below rest it clamps to 0, unclamped it continues linearly.
    let power =
        MvcNormalization::with_subtraction(5.0, 3.0, false, RestSubtraction::Power).unwrap();
    assert!(close(
        power.normalize(&[3.0, 5.0, 13.0f64.sqrt(), 0.0]).unwrap(),
        &[0.0, 1.0, 0.5, -0.75]
    ));
    let signal = |s: f64| (s * s + 0.04f64).sqrt();
    let p =
        MvcNormalization::with_subtraction(signal(1.0), 0.2, true, RestSubtraction::Power).unwrap();
    for s in [0.0, 0.05, 0.2, 0.7, 1.0] {
        assert!((p.apply(signal(s)) - s).abs() < 1e-15, "{s}");
    }
    assert_eq!(p.apply(0.1), 0.0);
    assert!(p.with_clamp(false).apply(0.1) < 0.0 && p.with_clamp(false).with_clamp(true) == p);
    // With no rest level it is eq 7 itself, below zero too.
    let eq7 = MvcNormalization::with_subtraction(0.5, 0.0, false, RestSubtraction::Power).unwrap();
    assert!(close(
        eq7.normalize(&[-0.1, 0.0, 0.2, 0.6]).unwrap(),
        &[-0.2, 0.0, 0.4, 1.2]
    ));
    assert_eq!(p.apply(3.0), 1.0);
    assert_eq!(
        MvcNormalization::with_subtraction(1.0, -0.1, true, RestSubtraction::Power)
            .unwrap_err()
            .to_string(),
        "rest = -0.1 must be >= 0 to be subtracted in power"
    );
    assert_eq!(
        power
            .normalize(&[1.0, f64::INFINITY])
            .unwrap_err()
            .to_string(),
        normalize_mvc(&[1.0, f64::INFINITY], 5.0, 3.0, false)
            .unwrap_err()
            .to_string()
    );
    assert_eq!(
        normalize_mvc(&[1.0], 0.5, 0.5, true)
            .unwrap_err()
            .to_string(),
        "mvc = 0.5 must be greater than rest = 0.5"
    );
    assert_eq!(
        normalize_mvc(&[1.0], f64::NAN, 0.0, true)
            .unwrap_err()
            .to_string(),
        "mvc = NaN is not finite"
    );
    assert_eq!(
        rectify(&[-1.0, f64::NAN]).unwrap_err().to_string(),
        "x[1] = NaN is not finite"
    );
}

#[test]
fn resampling_is_exact_on_linear_signals() {
    // 1000 Hz source, 200 Hz targets with an offset, on a linear signal: exact.
    let t_src: Vec<f64> = (0..1001).map(|i| i as f64 / 1000.0).collect();
    let x: Vec<f64> = t_src.iter().map(|t| 3.0 * t - 1.0).collect();
    let t_dst: Vec<f64> = (0..200).map(|i| 0.0013 + i as f64 / 200.0).collect();
    let y = resample_to(&t_src, &x, &t_dst).unwrap();
    for (t, v) in t_dst.iter().zip(&y) {
        assert!((v - (3.0 * t - 1.0)).abs() < 1e-12);
    }
    // Endpoints are inside the range.
    assert_eq!(
        resample_to(&[0.0, 1.0], &[2.0, 4.0], &[0.0, 1.0]).unwrap(),
        vec![2.0, 4.0]
    );
    let e = |r: Result<Vec<f64>, SignalError>| r.unwrap_err().to_string();
    assert_eq!(
        e(resample_to(&[0.0, 1.0, 1.0], &[0.0; 3], &[0.5])),
        "t_src must be strictly increasing, but t_src[2] = 1 follows t_src[1] = 1"
    );
    assert_eq!(
        e(resample_to(&[0.0, 1.0], &[0.0; 2], &[0.5, 0.2])),
        "t_dst must be non-decreasing, but t_dst[1] = 0.2 follows t_dst[0] = 0.5"
    );
    assert_eq!(
        e(resample_to(&[0.0, 1.0], &[0.0; 2], &[0.5, 1.5])),
        "t_dst[1] = 1.5 lies outside the source range [0, 1]"
    );
    assert_eq!(
        e(resample_to(&[0.0, 1.0], &[0.0; 3], &[0.5])),
        "t_src has 2 samples but x has 3 samples; they must match"
    );
    assert_eq!(
        e(resample_to(&[0.0], &[0.0], &[0.0])),
        "t_src has 1 samples; interpolation needs at least 2 source points"
    );
}

#[test]
fn equally_spaced_indices_cover_the_range() {
    let idx = equally_spaced_indices(1000, 250).unwrap();
    assert_eq!(idx.len(), 250);
    assert_eq!((idx[0], idx[249]), (0, 999));
    assert!(idx.windows(2).all(|w| w[1] > w[0] && w[1] - w[0] <= 5));
    assert_eq!(equally_spaced_indices(5, 5).unwrap(), vec![0, 1, 2, 3, 4]);
    assert_eq!(equally_spaced_indices(5, 1).unwrap(), vec![0]);
    // 0, 1.5, 3 -> ties to even: 0, 2, 3.
    assert_eq!(equally_spaced_indices(4, 3).unwrap(), vec![0, 2, 3]);
    assert_eq!(
        equally_spaced(&[10, 11, 12, 13, 14], 3).unwrap(),
        vec![10, 12, 14]
    );
    assert_eq!(
        equally_spaced_indices(5, 6).unwrap_err().to_string(),
        "k = 6 is invalid: must satisfy 1 <= k <= n = 5"
    );
    assert_eq!(
        equally_spaced_indices(5, 0).unwrap_err().to_string(),
        "k = 0 is invalid: must satisfy 1 <= k <= n = 5"
    );
}
