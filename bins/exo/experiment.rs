//! `exo experiment static-squat|periodic-squat|stairs|all`: the MFAC paper's experiments of
//! Sec. IV (Figs. 7, 9, 10) on the simulated subjects, and `upper-limb`, the upper-limb paper's
//! Sec. 3 on the simulated arm, and `stiffness`, the stiffness-command study on simulated
//! participants, with their data, figures and report (exo-experiment).

use std::collections::BTreeMap;
use std::path::PathBuf;

use clap::Args;
use exo_experiment::{Experiment, ExperimentOptions, SubjectModel};

/// `exo experiment`.
#[derive(Args)]
pub struct ExperimentArgs {
    /// table1 (GPR RMSE per subject and motion, Table I), static-squat (Fig. 7), periodic-squat
    /// (Figs. 9-10a), stairs (Figs. 9-10b), upper-limb (the upper-limb paper's Tables 12-13,
    /// Figs. 12 and 14), stiffness (the EMG stiffness-command study's Figs. 5, 8-10), all, or
    /// sweep (a population of wearers across laws and w_r).
    name: String,
    /// Output folder (created if missing); a re-run reuses the trials already in it.
    #[arg(long, default_value = "exo-experiments")]
    out: PathBuf,
    /// Subjects, comma-separated: s1, s2, s3.
    #[arg(long, default_value = "s1", value_delimiter = ',')]
    subjects: Vec<String>,
    /// Seed of every trial (motion variation, sensor noise).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The configuration the trials start from [default: the bundled one].
    #[arg(long)]
    config: Option<PathBuf>,
    /// A subject's GPR model, SUBJECT=FILE (repeatable) [default: S1's bundled model].
    #[arg(long = "model", value_name = "SUBJECT=FILE")]
    models: Vec<String>,
    /// A subject's C_F of eq 8 for its model, SUBJECT=SECONDS (repeatable), as `exo calibrate-cf`
    /// gives it [default: the configuration's].
    #[arg(long = "c-f", value_name = "SUBJECT=SECONDS")]
    c_f: Vec<String>,
    /// MFAC's w_r (eq 26) [default: the configuration's]; for `sweep` a comma-separated list
    /// [default: 0.5,0.8,0.95].
    #[arg(long, value_delimiter = ',')]
    w_r: Vec<f64>,
    /// `sweep`: wearers drawn from the population model.
    #[arg(long, default_value_t = 10)]
    population: usize,
    /// `sweep`: the laws, comma-separated: none, constant (15 %), constant:P, mfac.
    #[arg(long, default_value = "none,constant,mfac", value_delimiter = ',')]
    laws: Vec<String>,
    /// `sweep`: the motion (static_squat, periodic_squat, stair_stepping).
    #[arg(long, default_value = "static_squat")]
    motion: String,
    /// `sweep`: every trial's length, s.
    #[arg(long, default_value_t = 100.0)]
    duration: f64,
    /// The static squat's stop level of V-GPR.
    #[arg(long, default_value_t = 0.8)]
    stop_v: f64,
    /// The periodic trials' length, s [default: the motion's eight cycles].
    #[arg(long)]
    periodic_s: Option<f64>,
    /// `table1`: the Python pipeline that fits a subject's GPR [default: $EXO_TRAIN, else
    /// exo-train on PATH; `all` skips table1 without one].
    #[arg(long)]
    exo_train: Option<PathBuf>,
    /// `upper-limb`: cycles of condition 4, the fatiguing human (0: not run).
    #[arg(long, default_value_t = 8)]
    fatigue_cycles: u32,
    /// `stiffness`: how many of the study's nine participants.
    #[arg(long, default_value_t = 9)]
    participants: usize,
    /// `stiffness`: each participant's scorings of their internal model per repetition.
    #[arg(long, default_value_t = 150)]
    evaluations: usize,
    /// `stiffness`: the Python with `exo[stats]` that runs the statistics [default: $EXO_PYTHON,
    /// else python3].
    #[arg(long)]
    python: Option<PathBuf>,
    /// Worker threads [default: one per core].
    #[arg(long, default_value_t = 0)]
    threads: usize,
}

