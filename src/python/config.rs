//! `Config`: a validated scenario, and `random_scenario`.

use pyo3::prelude::*;

use super::convert::{array1, array2};
use super::errors::{config_error, guard};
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
        let text = text.to_owned();
        let r = guard(py, || Scenario::from_json_str(&text))?;
        r.map(|inner| PyConfig { inner }).map_err(|e| config_error(py, &e))
    }
    fn to_json(&self) -> String {
        serde_json::to_string_pretty(&self.inner.to_json()).unwrap_or_default()
    }
    fn summary(&self) -> String {
        summary(&self.inner)
    }
    fn __repr__(&self) -> String {
        format!(
            "Config(name={:?}, n_agents={}, model={:?})",
            self.inner.name,
            self.inner.n_agents(),
            self.inner.model().name()
        )
    }
    #[getter]
    fn name(&self) -> String {
        self.inner.name.clone()
    }
    #[getter]
    fn description(&self) -> String {
        self.inner.description.clone()
    }
    #[getter]
    fn n_agents(&self) -> usize {
        self.inner.n_agents()
    }
    #[getter]
    fn agent_names(&self) -> Vec<String> {
        self.inner.agents.iter().map(|a| a.name.clone()).collect()
    }
    #[getter]
    fn model(&self) -> &'static str {
        self.inner.model().name()
    }
    #[getter]
    fn n_state(&self) -> usize {
        self.inner.model().n_state()
    }
    #[getter]
    fn n_input(&self) -> usize {
        self.inner.model().n_input()
    }
    /// Names of z's components (the model's).
    #[getter]
    fn state_names(&self) -> Vec<&'static str> {
        self.inner.model().state_names().to_vec()
    }
    #[getter]
    fn input_names(&self) -> Vec<&'static str> {
        self.inner.model().input_names().to_vec()
    }
    /// Indices of p in z (2 for planar models).
    #[getter]
    fn position_indices(&self) -> Vec<usize> {
        self.inner.model().position_indices().to_vec()
    }
    /// Indices of the angles wrapped to (−π, π] in errors z − z_des.
    #[getter]
    fn wrapped_angle_indices(&self) -> Vec<usize> {
        self.inner.model().wrapped_angle_indices().to_vec()
    }
    /// True when the model lives in the plane z = 0.
    #[getter]
    fn planar(&self) -> bool {
        self.inner.model().planar()
    }
    #[getter]
    fn control_period(&self) -> f64 {
        self.inner.timing.control_period
    }
    #[getter]
    fn substeps(&self) -> u32 {
        self.inner.timing.substeps
    }
    #[getter]
    fn steps(&self) -> usize {
        self.inner.steps()
    }
    #[getter]
    fn epsilon(&self) -> f64 {
        self.inner.epsilon
    }
    #[getter]
    fn seed(&self) -> u64 {
        self.inner.seed
    }
    #[getter]
    fn neighbours(&self) -> Vec<Vec<usize>> {
        self.inner.neighbours.clone()
    }
    #[getter]
    fn radii<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        array1(py, self.per_agent(|a| a.radius))
    }
    #[getter]
    fn input_bounds<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        array1(py, self.per_agent(|a| a.input_bound))
    }
    #[getter]
    fn sensing_ranges<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        array1(py, self.per_agent(|a| a.sensing_range))
    }
    #[getter]
    fn detection_ranges<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        array1(py, self.per_agent(|a| a.detection_range))
    }
    #[getter]
    fn initial_states<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let flat: Vec<f64> = self.inner.agents.iter().flat_map(|a| a.initial.clone()).collect();
        array2(py, flat, self.inner.n_agents(), self.inner.model().n_state())
    }
    #[getter]
    fn goals<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let flat: Vec<f64> = self.inner.agents.iter().flat_map(|a| a.goal.clone()).collect();
        array2(py, flat, self.inner.n_agents(), self.inner.model().n_state())
    }
    #[getter]
    fn workspace<'py>(&self, py: Python<'py>) -> (Bound<'py, PyAny>, f64) {
        (array1(py, self.inner.workspace.center.to_vec()), self.inner.workspace.radius)
    }
    #[getter]
    fn obstacles<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let flat: Vec<f64> =
            self.inner.obstacles.iter().flat_map(|o| [o.center[0], o.center[1], o.center[2], o.radius]).collect();
        array2(py, flat, self.inner.obstacles.len(), 4)
    }
    #[getter]
    fn masses<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        array1(
            py,
            self.per_agent(|a| match &a.dynamics {
                DynamicsModel::RigidBody(rb) => rb.mass,
                DynamicsModel::Unicycle(_) => f64::NAN,
            }),
        )
    }
    #[getter]
    fn inertias<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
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
    }
    #[getter]
    fn gravity<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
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
    }
    #[getter]
    fn disturbance_bound(&self) -> f64 {
        self.inner.disturbance.bound()
    }
}

/// A random scenario that passes validation (rejection sampling); see the README.
#[pyfunction]
#[pyo3(signature = (n_agents, n_obstacles, seed, ranges_json = "{}"))]
pub fn random_scenario(
    py: Python<'_>,
    n_agents: usize,
    n_obstacles: usize,
    seed: u64,
    ranges_json: &str,
) -> PyResult<PyConfig> {
    let text = ranges_json.to_owned();
    let r = py.detach(move || {
        std::panic::catch_unwind(|| {
            RandomRanges::from_json_str(&text).and_then(|g| core_random(n_agents, n_obstacles, seed, &g))
        })
    });
    match r {
        Ok(Ok(inner)) => Ok(PyConfig { inner }),
        Ok(Err(e)) => Err(config_error(py, &e)),
        Err(_) => Err(super::errors::internal_error(py, "internal error in random_scenario".into())),
    }
}
