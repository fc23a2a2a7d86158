//! The section 5 quantities of one run, computed from its [`RunLog`]: goals, distances
//! at the control steps, input norms against ū, the world's substep-resolution margins
//! and violations, terminal-set entry, and solver statistics. Python's
//! `RunResult.summary()` is this struct as a dict.

use std::collections::BTreeMap;

use serde::Serialize;
use serde_json::Value;

use super::RunLog;
use crate::config::Scenario;
use crate::geometry::dist;
use crate::mpc::{Fallback, SolveReport, SolveStatus};
use crate::safety::KINDS;
use crate::world::KindTotals;

/// Substeps that violated a kind's hard limit and its ε-tightened limit.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Violations {
    pub hard: u64,
    pub tight: u64,
}

/// When agent i's V_i first fell to ≤ ε_Ω, and whether it stayed there.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TerminalEntry {
    pub agent: usize,
    pub first_entry_time: Option<f64>,
    pub stays_after_first_entry: bool,
    /// The time from which V_i ≤ ε_Ω holds to the end of the run (if ever).
    pub inside_from_time: Option<f64>,
    /// Times V_i left Ω after its first entry.
    pub exits_after_first_entry: usize,
    pub final_lyapunov: f64,
    pub eps_omega: f64,
}

/// Median, p90 and max of the per-solve wall times [s].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SolveTimes {
    pub median: f64,
    pub p90: f64,
    pub max: f64,
}

/// The run summary. Distances are at the control steps unless named `*_substep` (those
/// are the world's exact margins at every physics substep: spec. 2 dist − (r_i + r_j),
/// spec. 3 d_i − dist, spec. 4 dist − (r_i + r_O); the paper's bounds are margin ≥ ε).
/// Undefined values (no pair, no neighbour, no obstacle, no such kind) are None.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RunSummary {
    pub scenario: String,
    pub policy: String,
    pub controller: Option<String>,
    pub seed: Option<u64>,
    pub steps: usize,
    pub duration: f64,
    pub goals_reached: usize,
    pub n_agents: usize,
    pub time_to_goal: Vec<Option<f64>>,
    /// ‖e_i‖ at the last step (angles wrapped as in [`crate::dynamics::Dynamics::error`]).
    pub final_error_norms: Vec<f64>,
    pub min_pair_distance: Option<f64>,
    pub min_neighbour_distance: Option<f64>,
    pub max_neighbour_distance: Option<f64>,
    /// min over pairs of r_i + r_j + ε (the paper's 1.01).
    pub collision_bound: Option<f64>,
    /// min over neighbour pairs of d − ε, d the tighter of both agents' d_i when both
    /// have the other in N (the paper's 1.99).
    pub connectivity_bound: Option<f64>,
    pub min_obstacle_centre_distance: Option<f64>,
    /// min of r_i + r_O + ε (the paper's 1.51).
    pub obstacle_bound: Option<f64>,
    pub max_input_norm: f64,
    pub max_input_norm_over_bound: f64,
    /// min over agents of ū_i.
    pub input_bound: f64,
    pub min_collision_margin_substep: Option<f64>,
    pub min_connectivity_margin_substep: Option<f64>,
    pub min_obstacle_margin_substep: Option<f64>,
    pub min_boundary_margin_substep: Option<f64>,
    /// None without a pitch (unicycle).
    pub min_singularity_margin_substep: Option<f64>,
    pub epsilon: f64,
    /// Per kind present in the episode metrics.
    pub violations_substep: BTreeMap<String, Violations>,
    pub contacts: usize,
    /// Per agent (empty without V_i).
    pub terminal_set: Vec<TerminalEntry>,
    /// With V_i only: the time from which every agent stays in Ω to the end (None: some never do).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub all_inside_terminal_set_from: Option<Option<f64>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub all_stay_after_first_entry: Option<bool>,
    /// With solver diagnostics only (DNMPC).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub solve_time_s: Option<SolveTimes>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub solver_status: Option<BTreeMap<String, usize>>,
    /// How often each fallback was applied (`none` left out).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fallbacks: Option<BTreeMap<String, usize>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_slack: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_nominal_slack: Option<f64>,
    /// Solves whose status is not `converged`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unconverged_solves: Option<usize>,
    /// Solves that applied a fallback instead of the SCP's iterate, and why
    /// (`qp_failed`, `unsafe_iterate`, `not_finite`; `none` left out).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fallback_solves: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fallback_reasons: Option<BTreeMap<String, usize>>,
    /// Solves where no input of the fallback chain met Z_i over the applied interval (the
    /// least violating one was applied).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unsafe_applied_solves: Option<usize>,
    /// The largest feasibility residual of an applied input: the applied interval's
    /// violation of Z_i by the nominal rollout [m; rad for pitch].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_applied_violation: Option<f64>,
    /// SCP iterations spent beyond `solver.max_iterations` on unsafe iterates.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub safety_iterations: Option<usize>,
    /// With the controller's `shield` on: how often each shield status occurred
    /// (`nominal`: the solve's input applied as it is; `projected`, `turned`, `relaxed`,
    /// `stop`: moved), and the inputs whose one-step rows did not all hold.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shield_status: Option<BTreeMap<String, usize>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shield_unsafe_inputs: Option<usize>,
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

