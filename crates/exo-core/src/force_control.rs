//! The 1 kHz low-level cable-force controller of the Exo-Muscle (Fig. 6 and Sec. II-D of the MFAC
//! paper, `mfac-knee-exoskeleton.md`; the structure is that of its reference \[31\]): a force loop
//! around the motor drive's inner position loop.
//!
//! ```text
//! F_ref --(+)--> PI (this module) --> x_cmd --> drive position loop --> motor/drum --> cable --> F_lc
//!          ^(-)                                                                              |
//!          +---------------------------------- load cell -----------------------------------+
//! ```
//!
//! The PI acts on the cable-force error `e = F_ref - F_lc` (N) and outputs a position set-point
//! for the drum, in metres of cable (drum radius times drum angle, positive reeling the cable in):
//!
//! ```text
//! x_cmd = x_i + k_p e,        x_i <- x_i + k_i e dt
//! ```
//!
//! The integral state `x_i` carries the position at which the cable holds the reference, so a
//! knee that flexes (and lengthens the tendon path) is followed without steady-state error.
//! While the knee moves, the tendon path changes at `L_a(theta) dtheta/dt` (eq 5); a caller that
//! knows that rate passes it to [`ForceController::step_with_feedforward`] as a set-point
//! velocity, `x_i <- x_i + (k_i e + v_ff) dt`, so the integrator need not build up an error to
//! follow it.
//!
//! - **Bumpless start**: on the first step after construction or [`ForceController::reset`] the
//!   integral starts at the measured motor position, so the first command does not jump.
//! - **Output limits**: the command is clamped to the drum's travel `[position_min,
//!   position_max]` and to at most `max_lead` ahead of or behind the measured position (what the
//!   inner loop can follow without saturating its current).
//! - **Anti-windup** by back-calculation: when the command is clamped, the integral is reset to
//!   `x_cmd - k_p e`, so it never winds past what the output can deliver and recovers at once
//!   when the error changes sign.
//! - **Reference limit**: `F_ref` is clamped to `[0, force_max]` (a tendon only pulls; the
//!   default 180 N is the paper's `F_max` of eq 26).
//!
//! The set-point velocity comes from [`TendonRateFeedforward`]: `v_ff = -L_a(theta) dtheta/dt`
//! with `dtheta/dt` from the control ticks' knee angles, smoothed by a first-order low-pass of
//! time constant [`FEEDFORWARD_SMOOTHING_S`] (30 ms: the 100 Hz differences of a noisy IMU
//! angle would otherwise shake the cable).
//!
//! [`ForceController::step`] allocates nothing, never panics, and rejects non-finite inputs and a
//! bad time step with an error naming the input, leaving the state untouched.

use thiserror::Error;

/// A bad setting or input of the force controller; names the field and its value.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
#[non_exhaustive]
pub enum ForceControlError {
    /// A setting outside its domain.
    #[error("force controller setting {name} must be {expected}, got {value}")]
    InvalidSetting {
        /// The setting's field name in [`ForceControlSettings`].
        name: &'static str,
        /// The bad value.
        value: f64,
        /// Its domain.
        expected: &'static str,
    },
    /// A step input that is NaN or infinite.
    #[error("force controller input {name} must be finite, got {value}")]
    NonFiniteInput {
        /// `f_ref`, `f_measured`, `motor_position` or `velocity_ff`.
        name: &'static str,
        /// The bad value.
        value: f64,
    },
    /// A time step that is not finite and positive.
    #[error("force controller time step dt must be finite and > 0 s, got {value}")]
    InvalidTimeStep {
        /// The bad value.
        value: f64,
    },
}

/// Gains and limits of the force loop. Units: N for force, m of cable for position, s for time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceControlSettings {
    /// Proportional gain, m of position set-point per N of force error. Default 2.5e-5.
    pub kp: f64,
    /// Integral gain, m per (N s). Default 4.0e-3 (with a 15 kN/m tendon: a force-loop crossover
    /// near 60 rad/s).
    pub ki: f64,
    /// How far the command may lead or lag the measured motor position, m. Default 0.01.
    pub max_lead: f64,
    /// Lowest drum position, m. Default -0.25.
    pub position_min: f64,
    /// Highest drum position, m. Default 0.25.
    pub position_max: f64,
    /// Highest force reference the loop will track, N; references are clamped to
    /// `[0, force_max]`. Default 180 (the paper's `F_max`).
    pub force_max: f64,
}

