//! Controller configs (`configs/controllers/*.json`): serde_json in, a validated
//! [`ControllerConfig`] out, with every problem reported at once at its field path
//! (`cost.Q.matrix[1]: must have 3 elements, got 2`), in the style of the scenario
//! configs (`crate::config`). Nothing out of range is clamped: it is reported with the
//! range it violates.
//!
//! One file per section of the JSON, each with the section's types (a doc line per
//! field: meaning, unit, default, valid range) and its parser: `weights` (`cost`),
//! `terminal`, `tightening`, `theory`, `flow`, `communication`, `deadlock`, `guidance`, `formation`, `shield` and `solver`. This file
//! holds the top level and the checks against the scenario a controller is bound to
//! ([`ControllerConfig::check_against`], which also resolves the time grid
//! [`Horizon`]).
//!
//! Schema (all fields optional unless marked; units SI):
//! ```json
//! {
//!   "name": "paper_dnmpc", "description": "...",
//!   "sample_period": 0.1,            // h [s]; absent: the scenario's timing.control_period
//!   "prediction_horizon": 0.6,       // T_p [s], an integer multiple of h
//!   "cost": {"Q": .., "R": .., "P": ..},                                  // required, weights.rs
//!   "terminal": {"constraint": "soft", "eps_omega": 0.0035, "eps_psi": 0.0582},  // terminal.rs
//!   "tightening": "paper",                                                // tightening.rs
//!   "theory": {"lipschitz_g": 8.5883, "lipschitz_v": "estimate", ..},     // theory.rs
//!   "intersample_points": 4,         // constrained points per sampling interval
//!   "inter_agent_stages": null,      // null: whole horizon; k: only the first k stages
//!   "speed_limit": null,             // |v| ≤ v̄ [m/s] (unicycle input; rigid body ‖ṗ‖), or "sensing"
//!   "disturbance_estimate": null,    // α in (0, 1]: predict with the filtered estimate ŵ; null: off
//!   "flow": {"mode": "sequential", "order": [2, 0, 1]},                   // flow.rs
//!           // + "consistency_bound": δ [m] or null (default 0.1 concurrent, off sequential)
//!   "communication": {"delay_steps": 0, "drop_probability": 0.0, "seed": 0},  // communication.rs
//!   "deadlock": {"resolution": "off"},                                    // deadlock.rs
//!   "guidance": {"mode": "off"},                                          // guidance.rs
//!   "formation": {"mode": "off"},                                         // formation.rs
//!   "shield": null,                  // {}: the one-step safety filter on every input; shield.rs
//!   "solver": {"max_iterations": 3, "tube_penalty": 0.02, ..}             // solver.rs
//! }
//! ```

mod communication;
mod deadlock;
mod flow;
mod formation;
mod guidance;
mod shield;
mod solver;
mod terminal;
mod theory;
mod tightening;
mod weights;

pub use communication::{Communication, MAX_DELAY_STEPS};
pub use deadlock::DeadlockResolution;
pub use flow::{
    ConsistencyBound, FlowMode, DEFAULT_CONSISTENCY_BOUND, DEFAULT_CONSISTENCY_PENALTY, MAX_CONSISTENCY_BOUND,
    MAX_CONSISTENCY_PENALTY,
};
pub use formation::{Formation, FormationPath};
pub use guidance::Guidance;
pub use solver::{QpSolver, SolverSettings, MAX_EQUILIBRATE_ITERATIONS, MAX_QP_ITERATIONS, MAX_SCP_ITERATIONS};
pub use terminal::TerminalConstraint;
pub use theory::{Constant, Theory, MAX_GROWTH_EXPONENT, MAX_THEORY_SAMPLES};
pub use tightening::{tightening_name, Tightening};
pub use weights::{SquareMatrix, TerminalWeight};

use serde_json::{Map, Value};

use crate::config::limits::{self, CONTROL_PERIOD};
use crate::config::reader::Reader;
use crate::config::{ConfigError, ConfigIssue, Scenario};

