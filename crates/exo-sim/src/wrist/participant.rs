//! The participant of the stiffness study: how they move the wrist and how they choose to
//! co-contract under a command law.
//!
//! **Moving.** With the target in view (the study's cursor shows where it goes), the
//! participant's feedforward torque is their internal model's inverse dynamics of the target,
//! `tau = I theta_t'' + K_p theta_t + b_p theta_t'` (the passive wrist), split reciprocally:
//! the extensor gives a positive torque, the flexor a negative one, each drive the torque over
//! the muscle's current capacity at the intended angle and speed. The muscles' stiffness pulls
//! towards the target (the intended state of [`super::Command`]).
//!
//! **Co-contracting.** On top, a torque-neutral co-contraction: both muscles add the torque
//! `c a_mcc g_min`, `g_min` the weaker muscle's torque per unit drive, so the weaker one gets
//! `c a_mcc` more drive and the stronger the drive of the same torque; the device, which
//! normalises each channel to the torque-balanced maximum voluntary co-contraction (the weaker
//! muscle at `a_mcc`), reads about `c` on both (exactly at the neutral angle and rested). The pattern `c(phi)` over the target's phase `phi`
//! is a truncated Fourier series ([`Pattern`]: a mean and the first two harmonics, the second
//! being the one of the movement's effort, which peaks at both ends of the range).
//!
//! **Choosing.** Each repetition the participant picks the pattern that minimises
//!
//! ```text
//! J = mean((theta - theta_t)^2) / (1 deg)^2 + w mean(u_F^2 + u_E^2)
//! ```
//!
//! (tracking error plus effort, the drive's squares being the study's metabolic cost, Sec. 2.5;
//! `w` the participant's effort weight) by Nelder-Mead on their internal model: the wrist in its
//! present fatigue with the device's law and the same EMG envelope (a 5 Hz low-pass of each
//! activation, each normalised as the device's), over one target cycle after a 2.2 s warm-up
//! that fills the longest window. The model is the simulation itself without the EMG's noise:
//! the participant is assumed to know their wrist and, after practice, the device's law, but
//! not the noise of its EMG envelope, which the device's Proportional law passes on and the
//! Integral laws average (part of any difference between them may be that). Before each
//! repetition they move half way from the pattern they used to that optimum ([`Learner`]: from
//! no co-contraction, so the first repetition uses half the optimum, the familiarisation the
//! study saw in its first repetition and excluded).

use exo_core::cocontraction::{CommandStrategy, PAPER_THRESHOLD, StiffnessLaw};
use exo_core::signal::stiffness::STUDY_ENVELOPE_HZ;
use exo_core::signal::{Band, SosFilter, butter};

use super::{Command, DT, PERTURBATION_HZ, Participant, Wrist, WristError, force_length, force_velocity};

/// Number of a pattern's coefficients.
pub const PATTERN_LEN: usize = 5;

/// A co-contraction pattern over the target's phase:
/// `c(phi) = clamp(p0 + p1 cos 2phi + p2 sin 2phi + p3 cos phi + p4 sin phi, 0, 1.5)`, in units
/// of the maximum voluntary co-contraction.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pattern(pub [f64; PATTERN_LEN]);

impl Pattern {
    /// No co-contraction.
    pub const NONE: Self = Self([0.0; PATTERN_LEN]);

    /// The co-contraction at phase `phi`, rad.
    #[inline]
    pub fn at(&self, phi: f64) -> f64 {
        let p = &self.0;
        let (s1, c1) = phi.sin_cos();
        let (s2, c2) = (2.0 * s1 * c1, c1 * c1 - s1 * s1);
        (p[0] + p[1] * c2 + p[2] * s2 + p[3] * c1 + p[4] * s1).clamp(0.0, 1.5)
    }

    /// Coefficients kept where they mean something: the mean in [0, 1.5], the harmonics in
    /// [-1, 1].
    pub fn bounded(mut self) -> Self {
        self.0[0] = self.0[0].clamp(0.0, 1.5);
        for v in &mut self.0[1..] {
            *v = v.clamp(-1.0, 1.0);
        }
        self
    }
}

