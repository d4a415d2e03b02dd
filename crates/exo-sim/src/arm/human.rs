//! The simulated human: a fuzzy-based PD controller per joint (Sec. 2.5 of
//! `upper-limb-extended-fuzzy.md`: "the human is controlled by using fuzzy-based PD control"),
//! saturated at the human torque capacity of Table 8 and scaled by the strength of Table 9.
//!
//! ```text
//! theta_e = q - q_desired                       (the paper's sign: actual minus desired)
//! theta_e_dot = (theta_e - theta_e_prev) / dt   (backward difference; 0 on the first step,
//!                                                as Simulink's Derivative block)
//! u = torque_scale * FIS(error_scale * theta_e, rate_scale * theta_e_dot)   (Table 6 rules)
//! tau_human = strength * clamp(u, -limit_lower, limit_upper)               (Tables 8, 9)
//! ```
//!
//! `FIS` is exo-fuzzy's [`exo_fuzzy::rules::motion`]: the paper's Table 6, five sets on [-1, 1],
//! max-min inference, centroid. Its output spans about [-0.83, 0.83], and near the origin it is
//! close to linear with a slope of about 1.8 per input, so joint `i` behaves like a PD with
//! `K_p ~ 1.8 torque_scale error_scale` and `K_d ~ 1.8 torque_scale rate_scale` for small
//! errors, and saturates smoothly for large ones. The gains ([`FuzzyPdGains::DEFAULT`]) are ours,
//! not the paper's (its Table 10-11 values are not in the text): they give every joint a closed
//! loop of 15 to 100 rad/s with damping ratio about 0.8 on the inertia it moves, and let the
//! flexion joint's full-scale command (0.83 x 150 N m) exceed its Table 8 limit, so that the
//! human's saturation is reachable, as the paper's "saturation is included" implies.
//!
//! Strength multiplies the saturated torque: a 70 % human (Table 9, conditions 2 and 3) gives
//! 70 % of the torque of a full-strength one for the same error, up to 70 % of Table 8's limit.
//! The paper scales only the shoulder flexion-extension ("the experiment is done in one joint
//! movement"; gains `b_1`, `b_2` are none), so [`Condition::human_strength`] applies to `theta_3`
//! and the other joints stay at full strength.

use exo_fuzzy::{Mamdani, rules};

use super::ArmError;

/// A human joint torque capacity, N m: `-lower ..= upper` with both positive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorqueLimits {
    /// Largest torque in the joint's negative direction, N m (positive number).
    pub lower: f64,
    /// Largest torque in the joint's positive direction, N m.
    pub upper: f64,
}

impl TorqueLimits {
    /// Limits `-lower ..= upper`.
    pub const fn new(lower: f64, upper: f64) -> Self {
        Self { lower, upper }
    }

    /// `tau` clamped to `-lower ..= upper`.
    pub fn clamp(&self, tau: f64) -> f64 {
        tau.clamp(-self.lower, self.upper)
    }
}

/// Table 8's human torque limits (Glowinski et al.) in the joint order and sign of
/// [`exo_core::dh`]: positive `theta_1` is adduction (towards `y_0`, medial), positive `theta_3`
/// shoulder flexion, positive `theta_4` elbow flexion.
///
/// - `theta_1`: abduction 134, adduction 94 (Table 8's "134/94").
/// - `theta_2`: Table 8 has no internal-external rotation row; 40 N m each way is our choice.
/// - `theta_3`: flexion 115, extension 110.
/// - `theta_4`: flexion 72.5, extension 42.
pub const TABLE_8: [TorqueLimits; 4] = [
    TorqueLimits::new(134.0, 94.0),
    TorqueLimits::new(40.0, 40.0),
    TorqueLimits::new(110.0, 115.0),
    TorqueLimits::new(42.0, 72.5),
];

/// The strength conditions of Table 9.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Condition {
    /// (1) 100 % human strength, no assistance.
    FullStrength,
    /// (2) 70 % human strength, no assistance.
    Weakened,
    /// (3) 70 % human strength, the exoskeleton providing the remaining 30 %.
    WeakenedAssisted,
}

impl Condition {
    /// All three, in Table 9's order.
    pub const ALL: [Self; 3] = [Self::FullStrength, Self::Weakened, Self::WeakenedAssisted];

    /// The human's shoulder flexion-extension strength, fraction of full.
    pub fn human_strength(self) -> f64 {
        match self {
            Self::FullStrength => 1.0,
            Self::Weakened | Self::WeakenedAssisted => 0.7,
        }
    }

    /// The share the exoskeleton is to provide, fraction of full strength (for its controller;
    /// the simulation applies whatever exoskeleton torque it is given).
    pub fn exo_share(self) -> f64 {
        match self {
            Self::FullStrength | Self::Weakened => 0.0,
            Self::WeakenedAssisted => 0.3,
        }
    }
}

/// Scaling of one joint's fuzzy PD: physical signals into the fuzzy universe [-1, 1] and back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FuzzyPdGains {
    /// Tracking error to the normalised input, 1/rad.
    pub error_scale: f64,
    /// Error rate to the normalised input, s/rad.
    pub rate_scale: f64,
    /// Normalised output to torque, N m.
    pub torque_scale: f64,
}

impl FuzzyPdGains {
    /// Our gains, by joint (see the module doc): full scale at 15 deg of error for the shoulder
    /// abduction and flexion and 10 deg for rotation and elbow.
    pub const DEFAULT: [Self; 4] = [
        Self { error_scale: 3.82, rate_scale: 0.136, torque_scale: 150.0 },
        Self { error_scale: 5.73, rate_scale: 0.083, torque_scale: 10.0 },
        Self { error_scale: 3.82, rate_scale: 0.136, torque_scale: 150.0 },
        Self { error_scale: 5.73, rate_scale: 0.090, torque_scale: 80.0 },
    ];
}

