//! Bindings of the leg model and eq 3 (`exo_core::model`, `kinematics`, `pipeline`):
//! `exo.LegModel` and `exo.KneeState`.
//!
//! Arrays in, arrays out. Every array argument accepts one configuration (1-D) or a batch of m
//! configurations (2-D, one per row), so a training script can push a whole recording through
//! eq 3 in one call; per-row arguments broadcast against a single vector.

use exo_core::dynamics::DynamicsData;
use exo_core::kinematics::{KinematicsData, Wrench};
use exo_core::model::{FrameId, LegModel, ModelError};
use exo_core::pipeline::{KneeTorquePipeline, PipelineConfig, PipelineError, PipelineInput};
use nalgebra::{Matrix6xX, Vector3};
use numpy::ndarray::{Array1, Array2, ArrayView2, Axis};
use numpy::{AllowTypeChange, IntoPyArray, PyArrayLikeDyn};
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;
use crate::value_error;

fn model_error(e: ModelError) -> PyErr {
    match e {
        ModelError::Io { .. } => PyOSError::new_err(e.to_string()),
        other => PyValueError::new_err(other.to_string()),
    }
}


/// A 1-D or 2-D array argument seen as rows of length `width`; `Ok((rows, batched))`.
fn rows(name: &str, array: &PyArrayLikeDyn<'_, f64, AllowTypeChange>, width: usize) -> PyResult<(Array2<f64>, bool)> {
    let view = array.as_array();
    let shape = view.shape().to_vec();
    let bad = || value_error(format!("{name} must have shape ({width},) or (m, {width}), got {shape:?}"));
    match shape.as_slice() {
        [n] if *n == width => Ok((view.to_owned().into_shape_with_order((1, width)).map_err(|_| bad())?, false)),
        [_, n] if *n == width => Ok((view.to_owned().into_dimensionality().map_err(|_| bad())?, true)),
        _ => Err(bad()),
    }
}

/// Row `k` of a batch, or its only row when it broadcasts.
fn row<'a>(a: &'a ArrayView2<'a, f64>, k: usize) -> &'a [f64] {
    let i = if a.nrows() == 1 { 0 } else { k };
    a.row(i).to_slice().unwrap_or(&[])
}

/// Checks that the batched arguments agree on m; returns m.
fn batch_len(named: &[(&str, &Array2<f64>)]) -> PyResult<usize> {
    let m = named.iter().map(|(_, a)| a.nrows()).max().unwrap_or(1);
    for (name, a) in named {
        if a.nrows() != 1 && a.nrows() != m {
            return Err(value_error(format!("{name} has {} rows, other arguments have {m}", a.nrows())));
        }
    }
    Ok(m)
}

/// A compiled leg model (URDF, thigh as fixed base) with its two shoe force/torque sensors.
#[pyclass(name = "LegModel", module = "exo._exo", frozen)]
pub struct PyLegModel {
    model: LegModel,
    front: FrameId,
    rear: FrameId,
    front_name: String,
    rear_name: String,
}

impl PyLegModel {
    fn build(model: LegModel, front_frame: &str, rear_frame: &str) -> PyResult<Self> {
        let front = model.frame_id(front_frame).map_err(model_error)?;
        let rear = model.frame_id(rear_frame).map_err(model_error)?;
        Ok(Self { model, front, rear, front_name: front_frame.to_owned(), rear_name: rear_frame.to_owned() })
    }

    fn torques(
        &self,
        q: &Array2<f64>,
        gravity: &Array2<f64>,
        wrenches: Option<(&Array2<f64>, &Array2<f64>)>,
    ) -> PyResult<Array2<f64>> {
        let mut named = vec![("q", q), ("gravity_base", gravity)];
        if let Some((f, r)) = wrenches {
            named.push(("wrench_front", f));
            named.push(("wrench_rear", r));
        }
        let m = batch_len(&named)?;
        let n = self.model.nq();
        let mut data = KinematicsData::new(&self.model);
        let mut out = Array2::zeros((m, n));
        let (qv, gv) = (q.view(), gravity.view());
        for k in 0..m {
            let g = Vector3::from_column_slice(row(&gv, k));
            let tau = out.row_mut(k).into_slice().ok_or_else(|| value_error("internal layout"))?;
            match wrenches {
                None => {
                    self.model.forward_kinematics(&mut data, row(&qv, k)).map_err(value_error)?;
                    self.model.gravity_torque(&mut data, &g, tau).map_err(value_error)?;
                }
                Some((f, r)) => {
                    let (fv, rv) = (f.view(), r.view());
                    let contacts = [
                        (self.front, Wrench::from_column_slice(row(&fv, k))),
                        (self.rear, Wrench::from_column_slice(row(&rv, k))),
                    ];
                    self.model.joint_torques(&mut data, row(&qv, k), &g, &contacts, tau).map_err(value_error)?;
                }
            }
        }
        Ok(out)
    }
}