/// The tracking target of Sec. 2.3: a sinusoid of `amplitude` (80 % of the smaller range) at
/// `frequency` (7 cycles in 30 s), its amplitude growing over the first half cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target {
    /// Amplitude, rad.
    pub amplitude: f64,
    /// Frequency, Hz.
    pub frequency: f64,
}

impl Target {
    /// The study's target for a participant.
    pub fn of(p: &Participant) -> Self {
        Self { amplitude: 0.8 * p.range_flexion_rad.min(p.range_extension_rad), frequency: 7.0 / 30.0 }
    }

    /// Angle, speed and acceleration at `t` s from the block's start.
    #[inline]
    pub fn at(&self, t: f64) -> (f64, f64, f64) {
        let w = 2.0 * core::f64::consts::PI * self.frequency;
        let ramp_end = 0.5 / self.frequency;
        let (s, c) = (w * t).sin_cos();
        if t < ramp_end {
            // A(t) = A t / ramp_end: theta = A(t) sin(wt), differentiated exactly.
            let g = self.amplitude / ramp_end;
            (g * t * s, g * (s + t * w * c), g * (2.0 * w * c - t * w * w * s))
        } else {
            let a = self.amplitude;
            (a * s, a * w * c, -a * w * w * s)
        }
    }

    /// The phase, rad.
    #[inline]
    pub fn phase(&self, t: f64) -> f64 {
        2.0 * core::f64::consts::PI * self.frequency * t
    }
}

/// The participant's command at `t`: feedforward for the target, the pattern's co-contraction.
#[inline]
pub fn command(wrist: &Wrist, target: &Target, pattern: &Pattern, t: f64) -> Command {
    let p = wrist.participant();
    let (theta, omega, alpha) = target.at(t);
    let tau = p.inertia * alpha + p.passive_stiffness * theta + p.passive_damping * omega;
    let s = wrist.capacity();
    let fl = force_length(theta);
    let g_f = (p.max_flexion_nm * s[0] * fl * force_velocity(-omega)).max(1e-6);
    let g_e = (p.max_extension_nm * s[1] * fl * force_velocity(omega)).max(1e-6);
    let co = pattern.at(target.phase(t)) * p.max_co_contraction * g_f.min(g_e);
    Command { flexor: ((-tau).max(0.0) + co) / g_f, extensor: (tau.max(0.0) + co) / g_e, theta, omega }
}

/// What the internal model scores.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Score {
    /// Mean squared tracking error, deg^2.
    pub error_deg2: f64,
    /// Mean summed squared drive.
    pub effort: f64,
    /// `J`.
    pub cost: f64,
}

/// The participant's internal model of a block: their wrist as it is now (fatigue included),
/// the device's law and envelope, the perturbation of `amplitude` N m.
#[derive(Debug, Clone)]
pub struct InternalModel {
    wrist: Wrist,
    law: StiffnessLaw,
    amplitude: f64,
    target: Target,
    envelope: SosFilter,
    mvcc_drive: [f64; 2],
}

/// Warm-up before the scored cycle, s (fills the 2 s window).
const WARM_UP_S: f64 = 2.2;

/// Where in the block the model starts, s (after the target's amplitude ramp).
const MODEL_START_S: f64 = 2.5;

impl InternalModel {
    /// The model of `wrist` (cloned, with its motor noise's generator: the same draw for every
    /// pattern scored, common random numbers) under `law` and a perturbation of `amplitude`
    /// N m, the device normalising each channel to the drives `mvcc_drive` (FCR, ECR) of the
    /// maximum voluntary co-contraction.
    pub fn new(wrist: &Wrist, law: StiffnessLaw, amplitude: f64, mvcc_drive: [f64; 2]) -> Result<Self, WristError> {
        if !mvcc_drive.iter().all(|d| d.is_finite() && *d > 0.0) {
            return Err(WristError::InvalidSetting {
                name: "mvcc_drive",
                value: mvcc_drive[0].min(mvcc_drive[1]),
                expected: "finite and > 0",
            });
        }
        let envelope = SosFilter::new(&butter(2, Band::LowPass(STUDY_ENVELOPE_HZ), Some(1.0 / DT))?);
        let target = Target::of(wrist.participant());
        Ok(Self { wrist: wrist.clone(), law, amplitude, target, envelope, mvcc_drive })
    }

