//! Binding of the DNMPC: the whole closed loop in Rust (`run_dnmpc`), the theory
//! certificate (`certify`), and a step-wise policy (`Dnmpc`) that reads each agent's
//! local view from a `World` and returns the inputs with per-agent solver diagnostics
//! (kept for a `RunRecorder` too, see `rollout.rs`).

use numpy::PyArray1;
use numpy::PyArrayMethods;
use pyo3::prelude::*;

use super::config::PyConfig;
use super::convert::json_to_py;
use super::errors::{config_error, solver_error};
use super::guard::{call, core_py, count_arg, seed_arg, Shared};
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
    steps: Option<&Bound<'py, PyAny>>,
    seed: Option<&Bound<'py, PyAny>>,
    scans: bool,
    label: Option<String>,
) -> PyResult<Bound<'py, PyAny>> {
    call(py, "run_dnmpc", || {
        let steps = steps.filter(|s| !s.is_none()).map(|s| count_arg(py, s, "steps", MAX_STEPS)).transpose()?;
        let seed = seed_arg(py, seed, "seed")?;
        let cfg = controller_from(py, controller_json)?;
        let scenario = config.inner.clone();
        let r = core_py(py, "run_dnmpc", move || {
            let run = if scans { rollout::run_with_scans } else { rollout::run };
            run(&scenario, &cfg, Plant::World, steps, seed)
        })?;
        let mut log = r.map_err(|e| mpc_error(py, e))?;
        if label.is_some() {
            log.controller = label;
        }
        log_to_py(py, &config.inner, &log)
    })
}

/// The most control steps `run_dnmpc` takes (its log holds every step).
const MAX_STEPS: usize = 100_000_000;

/// The theory certificate (terminal ingredients, L_g, L_V, ε_Ψ, ε_Ω, tube radii,
/// Theorem condition 3) of a scenario under a controller config.
#[pyfunction]
pub fn certify<'py>(py: Python<'py>, config: &PyConfig, controller_json: &str) -> PyResult<Bound<'py, PyAny>> {
    call(py, "certify", || {
        let cfg = controller_from(py, controller_json)?;
        let scenario = config.inner.clone();
        let r = core_py(py, "certify", move || crate::mpc::certify(&scenario, &cfg).map(|c| c.to_json()))?;
        json_to_py(py, &r.map_err(|e| mpc_error(py, e))?)
    })
}

/// The controller config as the core reads it: every default filled in, matrices
/// written out, h and T_p null where the scenario gives them.
#[pyfunction]
pub fn controller_settings<'py>(py: Python<'py>, controller_json: &str) -> PyResult<Bound<'py, PyAny>> {
    call(py, "controller_settings", || {
        let cfg = controller_from(py, controller_json)?;
        json_to_py(py, &cfg.to_json())
    })
}

/// The DNMPC of all agents of one scenario, stepped from Python.
#[pyclass(name = "Dnmpc", module = "swarmpc._core", frozen)]
pub struct PyDnmpc {
    pub(crate) state: Shared<DnmpcState>,
    pub(crate) n_agents: usize,
    pub(crate) n_input: usize,
}

pub(crate) struct DnmpcState {
    pub(crate) inner: DnmpcPolicy,
    /// The diagnostics of the last `act` until a `RunRecorder` takes them.
    pub(crate) last: Option<StepDiagnostics>,
}

#[pymethods]
impl PyDnmpc {
    #[new]
    fn new(py: Python<'_>, config: &PyConfig, controller_json: &str) -> PyResult<PyDnmpc> {
        call(py, "Dnmpc.__init__", || {
            let cfg = controller_from(py, controller_json)?;
            let s = config.inner.clone();
            let inner = core_py(py, "Dnmpc.__init__", move || DnmpcPolicy::new(&s, &cfg))?;
            let inner = inner.map_err(|e| mpc_error(py, e))?;
            let (n_agents, n_input) = (config.inner.n_agents(), config.inner.model().n_input());
            Ok(PyDnmpc { state: Shared::new("Dnmpc", DnmpcState { inner, last: None }), n_agents, n_input })
        })
    }