/// A serialized enum's name ("converged", "shifted_candidate", …).
fn name_of(v: &impl Serialize) -> String {
    match serde_json::to_value(v) {
        Ok(Value::String(s)) => s,
        Ok(other) => other.to_string(),
        Err(_) => String::new(),
    }
}

/// Extremes of the distances at the control steps (infinite: no such pair or obstacle).
struct StepDistances {
    min_pair: f64,
    min_neighbour: f64,
    max_neighbour: f64,
    min_obstacle_centre: f64,
}

fn is_neighbour_pair(scenario: &Scenario, i: usize, j: usize) -> bool {
    scenario.neighbours[i].contains(&j) || scenario.neighbours[j].contains(&i)
}

fn step_distances(scenario: &Scenario, log: &RunLog) -> StepDistances {
    let (n_agents, ns) = (log.n_agents, log.n_state);
    let mut d = StepDistances {
        min_pair: f64::INFINITY,
        min_neighbour: f64::INFINITY,
        max_neighbour: f64::NEG_INFINITY,
        min_obstacle_centre: f64::INFINITY,
    };
    for z in &log.states {
        let p: Vec<[f64; 3]> =
            (0..n_agents).map(|i| scenario.agents[i].dynamics.as_dyn().position(&z[i * ns..(i + 1) * ns])).collect();
        for i in 0..n_agents {
            for j in i + 1..n_agents {
                let dij = dist(p[i], p[j]);
                d.min_pair = d.min_pair.min(dij);
                if is_neighbour_pair(scenario, i, j) {
                    d.min_neighbour = d.min_neighbour.min(dij);
                    d.max_neighbour = d.max_neighbour.max(dij);
                }
            }
            for o in &scenario.obstacles {
                d.min_obstacle_centre = d.min_obstacle_centre.min(dist(p[i], o.center));
            }
        }
    }
    d
}

/// The paper's bounds (collision r_i + r_j + ε, connectivity d − ε, obstacle
/// r_i + r_O + ε), each the smallest over its pairs; None without such a pair.
fn bounds(scenario: &Scenario) -> [Option<f64>; 3] {
    let n = scenario.n_agents();
    let eps = scenario.epsilon;
    let a = &scenario.agents;
    let pairs = || (0..n).flat_map(|i| (i + 1..n).map(move |j| (i, j)));
    let collision = pairs().map(|(i, j)| a[i].radius + a[j].radius + eps).reduce(f64::min);
    let connectivity = pairs()
        .filter(|&(i, j)| is_neighbour_pair(scenario, i, j))
        .map(|(i, j)| {
            let d = [(i, j), (j, i)]
                .into_iter()
                .filter(|&(x, y)| scenario.neighbours[x].contains(&y))
                .map(|(x, _)| a[x].sensing_range)
                .fold(f64::INFINITY, f64::min);
            d - eps
        })
        .reduce(f64::min);
    let obstacle =
        (0..n).flat_map(|i| scenario.obstacles.iter().map(move |o| a[i].radius + o.radius + eps)).reduce(f64::min);
    [collision, connectivity, obstacle]
}

/// (max ‖u_i‖, max ‖u_i‖ / ū_i) over the run; 0 without steps (norms are ≥ 0).
fn input_extremes(scenario: &Scenario, log: &RunLog) -> (f64, f64) {
    let ni = log.n_input;
    let (mut max_u, mut max_ratio) = (0.0f64, 0.0f64);
    for u in &log.inputs {
        for (i, a) in scenario.agents.iter().enumerate() {
            let norm = u[i * ni..(i + 1) * ni].iter().map(|x| x * x).sum::<f64>().sqrt();
            max_u = max_u.max(norm);
            max_ratio = max_ratio.max(norm / a.input_bound);
        }
    }
    (max_u, max_ratio)
}

