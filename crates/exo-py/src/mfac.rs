//! Bindings of `exo_mfac` (eqs 19-30): the MFAC controller and the baseline laws, in the
//! submodule `exo._exo._mfac` (re-exported by `exo.mfac`).

use exo_mfac::{
    AssistanceInput, AssistanceLaw, AssistanceStatus, ConstantFraction, ForceLimits, Mfac,
    MfacSettings, MfacSettingsBuilder, NoAssistance, TaylorOrder,
};
use exo_core::knee::MomentArm;
use numpy::{AllowTypeChange, PyArray1, PyArrayLike1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use crate::value_error;


fn count(field: &str, value: i64, min: i64) -> PyResult<i64> {
    if value < min {
        Err(PyValueError::new_err(format!("MFAC setting {field} must be an integer >= {min}, got {value}")))
    } else {
        Ok(value)
    }
}

/// Run `f` on the inputs of one tick, converted from Python (theta in degrees -> radians; the
/// torque history borrowed when contiguous, copied otherwise).
fn with_tick<R>(
    v: f64,
    e: f64,
    tau_hat: f64,
    tau_history: &PyArrayLike1<'_, f64, AllowTypeChange>,
    theta_deg: f64,
    f_prev: f64,
    f: impl FnOnce(&AssistanceInput<'_>) -> R,
) -> R {
    let copied: Vec<f64>;
    let hist = match tau_history.as_slice() {
        Ok(h) => h,
        Err(_) => {
            copied = tau_history.as_array().iter().copied().collect();
            &copied
        }
    };
    f(&AssistanceInput { v, e, tau_hat, tau_history: hist, theta_rad: theta_deg.to_radians(), f_prev })
}

/// The MFAC defaults: `MfacSettingsBuilder::default()`, the one place they are set.
fn defaults() -> MfacSettingsBuilder {
    MfacSettingsBuilder::default()
}

/// The MFAC of eqs 19-30 (Gauss-Newton QPs: an active-set method, Clarabel when that is not
/// certified). All settings keyword-only; c_f and m_th are required, every other one omitted
/// takes the MfacSettingsBuilder default (listed in exo/mfac.pyi).
#[pyclass(name = "Mfac", module = "exo.mfac")]
struct PyMfac {
    inner: Mfac,
}

#[pymethods]
impl PyMfac {
    #[new]
    #[pyo3(signature = (*, c_f, m_th, horizon = defaults().horizon as i64, dt = defaults().dt,
        r = defaults().r, v_m = defaults().v_m, w_r = defaults().w_r, w = defaults().w,
        p_max = defaults().p_max, f_min = defaults().f_min, f_max = defaults().f_max,
        df_max = defaults().df_max, history_len = None,
        taylor_order = i64::from(defaults().taylor_order.as_u8()), tau_dot_clip = None,
        tau_ddot_clip = None, activation_floor = defaults().activation_floor,
        max_iterations = i64::from(defaults().max_iterations),
        step_tolerance = defaults().step_tolerance, qp_tolerance = defaults().qp_tolerance,
        qp_max_iter = i64::from(defaults().qp_max_iter), polish = defaults().polish,
        warm_active_set = defaults().warm_active_set, active_set = defaults().active_set))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        c_f: f64,
        m_th: f64,
        horizon: i64,
        dt: f64,
        r: f64,
        v_m: f64,
        w_r: f64,
        w: f64,
        p_max: f64,
        f_min: f64,
        f_max: f64,
        df_max: f64,
        history_len: Option<i64>,
        taylor_order: i64,
        tau_dot_clip: Option<f64>,
        tau_ddot_clip: Option<f64>,
        activation_floor: f64,
        max_iterations: i64,
        step_tolerance: f64,
        qp_tolerance: f64,
        qp_max_iter: i64,
        polish: bool,
        warm_active_set: bool,
        active_set: bool,
    ) -> PyResult<Self> {
        let taylor_order = match taylor_order {
            1 => TaylorOrder::First,
            2 => TaylorOrder::Second,
            other => {
                return Err(PyValueError::new_err(format!(
                    "MFAC setting taylor_order must be 1 or 2, got {other}"
                )));
            }
        };
        let history_len = match history_len {
            Some(h) => Some(count("history_len", h, 0)? as usize),
            None => None,
        };
        let u32_count = |field, v: i64| -> PyResult<u32> {
            let v = count(field, v, 0)?;
            u32::try_from(v).map_err(|_| PyValueError::new_err(format!("MFAC setting {field} is too large, got {v}")))
        };
        let settings = MfacSettings::builder()
            .c_f(c_f)
            .m_th(m_th)
            .horizon(count("horizon", horizon, 0)? as usize)
            .dt(dt)
            .r(r)
            .v_m(v_m)
            .w_r(w_r)
            .w(w)
            .p_max(p_max)
            .f_min(f_min)
            .f_max(f_max)
            .df_max(df_max)
            .history_len(history_len)
            .taylor_order(taylor_order)
            .tau_dot_clip(tau_dot_clip)
            .tau_ddot_clip(tau_ddot_clip)
            .activation_floor(activation_floor)
            .max_iterations(u32_count("max_iterations", max_iterations)?)
            .step_tolerance(step_tolerance)
            .qp_tolerance(qp_tolerance)
            .qp_max_iter(u32_count("qp_max_iter", qp_max_iter)?)
            .polish(polish)
            .warm_active_set(warm_active_set)
            .active_set(active_set)
            .build()
            .map_err(value_error)?;
        Ok(Self { inner: Mfac::new(settings).map_err(value_error)? })
    }

    /// One tick: V_c, E_c, tau_hat (N*m), the logged knee torque (oldest first, current last),
    /// the knee angle in degrees and the previous force (N). Never raises for bad values: the
    /// result's status says what happened, and the force is always within the limits.
    #[pyo3(signature = (*, v, e, tau_hat, tau_history, theta_deg, f_prev))]
    fn solve(
        &mut self,
        v: f64,
        e: f64,
        tau_hat: f64,
        tau_history: PyArrayLike1<'_, f64, AllowTypeChange>,
        theta_deg: f64,
        f_prev: f64,
    ) -> MfacResult {
        let out = with_tick(v, e, tau_hat, &tau_history, theta_deg, f_prev, |input| self.inner.solve(input));
        MfacResult {
            f_ref: out.f_ref,
            status_value: out.status,
            iterations: out.iterations,
            qp_iterations: out.qp_iterations,
            certified: out.certified,
            path: out.path.as_str(),
            active_set_iterations: out.active_set_iterations,
            cost: out.cost,
            force: Horizon(self.inner.forces().to_vec()),
            p: Horizon(self.inner.p().to_vec()),
            v_pred: Horizon(self.inner.v_pred().to_vec()),
            tau_pred: Horizon(self.inner.torque_pred().to_vec()),
            mode: self.inner.mode().map(|m| m.as_str()),
            f_prev_used: self.inner.f_prev_used(),
        }
    }

    /// Forget the previous horizon (used as the first linearisation point).
    fn reset(&mut self) {
        self.inner.reset();
    }

    /// Horizon N.
    #[getter]
    fn horizon(&self) -> usize {
        self.inner.settings().horizon()
    }
}