impl Default for ForceControlSettings {
    fn default() -> Self {
        Self { kp: 2.5e-5, ki: 4.0e-3, max_lead: 0.01, position_min: -0.25, position_max: 0.25, force_max: 180.0 }
    }
}

impl ForceControlSettings {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), ForceControlError> {
        let non_negative = [("kp", self.kp), ("ki", self.ki)];
        for (name, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ForceControlError::InvalidSetting { name, value, expected: "finite and >= 0" });
            }
        }
        if self.kp == 0.0 && self.ki == 0.0 {
            return Err(ForceControlError::InvalidSetting {
                name: "ki",
                value: self.ki,
                expected: "> 0 when kp is 0 (the loop needs a gain)",
            });
        }
        let positive = [("max_lead", self.max_lead), ("force_max", self.force_max)];
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(ForceControlError::InvalidSetting { name, value, expected: "finite and > 0" });
            }
        }
        if !self.position_min.is_finite() {
            return Err(ForceControlError::InvalidSetting {
                name: "position_min",
                value: self.position_min,
                expected: "finite",
            });
        }
        if !(self.position_max.is_finite() && self.position_max > self.position_min) {
            return Err(ForceControlError::InvalidSetting {
                name: "position_max",
                value: self.position_max,
                expected: "finite and > position_min",
            });
        }
        Ok(())
    }
}

/// The output of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceCommand {
    /// Position set-point for the drive's inner loop, m of cable.
    pub position: f64,
    /// The force error of this step, `F_ref - F_measured` after clamping `F_ref`, N.
    pub error: f64,
    /// Whether the output limits clamped the command (the integral was held back).
    pub saturated: bool,
}

/// The force PI with its state: build once, `step` every millisecond.
#[derive(Debug, Clone, PartialEq)]
pub struct ForceController {
    settings: ForceControlSettings,
    integral: f64,
    started: bool,
}

impl ForceController {
    /// A controller with validated settings, at rest (the first step starts bumplessly).
    pub fn new(settings: ForceControlSettings) -> Result<Self, ForceControlError> {
        settings.validate()?;
        Ok(Self { settings, integral: 0.0, started: false })
    }

    /// The settings in use.
    pub fn settings(&self) -> &ForceControlSettings {
        &self.settings
    }

    /// The integral state (the position at which the cable is expected to hold `F_ref`), m;
    /// `None` before the first step.
    pub fn integral(&self) -> Option<f64> {
        self.started.then_some(self.integral)
    }

    /// Forgets the state; the next step starts bumplessly from the measured position.
    pub fn reset(&mut self) {
        self.started = false;
        self.integral = 0.0;
    }

    /// One control period: reference and measured cable force (N), measured drum position (m)
    /// and the period `dt` (s). Returns the position set-point. On error the state is unchanged.
    #[inline]
    pub fn step(
        &mut self,
        f_ref: f64,
        f_measured: f64,
        motor_position: f64,
        dt: f64,
    ) -> Result<ForceCommand, ForceControlError> {
        self.step_with_feedforward(f_ref, f_measured, motor_position, 0.0, dt)
    }

