//! The Exo-Muscle's actuation (Fig. 3 and Fig. 6 of the MFAC paper): a DC motor with a gearbox
//! reels the Bowden tendon onto a drum; the tendon runs in its sheath over the knee along the
//! semi-rigid chain, whose moment arm is `L_a(theta)` (eq 5), to its anchor on the calf.
//!
//! Everything is in the drum's cable coordinate `x` (m, positive reeling in; motor angle
//! `phi = N x / r` for gear ratio `N` and drum radius `r`):
//!
//! ```text
//! path(theta) = int_0^theta L_a(t) dt          tendon path lengthening with knee flexion (rad)
//! s = x + path(theta) - x_0                    stretch of the tendon (cable + straps)
//! F = max(0, k s + c ds/dt)                    tension: the tendon only pulls, slack at s <= 0
//! m_eff x'' = K_f i - F - (F_c + mu F) x'/(|x'| + v_e) - b x'  drum dynamics (rotor inertia, friction)
//! ```
//!
//! with `m_eff = J N^2 / r^2` and the force constant `K_f = K_t N / r`. Friction is Coulomb
//! (constant plus a part proportional to the tension: the sheath's capstan effect), smoothed over
//! `v_e`, plus viscous. The drive runs a PD position loop on `x` (its inner loop, which the 1 kHz
//! force loop of [`exo_core::force_control`] commands) or a force (torque) mode, with the
//! current limited to `i_max`; its electrical side is the DC motor's:
//!
//! ```text
//! V = R i + K_e omega,  omega = N x' / r      (K_e = K_t in SI units)
//! P_el = V i = R i^2 + K_f i x'              drawn from the supply (negative when braking)
//! P_supply = max(P_el, 0)                     a drive without regeneration draws no less than 0
//! ```
//!
//! The tendon is pretensioned to 5 N at start-up (the paper's minimum force of eq 26). The
//! model and the drive's position loop step at 2 kHz (two sub-steps per 1 kHz control period),
//! semi-implicit Euler (stable with a wide margin: `omega h` = 0.06 for the loaded position loop).

use exo_core::knee::MomentArm;

use exo_hal::{ActuatorCommand, CommandMode, FaultFlags};

/// Parameters of the motor, drum, tendon and drive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorParams {
    /// Drum radius r, m.
    pub drum_radius: f64,
    /// Gear ratio N.
    pub gear_ratio: f64,
    /// Rotor plus gearbox inertia at the motor, kg m^2.
    pub rotor_inertia: f64,
    /// Torque constant K_t (= back-EMF constant K_e), N m / A.
    pub torque_constant: f64,
    /// Winding resistance R, ohm.
    pub resistance: f64,
    /// Current limit of the drive, A.
    pub max_current: f64,
    /// Tendon stiffness k (Bowden cable, tendon and straps in series), N/m.
    pub stiffness: f64,
    /// Tendon damping c, N s/m.
    pub damping: f64,
    /// Constant Coulomb friction at the drum, N.
    pub coulomb_friction: f64,
    /// Tension-proportional Coulomb friction (sheath), N per N.
    pub sheath_friction: f64,
    /// Viscous friction b, N s/m.
    pub viscous_friction: f64,
    /// Velocity that smooths the Coulomb friction's sign, m/s.
    pub friction_velocity: f64,
    /// Proportional gain of the drive's position loop, N/m.
    pub position_kp: f64,
    /// Derivative gain of the drive's position loop, N s/m.
    pub position_kd: f64,
    /// Drum travel, +-m.
    pub travel: f64,
    /// Pretension at start-up, N.
    pub pretension: f64,
}

