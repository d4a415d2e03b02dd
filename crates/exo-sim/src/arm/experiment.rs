//! One trial of Ali & Tokhi's experiment (`upper-limb-extended-fuzzy.md`, Sec. 3): the arm of
//! [`super::ArmSim`] follows the Fig. 11 shoulder flexion under one condition of Table 9 with
//! one exoskeleton law on the flexion joint, and the paper's measures of it:
//!
//! - RMSE, eq 8: `sqrt(mean((theta - theta_d)^2))` over the whole trial;
//! - MAE, eq 9: the paper's *maximum* absolute error, `max(|theta - theta_d|)` (its text names it
//!   "Maximum Absolute Error"; the equation is mislabelled MAT). The mean absolute error is kept
//!   beside it ([`Trial::mean_abs_error_deg`]), not a measure of the paper;
//! - MAT, eq 10 as the text uses it ("the torque required to maintain the shoulder joint at the
//!   static position"): the largest |torque| of the shoulder and of the exoskeleton's assistive
//!   block during the static hold (the trajectory's last, still part).
//!
//! The signal flow is Sec. 2.5's (Figs. 7 and 9): the exoskeleton's law sees the flexion error,
//! its rate (a backward difference, as the human's) and the flexion angle, each output saturated
//! to the human's capacity (Table 8); its command "is added to the control signal generated from
//! human, and is sent to human", and "the force drop is assumed to be human strength": the
//! shoulder gives `s (u_h + u_x)`, `u_h` the human's fuzzy PD command, `u_x` the law's, `s` the
//! strength. "The assistive torque block" is the exoskeleton's own torque, `a_2 (u_h + u_x)`,
//! `a_2` the share Table 9 gives it (30 % in condition 3, none in 1 and 2). So the law runs in
//! every condition (Table 12 has each law at each), and the torques reported, as the paper's
//! Table 13 has them, are the shoulder's `s (u_h + u_x)` ("human") and the assistive block's
//! ("exoskeleton"). [`ExoLaw::None`] is the human alone (`u_x = 0`). The assistive block uses the
//! human's command of the step before (1 ms earlier), the one the simulation has applied.
//!
//! Beyond the paper (its stated future work), [`run_fatigue_trial`] runs a fourth condition: a
//! human whose strength falls with fatigue (eq 8 of the MFAC paper on the shoulder's
//! activation, [`FatigueCondition`]) over repeated raise-hold-lower-rest cycles, the
//! exoskeleton assisting the deficit as it grows.

use super::control::{ControlInput, ExtendedFuzzy, ExtendedFuzzyGains, Pid, PidGains};
use super::{ArmError, ArmSettings, ArmSim, Condition, DT, FLEXION, StepStatus};

/// The exoskeleton's law on the shoulder flexion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ExoLaw {
    /// No exoskeleton torque.
    None,
    /// The PID baseline.
    Pid(PidGains),
    /// The extended fuzzy controller.
    ExtendedFuzzy(ExtendedFuzzyGains),
}

impl ExoLaw {
    /// Its name in tables.
    pub fn name(&self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Pid(_) => "PID",
            Self::ExtendedFuzzy(_) => "extended fuzzy",
        }
    }
}

/// One trial's time series (every `decimate`-th step) and measures.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trial {
    /// Time, s.
    pub time: Vec<f64>,
    /// Desired flexion, deg.
    pub desired_deg: Vec<f64>,
    /// Flexion, deg.
    pub flexion_deg: Vec<f64>,
    /// The shoulder's flexion torque `s (u_h + u_x)` (the paper's "human" torque, the law's
    /// command in it), N m.
    pub human_torque: Vec<f64>,
    /// The exoskeleton's assistive block `a_2 (u_h + u_x)`, N m.
    pub exo_torque: Vec<f64>,
    /// Eq 8 over the trial, deg.
    pub rmse_deg: f64,
    /// Eq 9 over the trial: the largest |theta - theta_d|, deg.
    pub mae_deg: f64,
    /// The mean |theta - theta_d| over the trial, deg (not one of the paper's measures).
    pub mean_abs_error_deg: f64,
    /// Largest |shoulder torque| during the static hold, N m.
    pub hold_human_torque: f64,
    /// Largest |assistive torque| during the static hold, N m.
    pub hold_exo_torque: f64,
}

/// The exoskeleton's side of one trial: its law and Sec. 2.5's signal flow around it.
struct Drive {
    pid: Option<Pid>,
    fuzzy: Option<ExtendedFuzzy>,
    previous_error: Option<f64>,
}