    /// [`ForceController::step`] with a set-point velocity feedforward `velocity_ff` (m/s of
    /// cable, positive reeling in): the rate at which the drum must move to keep the tension,
    /// `-L_a(theta) dtheta/dt` for a knee flexing at `dtheta/dt`.
    #[inline]
    pub fn step_with_feedforward(
        &mut self,
        f_ref: f64,
        f_measured: f64,
        motor_position: f64,
        velocity_ff: f64,
        dt: f64,
    ) -> Result<ForceCommand, ForceControlError> {
        for (name, value) in [
            ("f_ref", f_ref),
            ("f_measured", f_measured),
            ("motor_position", motor_position),
            ("velocity_ff", velocity_ff),
        ] {
            if !value.is_finite() {
                return Err(ForceControlError::NonFiniteInput { name, value });
            }
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ForceControlError::InvalidTimeStep { value: dt });
        }
        let s = &self.settings;
        let error = f_ref.clamp(0.0, s.force_max) - f_measured;
        let integral = if self.started { self.integral } else { motor_position } + (s.ki * error + velocity_ff) * dt;
        let unclamped = integral + s.kp * error;
        let low = (motor_position - s.max_lead).max(s.position_min);
        let high = (motor_position + s.max_lead).min(s.position_max);
        // A measured position far outside the travel leaves low > high: the travel wins.
        let (low, high) = if low <= high { (low, high) } else { (s.position_min, s.position_max) };
        let position = unclamped.clamp(low, high);
        let saturated = position != unclamped;
        self.integral = if saturated { position - s.kp * error } else { integral };
        self.started = true;
        Ok(ForceCommand { position, error, saturated })
    }
}

/// Time constant of the knee-rate smoothing of [`TendonRateFeedforward`], s.
pub const FEEDFORWARD_SMOOTHING_S: f64 = 0.03;

/// The tendon path's rate as a set-point velocity for the force loop, `-L_a(theta) dtheta/dt`
/// (eq 5), from knee flexion angles sampled every `period` seconds; the rate is the smoothed
/// difference of successive angles. Allocation-free.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TendonRateFeedforward {
    period: f64,
    /// Knee flexion and its smoothed rate at the last sample.
    last: Option<(f64, f64)>,
}

impl TendonRateFeedforward {
    /// A feedforward sampled every `period` s (the control period).
    pub fn new(period: f64) -> Self {
        Self { period, last: None }
    }

    /// Forgets the history (no angle, or a gap in the samples): the next rate starts at 0.
    pub fn reset(&mut self) {
        self.last = None;
    }