impl Default for ActuatorParams {
    /// A 60 W brushless motor with a 33:1 planetary gearbox on a 15 mm drum: about 800 N peak
    /// at the drum, reflected inertia 19 kg.
    fn default() -> Self {
        Self {
            drum_radius: 0.015,
            gear_ratio: 33.0,
            rotor_inertia: 4.0e-6,
            torque_constant: 0.03,
            resistance: 0.3,
            max_current: 12.0,
            stiffness: 15_000.0,
            damping: 40.0,
            coulomb_friction: 4.0,
            sheath_friction: 0.08,
            viscous_friction: 30.0,
            friction_velocity: 2e-3,
            position_kp: 3.0e5,
            position_kd: 3.0e3,
            travel: 0.25,
            pretension: 5.0,
        }
    }
}

impl ActuatorParams {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), (&'static str, f64)> {
        let positive = [
            ("drum_radius", self.drum_radius),
            ("gear_ratio", self.gear_ratio),
            ("rotor_inertia", self.rotor_inertia),
            ("torque_constant", self.torque_constant),
            ("resistance", self.resistance),
            ("max_current", self.max_current),
            ("stiffness", self.stiffness),
            ("friction_velocity", self.friction_velocity),
            ("travel", self.travel),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err((name, v));
            }
        }
        let non_negative = [
            ("damping", self.damping),
            ("coulomb_friction", self.coulomb_friction),
            ("sheath_friction", self.sheath_friction),
            ("viscous_friction", self.viscous_friction),
            ("position_kp", self.position_kp),
            ("position_kd", self.position_kd),
            ("pretension", self.pretension),
        ];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err((name, v));
            }
        }
        Ok(())
    }

    /// Reflected inertia at the drum, kg.
    pub fn effective_mass(&self) -> f64 {
        self.rotor_inertia * (self.gear_ratio / self.drum_radius).powi(2)
    }

    /// Force at the drum per ampere, N/A.
    pub fn force_constant(&self) -> f64 {
        self.torque_constant * self.gear_ratio / self.drum_radius
    }
}

/// The true state of the actuator after a step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ActuatorTruth {
    /// Drum position, m.
    pub position: f64,
    /// Drum velocity, m/s.
    pub velocity: f64,
    /// Motor current, A.
    pub current: f64,
    /// Tendon tension (what the load cell sees), N.
    pub tension: f64,
    /// Motor force at the drum, `K_f i`, N.
    pub motor_force: f64,
    /// Electrical power `V i = R i^2 + K_f i x'`, W (negative when braking), at the end of
    /// the period.
    pub electrical_power: f64,
    /// Power drawn from the supply, `max(V i, 0)`, W, at the end of the period.
    pub supply_power: f64,
    /// Copper loss `R i^2`, W, at the end of the period.
    pub copper_loss: f64,
    /// Energy drawn from the supply since start-up, J (the integral of `supply_power` over the
    /// 2 kHz sub-steps): the paper's power rate over a cycle is its increase over the cycle's time.
    pub supply_energy: f64,
    /// Active faults.
    pub faults: FaultFlags,
}

/// Tendon path lengthening with knee flexion: the integral of eq 5's moment arm, with the same
/// clamping outside its fitted range (the moment arm is held at the boundary values).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TendonPath {
    arm: MomentArm,
    /// Antiderivative coefficients in powers of degrees, times pi/180 (so the result is in m).
    integral: [f64; 7],
    lo: f64,
    hi: f64,
    /// The antiderivative at 0 rad (clamped into the range).
    origin: f64,
}

impl TendonPath {
    /// The path of a tendon with moment arm `arm`.
    pub fn new(arm: MomentArm) -> Self {
        let c = arm.coefficients();
        let mut integral = [0.0; 7];
        let to_rad = std::f64::consts::PI / 180.0;
        for k in 0..c.len() {
            integral[k + 1] = c[k] / (k + 1) as f64 * to_rad;
        }
        let (lo, hi) = arm.valid_range_deg();
        let mut path = Self { arm, integral, lo, hi, origin: 0.0 };
        path.origin = path.antiderivative(0.0_f64.clamp(lo, hi));
        path
    }

