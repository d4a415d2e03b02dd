//! One session of the stiffness study's protocol (Sec. 2.3, Fig. 1F) on a simulated participant.
//!
//! 1. Rest (4 s relaxed) and maximum voluntary co-contraction (4 s, torque-balanced as the
//!    study's, which holds the cursor at 0 deg: the weaker muscle at the participant's `a_mcc`,
//!    the stronger at the drive giving the same torque): each channel's rest and maximum levels
//!    of the 100 Hz envelope, the EMG normalisation of the session; measured on the study's
//!    offline envelope for the offline measures, and through the device's online chain for the
//!    device.
//! 2. `MVT_i`: twice a 10 s flexion block against the bar, 5 s rest, a 10 s extension block,
//!    5 s rest; the participant ramps up over 0.5 s and holds maximal drive 3 s of each block
//!    (ours: the maximal effort an MVC protocol asks, not 10 s of it). `MVT` is the peak torque.
//! 3. Perceived fatigue `PF_i`.
//! 4. Seven isometric blocks (flexion then extension at 20 % of `MVT_i`, a 1 s ramp and the 2 s
//!    hold, whose raw EMG gives each muscle's median frequency; the antagonist at 10 % of the
//!    agonist's drive, ours) alternating with six tracking blocks (2 s rest, 30 s of tracking
//!    under the session's law, the device running the online chain
//!    [`exo_core::cocontraction::EmgCommandChain`] on the raw EMG).
//! 5. `MVT_f` and `PF_f`.
//!
//! The perceived fatigue on the Borg CR10 scale is `10 V*`, `V*` the highest fatigue the
//! participant has felt in the session so far (the mean of the two muscles' eq 8 `V`, sampled
//! every 100 ms: 0 rested, 10 at eq 8's exhaustion), plus the participant's own offset and a
//! report noise of 0.3, rounded to half points within [0, 10] (ours: the study gives no mapping;
//! CR10 is built to be about proportional to the intensity of the sensation, Borg 1998, ref. 25;
//! the peak, because the study's rating is of the session's "overall perceived fatigue", given
//! after the final MVT blocks, whose rests would otherwise leave only the last effort in it).
//!
//! Strength varies from day to day: each session scales the participant's maximum torques by a
//! normal factor of standard deviation 5 % (ours; the order of the day-to-day variation of
//! maximal voluntary torque), which moves `MVT_i` and with it the perturbation's amplitude and
//! the isometric targets.
//!
//! Each block's measures are the study's, computed offline on the recorded signals as the study
//! computed them (`exo_core::signal::stiffness`): the task error of Sec. 2.4, the metabolic cost
//! of Sec. 2.5 on the normalised 100 Hz envelopes, the median frequency of Sec. 2.7.

use exo_core::cocontraction::{CoContraction, EmgCommandChain, PAPER_THRESHOLD, StiffnessLaw};
use exo_core::signal::stiffness::{envelope_100hz, median_frequency_of, metabolic_cost, task_error};

use crate::rng::Rng;

use super::emg::WristEmg;
use super::participant::{InternalModel, Learner, Pattern, Target, command};
use super::{Command, DT, PERTURBATION_FRACTION, PERTURBATION_HZ, Participant, Wrist, WristError, force_length};

/// The study's five sessions, in its order of days when the aided ones are not shuffled.
pub const SESSIONS: [StiffnessLaw; 5] = [
    StiffnessLaw::Baseline,
    StiffnessLaw::Proportional,
    StiffnessLaw::Integral { window_s: 1.0 },
    StiffnessLaw::Integral { window_s: 2.0 },
    StiffnessLaw::Control,
];

/// How much of the protocol to run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SessionSettings {
    /// Tracking blocks (the study's 6; isometric blocks are one more).
    pub repetitions: usize,
    /// Length of a tracking block, s (the study's 30).
    pub tracking_s: f64,
    /// The participant's scorings of their internal model per repetition (Nelder-Mead).
    pub evaluations: usize,
    /// The tracking block whose series are kept (1-based), if any.
    pub example_repetition: Option<usize>,
}

impl Default for SessionSettings {
    fn default() -> Self {
        Self { repetitions: 6, tracking_s: 30.0, evaluations: 150, example_repetition: Some(2) }
    }
}

