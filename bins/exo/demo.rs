//! `exo demo`: the knee-torque pipeline over a quasi-static squat, as a table.
//!
//! MFAC paper equations: the leg's joint vector q (eq 1) posed from the knee flexion, the two
//! shoe wrenches (eq 2) from the body weight split by the lever rule, the knee moment tau_kf
//! (eq 3), the device's moment arm L_a (eq 5) and torque tau_d = F L_a (eq 6), the knee torque
//! left to the muscles tau_hat = tau_kf - tau_d (eq 4), for a cable force F = p tau_kf / L_a
//! (eq 30 with a fixed p).

use std::path::PathBuf;

use exo_core::imu::STANDARD_GRAVITY as GRAVITY;
use exo_core::kinematics::{KinematicsData, Wrench};
use exo_core::pipeline::{KneeTorquePipeline, PipelineConfig, PipelineInput};
use exo_core::scaling::SubjectBody;
use nalgebra::{Rotation3, Vector3};

/// Where the centre of pressure sits in the demo's squat, m ahead of the ankle.
const COP_AHEAD_OF_ANKLE: f64 = 0.05;

/// `exo demo`.
#[derive(clap::Args)]
pub struct DemoArgs {
    /// A leg URDF instead of the embedded template.
    #[arg(long)]
    urdf: Option<PathBuf>,
    /// Body mass of the subject, kg (half of it stands on the instrumented leg).
    #[arg(long, default_value_t = SubjectBody::TEMPLATE.mass_kg)]
    mass: f64,
    /// Fraction of the knee moment the device compensates (the paper compares 15 %).
    #[arg(long, default_value_t = 0.15)]
    assistance: f64,
}

/// A quasi-static squat pose: shank leaning forward by `shank_tilt`, knee flexed by `flexion`,
/// foot flat. Returns q and gravity in the thigh frame. World: x forward, y left, z up.
fn squat_pose(pipeline: &KneeTorquePipeline, flexion: f64, shank_tilt: f64) -> Result<([f64; 5], Vector3<f64>), String> {
    let model = pipeline.model();
    let mut q = [0.0; 5];
    if model.nq() != 5 {
        return Err(format!("the demo expects the 5-joint leg of eq 1, this model has {}", model.nq()));
    }
    q[pipeline.knee_index()] = pipeline.knee_coordinate(flexion);
    // A rotation about +y swings a segment's lower end backwards: the calf leans forward by
    // shank_tilt, the thigh is the calf turned back by the knee flexion, the foot stays flat.
    let ankle = model.joint_index("ankle_flexion").map_err(|e| e.to_string())?;
    q[ankle] = -shank_tilt * model.joints()[ankle].axis.y.signum();
    let gravity_base = thigh_orientation(flexion, shank_tilt).inverse() * Vector3::new(0.0, 0.0, -GRAVITY);
    Ok((q, gravity_base))
}

/// The thigh's orientation in the world: the calf's, turned back by the knee flexion.
fn thigh_orientation(flexion: f64, shank_tilt: f64) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Vector3::y_axis(), shank_tilt - flexion)
}

/// Runs `exo demo`.
pub fn run(args: &DemoArgs) -> Result<(), String> {
    let (mass, assistance) = (args.mass, args.assistance);
    if !(mass.is_finite() && (20.0..=250.0).contains(&mass)) {
        return Err(format!("--mass must be within 20..250 kg, got {mass}"));
    }
    if !(assistance.is_finite() && (0.0..=1.0).contains(&assistance)) {
        return Err(format!("--assistance must be within 0..1, got {assistance}"));
    }
    let model = crate::model::load(args.urdf.as_deref())?;
    let mut pipeline = KneeTorquePipeline::new(model.clone(), &PipelineConfig::default()).map_err(|e| e.to_string())?;
    let front = model.frame_id("ft_front").map_err(|e| e.to_string())?;
    let rear = model.frame_id("ft_rear").map_err(|e| e.to_string())?;
    let mut data = KinematicsData::new(&model);
    let weight = mass * GRAVITY / 2.0;

    println!("exo demo: knee torque pipeline (eqs 3-6) on '{}' ({} joints: {})", model.name(), model.nq(),
        model.joint_names().collect::<Vec<_>>().join(", "));
    println!("quasi-static squat, {mass:.0} kg subject, {weight:.0} N on the instrumented shoe under the body's centre of mass;");
    println!("device force F = p tau_kf / L_a for p = {:.0} % (eq 30), tau_hat = tau_kf - F L_a (eqs 4, 6)\n", assistance * 100.0);
    println!("{:>8} {:>8} {:>9} {:>9} {:>10} {:>8} {:>8} {:>9}", "flex deg", "tilt deg", "F_rear N", "F_front N", "tau_kf Nm", "L_a mm", "F N", "tau_hat");
    for step in 0..=10 {
        let flexion = (step as f64 * 10.0).to_radians();
        // The shank leans forward about a third of the knee flexion in a natural squat.
        let shank_tilt = flexion * 0.35;
        let (q, gravity_base) = squat_pose(&pipeline, flexion, shank_tilt)?;
        model.forward_kinematics(&mut data, &q).map_err(|e| e.to_string())?;
        let (pf, pr) = (model.frame_placement(&data, front), model.frame_placement(&data, rear));
        // Ground reaction straight up (against gravity) under the body's centre of mass, which a
        // balanced squat keeps about 5 cm ahead of the ankle (the heel sensor lies below the
        // ankle): split between the two sensors by the lever rule.
        let up = -gravity_base.normalize();
        let forward = thigh_orientation(flexion, shank_tilt).inverse() * Vector3::x();
        let span = (pf.translation.vector - pr.translation.vector).dot(&forward);
        let share_front = (COP_AHEAD_OF_ANKLE / span).clamp(0.0, 1.0);
        let forces = [(pr, weight * (1.0 - share_front)), (pf, weight * share_front)];
        let wrench = |(placement, f): (nalgebra::Isometry3<f64>, f64)| {
            let mut w = Wrench::zeros();
            w.fixed_rows_mut::<3>(0).copy_from(&(placement.rotation.inverse() * up * f));
            w
        };
        let (w_rear, w_front) = (wrench(forces[0]), wrench(forces[1]));
        let unassisted = PipelineInput { q: &q, gravity_base, wrench_front: w_front, wrench_rear: w_rear, cable_force: 0.0 };
        let s = pipeline.evaluate(&unassisted).map_err(|e| e.to_string())?;
        let force = (assistance * s.tau_kf / s.moment_arm).max(0.0);
        let assisted = pipeline.evaluate(&PipelineInput { cable_force: force, ..unassisted }).map_err(|e| e.to_string())?;
        println!(
            "{:>8.0} {:>8.1} {:>9.1} {:>9.1} {:>10.2} {:>8.2} {:>8.1} {:>9.2}",
            flexion.to_degrees(), shank_tilt.to_degrees(), forces[0].1, forces[1].1, s.tau_kf, s.moment_arm * 1e3, force, assisted.tau_hat
        );
    }
    println!("\nnext: `exo model info tests/fixtures/lower_limb.urdf`; Python: `import exo; exo.LegModel.from_urdf(...)`");
    Ok(())
}
