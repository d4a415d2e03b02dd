//! Closed-form inverse kinematics of the 4-DoF upper-limb exoskeleton, after eqs 1-7 and
//! Tables 2-4 of `upper-limb-extended-fuzzy.md` (Ali & Tokhi, Sec. 2.2).
//!
//! Given the wrist position `p = (x, y, z)` in frame 0 (the shoulder centre, see [`crate::dh`])
//! and the internal-external rotation `theta_2` (which the paper takes as known, restricted to
//! [-60, 60] deg), [`ArmIk`] returns `q = [theta_1, theta_2, theta_3, theta_4]` with
//! `FK(q) = p` for the table of [`DhChain::upper_limb`].
//!
//! # Derivation from the DH forward kinematics
//!
//! Our copy of the paper is damaged (its DH table and Table 3 are lost, eqs 1 and 6 name
//! lengths `L_1, L_2, L_3` it never defines), so the equations below are derived from the table
//! of [`crate::dh`] and then compared with the paper's. Multiplying out that table, with
//! `A = UA sin(theta_3) + LA sin(theta_3 + theta_4)` and
//! `B = UA cos(theta_3) + LA cos(theta_3 + theta_4)` (the wrist in the plane of the arm):
//!
//! ```text
//! (x, y) = Rz(theta_1) (B, -sin(theta_2) A),    z = cos(theta_2) A
//! ```
//!
//! | step | ours | paper |
//! |---|---|---|
//! | distance | `L = sqrt(x^2 + y^2 + z^2)` | eq 2, the shoulder-wrist distance |
//! | elbow | `cos(theta_4) = (L^2 - UA^2 - LA^2) / (2 UA LA)`, `theta_4 in [0, pi]` | eqs 3-5: `theta_4 = pi - theta_a` with the cosine law for the inner elbow angle `theta_a`, restricted to `[0, pi]` (Table 3) |
//! | flexion | `sin(theta_3 + phi) = z / (L cos(theta_2))`, `phi = atan2(LA sin(theta_4), UA + LA cos(theta_4))` | eq 1: `sin(theta_3) = (z_3 - L_1) / (L_3 cos(theta_2))` |
//! | branch | `theta_3 + phi = atan2(A, +-sqrt(L^2 - A^2))`: [`Theta3Branch`] | Table 2: the two quadrant-I/II solutions of eq 1, chosen against an input angle |
//! | abduction | `theta_1 = atan2(y, x) - atan2(-sin(theta_2) A, B)` | eqs 6-7: `x_1 = L_2 cos(theta_1)`, sign from Table 4 |
//!
//! Differences, and how we read them:
//!
//! - **Eq 1** is exactly the `z_0` coordinate of the elbow `O_3`: `z_3 = d_1 + UA cos(theta_2)
//!   sin(theta_3)`, so `L_1 = d_1` (an offset of the shoulder along `z_0`, zero here: targets are
//!   relative to the shoulder centre) and `L_3 = UA`. For a wrist target the same relation holds
//!   with the shoulder-wrist distance `L` for `L_3` and `theta_3 + phi` for `theta_3`, `phi` being
//!   the angle the forearm's bend puts between the upper arm and the shoulder-wrist line; with
//!   `LA = 0` it is the paper's eq 1.
//! - **Table 2** picks one of the two solutions of eq 1 by comparing with an "input" angle; its
//!   printed rules are garbled. We offer both solutions ([`ArmIk::solutions`]), an explicit
//!   choice ([`Theta3Branch`]) and the one closest to a reference `theta_3`, such as the last
//!   control tick's ([`ArmIk::solve_nearest`]), which is what the table is for.
//! - **Eq 6** (`x_1 = L_2 cos(theta_1)`) is our relation for `theta_2 = 0`, with `L_2 = B` the
//!   wrist's (signed) distance from the abduction axis; eq 7's `acos` with Table 4's sign rule
//!   (keep `theta_1` if the input, here `y`, is not negative, else negate it) is `atan2(y, x)`.
//!   For `theta_2 != 0` the arm plane is turned about the humerus, which adds
//!   `-atan2(-sin(theta_2) A, B)`.
//! - The paper restricts `theta_1` and `theta_3` to `[0, pi]` but its own tables return negative
//!   values; we return both in `[-pi, pi]` and leave joint limits other than `theta_2`'s to the
//!   caller.
//! - Angles come from `atan2` of the exact vectors rather than from `asin` / `acos` and quadrant
//!   rules, which keeps them accurate near `|M| = 1` and needs no case analysis.
//!
//! # Unreachable and singular targets
//!
//! Every case that would make the formulas divide by zero or take the root of a negative number
//! is an [`ArmIkError`] that names it: `theta_2` outside its range or with `cos(theta_2) = 0`,
//! `L` outside `[|UA - LA|, UA + LA]`, `|z| > L |cos(theta_2)|` (eq 1's `|M| > 1`), the wrist at
//! the shoulder centre (`theta_3` undetermined) or on the abduction axis (`theta_1` undetermined).
//! Targets within [`REACH_TOLERANCE`] of the reachable set are clamped onto it, so that the FK of
//! a fully stretched or fully folded arm solves. Nothing here allocates or panics.

