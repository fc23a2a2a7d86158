//! Binding of the CBF safety filter (`CbfFilter`): reads every agent's local view from a
//! `World`, filters the nominal inputs in Rust with the GIL released and returns the
//! inputs with one report dict per agent.

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use super::config::PyConfig;
use super::convert::{array2, json_to_py};
use super::errors::{action_error, config_error, solver_error};
use super::guard::{call, core_py};
use super::world::{actions_from, PyWorld};
use crate::cbf::{one_step, AgentReport, CbfFilter};
use crate::world::{LocalView, World};

fn report_to_py<'py>(py: Python<'py>, r: &AgentReport) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("status", r.status.name())?;
    d.set_item("fallback", r.status.is_fallback())?;
    d.set_item("safe", r.safe)?;
    d.set_item("one_step_margin", r.one_step_margin)?;
    d.set_item("qp_status", r.qp_status)?;
    d.set_item("qp_iterations", r.qp_iterations)?;
    d.set_item("qp_solves", r.qp_solves)?;
    d.set_item("soft_rows", r.soft_rows)?;
    d.set_item("hard_rows", r.hard_rows)?;
    d.set_item("max_slack", r.max_slack)?;
    d.set_item("correction", r.correction)?;
    d.set_item("solve_time_s", r.solve_time_s)?;
    Ok(d)
}

/// The decentralised CBF-QP safety filter of all agents of one scenario.
#[pyclass(name = "CbfFilter", module = "swarmpc._core", frozen)]
pub struct PyCbfFilter {
    inner: CbfFilter,
    n_input: usize,
}

impl PyCbfFilter {
    /// The world's nominal inputs as a finite row-major buffer of this filter's shape, and
    /// every agent's local view.
    fn inputs(&self, py: Python<'_>, world: &PyWorld, u: &Bound<'_, PyAny>) -> PyResult<(Vec<f64>, Vec<LocalView>)> {
        let s = world.state.usable(py)?;
        let w: &World = &s.v.inner;
        if w.n_agents() != self.inner.n_agents() || w.n_input() != self.n_input {
            return Err(solver_error(
                py,
                format!(
                    "this filter was built for {} agents with {} inputs, the world has {} and {}",
                    self.inner.n_agents(),
                    self.n_input,
                    w.n_agents(),
                    w.n_input()
                ),
            ));
        }
        let flat = actions_from(py, w, u)?;
        if let Some(k) = flat.iter().position(|x| !x.is_finite()) {
            let m = self.n_input;
            return Err(action_error(
                py,
                format!("nominal input of agent {} component {} is not finite: {}", k / m, k % m, flat[k]),
            ));
        }
        let views = (0..self.inner.n_agents()).map(|i| w.local_view(i)).collect();
        Ok((flat, views))
    }
}

#[pymethods]
impl PyCbfFilter {
    /// `options_json`: the filter's options (gains, margins, slack weights; "" or "{}"
    /// for the defaults); ConfigError with field paths when out of range.
    #[new]
    #[pyo3(signature = (config, options_json = ""))]
    fn new(py: Python<'_>, config: &PyConfig, options_json: &str) -> PyResult<PyCbfFilter> {
        call(py, "CbfFilter.__init__", || {
            let inner = CbfFilter::from_json(&config.inner, options_json).map_err(|e| config_error(py, &e))?;
            Ok(PyCbfFilter { inner, n_input: config.inner.model().n_input() })
        })
    }

    /// The options as read, every default filled in.
    #[getter]
    fn options<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        call(py, "CbfFilter.options", || json_to_py(py, &self.inner.options.to_json()))
    }

    /// Filter the nominal inputs `u_nom` (n_agents × n_input) on each agent's local view
    /// of `world`; returns (inputs of that shape, list of one report dict per agent).
    fn filter<'py>(
        &self,
        py: Python<'py>,
        world: PyRef<'py, PyWorld>,
        u_nom: &Bound<'py, PyAny>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyList>)> {
        call(py, "CbfFilter.filter", || {
            let (flat, views) = self.inputs(py, &world, u_nom)?;
            drop(world);
            let f = &self.inner;
            let (u, reports) = core_py(py, "CbfFilter.filter", move || f.filter(&views, &flat))?;
            let list = PyList::empty(py);
            for r in &reports {
                list.append(report_to_py(py, r)?)?;
            }
            Ok((array2(py, u, self.inner.n_agents(), self.n_input)?, list))
        })
    }

    /// Each agent's smallest slack of its one-step rows (no margin) for the inputs `u`
    /// on `world`'s local views: ≥ 0 where the agent's share of every hard limit holds
    /// over the coming control period.
    fn one_step_margins(&self, py: Python<'_>, world: PyRef<'_, PyWorld>, u: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
        call(py, "CbfFilter.one_step_margins", || {
            let (flat, views) = self.inputs(py, &world, u)?;
            drop(world);
            let m = self.n_input;
            let f = &self.inner;
            core_py(py, "CbfFilter.one_step_margins", move || {
                views
                    .iter()
                    .enumerate()
                    .map(|(i, v)| one_step::one_step_margin(f, v, &flat[i * m..(i + 1) * m]))
                    .collect()
            })
        })
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyCbfFilter>()
}