    /// Scores `pattern`.
    pub fn score(&self, pattern: &Pattern) -> Result<Score, WristError> {
        let mut wrist = self.wrist.clone();
        let effort_weight = wrist.participant().effort_weight;
        let mut law = CommandStrategy::new(self.law, PAPER_THRESHOLD, 100.0)?;
        let (mut env_f, mut env_e) = (self.envelope.clone(), self.envelope.clone());
        let t0 = MODEL_START_S;
        let first = command(&wrist, &self.target, pattern, t0);
        wrist.place(first.theta, [first.flexor, first.extensor]);
        wrist.omega = first.omega;
        env_f.settle(first.flexor)?;
        env_e.settle(first.extensor)?;
        let warm = (WARM_UP_S / DT).round() as usize;
        let scored = (1.0 / (self.target.frequency * DT)).round() as usize;
        let (mut err2, mut effort) = (0.0, 0.0);
        let [n_f, n_e] = self.mvcc_drive;
        let mut scale = law.step((first.flexor / n_f).min(first.extensor / n_e)).scale;
        let w = 2.0 * core::f64::consts::PI * PERTURBATION_HZ;
        for k in 0..warm + scored {
            let t = t0 + k as f64 * DT;
            let c = command(&wrist, &self.target, pattern, t);
            let motor = self.amplitude * scale * (w * t).sin();
            wrist.step(&c, motor, false);
            let (f, e) = (env_f.step(wrist.activation[0])?, env_e.step(wrist.activation[1])?);
            if k % 10 == 9 {
                scale = law.step((f / n_f).min(e / n_e)).scale;
            }
            if k >= warm {
                let e_deg = (wrist.theta - c.theta).to_degrees();
                err2 += e_deg * e_deg;
                effort += c.flexor * c.flexor + c.extensor * c.extensor;
            }
        }
        let n = scored as f64;
        let (error_deg2, effort) = (err2 / n, effort / n);
        Ok(Score { error_deg2, effort, cost: error_deg2 + effort_weight * effort })
    }

    /// The pattern minimising `J` from `start`, by Nelder-Mead within `evaluations` scorings.
    pub fn optimise(&self, start: Pattern, evaluations: usize) -> Result<(Pattern, Score), WristError> {
        nelder_mead(|x| self.score(&Pattern(*x).bounded()).map(|s| s.cost), start.bounded().0, evaluations).and_then(
            |x| {
                let best = Pattern(x).bounded();
                Ok((best, self.score(&best)?))
            },
        )
    }
}

/// Nelder-Mead (the standard coefficients 1, 2, 0.5, 0.5) from `x0` with a simplex of 0.1 on
/// the mean and 0.05 on the harmonics, stopping after `evaluations` evaluations.
fn nelder_mead<F>(mut f: F, x0: [f64; PATTERN_LEN], evaluations: usize) -> Result<[f64; PATTERN_LEN], WristError>
where
    F: FnMut(&[f64; PATTERN_LEN]) -> Result<f64, WristError>,
{
    const N: usize = PATTERN_LEN;
    let mut simplex: Vec<([f64; N], f64)> = Vec::with_capacity(N + 1);
    simplex.push((x0, f(&x0)?));
    for i in 0..N {
        let mut x = x0;
        x[i] += if i == 0 { 0.1 } else { 0.05 };
        simplex.push((x, f(&x)?));
    }
    let mut used = N + 1;
    let lerp = |a: &[f64; N], b: &[f64; N], t: f64| -> [f64; N] { core::array::from_fn(|i| a[i] + t * (b[i] - a[i])) };
    while used < evaluations {
        simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
        let centroid: [f64; N] =
            core::array::from_fn(|i| simplex[..N].iter().map(|(x, _)| x[i]).sum::<f64>() / N as f64);
        let worst = simplex[N];
        let reflected = lerp(&centroid, &worst.0, -1.0);
        let fr = f(&reflected)?;
        used += 1;
        if fr < simplex[0].1 {
            let expanded = lerp(&centroid, &worst.0, -2.0);
            let fe = f(&expanded)?;
            used += 1;
            simplex[N] = if fe < fr { (expanded, fe) } else { (reflected, fr) };
        } else if fr < simplex[N - 1].1 {
            simplex[N] = (reflected, fr);
        } else {
            let contracted =
                if fr < worst.1 { lerp(&centroid, &reflected, 0.5) } else { lerp(&centroid, &worst.0, 0.5) };
            let fc = f(&contracted)?;
            used += 1;
            if fc < worst.1.min(fr) {
                simplex[N] = (contracted, fc);
            } else {
                let best = simplex[0].0;
                for item in simplex.iter_mut().skip(1) {
                    item.0 = lerp(&best, &item.0, 0.5);
                    item.1 = f(&item.0)?;
                    used += 1;
                }
            }
        }
    }
    simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
    Ok(simplex[0].0)
}

