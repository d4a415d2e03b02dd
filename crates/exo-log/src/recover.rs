//! `exo log recover`: a valid log from one cut off mid-write.
//!
//! The writer only ever appends whole chunks (see [`crate::LogOptions::flush_interval`]), so a
//! crash leaves the header, schemas, channels, metadata and complete chunks, followed by part
//! of one record. Recovery reads records in order, every length bounded by the bytes left and
//! by [`crate::MAX_RECORD_LEN`], and keeps every record that is complete and parses and every
//! chunk whose sizes are sane and whose CRC matches. A damaged record or chunk is skipped: the
//! reader resynchronises on the next valid record (a chunk that decodes and matches its CRC, a
//! metadata, schema or channel record that parses, or the data-end record) and keeps going.
//! What it kept goes to a new file with a summary, indexes and footer.

use std::collections::BTreeMap;
use std::fmt;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Metadata, Record, op};

use crate::LogError;
use crate::channels::{LOG_STATS, LogStats, RECOVERY_METADATA};
use crate::check::{require_magic, stats_from_json};
use crate::limits::{MAX_RECORD_LEN, bad_length, chunk_records, open_log, parse_record, read_record_at, read_up_to};

/// What [`recover`] kept.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecoverReport {
    /// The damaged file.
    pub input: PathBuf,
    /// The rebuilt file.
    pub output: PathBuf,
    /// Size of the input, bytes.
    pub input_size: u64,
    /// Bytes of the input that were complete records and kept.
    pub bytes_kept: u64,
    /// Messages kept.
    pub messages: u64,
    /// Chunks kept.
    pub chunks: u64,
    /// Metadata records kept.
    pub metadata: u64,
    /// Log time of the first and last message kept, Unix ns.
    pub time_range: Option<(u64, u64)>,
    /// Whether the input had its data-end record (it was closed, only its summary or footer
    /// was damaged).
    pub had_data_end: bool,
    /// Why the input was incomplete: where reading stopped and why (a record cut off or
    /// damaged, or a file that simply ends without its data-end record). `None` for a file
    /// whose data section was complete.
    pub stopped: Option<String>,
    /// The writer's last statistics found in the kept messages (dropped records).
    pub last_stats: Option<LogStats>,
    /// Damaged chunks skipped.
    pub chunks_skipped: u64,
    /// Bytes of the input skipped as damaged (not counting a cut-off tail).
    pub bytes_skipped: u64,
    /// What was skipped and why, one line per damaged region (at most
    /// [`MAX_DAMAGE_NOTES`], then a count).
    pub damage: Vec<String>,
}

/// The most damaged regions [`RecoverReport::damage`] describes one by one.
pub const MAX_DAMAGE_NOTES: usize = 20;

impl fmt::Display for RecoverReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let pct = if self.input_size > 0 { 100.0 * self.bytes_kept as f64 / self.input_size as f64 } else { 0.0 };
        writeln!(
            f,
            "recovered {} messages in {} chunks ({} of {} bytes, {pct:.1} %) into {}",
            self.messages,
            self.chunks,
            self.bytes_kept,
            self.input_size,
            self.output.display()
        )?;
        match self.time_range {
            Some((first, last)) => writeln!(
                f,
                "time      {} .. {} ({:.3} s); last timestamp {last} ns",
                crate::format_unix_ns(first),
                crate::format_unix_ns(last),
                last.saturating_sub(first) as f64 * 1e-9
            )?,
            None => writeln!(f, "time      no messages")?,
        }
        writeln!(
            f,
            "chunks    {} kept, {} damaged and skipped ({} bytes)",
            self.chunks, self.chunks_skipped, self.bytes_skipped
        )?;
        for note in &self.damage {
            writeln!(f, "skipped   {note}")?;
        }
        if let Some(s) = self.last_stats {
            writeln!(f, "records   {} dropped by the queue before the last kept statistics", s.dropped_records)?;
        }
        match &self.stopped {
            Some(reason) => write!(f, "stopped   {reason}"),
            None => write!(f, "stopped   at the data-end record (the data section was complete)"),
        }
    }
}

/// Where `exo log recover FILE` writes by default: `FILE` with `.recovered.mcap` in place of
/// its extension.
pub fn default_recovered_path(input: &Path) -> PathBuf {
    input.with_extension("recovered.mcap")
}

/// The schemas and channels seen so far, by their ids in the input.
#[derive(Default)]
struct Registry {
    schemas: BTreeMap<u16, (String, String, Vec<u8>)>,
    channels: BTreeMap<u16, mcap::records::Channel>,
}

/// Records of the input ready to be written, in order.
enum Kept {
    Schema(u16),
    Channel(u16),
    Message(MessageHeader, Vec<u8>),
    Metadata(Metadata),
}

