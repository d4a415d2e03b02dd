//! The exoskeleton's controllers of Ali & Tokhi (`upper-limb-extended-fuzzy.md`) on one joint:
//!
//! - [`Pid`], the baseline (Sec. 2.4, Fig. 8): `tau = -(kp e + ki int e + kd de/dt)` on the
//!   tracking error `e = theta - theta_d` (the paper's sign: actual minus desired), with
//!   conditional integration as anti-windup (the integral stops growing while the output is
//!   saturated in the direction the error pushes it) and the integral itself bounded so that its
//!   term alone cannot exceed the limit;
//! - [`ExtendedFuzzy`], the proposed controller (Sec. 2.5, Figs. 9-10): the fuzzy-based motion
//!   (`theta_e`, `d theta_e / dt`, Table 6) plus the fuzzy-based de-weight (`theta_e`, the joint
//!   angle `theta_a`, Table 7), both Mamdani systems of [`exo_fuzzy::rules`], their outputs
//!   scaled, summed and saturated to the joint's torque range.
//!
//! The paper gives neither controller's gains (its Tables 10-11 are not in the text we have);
//! the defaults here are chosen from the arm itself and said where they are defined. The
//! de-weight's sign: Table 7 (as reconstructed, the same matrix as Table 6) maps a large
//! positive `theta_a` to NB; the flexed arm is pulled down by gravity (towards negative
//! flexion), so the de-weight's torque gain is negative: NB becomes a lifting torque. That is
//! the one reading of the table under which "de-weight" compensates the weight.
//!
//! Both are real-time laws: `step` allocates nothing, never panics, and returns a torque
//! within the limits for any finite input; a non-finite input or `dt` is an error (the caller
//! commands zero then) and leaves the state as it was.

use exo_fuzzy::{Mamdani, rules};

use super::ArmError;
use super::human::TorqueLimits;

/// What a joint controller sees each step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControlInput {
    /// Tracking error `theta - theta_d`, rad.
    pub error: f64,
    /// Its rate, rad/s.
    pub error_rate: f64,
    /// The joint angle `theta_a`, rad.
    pub angle: f64,
}

impl ControlInput {
    fn check(&self, dt: f64) -> Result<(), ArmError> {
        for (name, value) in
            [("control error", self.error), ("control error rate", self.error_rate), ("control angle", self.angle)]
        {
            if !value.is_finite() {
                return Err(ArmError::InvalidSetting { name, value, expected: "finite" });
            }
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ArmError::InvalidSetting { name: "dt", value: dt, expected: "finite and positive" });
        }
        Ok(())
    }
}

/// Gains of the [`Pid`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidGains {
    /// Proportional gain, N m/rad.
    pub kp: f64,
    /// Integral gain, N m/(rad s).
    pub ki: f64,
    /// Derivative gain, N m s/rad.
    pub kd: f64,
    /// Output range.
    pub limits: TorqueLimits,
}

impl PidGains {
    /// The shoulder flexion baseline: the same small-signal gains as [`ExtendedFuzzyGains::FLEXION`]'s
    /// motion part (20 N m at 10 deg of error, 20 N m at 50 deg/s of error rate), an integral
    /// that removes a steady error in about a second, Table 8's flexion range.
    pub const FLEXION: Self = Self {
        kp: 20.0 / (10.0 * core::f64::consts::PI / 180.0),
        ki: 20.0 / (10.0 * core::f64::consts::PI / 180.0),
        kd: 20.0 / (50.0 * core::f64::consts::PI / 180.0),
        limits: super::human::TABLE_8[super::FLEXION],
    };

    fn validate(&self) -> Result<(), ArmError> {
        for (name, value) in [("pid kp", self.kp), ("pid ki", self.ki), ("pid kd", self.kd)] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ArmError::InvalidSetting { name, value, expected: "finite and >= 0" });
            }
        }
        check_limits(&self.limits)
    }
}

fn check_limits(l: &TorqueLimits) -> Result<(), ArmError> {
    for (name, value) in [("torque limit lower", l.lower), ("torque limit upper", l.upper)] {
        if !(value.is_finite() && value > 0.0) {
            return Err(ArmError::InvalidSetting { name, value, expected: "finite and positive" });
        }
    }
    Ok(())
}

/// PID with anti-windup on one joint: see the [module documentation](self).
#[derive(Debug, Clone)]
pub struct Pid {
    gains: PidGains,
    integral: f64,
}

impl Pid {
    /// A PID at rest; `Err` for a negative or non-finite gain or limit.
    pub fn new(gains: PidGains) -> Result<Self, ArmError> {
        gains.validate()?;
        Ok(Self { gains, integral: 0.0 })
    }