    /// Forget plans and warm starts (call at every episode start).
    #[pyo3(signature = (seed = None))]
    fn reset(&self, py: Python<'_>, seed: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        call(py, "Dnmpc.reset", || {
            let seed = seed_arg(py, seed, "seed")?;
            let mut s = self.state.lock(py)?;
            s.run(py, "Dnmpc.reset", |d| {
                d.inner.reset(seed);
                d.last = None;
            })?;
            s.restored();
            Ok(())
        })
    }

    /// Solve every agent's FHOCP on its local view of `world` (in the configured flow)
    /// and return (actions of shape (n_agents, n_input), diagnostics dict).
    fn act<'py>(
        &self,
        py: Python<'py>,
        world: PyRef<'py, PyWorld>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        call(py, "Dnmpc.act", || {
            let views: Vec<_> = {
                let w = world.state.usable(py)?;
                let w = &w.v.inner;
                if w.n_agents() != self.n_agents || w.n_input() != self.n_input {
                    return Err(solver_error(
                        py,
                        format!(
                            "this controller was built for {} agents with {} inputs, the world has {} and {}",
                            self.n_agents,
                            self.n_input,
                            w.n_agents(),
                            w.n_input()
                        ),
                    ));
                }
                (0..self.n_agents).map(|i| w.local_view(i)).collect()
            };
            drop(world);
            let mut s = self.state.usable(py)?;
            let (u, diag) = s.run(py, "Dnmpc.act", |d| d.inner.act(&views))?.map_err(|e| mpc_error(py, e))?;
            let actions = PyArray1::from_vec(py, u).reshape([self.n_agents, self.n_input])?.into_any();
            let d = json_to_py(py, &serde_json::to_value(&diag).unwrap_or(serde_json::Value::Null))?;
            s.v.last = Some(diag);
            Ok((actions, d))
        })
    }

    /// The plan each agent published at the last `act`: None before the first, else a
    /// dict with `agent`, `step` (sampling step k), `start_time` t_k, `dt` (spacing of
    /// the predicted points), `times` (P,), `positions` (P, dim) and `inputs` (N, n_input),
    /// the input sequence whose rollout the positions are.
    fn plans<'py>(&self, py: Python<'py>) -> PyResult<Vec<Option<Bound<'py, PyAny>>>> {
        call(py, "Dnmpc.plans", || {
            let s = self.state.usable(py)?;
            let policy = &s.v.inner;
            let plans = policy.published_plans();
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
                let inputs = policy.controller(i).and_then(|c| c.planned_inputs()).unwrap_or(&[]).to_vec();
                let rows = inputs.len() / self.n_input.max(1);
                d.set_item("inputs", PyArray1::from_vec(py, inputs).reshape([rows, self.n_input])?)?;
                out.push(Some(d.into_any()));
            }
            Ok(out)
        })
    }

    /// V_i = e_iᵀ P_i e_i of each agent at the given states (n_agents, n_state).
    fn lyapunov(&self, py: Python<'_>, world: PyRef<'_, PyWorld>) -> PyResult<Vec<f64>> {
        call(py, "Dnmpc.lyapunov", || {
            let s = self.state.usable(py)?;
            let w = world.state.usable(py)?;
            let w = &w.v.inner;
            let sc = w.scenario();
            let n = self.n_agents.min(w.n_agents());
            Ok((0..n)
                .map(|i| s.v.inner.controller(i).map_or(f64::NAN, |c| c.lyapunov(&w.state(i), &sc.agents[i].goal)))
                .collect())
        })
    }

    /// ε_Ω of each agent's terminal set.
    #[getter]
    fn eps_omega(&self, py: Python<'_>) -> PyResult<Vec<f64>> {
        call(py, "Dnmpc.eps_omega", || {
            let s = self.state.lock(py)?;
            Ok((0..self.n_agents).map(|i| s.v.inner.controller(i).map_or(f64::NAN, |c| c.design().eps_omega)).collect())
        })
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyDnmpc>()?;
    m.add_function(wrap_pyfunction!(run_dnmpc, m)?)?;
    m.add_function(wrap_pyfunction!(certify, m)?)?;
    m.add_function(wrap_pyfunction!(controller_settings, m)?)?;
    Ok(())
}
