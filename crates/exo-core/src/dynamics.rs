//! Rigid-body dynamics of the compiled leg model on its fixed base (the thigh):
//!
//! ```text
//! M(q) a + b(q, v) = tau,      b(q, v) = C(q, v) v + G(q)
//! ```
//!
//! | function | computes | algorithm (Featherstone, *Rigid Body Dynamics Algorithms*, 2008) |
//! |---|---|---|
//! | [`LegModel::mass_matrix`] | the joint-space inertia matrix M(q) | composite-rigid-body algorithm, Sec. 6.2, Table 6.2 |
//! | [`LegModel::inverse_dynamics`] | tau = M a + b for given (q, v, a) | recursive Newton-Euler algorithm, Sec. 5.3, Table 5.1 |
//! | [`LegModel::bias_forces`] | b(q, v) = C(q, v) v + G(q) | Table 5.1 with a = 0 |
//! | [`LegModel::forward_dynamics`] | a = M^-1 (tau - b) | articulated-body algorithm, Sec. 7.3, Table 7.1 |
//! | [`LegModel::forward_dynamics_cholesky`] | the same, a second way | Table 6.2 + the sparse L^T L factorization and solves of Sec. 6.5, Tables 6.3 and 6.4 |
//!
//! Conventions:
//!
//! - q, v, a and tau are in [`LegModel::joint_names`] order, SI units (rad or m and their
//!   derivatives, N m or N).
//! - Gravity is a vector in the base (thigh) frame, m/s^2, as for
//!   [`LegModel::gravity_torque`]: it enters as the fictitious base acceleration `-g` (Sec. 5.3),
//!   so `inverse_dynamics(q, 0, 0, g)` is the generalized gravity G(q) of eq 3, the torque that
//!   holds the chain still.
//! - Spatial vectors are Plücker coordinates in Featherstone's order `[angular; linear]`: a motion
//!   is `[omega; v]` (v the velocity of the point at the frame origin), a force `[n; f]` (n the
//!   moment about the frame origin), each expressed in its body's joint frame (the frame after
//!   the joint motion, in which [`crate::model::Joint::body`] is given). They are private to this
//!   module; the `[linear; angular]` rows of the frame Jacobians in [`crate::kinematics`]
//!   (Pinocchio's order) are untouched.
//!
//! The split follows Pinocchio, like [`crate::kinematics`]: the [`LegModel`] is immutable and a
//! [`DynamicsData`] holds the workspace, allocated once by [`DynamicsData::new`] (including the
//! n x n mass matrix). Nothing here allocates after that; wrong lengths, NaN or infinite inputs,
//! results that overflow and singular inertias are [`DynamicsError`] values, never panics.

use nalgebra::{DMatrix, Matrix3, Vector3};

use crate::model::{Inertia, Joint, JointKind, LegModel};

/// A bad input to, or an impossible result of, a dynamics function.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DynamicsError {
    /// A vector of the wrong length.
    #[error("{what} has length {got}, the model needs {expected}")]
    Dimension {
        /// Which argument.
        what: &'static str,
        /// Its length.
        got: usize,
        /// The length the model needs.
        expected: usize,
    },
    /// A NaN or infinite input.
    #[error("{what}[{index}] is not finite ({value})")]
    NonFinite {
        /// Which argument.
        what: &'static str,
        /// Index of the bad element.
        index: usize,
        /// The value.
        value: f64,
    },
    /// Finite inputs gave a NaN or infinite result (velocities or torques so large that the
    /// products overflow). The output slice holds the partial result.
    #[error("{what}[{index}] overflowed to {value} from finite inputs")]
    NonFiniteResult {
        /// Which output.
        what: &'static str,
        /// Index of the bad element.
        index: usize,
        /// The value.
        value: f64,
    },
    /// The inertia that a joint moves is zero (or not positive) along its axis, so the mass
    /// matrix is singular and forward dynamics has no solution: e.g. a massless leaf body.
    /// Carries the joint's index rather than its name, so that the error path does not allocate.
    #[error("joint {joint} moves no inertia along its axis (pivot {pivot}); the mass matrix is singular")]
    Singular {
        /// Index of the joint in q.
        joint: usize,
        /// The pivot found: the articulated inertia `S^T I^A S`, or the Cholesky pivot.
        pivot: f64,
    },
    /// The data was built for another model (different number of joints).
    #[error("dynamics data was made for a model with {got} joints, this one has {expected}")]
    DataMismatch {
        /// Joints the data was built for.
        got: usize,
        /// Joints of the model.
        expected: usize,
    },
}