use std::f64::consts::{FRAC_PI_3, PI};

use nalgebra::Point3;

use crate::dh::{DhChain, DhError, sin_cos};

/// The range of `theta_2` the paper assumes, `[-60, 60]` deg, in rad.
pub const THETA2_LIMITS_PAPER: (f64, f64) = (-FRAC_PI_3, FRAC_PI_3);

/// Relative tolerance of the reachability tests, as a fraction of the reach `UA + LA`: targets
/// this close to the reachable set are clamped onto it (rounding in a stretched arm's FK).
pub const REACH_TOLERANCE: f64 = 1e-9;

/// `|cos(theta_2)|` below which `theta_2` counts as singular (eq 1 divides by it).
pub const COS_THETA2_MIN: f64 = 1e-9;

/// Why a target has no solution, or has infinitely many.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ArmIkError {
    /// Bad segment lengths.
    #[error(transparent)]
    Chain(#[from] DhError),
    /// `theta_2` limits that are not finite, reversed or outside `[-pi, pi]`.
    #[error("theta_2 limits [{lower}, {upper}] rad must be finite, ordered and within [-pi, pi]")]
    Theta2Limits {
        /// Lower limit, rad.
        lower: f64,
        /// Upper limit, rad.
        upper: f64,
    },
    /// A NaN or infinite input.
    #[error("{what}[{index}] is not finite ({value})")]
    NonFinite {
        /// `target`, `theta2` or `theta3_reference`.
        what: &'static str,
        /// Index of the bad element (0 for a scalar).
        index: usize,
        /// The value.
        value: f64,
    },
    /// `theta_2` outside its range (`[-60, 60]` deg in the paper).
    #[error("theta_2 = {theta2} rad is outside its range [{lower}, {upper}] rad")]
    Theta2OutOfRange {
        /// The given `theta_2`, rad.
        theta2: f64,
        /// Lower limit, rad.
        lower: f64,
        /// Upper limit, rad.
        upper: f64,
    },
    /// `cos(theta_2) = 0`: the plane of the arm contains the abduction axis `z_0`, so eq 1
    /// divides by zero and `z` no longer determines `theta_3`.
    #[error("theta_2 = {theta2} rad is singular: cos(theta_2) = 0, eq 1 does not determine theta_3")]
    Theta2Singular {
        /// The given `theta_2`, rad.
        theta2: f64,
    },
    /// The shoulder-wrist distance `L` (eq 2) is outside `[|UA - LA|, UA + LA]`: no elbow angle
    /// satisfies the cosine law (eqs 3-4).
    #[error("the target is {distance} m from the shoulder, outside the arm's reach [{min}, {max}] m")]
    OutOfReach {
        /// `L`, m.
        distance: f64,
        /// `|UA - LA|`, m.
        min: f64,
        /// `UA + LA`, m.
        max: f64,
    },
    /// The target is the shoulder centre (possible when `UA = LA`): the folded arm points
    /// anywhere, `theta_1` and `theta_3` are undetermined.
    #[error("the target is at the shoulder centre ({distance} m from it): theta_1 and theta_3 are undetermined")]
    AtShoulder {
        /// `L`, m.
        distance: f64,
    },
    /// With this `theta_2` the arm's plane does not reach the target's `z`: `|z| > L cos(theta_2)`,
    /// eq 1's `|M| > 1`. Another `theta_2` may reach it.
    #[error("with theta_2 = {theta2} rad the arm reaches |z| <= {max} m at this distance; the target has z = {z} m")]
    Theta2Unreachable {
        /// The given `theta_2`, rad.
        theta2: f64,
        /// The target's `z`, m.
        z: f64,
        /// `L |cos(theta_2)|`, m.
        max: f64,
    },
    /// The target is on the abduction axis `z_0`: every `theta_1` reaches it.
    #[error("the target is on the abduction axis z_0 ({radius} m from it): theta_1 is undetermined")]
    OnAbductionAxis {
        /// Distance of the target from `z_0`, m.
        radius: f64,
    },
}