/// One step's torques besides the human's own, N m: the law's command through the strength
/// (the paper counts it as the shoulder's) and the assistive block (the exoskeleton's).
#[derive(Clone, Copy, Default)]
struct DriveTorques {
    through_shoulder: f64,
    assistive: f64,
}

impl DriveTorques {
    /// What the simulation adds to the human's torque.
    fn applied(self) -> f64 {
        self.through_shoulder + self.assistive
    }
}

impl Drive {
    fn new(law: ExoLaw) -> Result<Self, ArmError> {
        let pid = match law {
            ExoLaw::Pid(g) => Some(Pid::new(g)?),
            _ => None,
        };
        let fuzzy = match law {
            ExoLaw::ExtendedFuzzy(g) => Some(ExtendedFuzzy::new(g)?),
            _ => None,
        };
        Ok(Self { pid, fuzzy, previous_error: None })
    }

    /// The torques for the next step after `state`, with the strength `s` (> 0) the human's torque
    /// in `state` was given with, and the assistive share `a_2`.
    fn step(&mut self, state: &super::ArmState, s: f64, a_2: f64) -> Result<DriveTorques, ArmError> {
        let error = state.flexion_error();
        let rate = self.previous_error.map_or(0.0, |p| (error - p) / DT);
        self.previous_error = Some(error);
        let input = ControlInput { error, error_rate: rate, angle: state.q[FLEXION] };
        let u_x = match (&mut self.pid, &mut self.fuzzy) {
            (Some(p), _) => p.step(&input, DT)?,
            (_, Some(f)) => f.step(&input, DT)?,
            _ => 0.0,
        };
        let u_h = state.human_torque[FLEXION] / s;
        let assistive = super::TABLE_8[FLEXION].clamp(a_2 * (u_h + u_x));
        Ok(DriveTorques { through_shoulder: s * u_x, assistive })
    }
}

fn halted(state: &super::ArmState) -> Result<(), ArmError> {
    match state.status {
        StepStatus::Halted(cause) => Err(ArmError::InvalidSetting {
            name: "arm simulation",
            value: state.time,
            expected: if matches!(cause, super::HaltCause::Human) {
                "a human law that runs"
            } else {
                "dynamics that stay finite"
            },
        }),
        _ => Ok(()),
    }
}

/// Runs `law` on `condition` for `duration` s (at most the trajectory's), keeping every
/// `decimate`-th sample. The hold is the part after `hold_from` s.
pub fn run_trial(
    condition: Condition,
    law: ExoLaw,
    settings: ArmSettings,
    duration: f64,
    hold_from: f64,
    decimate: usize,
) -> Result<Trial, ArmError> {
    if !(duration.is_finite() && duration > 0.0 && duration <= 3600.0) {
        return Err(ArmError::InvalidSetting { name: "duration", value: duration, expected: "in (0, 3600] s" });
    }
    let settings = ArmSettings { human: super::HumanSettings::for_condition(condition), ..settings };
    let (s, a_2) = (condition.human_strength(), condition.exo_share());
    let mut sim = ArmSim::new(settings)?;
    let mut drive = Drive::new(law)?;
    let steps = (duration / DT).round() as usize;
    let decimate = decimate.max(1);
    let mut trial = Trial::default();
    let (mut sum_sq, mut sum_abs) = (0.0, 0.0);
    let mut extra = DriveTorques::default();
    for k in 0..steps {
        let mut exo = [0.0; 4];
        exo[FLEXION] = extra.applied();
        let state = *sim.step(exo);
        halted(&state)?;
        // What acted over the step just taken, in the paper's split.
        let (shoulder, assistive) = (state.human_torque[FLEXION] + extra.through_shoulder, extra.assistive);
        extra = drive.step(&state, s, a_2)?;
        let deg = state.flexion_error().to_degrees();
        sum_sq += deg * deg;
        sum_abs += deg.abs();
        trial.mae_deg = trial.mae_deg.max(deg.abs());
        if state.time >= hold_from {
            trial.hold_human_torque = trial.hold_human_torque.max(shoulder.abs());
            trial.hold_exo_torque = trial.hold_exo_torque.max(assistive.abs());
        }
        if k % decimate == 0 {
            trial.time.push(state.time);
            trial.desired_deg.push(state.q_desired[FLEXION].to_degrees());
            trial.flexion_deg.push(state.q[FLEXION].to_degrees());
            trial.human_torque.push(shoulder);
            trial.exo_torque.push(assistive);
        }
    }
    let n = steps.max(1) as f64;
    trial.rmse_deg = (sum_sq / n).sqrt();
    trial.mean_abs_error_deg = sum_abs / n;
    Ok(trial)
}