/// The participant's pattern across repetitions: half way to each new optimum.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Learner {
    /// The pattern they use.
    pub pattern: Pattern,
    /// The fraction of the gap to the optimum closed per repetition.
    pub rate: f64,
}

impl Default for Learner {
    fn default() -> Self {
        Self { pattern: Pattern::NONE, rate: 0.5 }
    }
}

impl Learner {
    /// Moves towards `optimum`.
    pub fn learn(&mut self, optimum: &Pattern) {
        for (p, o) in self.pattern.0.iter_mut().zip(optimum.0) {
            *p += self.rate * (o - *p);
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::wrist::participant as draw;

    #[test]
    fn nelder_mead_finds_a_quadratic_minimum() {
        let x = nelder_mead(
            |x| Ok(x.iter().enumerate().map(|(i, v)| (v - 0.1 * i as f64).powi(2) * (1.0 + i as f64)).sum()),
            [0.0; PATTERN_LEN],
            600,
        )
        .unwrap();
        for (i, v) in x.iter().enumerate() {
            assert!((v - 0.1 * i as f64).abs() < 1e-3, "{x:?}");
        }
    }

    #[test]
    fn the_target_is_continuous_through_its_ramp() {
        let t = Target { amplitude: 0.6, frequency: 7.0 / 30.0 };
        let end = 0.5 / t.frequency;
        let (a, b) = (t.at(end - 1e-9), t.at(end + 1e-9));
        assert!((a.0 - b.0).abs() < 1e-6 && (a.1 - b.1).abs() < 1e-6, "{a:?} {b:?}");
        let h = 1e-6;
        let (lo, hi) = (t.at(1.0 - h), t.at(1.0 + h));
        assert!(((hi.0 - lo.0) / (2.0 * h) - t.at(1.0).1).abs() < 1e-6);
        assert!(((hi.1 - lo.1) / (2.0 * h) - t.at(1.0).2).abs() < 1e-5);
    }

    #[test]
    fn a_participant_co_contracts_against_the_perturbation_and_not_without_it() {
        let p = draw(3, 0);
        let wrist = Wrist::new(&p, 11).unwrap();
        let amplitude = 0.1 * p.mean_max_torque();
        let drive = [0.5, 0.5];
        let baseline = InternalModel::new(&wrist, StiffnessLaw::Baseline, amplitude, drive).unwrap();
        let control = InternalModel::new(&wrist, StiffnessLaw::Control, amplitude, drive).unwrap();
        assert!(InternalModel::new(&wrist, StiffnessLaw::Control, amplitude, [0.0, 0.5]).is_err());
        let (pb, sb) = baseline.optimise(Pattern::NONE, 120).unwrap();
        let (pc, _) = control.optimise(Pattern::NONE, 120).unwrap();
        assert!(pb.0[0] > pc.0[0] + 0.05, "baseline {pb:?} control {pc:?}");
        assert!(sb.cost <= baseline.score(&Pattern::NONE).unwrap().cost);
    }
}
