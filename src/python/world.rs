//! `World`: the simulated world, stepped with the GIL released.

use numpy::{AllowTypeChange, PyArrayLikeDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use super::config::PyConfig;
use super::convert::{array1, array2, bool_array, json_to_py, points};
use super::errors::{action_error, guard, internal_error};
use crate::safety::KINDS;
use crate::world::{StepReport, World};

#[pyclass(name = "World", module = "swarmpc._core")]
pub struct PyWorld {
    pub(crate) inner: World,
    pub(crate) config: Py<PyConfig>,
}

pub(crate) fn report_to_py<'py>(py: Python<'py>, r: StepReport, n: usize, m: usize) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("time", r.time)?;
    d.set_item("step", r.step)?;
    d.set_item("applied", array2(py, r.applied, n, m)?)?;
    d.set_item("saturated", bool_array(py, r.saturated))?;
    let margins = PyDict::new(py);
    let viol = PyDict::new(py);
    let tight = PyDict::new(py);
    let contact = PyDict::new(py);
    let mut hard = r.violations;
    let mut margins_v = r.margins.per_agent;
    let mut tight_v = r.violations_tight;
    let mut in_contact = r.in_contact;
    for kind in KINDS {
        let k = kind as usize;
        margins.set_item(kind.name(), array1(py, std::mem::take(&mut margins_v[k])))?;
        viol.set_item(kind.name(), bool_array(py, std::mem::take(&mut hard[k])))?;
        tight.set_item(kind.name(), bool_array(py, std::mem::take(&mut tight_v[k])))?;
        contact.set_item(kind.name(), bool_array(py, std::mem::take(&mut in_contact[k])))?;
    }
    d.set_item("margins", margins)?;
    d.set_item("violations", viol)?;
    d.set_item("violations_tight", tight)?;
    d.set_item("in_contact", contact)?;
    let contacts = PyList::empty(py);
    for c in r.contacts {
        let e = PyDict::new(py);
        e.set_item("kind", c.kind.name())?;
        e.set_item("a", c.a)?;
        e.set_item("b", c.b)?;
        e.set_item("started", c.started)?;
        e.set_item("time", c.time)?;
        contacts.append(e)?;
    }
    d.set_item("contacts", contacts)?;
    Ok(d)
}

impl PyWorld {
    /// Actions of shape (n_agents, n_input) as a row-major buffer; ActionError otherwise.
    pub(crate) fn actions_from<'py>(&self, py: Python<'py>, actions: &Bound<'py, PyAny>) -> PyResult<Vec<f64>> {
        let n = self.inner.n_agents();
        let m = self.inner.n_input();
        super::convert::require_real_numbers(py, actions)?;
        let arr: PyArrayLikeDyn<'py, f64, AllowTypeChange> = actions.extract().map_err(|_| {
            action_error(
                py,
                format!(
                    "actions must be a numeric array of shape ({n}, {m}), got {}",
                    actions.get_type().name().map(|s| s.to_string()).unwrap_or_default()
                ),
            )
        })?;
        let shape = arr.shape().to_vec();
        if shape != [n, m] {
            return Err(action_error(
                py,
                format!("actions must have shape ({n}, {m}) = (n_agents, n_input), got {shape:?}"),
            ));
        }
        Ok(arr.as_array().iter().copied().collect())
    }

    /// One control step with row-major actions, the GIL released.
    pub(crate) fn step_flat(&mut self, py: Python<'_>, flat: &[f64]) -> PyResult<StepReport> {
        let w = &mut self.inner;
        let r = py.detach(|| std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| w.step(flat))));
        match r {
            Ok(Ok(rep)) => Ok(rep),
            Ok(Err(e)) => Err(action_error(py, e.to_string())),
            Err(_) => Err(internal_error(py, "internal error in step".into())),
        }
    }

    fn check_agent(&self, i: usize) -> PyResult<()> {
        if i >= self.inner.n_agents() {
            return Err(pyo3::exceptions::PyIndexError::new_err(format!(
                "agent index {i} out of range 0..{}",
                self.inner.n_agents()
            )));
        }
        Ok(())
    }
}

#[pymethods]
impl PyWorld {
    #[new]
    fn new(py: Python<'_>, config: Py<PyConfig>) -> PyResult<PyWorld> {
        let scenario = config.get().inner.clone();
        let inner = py.detach(move || std::panic::catch_unwind(move || World::new(scenario)));
        match inner {
            Ok(inner) => Ok(PyWorld { inner, config }),
            Err(_) => Err(internal_error(py, "internal error while building the world".into())),
        }
    }

