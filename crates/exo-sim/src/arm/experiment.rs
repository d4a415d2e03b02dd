//! One trial of Ali & Tokhi's experiment (`upper-limb-extended-fuzzy.md`, Sec. 3): the arm of
//! [`super::ArmSim`] follows the Fig. 11 shoulder flexion under one condition of Table 9 with
//! one exoskeleton law on the flexion joint, and the paper's measures of it:
//!
//! - RMSE, eq 8: `sqrt(mean((theta - theta_d)^2))` over the whole trial;
//! - MAE, eq 9: the paper's *maximum* absolute error, `max(|theta - theta_d|)` (its text names it
//!   "Maximum Absolute Error"; the equation is mislabelled MAT). The mean absolute error is kept
//!   beside it ([`Trial::mean_abs_error_deg`]), not a measure of the paper;
//! - MAT, eq 10 as the text uses it ("the torque required to maintain the shoulder joint at the
//!   static position"): the largest |torque| of the human's shoulder and of the exoskeleton
//!   during the static hold (the trajectory's last, still part).
//!
//! The exoskeleton's law sees the flexion error, its rate (a backward difference, as the
//! human's) and the flexion angle, and runs in every condition, as in the paper's Table 12
//! (each controller at each condition): its motion and de-weight parts move and carry the
//! exoskeleton beside the arm. Condition 3 adds Table 9's assistive torque, the share of the
//! human's command that the weakened human no longer gives: `(1 - s) / s` times the human's
//! torque, `s` the human's strength (0.7: the remaining 30 %). [`ExoLaw::None`] is the arm with
//! no exoskeleton torque at all.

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
    /// Human shoulder flexion torque, N m.
    pub human_torque: Vec<f64>,
    /// Exoskeleton torque, N m.
    pub exo_torque: Vec<f64>,
    /// Eq 8 over the trial, deg.
    pub rmse_deg: f64,
    /// Eq 9 over the trial: the largest |theta - theta_d|, deg.
    pub mae_deg: f64,
    /// The mean |theta - theta_d| over the trial, deg (not one of the paper's measures).
    pub mean_abs_error_deg: f64,
    /// Largest |human shoulder torque| during the static hold, N m.
    pub hold_human_torque: f64,
    /// Largest |exoskeleton torque| during the static hold, N m.
    pub hold_exo_torque: f64,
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
    let mut sim = ArmSim::new(settings)?;
    let mut pid = match law {
        ExoLaw::Pid(g) => Some(Pid::new(g)?),
        _ => None,
    };
    let mut fuzzy = match law {
        ExoLaw::ExtendedFuzzy(g) => Some(ExtendedFuzzy::new(g)?),
        _ => None,
    };
    let steps = (duration / DT).round() as usize;
    let decimate = decimate.max(1);
    let mut trial = Trial::default();
    let (mut sum_sq, mut sum_abs) = (0.0, 0.0);
    let mut previous_error: Option<f64> = None;
    let mut exo = [0.0; 4];
    for k in 0..steps {
        let state = *sim.step(exo);
        if let StepStatus::Halted(cause) = state.status {
            return Err(ArmError::InvalidSetting {
                name: "arm simulation",
                value: state.time,
                expected: if matches!(cause, super::HaltCause::Human) {
                    "a human law that runs"
                } else {
                    "dynamics that stay finite"
                },
            });
        }
        let error = state.flexion_error();
        let rate = previous_error.map_or(0.0, |p| (error - p) / DT);
        previous_error = Some(error);
        let input = ControlInput { error, error_rate: rate, angle: state.q[FLEXION] };
        // The exoskeleton's torque for the next step: its law, plus the assistive torque of
        // condition 3, within the joint's range.
        let law_torque = match (&mut pid, &mut fuzzy) {
            (Some(p), _) => p.step(&input, DT)?,
            (_, Some(f)) => f.step(&input, DT)?,
            _ => 0.0,
        };
        let assist = match (condition, law) {
            (_, ExoLaw::None) => 0.0,
            (Condition::WeakenedAssisted, _) => {
                let s = condition.human_strength();
                state.human_torque[FLEXION] * (1.0 - s) / s
            }
            _ => 0.0,
        };
        exo[FLEXION] = super::TABLE_8[FLEXION].clamp(law_torque + assist);
        let deg = error.to_degrees();
        sum_sq += deg * deg;
        sum_abs += deg.abs();
        trial.mae_deg = trial.mae_deg.max(deg.abs());
        if state.time >= hold_from {
            trial.hold_human_torque = trial.hold_human_torque.max(state.human_torque[FLEXION].abs());
            trial.hold_exo_torque = trial.hold_exo_torque.max(state.exo_torque[FLEXION].abs());
        }
        if k % decimate == 0 {
            trial.time.push(state.time);
            trial.desired_deg.push(state.q_desired[FLEXION].to_degrees());
            trial.flexion_deg.push(state.q[FLEXION].to_degrees());
            trial.human_torque.push(state.human_torque[FLEXION]);
            trial.exo_torque.push(state.exo_torque[FLEXION]);
        }
    }
    let n = steps.max(1) as f64;
    trial.rmse_deg = (sum_sq / n).sqrt();
    trial.mean_abs_error_deg = sum_abs / n;
    Ok(trial)
}
