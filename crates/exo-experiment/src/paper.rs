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
    pub const TABLE_I: &str = "the simulated EMG has two sources of error a GPR on (torque, angle) cannot learn: the \
        activation's own slow fluctuation n(t) (signal-dependent, `Physiology::activation_fluctuation_cv`: 2.5 / 3.5 / 2 % \
        of the activation for S1 / S2 / S3 with a 1 s correlation, the quadriceps' force steadiness carried through the \
        EMG-force exponent, sources in `exo_sim::subject`) and the random amplitude of the EMG itself under the 1 Hz \
        envelope. Real surface EMG also carries what the simulator does not model and the paper names for M4: skin \
        movement artefacts near the electrode, sensitivity to contraction speed beyond the force-velocity term, electrode \
        shift and crosstalk; so the simulation's RMSEs are lower, by a factor of about 2-5, and its test RMSE exceeds the \
        training one by less. The noise was not raised to match: there is no source for the size of those artefacts.";
    /// The static squat's time to V = 0.8.
    pub const STATIC_SQUAT_TIME: &str = "the unassisted time is set by C_F, which eq 10 (`exo calibrate-cf`) \
        calibrates for this (subject, GPR model) pair; the assisted times then follow from how far assistance lowers \
        the GPR's activation estimate, which the simulated subject's EMG-force map decides. Compare the true-V column: \
        where V-GPR and true V agree, the gap is the simulated subject's, not the estimator's. V-EMG follows the true \
        V within about 1 %; V-GPR differs from it by the GPR's error at the held squat, which its training data see \
        only at a few squat bottoms, where the activation's slow fluctuation n(t) has few independent samples: from \
        -4.6 % to +4.2 % over seeds 0-4 and S1-S3 (`scripts/eq10_seeds.sh`). Under assistance the held torque falls to \
        where the GPR's training half has fewer points at that depth, and its error grows (the RMS(E - EMG) column): \
        where the estimate stops falling with the torque, MFAC raises its assistance and V-GPR reaches 0.8 sooner than \
        the true V, which can put MFAC's V-GPR time before the constant law's. The true-V column gives the order the \
        subject's muscle sees; it depends on the mean assistance over the hold (the mean p column), which MFAC, \
        starting low and rising, can keep near or below the constant law's 15 %.";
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

/// The values Ali & Tokhi (`upper-limb-extended-fuzzy.md`, Sec. 3) report, for
/// `exo experiment upper-limb`.
pub mod upper_limb {
    /// Table 12, reconstructed (see [`notes::TABLE_12_RECONSTRUCTION`]): per condition 1-3,
    /// (PID RMSE, fuzzy RMSE, PID MAE, fuzzy MAE), deg.
    pub const TABLE_12: [[f64; 4]; 3] =
        [[0.7829, 0.4911, 1.848, 1.208], [1.061, 0.5809, 2.236, 1.432], [0.6229, 0.4294, 1.80, 1.052]];

    /// Table 12's (RMSE, MAE) of one law (`pid`, else the fuzzy controller) at `condition` 1-3.
    pub fn table_12(pid: bool, condition: u8) -> (f64, f64) {
        let row = TABLE_12[usize::from(condition.clamp(1, 3)) - 1];
        if pid { (row[0], row[2]) } else { (row[1], row[3]) }
    }

    /// "The MAT values need by shoulder joint at first and second conditions is nearly to 15.4Nm", N m.
    pub const HOLD_HUMAN_UNASSISTED_NM: f64 = 15.4;
    /// Condition 3 with PID: the human's hold torque, N m.
    pub const HOLD_HUMAN_ASSISTED_PID_NM: f64 = 11.9;
    /// Condition 3 with PID: the exoskeleton's hold torque, N m.
    pub const HOLD_EXO_PID_NM: f64 = 3.55;
    /// PID's RMSE and MAE over the fuzzy controller's ("nearly 50 %" higher).
    pub const PID_OVER_FUZZY_ERROR: f64 = 1.5;
    /// The fuzzy controller's exoskeleton torque over PID's ("about 29 % higher").
    pub const FUZZY_OVER_PID_EXO_TORQUE: f64 = 1.29;

