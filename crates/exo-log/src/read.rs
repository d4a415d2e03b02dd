//! Reading the ticks of a log back into [`TickRecord`]s.

use std::fs::File;
use std::io::{BufReader, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use serde_json::Value;

use super::LogError;
use super::channels::{IMU_NAMES, JOINT_NAMES_KEY, OPTIONAL_TICK_CHANNELS, SENSORS, START_KEY, TICK_CHANNELS};
use super::check::{read_summary, require_magic};
use crate::record::{FLOAT_FIELDS, MAX_HORIZON, MAX_JOINTS, TickRecord, sensor};

/// A non-finite number listed in `/exo/sensors.non_finite`: field (into [`FLOAT_FIELDS`]),
/// element and bits.
type NonFinite = (usize, usize, u64);

/// The tick being reassembled: the record, the channels seen (bits of [`TICK_CHANNELS`]) and
/// the exact non-finite numbers to restore once every channel is in.
struct Partial {
    record: TickRecord,
    seen: u16,
    non_finite: Vec<NonFinite>,
}

/// Iterates over the ticks of a log, each rebuilt from its tick-channel messages, in file
/// order; every field reads back bit for bit. The log's summary says which tick channels it
/// has: a log without `/exo/sensors` (written before `TickRecord` v3) is read without the raw
/// sensor fields (left at zero, see [`Self::has_raw_sensors`]) and with its non-finite numbers
/// (written as `null`) as NaN. Events, statistics and the configuration are skipped. A last
/// tick cut off by a crash (some of its channels missing at the end of a recovered file) is
/// skipped and reported by [`Self::incomplete_tail`].
pub struct TickReader {
    path: PathBuf,
    messages: mcap::io::MessageReader<BufReader<File>>,
    /// Bits of [`TICK_CHANNELS`] the log has: a tick is complete when all of them are seen.
    complete: u16,
    current: Option<Partial>,
    incomplete_tail: Option<u64>,
    done: bool,
}

impl std::fmt::Debug for TickReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TickReader").field("path", &self.path).finish_non_exhaustive()
    }
}

