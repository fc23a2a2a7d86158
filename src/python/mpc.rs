//! Binding of the DNMPC: the whole closed loop in Rust (`run_dnmpc`), the theory
//! certificate (`certify`), and a step-wise policy (`Dnmpc`) that reads each agent's
//! local view from a `World` and returns the inputs with per-agent solver diagnostics
//! (kept for a `RunRecorder` too, see `rollout.rs`).

use numpy::PyArray1;
use numpy::PyArrayMethods;
use pyo3::prelude::*;

use super::config::PyConfig;
use super::convert::json_to_py;
use super::errors::{config_error, internal_error, solver_error};
use super::rollout::log_to_py;
use super::world::PyWorld;
use crate::mpc::{ControllerConfig, DnmpcPolicy, MpcError, StepDiagnostics};
use crate::rollout::{self, Plant};

fn controller_from(py: Python<'_>, controller_json: &str) -> PyResult<ControllerConfig> {
    ControllerConfig::from_json_str(controller_json).map_err(|e| config_error(py, &e))
}

fn mpc_error(py: Python<'_>, e: MpcError) -> PyErr {
    match e {
        MpcError::Config(c) => config_error(py, &c),
        other => solver_error(py, other.to_string()),
    }
}

/// Run the DNMPC in closed loop with the world, entirely in Rust (GIL released); the
/// run log with its summary. `scans`: log each step's sensed points; `label`: the
/// controller's name in the log (default: the config's `name`).
#[pyfunction]
#[pyo3(signature = (config, controller_json, steps = None, seed = None, scans = false, label = None))]
pub fn run_dnmpc<'py>(
    py: Python<'py>,
    config: &PyConfig,
    controller_json: &str,
    steps: Option<usize>,
    seed: Option<u64>,
    scans: bool,
    label: Option<String>,
) -> PyResult<Bound<'py, PyAny>> {
    let cfg = controller_from(py, controller_json)?;
    let scenario = config.inner.clone();
    let r = py.detach(move || {
        std::panic::catch_unwind(move || {
            let run = if scans { rollout::run_with_scans } else { rollout::run };
            run(&scenario, &cfg, Plant::World, steps, seed)
        })
    });
    match r {
        Ok(Ok(mut log)) => {
            if label.is_some() {
                log.controller = label;
            }
            log_to_py(py, &config.inner, &log)
        }
        Ok(Err(e)) => Err(mpc_error(py, e)),
        Err(_) => Err(internal_error(py, "internal error in the DNMPC closed loop".into())),
    }
}

/// The theory certificate (terminal ingredients, L_g, L_V, ε_Ψ, ε_Ω, tube radii,
/// Theorem condition 3) of a scenario under a controller config.
#[pyfunction]
pub fn certify<'py>(py: Python<'py>, config: &PyConfig, controller_json: &str) -> PyResult<Bound<'py, PyAny>> {
    let cfg = controller_from(py, controller_json)?;
    let scenario = config.inner.clone();
    let r =
        py.detach(move || std::panic::catch_unwind(move || crate::mpc::certify(&scenario, &cfg).map(|c| c.to_json())));
    match r {
        Ok(Ok(v)) => json_to_py(py, &v),
        Ok(Err(e)) => Err(mpc_error(py, e)),
        Err(_) => Err(internal_error(py, "internal error in certify".into())),
    }
}

/// The controller config as the core reads it: every default filled in, matrices
/// written out, h and T_p null where the scenario gives them.
#[pyfunction]
pub fn controller_settings<'py>(py: Python<'py>, controller_json: &str) -> PyResult<Bound<'py, PyAny>> {
    let cfg = controller_from(py, controller_json)?;
    json_to_py(py, &cfg.to_json())
}

/// The DNMPC of all agents of one scenario, stepped from Python.
#[pyclass(name = "Dnmpc", module = "swarmpc._core")]
pub struct PyDnmpc {
    pub(crate) inner: DnmpcPolicy,
    pub(crate) n_agents: usize,
    pub(crate) n_input: usize,
    /// The diagnostics of the last `act` until a `RunRecorder` takes them.
    pub(crate) last: Option<StepDiagnostics>,
}

#[pymethods]
impl PyDnmpc {
    #[new]
    fn new(py: Python<'_>, config: &PyConfig, controller_json: &str) -> PyResult<PyDnmpc> {
        let cfg = controller_from(py, controller_json)?;
        let s = &config.inner;
        let inner = DnmpcPolicy::new(s, &cfg).map_err(|e| mpc_error(py, e))?;
        Ok(PyDnmpc { inner, n_agents: s.n_agents(), n_input: s.model().n_input(), last: None })
    }

