//! The simulated wrist and participant of the stiffness study (Borzelli et al.,
//! `emg-stiffness-command-strategies.md`): a Hi5-like 1-DoF wrist interface, a wrist moved by
//! the flexor carpi radialis (FCR) and the extensor carpi radialis (ECR), raw EMG of both at
//! 1 kHz, muscle fatigue by eq 8 of the MFAC paper, and a participant who tracks the target and
//! chooses how to co-contract.
//!
//! Sign: extension and the torque that extends the wrist are positive (the study's torque sign,
//! Sec. 2.3; its angles name flexion positive, its torques negative: one sign here for both).
//!
//! # The wrist ([`Wrist`])
//!
//! ```text
//! I w' = tau_E - tau_F + K (theta_d - theta) + D (w_d - w) - K_p theta - b_p w + tau_motor + tau_noise
//! tau_m = T_m s_m a_m fl(theta) fv_m(w)          m in {E, F}: the muscle's torque
//! K = kappa (tau_E + tau_F),  D = 2 zeta sqrt((K + K_p) I)
//! a_m' = (u_m - a_m) / tau_act                   activation dynamics (first order)
//! s_m = 1 - loss V_m,  V_m by eq 8 on a_m        fatigue
//! ```
//!
//! - The muscle torque is the feedforward one (Hill-type: a Gaussian force-length curve of the
//!   joint angle, a Hill force-velocity curve of the muscle's shortening speed, Zajac 1989).
//! - The impedance term is the intrinsic stiffness of the active muscles about the intended
//!   state, proportional to the sum of the antagonists' torques: co-contraction stiffens the
//!   joint without moving it (Burdet, Franklin & Milner, *Human Robotics*, 2013, the study's
//!   ref. 45; the model of Tee et al., Biol. Cybern. 2010). Damping keeps a constant damping
//!   ratio, as measured joint impedance does (Perreault et al. 2004).
//! - `tau_noise` is signal-dependent motor noise, its standard deviation proportional to the
//!   muscles' torque (Harris & Wolpert, Nature 1998): co-contraction stiffens, but is noisier
//!   (Selen et al. 2009, the study's ref. 33).
//! - `tau_motor` is the Hi5's motor: the study's 3 Hz sinusoid at 10 % of the mean MVT, scaled by
//!   the command law (rendered exactly: the Hi5 is torque-controlled at 1 kHz).
//! - Fatigue: eq 8 (`exo_core::fatigue`) on each muscle's activation, `C_F` from eq 10 on
//!   Rohmert's (1960) endurance curve ([`WRIST_C_F_S`]); a fatigued muscle's capacity falls,
//!   `s = 1 - 0.3 V`, the arm model's assumption (`arm::experiment::FATIGUE_STRENGTH_LOSS`).
//!
//! # EMG ([`emg::WristEmg`])
//!
//! Band-limited noise with amplitude proportional to activation, as exo's knee EMG, and a
//! spectrum that compresses with fatigue: the surface EMG spectrum scales with the muscle fibres'
//! conduction velocity (Lindström & Magnusson, Proc. IEEE 1977), which falls as a muscle fatigues
//! (Merletti, Knaflitz & De Luca, J. Appl. Physiol. 1990). See [`emg`].
//!
//! # The participant ([`participant`])
//!
//! An optimal-control participant: each repetition they choose a co-contraction pattern over the
//! target's cycle that minimises tracking error plus effort, under the command law in force,
//! with an internal model of their wrist and of the device (without its EMG's noise); before each
//! repetition they move half way from the pattern they used (none at first) to the new optimum,
//! so the first repetition, the study's familiarisation, uses half of it. The orderings of the study are not in the model: they come (or not) from the
//! optimisation under each law.
//!
//! # The protocol ([`session`])
//!
//! Fig. 1F: rest and maximum co-contraction for the EMG normalisation, two MVT blocks, the
//! perceived fatigue, seven isometric blocks alternating with six 30 s tracking blocks, the
//! final MVT and perceived fatigue; five sessions on five days.