impl SessionSettings {
    fn validate(&self) -> Result<(), WristError> {
        if !(2..=50).contains(&self.repetitions) {
            return Err(WristError::InvalidSetting {
                name: "repetitions",
                value: self.repetitions as f64,
                expected: "in [2, 50] (the median-frequency slope needs at least three isometric blocks)",
            });
        }
        if !(self.tracking_s.is_finite() && (5.0..=600.0).contains(&self.tracking_s)) {
            return Err(WristError::InvalidSetting {
                name: "tracking_s",
                value: self.tracking_s,
                expected: "in [5, 600] s",
            });
        }
        if !(10..=10_000).contains(&self.evaluations) {
            return Err(WristError::InvalidSetting {
                name: "evaluations",
                value: self.evaluations as f64,
                expected: "in [10, 10000]",
            });
        }
        Ok(())
    }
}

/// One tracking block's measures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingBlock {
    /// 1-based.
    pub repetition: usize,
    /// Sec. 2.4's task error, deg.
    pub task_error_deg: f64,
    /// Sec. 2.5's metabolic cost (over the block's 100 Hz samples).
    pub metabolic_cost: f64,
    /// Mean co-contraction of the normalised envelopes.
    pub mean_co_contraction: f64,
    /// Mean perturbation scale the device commanded.
    pub mean_scale: f64,
    /// Eq 8's fatigue (FCR, ECR) at the block's end.
    pub fatigue_end: [f64; 2],
    /// The pattern the participant used.
    pub pattern: Pattern,
}

/// One isometric block's median frequencies, Hz, of (FCR, ECR).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IsometricBlock {
    /// 1-based.
    pub repetition: usize,
    /// In the flexion task.
    pub flexion: [f64; 2],
    /// In the extension task.
    pub extension: [f64; 2],
}

/// A tracking block's series at 100 Hz (Fig. 5).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TrackingSeries {
    /// Time from the block's start, s.
    pub t: Vec<f64>,
    /// Target and wrist angle, deg.
    pub target_deg: Vec<f64>,
    /// See `target_deg`.
    pub wrist_deg: Vec<f64>,
    /// Normalised activations (the study's processed EMG).
    pub m_fcr: Vec<f64>,
    /// See `m_fcr`.
    pub m_ecr: Vec<f64>,
    /// `min(m_fcr, m_ecr)`.
    pub co_contraction: Vec<f64>,
    /// The device's perturbation scale.
    pub scale: Vec<f64>,
    /// The motor's torque, N m.
    pub motor_nm: Vec<f64>,
}

/// One session's results.
#[derive(Debug, Clone, PartialEq)]
pub struct SessionOutcome {
    /// The participant's id.
    pub participant: u32,
    /// The session's law.
    pub law: StiffnessLaw,
    /// Its day, 1-5.
    pub day: u32,
    /// `(MVT_F, MVT_E)` at the start, N m (flexion negative).
    pub mvt_initial: (f64, f64),
    /// At the end.
    pub mvt_final: (f64, f64),
    /// Perceived fatigue at the start and the end, Borg CR10.
    pub pf_initial: f64,
    /// See `pf_initial`.
    pub pf_final: f64,
    /// The tracking blocks.
    pub tracking: Vec<TrackingBlock>,
    /// The isometric blocks.
    pub isometric: Vec<IsometricBlock>,
    /// The example block's series.
    pub example: Option<TrackingSeries>,
}

/// The order of a participant's sessions (Sec. 2.3): Baseline on day 1, the three aided ones
/// shuffled for each participant on days 2-4, Control on day 5.
pub fn session_order(participant: u32, seed: u64) -> [StiffnessLaw; 5] {
    let mut order = SESSIONS;
    let mut r = Rng::stream(seed, 0x5e55_0000 + u64::from(participant));
    for i in (1..3).rev() {
        let j = (r.next_u64() % (i as u64 + 1)) as usize;
        order.swap(1 + i, 1 + j);
    }
    order
}

/// Day-to-day variation of strength, a standard deviation relative to the participant's.
pub const DAY_STRENGTH_SD: f64 = 0.05;

/// The wrist and its two EMG channels, stepped together.
struct Rig {
    wrist: Wrist,
    emg: [WristEmg; 2],
    /// The highest mean fatigue of the two muscles so far, sampled every 100 ms.
    peak_fatigue: f64,
    steps: u64,
}

