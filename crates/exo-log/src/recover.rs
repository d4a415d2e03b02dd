//! `exo log recover`: a valid log from one cut off mid-write.
//!
//! The writer only ever appends whole chunks (see [`crate::LogOptions::flush_interval`]), so a
//! crash leaves the header, schemas, channels, metadata and complete chunks, followed by part
//! of one record. Recovery reads records in order and keeps every one that is complete and,
//! for chunks, whose CRC matches; it stops at the first record that is cut off or damaged and
//! writes what it kept to a new file with a summary, indexes and footer.

use std::collections::BTreeMap;
use std::fmt;
use std::fs::File;
use std::io::{BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Metadata, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

use crate::LogError;
use crate::channels::{LOG_STATS, LogStats, RECOVERY_METADATA};
use crate::check::{explain, require_magic, stats_from_json};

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
}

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
/// complete record up to the first one that is cut off or fails its CRC, and writes them with a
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
    let mut file = File::open(input).map_err(|e| LogError::io("open", input, e))?;
    let input_size = file.metadata().map_err(|e| LogError::io("stat", input, e))?.len();
    require_magic(&mut file, input)?;
    if output.exists() {
        return Err(LogError::invalid(output, "already exists; remove it or choose another output with -o"));
    }

    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_end_magic(true)
            .with_emit_chunks(true)
            .with_record_length_limit(usize::try_from(input_size).unwrap_or(usize::MAX)),
    );
    let mut source = BufReader::with_capacity(1 << 16, file);
    let mut registry = Registry::default();
    let mut kept: Vec<Kept> = Vec::new();
    let mut profile = String::new();
    let mut bytes_kept = mcap::MAGIC.len() as u64;
    let mut chunks = 0u64;
    let mut had_data_end = false;
    let mut stopped = None;

    // Records are written as soon as the record holding them is known to be complete.
    let out_file = File::create(output).map_err(|e| LogError::io("create", output, e))?;
    let out_sync = out_file.try_clone().map_err(|e| LogError::io("open a second handle to", output, e))?;
    let mut writer = Output::new(out_file, output)?;

    loop {
        let Some(event) = reader.next_event() else { break };
        match event {
            Err(e) => {
                stopped = Some(format!(
                    "{} at byte {bytes_kept}; {} bytes after it dropped",
                    explain(&e),
                    input_size.saturating_sub(bytes_kept)
                ));
                break;
            }
            Ok(LinearReadEvent::ReadRequest(n)) => {
                let read = read_some(&mut source, reader.insert(n)).map_err(|e| LogError::io("read", input, e))?;
                reader.notify_read(read);
            }
            Ok(LinearReadEvent::Record { opcode, data }) => {
                let record_len = 9 + data.len() as u64;
                let record = match mcap::parse_record(opcode, data) {
                    Ok(record) => record,
                    Err(e) => {
                        stopped = Some(format!("the record at byte {bytes_kept} (opcode {opcode:#04x}) does not parse: {e}"));
                        break;
                    }
                };
                match record {
                    Record::Header(h) => {
                        profile = h.profile;
                        writer.set_profile(&profile);
                    }
                    Record::Chunk { header, data } => {
                        // Read the whole chunk first: a chunk that fails its CRC is dropped whole.
                        let mut inner = Vec::new();
                        let mut failure = None;
                        match mcap::read::ChunkReader::new(header, &data) {
                            Err(e) => failure = Some(e),
                            Ok(chunk) => {
                                for record in chunk {
                                    match record {
                                        Ok(r) => inner.push(r),
                                        Err(e) => {
                                            failure = Some(e);
                                            break;
                                        }
                                    }
                                }
                            }
                        }
                        if let Some(e) = failure {
                            stopped = Some(format!(
                                "the chunk at byte {bytes_kept} is unreadable ({}); it and the {} bytes after it dropped",
                                explain(&e),
                                input_size.saturating_sub(bytes_kept + record_len)
                            ));
                            break;
                        }
                        for r in inner {
                            if let Some(k) = keep(r, &mut registry, &mut stopped) {
                                kept.push(k);
                            }
                        }
                        chunks += 1;
                    }
                    Record::DataEnd(_) => {
                        had_data_end = true;
                        bytes_kept += record_len;
                        break;
                    }
                    other => {
                        if let Some(k) = keep(other, &mut registry, &mut stopped) {
                            kept.push(k);
                        }
                    }
                }
                if stopped.is_some() {
                    break;
                }
                bytes_kept += record_len;
                for k in kept.drain(..) {
                    writer.write(k, &registry)?;
                }
            }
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
    };
    writer.finish(&report, &profile)?;
    out_sync.sync_all().map_err(|e| LogError::io("fsync", output, e))?;
    Ok(report)
}

fn read_some(source: &mut impl std::io::Read, buf: &mut [u8]) -> std::io::Result<usize> {
    loop {
        match source.read(buf) {
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            other => return other,
        }
    }
}

/// Registers schemas and channels; returns what is to be written. A message on an unknown
/// channel stops recovery (`stopped`).
fn keep(record: Record<'_>, registry: &mut Registry, stopped: &mut Option<String>) -> Option<Kept> {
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
                *stopped = Some(format!("a message refers to channel {} which was never defined", header.channel_id));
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
            let file = self.pending.take().ok_or_else(|| LogError::Thread("recovery output already closed".to_owned()))?;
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