pub mod emg;
pub mod participant;
pub mod session;

use exo_core::fatigue::{FatigueModel, FatigueParams};

use crate::rng::Rng;

/// Errors of the wrist simulation; each names the setting and its value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum WristError {
    /// A setting out of its domain.
    #[error("wrist setting {name} must be {expected}, got {value}")]
    InvalidSetting {
        /// The setting.
        name: &'static str,
        /// Its value.
        value: f64,
        /// Its domain.
        expected: &'static str,
    },
    /// The EMG chain or a measure refused its input.
    #[error(transparent)]
    Signal(#[from] exo_core::signal::SignalError),
    /// A command law refused its settings.
    #[error(transparent)]
    Law(#[from] exo_core::cocontraction::CoContractionError),
    /// The fatigue model refused its settings.
    #[error("wrist fatigue model: {0}")]
    Fatigue(String),
}

/// Simulation step, s (1 kHz, the Hi5's and the EMG's rate).
pub const DT: f64 = 1e-3;

/// `C_F` of eq 8 for the wrist muscles, s: eq 10 (`C_F = -f ET / ln(1 - 0.993)`) on the
/// endurance Rohmert's (1960) curve gives at the study's isometric level `f` = 0.2,
/// `ET = -1.5 + 2.1/f - 0.6/f^2 + 0.1/f^3` min = 6.5 min: `0.2 * 390 / 4.96` = 15.7 s.
pub const WRIST_C_F_S: f64 = 15.7;

/// `M_th` of eq 8: the knee model's 0.08 (no source for the wrist's).
pub const WRIST_M_TH: f64 = 0.08;

/// Capacity lost at `V = 1` (the arm model's assumption).
pub const STRENGTH_LOSS: f64 = 0.3;

/// The study's perturbation frequency, Hz (Sec. 2.3).
pub const PERTURBATION_HZ: f64 = 3.0;

/// The perturbation's amplitude, a fraction of the mean |MVT_i| (Sec. 2.3).
pub const PERTURBATION_FRACTION: f64 = 0.1;

/// Damping ratio of the joint's impedance (ours: wrist measurements give 0.2-0.4).
pub const DAMPING_RATIO: f64 = 0.3;

/// Activation time constant, s (Winters & Stark 1985 give 10-50 ms).
pub const ACTIVATION_TAU_S: f64 = 0.04;

/// Width of the force-length Gaussian over the joint angle, rad (ours).
pub const FORCE_LENGTH_WIDTH_RAD: f64 = 1.6;

/// Largest joint speed a muscle's force-velocity curve reaches zero at, rad/s (ours).
pub const MAX_JOINT_SPEED: f64 = 15.0;

/// One participant: their wrist, muscles, EMG and preferences.
#[derive(Debug, Clone, PartialEq)]
pub struct Participant {
    /// 1-based.
    pub id: u32,
    /// Maximum flexion torque of the fresh FCR-side flexors, N m (magnitude).
    pub max_flexion_nm: f64,
    /// Maximum extension torque, N m.
    pub max_extension_nm: f64,
    /// Comfortable flexion and extension range, rad (magnitudes; the steel bars).
    pub range_flexion_rad: f64,
    /// See `range_flexion_rad`.
    pub range_extension_rad: f64,
    /// Hand plus handle inertia about the wrist, kg m^2.
    pub inertia: f64,
    /// Passive stiffness, N m/rad, and damping, N m s/rad.
    pub passive_stiffness: f64,
    /// See `passive_stiffness`.
    pub passive_damping: f64,
    /// Stiffness per unit of muscle torque, 1/rad.
    pub stiffness_per_torque: f64,
    /// Signal-dependent motor noise: torque standard deviation per unit of muscle torque.
    pub motor_noise: f64,
    /// The activation of the maximum voluntary co-contraction (fraction of maximal drive).
    pub max_co_contraction: f64,
    /// Weight of effort against squared tracking error (deg^2 per unit of summed squared drive).
    pub effort_weight: f64,
    /// Eq 8's `C_F`, s.
    pub c_f_s: f64,
    /// EMG: RMS at full activation, uV, per muscle (FCR, ECR).
    pub emg_gain_uv: [f64; 2],
    /// EMG: noise floor, uV RMS.
    pub emg_noise_uv: f64,
    /// EMG: the fresh spectrum's band, Hz (scaled by the conduction velocity).
    pub emg_band_hz: (f64, f64),
    /// Offset of their perceived fatigue on the Borg CR10 scale.
    pub borg_bias: f64,
}

impl Participant {
    /// Eq 8 for one of their muscles.
    pub fn fatigue_params(&self) -> Result<FatigueParams, WristError> {
        FatigueParams::with_default_recovery(self.c_f_s, WRIST_M_TH).map_err(|e| WristError::Fatigue(e.to_string()))
    }

    /// Mean of the two maximum torques, N m.
    pub fn mean_max_torque(&self) -> f64 {
        0.5 * (self.max_flexion_nm + self.max_extension_nm)
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), WristError> {
        let checks: [(&'static str, f64, f64, f64, &'static str); 14] = [
            ("max_flexion_nm", self.max_flexion_nm, 0.5, 100.0, "in [0.5, 100] N m"),
            ("max_extension_nm", self.max_extension_nm, 0.5, 100.0, "in [0.5, 100] N m"),
            ("range_flexion_rad", self.range_flexion_rad, 0.1, 1.6, "in [0.1, 1.6] rad"),
            ("range_extension_rad", self.range_extension_rad, 0.1, 1.6, "in [0.1, 1.6] rad"),
            ("inertia", self.inertia, 1e-4, 1.0, "in [1e-4, 1] kg m^2"),
            ("passive_stiffness", self.passive_stiffness, 0.0, 100.0, "in [0, 100] N m/rad"),
            ("passive_damping", self.passive_damping, 0.0, 10.0, "in [0, 10] N m s/rad"),
            ("stiffness_per_torque", self.stiffness_per_torque, 0.0, 100.0, "in [0, 100] 1/rad"),
            ("motor_noise", self.motor_noise, 0.0, 1.0, "in [0, 1]"),
            ("max_co_contraction", self.max_co_contraction, 0.05, 1.0, "in [0.05, 1]"),
            ("effort_weight", self.effort_weight, 0.0, 1e7, "in [0, 1e7]"),
            ("c_f_s", self.c_f_s, 0.1, 1e5, "in [0.1, 1e5] s"),
            ("emg_noise_uv", self.emg_noise_uv, 0.0, 1e3, "in [0, 1000] uV"),
            ("borg_bias", self.borg_bias, -5.0, 5.0, "in [-5, 5]"),
        ];
        for (name, value, lo, hi, expected) in checks {
            if !(value.is_finite() && (lo..=hi).contains(&value)) {
                return Err(WristError::InvalidSetting { name, value, expected });
            }
        }
        for (name, value) in [("emg_gain_uv[0]", self.emg_gain_uv[0]), ("emg_gain_uv[1]", self.emg_gain_uv[1])] {
            if !(value.is_finite() && (1.0..=1e5).contains(&value)) {
                return Err(WristError::InvalidSetting { name, value, expected: "in [1, 100000] uV" });
            }
        }
        // Semi-implicit Euler at DT is stable for w_n DT < 2; keep the stiffest joint (every
        // muscle at full torque) far inside it, w_n DT <= 0.5.
        let stiffest = self.stiffness_per_torque * (self.max_flexion_nm + self.max_extension_nm) * 1.5;
        if (stiffest + self.passive_stiffness) * DT * DT / self.inertia > 0.25 {
            return Err(WristError::InvalidSetting {
                name: "inertia",
                value: self.inertia,
                expected: "large enough for the stiffest joint at the 1 ms step (w_n DT <= 0.5)",
            });
        }
        let (lo, hi) = self.emg_band_hz;
        if !(lo.is_finite() && hi.is_finite() && 5.0 <= lo && lo * 1.5 <= hi && hi <= 400.0) {
            return Err(WristError::InvalidSetting {
                name: "emg_band_hz",
                value: hi,
                expected: "lo >= 5 Hz, hi >= 1.5 lo, hi <= 400 Hz",
            });
        }
        Ok(())
    }
}

/// The study's nine participants (Sec. 2.1: nine, four of them women), drawn from `seed`.
///
/// - Maximum torques: Delp, Grierson & Buchanan (J. Biomech. 1996) measured 12.2 N m of wrist
///   flexion and 7.1 N m of extension in men; women here have 65 % of it (ours); each
///   participant varies by a normal 15 %.
/// - Range: comfortable flexion and extension 45-65 deg (ours).
/// - Inertia 0.01 kg m^2 (hand, about 0.004, plus the Hi5's handle: ours), passive stiffness
///   about 1 N m/rad and damping 0.02 N m s/rad (ours, of the order wrist measurements give).
/// - Stiffness per torque 4-7 per rad (joint stiffness grows about linearly with muscle torque;
///   ours in that range), motor noise 3-6 % of the muscle torque (ours), maximum co-contraction
///   at 40-70 % of maximal drive (ours), effort weight log-uniform over a factor of 4 (ours),
///   `C_F` within +-15 % of [`WRIST_C_F_S`].
pub fn participants(seed: u64) -> Vec<Participant> {
    (0..9).map(|i| participant(seed, i)).collect()
}

/// Participant `index` (0-based) of [`participants`].
pub fn participant(seed: u64, index: u32) -> Participant {
    let mut r = Rng::stream(seed, 0x5717_0000 + u64::from(index));
    let woman = index % 9 >= 5;
    let sex = if woman { 0.65 } else { 1.0 };
    let vary = |r: &mut Rng, sd: f64| (1.0 + sd * r.normal()).clamp(1.0 - 2.5 * sd, 1.0 + 2.5 * sd);
    let deg = core::f64::consts::PI / 180.0;
    Participant {
        id: index + 1,
        max_flexion_nm: 12.2 * sex * vary(&mut r, 0.15),
        max_extension_nm: 7.1 * sex * vary(&mut r, 0.15),
        range_flexion_rad: r.uniform_in(45.0, 65.0) * deg,
        range_extension_rad: r.uniform_in(45.0, 65.0) * deg,
        inertia: 0.01 * vary(&mut r, 0.1),
        passive_stiffness: 1.0 * vary(&mut r, 0.2),
        passive_damping: 0.02,
        stiffness_per_torque: r.uniform_in(4.0, 7.0),
        motor_noise: r.uniform_in(0.03, 0.06),
        max_co_contraction: r.uniform_in(0.4, 0.7),
        effort_weight: 100.0 * 4f64.powf(r.uniform()),
        c_f_s: WRIST_C_F_S * r.uniform_in(0.85, 1.15),
        emg_gain_uv: [r.uniform_in(250.0, 500.0), r.uniform_in(250.0, 500.0)],
        emg_noise_uv: r.uniform_in(2.0, 5.0),
        emg_band_hz: {
            let k = r.uniform_in(0.9, 1.1);
            (35.0 * k, 180.0 * k)
        },
        borg_bias: 0.6 * r.normal().clamp(-2.5, 2.5),
    }
}

/// The force-length factor at joint angle `theta` (a Gaussian about the neutral angle).
#[inline]
pub fn force_length(theta: f64) -> f64 {
    let x = theta / FORCE_LENGTH_WIDTH_RAD;
    (-x * x).exp()
}

/// The force-velocity factor at the muscle's shortening speed `v` (joint rad/s; negative is
/// lengthening): Hill's hyperbola shortening (curvature 0.25), up to 1.5 lengthening.
#[inline]
pub fn force_velocity(v: f64) -> f64 {
    let x = (v / MAX_JOINT_SPEED).clamp(-1.0, 1.0);
    if x >= 0.0 { (1.0 - x) / (1.0 + x / 0.25) } else { 1.5 - 0.5 * (1.0 + x) / (1.0 - x / 0.25) }
}

/// The drives a participant sends (fractions of maximal drive, clamped to [0, 1]) and the
/// intended state the muscles' stiffness pulls towards.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Command {
    /// FCR drive.
    pub flexor: f64,
    /// ECR drive.
    pub extensor: f64,
    /// Intended angle, rad.
    pub theta: f64,
    /// Intended speed, rad/s.
    pub omega: f64,
}