/// The shoulder flexors' `C_F` of eq 8 (MFAC paper), s: eq 10 on the endurance the
/// shoulder's power model of Frey-Law & Avin (Ergonomics 53, 2010) gives at the arm's holding
/// activation, `ET = 14.86 s * f^-1.83` at `f` = 12.5 / 115 (the hold's torque over Table 8's
/// flexion capacity) = 0.109, about 860 s: `C_F = f ET / -ln(1 - 0.993)` = 18.9 s.
pub const SHOULDER_C_F_S: f64 = 18.9;

/// The activation threshold `M_th` of eq 8 for the shoulder: the knee model's 0.08
/// (`exo_sim::Physiology`); we have no source for the shoulder's.
pub const SHOULDER_M_TH: f64 = 0.08;

/// Strength lost at `V = 1`: the fully fatigued human is Table 9's weakened one (70 %).
pub const FATIGUE_STRENGTH_LOSS: f64 = 0.3;

/// The fatigue condition, beyond the paper (its stated future work): the human starts at full
/// strength and loses it with fatigue, `s = 1 - loss * V`, `V` from eq 8 of the MFAC paper
/// driven by the shoulder's activation `|tau_shoulder| / (s * capacity)` (capacity: Table 8's,
/// by the torque's direction; a weakened muscle needs a larger share of what is left for the
/// same torque). The exoskeleton may assist the deficit as it grows: its assistive block's share
/// is `a_2 = 1 - s` (condition 3's 30 % when `s` is 0.7), so strength and assistance add up to
/// the command again; `s` comes from its own run of the same eq 8 on the shoulder's torque, so
/// here it is exact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FatigueCondition {
    /// Eq 8's parameters for the shoulder flexors.
    pub params: exo_core::fatigue::FatigueParams,
    /// Strength lost at `V = 1`, in [0, 1).
    pub strength_loss: f64,
}

impl FatigueCondition {
    /// [`SHOULDER_C_F_S`], the paper's `R`, [`SHOULDER_M_TH`], [`FATIGUE_STRENGTH_LOSS`].
    pub fn shoulder() -> Result<Self, ArmError> {
        let params =
            exo_core::fatigue::FatigueParams::with_default_recovery(SHOULDER_C_F_S, SHOULDER_M_TH).map_err(|_| {
                ArmError::InvalidSetting { name: "shoulder C_F", value: SHOULDER_C_F_S, expected: "eq 8's" }
            })?;
        Ok(Self { params, strength_loss: FATIGUE_STRENGTH_LOSS })
    }
}

/// One cycle's measures in the fatigue condition.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FatigueCycle {
    /// Eq 8 over the cycle, deg.
    pub rmse_deg: f64,
    /// Eq 9 over the cycle, deg.
    pub mae_deg: f64,
    /// Largest |human torque| of the cycle's hold, N m.
    pub hold_human_torque: f64,
    /// Largest |exoskeleton torque| of the cycle's hold, N m.
    pub hold_exo_torque: f64,
    /// The fatigue index at the end of the hold.
    pub v_end_of_hold: f64,
    /// The human's strength there.
    pub strength_end_of_hold: f64,
}

/// A fatigue-condition trial: the series (every `decimate`-th step) and the per-cycle measures.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FatigueTrial {
    /// Time, desired and actual flexion, torques, as [`Trial`] (its measures over the whole run).
    pub trial: Trial,
    /// The fatigue index.
    pub fatigue: Vec<f64>,
    /// The human's strength.
    pub strength: Vec<f64>,
    /// Per cycle.
    pub cycles: Vec<FatigueCycle>,
}

