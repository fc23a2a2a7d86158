//! `RunRecorder`: the core's run log for a policy stepped from Python, and the log's
//! conversion (with its summary) shared with `run_dnmpc`.

use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::convert::json_to_py;
use super::errors::solver_error;
use super::guard::{call, seed_arg, Shared};
use super::mpc::PyDnmpc;
use super::world::{actions_from, report_to_py, step_flat, PyWorld};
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
#[pyclass(name = "RunRecorder", module = "swarmpc._core", frozen)]
pub struct PyRunRecorder {
    world: Py<PyWorld>,
    meter: Option<Py<PyDnmpc>>,
    /// None once finished.
    recorder: Shared<Option<Recorder>>,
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
        seed: Option<&Bound<'_, PyAny>>,
        scans: bool,
    ) -> PyResult<PyRunRecorder> {
        call(py, "RunRecorder.__init__", || {
            let seed = seed_arg(py, seed, "seed")?;
            let recorder = {
                let w = world.get().state.usable(py)?;
                let m = meter.as_ref().map(|m| m.get());
                let ms = m.map(|m| m.state.usable(py)).transpose()?;
                if let Some(m) = m {
                    if m.n_agents != w.v.inner.n_agents() || m.n_input != w.v.inner.n_input() {
                        return Err(solver_error(
                            py,
                            format!(
                                "the meter was built for {} agents with {} inputs, the world has {} and {}",
                                m.n_agents,
                                m.n_input,
                                w.v.inner.n_agents(),
                                w.v.inner.n_input()
                            ),
                        ));
                    }
                }
                let labels = Labels { policy, controller, seed };
                Recorder::from_world(&w.v.inner, labels, ms.as_ref().map(|m| &m.v.inner), scans)
            };
            Ok(PyRunRecorder { world, meter, recorder: Shared::new("RunRecorder", Some(recorder)) })
        })
    }

    /// Step the world with `actions` (shape (n_agents, n_input), as `World.step`), log the
    /// step, and return what `World.step` returns.
    fn step<'py>(&self, py: Python<'py>, actions: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyDict>> {
        call(py, "RunRecorder.step", || {
            let world = self.world.get();
            let flat = actions_from(py, &world.state.usable(py)?.v.inner, actions)?;
            let mut r = self.recorder.usable(py)?;
            let rec = r.v.as_mut().ok_or_else(finished)?;
            let mut w = world.state.usable(py)?;
            let mut meter = self.meter.as_ref().map(|m| m.get().state.usable(py)).transpose()?;
            let report = match step_flat(py, &mut w, "RunRecorder.step", &flat) {
                Ok(rep) => rep,
                Err(e) => {
                    if w.is_broken() {
                        r.mark("RunRecorder.step was interrupted or failed partway; its log is incomplete".into());
                    }
                    return Err(e);
                }
            };
            let diag = meter.as_mut().and_then(|m| m.v.last.take());
            rec.input(flat, report.applied.clone(), report.saturated.clone(), diag);
            rec.sample_world(&w.v.inner, meter.as_ref().map(|m| &m.v.inner));
            let (n, m) = (w.v.inner.n_agents(), w.v.inner.n_input());
            drop((w, meter, r));
            report_to_py(py, report, n, m)
        })
    }

    /// The run log with the world's episode metrics and the summary, as `run_dnmpc`
    /// returns it; the recorder is done afterwards.
    fn finish<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        call(py, "RunRecorder.finish", || {
            let rec = self.recorder.usable(py)?.v.take().ok_or_else(finished)?;
            let w = self.world.get().state.usable(py)?;
            let log = rec.finish(Some(w.v.inner.episode_metrics()), None);
            log_to_py(py, w.v.inner.scenario(), &log)
        })
    }

    /// Control steps logged so far.
    #[getter]
    fn steps(&self, py: Python<'_>) -> PyResult<usize> {
        call(py, "RunRecorder.steps", || Ok(self.recorder.lock(py)?.v.as_ref().map_or(0, |r| r.log().steps())))
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyRunRecorder>()?;
    Ok(())
}