/// The wrist's state and physics, 1 ms a step.
#[derive(Debug, Clone)]
pub struct Wrist {
    p: Participant,
    /// Angle, rad (extension positive).
    pub theta: f64,
    /// Speed, rad/s.
    pub omega: f64,
    /// Activations (FCR, ECR).
    pub activation: [f64; 2],
    fatigue: [FatigueModel; 2],
    noise: crate::rng::OrnsteinUhlenbeck,
    noise_rng: Rng,
    /// Clamp range of the angle (the steel bars), rad.
    bars: (f64, f64),
}

/// One step's torques, N m.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WristTorques {
    /// FCR's (magnitude).
    pub flexor: f64,
    /// ECR's.
    pub extensor: f64,
    /// The motor's.
    pub motor: f64,
}

impl Wrist {
    /// A rested wrist at its neutral angle; `noise_seed` draws its motor noise (0 noise if the
    /// participant's `motor_noise` is 0).
    pub fn new(p: &Participant, noise_seed: u64) -> Result<Self, WristError> {
        p.validate()?;
        let params = p.fatigue_params()?;
        let mut noise_rng = Rng::new(noise_seed);
        let noise = crate::rng::OrnsteinUhlenbeck::new(1.0, 0.03, DT, &mut noise_rng);
        Ok(Self {
            p: p.clone(),
            theta: 0.0,
            omega: 0.0,
            activation: [0.0; 2],
            fatigue: [FatigueModel::new(params), FatigueModel::new(params)],
            noise,
            noise_rng,
            bars: (-p.range_flexion_rad, p.range_extension_rad),
        })
    }