/// Upper bound of N = T_p / h: the condensed QP's sensitivities hold (N·M + 1)·n·N·m
/// numbers per agent (about 90 MB at N = 100, M = 16 for the 6-DOF body) and its Hessian
/// is dense in N·m; NMPC horizons are tens of steps (the shipped ones 6 and 10).
pub const MAX_HORIZON_STEPS: usize = 100;

/// Upper bound of `intersample_points`: the rows of the QP grow with N·M, and 16 points
/// per interval already resolve the motion between samples finer than the plant's
/// substeps do.
pub const MAX_INTERSAMPLE_POINTS: u64 = 16;

/// The controller's time grid on one scenario, resolved by
/// [`ControllerConfig::check_against`]: every part of the controller reads h, T_p and
/// N from here.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Horizon {
    /// h [s]: the scenario's `timing.control_period`.
    pub sample_period: f64,
    /// T_p [s].
    pub prediction_horizon: f64,
    /// N = T_p / h, in 1..=[`MAX_HORIZON_STEPS`].
    pub steps: usize,
}

/// A validated controller config (per-agent settings, shared by all agents of a run).
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerConfig {
    /// `name`: label in reports and certificates (default `"dnmpc"`).
    pub name: String,
    /// `description`: free text (default empty).
    pub description: String,
    /// `sample_period`: h [s], in [1e-4, 10] s (`config::limits::CONTROL_PERIOD`). `None`
    /// (absent or null, the default): the
    /// `timing.control_period` of the scenario the controller is bound to; a value must
    /// equal that period (the scenario's h is the one number that is used).
    pub sample_period: Option<f64>,
    /// `prediction_horizon`: T_p [s], an integer multiple N·h of h with N in
    /// 1..=[`MAX_HORIZON_STEPS`] (so at most 1000 s); `None` (absent or null, the
    /// default): 6 h.
    pub prediction_horizon: Option<f64>,
    /// `cost.Q`: Q of F(e, u) = eᵀQe + uᵀRu (eq. F_i_def), n×n symmetric positive
    /// definite; required.
    pub q: SquareMatrix,
    /// `cost.R`: R, m×m symmetric positive definite; required.
    pub r: SquareMatrix,
    /// `cost.P`: P of V(e) = eᵀPe (eq. V_i_def), n×n symmetric positive definite or
    /// `"lqr"`; required.
    pub p: TerminalWeight,
    /// `terminal.constraint` (default soft).
    pub terminal_constraint: TerminalConstraint,
    /// `terminal.eps_omega`: ε_Ω > 0, < ε_Ψ; `None` with P = "lqr": chosen by the
    /// certificate (largest value meeting Theorem condition 3). Required with a user P
    /// unless the terminal constraint is off.
    pub eps_omega: Option<f64>,
    /// `terminal.eps_psi`: ε_Ψ > 0; `None` with P = "lqr": computed by the certificate.
    pub eps_psi: Option<f64>,
    /// `tightening` (default `"paper"`).
    pub tightening: Tightening,
    /// `theory`.
    pub theory: Theory,
    /// `intersample_points`: M, the constrained points per sampling interval; in
    /// 1..=[`MAX_INTERSAMPLE_POINTS`], default 4.
    pub intersample_points: usize,
    /// `inter_agent_stages`: collision and connectivity constraints on the first k stages
    /// only, k in 1..=N (1..=100 at load); `None` (null, the default): on every stage.
    pub inter_agent_stages: Option<usize>,
    /// `speed_limit`: a bound |u_c| ≤ v̄ on the input component c that is the agent's
    /// speed ([`crate::dynamics::Dynamics::speed_input`]: the unicycle's v), on every
    /// input the controller plans or applies, in addition to ‖u‖ ≤ ū; on a model whose
    /// velocity is a state ([`crate::dynamics::Dynamics::velocity_indices`]: the rigid
    /// body's ṗ) a soft cone ‖ṗ‖ ≤ v̄ at every stage point of the plan, penalised like Z_i
    /// but not part of it (default off).
    pub speed_limit: SpeedLimit,
    /// `disturbance_estimate`: α in (0, 1], the gain of the filter ŵ ← (1 − α) ŵ + α ŵ_raw
    /// of the disturbance read off each interval's prediction error; every prediction
    /// then integrates ż = f(z, u) + ŵ over its first sampling interval
    /// (`fhocp/estimate.rs`). `None` (null, the default): the nominal model.
    pub disturbance_estimate: Option<f64>,
    /// `flow` (default sequential in index order).
    pub flow: FlowMode,
    /// `flow.consistency_bound` δ [m]: the compatibility constraint between an agent's
    /// consecutive plans and the tightening of the constraints against older plans
    /// (see `flow.rs`). Default ([`ConsistencyBound::ModeDefault`]):
    /// [`DEFAULT_CONSISTENCY_BOUND`] in the concurrent flow and in the sequential flow
    /// with `communication.delay_steps` ≥ 1, off in the sequential flow without delay,
    /// whichever `flow` and `communication` hold when the controller is built; δ itself:
    /// [`ControllerConfig::consistency_bound`].
    pub consistency_bound: ConsistencyBound,
    /// `flow.consistency_penalty`: the penalty per metre on a violation of the
    /// consistency bound; in (0, 1e9], default [`DEFAULT_CONSISTENCY_PENALTY`].
    pub consistency_penalty: f64,
    /// `communication` (default: no faults).
    pub communication: Communication,
    /// `deadlock` (default off).
    pub deadlock: DeadlockResolution,
    /// `guidance` (default off).
    pub guidance: Guidance,
    /// `formation` (default off).
    pub formation: Formation,
    /// `shield`: the one-step safety filter of every applied input (`shield.rs`);
    /// `None` (null or absent, the default): off.
    pub shield: Option<crate::cbf::CbfOptions>,
    /// `solver`.
    pub solver: SolverSettings,
}

