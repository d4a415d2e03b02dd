//! The log's channels: topics, JSON Schemas and the JSON of each message.
//!
//! One channel per signal group of [`TickRecord`], so Foxglove's plot panel takes a path such
//! as `/exo/knee.tau_hat` or `/exo/joints.q.knee_sagittal` directly. Schemas use the
//! `jsonschema` encoding (JSON Schema draft 2020-12) and messages the `json` encoding. Units
//! are SI and named in each field's description. JSON has no NaN or infinity: a non-finite
//! number is written as `null` (Foxglove leaves a gap, a strict JSON Schema validator reports
//! a non-number), and `/exo/sensors.non_finite` lists every such number of the tick with its
//! exact bits, so [`super::TickReader`] restores it bit for bit. A log without `/exo/sensors`
//! (written before `TickRecord` v3) reads `null` back as NaN.
//!
//! Every message of a tick carries its `tick` number; the writer writes the ten tick channels
//! of one record one after the other, which is how [`super::TickReader`] reassembles them.
//! `/exo/sensors` holds the raw readings of the tick, the inputs replay feeds to the tick again
//! ([`crate::replay`]); the other inputs (wrenches, load cell, drive state) are in
//! `/exo/wrenches` and `/exo/actuator`.

use serde::Serialize;
use serde::ser::{SerializeMap, SerializeSeq, Serializer};
use serde_json::{Value, json};

use super::event::{EventKind, EventRecord};
use crate::record::{FLOAT_FIELDS, MAX_HORIZON, MAX_JOINTS, TickRecord, fault, sensor};

/// MCAP header profile of exo logs.
pub const PROFILE: &str = "exo";
/// Schema encoding of every channel.
pub const SCHEMA_ENCODING: &str = "jsonschema";
/// Message encoding of every channel.
pub const MESSAGE_ENCODING: &str = "json";
/// Metadata record written at start: start time, version, options.
pub const SESSION_METADATA: &str = "exo.session";
/// Metadata record holding the configuration snapshot, if one was given.
pub const CONFIG_METADATA: &str = "exo.config";
/// Metadata record written when the log is closed cleanly: final counters.
pub const CLOSE_METADATA: &str = "exo.log_close";
/// Metadata record `exo log recover` adds to what it rebuilt.
pub const RECOVERY_METADATA: &str = "exo.recovery";
/// Channel metadata key holding the session's wall-clock start, Unix ns (decimal).
pub const START_KEY: &str = "start_unix_ns";
/// Channel metadata key of `/exo/joints` holding the joint names, comma separated.
pub const JOINT_NAMES_KEY: &str = "joint_names";

/// A channel of the log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelSpec {
    /// MCAP topic.
    pub topic: &'static str,
    /// Schema name.
    pub schema_name: &'static str,
    /// What the channel holds.
    pub description: &'static str,
}

/// Joint positions (eq 1) by joint name, and gravity in the thigh frame.
pub const JOINTS: ChannelSpec = ChannelSpec {
    topic: "/exo/joints",
    schema_name: "exo.Joints",
    description: "Joint positions of the leg model (eq 1) by joint name, rad, and gravity in the thigh frame, m/s^2",
};
/// The two shoe wrenches (eq 2).
pub const WRENCHES: ChannelSpec = ChannelSpec {
    topic: "/exo/wrenches",
    schema_name: "exo.Wrenches",
    description: "Wrenches on the front and rear of the shoe in their sensor frames (eq 2): force N, torque N m",
};
/// Knee angle and torques (eqs 3-6).
pub const KNEE: ChannelSpec = ChannelSpec {
    topic: "/exo/knee",
    schema_name: "exo.Knee",
    description: "Knee flexion, rad, and torques, N m: tau_kf (eq 3), tau_d (eq 6), tau_hat (eq 4)",
};
/// Estimated activation and its confidence (eq 18).
pub const ACTIVATION: ChannelSpec = ChannelSpec {
    topic: "/exo/activation",
    schema_name: "exo.Activation",
    description: "Estimated muscle activation E (GPR mean clamped to [0, 1], eq 18), raw mean and predictive std",
};
/// Fatigue state (eq 8).
pub const FATIGUE: ChannelSpec = ChannelSpec {
    topic: "/exo/fatigue",
    schema_name: "exo.Fatigue",
    description: "Fatigue index V (eq 8) and the branch in use",
};
/// The assistance law's plan and solver statistics (eqs 19-30).
pub const MFAC: ChannelSpec = ChannelSpec {
    topic: "/exo/mfac",
    schema_name: "exo.Mfac",
    description: "Assistance law and MFAC plan over the horizon (eqs 19-30), solver status, path, work, time and cost",
};
/// The force loop and motor.
pub const ACTUATOR: ChannelSpec = ChannelSpec {
    topic: "/exo/actuator",
    schema_name: "exo.Actuator",
    description: "Force reference and measured cable tension, N; motor state; electrical power, W; actuator fault flags",
};
/// Supervisor state and faults.
pub const SUPERVISOR: ChannelSpec = ChannelSpec {
    topic: "/exo/supervisor",
    schema_name: "exo.Supervisor",
    description: "Safety supervisor state and fault bits with their names",
};
/// Loop timing and log drops.
pub const TIMING: ChannelSpec = ChannelSpec {
    topic: "/exo/timing",
    schema_name: "exo.Timing",
    description: "Control-loop wake-up latency and compute time, s; overruns and dropped log records since start-up",
};
/// The raw sensor readings of the tick, the inputs of eq 1 and of replay.
pub const SENSORS: ChannelSpec = ChannelSpec {
    topic: "/exo/sensors",
    schema_name: "exo.Sensors",
    description: "Raw readings: IMU Euler angles, deg; reading timestamps, ns, and device statuses; outside request; force-loop \
                  faults; exact bits of the tick's non-finite numbers",
};
/// Events: transitions, faults, commands.
pub const EVENTS: ChannelSpec = ChannelSpec {
    topic: "/exo/events",
    schema_name: "exo.Event",
    description: "Supervisor transitions, faults, commands and setting changes",
};
/// The writer's own statistics, once per flush.
pub const LOG_STATS: ChannelSpec = ChannelSpec {
    topic: "/exo/log",
    schema_name: "exo.LogStats",
    description: "Log writer statistics, written at every flush: records pushed, written, dropped; queue use",
};
/// The configuration snapshot, once at start.
pub const CONFIG: ChannelSpec =
    ChannelSpec { topic: "/exo/config", schema_name: "exo.Config", description: "Configuration snapshot at start, as text" };

