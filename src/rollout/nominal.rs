//! The nominal plant: the nominal model itself (RK4, fine sub-steps) plus the scenario's
//! disturbance (the world's model, `world::disturbance::sample`), and each agent's
//! [`LocalView`] built from the true states with ideal sensing (true obstacles, once
//! within the detection range, reported as "reconstructed"). Used by the tests and the
//! benchmark; the Rapier world is the judge elsewhere.
//!
//! Safety quantities are measured at every fine sub-step, i.e. between sampling
//! instants too ([`RunMetrics`]).

use serde::Serialize;

use super::RunLog;
use crate::config::Scenario;
use crate::dynamics::rk4_step;
use crate::geometry::dist;
use crate::mpc::Fallback;
use crate::rng::Rng;
use crate::world::disturbance;
use crate::world::{AgentStates, LocalView, ReconstructedObstacle};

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
}

/// The agents' true states at one time, for the ideal view.
struct TrueStates<'a> {
    time: f64,
    n_state: usize,
    states: &'a [Vec<f64>],
    positions: Vec<[f64; 3]>,
}

impl<'a> TrueStates<'a> {
    fn new(scenario: &Scenario, states: &'a [Vec<f64>], time: f64) -> TrueStates<'a> {
        let positions =
            scenario.agents.iter().zip(states).map(|(a, z)| a.dynamics.as_dyn().position(z)).collect::<Vec<_>>();
        TrueStates { time, n_state: scenario.model().n_state(), states, positions }
    }
}

impl AgentStates for TrueStates<'_> {
    fn time(&self) -> f64 {
        self.time
    }
    fn n_state(&self) -> usize {
        self.n_state
    }
    fn position(&self, j: usize) -> [f64; 3] {
        self.positions[j]
    }
    fn state_into(&self, j: usize, z: &mut [f64]) {
        z.copy_from_slice(&self.states[j]);
    }
}

/// Agent i's view with ideal sensing: every obstacle whose surface has come within b_i
/// (`seen`, updated here) is known exactly.
fn fill_ideal(view: &mut LocalView, scenario: &Scenario, agents: &TrueStates<'_>, i: usize, seen: &mut [bool]) {
    let p = agents.positions[i];
    let detection_range = scenario.agents[i].detection_range;
    let obstacles = scenario.obstacles.iter().enumerate().filter_map(|(l, o)| {
        if dist(p, o.center) - o.radius <= detection_range {
            seen[l] = true;
        }
        seen[l].then_some(ReconstructedObstacle {
            id: l,
            center: o.center,
            radius: o.radius,
            n_points: 0,
            rms_residual: 0.0,
        })
    });
    view.fill(scenario, i, agents, 0..scenario.n_agents(), obstacles);
}

/// What agent i knows at time t, from the true states (ideal sensing); `seen` records
/// the obstacles detected so far.
pub fn ideal_local_view(scenario: &Scenario, states: &[Vec<f64>], i: usize, time: f64, seen: &mut [bool]) -> LocalView {
    let mut view = LocalView::empty(i, scenario.workspace.clone());
    fill_ideal(&mut view, scenario, &TrueStates::new(scenario, states, time), i, seen);
    view
}

/// Running worst values of [`RunMetrics`].
struct Worst {
    min_nb: f64,
    max_nb: f64,
    min_gap: f64,
    min_obs: f64,
    min_obs_gap: f64,
    max_u: f64,
}

impl Worst {
    fn measure(&mut self, scenario: &Scenario, states: &[Vec<f64>]) {
        let n_agents = scenario.n_agents();
        let pos: Vec<[f64; 3]> =
            (0..n_agents).map(|i| scenario.agents[i].dynamics.as_dyn().position(&states[i])).collect();
        for i in 0..n_agents {
            for j in i + 1..n_agents {
                let d = dist(pos[i], pos[j]);
                self.min_gap = self.min_gap.min(d - scenario.agents[i].radius - scenario.agents[j].radius);
                if scenario.neighbours[i].contains(&j) || scenario.neighbours[j].contains(&i) {
                    self.min_nb = self.min_nb.min(d);
                    self.max_nb = self.max_nb.max(d);
                }
            }
            for o in &scenario.obstacles {
                let d = dist(pos[i], o.center);
                self.min_obs = self.min_obs.min(d);
                self.min_obs_gap = self.min_obs_gap.min(d - o.radius - scenario.agents[i].radius);
            }
        }
    }
}

/// The nominal plant of a scenario, stepped one control period at a time.
pub(super) struct NominalPlant<'a> {
    scenario: &'a Scenario,
    fine: usize,
    h: f64,
    dt: f64,
    /// Control steps taken.
    k: usize,
    states: Vec<Vec<f64>>,
    seen: Vec<Vec<bool>>,
    rngs: Vec<Rng>,
    w: Vec<f64>,
    next: Vec<f64>,
    worst: Worst,
}