    /// The participant.
    pub fn participant(&self) -> &Participant {
        &self.p
    }

    /// Eq 8's `V` of (FCR, ECR).
    pub fn fatigue(&self) -> [f64; 2] {
        [self.fatigue[0].v(), self.fatigue[1].v()]
    }

    /// Capacities `1 - loss V` of (FCR, ECR).
    pub fn capacity(&self) -> [f64; 2] {
        let v = self.fatigue();
        [1.0 - STRENGTH_LOSS * v[0], 1.0 - STRENGTH_LOSS * v[1]]
    }

    /// The muscles' torque magnitudes (FCR, ECR) at activations `a`, angle and speed.
    #[inline]
    pub fn muscle_torques(&self, a: [f64; 2], theta: f64, omega: f64) -> [f64; 2] {
        let s = self.capacity();
        let fl = force_length(theta);
        // The flexor shortens while the wrist flexes (omega < 0), the extensor while it extends.
        [
            self.p.max_flexion_nm * s[0] * a[0] * fl * force_velocity(-omega),
            self.p.max_extension_nm * s[1] * a[1] * fl * force_velocity(omega),
        ]
    }

    /// Places the wrist at rest at `theta` with activations `a` (no dynamics).
    pub fn place(&mut self, theta: f64, a: [f64; 2]) {
        self.theta = theta.clamp(self.bars.0, self.bars.1);
        self.omega = 0.0;
        self.activation = [a[0].clamp(0.0, 1.0), a[1].clamp(0.0, 1.0)];
    }