/// `speed_limit` (see [`ControllerConfig::speed_limit`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SpeedLimit {
    /// null or absent: only ‖u‖ ≤ ū.
    Off,
    /// A number v̄ [m/s] in (0, 1e5].
    Fixed(f64),
    /// `"sensing"`: the largest v̄ shared by every agent of the scenario for which an
    /// agent outside the sensing range at a sample cannot reach the collision distance
    /// before the next one (`certify`'s `unsensed_encounter`; resolved when the
    /// controller is bound to a scenario, refused where no positive v̄ does it).
    Sensing,
}

const TOP_KEYS: &[&str] = &[
    "name",
    "description",
    "sample_period",
    "prediction_horizon",
    "cost",
    "terminal",
    "tightening",
    "theory",
    "intersample_points",
    "inter_agent_stages",
    "speed_limit",
    "disturbance_estimate",
    "flow",
    "communication",
    "deadlock",
    "guidance",
    "formation",
    "shield",
    "solver",
];

fn issue(path: &str, message: String) -> ConfigIssue {
    ConfigIssue { path: path.into(), message }
}

impl ControllerConfig {
    /// `flow.consistency_bound` δ [m] in the current `flow` and `communication`; `None`: off.
    pub fn consistency_bound(&self) -> Option<f64> {
        self.consistency_bound.resolve(&self.flow, self.communication.delay_steps)
    }

    pub fn from_json_str(text: &str) -> Result<ControllerConfig, ConfigError> {
        // a repeated key is an issue at its path (serde_json alone keeps the last)
        let value = crate::config::reader::parse_json(text, "")?;
        ControllerConfig::from_value(&value)
    }

