//! The virtual subject: a scaled lower limb and the hidden physiology that turns the knee's
//! internal torque into quadriceps activation, and activation into fatigue.
//!
//! # Body
//!
//! The leg below the knee is the template URDF scaled to the subject's height and mass after de
//! Leva (1996) ([`exo_core::scaling`], Sec. II-A of the MFAC paper). When the Exo-Muscle is not
//! worn (the training sessions of Sec. III-A) the device link's mass is removed from the model,
//! as the paper does; when it is worn (Sec. III-C) its mass stays. The body above the knee is
//! the rest of the body mass; it and any carried load stand on the leg (see [`super::body`]).
//!
//! # Physiology (hidden from the controller)
//!
//! The quadriceps carry the knee's internal extension moment `tau_hat` (eq 4). With knee
//! flexion `theta` (degrees below):
//!
//! ```text
//! r_q(theta) = lambda * (r_base + r_peak * exp(-((theta - theta_r) / w_r)^2))   patellar-tendon moment arm
//! f_l(theta) = max(0.3, exp(-((theta - theta_opt) / w_l)^2))                  force-length factor
//! u          = max(tau_hat, 0) / (r_q f_l F_max)                                  force demand, 0..1
//! M_0        = m_0 + (1 - m_0) * min(u, 1)^p * (1 - k_v * dtheta/dt)             concentric costs more
//!            + c_f * max(-tau_hat, 0) / (r_q F_max)                               co-contraction against flexion moments
//! M          = M_0 * (1 + n(t))                                                   physiological fluctuation (OU)
//! ```
//!
//! clamped to [0, 1]. The moment-arm curve has the literature's shape (about 4-5 cm, peaking
//! between 20 and 60 degrees of flexion and falling towards deep flexion, e.g. Krevolin et al.,
//! J. Biomech. 37, 2004); the force-length factor peaks at 60-80 degrees. The exponent `p > 1` is
//! the curvilinear EMG-force relation of large muscles (EMG rising faster than force), so the map
//! from (torque, angle) to activation is nonlinear and differs between subjects: that is what
//! the GPR of Sec. II-C has to learn.
//!
//! The fluctuation `n(t)` is the slow wander of the neural drive, the part of it that makes a
//! held contraction's force unsteady (force fluctuations are the low-pass filtered common drive
//! of the motor units: Negro, Holobar and Farina, J. Physiol. 587, 2009). It is signal-dependent,
//! as motor noise is: its standard deviation grows in proportion to the drive (Harris and
//! Wolpert, Nature 394, 1998; Jones, Hamilton and Wolpert, J. Neurophysiol. 88, 2002), and the
//! quadriceps' force variability grows with the contraction level (Christou, Grossman and
//! Carlton, J. Mot. Behav. 34, 2002). Its size is the force's steadiness carried through the
//! EMG-force exponent: held submaximal knee-extension forces of young adults vary by a few per
//! cent (Tracy and Enoka, J. Appl. Physiol. 92, 2002), and with `M ~ F^p` the drive's relative
//! fluctuation is `p` times the force's, so 2-3.5 % for the presets (ours within that range).
//! The EMG's own amplitude variability at a steady drive (a random interference signal) is
//! separate: the raw EMG synthesis ([`crate::sensors`]) draws it.
//!
//! # Fatigue
//!
//! True fatigue `V` follows eq 8 with the subject's own `C_F`, `R` and `M_th`, driven by the true
//! activation ([`exo_core::fatigue::FatigueModel`]). As in the paper's model, fatigue does not
//! change the activation a torque needs by default (`E` independent of `V`);
//! [`Physiology::fatigue_capacity_loss`] > 0 lets fatigue reduce the available force instead
//! (`F_max (1 - loss V)`), so the same torque takes more activation as the subject tires.

use exo_core::fatigue::{FatigueError, FatigueParams};
use exo_core::model::LegModel;
use exo_core::scaling::{ScalingConfig, ScalingError, SubjectBody, scale_robot};

use crate::rng::{OrnsteinUhlenbeck, Rng};

