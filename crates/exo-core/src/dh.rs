//! Denavit-Hartenberg chains, after Sec. 2.2 of `upper-limb-extended-fuzzy.md` (Ali & Tokhi,
//! "Control design of a de-weighting upper-limb exoskeleton: extended-based fuzzy").
//!
//! # Convention
//!
//! The paper uses the **standard** (distal, Spong/Paul) DH convention, not Craig's modified one:
//! it defines `theta_i` as the angle from `X_{i-1}` to `X_i` about `Z_{i-1}`, `d_i` along
//! `Z_{i-1}`, `a_i` along `X_i` and `alpha_i` as the angle from `Z_{i-1}` to `Z_i` about `X_i`,
//! and joint `i` moves about `Z_{i-1}` (the base frame `O_0` carries the first joint). The paper
//! lists the parameters as "theta_i, alpha_i, alpha_i, d_i"; the second `alpha` is `a_i`. So one
//! row of the table is the transform from frame `i-1` to frame `i`,
//!
//! ```text
//! T_{i-1}^i(q_i) = Rz(q_i + theta_offset_i) * Tz(d_i) * Tx(a_i) * Rx(alpha_i)
//! ```
//!
//! and [`DhChain::forward`] writes `T_0^i = T_0^1 ... T_{i-1}^i` for every `i`: frame `i` sits at
//! the distal end of link `i`, frame `N` is the end point (`O_4` of the paper). All joints are
//! revolute (the paper's arm has no prismatic joint).
//!
//! # The exoskeleton's table
//!
//! The paper's DH table itself (its Fig. 3b) did not survive in our copy; [`DhChain::upper_limb`]
//! is the table we derived from the frame rules of Sec. 2.2 and the joint order of Fig. 3a
//! (abduction-adduction `theta_1` about `Z_0`, internal-external rotation `theta_2`,
//! flexion-extension `theta_3`, elbow `theta_4`), checked against eqs 1 and 6 (see
//! [`crate::arm_ik`]). `UA` and `LA` are the upper-arm and forearm lengths:
//!
//! | i | joint | theta_offset | d | a | alpha |
//! |---|---|---|---|---|---|
//! | 1 | shoulder abduction-adduction | +pi/2 | 0 | 0 | +pi/2 |
//! | 2 | shoulder internal-external rotation | +pi/2 | 0 | 0 | -pi/2 |
//! | 3 | shoulder flexion-extension | -pi/2 | 0 | `UA` | 0 |
//! | 4 | elbow flexion-extension | 0 | 0 | `LA` | 0 |
//!
//! Frame 0 is at the shoulder centre, where the three shoulder axes meet: `z_0` is the
//! abduction-adduction axis, pointing anterior; `x_0` points distally along the hanging arm;
//! `y_0 = z_0 x x_0` (medial for a right arm). The offsets make `q = 0` the arm hanging straight
//! down, with the rotation axis `z_1` along the humerus, the flexion axis `z_2` and the elbow
//! axis `z_3` lateral (for a right arm). Positive `theta_1` swings the arm towards `y_0`, positive
//! `theta_3` is flexion (the arm swings anterior), positive `theta_4` is elbow flexion from the
//! straight arm, and positive `theta_2` turns the plane of flexion from anterior towards `-y_0`.
//! The paper's `L_1` (an offset of the shoulder centre along `z_0`) is `d_1 = 0` here: targets are
//! given relative to the shoulder centre.
//!
//! Everything is on the stack: a [`DhChain`] is `[DhJoint; N]` plus a cached half-angle of each
//! `alpha`, and forward kinematics neither allocates nor panics; bad inputs are [`DhError`]s. The
//! rotations are built as quaternions from the half-angles, one sine and cosine per joint, from
//! an inlined polynomial `sin_cos` (also used by [`crate::arm_ik`]) that takes half the time of
//! the system's.

use std::f64::consts::FRAC_PI_2;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

/// Largest `|d|` or `|a|` a [`DhChain`] accepts, m. Far beyond any wearable robot; it keeps the
/// products of forward kinematics finite.
pub const MAX_DH_LENGTH: f64 = 1.0e3;

/// Largest segment length [`DhChain::upper_limb`] accepts, m. No human arm segment comes near
/// it, so a length given in centimetres or millimetres is refused instead of used.
pub const MAX_SEGMENT_LENGTH: f64 = 2.0;