/// ‖e_i‖ at the last sample, e = z − z_des with the model's angle wrapping.
fn final_error_norms(scenario: &Scenario, log: &RunLog) -> Vec<f64> {
    let ns = log.n_state;
    let Some(z) = log.states.last() else {
        return Vec::new();
    };
    let mut e = vec![0.0; ns];
    (0..log.n_agents)
        .map(|i| {
            let a = &scenario.agents[i];
            a.dynamics.as_dyn().error(&z[i * ns..(i + 1) * ns], &a.goal, &mut e);
            e.iter().map(|x| x * x).sum::<f64>().sqrt()
        })
        .collect()
}

/// Substeps violating each kind, from the episode metrics' totals.
fn violations(totals: &KindTotals) -> BTreeMap<String, Violations> {
    KINDS
        .iter()
        .map(|&k| {
            let t = totals.get(k);
            (k.name().to_string(), Violations { hard: t.hard_violating_substeps, tight: t.tight_violating_substeps })
        })
        .collect()
}

/// The solver part of the summary: percentiles, status and fallback counts, max slacks.
struct SolverStats {
    times: SolveTimes,
    status: BTreeMap<String, usize>,
    fallbacks: BTreeMap<String, usize>,
    max_slack: f64,
    max_nominal_slack: f64,
    unconverged: usize,
    fallback_solves: usize,
    reasons: BTreeMap<String, usize>,
    unsafe_applied: usize,
    max_applied_violation: f64,
    safety_iterations: usize,
    /// None without a shield.
    shield: Option<(BTreeMap<String, usize>, usize)>,
}

fn solver_stats(log: &RunLog) -> SolverStats {
    let reports: Vec<&SolveReport> = log.diagnostics.iter().flat_map(|d| d.reports.iter()).collect();
    let mut status = BTreeMap::new();
    let mut fallbacks = BTreeMap::new();
    let mut reasons = BTreeMap::new();
    for r in &reports {
        *status.entry(name_of(&r.status)).or_insert(0) += 1;
        let fallback = name_of(&r.fallback);
        if fallback != "none" {
            *fallbacks.entry(fallback).or_insert(0) += 1;
        }
        let reason = name_of(&r.fallback_reason);
        if reason != "none" {
            *reasons.entry(reason).or_insert(0) += 1;
        }
    }
    let count = |f: fn(&SolveReport) -> bool| reports.iter().filter(|r| f(r)).count();
    let max_of = |f: fn(&SolveReport) -> f64| reports.iter().map(|r| f(r)).reduce(f64::max).unwrap_or(0.0);
    SolverStats {
        times: SolveTimes { median: log.solve_time_median_s, p90: log.solve_time_p90_s, max: log.solve_time_max_s },
        status,
        fallbacks,
        max_slack: max_of(|r| r.max_slack),
        max_nominal_slack: max_of(|r| r.max_nominal_slack),
        unconverged: count(|r| r.status != SolveStatus::Converged),
        fallback_solves: count(|r| r.fallback != Fallback::None),
        reasons,
        unsafe_applied: count(|r| !r.applied_safe),
        max_applied_violation: max_of(|r| r.applied_interval_violation),
        safety_iterations: reports.iter().map(|r| r.safety_iterations).sum(),
        shield: reports.iter().any(|r| r.shield.is_some()).then(|| {
            let mut by_status = BTreeMap::new();
            let mut unsafe_inputs = 0;
            for s in reports.iter().filter_map(|r| r.shield.as_ref()) {
                *by_status.entry(s.status.to_string()).or_insert(0) += 1;
                unsafe_inputs += usize::from(!s.safe);
            }
            (by_status, unsafe_inputs)
        }),
    }
}