    fn antiderivative(&self, deg: f64) -> f64 {
        self.integral.iter().rev().fold(0.0, |acc, &c| acc * deg + c)
    }

    /// Path lengthening at knee flexion `theta` (rad) relative to 0 rad, m.
    pub fn length(&self, theta: f64) -> f64 {
        let deg = theta.to_degrees();
        let inside = deg.clamp(self.lo, self.hi);
        let base = self.antiderivative(inside) - self.origin;
        // Beyond the fitted range the moment arm is constant at its boundary value.
        let edge = self.arm.at_deg(inside).unwrap_or(0.0);
        base + edge * (deg - inside).to_radians()
    }

    /// The moment arm (eq 5) at `theta` rad, m.
    pub fn moment_arm(&self, theta: f64) -> f64 {
        self.arm.at_rad(theta).unwrap_or(0.0)
    }
}

/// Sub-steps per control period.
pub const SUBSTEPS: u32 = 2;

/// The actuator's physics and drive.
#[derive(Debug, Clone)]
pub struct ActuatorModel {
    p: ActuatorParams,
    path: TendonPath,
    m_eff: f64,
    k_f: f64,
    x0: f64,
    x: f64,
    v: f64,
    command: ActuatorCommand,
    faults: FaultFlags,
    truth: ActuatorTruth,
    /// The knee angle of the last step's end and the path length there: the next step starts
    /// where this one ended, so its start needs no second evaluation of the path.
    last_path: (f64, f64),
}

impl ActuatorModel {
    /// The actuator at rest with the tendon at its pretension, the knee at `theta` rad.
    pub fn new(p: ActuatorParams, arm: MomentArm, theta: f64) -> Self {
        let path = TendonPath::new(arm);
        // Choose the tendon's rest length so that x = 0 holds the pretension.
        let start = path.length(theta);
        let x0 = start - p.pretension / p.stiffness;
        let mut m = Self {
            m_eff: p.effective_mass(),
            k_f: p.force_constant(),
            p,
            path,
            x0,
            x: 0.0,
            v: 0.0,
            command: ActuatorCommand::position(0.0).unwrap_or(ActuatorCommand::disabled()),
            faults: FaultFlags::NONE,
            truth: ActuatorTruth::default(),
            last_path: (theta, start),
        };
        m.truth = m.evaluate(theta, 0.0, 0.0);
        m
    }

    /// The parameters.
    pub fn params(&self) -> &ActuatorParams {
        &self.p
    }

    /// Latest truth.
    pub fn truth(&self) -> &ActuatorTruth {
        &self.truth
    }

    /// Sets the drive's command (kept until the next one).
    pub fn set_command(&mut self, command: ActuatorCommand) {
        self.command = command;
    }

    /// The command in force.
    pub fn command(&self) -> ActuatorCommand {
        self.command
    }

    /// Sets or clears drive faults; any fault disables the output.
    pub fn set_faults(&mut self, faults: FaultFlags) {
        self.faults = faults;
    }

    /// Tension for a tendon path length `path` changing at `path_rate`.
    #[inline]
    fn tension_at(&self, x: f64, v: f64, path: f64, path_rate: f64) -> f64 {
        let stretch = x + path - self.x0;
        if stretch <= 0.0 {
            return 0.0;
        }
        (self.p.stiffness * stretch + self.p.damping * (v + path_rate)).max(0.0)
    }

    fn current(&self, command: &ActuatorCommand) -> f64 {
        if !self.faults.is_empty() {
            return 0.0;
        }
        let force = match command.mode() {
            CommandMode::Disabled => 0.0,
            CommandMode::Force => command.value(),
            CommandMode::Position => {
                let target = command.value().clamp(-self.p.travel, self.p.travel);
                self.p.position_kp * (target - self.x) - self.p.position_kd * self.v
            }
        };
        (force / self.k_f).clamp(-self.p.max_current, self.p.max_current)
    }

