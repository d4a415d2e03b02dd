//! Sensor models of the Exo-Muscle as the real ones behave (Sec. II-A and III-A of the MFAC
//! paper):
//!
//! - **IMU** (VN-100): the sensor's attitude in NED as yaw, pitch, roll in degrees (3-2-1,
//!   [`EulerYpr::from_rotation`]), through an unknown mounting rotation on its segment and an
//!   unknown heading of the subject, with white noise and a slow drift (an Ornstein-Uhlenbeck
//!   rotation error per axis, updated at 10 Hz);
//! - **6-axis FT sensor** (iT-Shoe): white noise, then saturation at +-2000 N / +-40 N m and
//!   quantization to 0.5 N / 0.02 N m (range and resolution from the paper);
//! - **load cell**: white noise and 0.01 N quantization;
//! - **EMG** (vastus lateralis, 1000 Hz): band-limited Gaussian noise (white noise through a
//!   Butterworth band-pass 20-450 Hz, scaled to unit variance) whose RMS is the true activation
//!   times the subject's EMG amplitude at MVC, plus an activation-independent baseline noise.
//!   The recording chain of Fig. 5 (band-pass, rectify, 1 Hz zero-phase low-pass, MVC
//!   normalization, eq 7) recovers the activation from it.

use nalgebra::{UnitQuaternion, Vector3};

use exo_core::imu::EulerYpr;
use exo_core::kinematics::Wrench;
use exo_core::signal::{Band, SignalError, SosFilter, butter};

use crate::rng::{OrnsteinUhlenbeck, Rng};

/// IMU error model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuNoise {
    /// White noise per axis, degrees RMS.
    pub noise_deg: f64,
    /// Drift per axis (yaw, pitch, roll), degrees RMS.
    pub drift_deg: [f64; 3],
    /// Correlation time of the drift, s.
    pub drift_tau_s: f64,
}

impl ImuNoise {
    /// A VN-100-like sensor: 0.03 deg noise, drift 0.3 deg in yaw and 0.1 deg in pitch and
    /// roll with a 30 s correlation time.
    pub const VN100: Self = Self { noise_deg: 0.03, drift_deg: [0.3, 0.1, 0.1], drift_tau_s: 30.0 };
    /// An ideal sensor.
    pub const NONE: Self = Self { noise_deg: 0.0, drift_deg: [0.0; 3], drift_tau_s: 30.0 };
}

/// Rate of the drift update, Hz.
const DRIFT_RATE_HZ: f64 = 10.0;

/// One IMU on one segment.
#[derive(Debug, Clone)]
pub struct ImuModel {
    /// Sensor frame in the segment's frame (unknown to the estimator).
    mount: UnitQuaternion<f64>,
    noise: ImuNoise,
    drift: [OrnsteinUhlenbeck; 3],
    drift_every: u32,
    since_drift: u32,
    rng: Rng,
}

impl ImuModel {
    /// An IMU sampled at `rate_hz`, with its mount and noise drawn from `rng`. The mount is
    /// tilted up to 15 degrees and, except on the `root` (thigh) IMU, turned up to 40 degrees
    /// about the segment's axis: the root IMU's +x must point forward, as the estimator's
    /// layout ([`exo_core::imu::ImuLayout::forward_axis`]) says.
    pub fn new(noise: ImuNoise, rate_hz: f64, root: bool, mut rng: Rng) -> Self {
        let turn = rng.uniform_in(-40.0, 40.0).to_radians();
        let mount = UnitQuaternion::from_euler_angles(
            rng.uniform_in(-15.0, 15.0).to_radians(),
            rng.uniform_in(-15.0, 15.0).to_radians(),
            if root { 0.0 } else { turn },
        );
        let dt = 1.0 / DRIFT_RATE_HZ;
        let drift = [0, 1, 2].map(|k| OrnsteinUhlenbeck::new(noise.drift_deg[k].to_radians(), noise.drift_tau_s, dt, &mut rng));
        let drift_every = (rate_hz / DRIFT_RATE_HZ).round().max(1.0) as u32;
        Self { mount, noise, drift, drift_every, since_drift: 0, rng }
    }

    /// The mounting rotation (for tests).
    pub fn mount(&self) -> &UnitQuaternion<f64> {
        &self.mount
    }

