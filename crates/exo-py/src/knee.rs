//! Bindings of the knee pipeline (eqs 4-6) and the fatigue model (eqs 8-10) of `exo_core`,
//! registered directly in the top-level module `exo._exo` (re-exported as `exo.moment_arm`,
//! `exo.internal_knee_torque`, `exo.FatigueModel`, `exo.calibrate_cf`).

use exo_core::fatigue::{self, FatigueParams};
use exo_core::knee::MomentArm;
use numpy::{AllowTypeChange, IntoPyArray, PyArrayLikeDyn, PyUntypedArray};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use crate::value_error;


/// Tendon moment arm L_a (m) of eq 5 at knee flexion `theta_deg` in DEGREES, the angle clamped
/// to the fitted range 0..120 deg. Accepts a float (returns a float) or an array-like (returns a
/// float64 array of the same shape). ValueError for a non-finite angle.
#[pyfunction]
fn moment_arm(py: Python<'_>, theta_deg: &Bound<'_, PyAny>) -> PyResult<Py<PyAny>> {
    let la = MomentArm::default();
    if !theta_deg.is_instance_of::<PyUntypedArray>()
        && let Ok(t) = theta_deg.extract::<f64>()
    {
        let v = la.at_deg(t).map_err(value_error)?;
        return Ok(v.into_pyobject(py)?.into_any().unbind());
    }
    let arr: PyArrayLikeDyn<'_, f64, AllowTypeChange> = theta_deg.extract()?;
    let view = arr.as_array();
    let mut out = view.to_owned();
    for (o, &t) in out.iter_mut().zip(view.iter()) {
        *o = la.at_deg(t).map_err(value_error)?;
    }
    Ok(out.into_pyarray(py).into_any().unbind())
}

/// Knee internal torque tau_kf - F_lc * L_a(theta) (eqs 4, 6), N*m, with the knee flexion
/// angle in DEGREES. ValueError for non-finite inputs.
#[pyfunction]
fn internal_knee_torque(tau_kf: f64, f_lc: f64, theta_deg: f64) -> PyResult<f64> {
    MomentArm::default().internal_knee_torque_deg(tau_kf, f_lc, theta_deg).map_err(value_error)
}

/// C_F (s) by eq 10 from endurance trials: the mean of -m_ref * t_end / ln(1 - v_end).
#[pyfunction]
#[pyo3(signature = (m_ref, t_end, v_end = fatigue::DEFAULT_V_END))]
fn calibrate_cf(m_ref: Vec<f64>, t_end: Vec<f64>, v_end: f64) -> PyResult<f64> {
    if m_ref.len() != t_end.len() {
        return Err(PyValueError::new_err(format!(
            "m_ref and t_end must have the same length, got {} and {}",
            m_ref.len(),
            t_end.len()
        )));
    }
    let trials: Vec<(f64, f64)> = m_ref.into_iter().zip(t_end).collect();
    fatigue::calibrate_cf_with_v_end(&trials, v_end).map_err(value_error)
}

/// The fatigue state machine of eq 8 (exact exponential steps).
#[pyclass(name = "FatigueModel", module = "exo._exo")]
struct PyFatigueModel {
    inner: fatigue::FatigueModel,
}

#[pymethods]
impl PyFatigueModel {
    /// `FatigueModel(c_f, r, m_th)` as the paper writes eq 8; `r` defaults to 0.5, the value the
    /// paper takes from Peternel et al. `m_th` has no default: it is the task's activation
    /// threshold.
    #[new]
    #[pyo3(signature = (c_f, r = fatigue::DEFAULT_RECOVERY_RATE, m_th = None))]
    fn new(c_f: f64, r: f64, m_th: Option<f64>) -> PyResult<Self> {
        let m_th = m_th.ok_or_else(|| {
            PyValueError::new_err("m_th (the activation threshold M_th of eq 8) is required")
        })?;
        let params = FatigueParams::new(c_f, r, m_th).map_err(value_error)?;
        Ok(Self { inner: fatigue::FatigueModel::new(params) })
    }

    /// Advance by `dt` s with activation `e` in [0, 1] (exact step of eq 8); returns the new V.
    fn step(&mut self, e: f64, dt: f64) -> PyResult<f64> {
        self.inner.step(e, dt).map_err(value_error)
    }

    /// Advance by `dt` s with the forward-Euler step of eqs 19-20; returns the new V.
    fn step_euler(&mut self, e: f64, dt: f64) -> PyResult<f64> {
        self.inner.step_euler(e, dt).map_err(value_error)
    }

    /// Set V (in [0, 1)) and the mode to recovery.
    #[pyo3(signature = (v = 0.0))]
    fn reset(&mut self, v: f64) -> PyResult<()> {
        self.inner.reset(v).map_err(value_error)
    }

    /// The fatigue index V in [0, 1).
    #[getter]
    fn v(&self) -> f64 {
        self.inner.v()
    }

    /// "fatigue" or "recovery": the branch of eq 8 used by the last step.
    #[getter]
    fn mode(&self) -> &'static str {
        self.inner.mode().as_str()
    }

    /// C_F, s.
    #[getter]
    fn c_f(&self) -> f64 {
        self.inner.params().c_f()
    }

    /// Recovery rate R.
    #[getter]
    fn r(&self) -> f64 {
        self.inner.params().r()
    }

    /// Activation threshold M_th.
    #[getter]
    fn m_th(&self) -> f64 {
        self.inner.params().m_th()
    }

    fn __repr__(&self) -> String {
        let p = self.inner.params();
        format!(
            "FatigueModel(c_f={}, r={}, m_th={}; v={}, mode={:?})",
            p.c_f(),
            p.r(),
            p.m_th(),
            self.inner.v(),
            self.inner.mode().as_str()
        )
    }
}

/// Add the knee and fatigue functions to the top-level native module.
pub fn register(_py: Python<'_>, m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(moment_arm, m)?)?;
    m.add_function(wrap_pyfunction!(internal_knee_torque, m)?)?;
    m.add_function(wrap_pyfunction!(calibrate_cf, m)?)?;
    m.add_class::<PyFatigueModel>()?;
    Ok(())
}
