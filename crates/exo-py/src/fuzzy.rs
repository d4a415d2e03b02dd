//! Bindings of the Mamdani engine of `exo-fuzzy` as the submodule `exo._exo._fuzzy`, re-exported as
//! `exo.fuzzy`: linguistic variables (`Variable`), two-input systems (`Mamdani`) from a rule table
//! or a rule list, and the paper's two rule bases (Ali & Tokhi, Sec. 2.5, Tables 6-7: `motion`,
//! `de_weight`).
//!
//! Construction validates everything (ValueError with the Rust message naming the variable, set
//! or rule); `evaluate` refuses NaN and infinite inputs with a ValueError and clamps finite ones
//! into their universe, as the Rust engine does. `evaluate_many` runs an (m, 2) array through
//! the same engine row by row.
//!
//! `RuleBase::from_table` takes a const-generic `[[T; C]; R]`, which a table of any size from
//! Python cannot be; the binding builds the same row-major AND rules with `RuleBase::from_rules`
//! and checks the table's shape against the inputs' sets itself, with the crate's error.

use exo_fuzzy::{
    Connective, Defuzzifier, Discretisation, FuzzyError, FuzzySet, LinguisticVariable, Mamdani, MembershipFn, Rule,
    RuleBase, Settings, Status, Universe, rules,
};
use numpy::{AllowTypeChange, IntoPyArray, PyArrayLikeDyn};
use pyo3::prelude::*;
use pyo3::types::{PySequence, PyString};
use crate::value_error;


fn status_name(s: Status) -> &'static str {
    match s {
        Status::Fired => "fired",
        Status::NoRuleFired => "no_rule_fired",
        Status::EmptyOutput => "empty_output",
    }
}

/// A membership function from `("tri", [a, b, c])` or `("trap", [a, b, c, d])`.
fn membership(kind: &str, params: &[f64]) -> PyResult<MembershipFn> {
    match (kind, params) {
        ("tri" | "triangle" | "trimf", [a, b, c]) => Ok(MembershipFn::triangle(*a, *b, *c)),
        ("trap" | "trapezoid" | "trapmf", [a, b, c, d]) => Ok(MembershipFn::trapezoid(*a, *b, *c, *d)),
        ("tri" | "triangle" | "trimf", p) => {
            Err(value_error(format!("a triangle needs 3 parameters, got {}", p.len())))
        }
        ("trap" | "trapezoid" | "trapmf", p) => {
            Err(value_error(format!("a trapezoid needs 4 parameters, got {}", p.len())))
        }
        (other, _) => Err(value_error(format!("set kind must be 'tri' or 'trap', got {other:?}"))),
    }
}

/// `("tri" | "trap", params)` or `(name, "tri" | "trap", params)`; unnamed sets are `s0`, `s1`, ...
fn fuzzy_set(item: &Bound<'_, PyAny>, index: usize) -> PyResult<FuzzySet> {
    let bad = || {
        value_error(format!(
            "set {index} must be (kind, params) or (name, kind, params) with kind 'tri' or 'trap', got {item}"
        ))
    };
    let seq = item.cast::<PySequence>().map_err(|_| bad())?;
    if item.is_instance_of::<PyString>() {
        return Err(bad());
    }
    let (name, kind, params) = match seq.len()? {
        2 => (format!("s{index}"), seq.get_item(0)?, seq.get_item(1)?),
        3 => (seq.get_item(0)?.extract::<String>().map_err(|_| bad())?, seq.get_item(1)?, seq.get_item(2)?),
        _ => return Err(bad()),
    };
    let kind: String = kind.extract().map_err(|_| bad())?;
    let params: Vec<f64> = params.extract().map_err(|_| bad())?;
    Ok(FuzzySet::new(name, membership(&kind, &params)?))
}

fn set_tuple(s: &FuzzySet) -> (String, &'static str, Vec<f64>) {
    let kind = match s.mf {
        MembershipFn::Triangle { .. } => "tri",
        MembershipFn::Trapezoid { .. } => "trap",
    };
    (s.name.clone(), kind, s.mf.params())
}

