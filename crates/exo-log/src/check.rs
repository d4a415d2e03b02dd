//! `exo log info` and `exo log check`: what a log holds, and whether it is sound.

use std::collections::BTreeMap;
use std::fmt;
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use mcap::records::{Record, op};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions, SummaryReadEvent, SummaryReader, SummaryReaderOptions};
use serde_json::Value;

use crate::LogError;
use crate::channels::{CLOSE_METADATA, LOG_STATS, LogStats, MESSAGE_ENCODING, RECOVERY_METADATA, START_KEY};

/// One channel of a log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    /// Channel id.
    pub id: u16,
    /// Topic.
    pub topic: String,
    /// Schema name (empty if none).
    pub schema_name: String,
    /// Schema encoding (`jsonschema`).
    pub schema_encoding: String,
    /// Message encoding (`json`).
    pub message_encoding: String,
    /// Messages on the channel.
    pub messages: u64,
}

/// What `exo log info` shows: the summary of a closed (or recovered) log.
#[derive(Debug, Clone)]
pub struct LogInfo {
    /// The file.
    pub path: PathBuf,
    /// Its size, bytes.
    pub file_size: u64,
    /// MCAP header profile (`exo`).
    pub profile: String,
    /// MCAP header library.
    pub library: String,
    /// Wall-clock start of the session, Unix ns, if recorded.
    pub start_unix_ns: Option<u64>,
    /// Log time of the first and last message, Unix ns.
    pub time_range: Option<(u64, u64)>,
    /// Messages in the file.
    pub messages: u64,
    /// Chunks in the file.
    pub chunks: usize,
    /// Channels by id.
    pub channels: Vec<ChannelInfo>,
    /// Metadata records, by name.
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    /// The writer's last statistics (`/exo/log`), with the dropped-record count.
    pub last_stats: Option<LogStats>,
}

impl LogInfo {
    /// Seconds between the first and last message.
    pub fn duration_s(&self) -> f64 {
        self.time_range.map_or(0.0, |(a, b)| b.saturating_sub(a) as f64 * 1e-9)
    }

    /// Records dropped because the queue was full, from the last statistics.
    pub fn dropped_records(&self) -> Option<u64> {
        self.last_stats.map(|s| s.dropped_records)
    }

    /// The metadata record `name`, if present.
    pub fn metadata(&self, name: &str) -> Option<&BTreeMap<String, String>> {
        self.metadata.iter().find(|(n, _)| n == name).map(|(_, m)| m)
    }
}

impl fmt::Display for LogInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "file      {} ({} bytes), profile '{}', library '{}'",
            self.path.display(),
            self.file_size,
            self.profile,
            self.library
        )?;
        match self.start_unix_ns {
            Some(start) => writeln!(f, "start     {} (unix {start} ns)", crate::format_unix_ns(start))?,
            None => writeln!(f, "start     unknown (no exo.session metadata)")?,
        }
        writeln!(f, "duration  {:.3} s, {} messages in {} chunks", self.duration_s(), self.messages, self.chunks)?;
        let state = if self.metadata(RECOVERY_METADATA).is_some() {
            "recovered by `exo log recover` (the writer did not close it)"
        } else if self.metadata(CLOSE_METADATA).is_some() {
            "closed cleanly by the writer"
        } else {
            "summary present, no exo close record"
        };
        writeln!(f, "state     {state}")?;
        match self.last_stats {
            Some(s) => writeln!(
                f,
                "records   pushed {}, written {}, dropped {} (queue {} slots, high water {})",
                s.records_pushed, s.records_written, s.dropped_records, s.queue_capacity, s.queue_high_water
            )?,
            None => writeln!(f, "records   no /exo/log statistics")?,
        }
        writeln!(f, "channels")?;
        writeln!(f, "  {:>3}  {:<16} {:<15} {:<16} {:>9} {:>8}", "id", "topic", "schema", "encoding", "messages", "rate Hz")?;
        let duration = self.duration_s();
        for c in &self.channels {
            let rate = if duration > 0.0 { format!("{:.2}", c.messages as f64 / duration) } else { "-".to_owned() };
            let encoding = format!("{}/{}", c.message_encoding, c.schema_encoding);
            writeln!(f, "  {:>3}  {:<16} {:<15} {:<16} {:>9} {:>8}", c.id, c.topic, c.schema_name, encoding, c.messages, rate)?;
        }
        for (name, entries) in &self.metadata {
            let shown: Vec<String> = entries
                .iter()
                .map(|(k, v)| if v.len() > 60 { format!("{k}=<{} bytes>", v.len()) } else { format!("{k}={v}") })
                .collect();
            writeln!(f, "metadata  {name}: {}", shown.join(", "))?;
        }
        Ok(())
    }
}