/// Values over the horizon, given to Python as a new float64 array on each access (so a
/// caller's changes to one never reach the result or another caller).
struct Horizon(Vec<f64>);

impl<'py> IntoPyObject<'py> for &Horizon {
    type Target = PyArray1<f64>;
    type Output = Bound<'py, PyArray1<f64>>;
    type Error = std::convert::Infallible;

    fn into_pyobject(self, py: Python<'py>) -> Result<Self::Output, Self::Error> {
        Ok(PyArray1::from_slice(py, &self.0))
    }
}

/// The result of one MFAC tick.
#[pyclass(name = "MfacResult", module = "exo.mfac", frozen)]
struct MfacResult {
    #[pyo3(get)]
    f_ref: f64,
    status_value: AssistanceStatus,
    #[pyo3(get)]
    iterations: u32,
    #[pyo3(get)]
    qp_iterations: u32,
    #[pyo3(get)]
    certified: bool,
    #[pyo3(get)]
    path: &'static str,
    #[pyo3(get)]
    active_set_iterations: u32,
    #[pyo3(get)]
    cost: Option<f64>,
    /// Forces over the horizon, N.
    #[pyo3(get)]
    force: Horizon,
    /// Assistance levels over the horizon.
    #[pyo3(get)]
    p: Horizon,
    /// Predicted fatigue index over the horizon.
    #[pyo3(get)]
    v_pred: Horizon,
    /// Predicted knee torque over the horizon (eq 21), N*m.
    #[pyo3(get)]
    tau_pred: Horizon,
    #[pyo3(get)]
    mode: Option<&'static str>,
    #[pyo3(get)]
    f_prev_used: f64,
}

