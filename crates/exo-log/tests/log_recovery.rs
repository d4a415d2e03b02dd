//! Crash safety of the MCAP log: a file cut at any byte is recovered to exactly the messages of
//! its complete chunks, in order, as a valid MCAP; a damaged chunk is skipped and every other one kept; and a
//! writer process killed with SIGKILL mid-run loses at most about one second of records.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use exo_log::demo::{TICK_NS, demo_options, synthetic_event, synthetic_tick};
use exo_log::{LogOptions, LogWriter, TickReader};

const START: u64 = 1_750_000_000_000_000_000;

/// (topic, log time, payload) of every message, in file order, read with the mcap crate.
fn messages(path: &Path) -> Vec<(String, u64, Vec<u8>)> {
    let file = BufReader::new(std::fs::File::open(path).unwrap());
    mcap::io::MessageReader::new(file)
        .map(|m| m.unwrap())
        .map(|m| (m.channel.topic.clone(), m.log_time, m.data.into_owned()))
        .collect()
}

fn write_log(path: &Path, ticks: u64, flush_interval: Duration) {
    let options = LogOptions { flush_interval, start_unix_ns: Some(START), ..demo_options() };
    let (logger, writer) = LogWriter::create(path, &options).unwrap();
    for tick in 0..ticks {
        if let Some(e) = synthetic_event(tick) {
            assert!(logger.push_event(&e));
        }
        assert!(logger.push(&synthetic_tick(tick)), "queue full");
    }
    writer.finish().unwrap();
}

#[test]
fn a_file_cut_at_any_byte_recovers_exactly_its_complete_chunks() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("whole.mcap");
    // 3 s of ticks, a chunk closed every 0.25 s of record time.
    write_log(&path, 300, Duration::from_millis(250));
    let bytes = std::fs::read(&path).unwrap();
    let reference = messages(&path);
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let mut chunks: Vec<(u64, usize)> = summary
        .chunk_indexes
        .iter()
        .map(|c| (c.chunk_start_offset + c.chunk_length, summary.stream_chunk(&bytes, c).unwrap().count()))
        .collect();
    chunks.sort_unstable();
    assert!(chunks.len() >= 12, "{} chunks", chunks.len());
    assert_eq!(chunks.iter().map(|c| c.1).sum::<usize>(), reference.len());

    let size = bytes.len() as u64;
    let step = (size / 64).max(1);
    let mut cuts: Vec<u64> = (8..size).step_by(step as usize).collect();
    for &(end, _) in &chunks {
        cuts.extend([end - 1, end, end + 1]);
    }
    cuts.sort_unstable();
    cuts.dedup();
    for (i, &cut) in cuts.iter().enumerate() {
        let truncated = dir.path().join(format!("cut{i}.mcap"));
        std::fs::write(&truncated, &bytes[..cut as usize]).unwrap();
        assert!(exo_log::check(&truncated).is_err(), "check passed a file cut at {cut} of {size}");
        let out = dir.path().join(format!("cut{i}.recovered.mcap"));
        let report = exo_log::recover(&truncated, &out).unwrap_or_else(|e| panic!("cut at {cut}: {e}"));
        let expected: usize = chunks.iter().filter(|(end, _)| *end <= cut).map(|c| c.1).sum();
        assert_eq!(report.messages as usize, expected, "cut at {cut}: {report}");
        // Cut in the summary section: the data section is whole; before it: why it stopped.
        assert!(
            report.bytes_kept <= cut && (report.stopped.is_some() != report.had_data_end),
            "cut at {cut}: {report}"
        );
        exo_log::check(&out).unwrap_or_else(|e| panic!("recovered file of the cut at {cut} is invalid: {e}"));
        let got = messages(&out);
        assert_eq!(got[..], reference[..expected], "cut at {cut}: not the first {expected} messages");
        assert_eq!(report.time_range.map(|r| r.1), got.iter().map(|m| m.1).max());
        std::fs::remove_file(&truncated).unwrap();
        std::fs::remove_file(&out).unwrap();
    }

    // The whole file: everything kept, nothing reported cut off.
    let out = dir.path().join("whole.recovered.mcap");
    let report = exo_log::recover(&path, &out).unwrap();
    assert!(report.had_data_end && report.stopped.is_none(), "{report}");
    assert_eq!(messages(&out), reference);
    let info = exo_log::info(&out).unwrap();
    assert!(info.metadata("exo.recovery").is_some() && info.metadata("exo.session").is_some());
    assert_eq!(info.dropped_records(), Some(0));
    // Cut inside the magic: not an MCAP file.
    let tiny = dir.path().join("tiny.mcap");
    std::fs::write(&tiny, &bytes[..5]).unwrap();
    assert!(
        exo_log::recover(&tiny, dir.path().join("tiny.recovered.mcap"))
            .unwrap_err()
            .to_string()
            .contains("not an MCAP file")
    );
}

