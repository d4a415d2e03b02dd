//! One control tick's signals, as a fixed-size plain-old-data record.
//!
//! The 100 Hz tick (Fig. 4 and Fig. 6 of the MFAC paper) fills one [`TickRecord`]: joint state
//! (eq 1), shoe wrenches (eq 2), knee torques (eqs 3-6), estimated activation and its confidence
//! (eq 18), fatigue state (eq 8), the MFAC plan (eqs 19-30), the force loop's measurements,
//! supervisor state and loop timing. It is `#[repr(C)]`, `Copy` and contains no pointers, so it
//! can be handed through a pre-allocated queue without allocating and published over shared
//! memory as is (iceoryx2 zero-copy). Horizons are stored in fixed arrays of
//! [`MAX_HORIZON`] entries with their length beside them.

use iceoryx2::prelude::ZeroCopySend;

/// Largest MFAC horizon a record can hold (the MFAC settings accept N up to this).
pub const MAX_HORIZON: usize = 64;
/// Joints of the leg model a record can hold (eq 1 has five).
pub const MAX_JOINTS: usize = 8;

/// The branch of eq 8 in use.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FatigueModeCode {
    /// `E < M_th`: recovery.
    #[default]
    Recovery = 0,
    /// `E >= M_th`: fatigue.
    Fatigue = 1,
}

/// The supervisor's state (issue 6: start-up, calibrating, assisting, fault, stopped).
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SupervisorCode {
    /// Devices opening, nothing commanded.
    #[default]
    Startup = 0,
    /// The user stands upright while the IMUs are zeroed.
    Calibrating = 1,
    /// The assistance law drives the cable.
    Assisting = 2,
    /// A fault was detected: ramping to pretension, then the motor is disabled; needs a reset.
    Fault = 3,
    /// Stopped on request (emergency stop or end of run).
    Stopped = 4,
}

/// Which assistance law produced the force reference.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LawCode {
    /// Pretension only.
    #[default]
    None = 0,
    /// A constant fraction of the knee torque.
    Constant = 1,
    /// The muscle-fatigue-aware controller.
    Mfac = 2,
}

/// Which path of the MFAC solver answered the tick ([`exo_mfac::SolvePath`]).
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SolverPathCode {
    /// No solver ran (another law, or the tick did not reach the law).
    #[default]
    None = 0,
    /// A degenerate tick got its fallback force, no optimisation.
    Fallback = 1,
    /// The previous tick's active set was certified: no QP.
    Warm = 2,
    /// The active-set method solved the QPs and its active set was certified.
    ActiveSet = 3,
    /// Clarabel solved the QPs.
    Clarabel = 4,
}

impl From<exo_mfac::SolvePath> for SolverPathCode {
    fn from(path: exo_mfac::SolvePath) -> Self {
        match path {
            exo_mfac::SolvePath::Fallback => Self::Fallback,
            exo_mfac::SolvePath::Warm => Self::Warm,
            exo_mfac::SolvePath::ActiveSet => Self::ActiveSet,
            exo_mfac::SolvePath::Clarabel => Self::Clarabel,
        }
    }
}

/// Every signal of one 100 Hz tick. Units SI; angles rad unless the name says otherwise.
///
/// `ZeroCopySend` (checked field by field by the derive) makes it the iceoryx2 payload of
/// [`crate::ipc`]; the type name identifies the layout across processes: bump its version with
/// any change of layout.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("exo::TickRecord/v3")]
pub struct TickRecord {
    /// Tick counter since start-up.
    pub tick: u64,
    /// Time of the tick on the injected clock, ns since start-up.
    pub time_ns: u64,

