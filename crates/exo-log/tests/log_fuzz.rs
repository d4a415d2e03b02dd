//! Bit flips and truncation of a small demo log: `check`, `info`, `recover`, `TickReader` and
//! the CSV export return `Ok` or `Err`, never panic, abort or make an absurd allocation.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicUsize, Ordering};

use proptest::prelude::*;

/// The largest single allocation seen.
static LARGEST: AtomicUsize = AtomicUsize::new(0);

/// The system allocator, recording the largest allocation.
struct Largest;

// SAFETY: every method forwards to the system allocator with the caller's arguments.
unsafe impl GlobalAlloc for Largest {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LARGEST.fetch_max(new_size, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Largest = Largest;

struct Demo {
    _dir: tempfile::TempDir,
    dir: PathBuf,
    bytes: Vec<u8>,
}

fn demo() -> &'static Demo {
    static DEMO: OnceLock<Demo> = OnceLock::new();
    DEMO.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("demo.mcap");
        exo_log::demo::write_demo(&path, 0.3, false, |_| {}).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        Demo { dir: dir.path().to_path_buf(), _dir: dir, bytes }
    })
}

/// Fails naming `step` if it allocated more at once than 8 MiB or, for a chunk claiming the
/// most it may, [`exo_log::MAX_COMPRESSION_RATIO`] times the file.
fn bounded(step: &str, file_len: usize) {
    let largest = LARGEST.swap(0, Ordering::Relaxed);
    let limit = (8usize << 20).max(exo_log::MAX_COMPRESSION_RATIO as usize * file_len);
    assert!(largest <= limit, "{step}: an allocation of {largest} bytes (limit {limit})");
}

fn read_all(path: &Path, case: usize, len: usize) {
    LARGEST.store(0, Ordering::Relaxed);
    let _ = exo_log::check(path);
    bounded("check", len);
    let _ = exo_log::info(path);
    bounded("info", len);
    let out = demo().dir.join(format!("case-{case}.recovered.mcap"));
    if let Ok(report) = exo_log::recover(path, &out) {
        // What recovery writes is a valid log.
        exo_log::check(&report.output).unwrap();
    }
    let _ = std::fs::remove_file(&out);
    bounded("recover", len);
    if let Ok(reader) = exo_log::TickReader::open(path) {
        for tick in reader {
            if tick.is_err() {
                break;
            }
        }
    }
    bounded("TickReader", len);
    let csv = demo().dir.join(format!("case-{case}-csv"));
    let _ = exo_log::export_csv(path, Some(&csv), &[]);
    let _ = std::fs::remove_dir_all(&csv);
    bounded("export_csv", len);
}

static CASE: AtomicUsize = AtomicUsize::new(0);

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn flipped_or_truncated_logs_are_errors_not_panics(
        flips in proptest::collection::vec((any::<usize>(), 1u8..=255), 0..6),
        cut in proptest::option::of(any::<usize>()),
    ) {
        let demo = demo();
        let mut bytes = demo.bytes.clone();
        for (at, mask) in flips {
            let i = at % bytes.len();
            bytes[i] ^= mask;
        }
        if let Some(cut) = cut {
            bytes.truncate(cut % (bytes.len() + 1));
        }
        let case = CASE.fetch_add(1, Ordering::Relaxed);
        let path = demo.dir.join(format!("case-{case}.mcap"));
        std::fs::write(&path, &bytes).unwrap();
        // Nothing read from a file of some 50 KiB needs more than a few MiB at once.
        read_all(&path, case, bytes.len());
        std::fs::remove_file(&path).unwrap();
    }
}