/// Rebuilds a valid log at `output` from `input`, cut off mid-write or damaged: keeps every
/// complete record and every intact chunk, skipping damaged ones (see the module's
/// documentation), and writes them with a
/// new summary and footer (and an `exo.recovery` metadata record saying what happened).
/// Refuses to overwrite an existing `output`.
pub fn recover(input: impl AsRef<Path>, output: impl AsRef<Path>) -> Result<RecoverReport, LogError> {
    let (input, output) = (input.as_ref(), output.as_ref());
    let created = !output.exists();
    let result = recover_into(input, output);
    if result.is_err() && created && output.exists() {
        // Leave no half-written output behind.
        let _ = std::fs::remove_file(output);
    }
    result
}

fn recover_into(input: &Path, output: &Path) -> Result<RecoverReport, LogError> {
    let (mut file, input_size) = open_log(input)?;
    require_magic(&mut file, input)?;
    if output.exists() {
        return Err(LogError::invalid(output, "already exists; remove it or choose another output with -o"));
    }

    let mut registry = Registry::default();
    let mut profile = String::new();
    let mut bytes_kept = mcap::MAGIC.len() as u64;
    let mut chunks = 0u64;
    let mut scan = Scan::default();
    let mut had_data_end = false;
    let mut stopped = None;

    // Records are written as soon as the record holding them is known to be complete.
    let out_file = crate::writer::create_exclusive(output).map_err(|e| LogError::io("create", output, e))?;
    let out_sync = out_file.try_clone().map_err(|e| LogError::io("open a second handle to", output, e))?;
    let mut writer = Output::new(out_file, output)?;
    let read_err = |e| LogError::io("read", input, e);

    let mut at = mcap::MAGIC.len() as u64;
    while at < input_size {
        let raw = match read_record_at(&mut file, at, MAX_RECORD_LEN, input_size).map_err(read_err)? {
            Ok(raw) => raw,
            Err(why) => match resync(&mut file, at + 1, input_size).map_err(read_err)? {
                Some(next) => {
                    scan.damaged(format!("{why}; bytes {at}..{next} skipped"), next - at);
                    at = next;
                    continue;
                }
                None => {
                    stopped = Some(format!(
                        "{why}: the file is cut off or damaged there; {} bytes after it dropped",
                        input_size - at
                    ));
                    break;
                }
            },
        };
        let len = raw.bytes.len() as u64;
        let mut kept = Vec::new();
        let damaged = match raw.opcode {
            op::CHUNK => match chunk_records(&raw, at) {
                Ok(records) => {
                    for r in records {
                        kept.extend(keep(r, &mut registry, &mut scan));
                    }
                    chunks += 1;
                    None
                }
                Err(why) => {
                    scan.chunks_skipped += 1;
                    Some(why)
                }
            },
            op::DATA_END => {
                had_data_end = true;
                bytes_kept += len;
                break;
            }
            opcode if (op::HEADER..=op::DATA_END).contains(&opcode) => match parse_record(opcode, raw.body()) {
                Ok(Record::Header(h)) => {
                    profile = h.profile;
                    writer.set_profile(&profile);
                    None
                }
                Ok(record) => {
                    kept.extend(keep(record, &mut registry, &mut scan));
                    None
                }
                Err(e) => Some(format!("the record at offset {at}: {e}")),
            },
            opcode => Some(format!("the record at offset {at} has an unknown opcode {opcode:#04x}")),
        };
        if let Some(why) = damaged {
            // The record's own length may be what is damaged: look for the next valid record
            // from the byte after its start.
            match resync(&mut file, at + 1, input_size).map_err(read_err)? {
                Some(next) => {
                    scan.damaged(format!("{why}; bytes {at}..{next} skipped"), next - at);
                    at = next;
                    continue;
                }
                None => {
                    stopped = Some(format!("{why}; it and the {} bytes after it dropped", input_size - at));
                    break;
                }
            }
        }
        bytes_kept += len;
        at += len;
        for k in kept {
            writer.write(k, &registry)?;
        }
    }
    if stopped.is_none() && !had_data_end {
        stopped = Some(format!(
            "the file ends after its last complete record (byte {bytes_kept}) without a data-end record: the writer did not close it"
        ));
    }
    let report = RecoverReport {
        input: input.to_path_buf(),
        output: output.to_path_buf(),
        input_size,
        bytes_kept,
        messages: writer.messages,
        chunks,
        metadata: writer.metadata,
        time_range: writer.time_range,
        had_data_end,
        stopped,
        last_stats: writer.last_stats,
        chunks_skipped: scan.chunks_skipped,
        bytes_skipped: scan.bytes_skipped,
        damage: scan.notes(),
    };
    writer.finish(&report, &profile)?;
    out_sync.sync_all().map_err(|e| LogError::io("fsync", output, e))?;
    Ok(report)
}