    /// Back to t = 0; `None` uses the config's seed.
    #[pyo3(signature = (seed = None))]
    fn reset(&mut self, py: Python<'_>, seed: Option<u64>) -> PyResult<()> {
        let w = &mut self.inner;
        let r = py.detach(|| std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| w.reset(seed))));
        r.map_err(|_| internal_error(py, "internal error in reset".into()))
    }

    /// Apply float64 actions of shape (n_agents, n_input) for one control period.
    fn step<'py>(&mut self, py: Python<'py>, actions: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyDict>> {
        let flat = self.actions_from(py, actions)?;
        let report = self.step_flat(py, &flat)?;
        report_to_py(py, report, self.inner.n_agents(), self.inner.n_input())
    }

    fn episode_metrics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v = guard(py, || self.inner.episode_metrics().to_json())?;
        json_to_py(py, &v)
    }

    fn local_view<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyDict>> {
        self.check_agent(i)?;
        let v = guard(py, || self.inner.local_view(i))?;
        let d = PyDict::new(py);
        d.set_item("agent", v.agent)?;
        d.set_item("time", v.time)?;
        d.set_item("state", array1(py, v.state))?;
        d.set_item("goal", array1(py, v.goal))?;
        d.set_item("radius", v.radius)?;
        d.set_item("sensing_range", v.sensing_range)?;
        d.set_item("detection_range", v.detection_range)?;
        d.set_item("input_bound", v.input_bound)?;
        d.set_item("epsilon", v.epsilon)?;
        d.set_item("neighbours", v.neighbours)?;
        let sensed = PyList::empty(py);
        for s in v.sensed {
            let e = PyDict::new(py);
            e.set_item("index", s.index)?;
            e.set_item("radius", s.radius)?;
            e.set_item("state", array1(py, s.state))?;
            e.set_item("position", array1(py, s.position.to_vec()))?;
            e.set_item("is_neighbour", s.is_neighbour)?;
            e.set_item("in_range", s.in_range)?;
            sensed.append(e)?;
        }
        d.set_item("sensed", sensed)?;
        let obs = PyList::empty(py);
        for o in v.obstacles {
            let e = PyDict::new(py);
            e.set_item("id", o.id)?;
            e.set_item("center", array1(py, o.center.to_vec()))?;
            e.set_item("radius", o.radius)?;
            e.set_item("n_points", o.n_points)?;
            e.set_item("rms_residual", o.rms_residual)?;
            obs.append(e)?;
        }
        d.set_item("obstacles", obs)?;
        let ws = PyDict::new(py);
        ws.set_item("center", array1(py, v.workspace.center.to_vec()))?;
        ws.set_item("radius", v.workspace.radius)?;
        d.set_item("workspace", ws)?;
        Ok(d)
    }

    fn sensed_points<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyAny>> {
        self.check_agent(i)?;
        points(py, self.inner.sensed_points(i))
    }

    #[getter]
    fn time(&self) -> f64 {
        self.inner.time()
    }
    #[getter]
    fn step_count(&self) -> usize {
        self.inner.step_count()
    }
    #[getter]
    fn n_agents(&self) -> usize {
        self.inner.n_agents()
    }
    #[getter]
    fn n_state(&self) -> usize {
        self.inner.n_state()
    }
    #[getter]
    fn n_input(&self) -> usize {
        self.inner.n_input()
    }
    #[getter]
    fn seed(&self) -> u64 {
        self.inner.seed()
    }
    #[getter]
    fn boundary_inset(&self) -> f64 {
        self.inner.boundary_inset()
    }
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        points(py, self.inner.positions())
    }
    #[getter]
    fn states<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        array2(py, self.inner.states(), self.inner.n_agents(), self.inner.n_state())
    }
    #[getter]
    fn config(&self, py: Python<'_>) -> Py<PyConfig> {
        self.config.clone_ref(py)
    }
    fn __repr__(&self) -> String {
        format!(
            "World(n_agents={}, time={:.3}, step={})",
            self.inner.n_agents(),
            self.inner.time(),
            self.inner.step_count()
        )
    }
}

/// Names of the safety kinds, in the order of every per-kind array of the core.
#[pyfunction]
pub fn kind_names() -> Vec<&'static str> {
    crate::safety::kind_names().to_vec()
}