/// The channels every tick writes, in the order they are written.
pub const TICK_CHANNELS: [ChannelSpec; 10] =
    [JOINTS, WRENCHES, KNEE, ACTIVATION, FATIGUE, MFAC, ACTUATOR, SUPERVISOR, TIMING, SENSORS];
/// Tick channels a readable log may lack: logs written before `TickRecord` v3 have no
/// `/exo/sensors` (and cannot be replayed).
pub const OPTIONAL_TICK_CHANNELS: [ChannelSpec; 1] = [SENSORS];
/// Every channel of an exo log.
pub const ALL_CHANNELS: [ChannelSpec; 13] =
    [JOINTS, WRENCHES, KNEE, ACTIVATION, FATIGUE, MFAC, ACTUATOR, SUPERVISOR, TIMING, SENSORS, EVENTS, LOG_STATS, CONFIG];
/// Names of the four IMUs in `/exo/sensors.imu`, in layout order ([`sensor::IMU0`] onwards).
pub const IMU_NAMES: [&str; 4] = ["thigh", "calf", "rear_shoe", "front_shoe"];

/// Names of the supervisor fault bits ([`fault`]), bit by bit.
pub const FAULT_NAMES: [(u32, &str); 8] = [
    (fault::STALE_SENSOR, "stale_sensor"),
    (fault::IMPLAUSIBLE_SENSOR, "implausible_sensor"),
    (fault::OUTSIDE_TRAINING_DATA, "outside_training_data"),
    (fault::SOLVER, "solver"),
    (fault::ACTUATOR, "actuator"),
    (fault::EMERGENCY_STOP, "emergency_stop"),
    (fault::SENSOR_LOST, "sensor_lost"),
    (fault::OVERRUN, "overrun"),
];

/// Name of a supervisor state code ([`crate::record::SupervisorCode`]).
pub fn supervisor_name(code: u8) -> &'static str {
    match code {
        0 => "startup",
        1 => "calibrating",
        2 => "assisting",
        3 => "fault",
        4 => "stopped",
        _ => "unknown",
    }
}

/// Name of an assistance-law code ([`crate::record::LawCode`]).
pub fn law_name(code: u8) -> &'static str {
    match code {
        0 => "none",
        1 => "constant",
        2 => "mfac",
        _ => "unknown",
    }
}

/// Name of a solver-path code ([`crate::record::SolverPathCode`]).
pub fn solver_path_name(code: u8) -> &'static str {
    match code {
        0 => "none",
        1 => "fallback",
        2 => "warm",
        3 => "active_set",
        4 => "clarabel",
        _ => "unknown",
    }
}

/// Name of an outside-request code ([`TickRecord::request`]).
pub fn request_name(code: u8) -> &'static str {
    match code {
        0 => "none",
        1 => "emergency_stop",
        2 => "stop",
        3 => "reset",
        _ => "unknown",
    }
}

/// Name of a fatigue-mode code ([`crate::record::FatigueModeCode`]).
pub fn fatigue_mode_name(code: u8) -> &'static str {
    match code {
        0 => "recovery",
        1 => "fatigue",
        _ => "unknown",
    }
}

