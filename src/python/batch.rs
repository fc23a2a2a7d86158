//! Binding of the learning task (`Task`, one world) and the batched worlds (`Batch`).
//! Arguments are converted with the GIL held; stepping runs with it released.

use numpy::{AllowTypeChange, PyArray1, PyArrayLikeDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString, PyTuple};

use super::config::PyConfig;
use super::convert::json_to_py;
use super::errors::{action_error, config_error, field_error, internal_error, step_error, step_error_in};
use super::guard::{call, core, core_py, count_arg, index_arg, seed_arg, Fault, Shared, Slot};
use super::world::{PyWorld, WorldState};
use crate::safety::{kind_names, KindRows, KINDS};
use crate::task::{Batch, BatchError, StepOut, Task, TaskSettings};
use crate::world::{ContactKind, StepReport};

fn f32_array<'py>(py: Python<'py>, data: Vec<f32>, shape: &[usize]) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyArray1::from_vec(py, data).reshape(shape.to_vec())?.into_any())
}
fn f64_array<'py>(py: Python<'py>, data: Vec<f64>, shape: &[usize]) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyArray1::from_vec(py, data).reshape(shape.to_vec())?.into_any())
}
fn bool_array<'py>(py: Python<'py>, data: Vec<bool>, shape: &[usize]) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyArray1::from_vec(py, data).reshape(shape.to_vec())?.into_any())
}

/// Arrays copied from slices of the core's reused buffers (one copy, no intermediate Vec).
fn f32_slice<'py>(py: Python<'py>, data: &[f32], shape: &[usize]) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyArray1::from_slice(py, data).reshape(shape.to_vec())?.into_any())
}
fn f64_slice<'py>(py: Python<'py>, data: &[f64], shape: &[usize]) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyArray1::from_slice(py, data).reshape(shape.to_vec())?.into_any())
}
fn bool_slice<'py>(py: Python<'py>, data: &[bool], shape: &[usize]) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyArray1::from_slice(py, data).reshape(shape.to_vec())?.into_any())
}

/// Row-major (n, 5) from a per-kind array of per-agent vectors.
fn by_agent<T: Copy>(per_kind: &KindRows<T>, n: usize) -> Vec<T> {
    (0..n).flat_map(|i| KINDS.map(|k| per_kind[k as usize][i])).collect()
}

/// Actions as a flat float64 vector of the given shape, or ActionError naming the shape.
fn extract_actions<'py>(
    py: Python<'py>,
    actions: &Bound<'py, PyAny>,
    shape: &[usize],
    names: &str,
) -> PyResult<Vec<f64>> {
    let arr: PyArrayLikeDyn<'py, f64, AllowTypeChange> = actions
        .extract()
        .map_err(|_| action_error(py, format!("actions must be a numeric array of shape {shape:?} = ({names})")))?;
    if arr.shape() != shape {
        return Err(action_error(py, format!("actions must have shape {shape:?} = ({names}), got {:?}", arr.shape())));
    }
    Ok(match arr.as_slice() {
        Ok(s) => s.to_vec(),
        Err(_) => arr.as_array().iter().copied().collect(),
    })
}

/// The index i of an agent named "agent_i" (i < n), or KeyError.
fn agent_index(py: Python<'_>, key: &Bound<'_, PyAny>, n: usize) -> PyResult<usize> {
    let parsed = key.cast::<PyString>().ok().and_then(|s| {
        let s = s.to_str().ok()?;
        let digits = s.strip_prefix("agent_")?;
        let i: usize = digits.parse().ok()?;
        (i < n && digits == i.to_string()).then_some(i)
    });
    parsed.ok_or_else(|| {
        let names: Vec<String> = (0..n).map(|i| format!("'agent_{i}'")).collect();
        let shown = key.repr().map(|r| r.to_string()).unwrap_or_else(|_| "?".into());
        let _ = py;
        pyo3::exceptions::PyKeyError::new_err(format!("unknown agent {shown}; agents are [{}]", names.join(", ")))
    })
}