fn pairs(values: &[String], flag: &str) -> Result<Vec<(String, String)>, String> {
    values
        .iter()
        .map(|v| {
            v.split_once('=')
                .map(|(s, x)| (s.trim().to_ascii_lowercase(), x.trim().to_owned()))
                .ok_or_else(|| format!("--{flag} must be SUBJECT=VALUE, got '{v}'"))
        })
        .collect()
}

/// Runs `exo experiment ...`.
pub fn run(args: &ExperimentArgs) -> Result<(), String> {
    if args.name == "sweep" {
        return sweep(args);
    }
    if args.name == "upper-limb" || args.name == "stiffness" {
        let started = std::time::Instant::now();
        if args.name == "stiffness" {
            stiffness(args)?;
        } else {
            upper_limb(args)?;
        }
        eprintln!("exo experiment: done in {:.1} s", started.elapsed().as_secs_f64());
        return Ok(());
    }
    let experiments = match args.name.as_str() {
        "all" | "table1" => Experiment::ALL.to_vec(),
        name => vec![Experiment::parse(name).ok_or_else(|| {
            format!(
                "the experiment must be table1, static-squat, periodic-squat, stairs, upper-limb, stiffness, all or sweep, got '{name}'"
            )
        })?],
    };
    let mut options = ExperimentOptions::new(&args.out).map_err(|e| e.to_string())?;
    if let Some(path) = &args.config {
        options.base = exo_experiment::Base::from_file(path).map_err(|e| e.to_string())?;
    }
    options.subjects = args.subjects.clone();
    options.seed = args.seed;
    options.threads = args.threads;
    options.w_r = match args.w_r.as_slice() {
        [] => None,
        [w] => Some(*w),
        _ => return Err("--w-r takes one value but for `sweep`".to_owned()),
    };
    options.stop_v = args.stop_v;
    options.periodic_s = args.periodic_s;
    let mut models: BTreeMap<String, SubjectModel> = BTreeMap::new();
    for (subject, file) in pairs(&args.models, "model")? {
        models.entry(subject).or_insert(SubjectModel { gpr_model: None, c_f: None }).gpr_model =
            Some(PathBuf::from(file));
    }
    for (subject, value) in pairs(&args.c_f, "c-f")? {
        let c_f: f64 = value.parse().map_err(|_| format!("--c-f {subject}={value}: not a number"))?;
        models.entry(subject).or_insert(SubjectModel { gpr_model: None, c_f: None }).c_f = Some(c_f);
    }
    options.models = models;
    options.check().map_err(|e| e.to_string())?;
    let started = std::time::Instant::now();
    let mut reports = Vec::new();
    if matches!(args.name.as_str(), "all" | "table1") {
        match args.exo_train.clone().or_else(exo_experiment::find_exo_train) {
            Some(exo_train) => reports.push(table1(args, exo_train)?),
            None if args.name == "all" => eprintln!(
                "exo experiment: table1 skipped: no exo-train (pip install 'exo[train]', or pass --exo-train); \
                 S2 and S3 then need --model"
            ),
            None => return Err("table1 needs exo-train: pip install 'exo[train]', or pass --exo-train PATH".to_owned()),
        }
        if args.name == "table1" {
            eprintln!("exo experiment: done in {:.1} s", started.elapsed().as_secs_f64());
            return Ok(());
        }
    }
    for experiment in experiments {
        let outcome = exo_experiment::run_experiment(experiment, &options).map_err(|e| e.to_string())?;
        println!(
            "{}: {} trials, {} files under {}",
            experiment.name(),
            outcome.trials.len(),
            outcome.files.len(),
            args.out.join(experiment.name()).display()
        );
        reports.push(outcome.report);
    }
    if args.name == "all" {
        reports.push(upper_limb(args)?);
        reports.push(stiffness(args)?);
        let path = args.out.join("report.md");
        std::fs::write(&path, reports.join("\n")).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        println!("report: {}", path.display());
    }
    eprintln!("exo experiment: done in {:.1} s", started.elapsed().as_secs_f64());
    Ok(())
}

