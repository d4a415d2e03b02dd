//! Stale and implausible sensor detection for the supervisor: each control
//! tick's readings are checked for device errors, NaN, stale or future timestamps
//! ([`exo_hal::check::check_reading`]), values outside the sensor's plausible range, jumps no
//! body can make in one control period ([`exo_hal::check::JumpDetector`]) and IMUs stuck on one
//! value ([`exo_hal::check::StuckDetector`]). The result is [`fault`] bits. Allocation-free.
//! Implements no equation; it guards the inputs of eqs 1-6.

use core::time::Duration;

use exo_core::imu::EulerYpr;
use exo_hal::check::{CheckError, JumpDetector, StuckDetector, check_reading};
use exo_hal::{ActuatorState, ErrorKind, Stamped};

use exo_record::{DeviceStatus, fault};

/// `[checks]`: the plausibility thresholds of [`SensorChecks`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CheckSettings {
    /// Oldest usable reading, ms. Default 20.
    pub max_age_ms: f64,
    /// Largest IMU angle step between control ticks, deg. Default 30.
    pub imu_jump_deg: f64,
    /// Largest wrench step between control ticks (any component, N or N m). Default 300.
    pub wrench_jump: f64,
    /// Largest load cell step between control ticks, N. Default 60.
    pub load_cell_jump_n: f64,
    /// Plausible load cell range, N: [-load_cell_max_n / 10, load_cell_max_n]. Default 400.
    pub load_cell_max_n: f64,
    /// Plausible wrench range (any component). Default 2000.
    pub wrench_max: f64,
    /// Consecutive identical IMU readings that mean a frozen IMU. Default 5.
    pub imu_stuck_ticks: u32,
    /// Consecutive identical wrench or load cell readings that mean a frozen sensor. Default
    /// 100 (1 s). They are quantized, so they repeat at rest: the iT-shoe's 0.5 N steps are
    /// wider than its 0.15 N noise, and a still foot repeats all six channels from one tick to
    /// the next with a probability of up to about 0.64, so 25 repeats came by chance about once
    /// in 70 000 ticks (an unassisted static squat faulted after 50 s) and 100 come about once
    /// in 1e19.
    pub value_stuck_ticks: u32,
}

impl Default for CheckSettings {
    fn default() -> Self {
        Self {
            max_age_ms: 20.0,
            imu_jump_deg: 30.0,
            wrench_jump: 300.0,
            load_cell_jump_n: 60.0,
            load_cell_max_n: 400.0,
            wrench_max: 2000.0,
            imu_stuck_ticks: 5,
            value_stuck_ticks: 100,
        }
    }
}

impl CheckSettings {
    /// The staleness limit.
    pub fn max_age(&self) -> Duration {
        Duration::from_secs_f64(self.max_age_ms / 1e3)
    }
}

/// One reading of a tick: the value, its timestamp and, if the device failed, the kind of its
/// error (a code only where it is written into a record or onto the loop link).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Reading<T> {
    /// The value (meaningless when `error` is set).
    pub value: T,
    /// When it was sampled, on the device clock.
    pub timestamp: Duration,
    /// `None`: the device answered; else what kind of failure it reported.
    pub error: Option<ErrorKind>,
}

impl<T: Copy + Default> Reading<T> {
    /// A reading the device gave at `timestamp`.
    pub fn ok(value: T, timestamp: Duration) -> Self {
        Self { value, timestamp, error: None }
    }

    /// From a device's answer.
    pub fn from_result<E: exo_hal::Error>(r: Result<Stamped<T>, E>) -> Self {
        match r {
            Ok(s) => Self::ok(s.value, s.timestamp),
            Err(e) => Self { value: T::default(), timestamp: Duration::ZERO, error: Some(e.kind()) },
        }
    }
}

/// Every reading of one control tick, as the device traits (or a replayed log) gave them.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorFrame {
    /// Time of the tick on the device clock.
    pub now: Duration,
    /// The four IMUs in layout order (thigh, calf, rear shoe, front shoe).
    pub imus: [Reading<EulerYpr>; 4],
    /// Front FT sensor, `[f; tau]`.
    pub wrench_front: Reading<[f64; 6]>,
    /// Rear FT sensor.
    pub wrench_rear: Reading<[f64; 6]>,
    /// Load cell, N.
    pub load_cell: Reading<f64>,
    /// The drive's state.
    pub actuator: Reading<ActuatorState>,
}

/// A reading's device status as records and the loop link store it ([`DeviceStatus`]).
pub(crate) fn status_code<T>(r: &Reading<T>) -> u8 {
    u8::from(DeviceStatus::from(r.error))
}

/// The error kind of a stored device status; an unknown code reads as [`ErrorKind::Other`].
pub(crate) fn error_of_status(code: u8) -> Option<ErrorKind> {
    DeviceStatus::try_from(code).map_or(Some(ErrorKind::Other), DeviceStatus::error_kind)
}