/// A spatial motion vector `[omega; v]` at the frame origin, in the body frame.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Motion {
    ang: Vector3<f64>,
    lin: Vector3<f64>,
}

/// A spatial force vector `[n; f]` about the frame origin, in the body frame.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Force {
    ang: Vector3<f64>,
    lin: Vector3<f64>,
}

impl Motion {
    fn zero() -> Self {
        Self { ang: Vector3::zeros(), lin: Vector3::zeros() }
    }

    fn add(&self, o: &Self) -> Self {
        Self { ang: self.ang + o.ang, lin: self.lin + o.lin }
    }

    fn scale(&self, s: f64) -> Self {
        Self { ang: self.ang * s, lin: self.lin * s }
    }

    /// `self x m` (eq 2.31's `crm`).
    fn cross_motion(&self, m: &Self) -> Self {
        Self { ang: self.ang.cross(&m.ang), lin: self.ang.cross(&m.lin) + self.lin.cross(&m.ang) }
    }

    /// `self x* f` (eq 2.32's `crf`).
    fn cross_force(&self, f: &Force) -> Force {
        Force { ang: self.ang.cross(&f.ang) + self.lin.cross(&f.lin), lin: self.ang.cross(&f.lin) }
    }

    /// The scalar product `m . f` (power).
    fn dot(&self, f: &Force) -> f64 {
        self.ang.dot(&f.ang) + self.lin.dot(&f.lin)
    }
}

impl Force {
    fn zero() -> Self {
        Self { ang: Vector3::zeros(), lin: Vector3::zeros() }
    }

    fn add(&self, o: &Self) -> Self {
        Self { ang: self.ang + o.ang, lin: self.lin + o.lin }
    }

    fn scale(&self, s: f64) -> Self {
        Self { ang: self.ang * s, lin: self.lin * s }
    }
}

/// Where a joint's body frame sits in its parent's: `x_parent = rot * x_child + pos`, i.e.
/// Featherstone's `X = rot(E) xlt(r)` with `E = rot^T` and `r = pos` (eq 2.24).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Transform {
    rot: Matrix3<f64>,
    pos: Vector3<f64>,
}

impl Transform {
    fn identity() -> Self {
        Self { rot: Matrix3::identity(), pos: Vector3::zeros() }
    }

    /// The joint's placement composed with its motion at position `qi`.
    fn of_joint(joint: &Joint, qi: f64) -> Self {
        let placement = &joint.placement;
        match joint.kind {
            JointKind::Revolute | JointKind::Continuous => {
                let r = placement.rotation * nalgebra::UnitQuaternion::from_axis_angle(&joint.axis, qi);
                Self { rot: *r.to_rotation_matrix().matrix(), pos: placement.translation.vector }
            }
            JointKind::Prismatic => {
                let rot = *placement.rotation.to_rotation_matrix().matrix();
                Self { rot, pos: placement.translation.vector + rot * (joint.axis.into_inner() * qi) }
            }
        }
    }

    /// `X m`: a parent-frame motion in the child frame.
    fn motion_to_child(&self, m: &Motion) -> Motion {
        Motion { ang: self.rot.tr_mul(&m.ang), lin: self.rot.tr_mul(&(m.lin + m.ang.cross(&self.pos))) }
    }

    /// `X^T f`: a child-frame force in the parent frame.
    fn force_to_parent(&self, f: &Force) -> Force {
        let lin = self.rot * f.lin;
        Force { ang: self.rot * f.ang + self.pos.cross(&lin), lin }
    }
}