    pub fn from_path(path: &std::path::Path) -> Result<ControllerConfig, ConfigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError::Io { path: path.display().to_string(), message: e.to_string() })?;
        ControllerConfig::from_json_str(&text)
    }

    /// The paper's section 5 controller (`configs/controllers/paper_dnmpc.json`),
    /// compiled in so that tests and the CLI need no file.
    pub fn paper() -> ControllerConfig {
        ControllerConfig::from_json_str(include_str!("../../../configs/controllers/paper_dnmpc.json"))
            .expect("the bundled paper controller config is valid")
    }

    /// The 6-DOF rigid-body controller (`configs/controllers/rigid_body_dnmpc.json`).
    pub fn rigid_body() -> ControllerConfig {
        ControllerConfig::from_json_str(include_str!("../../../configs/controllers/rigid_body_dnmpc.json"))
            .expect("the bundled rigid-body controller config is valid")
    }

    /// Parse and validate; a config that states h is also checked for its time grid
    /// (the other checks need the scenario: [`ControllerConfig::check_against`]).
    pub fn from_value(v: &Value) -> Result<ControllerConfig, ConfigError> {
        let mut w = Reader::default();
        let cfg = parse(&mut w, v);
        match cfg {
            Some(c) if w.issues.is_empty() => Ok(c),
            _ => {
                if w.issues.is_empty() {
                    w.err("", "invalid controller config");
                }
                Err(ConfigError::Invalid(w.issues))
            }
        }
    }

    /// Input dimension implied by R, state dimension implied by Q.
    pub fn n_state(&self) -> usize {
        self.q.dim
    }
    pub fn n_input(&self) -> usize {
        self.r.dim
    }

    /// The time grid at h, and the problems of T_p and of the counts that N bounds.
    fn time_grid(&self, h: f64, issues: &mut Vec<ConfigIssue>) -> Option<Horizon> {
        let tp = prediction_horizon_or_default(self.prediction_horizon, h);
        match horizon_steps(h, tp) {
            Ok(steps) => {
                self.stage_issues(steps, issues);
                Some(Horizon { sample_period: h, prediction_horizon: tp, steps })
            }
            Err(i) => {
                issues.push(i);
                None
            }
        }
    }

    /// The counts that a horizon of `steps` stages bounds.
    fn stage_issues(&self, steps: usize, issues: &mut Vec<ConfigIssue>) {
        issues.extend(tightening::schedule_issue(&self.tightening, steps));
        if let Some(k) = self.inter_agent_stages {
            if k > steps {
                issues.push(issue(
                    "inter_agent_stages",
                    format!("must be in 1..={steps} (the horizon's stages), got {k}"),
                ));
            }
        }
        if self.solver.hard_tube_intervals > steps {
            issues.push(issue(
                "solver.hard_tube_intervals",
                format!("must be in 0..={steps} (the horizon's stages), got {}", self.solver.hard_tube_intervals),
            ));
        }
    }

    /// The time grid on a scenario whose h is `control_period`: `sample_period`, when
    /// given, must equal it.
    pub fn horizon(&self, control_period: f64) -> Result<Horizon, ConfigError> {
        let mut issues = Vec::new();
        let horizon = self.horizon_into(control_period, &mut issues);
        match horizon {
            Some(h) if issues.is_empty() => Ok(h),
            _ => Err(ConfigError::Invalid(issues)),
        }
    }

    fn horizon_into(&self, control_period: f64, issues: &mut Vec<ConfigIssue>) -> Option<Horizon> {
        if let Some(h) = self.sample_period {
            if (h - control_period).abs() > 1e-9 {
                issues.push(issue(
                    "sample_period",
                    format!(
                        "must equal the scenario's timing.control_period ({control_period} s) or be left out, got {h}"
                    ),
                ));
            }
        }
        self.time_grid(control_period, issues)
    }

    /// Check that this config fits a scenario (its model's dimensions, its agents, its
    /// control period) and resolve the time grid; called whenever a controller is
    /// built or certified for a scenario.
    pub fn check_against(&self, scenario: &Scenario) -> Result<Horizon, ConfigError> {
        let model = scenario.model();
        let (n_state, n_input, name) = (model.n_state(), model.n_input(), model.name());
        let mut issues = Vec::new();
        if self.q.dim != n_state {
            issues.push(issue(
                "cost.Q",
                format!("is {0}×{0} but the scenario's `{name}` model has {n_state} states", self.q.dim),
            ));
        }
        if self.r.dim != n_input {
            issues.push(issue(
                "cost.R",
                format!("is {0}×{0} but the scenario's `{name}` model has {n_input} inputs", self.r.dim),
            ));
        }
        if let TerminalWeight::Matrix(p) = &self.p {
            if p.dim != n_state {
                issues.push(issue(
                    "cost.P",
                    format!("is {0}×{0} but the scenario's `{name}` model has {n_state} states", p.dim),
                ));
            }
        }
        issues.extend(flow::order_issues(&self.flow, scenario.n_agents()));
        issues.extend(tightening::model_issue(&self.tightening, model));
        if self.speed_limit != SpeedLimit::Off && model.speed_input().is_none() && model.velocity_indices().is_none() {
            issues.push(issue(
                "speed_limit",
                format!(
                    "needs a model whose speed is an input (the unicycle's v) or a state (the rigid body's ṗ); the scenario's `{name}` model has neither: leave it out or null"
                ),
            ));
        }
        let horizon = self.horizon_into(scenario.timing.control_period, &mut issues);
        if let Some(h) = &horizon {
            if let Constant::User(lg) = self.theory.lipschitz_g {
                if lg * h.prediction_horizon > theory::MAX_GROWTH_EXPONENT {
                    issues.push(issue(
                        "theory.lipschitz_g",
                        format!(
                            "L_g · T_p = {lg} · {} = {} must be <= {} (the tube radius grows as e^(L_g T_p) and overflows beyond)",
                            h.prediction_horizon,
                            lg * h.prediction_horizon,
                            theory::MAX_GROWTH_EXPONENT
                        ),
                    ));
                }
            }
            let bytes = self.memory_estimate(scenario, h.steps);
            if bytes > limits::MEMORY_LIMIT_BYTES as f64 {
                issues.push(issue(
                    "prediction_horizon",
                    format!(
                        "the controller's workspaces would hold about {} ({} agents × N = {} stages × M = {} points, {} obstacles), above the limit of {} (config::limits::MEMORY_LIMIT_BYTES); shorten the horizon or lower intersample_points",
                        limits::gib(bytes),
                        scenario.n_agents(),
                        h.steps,
                        self.intersample_points,
                        scenario.obstacles.len(),
                        limits::gib(limits::MEMORY_LIMIT_BYTES as f64)
                    ),
                ));
            }
        }
        match horizon {
            Some(h) if issues.is_empty() => Ok(h),
            _ => Err(ConfigError::Invalid(issues)),
        }
    }

    /// Bytes the controllers of every agent of `scenario` would hold at a horizon of
    /// `steps` stages: each agent's FHOCP workspace (`fhocp::workspace_bytes`, the
    /// buffers the policy reserves: a local view of at most `world::view_capacity`
    /// agents, every obstacle) plus the QP solver's copy of its data and factor (×3).
    pub fn memory_estimate(&self, scenario: &Scenario, steps: usize) -> f64 {
        let model = scenario.model();
        let capacity = crate::world::view_capacities(scenario);
        let per_agent = |i: usize| {
            let cap = crate::mpc::fhocp::Capacity {
                others: capacity[i],
                neighbours: scenario.neighbours[i].len(),
                obstacles: scenario.obstacles.len(),
            };
            crate::mpc::fhocp::workspace_bytes(
                model.n_state(),
                model.n_input(),
                steps,
                steps * self.intersample_points + 1,
                model.position_indices().len(),
                cap,
                self.solver.qp_lifted_states,
            )
        };
        3.0 * (0..scenario.n_agents()).map(per_agent).sum::<f64>()
    }

    /// The config as JSON (resolved values; matrices written out; h and T_p as given,
    /// null when taken from the scenario).
    pub fn to_json(&self) -> Value {
        let mut v = serde_json::json!({
            "name": self.name, "description": self.description,
            "sample_period": self.sample_period, "prediction_horizon": self.prediction_horizon,
            "cost": weights::cost_to_json(&self.q, &self.r, &self.p),
            "terminal": terminal::terminal_to_json(self.terminal_constraint, self.eps_omega, self.eps_psi),
            "tightening": tightening::tightening_to_json(&self.tightening),
            "theory": theory::theory_to_json(&self.theory),
            "intersample_points": self.intersample_points,
            "inter_agent_stages": self.inter_agent_stages,
            "speed_limit": match self.speed_limit {
                SpeedLimit::Off => Value::Null,
                SpeedLimit::Fixed(v) => Value::from(v),
                SpeedLimit::Sensing => Value::from("sensing"),
            },
            "disturbance_estimate": self.disturbance_estimate,
            "flow": flow::flow_to_json(&self.flow, self.consistency_bound, self.consistency_penalty),
            "communication": communication::communication_to_json(&self.communication),
            "deadlock": deadlock::deadlock_to_json(&self.deadlock),
            "guidance": guidance::guidance_to_json(&self.guidance),
            "formation": formation::formation_to_json(&self.formation),
            "solver": solver::solver_to_json(&self.solver),
        });
        if let Some(o) = &self.shield {
            v["shield"] = o.to_json();
        }
        v
    }
}