/// Name of one fault bit; bits without a name are `bit_N`.
fn fault_bit_name(bit: u32) -> Option<&'static str> {
    FAULT_NAMES.iter().find(|(b, _)| *b == bit).map(|(_, n)| *n)
}

/// The names of the bits set in `bits`, serialized as a JSON array without collecting them.
struct FaultNames(u32);

impl Serialize for FaultNames {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut seq = s.serialize_seq(Some(self.0.count_ones() as usize))?;
        for i in 0..32 {
            let bit = 1u32 << i;
            if self.0 & bit != 0 {
                match fault_bit_name(bit) {
                    Some(name) => seq.serialize_element(name)?,
                    None => seq.serialize_element(&format!("bit_{i}"))?,
                }
            }
        }
        seq.end()
    }
}

/// Joint positions as an object keyed by joint name, in model order.
struct Named<'a> {
    names: &'a [String],
    values: &'a [f64],
}

impl Serialize for Named<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(self.values.len()))?;
        for (name, value) in self.names.iter().zip(self.values) {
            map.serialize_entry(name, value)?;
        }
        map.end()
    }
}

#[derive(Serialize)]
struct Vec3 {
    x: f64,
    y: f64,
    z: f64,
}

impl Vec3 {
    fn from_slice(v: &[f64]) -> Self {
        Self { x: v[0], y: v[1], z: v[2] }
    }
}

#[derive(Serialize)]
struct Wrench {
    force: Vec3,
    torque: Vec3,
}

impl Wrench {
    fn from_array(w: &[f64; 6]) -> Self {
        Self { force: Vec3::from_slice(&w[..3]), torque: Vec3::from_slice(&w[3..]) }
    }
}

/// The four IMUs as an object keyed by [`IMU_NAMES`].
struct Imus<'a>(&'a TickRecord);

#[derive(Serialize)]
struct ImuMsg {
    yaw: f64,
    pitch: f64,
    roll: f64,
    time_ns: u64,
    status: u8,
}

impl Serialize for Imus<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let r = self.0;
        let mut map = s.serialize_map(Some(IMU_NAMES.len()))?;
        for (k, name) in IMU_NAMES.iter().enumerate() {
            let e = &r.imu_euler_deg[3 * k..3 * k + 3];
            let imu = ImuMsg {
                yaw: e[0],
                pitch: e[1],
                roll: e[2],
                time_ns: r.sensor_time_ns[sensor::IMU0 + k],
                status: r.sensor_status[sensor::IMU0 + k],
            };
            map.serialize_entry(name, &imu)?;
        }
        map.end()
    }
}

#[derive(Serialize)]
struct StampMsg {
    time_ns: u64,
    status: u8,
}

impl StampMsg {
    fn of(r: &TickRecord, index: usize) -> Self {
        Self { time_ns: r.sensor_time_ns[index], status: r.sensor_status[index] }
    }
}

#[derive(Serialize)]
struct StatusMsg {
    status: u8,
}

/// How many entries of `f64` field `name` the log writes: `q` up to `n_joints`, the plans up
/// to `horizon`, every other field whole.
fn logged_len(name: &str, len: usize, r: &TickRecord) -> usize {
    match name {
        "q" => (r.n_joints as usize).min(len),
        "plan_p" | "plan_force" | "plan_fatigue" => (r.horizon as usize).min(len),
        _ => len,
    }
}

/// Name of a non-finite value as `/exo/sensors.non_finite` writes it.
fn non_finite_name(x: f64) -> &'static str {
    if x.is_nan() {
        "NaN"
    } else if x > 0.0 {
        "inf"
    } else {
        "-inf"
    }
}

#[derive(Serialize)]
struct NonFiniteEntry {
    field: &'static str,
    index: usize,
    value: &'static str,
    bits: u64,
}

/// Every non-finite number the log writes for a record (as `null`), with its exact bits.
struct NonFinite<'a>(&'a TickRecord);

impl Serialize for NonFinite<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let r = self.0;
        let mut seq = s.serialize_seq(None)?;
        for (name, values) in FLOAT_FIELDS.iter().zip(r.floats()) {
            for (index, &x) in values[..logged_len(name, values.len(), r)].iter().enumerate() {
                if !x.is_finite() {
                    seq.serialize_element(&NonFiniteEntry { field: name, index, value: non_finite_name(x), bits: x.to_bits() })?;
                }
            }
        }
        seq.end()
    }
}

#[derive(Serialize)]
struct SensorsMsg<'a> {
    tick: u64,
    imu: Imus<'a>,
    wrench_front: StampMsg,
    wrench_rear: StampMsg,
    load_cell: StampMsg,
    actuator: StatusMsg,
    request: &'static str,
    request_code: u8,
    force_loop_faults: u32,
    force_loop_fault_names: FaultNames,
    non_finite: NonFinite<'a>,
}