#[pymethods]
impl MfacResult {
    /// Short status name.
    #[getter]
    fn status(&self) -> &'static str {
        self.status_value.as_str()
    }
    /// The status with its detail.
    #[getter]
    fn status_detail(&self) -> String {
        self.status_value.to_string()
    }
    fn __repr__(&self) -> String {
        format!(
            "MfacResult(f_ref={}, status={:?}, iterations={}, cost={:?})",
            self.f_ref,
            self.status_value.to_string(),
            self.iterations,
            self.cost
        )
    }
}

/// Output of a baseline law: the force reference and the status.
#[pyclass(name = "LawResult", module = "exo.mfac", frozen)]
struct LawResult {
    #[pyo3(get)]
    f_ref: f64,
    #[pyo3(get)]
    status: &'static str,
    #[pyo3(get)]
    status_detail: String,
}

#[pymethods]
impl LawResult {
    fn __repr__(&self) -> String {
        format!("LawResult(f_ref={}, status={:?})", self.f_ref, self.status_detail)
    }
}

fn law_result(out: exo_mfac::AssistanceOutput) -> LawResult {
    LawResult { f_ref: out.f_ref, status: out.status.as_str(), status_detail: out.status.to_string() }
}

/// The base class of the baseline laws: one `step` for all of them.
#[pyclass(name = "BaselineLaw", module = "exo.mfac", subclass)]
struct PyBaselineLaw {
    inner: Box<dyn AssistanceLaw + Send + Sync>,
}

#[pymethods]
impl PyBaselineLaw {
    /// One tick (same arguments as `Mfac.solve`).
    #[pyo3(signature = (*, v, e, tau_hat, tau_history, theta_deg, f_prev))]
    fn step(
        &mut self,
        v: f64,
        e: f64,
        tau_hat: f64,
        tau_history: PyArrayLike1<'_, f64, AllowTypeChange>,
        theta_deg: f64,
        f_prev: f64,
    ) -> LawResult {
        law_result(with_tick(v, e, tau_hat, &tau_history, theta_deg, f_prev, |input| self.inner.step(input)))
    }
}

fn baseline(law: impl AssistanceLaw + Send + Sync + 'static) -> PyClassInitializer<PyBaselineLaw> {
    PyClassInitializer::from(PyBaselineLaw { inner: Box::new(law) })
}

/// Baseline: pretension only, within the limits.
#[pyclass(name = "NoAssistance", module = "exo.mfac", extends = PyBaselineLaw)]
struct PyNoAssistance;

#[pymethods]
impl PyNoAssistance {
    #[new]
    #[pyo3(signature = (*, f_min = 5.0, f_max = 180.0, df_max = 10.0))]
    fn new(f_min: f64, f_max: f64, df_max: f64) -> PyResult<PyClassInitializer<Self>> {
        let limits = ForceLimits::new(f_min, f_max, df_max).map_err(value_error)?;
        Ok(baseline(NoAssistance::new(limits)).add_subclass(Self))
    }
}

/// Baseline: a constant fraction of the knee torque, F = fraction * tau_kf / L_a(theta).
#[pyclass(name = "ConstantFraction", module = "exo.mfac", extends = PyBaselineLaw)]
struct PyConstantFraction;

#[pymethods]
impl PyConstantFraction {
    #[new]
    #[pyo3(signature = (*, fraction = 0.15, f_min = 5.0, f_max = 180.0, df_max = 10.0))]
    fn new(fraction: f64, f_min: f64, f_max: f64, df_max: f64) -> PyResult<PyClassInitializer<Self>> {
        let limits = ForceLimits::new(f_min, f_max, df_max).map_err(value_error)?;
        let law = ConstantFraction::new(limits, fraction, MomentArm::default()).map_err(value_error)?;
        Ok(baseline(law).add_subclass(Self))
    }
}

/// Create the submodule `_mfac` and add it to the native module.
pub fn register(py: Python<'_>, parent: &Bound<'_, PyModule>) -> PyResult<()> {
    let m = PyModule::new(py, "_mfac")?;
    m.add_class::<PyMfac>()?;
    m.add_class::<MfacResult>()?;
    m.add_class::<LawResult>()?;
    m.add_class::<PyBaselineLaw>()?;
    m.add_class::<PyNoAssistance>()?;
    m.add_class::<PyConstantFraction>()?;
    parent.add_submodule(&m)?;
    Ok(())
}