impl TickReader {
    /// Opens a log (a complete file with its summary: one cut off mid-write goes through
    /// [`super::recover`] first). Fails if the log has some tick channels but not all of those
    /// every exo log has.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, LogError> {
        let path = path.as_ref();
        let mut file = File::open(path).map_err(|e| LogError::io("open", path, e))?;
        let size = file.metadata().map_err(|e| LogError::io("stat", path, e))?.len();
        require_magic(&mut file, path)?;
        let summary = read_summary(&mut file, size)
            .map_err(|e| LogError::invalid(path, format!("cannot read the summary section ({e}); `exo log recover` rebuilds it")))?
            .ok_or_else(|| {
                LogError::invalid(path, "the file has no summary section (it was not closed); `exo log recover` rebuilds one")
            })?;
        let mut complete = 0u16;
        for (i, spec) in TICK_CHANNELS.iter().enumerate() {
            if summary.channels.values().any(|c| c.topic == spec.topic) {
                complete |= 1 << i;
            }
        }
        let missing: Vec<&str> = TICK_CHANNELS
            .iter()
            .enumerate()
            .filter(|(i, spec)| complete & (1 << i) == 0 && !OPTIONAL_TICK_CHANNELS.contains(spec))
            .map(|(_, spec)| spec.topic)
            .collect();
        if complete != 0 && !missing.is_empty() {
            return Err(LogError::invalid(path, format!("the log has tick channels but not {}", missing.join(", "))));
        }
        file.seek(SeekFrom::Start(0)).map_err(|e| LogError::io("seek in", path, e))?;
        Ok(Self {
            path: path.to_path_buf(),
            messages: mcap::io::MessageReader::new(BufReader::new(file)),
            complete,
            current: None,
            incomplete_tail: None,
            done: false,
        })
    }

    /// Whether the log has `/exo/sensors`, the raw sensor readings replay needs (logs written
    /// before `TickRecord` v3 do not).
    pub fn has_raw_sensors(&self) -> bool {
        TICK_CHANNELS.iter().position(|c| c.topic == SENSORS.topic).is_some_and(|i| self.complete & (1 << i) != 0)
    }

    /// The tick skipped at the end because some of its channels were missing, if any.
    pub fn incomplete_tail(&self) -> Option<u64> {
        self.incomplete_tail
    }

    fn next_tick(&mut self) -> Result<Option<TickRecord>, LogError> {
        loop {
            let Some(message) = self.messages.next() else {
                if let Some(partial) = self.current.take() {
                    self.incomplete_tail = Some(partial.record.tick);
                }
                return Ok(None);
            };
            let message = message.map_err(|e| LogError::mcap("reading messages", &self.path, e))?;
            let Some(index) = TICK_CHANNELS.iter().position(|c| c.topic == message.channel.topic) else {
                continue;
            };
            if self.complete & (1 << index) == 0 {
                // A channel the summary does not list: not part of this log's ticks.
                continue;
            }
            let topic = TICK_CHANNELS[index].topic;
            let context = |m: String| LogError::invalid(&self.path, format!("{topic} message {}: {m}", message.sequence));
            let value: Value = serde_json::from_slice(&message.data).map_err(|e| context(format!("not JSON: {e}")))?;
            let tick = uint(&value, "tick").map_err(context)?;
            let start = message.channel.metadata.get(START_KEY).and_then(|s| s.parse::<u64>().ok()).unwrap_or(0);
            let time_ns = message.log_time.saturating_sub(start);

            let partial = match &mut self.current {
                Some(partial) if partial.record.tick == tick => partial,
                Some(partial) => {
                    return Err(LogError::invalid(
                        &self.path,
                        format!("tick {} is incomplete: its messages are interleaved with tick {tick}'s", partial.record.tick),
                    ));
                }
                None => self.current.insert(Partial {
                    record: TickRecord { tick, time_ns, ..TickRecord::default() },
                    seen: 0,
                    non_finite: Vec::new(),
                }),
            };
            if partial.seen & (1 << index) != 0 {
                return Err(LogError::invalid(&self.path, format!("tick {tick} has two {topic} messages")));
            }
            if partial.record.time_ns != time_ns {
                return Err(LogError::invalid(
                    &self.path,
                    format!("tick {tick}: {topic} has another time than the tick's other channels"),
                ));
            }
            let names = message.channel.metadata.get(JOINT_NAMES_KEY);
            decode(index, &value, names.map(String::as_str), &mut partial.record, &mut partial.non_finite)
                .map_err(|m| LogError::invalid(&self.path, format!("{topic} message of tick {tick}: {m}")))?;
            partial.seen |= 1 << index;
            if partial.seen == self.complete {
                let Some(mut partial) = self.current.take() else { continue };
                restore_non_finite(&mut partial.record, &partial.non_finite)
                    .map_err(|m| LogError::invalid(&self.path, format!("{} of tick {tick}: {m}", SENSORS.topic)))?;
                return Ok(Some(partial.record));
            }
        }
    }
}

impl Iterator for TickReader {
    type Item = Result<TickRecord, LogError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        match self.next_tick() {
            Ok(Some(record)) => Some(Ok(record)),
            Ok(None) => {
                self.done = true;
                None
            }
            Err(e) => {
                self.done = true;
                Some(Err(e))
            }
        }
    }
}

fn field<'a>(v: &'a Value, key: &str) -> Result<&'a Value, String> {
    v.get(key).ok_or_else(|| format!("field `{key}` is missing"))
}

/// A number; `null` (how JSON carries NaN and infinities) reads as NaN.
fn num(v: &Value, key: &str) -> Result<f64, String> {
    match field(v, key)? {
        Value::Null => Ok(f64::NAN),
        x => x.as_f64().ok_or_else(|| format!("field `{key}` = {x} is not a number")),
    }
}

fn uint(v: &Value, key: &str) -> Result<u64, String> {
    let x = field(v, key)?;
    x.as_u64().ok_or_else(|| format!("field `{key}` = {x} is not a non-negative integer"))
}

fn small<T: TryFrom<u64>>(v: &Value, key: &str) -> Result<T, String> {
    let x = uint(v, key)?;
    T::try_from(x).map_err(|_| format!("field `{key}` = {x} is out of range"))
}

fn vec3(v: &Value, key: &str, out: &mut [f64]) -> Result<(), String> {
    let o = field(v, key)?;
    for (slot, axis) in out.iter_mut().zip(["x", "y", "z"]) {
        *slot = num(o, axis).map_err(|m| format!("{key}.{m}"))?;
    }
    Ok(())
}