/// Damage met while reading the input.
#[derive(Default)]
struct Scan {
    chunks_skipped: u64,
    bytes_skipped: u64,
    notes: Vec<String>,
    more: u64,
}

impl Scan {
    fn damaged(&mut self, note: String, bytes: u64) {
        self.bytes_skipped += bytes;
        if self.notes.len() < MAX_DAMAGE_NOTES {
            self.notes.push(note);
        } else {
            self.more += 1;
        }
    }

    fn notes(&self) -> Vec<String> {
        let mut notes = self.notes.clone();
        if self.more > 0 {
            notes.push(format!("and {} more damaged regions", self.more));
        }
        notes
    }
}

/// The offset of the next valid record at or after `from`: a chunk that decodes and matches
/// its CRC, a metadata, schema or channel record that parses, or the data-end record.
fn resync(file: &mut File, from: u64, size: u64) -> std::io::Result<Option<u64>> {
    const WINDOW: usize = 1 << 20;
    let mut window = vec![0u8; WINDOW + 9];
    let mut base = from;
    while base.saturating_add(9) <= size {
        file.seek(SeekFrom::Start(base))?;
        let n = read_up_to(file, &mut window)?;
        if n < 9 {
            break;
        }
        for i in 0..=(n - 9).min(WINDOW - 1) {
            let opcode = window[i];
            if !matches!(opcode, op::CHUNK | op::DATA_END | op::METADATA | op::SCHEMA | op::CHANNEL) {
                continue;
            }
            let mut len_bytes = [0u8; 8];
            len_bytes.copy_from_slice(&window[i + 1..i + 9]);
            let len = u64::from_le_bytes(len_bytes);
            let at = base + i as u64;
            let plausible = match opcode {
                op::DATA_END => len == 4,
                op::CHUNK => len >= 40,
                _ => true,
            };
            if !plausible || bad_length("record", at, len, MAX_RECORD_LEN, size).is_some() {
                continue;
            }
            let Ok(raw) = read_record_at(file, at, MAX_RECORD_LEN, size)? else {
                continue;
            };
            let valid = match opcode {
                op::CHUNK => chunk_records(&raw, at).is_ok(),
                _ => parse_record(opcode, raw.body()).is_ok(),
            };
            if valid {
                return Ok(Some(at));
            }
        }
        base += WINDOW as u64;
    }
    Ok(None)
}

/// Registers schemas and channels; returns what is to be written. A message on an unknown
/// channel is dropped (and noted).
fn keep(record: Record<'_>, registry: &mut Registry, scan: &mut Scan) -> Option<Kept> {
    match record {
        Record::Schema { header, data } => {
            registry.schemas.insert(header.id, (header.name, header.encoding, data.into_owned()));
            Some(Kept::Schema(header.id))
        }
        Record::Channel(c) => {
            let id = c.id;
            registry.channels.insert(id, c);
            Some(Kept::Channel(id))
        }
        Record::Message { header, data } => {
            if !registry.channels.contains_key(&header.channel_id) {
                scan.damaged(
                    format!(
                        "message {} refers to channel {} which was never defined; dropped",
                        header.sequence, header.channel_id
                    ),
                    0,
                );
                return None;
            }
            Some(Kept::Message(header, data.into_owned()))
        }
        Record::Metadata(m) => Some(Kept::Metadata(m)),
        // Indexes, statistics and the like are rebuilt; attachments are not written by exo.
        _ => None,
    }
}

/// The rebuilt file.
struct Output {
    path: PathBuf,
    mcap: Option<mcap::Writer<BufWriter<File>>>,
    pending: Option<File>,
    profile: String,
    /// Input channel ids already added.
    channels_added: BTreeMap<u16, ()>,
    schemas_added: BTreeMap<u16, ()>,
    stats_channels: Vec<u16>,
    messages: u64,
    metadata: u64,
    time_range: Option<(u64, u64)>,
    last_stats: Option<LogStats>,
    /// Log time at which the current output chunk started, to close chunks about once a second
    /// of data like the writer does.
    chunk_start: Option<u64>,
}

impl Output {
    fn new(file: File, path: &Path) -> Result<Self, LogError> {
        Ok(Self {
            path: path.to_path_buf(),
            mcap: None,
            pending: Some(file),
            profile: String::new(),
            channels_added: BTreeMap::new(),
            schemas_added: BTreeMap::new(),
            stats_channels: Vec::new(),
            messages: 0,
            metadata: 0,
            time_range: None,
            last_stats: None,
            chunk_start: None,
        })
    }

