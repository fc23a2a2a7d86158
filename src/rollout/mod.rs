//! The closed loop: a controller acting on a plant, logged step by step.
//!
//! One loop ([`run`]) drives the DNMPC on either plant ([`Plant`]): the Rapier world
//! (ray sensing, the exact substep margins of `safety`) or the nominal model itself
//! (RK4 sub-steps with the world's disturbance model, ideal sensing, worst distances at
//! the sub-step resolution: [`nominal`]). Both fill one [`RunLog`] through a
//! [`Recorder`], which the Python binding also drives for policies stepped from Python;
//! [`summary::RunSummary`] is computed from a RunLog, whoever ran it.
//!
//! Layering: this module reads `world`, `mpc`, `config`, `dynamics` and `safety`;
//! nothing below it imports it.

pub mod nominal;
pub mod summary;

use serde::Serialize;
use serde_json::Value;

pub use nominal::{ideal_local_view, RunMetrics};
pub use summary::RunSummary;

use crate::config::Scenario;
use crate::mpc::{ControllerConfig, DnmpcPolicy, MpcError, StepDiagnostics};
use crate::world::{EpisodeMetrics, LocalView, World};
use nominal::NominalPlant;

/// What the controller acts on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Plant {
    /// The Rapier world: the judge (ray sensing, contacts, exact substep margins).
    World,
    /// The nominal model plus the scenario's disturbance, integrated by RK4 in
    /// `fine_substeps` sub-steps per control period, with ideal sensing.
    Nominal { fine_substeps: usize },
}

/// Everything logged by a closed-loop run, in plain types.
#[derive(Clone, Debug, Serialize)]
pub struct RunLog {
    pub scenario: String,
    /// What chose the inputs ("dnmpc" for [`run`]).
    pub policy: String,
    /// The controller config's label (its name for [`run`]); None without one.
    pub controller: Option<String>,
    /// The seed the run was reset with (None: the scenario's).
    pub seed: Option<u64>,
    pub n_agents: usize,
    pub n_state: usize,
    pub n_input: usize,
    pub control_period: f64,
    /// t_k, k = 0..=steps.
    pub times: Vec<f64>,
    /// z(t_k): n_agents × n_state per step, row-major (steps + 1 entries).
    pub states: Vec<Vec<f64>>,
    /// Inputs the policy chose at t_k (n_agents × n_input per step).
    pub inputs: Vec<Vec<f64>>,
    /// Inputs the plant applied (the world projects onto ‖u‖ ≤ ū; the nominal plant
    /// applies them as they are) and which of them it projected.
    pub applied: Vec<Vec<f64>>,
    pub saturated: Vec<Vec<bool>>,
    /// V_i(t_k) = e_iᵀ P e_i per step (empty without a controller that defines P).
    pub lyapunov: Vec<Vec<f64>>,
    /// ε_Ω of each agent's terminal set (empty without a controller).
    pub eps_omega: Vec<f64>,
    /// Per step, the solver reports of all agents (DNMPC only).
    pub diagnostics: Vec<StepDiagnostics>,
    /// Per step t_k (steps + 1 entries), each agent's sensed surface points of its last
    /// scan; None unless asked for (world plant only).
    pub scans: Option<Vec<Vec<Vec<[f64; 3]>>>>,
    /// The world's episode metrics (world plant: safety at substep resolution).
    pub episode_metrics: Option<EpisodeMetrics>,
    /// Worst values at the nominal plant's sub-step resolution (nominal plant).
    pub nominal_metrics: Option<RunMetrics>,
    pub solve_time_median_s: f64,
    pub solve_time_p90_s: f64,
    pub solve_time_max_s: f64,
}

impl RunLog {
    pub fn to_json(&self) -> Value {
        serde_json::to_value(self).unwrap_or(Value::Null)
    }

    /// Control steps logged.
    pub fn steps(&self) -> usize {
        self.inputs.len()
    }
}