#[derive(Serialize)]
struct JointsMsg<'a> {
    tick: u64,
    n_joints: u32,
    q: Named<'a>,
    gravity_base: Vec3,
}

#[derive(Serialize)]
struct WrenchesMsg {
    tick: u64,
    front: Wrench,
    rear: Wrench,
}

#[derive(Serialize)]
struct KneeMsg {
    tick: u64,
    flexion: f64,
    tau_kf: f64,
    tau_d: f64,
    tau_hat: f64,
}

#[derive(Serialize)]
struct ActivationMsg {
    tick: u64,
    #[serde(rename = "E")]
    e: f64,
    mean: f64,
    std: f64,
}

#[derive(Serialize)]
struct FatigueMsg {
    tick: u64,
    #[serde(rename = "V")]
    v: f64,
    mode: &'static str,
    mode_code: u8,
}

#[derive(Serialize)]
struct MfacMsg<'a> {
    tick: u64,
    law: &'static str,
    law_code: u8,
    status: u8,
    path: &'static str,
    path_code: u8,
    iterations: u32,
    time: f64,
    cost: f64,
    horizon: u32,
    plan_p: &'a [f64],
    plan_force: &'a [f64],
    plan_fatigue: &'a [f64],
}

#[derive(Serialize)]
struct ActuatorMsg {
    tick: u64,
    force_ref: f64,
    force_measured: f64,
    motor_position: f64,
    motor_velocity: f64,
    motor_current: f64,
    power: f64,
    faults: u32,
}

#[derive(Serialize)]
struct SupervisorMsg {
    tick: u64,
    state: &'static str,
    state_code: u8,
    faults: u32,
    fault_names: FaultNames,
}

#[derive(Serialize)]
struct TimingMsg {
    tick: u64,
    wake_latency: f64,
    compute_time: f64,
    overruns: u64,
    dropped_records: u64,
    force_overruns: u64,
}

#[derive(Serialize)]
struct EventMsg<'a> {
    tick: u64,
    kind: &'static str,
    kind_code: u8,
    message: &'a str,
    from_state: &'static str,
    from_state_code: u8,
    to_state: &'static str,
    to_state_code: u8,
    faults: u32,
    fault_names: FaultNames,
}

/// The writer's counters, as written to [`LOG_STATS`] and [`CLOSE_METADATA`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct LogStats {
    /// Records offered to the queue since start-up (accepted or dropped).
    pub records_pushed: u64,
    /// Records written to the file.
    pub records_written: u64,
    /// Records dropped because the queue was full.
    pub dropped_records: u64,
    /// Records waiting in the queue when the statistics were taken.
    pub queue_len: u64,
    /// Slots of the queue.
    pub queue_capacity: u64,
    /// Most records seen waiting at once.
    pub queue_high_water: u64,
    /// Chunks closed and flushed so far.
    pub flushes: u64,
}

#[derive(Serialize)]
struct ConfigMsg<'a> {
    format: &'a str,
    text: &'a str,
}

/// Turns records into the JSON of each channel. Allocation happens here, on the writer thread.
#[derive(Debug, Clone)]
pub(crate) struct Encoder {
    /// Joint names for every slot of `q`: the configured names, then `q<i>`.
    joint_names: Vec<String>,
}

impl Encoder {
    pub(crate) fn new(configured: &[String]) -> Self {
        let joint_names = (0..MAX_JOINTS).map(|i| configured.get(i).cloned().unwrap_or_else(|| format!("q{i}"))).collect();
        Self { joint_names }
    }

