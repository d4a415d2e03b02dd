//! Bindings of `exo_core::signal` as the submodule `exo._exo._signal` (re-exported as
//! `exo.signal`), under SciPy's names and argument order where SciPy has the function.
//!
//! Arrays: any array-like convertible to float64 is accepted; a wrong number of dimensions is a
//! ValueError naming the argument and its shape. Errors of the Rust core become ValueError with
//! the Rust message.

use exo_core::signal::{self, Band, Phase, Sos};
use numpy::{
    AllowTypeChange, IntoPyArray, PyArray2, PyArrayLikeDyn, PyUntypedArray, PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use crate::value_error;


fn shape_of(a: &PyArrayLikeDyn<'_, f64, AllowTypeChange>) -> String {
    let dims: Vec<String> = a.shape().iter().map(|d| d.to_string()).collect();
    if dims.len() == 1 {
        format!("({},)", dims[0])
    } else {
        format!("({})", dims.join(", "))
    }
}

/// A 1-D float64 vector from any array-like; ValueError names `name` and the shape otherwise.
pub(crate) fn vec1(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<f64>> {
    let arr: PyArrayLikeDyn<'_, f64, AllowTypeChange> = obj
        .extract()
        .map_err(|e| PyValueError::new_err(format!("{name} must be a 1-D array of floats: {e}")))?;
    if arr.ndim() != 1 {
        return Err(PyValueError::new_err(format!(
            "{name} must be 1-D, got an array of shape {}",
            shape_of(&arr)
        )));
    }
    Ok(arr.as_array().iter().copied().collect())
}

/// An SOS cascade from an (n_sections, 6) array-like, as SciPy's `butter(..., output='sos')`.
fn sos_from(obj: &Bound<'_, PyAny>) -> PyResult<Sos> {
    let arr: PyArrayLikeDyn<'_, f64, AllowTypeChange> = obj.extract().map_err(|e| {
        PyValueError::new_err(format!(
            "sos must be an (n_sections, 6) array of floats: {e}"
        ))
    })?;
    if arr.ndim() != 2 || arr.shape()[1] != 6 {
        return Err(PyValueError::new_err(format!(
            "sos must have shape (n_sections, 6), got {}",
            shape_of(&arr)
        )));
    }
    // Row-major traversal of the (n, 6) view, whatever the memory layout.
    let flat: Vec<f64> = arr.as_array().iter().copied().collect();
    Sos::from_flat(&flat).map_err(value_error)
}

fn sos_array<'py>(py: Python<'py>, rows: &[[f64; 6]]) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let v: Vec<Vec<f64>> = rows.iter().map(|r| r.to_vec()).collect();
    PyArray2::from_vec2(py, &v).map_err(value_error)
}

fn state_array<'py>(py: Python<'py>, rows: &[[f64; 2]]) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let v: Vec<Vec<f64>> = rows.iter().map(|r| r.to_vec()).collect();
    PyArray2::from_vec2(py, &v).map_err(value_error)
}

fn state_from(obj: &Bound<'_, PyAny>) -> PyResult<Vec<[f64; 2]>> {
    let arr: PyArrayLikeDyn<'_, f64, AllowTypeChange> = obj.extract().map_err(|e| {
        PyValueError::new_err(format!(
            "zi must be an (n_sections, 2) array of floats: {e}"
        ))
    })?;
    if arr.ndim() != 2 || arr.shape()[1] != 2 {
        return Err(PyValueError::new_err(format!(
            "zi must have shape (n_sections, 2), got {}",
            shape_of(&arr)
        )));
    }
    let flat: Vec<f64> = arr.as_array().iter().copied().collect();
    Ok(flat.chunks_exact(2).map(|c| [c[0], c[1]]).collect())
}

