//! Bindings of the upper-limb exoskeleton's kinematics (`exo_core::dh`, `exo_core::arm_ik`; Ali &
//! Tokhi, Sec. 2.2 and eqs 1-7) as the submodule `exo._exo._arm`, re-exported as `exo.arm`:
//! `DhChain` (any standard DH table of 1 to 7 revolute joints), `UpperLimbArm` (the 4-DoF arm's
//! forward kinematics and closed-form IK) and `upper_limb_table`.
//!
//! Arrays in, arrays out: every `q` or `target` is one row (1-D) or a batch of m rows (2-D), and
//! the result gains a leading axis of m for a batch; per-row scalars (`theta2`,
//! `theta3_reference`) are a float or an (m,) array. Every failure is a ValueError that names the
//! case (and the row of a batch); no result holds a NaN.
//!
//! `DhChain<N>` is const-generic, so the binding holds one of seven monomorphised chains behind
//! an enum: 7 joints cover every serial arm a wearable device has (a redundant human-like arm
//! has 7), and each extra N is another copy of the forward kinematics in the wheel.

use exo_core::arm_ik::{ArmIk, ArmIkError, THETA2_LIMITS_PAPER, Theta3Branch};
use exo_core::dh::{DhChain, DhError, DhJoint, upper_limb_table};
use nalgebra::{Isometry3, Point3};
use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{AllowTypeChange, IntoPyArray, PyArrayLikeDyn};
use pyo3::prelude::*;
use crate::value_error;

/// Most joints a [`PyDhChain`] may have.
const MAX_JOINTS: usize = 7;


/// A ValueError with `message`, naming batch row `k` when the call was batched.
fn row_error(batched: bool, k: usize, message: impl std::fmt::Display) -> PyErr {
    if batched { value_error(format!("row {k}: {message}")) } else { value_error(message) }
}

/// The message of an IK failure, prefixed with its case.
fn ik_message(e: ArmIkError) -> String {
    let case = match e {
        ArmIkError::OutOfReach { .. } => "unreachable",
        ArmIkError::Theta2Unreachable { .. } => "unreachable with this theta2",
        ArmIkError::Theta2OutOfRange { .. } => "theta2 out of range",
        ArmIkError::Theta2Singular { .. } => "singular theta2",
        ArmIkError::AtShoulder { .. } | ArmIkError::OnAbductionAxis { .. } => "singular target",
        ArmIkError::NonFinite { .. } => "not finite",
        ArmIkError::Theta2Limits { .. } => "invalid theta2 limits",
        ArmIkError::Chain(_) => "invalid arm",
        _ => "no solution",
    };
    format!("{case}: {e}")
}

/// An array argument as rows of length `width`: `(row-major data, rows, batched)`.
fn rows(name: &str, a: &PyArrayLikeDyn<'_, f64, AllowTypeChange>, width: usize) -> PyResult<(Vec<f64>, usize, bool)> {
    let view = a.as_array();
    let data: Vec<f64> = view.iter().copied().collect();
    match view.shape() {
        [n] if *n == width => Ok((data, 1, false)),
        [m, n] if *n == width => Ok((data, *m, true)),
        shape => Err(value_error(format!("{name} must have shape ({width},) or (m, {width}), got {shape:?}"))),
    }
}

/// A float or a 1-D array of per-row values: `(values, batched)`.
fn per_row(name: &str, a: &PyArrayLikeDyn<'_, f64, AllowTypeChange>) -> PyResult<(Vec<f64>, bool)> {
    let view = a.as_array();
    match view.ndim() {
        0 => Ok((view.iter().copied().collect(), false)),
        1 => Ok((view.iter().copied().collect(), true)),
        _ => Err(value_error(format!("{name} must be a float or a 1-D array, got shape {:?}", view.shape()))),
    }
}

