//! Bindings of `exo_core::cocontraction` and `exo_core::signal::stiffness` as the submodule
//! `exo._exo._stiffness` (wrapped by the Python module `exo.stiffness`): the stiffness study's
//! co-contraction and command laws, the Rust code itself, on numpy arrays or one sample at a
//! time, and its EMG chain and measures.

use exo_core::cocontraction::{self as cc, CommandStrategy, SampleStatus, StiffnessLaw};
use exo_core::signal;
use numpy::{IntoPyArray, PyArray1};
use pyo3::prelude::*;

use crate::signal::vec1;
use crate::value_error;

/// The law named `name` (`control`, `baseline`, `proportional`, `integral`, with `window_s`
/// for the last; `integral-1s` and `integral-2s` name the study's two).
fn law(name: &str, window_s: Option<f64>) -> PyResult<StiffnessLaw> {
    StiffnessLaw::parse(name, window_s).map_err(value_error)
}

fn status_name(s: SampleStatus) -> &'static str {
    match s {
        SampleStatus::Used => "used",
        SampleStatus::Clamped => "clamped",
        SampleStatus::Rejected => "rejected",
    }
}

/// `co_contraction(flexor, extensor, flexor_rest, flexor_mvcc, extensor_rest, extensor_mvcc)`:
/// per sample, `min` of the two envelopes rest-subtracted and normalised to the maximum voluntary
/// co-contraction (NaN where either sample is not finite).
#[pyfunction]
fn co_contraction<'py>(
    py: Python<'py>,
    flexor: &Bound<'py, PyAny>,
    extensor: &Bound<'py, PyAny>,
    flexor_rest: f64,
    flexor_mvcc: f64,
    extensor_rest: f64,
    extensor_mvcc: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let (f, e) = (vec1(flexor, "flexor")?, vec1(extensor, "extensor")?);
    if f.len() != e.len() {
        return Err(value_error(format!("flexor has {} samples, extensor {}", f.len(), e.len())));
    }
    let pair = cc::CoContraction::new(flexor_rest, flexor_mvcc, extensor_rest, extensor_mvcc).map_err(value_error)?;
    Ok(f.iter().zip(&e).map(|(&a, &b)| pair.of(a, b)).collect::<Vec<f64>>().into_pyarray(py))
}

/// `running_mean(x, window)`: the mean of the last `window` samples at each sample (of fewer
/// until the window has filled), as the Integral laws keep it.
#[pyfunction]
fn running_mean<'py>(py: Python<'py>, x: &Bound<'py, PyAny>, window: usize) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let x = vec1(x, "x")?;
    if let Some(k) = x.iter().position(|v| !v.is_finite()) {
        return Err(value_error(format!("x[{k}] is {}, not finite", x[k])));
    }
    let mut m = cc::RunningMean::new(window).map_err(value_error)?;
    Ok(x.iter().map(|&v| m.push(v)).collect::<Vec<f64>>().into_pyarray(py))
}

/// A law's run over samples as Python gets it: scales, the co-contractions used, statuses.
type Commanded<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>, Vec<&'static str>);

/// `command(law, c, threshold=0.25, rate_hz=100.0, window_s=None)`: the law run over the
/// co-contraction samples `c`; `(scale, co_contraction, status)` per sample, the status
/// `"used"`, `"clamped"` or `"rejected"`.
#[pyfunction]
#[pyo3(signature = (law_name, c, threshold = cc::PAPER_THRESHOLD, rate_hz = cc::PAPER_RATE_HZ, window_s = None))]
fn command<'py>(
    py: Python<'py>,
    law_name: &str,
    c: &Bound<'py, PyAny>,
    threshold: f64,
    rate_hz: f64,
    window_s: Option<f64>,
) -> PyResult<Commanded<'py>> {
    let c = vec1(c, "c")?;
    let mut s = CommandStrategy::new(law(law_name, window_s)?, threshold, rate_hz).map_err(value_error)?;
    let (mut scale, mut used, mut status) =
        (Vec::with_capacity(c.len()), Vec::with_capacity(c.len()), Vec::with_capacity(c.len()));
    for &x in &c {
        let out = s.step(x);
        scale.push(out.scale);
        used.push(out.co_contraction);
        status.push(status_name(out.status));
    }
    Ok((scale.into_pyarray(py), used.into_pyarray(py), status))
}

/// `study_band(fs=1000.0)`: the study's "20-500 Hz" band as SOS (the 20 Hz high-pass where 500 Hz
/// is at or above Nyquist), 2nd order, to be run forward and backward.
#[pyfunction]
#[pyo3(signature = (fs = signal::stiffness::STUDY_FS_HZ))]
fn study_band<'py>(py: Python<'py>, fs: f64) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
    let sos = signal::stiffness::study_band(fs).map_err(value_error)?;
    let rows: Vec<Vec<f64>> = sos.sections().iter().map(|s| s.to_vec()).collect();
    numpy::PyArray2::from_vec2(py, &rows).map_err(value_error)
}