/// A linguistic variable: a universe and its fuzzy sets.
#[pyclass(name = "Variable", module = "exo.fuzzy", frozen)]
struct PyVariable {
    inner: LinguisticVariable,
}

#[pymethods]
impl PyVariable {
    /// `name` on `universe = (min, max)` with `sets`, each `(kind, params)` or
    /// `(name, kind, params)`, kind "tri" (`[a, b, c]`, scikit-fuzzy's trimf) or "trap"
    /// (`[a, b, c, d]`, trapmf), listed in increasing order of where their core starts.
    #[new]
    #[pyo3(signature = (name, *, sets, universe = (-1.0, 1.0)))]
    fn new(name: &str, sets: Vec<Bound<'_, PyAny>>, universe: (f64, f64)) -> PyResult<Self> {
        let universe = Universe::new(universe.0, universe.1).map_err(value_error)?;
        let sets = sets.iter().enumerate().map(|(i, s)| fuzzy_set(s, i)).collect::<PyResult<Vec<_>>>()?;
        Ok(Self { inner: LinguisticVariable::new(name, universe, sets).map_err(value_error)? })
    }

    /// The paper's five triangles NB, NS, Z, PS, PB on [-1, 1] with 50 % overlap.
    #[staticmethod]
    fn standard_five(name: &str) -> Self {
        Self { inner: LinguisticVariable::standard_five(name) }
    }

    /// Its name.
    #[getter]
    fn name(&self) -> &str {
        self.inner.name()
    }

    /// `(min, max)`.
    #[getter]
    fn universe(&self) -> (f64, f64) {
        let u = self.inner.universe();
        (u.min(), u.max())
    }

    /// The sets as `(name, kind, params)`, in term order.
    #[getter]
    fn sets(&self) -> Vec<(String, &'static str, Vec<f64>)> {
        self.inner.sets().iter().map(set_tuple).collect()
    }

    /// The set names, in term order.
    #[getter]
    fn set_names(&self) -> Vec<String> {
        self.inner.sets().iter().map(|s| s.name.clone()).collect()
    }

    /// The degree of each set at `x` (not clamped), shape (n_sets,).
    fn degrees<'py>(&self, py: Python<'py>, x: f64) -> PyResult<Py<PyAny>> {
        if !x.is_finite() {
            return Err(value_error(format!("x is not finite: {x}")));
        }
        let d: Vec<f64> = self.inner.sets().iter().map(|s| s.mf.degree(x)).collect();
        Ok(d.into_pyarray(py).into_any().unbind())
    }

    fn __repr__(&self) -> String {
        let (lo, hi) = self.universe();
        format!("Variable({:?}, universe=({lo}, {hi}), sets={:?})", self.inner.name(), self.set_names())
    }
}

/// A set of `var` by index or by name.
fn set_ref(item: &Bound<'_, PyAny>, var: &LinguisticVariable, what: &str) -> PyResult<usize> {
    if let Ok(name) = item.extract::<String>() {
        return var
            .index_of(&name)
            .ok_or_else(|| value_error(format!("{what}: variable `{}` has no set {name:?}", var.name())));
    }
    let i: i64 = item.extract().map_err(|_| value_error(format!("{what} must be a set index or name, got {item}")))?;
    // A large index passes through, for Mamdani::new to name the rule and the variable.
    usize::try_from(i).map_err(|_| value_error(format!("{what}: set index {i} is negative")))
}

fn optional_set(item: &Bound<'_, PyAny>, var: &LinguisticVariable, what: &str) -> PyResult<Option<usize>> {
    if item.is_none() { Ok(None) } else { set_ref(item, var, what).map(Some) }
}