/// The common batch length of arguments of `len` rows each (1 broadcasts).
fn batch_len(named: &[(&str, usize, bool)]) -> PyResult<usize> {
    let m = named.iter().filter(|(_, _, b)| *b).map(|(_, n, _)| *n).max().unwrap_or(1);
    for (name, n, batched) in named {
        if *batched && *n != m {
            return Err(value_error(format!("{name} has {n} rows, other arguments have {m}")));
        }
        if !*batched && *n != 1 {
            return Err(value_error(format!("{name} must be a single value")));
        }
    }
    Ok(m)
}

/// Row `k` of a batch, or its only row when it broadcasts.
fn row(data: &[f64], width: usize, k: usize) -> &[f64] {
    let i = if data.len() == width { 0 } else { k };
    &data[i * width..(i + 1) * width]
}

/// `data` as an array of shape `inner`, with a leading axis of `m` when batched.
fn array(py: Python<'_>, data: Vec<f64>, m: usize, batched: bool, inner: &[usize]) -> PyResult<Py<PyAny>> {
    let mut shape = if batched { vec![m] } else { vec![] };
    shape.extend_from_slice(inner);
    let a = ArrayD::from_shape_vec(IxDyn(&shape), data).map_err(value_error)?;
    Ok(a.into_pyarray(py).into_any().unbind())
}

/// Appends a placement as a row-major 4 x 4 homogeneous matrix.
fn push_homogeneous(out: &mut Vec<f64>, pose: &Isometry3<f64>) {
    let h = pose.to_homogeneous();
    for r in 0..4 {
        for c in 0..4 {
            out.push(h[(r, c)]);
        }
    }
}

/// Appends `T_0^1 ... T_0^N` of one configuration.
fn push_frames<const N: usize>(chain: &DhChain<N>, q: &[f64], out: &mut Vec<f64>) -> Result<(), DhError> {
    let mut frames = [Isometry3::identity(); N];
    chain.forward(q, &mut frames)?;
    for f in &frames {
        push_homogeneous(out, f);
    }
    Ok(())
}

macro_rules! any_chain {
    ($($variant:ident = $n:literal),* $(,)?) => {
        /// A validated `DhChain<N>` for one of the supported N.
        #[derive(Debug, Clone, Copy)]
        enum AnyChain {
            $($variant(DhChain<$n>)),*
        }

        impl AnyChain {
            fn new(joints: &[DhJoint]) -> PyResult<Self> {
                match joints.len() {
                    $($n => {
                        let table: [DhJoint; $n] = joints.try_into().map_err(value_error)?;
                        Ok(Self::$variant(DhChain::new(table).map_err(value_error)?))
                    })*
                    n => Err(value_error(format!("a DH table needs 1 to {MAX_JOINTS} rows, got {n}"))),
                }
            }

            fn joints(&self) -> &[DhJoint] {
                match self {
                    $(Self::$variant(c) => c.joints()),*
                }
            }

            fn push_frames(&self, q: &[f64], out: &mut Vec<f64>) -> Result<(), DhError> {
                match self {
                    $(Self::$variant(c) => push_frames(c, q, out)),*
                }
            }

            fn end_frame(&self, q: &[f64]) -> Result<Isometry3<f64>, DhError> {
                match self {
                    $(Self::$variant(c) => c.end_frame(q)),*
                }
            }
        }
    };
}

any_chain!(J1 = 1, J2 = 2, J3 = 3, J4 = 4, J5 = 5, J6 = 6, J7 = 7);

impl AnyChain {
    fn dof(&self) -> usize {
        self.joints().len()
    }

    fn table(&self) -> Vec<f64> {
        self.joints().iter().flat_map(|j| [j.theta_offset, j.d, j.a, j.alpha]).collect()
    }

    /// Every frame of every configuration: `(N, 4, 4)` or `(m, N, 4, 4)`.
    fn forward(&self, py: Python<'_>, q: &PyArrayLikeDyn<'_, f64, AllowTypeChange>) -> PyResult<Py<PyAny>> {
        let n = self.dof();
        let (q, m, batched) = rows("q", q, n)?;
        let mut out = Vec::with_capacity(m * n * 16);
        for k in 0..m {
            self.push_frames(row(&q, n, k), &mut out).map_err(|e| row_error(batched, k, e))?;
        }
        array(py, out, m, batched, &[n, 4, 4])
    }