/// Who ran a log: labels that the summary repeats.
#[derive(Clone, Debug, Default)]
pub struct Labels {
    pub policy: String,
    pub controller: Option<String>,
    pub seed: Option<u64>,
}

/// V_i = e_iᵀ P_i e_i of every agent at the row-major states `states`.
fn lyapunov_of(meter: &DnmpcPolicy, scenario: &Scenario, states: &[f64], n: usize) -> Vec<f64> {
    (0..scenario.n_agents())
        .map(|i| meter.controller(i).map_or(0.0, |c| c.lyapunov(&states[i * n..(i + 1) * n], &scenario.agents[i].goal)))
        .collect()
}

/// The value of the sorted samples `sorted` at quantile q: index round((n − 1) q).
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let idx = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[idx.min(sorted.len() - 1)]
}

/// Builds a [`RunLog`] sample by sample: t_0 at [`Recorder::new`], then per control step
/// the inputs ([`Recorder::input`]) and the plant's next sample ([`Recorder::sample`]).
#[derive(Clone, Debug)]
pub struct Recorder {
    log: RunLog,
    /// V_i is logged (a meter was given at the start).
    with_v: bool,
}

impl Recorder {
    /// A log of `scenario` with its first sample at (`time`, `states`); `meter` defines
    /// V_i and ε_Ω (None: not logged); `scan` is the first scan (None: scans not logged).
    pub fn new(
        scenario: &Scenario,
        labels: Labels,
        meter: Option<&DnmpcPolicy>,
        time: f64,
        states: Vec<f64>,
        scan: Option<Vec<Vec<[f64; 3]>>>,
    ) -> Recorder {
        let model = scenario.model();
        let n_agents = scenario.n_agents();
        let eps_omega = meter.map_or_else(Vec::new, |p| {
            (0..n_agents).map(|i| p.controller(i).map_or(0.0, |c| c.design().eps_omega)).collect()
        });
        let log = RunLog {
            scenario: scenario.name.clone(),
            policy: labels.policy,
            controller: labels.controller,
            seed: labels.seed,
            n_agents,
            n_state: model.n_state(),
            n_input: model.n_input(),
            control_period: scenario.timing.control_period,
            times: Vec::new(),
            states: Vec::new(),
            inputs: Vec::new(),
            applied: Vec::new(),
            saturated: Vec::new(),
            lyapunov: Vec::new(),
            eps_omega,
            diagnostics: Vec::new(),
            scans: scan.as_ref().map(|_| Vec::new()),
            episode_metrics: None,
            nominal_metrics: None,
            solve_time_median_s: 0.0,
            solve_time_p90_s: 0.0,
            solve_time_max_s: 0.0,
        };
        let mut r = Recorder { log, with_v: meter.is_some() };
        r.sample(scenario, meter, time, states, scan);
        r
    }

    /// A log whose first sample is the world's now.
    pub fn from_world(world: &World, labels: Labels, meter: Option<&DnmpcPolicy>, scans: bool) -> Recorder {
        let scan = scans.then(|| scan_of(world));
        Recorder::new(world.scenario(), labels, meter, world.time(), world.states(), scan)
    }

    /// The plant's sample after a control step (or the first one).
    pub fn sample(
        &mut self,
        scenario: &Scenario,
        meter: Option<&DnmpcPolicy>,
        time: f64,
        states: Vec<f64>,
        scan: Option<Vec<Vec<[f64; 3]>>>,
    ) {
        let log = &mut self.log;
        log.times.push(time);
        if let (true, Some(meter)) = (self.with_v, meter) {
            log.lyapunov.push(lyapunov_of(meter, scenario, &states, log.n_state));
        }
        log.states.push(states);
        if let (Some(scans), Some(scan)) = (log.scans.as_mut(), scan) {
            scans.push(scan);
        }
    }