fn device_bits(error: Option<ErrorKind>) -> u32 {
    match error {
        None => 0,
        // The sensor is gone.
        Some(ErrorKind::Timeout | ErrorKind::Disconnected | ErrorKind::BusOff) => fault::SENSOR_LOST,
        Some(_) => fault::IMPLAUSIBLE_SENSOR,
    }
}

fn check_bits<T: exo_hal::check::Finite + Copy>(r: &Reading<T>, now: Duration, max_age: Duration) -> u32 {
    match check_reading::<T, ErrorKind>(&Stamped::new(r.timestamp, r.value), now, max_age) {
        Ok(()) => 0,
        Err(CheckError::Stale { .. } | CheckError::FromFuture { .. }) => fault::STALE_SENSOR,
        Err(_) => fault::IMPLAUSIBLE_SENSOR,
    }
}

/// Fault bits of one reading: the device's error, else NaN, stale or future-dated.
pub(crate) fn reading_bits<T: exo_hal::check::Finite + Copy>(r: &Reading<T>, now: Duration, max_age: Duration) -> u32 {
    if r.error.is_some() { device_bits(r.error) } else { check_bits(r, now, max_age) }
}

/// The checks' state (last accepted values, repeat counters).
#[derive(Debug, Clone)]
pub struct SensorChecks {
    settings: CheckSettings,
    max_age: Duration,
    imu_jump: [JumpDetector<EulerYpr>; 4],
    imu_stuck: [StuckDetector<EulerYpr>; 4],
    wrench_jump: [JumpDetector<f64>; 12],
    wrench_stuck: [StuckDetector<[f64; 6]>; 2],
    load_jump: JumpDetector<f64>,
    load_stuck: StuckDetector<f64>,
    /// Measured tension above which the cable pulls harder than the limits allow, N.
    over_tension_n: f64,
    /// Whether the motor was enabled on the last tick ([`Self::set_motor_enabled`]).
    motor_enabled: bool,
    /// Which sensor raised the last fault (index of [`exo_record::sensor::NAMES`]).
    last_culprit: Option<usize>,
}

impl SensorChecks {
    /// Checks with the `[checks]` thresholds; a measured tension above `over_tension_n` is an
    /// actuator fault.
    pub fn new(settings: CheckSettings, over_tension_n: f64) -> Self {
        Self {
            settings,
            over_tension_n,
            motor_enabled: true,
            max_age: settings.max_age(),
            imu_jump: [JumpDetector::new(settings.imu_jump_deg); 4],
            imu_stuck: [StuckDetector::new(settings.imu_stuck_ticks); 4],
            wrench_jump: [JumpDetector::new(settings.wrench_jump); 12],
            wrench_stuck: [StuckDetector::new(settings.value_stuck_ticks); 2],
            load_jump: JumpDetector::new(settings.load_cell_jump_n),
            load_stuck: StuckDetector::new(settings.value_stuck_ticks),
            last_culprit: None,
        }
    }

    /// Forgets the last accepted values (after a reset).
    pub fn reset(&mut self) {
        *self = Self::new(self.settings, self.over_tension_n);
    }

    /// The sensor that raised the last fault, by index of [`exo_record::sensor::NAMES`].
    pub fn last_culprit(&self) -> Option<usize> {
        self.last_culprit
    }

    /// Tells the checks whether the motor is driven (from the last tick's decision).
    pub fn set_motor_enabled(&mut self, enabled: bool) {
        self.motor_enabled = enabled;
    }