/// `envelope_100hz(raw, fs=1000.0)`: the study's band (zero lag), rectification, the 5 Hz
/// low-pass (zero lag) and every `fs / 100`-th sample.
#[pyfunction]
#[pyo3(signature = (raw, fs = signal::stiffness::STUDY_FS_HZ))]
fn envelope_100hz<'py>(py: Python<'py>, raw: &Bound<'py, PyAny>, fs: f64) -> PyResult<Bound<'py, PyArray1<f64>>> {
    Ok(signal::stiffness::envelope_100hz(&vec1(raw, "raw")?, fs).map_err(value_error)?.into_pyarray(py))
}

/// `task_error(wrist, target)`: the RMS of their difference (Sec. 2.4).
#[pyfunction]
fn task_error(wrist: &Bound<'_, PyAny>, target: &Bound<'_, PyAny>) -> PyResult<f64> {
    signal::stiffness::task_error(&vec1(wrist, "wrist")?, &vec1(target, "target")?).map_err(value_error)
}

/// `metabolic_cost(m_ecr, m_fcr)`: `sum(m_ECR^2 + m_FCR^2)` (Sec. 2.5).
#[pyfunction]
fn metabolic_cost(m_ecr: &Bound<'_, PyAny>, m_fcr: &Bound<'_, PyAny>) -> PyResult<f64> {
    signal::stiffness::metabolic_cost(&vec1(m_ecr, "m_ecr")?, &vec1(m_fcr, "m_fcr")?).map_err(value_error)
}

/// `median_frequency_of(raw, fs=1000.0)`: the band, the Welch PSD of 1 s segments with 0.5 s
/// overlap, the median frequency in 20-500 Hz (Sec. 2.7).
#[pyfunction]
#[pyo3(signature = (raw, fs = signal::stiffness::STUDY_FS_HZ))]
fn median_frequency_of(raw: &Bound<'_, PyAny>, fs: f64) -> PyResult<f64> {
    signal::stiffness::median_frequency_of(&vec1(raw, "raw")?, fs).map_err(value_error)
}

/// `regression_slope(y)`: the least-squares slope of `y` over 1, 2, ... (the median frequency
/// over the repetitions).
#[pyfunction]
fn regression_slope(y: &Bound<'_, PyAny>) -> PyResult<f64> {
    signal::stiffness::regression_slope(&vec1(y, "y")?).map_err(value_error)
}

/// One law, a sample at a time, as a device runs it.
#[pyclass(name = "CommandStrategy", module = "exo._exo._stiffness")]
struct PyCommandStrategy {
    inner: CommandStrategy,
}

#[pymethods]
impl PyCommandStrategy {
    #[new]
    #[pyo3(signature = (law_name, threshold = cc::PAPER_THRESHOLD, rate_hz = cc::PAPER_RATE_HZ, window_s = None))]
    fn new(law_name: &str, threshold: f64, rate_hz: f64, window_s: Option<f64>) -> PyResult<Self> {
        Ok(Self { inner: CommandStrategy::new(law(law_name, window_s)?, threshold, rate_hz).map_err(value_error)? })
    }

    /// One co-contraction sample in: `(scale, co_contraction, status)`.
    fn step(&mut self, c: f64) -> (f64, f64, &'static str) {
        let out = self.inner.step(c);
        (out.scale, out.co_contraction, status_name(out.status))
    }

    /// Back to the start.
    fn reset(&mut self) {
        self.inner.reset();
    }

    /// The study's name of the law.
    #[getter]
    fn name(&self) -> &'static str {
        self.inner.law().name()
    }

    /// The integral window, samples (None for the other laws).
    #[getter]
    fn window(&self) -> Option<usize> {
        self.inner.window()
    }
}

/// Creates the submodule `_stiffness` and adds it to `parent`.
pub fn register(py: Python<'_>, parent: &Bound<'_, PyModule>) -> PyResult<()> {
    let m = PyModule::new(py, "_stiffness")?;
    m.add_function(wrap_pyfunction!(co_contraction, &m)?)?;
    m.add_function(wrap_pyfunction!(running_mean, &m)?)?;
    m.add_function(wrap_pyfunction!(command, &m)?)?;
    m.add_function(wrap_pyfunction!(study_band, &m)?)?;
    m.add_function(wrap_pyfunction!(envelope_100hz, &m)?)?;
    m.add_function(wrap_pyfunction!(task_error, &m)?)?;
    m.add_function(wrap_pyfunction!(metabolic_cost, &m)?)?;
    m.add_function(wrap_pyfunction!(median_frequency_of, &m)?)?;
    m.add_function(wrap_pyfunction!(regression_slope, &m)?)?;
    m.add_class::<PyCommandStrategy>()?;
    m.add("PAPER_THRESHOLD", cc::PAPER_THRESHOLD)?;
    m.add("PAPER_RATE_HZ", cc::PAPER_RATE_HZ)?;
    m.add("MAX_CO_CONTRACTION", cc::MAX_CO_CONTRACTION)?;
    parent.add_submodule(&m)?;
    Ok(())
}