/// Everything the human law depends on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HumanSettings {
    /// Fuzzy PD scaling by joint. Default [`FuzzyPdGains::DEFAULT`].
    pub gains: [FuzzyPdGains; 4],
    /// Torque capacity by joint. Default [`TABLE_8`].
    pub limits: [TorqueLimits; 4],
    /// Strength by joint, fraction of full in [0, 1]. Default all 1.
    pub strength: [f64; 4],
}

impl Default for HumanSettings {
    fn default() -> Self {
        Self { gains: FuzzyPdGains::DEFAULT, limits: TABLE_8, strength: [1.0; 4] }
    }
}

impl HumanSettings {
    /// The defaults with the shoulder flexion strength of `condition`.
    pub fn for_condition(condition: Condition) -> Self {
        let mut s = Self::default();
        s.strength[2] = condition.human_strength();
        s
    }

    fn validate(&self) -> Result<(), ArmError> {
        const GAIN: &str = "finite and positive";
        for (i, g) in self.gains.iter().enumerate() {
            for (name, value) in [
                (GAIN_NAMES[i][0], g.error_scale),
                (GAIN_NAMES[i][1], g.rate_scale),
                (GAIN_NAMES[i][2], g.torque_scale),
                (LIMIT_NAMES[i][0], self.limits[i].lower),
                (LIMIT_NAMES[i][1], self.limits[i].upper),
            ] {
                if !(value.is_finite() && value > 0.0) {
                    return Err(ArmError::InvalidSetting { name, value, expected: GAIN });
                }
            }
            let s = self.strength[i];
            if !(0.0..=1.0).contains(&s) {
                return Err(ArmError::InvalidSetting { name: STRENGTH_NAMES[i], value: s, expected: "in [0, 1]" });
            }
        }
        Ok(())
    }
}

const GAIN_NAMES: [[&str; 3]; 4] = [
    ["human.gains[0].error_scale", "human.gains[0].rate_scale", "human.gains[0].torque_scale"],
    ["human.gains[1].error_scale", "human.gains[1].rate_scale", "human.gains[1].torque_scale"],
    ["human.gains[2].error_scale", "human.gains[2].rate_scale", "human.gains[2].torque_scale"],
    ["human.gains[3].error_scale", "human.gains[3].rate_scale", "human.gains[3].torque_scale"],
];
const LIMIT_NAMES: [[&str; 2]; 4] = [
    ["human.limits[0].lower", "human.limits[0].upper"],
    ["human.limits[1].lower", "human.limits[1].upper"],
    ["human.limits[2].lower", "human.limits[2].upper"],
    ["human.limits[3].lower", "human.limits[3].upper"],
];
const STRENGTH_NAMES: [&str; 4] = ["human.strength[0]", "human.strength[1]", "human.strength[2]", "human.strength[3]"];

/// What the human senses: where the arm is and where it should be, rad.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HumanInput {
    /// Joint angles.
    pub q: [f64; 4],
    /// Desired joint angles.
    pub q_desired: [f64; 4],
}

/// The human's fuzzy PD law. Allocation-free after [`HumanController::new`].
#[derive(Debug, Clone)]
pub struct HumanController {
    settings: HumanSettings,
    fis: Mamdani,
    previous_error: Option<[f64; 4]>,
}

impl HumanController {
    /// Validates `settings` and builds the Table 6 system.
    pub fn new(settings: HumanSettings) -> Result<Self, ArmError> {
        settings.validate()?;
        Ok(Self { settings, fis: rules::motion()?, previous_error: None })
    }

    /// The settings.
    pub fn settings(&self) -> &HumanSettings {
        &self.settings
    }

    /// Sets the strength of `joint` (a fraction of full in [0, 1]), as fatigue changes it
    /// between steps; anything else is refused and the strength kept.
    pub fn set_strength(&mut self, joint: usize, strength: f64) -> Result<(), ArmError> {
        let Some(name) = STRENGTH_NAMES.get(joint) else {
            return Err(ArmError::InvalidSetting { name: "human joint", value: joint as f64, expected: "0..4" });
        };
        if !(0.0..=1.0).contains(&strength) {
            return Err(ArmError::InvalidSetting { name, value: strength, expected: "in [0, 1]" });
        }
        self.settings.strength[joint] = strength;
        Ok(())
    }

    /// Forgets the previous error (the next rate is 0).
    pub fn reset(&mut self) {
        self.previous_error = None;
    }

    /// The human's joint torques for `input` after `dt` s since the previous step, N m. A NaN or
    /// infinite input is [`ArmError::Fuzzy`]; `dt` must be positive and finite.
    pub fn step(&mut self, input: &HumanInput, dt: f64) -> Result<[f64; 4], ArmError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ArmError::InvalidSetting { name: "dt", value: dt, expected: "finite and positive" });
        }
        let mut error = [0.0; 4];
        for (e, (q, qd)) in error.iter_mut().zip(input.q.iter().zip(&input.q_desired)) {
            *e = q - qd;
        }
        let mut tau = [0.0; 4];
        for (i, t) in tau.iter_mut().enumerate() {
            let rate = self.previous_error.map_or(0.0, |p| (error[i] - p[i]) / dt);
            let g = &self.settings.gains[i];
            let u = self.fis.evaluate([g.error_scale * error[i], g.rate_scale * rate])?;
            *t = self.settings.strength[i] * self.settings.limits[i].clamp(g.torque_scale * u.value);
        }
        // Only a step that produced torques moves the rate's reference.
        self.previous_error = Some(error);
        Ok(tau)
    }
}