/// One agent's action into `u` (n_input values): a float32/float64 vector, any array-like
/// of that many numbers (extra axes of length 1 are fine), or one number for all.
fn read_action(py: Python<'_>, act: &Bound<'_, PyAny>, u: &mut [f64], agent: &Bound<'_, PyAny>) -> PyResult<()> {
    if let Ok(a) = act.cast::<PyArray1<f32>>() {
        if let Ok(ro) = a.try_readonly() {
            if let Ok(s) = ro.as_slice() {
                if s.len() == u.len() {
                    u.iter_mut().zip(s).for_each(|(x, y)| *x = *y as f64);
                    return Ok(());
                }
            }
        }
    }
    let arr: PyArrayLikeDyn<'_, f64, AllowTypeChange> = act.extract().map_err(|_| {
        action_error(
            py,
            format!(
                "the action of {} must be {} numbers",
                agent.repr().map(|r| r.to_string()).unwrap_or_default(),
                u.len()
            ),
        )
    })?;
    let view = arr.as_array();
    if view.len() == u.len() && view.shape().iter().filter(|&&k| k != 1).count() <= 1 {
        u.iter_mut().zip(view.iter()).for_each(|(x, y)| *x = *y);
    } else {
        return Err(action_error(
            py,
            format!(
                "the action of {} must have shape ({},), got {:?}",
                agent.repr().map(|r| r.to_string()).unwrap_or_default(),
                u.len(),
                view.shape()
            ),
        ));
    }
    Ok(())
}

fn settings(py: Python<'_>, json: &str) -> PyResult<TaskSettings> {
    TaskSettings::from_json_str(json).map_err(|e| config_error(py, &e))
}

fn contacts_to_py<'py>(py: Python<'py>, r: &StepReport) -> PyResult<Bound<'py, PyList>> {
    let l = PyList::empty(py);
    for c in &r.contacts {
        l.append((c.kind.name(), c.a, c.b, c.started, c.time))?;
    }
    Ok(l)
}

fn step_out_to_py<'py>(py: Python<'py>, o: &StepOut, n: usize, m: usize, d: usize) -> PyResult<Bound<'py, PyDict>> {
    let r = &o.report;
    let out = PyDict::new(py);
    out.set_item("violations_tight", bool_array(py, by_agent(&r.violations_tight, n), &[n, 5])?)?;
    out.set_item("in_contact", bool_array(py, by_agent(&r.in_contact, n), &[n, 5])?)?;
    out.set_item("contacts", contacts_to_py(py, r)?)?;
    out.set_item("saturated", bool_slice(py, &r.saturated, &[n])?)?;
    out.set_item("time", r.time)?;
    out.set_item("step", r.step)?;
    out.set_item("applied", f64_slice(py, &r.applied, &[n, m])?)?;
    out.set_item("obs", f32_slice(py, &o.obs, &[n, d])?)?;
    out.set_item("reward", f64_slice(py, &o.reward, &[n])?)?;
    out.set_item("cost", f64_slice(py, &o.cost, &[n])?)?;
    out.set_item("costs", f64_slice(py, &o.costs, &[n, 5])?)?;
    out.set_item("margins", f64_slice(py, &o.margins, &[n, 5])?)?;
    out.set_item("terminated", bool_slice(py, &o.terminated, &[n])?)?;
    out.set_item("truncated", bool_slice(py, &o.truncated, &[n])?)?;
    out.set_item("goal_reached", bool_slice(py, &o.goal_reached, &[n])?)?;
    Ok(out)
}

/// The learning task of one world: observations, rewards, costs, terminations, seeds
/// and scenario randomisation (src/task/). The world is passed to each call.
#[pyclass(name = "Task", module = "swarmpc._core", frozen)]
pub struct PyTask {
    state: Shared<Task>,
}

/// Mark the task and its world unusable when a call on them was cut short.
fn mark_both(task: &mut Slot<Task>, world: &mut Slot<WorldState>, fault: Fault, entry: &str, py: Python<'_>) -> PyErr {
    let why = match &fault {
        Fault::Panic(_) => format!("{entry} failed inside the core (InternalError) partway"),
        Fault::Interrupted => format!("{entry} was interrupted (KeyboardInterrupt) partway"),
    };
    task.mark(why.clone());
    world.mark(why);
    fault.into_py(py, entry)
}