/// A bad DH table or a bad input to forward kinematics.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DhError {
    /// A DH parameter that is NaN or infinite.
    #[error("DH joint {joint}: {field} is not finite ({value})")]
    NonFiniteParameter {
        /// Joint number, from 1 as in the paper's table.
        joint: usize,
        /// `theta_offset`, `d`, `a` or `alpha`.
        field: &'static str,
        /// The value.
        value: f64,
    },
    /// A `d` or `a` larger in magnitude than [`MAX_DH_LENGTH`].
    #[error("DH joint {joint}: |{field}| = {value} m is more than the limit of {limit} m")]
    LengthTooLarge {
        /// Joint number, from 1.
        joint: usize,
        /// `d` or `a`.
        field: &'static str,
        /// The value, m.
        value: f64,
        /// [`MAX_DH_LENGTH`].
        limit: f64,
    },
    /// A segment length that is not finite, not positive or above [`MAX_SEGMENT_LENGTH`].
    #[error("{segment} length is {value} m; it must be positive and at most {limit} m")]
    SegmentLength {
        /// `upper_arm` or `lower_arm`.
        segment: &'static str,
        /// The value, m.
        value: f64,
        /// [`MAX_SEGMENT_LENGTH`].
        limit: f64,
    },
    /// A slice of the wrong length.
    #[error("{what} has length {got}, the chain has {expected} joints")]
    Dimension {
        /// `q` or `frames`.
        what: &'static str,
        /// Its length.
        got: usize,
        /// The number of joints.
        expected: usize,
    },
    /// A NaN or infinite joint angle.
    #[error("{what}[{index}] is not finite ({value})")]
    NonFinite {
        /// `q`.
        what: &'static str,
        /// Index of the bad element.
        index: usize,
        /// The value.
        value: f64,
    },
}

/// One row of a standard DH table: the fixed part of `Rz(q + theta_offset) Tz(d) Tx(a) Rx(alpha)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DhJoint {
    /// Added to the joint angle: `theta_i = q_i + theta_offset`, rad.
    pub theta_offset: f64,
    /// Offset along `Z_{i-1}`, m.
    pub d: f64,
    /// Length along `X_i`, m.
    pub a: f64,
    /// Twist from `Z_{i-1}` to `Z_i` about `X_i`, rad.
    pub alpha: f64,
}

impl DhJoint {
    /// A row `theta_offset, d, a, alpha` (rad, m, m, rad).
    pub const fn new(theta_offset: f64, d: f64, a: f64, alpha: f64) -> Self {
        Self { theta_offset, d, a, alpha }
    }

    /// `T_{i-1}^i(q) = Rz(q + theta_offset) Tz(d) Tx(a) Rx(alpha)`. [`DhChain`] caches the
    /// `alpha` half-angle; this one computes it.
    pub fn transform(&self, q: f64) -> Isometry3<f64> {
        compose(self, (0.5 * self.alpha).sin_cos(), q)
    }

    fn validate(&self, joint: usize) -> Result<(), DhError> {
        let fields = [("theta_offset", self.theta_offset), ("d", self.d), ("a", self.a), ("alpha", self.alpha)];
        for (field, value) in fields {
            if !value.is_finite() {
                return Err(DhError::NonFiniteParameter { joint, field, value });
            }
        }
        for (field, value) in [("d", self.d), ("a", self.a)] {
            if value.abs() > MAX_DH_LENGTH {
                return Err(DhError::LengthTooLarge { joint, field, value, limit: MAX_DH_LENGTH });
            }
        }
        Ok(())
    }
}

/// `Rz(q + offset) Tz(d) Tx(a) Rx(alpha)` from `(sin, cos)` of `alpha / 2`.
#[inline]
fn compose(joint: &DhJoint, (sx, cx): (f64, f64), q: f64) -> Isometry3<f64> {
    compose_half(joint, (sx, cx), sin_cos(0.5 * (q + joint.theta_offset)))
}

/// [`compose`] from `(sin, cos)` of `(q + offset) / 2` too.
#[inline]
fn compose_half(joint: &DhJoint, (sx, cx): (f64, f64), (sz, cz): (f64, f64)) -> Isometry3<f64> {
    // Hamilton product of qz = (cz, 0, 0, sz) and qx = (cx, sx, 0, 0); unit by construction.
    let rotation = UnitQuaternion::new_unchecked(Quaternion::new(cz * cx, cz * sx, sz * sx, sz * cx));
    let (s, c) = (2.0 * sz * cz, (cz - sz) * (cz + sz));
    Isometry3::from_parts(Translation3::new(joint.a * c, joint.a * s, joint.d), rotation)
}