/// Errors building a subject; each names the field and the value.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SubjectError {
    /// A physiology parameter out of its domain.
    #[error("subject physiology {name} must be {expected}, got {value}")]
    InvalidParameter {
        /// The field of [`Physiology`].
        name: &'static str,
        /// The value.
        value: f64,
        /// Its domain.
        expected: &'static str,
    },
    /// A subject id that is not 1-32 characters of `[A-Za-z0-9_-]`.
    #[error("subject id {id:?} must be 1-32 characters of [A-Za-z0-9_-]")]
    InvalidId {
        /// The id.
        id: String,
    },
    /// The leg could not be scaled (height or mass out of range, bad template).
    #[error(transparent)]
    Scaling(#[from] ScalingError),
    /// The fatigue parameters are invalid.
    #[error(transparent)]
    Fatigue(#[from] FatigueError),
    /// The template has no link named `knee_device` to remove when the device is not worn.
    #[error("template URDF has no link '{link}' (the Exo-Muscle's mass) to remove when the device is not worn")]
    MissingDeviceLink {
        /// The link name looked for.
        link: String,
    },
    /// The template is not a URDF.
    #[error("template URDF: {0}")]
    Template(String),
    /// The scaled model does not compile.
    #[error("scaled leg model: {0}")]
    Model(#[from] exo_core::model::ModelError),
}

/// The paper's three subjects (Sec. III).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Preset {
    /// S1: 1.89 m, 90 kg.
    S1,
    /// S2: 1.74 m, 72 kg.
    S2,
    /// S3: 1.76 m, 70 kg.
    S3,
}

impl Preset {
    /// Parses `s1`, `s2`, `s3` (any case).
    pub fn parse(name: &str) -> Option<Self> {
        match name.to_ascii_lowercase().as_str() {
            "s1" => Some(Self::S1),
            "s2" => Some(Self::S2),
            "s3" => Some(Self::S3),
            _ => None,
        }
    }

    /// The preset's id (`s1`, ...).
    pub fn id(self) -> &'static str {
        match self {
            Self::S1 => "s1",
            Self::S2 => "s2",
            Self::S3 => "s3",
        }
    }

    /// Height and mass from the paper.
    pub fn body(self) -> SubjectBody {
        match self {
            Self::S1 => SubjectBody::new(1.89, 90.0),
            Self::S2 => SubjectBody::new(1.74, 72.0),
            Self::S3 => SubjectBody::new(1.76, 70.0),
        }
    }
}

/// The hidden physiology of a subject (see the module doc for the equations).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Physiology {
    /// Maximal quadriceps force `F_max`, N.
    pub max_muscle_force: f64,
    /// Constant part of the patellar-tendon moment arm `r_base`, m (for a 1.75 m subject).
    pub moment_arm_base: f64,
    /// Height of the moment-arm peak above `r_base`, m (for a 1.75 m subject).
    pub moment_arm_peak: f64,
    /// Knee flexion of the moment-arm peak `theta_r`, degrees.
    pub moment_arm_peak_deg: f64,
    /// Width `w_r` of the moment-arm peak, degrees.
    pub moment_arm_width_deg: f64,
    /// Knee flexion of the best force-length `theta_opt`, degrees.
    pub optimal_flexion_deg: f64,
    /// Width `w_l` of the force-length curve, degrees.
    pub force_length_width_deg: f64,
    /// EMG-force exponent `p` (>= 1; 1 is linear).
    pub activation_exponent: f64,
    /// Co-contraction baseline `m_0` (activation at zero torque).
    pub co_contraction: f64,
    /// Co-contraction gain `c_f` against knee flexion moments.
    pub flexion_co_contraction: f64,
    /// Velocity gain `k_v`, s/rad: extending under load (concentric) costs more.
    pub velocity_gain: f64,
    /// Relative standard deviation (coefficient of variation) of the physiological fluctuation
    /// `n(t)`: the activation is `M_0 (1 + n(t))`.
    pub activation_fluctuation_cv: f64,
    /// Correlation time of `n(t)`, s.
    pub activation_fluctuation_tau: f64,
    /// Fatigue constant `C_F` of eq 8, s.
    pub c_f: f64,
    /// Recovery rate `R` of eq 8.
    pub recovery_rate: f64,
    /// Activation threshold `M_th` of eq 8.
    pub m_th: f64,
    /// Fraction of `F_max` lost at `V = 1` (0: the paper's model, activation independent of
    /// fatigue).
    pub fatigue_capacity_loss: f64,
    /// EMG amplitude (RMS at the electrode) at full activation, uV.
    pub emg_rms_at_mvc_uv: f64,
    /// RMS of the activation-independent EMG baseline noise (electrode and amplifier), uV.
    pub emg_baseline_uv: f64,
}