impl PyTask {
    /// One step of the task and its world with the flat actions `u` under the core's
    /// guard (a bad action: the world unchanged; a fault: both marked), then `out` of the
    /// task's outputs and the observation size.
    fn step_then<'py, T>(
        &self,
        py: Python<'py>,
        world: &Bound<'py, PyWorld>,
        u: &[f64],
        entry: &str,
        out: impl FnOnce(&crate::task::StepOut, usize) -> PyResult<T>,
    ) -> PyResult<T> {
        let mut ts = self.state.usable(py)?;
        let mut ws = world.get().state.usable(py)?;
        let d = ts.v.obs_dim(&ws.v.inner);
        let (task, w) = (&mut ts.v, &mut ws.v.inner);
        match core(py, entry, || task.step_in_place(w, u).map(|_| ())) {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(step_error(py, &e)),
            Err(fault) => return Err(mark_both(&mut ts, &mut ws, fault, entry, py)),
        }
        drop(ws);
        out(ts.v.last_out(), d)
    }
}

#[pymethods]
impl PyTask {
    #[new]
    #[pyo3(signature = (world, settings_json = "{}"))]
    fn new(py: Python<'_>, world: PyRef<'_, PyWorld>, settings_json: &str) -> PyResult<PyTask> {
        call(py, "Task.__init__", || {
            let s = settings(py, settings_json)?;
            let w = world.state.usable(py)?;
            let task = Task::new(s, &w.v.inner).map_err(|e| config_error(py, &e))?;
            Ok(PyTask { state: Shared::new("Task", task) })
        })
    }

