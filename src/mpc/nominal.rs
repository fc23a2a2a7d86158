//! A closed loop without the world: the plant is the nominal model itself (RK4, fine
//! sub-steps) plus the scenario's disturbance, and each agent's [`LocalView`] is built
//! from the true states with ideal sensing (true obstacles, once within the detection
//! range, reported as "reconstructed"). Used by the tests and the benchmark; the
//! Rapier world is the judge elsewhere.
//!
//! Safety quantities are measured at every fine sub-step, i.e. between sampling
//! instants too.

use serde::Serialize;

use super::config::ControllerConfig;
use super::flow::{DnmpcPolicy, StepDiagnostics};
use super::MpcError;
use crate::config::{Disturbance, Scenario};
use crate::dynamics::rk4_step;
use crate::geometry::dist;
use crate::rng::Rng;
use crate::world::{LocalView, ReconstructedObstacle, SensedAgent};

/// Worst values over the whole run at fine resolution.
#[derive(Clone, Debug, Serialize)]
pub struct RunMetrics {
    /// min over neighbour pairs (i, j ∈ N_i) of ‖p_i − p_j‖.
    pub min_neighbour_distance: f64,
    pub max_neighbour_distance: f64,
    /// min over all pairs of ‖p_i − p_j‖ − (r_i + r_j): surface gap.
    pub min_pair_gap: f64,
    /// min over agents and obstacles of ‖p_i − p_O‖ (centre distance).
    pub min_obstacle_center_distance: f64,
    /// min over agents and obstacles of ‖p_i − p_O‖ − r_i − r_O.
    pub min_obstacle_gap: f64,
    pub max_input_norm: f64,
    /// Per agent: final ‖p − p_des‖ and whether the goal tolerances are met at the end.
    pub final_position_error: Vec<f64>,
    pub goal_reached: Vec<bool>,
    /// Per agent: first time V_i ≤ ε_Ω, and whether it stayed there afterwards.
    pub first_time_in_terminal_set: Vec<Option<f64>>,
    pub stays_in_terminal_set: Vec<bool>,
    /// Solves that softened constraints (max slack > 1e-6), fell back, or failed a QP.
    pub softened_solves: usize,
    pub fallback_solves: usize,
    pub solve_time_median_s: f64,
    pub solve_time_p90_s: f64,
    pub solve_time_max_s: f64,
}

/// Everything logged by a closed-loop run, in plain types.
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
    /// z(t_k): n_agents × n_state per step, row-major (steps + 1 entries).
    pub states: Vec<Vec<f64>>,
    /// u(t_k): n_agents × n_input per step.
    pub inputs: Vec<Vec<f64>>,
    /// V_i(t_k) = e_iᵀ P e_i per step.
    pub lyapunov: Vec<Vec<f64>>,
    pub eps_omega: Vec<f64>,
    pub diagnostics: Vec<StepDiagnostics>,
    pub metrics: RunMetrics,
}

impl RunLog {
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or(serde_json::Value::Null)
    }
}

/// w(t) of one agent in disturbance coordinates.
fn disturbance_at(d: &Disturbance, t: f64, rng: &mut Rng, out: &mut [f64]) {
    out.iter_mut().for_each(|x| *x = 0.0);
    match d {
        Disturbance::None => {}
        Disturbance::Sinusoidal { amplitude, frequency, phase, direction } => {
            let s = amplitude * (frequency * t + phase).sin();
            for (o, dv) in out.iter_mut().zip(direction) {
                *o = s * dv;
            }
        }
        Disturbance::Uniform { bound } => {
            let k = out.len();
            rng.in_ball(k, *bound, out);
        }
        Disturbance::Constant { value } => {
            for (o, v) in out.iter_mut().zip(value) {
                *o = *v;
            }
        }
    }
}