    fn set_profile(&mut self, profile: &str) {
        profile.clone_into(&mut self.profile);
    }

    /// The MCAP writer, created on first use so the input's header profile carries over.
    fn mcap(&mut self) -> Result<&mut mcap::Writer<BufWriter<File>>, LogError> {
        if self.mcap.is_none() {
            let file =
                self.pending.take().ok_or_else(|| LogError::Thread("recovery output already closed".to_owned()))?;
            let writer = mcap::WriteOptions::new()
                .profile(self.profile.clone())
                .library(concat!("exo-runtime/", env!("CARGO_PKG_VERSION"), " recover"))
                .compression_threads(0)
                .create(BufWriter::with_capacity(1 << 16, file))
                .map_err(|e| LogError::mcap("writing the header", &self.path, e))?;
            self.mcap = Some(writer);
        }
        self.mcap.as_mut().ok_or_else(|| LogError::Thread("recovery output missing".to_owned()))
    }

    fn write(&mut self, kept: Kept, registry: &Registry) -> Result<(), LogError> {
        let path_buf = self.path.clone();
        let path = path_buf.as_path();
        let err = |action| move |e| LogError::mcap(action, path, e);
        match kept {
            Kept::Schema(id) => {
                if let Some((name, encoding, data)) = registry.schemas.get(&id)
                    && self.schemas_added.insert(id, ()).is_none()
                {
                    self.mcap()?.add_schema_with_id(id, name, encoding, data).map_err(err("adding a schema"))?;
                }
            }
            Kept::Channel(id) => {
                if let Some(c) = registry.channels.get(&id)
                    && self.channels_added.insert(id, ()).is_none()
                {
                    if c.topic == LOG_STATS.topic {
                        self.stats_channels.push(id);
                    }
                    let (schema_id, topic, encoding, metadata) =
                        (c.schema_id, c.topic.clone(), c.message_encoding.clone(), c.metadata.clone());
                    self.mcap()?
                        .add_channel_with_id(id, schema_id, &topic, &encoding, &metadata)
                        .map_err(err("adding a channel"))?;
                }
            }
            Kept::Message(header, data) => {
                let t = header.log_time;
                if self.chunk_start.is_some_and(|start| t.saturating_sub(start) >= 1_000_000_000) {
                    self.mcap()?.flush().map_err(err("closing a chunk"))?;
                    self.chunk_start = None;
                }
                self.chunk_start.get_or_insert(t);
                if self.stats_channels.contains(&header.channel_id) {
                    self.last_stats = stats_from_json(&data).or(self.last_stats);
                }
                self.mcap()?.write_to_known_channel(&header, &data).map_err(err("writing a message"))?;
                self.messages += 1;
                self.time_range = Some(match self.time_range {
                    None => (t, t),
                    Some((a, b)) => (a.min(t), b.max(t)),
                });
            }
            Kept::Metadata(m) => {
                self.mcap()?.write_metadata(&m).map_err(err("writing metadata"))?;
                self.metadata += 1;
            }
        }
        Ok(())
    }

    fn finish(mut self, report: &RecoverReport, profile: &str) -> Result<(), LogError> {
        if self.mcap.is_none() {
            self.set_profile(profile);
        }
        let path = self.path.clone();
        let mut entries = BTreeMap::from([
            ("source".to_owned(), report.input.display().to_string()),
            ("source_bytes".to_owned(), report.input_size.to_string()),
            ("bytes_kept".to_owned(), report.bytes_kept.to_string()),
            ("messages".to_owned(), report.messages.to_string()),
            ("chunks".to_owned(), report.chunks.to_string()),
            ("chunks_skipped".to_owned(), report.chunks_skipped.to_string()),
            ("bytes_skipped".to_owned(), report.bytes_skipped.to_string()),
            ("stopped".to_owned(), report.stopped.clone().unwrap_or_else(|| "end of file".to_owned())),
        ]);
        if let Some((_, last)) = report.time_range {
            entries.insert("last_log_time".to_owned(), last.to_string());
        }
        let writer = self.mcap()?;
        writer
            .write_metadata(&Metadata { name: RECOVERY_METADATA.to_owned(), metadata: entries })
            .map_err(|e| LogError::mcap("writing the recovery metadata", &path, e))?;
        writer.finish().map_err(|e| LogError::mcap("writing the summary", &path, e))?;
        if let Some(writer) = self.mcap.take() {
            let mut inner = writer.into_inner();
            inner.flush().map_err(|e| LogError::io("write", &path, e))?;
        }
        Ok(())
    }
}
