//! The real-time side of the log: a bounded lock-free queue, allocated once.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use crossbeam_queue::ArrayQueue;

use exo_record::EventRecord;
use exo_record::TickRecord;

/// One queue slot: a tick or an event, both plain data.
#[derive(Debug, Clone, Copy)]
#[allow(clippy::large_enum_variant)] // the slot is pre-allocated; boxing would allocate per push
pub(crate) enum LogRecord {
    Tick(TickRecord),
    Event(EventRecord),
}

/// State shared by the [`Logger`] handles and the writer thread.
#[derive(Debug)]
pub(crate) struct Shared {
    pub(crate) queue: ArrayQueue<LogRecord>,
    /// Records offered to the queue (accepted or dropped).
    pub(crate) pushed: AtomicU64,
    /// Records the queue had no room for.
    pub(crate) dropped: AtomicU64,
    /// The writer should drain what is queued and close the file.
    pub(crate) stop: AtomicBool,
    /// The writer stopped on an error; records pile up and are dropped.
    pub(crate) failed: AtomicBool,
}

impl Shared {
    pub(crate) fn new(capacity: usize) -> Self {
        Self {
            queue: ArrayQueue::new(capacity),
            pushed: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            stop: AtomicBool::new(false),
            failed: AtomicBool::new(false),
        }
    }
}

/// The real-time threads' handle on the log. Cheap to clone (one `Arc`); every method is
/// wait-free apart from the queue's lock-free compare-and-swap, never blocks, never allocates,
/// never panics.
#[derive(Debug, Clone)]
pub struct Logger {
    shared: Arc<Shared>,
}

impl Logger {
    pub(crate) fn new(shared: Arc<Shared>) -> Self {
        Self { shared }
    }

    /// Queues a copy of `record` for the writer thread. Returns `false` when the queue is full:
    /// the record is dropped and [`Self::dropped_records`] increments.
    #[inline]
    pub fn push(&self, record: &TickRecord) -> bool {
        self.offer(LogRecord::Tick(*record))
    }

    /// Queues an event (supervisor transition, fault, command...); dropped like
    /// [`Self::push`] when the queue is full.
    #[inline]
    pub fn push_event(&self, event: &EventRecord) -> bool {
        self.offer(LogRecord::Event(*event))
    }

    #[inline]
    fn offer(&self, record: LogRecord) -> bool {
        self.shared.pushed.fetch_add(1, Ordering::Relaxed);
        match self.shared.queue.push(record) {
            Ok(()) => true,
            Err(_) => {
                self.shared.dropped.fetch_add(1, Ordering::Relaxed);
                false
            }
        }
    }

    /// Records dropped because the queue was full, since start-up. The tick copies it into
    /// [`TickRecord::dropped_records`].
    #[inline]
    pub fn dropped_records(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }

    /// Records offered to the queue since start-up, accepted or dropped.
    #[inline]
    pub fn pushed_records(&self) -> u64 {
        self.shared.pushed.load(Ordering::Relaxed)
    }

    /// Records waiting for the writer.
    #[inline]
    pub fn queued(&self) -> usize {
        self.shared.queue.len()
    }

    /// Slots of the queue.
    #[inline]
    pub fn capacity(&self) -> usize {
        self.shared.queue.capacity()
    }

    /// Whether the writer thread is still writing (false once it stopped on an error or was
    /// finished: later records are dropped once the queue fills).
    #[inline]
    pub fn is_writing(&self) -> bool {
        !self.shared.failed.load(Ordering::Relaxed) && !self.shared.stop.load(Ordering::Relaxed)
    }
}
