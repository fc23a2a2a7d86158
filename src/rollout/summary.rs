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
use crate::safety::KINDS;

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

impl RunSummary {
    /// The summary of `log`, a run of `scenario`.
    pub fn new(scenario: &Scenario, log: &RunLog) -> RunSummary {
        let n_agents = log.n_agents;
        let (ns, ni) = (log.n_state, log.n_input);
        let eps = scenario.epsilon;
        let nb = &scenario.neighbours;
        let position =
            |k: usize, i: usize| scenario.agents[i].dynamics.as_dyn().position(&log.states[k][i * ns..(i + 1) * ns]);
        let pairs: Vec<(usize, usize)> = (0..n_agents).flat_map(|i| (i + 1..n_agents).map(move |j| (i, j))).collect();
        let is_neighbour_pair = |&(i, j): &(usize, usize)| nb[i].contains(&j) || nb[j].contains(&i);

        let (mut min_pair, mut min_nb, mut max_nb) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        let mut min_obs = f64::INFINITY;
        for k in 0..log.states.len() {
            let p: Vec<[f64; 3]> = (0..n_agents).map(|i| position(k, i)).collect();
            for pair in &pairs {
                let d = dist(p[pair.0], p[pair.1]);
                min_pair = min_pair.min(d);
                if is_neighbour_pair(pair) {
                    min_nb = min_nb.min(d);
                    max_nb = max_nb.max(d);
                }
            }
            for pi in &p {
                for o in &scenario.obstacles {
                    min_obs = min_obs.min(dist(*pi, o.center));
                }
            }
        }
        let radius = |i: usize| scenario.agents[i].radius;
        let collision_bound = pairs.iter().map(|&(i, j)| radius(i) + radius(j) + eps).reduce(f64::min);
        let connectivity_bound = pairs
            .iter()
            .filter(|p| is_neighbour_pair(p))
            .map(|&(i, j)| {
                let d = [(i, j), (j, i)]
                    .iter()
                    .filter(|(a, b)| nb[*a].contains(b))
                    .map(|&(a, _)| scenario.agents[a].sensing_range)
                    .fold(f64::INFINITY, f64::min);
                d - eps
            })
            .reduce(f64::min);
        let has_obstacles = !scenario.obstacles.is_empty();
        let obstacle_bound = (0..n_agents)
            .flat_map(|i| scenario.obstacles.iter().map(move |o| radius(i) + o.radius + eps))
            .reduce(f64::min);

        // norms are ≥ 0, so 0 is the value of a run without steps and a neutral start
        let (mut max_u, mut max_ratio) = (0.0f64, 0.0f64);
        for u in &log.inputs {
            for i in 0..n_agents {
                let norm = u[i * ni..(i + 1) * ni].iter().map(|x| x * x).sum::<f64>().sqrt();
                max_u = max_u.max(norm);
                max_ratio = max_ratio.max(norm / scenario.agents[i].input_bound);
            }
        }
        let input_bound = scenario.agents.iter().map(|a| a.input_bound).fold(f64::INFINITY, f64::min);

        let final_error_norms = log.states.last().map_or_else(Vec::new, |z| {
            (0..n_agents)
                .map(|i| {
                    let model = scenario.agents[i].dynamics.as_dyn();
                    let mut e = vec![0.0; ns];
                    model.error(&z[i * ns..(i + 1) * ns], &scenario.agents[i].goal, &mut e);
                    e.iter().map(|x| x * x).sum::<f64>().sqrt()
                })
                .collect()
        });

        let null = Value::Null;
        let metrics = log.episode_metrics.as_ref().unwrap_or(&null);
        let totals = &metrics["totals"];
        let total_min = |kind: &str| totals[kind]["min"].as_f64();
        let agents = metrics["agents"].as_array().map_or(&[][..], Vec::as_slice);
        let goals_reached = match (&log.episode_metrics, &log.nominal_metrics) {
            (None, Some(m)) => m.goal_reached.iter().filter(|g| **g).count(),
            _ => agents.iter().filter(|a| a["goal_reached"].as_bool() == Some(true)).count(),
        };
        let violations_substep = totals
            .as_object()
            .map(|t| {
                t.iter()
                    .map(|(kind, v)| {
                        let count = |key: &str| v[key].as_u64().unwrap_or(0);
                        (
                            kind.clone(),
                            Violations {
                                hard: count("hard_violating_substeps"),
                                tight: count("tight_violating_substeps"),
                            },
                        )
                    })
                    .collect()
            })
            .unwrap_or_default();
        let [collision, connectivity, obstacle, boundary, singularity] = KINDS.map(|k| total_min(k.name()));

        let terminal_set = terminal_entries(log);
        let with_v = !log.lyapunov.is_empty() && !log.eps_omega.is_empty();
        let reports: Vec<_> = log.diagnostics.iter().flat_map(|d| d.reports.iter()).collect();
        let with_diag = !log.diagnostics.is_empty();
        let count_by = |name: &dyn Fn(&crate::mpc::SolveReport) -> Option<String>| {
            let mut counts = BTreeMap::new();
            for r in &reports {
                if let Some(n) = name(r) {
                    *counts.entry(n).or_insert(0) += 1;
                }
            }
            counts
        };
        let max_of =
            |f: &dyn Fn(&crate::mpc::SolveReport) -> f64| reports.iter().map(|r| f(r)).reduce(f64::max).unwrap_or(0.0);
        RunSummary {
            scenario: scenario.name.clone(),
            policy: log.policy.clone(),
            controller: log.controller.clone(),
            seed: log.seed,
            steps: log.steps(),
            duration: log.times.last().zip(log.times.first()).map_or(0.0, |(b, a)| b - a),
            goals_reached,
            n_agents,
            time_to_goal: agents.iter().map(|a| a["time_to_goal"].as_f64()).collect(),
            final_error_norms,
            min_pair_distance: finite(min_pair),
            min_neighbour_distance: finite(min_nb),
            max_neighbour_distance: finite(max_nb),
            collision_bound,
            connectivity_bound,
            min_obstacle_centre_distance: if has_obstacles { finite(min_obs) } else { None },
            obstacle_bound,
            max_input_norm: max_u,
            max_input_norm_over_bound: max_ratio,
            input_bound,
            min_collision_margin_substep: collision,
            min_connectivity_margin_substep: connectivity,
            min_obstacle_margin_substep: obstacle,
            min_boundary_margin_substep: boundary,
            min_singularity_margin_substep: singularity,
            epsilon: eps,
            violations_substep,
            contacts: metrics["contacts"].as_array().map_or(0, Vec::len),
            all_inside_terminal_set_from: with_v.then(|| {
                terminal_set
                    .iter()
                    .map(|e| e.inside_from_time)
                    .try_fold(f64::NEG_INFINITY, |acc, t| t.map(|t| acc.max(t)))
                    .filter(|_| !terminal_set.is_empty())
            }),
            all_stay_after_first_entry: with_v.then(|| terminal_set.iter().all(|e| e.stays_after_first_entry)),
            terminal_set,
            solve_time_s: with_diag.then(|| SolveTimes {
                median: log.solve_time_median_s,
                p90: log.solve_time_p90_s,
                max: log.solve_time_max_s,
            }),
            solver_status: with_diag.then(|| count_by(&|r| Some(name_of(&r.status)))),
            fallbacks: with_diag.then(|| count_by(&|r| Some(name_of(&r.fallback)).filter(|n| n != "none"))),
            max_slack: with_diag.then(|| max_of(&|r| r.max_slack)),
            max_nominal_slack: with_diag.then(|| max_of(&|r| r.max_nominal_slack)),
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