/// Parses SciPy's `btype` names and `Wn` (a float, or two floats for band filters).
fn band_from(wn: &Bound<'_, PyAny>, btype: &str) -> PyResult<Band> {
    let kind = match btype.to_ascii_lowercase().as_str() {
        "lowpass" | "low" | "lp" | "l" => "low",
        "highpass" | "high" | "hp" | "h" => "high",
        "bandpass" | "band" | "pass" | "bp" => "bandpass",
        "bandstop" | "stop" | "bands" | "bs" => "bandstop",
        _ => {
            return Err(PyValueError::new_err(format!(
                "btype = '{btype}' is invalid: must be one of 'lowpass', 'highpass', 'bandpass', 'bandstop'"
            )));
        }
    };
    let edges: Vec<f64> = if !wn.is_instance_of::<PyUntypedArray>() && wn.extract::<f64>().is_ok() {
        vec![wn.extract::<f64>()?]
    } else {
        let arr: PyArrayLikeDyn<'_, f64, AllowTypeChange> = wn.extract().map_err(|e| {
            PyValueError::new_err(format!("Wn must be a float or a pair of floats: {e}"))
        })?;
        if arr.ndim() > 1 {
            return Err(PyValueError::new_err(format!(
                "Wn must be a float or a pair of floats, got an array of shape {}",
                shape_of(&arr)
            )));
        }
        arr.as_array().iter().copied().collect()
    };
    match (kind, edges.as_slice()) {
        ("low", [w]) => Ok(Band::LowPass(*w)),
        ("high", [w]) => Ok(Band::HighPass(*w)),
        ("bandpass", [lo, hi]) => Ok(Band::BandPass(*lo, *hi)),
        ("bandstop", [lo, hi]) => Ok(Band::BandStop(*lo, *hi)),
        ("low" | "high", _) => Err(PyValueError::new_err(format!(
            "Wn must be a single critical frequency for btype = '{btype}', got {} values",
            edges.len()
        ))),
        _ => Err(PyValueError::new_err(format!(
            "Wn must be [low, high] for btype = '{btype}', got {} values",
            edges.len()
        ))),
    }
}

/// `scipy.signal.butter(N, Wn, btype, fs=fs, output='sos')`: a digital Butterworth filter as an
/// (n_sections, 6) SOS array.
#[pyfunction]
#[pyo3(signature = (N, Wn, btype = "low", fs = None))]
#[allow(non_snake_case)]
fn butter<'py>(
    py: Python<'py>,
    N: i64,
    Wn: &Bound<'py, PyAny>,
    btype: &str,
    fs: Option<f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let order = usize::try_from(N).map_err(|_| {
        PyValueError::new_err(format!(
            "filter order N must satisfy 1 <= N <= {}, got {N}",
            signal::MAX_ORDER
        ))
    })?;
    let band = band_from(Wn, btype)?;
    let sos = signal::butter(order, band, fs).map_err(value_error)?;
    sos_array(py, sos.sections())
}

/// `scipy.signal.sosfilt(sos, x, zi=None)`: causal filtering; with `zi`, returns `(y, zf)`.
#[pyfunction]
#[pyo3(signature = (sos, x, zi = None))]
fn sosfilt<'py>(
    py: Python<'py>,
    sos: &Bound<'py, PyAny>,
    x: &Bound<'py, PyAny>,
    zi: Option<&Bound<'py, PyAny>>,
) -> PyResult<Py<PyAny>> {
    let sos = sos_from(sos)?;
    let mut y = vec1(x, "x")?;
    match zi {
        None => {
            signal::SosFilter::new(&sos)
                .process_in_place(&mut y)
                .map_err(value_error)?;
            Ok(y.into_pyarray(py).into_any().unbind())
        }
        Some(zi) => {
            let zi = state_from(zi)?;
            let mut f = signal::SosFilter::with_state(&sos, &zi).map_err(value_error)?;
            f.process_in_place(&mut y).map_err(value_error)?;
            let zf = state_array(py, f.state())?;
            Ok((y.into_pyarray(py), zf)
                .into_pyobject(py)?
                .into_any()
                .unbind())
        }
    }
}

/// `scipy.signal.sosfilt_zi(sos)`: the (n_sections, 2) steady state for a unit step.
#[pyfunction]
fn sosfilt_zi<'py>(
    py: Python<'py>,
    sos: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let zi = signal::sosfilt_zi(&sos_from(sos)?).map_err(value_error)?;
    state_array(py, &zi)
}

/// `scipy.signal.sosfiltfilt(sos, x)` with SciPy's default odd padding of length 3 * ntaps.
#[pyfunction]
fn sosfiltfilt<'py>(
    py: Python<'py>,
    sos: &Bound<'py, PyAny>,
    x: &Bound<'py, PyAny>,
) -> PyResult<Py<PyAny>> {
    let y = signal::sosfiltfilt(&sos_from(sos)?, &vec1(x, "x")?).map_err(value_error)?;
    Ok(y.into_pyarray(py).into_any().unbind())
}

