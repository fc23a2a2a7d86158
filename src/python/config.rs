//! `Config`: a validated scenario, and `random_scenario`.

use pyo3::prelude::*;

use super::convert::{array1, array2};
use super::errors::config_error;
use super::guard::{call, core_py, count_arg, seed_arg};
use crate::config::random::{random_scenario as core_random, RandomRanges};
use crate::config::Scenario;
use crate::dynamics::DynamicsModel;

#[pyclass(name = "Config", module = "swarmpc._core", frozen)]
#[derive(Clone)]
pub struct PyConfig {
    pub inner: Scenario,
}

impl PyConfig {
    fn per_agent(&self, f: impl Fn(&crate::config::AgentConfig) -> f64) -> Vec<f64> {
        self.inner.agents.iter().map(f).collect()
    }
}

/// Human-readable summary used by `swarmpc validate`.
pub fn summary(s: &Scenario) -> String {
    let mut out = format!(
        "scenario `{}`: {} agents ({}), {} obstacles, workspace centre {:?} radius {}, h = {} s × {} substeps, {} steps, ε = {}\n",
        s.name,
        s.n_agents(),
        s.model().name(),
        s.obstacles.len(),
        s.workspace.center,
        s.workspace.radius,
        s.timing.control_period,
        s.timing.substeps,
        s.steps(),
        s.epsilon
    );
    for (i, a) in s.agents.iter().enumerate() {
        let n: Vec<&str> = s.neighbours[i].iter().map(|&j| s.agents[j].name.as_str()).collect();
        out.push_str(&format!(
            "  {}: r = {}, d = {}, b = {}, ū = {}, N = {{{}}}{}\n",
            a.name,
            a.radius,
            a.sensing_range,
            a.detection_range,
            a.input_bound,
            n.join(", "),
            if s.neighbours_explicit { "" } else { " (R_i(0))" }
        ));
    }
    for (l, o) in s.obstacles.iter().enumerate() {
        out.push_str(&format!("  obstacle {l}: centre {:?}, radius {}\n", o.center, o.radius));
    }
    out.push_str(&format!("  disturbance bound w̄ = {}", s.disturbance.bound()));
    out
}

