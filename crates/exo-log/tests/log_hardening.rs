//! Readers treat every length in a file as a claim: tampered lengths, sizes and offsets are
//! errors, never aborts, panics or huge allocations; only regular files are read; and a new
//! log never truncates, follows a symlink to, or exposes an existing file.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};

use exo_log::{LogWriter, TickReader, check, export_csv, info, recover};

/// A small closed demo log in `dir`.
fn demo_log(dir: &Path) -> PathBuf {
    let path = dir.join("demo.mcap");
    let summary = exo_log::demo::write_demo(&path, 2.0, false, |_| {}).unwrap();
    assert_eq!(summary.path, path);
    path
}

/// (offset, opcode, body length) of the records from `from` up to `to`.
fn records(bytes: &[u8], from: usize, to: usize) -> Vec<(usize, u8, usize)> {
    let mut out = Vec::new();
    let mut at = from;
    while at + 9 <= to {
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        out.push((at, bytes[at], len));
        at += 9 + len;
    }
    out
}

/// The footer's offset, and its summary start and summary offset start.
fn footer(bytes: &[u8]) -> (usize, u64, u64) {
    let at = bytes.len() - 8 - 29;
    assert_eq!(bytes[at], 0x02);
    let get = |o: usize| u64::from_le_bytes(bytes[at + 9 + o..at + 17 + o].try_into().unwrap());
    (at, get(0), get(8))
}

/// Zeroes the footer's summary CRC (0: not checked) so a tampered summary gets past the CRC to
/// the checks that compare it with the data.
fn drop_summary_crc(bytes: &mut [u8]) {
    let (at, _, _) = footer(bytes);
    bytes[at + 9 + 16..at + 9 + 20].fill(0);
}

fn summary_records(bytes: &[u8], opcode: u8) -> Vec<(usize, usize)> {
    let (footer_at, start, _) = footer(bytes);
    records(bytes, start as usize, footer_at).into_iter().filter(|r| r.1 == opcode).map(|r| (r.0, r.2)).collect()
}

fn tampered(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    path
}

fn ticks(path: &Path) -> Result<usize, exo_log::LogError> {
    let mut n = 0;
    for tick in TickReader::open(path)? {
        tick?;
        n += 1;
    }
    Ok(n)
}

#[test]
fn a_record_length_of_2_pow_62_is_an_error_not_an_abort() {
    let dir = tempfile::tempdir().unwrap();
    let path = demo_log(dir.path());
    let mut bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let first = summary.chunk_indexes.iter().map(|c| c.chunk_start_offset).min().unwrap() as usize;
    bytes[first + 1..first + 9].copy_from_slice(&(1u64 << 62).to_le_bytes());
    let bad = tampered(dir.path(), "huge.mcap", &bytes);

    let err = ticks(&bad).unwrap_err().to_string();
    assert!(err.contains("above the limit"), "{err}");
    let err = export_csv(&bad, Some(&dir.path().join("csv")), &[]).unwrap_err().to_string();
    assert!(err.contains("above the limit"), "{err}");
    assert!(check(&bad).is_err());
    // Recovery skips the damaged record and keeps every other chunk.
    let report = recover(&bad, dir.path().join("huge.recovered.mcap")).unwrap();
    assert_eq!(report.chunks as usize, summary.chunk_indexes.len() - 1, "{report}");
    assert!(report.damage[0].contains(&format!("offset {first}")), "{report}");
    check(&report.output).unwrap();
}

#[test]
fn info_refuses_a_metadata_index_longer_than_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = demo_log(dir.path());
    info(&path).unwrap();
    let mut bytes = std::fs::read(&path).unwrap();
    let (at, _) = summary_records(&bytes, 0x0D)[0];
    // Metadata index: offset u64, length u64, name.
    bytes[at + 17..at + 25].copy_from_slice(&(1u64 << 40).to_le_bytes());
    drop_summary_crc(&mut bytes);
    let bad = tampered(dir.path(), "metadata.mcap", &bytes);
    let err = info(&bad).unwrap_err();
    assert!(matches!(err, exo_log::LogError::Invalid { .. }), "{err}");
    assert!(err.to_string().contains("limit"), "{err}");
}

#[test]
fn check_refuses_a_tampered_chunk_index_size() {
    let dir = tempfile::tempdir().unwrap();
    let path = demo_log(dir.path());
    let mut bytes = std::fs::read(&path).unwrap();
    drop_summary_crc(&mut bytes);
    check(tampered(dir.path(), "nocrc.mcap", &bytes)).unwrap();
    // Chunk index: ... compressed_size u64, uncompressed_size u64 (the last 8 bytes).
    let (at, len) = summary_records(&bytes, 0x08)[0];
    let end = at + 9 + len;
    let size = u64::from_le_bytes(bytes[end - 8..end].try_into().unwrap());
    bytes[end - 8..end].copy_from_slice(&(size + 1).to_le_bytes());
    let err = check(tampered(dir.path(), "chunk-index.mcap", &bytes)).unwrap_err().to_string();
    assert!(err.contains("chunk index entry"), "{err}");
}