    /// Forgets the integral.
    pub fn reset(&mut self) {
        self.integral = 0.0;
    }

    /// The integral of the error, rad s.
    pub fn integral(&self) -> f64 {
        self.integral
    }

    /// One step of `dt` s: the torque, N m, within the limits.
    pub fn step(&mut self, input: &ControlInput, dt: f64) -> Result<f64, ArmError> {
        input.check(dt)?;
        let g = &self.gains;
        let pd = -(g.kp * input.error + g.kd * input.error_rate);
        let candidate = self.integral + input.error * dt;
        let unclamped = pd - g.ki * candidate;
        let saturated = unclamped > g.limits.upper || unclamped < -g.limits.lower;
        // Conditional integration: while saturated, only a step that unwinds the integral is
        // taken (the error and the integral of opposite signs).
        if !saturated || candidate.abs() < self.integral.abs() {
            self.integral = candidate;
        }
        if g.ki > 0.0 {
            // The integral's term alone stays within the range.
            let bound = g.limits.lower.max(g.limits.upper) / g.ki;
            self.integral = self.integral.clamp(-bound, bound);
        }
        Ok(g.limits.clamp(pd - g.ki * self.integral))
    }
}

/// Scaling of the [`ExtendedFuzzy`] controller's inputs and outputs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExtendedFuzzyGains {
    /// Tracking error to the normalised input, 1/rad.
    pub error_scale: f64,
    /// Error rate to the normalised input, s/rad.
    pub rate_scale: f64,
    /// Joint angle to the de-weight's normalised input, 1/rad.
    pub angle_scale: f64,
    /// The motion part's torque at full output, N m.
    pub motion_torque: f64,
    /// The de-weight part's torque at full output, N m (negative: see the module doc).
    pub de_weight_torque: f64,
    /// Output range of the sum.
    pub limits: TorqueLimits,
}

impl ExtendedFuzzyGains {
    /// Shoulder flexion: full scale at 10 deg of error and 50 deg/s of error rate, 20 N m of
    /// motion torque; the de-weight's angle full scale at 90 deg, where the arm's weight acts
    /// with its full lever, and its torque the order of the exoskeleton-and-arm's holding torque
    /// there (12.5 N m, [`super::ArmSim`] with the default subject); Table 8's flexion range.
    pub const FLEXION: Self = Self {
        error_scale: 1.0 / (10.0 * core::f64::consts::PI / 180.0),
        rate_scale: 1.0 / (50.0 * core::f64::consts::PI / 180.0),
        angle_scale: 1.0 / core::f64::consts::FRAC_PI_2,
        motion_torque: 20.0,
        de_weight_torque: -12.5,
        limits: super::human::TABLE_8[super::FLEXION],
    };

    fn validate(&self) -> Result<(), ArmError> {
        for (name, value) in [
            ("fuzzy error scale", self.error_scale),
            ("fuzzy rate scale", self.rate_scale),
            ("fuzzy angle scale", self.angle_scale),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(ArmError::InvalidSetting { name, value, expected: "finite and positive" });
            }
        }
        for (name, value) in
            [("fuzzy motion torque", self.motion_torque), ("fuzzy de-weight torque", self.de_weight_torque)]
        {
            if !value.is_finite() {
                return Err(ArmError::InvalidSetting { name, value, expected: "finite" });
            }
        }
        check_limits(&self.limits)
    }
}

/// The two parts of one [`ExtendedFuzzy`] step, N m.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FuzzyTorques {
    /// The fuzzy-based motion's torque.
    pub motion: f64,
    /// The fuzzy-based de-weight's torque.
    pub de_weight: f64,
    /// Their sum, saturated: what is commanded.
    pub total: f64,
}

/// The extended fuzzy controller on one joint: see the [module documentation](self).
#[derive(Debug, Clone)]
pub struct ExtendedFuzzy {
    gains: ExtendedFuzzyGains,
    motion: Mamdani,
    de_weight: Mamdani,
    last: FuzzyTorques,
}

impl ExtendedFuzzy {
    /// The controller with the paper's rule bases; `Err` for a bad gain.
    pub fn new(gains: ExtendedFuzzyGains) -> Result<Self, ArmError> {
        gains.validate()?;
        Ok(Self { gains, motion: rules::motion()?, de_weight: rules::de_weight()?, last: FuzzyTorques::default() })
    }

    /// The parts of the last step.
    pub fn last(&self) -> FuzzyTorques {
        self.last
    }