    /// Start an episode (see src/task/mod.rs for the seed sequence). With randomisation,
    /// `world` is rebuilt in place on a fresh scenario. Returns obs (n_agents, obs_dim).
    /// On ConfigError (no scenario found) the task and the world are unchanged.
    #[pyo3(signature = (world, seed = None))]
    fn reset<'py>(
        &self,
        py: Python<'py>,
        world: &Bound<'py, PyWorld>,
        seed: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        call(py, "Task.reset", || {
            let seed = seed_arg(py, seed, "seed")?;
            let mut ts = self.state.lock(py)?;
            let mut ws = world.get().state.lock(py)?;
            let (task, w) = (&mut ts.v, &mut ws.v.inner);
            let r = core(py, "Task.reset", || task.reset(w, seed));
            let obs = match r {
                Ok(r) => r.map_err(|e| config_error(py, &e))?,
                Err(fault) => return Err(mark_both(&mut ts, &mut ws, fault, "Task.reset", py)),
            };
            if ts.v.varies_scenario() {
                let cfg = PyConfig { inner: ws.v.inner.scenario().clone() };
                ws.v.config = Py::new(py, cfg)?;
            }
            ts.restored();
            ws.restored();
            let (n, d) = (ws.v.inner.n_agents(), ts.v.obs_dim(&ws.v.inner));
            f32_array(py, obs, &[n, d])
        })
    }

    /// One control step with float64 actions (n_agents, n_input). Agents already done
    /// get zero input. Returns a dict of arrays (see _core.pyi).
    fn step<'py>(
        &self,
        py: Python<'py>,
        world: &Bound<'py, PyWorld>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        call(py, "Task.step", || {
            let (n, m) = {
                let w = world.get().state.usable(py)?;
                (w.v.inner.n_agents(), w.v.inner.n_input())
            };
            let flat = extract_actions(py, actions, &[n, m], "n_agents, n_input")?;
            self.step_then(py, world, &flat, "Task.step", |out, d| step_out_to_py(py, out, n, m, d))
        })
    }

    /// The whole step of the parallel PettingZoo env in one call (navigation.py):
    /// `actions` maps agent names ("agent_i") to actions (None: zero input), `live` lists
    /// the live agents' names. Returns (obs (n_agents, obs_dim), {name: obs row},
    /// rewards, terminations, truncations, infos, the names still live), every dict over
    /// `live` in its order. An unknown name raises KeyError; an action that is not
    /// n_input finite numbers raises ActionError (the world is then unchanged).
    fn step_agents<'py>(
        &self,
        py: Python<'py>,
        world: &Bound<'py, PyWorld>,
        actions: &Bound<'py, PyDict>,
        live: &Bound<'py, PyList>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        call(py, "Task.step_agents", || {
            let (n, m) = {
                let w = world.get().state.usable(py)?;
                (w.v.inner.n_agents(), w.v.inner.n_input())
            };
            let mut u = vec![0.0; n * m];
            for (key, act) in actions.iter() {
                let i = agent_index(py, &key, n)?;
                if !act.is_none() {
                    read_action(py, &act, &mut u[i * m..(i + 1) * m], &key)?;
                }
            }
            self.step_then(py, world, &u, "Task.step_agents", |out, d| agents_out(py, out, n, d, live))
        })
    }

    /// The full output of the last step, as `step` returns it (None before the first).
    fn last_output<'py>(&self, py: Python<'py>, world: PyRef<'py, PyWorld>) -> PyResult<Bound<'py, PyAny>> {
        call(py, "Task.last_output", || {
            let ts = self.state.usable(py)?;
            let o = ts.v.last_out();
            if o.report.step == 0 {
                return Ok(py.None().into_bound(py));
            }
            let w = world.state.usable(py)?;
            let (n, m, d) = (w.v.inner.n_agents(), w.v.inner.n_input(), ts.v.obs_dim(&w.v.inner));
            Ok(step_out_to_py(py, o, n, m, d)?.into_any())
        })
    }

    /// Current observations (n_agents, obs_dim) without stepping.
    fn observe<'py>(&self, py: Python<'py>, world: PyRef<'py, PyWorld>) -> PyResult<Bound<'py, PyAny>> {
        call(py, "Task.observe", || {
            let ts = self.state.usable(py)?;
            let w = world.state.usable(py)?;
            let (n, d) = (w.v.inner.n_agents(), ts.v.obs_dim(&w.v.inner));
            f32_array(py, ts.v.observe_all(&w.v.inner), &[n, d])
        })
    }

    fn obs_dim(&self, py: Python<'_>, world: PyRef<'_, PyWorld>) -> PyResult<usize> {
        call(py, "Task.obs_dim", || Ok(self.state.lock(py)?.v.obs_dim(&world.state.lock(py)?.v.inner)))
    }
    /// (name, offset, length, slot_size) of each observation block.
    fn layout(&self, py: Python<'_>, world: PyRef<'_, PyWorld>) -> PyResult<Vec<(String, usize, usize, usize)>> {
        call(py, "Task.layout", || {
            let ts = self.state.lock(py)?;
            let w = world.state.lock(py)?;
            Ok(ts
                .v
                .observer
                .spec
                .layout(w.v.inner.model())
                .into_iter()
                .map(|(a, b, c, d)| (a.to_string(), b, c, d))
                .collect())
        })
    }
    #[getter]
    fn max_cycles(&self, py: Python<'_>) -> PyResult<usize> {
        call(py, "Task.max_cycles", || Ok(self.state.lock(py)?.v.max_cycles()))
    }
    #[getter]
    fn randomized(&self, py: Python<'_>) -> PyResult<bool> {
        call(py, "Task.randomized", || Ok(self.state.lock(py)?.v.randomized()))
    }
    #[getter]
    fn done<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        call(py, "Task.done", || {
            let ts = self.state.usable(py)?;
            bool_array(py, ts.v.done().to_vec(), &[ts.v.done().len()])
        })
    }
    /// Order of the kinds in the rows of `costs` and `margins`.
    #[staticmethod]
    fn kinds(py: Python<'_>) -> PyResult<Vec<&'static str>> {
        call(py, "Task.kinds", || Ok(kind_names().to_vec()))
    }
}

