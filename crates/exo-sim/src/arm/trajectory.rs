//! The desired shoulder flexion trajectory of Fig. 11 (`upper-limb-extended-fuzzy.md`, Sec. 3):
//! a movement, then "no joint movement from second 10 to second 20".
//!
//! The figure's values are not in the text, so the shape is ours: a minimum-jerk raise (Flash &
//! Hogan's quintic, zero velocity and acceleration at both ends) from `start` to
//! `start + amplitude` over `0 ..= rise_time`, then a hold. Default: 0 to 90 deg of flexion (the
//! arm from hanging to horizontal, where the paper's static holding torque is measured) in 10 s,
//! held to [`FIG_11_DURATION`]. The other joints' desired angles are constant.

use core::f64::consts::FRAC_PI_2;

use super::ArmError;

/// The length of the Fig. 11 experiment, s.
pub const FIG_11_DURATION: f64 = 20.0;

/// A desired angle, rate and acceleration.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Setpoint {
    /// Angle, rad.
    pub q: f64,
    /// Rate, rad/s.
    pub v: f64,
    /// Acceleration, rad/s^2.
    pub a: f64,
}

/// A minimum-jerk raise then a hold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlexionTrajectory {
    /// Angle at t = 0, rad. Default 0.
    pub start: f64,
    /// Change of angle over the raise, rad. Default pi/2 (90 deg).
    pub amplitude: f64,
    /// Duration of the raise, s. Default 10.
    pub rise_time: f64,
}

impl Default for FlexionTrajectory {
    fn default() -> Self {
        Self { start: 0.0, amplitude: FRAC_PI_2, rise_time: 10.0 }
    }
}

impl FlexionTrajectory {
    pub(super) fn validate(&self) -> Result<(), ArmError> {
        for (name, value) in [("trajectory.start", self.start), ("trajectory.amplitude", self.amplitude)] {
            if !(value.is_finite() && value.abs() <= core::f64::consts::PI) {
                return Err(ArmError::InvalidSetting { name, value, expected: "finite, within +-pi rad" });
            }
        }
        if !(self.rise_time.is_finite() && self.rise_time > 0.0) {
            return Err(ArmError::InvalidSetting {
                name: "trajectory.rise_time",
                value: self.rise_time,
                expected: "finite and positive",
            });
        }
        Ok(())
    }

    /// The setpoint at `t` s (before 0: the start; after the raise: the hold).
    pub fn sample(&self, t: f64) -> Setpoint {
        let tau = (t / self.rise_time).clamp(0.0, 1.0);
        let (t2, t3) = (tau * tau, tau * tau * tau);
        let s = t3 * (10.0 - 15.0 * tau + 6.0 * t2);
        let ds = 30.0 * t2 * (1.0 - tau) * (1.0 - tau);
        let dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau);
        let (h, h2) = (self.amplitude / self.rise_time, self.amplitude / (self.rise_time * self.rise_time));
        Setpoint { q: self.start + self.amplitude * s, v: h * ds, a: h2 * dds }
    }
}