/// `(if0, if1, then)` or `(if0, if1, then, "and" | "or")`; `if0` or `if1` may be None.
fn rule(
    item: &Bound<'_, PyAny>,
    r: usize,
    inputs: &[LinguisticVariable; 2],
    output: &LinguisticVariable,
) -> PyResult<Rule> {
    let bad =
        || value_error(format!("rule {r} must be (if0, if1, then) or (if0, if1, then, 'and' | 'or'), got {item}"));
    if item.is_instance_of::<PyString>() {
        return Err(bad());
    }
    let seq = item.cast::<PySequence>().map_err(|_| bad())?;
    let n = seq.len()?;
    if !(3..=4).contains(&n) {
        return Err(bad());
    }
    let what = format!("rule {r}");
    let if0 = optional_set(&seq.get_item(0)?, &inputs[0], &what)?;
    let if1 = optional_set(&seq.get_item(1)?, &inputs[1], &what)?;
    let then = set_ref(&seq.get_item(2)?, output, &what)?;
    let connective = if n == 4 {
        match seq.get_item(3)?.extract::<String>().map_err(|_| bad())?.as_str() {
            "and" => Connective::And,
            "or" => Connective::Or,
            other => return Err(value_error(format!("rule {r}: connective must be 'and' or 'or', got {other:?}"))),
        }
    } else {
        Connective::And
    };
    Ok(Rule { if0, if1, connective, then })
}

/// `table[i][j]`: the output set of "x0 is set i AND x1 is set j", row-major.
fn table_rules(
    table: &Bound<'_, PyAny>,
    inputs: &[LinguisticVariable; 2],
    output: &LinguisticVariable,
) -> PyResult<Vec<Rule>> {
    let bad = || value_error("table must be a 2-D sequence of output set indices or names");
    let rows: Vec<Bound<'_, PyAny>> = table.extract().map_err(|_| bad())?;
    let mut cells = Vec::with_capacity(rows.len());
    for row in &rows {
        let row: Vec<Bound<'_, PyAny>> =
            if row.is_instance_of::<PyString>() { Err(bad()) } else { row.extract().map_err(|_| bad()) }?;
        cells.push(row);
    }
    let sets = (inputs[0].sets().len(), inputs[1].sets().len());
    let ncols = cells.first().map_or(0, Vec::len);
    if cells.len() != sets.0 || cells.iter().any(|r| r.len() != ncols) || ncols != sets.1 {
        let table = if cells.iter().all(|r| r.len() == ncols) {
            (cells.len(), ncols)
        } else {
            return Err(value_error("table rows must all have the same length"));
        };
        return Err(value_error(FuzzyError::TableShape { table, sets }));
    }
    let mut rules = Vec::with_capacity(sets.0 * sets.1);
    for (i, row) in cells.iter().enumerate() {
        for (j, cell) in row.iter().enumerate() {
            rules.push(Rule::and(i, j, set_ref(cell, output, &format!("table[{i}][{j}]"))?));
        }
    }
    Ok(rules)
}

/// Settings from `defuzzifier` ("centroid" or "exact"), `points` (linspace) or `step` (arange).
fn settings(defuzzifier: &str, points: Option<usize>, step: Option<f64>) -> PyResult<Settings> {
    let defuzzifier = match (defuzzifier, points, step) {
        ("centroid", Some(_), Some(_)) => return Err(value_error("give points or step, not both")),
        ("centroid", None, Some(step)) => Defuzzifier::Centroid(Discretisation::Arange { step }),
        ("centroid", points, None) => Defuzzifier::Centroid(Discretisation::Linspace { points: points.unwrap_or(101) }),
        ("exact", None, None) => Defuzzifier::ExactCentroid,
        ("exact", _, _) => return Err(value_error("the exact centroid takes neither points nor step")),
        (other, _, _) => return Err(value_error(format!("defuzzifier must be 'centroid' or 'exact', got {other:?}"))),
    };
    Ok(Settings { defuzzifier })
}

/// The result of one evaluation.
#[pyclass(name = "Inference", module = "exo.fuzzy", frozen, get_all)]
struct PyInference {
    /// The crisp output, always inside the output universe.
    value: f64,
    /// "fired", "no_rule_fired" (the value is the output universe's centre) or "empty_output"
    /// (rules fired, the sampled output set has no area; the centre too).
    status: &'static str,
    /// Which inputs lay outside their universe and were clamped.
    clamped: (bool, bool),
}

#[pymethods]
impl PyInference {
    fn __repr__(&self) -> String {
        format!("Inference(value={}, status={:?}, clamped={:?})", self.value, self.status, self.clamped)
    }
}

/// A two-input Mamdani system: max-min inference, max aggregation, centroid defuzzification.
#[pyclass(name = "Mamdani", module = "exo.fuzzy")]
struct PyMamdani {
    inner: Mamdani,
}