/// The spatial inertia of a rigid body (or of several welded together) about the frame origin:
/// mass m, first moment `h = m c` and rotational inertia `I_o` about the origin (eq 2.62).
#[derive(Debug, Clone, Copy, PartialEq)]
struct RigidInertia {
    mass: f64,
    h: Vector3<f64>,
    i_o: Matrix3<f64>,
}

impl RigidInertia {
    fn of_body(body: &Inertia) -> Self {
        let (m, c) = (body.mass, body.com);
        // Parallel-axis theorem from the centre of mass to the frame origin.
        let i_o = body.inertia + (Matrix3::identity() * c.norm_squared() - c * c.transpose()) * m;
        Self { mass: m, h: c * m, i_o }
    }

    /// `I m`: the momentum of this body moving with `m` (eq 2.63).
    fn apply(&self, m: &Motion) -> Force {
        Force { ang: self.i_o * m.ang + self.h.cross(&m.lin), lin: m.lin * self.mass - self.h.cross(&m.ang) }
    }

    /// `X^T I X`: this child-frame inertia in the parent frame (eq 2.66 in `(m, h, I_o)` form).
    fn in_parent(&self, x: &Transform) -> Self {
        let h = x.rot * self.h;
        let p = x.pos;
        let i_rot = x.rot * self.i_o * x.rot.transpose();
        // -[p]x [h]x - [h + m p]x [p]x, written out: no skew matrices.
        let shift = Matrix3::identity() * (2.0 * p.dot(&h) + self.mass * p.norm_squared())
            - h * p.transpose()
            - p * h.transpose()
            - p * p.transpose() * self.mass;
        Self { mass: self.mass, h: h + p * self.mass, i_o: i_rot + shift }
    }

    fn add(&self, o: &Self) -> Self {
        Self { mass: self.mass + o.mass, h: self.h + o.h, i_o: self.i_o + o.i_o }
    }
}

/// A symmetric 6 x 6 articulated-body inertia `[[a, b], [b^T, c]]` (a, c symmetric), mapping a
/// motion `[omega; v]` to a force `[n; f]`. Kept in 3 x 3 blocks, so that `X^T I X` costs ten
/// 3 x 3 products rather than two 6 x 6 ones.
#[derive(Debug, Clone, Copy, PartialEq)]
struct ArticulatedInertia {
    a: Matrix3<f64>,
    b: Matrix3<f64>,
    c: Matrix3<f64>,
}

impl ArticulatedInertia {
    fn of_rigid(r: &RigidInertia) -> Self {
        Self { a: r.i_o, b: r.h.cross_matrix(), c: Matrix3::identity() * r.mass }
    }

    fn apply(&self, m: &Motion) -> Force {
        Force { ang: self.a * m.ang + self.b * m.lin, lin: self.b.tr_mul(&m.ang) + self.c * m.lin }
    }

    /// `self - u u^T / d`: the inertia a parent feels through a 1-DoF joint (eq 7.26's `I^a`).
    fn minus_outer(&self, u: &Force, d: f64) -> Self {
        let (n, f) = (u.ang / d, u.lin / d);
        Self { a: self.a - n * u.ang.transpose(), b: self.b - n * u.lin.transpose(), c: self.c - f * u.lin.transpose() }
    }

    /// `X^T I X`: this child-frame inertia in the parent frame. With `E^T = rot`, the rotation
    /// gives `a' = rot a rot^T` (and so for b, c); the translation by `r = pos` then gives
    /// `c'' = c'`, `b'' = b' + [r]x c'`, `a'' = a' - b'[r]x - (b'[r]x)^T - [r]x c' [r]x`.
    fn in_parent(&self, x: &Transform) -> Self {
        let rt = x.rot.transpose();
        let a = x.rot * self.a * rt;
        let b = x.rot * self.b * rt;
        let c = x.rot * self.c * rt;
        let rx = x.pos.cross_matrix();
        let brx = b * rx;
        let rxc = rx * c;
        Self { a: a - brx - brx.transpose() - rxc * rx, b: b + rxc, c }
    }