/// What `exo log check` verified.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CheckReport {
    /// The file.
    pub path: PathBuf,
    /// Its size, bytes.
    pub file_size: u64,
    /// Messages read (every one decoded as JSON where the channel says `json`).
    pub messages: u64,
    /// Chunks listed in the summary, each found where its index says.
    pub chunks: usize,
    /// Channels.
    pub channels: usize,
    /// Log time of the first and last message, Unix ns.
    pub time_range: Option<(u64, u64)>,
}

impl fmt::Display for CheckReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}: ok: {} messages on {} channels in {} chunks; magic, CRCs (chunks, data and summary sections), summary, indexes and JSON all valid",
            self.path.display(),
            self.messages,
            self.channels,
            self.chunks
        )
    }
}

fn open(path: &Path) -> Result<(File, u64), LogError> {
    let file = File::open(path).map_err(|e| LogError::io("open", path, e))?;
    let size = file.metadata().map_err(|e| LogError::io("stat", path, e))?.len();
    Ok((file, size))
}

/// Fails unless the file starts with the MCAP magic.
pub(crate) fn require_magic(file: &mut File, path: &Path) -> Result<(), LogError> {
    let mut magic = [0u8; 8];
    let n = read_up_to(file, &mut magic).map_err(|e| LogError::io("read", path, e))?;
    if n < magic.len() || magic != *mcap::MAGIC {
        return Err(LogError::invalid(path, "not an MCAP file (it does not start with the MCAP magic bytes)"));
    }
    file.seek(SeekFrom::Start(0)).map_err(|e| LogError::io("seek in", path, e))?;
    Ok(())
}