    /// One step: the torque, N m, within the limits (inputs beyond the universes are clamped by
    /// the engine, as a saturated sensor channel would be). `dt` is checked but not used: the
    /// controller has no memory beyond the error rate it is given.
    pub fn step(&mut self, input: &ControlInput, dt: f64) -> Result<f64, ArmError> {
        input.check(dt)?;
        let g = &self.gains;
        let e = g.error_scale * input.error;
        let motion = self.motion.evaluate([e, g.rate_scale * input.error_rate])?.value * g.motion_torque;
        let de_weight = self.de_weight.evaluate([e, g.angle_scale * input.angle])?.value * g.de_weight_torque;
        let total = g.limits.clamp(motion + de_weight);
        self.last = FuzzyTorques { motion, de_weight, total };
        Ok(total)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn input(error: f64, error_rate: f64, angle: f64) -> ControlInput {
        ControlInput { error, error_rate, angle }
    }

    #[test]
    fn the_pid_pushes_against_the_error_and_stays_in_range() {
        let mut pid = Pid::new(PidGains::FLEXION).unwrap();
        assert!(pid.step(&input(0.1, 0.0, 0.5), 1e-3).unwrap() < 0.0);
        assert!(pid.step(&input(-0.1, 0.0, 0.5), 1e-3).unwrap() > 0.0);
        let limits = PidGains::FLEXION.limits;
        for e in [-1e9, -10.0, 10.0, 1e9] {
            let u = pid.step(&input(e, e, 0.0), 1e-3).unwrap();
            assert!((-limits.lower..=limits.upper).contains(&u), "{e}: {u}");
        }
    }

    #[test]
    fn the_pid_integral_does_not_wind_up_while_saturated() {
        let mut pid = Pid::new(PidGains::FLEXION).unwrap();
        // A large error held for 10 s: saturated throughout.
        for _ in 0..10_000 {
            let u = pid.step(&input(-2.0, 0.0, 0.0), 1e-3).unwrap();
            assert_eq!(u, PidGains::FLEXION.limits.upper);
        }
        let wound = pid.integral();
        // Far less than 10 s x 2 rad: the integral stopped when the output saturated.
        assert!(wound.abs() < 0.05, "{wound}");
        // Once the error reverses, the output leaves saturation at once (no wound-up integral
        // to unwind).
        let u = pid.step(&input(0.05, 0.0, 0.0), 1e-3).unwrap();
        assert!(u < 0.0, "{u}");
    }

    #[test]
    fn the_fuzzy_de_weight_lifts_a_raised_arm_and_the_sum_is_saturated() {
        let mut c = ExtendedFuzzy::new(ExtendedFuzzyGains::FLEXION).unwrap();
        let u = c.step(&input(0.0, 0.0, core::f64::consts::FRAC_PI_2), 1e-3).unwrap();
        let parts = c.last();
        assert!(parts.de_weight > 0.0 && parts.motion.abs() < 1e-9, "{parts:?}");
        assert_eq!(u, parts.total);
        // Hanging arm, no error: nothing to do.
        let u = c.step(&input(0.0, 0.0, 0.0), 1e-3).unwrap();
        assert!(u.abs() < 1e-9, "{u}");
        // Below the target: the motion part lifts too.
        c.step(&input(-0.2, 0.0, 0.5), 1e-3).unwrap();
        assert!(c.last().motion > 0.0);
        let limits = ExtendedFuzzyGains::FLEXION.limits;
        for e in [-1e12, -1.0, 1.0, 1e12] {
            let u = c.step(&input(e, -e, e), 1e-3).unwrap();
            assert!((-limits.lower..=limits.upper).contains(&u), "{e}: {u}");
        }
    }

    #[test]
    fn non_finite_inputs_are_errors_and_change_nothing() {
        let mut pid = Pid::new(PidGains::FLEXION).unwrap();
        pid.step(&input(0.1, 0.0, 0.0), 1e-3).unwrap();
        let before = pid.integral();
        for bad in [input(f64::NAN, 0.0, 0.0), input(0.0, f64::INFINITY, 0.0), input(0.0, 0.0, f64::NEG_INFINITY)] {
            assert!(pid.step(&bad, 1e-3).is_err());
        }
        assert!(pid.step(&input(0.1, 0.0, 0.0), 0.0).is_err());
        assert_eq!(pid.integral(), before);
        let mut fuzzy = ExtendedFuzzy::new(ExtendedFuzzyGains::FLEXION).unwrap();
        assert!(fuzzy.step(&input(f64::NAN, 0.0, 0.0), 1e-3).is_err());
        assert!(Pid::new(PidGains { kp: -1.0, ..PidGains::FLEXION }).is_err());
        assert!(ExtendedFuzzy::new(ExtendedFuzzyGains { angle_scale: 0.0, ..ExtendedFuzzyGains::FLEXION }).is_err());
    }
}