    /// Writes the message of tick channel `index` (into [`TICK_CHANNELS`]) for `r` into `out`.
    pub(crate) fn tick_message(&self, index: usize, r: &TickRecord, out: &mut Vec<u8>) -> serde_json::Result<()> {
        out.clear();
        let tick = r.tick;
        let n_joints = (r.n_joints as usize).min(MAX_JOINTS);
        let horizon = (r.horizon as usize).min(MAX_HORIZON);
        match index {
            0 => serde_json::to_writer(
                out,
                &JointsMsg {
                    tick,
                    n_joints: n_joints as u32,
                    q: Named { names: &self.joint_names[..n_joints], values: &r.q[..n_joints] },
                    gravity_base: Vec3::from_slice(&r.gravity_base),
                },
            ),
            1 => serde_json::to_writer(
                out,
                &WrenchesMsg { tick, front: Wrench::from_array(&r.wrench_front), rear: Wrench::from_array(&r.wrench_rear) },
            ),
            2 => serde_json::to_writer(
                out,
                &KneeMsg { tick, flexion: r.knee_flexion, tau_kf: r.tau_kf, tau_d: r.tau_d, tau_hat: r.tau_hat },
            ),
            3 => serde_json::to_writer(
                out,
                &ActivationMsg { tick, e: r.activation, mean: r.activation_mean, std: r.activation_std },
            ),
            4 => serde_json::to_writer(
                out,
                &FatigueMsg { tick, v: r.fatigue, mode: fatigue_mode_name(r.fatigue_mode), mode_code: r.fatigue_mode },
            ),
            5 => serde_json::to_writer(
                out,
                &MfacMsg {
                    tick,
                    law: law_name(r.law),
                    law_code: r.law,
                    status: r.solver_status,
                    path: solver_path_name(r.solver_path),
                    path_code: r.solver_path,
                    iterations: r.solver_iterations,
                    time: r.solver_time,
                    cost: r.solver_cost,
                    horizon: horizon as u32,
                    plan_p: &r.plan_p[..horizon],
                    plan_force: &r.plan_force[..horizon],
                    plan_fatigue: &r.plan_fatigue[..horizon],
                },
            ),
            6 => serde_json::to_writer(
                out,
                &ActuatorMsg {
                    tick,
                    force_ref: r.force_ref,
                    force_measured: r.force_measured,
                    motor_position: r.motor_position,
                    motor_velocity: r.motor_velocity,
                    motor_current: r.motor_current,
                    power: r.power,
                    faults: r.actuator_faults,
                },
            ),
            7 => serde_json::to_writer(
                out,
                &SupervisorMsg {
                    tick,
                    state: supervisor_name(r.supervisor),
                    state_code: r.supervisor,
                    faults: r.faults,
                    fault_names: FaultNames(r.faults),
                },
            ),
            8 => serde_json::to_writer(
                out,
                &TimingMsg {
                    tick,
                    wake_latency: r.wake_latency,
                    compute_time: r.compute_time,
                    overruns: r.overruns,
                    dropped_records: r.dropped_records,
                    force_overruns: r.force_overruns,
                },
            ),
            _ => serde_json::to_writer(
                out,
                &SensorsMsg {
                    tick,
                    imu: Imus(r),
                    wrench_front: StampMsg::of(r, sensor::WRENCH_FRONT),
                    wrench_rear: StampMsg::of(r, sensor::WRENCH_REAR),
                    load_cell: StampMsg::of(r, sensor::LOAD_CELL),
                    actuator: StatusMsg { status: r.sensor_status[sensor::ACTUATOR] },
                    request: request_name(r.request),
                    request_code: r.request,
                    force_loop_faults: r.force_loop_faults,
                    force_loop_fault_names: FaultNames(r.force_loop_faults),
                    non_finite: NonFinite(r),
                },
            ),
        }
    }

    pub(crate) fn event_message(&self, e: &EventRecord, out: &mut Vec<u8>) -> serde_json::Result<()> {
        out.clear();
        serde_json::to_writer(
            out,
            &EventMsg {
                tick: e.tick,
                kind: e.event_kind().map_or("unknown", EventKind::name),
                kind_code: e.kind,
                message: e.message(),
                from_state: supervisor_name(e.from_state),
                from_state_code: e.from_state,
                to_state: supervisor_name(e.to_state),
                to_state_code: e.to_state,
                faults: e.faults,
                fault_names: FaultNames(e.faults),
            },
        )
    }

    pub(crate) fn stats_message(stats: &LogStats, out: &mut Vec<u8>) -> serde_json::Result<()> {
        out.clear();
        serde_json::to_writer(out, stats)
    }

    pub(crate) fn config_message(text: &str, out: &mut Vec<u8>) -> serde_json::Result<()> {
        out.clear();
        serde_json::to_writer(out, &ConfigMsg { format: "toml", text })
    }
}

fn number(description: &str) -> Value {
    json!({ "type": "number", "description": description })
}

fn integer(description: &str) -> Value {
    json!({ "type": "integer", "minimum": 0, "description": description })
}

fn string(description: &str) -> Value {
    json!({ "type": "string", "description": description })
}

fn numbers(description: &str, max_items: usize) -> Value {
    json!({ "type": "array", "items": { "type": "number" }, "maxItems": max_items, "description": description })
}

fn vec3(description: &str) -> Value {
    object(description, &[("x", number("x component")), ("y", number("y component")), ("z", number("z component"))])
}

fn wrench(description: &str) -> Value {
    object(description, &[("force", vec3("force, N")), ("torque", vec3("torque, N m"))])
}

fn fault_names(description: &str) -> Value {
    let names: Vec<&str> = FAULT_NAMES.iter().map(|(_, n)| *n).collect();
    json!({
        "type": "array",
        "items": { "type": "string", "description": format!("one of {} or bit_<n>", names.join(", ")) },
        "description": description,
    })
}