impl Rig {
    fn step(&mut self, c: &Command, motor: f64, isometric: bool) -> Result<([f64; 2], f64), WristError> {
        let torques = self.wrist.step(c, motor, isometric);
        let v = self.wrist.fatigue();
        self.steps += 1;
        if self.steps.is_multiple_of(100) {
            self.peak_fatigue = self.peak_fatigue.max(0.5 * (v[0] + v[1]));
        }
        let a = self.wrist.activation;
        let raw = [self.emg[0].sample(a[0], v[0])?, self.emg[1].sample(a[1], v[1])?];
        Ok((raw, torques.extensor - torques.flexor))
    }

    /// `seconds` of isometric drive `drive(t)` against a bar at `theta`: the raw EMG and the
    /// net torques.
    fn hold(&mut self, theta: f64, seconds: f64, drive: impl Fn(f64) -> [f64; 2]) -> Result<Recording, WristError> {
        let n = (seconds / DT).round() as usize;
        let mut rec = Recording::with_capacity(n);
        self.wrist.place(theta, self.wrist.activation);
        for k in 0..n {
            let u = drive(k as f64 * DT);
            let c = Command { flexor: u[0], extensor: u[1], theta, omega: 0.0 };
            let (raw, torque) = self.step(&c, 0.0, true)?;
            rec.push(raw, torque);
        }
        Ok(rec)
    }
}

struct Recording {
    raw: [Vec<f64>; 2],
    torque: Vec<f64>,
}

impl Recording {
    fn with_capacity(n: usize) -> Self {
        Self { raw: [Vec::with_capacity(n), Vec::with_capacity(n)], torque: Vec::with_capacity(n) }
    }

    fn push(&mut self, raw: [f64; 2], torque: f64) {
        self.raw[0].push(raw[0]);
        self.raw[1].push(raw[1]);
        self.torque.push(torque);
    }
}

/// The mean of `env` without its first `head` and its last `tail` values.
fn trimmed_mean(env: &[f64], head: usize, tail: usize) -> f64 {
    let inner = &env[head..env.len() - tail];
    inner.iter().sum::<f64>() / inner.len().max(1) as f64
}

/// The mean of a recording's 100 Hz envelope away from its first and last 0.5 s.
fn envelope_level(raw: &[f64]) -> Result<f64, WristError> {
    let env = envelope_100hz(raw, 1.0 / DT)?;
    let trim = 50.min(env.len() / 4);
    Ok(trimmed_mean(&env, trim, trim))
}

/// The mean of a recording's envelope through the device's online chain, after its first 0.5 s
/// (the causal chain settles at the start only).
fn online_level(raw: &[f64]) -> Result<f64, WristError> {
    let mut chain = exo_core::signal::stiffness::OnlineStudyEnvelope::new(1.0 / DT)?;
    let mut env = Vec::with_capacity(raw.len() / 10);
    for x in raw {
        if let Some(e) = chain.step(*x)? {
            env.push(e);
        }
    }
    Ok(trimmed_mean(&env, 50.min(env.len() / 2), 0))
}

