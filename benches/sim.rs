//! The simulated subject and Exo-Muscle (exo-sim): how much compute a simulated second costs,
//! and how much faster than real time a simulated minute of static squat runs under the
//! deployed controller (the control tick and 1 kHz force loop of `exo-controller`, lock-step)
//! with the constant-assistance baseline of Sec. III-C (15 %).
//!
//! - `sim/second_sensors_only`: 1000 simulator steps (one simulated second) of a held static
//!   squat, device not worn: motion, statics and IMU/FT sampling at 200 Hz, activation,
//!   fatigue and raw EMG at 1 kHz; no controller.
//! - `sim/second_worn`: the same with the device worn (actuator physics at 4 kHz, load cell).
//! - `sim/minute_static_squat_controller_constant`: 60 000 steps of `SimController` (the
//!   100 Hz tick: IMU estimator, eqs 3-6, GPR, eq 8, the law, checks, supervisor, record; the
//!   1 kHz force loop through the traits; the plant), set-up and calibration excluded.
//!
//! After criterion, the bench times the minute ten times by hand and prints the real-time
//! factor (simulated over wall-clock time), median and best.
//!
//! Reproduce: `cargo bench --bench sim`. Figures go in `benches/README.md` (## Simulator).

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use exo_runtime::{Config, DEFAULT_CONFIG, DEFAULT_GPR_MODEL, SimController};
use exo_sim::{MotionKind, Preset, SimConfig, Simulator, SubjectSpec, TEMPLATE_URDF};

fn fail(what: &str, e: &dyn std::fmt::Display) -> ! {
    eprintln!("{what}: {e}");
    std::process::exit(1);
}

fn simulator(worn: bool) -> Simulator {
    let mut config = SimConfig::new(SubjectSpec::preset(Preset::S1), TEMPLATE_URDF, MotionKind::StaticSquat);
    config.seed = 1;
    config.device_worn = worn;
    Simulator::new(config).unwrap_or_else(|e| fail("simulator", &e))
}

/// The bundled configuration with the constant 15 % law, seed 1, calibrated and assisting.
fn controller() -> SimController {
    let text = DEFAULT_CONFIG.replace("kind = \"mfac\"", "kind = \"constant\"\n\n[law.constant]\nfraction = 0.15").replace("seed = 0", "seed = 1");
    let config = Config::from_toml_str(&text, std::path::Path::new("config")).unwrap_or_else(|e| fail("config", &e));
    let gpr = exo_gpr::AnyModel::from_json_bytes(DEFAULT_GPR_MODEL.as_bytes()).unwrap_or_else(|e| fail("model", &e));
    let mut ctl = SimController::new(&config, gpr).unwrap_or_else(|e| fail("controller", &e));
    for _ in 0..2000 {
        ctl.step_ms().unwrap_or_else(|e| fail("step", &e));
    }
    ctl
}

fn minute(mut ctl: SimController) -> f64 {
    let mut sum = 0.0;
    for _ in 0..60_000 {
        sum += match ctl.step_ms() {
            Ok(()) => ctl.output().force_ref,
            Err(_) => f64::NAN,
        };
    }
    sum
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("sim");
    for (name, worn) in [("second_sensors_only", false), ("second_worn", true)] {
        let mut sim = simulator(worn);
        // Into the held squat first.
        for _ in 0..6000 {
            let _ = sim.step();
        }
        group.bench_function(name, |b| {
            b.iter(|| {
                for _ in 0..1000 {
                    let _ = black_box(sim.step().map(|t| t.emg_uv));
                }
            })
        });
    }
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(8));
    group.bench_function("minute_static_squat_controller_constant", |b| {
        b.iter_batched(controller, |c| black_box(minute(c)), BatchSize::PerIteration)
    });
    group.finish();

    let mut times: Vec<f64> = (0..10)
        .map(|_| {
            let c = controller();
            let started = Instant::now();
            black_box(minute(c));
            started.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(f64::total_cmp);
    let (median, best) = (0.5 * (times[4] + times[5]), times[0]);
    println!(
        "static squat, 60 s simulated under the deployed controller (constant 15 %): median {:.1} ms ({:.0}x real time), best {:.1} ms ({:.0}x)",
        median * 1e3,
        60.0 / median,
        best * 1e3,
        60.0 / best
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