/// A serial chain of `N` revolute joints given by a standard DH table, validated once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DhChain<const N: usize> {
    joints: [DhJoint; N],
    /// `(sin, cos)` of `alpha_i / 2`, so forward kinematics evaluates one `sin_cos` per joint.
    half_alpha: [(f64, f64); N],
}

impl<const N: usize> DhChain<N> {
    /// A chain from its table, row `i` for joint `i + 1`. Every parameter must be finite and
    /// `|d|, |a| <= MAX_DH_LENGTH`.
    pub fn new(joints: [DhJoint; N]) -> Result<Self, DhError> {
        let mut half_alpha = [(0.0, 1.0); N];
        for (i, (joint, half)) in joints.iter().zip(half_alpha.iter_mut()).enumerate() {
            joint.validate(i + 1)?;
            *half = (0.5 * joint.alpha).sin_cos();
        }
        Ok(Self { joints, half_alpha })
    }

    /// The DH table, row `i` for joint `i + 1`.
    pub fn joints(&self) -> &[DhJoint; N] {
        &self.joints
    }

    /// Number of joints.
    pub const fn dof(&self) -> usize {
        N
    }

    /// Forward kinematics of every frame: `frames[i] = T_0^{i+1}(q)`, the placement of frame
    /// `i + 1` in the base frame, for joint angles `q` (rad). Allocation-free; `q` and `frames`
    /// must have `N` elements and `q` must be finite.
    pub fn forward(&self, q: &[f64], frames: &mut [Isometry3<f64>]) -> Result<(), DhError> {
        check_q(q, N)?;
        if frames.len() != N {
            return Err(DhError::Dimension { what: "frames", got: frames.len(), expected: N });
        }
        let half_theta = self.half_theta(q);
        let mut pose = Isometry3::identity();
        for (((joint, half), theta), frame) in self.joints.iter().zip(&self.half_alpha).zip(&half_theta).zip(frames) {
            pose *= compose_half(joint, *half, *theta);
            *frame = pose;
        }
        Ok(())
    }

    /// [`DhChain::forward`] into a new array.
    pub fn forward_array(&self, q: &[f64; N]) -> Result<[Isometry3<f64>; N], DhError> {
        let mut frames = [Isometry3::identity(); N];
        self.forward(q, &mut frames)?;
        Ok(frames)
    }

    /// Placement of the end frame `T_0^N(q)` in the base frame.
    pub fn end_frame(&self, q: &[f64]) -> Result<Isometry3<f64>, DhError> {
        check_q(q, N)?;
        let half_theta = self.half_theta(q);
        let mut pose = Isometry3::identity();
        for ((joint, half), theta) in self.joints.iter().zip(&self.half_alpha).zip(&half_theta) {
            pose *= compose_half(joint, *half, *theta);
        }
        Ok(pose)
    }

    /// `(sin, cos)` of every `(q_i + theta_offset_i) / 2`, in a pass of its own: the evaluations
    /// are independent, so the CPU overlaps them.
    #[inline]
    fn half_theta(&self, q: &[f64]) -> [(f64, f64); N] {
        let mut half = [(0.0, 1.0); N];
        for ((h, joint), &qi) in half.iter_mut().zip(&self.joints).zip(q) {
            *h = sin_cos(0.5 * (qi + joint.theta_offset));
        }
        half
    }
}