fn read_up_to(file: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut filled = 0;
    while filled < buf.len() {
        match file.read(&mut buf[filled..]) {
            Ok(0) => break,
            Ok(n) => filled += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(filled)
}

/// Reads the summary section through the footer, as an indexed reader (Foxglove) does.
pub(crate) fn read_summary(file: &mut File, size: u64) -> mcap::McapResult<Option<mcap::Summary>> {
    let mut reader = SummaryReader::new_with_options(SummaryReaderOptions::default().with_file_size(size));
    while let Some(event) = reader.next_event() {
        match event? {
            SummaryReadEvent::ReadRequest(n) => {
                let read = read_up_to(file, reader.insert(n))?;
                reader.notify_read(read);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = file.seek(to)?;
                reader.notify_seeked(pos);
            }
        }
    }
    Ok(reader.finish())
}

/// Reads the record at `offset`: its opcode and body.
fn read_record_at(file: &mut File, offset: u64, max_len: u64) -> std::io::Result<Option<(u8, Vec<u8>)>> {
    file.seek(SeekFrom::Start(offset))?;
    let mut head = [0u8; 9];
    if read_up_to(file, &mut head)? < head.len() {
        return Ok(None);
    }
    let mut len_bytes = [0u8; 8];
    len_bytes.copy_from_slice(&head[1..]);
    let len = u64::from_le_bytes(len_bytes);
    if len > max_len {
        return Ok(None);
    }
    let mut body = vec![0u8; len as usize];
    if read_up_to(file, &mut body)? < body.len() {
        return Ok(None);
    }
    Ok(Some((head[0], body)))
}

/// What `exo log info` prints: channels, message counts, duration, schemas, metadata and the
/// dropped-record count. Needs the summary section (a file cut off mid-write goes through
/// [`crate::recover`] first).
pub fn info(path: impl AsRef<Path>) -> Result<LogInfo, LogError> {
    let path = path.as_ref();
    let (mut file, size) = open(path)?;
    require_magic(&mut file, path)?;
    let (profile, library) = match read_record_at(&mut file, 8, size).map_err(|e| LogError::io("read", path, e))? {
        Some((op::HEADER, body)) => match mcap::parse_record(op::HEADER, &body) {
            Ok(Record::Header(h)) => (h.profile, h.library),
            _ => (String::new(), String::new()),
        },
        _ => return Err(LogError::invalid(path, "the MCAP header record is missing or damaged")),
    };
    let summary = read_summary(&mut file, size)
        .map_err(|e| {
            LogError::invalid(
                path,
                format!("cannot read the summary section ({e}); if the log was cut off mid-write, `exo log recover` rebuilds it"),
            )
        })?
        .ok_or_else(|| {
            LogError::invalid(path, "the file has no summary section (it was not closed); `exo log recover` rebuilds one")
        })?;
    let stats = summary.stats.clone().unwrap_or_default();

    let mut channels: Vec<ChannelInfo> = summary
        .channels
        .values()
        .map(|c| ChannelInfo {
            id: c.id,
            topic: c.topic.clone(),
            schema_name: c.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default(),
            schema_encoding: c.schema.as_ref().map(|s| s.encoding.clone()).unwrap_or_default(),
            message_encoding: c.message_encoding.clone(),
            messages: stats.channel_message_counts.get(&c.id).copied().unwrap_or(0),
        })
        .collect();
    channels.sort_by_key(|c| c.id);

    let mut metadata = Vec::new();
    for index in &summary.metadata_indexes {
        if let Some((op::METADATA, body)) =
            read_record_at(&mut file, index.offset, index.length).map_err(|e| LogError::io("read", path, e))?
            && let Ok(Record::Metadata(m)) = mcap::parse_record(op::METADATA, &body)
        {
            metadata.push((m.name, m.metadata));
        }
    }
    let start_unix_ns = metadata
        .iter()
        .find_map(|(_, m)| m.get(START_KEY))
        .or_else(|| channels.first().and_then(|c| summary.channels.get(&c.id)).and_then(|c| c.metadata.get(START_KEY)))
        .and_then(|s| s.parse().ok());
    let time_range = (stats.message_count > 0).then_some((stats.message_start_time, stats.message_end_time));

    let last_stats = match channels.iter().find(|c| c.topic == LOG_STATS.topic) {
        Some(channel) => last_stats(&mut file, path, &summary, channel.id)?,
        None => None,
    };
    Ok(LogInfo {
        path: path.to_path_buf(),
        file_size: size,
        profile,
        library,
        start_unix_ns,
        time_range,
        messages: stats.message_count,
        chunks: summary.chunk_indexes.len(),
        channels,
        metadata,
        last_stats,
    })
}

/// The last `/exo/log` message, read from the last chunk that holds one.
fn last_stats(file: &mut File, path: &Path, summary: &mcap::Summary, channel: u16) -> Result<Option<LogStats>, LogError> {
    let Some(index) = summary
        .chunk_indexes
        .iter()
        .filter(|c| c.message_index_offsets.contains_key(&channel))
        .max_by_key(|c| (c.message_end_time, c.chunk_start_offset))
    else {
        return Ok(None);
    };
    let Some((op::CHUNK, body)) =
        read_record_at(file, index.chunk_start_offset, index.chunk_length).map_err(|e| LogError::io("read", path, e))?
    else {
        return Err(LogError::invalid(
            path,
            format!("the chunk index points at offset {} where there is no chunk", index.chunk_start_offset),
        ));
    };
    let Ok(Record::Chunk { header, data }) = mcap::parse_record(op::CHUNK, &body) else {
        return Err(LogError::invalid(path, format!("the chunk at offset {} is damaged", index.chunk_start_offset)));
    };
    let mut last = None;
    for record in mcap::read::ChunkReader::new(header, &data).map_err(|e| LogError::mcap("opening a chunk", path, e))? {
        if let Record::Message { header, data } = record.map_err(|e| LogError::mcap("reading a chunk", path, e))?
            && header.channel_id == channel
        {
            last = Some(data.into_owned());
        }
    }
    Ok(last.and_then(|data| stats_from_json(&data)))
}

/// Parses a `/exo/log` message.
pub(crate) fn stats_from_json(data: &[u8]) -> Option<LogStats> {
    let v: Value = serde_json::from_slice(data).ok()?;
    let get = |k: &str| v.get(k).and_then(Value::as_u64);
    Some(LogStats {
        records_pushed: get("records_pushed")?,
        records_written: get("records_written")?,
        dropped_records: get("dropped_records")?,
        queue_len: get("queue_len")?,
        queue_capacity: get("queue_capacity")?,
        queue_high_water: get("queue_high_water")?,
        flushes: get("flushes")?,
    })
}

/// Describes a read error for a person: what it means and what to do.
pub(crate) fn explain(e: &mcap::McapError) -> String {
    match e {
        mcap::McapError::UnexpectedEof => "truncated: the file ends in the middle of a record".to_owned(),
        mcap::McapError::BadChunkCrc { .. } => format!("a chunk is corrupt ({e})"),
        mcap::McapError::BadDataCrc { .. } | mcap::McapError::BadSummaryCrc { .. } => format!("corrupt ({e})"),
        mcap::McapError::BadMagic => "bad magic bytes (the file is not an MCAP file, or its end is missing)".to_owned(),
        _ => format!("unreadable ({e})"),
    }
}

/// Validates a log end to end: magic at both ends; every record parses; every chunk, the data
/// section and the summary section match their CRCs; every message's channel is known and
/// every `json` message is valid JSON; the summary exists, its statistics match what was read
/// and each chunk index points at a chunk of the stated length. Returns what was checked, or
/// an error naming each problem (a truncated file: where it stops and that `exo log recover`
/// repairs it).
pub fn check(path: impl AsRef<Path>) -> Result<CheckReport, LogError> {
    let path = path.as_ref();
    let (mut file, size) = open(path)?;
    require_magic(&mut file, path)?;

    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_validate_chunk_crcs(true)
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true)
            .with_check_finishes_after_end_magic(true)
            .with_record_length_limit(usize::try_from(size).unwrap_or(usize::MAX)),
    );
    let mut input = BufReader::with_capacity(1 << 16, &mut file);
    let mut channels: BTreeMap<u16, (String, String)> = BTreeMap::new();
    let mut counts: BTreeMap<u16, u64> = BTreeMap::new();
    let mut messages = 0u64;
    let mut time_range: Option<(u64, u64)> = None;
    let mut problems = Vec::new();
    let mut bad_json = 0u64;
    let mut footer_seen = false;
    let mut data_end_seen = false;
    while let Some(event) = reader.next_event() {
        let event = match event {
            Ok(event) => event,
            Err(e) => {
                let last = time_range.map_or("none".to_owned(), |(_, t)| crate::format_unix_ns(t));
                return Err(LogError::Check {
                    path: path.to_path_buf(),
                    problems: vec![format!(
                        "{} after reading {messages} messages (last log time {last}); `exo log recover` rebuilds a valid file from the complete chunks",
                        explain(&e)
                    )],
                });
            }
        };
        match event {
            LinearReadEvent::ReadRequest(n) => {
                let read = read_up_to(&mut input, reader.insert(n)).map_err(|e| LogError::io("read", path, e))?;
                reader.notify_read(read);
            }
            LinearReadEvent::Record { opcode, data } => match mcap::parse_record(opcode, data) {
                Ok(Record::Channel(c)) => {
                    channels.insert(c.id, (c.topic, c.message_encoding));
                }
                Ok(Record::Message { header, data }) => {
                    messages += 1;
                    *counts.entry(header.channel_id).or_insert(0) += 1;
                    time_range = Some(match time_range {
                        None => (header.log_time, header.log_time),
                        Some((a, b)) => (a.min(header.log_time), b.max(header.log_time)),
                    });
                    match channels.get(&header.channel_id) {
                        None => {
                            problems.push(format!("message {} refers to unknown channel {}", header.sequence, header.channel_id))
                        }
                        Some((topic, encoding)) if encoding == MESSAGE_ENCODING => {
                            if let Err(e) = serde_json::from_slice::<serde::de::IgnoredAny>(&data) {
                                bad_json += 1;
                                if bad_json <= 5 {
                                    problems.push(format!("{topic} message {} is not valid JSON: {e}", header.sequence));
                                }
                            }
                        }
                        Some(_) => {}
                    }
                }
                Ok(Record::DataEnd(_)) => data_end_seen = true,
                Ok(Record::Footer(_)) => footer_seen = true,
                Ok(_) => {}
                Err(e) => problems.push(format!("a record (opcode {opcode:#04x}) does not parse: {e}")),
            },
        }
    }
    drop(input);
    if bad_json > 5 {
        problems.push(format!("{} more messages are not valid JSON", bad_json - 5));
    }
    if !data_end_seen || !footer_seen {
        problems.push("the data-end or footer record is missing".to_owned());
    }

    let summary = match read_summary(&mut file, size) {
        Ok(Some(summary)) => Some(summary),
        Ok(None) => {
            problems.push("no summary section (readers cannot seek; `exo log recover` writes one)".to_owned());
            None
        }
        Err(e) => {
            problems.push(format!("the summary section cannot be read: {e}"));
            None
        }
    };
    let mut chunks = 0;
    if let Some(summary) = &summary {
        match &summary.stats {
            None => problems.push("the summary has no statistics record".to_owned()),
            Some(stats) => {
                if stats.message_count != messages {
                    problems.push(format!("the statistics count {} messages, the file holds {messages}", stats.message_count));
                }
                if stats.channel_message_counts != counts {
                    problems.push(format!(
                        "per-channel message counts differ: statistics {:?}, file {counts:?}",
                        stats.channel_message_counts
                    ));
                }
                if let Some((first, last)) = time_range
                    && (stats.message_start_time, stats.message_end_time) != (first, last)
                {
                    problems.push(format!(
                        "the statistics time range {}..{} differs from the messages' {first}..{last}",
                        stats.message_start_time, stats.message_end_time
                    ));
                }
                if stats.chunk_count as usize != summary.chunk_indexes.len() {
                    problems.push(format!(
                        "the statistics count {} chunks, the summary indexes {}",
                        stats.chunk_count,
                        summary.chunk_indexes.len()
                    ));
                }
            }
        }
        for index in &summary.chunk_indexes {
            let mut head = [0u8; 9];
            let ok = file.seek(SeekFrom::Start(index.chunk_start_offset)).is_ok()
                && read_up_to(&mut file, &mut head).is_ok_and(|n| n == head.len())
                && head[0] == op::CHUNK
                && u64::from_le_bytes([head[1], head[2], head[3], head[4], head[5], head[6], head[7], head[8]]).checked_add(9)
                    == Some(index.chunk_length);
            if !ok {
                problems.push(format!(
                    "the chunk index entry for offset {} does not point at a chunk of {} bytes",
                    index.chunk_start_offset, index.chunk_length
                ));
            }
        }
        chunks = summary.chunk_indexes.len();
    }
    if !problems.is_empty() {
        return Err(LogError::Check { path: path.to_path_buf(), problems });
    }
    Ok(CheckReport { path: path.to_path_buf(), file_size: size, messages, chunks, channels: channels.len(), time_range })
}
