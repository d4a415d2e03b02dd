//! `exo log info` and `exo log check`: what a log holds, and whether it is sound.

use std::collections::BTreeMap;
use std::fmt;
use std::fs::File;
use std::io::{BufReader, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use mcap::records::{Record, op};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use serde_json::Value;

use crate::LogError;
use crate::channels::{CLOSE_METADATA, LOG_STATS, LogStats, MESSAGE_ENCODING, RECOVERY_METADATA, START_KEY};
use crate::limits::{
    explain,
    MAX_RECORD_LEN, RawRecord, bad_length, chunk_records, open_log, parse_record, read_record_at, read_up_to,
    record_length_limit,
};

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
        writeln!(
            f,
            "  {:>3}  {:<16} {:<15} {:<16} {:>9} {:>8}",
            "id", "topic", "schema", "encoding", "messages", "rate Hz"
        )?;
        let duration = self.duration_s();
        for c in &self.channels {
            let rate = if duration > 0.0 { format!("{:.2}", c.messages as f64 / duration) } else { "-".to_owned() };
            let encoding = format!("{}/{}", c.message_encoding, c.schema_encoding);
            writeln!(
                f,
                "  {:>3}  {:<16} {:<15} {:<16} {:>9} {:>8}",
                c.id, c.topic, c.schema_name, encoding, c.messages, rate
            )?;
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
    open_log(path)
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

pub(crate) use crate::limits::read_summary;

/// What `exo log info` prints: channels, message counts, duration, schemas, metadata and the
/// dropped-record count. Needs the summary section (a file cut off mid-write goes through
/// [`crate::recover`] first).
pub fn info(path: impl AsRef<Path>) -> Result<LogInfo, LogError> {
    let path = path.as_ref();
    let (mut file, size) = open(path)?;
    require_magic(&mut file, path)?;
    let (profile, library) =
        match read_record_at(&mut file, 8, MAX_RECORD_LEN, size).map_err(|e| LogError::io("read", path, e))? {
            Ok(raw) if raw.opcode == op::HEADER => match parse_record(op::HEADER, raw.body()) {
                Ok(Record::Header(h)) => (h.profile, h.library),
                _ => (String::new(), String::new()),
            },
            _ => {
                return Err(LogError::invalid(path, "the MCAP header record is missing or damaged"));
            }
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
        // The index's length is a claim: the record's own length must match it, and both are
        // bounded by the file and by MAX_RECORD_LEN before anything is allocated.
        let limit = index.length.saturating_sub(9).min(MAX_RECORD_LEN);
        if let Some(why) = bad_length(
            "metadata index entry's record",
            index.offset,
            index.length.saturating_sub(9),
            MAX_RECORD_LEN,
            size,
        ) {
            return Err(LogError::invalid(path, format!("{why} (the metadata index is damaged)")));
        }
        let raw = read_record_at(&mut file, index.offset, limit, size)
            .map_err(|e| LogError::io("read", path, e))?
            .map_err(|why| {
                LogError::invalid(path, format!("the metadata index entry for {:?} is damaged: {why}", index.name))
            })?;
        if raw.opcode != op::METADATA || raw.bytes.len() as u64 != index.length {
            return Err(LogError::invalid(
                path,
                format!(
                    "the metadata index entry for {:?} at offset {} does not point at a metadata record of {} bytes",
                    index.name, index.offset, index.length
                ),
            ));
        }
        if let Ok(Record::Metadata(m)) = parse_record(op::METADATA, raw.body()) {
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
fn last_stats(
    file: &mut File,
    path: &Path,
    summary: &mcap::Summary,
    channel: u16,
) -> Result<Option<LogStats>, LogError> {
    let Some(index) = summary
        .chunk_indexes
        .iter()
        .filter(|c| c.message_index_offsets.contains_key(&channel))
        .max_by_key(|c| (c.message_end_time, c.chunk_start_offset))
    else {
        return Ok(None);
    };
    let size = file.metadata().map_err(|e| LogError::io("stat", path, e))?.len();
    let offset = index.chunk_start_offset;
    let raw = match read_record_at(file, offset, MAX_RECORD_LEN, size).map_err(|e| LogError::io("read", path, e))? {
        Ok(raw) if raw.opcode == op::CHUNK && raw.bytes.len() as u64 == index.chunk_length => raw,
        Ok(_) => {
            return Err(LogError::invalid(
                path,
                format!(
                    "the chunk index points at offset {offset} where there is no chunk of {} bytes",
                    index.chunk_length
                ),
            ));
        }
        Err(why) => {
            return Err(LogError::invalid(path, format!("the chunk index entry is damaged: {why}")));
        }
    };
    let mut last = None;
    for record in chunk_records(&raw, offset).map_err(|why| LogError::invalid(path, why))? {
        if let Record::Message { header, data } = record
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


/// What the linear pass of [`check`] has read so far.
#[derive(Default)]
struct Tally {
    channels: BTreeMap<u16, (String, String)>,
    counts: BTreeMap<u16, u64>,
    messages: u64,
    metadata: u64,
    chunks_read: u64,
    time_range: Option<(u64, u64)>,
    problems: Vec<String>,
    bad_json: u64,
    footer_seen: bool,
    data_end_seen: bool,
}

impl Tally {
    fn record(&mut self, record: Result<Record<'_>, String>) {
        match record {
            Ok(Record::Channel(c)) => {
                self.channels.insert(c.id, (c.topic, c.message_encoding));
            }
            Ok(Record::Message { header, data }) => {
                self.messages += 1;
                *self.counts.entry(header.channel_id).or_insert(0) += 1;
                self.time_range = Some(match self.time_range {
                    None => (header.log_time, header.log_time),
                    Some((a, b)) => (a.min(header.log_time), b.max(header.log_time)),
                });
                match self.channels.get(&header.channel_id) {
                    None => self
                        .problems
                        .push(format!("message {} refers to unknown channel {}", header.sequence, header.channel_id)),
                    Some((topic, encoding)) if encoding == MESSAGE_ENCODING => {
                        if let Err(e) = serde_json::from_slice::<serde::de::IgnoredAny>(&data) {
                            self.bad_json += 1;
                            if self.bad_json <= 5 {
                                self.problems
                                    .push(format!("{topic} message {} is not valid JSON: {e}", header.sequence));
                            }
                        }
                    }
                    Some(_) => {}
                }
            }
            Ok(Record::Metadata(_)) => self.metadata += 1,
            Ok(Record::DataEnd(_)) => self.data_end_seen = true,
            Ok(Record::Footer(_)) => self.footer_seen = true,
            Ok(_) => {}
            Err(e) => self.problems.push(e),
        }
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
            .with_emit_chunks(true)
            .with_record_length_limit(record_length_limit(size)),
    );
    let mut input = BufReader::with_capacity(1 << 16, &mut file);
    let mut t = Tally::default();
    while let Some(event) = reader.next_event() {
        let fail = |t: &Tally, why: String| {
            let last = t.time_range.map_or("none".to_owned(), |(_, l)| crate::format_unix_ns(l));
            LogError::Check {
                path: path.to_path_buf(),
                problems: vec![format!(
                    "{why} after reading {} messages (last log time {last}); `exo log recover` rebuilds a valid file from the complete chunks",
                    t.messages
                )],
            }
        };
        let event = event.map_err(|e| fail(&t, explain(&e)))?;
        match event {
            LinearReadEvent::ReadRequest(n) => {
                let read = read_up_to(&mut input, reader.insert(n)).map_err(|e| LogError::io("read", path, e))?;
                reader.notify_read(read);
            }
            LinearReadEvent::Record { opcode: op::CHUNK, data } => {
                // Decoded here, its sizes bounded first, rather than by the reader.
                let raw = RawRecord::chunk(data);
                t.chunks_read += 1;
                let records = chunk_records(&raw, 0)
                    .map_err(|why| fail(&t, format!("chunk {} of the data section: {why}", t.chunks_read)))?;
                for record in records {
                    t.record(Ok(record));
                }
            }
            LinearReadEvent::Record { opcode, data } => t.record(parse_record(opcode, data)),
        }
    }
    let Tally {
        channels,
        counts,
        messages,
        time_range,
        mut problems,
        bad_json,
        footer_seen,
        data_end_seen,
        metadata,
        chunks_read: t_chunks,
    } = t;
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
                    problems.push(format!(
                        "the statistics count {} messages, the file holds {messages}",
                        stats.message_count
                    ));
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
        if stats_mismatch(summary, channels.len(), metadata, t_chunks) {
            problems.push(format!(
                "the statistics count {} channels, {} metadata records and {} chunks; the file holds {}, {metadata} and {t_chunks}",
                summary.stats.as_ref().map_or(0, |s| s.channel_count),
                summary.stats.as_ref().map_or(0, |s| s.metadata_count),
                summary.stats.as_ref().map_or(0, |s| s.chunk_count),
                channels.len(),
            ));
        }
        for index in &summary.chunk_indexes {
            if let Err(why) = verify_chunk_index(&mut file, size, index) {
                problems.push(format!(
                    "the chunk index entry for offset {} does not match the data: {why}",
                    index.chunk_start_offset
                ));
            }
        }
        if let Err(why) = verify_summary_layout(&mut file, size) {
            problems.push(why);
        }
        chunks = summary.chunk_indexes.len();
    }
    if !problems.is_empty() {
        return Err(LogError::Check { path: path.to_path_buf(), problems });
    }
    Ok(CheckReport {
        path: path.to_path_buf(),
        file_size: size,
        messages,
        chunks,
        channels: channels.len(),
        time_range,
    })
}

/// Whether the statistics' channel, metadata or chunk counts differ from the data section's.
fn stats_mismatch(summary: &mcap::Summary, channels: usize, metadata: u64, chunks: u64) -> bool {
    summary.stats.as_ref().is_some_and(|s| {
        s.channel_count as usize != channels
            || u64::from(s.metadata_count) != metadata
            || u64::from(s.chunk_count) != chunks
    })
}

/// Checks that a chunk index entry describes the chunk record it points at.
fn verify_chunk_index(file: &mut File, size: u64, index: &mcap::records::ChunkIndex) -> Result<(), String> {
    let offset = index.chunk_start_offset;
    let raw = read_record_at(file, offset, MAX_RECORD_LEN, size).map_err(|e| e.to_string())??;
    if raw.opcode != op::CHUNK {
        return Err(format!("a record of opcode {:#04x} is there, not a chunk", raw.opcode));
    }
    if raw.bytes.len() as u64 != index.chunk_length {
        return Err(format!("the chunk is {} bytes, the index says {}", raw.bytes.len(), index.chunk_length));
    }
    let Ok(Record::Chunk { header, .. }) = parse_record(op::CHUNK, raw.body()) else {
        return Err("the chunk header does not parse".to_owned());
    };
    if header.compression != index.compression
        || header.compressed_size != index.compressed_size
        || header.uncompressed_size != index.uncompressed_size
        || (header.message_start_time, header.message_end_time) != (index.message_start_time, index.message_end_time)
    {
        return Err(format!(
            "the chunk holds {:?}, {} compressed / {} uncompressed bytes, times {}..{}; the index says {:?}, {} / {}, {}..{}",
            header.compression,
            header.compressed_size,
            header.uncompressed_size,
            header.message_start_time,
            header.message_end_time,
            index.compression,
            index.compressed_size,
            index.uncompressed_size,
            index.message_start_time,
            index.message_end_time
        ));
    }
    let end = offset.saturating_add(index.chunk_length);
    for (channel, at) in &index.message_index_offsets {
        let ok = *at >= end
            && *at < end.saturating_add(index.message_index_length)
            && read_record_at(file, *at, MAX_RECORD_LEN, size)
                .is_ok_and(|r| r.is_ok_and(|r| r.opcode == op::MESSAGE_INDEX));
        if !ok {
            return Err(format!("the message index of channel {channel} is not at offset {at}"));
        }
    }
    Ok(())
}

/// Checks the footer against the file: its summary start follows the data-end record, the
/// summary section is a run of whole records ending at the footer, and its summary-offset
/// start and every summary offset point at the groups they name.
fn verify_summary_layout(file: &mut File, size: u64) -> Result<(), String> {
    const FOOTER_LEN: u64 = 9 + 20;
    let footer_at = size.checked_sub(FOOTER_LEN + 8).ok_or("the file is too short for a footer")?;
    let raw = read_record_at(file, footer_at, 20, size)
        .map_err(|e| e.to_string())?
        .map_err(|why| format!("the footer is damaged: {why}"))?;
    let Ok(Record::Footer(footer)) = parse_record(op::FOOTER, raw.body()) else {
        return Err(format!("no footer record at offset {footer_at}"));
    };
    if footer.summary_start == 0 {
        return if footer.summary_offset_start == 0 {
            Ok(())
        } else {
            Err(format!("the footer has no summary but a summary offset start of {}", footer.summary_offset_start))
        };
    }
    let start = footer.summary_start;
    let data_end_ok = start >= 8 + 13
        && start < footer_at
        && read_record_at(file, start - 13, 4, size).is_ok_and(|r| r.is_ok_and(|r| r.opcode == op::DATA_END));
    if !data_end_ok {
        return Err(format!("the footer's summary start {start} does not follow the data-end record"));
    }
    // The summary section, record by record.
    let mut records: BTreeMap<u64, (u8, Vec<u8>)> = BTreeMap::new();
    let mut at = start;
    while at < footer_at {
        let raw = read_record_at(file, at, MAX_RECORD_LEN, footer_at)
            .map_err(|e| e.to_string())?
            .map_err(|why| format!("the summary section is damaged: {why}"))?;
        let next = at + raw.bytes.len() as u64;
        records.insert(at, (raw.opcode, raw.body().to_vec()));
        at = next;
    }
    let offsets_start = footer.summary_offset_start;
    if offsets_start != 0 {
        if records.get(&offsets_start).is_none_or(|(opcode, _)| *opcode != op::SUMMARY_OFFSET) {
            return Err(format!(
                "the footer's summary offset start {offsets_start} does not point at a summary offset record"
            ));
        }
        for (&at, (opcode, body)) in records.range(offsets_start..) {
            let Ok(Record::SummaryOffset(o)) = parse_record(*opcode, body) else {
                return Err(format!("the record at offset {at} in the summary offset section is not a summary offset"));
            };
            let group_end = o.group_start.saturating_add(o.group_length);
            let whole = records.range(o.group_start..group_end).all(|(_, (op, _))| *op == o.group_opcode)
                && records.get(&o.group_start).is_some_and(|(op, _)| *op == o.group_opcode)
                && (records.contains_key(&group_end) || group_end == footer_at);
            if !whole {
                return Err(format!(
                    "the summary offset at {at} does not point at a group of opcode {:#04x} records ({}..{group_end})",
                    o.group_opcode, o.group_start
                ));
            }
        }
    }
    Ok(())
}