    /// Why the simulation differs where it does by more than [`super::EXPLAIN_ABOVE`].
    pub mod notes {
        /// How Table 12's damaged digits were restored.
        pub const TABLE_12_RECONSTRUCTION: &str = "the digits before the decimal point of seven cells are lost \
            ('.848', '.061', '6229', '.80', '.208', '.432', '.052'). Restored: MAE is eq 9, a maximum, so no MAE can be \
            below its trial's RMSE, and the text gives condition 3's PID MAE as 'about 1.80'; that makes the fuzzy MAEs \
            1.208, 1.432, 1.052 (0.208 etc. would lie below their RMSEs; 2.208 etc. would make PID the better law, against \
            the text's 'about 50 % higher') and PID's condition 1 MAE 1.848. PID's condition 2 RMSE is 1.061: the text has \
            condition 2 worst, so above condition 1's 0.7829, and below its own MAE 2.236. '6229' is 0.6229, between the \
            fuzzy 0.4294 and PID's condition 1.";
        /// Tracking errors.
        pub const TRACKING: &str = "tracking: the paper's errors include what it calls the signal builder's 'graphical \
            issue' (Fig. 13): a fluctuation of up to 1 deg of its desired trajectory during the movement, which the \
            simulation's minimum-jerk trajectory does not have; the amplitude and timing of Fig. 11 and the gains of \
            Tables 10-11 are not in the text, so both are exo's (`exo_sim::arm::trajectory`, `PidGains::FLEXION`, \
            `ExtendedFuzzyGains::FLEXION`, chosen once, not tuned to these tables). The orderings (rows below) are what \
            the model can reproduce; the magnitudes are set by those unknowns.";
        /// Condition 3 against condition 1.
        pub const CONDITION_3: &str = "condition 3 against 1: here the assistive block gives 30 % of the command \
            the human's 70 % no longer carries, so the joint gets the whole command and condition 3 is condition 1 again: \
            it ties with condition 1 instead of beating it. The paper's condition 3 tracks 20 % (PID) and 13 % (fuzzy) \
            better than its condition 1, which needs more than the lost share (its 77 / 23 split of the hold, next note, \
            says as much); the text does not say how its assistive torque was formed.";
        /// Holding torques.
        pub const HOLD_TORQUE: &str = "holding torque: exo follows Sec. 2.5's signal flow (the law's command added to \
            the human's and sent to the human, the sum scaled by the strength; the exoskeleton's own torque is the \
            assistive block, Table 9's share of that command), so at the still hold the shoulder gives the whole static \
            load in conditions 1-2 and 70 % of it in condition 3, the exoskeleton 30 %. The simulated load, the 'human \
            alone' row, is 19 % below the paper's 15.4 N m: its humanoid's segments (Table 1) are not in the text, exo's \
            are de Leva's for 1.75 m and 75 kg with the aluminium links of `exo_sim::arm::ExoLinks`. The paper's \
            condition 3 splits its 15.45 N m 77 / 23 rather than Table 9's 70 / 30 (which would give 10.8 N m and \
            4.6 N m); with both, condition 3's human torque is 26 % below the paper's.";
        /// The exoskeleton's torque, fuzzy against PID.
        pub const EXO_TORQUE_RATIO: &str = "the exoskeleton's torque, fuzzy against PID: at a still hold both laws' \
            commands add up to the same static load, so the assistive block's share of it is the same; the MAT also \
            takes the stop's transient at 10 s, where here the laws differ by less than 1 %. A 29 % higher torque \
            under the fuzzy law needs its command above the load for part of the hold, which the paper's Table 13 \
            would show; its values are not in the text.";
    }
}