impl PyMamdani {
    fn run(&mut self, x0: f64, x1: f64) -> Result<exo_fuzzy::Inference, FuzzyError> {
        self.inner.evaluate([x0, x1])
    }

    /// Every row of an (m, 2) array, or the one row of a (2,) array; `f` sees each result.
    fn each_row(
        &mut self,
        x: &PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        mut f: impl FnMut(exo_fuzzy::Inference),
    ) -> PyResult<bool> {
        let view = x.as_array();
        let batched = match view.shape() {
            [2] => false,
            [_, 2] => true,
            shape => return Err(value_error(format!("x must have shape (m, 2) or (2,), got {shape:?}"))),
        };
        let flat: Vec<f64> = view.iter().copied().collect();
        for (k, pair) in flat.chunks_exact(2).enumerate() {
            let out = self.run(pair[0], pair[1]).map_err(|e| value_error(format!("row {k}: {e}")))?;
            f(out);
        }
        Ok(batched)
    }
}

#[pymethods]
impl PyMamdani {
    /// A system from two input variables, an output variable and either `table` (n0 x n1 output
    /// sets, by index or name: row i, column j is "x0 is set i AND x1 is set j") or `rules`
    /// (`(if0, if1, then)` or `(if0, if1, then, "and" | "or")`, sets by index or name, None for
    /// an input the rule does not test). `defuzzifier="centroid"` samples the output universe on
    /// `points` (np.linspace, default 101) or `step` (np.arange(min, max + step, step)) as
    /// scikit-fuzzy's `defuzz(x, mu, 'centroid')`; "exact" integrates the output set exactly.
    #[new]
    #[pyo3(signature = (*, inputs, output, table = None, rules = None, defuzzifier = "centroid", points = None, step = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        inputs: (PyRef<'_, PyVariable>, PyRef<'_, PyVariable>),
        output: PyRef<'_, PyVariable>,
        table: Option<Bound<'_, PyAny>>,
        rules: Option<Vec<Bound<'_, PyAny>>>,
        defuzzifier: &str,
        points: Option<usize>,
        step: Option<f64>,
    ) -> PyResult<Self> {
        let settings = settings(defuzzifier, points, step)?;
        let inputs = [inputs.0.inner.clone(), inputs.1.inner.clone()];
        let output = output.inner.clone();
        let list = match (table, rules) {
            (Some(t), None) => table_rules(&t, &inputs, &output)?,
            (None, Some(r)) => {
                r.iter().enumerate().map(|(i, item)| rule(item, i, &inputs, &output)).collect::<PyResult<_>>()?
            }
            _ => return Err(value_error("give exactly one of table and rules")),
        };
        let inner = Mamdani::new(inputs, output, RuleBase::from_rules(list), &settings).map_err(value_error)?;
        Ok(Self { inner })
    }

    /// The crisp output at `(x0, x1)`. ValueError if an input is NaN or infinite.
    fn evaluate(&mut self, x0: f64, x1: f64) -> PyResult<f64> {
        self.run(x0, x1).map(|i| i.value).map_err(value_error)
    }

    /// The value with its status and which inputs were clamped.
    fn infer(&mut self, x0: f64, x1: f64) -> PyResult<PyInference> {
        let i = self.run(x0, x1).map_err(value_error)?;
        Ok(PyInference { value: i.value, status: status_name(i.status), clamped: (i.clamped[0], i.clamped[1]) })
    }

    /// The outputs at every row of `x`, (m, 2) -> (m,). ValueError names the first row with a
    /// NaN or infinite input.
    fn evaluate_many(&mut self, py: Python<'_>, x: PyArrayLikeDyn<'_, f64, AllowTypeChange>) -> PyResult<Py<PyAny>> {
        let mut values = Vec::new();
        let batched = self.each_row(&x, |i| values.push(i.value))?;
        if !batched {
            return Err(value_error("x must have shape (m, 2); use evaluate(x0, x1) for one point"));
        }
        Ok(values.into_pyarray(py).into_any().unbind())
    }

    /// `(values (m,), statuses)` for every row of an (m, 2) `x`, statuses as in `Inference`.
    fn infer_many(
        &mut self,
        py: Python<'_>,
        x: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    ) -> PyResult<(Py<PyAny>, Vec<&'static str>)> {
        let (mut values, mut statuses) = (Vec::new(), Vec::new());
        let batched = self.each_row(&x, |i| {
            values.push(i.value);
            statuses.push(status_name(i.status));
        })?;
        if !batched {
            return Err(value_error("x must have shape (m, 2); use infer(x0, x1) for one point"));
        }
        Ok((values.into_pyarray(py).into_any().unbind(), statuses))
    }

    /// The two input variables.
    #[getter]
    fn inputs(&self) -> (PyVariable, PyVariable) {
        let [a, b] = self.inner.inputs();
        (PyVariable { inner: a.clone() }, PyVariable { inner: b.clone() })
    }

    /// The output variable.
    #[getter]
    fn output(&self) -> PyVariable {
        PyVariable { inner: self.inner.output().clone() }
    }

    /// The rules as `(if0, if1, then, "and" | "or")` set indices (None: input not tested).
    #[getter]
    fn rules(&self) -> Vec<(Option<usize>, Option<usize>, usize, &'static str)> {
        let op = |c: Connective| if c == Connective::Or { "or" } else { "and" };
        self.inner.rules().rules().iter().map(|r| (r.if0, r.if1, r.then, op(r.connective))).collect()
    }

    /// The output universe's sample points (None for the exact centroid).
    #[getter]
    fn grid(&self, py: Python<'_>) -> Option<Py<PyAny>> {
        self.inner.grid().map(|g| g.to_vec().into_pyarray(py).into_any().unbind())
    }

    /// The activation of each output set at the last evaluation.
    #[getter]
    fn activation(&self, py: Python<'_>) -> Py<PyAny> {
        self.inner.activation().to_vec().into_pyarray(py).into_any().unbind()
    }

    fn __repr__(&self) -> String {
        let [a, b] = self.inner.inputs();
        format!(
            "Mamdani(inputs=({:?}, {:?}), output={:?}, rules={})",
            a.name(),
            b.name(),
            self.inner.output().name(),
            self.inner.rules().rules().len()
        )
    }
}