#[test]
fn recover_salvages_every_intact_chunk_of_a_bit_flipped_log() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("damaged.mcap");
    write_log(&path, 300, Duration::from_millis(250));
    let mut bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let mut indexes = summary.chunk_indexes.clone();
    indexes.sort_by_key(|c| c.chunk_start_offset);
    let victim = indexes[indexes.len() / 2].clone();
    // Every message but the victim chunk's, in file order.
    let expected: Vec<(String, u64, Vec<u8>)> = indexes
        .iter()
        .filter(|c| c.chunk_start_offset != victim.chunk_start_offset)
        .flat_map(|c| summary.stream_chunk(&bytes, c).unwrap().map(|m| m.unwrap()))
        .map(|m| (m.channel.topic.clone(), m.log_time, m.data.into_owned()))
        .collect();
    bytes[(victim.chunk_start_offset + victim.chunk_length - 10) as usize] ^= 0xff;
    let bad = dir.path().join("flipped.mcap");
    std::fs::write(&bad, &bytes).unwrap();
    let out = dir.path().join("flipped.recovered.mcap");
    let report = exo_log::recover(&bad, &out).unwrap();
    assert_eq!(report.chunks_skipped, 1, "{report}");
    assert_eq!(report.chunks as usize, indexes.len() - 1, "{report}");
    assert!(report.had_data_end, "{report}");
    assert!(report.damage[0].contains(&format!("the chunk at offset {}", victim.chunk_start_offset)), "{report}");
    exo_log::check(&out).unwrap();
    assert_eq!(messages(&out)[..], expected[..]);
}

/// Kills the child on the way out, whatever happens in the test.
struct KillOnDrop(Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

const CHILD_ENV: &str = "EXO_LOG_SIGKILL_TEST_OUT";

/// The writer process of the SIGKILL test (run by it, with the output path in
/// `EXO_LOG_SIGKILL_TEST_OUT`): real-time 100 Hz ticks with the default options (1 s
/// flushes), printing `pushed TICK TIME_NS` after every push, until killed (at most 60 s).
#[test]
#[ignore = "helper process of sigkill_mid_run_loses_at_most_about_a_second"]
fn writer_process_for_the_sigkill_test() {
    let Some(out) = std::env::var_os(CHILD_ENV) else {
        return;
    };
    let options = LogOptions { start_unix_ns: Some(START), ..demo_options() };
    let (logger, _writer) = LogWriter::create(Path::new(&out), &options).unwrap();
    let start = Instant::now();
    for tick in 0..6000u64 {
        let due = start + Duration::from_nanos(tick * TICK_NS);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let mut r = synthetic_tick(tick);
        r.dropped_records = logger.dropped_records();
        logger.push(&r);
        println!("pushed {} {}", r.tick, r.time_ns);
    }
}

#[test]
fn sigkill_mid_run_loses_at_most_about_a_second() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("killed.mcap");
    let child = Command::new(std::env::current_exe().unwrap())
        .args(["writer_process_for_the_sigkill_test", "--exact", "--ignored", "--nocapture", "--test-threads", "1"])
        .env(CHILD_ENV, &path)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut child = KillOnDrop(child);
    let stdout = child.0.stdout.take().unwrap();
    let mut last_reported = None;
    for line in BufReader::new(stdout).lines() {
        let line = line.unwrap();
        let Some(rest) = line.strip_prefix("pushed ") else {
            continue;
        };
        let (tick, time_ns) = rest.split_once(' ').unwrap();
        let (tick, time_ns): (u64, u64) = (tick.parse().unwrap(), time_ns.parse().unwrap());
        last_reported = Some((tick, time_ns));
        // Kill shortly before a flush, near the worst case: 3.9 s in, 0.9 s after the third one.
        if time_ns >= 3_900_000_000 {
            child.0.kill().unwrap(); // SIGKILL
            break;
        }
    }
    child.0.wait().unwrap();
    let (last_tick, last_ns) = last_reported.expect("the child reported nothing");

    let err = exo_log::check(&path).unwrap_err().to_string();
    assert!(err.contains("exo log recover"), "{err}");
    let out = dir.path().join("killed.recovered.mcap");
    let report = exo_log::recover(&path, &out).unwrap();
    exo_log::check(&out).unwrap();
    let recovered_ns = report.time_range.unwrap().1 - START;
    let lost = Duration::from_nanos(last_ns - recovered_ns);
    eprintln!(
        "SIGKILL at tick {last_tick} ({:.2} s): recovered up to {:.2} s, {:.3} s lost\n{report}",
        last_ns as f64 * 1e-9,
        recovered_ns as f64 * 1e-9,
        lost.as_secs_f64()
    );
    assert!(lost <= Duration::from_millis(1250), "lost {lost:?} of records (flush interval 1 s)");
    assert!(recovered_ns >= 2_000_000_000, "recovered only up to {recovered_ns} ns");
    // What was recovered is every tick from the start, none missing.
    let ticks: Vec<u64> = TickReader::open(&out).unwrap().map(|r| r.unwrap().tick).collect();
    assert_eq!(ticks, (0..ticks.len() as u64).collect::<Vec<_>>());
    assert_eq!(ticks.last().copied().unwrap() * TICK_NS, recovered_ns);
}