impl RunSummary {
    /// The summary of `log`, a run of `scenario`.
    pub fn new(scenario: &Scenario, log: &RunLog) -> RunSummary {
        let d = step_distances(scenario, log);
        let [collision_bound, connectivity_bound, obstacle_bound] = bounds(scenario);
        let (max_input_norm, max_input_norm_over_bound) = input_extremes(scenario, log);
        let metrics = log.episode_metrics.as_ref();
        let totals = metrics.map(|m| &m.totals);
        let agents = metrics.map_or(&[][..], |m| m.agents.as_slice());
        let goals_reached = match (metrics, &log.nominal_metrics) {
            (None, Some(m)) => m.goal_reached.iter().filter(|g| **g).count(),
            _ => agents.iter().filter(|a| a.goal_reached).count(),
        };
        let [collision, connectivity, obstacle, boundary, singularity] =
            KINDS.map(|k| totals.and_then(|t| finite(t.get(k).min)));
        let terminal_set = terminal_entries(log);
        let with_v = !terminal_set.is_empty();
        let solver = (!log.diagnostics.is_empty()).then(|| solver_stats(log));
        RunSummary {
            scenario: scenario.name.clone(),
            policy: log.policy.clone(),
            controller: log.controller.clone(),
            seed: log.seed,
            steps: log.steps(),
            duration: log.times.last().zip(log.times.first()).map_or(0.0, |(b, a)| b - a),
            goals_reached,
            n_agents: log.n_agents,
            time_to_goal: agents.iter().map(|a| a.time_to_goal).collect(),
            final_error_norms: final_error_norms(scenario, log),
            min_pair_distance: finite(d.min_pair),
            min_neighbour_distance: finite(d.min_neighbour),
            max_neighbour_distance: finite(d.max_neighbour),
            collision_bound,
            connectivity_bound,
            min_obstacle_centre_distance: finite(d.min_obstacle_centre),
            obstacle_bound,
            max_input_norm,
            max_input_norm_over_bound,
            input_bound: scenario.agents.iter().map(|a| a.input_bound).fold(f64::INFINITY, f64::min),
            min_collision_margin_substep: collision,
            min_connectivity_margin_substep: connectivity,
            min_obstacle_margin_substep: obstacle,
            min_boundary_margin_substep: boundary,
            min_singularity_margin_substep: singularity,
            epsilon: scenario.epsilon,
            violations_substep: totals.map(violations).unwrap_or_default(),
            contacts: metrics.map_or(0, |m| m.contacts.len()),
            // the latest time from which an agent stays in Ω; None if one never settles
            all_inside_terminal_set_from: with_v.then(|| {
                terminal_set.iter().try_fold(f64::NEG_INFINITY, |latest, e| e.inside_from_time.map(|t| latest.max(t)))
            }),
            all_stay_after_first_entry: with_v.then(|| terminal_set.iter().all(|e| e.stays_after_first_entry)),
            terminal_set,
            solve_time_s: solver.as_ref().map(|s| s.times.clone()),
            solver_status: solver.as_ref().map(|s| s.status.clone()),
            fallbacks: solver.as_ref().map(|s| s.fallbacks.clone()),
            max_slack: solver.as_ref().map(|s| s.max_slack),
            max_nominal_slack: solver.as_ref().map(|s| s.max_nominal_slack),
            unconverged_solves: solver.as_ref().map(|s| s.unconverged),
            fallback_solves: solver.as_ref().map(|s| s.fallback_solves),
            fallback_reasons: solver.as_ref().map(|s| s.reasons.clone()),
            unsafe_applied_solves: solver.as_ref().map(|s| s.unsafe_applied),
            max_applied_violation: solver.as_ref().map(|s| s.max_applied_violation),
            safety_iterations: solver.as_ref().map(|s| s.safety_iterations),
            shield_status: solver.as_ref().and_then(|s| s.shield.as_ref().map(|x| x.0.clone())),
            shield_unsafe_inputs: solver.as_ref().and_then(|s| s.shield.as_ref().map(|x| x.1)),
        }
    }

    pub fn to_json(&self) -> Value {
        serde_json::to_value(self).unwrap_or(Value::Null)
    }
}