    /// One step with `command` and the motor's torque. `isometric`: the wrist is held against a
    /// bar (no motion: MVT and isometric blocks). Fatigue advances by eq 8 on the activations.
    pub fn step(&mut self, command: &Command, motor: f64, isometric: bool) -> WristTorques {
        let u = [command.flexor.clamp(0.0, 1.0), command.extensor.clamp(0.0, 1.0)];
        let k = DT / ACTIVATION_TAU_S;
        for ((a, u), fatigue) in self.activation.iter_mut().zip(u).zip(&mut self.fatigue) {
            *a += k * (u - *a);
            // E is in [0, 1] and dt > 0: eq 8 cannot refuse it.
            let _ = fatigue.step(a.clamp(0.0, 1.0), DT);
        }
        let [tau_f, tau_e] = self.muscle_torques(self.activation, self.theta, self.omega);
        let motor = if motor.is_finite() { motor } else { 0.0 };
        if !isometric {
            let p = &self.p;
            let stiffness = p.stiffness_per_torque * (tau_f + tau_e);
            let damping = 2.0 * DAMPING_RATIO * ((stiffness + p.passive_stiffness) * p.inertia).sqrt();
            let noise = p.motor_noise * (tau_f + tau_e) * self.noise.step(&mut self.noise_rng);
            let torque =
                tau_e - tau_f + stiffness * (command.theta - self.theta) + damping * (command.omega - self.omega)
                    - p.passive_stiffness * self.theta
                    - p.passive_damping * self.omega
                    + motor
                    + noise;
            // Semi-implicit Euler.
            self.omega += DT * torque / p.inertia;
            self.theta += DT * self.omega;
            if self.theta < self.bars.0 || self.theta > self.bars.1 {
                self.theta = self.theta.clamp(self.bars.0, self.bars.1);
                self.omega = 0.0;
            }
        }
        WristTorques { flexor: tau_f, extensor: tau_e, motor }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn the_population_is_valid_and_reproducible() {
        let a = participants(7);
        assert_eq!(a.len(), 9);
        assert_eq!(a, participants(7));
        for p in &a {
            p.validate().unwrap();
            assert!(p.max_flexion_nm > p.max_extension_nm * 0.8, "{p:?}");
        }
        let mut bad = a[0].clone();
        bad.inertia = f64::NAN;
        assert!(matches!(bad.validate(), Err(WristError::InvalidSetting { name: "inertia", .. })));
    }

    #[test]
    fn force_velocity_is_continuous_and_bounded() {
        assert_eq!(force_velocity(0.0), 1.0);
        assert!((force_velocity(1e-9) - force_velocity(-1e-9)).abs() < 1e-6);
        assert_eq!(force_velocity(MAX_JOINT_SPEED), 0.0);
        assert!((force_velocity(-1e3) - 1.5).abs() < 1e-12);
        assert_eq!(force_length(0.0), 1.0);
        assert!((force_length(FORCE_LENGTH_WIDTH_RAD) - (-1.0f64).exp()).abs() < 1e-15);
    }

    #[test]
    fn co_contraction_stiffens_against_the_perturbation() {
        let mut p = participant(1, 0);
        p.motor_noise = 0.0;
        let amplitude = |drive: f64| {
            let mut w = Wrist::new(&p, 1).unwrap();
            let c = Command {
                flexor: drive,
                extensor: drive * p.max_flexion_nm / p.max_extension_nm,
                theta: 0.0,
                omega: 0.0,
            };
            w.place(0.0, [c.flexor, c.extensor]);
            let mut peak: f64 = 0.0;
            for k in 0..4000 {
                let t = k as f64 * DT;
                w.step(&c, 0.8 * (2.0 * core::f64::consts::PI * PERTURBATION_HZ * t).sin(), false);
                if k > 2000 {
                    peak = peak.max(w.theta.abs());
                }
            }
            peak
        };
        let (loose, stiff) = (amplitude(0.02), amplitude(0.2));
        assert!(stiff < 0.5 * loose, "{stiff} vs {loose}");
    }
}