/// Timestamp and status of one reading.
fn stamp(description: &str, with_angles: bool) -> Value {
    let time = ("time_ns", integer("when the reading was sampled, ns on the device clock"));
    let status = (
        "status",
        integer("0 answered; else the device error: 1 timeout, 2 disconnected, 3 out of range, 4 protocol, 5 bus off, 6 other"),
    );
    if with_angles {
        object(
            description,
            &[("yaw", number("yaw, deg")), ("pitch", number("pitch, deg")), ("roll", number("roll, deg")), time, status],
        )
    } else {
        object(description, &[time, status])
    }
}

fn tick() -> (&'static str, Value) {
    ("tick", integer("tick counter since start-up; the messages of one tick share it"))
}

/// An object schema with every property required and no others.
fn object(description: &str, properties: &[(&str, Value)]) -> Value {
    let mut props = serde_json::Map::new();
    for (name, schema) in properties {
        props.insert((*name).to_owned(), schema.clone());
    }
    let required: Vec<&str> = properties.iter().map(|(n, _)| *n).collect();
    json!({
        "type": "object",
        "description": description,
        "properties": props,
        "required": required,
        "additionalProperties": false,
    })
}

/// The JSON Schema of a channel's messages. `joint_names` are the names `/exo/joints.q` uses
/// (the first `n_joints` of them appear in each message).
pub fn schema(spec: &ChannelSpec, joint_names: &[String]) -> Value {
    let body = match spec.topic {
        "/exo/joints" => {
            let names = Encoder::new(joint_names).joint_names;
            let listed = if joint_names.is_empty() { &names[..] } else { &names[..joint_names.len().min(MAX_JOINTS)] };
            let mut q = serde_json::Map::new();
            for name in listed {
                q.insert(name.clone(), number("joint position, rad (prismatic joints: m)"));
            }
            object(
                spec.description,
                &[
                    tick(),
                    ("n_joints", integer("number of joints in q")),
                    (
                        "q",
                        json!({
                            "type": "object",
                            "description": "joint positions by joint name, in model order (eq 1)",
                            "properties": q,
                            "additionalProperties": { "type": "number" },
                        }),
                    ),
                    ("gravity_base", vec3("gravity in the thigh frame, m/s^2")),
                ],
            )
        }
        "/exo/wrenches" => object(
            spec.description,
            &[
                tick(),
                ("front", wrench("wrench on the front of the shoe, sensor frame")),
                ("rear", wrench("wrench on the rear of the shoe, sensor frame")),
            ],
        ),
        "/exo/knee" => object(
            spec.description,
            &[
                tick(),
                ("flexion", number("knee flexion angle, rad")),
                ("tau_kf", number("total knee extension moment (eq 3), N m")),
                ("tau_d", number("device torque F L_a (eq 6), N m")),
                ("tau_hat", number("knee internal torque tau_kf - tau_d (eq 4), N m")),
            ],
        ),
        "/exo/activation" => object(
            spec.description,
            &[
                tick(),
                ("E", number("activation fed to the fatigue model, GPR mean clamped to [0, 1] (eq 18)")),
                ("mean", number("raw GPR mean before clamping")),
                ("std", number("GPR predictive standard deviation (confidence of E)")),
            ],
        ),
        "/exo/fatigue" => object(
            spec.description,
            &[
                tick(),
                ("V", number("fatigue index V in [0, 1) (eq 8)")),
                (
                    "mode",
                    json!({ "type": "string", "enum": ["recovery", "fatigue", "unknown"], "description": "branch of eq 8: fatigue if E >= M_th" }),
                ),
                ("mode_code", integer("mode as its code: 0 recovery, 1 fatigue")),
            ],
        ),
        "/exo/mfac" => object(
            spec.description,
            &[
                tick(),
                (
                    "law",
                    json!({ "type": "string", "enum": ["none", "constant", "mfac", "unknown"], "description": "assistance law that produced force_ref" }),
                ),
                ("law_code", integer("law as its code: 0 none, 1 constant, 2 mfac")),
                ("status", integer("solver status code of the assistance law (0 when no solver ran)")),
                (
                    "path",
                    json!({
                        "type": "string",
                        "enum": ["none", "fallback", "warm", "active_set", "clarabel", "unknown"],
                        "description": "which MFAC solver path answered",
                    }),
                ),
                ("path_code", integer("path as its code: 0 none (no solver ran), 1 fallback, 2 warm, 3 active_set, 4 clarabel")),
                ("iterations", integer("solver work of this tick: Clarabel QP solves plus active-set iterations")),
                ("time", number("solver wall time, s")),
                ("cost", number("MFAC cost J of the returned plan (eq 26)")),
                ("horizon", integer("valid entries of the plans")),
                ("plan_p", numbers("planned assistance levels p over the horizon (eq 26)", MAX_HORIZON)),
                ("plan_force", numbers("planned cable forces F over the horizon (eq 30), N", MAX_HORIZON)),
                ("plan_fatigue", numbers("predicted fatigue V over the horizon (eqs 19-20)", MAX_HORIZON)),
            ],
        ),
        "/exo/actuator" => object(
            spec.description,
            &[
                tick(),
                ("force_ref", number("force reference sent to the 1 kHz loop, N")),
                ("force_measured", number("cable tension measured by the load cell, N")),
                ("motor_position", number("motor (drum) position, rad")),
                ("motor_velocity", number("motor velocity, rad/s")),
                ("motor_current", number("motor current, A")),
                ("power", number("electrical power drawn by the actuator, W")),
                ("faults", integer("actuator fault flags (backend-defined bits, 0 = none)")),
            ],
        ),
        "/exo/supervisor" => object(
            spec.description,
            &[
                tick(),
                (
                    "state",
                    json!({ "type": "string", "enum": ["startup", "calibrating", "assisting", "fault", "stopped", "unknown"], "description": "supervisor state" }),
                ),
                ("state_code", integer("state as its code: 0 startup .. 4 stopped")),
                ("faults", integer("supervisor fault bits raised or latched")),
                ("fault_names", fault_names("names of the set fault bits")),
            ],
        ),
        "/exo/timing" => object(
            spec.description,
            &[
                tick(),
                ("wake_latency", number("wake-up latency of this tick (actual - scheduled start), s")),
                ("compute_time", number("compute time of this tick, s")),
                ("overruns", integer("control-loop overruns since start-up")),
                ("dropped_records", integer("log records dropped (queue full) since start-up")),
                ("force_overruns", integer("1 kHz force-loop overruns since start-up")),
            ],
        ),
        "/exo/sensors" => {
            let imus: Vec<(&str, Value)> =
                IMU_NAMES.iter().map(|name| (*name, stamp(&format!("{name} IMU: Euler angles, timestamp, status"), true))).collect();
            let non_finite = object(
                "a non-finite number of this tick, written as null where it belongs",
                &[
                    ("field", json!({ "type": "string", "enum": FLOAT_FIELDS, "description": "TickRecord field" })),
                    ("index", integer("element of the field (0 for a scalar)")),
                    ("value", json!({ "type": "string", "enum": ["NaN", "inf", "-inf"], "description": "what it is" })),
                    ("bits", integer("its IEEE 754 bits, as an unsigned 64-bit integer")),
                ],
            );
            object(
                spec.description,
                &[
                    tick(),
                    ("imu", object("the four IMUs, the input of eq 1", &imus)),
                    ("wrench_front", stamp("front FT sensor (its wrench is in /exo/wrenches)", false)),
                    ("wrench_rear", stamp("rear FT sensor (its wrench is in /exo/wrenches)", false)),
                    ("load_cell", stamp("load cell (its force is /exo/actuator.force_measured)", false)),
                    (
                        "actuator",
                        object("the drive (its state is in /exo/actuator)", &[("status", integer("0 answered; else the device error code"))]),
                    ),
                    (
                        "request",
                        json!({
                            "type": "string",
                            "enum": ["none", "emergency_stop", "stop", "reset", "unknown"],
                            "description": "outside request applied this tick",
                        }),
                    ),
                    ("request_code", integer("request as its code: 0 none, 1 emergency stop, 2 stop, 3 reset")),
                    ("force_loop_faults", integer("fault bits the 1 kHz force loop reported to this tick")),
                    ("force_loop_fault_names", fault_names("names of the force loop's fault bits")),
                    (
                        "non_finite",
                        json!({
                            "type": "array",
                            "items": non_finite,
                            "description": "every non-finite number of the tick's messages (JSON has no NaN or infinity), with its bits",
                        }),
                    ),
                ],
            )
        }
        "/exo/events" => {
            let kinds: Vec<&str> = EventKind::ALL.iter().map(|k| k.name()).chain(["unknown"]).collect();
            object(
                spec.description,
                &[
                    tick(),
                    ("kind", json!({ "type": "string", "enum": kinds, "description": "what happened" })),
                    ("kind_code", integer("kind as its code")),
                    ("message", string("short description")),
                    ("from_state", string("supervisor state before a transition")),
                    ("from_state_code", integer("from_state as its code")),
                    ("to_state", string("supervisor state after a transition (current state otherwise)")),
                    ("to_state_code", integer("to_state as its code")),
                    ("faults", integer("fault bits involved, 0 if none")),
                    ("fault_names", fault_names("names of the fault bits involved")),
                ],
            )
        }
        "/exo/log" => object(
            spec.description,
            &[
                ("records_pushed", integer("records offered to the queue since start-up, accepted or dropped")),
                ("records_written", integer("records written to the file")),
                ("dropped_records", integer("records dropped because the queue was full")),
                ("queue_len", integer("records waiting in the queue")),
                ("queue_capacity", integer("slots of the queue")),
                ("queue_high_water", integer("most records seen waiting at once")),
                ("flushes", integer("chunks closed and flushed so far")),
            ],
        ),
        _ => object(
            spec.description,
            &[("format", string("format of text (toml)")), ("text", string("the configuration file as loaded"))],
        ),
    };
    let mut schema = json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": spec.schema_name,
    });
    if let (Value::Object(root), Value::Object(body)) = (&mut schema, body) {
        root.extend(body);
    }
    schema
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn fault_names_list_every_set_bit() {
        let v = serde_json::to_value(FaultNames(fault::SOLVER | fault::EMERGENCY_STOP | (1 << 20))).unwrap();
        assert_eq!(v, json!(["solver", "emergency_stop", "bit_20"]));
        assert_eq!(serde_json::to_value(FaultNames(0)).unwrap(), json!([]));
    }

    #[test]
    fn non_finite_numbers_become_null() {
        let r = TickRecord { tau_kf: f64::NAN, tau_d: f64::INFINITY, ..TickRecord::default() };
        let mut out = Vec::new();
        Encoder::new(&[]).tick_message(2, &r, &mut out).unwrap();
        let v: Value = serde_json::from_slice(&out).unwrap();
        assert_eq!(v["tau_kf"], Value::Null);
        assert_eq!(v["tau_d"], Value::Null);
    }

    #[test]
    fn out_of_range_counts_are_clamped_not_a_panic() {
        let r = TickRecord { n_joints: 1000, horizon: 1000, ..TickRecord::default() };
        let enc = Encoder::new(&["hip".to_owned()]);
        let mut out = Vec::new();
        enc.tick_message(0, &r, &mut out).unwrap();
        let v: Value = serde_json::from_slice(&out).unwrap();
        assert_eq!(v["n_joints"], json!(MAX_JOINTS));
        assert!(v["q"]["hip"].is_number() && v["q"]["q7"].is_number());
        enc.tick_message(5, &r, &mut out).unwrap();
        let v: Value = serde_json::from_slice(&out).unwrap();
        assert_eq!(v["plan_p"].as_array().unwrap().len(), MAX_HORIZON);
    }

    #[test]
    fn the_sensor_message_names_the_imus_and_lists_non_finite_numbers() {
        let mut r = TickRecord { n_joints: 2, horizon: 1, request: 1, force_loop_faults: fault::ACTUATOR, ..TickRecord::default() };
        r.imu_euler_deg[4] = f64::NAN;
        r.imu_euler_deg[5] = -3.5;
        r.sensor_time_ns[sensor::IMU0 + 1] = 42;
        r.sensor_status[sensor::LOAD_CELL] = 2;
        r.q[5] = f64::NAN; // beyond n_joints: not in the log, so not listed
        r.plan_force[0] = f64::NEG_INFINITY;
        let mut out = Vec::new();
        Encoder::new(&[]).tick_message(9, &r, &mut out).unwrap();
        let v: Value = serde_json::from_slice(&out).unwrap();
        assert_eq!(v["imu"]["calf"], json!({ "yaw": 0.0, "pitch": null, "roll": -3.5, "time_ns": 42, "status": 0 }));
        assert_eq!(v["load_cell"], json!({ "time_ns": 0, "status": 2 }));
        assert_eq!((&v["request"], &v["request_code"]), (&json!("emergency_stop"), &json!(1)));
        assert_eq!(v["force_loop_fault_names"], json!(["actuator"]));
        assert_eq!(
            v["non_finite"],
            json!([
                { "field": "plan_force", "index": 0, "value": "-inf", "bits": f64::NEG_INFINITY.to_bits() },
                { "field": "imu_euler_deg", "index": 4, "value": "NaN", "bits": f64::NAN.to_bits() },
            ])
        );
    }

    #[test]
    fn every_tick_message_has_exactly_the_fields_its_schema_requires() {
        let r = TickRecord { n_joints: 3, horizon: 2, ..TickRecord::default() };
        let enc = Encoder::new(&[]);
        let mut out = Vec::new();
        for (index, spec) in TICK_CHANNELS.iter().enumerate() {
            enc.tick_message(index, &r, &mut out).unwrap();
            let v: Value = serde_json::from_slice(&out).unwrap();
            let mut keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
            keys.sort_unstable();
            let s = schema(spec, &[]);
            let mut required: Vec<&str> = s["required"].as_array().unwrap().iter().map(|k| k.as_str().unwrap()).collect();
            required.sort_unstable();
            assert_eq!(keys, required, "{}", spec.topic);
        }
    }

    #[test]
    fn every_schema_names_itself_and_requires_its_fields() {
        for spec in ALL_CHANNELS {
            let s = schema(&spec, &[]);
            assert_eq!(s["title"], json!(spec.schema_name));
            assert_eq!(s["type"], json!("object"));
            assert!(!s["required"].as_array().unwrap().is_empty(), "{}", spec.topic);
        }
    }
}