/// Which of eq 1's two solutions for `theta_3` (Table 2): the wrist on the distal side of the
/// shoulder in the plane of the arm, or on the proximal side.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Theta3Branch {
    /// `cos(theta_3 + phi) >= 0`: the shoulder-wrist line within 90 deg of the hanging arm
    /// (`|theta_3 + phi| <= pi/2`).
    Lowered,
    /// `cos(theta_3 + phi) <= 0`: the arm raised past the horizontal of its plane.
    Raised,
}

/// The wrist in the plane of the arm, shared by both branches.
struct ArmPlane {
    theta4: f64,
    /// `(UA + LA cos(theta_4), LA sin(theta_4))`: the shoulder-wrist line in frame 3's `x, y`.
    bend: (f64, f64),
    /// `A` and `|B|` of the module doc.
    a: f64,
    b_abs: f64,
    sin2: f64,
    x: f64,
    y: f64,
}

/// Closed-form IK of the upper-limb exoskeleton (eqs 1-7), for given segment lengths.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmIk {
    chain: DhChain<4>,
    upper_arm: f64,
    lower_arm: f64,
    theta2_limits: (f64, f64),
}

impl ArmIk {
    /// IK for an upper arm and a forearm of these lengths (m, validated as by
    /// [`DhChain::upper_limb`]), with the paper's `theta_2` range [`THETA2_LIMITS_PAPER`].
    pub fn new(upper_arm: f64, lower_arm: f64) -> Result<Self, ArmIkError> {
        let chain = DhChain::upper_limb(upper_arm, lower_arm)?;
        Ok(Self { chain, upper_arm, lower_arm, theta2_limits: THETA2_LIMITS_PAPER })
    }

    /// The same IK with another `theta_2` range, rad (finite, `lower <= upper`, within
    /// `[-pi, pi]`), for a device with other stops than the paper's.
    pub fn with_theta2_limits(self, lower: f64, upper: f64) -> Result<Self, ArmIkError> {
        // Written so that NaN fails too.
        if !(lower >= -PI && lower <= upper && upper <= PI) {
            return Err(ArmIkError::Theta2Limits { lower, upper });
        }
        Ok(Self { theta2_limits: (lower, upper), ..self })
    }

    /// The DH chain whose forward kinematics this inverts.
    pub fn chain(&self) -> &DhChain<4> {
        &self.chain
    }

    /// Upper-arm length `UA`, m.
    pub fn upper_arm(&self) -> f64 {
        self.upper_arm
    }