/// T_p as given, else 6 h.
fn prediction_horizon_or_default(tp: Option<f64>, h: f64) -> f64 {
    tp.unwrap_or(6.0 * h)
}

/// N = T_p / h, or the problem with T_p.
fn horizon_steps(h: f64, tp: f64) -> Result<usize, ConfigIssue> {
    let ratio = tp / h;
    let steps = ratio.round();
    if (ratio - steps).abs() > 1e-6 || steps < 1.0 {
        return Err(issue("prediction_horizon", format!("must be a positive integer multiple of h ({h} s), got {tp}")));
    }
    if steps > MAX_HORIZON_STEPS as f64 {
        return Err(issue(
            "prediction_horizon",
            format!(
                "must be at most {MAX_HORIZON_STEPS} steps of h ({} s at h = {h} s), got {tp} ({steps} steps)",
                MAX_HORIZON_STEPS as f64 * h
            ),
        ));
    }
    Ok(steps as usize)
}

/// An optional number at the top level within `limit`; absent or null: `None`.
fn optional_limited(w: &mut Reader, top: &Map<String, Value>, key: &str, limit: &limits::Limit) -> Option<f64> {
    match top.get(key) {
        None | Some(Value::Null) => None,
        Some(v) => match w.number(v, key) {
            Some(x) if limit.contains(x) => Some(x),
            Some(x) => {
                w.err(key, limit.violation(x).unwrap_or_default());
                None
            }
            None => None,
        },
    }
}

