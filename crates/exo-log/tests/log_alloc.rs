//! The real-time side of the log never allocates: pushes of ticks and events, accepted or
//! dropped (queue full), event formatting and the counters, counted by a global allocator
//! (STYLE.md item 11). Its own test binary, so no other test shares the allocator.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::fmt::Write as _;

use exo_log::demo::{demo_options, synthetic_tick};
use exo_log::{EventKind, EventRecord, LogOptions, LogWriter};
use exo_record::{SupervisorCode, fault};
use exo_testkit::{CountingAllocator, allocations_in};

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

#[test]
fn pushing_ticks_and_events_allocates_nothing_even_when_full() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("alloc.mcap");
    let options = LogOptions { queue_capacity: 64, ..demo_options() };
    let (logger, writer) = LogWriter::create(&path, &options).unwrap();
    let records: Vec<_> = (0..100_000).map(synthetic_tick).collect();
    let mut accepted = 0u64;
    let n = allocations_in(|| {
        for (i, r) in records.iter().enumerate() {
            let mut r = *r;
            r.dropped_records = logger.dropped_records();
            accepted += u64::from(logger.push(&r));
            if i % 100 == 0 {
                let mut e = EventRecord::transition(
                    r.tick,
                    r.time_ns,
                    SupervisorCode::Assisting,
                    SupervisorCode::Fault,
                    fault::SOLVER,
                    "solver: ",
                );
                let _ = write!(e, "status {} after {:.3} ms", r.solver_status, r.solver_time * 1e3);
                accepted += u64::from(logger.push_event(&e));
                accepted += u64::from(logger.push_event(&EventRecord::new(EventKind::Info, r.tick, r.time_ns, "checkpoint")));
            }
            let _ = (logger.queued(), logger.is_writing(), logger.pushed_records());
        }
    });
    assert_eq!(n, 0, "allocations on the real-time side");
    let summary = writer.finish().unwrap();
    // 100,000 ticks as fast as a loop can push them overrun a 64-slot queue: both the accepted
    // and the dropped path ran.
    assert!(summary.dropped_records > 0, "the queue never filled: {summary:?}");
    assert!(accepted > 64, "{accepted}");
    assert_eq!(summary.records_written, accepted);
    assert_eq!(summary.records_pushed, 100_000 + 2 * 1000);
    assert_eq!(summary.records_written + summary.dropped_records, summary.records_pushed);
}