    fn add(&self, o: &Self) -> Self {
        Self { a: self.a + o.a, b: self.b + o.b, c: self.c + o.c }
    }
}

/// The joint's motion subspace S (a unit motion: eq 4.1 for a revolute or prismatic joint).
fn subspace(joint: &Joint) -> Motion {
    let axis = joint.axis.into_inner();
    match joint.kind {
        JointKind::Revolute | JointKind::Continuous => Motion { ang: axis, lin: Vector3::zeros() },
        JointKind::Prismatic => Motion { ang: Vector3::zeros(), lin: axis },
    }
}

/// Per-joint state of one pass over the chain.
#[derive(Debug, Clone, Copy)]
struct Link {
    /// The body frame in its parent's, for the last q.
    x: Transform,
    /// Spatial velocity of the body.
    v: Motion,
    /// Spatial acceleration (including the fictitious `-g` of the base).
    a: Motion,
    /// RNEA: the force the joint transmits to its body. ABA: the articulated bias force `p^A`.
    f: Force,
    /// ABA: the velocity-product acceleration `c = v x S qd`.
    c: Motion,
}

/// Per-joint state of the articulated-body algorithm's backward pass.
#[derive(Debug, Clone, Copy)]
struct Articulated {
    /// `I^A`, the articulated inertia of the subtree rooted at this body.
    inertia: ArticulatedInertia,
    /// `U = I^A S`.
    u: Force,
    /// `D = S^T U`.
    d: f64,
    /// `u = tau - S^T p^A`.
    torque: f64,
}

/// Workspace for one model: spatial quantities of every joint and the mass matrix. It holds no
/// model data (inertias and placements are read from the [`LegModel`] on every call), so it
/// fits any model with the same number of joints; another number is
/// [`DynamicsError::DataMismatch`].
#[derive(Debug, Clone)]
pub struct DynamicsData {
    links: Vec<Link>,
    articulated: Vec<Articulated>,
    composite: Vec<RigidInertia>,
    mass_matrix: DMatrix<f64>,
    /// CRBA + Cholesky: the factor L of M = L^T L (lower triangle).
    factor: DMatrix<f64>,
    /// CRBA + Cholesky: the right-hand side, then the solution.
    rhs: Vec<f64>,
}

impl DynamicsData {
    /// Allocates the workspace for `model`; the only allocation of this module.
    pub fn new(model: &LegModel) -> Self {
        let n = model.nq();
        let link = Link {
            x: Transform::identity(),
            v: Motion::zero(),
            a: Motion::zero(),
            f: Force::zero(),
            c: Motion::zero(),
        };
        let zero = RigidInertia { mass: 0.0, h: Vector3::zeros(), i_o: Matrix3::zeros() };
        let articulated =
            Articulated { inertia: ArticulatedInertia::of_rigid(&zero), u: Force::zero(), d: 0.0, torque: 0.0 };
        Self {
            links: vec![link; n],
            articulated: vec![articulated; n],
            composite: vec![zero; n],
            mass_matrix: DMatrix::zeros(n, n),
            factor: DMatrix::zeros(n, n),
            rhs: vec![0.0; n],
        }
    }

    /// The mass matrix M(q) of the last [`LegModel::mass_matrix`] or
    /// [`LegModel::forward_dynamics_cholesky`] (zeros before the first).
    pub fn mass_matrix(&self) -> &DMatrix<f64> {
        &self.mass_matrix
    }
}

fn check_len(what: &'static str, got: usize, expected: usize) -> Result<(), DynamicsError> {
    if got == expected { Ok(()) } else { Err(DynamicsError::Dimension { what, got, expected }) }
}

fn check_finite(what: &'static str, values: &[f64]) -> Result<(), DynamicsError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(DynamicsError::NonFinite { what, index, value: values[index] }),
        None => Ok(()),
    }
}

fn check_input(what: &'static str, values: &[f64], n: usize) -> Result<(), DynamicsError> {
    check_len(what, values.len(), n)?;
    check_finite(what, values)
}

