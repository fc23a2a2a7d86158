//! `RunRecorder`: the core's run log for a policy stepped from Python, and the log's
//! conversion (with its summary) shared with `run_dnmpc`.

use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::convert::json_to_py;
use super::errors::solver_error;
use super::mpc::PyDnmpc;
use super::world::{report_to_py, PyWorld};
use crate::config::Scenario;
use crate::rollout::{Labels, Recorder, RunLog, RunSummary};

/// The log as a dict, with its summary under "summary".
pub(crate) fn log_to_py<'py>(py: Python<'py>, scenario: &Scenario, log: &RunLog) -> PyResult<Bound<'py, PyAny>> {
    let mut v = log.to_json();
    v["summary"] = RunSummary::new(scenario, log).to_json();
    json_to_py(py, &v)
}

/// Steps a world with the inputs a Python policy chose and logs each step as the core's
/// closed loop does: states, inputs (requested and applied), V_i and ε_Ω of `meter`, the
/// solver diagnostics of `meter`'s last `act`, and optionally the scans.
#[pyclass(name = "RunRecorder", module = "swarmpc._core")]
pub struct PyRunRecorder {
    world: Py<PyWorld>,
    meter: Option<Py<PyDnmpc>>,
    /// None once finished.
    recorder: Option<Recorder>,
}

fn finished() -> PyErr {
    pyo3::exceptions::PyRuntimeError::new_err("this RunRecorder has finished")
}

#[pymethods]
impl PyRunRecorder {
    #[new]
    #[pyo3(signature = (world, meter = None, policy = "policy".to_string(), controller = None, seed = None, scans = false))]
    fn new(
        py: Python<'_>,
        world: Py<PyWorld>,
        meter: Option<Py<PyDnmpc>>,
        policy: String,
        controller: Option<String>,
        seed: Option<u64>,
        scans: bool,
    ) -> PyResult<PyRunRecorder> {
        let recorder = {
            let w = world.borrow(py);
            let m = meter.as_ref().map(|m| m.borrow(py));
            if let Some(m) = &m {
                if m.n_agents != w.inner.n_agents() || m.n_input != w.inner.n_input() {
                    return Err(solver_error(
                        py,
                        format!(
                            "the meter was built for {} agents with {} inputs, the world has {} and {}",
                            m.n_agents,
                            m.n_input,
                            w.inner.n_agents(),
                            w.inner.n_input()
                        ),
                    ));
                }
            }
            let labels = Labels { policy, controller, seed };
            Recorder::from_world(&w.inner, labels, m.as_ref().map(|m| &m.inner), scans)
        };
        Ok(PyRunRecorder { world, meter, recorder: Some(recorder) })
    }

    /// Step the world with `actions` (shape (n_agents, n_input), as `World.step`), log the
    /// step, and return what `World.step` returns.
    fn step<'py>(&mut self, py: Python<'py>, actions: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyDict>> {
        let rec = self.recorder.as_mut().ok_or_else(finished)?;
        let mut w = self.world.borrow_mut(py);
        let flat = w.actions_from(py, actions)?;
        let report = w.step_flat(py, &flat)?;
        let mut meter = self.meter.as_ref().map(|m| m.borrow_mut(py));
        let diag = meter.as_mut().and_then(|m| m.last.take());
        rec.input(flat, report.applied.clone(), report.saturated.clone(), diag);
        rec.sample_world(&w.inner, meter.as_ref().map(|m| &m.inner));
        let (n, m) = (w.inner.n_agents(), w.inner.n_input());
        report_to_py(py, report, n, m)
    }

    /// The run log with the world's episode metrics and the summary, as `run_dnmpc`
    /// returns it; the recorder is done afterwards.
    fn finish<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let rec = self.recorder.take().ok_or_else(finished)?;
        let w = self.world.borrow(py);
        let log = rec.finish(Some(w.inner.episode_metrics()), None);
        log_to_py(py, w.inner.scenario(), &log)
    }

    /// Control steps logged so far.
    #[getter]
    fn steps(&self) -> usize {
        self.recorder.as_ref().map_or(0, |r| r.log().steps())
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyRunRecorder>()?;
    Ok(())
}