    fn evaluate(&self, theta: f64, theta_dot: f64, current: f64) -> ActuatorTruth {
        self.evaluate_at(self.path.length(theta), self.path.moment_arm(theta) * theta_dot, current)
    }

    fn evaluate_at(&self, path: f64, path_rate: f64, current: f64) -> ActuatorTruth {
        let tension = self.tension_at(self.x, self.v, path, path_rate);
        let motor_force = self.k_f * current;
        let copper_loss = self.p.resistance * current * current;
        let electrical_power = copper_loss + motor_force * self.v;
        ActuatorTruth {
            position: self.x,
            velocity: self.v,
            current,
            tension,
            motor_force,
            electrical_power,
            supply_power: electrical_power.max(0.0),
            copper_loss,
            supply_energy: self.truth.supply_energy,
            faults: self.faults,
        }
    }

    /// Advances one control period `dt` (s) with the knee going from `theta_from` to
    /// `theta_to` (rad). Returns the truth at the end of the period.
    pub fn step(&mut self, dt: f64, theta_from: f64, theta_to: f64) -> ActuatorTruth {
        let h = dt / SUBSTEPS as f64;
        let mut supply = 0.0;
        let mut current = 0.0;
        let p = self.p;
        // The path is smooth over a millisecond: interpolate it linearly between the ends.
        let (last_theta, last_length) = self.last_path;
        let path_from = if theta_from == last_theta { last_length } else { self.path.length(theta_from) };
        let path_to = self.path.length(theta_to);
        self.last_path = (theta_to, path_to);
        let path_rate = (path_to - path_from) / dt;
        for k in 0..SUBSTEPS {
            let s = (k as f64 + 0.5) / SUBSTEPS as f64;
            current = self.current(&self.command);
            let tension = self.tension_at(self.x, self.v, path_from + (path_to - path_from) * s, path_rate);
            // Smoothed sign of the velocity: v / (|v| + v_e).
            let smooth_sign = self.v / (self.v.abs() + p.friction_velocity);
            let friction = (p.coulomb_friction + p.sheath_friction * tension) * smooth_sign + p.viscous_friction * self.v;
            let accel = (self.k_f * current - tension - friction) / self.m_eff;
            let v_old = self.v;
            self.v += accel * h;
            let x_new = self.x + self.v * h;
            // The drum stops hard at the ends of its travel.
            if x_new.abs() > p.travel {
                self.x = x_new.clamp(-p.travel, p.travel);
                self.v = 0.0;
            } else {
                self.x = x_new;
            }
            // Energy over the sub-step at the mean velocity (what the supply delivers).
            let v_mean = 0.5 * (v_old + self.v);
            supply += (p.resistance * current * current + self.k_f * current * v_mean).max(0.0) * h;
        }
        let mut truth = self.evaluate_at(path_to, path_rate, current);
        truth.supply_energy += supply;
        self.truth = truth;
        truth
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tendon_path_is_the_integral_of_the_moment_arm() {
        let path = TendonPath::new(MomentArm::default());
        // Trapezoid rule of L_a over 0..theta, beyond the fitted range too.
        for deg in [10.0_f64, 60.0, 119.0, 135.0, -10.0] {
            let theta = deg.to_radians();
            let n = 20_000;
            let mut sum = 0.0;
            for i in 0..n {
                let a = theta * i as f64 / n as f64;
                let b = theta * (i + 1) as f64 / n as f64;
                sum += 0.5 * (path.moment_arm(a) + path.moment_arm(b)) * (b - a);
            }
            assert!((path.length(theta) - sum).abs() < 1e-9, "{deg}: {} vs {sum}", path.length(theta));
        }
    }

    #[test]
    fn starts_at_the_pretension() {
        let m = ActuatorModel::new(ActuatorParams::default(), MomentArm::default(), 0.3);
        assert!((m.truth().tension - 5.0).abs() < 1e-9);
    }
}