type DynamicsFn = fn(
    &LegModel,
    &mut DynamicsData,
    &[f64],
    &[f64],
    &[f64],
    &Vector3<f64>,
    &mut [f64],
) -> Result<(), exo_core::dynamics::DynamicsError>;

impl PyLegModel {
    /// One of the dynamics functions over a batch of (q, v, third, gravity) rows.
    #[allow(clippy::too_many_arguments)]
    fn dynamics(
        &self,
        py: Python<'_>,
        q: &PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        v: &PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        third: &PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        gravity: &PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        third_name: &str,
        f: DynamicsFn,
    ) -> PyResult<Py<PyAny>> {
        let n = self.model.nq();
        let (q, bq) = rows("q", q, n)?;
        let (v, bv) = rows("v", v, n)?;
        let (x, bx) = rows(third_name, third, n)?;
        let (g, bg) = rows("gravity_base", gravity, 3)?;
        let m = batch_len(&[("q", &q), ("v", &v), (third_name, &x), ("gravity_base", &g)])?;
        let mut data = DynamicsData::new(&self.model);
        let mut out = Array2::zeros((m, n));
        let (qv, vv, xv, gv) = (q.view(), v.view(), x.view(), g.view());
        for k in 0..m {
            let gk = Vector3::from_column_slice(row(&gv, k));
            let o = out.row_mut(k).into_slice().ok_or_else(|| value_error("internal layout"))?;
            f(&self.model, &mut data, row(&qv, k), row(&vv, k), row(&xv, k), &gk, o).map_err(value_error)?;
        }
        Ok(shaped(py, out, bq || bv || bx || bg))
    }
}

/// Returns a batch as 2-D, or its single row as 1-D when no argument was batched.
fn shaped(py: Python<'_>, out: Array2<f64>, batched: bool) -> Py<PyAny> {
    if batched {
        out.into_pyarray(py).into_any().unbind()
    } else {
        out.index_axis(Axis(0), 0).to_owned().into_pyarray(py).into_any().unbind()
    }
}

#[pymethods]
impl PyLegModel {
    /// Loads and compiles a URDF file. OSError if it cannot be read, ValueError if it is not a
    /// valid leg model or lacks one of the sensor frames.
    #[staticmethod]
    #[pyo3(signature = (path, front_frame = "ft_front", rear_frame = "ft_rear"))]
    fn from_urdf(path: std::path::PathBuf, front_frame: &str, rear_frame: &str) -> PyResult<Self> {
        Self::build(LegModel::from_urdf_file(&path).map_err(model_error)?, front_frame, rear_frame)
    }

    /// Compiles URDF text.
    #[staticmethod]
    #[pyo3(signature = (text, front_frame = "ft_front", rear_frame = "ft_rear"))]
    fn from_urdf_string(text: &str, front_frame: &str, rear_frame: &str) -> PyResult<Self> {
        Self::build(LegModel::from_urdf_str(text).map_err(model_error)?, front_frame, rear_frame)
    }