    /// The fault bits of `frame` (0: every reading usable). `load_cell_used`: whether the load
    /// cell feeds this tick.
    pub fn check(&mut self, frame: &SensorFrame) -> u32 {
        let now = frame.now;
        let mut all = 0;
        fn note(culprit: &mut Option<usize>, bits: u32, index: usize, all: &mut u32) {
            if bits != 0 && *all == 0 {
                *culprit = Some(index);
            }
            *all |= bits;
        }
        for k in 0..4 {
            let r = &frame.imus[k];
            let mut bits = reading_bits(r, now, self.max_age);
            if bits != 0 {
                // The knee may move while an IMU is gone: compare with what comes back, not
                // with the last reading before the dropout.
                self.imu_jump[k] = JumpDetector::new(self.settings.imu_jump_deg);
            }
            if bits == 0 {
                let v = r.value;
                let in_range = v.pitch_deg.abs() <= 90.0 && v.roll_deg.abs() <= 180.0 && v.yaw_deg.abs() <= 180.0;
                let stuck = self.imu_stuck[k].update(v);
                let jumped = self.imu_jump[k].update(v);
                if !in_range || stuck || jumped {
                    bits = fault::IMPLAUSIBLE_SENSOR;
                }
            }
            note(&mut self.last_culprit, bits, k, &mut all);
        }
        for (j, r) in [frame.wrench_front, frame.wrench_rear].iter().enumerate() {
            let mut bits = device_bits(r.error);
            if bits == 0 {
                let w = exo_core::kinematics::Wrench::from_column_slice(&r.value);
                bits = check_bits(&Reading::ok(w, r.timestamp), now, self.max_age);
            }
            if bits == 0 {
                let mut bad = self.wrench_stuck[j].update(r.value);
                for (i, &v) in r.value.iter().enumerate() {
                    // Every detector sees every reading (no short-circuit), so their state stays current.
                    let jumped = self.wrench_jump[6 * j + i].update(v);
                    bad |= jumped || v.abs() > self.settings.wrench_max;
                }
                if bad {
                    bits = fault::IMPLAUSIBLE_SENSOR;
                }
            }
            note(&mut self.last_culprit, bits, 4 + j, &mut all);
        }
        let r = &frame.load_cell;
        let mut bits = reading_bits(r, now, self.max_age);
        if bits != 0 || !self.motor_enabled {
            // After a dropout, or with the motor off (the cable goes slack by tens of N in a
            // tick), a step of the tension is no sign of a broken load cell.
            self.load_jump = JumpDetector::new(self.settings.load_cell_jump_n);
        }
        if bits == 0 {
            let max = self.settings.load_cell_max_n;
            let jumped = self.load_jump.update(r.value);
            let stuck = self.load_stuck.update(r.value);
            if jumped || stuck || r.value > max || r.value < -0.1 * max {
                bits = fault::IMPLAUSIBLE_SENSOR;
            } else if r.value > self.over_tension_n {
                // A plausible reading, but more tension on the knee than the limits allow.
                bits = fault::ACTUATOR;
            }
        }
        note(&mut self.last_culprit, bits, 6, &mut all);
        let a = &frame.actuator;
        let bits = if a.error.is_some() || !a.value.faults.is_empty() { fault::ACTUATOR } else { 0 };
        note(&mut self.last_culprit, bits, 7, &mut all);
        all
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn good(t: Duration) -> SensorFrame {
        let mut f = SensorFrame { now: t, ..SensorFrame::default() };
        for (k, imu) in f.imus.iter_mut().enumerate() {
            *imu = Reading { value: EulerYpr::new(10.0 + k as f64, 1.0 + t.as_secs_f64(), 2.0), timestamp: t, error: None };
        }
        f.wrench_front = Reading { value: [0.0, 0.0, 300.0, 0.0, 0.0, 0.0], timestamp: t, error: None };
        f.wrench_rear = f.wrench_front;
        f.load_cell = Reading { value: 5.0, timestamp: t, error: None };
        f.actuator = Reading { value: ActuatorState::default(), timestamp: t, error: None };
        f
    }

    #[test]
    fn each_kind_of_bad_reading_raises_its_bit() {
        let mut c = SensorChecks::new(CheckSettings::default(), 216.0);
        let t = Duration::from_millis(100);
        assert_eq!(c.check(&good(t)), 0);
        let mut f = good(t + Duration::from_millis(10));
        f.imus[2].value.pitch_deg = f64::NAN;
        assert_eq!(c.check(&f), fault::IMPLAUSIBLE_SENSOR);
        assert_eq!(c.last_culprit(), Some(2));
        let mut f = good(t + Duration::from_millis(20));
        f.load_cell.timestamp = Duration::from_millis(50);
        assert_eq!(c.check(&f), fault::STALE_SENSOR);
        let mut f = good(t + Duration::from_millis(30));
        f.wrench_rear.error = Some(ErrorKind::Timeout);
        assert_eq!(c.check(&f), fault::SENSOR_LOST);
        let mut f = good(t + Duration::from_millis(40));
        f.wrench_front.value[2] += 1000.0;
        assert_eq!(c.check(&f), fault::IMPLAUSIBLE_SENSOR, "a jump");
        let mut f = good(t + Duration::from_millis(50));
        f.load_cell.value = 1e4;
        assert_eq!(c.check(&f), fault::IMPLAUSIBLE_SENSOR, "out of range");
        let mut f = good(t + Duration::from_millis(60));
        f.actuator.value.faults = exo_hal::FaultFlags::OVER_CURRENT;
        assert_eq!(c.check(&f), fault::ACTUATOR);
        assert_eq!(c.check(&good(t + Duration::from_millis(70))), 0, "good readings pass again");
    }

    #[test]
    fn a_frozen_imu_is_flagged() {
        let mut c = SensorChecks::new(CheckSettings::default(), 216.0);
        let mut f = good(Duration::from_millis(10));
        let mut bits = 0;
        for k in 0..6u64 {
            f.now = Duration::from_millis(10 + 10 * k);
            for imu in &mut f.imus {
                imu.timestamp = f.now;
            }
            f.wrench_front.timestamp = f.now;
            f.wrench_rear.timestamp = f.now;
            f.load_cell.timestamp = f.now;
            bits |= c.check(&f);
        }
        assert_eq!(bits, fault::IMPLAUSIBLE_SENSOR);
    }
}