/// `disturbance_estimate`: the filter gain α.
const ESTIMATE_GAIN: limits::Limit = limits::Limit { lo: 0.0, lo_open: true, hi: 1.0, unit: "" };

/// `speed_limit` [m/s].
const SPEED_LIMIT: limits::Limit = limits::Limit { lo: 0.0, lo_open: true, hi: 1e5, unit: "m/s" };

/// `prediction_horizon` at load: at most [`MAX_HORIZON_STEPS`] of the longest h.
const PREDICTION_HORIZON: limits::Limit =
    limits::Limit { lo: 0.0, lo_open: true, hi: MAX_HORIZON_STEPS as f64 * CONTROL_PERIOD.hi, unit: "s" };

fn parse(w: &mut Reader, v: &Value) -> Option<ControllerConfig> {
    let top = w.object(v, "", TOP_KEYS)?;
    let name = w.string_or(top, "", "name", "dnmpc");
    let description = w.string_or(top, "", "description", "");
    let sample_period = optional_limited(w, top, "sample_period", &CONTROL_PERIOD);
    let prediction_horizon = optional_limited(w, top, "prediction_horizon", &PREDICTION_HORIZON);
    // with h in the file the time grid is checked at once, else when bound to a scenario
    let steps = sample_period.and_then(|h| {
        horizon_steps(h, prediction_horizon_or_default(prediction_horizon, h)).map_err(|i| w.issues.push(i)).ok()
    });
    let (q, r, p) = weights::parse_cost(w, top);
    let terminal = terminal::parse_terminal(w, top, matches!(p, Some(TerminalWeight::Matrix(_))));
    let tightening = tightening::parse_tightening(w, top);
    let theory = theory::parse_theory(w, top);
    let intersample_points = w.count_or(top, "", "intersample_points", 4, 1..=MAX_INTERSAMPLE_POINTS) as usize;
    let inter_agent_stages = match top.get("inter_agent_stages") {
        None | Some(Value::Null) => None,
        Some(v) => match v.as_u64() {
            Some(k) if (1..=MAX_HORIZON_STEPS as u64).contains(&k) => Some(k as usize),
            _ => {
                w.err(
                    "inter_agent_stages",
                    format!("must be null (whole horizon) or an integer in 1..={MAX_HORIZON_STEPS}, got {v}"),
                );
                None
            }
        },
    };
    let speed_limit = match top.get("speed_limit") {
        Some(Value::String(s)) if s == "sensing" => SpeedLimit::Sensing,
        Some(Value::String(s)) => {
            w.err(
                "speed_limit",
                format!("unknown value `{s}`; expected a number in {SPEED_LIMIT}, \"sensing\" or null"),
            );
            SpeedLimit::Off
        }
        _ => optional_limited(w, top, "speed_limit", &SPEED_LIMIT).map_or(SpeedLimit::Off, SpeedLimit::Fixed),
    };
    let disturbance_estimate = optional_limited(w, top, "disturbance_estimate", &ESTIMATE_GAIN);
    let (flow, consistency_bound, consistency_penalty) = flow::parse_flow(w, top);
    let communication = communication::parse_communication(w, top);
    let deadlock = deadlock::parse_deadlock(w, top);
    let guidance = guidance::parse_guidance(w, top);
    let formation = formation::parse_formation(w, top);
    let shield = shield::parse_shield(w, top);
    let solver = solver::parse_solver(w, top);

    let (q, r, p) = (q?, r?, p?);
    let cfg = ControllerConfig {
        name,
        description,
        sample_period,
        prediction_horizon,
        q,
        r,
        p,
        terminal_constraint: terminal.constraint,
        eps_omega: terminal.eps_omega,
        eps_psi: terminal.eps_psi,
        tightening,
        theory,
        intersample_points,
        inter_agent_stages,
        speed_limit,
        disturbance_estimate,
        flow,
        consistency_bound,
        consistency_penalty,
        communication,
        deadlock,
        guidance,
        formation,
        shield,
        solver,
    };
    if let Some(steps) = steps {
        cfg.stage_issues(steps, &mut w.issues);
    }
    Some(cfg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_config_is_the_authors_symmetrised_matrices() {
        let c = ControllerConfig::paper();
        assert_eq!(c.horizon(0.1).unwrap().steps, 6);
        let TerminalWeight::Matrix(p) = &c.p else { panic!("P is a matrix") };
        // The paper prints λ_max(P) = 0.4710: that is σ_max of the unsymmetrised 0.5·M.
        // The quadratic form's matrix (0.5·M symmetrised) has λ_max = 0.4669.
        let lmax = p.to_nalgebra().symmetric_eigenvalues().max();
        assert!((lmax - 0.4669).abs() < 1e-4, "λ_max(P) = {lmax}");
        let m: nalgebra::DMatrix<f64> = nalgebra::DMatrix::from_row_slice(
            3,
            3,
            &[0.7349, 0.0506, 0.0034, 0.1260, 0.7349, 0.0710, 0.2113, 0.1336, 0.7349],
        ) * 0.5;
        let smax: f64 = m.singular_values().max();
        assert!((smax - 0.4710).abs() < 1e-4);
        assert!((c.q.get(0, 1) - 0.7 * 0.5 * (0.0506 + 0.1260)).abs() < 1e-12);
        assert!((c.r.get(0, 0) - 0.025).abs() < 1e-12 && (c.r.get(1, 1) - 0.005).abs() < 1e-12);
        assert_eq!(c.flow, FlowMode::Sequential { order: Some(vec![2, 0, 1]) });
        let rb = ControllerConfig::rigid_body();
        assert_eq!(rb.horizon(0.1).unwrap().steps, 10);
        assert_eq!(rb.p, TerminalWeight::Lqr);
        // round trip through to_json
        let back = ControllerConfig::from_value(&c.to_json()).unwrap();
        assert_eq!(back.q, c.q);
        assert_eq!(back.tightening, c.tightening);
    }

    #[test]
    fn bad_values_are_reported_with_field_paths() {
        let text = r#"{"sample_period": 0.1, "prediction_horizon": 0.25,
            "cost": {"Q": [[1, 2], [0, 1]], "R": {"diag": [1, -1]}, "P": "lqq"},
            "terminal": {"constraint": "firm"}, "tightening": {"schedule": [0.1, -1]},
            "flow": {"mode": "sequential", "order": [0, 0]}, "solver": {"max_iterations": 0}, "extra": 1}"#;
        let err = ControllerConfig::from_json_str(text).unwrap_err();
        let paths: Vec<String> = err.issues().iter().map(|i| i.path.clone()).collect();
        for want in [
            "prediction_horizon",
            "cost.Q",
            "cost.R",
            "cost.P",
            "terminal.constraint",
            "tightening.schedule[1]",
            "flow.order[1]",
            "solver.max_iterations",
            "extra",
        ] {
            assert!(paths.iter().any(|p| p == want), "missing {want} in {paths:?}");
        }
        assert!(matches!(ControllerConfig::from_json_str("{"), Err(ConfigError::Syntax { .. })));
    }

    /// The paper controller with its `solver` object replaced by `solver` (JSON).
    fn with(solver: &str) -> Result<ControllerConfig, ConfigError> {
        let mut v: Value = serde_json::from_str(include_str!("../../../configs/controllers/paper_dnmpc.json")).unwrap();
        v["solver"] = serde_json::from_str(solver).unwrap();
        ControllerConfig::from_value(&v)
    }

    #[test]
    fn time_budget_is_off_unless_set_and_must_be_positive() {
        assert_eq!(ControllerConfig::paper().solver.time_budget, None);
        assert_eq!(with(r#"{}"#).unwrap().solver.time_budget, None);
        assert_eq!(with(r#"{"time_budget": null}"#).unwrap().solver.time_budget, None);
        assert_eq!(with(r#"{"time_budget": 0.25}"#).unwrap().solver.time_budget, Some(0.25));
        let err = with(r#"{"time_budget": 0}"#).unwrap_err();
        assert!(err.issues().iter().any(|i| i.path == "solver.time_budget"), "{err:?}");
        // the round trip keeps "no budget"
        let c = with(r#"{"time_budget": null}"#).unwrap();
        assert_eq!(ControllerConfig::from_value(&c.to_json()).unwrap().solver.time_budget, None);
    }

    #[test]
    fn qp_screening_and_the_structured_solver_are_validated() {
        assert_eq!(ControllerConfig::paper().solver.qp_screening, Some(0.1));
        // screening is on by default, as in every shipped controller; null turns it off
        assert_eq!(with(r#"{}"#).unwrap().solver.qp_screening, Some(0.1));
        assert_eq!(with(r#"{"qp_screening": null}"#).unwrap().solver.qp_screening, None);
        assert_eq!(with(r#"{"qp_screening": 0}"#).unwrap().solver.qp_screening, Some(0.0));
        for bad in [r#"{"qp_screening": -0.1}"#, r#"{"qp_screening": "far"}"#] {
            let err = with(bad).unwrap_err();
            assert!(err.issues().iter().any(|i| i.path == "solver.qp_screening"), "{bad}: {err:?}");
        }
        let err = with(r#"{"qp_solver": "riccati", "qp_lifted_states": false}"#).unwrap_err();
        assert!(
            err.issues().iter().any(|i| i.path == "solver.qp_solver" && i.message.contains("qp_lifted_states")),
            "{err:?}"
        );
        // the condensed QP alone names the solver it needs
        let err = with(r#"{"qp_lifted_states": false}"#).unwrap_err();
        assert!(
            err.issues().iter().any(|i| i.path == "solver.qp_lifted_states" && i.message.contains("clarabel")),
            "{err:?}"
        );
        assert!(with(r#"{"qp_lifted_states": false, "qp_solver": "clarabel"}"#).is_ok());
        let err = with(r#"{"qp_solver": "osqp"}"#).unwrap_err();
        assert!(err.issues().iter().any(|i| i.path == "solver.qp_solver"), "{err:?}");
        // the round trip keeps the margin
        let c = ControllerConfig::paper();
        assert_eq!(ControllerConfig::from_value(&c.to_json()).unwrap().solver.qp_screening, Some(0.1));
    }
}