    /// Moving joints, in the order of every q and torque array.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.model.joint_names().map(str::to_owned).collect()
    }

    /// Named frames (one per URDF link).
    #[getter]
    fn frame_names(&self) -> Vec<String> {
        self.model.frames().iter().map(|f| f.name.clone()).collect()
    }

    /// The fixed base link (the thigh).
    #[getter]
    fn base_link(&self) -> &str {
        self.model.base_link()
    }

    /// Number of moving joints.
    #[getter]
    fn nq(&self) -> usize {
        self.model.nq()
    }

    /// Mass of the moving bodies, kg.
    #[getter]
    fn moving_mass(&self) -> f64 {
        self.model.moving_mass()
    }

    /// The front and rear sensor frame names.
    #[getter]
    fn sensor_frames(&self) -> (String, String) {
        (self.front_name.clone(), self.rear_name.clone())
    }

    /// Generalized gravity G(q), N m: the torques that hold the leg still against
    /// `gravity_base` (m/s^2, in the thigh frame). q (n,) or (m, n); gravity (3,) or (m, 3).
    fn gravity_torque(
        &self,
        py: Python<'_>,
        q: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        gravity_base: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    ) -> PyResult<Py<PyAny>> {
        let (q, bq) = rows("q", &q, self.model.nq())?;
        let (g, bg) = rows("gravity_base", &gravity_base, 3)?;
        Ok(shaped(py, self.torques(&q, &g, None)?, bq || bg))
    }

    /// Eq 3: tau = G(q) - J_f^T w_f - J_b^T w_b, N m, in `joint_names` order. Wrenches are
    /// [force; torque] from the ground on the shoe, in each sensor's frame. Any argument may be
    /// a batch of m rows.
    fn joint_torques(
        &self,
        py: Python<'_>,
        q: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        gravity_base: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        wrench_front: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        wrench_rear: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    ) -> PyResult<Py<PyAny>> {
        let (q, bq) = rows("q", &q, self.model.nq())?;
        let (g, bg) = rows("gravity_base", &gravity_base, 3)?;
        let (f, bf) = rows("wrench_front", &wrench_front, 6)?;
        let (r, br) = rows("wrench_rear", &wrench_rear, 6)?;
        Ok(shaped(py, self.torques(&q, &g, Some((&f, &r)))?, bq || bg || bf || br))
    }

    /// The joint-space mass matrix M(q), (n, n), by the composite-rigid-body algorithm.
    fn mass_matrix(&self, py: Python<'_>, q: PyArrayLikeDyn<'_, f64, AllowTypeChange>) -> PyResult<Py<PyAny>> {
        let (q, batched) = rows("q", &q, self.model.nq())?;
        if batched {
            return Err(value_error("mass_matrix takes one configuration q of shape (n,)"));
        }
        let mut data = DynamicsData::new(&self.model);
        let m = self.model.mass_matrix(&mut data, q.row(0).to_slice().unwrap_or(&[])).map_err(value_error)?;
        let n = self.model.nq();
        Ok(Array2::from_shape_fn((n, n), |(i, j)| m[(i, j)]).into_pyarray(py).into_any().unbind())
    }

    /// Inverse dynamics (RNEA): the torques M(q) a + C(q, v) v + G(q), N m, in `joint_names`
    /// order, under `gravity_base` (m/s^2, in the thigh frame); the fixed-base convention of
    /// `gravity_torque`. Each argument (n,) / (3,) or a batch of m rows.
    fn inverse_dynamics(
        &self,
        py: Python<'_>,
        q: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        v: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        a: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        gravity_base: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    ) -> PyResult<Py<PyAny>> {
        self.dynamics(py, &q, &v, &a, &gravity_base, "a", |model, data, q, v, a, g, out| {
            model.inverse_dynamics(data, q, v, a, g, out)
        })
    }

    /// Forward dynamics (ABA): the accelerations M(q)^-1 (tau - C(q, v) v - G(q)), rad/s^2 (m/s^2
    /// for prismatic joints), under `gravity_base`. Each argument (n,) / (3,) or a batch of m rows.
    fn forward_dynamics(
        &self,
        py: Python<'_>,
        q: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        v: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        tau: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        gravity_base: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    ) -> PyResult<Py<PyAny>> {
        self.dynamics(py, &q, &v, &tau, &gravity_base, "tau", |model, data, q, v, tau, g, out| {
            model.forward_dynamics(data, q, v, tau, g, out)
        })
    }

    /// The 6 x n Jacobian of `frame` expressed in that frame, rows [linear; angular].
    fn jacobian(&self, py: Python<'_>, frame: &str, q: PyArrayLikeDyn<'_, f64, AllowTypeChange>) -> PyResult<Py<PyAny>> {
        let id = self.model.frame_id(frame).map_err(model_error)?;
        let (q, batched) = rows("q", &q, self.model.nq())?;
        if batched {
            return Err(value_error("jacobian takes one configuration q of shape (n,)"));
        }
        let mut data = KinematicsData::new(&self.model);
        self.model.forward_kinematics(&mut data, q.row(0).to_slice().unwrap_or(&[])).map_err(value_error)?;
        let mut jac = Matrix6xX::zeros(self.model.nq());
        self.model.frame_jacobian(&data, id, &mut jac).map_err(value_error)?;
        let out = Array2::from_shape_fn((6, self.model.nq()), |(i, j)| jac[(i, j)]);
        Ok(out.into_pyarray(py).into_any().unbind())
    }

    /// Placement of `frame` in the thigh frame as a 4 x 4 homogeneous matrix.
    fn frame_placement(&self, py: Python<'_>, frame: &str, q: PyArrayLikeDyn<'_, f64, AllowTypeChange>) -> PyResult<Py<PyAny>> {
        let id = self.model.frame_id(frame).map_err(model_error)?;
        let (q, batched) = rows("q", &q, self.model.nq())?;
        if batched {
            return Err(value_error("frame_placement takes one configuration q of shape (n,)"));
        }
        let mut data = KinematicsData::new(&self.model);
        self.model.forward_kinematics(&mut data, q.row(0).to_slice().unwrap_or(&[])).map_err(value_error)?;
        let h = self.model.frame_placement(&data, id).to_homogeneous();
        let out = Array2::from_shape_fn((4, 4), |(i, j)| h[(i, j)]);
        Ok(out.into_pyarray(py).into_any().unbind())
    }

    /// Eqs 3-6 for one tick: knee flexion (rad), total knee extension moment tau_kf, moment arm,
    /// device torque and knee internal torque tau_hat, for a measured cable tension (N).
    #[pyo3(signature = (q, gravity_base, wrench_front, wrench_rear, cable_force = 0.0, knee_joint = "knee_sagittal"))]
    #[allow(clippy::too_many_arguments)]
    fn knee_state(
        &self,
        q: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        gravity_base: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        wrench_front: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        wrench_rear: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        cable_force: f64,
        knee_joint: &str,
    ) -> PyResult<KneeState> {
        let config = PipelineConfig {
            knee_joint: knee_joint.to_owned(),
            front_frame: self.front_name.clone(),
            rear_frame: self.rear_name.clone(),
            ..PipelineConfig::default()
        };
        let mut pipeline = KneeTorquePipeline::new(self.model.clone(), &config).map_err(pipeline_error)?;
        let one = |name: &str, a: &PyArrayLikeDyn<'_, f64, AllowTypeChange>, w: usize| -> PyResult<Array1<f64>> {
            let (r, batched) = rows(name, a, w)?;
            if batched {
                return Err(value_error(format!("knee_state takes a single {name} of shape ({w},)")));
            }
            Ok(r.index_axis(Axis(0), 0).to_owned())
        };
        let q = one("q", &q, self.model.nq())?;
        let g = one("gravity_base", &gravity_base, 3)?;
        let f = one("wrench_front", &wrench_front, 6)?;
        let r = one("wrench_rear", &wrench_rear, 6)?;
        let input = PipelineInput {
            q: q.as_slice().unwrap_or(&[]),
            gravity_base: Vector3::from_column_slice(g.as_slice().unwrap_or(&[0.0; 3])),
            wrench_front: Wrench::from_column_slice(f.as_slice().unwrap_or(&[0.0; 6])),
            wrench_rear: Wrench::from_column_slice(r.as_slice().unwrap_or(&[0.0; 6])),
            cable_force,
        };
        let s = pipeline.evaluate(&input).map_err(pipeline_error)?;
        Ok(KneeState {
            flexion: s.flexion,
            tau_kf: s.tau_kf,
            moment_arm: s.moment_arm,
            tau_d: s.tau_d,
            tau_hat: s.tau_hat,
        })
    }

    fn __repr__(&self) -> String {
        format!(
            "LegModel(name={:?}, base={:?}, joints={:?}, sensors=({:?}, {:?}))",
            self.model.name(),
            self.model.base_link(),
            self.joint_names(),
            self.front_name,
            self.rear_name
        )
    }
}