/// Runs one session of `participant` under `law` on `day`.
pub fn run_session(
    participant: &Participant,
    law: StiffnessLaw,
    day: u32,
    settings: &SessionSettings,
    seed: u64,
) -> Result<SessionOutcome, WristError> {
    settings.validate()?;
    participant.validate()?;
    let stream = seed ^ (u64::from(participant.id) << 32) ^ u64::from(day);
    let mut today = participant.clone();
    let strength = (1.0 + DAY_STRENGTH_SD * Rng::stream(stream, 5).normal()).clamp(0.8, 1.2);
    today.max_flexion_nm *= strength;
    today.max_extension_nm *= strength;
    let p = &today;
    let mut rig = Rig {
        wrist: Wrist::new(p, Rng::stream(stream, 1).next_u64())?,
        emg: [
            WristEmg::new(p.emg_gain_uv[0], p.emg_noise_uv, p.emg_band_hz, Rng::stream(stream, 2).next_u64())?,
            WristEmg::new(p.emg_gain_uv[1], p.emg_noise_uv, p.emg_band_hz, Rng::stream(stream, 3).next_u64())?,
        ],
        peak_fatigue: 0.0,
        steps: 0,
    };
    let mut borg_rng = Rng::stream(stream, 4);
    let (bar_f, bar_e) = (-p.range_flexion_rad, p.range_extension_rad);

    // 1. Normalisation.
    let rest = rig.hold(0.0, 4.0, |_| [0.0, 0.0])?;
    let a = p.max_co_contraction;
    let g_min = p.max_flexion_nm.min(p.max_extension_nm);
    let mvcc_drive = [a * g_min / p.max_flexion_nm, a * g_min / p.max_extension_nm];
    let mvcc = rig.hold(0.0, 4.0, move |_| mvcc_drive)?;
    let (rest_f, rest_e) = (envelope_level(&rest.raw[0])?, envelope_level(&rest.raw[1])?);
    let (mvcc_f, mvcc_e) = (envelope_level(&mvcc.raw[0])?, envelope_level(&mvcc.raw[1])?);
    let pair = CoContraction::new(
        online_level(&rest.raw[0])?,
        online_level(&mvcc.raw[0])?,
        online_level(&rest.raw[1])?,
        online_level(&mvcc.raw[1])?,
    )?;
    let rest_of = |_| [0.0, 0.0];

    // 2-3. MVT_i, PF_i.
    let mvt_initial = mvt_block(&mut rig, bar_f, bar_e)?;
    let pf_initial = borg(rig.peak_fatigue, p, &mut borg_rng);

    // 4. Isometric and tracking blocks.
    let amplitude = PERTURBATION_FRACTION * 0.5 * (mvt_initial.0.abs() + mvt_initial.1.abs());
    let target = Target::of(p);
    let mut learner = Learner::default();
    let mut optimum = Pattern::NONE;
    let mut tracking = Vec::with_capacity(settings.repetitions);
    let mut isometric = Vec::with_capacity(settings.repetitions + 1);
    let mut example = None;
    for block in 1..=settings.repetitions + 1 {
        isometric.push(isometric_block(&mut rig, block, mvt_initial, bar_f, bar_e)?);
        if block > settings.repetitions {
            break;
        }
        rig.hold(0.0, 2.0, rest_of)?;
        let model = InternalModel::new(&rig.wrist, law, amplitude, mvcc_drive)?;
        optimum = model.optimise(optimum, settings.evaluations)?.0;
        learner.learn(&optimum);
        let keep = settings.example_repetition == Some(block);
        let (measures, series) = tracking_block(
            &mut rig,
            law,
            &pair,
            (rest_f, mvcc_f, rest_e, mvcc_e),
            &target,
            &learner.pattern,
            amplitude,
            settings.tracking_s,
            keep,
        )?;
        tracking.push(TrackingBlock { repetition: block, pattern: learner.pattern, ..measures });
        if keep {
            example = Some(series);
        }
    }

    // 5. MVT_f, PF_f.
    let mvt_final = mvt_block(&mut rig, bar_f, bar_e)?;
    let pf_final = borg(rig.peak_fatigue, p, &mut borg_rng);
    Ok(SessionOutcome {
        participant: p.id,
        law,
        day,
        mvt_initial,
        mvt_final,
        pf_initial,
        pf_final,
        tracking,
        isometric,
        example,
    })
}

/// Two flexion and two extension MVT blocks: the peak torques `(MVT_F, MVT_E)`.
fn mvt_block(rig: &mut Rig, bar_f: f64, bar_e: f64) -> Result<(f64, f64), WristError> {
    let effort = |t: f64| {
        if t < 0.5 {
            t / 0.5
        } else if t < 3.5 {
            1.0
        } else {
            0.0
        }
    };
    let (mut flexion, mut extension) = (0.0_f64, 0.0_f64);
    for _ in 0..2 {
        let f = rig.hold(bar_f, 10.0, |t| [effort(t), 0.0])?;
        flexion = f.torque.iter().copied().fold(flexion, f64::min);
        rig.hold(0.0, 5.0, |_| [0.0, 0.0])?;
        let e = rig.hold(bar_e, 10.0, |t| [0.0, effort(t)])?;
        extension = e.torque.iter().copied().fold(extension, f64::max);
        rig.hold(0.0, 5.0, |_| [0.0, 0.0])?;
    }
    Ok((flexion, extension))
}