/// `scipy.signal.welch(x, fs, nperseg=, noverlap=)` with SciPy's defaults; returns `(f, Pxx)`.
/// `nperseg=None` means `min(256, len(x))`; an explicit `nperseg > len(x)` is a ValueError.
#[pyfunction]
#[pyo3(signature = (x, fs = 1.0, nperseg = None, noverlap = None))]
fn welch<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    fs: f64,
    nperseg: Option<i64>,
    noverlap: Option<i64>,
) -> PyResult<Py<PyAny>> {
    let x = vec1(x, "x")?;
    if x.is_empty() {
        return Err(PyValueError::new_err(
            "x is empty; welch needs at least one sample",
        ));
    }
    let count = |name: &str, v: i64| {
        usize::try_from(v)
            .map_err(|_| PyValueError::new_err(format!("{name} = {v} is invalid: must be >= 0")))
    };
    let nperseg = match nperseg {
        Some(v) => count("nperseg", v)?,
        None => x.len().min(256),
    };
    let noverlap = noverlap.map(|v| count("noverlap", v)).transpose()?;
    let psd = signal::welch(&x, fs, nperseg, noverlap).map_err(value_error)?;
    Ok((
        psd.frequencies.into_pyarray(py),
        psd.density.into_pyarray(py),
    )
        .into_pyobject(py)?
        .into_any()
        .unbind())
}

/// Median frequency of a PSD `(f, pxx)` within `band = (f1, f2)` (inclusive; default all bins):
/// trapezoidal cumulative power, linear interpolation inside the bin where it crosses one half.
#[pyfunction]
#[pyo3(signature = (f, pxx, band = None))]
fn median_frequency(
    f: &Bound<'_, PyAny>,
    pxx: &Bound<'_, PyAny>,
    band: Option<(f64, f64)>,
) -> PyResult<f64> {
    signal::median_frequency(&vec1(f, "f")?, &vec1(pxx, "pxx")?, band).map_err(value_error)
}

/// Full-wave rectification `|x|`.
#[pyfunction]
fn rectify<'py>(py: Python<'py>, x: &Bound<'py, PyAny>) -> PyResult<Py<PyAny>> {
    let y = signal::rectify(&vec1(x, "x")?).map_err(value_error)?;
    Ok(y.into_pyarray(py).into_any().unbind())
}

/// Envelope: rectify, then a Butterworth low-pass of `order` at `cutoff` Hz (default the
/// paper's 2nd-order 1 Hz), zero-phase (`sosfiltfilt`) or causal (`sosfilt` from rest).
#[pyfunction]
#[pyo3(signature = (x, fs, cutoff = 1.0, order = 2, *, zero_phase = true))]
fn envelope<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    fs: f64,
    cutoff: f64,
    order: i64,
    zero_phase: bool,
) -> PyResult<Py<PyAny>> {
    let order = usize::try_from(order).map_err(|_| {
        PyValueError::new_err(format!(
            "filter order N must satisfy 1 <= N <= {}, got {order}",
            signal::MAX_ORDER
        ))
    })?;
    let lowpass = signal::butter(order, Band::LowPass(cutoff), Some(fs)).map_err(value_error)?;
    let phase = if zero_phase {
        Phase::Zero
    } else {
        Phase::Causal
    };
    let y = signal::envelope(&vec1(x, "x")?, &lowpass, phase).map_err(value_error)?;
    Ok(y.into_pyarray(py).into_any().unbind())
}

/// Eq 7 with a rest baseline, clipped to [0, 1] unless `clip=False`: `subtract="amplitude"`
/// gives `(x - rest) / (mvc - rest)`, `subtract="power"` gives
/// `sqrt(x^2 - rest^2) / sqrt(mvc^2 - rest^2)` (the MFAC pipeline's: noise adds in power;
/// below rest, unclipped, `(x - rest) / sqrt(mvc^2 - rest^2)`).
#[pyfunction]
#[pyo3(signature = (x, mvc, rest = 0.0, *, clip = true, subtract = "amplitude"))]
fn normalize_mvc<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    mvc: f64,
    rest: f64,
    clip: bool,
    subtract: &str,
) -> PyResult<Py<PyAny>> {
    let subtraction = match subtract {
        "amplitude" => signal::RestSubtraction::Amplitude,
        "power" => signal::RestSubtraction::Power,
        other => {
            return Err(PyValueError::new_err(format!(
                "subtract must be 'amplitude' or 'power', got {other:?}"
            )));
        }
    };
    let norm = signal::MvcNormalization::with_subtraction(mvc, rest, clip, subtraction).map_err(value_error)?;
    let y = norm.normalize(&vec1(x, "x")?).map_err(value_error)?;
    Ok(y.into_pyarray(py).into_any().unbind())
}