fn check_result(what: &'static str, values: &[f64]) -> Result<(), DynamicsError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(DynamicsError::NonFiniteResult { what, index, value: values[index] }),
        None => Ok(()),
    }
}

/// The fictitious base acceleration that stands for gravity (Sec. 5.3).
fn base_acceleration(gravity_base: &Vector3<f64>) -> Motion {
    Motion { ang: Vector3::zeros(), lin: -gravity_base }
}

impl LegModel {
    fn check_dynamics_data(&self, data: &DynamicsData) -> Result<(), DynamicsError> {
        let got = data.links.len();
        if got == self.nq() && data.mass_matrix.nrows() == got && data.mass_matrix.ncols() == got {
            Ok(())
        } else {
            Err(DynamicsError::DataMismatch { got, expected: self.nq() })
        }
    }

    /// The recursive Newton-Euler algorithm (Table 5.1) into `tau`; `a = None` is a = 0.
    fn rnea_pass(
        &self,
        links: &mut [Link],
        q: &[f64],
        v: &[f64],
        a: Option<&[f64]>,
        gravity_base: &Vector3<f64>,
        tau: &mut [f64],
    ) {
        let a0 = base_acceleration(gravity_base);
        for (i, joint) in self.joints().iter().enumerate() {
            let x = Transform::of_joint(joint, q[i]);
            let s = subspace(joint);
            let (vp, ap) = match joint.parent {
                Some(p) => (links[p].v, links[p].a),
                None => (Motion::zero(), a0),
            };
            let vj = s.scale(v[i]);
            let vi = x.motion_to_child(&vp).add(&vj);
            let mut ai = x.motion_to_child(&ap).add(&vi.cross_motion(&vj));
            if let Some(a) = a {
                ai = ai.add(&s.scale(a[i]));
            }
            let inertia = RigidInertia::of_body(&joint.body);
            let f = inertia.apply(&ai).add(&vi.cross_force(&inertia.apply(&vi)));
            links[i] = Link { x, v: vi, a: ai, f, c: Motion::zero() };
        }
        // Children come after their parents: one backward sweep gathers every subtree's force.
        for (i, joint) in self.joints().iter().enumerate().rev() {
            let f = links[i].f;
            tau[i] = subspace(joint).dot(&f);
            if let Some(p) = joint.parent {
                links[p].f = links[p].f.add(&links[i].x.force_to_parent(&f));
            }
        }
    }

    /// The composite-rigid-body algorithm (Table 6.2) into `m` (all n x n entries written).
    fn crba_pass(&self, links: &mut [Link], composite: &mut [RigidInertia], q: &[f64], m: &mut DMatrix<f64>) {
        for (i, joint) in self.joints().iter().enumerate() {
            links[i].x = Transform::of_joint(joint, q[i]);
            composite[i] = RigidInertia::of_body(&joint.body);
        }
        m.fill(0.0);
        let joints = self.joints();
        for (i, joint) in joints.iter().enumerate().rev() {
            let mut f = composite[i].apply(&subspace(joint));
            m[(i, i)] = subspace(joint).dot(&f);
            // Walk to the base, carrying S_i's force into each ancestor's frame.
            let mut j = i;
            while let Some(p) = joints[j].parent {
                f = links[j].x.force_to_parent(&f);
                j = p;
                let mij = subspace(&joints[j]).dot(&f);
                m[(i, j)] = mij;
                m[(j, i)] = mij;
            }
            if let Some(p) = joint.parent {
                composite[p] = composite[p].add(&composite[i].in_parent(&links[i].x));
            }
        }
    }

    /// The arguments of both forward-dynamics paths: the workspace's model, lengths, finiteness.
    fn check_forward_inputs(
        &self,
        data: &DynamicsData,
        q: &[f64],
        v: &[f64],
        tau: &[f64],
        gravity_base: &Vector3<f64>,
        a: &[f64],
    ) -> Result<(), DynamicsError> {
        self.check_dynamics_data(data)?;
        let n = self.nq();
        check_input("q", q, n)?;
        check_input("v", v, n)?;
        check_input("tau", tau, n)?;
        check_finite("gravity_base", gravity_base.as_slice())?;
        check_len("a", a.len(), n)
    }