    /// `T_0^N` of every configuration: `(4, 4)` or `(m, 4, 4)`.
    fn end_frames(&self, py: Python<'_>, q: &PyArrayLikeDyn<'_, f64, AllowTypeChange>) -> PyResult<Py<PyAny>> {
        let n = self.dof();
        let (q, m, batched) = rows("q", q, n)?;
        let mut out = Vec::with_capacity(m * 16);
        for k in 0..m {
            let pose = self.end_frame(row(&q, n, k)).map_err(|e| row_error(batched, k, e))?;
            push_homogeneous(&mut out, &pose);
        }
        array(py, out, m, batched, &[4, 4])
    }
}

/// A serial chain of revolute joints from a standard DH table.
#[pyclass(name = "DhChain", module = "exo.arm", frozen)]
struct PyDhChain {
    chain: AnyChain,
}

#[pymethods]
impl PyDhChain {
    /// A chain from its table: one row `(theta_offset, d, a, alpha)` (rad, m, m, rad) per joint,
    /// 1 to 7 rows. ValueError names a non-finite parameter or a `|d|`, `|a|` above 1000 m.
    #[new]
    #[pyo3(signature = (rows))]
    fn new(rows: PyArrayLikeDyn<'_, f64, AllowTypeChange>) -> PyResult<Self> {
        let view = rows.as_array();
        let [n, 4] = view.shape() else {
            return Err(value_error(format!("rows must have shape (n, 4), got {:?}", view.shape())));
        };
        let flat: Vec<f64> = view.iter().copied().collect();
        let joints: Vec<DhJoint> =
            (0..*n).map(|i| DhJoint::new(flat[4 * i], flat[4 * i + 1], flat[4 * i + 2], flat[4 * i + 3])).collect();
        Ok(Self { chain: AnyChain::new(&joints)? })
    }

    /// Number of joints.
    #[getter]
    fn dof(&self) -> usize {
        self.chain.dof()
    }

    /// The table, (n, 4): rows `(theta_offset, d, a, alpha)`.
    #[getter]
    fn table(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        array(py, self.chain.table(), 1, false, &[self.chain.dof(), 4])
    }

    /// Placements `T_0^1 ... T_0^n` as 4 x 4 homogeneous matrices: q (n,) gives (n, 4, 4),
    /// q (m, n) gives (m, n, 4, 4).
    fn forward(&self, py: Python<'_>, q: PyArrayLikeDyn<'_, f64, AllowTypeChange>) -> PyResult<Py<PyAny>> {
        self.chain.forward(py, &q)
    }

    /// The end frame `T_0^n`: (4, 4), or (m, 4, 4) for a batch.
    fn end_frame(&self, py: Python<'_>, q: PyArrayLikeDyn<'_, f64, AllowTypeChange>) -> PyResult<Py<PyAny>> {
        self.chain.end_frames(py, &q)
    }

    fn __repr__(&self) -> String {
        format!("DhChain(dof={})", self.chain.dof())
    }
}

/// The 4-DoF upper-limb exoskeleton: forward kinematics and closed-form IK.
#[pyclass(name = "UpperLimbArm", module = "exo.arm", frozen)]
struct PyUpperLimbArm {
    ik: ArmIk,
    chain: AnyChain,
}

