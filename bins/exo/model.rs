//! `exo model info|scale`: leg models.
//!
//! No equation of the MFAC paper is evaluated: `info` shows what a URDF compiles to (the joints
//! of eq 1's q, the bodies eq 3's gravity term uses, the shoe frames of eq 2's wrenches);
//! `scale` derives a subject's leg from the template by height and mass after de Leva (1996),
//! as the paper does for each user.

use std::path::{Path, PathBuf};

use clap::Subcommand;
use exo_core::model::LegModel;
use exo_core::scaling::{SubjectBody, scale_urdf};
use exo_sim::TEMPLATE_URDF;

/// `exo model`.
#[derive(Subcommand)]
pub enum ModelCommand {
    /// Show what a URDF compiles to: joints, bodies, frames.
    Info {
        /// The URDF file.
        urdf: PathBuf,
    },
    /// Scale the template leg to a subject's height and mass (de Leva 1996), as the paper does
    /// for each user.
    Scale {
        /// Template URDF (a 1.75 m, 75 kg subject); the embedded template if omitted.
        #[arg(long)]
        template: Option<PathBuf>,
        /// Subject height, m.
        #[arg(long)]
        height: f64,
        /// Subject body mass, kg.
        #[arg(long)]
        mass: f64,
        /// Output URDF file.
        #[arg(short, long)]
        output: PathBuf,
    },
}

/// Runs `exo model ...`.
pub fn run(command: &ModelCommand) -> Result<(), String> {
    match command {
        ModelCommand::Info { urdf } => info(urdf),
        ModelCommand::Scale { template, height, mass, output } => scale(template.as_deref(), *height, *mass, output),
    }
}

/// The leg model of `urdf`, or of the embedded template leg (1.75 m, 75 kg) without one.
pub fn load(urdf: Option<&Path>) -> Result<LegModel, String> {
    match urdf {
        Some(path) => LegModel::from_urdf_file(path).map_err(|e| e.to_string()),
        None => LegModel::from_urdf_str(TEMPLATE_URDF).map_err(|e| format!("embedded template: {e}")),
    }
}

fn info(urdf: &Path) -> Result<(), String> {
    let model = load(Some(urdf))?;
    println!("model '{}': base link '{}', {} moving joints", model.name(), model.base_link(), model.nq());
    println!("{:<18} {:<11} {:<14} {:>9}  {:<22}", "joint", "type", "parent", "mass kg", "carries link");
    for j in model.joints() {
        let parent = j.parent.map_or(model.base_link(), |p| model.joints()[p].name.as_str());
        println!("{:<18} {:<11} {:<14} {:>9.4}  {:<22}", j.name, format!("{:?}", j.kind).to_lowercase(), parent, j.body.mass, j.link);
    }
    let frames: Vec<&str> = model.frames().iter().map(|f| f.name.as_str()).collect();
    println!("frames: {}", frames.join(", "));
    println!("moving mass {:.4} kg, base mass {:.4} kg", model.moving_mass(), model.base_mass());
    Ok(())
}

fn scale(template: Option<&Path>, height: f64, mass: f64, output: &Path) -> Result<(), String> {
    let text = match template {
        Some(path) => exo_core::model::read_urdf_file(path).map_err(|e| e.to_string())?,
        None => TEMPLATE_URDF.to_owned(),
    };
    let scaled = scale_urdf(&text, &SubjectBody::new(height, mass)).map_err(|e| e.to_string())?;
    // Check what we write compiles, so a bad output never reaches a device.
    let model = LegModel::from_urdf_str(&scaled).map_err(|e| format!("scaled model does not compile: {e}"))?;
    std::fs::write(output, &scaled).map_err(|e| format!("cannot write {}: {e}", output.display()))?;
    println!(
        "wrote {} for {height} m, {mass} kg: {} joints, moving mass {:.3} kg",
        output.display(),
        model.nq(),
        model.moving_mass()
    );
    Ok(())
}