    /// The mass matrix M(q) by the composite-rigid-body algorithm, in `data` (exactly symmetric:
    /// each off-diagonal entry is computed once and written twice).
    pub fn mass_matrix<'d>(&self, data: &'d mut DynamicsData, q: &[f64]) -> Result<&'d DMatrix<f64>, DynamicsError> {
        self.check_dynamics_data(data)?;
        check_input("q", q, self.nq())?;
        self.crba_pass(&mut data.links, &mut data.composite, q, &mut data.mass_matrix);
        Ok(&data.mass_matrix)
    }

    /// Inverse dynamics by the recursive Newton-Euler algorithm: writes into `tau` the joint
    /// torques `M(q) a + C(q, v) v + G(q)` that give the accelerations `a` at (q, v) under
    /// `gravity_base` (m/s^2, in the base frame). With v = a = 0 this is
    /// [`LegModel::gravity_torque`].
    pub fn inverse_dynamics(
        &self,
        data: &mut DynamicsData,
        q: &[f64],
        v: &[f64],
        a: &[f64],
        gravity_base: &Vector3<f64>,
        tau: &mut [f64],
    ) -> Result<(), DynamicsError> {
        self.check_dynamics_data(data)?;
        let n = self.nq();
        check_input("q", q, n)?;
        check_input("v", v, n)?;
        check_input("a", a, n)?;
        check_finite("gravity_base", gravity_base.as_slice())?;
        check_len("tau", tau.len(), n)?;
        self.rnea_pass(&mut data.links, q, v, Some(a), gravity_base, tau);
        check_result("tau", tau)
    }

    /// The bias forces `b(q, v) = C(q, v) v + G(q)` (Coriolis, centrifugal and gravity torques)
    /// into `tau`: inverse dynamics at zero acceleration.
    pub fn bias_forces(
        &self,
        data: &mut DynamicsData,
        q: &[f64],
        v: &[f64],
        gravity_base: &Vector3<f64>,
        tau: &mut [f64],
    ) -> Result<(), DynamicsError> {
        self.check_dynamics_data(data)?;
        let n = self.nq();
        check_input("q", q, n)?;
        check_input("v", v, n)?;
        check_finite("gravity_base", gravity_base.as_slice())?;
        check_len("tau", tau.len(), n)?;
        self.rnea_pass(&mut data.links, q, v, None, gravity_base, tau);
        check_result("tau", tau)
    }

    /// Forward dynamics by the articulated-body algorithm: writes into `a` the accelerations
    /// `M(q)^-1 (tau - C(q, v) v - G(q))` that the joint torques `tau` give at (q, v) under
    /// `gravity_base` (m/s^2, in the base frame). O(n), never forms M.
    pub fn forward_dynamics(
        &self,
        data: &mut DynamicsData,
        q: &[f64],
        v: &[f64],
        tau: &[f64],
        gravity_base: &Vector3<f64>,
        a: &mut [f64],
    ) -> Result<(), DynamicsError> {
        self.check_forward_inputs(data, q, v, tau, gravity_base, a)?;
        let joints = self.joints();
        let (links, art) = (&mut data.links, &mut data.articulated);
        // Pass 1: velocities, velocity-product accelerations, rigid inertias and bias forces.
        for (i, joint) in joints.iter().enumerate() {
            let x = Transform::of_joint(joint, q[i]);
            let vj = subspace(joint).scale(v[i]);
            let vi = match joint.parent {
                Some(p) => x.motion_to_child(&links[p].v).add(&vj),
                None => vj,
            };
            let rigid = RigidInertia::of_body(&joint.body);
            let f = vi.cross_force(&rigid.apply(&vi));
            links[i] = Link { x, v: vi, a: Motion::zero(), f, c: vi.cross_motion(&vj) };
            art[i].inertia = ArticulatedInertia::of_rigid(&rigid);
        }
        // Pass 2: articulated inertias and bias forces, leaves to base.
        for (i, joint) in joints.iter().enumerate().rev() {
            let s = subspace(joint);
            let u = art[i].inertia.apply(&s);
            let d = s.dot(&u);
            if d.is_nan() || d <= 0.0 {
                return Err(DynamicsError::Singular { joint: i, pivot: d });
            }
            let torque = tau[i] - s.dot(&links[i].f);
            art[i].u = u;
            art[i].d = d;
            art[i].torque = torque;
            if let Some(p) = joint.parent {
                let ia = art[i].inertia.minus_outer(&u, d);
                let pa = links[i].f.add(&ia.apply(&links[i].c)).add(&u.scale(torque / d));
                let x = links[i].x;
                art[p].inertia = art[p].inertia.add(&ia.in_parent(&x));
                links[p].f = links[p].f.add(&x.force_to_parent(&pa));
            }
        }
        // Pass 3: accelerations, base to leaves.
        let a0 = base_acceleration(gravity_base);
        for (i, joint) in joints.iter().enumerate() {
            let ap = match joint.parent {
                Some(p) => links[p].a,
                None => a0,
            };
            let a_prime = links[i].x.motion_to_child(&ap).add(&links[i].c);
            let qdd = (art[i].torque - a_prime.dot(&art[i].u)) / art[i].d;
            a[i] = qdd;
            links[i].a = a_prime.add(&subspace(joint).scale(qdd));
        }
        check_result("a", a)
    }

    /// Forward dynamics the second way: M(q) by the composite-rigid-body algorithm, b(q, v) by
    /// Newton-Euler, then `M a = tau - b` solved with the L^T L factorization that follows the
    /// tree's sparsity (Featherstone Sec. 6.5). Same contract as [`LegModel::forward_dynamics`];
    /// leaves M in [`DynamicsData::mass_matrix`].
    pub fn forward_dynamics_cholesky(
        &self,
        data: &mut DynamicsData,
        q: &[f64],
        v: &[f64],
        tau: &[f64],
        gravity_base: &Vector3<f64>,
        a: &mut [f64],
    ) -> Result<(), DynamicsError> {
        self.check_forward_inputs(data, q, v, tau, gravity_base, a)?;
        self.rnea_pass(&mut data.links, q, v, None, gravity_base, &mut data.rhs);
        for (r, t) in data.rhs.iter_mut().zip(tau) {
            *r = t - *r;
        }
        self.crba_pass(&mut data.links, &mut data.composite, q, &mut data.mass_matrix);
        data.factor.copy_from(&data.mass_matrix);
        self.factor_ltl(&mut data.factor)?;
        self.solve_ltl(&data.factor, &mut data.rhs);
        a.copy_from_slice(&data.rhs);
        check_result("a", a)
    }

    /// In place, M = L^T L with L lower triangular and zero wherever M is (Table 6.3): only
    /// entries (k, i) with i an ancestor of k are touched.
    fn factor_ltl(&self, h: &mut DMatrix<f64>) -> Result<(), DynamicsError> {
        let joints = self.joints();
        for k in (0..joints.len()).rev() {
            let pivot = h[(k, k)];
            if pivot.is_nan() || pivot <= 0.0 {
                return Err(DynamicsError::Singular { joint: k, pivot });
            }
            let lkk = pivot.sqrt();
            h[(k, k)] = lkk;
            let mut i = joints[k].parent;
            while let Some(ii) = i {
                h[(k, ii)] /= lkk;
                i = joints[ii].parent;
            }
            let mut i = joints[k].parent;
            while let Some(ii) = i {
                let mut j = Some(ii);
                while let Some(jj) = j {
                    h[(ii, jj)] -= h[(k, ii)] * h[(k, jj)];
                    j = joints[jj].parent;
                }
                i = joints[ii].parent;
            }
        }
        Ok(())
    }

    /// Solves `L^T L x = b` in place with the factor of [`LegModel::factor_ltl`] (Table 6.4).
    fn solve_ltl(&self, l: &DMatrix<f64>, x: &mut [f64]) {
        let joints = self.joints();
        // L^T y = b, leaves first.
        for k in (0..joints.len()).rev() {
            x[k] /= l[(k, k)];
            let mut i = joints[k].parent;
            while let Some(ii) = i {
                x[ii] -= l[(k, ii)] * x[k];
                i = joints[ii].parent;
            }
        }
        // L x = y, base first.
        for k in 0..joints.len() {
            let mut i = joints[k].parent;
            while let Some(ii) = i {
                x[k] -= l[(k, ii)] * x[ii];
                i = joints[ii].parent;
            }
            x[k] /= l[(k, k)];
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    /// A pendulum of a point-like bob (mass m, inertia j about its centre) at distance l below a
    /// horizontal axis: M = j + m l^2, G = m g l sin q, and no Coriolis term for one joint.
    const PENDULUM: &str = r#"<robot name="p">
      <link name="base"/>
      <joint name="j" type="continuous"><parent link="base"/><child link="bob"/><axis xyz="0 1 0"/></joint>
      <link name="bob"><inertial><origin xyz="0 0 -0.8"/><mass value="2"/>
        <inertia ixx="0.01" iyy="0.02" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
    </robot>"#;

    #[test]
    fn a_pendulum_follows_its_textbook_equation() {
        let model = LegModel::from_urdf_str(PENDULUM).unwrap();
        let mut data = DynamicsData::new(&model);
        let g = Vector3::new(0.0, 0.0, -9.81);
        let (q, v, a) = (0.4_f64, 1.7, -0.6);
        let inertia = 0.02 + 2.0 * 0.8 * 0.8;
        let m = model.mass_matrix(&mut data, &[q]).unwrap();
        assert!((m[(0, 0)] - inertia).abs() < 1e-14);
        let mut tau = [0.0];
        model.inverse_dynamics(&mut data, &[q], &[v], &[a], &g, &mut tau).unwrap();
        let expected = inertia * a + 2.0 * 9.81 * 0.8 * q.sin();
        assert!((tau[0] - expected).abs() < 1e-12, "{tau:?} vs {expected}");
        let mut acc = [0.0];
        model.forward_dynamics(&mut data, &[q], &[v], &tau, &g, &mut acc).unwrap();
        assert!((acc[0] - a).abs() < 1e-12);
        model.forward_dynamics_cholesky(&mut data, &[q], &[v], &tau, &g, &mut acc).unwrap();
        assert!((acc[0] - a).abs() < 1e-12);
    }

    #[test]
    fn rigid_and_articulated_inertias_transform_alike() {
        let body = Inertia {
            mass: 1.3,
            com: Vector3::new(0.1, -0.2, 0.05),
            inertia: Matrix3::new(0.02, 0.001, -0.002, 0.001, 0.03, 0.0015, -0.002, 0.0015, 0.025),
        };
        let rigid = RigidInertia::of_body(&body);
        let r = nalgebra::UnitQuaternion::from_euler_angles(0.3, -0.7, 1.1);
        let x = Transform { rot: *r.to_rotation_matrix().matrix(), pos: Vector3::new(0.4, 0.1, -0.3) };
        let via_rigid = ArticulatedInertia::of_rigid(&rigid.in_parent(&x));
        let via_blocks = ArticulatedInertia::of_rigid(&rigid).in_parent(&x);
        for (p, q) in [(via_rigid.a, via_blocks.a), (via_rigid.b, via_blocks.b), (via_rigid.c, via_blocks.c)] {
            assert!((p - q).amax() < 1e-15, "{p} vs {q}");
        }
        // X^T I X applied to m equals X^T (I (X m)), for a parent-frame motion m.
        let m = Motion { ang: Vector3::new(0.3, -1.0, 2.0), lin: Vector3::new(-0.5, 0.7, 0.2) };
        let direct = rigid.in_parent(&x).apply(&m);
        let composed = x.force_to_parent(&rigid.apply(&x.motion_to_child(&m)));
        assert!((direct.ang - composed.ang).amax() < 1e-15 && (direct.lin - composed.lin).amax() < 1e-15);
    }
}