    /// A reading for a segment at `segment_in_world` (x forward, y left, z up), the subject
    /// facing `world_to_ned` (`Rz(heading) Rx(pi)`).
    pub fn sample(&mut self, segment_in_world: &UnitQuaternion<f64>, world_to_ned: &UnitQuaternion<f64>) -> EulerYpr {
        self.since_drift += 1;
        if self.since_drift >= self.drift_every {
            self.since_drift = 0;
            for d in &mut self.drift {
                d.step(&mut self.rng);
            }
        }
        let sensor_in_ned = world_to_ned * segment_in_world * self.mount;
        let n = self.noise.noise_deg.to_radians();
        if n == 0.0 && self.noise.drift_deg == [0.0; 3] {
            return EulerYpr::from_rotation(&sensor_in_ned);
        }
        // Drift and noise are errors of the sensor's estimate of NED: a small rotation about the
        // NED axes (x north: roll-like tilt, y east: pitch-like tilt, z down: heading).
        let error = Vector3::new(
            self.drift[2].value + n * self.rng.normal(),
            self.drift[1].value + n * self.rng.normal(),
            self.drift[0].value + n * self.rng.normal(),
        );
        let measured = UnitQuaternion::from_scaled_axis(error) * sensor_in_ned;
        EulerYpr::from_rotation(&measured)
    }
}

/// Force/torque sensor range, resolution and noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WrenchSpec {
    /// Force range, +-N.
    pub force_range: f64,
    /// Torque range, +-N m.
    pub torque_range: f64,
    /// Force resolution, N (0: no quantization).
    pub force_resolution: f64,
    /// Torque resolution, N m (0: no quantization).
    pub torque_resolution: f64,
    /// Force noise, N RMS.
    pub force_noise: f64,
    /// Torque noise, N m RMS.
    pub torque_noise: f64,
}

impl WrenchSpec {
    /// The largest error the quantization of the shoe's two sensors (`ft_front`, `ft_rear`)
    /// puts on the torque of joint `joint` through eq 3 at `q`: each component off by half a
    /// resolution step, mapped by the sensor frames' Jacobians. `None` if the model lacks the
    /// joint or a frame, or `q` does not fit it. Allocates (a test oracle, not for a loop).
    pub fn quantization_bound(&self, model: &exo_core::model::LegModel, q: &[f64], joint: &str) -> Option<f64> {
        let mut data = exo_core::kinematics::KinematicsData::new(model);
        model.forward_kinematics(&mut data, q).ok()?;
        let joint = model.joint_index(joint).ok()?;
        let half = [self.force_resolution, self.force_resolution, self.force_resolution]
            .into_iter()
            .chain([self.torque_resolution; 3])
            .map(|r| 0.5 * r);
        let mut bound = 0.0;
        for frame in ["ft_front", "ft_rear"] {
            let mut j = nalgebra::Matrix6xX::zeros(model.nq());
            model.frame_jacobian(&data, model.frame_id(frame).ok()?, &mut j).ok()?;
            bound += half.clone().enumerate().map(|(i, r)| j[(i, joint)].abs() * r).sum::<f64>();
        }
        Some(bound)
    }

    /// The iT-Shoe's sensors: +-2000 N, +-40 N m, 0.5 N, 0.02 N m; low-noise semiconductor
    /// strain gauges (0.15 N, 0.005 N m RMS before quantization).
    pub const IT_SHOE: Self = Self {
        force_range: 2000.0,
        torque_range: 40.0,
        force_resolution: 0.5,
        torque_resolution: 0.02,
        force_noise: 0.15,
        torque_noise: 0.005,
    };

    /// The iT-Shoe's range and resolution without noise (quantization only).
    pub const IT_SHOE_NOISELESS: Self = Self { force_noise: 0.0, torque_noise: 0.0, ..Self::IT_SHOE };
}

/// Saturates at `range` and rounds to `resolution`.
#[inline]
pub fn saturate_quantize(v: f64, range: f64, resolution: f64) -> f64 {
    let v = v.clamp(-range, range);
    if resolution > 0.0 { ((v / resolution).round() * resolution).clamp(-range, range) } else { v }
}

/// One 6-axis sensor.
#[derive(Debug, Clone)]
pub struct WrenchModel {
    spec: WrenchSpec,
    rng: Rng,
}

impl WrenchModel {
    /// A sensor with its own noise stream.
    pub fn new(spec: WrenchSpec, rng: Rng) -> Self {
        Self { spec, rng }
    }

    /// The spec.
    pub fn spec(&self) -> &WrenchSpec {
        &self.spec
    }

    /// A reading of the true wrench `w` (NaN passes through as NaN).
    pub fn sample(&mut self, w: &Wrench) -> Wrench {
        let s = &self.spec;
        let mut out = *w;
        for (i, v) in out.iter_mut().enumerate() {
            let (noise, range, res) =
                if i < 3 { (s.force_noise, s.force_range, s.force_resolution) } else { (s.torque_noise, s.torque_range, s.torque_resolution) };
            let noisy = if noise > 0.0 { *v + noise * self.rng.normal() } else { *v };
            *v = if noisy.is_nan() { noisy } else { saturate_quantize(noisy, range, res) };
        }
        out
    }
}