fn numbers(v: &Value, key: &str, out: &mut [f64], len: usize) -> Result<(), String> {
    let items = field(v, key)?.as_array().ok_or_else(|| format!("field `{key}` is not an array"))?;
    if items.len() != len {
        return Err(format!("field `{key}` has {} entries, the horizon is {len}", items.len()));
    }
    for (i, (slot, x)) in out.iter_mut().zip(items).enumerate() {
        *slot = match x {
            Value::Null => f64::NAN,
            x => x.as_f64().ok_or_else(|| format!("field `{key}[{i}]` = {x} is not a number"))?,
        };
    }
    Ok(())
}

/// Puts the exact non-finite numbers listed in `/exo/sensors` in place of the NaN their
/// `null` read as; each must be one the other channels wrote as `null`.
fn restore_non_finite(r: &mut TickRecord, entries: &[NonFinite]) -> Result<(), String> {
    let fields = r.floats_mut();
    for &(field, index, bits) in entries {
        let name = FLOAT_FIELDS[field];
        let slot = fields[field].get_mut(index).ok_or_else(|| format!("non_finite lists {name}[{index}], beyond the field"))?;
        if !slot.is_nan() {
            return Err(format!("non_finite lists {name}[{index}], which its channel wrote as a number"));
        }
        *slot = f64::from_bits(bits);
    }
    Ok(())
}

/// A timestamp and status of `/exo/sensors` into slot `index` of the record's arrays.
fn stamp(v: &Value, key: &str, r: &mut TickRecord, index: usize) -> Result<(), String> {
    let o = field(v, key)?;
    r.sensor_time_ns[index] = uint(o, "time_ns").map_err(|m| format!("{key}.{m}"))?;
    r.sensor_status[index] = small(o, "status").map_err(|m| format!("{key}.{m}"))?;
    Ok(())
}

/// The `non_finite` entries of `/exo/sensors`.
fn non_finite_entries(v: &Value, out: &mut Vec<NonFinite>) -> Result<(), String> {
    let items = field(v, "non_finite")?.as_array().ok_or("field `non_finite` is not an array")?;
    for (i, item) in items.iter().enumerate() {
        let context = |m: String| format!("non_finite[{i}].{m}");
        let name = field(item, "field").map_err(context)?;
        let field_index = FLOAT_FIELDS
            .iter()
            .position(|f| Some(*f) == name.as_str())
            .ok_or_else(|| format!("non_finite[{i}]: {name} is not an f64 field of TickRecord"))?;
        let index = usize::try_from(uint(item, "index").map_err(context)?).map_err(|_| format!("non_finite[{i}].index is out of range"))?;
        let bits = uint(item, "bits").map_err(context)?;
        if f64::from_bits(bits).is_finite() {
            return Err(format!("non_finite[{i}]: bits {bits:#x} are a finite number"));
        }
        out.push((field_index, index, bits));
    }
    Ok(())
}

