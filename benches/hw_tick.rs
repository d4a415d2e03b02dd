//! The controller's device reads through the real drivers beside the simulated backend's, in
//! the same run: what `device.backend = "hardware"` adds to a control tick and to a force-loop
//! step. The devices are `exo hw emulate`'s ([`exo_runtime::hardware::emulate`]): four VN-100s
//! streaming binary output at 200 Hz over ptys, two Net F/Ts at 1 kHz over UDP on 127.0.0.1,
//! an AK80-9 behind an SLCAN adapter on a pty, a load cell printing lines at 1 kHz on a pty,
//! opened by [`exo_runtime::hardware::open`] as a session opens them.
//!
//! - `hw_tick/read_frame_sim` vs `hw_tick/read_frame_drivers`: the control tick's reads (four
//!   IMUs, two wrench sensors; the decoding of whatever arrived since the last tick);
//! - `hw_tick/force_step_sim` vs `hw_tick/force_step_drivers`: one force-loop step (load cell
//!   and drive state, the PI, the MIT command frame written to the adapter).
//!
//! The driver variants run on a 1 kHz grid (each iteration waits for the next millisecond,
//! untimed), as the loops do, so each read finds a device's real traffic rather than an empty
//! buffer; the rest of the tick (estimator, GPR, MFAC, supervisor) is the same code on both
//! backends and is `benches/tick.rs`'s. The difference of the medians is printed.
//!
//! Reproduce: `cargo bench --bench hw_tick`. Figures go in `benches/README.md` (## Device reads).

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use exo_hal::MonotonicClock;
use exo_runtime::hardware::emulate::{EmulatedDevice, EmulatorOptions};
use exo_runtime::{Config, ForceLoop, ForceReadings, ForceSide, LoopLink, SimController, TickOutput, load_gpr, read_frame};

fn fail(e: &str) -> ! {
    eprintln!("hw_tick: {e}");
    std::process::exit(1)
}

/// Waits (untimed) for the next millisecond of the grid `next`.
fn next_ms(next: &mut Instant) {
    *next += Duration::from_millis(1);
    while let Some(left) = next.checked_duration_since(Instant::now()) {
        std::thread::sleep(left);
    }
}

/// Times `f` on a 1 kHz grid: each call waits (untimed) for the next millisecond.
fn on_grid(iters: u64, mut f: impl FnMut()) -> Duration {
    let mut total = Duration::ZERO;
    let mut next = Instant::now();
    for _ in 0..iters {
        next_ms(&mut next);
        let t = Instant::now();
        f();
        total += t.elapsed();
    }
    total
}

fn median_ns(mut f: impl FnMut(), n: usize, grid: bool) -> f64 {
    let mut samples = Vec::with_capacity(n);
    let mut next = Instant::now();
    for _ in 0..n {
        if grid {
            next_ms(&mut next);
        }
        let t = Instant::now();
        f();
        samples.push(t.elapsed().as_nanos() as f64);
    }
    samples.sort_by(f64::total_cmp);
    samples[n / 2]
}

fn bench(c: &mut Criterion) {
    let config = Config::bundled_default().unwrap_or_else(|e| fail(&e.to_string()));
    let gpr = load_gpr(&config, Some(exo_runtime::DEFAULT_GPR_MODEL)).unwrap_or_else(|e| fail(&e.to_string()));
    let mut ctl = SimController::new(&config, gpr).unwrap_or_else(|e| fail(&e.to_string()));
    for _ in 0..300 {
        let _ = ctl.run_tick();
    }
    let sim = config.sim.as_ref().unwrap_or_else(|| fail("no [sim]")).sim_config(true);
    let emulated = EmulatedDevice::start(sim, &EmulatorOptions::default(), |_| {}).unwrap_or_else(|e| fail(&e.to_string()));
    let hw_text =
        emulated.hardware_config(exo_runtime::DEFAULT_CONFIG, &[]).unwrap_or_else(|e| fail(&e));
    let hw_config = Config::from_toml_str(&hw_text, std::path::Path::new(".")).unwrap_or_else(|e| fail(&e.to_string()));
    let hardware = hw_config.hardware.as_ref().unwrap_or_else(|| fail("no [hardware]"));
    let clock = MonotonicClock::new();
    let mut d = exo_runtime::hardware::open(hardware, clock)
        .unwrap_or_else(|e| fail(&e.iter().map(ToString::to_string).collect::<Vec<_>>().join("; ")));

    let sim_devices = ctl.sim().devices();
    let (mut sim_imus, mut sim_front, mut sim_rear) =
        (sim_devices.imus.clone(), sim_devices.wrench_front.clone(), sim_devices.wrench_rear.clone());
    let readings = ForceReadings::default();
    let limits = config.force_limits().unwrap_or_else(|e| fail(&e.to_string()));
    let force = |_: ()| {
        ForceLoop::new(&config.force_loop, &limits, Duration::from_millis(20)).unwrap_or_else(|e| fail(&e.to_string()))
    };
    let mut sim_side = ForceSide::new(force(()), sim_devices.clock.clone(), sim_devices.load_cell, sim_devices.actuator, &limits);
    // Held at pretension with the motor on, as a session starts; the drive enters motor mode on
    // the first command (the emulated subject then starts its squat).
    let output = TickOutput { force_ref: 5.0, motor_enabled: true, velocity_ff: 0.0 };
    let link = LoopLink::new(output);
    let mut hw_side = ForceSide::new(force(()), clock, d.load_cell, d.drive, &limits);

    let mut g = c.benchmark_group("hw_tick");
    g.sample_size(20).measurement_time(Duration::from_secs(4)).warm_up_time(Duration::from_secs(1));
    g.bench_function("read_frame_sim", |b| {
        b.iter(|| black_box(read_frame(&sim_devices.clock, &mut sim_imus, &mut sim_front, &mut sim_rear, &readings)))
    });
    g.bench_function("read_frame_drivers", |b| {
        b.iter_custom(|iters| {
            on_grid(iters, || {
                black_box(read_frame(&clock, &mut d.imus, &mut d.wrench_front, &mut d.wrench_rear, &readings));
            })
        })
    });
    g.bench_function("force_step_sim", |b| b.iter(|| sim_side.step(black_box(&link))));
    g.bench_function("force_step_drivers", |b| b.iter_custom(|iters| on_grid(iters, || hw_side.step(black_box(&link)))));
    g.finish();

    // Tick by tick, the same run: medians and their difference.
    let n = 3000;
    let frame_sim = median_ns(
        || {
            black_box(read_frame(&sim_devices.clock, &mut sim_imus, &mut sim_front, &mut sim_rear, &readings));
        },
        n,
        false,
    );
    let frame_hw = median_ns(
        || {
            black_box(read_frame(&clock, &mut d.imus, &mut d.wrench_front, &mut d.wrench_rear, &readings));
        },
        n,
        true,
    );
    let step_sim = median_ns(|| sim_side.step(&link), n, false);
    let step_hw = median_ns(|| hw_side.step(&link), n, true);
    println!(
        "hw_tick medians over {n}: control-tick reads {:.2} us through the drivers vs {:.2} us simulated \
         (+{:.2} us); force-loop step {:.2} us vs {:.2} us (+{:.2} us)",
        frame_hw / 1e3,
        frame_sim / 1e3,
        (frame_hw - frame_sim) / 1e3,
        step_hw / 1e3,
        step_sim / 1e3,
        (step_hw - step_sim) / 1e3
    );
    drop(hw_side);
    drop(emulated);
}

criterion_group!(benches, bench);
criterion_main!(benches);
