//! The log queue under pressure: a writer stalled inside a disk write makes the queue fill; the
//! real-time pushes keep returning at once, drop what does not fit and count it, and the count
//! reaches the file (per tick and in the writer's statistics). A writer that fails (disk full)
//! stops, reports the error, and the pushes still never block.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::fs::File;
use std::io::{Seek, SeekFrom, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

use exo_log::demo::{demo_options, synthetic_tick};
use exo_log::{LogError, LogOptions, LogWriter, Logger, TickReader};

/// A file whose next write, once armed, blocks until released (a stalled disk), or fails.
struct Sink {
    file: File,
    armed: Arc<AtomicBool>,
    fail: bool,
    entered: mpsc::Sender<()>,
    release: Arc<(Mutex<bool>, Condvar)>,
}

impl Write for Sink {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if self.armed.swap(false, Ordering::SeqCst) {
            let _ = self.entered.send(());
            if self.fail {
                return Err(std::io::Error::other("no space left on device (simulated)"));
            }
            let (lock, cv) = &*self.release;
            let mut released = lock.lock().unwrap();
            while !*released {
                released = cv.wait(released).unwrap();
            }
        }
        self.file.write(buf)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }
}

impl Seek for Sink {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.file.seek(pos)
    }
}

struct Rig {
    logger: Logger,
    writer: LogWriter,
    armed: Arc<AtomicBool>,
    entered: mpsc::Receiver<()>,
    release: Arc<(Mutex<bool>, Condvar)>,
}

fn rig(path: &std::path::Path, capacity: usize, fail: bool) -> Rig {
    let (tx, rx) = mpsc::channel();
    let armed = Arc::new(AtomicBool::new(false));
    let release = Arc::new((Mutex::new(false), Condvar::new()));
    let sink =
        Sink { file: File::create(path).unwrap(), armed: Arc::clone(&armed), fail, entered: tx, release: Arc::clone(&release) };
    let options = LogOptions {
        queue_capacity: capacity,
        flush_interval: Duration::from_millis(20),
        poll_interval: Duration::from_millis(1),
        ..demo_options()
    };
    let (logger, writer) = LogWriter::to_sink(sink, path, &options).unwrap();
    Rig { logger, writer, armed, entered: rx, release }
}

/// Runs `pushes` on another thread and fails the test if it does not return within 10 s: a
/// push that blocked on the stalled writer would hang here.
fn without_blocking<R: Send + 'static>(pushes: impl FnOnce() -> R + Send + 'static) -> R {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(pushes());
    });
    rx.recv_timeout(Duration::from_secs(10)).expect("a push blocked while the writer was stalled")
}

#[test]
fn a_stalled_writer_makes_pushes_drop_and_count_never_block() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("stalled.mcap");
    let capacity = 8;
    let extra = 100;
    let rig = rig(&path, capacity, false);

    // Stall the writer inside the write of the chunk holding tick 0.
    rig.armed.store(true, Ordering::SeqCst);
    assert!(rig.logger.push(&synthetic_tick(0)));
    rig.entered.recv_timeout(Duration::from_secs(10)).expect("writer never reached the disk");
    assert_eq!(rig.logger.queued(), 0, "the writer took tick 0 before stalling");

    let logger = rig.logger.clone();
    let accepted = without_blocking(move || {
        (1..=(capacity + extra) as u64)
            .map(|tick| {
                let mut r = synthetic_tick(tick);
                r.dropped_records = logger.dropped_records();
                logger.push(&r)
            })
            .collect::<Vec<bool>>()
    });
    assert!(accepted[..capacity].iter().all(|&a| a), "the first {capacity} fit");
    assert!(accepted[capacity..].iter().all(|&a| !a), "the rest are dropped");
    assert_eq!(rig.logger.dropped_records(), extra as u64);
    assert_eq!(rig.logger.queued(), capacity);
    assert_eq!(rig.logger.pushed_records(), (1 + capacity + extra) as u64);

    // The disk comes back: everything queued is written, with the drop count.
    {
        let (lock, cv) = &*rig.release;
        *lock.lock().unwrap() = true;
        cv.notify_all();
    }
    let summary = rig.writer.finish().unwrap();
    assert_eq!(
        (summary.ticks_written, summary.dropped_records, summary.records_pushed),
        (1 + capacity as u64, extra as u64, (1 + capacity + extra) as u64)
    );

    let ticks: Vec<_> = TickReader::open(&path).unwrap().map(Result::unwrap).collect();
    let numbers: Vec<u64> = ticks.iter().map(|r| r.tick).collect();
    assert_eq!(numbers, (0..=capacity as u64).collect::<Vec<_>>());
    assert!(ticks.iter().all(|r| r.dropped_records == 0), "these were pushed before any drop");
    let info = exo_log::info(&path).unwrap();
    assert_eq!(info.dropped_records(), Some(extra as u64));
    assert!(info.to_string().contains(&format!("dropped {extra}")));
    let high_water = info.last_stats.unwrap().queue_high_water;
    assert_eq!(high_water, capacity as u64, "the writer saw the full queue");
    exo_log::check(&path).unwrap();
}

#[test]
fn a_failing_disk_stops_the_writer_with_its_error_and_pushes_still_return() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("full.mcap");
    let rig = rig(&path, 4, true);
    rig.armed.store(true, Ordering::SeqCst);
    assert!(rig.logger.push(&synthetic_tick(0)));
    rig.entered.recv_timeout(Duration::from_secs(10)).unwrap();
    // The writer stops on the error; give it a moment to mark itself failed.
    for _ in 0..1000 {
        if !rig.logger.is_writing() {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(!rig.logger.is_writing());
    assert!(!rig.writer.is_running());
    let logger = rig.logger.clone();
    let accepted = without_blocking(move || (1..=10).map(|t| logger.push(&synthetic_tick(t))).filter(|&a| a).count());
    assert_eq!(accepted, 4, "the queue fills, then drops");
    assert_eq!(rig.logger.dropped_records(), 6);
    let err = rig.writer.finish().unwrap_err();
    assert!(matches!(err, LogError::Mcap { .. } | LogError::Io { .. }), "{err:?}");
    let text = err.to_string();
    assert!(text.contains("full.mcap") && text.contains("flushing a chunk"), "{text}");
}
