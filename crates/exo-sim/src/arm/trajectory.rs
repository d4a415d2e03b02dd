//! The desired shoulder flexion trajectory of Fig. 11 (`upper-limb-extended-fuzzy.md`, Sec. 3):
//! a movement, then "no joint movement from second 10 to second 20".
//!
//! The figure's values are not in the text, so the shape is ours: a minimum-jerk raise (Flash &
//! Hogan's quintic, zero velocity and acceleration at both ends) from `start` to
//! `start + amplitude` over `0 ..= rise_time`, then a hold. Default: 0 to 90 deg of flexion (the
//! arm from hanging to horizontal, where the paper's static holding torque is measured) in 10 s,
//! held to [`FIG_11_DURATION`]. The other joints' desired angles are constant.
//!
//! Repeated (`repetitions` > 1, beyond the paper: its stated future work, a fatiguing human
//! over a long repetition): each cycle raises, holds for `hold_time`, lowers by the mirrored
//! minimum-jerk profile over `rise_time` and rests at the start for `rest_time`; after the last
//! cycle it rests. One repetition is Fig. 11's raise and a hold without end.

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
    /// Duration of the raise (and of the lowering when repeated), s. Default 10.
    pub rise_time: f64,
    /// Cycles; 1 (the default) is Fig. 11's single raise and hold.
    pub repetitions: u32,
    /// The hold of each repeated cycle, s. Default 10 (Fig. 11's, from 10 s to 20 s).
    pub hold_time: f64,
    /// The rest at the start between repeated cycles, s. Default 10.
    pub rest_time: f64,
}

impl Default for FlexionTrajectory {
    fn default() -> Self {
        Self { start: 0.0, amplitude: FRAC_PI_2, rise_time: 10.0, repetitions: 1, hold_time: 10.0, rest_time: 10.0 }
    }
}

impl FlexionTrajectory {
    pub(super) fn validate(&self) -> Result<(), ArmError> {
        for (name, value) in [("trajectory.start", self.start), ("trajectory.amplitude", self.amplitude)] {
            if !(value.is_finite() && value.abs() <= core::f64::consts::PI) {
                return Err(ArmError::InvalidSetting { name, value, expected: "finite, within +-pi rad" });
            }
        }
        for (name, value) in [
            ("trajectory.rise_time", self.rise_time),
            ("trajectory.hold_time", self.hold_time),
            ("trajectory.rest_time", self.rest_time),
        ] {
            if !(value.is_finite() && value > 0.0 && value <= 3600.0) {
                return Err(ArmError::InvalidSetting { name, value, expected: "in (0, 3600] s" });
            }
        }
        if !(1..=10_000).contains(&self.repetitions) {
            return Err(ArmError::InvalidSetting {
                name: "trajectory.repetitions",
                value: f64::from(self.repetitions),
                expected: "in 1..=10000",
            });
        }
        Ok(())
    }

    /// The length of one repeated cycle (raise, hold, lower, rest), s.
    pub fn period(&self) -> f64 {
        2.0 * self.rise_time + self.hold_time + self.rest_time
    }

    /// The start of the hold of cycle `k` (from 0), s.
    pub fn hold_start(&self, k: u32) -> f64 {
        f64::from(k) * self.period() + self.rise_time
    }

    /// The setpoint at `t` s (before 0: the start; after the raise: the hold, or the cycles).
    pub fn sample(&self, t: f64) -> Setpoint {
        if self.repetitions <= 1 || t <= self.rise_time + self.hold_time {
            return self.raise(t);
        }
        let period = self.period();
        let k = (t / period).floor();
        if k >= f64::from(self.repetitions) {
            return Setpoint { q: self.start, v: 0.0, a: 0.0 };
        }
        let phase = t - k * period;
        let lower_from = self.rise_time + self.hold_time;
        if phase < lower_from {
            return self.raise(phase);
        }
        // The raise mirrored in time: down from the top over `rise_time`, then the rest.
        let up = self.raise(self.rise_time - (phase - lower_from).min(self.rise_time));
        Setpoint { q: up.q, v: -up.v, a: up.a }
    }

    /// The minimum-jerk raise at `t` (held at both ends).
    fn raise(&self, t: f64) -> Setpoint {
        let tau = (t / self.rise_time).clamp(0.0, 1.0);
        let (t2, t3) = (tau * tau, tau * tau * tau);
        let s = t3 * (10.0 - 15.0 * tau + 6.0 * t2);
        let ds = 30.0 * t2 * (1.0 - tau) * (1.0 - tau);
        let dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau);
        let (h, h2) = (self.amplitude / self.rise_time, self.amplitude / (self.rise_time * self.rise_time));
        Setpoint { q: self.start + self.amplitude * s, v: h * ds, a: h2 * dds }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn repeated_cycles_are_continuous_with_rates_that_are_the_derivative_and_end_at_rest() {
        let t = FlexionTrajectory { repetitions: 3, ..FlexionTrajectory::default() };
        t.validate().unwrap();
        let end = f64::from(t.repetitions) * t.period();
        let h = 1e-5;
        let mut k = 0.0;
        while k < end + 5.0 {
            let (a, b) = (t.sample(k - h), t.sample(k + h));
            // At most the raise's peak rate (1.875 amplitude / rise time, 0.29 rad/s) over 2h.
            assert!((b.q - a.q).abs() < 1e-5, "continuous at {k}");
            let mid = t.sample(k);
            assert!(
                ((b.q - a.q) / (2.0 * h) - mid.v).abs() < 1e-4,
                "rate at {k}: {} vs {}",
                (b.q - a.q) / (2.0 * h),
                mid.v
            );
            assert!(((b.v - a.v) / (2.0 * h) - mid.a).abs() < 1e-3, "acceleration at {k}");
            assert!((t.start - 1e-12..=t.start + t.amplitude + 1e-12).contains(&mid.q));
            k += 0.01;
        }
        for c in 0..t.repetitions {
            assert!((t.sample(t.hold_start(c) + 0.5 * t.hold_time).q - (t.start + t.amplitude)).abs() < 1e-12, "held");
        }
        assert_eq!(t.sample(end + 1.0), Setpoint { q: t.start, v: 0.0, a: 0.0 });
        // One repetition is Fig. 11's: raised and held for ever.
        let single = FlexionTrajectory::default();
        assert_eq!(single.sample(1e4).q, single.start + single.amplitude);
    }

    #[test]
    fn bad_repetitions_and_times_are_refused_by_name() {
        for (t, name) in [
            (FlexionTrajectory { repetitions: 0, ..FlexionTrajectory::default() }, "trajectory.repetitions"),
            (FlexionTrajectory { hold_time: f64::NAN, ..FlexionTrajectory::default() }, "trajectory.hold_time"),
            (FlexionTrajectory { rest_time: -1.0, ..FlexionTrajectory::default() }, "trajectory.rest_time"),
        ] {
            assert!(t.validate().unwrap_err().to_string().contains(name), "{name}");
        }
    }
}