    /// Forget plans and warm starts (call at every episode start).
    #[pyo3(signature = (seed = None))]
    fn reset(&mut self, seed: Option<u64>) {
        self.inner.reset(seed);
        self.last = None;
    }

    /// Solve every agent's FHOCP on its local view of `world` (in the configured flow)
    /// and return (actions of shape (n_agents, n_input), diagnostics dict).
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        world: PyRef<'py, PyWorld>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        if world.inner.n_agents() != self.n_agents || world.inner.n_input() != self.n_input {
            return Err(solver_error(
                py,
                format!(
                    "this controller was built for {} agents with {} inputs, the world has {} and {}",
                    self.n_agents,
                    self.n_input,
                    world.inner.n_agents(),
                    world.inner.n_input()
                ),
            ));
        }
        let views: Vec<_> = (0..self.n_agents).map(|i| world.inner.local_view(i)).collect();
        drop(world);
        let policy = &mut self.inner;
        let r = py.detach(|| std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| policy.act(&views))));
        let (u, diag) = match r {
            Ok(Ok(x)) => x,
            Ok(Err(e)) => return Err(mpc_error(py, e)),
            Err(_) => return Err(internal_error(py, "internal error in the DNMPC".into())),
        };
        let actions = PyArray1::from_vec(py, u).reshape([self.n_agents, self.n_input])?.into_any();
        let d = json_to_py(py, &serde_json::to_value(&diag).unwrap_or(serde_json::Value::Null))?;
        self.last = Some(diag);
        Ok((actions, d))
    }

    /// The plan each agent published at the last `act`: None before the first, else a
    /// dict with `agent`, `step` (sampling step k), `start_time` t_k, `dt` (spacing of
    /// the predicted points), `times` (P,), `positions` (P, dim) and `inputs` (N, n_input),
    /// the input sequence whose rollout the positions are.
    fn plans<'py>(&self, py: Python<'py>) -> PyResult<Vec<Option<Bound<'py, PyAny>>>> {
        let plans = self.inner.published_plans();
        let mut out = Vec::with_capacity(plans.len());
        for (i, plan) in plans.into_iter().enumerate() {
            let Some(plan) = plan else {
                out.push(None);
                continue;
            };
            let d = pyo3::types::PyDict::new(py);
            d.set_item("agent", plan.agent)?;
            d.set_item("step", plan.step)?;
            d.set_item("start_time", plan.start_time)?;
            d.set_item("dt", plan.dt)?;
            let n_pts = plan.positions.len();
            let times: Vec<f64> = (0..n_pts).map(|s| plan.start_time + s as f64 * plan.dt).collect();
            d.set_item("times", PyArray1::from_vec(py, times))?;
            let pos: Vec<f64> = plan.positions.iter().flat_map(|p| p[..plan.dim].iter().copied()).collect();
            d.set_item("positions", PyArray1::from_vec(py, pos).reshape([n_pts, plan.dim])?)?;
            let inputs = self.inner.controller(i).and_then(|c| c.planned_inputs()).unwrap_or(&[]).to_vec();
            let rows = inputs.len() / self.n_input.max(1);
            d.set_item("inputs", PyArray1::from_vec(py, inputs).reshape([rows, self.n_input])?)?;
            out.push(Some(d.into_any()));
        }
        Ok(out)
    }

    /// V_i = e_iᵀ P_i e_i of each agent at the given states (n_agents, n_state).
    fn lyapunov(&self, world: PyRef<'_, PyWorld>) -> Vec<f64> {
        let s = world.inner.scenario();
        (0..self.n_agents)
            .map(|i| {
                self.inner.controller(i).map_or(f64::NAN, |c| c.lyapunov(&world.inner.state(i), &s.agents[i].goal))
            })
            .collect()
    }

    /// ε_Ω of each agent's terminal set.
    #[getter]
    fn eps_omega(&self) -> Vec<f64> {
        (0..self.n_agents).map(|i| self.inner.controller(i).map_or(f64::NAN, |c| c.design().eps_omega)).collect()
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyDnmpc>()?;
    m.add_function(wrap_pyfunction!(run_dnmpc, m)?)?;
    m.add_function(wrap_pyfunction!(certify, m)?)?;
    m.add_function(wrap_pyfunction!(controller_settings, m)?)?;
    Ok(())
}