    /// The set-point velocity, m/s, for the knee at `flexion` rad with the tendon's moment arm
    /// `moment_arm` m there.
    pub fn update(&mut self, flexion: f64, moment_arm: f64) -> f64 {
        let rate = match self.last {
            Some((previous, smoothed)) => {
                let alpha = self.period / (self.period + FEEDFORWARD_SMOOTHING_S);
                smoothed + alpha * ((flexion - previous) / self.period - smoothed)
            }
            None => 0.0,
        };
        self.last = Some((flexion, rate));
        -moment_arm * rate
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    /// An ideal plant: the drive follows the command exactly, the cable is a 15 kN/m spring
    /// slack at x = 0.
    fn run_ideal(controller: &mut ForceController, f_ref: f64, steps: usize) -> f64 {
        let k = 15_000.0;
        let mut x = 0.0;
        let mut f = 0.0;
        for _ in 0..steps {
            x = controller.step(f_ref, f, x, 1e-3).unwrap().position;
            f = (k * x).max(0.0);
        }
        f
    }

    #[test]
    fn integral_action_removes_steady_state_error() {
        let mut c = ForceController::new(ForceControlSettings::default()).unwrap();
        let f = run_ideal(&mut c, 100.0, 2000);
        assert!((f - 100.0).abs() < 1e-6, "{f}");
    }

    #[test]
    fn feedforward_follows_a_moving_anchor_without_lag() {
        // The tendon's anchor moves away at 0.1 m/s: without feedforward the integrator needs a
        // standing error of v / k_i = 25 N; with it, none.
        let k = 15_000.0;
        let run = |ff: f64| {
            let mut c = ForceController::new(ForceControlSettings::default()).unwrap();
            let (mut x, mut f, mut anchor) = (0.0, 0.0, 0.0);
            // 2 s: the anchor travels 0.2 m, within the drum's 0.25 m.
            for _ in 0..2000 {
                x = c.step_with_feedforward(50.0, f, x, ff, 1e-3).unwrap().position;
                anchor += 0.1e-3;
                f = (k * (x - anchor) + 50.0).max(0.0);
            }
            50.0 - f
        };
        assert!((run(0.0) - 25.0).abs() < 0.5, "{}", run(0.0));
        assert!(run(0.1).abs() < 0.5, "{}", run(0.1));
        let mut c = ForceController::new(ForceControlSettings::default()).unwrap();
        let e = c.step_with_feedforward(1.0, 0.0, 0.0, f64::NAN, 1e-3).unwrap_err();
        assert_eq!(e.to_string(), "force controller input velocity_ff must be finite, got NaN");
    }

    #[test]
    fn first_step_is_bumpless() {
        let mut c = ForceController::new(ForceControlSettings::default()).unwrap();
        let out = c.step(5.0, 5.0, 0.042, 1e-3).unwrap();
        assert_eq!(out.position, 0.042);
        assert_eq!(c.integral(), Some(0.042));
        c.reset();
        assert_eq!(c.integral(), None);
    }

    #[test]
    fn clamped_output_does_not_wind_up() {
        let settings = ForceControlSettings { max_lead: 1e-3, ..ForceControlSettings::default() };
        let mut c = ForceController::new(settings).unwrap();
        // The motor is stuck at 0 while a large error persists: the command stays 1 mm ahead.
        for _ in 0..5000 {
            let out = c.step(180.0, 0.0, 0.0, 1e-3).unwrap();
            assert!(out.saturated);
            assert!((out.position - 1e-3).abs() < 1e-15);
        }
        // Once the error reverses, the command moves back at once (no stored windup).
        let out = c.step(0.0, 50.0, 0.0, 1e-3).unwrap();
        assert!(out.position < 0.0, "{out:?}");
    }

    #[test]
    fn reference_is_clamped_to_the_force_range() {
        let mut c = ForceController::new(ForceControlSettings::default()).unwrap();
        let out = c.step(1e6, 0.0, 0.0, 1e-3).unwrap();
        assert_eq!(out.error, 180.0);
        let out = c.step(-20.0, 0.0, 0.0, 1e-3).unwrap();
        assert_eq!(out.error, 0.0);
    }

    #[test]
    fn bad_inputs_are_errors_and_leave_the_state() {
        let mut c = ForceController::new(ForceControlSettings::default()).unwrap();
        c.step(10.0, 0.0, 0.01, 1e-3).unwrap();
        let before = c.clone();
        let e = c.step(f64::NAN, 0.0, 0.0, 1e-3).unwrap_err();
        assert_eq!(e.to_string(), "force controller input f_ref must be finite, got NaN");
        let e = c.step(1.0, f64::INFINITY, 0.0, 1e-3).unwrap_err();
        assert_eq!(e.to_string(), "force controller input f_measured must be finite, got inf");
        let e = c.step(1.0, 0.0, f64::NAN, 1e-3).unwrap_err();
        assert_eq!(e.to_string(), "force controller input motor_position must be finite, got NaN");
        let e = c.step(1.0, 0.0, 0.0, 0.0).unwrap_err();
        assert_eq!(e.to_string(), "force controller time step dt must be finite and > 0 s, got 0");
        assert_eq!(c, before);
    }

    #[test]
    fn bad_settings_are_named() {
        let bad = |s: ForceControlSettings| ForceController::new(s).unwrap_err().to_string();
        let d = ForceControlSettings::default();
        assert_eq!(bad(ForceControlSettings { kp: -1.0, ..d }), "force controller setting kp must be finite and >= 0, got -1");
        assert_eq!(
            bad(ForceControlSettings { kp: 0.0, ki: 0.0, ..d }),
            "force controller setting ki must be > 0 when kp is 0 (the loop needs a gain), got 0"
        );
        assert_eq!(bad(ForceControlSettings { max_lead: 0.0, ..d }), "force controller setting max_lead must be finite and > 0, got 0");
        assert_eq!(
            bad(ForceControlSettings { force_max: f64::NAN, ..d }),
            "force controller setting force_max must be finite and > 0, got NaN"
        );
        assert_eq!(
            bad(ForceControlSettings { position_max: -1.0, ..d }),
            "force controller setting position_max must be finite and > position_min, got -1"
        );
        assert_eq!(
            bad(ForceControlSettings { position_min: f64::NEG_INFINITY, ..d }),
            "force controller setting position_min must be finite, got -inf"
        );
    }
}