#[pymethods]
impl PyConfig {
    /// Parse and validate JSON text; raises ConfigError listing every violation.
    #[staticmethod]
    fn from_json(py: Python<'_>, text: &str) -> PyResult<PyConfig> {
        call(py, "Config.from_json", || {
            let text = text.to_owned();
            let r = core_py(py, "Config.from_json", move || Scenario::from_json_str(&text))?;
            r.map(|inner| PyConfig { inner }).map_err(|e| config_error(py, &e))
        })
    }
    fn to_json(&self, py: Python<'_>) -> PyResult<String> {
        call(py, "Config.to_json", || Ok(serde_json::to_string_pretty(&self.inner.to_json()).unwrap_or_default()))
    }
    fn summary(&self, py: Python<'_>) -> PyResult<String> {
        call(py, "Config.summary", || Ok(summary(&self.inner)))
    }
    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        call(py, "Config.__repr__", || {
            Ok(format!(
                "Config(name={:?}, n_agents={}, model={:?})",
                self.inner.name,
                self.inner.n_agents(),
                self.inner.model().name()
            ))
        })
    }
    #[getter]
    fn name(&self, py: Python<'_>) -> PyResult<String> {
        call(py, "Config.name", || Ok(self.inner.name.clone()))
    }
    #[getter]
    fn description(&self, py: Python<'_>) -> PyResult<String> {
        call(py, "Config.description", || Ok(self.inner.description.clone()))
    }
    #[getter]
    fn n_agents(&self, py: Python<'_>) -> PyResult<usize> {
        call(py, "Config.n_agents", || Ok(self.inner.n_agents()))
    }
    #[getter]
    fn agent_names(&self, py: Python<'_>) -> PyResult<Vec<String>> {
        call(py, "Config.agent_names", || Ok(self.inner.agents.iter().map(|a| a.name.clone()).collect()))
    }
    #[getter]
    fn model(&self, py: Python<'_>) -> PyResult<&'static str> {
        call(py, "Config.model", || Ok(self.inner.model().name()))
    }
    #[getter]
    fn n_state(&self, py: Python<'_>) -> PyResult<usize> {
        call(py, "Config.n_state", || Ok(self.inner.model().n_state()))
    }
    #[getter]
    fn n_input(&self, py: Python<'_>) -> PyResult<usize> {
        call(py, "Config.n_input", || Ok(self.inner.model().n_input()))
    }
    /// Names of z's components (the model's).
    #[getter]
    fn state_names(&self, py: Python<'_>) -> PyResult<Vec<&'static str>> {
        call(py, "Config.state_names", || Ok(self.inner.model().state_names().to_vec()))
    }
    #[getter]
    fn input_names(&self, py: Python<'_>) -> PyResult<Vec<&'static str>> {
        call(py, "Config.input_names", || Ok(self.inner.model().input_names().to_vec()))
    }
    /// Indices of p in z (2 for planar models).
    #[getter]
    fn position_indices(&self, py: Python<'_>) -> PyResult<Vec<usize>> {
        call(py, "Config.position_indices", || Ok(self.inner.model().position_indices().to_vec()))
    }
    /// Indices of the angles wrapped to (−π, π] in errors z − z_des.
    #[getter]
    fn wrapped_angle_indices(&self, py: Python<'_>) -> PyResult<Vec<usize>> {
        call(py, "Config.wrapped_angle_indices", || Ok(self.inner.model().wrapped_angle_indices().to_vec()))
    }
    /// True when the model lives in the plane z = 0.
    #[getter]
    fn planar(&self, py: Python<'_>) -> PyResult<bool> {
        call(py, "Config.planar", || Ok(self.inner.model().planar()))
    }
    #[getter]
    fn control_period(&self, py: Python<'_>) -> PyResult<f64> {
        call(py, "Config.control_period", || Ok(self.inner.timing.control_period))
    }
    #[getter]
    fn substeps(&self, py: Python<'_>) -> PyResult<u32> {
        call(py, "Config.substeps", || Ok(self.inner.timing.substeps))
    }
    #[getter]
    fn steps(&self, py: Python<'_>) -> PyResult<usize> {
        call(py, "Config.steps", || Ok(self.inner.steps()))
    }
    #[getter]
    fn epsilon(&self, py: Python<'_>) -> PyResult<f64> {
        call(py, "Config.epsilon", || Ok(self.inner.epsilon))
    }
    #[getter]
    fn seed(&self, py: Python<'_>) -> PyResult<u64> {
        call(py, "Config.seed", || Ok(self.inner.seed))
    }
    #[getter]
    fn neighbours(&self, py: Python<'_>) -> PyResult<Vec<Vec<usize>>> {
        call(py, "Config.neighbours", || Ok(self.inner.neighbours.clone()))
    }
    #[getter]
    fn radii<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        call(py, "Config.radii", || Ok(array1(py, self.per_agent(|a| a.radius))))
    }
    #[getter]
    fn input_bounds<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        call(py, "Config.input_bounds", || Ok(array1(py, self.per_agent(|a| a.input_bound))))
    }
    #[getter]
    fn sensing_ranges<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        call(py, "Config.sensing_ranges", || Ok(array1(py, self.per_agent(|a| a.sensing_range))))
    }
    #[getter]
    fn detection_ranges<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        call(py, "Config.detection_ranges", || Ok(array1(py, self.per_agent(|a| a.detection_range))))
    }
    #[getter]
    fn initial_states<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        call(py, "Config.initial_states", || {
            let flat: Vec<f64> = self.inner.agents.iter().flat_map(|a| a.initial.clone()).collect();
            array2(py, flat, self.inner.n_agents(), self.inner.model().n_state())
        })
    }
    #[getter]
    fn goals<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        call(py, "Config.goals", || {
            let flat: Vec<f64> = self.inner.agents.iter().flat_map(|a| a.goal.clone()).collect();
            array2(py, flat, self.inner.n_agents(), self.inner.model().n_state())
        })
    }
    #[getter]
    fn workspace<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, f64)> {
        call(py, "Config.workspace", || {
            Ok((array1(py, self.inner.workspace.center.to_vec()), self.inner.workspace.radius))
        })
    }
    #[getter]
    fn obstacles<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        call(py, "Config.obstacles", || {
            let flat: Vec<f64> =
                self.inner.obstacles.iter().flat_map(|o| [o.center[0], o.center[1], o.center[2], o.radius]).collect();
            array2(py, flat, self.inner.obstacles.len(), 4)
        })
    }
    #[getter]
    fn masses<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        call(py, "Config.masses", || {
            Ok(array1(
                py,
                self.per_agent(|a| match &a.dynamics {
                    DynamicsModel::RigidBody(rb) => rb.mass,
                    DynamicsModel::Unicycle(_) => f64::NAN,
                }),
            ))
        })
    }
    #[getter]
    fn inertias<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        call(py, "Config.inertias", || {
            let flat: Vec<f64> = self
                .inner
                .agents
                .iter()
                .flat_map(|a| match &a.dynamics {
                    DynamicsModel::RigidBody(rb) => rb.inertia,
                    DynamicsModel::Unicycle(_) => [f64::NAN; 3],
                })
                .collect();
            array2(py, flat, self.inner.n_agents(), 3)
        })
    }
    #[getter]
    fn gravity<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        call(py, "Config.gravity", || {
            let flat: Vec<f64> = self
                .inner
                .agents
                .iter()
                .flat_map(|a| match &a.dynamics {
                    DynamicsModel::RigidBody(rb) => rb.gravity,
                    DynamicsModel::Unicycle(_) => [0.0; 3],
                })
                .collect();
            array2(py, flat, self.inner.n_agents(), 3)
        })
    }
    #[getter]
    fn disturbance_bound(&self, py: Python<'_>) -> PyResult<f64> {
        call(py, "Config.disturbance_bound", || Ok(self.inner.disturbance.bound()))
    }
}

/// A random scenario that passes validation (rejection sampling); see the README.
#[pyfunction]
#[pyo3(signature = (n_agents, n_obstacles, seed, ranges_json = "{}"))]
pub fn random_scenario(
    py: Python<'_>,
    n_agents: &Bound<'_, PyAny>,
    n_obstacles: &Bound<'_, PyAny>,
    seed: &Bound<'_, PyAny>,
    ranges_json: &str,
) -> PyResult<PyConfig> {
    call(py, "random_scenario", || {
        let n_agents = count_arg(py, n_agents, "n_agents", MAX_COUNT)?;
        let n_obstacles = count_arg(py, n_obstacles, "n_obstacles", MAX_COUNT)?;
        let seed = seed_arg(py, Some(seed), "seed")?.unwrap_or_default();
        let text = ranges_json.to_owned();
        let r = core_py(py, "random_scenario", move || {
            RandomRanges::from_json_str(&text).and_then(|g| core_random(n_agents, n_obstacles, seed, &g))
        })?;
        r.map(|inner| PyConfig { inner }).map_err(|e| config_error(py, &e))
    })
}

/// The most agents or obstacles `random_scenario` is asked for (its validation is
/// quadratic in them).
const MAX_COUNT: usize = 100_000;