impl PyUpperLimbArm {
    /// One IK call per row of `target` against per-row scalars; `width` outputs per row.
    fn solve_rows(
        &self,
        py: Python<'_>,
        target: &PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        scalars: &[(&str, &PyArrayLikeDyn<'_, f64, AllowTypeChange>)],
        inner: &[usize],
        mut solve: impl FnMut(&Point3<f64>, &[f64], &mut Vec<f64>) -> Result<(), ArmIkError>,
    ) -> PyResult<Py<PyAny>> {
        let (t, mt, bt) = rows("target", target, 3)?;
        let mut named = vec![("target", mt, bt)];
        let mut values = Vec::with_capacity(scalars.len());
        for (name, a) in scalars {
            let (v, b) = per_row(name, a)?;
            named.push((name, v.len(), b));
            values.push(v);
        }
        let m = batch_len(&named)?;
        let batched = named.iter().any(|(_, _, b)| *b);
        let mut out = Vec::with_capacity(m * inner.iter().product::<usize>());
        let mut args = vec![0.0; values.len()];
        for k in 0..m {
            let p = row(&t, 3, k);
            for (a, v) in args.iter_mut().zip(&values) {
                *a = v[if v.len() == 1 { 0 } else { k }];
            }
            solve(&Point3::new(p[0], p[1], p[2]), &args, &mut out).map_err(|e| row_error(batched, k, ik_message(e)))?;
        }
        array(py, out, m, batched, inner)
    }
}

#[pymethods]
impl PyUpperLimbArm {
    /// The arm of Ali & Tokhi for an upper arm and a forearm of these lengths (m, positive, at
    /// most 2 m), with `theta2_limits` (rad; default the paper's [-60, 60] deg).
    #[new]
    #[pyo3(signature = (upper_arm, lower_arm, *, theta2_limits = THETA2_LIMITS_PAPER))]
    fn new(upper_arm: f64, lower_arm: f64, theta2_limits: (f64, f64)) -> PyResult<Self> {
        let ik = ArmIk::new(upper_arm, lower_arm)
            .and_then(|ik| ik.with_theta2_limits(theta2_limits.0, theta2_limits.1))
            .map_err(|e| value_error(ik_message(e)))?;
        Ok(Self { ik, chain: AnyChain::J4(*ik.chain()) })
    }

    /// Upper-arm length `UA`, m.
    #[getter]
    fn upper_arm(&self) -> f64 {
        self.ik.upper_arm()
    }

    /// Forearm length `LA`, m.
    #[getter]
    fn lower_arm(&self) -> f64 {
        self.ik.lower_arm()
    }

    /// The accepted range of `theta_2`, rad.
    #[getter]
    fn theta2_limits(&self) -> (f64, f64) {
        self.ik.theta2_limits()
    }

    /// Number of joints (4).
    #[getter]
    fn dof(&self) -> usize {
        self.chain.dof()
    }

    /// The DH chain this arm's IK inverts.
    #[getter]
    fn chain(&self) -> PyDhChain {
        PyDhChain { chain: self.chain }
    }

    /// Frames 1-4 (frame 4 the wrist) as 4 x 4 homogeneous matrices: q (4,) gives (4, 4, 4),
    /// q (m, 4) gives (m, 4, 4, 4).
    fn forward(&self, py: Python<'_>, q: PyArrayLikeDyn<'_, f64, AllowTypeChange>) -> PyResult<Py<PyAny>> {
        self.chain.forward(py, &q)
    }

    /// The wrist frame `T_0^4`: (4, 4), or (m, 4, 4).
    fn end_frame(&self, py: Python<'_>, q: PyArrayLikeDyn<'_, f64, AllowTypeChange>) -> PyResult<Py<PyAny>> {
        self.chain.end_frames(py, &q)
    }

    /// The wrist position in frame 0 (the shoulder centre), m: (3,), or (m, 3).
    fn wrist(&self, py: Python<'_>, q: PyArrayLikeDyn<'_, f64, AllowTypeChange>) -> PyResult<Py<PyAny>> {
        let (q, m, batched) = rows("q", &q, 4)?;
        let mut out = Vec::with_capacity(3 * m);
        for k in 0..m {
            let pose = self.chain.end_frame(row(&q, 4, k)).map_err(|e| row_error(batched, k, e))?;
            out.extend_from_slice(pose.translation.vector.as_slice());
        }
        array(py, out, m, batched, &[3])
    }

    /// `q = [theta_1, theta_2, theta_3, theta_4]` (rad) that puts the wrist at `target` (m) with
    /// the given `theta2`, on `branch` "lowered" (`cos(theta_3 + phi) >= 0`) or "raised".
    /// target (3,) or (m, 3); theta2 a float or (m,). ValueError names the case: unreachable,
    /// unreachable with this theta2, theta2 out of range, singular theta2 or singular target.
    #[pyo3(signature = (target, *, theta2, branch = "lowered"))]
    fn inverse(
        &self,
        py: Python<'_>,
        target: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        theta2: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        branch: &str,
    ) -> PyResult<Py<PyAny>> {
        let branch = match branch {
            "lowered" => Theta3Branch::Lowered,
            "raised" => Theta3Branch::Raised,
            other => return Err(value_error(format!("branch must be 'lowered' or 'raised', got {other:?}"))),
        };
        self.solve_rows(py, &target, &[("theta2", &theta2)], &[4], |t, a, out| {
            out.extend_from_slice(&self.ik.solve(t, a[0], branch)?);
            Ok(())
        })
    }

    /// Both solutions `[lowered, raised]`: (2, 4), or (m, 2, 4).
    #[pyo3(signature = (target, *, theta2))]
    fn inverse_all(
        &self,
        py: Python<'_>,
        target: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        theta2: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    ) -> PyResult<Py<PyAny>> {
        self.solve_rows(py, &target, &[("theta2", &theta2)], &[2, 4], |t, a, out| {
            for q in self.ik.solutions(t, a[0])? {
                out.extend_from_slice(&q);
            }
            Ok(())
        })
    }

    /// The solution whose `theta_3` is nearest (on the circle) to `theta3_reference`, e.g. the
    /// last tick's: (4,), or (m, 4).
    #[pyo3(signature = (target, *, theta2, theta3_reference))]
    fn inverse_nearest(
        &self,
        py: Python<'_>,
        target: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        theta2: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        theta3_reference: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    ) -> PyResult<Py<PyAny>> {
        let scalars = [("theta2", &theta2), ("theta3_reference", &theta3_reference)];
        self.solve_rows(py, &target, &scalars, &[4], |t, a, out| {
            out.extend_from_slice(&self.ik.solve_nearest(t, a[0], a[1])?);
            Ok(())
        })
    }

    fn __repr__(&self) -> String {
        let (lo, hi) = self.ik.theta2_limits();
        format!(
            "UpperLimbArm(upper_arm={}, lower_arm={}, theta2_limits=({lo}, {hi}))",
            self.ik.upper_arm(),
            self.ik.lower_arm()
        )
    }
}

/// The upper-limb exoskeleton's DH table for these segment lengths (m), (4, 4): rows
/// `(theta_offset, d, a, alpha)` for abduction, rotation, flexion and elbow. Not validated.
#[pyfunction]
#[pyo3(name = "upper_limb_table", signature = (*, upper_arm, lower_arm))]
fn py_upper_limb_table(py: Python<'_>, upper_arm: f64, lower_arm: f64) -> PyResult<Py<PyAny>> {
    let data =
        upper_limb_table(upper_arm, lower_arm).iter().flat_map(|j| [j.theta_offset, j.d, j.a, j.alpha]).collect();
    array(py, data, 1, false, &[4, 4])
}

/// Creates the submodule `_arm` and adds it to `parent`.
pub fn register(py: Python<'_>, parent: &Bound<'_, PyModule>) -> PyResult<()> {
    let m = PyModule::new(py, "_arm")?;
    m.add_class::<PyDhChain>()?;
    m.add_class::<PyUpperLimbArm>()?;
    m.add_function(wrap_pyfunction!(py_upper_limb_table, &m)?)?;
    m.add("THETA2_LIMITS_PAPER", THETA2_LIMITS_PAPER)?;
    m.add("MAX_JOINTS", MAX_JOINTS)?;
    parent.add_submodule(&m)?;
    Ok(())
}
