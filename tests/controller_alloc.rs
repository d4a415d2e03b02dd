//! The hot path allocates nothing after start-up (STYLE.md item 11): a
//! counting global allocator around 100,000 control ticks with each law (MFAC: its active-set
//! path allocates nothing; only a Clarabel fallback solve would, one hash table per QP, as
//! documented in exo-mfac, and the test counts those solves), and around the whole lock-step
//! loop (control side, force side and simulator).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod controller_support;

use controller_support::{config_text, controller, parse, run_ticks};
use exo_record::{SolverPathCode, TickRecord, sensor};
use exo_runtime::Replay;
use exo_testkit::{CountingAllocator, allocations_in};

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

fn law_text(law: &str) -> String {
    match law {
        "constant" => config_text(&[("kind = \"mfac\"", "kind = \"constant\"")], "[law.constant]\nfraction = 0.15\n"),
        other => config_text(&[("kind = \"mfac\"", &format!("kind = \"{other}\""))], ""),
    }
}

/// `r` moved `dt_ns` later (time and every sensor timestamp).
fn shifted(r: &TickRecord, dt_ns: u64, tick: u64) -> TickRecord {
    let mut s = *r;
    s.tick = tick;
    s.time_ns += dt_ns;
    for (k, t) in s.sensor_time_ns.iter_mut().enumerate() {
        if s.sensor_status[k.min(sensor::LOAD_CELL)] == 0 {
            *t += dt_ns;
        }
    }
    s
}

/// Records a held squat, warms a replaying tick up on its first `warm` ticks (start-up, calibration),
/// then counts the allocations of `n` ticks fed from the held part, cyclically.
fn replay_allocations(law: &str, n: u64, warm: usize) -> (usize, u64, u64, u64) {
    let text = law_text(law);
    let mut ctl = controller(&text);
    let recorded = run_ticks(&mut ctl, warm + 1000);
    let mut replay = Replay::new(&parse(&text).unwrap(), None).unwrap();
    for r in &recorded[..warm] {
        replay.feed(r);
    }
    let held = &recorded[warm..];
    let span = held.len() as u64 * 10_000_000;
    let mut faults = 0;
    let mut first = None;
    let mut max_force: f64 = 0.0;
    let mut iterations = 0u64;
    let mut clarabel = 0u64;
    let count = allocations_in(|| {
        for k in 0..n {
            let src = &held[(k % held.len() as u64) as usize];
            let r = shifted(src, (k / held.len() as u64 + 1) * span, warm as u64 + k);
            let out = replay.feed(&r);
            if out.faults != 0 && faults == 0 {
                first = Some((k, out.time_ns, out.faults));
            }
            faults |= out.faults;
            iterations += u64::from(out.solver_iterations);
            if out.solver_path == SolverPathCode::Clarabel as u8 {
                // QP solves and active-set iterations of the tick: a bound on its QP solves.
                clarabel += u64::from(out.solver_iterations);
            }
            max_force = max_force.max(out.force_ref);
        }
    });
    assert_eq!(faults, 0, "{law}: the replayed squat stays fault-free; first fault {first:?} of {}", held.len());
    if law == "mfac" {
        assert!(max_force > 10.0, "MFAC assists: largest force {max_force} N");
    }
    (count, iterations, clarabel, n)
}

#[test]
fn no_allocation_in_100000_control_ticks_without_a_solver() {
    for law in ["none", "constant"] {
        let (count, _, _, n) = replay_allocations(law, 100_000, 600);
        assert_eq!(count, 0, "{law}: {count} allocations in {n} ticks");
    }
}

#[test]
fn no_allocation_in_the_lock_step_loop() {
    for law in ["none", "constant"] {
        let mut ctl = controller(&law_text(law));
        run_ticks(&mut ctl, 200);
        let count = allocations_in(|| {
            for _ in 0..1000 {
                ctl.run_tick().unwrap();
            }
        });
        assert_eq!(count, 0, "{law}: {count} allocations in 1000 ticks of control + force loop + simulator");
    }
}

#[test]
fn mfac_allocates_nothing_in_100000_ticks_but_for_clarabel_fallback_solves() {
    // From late in the squat (80-90 s, V > 0.6: MFAC assists near F_max, the fatigue term is
    // active), 100,000 ticks fed cyclically.
    let (count, iterations, clarabel, n) = replay_allocations("mfac", 100_000, 8000);
    println!("MFAC: {count} allocations in {n} ticks; {iterations} solver iterations, at most {clarabel} of them Clarabel QP solves");
    assert!(iterations > 0, "the solver worked in these ticks");
    assert!(count as u64 <= clarabel, "{count} allocations, {clarabel} Clarabel solves at most");
}