/// Fills the fields of tick channel `index` from its JSON; `/exo/sensors` also adds its
/// non-finite numbers to `non_finite`.
fn decode(
    index: usize,
    v: &Value,
    joint_names: Option<&str>,
    r: &mut TickRecord,
    non_finite: &mut Vec<NonFinite>,
) -> Result<(), String> {
    match index {
        0 => {
            let n: u32 = small(v, "n_joints")?;
            if n as usize > MAX_JOINTS {
                return Err(format!("field `n_joints` = {n} exceeds {MAX_JOINTS}"));
            }
            r.n_joints = n;
            let q = field(v, "q")?;
            let configured: Vec<&str> = joint_names.unwrap_or("").split(',').filter(|s| !s.is_empty()).collect();
            for i in 0..n as usize {
                let name = configured.get(i).map_or_else(|| format!("q{i}"), |s| (*s).to_owned());
                r.q[i] = num(q, &name).map_err(|m| format!("q.{m}"))?;
            }
            vec3(v, "gravity_base", &mut r.gravity_base)
        }
        1 => {
            for (key, w) in [("front", &mut r.wrench_front), ("rear", &mut r.wrench_rear)] {
                let o = field(v, key)?;
                vec3(o, "force", &mut w[..3]).map_err(|m| format!("{key}.{m}"))?;
                vec3(o, "torque", &mut w[3..]).map_err(|m| format!("{key}.{m}"))?;
            }
            Ok(())
        }
        2 => {
            r.knee_flexion = num(v, "flexion")?;
            r.tau_kf = num(v, "tau_kf")?;
            r.tau_d = num(v, "tau_d")?;
            r.tau_hat = num(v, "tau_hat")?;
            Ok(())
        }
        3 => {
            r.activation = num(v, "E")?;
            r.activation_mean = num(v, "mean")?;
            r.activation_std = num(v, "std")?;
            Ok(())
        }
        4 => {
            r.fatigue = num(v, "V")?;
            r.fatigue_mode = small(v, "mode_code")?;
            Ok(())
        }
        5 => {
            r.law = small(v, "law_code")?;
            r.solver_status = small(v, "status")?;
            // Logs before TickRecord v3 have no solver path.
            r.solver_path = if v.get("path_code").is_some() { small(v, "path_code")? } else { 0 };
            r.solver_iterations = small(v, "iterations")?;
            r.solver_time = num(v, "time")?;
            r.solver_cost = num(v, "cost")?;
            let horizon: u32 = small(v, "horizon")?;
            if horizon as usize > MAX_HORIZON {
                return Err(format!("field `horizon` = {horizon} exceeds {MAX_HORIZON}"));
            }
            r.horizon = horizon;
            numbers(v, "plan_p", &mut r.plan_p, horizon as usize)?;
            numbers(v, "plan_force", &mut r.plan_force, horizon as usize)?;
            numbers(v, "plan_fatigue", &mut r.plan_fatigue, horizon as usize)
        }
        6 => {
            r.force_ref = num(v, "force_ref")?;
            r.force_measured = num(v, "force_measured")?;
            r.motor_position = num(v, "motor_position")?;
            r.motor_velocity = num(v, "motor_velocity")?;
            r.motor_current = num(v, "motor_current")?;
            r.power = num(v, "power")?;
            r.actuator_faults = small(v, "faults")?;
            Ok(())
        }
        7 => {
            r.supervisor = small(v, "state_code")?;
            r.faults = small(v, "faults")?;
            Ok(())
        }
        8 => {
            r.wake_latency = num(v, "wake_latency")?;
            r.compute_time = num(v, "compute_time")?;
            r.overruns = uint(v, "overruns")?;
            r.dropped_records = uint(v, "dropped_records")?;
            // Logs written before the field: 0.
            r.force_overruns = v.get("force_overruns").map_or(Ok(0), |_| uint(v, "force_overruns"))?;
            Ok(())
        }
        _ => {
            let imus = field(v, "imu")?;
            for (k, name) in IMU_NAMES.iter().enumerate() {
                let imu = field(imus, name).map_err(|m| format!("imu.{m}"))?;
                for (j, angle) in ["yaw", "pitch", "roll"].iter().enumerate() {
                    r.imu_euler_deg[3 * k + j] = num(imu, angle).map_err(|m| format!("imu.{name}.{m}"))?;
                }
                stamp(imus, name, r, sensor::IMU0 + k).map_err(|m| format!("imu.{m}"))?;
            }
            stamp(v, "wrench_front", r, sensor::WRENCH_FRONT)?;
            stamp(v, "wrench_rear", r, sensor::WRENCH_REAR)?;
            stamp(v, "load_cell", r, sensor::LOAD_CELL)?;
            let actuator = field(v, "actuator")?;
            r.sensor_status[sensor::ACTUATOR] = small(actuator, "status").map_err(|m| format!("actuator.{m}"))?;
            r.request = small(v, "request_code")?;
            r.force_loop_faults = small(v, "force_loop_faults")?;
            non_finite_entries(v, non_finite)
        }
    }
}