impl Physiology {
    /// The physiology of a preset subject: fixed values, different per subject.
    pub fn preset(preset: Preset) -> Self {
        let base = Self {
            max_muscle_force: 6000.0,
            moment_arm_base: 0.030,
            moment_arm_peak: 0.018,
            moment_arm_peak_deg: 40.0,
            moment_arm_width_deg: 50.0,
            optimal_flexion_deg: 70.0,
            force_length_width_deg: 70.0,
            activation_exponent: 1.3,
            co_contraction: 0.03,
            flexion_co_contraction: 0.3,
            velocity_gain: 0.08,
            activation_fluctuation_cv: 0.025,
            activation_fluctuation_tau: 1.0,
            c_f: 15.0,
            recovery_rate: exo_core::fatigue::DEFAULT_RECOVERY_RATE,
            m_th: 0.08,
            fatigue_capacity_loss: 0.0,
            emg_rms_at_mvc_uv: 400.0,
            emg_baseline_uv: 4.0,
        };
        match preset {
            // C_F such that an unassisted static squat reaches V = 0.8 after about 70 s, as S1 did
            // in Sec. III-C (66.95 s).
            Preset::S1 => Self {
                max_muscle_force: 6800.0,
                moment_arm_peak_deg: 35.0,
                activation_exponent: 1.25,
                c_f: 10.0,
                ..base
            },
            Preset::S2 => Self {
                max_muscle_force: 5200.0,
                moment_arm_peak: 0.016,
                moment_arm_peak_deg: 50.0,
                optimal_flexion_deg: 62.0,
                activation_exponent: 1.45,
                co_contraction: 0.045,
                activation_fluctuation_cv: 0.035,
                c_f: 13.0,
                emg_rms_at_mvc_uv: 320.0,
                ..base
            },
            Preset::S3 => Self {
                max_muscle_force: 5600.0,
                moment_arm_base: 0.032,
                moment_arm_peak_deg: 28.0,
                moment_arm_width_deg: 60.0,
                optimal_flexion_deg: 78.0,
                activation_exponent: 1.15,
                co_contraction: 0.025,
                velocity_gain: 0.12,
                activation_fluctuation_cv: 0.02,
                c_f: 17.0,
                emg_rms_at_mvc_uv: 460.0,
                ..base
            },
        }
    }

    /// A physiology for any subject, drawn from `seed` within literature-plausible ranges, with
    /// the muscle force scaled to the body mass.
    pub fn from_seed(body: &SubjectBody, seed: u64) -> Self {
        let mut r = Rng::stream(seed, 0x05AB_7EC7);
        let base = Self::preset(Preset::S2);
        Self {
            max_muscle_force: 75.0 * body.mass_kg * r.uniform_in(0.85, 1.15),
            moment_arm_base: r.uniform_in(0.027, 0.034),
            moment_arm_peak: r.uniform_in(0.013, 0.021),
            moment_arm_peak_deg: r.uniform_in(20.0, 60.0),
            moment_arm_width_deg: r.uniform_in(40.0, 65.0),
            optimal_flexion_deg: r.uniform_in(55.0, 85.0),
            force_length_width_deg: r.uniform_in(60.0, 80.0),
            activation_exponent: r.uniform_in(1.1, 1.5),
            co_contraction: r.uniform_in(0.02, 0.05),
            flexion_co_contraction: r.uniform_in(0.2, 0.4),
            velocity_gain: r.uniform_in(0.04, 0.14),
            activation_fluctuation_cv: r.uniform_in(0.015, 0.04),
            c_f: r.uniform_in(12.0, 20.0),
            emg_rms_at_mvc_uv: r.uniform_in(250.0, 500.0),
            ..base
        }
    }