/// `(sin x, cos x)`, within 2.3e-16 of std's `sin_cos` for `|x| <= 1e5` (std's own beyond that
/// and for NaN and infinities): a Cody-Waite reduction by `pi/2`, then Taylor series of degree 17
/// and 18 on `[-pi/4, pi/4]`, whose truncation error is below 1e-19. Inlined, it takes half the
/// time of the system's `sincos` on the half-angles FK needs (most lie beyond that routine's fast
/// range of about 0.86 rad), and the four of a chain overlap.
#[inline]
pub(crate) fn sin_cos(x: f64) -> (f64, f64) {
    const LIMIT: f64 = 1.0e5;
    const FRAC_2_PI: f64 = std::f64::consts::FRAC_2_PI;
    // pi/2 = PIO2_HI + PIO2_LO + 3.5e-27. PIO2_HI has 33 significant bits, so for |x| <= 1e5
    // both n * PIO2_HI and x - n * PIO2_HI are exact; only the tail's product rounds.
    const PIO2_HI: f64 = 1.570_796_326_734_125_6;
    const PIO2_LO: f64 = 6.077_100_506_506_192e-11;
    // Adding and subtracting 1.5 * 2^52 rounds to the nearest integer without a libm call.
    const ROUND: f64 = 6_755_399_441_055_744.0;
    // 1/n! for odd n from 3 (sin) and even n from 4 (cos), highest last, alternating signs.
    const SIN: [f64; 8] = [
        -1.0 / 6.0,
        1.0 / 120.0,
        -1.0 / 5_040.0,
        1.0 / 362_880.0,
        -1.0 / 39_916_800.0,
        1.0 / 6_227_020_800.0,
        -1.0 / 1_307_674_368_000.0,
        1.0 / 355_687_428_096_000.0,
    ];
    const COS: [f64; 8] = [
        1.0 / 24.0,
        -1.0 / 720.0,
        1.0 / 40_320.0,
        -1.0 / 3_628_800.0,
        1.0 / 479_001_600.0,
        -1.0 / 87_178_291_200.0,
        1.0 / 20_922_789_888_000.0,
        -1.0 / 6_402_373_705_728_000.0,
    ];
    if !x.is_finite() || x.abs() > LIMIT {
        return x.sin_cos();
    }
    let n = (x * FRAC_2_PI + ROUND) - ROUND;
    let r = (x - n * PIO2_HI) - n * PIO2_LO;
    let z = r * r;
    let s = r + r * z * SIN.iter().rev().fold(0.0, |acc, k| acc * z + k);
    let c = 1.0 - 0.5 * z + z * z * COS.iter().rev().fold(0.0, |acc, k| acc * z + k);
    // |n| <= 1e5 * 2/pi, so the cast is exact.
    match (n as i64) & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

fn check_q(q: &[f64], n: usize) -> Result<(), DhError> {
    if q.len() != n {
        return Err(DhError::Dimension { what: "q", got: q.len(), expected: n });
    }
    match q.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(DhError::NonFinite { what: "q", index, value: q[index] }),
        None => Ok(()),
    }
}

/// The table of the 4-DoF upper-limb exoskeleton (see the module doc) for an upper arm and a
/// forearm of the given lengths, m. Not validated; [`DhChain::upper_limb`] is.
pub const fn upper_limb_table(upper_arm: f64, lower_arm: f64) -> [DhJoint; 4] {
    [
        DhJoint::new(FRAC_PI_2, 0.0, 0.0, FRAC_PI_2),
        DhJoint::new(FRAC_PI_2, 0.0, 0.0, -FRAC_PI_2),
        DhJoint::new(-FRAC_PI_2, 0.0, upper_arm, 0.0),
        DhJoint::new(0.0, 0.0, lower_arm, 0.0),
    ]
}