/// An isometric block: flexion then extension at 20 % of `MVT_i`, median frequencies of the
/// 2 s holds.
fn isometric_block(
    rig: &mut Rig,
    repetition: usize,
    mvt: (f64, f64),
    bar_f: f64,
    bar_e: f64,
) -> Result<IsometricBlock, WristError> {
    let mut out = IsometricBlock { repetition, flexion: [0.0; 2], extension: [0.0; 2] };
    for (flexing, bar, goal) in [(true, bar_f, 0.2 * mvt.0.abs()), (false, bar_e, 0.2 * mvt.1.abs())] {
        let p = rig.wrist.participant();
        let s = rig.wrist.capacity();
        // The participant holds the torque in view: the drive for it at their present capacity.
        let drive = if flexing {
            goal / (p.max_flexion_nm * s[0] * force_length(bar))
        } else {
            goal / (p.max_extension_nm * s[1] * force_length(bar))
        }
        .min(1.0);
        let u = move |t: f64| {
            let agonist = drive * (t / 1.0).min(1.0);
            if flexing { [agonist, 0.1 * agonist] } else { [0.1 * agonist, agonist] }
        };
        let rec = rig.hold(bar, 3.0, u)?;
        let hold = 1000..rec.raw[0].len();
        let mdf = [
            median_frequency_of(&rec.raw[0][hold.clone()], 1.0 / DT)?,
            median_frequency_of(&rec.raw[1][hold], 1.0 / DT)?,
        ];
        if flexing {
            out.flexion = mdf;
        } else {
            out.extension = mdf;
        }
        rig.hold(0.0, 2.0, |_| [0.0, 0.0])?;
    }
    Ok(out)
}

/// A tracking block under `law`, the participant using `pattern`.
#[allow(clippy::too_many_arguments)]
fn tracking_block(
    rig: &mut Rig,
    law: StiffnessLaw,
    pair: &CoContraction,
    levels: (f64, f64, f64, f64),
    target: &Target,
    pattern: &Pattern,
    amplitude: f64,
    seconds: f64,
    keep: bool,
) -> Result<(TrackingBlock, TrackingSeries), WristError> {
    let mut chain = EmgCommandChain::new(1.0 / DT, *pair, law, PAPER_THRESHOLD)?;
    let n = (seconds / DT).round() as usize;
    let mut raw = [Vec::with_capacity(n), Vec::with_capacity(n)];
    let (mut wrist_deg, mut target_deg, mut scales, mut motors) = (
        Vec::with_capacity(n / 10),
        Vec::with_capacity(n / 10),
        Vec::with_capacity(n / 10),
        Vec::with_capacity(n / 10),
    );
    rig.wrist.place(0.0, rig.wrist.activation);
    let mut scale = chain.last().scale;
    let w = 2.0 * core::f64::consts::PI * PERTURBATION_HZ;
    for k in 0..n {
        let t = k as f64 * DT;
        let c = command(&rig.wrist, target, pattern, t);
        let motor = amplitude * scale * (w * t).sin();
        if k % 10 == 0 {
            wrist_deg.push(rig.wrist.theta.to_degrees());
            target_deg.push(c.theta.to_degrees());
            scales.push(scale);
            motors.push(motor);
        }
        let (sample, _) = rig.step(&c, motor, false)?;
        raw[0].push(sample[0]);
        raw[1].push(sample[1]);
        if let Some(cmd) = chain.step(sample[0], sample[1]) {
            scale = cmd.scale;
        }
    }
    let (rest_f, mvcc_f, rest_e, mvcc_e) = levels;
    let m_fcr: Vec<f64> = envelope_100hz(&raw[0], 1.0 / DT)?.iter().map(|v| (v - rest_f) / (mvcc_f - rest_f)).collect();
    let m_ecr: Vec<f64> = envelope_100hz(&raw[1], 1.0 / DT)?.iter().map(|v| (v - rest_e) / (mvcc_e - rest_e)).collect();
    let co: Vec<f64> = m_fcr.iter().zip(&m_ecr).map(|(f, e)| f.min(*e)).collect();
    let len = m_fcr.len().min(wrist_deg.len());
    let measures = TrackingBlock {
        repetition: 0,
        task_error_deg: task_error(&wrist_deg[..len], &target_deg[..len])?,
        metabolic_cost: metabolic_cost(&m_ecr[..len], &m_fcr[..len])?,
        mean_co_contraction: co.iter().sum::<f64>() / co.len().max(1) as f64,
        mean_scale: scales.iter().sum::<f64>() / scales.len().max(1) as f64,
        fatigue_end: rig.wrist.fatigue(),
        pattern: *pattern,
    };
    let series = if keep {
        TrackingSeries {
            t: (0..len).map(|i| i as f64 * 0.01).collect(),
            target_deg: target_deg[..len].to_vec(),
            wrist_deg: wrist_deg[..len].to_vec(),
            m_fcr: m_fcr[..len].to_vec(),
            m_ecr: m_ecr[..len].to_vec(),
            co_contraction: co[..len].to_vec(),
            scale: scales[..len].to_vec(),
            motor_nm: motors[..len].to_vec(),
        }
    } else {
        TrackingSeries::default()
    };
    Ok((measures, series))
}