    /// Joint positions in the leg model's order (eq 1); `n_joints` are valid.
    pub q: [f64; MAX_JOINTS],
    /// Number of valid entries of `q`.
    pub n_joints: u32,
    /// Supervisor state ([`SupervisorCode`] as `u8`).
    pub supervisor: u8,
    /// Assistance law ([`LawCode`] as `u8`).
    pub law: u8,
    /// Fatigue mode ([`FatigueModeCode`] as `u8`).
    pub fatigue_mode: u8,
    /// MFAC solver status code (the exo-mfac status as `u8`; 0 when no solver ran).
    pub solver_status: u8,
    /// Gravity in the thigh frame, m/s^2.
    pub gravity_base: [f64; 3],
    /// Wrench on the front of the shoe, [N; N m] in its sensor frame.
    pub wrench_front: [f64; 6],
    /// Wrench on the rear of the shoe, [N; N m] in its sensor frame.
    pub wrench_rear: [f64; 6],

    /// Knee flexion angle, rad.
    pub knee_flexion: f64,
    /// Total knee extension moment (eq 3), N m.
    pub tau_kf: f64,
    /// Device torque (eq 6), N m.
    pub tau_d: f64,
    /// Knee internal torque (eq 4), N m.
    pub tau_hat: f64,

    /// Estimated muscle activation E fed to the fatigue model, clamped to [0, 1] (eq 18).
    pub activation: f64,
    /// Raw GPR mean before clamping.
    pub activation_mean: f64,
    /// GPR predictive standard deviation: the confidence of `activation`.
    pub activation_std: f64,
    /// Fatigue index V in [0, 1) (eq 8).
    pub fatigue: f64,

    /// Planned assistance levels p over the horizon (eq 26); `horizon` are valid.
    pub plan_p: [f64; MAX_HORIZON],
    /// Planned cable forces F over the horizon (eq 30), N.
    pub plan_force: [f64; MAX_HORIZON],
    /// Predicted fatigue over the horizon (eqs 19-20).
    pub plan_fatigue: [f64; MAX_HORIZON],
    /// Valid entries of the plans.
    pub horizon: u32,
    /// Solver work of this tick: Clarabel QP solves plus active-set iterations.
    pub solver_iterations: u32,
    /// Solver wall time, s.
    pub solver_time: f64,
    /// MFAC cost J (eq 26) of the returned plan.
    pub solver_cost: f64,

    /// Force reference sent to the 1 kHz loop, N.
    pub force_ref: f64,
    /// Cable tension measured by the load cell, N.
    pub force_measured: f64,
    /// Motor (drum) position, rad.
    pub motor_position: f64,
    /// Motor velocity, rad/s.
    pub motor_velocity: f64,
    /// Motor current, A.
    pub motor_current: f64,
    /// Electrical power drawn by the actuator, W.
    pub power: f64,
    /// Actuator fault flags (backend-defined bits; 0 = none).
    pub actuator_faults: u32,
    /// Supervisor fault bits ([`fault`] constants) raised this tick or latched.
    pub faults: u32,

    /// Wake-up latency of this tick (actual - scheduled start), s.
    pub wake_latency: f64,
    /// Compute time of this tick, s.
    pub compute_time: f64,
    /// Control-loop overruns since start-up.
    pub overruns: u64,
    /// Records the log queue had to drop since start-up.
    pub dropped_records: u64,
    /// Force-loop overruns since start-up (a 1 kHz step that ended after the next deadline).
    pub force_overruns: u64,

    /// Raw IMU readings of this tick, yaw, pitch, roll in degrees per IMU in layout order
    /// (thigh, calf, rear shoe, front shoe): the input of eq 1, kept so a log can be replayed.
    pub imu_euler_deg: [f64; 12],
    /// Timestamps of the readings of this tick, ns on the device clock: the four IMUs, front
    /// and rear wrench, load cell ([`sensor`] indices). Replay re-runs the staleness checks on them.
    pub sensor_time_ns: [u64; 7],
    /// Per reading ([`sensor`] indices, then the actuator state): 0 when the device answered,
    /// else 1 + the code of its error kind ([`sensor::status_code`]).
    pub sensor_status: [u8; 8],
    /// The outside request applied this tick (0 none, 1 emergency stop, 2 stop, 3 reset).
    pub request: u8,
    /// Which MFAC path answered ([`SolverPathCode`] as `u8`; 0 when no solver ran).
    pub solver_path: u8,
    /// Reserved, zero (keeps the layout free of implicit padding).
    pub reserved: [u8; 2],
    /// Fault bits the 1 kHz force loop reported to this tick ([`fault`] constants).
    pub force_loop_faults: u32,
}

