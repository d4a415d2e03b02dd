//! The simulated Exo-Muscle in closed loop with the deployed controller's parts: the 1 kHz
//! force loop of Fig. 6 (`ForceSide`, the code `exo-controller` runs on its force thread) on the
//! simulated motor, drum and tendon, and the whole lock-step controller (`SimController`) for
//! the actuator's power and the knee torques of eqs 3-6 with the device worn.
//!
//! Stated performance of the force loop (S1 standing, knee still, load cell noise 0.3 N in the
//! loop), with F_ref published on the loop link every 10 ms as the control tick does:
//! - step 5 -> 100 N: 10-90 % rise time at most 40 ms (measured 26 ms), overshoot at most 3 %
//!   (measured 0.4 %), within 2 % of the target after 120 ms;
//! - ramp 5 -> 150 N in 1 s: tracking error at most 4 N against the continuous ramp once under
//!   way (measured 3.6 N: a 12 ms lag plus the 1.45 N staircase of a 100 Hz reference);
//! - 50 N held while the knee squats at up to 2 rad/s: error at most 8 N. The tendon path
//!   changes by L_a dtheta/dt, up to 13 cm/s, fed forward by the tick's
//!   `exo_core::force_control::TendonRateFeedforward`; the rig feeds it the simulator's true
//!   knee angle at 100 Hz (the controller feeds its IMU estimate, checked by the law tests).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

mod controller_support;

use std::time::Duration;

use exo_core::force_control::TendonRateFeedforward;
use exo_mfac::ForceLimits;
use exo_runtime::{
    CONTROL_PERIOD, FORCE_STEPS_PER_TICK, ForceLoop, ForceLoopSettings, ForceSide, LoopLink, SimController, SimForceSide, TickOutput,
    step_plant,
};
use exo_sim::{ActuatorParams, ImuNoise, MotionKind, Preset, SimConfig, Simulator, SubjectSpec, TEMPLATE_URDF, Truth, WrenchSpec};

fn sim_config(motion: MotionKind, seed: u64) -> SimConfig {
    let mut c = SimConfig::new(SubjectSpec::preset(Preset::S1), TEMPLATE_URDF, motion);
    c.seed = seed;
    c.device_worn = true;
    c
}

/// The deployed force side on the simulated drive, fed a force reference every 10 ms.
struct ForceRig {
    sim: Simulator,
    force: SimForceSide,
    link: LoopLink,
    feedforward: TendonRateFeedforward,
    steps: u64,
}

impl ForceRig {
    fn new(motion: MotionKind) -> Self {
        let mut sim = Simulator::new(sim_config(motion, 11)).unwrap();
        sim.step().unwrap();
        let limits = ForceLimits::new(5.0, 180.0, 10.0).unwrap();
        let force = ForceLoop::new(&ForceLoopSettings::default(), &limits, Duration::from_millis(20)).unwrap();
        let d = sim.devices();
        let force = ForceSide::new(force, d.clock, d.load_cell, d.actuator, &limits);
        let link = LoopLink::new(TickOutput { force_ref: 5.0, motor_enabled: true, velocity_ff: 0.0 });
        Self { sim, force, link, feedforward: TendonRateFeedforward::new(CONTROL_PERIOD), steps: 0 }
    }

    /// Runs until `until` s with the reference `f_ref(t)`, returning the truth of every step.
    fn run(&mut self, f_ref: &mut dyn FnMut(f64) -> f64, until: f64) -> Vec<Truth> {
        let mut out = Vec::new();
        while self.sim.truth().time < until {
            if self.steps.is_multiple_of(u64::from(FORCE_STEPS_PER_TICK)) {
                let t = *self.sim.truth();
                let velocity_ff = self.feedforward.update(t.knee.flexion, t.knee.moment_arm);
                self.link.publish_output(&TickOutput { force_ref: f_ref(t.time), motor_enabled: true, velocity_ff });
            }
            self.force.step(&self.link);
            step_plant(&mut self.sim, &self.link).unwrap();
            self.steps += 1;
            out.push(*self.sim.truth());
        }
        out
    }
}

#[test]
fn step_response_rise_time_and_overshoot() {
    let mut rig = ForceRig::new(MotionKind::Stand);
    // The Stand plan settles at 2 s; step at 3 s.
    let trace = rig.run(&mut |t| if t >= 3.0 { 100.0 } else { 5.0 }, 4.0);
    let at = |f: f64| trace.iter().find(|t| t.time >= 3.0 && t.actuator.tension >= f).map(|t| t.time).unwrap();
    let (f0, f1) = (5.0, 100.0);
    let rise = at(f0 + 0.9 * (f1 - f0)) - at(f0 + 0.1 * (f1 - f0));
    let peak = trace.iter().filter(|t| t.time >= 3.0).map(|t| t.actuator.tension).fold(0.0, f64::max);
    let overshoot = (peak - f1) / (f1 - f0);
    let settled = trace.iter().filter(|t| t.time >= 3.12).all(|t| (t.actuator.tension - f1).abs() < 0.02 * f1);
    println!("step 5 -> 100 N: rise {:.1} ms, overshoot {:.2} %", rise * 1e3, overshoot * 100.0);
    assert!(rise < 0.040, "rise time {rise}");
    assert!(overshoot < 0.03, "overshoot {overshoot}");
    assert!(settled);
    // Before the step the loop held the 5 N pretension.
    let before: Vec<f64> = trace.iter().filter(|t| (2.5..3.0).contains(&t.time)).map(|t| t.actuator.tension).collect();
    assert!(before.iter().all(|f| (f - 5.0).abs() < 1.5), "{:?}", before.iter().fold(0.0_f64, |a, b| a.max(*b)));
}