/// Linear interpolation of `(t_src, x)` onto `t_dst` (no extrapolation).
#[pyfunction]
fn resample_to<'py>(
    py: Python<'py>,
    t_src: &Bound<'py, PyAny>,
    x: &Bound<'py, PyAny>,
    t_dst: &Bound<'py, PyAny>,
) -> PyResult<Py<PyAny>> {
    let y = signal::resample_to(
        &vec1(t_src, "t_src")?,
        &vec1(x, "x")?,
        &vec1(t_dst, "t_dst")?,
    )
    .map_err(value_error)?;
    Ok(y.into_pyarray(py).into_any().unbind())
}

/// `k` equally spaced points: given an int `n`, the indices
/// `round(linspace(0, n - 1, k))` (ties to even) as int64; given a 1-D array, its samples there.
#[pyfunction]
fn equally_spaced<'py>(py: Python<'py>, n_or_x: &Bound<'py, PyAny>, k: i64) -> PyResult<Py<PyAny>> {
    let k = usize::try_from(k)
        .map_err(|_| PyValueError::new_err(format!("k = {k} is invalid: must be >= 1")))?;
    if !n_or_x.is_instance_of::<PyUntypedArray>()
        && let Ok(n) = n_or_x.extract::<i64>()
    {
        let n = usize::try_from(n)
            .map_err(|_| PyValueError::new_err(format!("n = {n} is invalid: must be >= 0")))?;
        let idx = signal::equally_spaced_indices(n, k).map_err(value_error)?;
        let idx: Vec<i64> = idx.into_iter().map(|i| i as i64).collect();
        return Ok(idx.into_pyarray(py).into_any().unbind());
    }
    let x = vec1(n_or_x, "x")?;
    let y = signal::equally_spaced(&x, k).map_err(value_error)?;
    Ok(y.into_pyarray(py).into_any().unbind())
}

/// A causal SOS filter with state, for sample-by-sample use (`step`).
#[pyclass(name = "SosFilter", module = "exo._exo._signal")]
struct PySosFilter {
    inner: signal::SosFilter,
}

#[pymethods]
impl PySosFilter {
    #[new]
    fn new(sos: &Bound<'_, PyAny>) -> PyResult<Self> {
        Ok(Self {
            inner: signal::SosFilter::new(&sos_from(sos)?),
        })
    }

    /// Filters one sample; ValueError for a non-finite sample (state unchanged).
    fn step(&mut self, x: f64) -> PyResult<f64> {
        self.inner.step(x).map_err(value_error)
    }

    /// Filters a 1-D block, continuing from the current state.
    fn process<'py>(&mut self, py: Python<'py>, x: &Bound<'py, PyAny>) -> PyResult<Py<PyAny>> {
        let mut y = vec1(x, "x")?;
        self.inner.process_in_place(&mut y).map_err(value_error)?;
        Ok(y.into_pyarray(py).into_any().unbind())
    }

    /// Zeroes the state.
    fn reset(&mut self) {
        self.inner.reset();
    }

    /// Sets the state to the steady state of the constant input `x0` (`sosfilt_zi * x0`).
    fn settle(&mut self, x0: f64) -> PyResult<()> {
        self.inner.settle(x0).map_err(value_error)
    }

    /// The state, an (n_sections, 2) array (SciPy's `zi`/`zf` layout).
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        state_array(py, self.inner.state())
    }

    #[setter]
    fn set_state(&mut self, zi: &Bound<'_, PyAny>) -> PyResult<()> {
        let zi = state_from(zi)?;
        self.inner.set_state(&zi).map_err(value_error)
    }
}

/// Creates the submodule `_signal` and adds it to `parent`.
pub fn register(py: Python<'_>, parent: &Bound<'_, PyModule>) -> PyResult<()> {
    let m = PyModule::new(py, "_signal")?;
    m.add_function(wrap_pyfunction!(butter, &m)?)?;
    m.add_function(wrap_pyfunction!(sosfilt, &m)?)?;
    m.add_function(wrap_pyfunction!(sosfilt_zi, &m)?)?;
    m.add_function(wrap_pyfunction!(sosfiltfilt, &m)?)?;
    m.add_function(wrap_pyfunction!(welch, &m)?)?;
    m.add_function(wrap_pyfunction!(median_frequency, &m)?)?;
    m.add_function(wrap_pyfunction!(rectify, &m)?)?;
    m.add_function(wrap_pyfunction!(envelope, &m)?)?;
    m.add_function(wrap_pyfunction!(normalize_mvc, &m)?)?;
    m.add_function(wrap_pyfunction!(resample_to, &m)?)?;
    m.add_function(wrap_pyfunction!(equally_spaced, &m)?)?;
    m.add_class::<PySosFilter>()?;
    parent.add_submodule(&m)?;
    Ok(())
}
