//! Simulated recordings (exo-sim's `record`): what an eq 10 calibration of a sweep's wearer
//! costs, and the share of it that is writing numbers.
//!
//! - `record/emg_lines_std` and `record/emg_lines_exo`: 10 000 lines `t,emg` of a recording's
//!   EMG file (`{:.3},{:.1}`: s to 1 ms, uV to 0.1), the simulator's raw EMG of a held squat,
//!   written into one reused line by the standard library's formatting and by
//!   `exo_sim::decimal::push_fixed` (the same bytes: checked here before timing).
//! - `record/endurance_s1`: S1's endurance recording at the paper's three levels (eq 10's input:
//!   each level held to exhaustion, about 150 s of 1 kHz EMG and 200 Hz knee samples), written
//!   into a temporary folder.
//!
//! Reproduce: `cargo bench --bench record`. Figures go in `benches/README.md` (## Recordings).

use std::fmt::Write;
use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use exo_sim::record::{EnduranceOptions, record_endurance};
use exo_sim::{MotionKind, Preset, SimConfig, Simulator, SubjectSpec, TEMPLATE_URDF};

fn fail(what: &str, e: &dyn std::fmt::Display) -> ! {
    eprintln!("record bench: {what}: {e}");
    std::process::exit(1)
}

/// `(t, emg)` of 10 000 simulator steps of S1's static squat.
fn emg_samples() -> Vec<(f64, f64)> {
    let config = SimConfig::new(SubjectSpec::preset(Preset::S1), TEMPLATE_URDF, MotionKind::StaticSquat);
    let mut sim = Simulator::new(config).unwrap_or_else(|e| fail("simulator", &e));
    (0..10_000)
        .map(|_| {
            let t = sim.step().unwrap_or_else(|e| fail("step", &e));
            (t.time, t.emg_uv)
        })
        .collect()
}

fn lines_std(samples: &[(f64, f64)], line: &mut String) -> usize {
    let mut bytes = 0;
    for &(t, x) in samples {
        line.clear();
        let _ = writeln!(line, "{t:.3},{x:.1}");
        bytes += line.len();
    }
    bytes
}

fn lines_exo(samples: &[(f64, f64)], line: &mut String) -> usize {
    let mut bytes = 0;
    for &(t, x) in samples {
        line.clear();
        exo_sim::decimal::push_fixed(line, t, 3);
        line.push(',');
        exo_sim::decimal::push_fixed(line, x, 1);
        line.push('\n');
        bytes += line.len();
    }
    bytes
}

fn bench(c: &mut Criterion) {
    let samples = emg_samples();
    let (mut a, mut b) = (String::new(), String::new());
    for s in &samples {
        lines_std(std::slice::from_ref(s), &mut a);
        lines_exo(std::slice::from_ref(s), &mut b);
        if a != b {
            fail("the writers differ", &format!("{a:?} vs {b:?}"));
        }
    }
    let mut group = c.benchmark_group("record");
    let mut line = String::with_capacity(64);
    group.bench_function("emg_lines_std", |bench| bench.iter(|| black_box(lines_std(&samples, &mut line))));
    group.bench_function("emg_lines_exo", |bench| bench.iter(|| black_box(lines_exo(&samples, &mut line))));
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(6));
    let dir = tempfile::tempdir().unwrap_or_else(|e| fail("temporary folder", &e));
    let subject = SubjectSpec::preset(Preset::S1);
    let options = EnduranceOptions::default();
    group.bench_function("endurance_s1", |bench| {
        bench.iter(|| {
            record_endurance(&subject, TEMPLATE_URDF, dir.path(), &options)
                .unwrap_or_else(|e| fail("endurance recording", &e))
                .trials
                .len()
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