/// Load cell noise and resolution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoadCellSpec {
    /// Noise, N RMS.
    pub noise: f64,
    /// Resolution, N.
    pub resolution: f64,
    /// Range, +-N.
    pub range: f64,
}

impl LoadCellSpec {
    /// A 500 N tension load cell with a 24-bit amplifier: 0.3 N noise, 0.01 N steps.
    pub const DEFAULT: Self = Self { noise: 0.3, resolution: 0.01, range: 500.0 };
}

/// The tendon's load cell.
#[derive(Debug, Clone)]
pub struct LoadCellModel {
    spec: LoadCellSpec,
    rng: Rng,
}

impl LoadCellModel {
    /// A load cell with its own noise stream.
    pub fn new(spec: LoadCellSpec, rng: Rng) -> Self {
        Self { spec, rng }
    }

    /// A reading of the true tension `f`, N.
    pub fn sample(&mut self, f: f64) -> f64 {
        let s = &self.spec;
        saturate_quantize(f + s.noise * self.rng.normal(), s.range, s.resolution)
    }
}

/// The raw EMG synthesiser.
#[derive(Debug, Clone)]
pub struct EmgSynth {
    band: SosFilter,
    /// 1 / RMS of the band-pass output for unit white noise.
    normalization: f64,
    rms_at_mvc: f64,
    baseline: f64,
    rng: Rng,
}

/// Band of the synthetic EMG, Hz.
pub const EMG_BAND_HZ: (f64, f64) = (20.0, 450.0);

impl EmgSynth {
    /// A 1000 Hz EMG of RMS `rms_at_mvc` (uV) at full activation plus `baseline` (uV RMS).
    pub fn new(rms_at_mvc: f64, baseline: f64, sample_rate_hz: f64, rng: Rng) -> Result<Self, SignalError> {
        let sos = butter(2, Band::BandPass(EMG_BAND_HZ.0, EMG_BAND_HZ.1), Some(sample_rate_hz))?;
        let mut probe = SosFilter::new(&sos);
        let mut energy = 0.0;
        // The slowest pole (20 Hz) decays within a few hundred samples.
        for k in 0..4000 {
            let y = probe.step(if k == 0 { 1.0 } else { 0.0 })?;
            energy += y * y;
        }
        Ok(Self { band: SosFilter::new(&sos), normalization: 1.0 / energy.sqrt(), rms_at_mvc, baseline, rng })
    }

    /// One raw sample (uV) for true activation `activation` in [0, 1].
    #[inline]
    pub fn sample(&mut self, activation: f64) -> f64 {
        let carrier = self.band.step(self.rng.normal()).unwrap_or(0.0) * self.normalization;
        self.rms_at_mvc * activation * carrier + self.baseline * self.rng.normal()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn saturation_and_quantization() {
        assert_eq!(saturate_quantize(2500.0, 2000.0, 0.5), 2000.0);
        assert_eq!(saturate_quantize(-41.0, 40.0, 0.02), -40.0);
        assert_eq!(saturate_quantize(10.26, 2000.0, 0.5), 10.5);
        assert_eq!(saturate_quantize(10.24, 2000.0, 0.5), 10.0);
    }

    #[test]
    fn emg_rms_follows_activation() {
        let mut e = EmgSynth::new(400.0, 0.0, 1000.0, Rng::new(1)).unwrap();
        let n = 50_000;
        let rms = |e: &mut EmgSynth, a: f64| ((0..n).map(|_| e.sample(a).powi(2)).sum::<f64>() / n as f64).sqrt();
        let r1 = rms(&mut e, 0.5);
        assert!((r1 - 200.0).abs() < 6.0, "{r1}");
        let r2 = rms(&mut e, 0.1);
        assert!((r2 - 40.0).abs() < 1.5, "{r2}");
    }

    #[test]
    fn ideal_imu_reads_the_true_attitude() {
        let mut imu = ImuModel::new(ImuNoise::NONE, 200.0, false, Rng::new(3));
        let seg = UnitQuaternion::from_euler_angles(0.1, -0.4, 0.2);
        let a0 = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.7)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let e = imu.sample(&seg, &a0);
        let want = a0 * seg * imu.mount();
        assert!(e.to_rotation().unwrap().angle_to(&want) < 1e-12);
    }
}
