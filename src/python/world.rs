//! `World`: the simulated world, stepped with the GIL released (see `guard.rs` for what
//! every entry point goes through).

use numpy::{AllowTypeChange, PyArrayLikeDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use super::config::PyConfig;
use super::convert::{array1, array2, bool_array, json_to_py, points};
use super::errors::{action_error, step_error};
use super::guard::{call, core_py, index_arg, seed_arg, Shared, Slot};
use crate::safety::KINDS;
use crate::world::{StepReport, World};

#[pyclass(name = "World", module = "swarmpc._core", frozen)]
pub struct PyWorld {
    pub(crate) state: Shared<WorldState>,
}

pub(crate) struct WorldState {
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
    let mut hard = r.violations.into_rows();
    let mut margins_v = r.margins.per_agent.into_rows();
    let mut tight_v = r.violations_tight.into_rows();
    let mut in_contact = r.in_contact.into_rows();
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

/// Actions of shape (n_agents, n_input) for `w` as a row-major buffer; ActionError otherwise.
pub(crate) fn actions_from<'py>(py: Python<'py>, w: &World, actions: &Bound<'py, PyAny>) -> PyResult<Vec<f64>> {
    let n = w.n_agents();
    let m = w.n_input();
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

/// One control step with row-major actions, the GIL released (`entry` names the caller).
pub(crate) fn step_flat(py: Python<'_>, s: &mut Slot<WorldState>, entry: &str, flat: &[f64]) -> PyResult<StepReport> {
    match s.run(py, entry, |w| w.inner.step(flat))? {
        Ok(rep) => Ok(rep),
        Err(e) => Err(step_error(py, &e)),
    }
}

#[pymethods]
impl PyWorld {
    #[new]
    fn new(py: Python<'_>, config: Py<PyConfig>) -> PyResult<PyWorld> {
        call(py, "World.__init__", || {
            let scenario = config.get().inner.clone();
            let inner = core_py(py, "World.__init__", move || World::new(scenario))?;
            Ok(PyWorld { state: Shared::new("World", WorldState { inner, config }) })
        })
    }

    /// Back to t = 0; `None` uses the config's seed.
    #[pyo3(signature = (seed = None))]
    fn reset(&self, py: Python<'_>, seed: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        call(py, "World.reset", || {
            let seed = seed_arg(py, seed, "seed")?;
            let mut s = self.state.lock(py)?;
            s.run(py, "World.reset", |w| w.inner.reset(seed))?;
            s.restored();
            Ok(())
        })
    }

    /// Apply float64 actions of shape (n_agents, n_input) for one control period.
    fn step<'py>(&self, py: Python<'py>, actions: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyDict>> {
        call(py, "World.step", || {
            let (n, m, flat) = {
                let s = self.state.usable(py)?;
                (s.v.inner.n_agents(), s.v.inner.n_input(), actions_from(py, &s.v.inner, actions)?)
            };
            // The lock is not held while `actions` is converted (that may run Python code).
            let mut s = self.state.usable(py)?;
            let report = step_flat(py, &mut s, "World.step", &flat)?;
            drop(s);
            report_to_py(py, report, n, m)
        })
    }

    fn episode_metrics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        call(py, "World.episode_metrics", || {
            let v = self.state.usable(py)?.v.inner.episode_metrics().to_json();
            json_to_py(py, &v)
        })
    }

    fn local_view<'py>(&self, py: Python<'py>, i: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyDict>> {
        call(py, "World.local_view", || {
            let v = {
                let s = self.state.usable(py)?;
                let i = index_arg(i, "agent", s.v.inner.n_agents())?;
                s.v.inner.local_view(i)
            };
            view_to_py(py, v)
        })
    }

    fn sensed_points<'py>(&self, py: Python<'py>, i: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        call(py, "World.sensed_points", || {
            let s = self.state.usable(py)?;
            let i = index_arg(i, "agent", s.v.inner.n_agents())?;
            points(py, s.v.inner.sensed_points(i))
        })
    }

    #[getter]
    fn time(&self, py: Python<'_>) -> PyResult<f64> {
        call(py, "World.time", || Ok(self.state.usable(py)?.v.inner.time()))
    }
    #[getter]
    fn step_count(&self, py: Python<'_>) -> PyResult<usize> {
        call(py, "World.step_count", || Ok(self.state.usable(py)?.v.inner.step_count()))
    }
    #[getter]
    fn n_agents(&self, py: Python<'_>) -> PyResult<usize> {
        call(py, "World.n_agents", || Ok(self.state.lock(py)?.v.inner.n_agents()))
    }
    #[getter]
    fn n_state(&self, py: Python<'_>) -> PyResult<usize> {
        call(py, "World.n_state", || Ok(self.state.lock(py)?.v.inner.n_state()))
    }
    #[getter]
    fn n_input(&self, py: Python<'_>) -> PyResult<usize> {
        call(py, "World.n_input", || Ok(self.state.lock(py)?.v.inner.n_input()))
    }
    #[getter]
    fn seed(&self, py: Python<'_>) -> PyResult<u64> {
        call(py, "World.seed", || Ok(self.state.usable(py)?.v.inner.seed()))
    }
    #[getter]
    fn boundary_inset(&self, py: Python<'_>) -> PyResult<f64> {
        call(py, "World.boundary_inset", || Ok(self.state.lock(py)?.v.inner.boundary_inset()))
    }
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        call(py, "World.positions", || points(py, self.state.usable(py)?.v.inner.positions()))
    }
    #[getter]
    fn states<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        call(py, "World.states", || {
            let s = self.state.usable(py)?;
            let w = &s.v.inner;
            array2(py, w.states(), w.n_agents(), w.n_state())
        })
    }
    #[getter]
    fn config(&self, py: Python<'_>) -> PyResult<Py<PyConfig>> {
        call(py, "World.config", || Ok(self.state.lock(py)?.v.config.clone_ref(py)))
    }
    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        call(py, "World.__repr__", || {
            let s = self.state.lock(py)?;
            let w = &s.v.inner;
            let mark = if s.is_broken() { ", must be reset" } else { "" };
            Ok(format!("World(n_agents={}, time={:.3}, step={}{mark})", w.n_agents(), w.time(), w.step_count()))
        })
    }
}

fn view_to_py(py: Python<'_>, v: crate::world::LocalView) -> PyResult<Bound<'_, PyDict>> {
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

/// Names of the safety kinds, in the order of every per-kind array of the core.
#[pyfunction]
pub fn kind_names(py: Python<'_>) -> PyResult<Vec<&'static str>> {
    call(py, "kind_names", || Ok(crate::safety::kind_names().to_vec()))
}