/// Indices of [`TickRecord::sensor_time_ns`] and [`TickRecord::sensor_status`].
pub mod sensor {
    /// First of the four IMUs (thigh, calf, rear shoe, front shoe).
    pub const IMU0: usize = 0;
    /// The front wrench sensor.
    pub const WRENCH_FRONT: usize = 4;
    /// The rear wrench sensor.
    pub const WRENCH_REAR: usize = 5;
    /// The load cell.
    pub const LOAD_CELL: usize = 6;
    /// The actuator's state (status only).
    pub const ACTUATOR: usize = 7;
    /// Names, by index.
    pub const NAMES: [&str; 8] =
        ["thigh IMU", "calf IMU", "rear shoe IMU", "front shoe IMU", "front FT sensor", "rear FT sensor", "load cell", "actuator"];

    /// Status code of a reading: 0 answered; 1 timeout, 2 disconnected, 3 out of range,
    /// 4 protocol, 5 bus off, 6 other.
    pub fn status_code(kind: Option<exo_hal::ErrorKind>) -> u8 {
        use exo_hal::ErrorKind as K;
        match kind {
            None => 0,
            Some(K::Timeout) => 1,
            Some(K::Disconnected) => 2,
            Some(K::OutOfRange) => 3,
            Some(K::Protocol) => 4,
            Some(K::BusOff) => 5,
            Some(_) => 6,
        }
    }
}

impl Default for TickRecord {
    fn default() -> Self {
        Self {
            tick: 0,
            time_ns: 0,
            q: [0.0; MAX_JOINTS],
            n_joints: 0,
            supervisor: SupervisorCode::Startup as u8,
            law: LawCode::None as u8,
            fatigue_mode: FatigueModeCode::Recovery as u8,
            solver_status: 0,
            gravity_base: [0.0; 3],
            wrench_front: [0.0; 6],
            wrench_rear: [0.0; 6],
            knee_flexion: 0.0,
            tau_kf: 0.0,
            tau_d: 0.0,
            tau_hat: 0.0,
            activation: 0.0,
            activation_mean: 0.0,
            activation_std: 0.0,
            fatigue: 0.0,
            plan_p: [0.0; MAX_HORIZON],
            plan_force: [0.0; MAX_HORIZON],
            plan_fatigue: [0.0; MAX_HORIZON],
            horizon: 0,
            solver_iterations: 0,
            solver_time: 0.0,
            solver_cost: 0.0,
            force_ref: 0.0,
            force_measured: 0.0,
            motor_position: 0.0,
            motor_velocity: 0.0,
            motor_current: 0.0,
            power: 0.0,
            actuator_faults: 0,
            faults: 0,
            wake_latency: 0.0,
            compute_time: 0.0,
            overruns: 0,
            dropped_records: 0,
            force_overruns: 0,
            imu_euler_deg: [0.0; 12],
            sensor_time_ns: [0; 7],
            sensor_status: [0; 8],
            request: 0,
            solver_path: SolverPathCode::None as u8,
            reserved: [0; 2],
            force_loop_faults: 0,
        }
    }
}

/// A field that holds `f64`s: a scalar or an array.
trait AsFloats {
    fn as_floats(&self) -> &[f64];
    fn as_floats_mut(&mut self) -> &mut [f64];
}

impl AsFloats for f64 {
    fn as_floats(&self) -> &[f64] {
        core::slice::from_ref(self)
    }
    fn as_floats_mut(&mut self) -> &mut [f64] {
        core::slice::from_mut(self)
    }
}

impl<const N: usize> AsFloats for [f64; N] {
    fn as_floats(&self) -> &[f64] {
        self
    }
    fn as_floats_mut(&mut self) -> &mut [f64] {
        self
    }
}

/// Number of `f64` fields of [`TickRecord`] (an array counts once).
pub(crate) const FLOAT_FIELD_COUNT: usize = 26;