    /// The world's sample after a control step.
    pub fn sample_world(&mut self, world: &World, meter: Option<&DnmpcPolicy>) {
        let scan = self.log.scans.is_some().then(|| scan_of(world));
        self.sample(world.scenario(), meter, world.time(), world.states(), scan);
    }

    /// The inputs of one control step: requested, applied, saturated, and the solver
    /// diagnostics when a DNMPC chose them.
    pub fn input(&mut self, inputs: Vec<f64>, applied: Vec<f64>, saturated: Vec<bool>, diag: Option<StepDiagnostics>) {
        self.log.inputs.push(inputs);
        self.log.applied.push(applied);
        self.log.saturated.push(saturated);
        if let Some(d) = diag {
            self.log.diagnostics.push(d);
        }
    }

    pub fn log(&self) -> &RunLog {
        &self.log
    }

    /// The finished log, with the plant's metrics and the solve-time percentiles.
    pub fn finish(mut self, episode_metrics: Option<EpisodeMetrics>, nominal_metrics: Option<RunMetrics>) -> RunLog {
        let log = &mut self.log;
        let mut t: Vec<f64> = log.diagnostics.iter().flat_map(|d| d.reports.iter().map(|r| r.wall_time_s)).collect();
        t.sort_by(|a, b| a.total_cmp(b));
        log.solve_time_median_s = percentile(&t, 0.5);
        log.solve_time_p90_s = percentile(&t, 0.9);
        log.solve_time_max_s = t.last().copied().unwrap_or(0.0);
        log.episode_metrics = episode_metrics;
        log.nominal_metrics = nominal_metrics;
        self.log
    }
}

/// Each agent's sensed points of the world's last scan.
fn scan_of(world: &World) -> Vec<Vec<[f64; 3]>> {
    (0..world.n_agents()).map(|i| world.sensed_points(i).to_vec()).collect()
}

/// A plant being stepped.
enum Running<'a> {
    World(Box<World>),
    Nominal(NominalPlant<'a>),
}

impl Running<'_> {
    fn views(&mut self) -> Vec<LocalView> {
        match self {
            Running::World(w) => (0..w.n_agents()).map(|i| w.local_view(i)).collect(),
            Running::Nominal(p) => p.views(),
        }
    }

    /// Apply `u` for one control period: (applied inputs, saturated flags).
    fn step(&mut self, u: &[f64]) -> Result<(Vec<f64>, Vec<bool>), MpcError> {
        match self {
            Running::World(w) => {
                let r = w.step(u).map_err(|e| MpcError::Flow(format!("world rejected the inputs: {e}")))?;
                Ok((r.applied, r.saturated))
            }
            Running::Nominal(p) => {
                p.step(u);
                Ok((u.to_vec(), vec![false; p.n_agents()]))
            }
        }
    }

    fn time(&self) -> f64 {
        match self {
            Running::World(w) => w.time(),
            Running::Nominal(p) => p.time(),
        }
    }

    fn states(&self) -> Vec<f64> {
        match self {
            Running::World(w) => w.states(),
            Running::Nominal(p) => p.states(),
        }
    }

    fn scan(&self) -> Option<Vec<Vec<[f64; 3]>>> {
        match self {
            Running::World(w) => Some(scan_of(w)),
            Running::Nominal(_) => None,
        }
    }
}

/// Run `steps` control steps (None: the scenario's episode length) of the DNMPC on
/// `plant`, reset with `seed` (None: the scenario's seed for the plant, the controller
/// config's for its communication faults).
pub fn run(
    scenario: &Scenario,
    cfg: &ControllerConfig,
    plant: Plant,
    steps: Option<usize>,
    seed: Option<u64>,
) -> Result<RunLog, MpcError> {
    closed_loop(scenario, cfg, plant, steps, seed, false)
}

/// [`run`] with each step's scans logged ([`RunLog::scans`]; world plant only).
pub fn run_with_scans(
    scenario: &Scenario,
    cfg: &ControllerConfig,
    plant: Plant,
    steps: Option<usize>,
    seed: Option<u64>,
) -> Result<RunLog, MpcError> {
    closed_loop(scenario, cfg, plant, steps, seed, true)
}