impl<'a> NominalPlant<'a> {
    /// At the initial states; the disturbance streams derive from `seed` (None: the
    /// scenario's seed).
    pub(super) fn new(scenario: &'a Scenario, fine_substeps: usize, seed: Option<u64>) -> NominalPlant<'a> {
        let n_agents = scenario.n_agents();
        let model0 = scenario.model();
        let h = scenario.timing.control_period;
        let fine = fine_substeps.max(1);
        let seed = seed.unwrap_or(scenario.seed);
        let mut plant = NominalPlant {
            scenario,
            fine,
            h,
            dt: h / fine as f64,
            k: 0,
            states: scenario.agents.iter().map(|a| a.initial.clone()).collect(),
            seen: vec![vec![false; scenario.obstacles.len()]; n_agents],
            rngs: (0..n_agents).map(|i| Rng::derive(seed, 0x1000 + i as u64)).collect(),
            w: vec![0.0; model0.disturbance_dim()],
            next: vec![0.0; model0.n_state()],
            worst: Worst {
                min_nb: f64::INFINITY,
                max_nb: 0.0,
                min_gap: f64::INFINITY,
                min_obs: f64::INFINITY,
                min_obs_gap: f64::INFINITY,
                max_u: 0.0,
            },
        };
        plant.worst.measure(scenario, &plant.states);
        plant
    }

    pub(super) fn n_agents(&self) -> usize {
        self.scenario.n_agents()
    }

    /// t_k = k h.
    pub(super) fn time(&self) -> f64 {
        self.k as f64 * self.h
    }

    pub(super) fn states(&self) -> Vec<f64> {
        self.states.concat()
    }

    pub(super) fn views(&mut self) -> Vec<LocalView> {
        let agents = TrueStates::new(self.scenario, &self.states, self.time());
        (0..self.n_agents())
            .map(|i| {
                let mut view = LocalView::empty(i, self.scenario.workspace.clone());
                fill_ideal(&mut view, self.scenario, &agents, i, &mut self.seen[i]);
                view
            })
            .collect()
    }

    /// Apply `u` (zero-order hold) for one control period in `fine` RK4 sub-steps,
    /// measuring at each.
    pub(super) fn step(&mut self, u: &[f64]) {
        let scenario = self.scenario;
        let m = scenario.model().n_input();
        for i in 0..self.n_agents() {
            let ui = &u[i * m..(i + 1) * m];
            self.worst.max_u = self.worst.max_u.max(ui.iter().map(|x| x * x).sum::<f64>().sqrt());
        }
        let t = self.time();
        for f in 0..self.fine {
            let tf = t + f as f64 * self.dt;
            for i in 0..self.n_agents() {
                let model = scenario.agents[i].dynamics.as_dyn();
                let dim = self.w.len();
                disturbance::sample(scenario.disturbance_of(i), tf, dim, &mut self.rngs[i], &mut self.w);
                rk4_step(model, &self.states[i], &u[i * m..(i + 1) * m], Some(&self.w), self.dt, &mut self.next);
                self.states[i].copy_from_slice(&self.next);
            }
            self.worst.measure(scenario, &self.states);
        }
        self.k += 1;
    }

    /// The worst values so far, with the goal and terminal-set statistics of `log`.
    pub(super) fn metrics(&self, log: &RunLog) -> RunMetrics {
        let scenario = self.scenario;
        let n = scenario.model().n_state();
        let (log_v, eps_omega) = (&log.lyapunov, &log.eps_omega);
        let mut final_position_error = Vec::new();
        let mut goal_reached = Vec::new();
        let mut first_in = Vec::new();
        let mut stays = Vec::new();
        for i in 0..self.n_agents() {
            let a = &scenario.agents[i];
            let model = a.dynamics.as_dyn();
            let pe = dist(model.position(&self.states[i]), model.position(&a.goal));
            let mut e = vec![0.0; n];
            model.error(&self.states[i], &a.goal, &mut e);
            let ang_ok =
                model.wrapped_angle_indices().iter().all(|&j| e[j].abs() <= scenario.episode.goal_angle_tolerance);
            final_position_error.push(pe);
            goal_reached.push(pe <= scenario.episode.goal_position_tolerance && ang_ok);
            let inside = |v: &Vec<f64>| eps_omega.get(i).is_some_and(|&eps| v[i] <= eps);
            let first = log_v.iter().position(inside);
            first_in.push(first.map(|k| log.times[k]));
            stays.push(first.is_some_and(|k| log_v[k..].iter().all(inside)));
        }
        let reports = || log.diagnostics.iter().flat_map(|d| d.reports.iter());
        let w = &self.worst;
        RunMetrics {
            min_neighbour_distance: w.min_nb,
            max_neighbour_distance: w.max_nb,
            min_pair_gap: w.min_gap,
            min_obstacle_center_distance: w.min_obs,
            min_obstacle_gap: w.min_obs_gap,
            max_input_norm: w.max_u,
            final_position_error,
            goal_reached,
            first_time_in_terminal_set: first_in,
            stays_in_terminal_set: stays,
            softened_solves: reports().filter(|r| r.max_slack > 1e-6 || r.terminal_softened).count(),
            fallback_solves: reports().filter(|r| r.fallback != Fallback::None).count(),
        }
    }
}