/// Lists the `f64` fields once, so names and accessors cannot disagree.
macro_rules! float_fields {
    ($($field:ident),* $(,)?) => {
        /// Names of the `f64` fields of [`TickRecord`], in declaration order. The log uses them
        /// to carry non-finite values exactly (JSON has no NaN or infinity).
        pub(crate) const FLOAT_FIELDS: [&str; FLOAT_FIELD_COUNT] = [$(stringify!($field)),*];

        impl TickRecord {
            /// Every `f64` field, indexed like [`FLOAT_FIELDS`] (a scalar is a one-element slice).
            pub(crate) fn floats(&self) -> [&[f64]; FLOAT_FIELD_COUNT] {
                [$(AsFloats::as_floats(&self.$field)),*]
            }

            /// Like [`Self::floats`], mutable.
            pub(crate) fn floats_mut(&mut self) -> [&mut [f64]; FLOAT_FIELD_COUNT] {
                [$(AsFloats::as_floats_mut(&mut self.$field)),*]
            }
        }
    };
}

float_fields!(
    q,
    gravity_base,
    wrench_front,
    wrench_rear,
    knee_flexion,
    tau_kf,
    tau_d,
    tau_hat,
    activation,
    activation_mean,
    activation_std,
    fatigue,
    plan_p,
    plan_force,
    plan_fatigue,
    solver_time,
    solver_cost,
    force_ref,
    force_measured,
    motor_position,
    motor_velocity,
    motor_current,
    power,
    wake_latency,
    compute_time,
    imu_euler_deg,
);

/// Supervisor fault bits of [`TickRecord::faults`].
pub mod fault {
    /// A sensor reading is older than allowed.
    pub const STALE_SENSOR: u32 = 1 << 0;
    /// A sensor reading is NaN, out of its range or jumped implausibly.
    pub const IMPLAUSIBLE_SENSOR: u32 = 1 << 1;
    /// The GPR input lies outside the training data (or its std is too large).
    pub const OUTSIDE_TRAINING_DATA: u32 = 1 << 2;
    /// The assistance law's solver failed.
    pub const SOLVER: u32 = 1 << 3;
    /// The actuator reported a fault or stopped answering.
    pub const ACTUATOR: u32 = 1 << 4;
    /// An emergency stop was requested (signal or IPC).
    pub const EMERGENCY_STOP: u32 = 1 << 5;
    /// A sensor stopped answering (timeout, disconnected).
    pub const SENSOR_LOST: u32 = 1 << 6;
    /// The control loop overran its period.
    pub const OVERRUN: u32 = 1 << 7;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn record_is_plain_data_of_a_stable_size() {
        // A change of layout is a change of the IPC payload and log schema: make it deliberate.
        assert_eq!(core::mem::size_of::<TickRecord>(), 2096);
        assert_eq!(core::mem::align_of::<TickRecord>(), 8);
        let r = TickRecord::default();
        assert_eq!(r.supervisor, SupervisorCode::Startup as u8);
    }

    #[test]
    fn the_float_table_covers_every_f64_exactly_once() {
        let mut r = TickRecord::default();
        let mut n = 0usize;
        for field in r.floats_mut() {
            for x in field {
                n += 1;
                *x = n as f64;
            }
        }
        // 245 f64 = 1960 of the 2096 bytes; the rest are the 12 u64, 6 u32 and 16 u8 fields.
        assert_eq!(n, 245);
        assert_eq!(n * 8 + 12 * 8 + 6 * 4 + 16, core::mem::size_of::<TickRecord>());
        // Distinct values everywhere: no field listed twice, none left at 0.
        let mut all: Vec<f64> = r.floats().iter().flat_map(|f| f.iter().copied()).collect();
        all.sort_by(f64::total_cmp);
        all.dedup();
        assert_eq!(all.len(), 245);
        assert_eq!((r.q[0], r.imu_euler_deg[11], r.compute_time), (1.0, 245.0, 233.0));
        assert_eq!(FLOAT_FIELDS[FLOAT_FIELD_COUNT - 1], "imu_euler_deg");
    }
}