#[test]
fn ramp_tracking_error() {
    let mut rig = ForceRig::new(MotionKind::Stand);
    let reference = |t: f64| if t < 3.0 { 5.0 } else if t < 4.0 { 5.0 + 145.0 * (t - 3.0) } else { 150.0 };
    let trace = rig.run(&mut |t| reference(t), 4.5);
    let worst = trace
        .iter()
        .filter(|t| (3.1..4.0).contains(&t.time))
        .map(|t| (reference(t.time) - t.actuator.tension).abs())
        .fold(0.0, f64::max);
    println!("ramp 145 N/s: max tracking error {worst:.2} N");
    // Of which up to 1.45 N is the 100 Hz staircase of F_ref against the continuous ramp.
    assert!(worst < 4.0, "{worst}");
}

#[test]
fn holds_the_force_while_the_knee_moves() {
    let mut rig = ForceRig::new(MotionKind::PeriodicSquat);
    let trace = rig.run(&mut |_| 50.0, 20.0);
    let worst = trace.iter().filter(|t| t.time > 3.0).map(|t| (t.actuator.tension - 50.0).abs()).fold(0.0, f64::max);
    let fastest = trace.iter().map(|t| t.knee_flexion_rate.abs()).fold(0.0, f64::max);
    println!("50 N while squatting (up to {fastest:.2} rad/s): max error {worst:.2} N");
    assert!(fastest > 1.5 && worst < 8.0, "{fastest} {worst}");
}

#[test]
fn a_static_hold_draws_the_current_the_tension_needs() {
    let p = ActuatorParams::default();
    let k_f = p.force_constant();
    let mut rig = ForceRig::new(MotionKind::Stand);
    let trace = rig.run(&mut |_| 120.0, 4.0);
    // Friction is zero at rest: the current is what the tension needs, the power its copper loss.
    let last = trace.last().unwrap().actuator;
    assert!(last.velocity.abs() < 1e-3, "{}", last.velocity);
    let expected = last.tension / k_f;
    assert!((last.current - expected).abs() < 0.03 * expected + 0.05, "{} vs {expected}", last.current);
    let window = &trace[trace.len() - 500..];
    let mean_power = (window[499].actuator.supply_energy - window[0].actuator.supply_energy) / 0.499;
    let copper = p.resistance * expected * expected;
    assert!((mean_power - copper).abs() < 0.25 * copper + 0.05, "{mean_power} vs {copper}");
    println!("holding 120 N: {:.2} A, {mean_power:.2} W (R i^2 = {copper:.2} W)", last.current);
}

/// The bundled configuration with `law` (a `[law]` body) and `append`ed TOML on `sim`.
fn controller_with(sim: Simulator, law: &str, append: &str) -> SimController {
    let text = controller_support::config_text(&[("[law]\nkind = \"mfac\"", law)], append);
    let config = controller_support::parse(&text).unwrap();
    let gpr = exo_runtime::load_gpr(&config, None).unwrap();
    SimController::on(sim, &config, gpr).unwrap()
}

fn controller_on(sim: Simulator, law: &str) -> SimController {
    controller_with(sim, law, "")
}

const CONSTANT_15: &str = "[law]\nkind = \"constant\"\n\n[law.constant]\nfraction = 0.15";

/// Steps the controller 1 ms at a time until `until`, returning the truth of every step.
fn run(ctl: &mut SimController, until: f64) -> Vec<Truth> {
    let mut out = Vec::new();
    while ctl.sim().truth().time < until {
        ctl.step_ms().unwrap();
        out.push(*ctl.sim().truth());
    }
    out
}

#[test]
fn electrical_power_is_positive_and_consistent_with_force_and_speed() {
    let p = ActuatorParams::default();
    let k_f = p.force_constant();
    let mut ctl = controller_on(Simulator::new(sim_config(MotionKind::PeriodicSquat, 11)).unwrap(), CONSTANT_15);
    let trace = run(&mut ctl, 30.0);
    let mut sampled_energy = 0.0;
    for t in &trace {
        let a = &t.actuator;
        assert!(a.supply_power >= 0.0 && a.supply_power >= a.electrical_power);
        assert!(a.copper_loss >= 0.0);
        // V i = R i^2 + K_e omega i: the copper loss plus the motor's force times its speed.
        assert!((a.motor_force - k_f * a.current).abs() < 1e-9);
        let expected = p.resistance * a.current * a.current + a.motor_force * a.velocity;
        assert!((a.electrical_power - expected).abs() < 1e-9 * (1.0 + expected.abs()));
        sampled_energy += a.supply_power * 1e-3;
    }
    // The supply energy (integrated over the 2 kHz sub-steps) agrees with the 1 kHz samples of
    // the power within 15 %: during fast moves the current changes within a period, and the
    // supply clips braking power to zero, so end-of-period samples miss part of it.
    let energy = trace.last().unwrap().actuator.supply_energy - trace[0].actuator.supply_energy;
    assert!(energy > 0.0 && (energy - sampled_energy).abs() < 0.15 * energy, "{energy} vs {sampled_energy}");
}