    /// Forearm length `LA`, m.
    pub fn lower_arm(&self) -> f64 {
        self.lower_arm
    }

    /// The accepted range of `theta_2`, rad.
    pub fn theta2_limits(&self) -> (f64, f64) {
        self.theta2_limits
    }

    /// `q = [theta_1, theta_2, theta_3, theta_4]` (rad) that puts the wrist at `target` (m, in
    /// frame 0) with the given `theta_2`, on the given branch of eq 1.
    pub fn solve(&self, target: &Point3<f64>, theta2: f64, branch: Theta3Branch) -> Result<[f64; 4], ArmIkError> {
        let plane = self.plane(target, theta2)?;
        let b = match branch {
            Theta3Branch::Lowered => plane.b_abs,
            Theta3Branch::Raised => -plane.b_abs,
        };
        Ok(angles(&plane, theta2, b))
    }

    /// Both solutions, `[Lowered, Raised]` (equal when the wrist is on the horizontal of the
    /// arm's plane, `cos(theta_3 + phi) = 0`).
    pub fn solutions(&self, target: &Point3<f64>, theta2: f64) -> Result<[[f64; 4]; 2], ArmIkError> {
        let plane = self.plane(target, theta2)?;
        Ok([angles(&plane, theta2, plane.b_abs), angles(&plane, theta2, -plane.b_abs)])
    }

    /// The solution whose `theta_3` is closest (on the circle) to `theta3_reference`, e.g. the
    /// last tick's: the role of Table 2's "input".
    pub fn solve_nearest(
        &self,
        target: &Point3<f64>,
        theta2: f64,
        theta3_reference: f64,
    ) -> Result<[f64; 4], ArmIkError> {
        if !theta3_reference.is_finite() {
            return Err(ArmIkError::NonFinite { what: "theta3_reference", index: 0, value: theta3_reference });
        }
        let plane = self.plane(target, theta2)?;
        // The two theta_3 are the angles of (w0 B + w1 A, w0 A - w1 B) for B = +-|B|, vectors of
        // equal length, so the nearer one has the larger dot product with the reference's unit
        // vector; the difference of the two is 2 |B| (w0 cos(ref) - w1 sin(ref)). This avoids
        // computing and wrapping both angles.
        let (sin_ref, cos_ref) = sin_cos(theta3_reference);
        let (w0, w1) = plane.bend;
        let b = if w0 * cos_ref - w1 * sin_ref >= 0.0 { plane.b_abs } else { -plane.b_abs };
        Ok(angles(&plane, theta2, b))
    }

    /// Eqs 2-5 and the branch-free part of eq 1, with every check.
    fn plane(&self, target: &Point3<f64>, theta2: f64) -> Result<ArmPlane, ArmIkError> {
        if let Some(index) = target.coords.iter().position(|v| !v.is_finite()) {
            return Err(ArmIkError::NonFinite { what: "target", index, value: target[index] });
        }
        if !theta2.is_finite() {
            return Err(ArmIkError::NonFinite { what: "theta2", index: 0, value: theta2 });
        }
        let (lower, upper) = self.theta2_limits;
        if !(lower..=upper).contains(&theta2) {
            return Err(ArmIkError::Theta2OutOfRange { theta2, lower, upper });
        }
        let (sin2, cos2) = sin_cos(theta2);
        if cos2.abs() < COS_THETA2_MIN {
            return Err(ArmIkError::Theta2Singular { theta2 });
        }
        let (ua, la) = (self.upper_arm, self.lower_arm);
        let (min, max) = ((ua - la).abs(), ua + la);
        let tol = REACH_TOLERANCE * max;
        // Eq 2, with the shoulder centre at the origin.
        let distance = target.coords.norm();
        if distance > max + tol || distance < min - tol {
            return Err(ArmIkError::OutOfReach { distance, min, max });
        }
        if distance <= tol {
            return Err(ArmIkError::AtShoulder { distance });
        }
        // Eqs 3-5: theta_4 = pi - theta_a, so cos(theta_4) = -cos(theta_a); clamped onto the
        // reachable set within the tolerance.
        let cos4 = ((distance * distance - ua * ua - la * la) / (2.0 * ua * la)).clamp(-1.0, 1.0);
        let theta4 = cos4.acos();
        let sin4 = ((1.0 - cos4) * (1.0 + cos4)).sqrt();
        // Eq 1: z = cos(theta_2) A.
        let z = target.z;
        let a = z / cos2;
        if a.abs() > distance + tol {
            return Err(ArmIkError::Theta2Unreachable { theta2, z, max: distance * cos2.abs() });
        }
        let a = a.clamp(-distance, distance);
        let b_abs = ((distance - a) * (distance + a)).sqrt();
        let radius_sq = target.x * target.x + target.y * target.y;
        if radius_sq <= tol * tol {
            return Err(ArmIkError::OnAbductionAxis { radius: radius_sq.sqrt() });
        }
        Ok(ArmPlane { theta4, bend: (ua + la * cos4, la * sin4), a, b_abs, sin2, x: target.x, y: target.y })
    }
}