    /// The activation's slow fluctuation `n(t)` sampled every `dt` s, started from its
    /// stationary distribution (one draw from `rng`).
    pub fn activation_fluctuation(&self, dt: f64, rng: &mut Rng) -> OrnsteinUhlenbeck {
        OrnsteinUhlenbeck::new(self.activation_fluctuation_cv, self.activation_fluctuation_tau, dt, rng)
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), SubjectError> {
        let checks: [(&'static str, f64, f64, f64, &'static str); 19] = [
            ("max_muscle_force", self.max_muscle_force, 100.0, 50_000.0, "in [100, 50000] N"),
            ("moment_arm_base", self.moment_arm_base, 0.005, 0.1, "in [0.005, 0.1] m"),
            ("moment_arm_peak", self.moment_arm_peak, 0.0, 0.1, "in [0, 0.1] m"),
            ("moment_arm_peak_deg", self.moment_arm_peak_deg, 0.0, 120.0, "in [0, 120] degrees"),
            ("moment_arm_width_deg", self.moment_arm_width_deg, 5.0, 500.0, "in [5, 500] degrees"),
            ("optimal_flexion_deg", self.optimal_flexion_deg, 0.0, 120.0, "in [0, 120] degrees"),
            ("force_length_width_deg", self.force_length_width_deg, 5.0, 500.0, "in [5, 500] degrees"),
            ("activation_exponent", self.activation_exponent, 1.0, 3.0, "in [1, 3]"),
            ("co_contraction", self.co_contraction, 0.0, 0.5, "in [0, 0.5]"),
            ("flexion_co_contraction", self.flexion_co_contraction, 0.0, 2.0, "in [0, 2]"),
            ("velocity_gain", self.velocity_gain, 0.0, 0.5, "in [0, 0.5] s/rad"),
            ("activation_fluctuation_cv", self.activation_fluctuation_cv, 0.0, 0.2, "in [0, 0.2]"),
            ("activation_fluctuation_tau", self.activation_fluctuation_tau, 0.001, 100.0, "in [0.001, 100] s"),
            ("c_f", self.c_f, 0.1, 10_000.0, "in [0.1, 10000] s"),
            ("recovery_rate", self.recovery_rate, 0.0, 100.0, "in [0, 100]"),
            ("m_th", self.m_th, 0.0, 1.0, "in [0, 1]"),
            ("fatigue_capacity_loss", self.fatigue_capacity_loss, 0.0, 0.9, "in [0, 0.9]"),
            ("emg_rms_at_mvc_uv", self.emg_rms_at_mvc_uv, 1.0, 1.0e5, "in [1, 100000] uV"),
            ("emg_baseline_uv", self.emg_baseline_uv, 0.0, 1.0e4, "in [0, 10000] uV"),
        ];
        for (name, value, lo, hi, expected) in checks {
            if !(value.is_finite() && lo <= value && value <= hi) {
                return Err(SubjectError::InvalidParameter { name, value, expected });
            }
        }
        Ok(())
    }
}

/// A subject: id, body and physiology.
#[derive(Debug, Clone, PartialEq)]
pub struct SubjectSpec {
    /// Identifier written into recordings (`[A-Za-z0-9_-]{1,32}`).
    pub id: String,
    /// Height and mass.
    pub body: SubjectBody,
    /// Hidden physiology.
    pub physiology: Physiology,
}

impl SubjectSpec {
    /// One of the paper's subjects.
    pub fn preset(preset: Preset) -> Self {
        Self { id: preset.id().to_owned(), body: preset.body(), physiology: Physiology::preset(preset) }
    }

    /// Any subject; its physiology comes from `seed` ([`Physiology::from_seed`]).
    pub fn custom(id: &str, body: SubjectBody, seed: u64) -> Self {
        Self { id: id.to_owned(), body, physiology: Physiology::from_seed(&body, seed) }
    }

    /// The seed of this subject's random streams in a run with seed `seed`: the run's seed mixed
    /// with the id (FNV-1a), so that two subjects of one run fluctuate, move and are sensed
    /// independently, as two people in a lab do, and each is the same in every run of `seed`.
    pub fn stream_seed(&self, seed: u64) -> u64 {
        subject_stream_seed(&self.id, seed)
    }

    /// Checks the id and the physiology (height and mass are checked by the scaling).
    pub fn validate(&self) -> Result<(), SubjectError> {
        let ok = (1..=32).contains(&self.id.len())
            && self.id.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        if !ok {
            return Err(SubjectError::InvalidId { id: self.id.clone() });
        }
        self.physiology.validate()
    }
}

/// [`SubjectSpec::stream_seed`] of the subject with id `id`.
pub fn subject_stream_seed(id: &str, seed: u64) -> u64 {
    let fnv = id.bytes().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3));
    seed ^ fnv
}

/// The link of the template that carries the Exo-Muscle's mass.
pub const DEVICE_LINK: &str = "knee_device";

/// The subject's leg model from the template: scaled, and without the device's mass unless
/// `device_worn`. Also returns the scale factor `lambda = H / H_template`.
pub fn leg_model(template_urdf: &str, body: &SubjectBody, device_worn: bool) -> Result<(LegModel, f64), SubjectError> {
    exo_core::model::check_urdf_text(template_urdf).map_err(|e| SubjectError::Template(e.to_string()))?;
    let template = urdf_rs::read_from_string(template_urdf).map_err(|e| SubjectError::Template(e.to_string()))?;
    let config = ScalingConfig::default();
    let mut robot = scale_robot(&template, body, &config)?;
    if !device_worn {
        let link = robot
            .links
            .iter_mut()
            .find(|l| l.name == DEVICE_LINK)
            .ok_or_else(|| SubjectError::MissingDeviceLink { link: DEVICE_LINK.to_owned() })?;
        link.inertial.mass.value = 0.0;
        let i = &mut link.inertial.inertia;
        (i.ixx, i.ixy, i.ixz, i.iyy, i.iyz, i.izz) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    }
    let model = LegModel::from_urdf(&robot)?;
    Ok((model, body.height_m / config.template_subject.height_m))
}