/// What agent i knows at time t, from the true states (ideal sensing).
pub fn local_view(scenario: &Scenario, states: &[Vec<f64>], i: usize, time: f64, seen: &mut [bool]) -> LocalView {
    let a = &scenario.agents[i];
    let model = a.dynamics.as_dyn();
    let p = model.position(&states[i]);
    let mut sensed = Vec::new();
    for (j, b) in scenario.agents.iter().enumerate() {
        if j == i {
            continue;
        }
        let pj = b.dynamics.as_dyn().position(&states[j]);
        let in_range = dist(p, pj) < a.sensing_range;
        let is_neighbour = scenario.neighbours[i].contains(&j);
        if in_range || is_neighbour {
            sensed.push(SensedAgent {
                index: j,
                radius: b.radius,
                state: states[j].clone(),
                position: pj,
                is_neighbour,
                in_range,
            });
        }
    }
    let mut obstacles = Vec::new();
    for (l, o) in scenario.obstacles.iter().enumerate() {
        if dist(p, o.center) - o.radius <= a.detection_range {
            seen[l] = true;
        }
        if seen[l] {
            obstacles.push(ReconstructedObstacle {
                id: l,
                center: o.center,
                radius: o.radius,
                n_points: 0,
                rms_residual: 0.0,
            });
        }
    }
    LocalView {
        agent: i,
        time,
        state: states[i].clone(),
        goal: a.goal.clone(),
        radius: a.radius,
        sensing_range: a.sensing_range,
        detection_range: a.detection_range,
        input_bound: a.input_bound,
        epsilon: scenario.epsilon,
        neighbours: scenario.neighbours[i].clone(),
        sensed,
        obstacles,
        workspace: scenario.workspace.clone(),
    }
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let idx = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[idx.min(sorted.len() - 1)]
}