/// The tuple `step_agents` returns, from the task's last step.
fn agents_out<'py>(
    py: Python<'py>,
    o: &StepOut,
    n: usize,
    d: usize,
    live: &Bound<'py, PyList>,
) -> PyResult<Bound<'py, PyTuple>> {
    let obs_all = f32_slice(py, &o.obs, &[n, d])?;
    let obs = PyDict::new(py);
    let rewards = PyDict::new(py);
    let terms = PyDict::new(py);
    let truncs = PyDict::new(py);
    let infos = PyDict::new(py);
    let still = PyList::empty(py);
    let kinds = KINDS.map(|k| PyString::intern(py, k.name()));
    let (k_cost, k_costs, k_margins, k_contacts, k_goal) = (
        intern!(py, "cost"),
        intern!(py, "costs"),
        intern!(py, "margins"),
        intern!(py, "contacts"),
        intern!(py, "goal_reached"),
    );
    for a in live.iter() {
        let i = agent_index(py, &a, n)?;
        obs.set_item(&a, obs_all.get_item(i)?)?;
        rewards.set_item(&a, o.reward[i])?;
        terms.set_item(&a, o.terminated[i])?;
        truncs.set_item(&a, o.truncated[i])?;
        let info = PyDict::new(py);
        info.set_item(k_cost, o.cost[i])?;
        let costs = PyDict::new(py);
        let margins = PyDict::new(py);
        for k in 0..5 {
            costs.set_item(&kinds[k], o.costs[i * 5 + k])?;
            margins.set_item(&kinds[k], o.margins[i * 5 + k])?;
        }
        info.set_item(k_costs, costs)?;
        info.set_item(k_margins, margins)?;
        let contacts = PyList::empty(py);
        for c in &o.report.contacts {
            if c.a == i || (c.kind == ContactKind::Agent && c.b == i) {
                let e = PyDict::new(py);
                e.set_item(intern!(py, "kind"), c.kind.name())?;
                e.set_item(intern!(py, "a"), c.a)?;
                e.set_item(intern!(py, "b"), c.b)?;
                e.set_item(intern!(py, "started"), c.started)?;
                e.set_item(intern!(py, "time"), c.time)?;
                contacts.append(e)?;
            }
        }
        info.set_item(k_contacts, contacts)?;
        info.set_item(k_goal, o.goal_reached[i])?;
        infos.set_item(&a, info)?;
        if !(o.terminated[i] || o.truncated[i]) {
            still.append(&a)?;
        }
    }
    PyTuple::new(
        py,
        [
            obs_all,
            obs.into_any(),
            rewards.into_any(),
            terms.into_any(),
            truncs.into_any(),
            infos.into_any(),
            still.into_any(),
        ],
    )
}

/// Many worlds stepped in parallel (rayon) with automatic reset (src/task/batch.rs).
#[pyclass(name = "Batch", module = "swarmpc._core", frozen)]
pub struct PyBatch {
    state: Shared<Batch>,
    /// Fixed at construction (readable while the batch must be reset).
    dims: (usize, usize, usize, usize, usize),
}

/// The most envs a batch is built with.
const MAX_ENVS: usize = 1 << 24;

#[pymethods]
impl PyBatch {
    #[new]
    #[pyo3(signature = (config, num_envs, seed = None, settings_json = "{}"))]
    fn new(
        py: Python<'_>,
        config: PyRef<'_, PyConfig>,
        num_envs: &Bound<'_, PyAny>,
        seed: Option<&Bound<'_, PyAny>>,
        settings_json: &str,
    ) -> PyResult<PyBatch> {
        call(py, "Batch.__init__", || {
            let num_envs = count_arg(py, num_envs, "num_envs", MAX_ENVS)?;
            let seed = seed_arg(py, seed, "seed")?.unwrap_or(0);
            let s = settings(py, settings_json)?;
            let scenario = config.inner.clone();
            let inner = core_py(py, "Batch.__init__", move || Batch::new(scenario, s, num_envs, seed))?
                .map_err(|e| config_error(py, &e))?;
            let dims =
                (inner.num_envs(), inner.n_agents(), inner.n_input(), inner.obs_dim(), inner.envs[0].task.max_cycles());
            Ok(PyBatch { state: Shared::new("Batch", inner), dims })
        })
    }