/// Per agent: first entry into Ω = {V_i ≤ ε_Ω}, whether it stays, the time from which it
/// stays to the end, and how often it leaves after the first entry.
fn terminal_entries(log: &RunLog) -> Vec<TerminalEntry> {
    let (v, eps) = (&log.lyapunov, &log.eps_omega);
    if v.is_empty() || eps.is_empty() {
        return Vec::new();
    }
    (0..log.n_agents)
        .map(|i| {
            let inside: Vec<bool> = v.iter().map(|vk| vk[i] <= eps[i]).collect();
            let first = inside.iter().position(|&x| x);
            // everything after the last sample outside Ω stays inside
            let settled = match inside.iter().rposition(|&x| !x) {
                None => Some(0),
                Some(last) => (last + 1 < inside.len()).then_some(last + 1),
            };
            TerminalEntry {
                agent: i,
                first_entry_time: first.map(|k| log.times[k]),
                stays_after_first_entry: first.is_some_and(|k| inside[k..].iter().all(|&x| x)),
                inside_from_time: settled.map(|k| log.times[k]),
                exits_after_first_entry: first.map_or(0, |k| inside[k..].windows(2).filter(|w| w[0] && !w[1]).count()),
                final_lyapunov: v.last().map_or(f64::NAN, |vk| vk[i]),
                eps_omega: eps[i],
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rollout::{Labels, Recorder};

    fn paper() -> Scenario {
        Scenario::from_path(std::path::Path::new("configs/scenarios/paper_unicycle.json")).unwrap()
    }

    /// A log of the paper scenario resting at its initial states, with V_i per step.
    fn resting_log(scenario: &Scenario, lyapunov: Vec<Vec<f64>>, eps_omega: Vec<f64>) -> RunLog {
        let z0: Vec<f64> = scenario.agents.iter().flat_map(|a| a.initial.clone()).collect();
        let h = scenario.timing.control_period;
        let mut rec = Recorder::new(scenario, Labels::default(), None, 0.0, z0.clone(), None);
        for k in 1..lyapunov.len() {
            let u = vec![0.0; scenario.n_agents() * 2];
            rec.input(u.clone(), u, vec![false; scenario.n_agents()], None);
            rec.sample(scenario, None, k as f64 * h, z0.clone(), None);
        }
        let mut log = rec.finish(None, None);
        log.lyapunov = lyapunov;
        log.eps_omega = eps_omega;
        log
    }

    #[test]
    fn bounds_are_the_papers_numbers() {
        let s = paper();
        let log = resting_log(&s, Vec::new(), Vec::new());
        let m = RunSummary::new(&s, &log);
        let close = |x: Option<f64>, y: f64| (x.unwrap() - y).abs() < 1e-12;
        assert!(close(m.collision_bound, 1.01), "{:?}", m.collision_bound);
        assert!(close(m.connectivity_bound, 1.99), "{:?}", m.connectivity_bound);
        assert!(close(m.obstacle_bound, 1.51), "{:?}", m.obstacle_bound);
        assert!(close(Some(m.input_bound), 8.0 * 2f64.sqrt()));
        assert_eq!((m.max_input_norm, m.max_input_norm_over_bound), (0.0, 0.0));
        // no V_i, no diagnostics, no world: those parts are absent, not zero
        assert!(m.terminal_set.is_empty() && m.all_stay_after_first_entry.is_none() && m.solve_time_s.is_none());
        assert!(m.violations_substep.is_empty() && m.min_collision_margin_substep.is_none());
        let json = m.to_json();
        assert!(json.get("all_inside_terminal_set_from").is_none() && json.get("solver_status").is_none());
    }

    #[test]
    fn terminal_entry_counts_exits_and_finds_the_time_it_stays_from() {
        let s = paper();
        // agent 0 enters at k = 1, leaves at k = 3, re-enters at k = 4; agent 1 enters
        // at k = 2 and stays; agent 2 never enters.
        let v = [[0.5, 0.5, 0.5], [0.1, 0.5, 0.5], [0.1, 0.1, 0.5], [0.5, 0.1, 0.5], [0.1, 0.1, 0.5]];
        let log = resting_log(&s, v.iter().map(|r| r.to_vec()).collect(), vec![0.2; 3]);
        let m = RunSummary::new(&s, &log);
        let h = s.timing.control_period;
        let e = &m.terminal_set;
        assert_eq!(
            (e[0].first_entry_time, e[0].stays_after_first_entry, e[0].exits_after_first_entry),
            (Some(h), false, 1)
        );
        assert_eq!(e[0].inside_from_time, Some(4.0 * h));
        assert_eq!(
            (e[1].first_entry_time, e[1].stays_after_first_entry, e[1].inside_from_time),
            (Some(2.0 * h), true, Some(2.0 * h))
        );
        assert_eq!((e[2].first_entry_time, e[2].inside_from_time, e[2].final_lyapunov), (None, None, 0.5));
        assert_eq!(m.all_inside_terminal_set_from, Some(None));
        assert_eq!(m.all_stay_after_first_entry, Some(false));
    }
}