impl DhChain<4> {
    /// The exoskeleton arm of Ali & Tokhi (Sec. 2.2, Fig. 3): joints `theta_1` (shoulder
    /// abduction-adduction), `theta_2` (internal-external rotation), `theta_3` (flexion-extension),
    /// `theta_4` (elbow), with the [`upper_limb_table`]; frame 4 is the wrist. The lengths (m,
    /// e.g. from de Leva's segment tables) must be positive and at most [`MAX_SEGMENT_LENGTH`].
    pub fn upper_limb(upper_arm: f64, lower_arm: f64) -> Result<Self, DhError> {
        for (segment, value) in [("upper_arm", upper_arm), ("lower_arm", lower_arm)] {
            // Written so that NaN fails too.
            if !(value > 0.0 && value <= MAX_SEGMENT_LENGTH) {
                return Err(DhError::SegmentLength { segment, value, limit: MAX_SEGMENT_LENGTH });
            }
        }
        Self::new(upper_limb_table(upper_arm, lower_arm))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use nalgebra::{Rotation3, Vector3};

    #[test]
    fn one_row_is_rz_tz_tx_rx() {
        let joint = DhJoint::new(0.3, 0.1, 0.25, -0.7);
        let q = 1.1;
        let want = Isometry3::rotation(Vector3::z() * (q + 0.3))
            * Isometry3::translation(0.0, 0.0, 0.1)
            * Isometry3::translation(0.25, 0.0, 0.0)
            * Isometry3::rotation(Vector3::x() * -0.7);
        let got = joint.transform(q);
        assert!((got.to_homogeneous() - want.to_homogeneous()).amax() < 1e-15, "{got} vs {want}");
        let chain = DhChain::new([joint]).unwrap();
        assert_eq!(chain.end_frame(&[q]).unwrap().to_homogeneous(), got.to_homogeneous());
    }

    #[test]
    fn sin_cos_matches_std_to_an_ulp() {
        // xorshift: reproducible without a dependency.
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1_u64 << 53) as f64
        };
        let mut worst = 0.0_f64;
        for i in 0..300_000 {
            let u = next();
            let x = match i % 4 {
                0 => (u - 0.5) * 8.0,
                1 => (u - 0.5) * 2.0e5,
                // Close to multiples of pi/4, where the quadrant changes and the reduction cancels.
                2 => (i % 64) as f64 * std::f64::consts::FRAC_PI_4 + (u - 0.5) * 1e-6,
                _ => (u - 0.5) * 1e-300,
            };
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            worst = worst.max((s - s0).abs()).max((c - c0).abs());
        }
        assert!(worst <= 2.3e-16, "worst |sin_cos - std| = {worst:e}");
        for x in [0.0, -0.0, 1e5, -1e5, 1e5 + 1.0, 1e300, f64::MIN_POSITIVE] {
            let ((s, c), (s0, c0)) = (sin_cos(x), x.sin_cos());
            assert!((s - s0).abs() <= 2.3e-16 && (c - c0).abs() <= 2.3e-16, "{x}");
        }
        for x in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let (s, c) = sin_cos(x);
            assert!(s.is_nan() && c.is_nan(), "{x}");
        }
    }

    #[test]
    fn upper_limb_hangs_along_x0_at_zero() {
        let chain = DhChain::upper_limb(0.3, 0.25).unwrap();
        let frames = chain.forward_array(&[0.0; 4]).unwrap();
        let wrist = frames[3].translation.vector;
        assert!((wrist - Vector3::new(0.55, 0.0, 0.0)).amax() < 1e-15, "{wrist}");
        // Rotation axis along the humerus, flexion and elbow axes along -y0 (lateral, right arm).
        let z = |k: usize| frames[k].rotation * Vector3::z();
        assert!((z(0) - Vector3::x()).amax() < 1e-15);
        assert!((z(1) + Vector3::y()).amax() < 1e-15);
        assert!((z(2) + Vector3::y()).amax() < 1e-15);
        // Flexion swings the arm anterior (+z0).
        let up = chain.end_frame(&[0.0, 0.0, FRAC_PI_2, 0.0]).unwrap().translation.vector;
        assert!((up - Vector3::new(0.0, 0.0, 0.55)).amax() < 1e-15, "{up}");
        let r = Rotation3::from(frames[3].rotation);
        assert!((r.matrix().determinant() - 1.0).abs() < 1e-15);
    }

    #[test]
    fn bad_tables_and_inputs_are_errors_with_names() {
        let err = DhChain::new([DhJoint::new(0.0, 0.0, 0.1, 0.0), DhJoint::new(0.0, f64::NAN, 0.0, 0.0)]).unwrap_err();
        assert_eq!(err.to_string(), "DH joint 2: d is not finite (NaN)");
        let err = DhChain::new([DhJoint::new(0.0, 0.0, -2e3, 0.0)]).unwrap_err();
        assert_eq!(err.to_string(), "DH joint 1: |a| = -2000 m is more than the limit of 1000 m");
        let err = DhChain::new([DhJoint::new(0.0, 0.0, 0.0, f64::INFINITY)]).unwrap_err();
        assert!(matches!(err, DhError::NonFiniteParameter { joint: 1, field: "alpha", .. }), "{err}");
        let err = DhChain::upper_limb(281.7, 0.27).unwrap_err();
        assert_eq!(err.to_string(), "upper_arm length is 281.7 m; it must be positive and at most 2 m");
        for bad in [0.0, -0.2, f64::NAN, f64::INFINITY] {
            let err = DhChain::upper_limb(0.28, bad).unwrap_err();
            assert!(matches!(err, DhError::SegmentLength { segment: "lower_arm", .. }), "{err}");
        }
        let chain = DhChain::upper_limb(0.28, 0.27).unwrap();
        let mut frames = [Isometry3::identity(); 4];
        let err = chain.forward(&[0.0; 3], &mut frames).unwrap_err();
        assert_eq!(err.to_string(), "q has length 3, the chain has 4 joints");
        let err = chain.forward(&[0.0; 4], &mut frames[..2]).unwrap_err();
        assert_eq!(err.to_string(), "frames has length 2, the chain has 4 joints");
        let err = chain.forward(&[0.0, 0.0, f64::NEG_INFINITY, 0.0], &mut frames).unwrap_err();
        assert_eq!(err.to_string(), "q[2] is not finite (-inf)");
        let err = chain.end_frame(&[f64::NAN, 0.0, 0.0, 0.0]).unwrap_err();
        assert!(matches!(err, DhError::NonFinite { what: "q", index: 0, value } if value.is_nan()), "{err}");
    }
}
