//! The DNMPC in closed loop with the Rapier world: each step, every agent's local
//! view comes from the world, the policy solves, the world steps. Output types are
//! plain serialisable data (Vec<f64>, typed records) for the Python binding and the CLI.

use serde::Serialize;

use super::config::ControllerConfig;
use super::flow::{DnmpcPolicy, StepDiagnostics};
use super::MpcError;
use crate::config::Scenario;
use crate::world::{EpisodeMetrics, World};

/// Everything logged by a closed-loop run with the world.
#[derive(Clone, Debug, Serialize)]
pub struct RunLog {
    pub scenario: String,
    pub controller: String,
    pub n_agents: usize,
    pub n_state: usize,
    pub n_input: usize,
    pub control_period: f64,
    /// t_k, k = 0..=steps.
    pub times: Vec<f64>,
    /// z(t_k): n_agents × n_state per step, row-major.
    pub states: Vec<Vec<f64>>,
    /// Inputs the controller chose at t_k (n_agents × n_input).
    pub inputs: Vec<Vec<f64>>,
    /// V_i(t_k) = e_iᵀ P e_i.
    pub lyapunov: Vec<Vec<f64>>,
    pub eps_omega: Vec<f64>,
    pub diagnostics: Vec<StepDiagnostics>,
    /// The world's episode metrics (safety at substep resolution).
    pub episode_metrics: EpisodeMetrics,
    pub solve_time_median_s: f64,
    pub solve_time_p90_s: f64,
    pub solve_time_max_s: f64,
}

impl RunLog {
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or(serde_json::Value::Null)
    }
}

/// Run `steps` control steps (None: the scenario's episode length) of the DNMPC in the world.
pub fn run(
    scenario: &Scenario,
    cfg: &ControllerConfig,
    steps: Option<usize>,
    seed: Option<u64>,
) -> Result<RunLog, MpcError> {
    let mut policy = DnmpcPolicy::new(scenario, cfg)?;
    let mut world = World::new(scenario.clone());
    world.reset(seed);
    policy.reset(seed);
    let n_agents = world.n_agents();
    let steps = steps.unwrap_or_else(|| scenario.steps());
    let lyap = |policy: &DnmpcPolicy, states: &[f64], n: usize| -> Vec<f64> {
        (0..n_agents)
            .map(|i| {
                policy.controller(i).map_or(0.0, |c| c.lyapunov(&states[i * n..(i + 1) * n], &scenario.agents[i].goal))
            })
            .collect()
    };
    let n = world.n_state();
    let eps_omega = (0..n_agents).map(|i| policy.controller(i).map_or(0.0, |c| c.design().eps_omega)).collect();
    let mut times = vec![world.time()];
    let s0 = world.states();
    let mut lyapunov = vec![lyap(&policy, &s0, n)];
    let mut states = vec![s0];
    let mut inputs = Vec::new();
    let mut diagnostics = Vec::new();
    for _ in 0..steps {
        let views: Vec<_> = (0..n_agents).map(|i| world.local_view(i)).collect();
        let (u, diag) = policy.act(&views)?;
        world.step(&u).map_err(|e| MpcError::Flow(format!("world rejected the inputs: {e}")))?;
        inputs.push(u);
        diagnostics.push(diag);
        times.push(world.time());
        let s = world.states();
        lyapunov.push(lyap(&policy, &s, n));
        states.push(s);
    }
    let mut t: Vec<f64> = diagnostics.iter().flat_map(|d| d.reports.iter().map(|r| r.wall_time_s)).collect();
    t.sort_by(|a, b| a.total_cmp(b));
    let pct = |q: f64| if t.is_empty() { 0.0 } else { t[((t.len() - 1) as f64 * q).round() as usize] };
    Ok(RunLog {
        scenario: scenario.name.clone(),
        controller: cfg.name.clone(),
        n_agents,
        n_state: n,
        n_input: world.n_input(),
        control_period: scenario.timing.control_period,
        times,
        states,
        inputs,
        lyapunov,
        eps_omega,
        diagnostics,
        episode_metrics: world.episode_metrics(),
        solve_time_median_s: pct(0.5),
        solve_time_p90_s: pct(0.9),
        solve_time_max_s: t.last().copied().unwrap_or(0.0),
    })
}