/// `theta_3` and `theta_1` for one sign of `B` (one branch of Table 2).
fn angles(p: &ArmPlane, theta2: f64, b: f64) -> [f64; 4] {
    // theta_3 = atan2(A, B) - phi, as one atan2 of the rotation from `bend` to (B, A).
    let (w0, w1) = p.bend;
    let theta3 = (w0 * p.a - w1 * b).atan2(w0 * b + w1 * p.a);
    // theta_1 = atan2(y, x) - atan2(-sin(theta_2) A, B): the rotation about z_0 from the wrist
    // at theta_1 = 0 to the target.
    let (u0, u1) = (b, -p.sin2 * p.a);
    let theta1 = (u0 * p.y - u1 * p.x).atan2(u0 * p.x + u1 * p.y);
    [theta1, theta2, theta3, p.theta4]
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    #[test]
    fn a_right_angle_elbow_in_front_solves_by_hand() {
        // Upper arm forward (theta_3 = 90 deg), forearm bent 90 deg upwards: the wrist is at
        // UA along z_0 and LA along -x_0.
        let ik = ArmIk::new(0.3, 0.25).unwrap();
        let target = Point3::new(-0.25, 0.0, 0.3);
        let q = ik.solve(&target, 0.0, Theta3Branch::Raised).unwrap();
        let want = [0.0, 0.0, PI / 2.0, PI / 2.0];
        for (g, w) in q.iter().zip(want) {
            assert!((g - w).abs() < 1e-12, "{q:?}");
        }
        let p = ik.chain().end_frame(&q).unwrap().translation.vector;
        assert!((p - target.coords).amax() < 1e-12);
    }

    #[test]
    fn the_nearest_branch_is_nearest_on_the_circle() {
        let ik = ArmIk::new(0.3, 0.25).unwrap();
        let q = [0.5, 0.2, 2.9, 0.4];
        let target = Point3::from(ik.chain().end_frame(&q).unwrap().translation.vector);
        let [lowered, raised] = ik.solutions(&target, 0.2).unwrap();
        assert!((raised[2] - 2.9).abs() < 1e-12, "{raised:?}");
        assert!(lowered[2] < 0.0, "{lowered:?}");
        // References on either side of the seam at pi, and whole turns away, pick by angle.
        for reference in [2.9, -3.1, 2.9 - 4.0 * PI, 2.9 + 2.0 * PI] {
            assert_eq!(ik.solve_nearest(&target, 0.2, reference).unwrap(), raised, "{reference}");
        }
        for reference in [lowered[2], lowered[2] + 2.0 * PI, lowered[2] - 0.3] {
            assert_eq!(ik.solve_nearest(&target, 0.2, reference).unwrap(), lowered, "{reference}");
        }
    }
}