/// Table 6, fuzzy-based motion (inputs `theta_e`, `theta_e_dot`), on the standard five sets.
#[pyfunction]
#[pyo3(signature = (*, defuzzifier = "centroid", points = None, step = None))]
fn motion(defuzzifier: &str, points: Option<usize>, step: Option<f64>) -> PyResult<PyMamdani> {
    let inner = rules::motion_with(&settings(defuzzifier, points, step)?).map_err(value_error)?;
    Ok(PyMamdani { inner })
}

/// Table 7, fuzzy-based de-weight (inputs `theta_e`, `theta_a`), on the standard five sets.
#[pyfunction]
#[pyo3(signature = (*, defuzzifier = "centroid", points = None, step = None))]
fn de_weight(defuzzifier: &str, points: Option<usize>, step: Option<f64>) -> PyResult<PyMamdani> {
    let inner = rules::de_weight_with(&settings(defuzzifier, points, step)?).map_err(value_error)?;
    Ok(PyMamdani { inner })
}

/// Creates the submodule `_fuzzy` and adds it to `parent`.
pub fn register(py: Python<'_>, parent: &Bound<'_, PyModule>) -> PyResult<()> {
    let m = PyModule::new(py, "_fuzzy")?;
    m.add_class::<PyVariable>()?;
    m.add_class::<PyMamdani>()?;
    m.add_class::<PyInference>()?;
    m.add_function(wrap_pyfunction!(motion, &m)?)?;
    m.add_function(wrap_pyfunction!(de_weight, &m)?)?;
    let table = |t: &[[exo_fuzzy::Term; 5]; 5]| -> Vec<Vec<&'static str>> {
        t.iter().map(|row| row.iter().map(|term| term.name()).collect()).collect()
    };
    m.add("MOTION", table(&rules::MOTION))?;
    m.add("DE_WEIGHT", table(&rules::DE_WEIGHT))?;
    parent.add_submodule(&m)?;
    Ok(())
}