/// Copies the log at `from` to `to` without the messages and channel of `topic`, as a log of
/// an older writer that did not have it.
#[cfg(test)]
pub(crate) fn copy_without_channel(from: &Path, to: &Path, topic: &str) {
    #![allow(clippy::unwrap_used)]
    let bytes = std::fs::read(from).unwrap();
    let mut out = mcap::Writer::new(std::io::BufWriter::new(File::create(to).unwrap())).unwrap();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        if message.channel.topic != topic {
            out.write(&message).unwrap();
        }
    }
    out.finish().unwrap();
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::panic)]
    use super::*;
    use crate::log::demo::{demo_options, synthetic_tick};
    use crate::log::{LogOptions, LogWriter};

    fn write(path: &Path, ticks: &[TickRecord]) {
        let options = LogOptions { queue_capacity: 64, start_unix_ns: Some(1_700_000_000_000_000_000), ..demo_options() };
        let (logger, writer) = LogWriter::create(path, &options).unwrap();
        for r in ticks {
            assert!(logger.push(r));
        }
        writer.finish().unwrap();
    }

    fn float_bits(r: &TickRecord) -> Vec<u64> {
        r.floats().iter().flat_map(|f| f.iter().map(|x| x.to_bits())).collect()
    }

    /// `r` with every f64 zeroed: what `==` can compare whatever the NaNs.
    fn without_floats(r: &TickRecord) -> TickRecord {
        let mut r = *r;
        for field in r.floats_mut() {
            field.fill(0.0);
        }
        r
    }

    #[test]
    fn non_finite_numbers_anywhere_read_back_bit_for_bit() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("nf.mcap");
        let odd_nan = f64::from_bits(0xfff8_0000_dead_beef);
        let mut ticks: Vec<TickRecord> = (0..5).map(synthetic_tick).collect();
        ticks[1].imu_euler_deg[4] = f64::INFINITY;
        ticks[1].wrench_front[2] = f64::NEG_INFINITY;
        ticks[2].force_measured = odd_nan;
        ticks[2].motor_velocity = f64::NAN;
        ticks[3].q[4] = -f64::NAN;
        ticks[3].plan_force[9] = f64::INFINITY;
        ticks[4].activation_std = f64::NAN;
        ticks[4].solver_cost = f64::NEG_INFINITY;
        write(&path, &ticks);

        let reader = TickReader::open(&path).unwrap();
        assert!(reader.has_raw_sensors());
        let back: Vec<TickRecord> = reader.map(Result::unwrap).collect();
        assert_eq!(back.len(), ticks.len());
        for (b, t) in back.iter().zip(&ticks) {
            assert_eq!(float_bits(b), float_bits(t), "tick {}", t.tick);
            assert_eq!(without_floats(b), without_floats(t), "tick {}", t.tick);
        }
        assert_eq!(back[2].force_measured.to_bits(), odd_nan.to_bits());
    }

    #[test]
    fn a_log_without_the_sensor_channel_is_read_without_raw_readings() {
        let dir = tempfile::tempdir().unwrap();
        let (new, old) = (dir.path().join("new.mcap"), dir.path().join("old.mcap"));
        let mut ticks: Vec<TickRecord> = (0..3).map(synthetic_tick).collect();
        ticks[1].tau_kf = f64::INFINITY;
        write(&new, &ticks);
        copy_without_channel(&new, &old, SENSORS.topic);

        let reader = TickReader::open(&old).unwrap();
        assert!(!reader.has_raw_sensors());
        let back: Vec<TickRecord> = reader.map(Result::unwrap).collect();
        assert_eq!(back.len(), 3);
        for (b, t) in back.iter().zip(&ticks) {
            assert_eq!(b.imu_euler_deg, [0.0; 12]);
            assert_eq!((b.sensor_time_ns, b.sensor_status, b.request, b.force_loop_faults), ([0; 7], [0; 8], 0, 0));
            assert_eq!((b.q, b.force_measured, b.solver_path), (t.q, t.force_measured, t.solver_path));
        }
        // Without the exact bits, a non-finite number is NaN.
        assert!(back[1].tau_kf.is_nan());
    }

    #[test]
    fn a_log_missing_a_channel_every_log_has_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let (full, cut) = (dir.path().join("full.mcap"), dir.path().join("cut.mcap"));
        write(&full, &[synthetic_tick(0)]);
        copy_without_channel(&full, &cut, "/exo/timing");
        let err = TickReader::open(&cut).unwrap_err().to_string();
        assert!(err.contains("not /exo/timing"), "{err}");
    }

    #[test]
    fn a_non_finite_entry_for_a_number_is_refused() {
        let mut r = synthetic_tick(7);
        let err = restore_non_finite(&mut r, &[(0, 0, f64::NAN.to_bits())]).unwrap_err();
        assert!(err.contains("q[0]"), "{err}");
        let err = restore_non_finite(&mut r, &[(0, MAX_JOINTS, f64::NAN.to_bits())]).unwrap_err();
        assert!(err.contains("beyond"), "{err}");
        let mut entries = Vec::new();
        let v = serde_json::json!({ "non_finite": [{ "field": "tau_kf", "index": 0, "value": "NaN", "bits": 1 }] });
        let err = non_finite_entries(&v, &mut entries).unwrap_err();
        assert!(err.contains("finite number"), "{err}");
    }
}