    /// Reset the envs in `indices` (all when None); returns obs (num_envs, n_agents, obs_dim).
    /// On ConfigError no env is changed.
    #[pyo3(signature = (seed = None, indices = None))]
    fn reset<'py>(
        &self,
        py: Python<'py>,
        seed: Option<&Bound<'py, PyAny>>,
        indices: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        call(py, "Batch.reset", || {
            let seed = seed_arg(py, seed, "seed")?;
            let (nb, n, _, d, _) = self.dims;
            let indices = match indices.filter(|i| !i.is_none()) {
                None => None,
                Some(ix) => {
                    let mut v = Vec::new();
                    for i in ix.try_iter()? {
                        let i = i?;
                        v.push(
                            index_arg(&i, "env", nb)
                                .map_err(|e| field_error(py, "indices", e.value(py).to_string()))?,
                        );
                    }
                    Some(v)
                }
            };
            // Only a full reset makes a batch whose step was cut short whole again.
            let mut s = if indices.is_some() { self.state.usable(py)? } else { self.state.lock(py)? };
            let obs =
                s.run(py, "Batch.reset", |b| b.reset(seed, indices.as_deref()))?.map_err(|e| config_error(py, &e))?;
            s.restored();
            f32_array(py, obs, &[nb, n, d])
        })
    }

    /// Step all envs with float64 actions (num_envs, n_agents, n_input).
    fn step<'py>(&self, py: Python<'py>, actions: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyDict>> {
        call(py, "Batch.step", || {
            let (nb, n, m, d, _) = self.dims;
            let flat = extract_actions(py, actions, &[nb, n, m], "num_envs, n_agents, n_input")?;
            let mut s = self.state.usable(py)?;
            let o = match s.run(py, "Batch.step", |b| b.step(&flat))? {
                Ok(o) => o,
                Err(BatchError::Action(e)) => return Err(step_error(py, &e)),
                Err(BatchError::NextEpisode(e)) => return Err(config_error(py, &e)),
                Err(BatchError::Env { env, error }) => {
                    s.mark(format!("Batch.step failed partway (env {env}: {error})"));
                    return Err(step_error_in(py, &error, &format!("env {env}: ")));
                }
            };
            drop(s);
            let out = PyDict::new(py);
            out.set_item("obs", f32_array(py, o.obs, &[nb, n, d])?)?;
            out.set_item("reward", f64_array(py, o.reward, &[nb, n])?)?;
            out.set_item("cost", f64_array(py, o.cost, &[nb, n])?)?;
            out.set_item("costs", f64_array(py, o.costs, &[nb, n, 5])?)?;
            out.set_item("margins", f64_array(py, o.margins, &[nb, n, 5])?)?;
            out.set_item("terminated", bool_array(py, o.terminated, &[nb, n])?)?;
            out.set_item("truncated", bool_array(py, o.truncated, &[nb, n])?)?;
            out.set_item("goal_reached", bool_array(py, o.goal_reached, &[nb, n])?)?;
            out.set_item("done", bool_array(py, o.done, &[nb])?)?;
            Ok(out)
        })
    }

    /// Last observations of each env's previous episode, (num_envs, n_agents, obs_dim).
    #[getter]
    fn final_observation<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        call(py, "Batch.final_observation", || {
            let (nb, n, _, d, _) = self.dims;
            f32_array(py, self.state.usable(py)?.v.final_obs.clone(), &[nb, n, d])
        })
    }
    /// Episode metrics of env `b`'s previous episode (None before its first ends).
    fn final_metrics<'py>(&self, py: Python<'py>, b: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        call(py, "Batch.final_metrics", || {
            let b = index_arg(b, "env", self.dims.0)?;
            let rec = self.state.usable(py)?.v.final_metrics[b].clone();
            match rec {
                None => Ok(py.None().into_bound(py)),
                Some(v) => json_to_py(py, &v.metrics().to_json()),
            }
        })
    }
    /// The record of env `b`'s previous episode (None before its first ends): a handle
    /// that later episodes do not change; its `metrics()` builds the metrics dict.
    fn final_record(&self, py: Python<'_>, b: &Bound<'_, PyAny>) -> PyResult<Option<PyEpisodeRecord>> {
        call(py, "Batch.final_record", || {
            let b = index_arg(b, "env", self.dims.0)?;
            Ok(self.state.usable(py)?.v.final_metrics[b].clone().map(|inner| PyEpisodeRecord { inner }))
        })
    }
    /// Episode metrics so far of env `b`'s running episode.
    fn episode_metrics<'py>(&self, py: Python<'py>, b: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        call(py, "Batch.episode_metrics", || {
            let v = self.with_env(py, b, |e| e.world.episode_metrics().to_json())?;
            json_to_py(py, &v)
        })
    }
    /// The scenario env `b` runs now (differs per env and episode with randomisation).
    fn config(&self, py: Python<'_>, b: &Bound<'_, PyAny>) -> PyResult<PyConfig> {
        call(py, "Batch.config", || Ok(PyConfig { inner: self.with_env(py, b, |e| e.world.scenario().clone())? }))
    }
    /// p_i(t) of env `b`, (n_agents, 3).
    fn positions<'py>(&self, py: Python<'py>, b: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        call(py, "Batch.positions", || {
            let p = self.with_env(py, b, |e| e.world.positions().to_vec())?;
            super::convert::points(py, &p)
        })
    }
    /// z_i(t) of env `b`, (n_agents, n_state).
    fn states<'py>(&self, py: Python<'py>, b: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        call(py, "Batch.states", || {
            let (z, n, ns) = self.with_env(py, b, |e| (e.world.states(), e.world.n_agents(), e.world.n_state()))?;
            super::convert::array2(py, z, n, ns)
        })
    }
    /// Control steps taken in each env's running episode, (num_envs,).
    #[getter]
    fn step_counts(&self, py: Python<'_>) -> PyResult<Vec<usize>> {
        call(py, "Batch.step_counts", || {
            Ok(self.state.usable(py)?.v.envs.iter().map(|e| e.world.step_count()).collect())
        })
    }
    #[getter]
    fn num_envs(&self, py: Python<'_>) -> PyResult<usize> {
        call(py, "Batch.num_envs", || Ok(self.dims.0))
    }
    #[getter]
    fn n_agents(&self, py: Python<'_>) -> PyResult<usize> {
        call(py, "Batch.n_agents", || Ok(self.dims.1))
    }
    #[getter]
    fn n_input(&self, py: Python<'_>) -> PyResult<usize> {
        call(py, "Batch.n_input", || Ok(self.dims.2))
    }
    #[getter]
    fn obs_dim(&self, py: Python<'_>) -> PyResult<usize> {
        call(py, "Batch.obs_dim", || Ok(self.dims.3))
    }
    #[getter]
    fn max_cycles(&self, py: Python<'_>) -> PyResult<usize> {
        call(py, "Batch.max_cycles", || Ok(self.dims.4))
    }
    fn __len__(&self, py: Python<'_>) -> PyResult<usize> {
        call(py, "Batch.__len__", || Ok(self.dims.0))
    }
}