#[test]
fn check_refuses_a_tampered_footer_offset() {
    let dir = tempfile::tempdir().unwrap();
    let path = demo_log(dir.path());
    let mut bytes = std::fs::read(&path).unwrap();
    drop_summary_crc(&mut bytes);
    let (footer_at, start, offsets) = footer(&bytes);
    assert!(offsets > start);
    // The summary offset start, pointed at the summary's first record instead.
    bytes[footer_at + 17..footer_at + 25].copy_from_slice(&start.to_le_bytes());
    let err = check(tampered(dir.path(), "offset.mcap", &bytes)).unwrap_err().to_string();
    assert!(err.contains("summary offset start"), "{err}");
    // The summary start, moved by one byte.
    let mut bytes = std::fs::read(&path).unwrap();
    drop_summary_crc(&mut bytes);
    bytes[footer_at + 9..footer_at + 17].copy_from_slice(&(start + 1).to_le_bytes());
    assert!(check(tampered(dir.path(), "start.mcap", &bytes)).is_err());
}

#[test]
fn readers_refuse_a_fifo_and_a_directory() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("fifo.mcap");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: a valid NUL-terminated path.
    #[allow(unsafe_code)]
    let rc = unsafe { libc::mkfifo(c.as_ptr(), 0o600) };
    assert_eq!(rc, 0);
    let subdir = dir.path().join("dir.mcap");
    std::fs::create_dir(&subdir).unwrap();
    for path in [fifo.as_path(), subdir.as_path(), Path::new("/dev/zero")] {
        let errors = [
            check(path).unwrap_err().to_string(),
            info(path).unwrap_err().to_string(),
            recover(path, dir.path().join("out.mcap")).unwrap_err().to_string(),
            TickReader::open(path).unwrap_err().to_string(),
            export_csv(path, Some(&dir.path().join("csv")), &[]).unwrap_err().to_string(),
        ];
        for e in errors {
            assert!(e.contains("regular file") || e.contains("a directory"), "{}: {e}", path.display());
        }
    }
    assert!(!dir.path().join("out.mcap").exists());
}

#[test]
fn an_existing_log_is_never_truncated() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("exo-session.mcap");
    std::fs::write(&path, b"the crashed session's log").unwrap();
    let (_, writer) = LogWriter::create(&path, &exo_log::demo::demo_options()).unwrap();
    let used = writer.path().to_path_buf();
    let second = LogWriter::create(&path, &exo_log::demo::demo_options()).unwrap().1;
    let used2 = second.path().to_path_buf();
    let summary = writer.finish().unwrap();
    second.finish().unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), b"the crashed session's log");
    assert_eq!(summary.path, used);
    let name = used.file_name().unwrap().to_str().unwrap();
    // exo-session-20261216T215959Z.mcap
    assert!(
        name.starts_with("exo-session-")
            && name.ends_with("Z.mcap")
            && name.len() == "exo-session-20261216T215959Z.mcap".len(),
        "{name}"
    );
    assert!(name.as_bytes()[20] == b'T', "{name}");
    let name2 = used2.file_name().unwrap().to_str().unwrap();
    assert!(name2 != name && name2.starts_with("exo-session-") && name2.ends_with(".mcap"), "{name2}");
    check(&used).unwrap();
    check(&used2).unwrap();
}

#[test]
fn a_symlink_is_not_followed() {
    let dir = tempfile::tempdir().unwrap();
    let victim = dir.path().join("victim");
    std::fs::write(&victim, b"keep me").unwrap();
    let link = dir.path().join("exo.mcap");
    std::os::unix::fs::symlink(&victim, &link).unwrap();
    let (_, writer) = LogWriter::create(&link, &exo_log::demo::demo_options()).unwrap();
    let used = writer.path().to_path_buf();
    writer.finish().unwrap();
    assert_eq!(std::fs::read(&victim).unwrap(), b"keep me");
    assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
    assert_ne!(used, link);
    // A dangling symlink: its target is not created.
    let nowhere = dir.path().join("nowhere");
    let dangling = dir.path().join("dangling.mcap");
    std::os::unix::fs::symlink(&nowhere, &dangling).unwrap();
    let (_, writer) = LogWriter::create(&dangling, &exo_log::demo::demo_options()).unwrap();
    assert_ne!(writer.path(), dangling);
    writer.finish().unwrap();
    assert!(!nowhere.exists());
}

#[test]
fn logs_are_created_mode_0640() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let path = demo_log(dir.path());
    assert_eq!(std::fs::metadata(&path).unwrap().permissions().mode() & 0o777, 0o640);
    let out = recover(&path, dir.path().join("demo.recovered.mcap")).unwrap().output;
    assert_eq!(std::fs::metadata(&out).unwrap().permissions().mode() & 0o777, 0o640);
}