/// The activation map of one subject, ready to evaluate (allocation-free).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActivationMap {
    p: Physiology,
    lambda: f64,
}

impl ActivationMap {
    /// The map of `physiology` for a subject `lambda` times the template's height.
    pub fn new(physiology: Physiology, lambda: f64) -> Self {
        Self { p: physiology, lambda }
    }

    /// The physiology.
    pub fn physiology(&self) -> &Physiology {
        &self.p
    }

    /// Quadriceps (patellar-tendon) moment arm at knee flexion `theta` (rad), m.
    pub fn moment_arm(&self, theta: f64) -> f64 {
        let d = (theta.to_degrees() - self.p.moment_arm_peak_deg) / self.p.moment_arm_width_deg;
        self.lambda * (self.p.moment_arm_base + self.p.moment_arm_peak * (-d * d).exp())
    }

    /// Force-length factor at knee flexion `theta` (rad), in [0.3, 1].
    pub fn force_length(&self, theta: f64) -> f64 {
        let d = (theta.to_degrees() - self.p.optimal_flexion_deg) / self.p.force_length_width_deg;
        (-d * d).exp().max(0.3)
    }

    /// The maximal isometric knee-extension moment at `theta` (rad), N m.
    pub fn max_extension_moment(&self, theta: f64) -> f64 {
        self.moment_arm(theta) * self.force_length(theta) * self.p.max_muscle_force
    }

    /// The activation (without the fluctuation `n(t)`, unclamped above) the muscles need for
    /// internal knee torque `tau_hat` (N m) at flexion `theta` (rad) and flexion rate
    /// `theta_dot` (rad/s), with fatigue index `v`.
    pub fn activation(&self, tau_hat: f64, theta: f64, theta_dot: f64, v: f64) -> f64 {
        let p = &self.p;
        let capacity = 1.0 - p.fatigue_capacity_loss * v;
        let r = self.moment_arm(theta);
        let demand = (tau_hat.max(0.0) / (r * self.force_length(theta) * p.max_muscle_force * capacity)).min(1.0);
        let velocity = (1.0 - p.velocity_gain * theta_dot).clamp(0.7, 1.3);
        let drive = (1.0 - p.co_contraction) * demand.powf(p.activation_exponent) * velocity;
        let antagonist = p.flexion_co_contraction * (-tau_hat).max(0.0) / (r * p.max_muscle_force);
        p.co_contraction + drive + antagonist
    }

    /// The internal knee torque (N m) an isometric contraction at flexion `theta` (rad) produces
    /// with activation `drive` (without the fluctuation `n(t)`) and fatigue index `v`: the inverse
    /// of [`ActivationMap::activation`] at rest (`theta_dot = 0`) for extension moments, 0 below
    /// the co-contraction baseline. What a dynamometer measures in an endurance trial.
    pub fn isometric_torque(&self, drive: f64, theta: f64, v: f64) -> f64 {
        let p = &self.p;
        let share = ((drive - p.co_contraction) / (1.0 - p.co_contraction)).clamp(0.0, 1.0);
        let demand = share.powf(1.0 / p.activation_exponent);
        let capacity = 1.0 - p.fatigue_capacity_loss * v;
        demand * self.moment_arm(theta) * self.force_length(theta) * p.max_muscle_force * capacity
    }

    /// The fatigue parameters of eq 8.
    pub fn fatigue_params(&self) -> Result<FatigueParams, FatigueError> {
        FatigueParams::new(self.p.c_f, self.p.recovery_rate, self.p.m_th)
    }
}

/// The activation `M_0 (1 + n)` of the drive `m0` under the fluctuation `n`
/// ([`Physiology::activation_fluctuation`]), clamped to [0, 1].
pub fn fluctuated(m0: f64, n: f64) -> f64 {
    (m0 * (1.0 + n)).clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn isometric_torque_inverts_the_activation_map() {
        for preset in [Preset::S1, Preset::S2, Preset::S3] {
            let map = ActivationMap::new(Physiology::preset(preset), 1.05);
            let theta = 60f64.to_radians();
            for drive in [0.1, 0.3, 0.6, 0.9] {
                let tau = map.isometric_torque(drive, theta, 0.0);
                assert!(tau > 0.0);
                assert!((map.activation(tau, theta, 0.0, 0.0) - drive).abs() < 1e-12, "{preset:?} {drive}");
            }
            assert_eq!(map.isometric_torque(0.0, theta, 0.0), 0.0);
        }
    }
}