/// Run `steps` sampling steps of the DNMPC on the nominal plant; `fine_substeps`
/// RK4 sub-steps per control period integrate the plant and sample the metrics.
pub fn run_nominal(
    scenario: &Scenario,
    cfg: &ControllerConfig,
    steps: usize,
    fine_substeps: usize,
) -> Result<RunLog, MpcError> {
    let mut policy = DnmpcPolicy::new(scenario, cfg)?;
    let n_agents = scenario.n_agents();
    let model0 = scenario.agents[0].dynamics.as_dyn();
    let (n, m) = (model0.n_state(), model0.n_input());
    let h = scenario.timing.control_period;
    let fine = fine_substeps.max(1);
    let dt = h / fine as f64;
    let mut states: Vec<Vec<f64>> = scenario.agents.iter().map(|a| a.initial.clone()).collect();
    let mut seen = vec![vec![false; scenario.obstacles.len()]; n_agents];
    let mut rngs: Vec<Rng> = (0..n_agents).map(|i| Rng::derive(scenario.seed, 0x1000 + i as u64)).collect();
    let eps_omega: Vec<f64> =
        (0..n_agents).map(|i| policy.controller(i).map_or(0.0, |c| c.design().eps_omega)).collect();

    let mut log_times = vec![0.0];
    let mut log_states = vec![states.concat()];
    let mut log_inputs = Vec::new();
    let lyap = |policy: &DnmpcPolicy, states: &[Vec<f64>]| -> Vec<f64> {
        (0..n_agents)
            .map(|i| policy.controller(i).map_or(0.0, |c| c.lyapunov(&states[i], &scenario.agents[i].goal)))
            .collect()
    };
    let mut log_v = vec![lyap(&policy, &states)];
    let mut diagnostics = Vec::new();
    let mut min_nb = f64::INFINITY;
    let mut max_nb: f64 = 0.0;
    let mut min_gap = f64::INFINITY;
    let mut min_obs = f64::INFINITY;
    let mut min_obs_gap = f64::INFINITY;
    let mut max_u: f64 = 0.0;
    let mut measure = |states: &[Vec<f64>]| {
        let pos: Vec<[f64; 3]> =
            (0..n_agents).map(|i| scenario.agents[i].dynamics.as_dyn().position(&states[i])).collect();
        for i in 0..n_agents {
            for j in i + 1..n_agents {
                let d = dist(pos[i], pos[j]);
                min_gap = min_gap.min(d - scenario.agents[i].radius - scenario.agents[j].radius);
                if scenario.neighbours[i].contains(&j) || scenario.neighbours[j].contains(&i) {
                    min_nb = min_nb.min(d);
                    max_nb = max_nb.max(d);
                }
            }
            for o in &scenario.obstacles {
                let d = dist(pos[i], o.center);
                min_obs = min_obs.min(d);
                min_obs_gap = min_obs_gap.min(d - o.radius - scenario.agents[i].radius);
            }
        }
    };
    measure(&states);
    let mut w = vec![0.0; model0.disturbance_dim()];
    let mut next = vec![0.0; n];
    for k in 0..steps {
        let t = k as f64 * h;
        let views: Vec<LocalView> = (0..n_agents).map(|i| local_view(scenario, &states, i, t, &mut seen[i])).collect();
        let (u, diag) = policy.act(&views)?;
        for i in 0..n_agents {
            let ui = &u[i * m..(i + 1) * m];
            max_u = max_u.max(ui.iter().map(|x| x * x).sum::<f64>().sqrt());
        }
        for f in 0..fine {
            let tf = t + f as f64 * dt;
            for i in 0..n_agents {
                let model = scenario.agents[i].dynamics.as_dyn();
                disturbance_at(scenario.disturbance_of(i), tf, &mut rngs[i], &mut w);
                rk4_step(model, &states[i], &u[i * m..(i + 1) * m], Some(&w), dt, &mut next);
                states[i].copy_from_slice(&next);
            }
            measure(&states);
        }
        log_inputs.push(u);
        diagnostics.push(diag);
        log_times.push((k + 1) as f64 * h);
        log_states.push(states.concat());
        log_v.push(lyap(&policy, &states));
    }
    // Goal and terminal-set statistics.
    let mut final_position_error = Vec::new();
    let mut goal_reached = Vec::new();
    let mut first_in = Vec::new();
    let mut stays = Vec::new();
    for i in 0..n_agents {
        let a = &scenario.agents[i];
        let model = a.dynamics.as_dyn();
        let pe = dist(model.position(&states[i]), model.position(&a.goal));
        let mut e = vec![0.0; n];
        model.error(&states[i], &a.goal, &mut e);
        let ang_ok = model.wrapped_angle_indices().iter().all(|&j| e[j].abs() <= scenario.episode.goal_angle_tolerance);
        final_position_error.push(pe);
        goal_reached.push(pe <= scenario.episode.goal_position_tolerance && ang_ok);
        let first = log_v.iter().position(|v| v[i] <= eps_omega[i]);
        first_in.push(first.map(|k| log_times[k]));
        stays.push(first.is_some_and(|k| log_v[k..].iter().all(|v| v[i] <= eps_omega[i])));
    }
    let mut times: Vec<f64> = diagnostics.iter().flat_map(|d| d.reports.iter().map(|r| r.wall_time_s)).collect();
    times.sort_by(|a, b| a.total_cmp(b));
    let softened =
        diagnostics.iter().flat_map(|d| d.reports.iter()).filter(|r| r.max_slack > 1e-6 || r.terminal_softened).count();
    let fallbacks =
        diagnostics.iter().flat_map(|d| d.reports.iter()).filter(|r| r.fallback != super::Fallback::None).count();
    let metrics = RunMetrics {
        min_neighbour_distance: min_nb,
        max_neighbour_distance: max_nb,
        min_pair_gap: min_gap,
        min_obstacle_center_distance: min_obs,
        min_obstacle_gap: min_obs_gap,
        max_input_norm: max_u,
        final_position_error,
        goal_reached,
        first_time_in_terminal_set: first_in,
        stays_in_terminal_set: stays,
        softened_solves: softened,
        fallback_solves: fallbacks,
        solve_time_median_s: percentile(&times, 0.5),
        solve_time_p90_s: percentile(&times, 0.9),
        solve_time_max_s: times.last().copied().unwrap_or(0.0),
    };
    Ok(RunLog {
        scenario: scenario.name.clone(),
        controller: cfg.name.clone(),
        n_agents,
        n_state: n,
        n_input: m,
        control_period: h,
        times: log_times,
        states: log_states,
        inputs: log_inputs,
        lyapunov: log_v,
        eps_omega,
        diagnostics,
        metrics,
    })
}