fn closed_loop(
    scenario: &Scenario,
    cfg: &ControllerConfig,
    plant: Plant,
    steps: Option<usize>,
    seed: Option<u64>,
    scans: bool,
) -> Result<RunLog, MpcError> {
    let mut policy = DnmpcPolicy::new(scenario, cfg)?;
    let mut plant = match plant {
        Plant::World => {
            let mut world = World::new(scenario.clone());
            world.reset(seed);
            Running::World(Box::new(world))
        }
        Plant::Nominal { fine_substeps } => Running::Nominal(NominalPlant::new(scenario, fine_substeps, seed)),
    };
    policy.reset(seed);
    let steps = steps.unwrap_or_else(|| scenario.steps());
    let labels = Labels { policy: "dnmpc".into(), controller: Some(cfg.name.clone()), seed };
    let scan = if scans { plant.scan() } else { None };
    let mut rec = Recorder::new(scenario, labels, Some(&policy), plant.time(), plant.states(), scan);
    for _ in 0..steps {
        crate::interrupt::checkpoint();
        let views = plant.views();
        let (u, diag) = policy.act(&views)?;
        let (applied, saturated) = plant.step(&u)?;
        rec.input(u, applied, saturated, Some(diag));
        let scan = if scans { plant.scan() } else { None };
        rec.sample(scenario, Some(&policy), plant.time(), plant.states(), scan);
    }
    Ok(match plant {
        Running::World(w) => rec.finish(Some(w.episode_metrics()), None),
        Running::Nominal(p) => {
            let metrics = p.metrics(rec.log());
            rec.finish(None, Some(metrics))
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn logged_scans_are_what_a_replay_of_the_inputs_senses() {
        let scenario = Scenario::from_path(Path::new("configs/scenarios/paper_unicycle.json")).unwrap();
        let cfg = ControllerConfig::from_path(Path::new("configs/controllers/paper_dnmpc.json")).unwrap();
        let log = run_with_scans(&scenario, &cfg, Plant::World, Some(4), Some(2)).unwrap();
        let scans = log.scans.as_ref().expect("scans were asked for");
        assert_eq!(scans.len(), log.times.len());
        let mut world = World::new(scenario.clone());
        world.reset(Some(2));
        assert_eq!(scans[0], scan_of(&world));
        for (k, u) in log.inputs.iter().enumerate() {
            world.step(u).unwrap();
            assert_eq!(scans[k + 1], scan_of(&world), "step {k}");
            assert_eq!(log.states[k + 1], world.states());
        }
        assert!(scans.iter().flatten().any(|pts| !pts.is_empty()), "the paper's agents see their obstacles");
        assert!(run(&scenario, &cfg, Plant::World, Some(1), None).unwrap().scans.is_none());
    }

    #[test]
    fn the_nominal_plant_logs_its_fine_metrics_and_no_world_metrics() {
        let scenario = Scenario::from_path(Path::new("configs/scenarios/paper_unicycle.json")).unwrap();
        let cfg = ControllerConfig::from_path(Path::new("configs/controllers/paper_dnmpc.json")).unwrap();
        let log = run(&scenario, &cfg, Plant::Nominal { fine_substeps: 4 }, Some(2), None).unwrap();
        assert!(log.episode_metrics.is_none() && log.scans.is_none());
        let m = log.nominal_metrics.as_ref().unwrap();
        assert_eq!(m.goal_reached.len(), 3);
        assert!(m.min_obstacle_center_distance.is_finite() && m.max_input_norm > 0.0);
        assert_eq!((log.times.len(), log.inputs.len(), log.lyapunov.len(), log.diagnostics.len()), (3, 2, 3, 2));
        assert_eq!(log.applied, log.inputs);
    }
}