/// Perceived fatigue now, Borg CR10 (see the module's docs).
fn borg(peak_fatigue: f64, p: &Participant, rng: &mut Rng) -> f64 {
    let rating = 10.0 * peak_fatigue + p.borg_bias + 0.3 * rng.normal();
    ((rating * 2.0).round() / 2.0).clamp(0.0, 10.0)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn the_order_keeps_baseline_first_and_control_last_and_shuffles_the_aided_sessions() {
        let mut seen = std::collections::HashSet::new();
        for id in 1..=30 {
            let o = session_order(id, 5);
            assert_eq!((o[0], o[4]), (StiffnessLaw::Baseline, StiffnessLaw::Control));
            let mut aided: Vec<&str> = o[1..4].iter().map(|l| l.name()).collect();
            seen.insert(aided.join(","));
            aided.sort_unstable();
            assert_eq!(aided, ["Integral 1s", "Integral 2s", "Proportional"]);
        }
        assert!(seen.len() >= 4, "{seen:?}");
    }

    #[test]
    fn a_short_session_runs_the_protocol_and_refuses_bad_settings() {
        let p = crate::wrist::participant(2, 1);
        let settings =
            SessionSettings { repetitions: 2, tracking_s: 10.0, evaluations: 20, example_repetition: Some(2) };
        let baseline = run_session(&p, StiffnessLaw::Baseline, 1, &settings, 9).unwrap();
        let control = run_session(&p, StiffnessLaw::Control, 5, &settings, 9).unwrap();
        for o in [&baseline, &control] {
            assert_eq!((o.tracking.len(), o.isometric.len()), (2, 3));
            // The study's sign: flexion torque negative, extension positive.
            assert!(o.mvt_initial.0 < 0.0 && o.mvt_initial.1 > 0.0, "{:?}", o.mvt_initial);
            let e = o.example.as_ref().unwrap();
            assert_eq!(e.t.len(), 1000, "10 s at 100 Hz");
            assert!(o.isometric.iter().all(|b| (40.0..200.0).contains(&b.flexion[0])));
            assert!((0.0..=10.0).contains(&o.pf_final));
        }
        // Against the perturbation the participant co-contracts; without it they do not.
        let co = |o: &SessionOutcome| o.tracking[1].mean_co_contraction;
        assert!(co(&baseline) > co(&control) + 0.02, "{} vs {}", co(&baseline), co(&control));
        assert_eq!(control.tracking[1].mean_scale, 0.0);
        assert_eq!(baseline.tracking[1].mean_scale, 1.0);
        // One seed, one session, bit for bit.
        assert_eq!(run_session(&p, StiffnessLaw::Control, 5, &settings, 9).unwrap(), control);
        for bad in [
            SessionSettings { repetitions: 1, ..settings },
            SessionSettings { tracking_s: f64::NAN, ..settings },
            SessionSettings { evaluations: 0, ..settings },
        ] {
            assert!(matches!(
                run_session(&p, StiffnessLaw::Baseline, 1, &bad, 9),
                Err(WristError::InvalidSetting { .. })
            ));
        }
        let mut weak = p.clone();
        weak.max_extension_nm = -1.0;
        assert!(run_session(&weak, StiffnessLaw::Baseline, 1, &settings, 9).is_err());
    }
}
