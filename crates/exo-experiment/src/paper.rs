//! The values the MFAC paper (`mfac-knee-exoskeleton.md`, Sec. IV) reports, which the
//! experiments' report sets beside the simulation's. The paper shows one subject's trials in
//! Figs. 7, 9 and 10 without saying which; they are compared with each simulated subject's.

/// Table I: RMSE of measured and estimated muscle activation, per subject, for M1-M4 and the
/// pooled total, training then test data.
pub const TABLE_I: [(&str, [f64; 5], [f64; 5]); 3] = [
    ("s1", [0.029, 0.050, 0.061, 0.071, 0.055], [0.051, 0.081, 0.065, 0.073, 0.066]),
    ("s2", [0.055, 0.048, 0.046, 0.096, 0.065], [0.063, 0.056, 0.066, 0.142, 0.089]),
    ("s3", [0.046, 0.037, 0.040, 0.048, 0.043], [0.042, 0.049, 0.043, 0.051, 0.046]),
];

/// Fig. 7: time for V-GPR to reach 0.8 in the static squat, s: no assistance, constant 15 %,
/// MFAC (Sec. IV-C).
pub const STATIC_SQUAT_TIME_TO_V08: [(&str, f64); 3] = [("none", 66.95), ("constant", 73.6), ("mfac", 76.15)];

/// Fig. 10a: first-cycle mean power, constant 15 % over MFAC, periodic squat ("more than four
/// times"): a lower bound.
pub const PERIODIC_SQUAT_FIRST_CYCLE_POWER_RATIO: f64 = 4.0;

/// Fig. 10b: the same for stair stepping ("more than three times"): a lower bound.
pub const STAIRS_FIRST_CYCLE_POWER_RATIO: f64 = 3.0;

/// Fig. 9: MFAC's peak tension in the 8th cycle over the 1st ("nearly three times"), both
/// periodic motions.
pub const MFAC_PEAK_TENSION_RATIO: f64 = 3.0;

/// The number of motion cycles of the periodic experiments.
pub const CYCLES: usize = 8;

/// A difference past which the report must explain the gap, as a fraction of the paper's value.
pub const EXPLAIN_ABOVE: f64 = 0.25;

/// Why the simulation differs from the paper where it does by more than [`EXPLAIN_ABOVE`]: what
/// was found when each gap was looked into. The report quotes the note of every measure past
/// that bound.
pub mod notes {
    /// Table I's RMSEs.
    pub const TABLE_I: &str = "the simulated EMG has one source of error a GPR on (torque, angle) cannot learn: the \
        activation's own fluctuation n(t) (`Physiology::activation_noise`, 0.03 / 0.045 / 0.025 for S1 / S2 / S3, a 1 s \
        correlation) under the 1 Hz envelope, and the RMSE sits near it, in the paper's order of the subjects (S2 highest, \
        S3 lowest). Real surface EMG also carries what the simulator does not model and the paper names for M4: skin \
        movement artefacts near the electrode, sensitivity to contraction speed beyond the force-velocity term, electrode \
        shift and crosstalk; so the simulation's RMSEs are lower and its test RMSE exceeds the training one by less. The \
        noise levels were not raised to match: there is no source for the real ones.";
    /// The static squat's time to V = 0.8.
    pub const STATIC_SQUAT_TIME: &str = "the unassisted time is set by C_F, which eq 10 (`exo calibrate-cf`) calibrates for this \
        (subject, GPR model) pair; the assisted times then follow from how far assistance lowers the GPR's activation estimate, \
        which the simulated subject's EMG-force map decides. Compare the true-V column: where V-GPR and true V agree, the gap is \
        the simulated subject's, not the estimator's. V-EMG follows the true V within about 1 %; V-GPR differs from it by \
        the GPR's error at the held squat, which its training data see only at a few squat bottoms, where the activation's \
        fluctuation n(t) has few independent samples: from -10 % to +10 % over seeds (`scripts/eq10_seeds.sh`).";
    /// The periodic squat's first-cycle power ratio.
    pub const SQUAT_POWER_RATIO: &str = "both laws' power sits on the floor the simulated drive pays to follow the knee at \
        pretension (the `none` law's row: the drum's Coulomb and viscous friction, `exo_sim::ActuatorParams::default`). Above \
        that floor the ratio passes the paper's bound (next row); the paper reports no floor for its device.";
    /// Stair stepping's first-cycle power ratio.
    pub const STAIRS_POWER_RATIO: &str = "in the first stair cycle MFAC adds almost nothing to the pretension (its peak tension \
        is the `none` law's own transient), so its power is the floor the simulated drive pays to follow the knee (the `none` \
        row: the drum's Coulomb 4 N and viscous 30 N s/m friction, `exo_sim::ActuatorParams::default`, against the cable's \
        travel as the knee flexes). Above that floor the ratio is far past the paper's bound (next row). The paper reports \
        no such floor; a drive with less friction on its cable path would show the paper's ratio. The simulated drive's \
        friction was not changed to match: there is no source for the real one.";
    /// The first-cycle power ratio above the pretension-only floor.
    pub const POWER_ABOVE_FLOOR: &str = "the floor is small against both laws here, so the ratio above it measures the laws \
        alone; see the row above.";
    /// MFAC's peak tension ratio over the cycles.
    pub const PEAK_TENSION_RATIO: &str = "MFAC's tension follows the fatigue index (eq 27's error grows with V), and in these \
        trials V levels off: with eq 8, the paper's R = 0.5 and the trial's own duty cycle (the activation integrated while \
        E >= M_th, the time below it), V has a periodic steady state (the plateau row) that the cycles approach from below \
        within a few cycles, so the tension's growth slows with it. The paper's V keeps rising over its eight cycles, which needs more \
        accumulation per cycle than the simulated subject has (a higher activation in the holds, or a standing activation \
        above M_th so the rests do not recover); the paper's text gives neither Fig. 9's V nor its activation levels, so \
        which cannot be told. Nothing was changed to match.";
}