/// `exo experiment stiffness`: Borzelli et al.'s five sessions on the simulated participants.
fn stiffness(args: &ExperimentArgs) -> Result<String, String> {
    let mut options = exo_experiment::StiffnessOptions::new(&args.out);
    options.seed = args.seed;
    options.participants = args.participants;
    options.evaluations = args.evaluations;
    options.threads = args.threads;
    options.python = args.python.clone();
    let outcome = exo_experiment::run_stiffness(&options).map_err(|e| e.to_string())?;
    println!(
        "stiffness: {} sessions, {} files under {}{}",
        outcome.sessions.len(),
        outcome.files.len(),
        args.out.join("stiffness").display(),
        if outcome.statistics { "" } else { " (statistics not run: see the report)" }
    );
    Ok(outcome.report)
}

/// `exo experiment upper-limb`: Ali & Tokhi's two laws at Table 9's conditions; its report.
fn upper_limb(args: &ExperimentArgs) -> Result<String, String> {
    let mut options = exo_experiment::UpperLimbOptions::new(&args.out);
    options.threads = args.threads;
    options.fatigue_cycles = args.fatigue_cycles;
    let outcome = exo_experiment::run_upper_limb(&options).map_err(|e| e.to_string())?;
    println!(
        "upper-limb: {} trials, {} files under {}",
        outcome.rows.len(),
        outcome.files.len(),
        args.out.join("upper-limb").display()
    );
    Ok(outcome.report)
}

/// `exo experiment table1`: records and trains every subject, tabulates the RMSEs; its report.
fn table1(args: &ExperimentArgs, exo_train: PathBuf) -> Result<String, String> {
    let options = exo_experiment::Table1Options {
        out: args.out.clone(),
        subjects: args.subjects.clone(),
        seed: args.seed,
        exo_train,
        threads: args.threads,
        progress: true,
    };
    let outcome = exo_experiment::run_table1(&options).map_err(|e| e.to_string())?;
    println!(
        "table1: {} subjects, {} files under {}",
        outcome.models.len(),
        outcome.files.len(),
        args.out.join("table1").display()
    );
    Ok(outcome.report)
}

/// `exo experiment sweep`: every (wearer, law, w_r) trial on every core; one table and its
/// summary figures.
fn sweep(args: &ExperimentArgs) -> Result<(), String> {
    use exo_experiment::{LawSpec, SweepSpec};
    let laws = args
        .laws
        .iter()
        .map(|l| LawSpec::parse(l).ok_or_else(|| format!("--laws: '{l}' is not none, constant, constant:P or mfac")))
        .collect::<Result<Vec<_>, _>>()?;
    let spec = SweepSpec {
        population: args.population,
        seed: args.seed,
        laws,
        w_r: if args.w_r.is_empty() { SweepSpec::default().w_r } else { args.w_r.clone() },
        motion: args.motion.clone(),
        duration_s: args.duration,
    };
    spec.check().map_err(|e| format!("sweep: {e}"))?;
    let base = match &args.config {
        Some(path) => exo_experiment::Base::from_file(path),
        None => exo_experiment::Base::bundled(),
    }
    .map_err(|e| e.to_string())?;
    let out = args.out.join("sweep");
    let started = std::time::Instant::now();
    let outcome = exo_experiment::run_sweep(&base, &spec, &out, args.threads, true).map_err(|e| e.to_string())?;
    let failed: Vec<_> = outcome.rows.iter().filter(|r| r.error.is_some()).collect();
    for r in &failed {
        eprintln!("exo experiment sweep: {} {} failed: {}", r.subject, r.law, r.error.as_deref().unwrap_or(""));
    }
    println!(
        "sweep: {} trials ({} failed) in {:.1} s; {}",
        outcome.rows.len(),
        failed.len(),
        started.elapsed().as_secs_f64(),
        outcome.files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(", ")
    );
    Ok(())
}