#[test]
fn assistance_costs_power_and_lowers_activation() {
    // The paper's Fig. 7 and 10 in small: constant 15 % assistance draws power and reduces the
    // muscle's share of the knee torque compared with the pretension only.
    let mut results = Vec::new();
    for law in ["[law]\nkind = \"none\"", CONSTANT_15] {
        let mut ctl = controller_on(Simulator::new(sim_config(MotionKind::StaticSquat, 11)).unwrap(), law);
        let trace = run(&mut ctl, 30.0);
        let hold: Vec<&Truth> = trace.iter().filter(|t| t.time > 6.0).collect();
        let mean = |f: &dyn Fn(&Truth) -> f64| hold.iter().map(|t| f(t)).sum::<f64>() / hold.len() as f64;
        let energy = trace.last().unwrap().actuator.supply_energy - hold[0].actuator.supply_energy;
        results.push((mean(&|t| t.activation), energy / (30.0 - hold[0].time), trace.last().unwrap().fatigue));
    }
    let (none, constant) = (results[0], results[1]);
    println!("no assistance: a {:.3} P {:.2} W V {:.3}; 15 %: a {:.3} P {:.2} W V {:.3}", none.0, none.1, none.2, constant.0, constant.1, constant.2);
    assert!(constant.0 < none.0 - 0.02 && constant.2 < none.2 && constant.1 > none.1);
}

#[test]
fn worn_device_torque_matches_and_the_internal_torque_accounts_for_the_cable() {
    // Ideal IMUs and noise-free FT sensors: the tick's eq 3 is within the FT quantization of
    // the truth (the leg's statics at the sensors' last sample, held between samples). Ideal
    // sensors repeat themselves whenever the leg is still, which the checks take for frozen
    // sensors: their repeat limits are lifted for this run.
    let mut c = sim_config(MotionKind::PeriodicSquat, 7);
    c.imu_noise = ImuNoise::NONE;
    c.wrench = WrenchSpec::IT_SHOE_NOISELESS;
    c.load_cell.noise = 0.0;
    let ideal = "[checks]\nimu_stuck_ticks = 10000\nvalue_stuck_ticks = 10000\n";
    let mut ctl = controller_with(Simulator::new(c).unwrap(), CONSTANT_15, ideal);
    let (mut worst, mut excess, mut n) = (0.0_f64, f64::MIN, 0);
    let mut sensing = false;
    while ctl.sim().truth().time < 30.0 {
        let before = *ctl.sim().truth();
        ctl.step_ms().unwrap();
        let r = ctl.record();
        if !ctl.ticked() {
            continue;
        }
        // The tick senses from the one after the calibration on (the calibration ends within
        // the first assisting tick).
        let assisting = r.supervisor == exo_record::SupervisorCode::Assisting as u8;
        if !std::mem::replace(&mut sensing, assisting) || !assisting {
            continue;
        }
        let err = r.tau_kf - before.body.knee.tau_kf;
        worst = worst.max(err.abs());
        excess = excess.max(err.abs() - ctl.sim().config().wrench.quantization_bound(ctl.sim().model(), &before.body.q, "knee_sagittal").unwrap() - 1e-6);
        n += 1;
    }
    assert!(n > 2500 && excess <= 0.0 && worst < 0.3, "{n} ticks, worst {worst}, excess {excess}");

    // tau_hat = tau_kf - F_lc L_a (eq 4) with the measured tension, realistic sensors.
    let mut ctl = controller_on(Simulator::new(sim_config(MotionKind::StaticSquat, 5)).unwrap(), CONSTANT_15);
    let mut checked = 0;
    while ctl.sim().truth().time < 15.0 {
        let before = *ctl.sim().truth();
        ctl.step_ms().unwrap();
        let r = *ctl.record();
        if !ctl.ticked() || before.time < 6.0 {
            continue;
        }
        // The device torque from the load cell: its noise (0.3 N RMS) times L_a (0.065 m) is
        // 0.02 N m RMS; the tension moves by up to 10 N per tick, so the reading the tick got
        // from the force loop (up to 1 ms older than the truth) adds up to 0.07 N m.
        assert!((r.tau_d - before.knee.tau_d).abs() < 0.15, "{} vs {}", r.tau_d, before.knee.tau_d);
        assert!((r.tau_hat - (r.tau_kf - r.tau_d)).abs() < 1e-12);
        assert!(before.knee.tau_d > 0.1 * before.knee.tau_kf, "{:?}", before.knee);
        checked += 1;
    }
    assert!(checked > 500);
}