fn pipeline_error(e: PipelineError) -> PyErr {
    match e {
        PipelineError::Model(m) => model_error(m),
        other => value_error(other),
    }
}

/// Knee quantities of one tick (eqs 3-6).
#[pyclass(name = "KneeState", module = "exo._exo", frozen, get_all)]
pub struct KneeState {
    /// Knee flexion angle, rad.
    flexion: f64,
    /// Total knee extension moment (eq 3), N m.
    tau_kf: f64,
    /// Tendon moment arm L_a (eq 5), m.
    moment_arm: f64,
    /// Device torque (eq 6), N m.
    tau_d: f64,
    /// Knee internal torque (eq 4), N m.
    tau_hat: f64,
}

#[pymethods]
impl KneeState {
    fn __repr__(&self) -> String {
        format!(
            "KneeState(flexion={:.6}, tau_kf={:.6}, moment_arm={:.6}, tau_d={:.6}, tau_hat={:.6})",
            self.flexion, self.tau_kf, self.moment_arm, self.tau_d, self.tau_hat
        )
    }
}

/// A subject's leg URDF (text) from the template's text and the subject's height (m) and body
/// mass (kg): segment lengths, masses and centres of mass after de Leva (1996).
#[pyfunction]
#[pyo3(signature = (template, *, height, mass))]
fn scale_urdf(template: &str, height: f64, mass: f64) -> PyResult<String> {
    exo_core::scaling::scale_urdf(template, &exo_core::scaling::SubjectBody::new(height, mass)).map_err(value_error)
}

/// Registers `LegModel`, `KneeState` and `scale_urdf` in the top-level module.
pub fn register(_py: Python<'_>, m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyLegModel>()?;
    m.add_class::<KneeState>()?;
    m.add_function(wrap_pyfunction!(scale_urdf, m)?)?;
    Ok(())
}