impl PyBatch {
    /// `f` of env `b` (IndexError out of range).
    fn with_env<R>(&self, py: Python<'_>, b: &Bound<'_, PyAny>, f: impl FnOnce(&crate::task::Env) -> R) -> PyResult<R> {
        let b = index_arg(b, "env", self.dims.0)?;
        Ok(f(&self.state.usable(py)?.v.envs[b]))
    }
}

/// The metrics of one finished episode of a batch env, built on demand.
#[pyclass(name = "EpisodeRecord", module = "swarmpc._core", frozen)]
pub struct PyEpisodeRecord {
    inner: std::sync::Arc<crate::world::EpisodeRecord>,
}

#[pymethods]
impl PyEpisodeRecord {
    /// The episode metrics (the same dict as `World.episode_metrics()` at the episode's end).
    fn metrics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        call(py, "EpisodeRecord.metrics", || json_to_py(py, &self.inner.metrics().to_json()))
    }
}

/// The reward weights a task uses when its settings name none (`RewardSettings::default`),
/// as a dict of the settings' keys: the one source of the Python defaults.
#[pyfunction]
fn reward_defaults(py: Python<'_>) -> PyResult<Bound<'_, PyAny>> {
    call(py, "reward_defaults", || {
        let v = serde_json::to_value(crate::task::RewardSettings::default())
            .map_err(|e| internal_error(py, format!("reward defaults: {e}")))?;
        json_to_py(py, &v)
    })
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(reward_defaults, m)?)?;
    m.add_class::<PyTask>()?;
    m.add_class::<PyEpisodeRecord>()?;
    m.add_class::<PyBatch>()?;
    Ok(())
}