/// Runs `law` in the fatigue condition over `settings.trajectory`'s repetitions (raise, hold,
/// lower, rest each), the exoskeleton also assisting the deficit if `assist`, keeping every
/// `decimate`-th sample.
pub fn run_fatigue_trial(
    law: ExoLaw,
    assist: bool,
    settings: ArmSettings,
    fatigue: FatigueCondition,
    decimate: usize,
) -> Result<FatigueTrial, ArmError> {
    let loss = fatigue.strength_loss;
    if !(0.0..1.0).contains(&loss) {
        return Err(ArmError::InvalidSetting { name: "strength_loss", value: loss, expected: "in [0, 1)" });
    }
    let trajectory = settings.trajectory;
    let duration = f64::from(trajectory.repetitions) * trajectory.period();
    if duration > 36_000.0 {
        return Err(ArmError::InvalidSetting {
            name: "fatigue trial length",
            value: duration,
            expected: "at most 10 h",
        });
    }
    let settings = ArmSettings { human: super::HumanSettings::default(), ..settings };
    let mut sim = ArmSim::new(settings)?;
    let mut drive = Drive::new(law)?;
    let mut model = exo_core::fatigue::FatigueModel::new(fatigue.params);
    let capacity = super::TABLE_8[FLEXION];
    let steps = (duration / DT).round() as usize;
    let decimate = decimate.max(1);
    let mut out = FatigueTrial::default();
    let mut cycle = FatigueCycle::default();
    let (mut sum_sq, mut n_cycle) = (0.0, 0_usize);
    let (mut total_sq, mut total_abs) = (0.0, 0.0);
    let period = trajectory.period();
    let steps_per_cycle = ((period / DT).round() as usize).max(1);
    let mut extra = DriveTorques::default();
    let mut strength = 1.0;
    for k in 0..steps {
        sim.set_human_strength(FLEXION, strength)?;
        let mut exo = [0.0; 4];
        exo[FLEXION] = extra.applied();
        let state = *sim.step(exo);
        halted(&state)?;
        let (shoulder, assistive) = (state.human_torque[FLEXION] + extra.through_shoulder, extra.assistive);
        // Eq 8 on the shoulder's activation over the step just taken: its torque over what its
        // strength leaves of its capacity.
        let full = if shoulder >= 0.0 { capacity.upper } else { capacity.lower };
        let activation = (shoulder.abs() / (strength * full)).min(1.0);
        let v = model.step(activation, DT).map_err(|_| ArmError::InvalidSetting {
            name: "shoulder activation",
            value: activation,
            expected: "finite, in [0, 1]",
        })?;
        let given_with = strength;
        strength = 1.0 - loss * v;
        // The deficit's share, 1 - s, so that strength and assistance add up to the command.
        extra = drive.step(&state, given_with, if assist { 1.0 - given_with } else { 0.0 })?;
        let deg = state.flexion_error().to_degrees();
        sum_sq += deg * deg;
        n_cycle += 1;
        total_sq += deg * deg;
        total_abs += deg.abs();
        cycle.mae_deg = cycle.mae_deg.max(deg.abs());
        out.trial.mae_deg = out.trial.mae_deg.max(deg.abs());
        let index = (state.time / period).floor();
        let phase = state.time - index * period;
        if (trajectory.rise_time..trajectory.rise_time + trajectory.hold_time).contains(&phase) {
            cycle.hold_human_torque = cycle.hold_human_torque.max(shoulder.abs());
            cycle.hold_exo_torque = cycle.hold_exo_torque.max(assistive.abs());
            cycle.v_end_of_hold = v;
            cycle.strength_end_of_hold = strength;
        }
        if k % decimate == 0 {
            out.trial.time.push(state.time);
            out.trial.desired_deg.push(state.q_desired[FLEXION].to_degrees());
            out.trial.flexion_deg.push(state.q[FLEXION].to_degrees());
            out.trial.human_torque.push(shoulder);
            out.trial.exo_torque.push(assistive);
            out.fatigue.push(v);
            out.strength.push(strength);
        }
        // The cycle ends with its step at the period's end.
        if k + 1 == steps || (k + 1) % steps_per_cycle == 0 {
            cycle.rmse_deg = (sum_sq / n_cycle.max(1) as f64).sqrt();
            out.cycles.push(cycle);
            cycle = FatigueCycle::default();
            (sum_sq, n_cycle) = (0.0, 0);
        }
    }
    let n = steps.max(1) as f64;
    out.trial.rmse_deg = (total_sq / n).sqrt();
    out.trial.mean_abs_error_deg = total_abs / n;
    out.trial.hold_human_torque = out.cycles.iter().map(|c| c.hold_human_torque).fold(0.0, f64::max);
    out.trial.hold_exo_torque = out.cycles.iter().map(|c| c.hold_exo_torque).fold(0.0, f64::max);
    Ok(out)
}
