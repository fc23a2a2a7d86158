//! The `flow` section: in which order the agents solve and whose plans they read.
//!
//! ```json
//! "flow": {"mode": "sequential", "order": [2, 0, 1]}     // or {"mode": "concurrent"}
//! "flow": {"mode": "concurrent", "consistency_bound": 0.1}
//! ```
//!
//! `consistency_bound` δ [m] (the compatibility constraint of the plan exchange): each
//! agent's new plan stays within δ of the plan it published one step earlier, at every
//! inter-sample point the two plans share, and each pairwise constraint (collision,
//! connectivity) against another agent's plan that is a ≥ 1 steps old is tightened by
//! a·δ — that agent may have moved its plan by up to δ per step since. A number in
//! (0, [`MAX_CONSISTENCY_BOUND`]], or null or `"off"` (off; `"off"` survives a JSON
//! merge patch, where null deletes the key). Default:
//! [`DEFAULT_CONSISTENCY_BOUND`] wherever an agent plans against plans of the previous
//! step only — the concurrent flow, and the sequential flow with delayed plans
//! (`communication.delay_steps` ≥ 1, where even the predecessors' plans are a step old
//! or more) — and off in the sequential flow without delay.
//! `consistency_penalty`: the penalty per metre on a violation of that bound (default
//! [`DEFAULT_CONSISTENCY_PENALTY`]).

use serde_json::{json, Map, Value};

use crate::config::reader::{type_name, Reader};
use crate::config::ConfigIssue;

/// Default `flow.consistency_bound` of the concurrent flow [m]: a tenth of the paper
/// scenario's neighbour annulus width (d − ε − (2r + ε) = 0.98 m), so that a plan one
/// step old still leaves the annulus [1.01 + δ, 1.99 − δ] 0.78 m wide, and about 6× the
/// tube radius after one interval (ρ(h) = 0.016 m), the deviation from the published plan
/// the disturbance alone forces on the first stage.
pub const DEFAULT_CONSISTENCY_BOUND: f64 = 0.1;

/// Default `flow.consistency_penalty`: the L1 penalty per metre on a violation of the
/// consistency bound (the bound is soft, like every state constraint of the FHOCP).
/// 10, a hundredth of the paper controller's `solver.slack_penalty`: the bound yields
/// to the safety constraints (an obstacle or a neighbour ahead bends the plan at once)
/// but outweighs the cost's pull. At 1000 or 100 the paper scenario's agents in the
/// concurrent flow stall in front of the obstacles (none of the 4 concurrent cases of
/// `paper_perturbations` reaches its goals); at 10 all four do, without a hard
/// violation, while the bound itself is exceeded on part of the plans (bench/RESULTS.md).
pub const DEFAULT_CONSISTENCY_PENALTY: f64 = 10.0;

/// Upper bound of `flow.consistency_penalty` (per metre).
pub const MAX_CONSISTENCY_PENALTY: f64 = 1e9;

/// Upper bound of `flow.consistency_bound` [m] (beyond it the constraint constrains
/// nothing in any shipped scenario, while the tightening closes every gap).
pub const MAX_CONSISTENCY_BOUND: f64 = 10.0;

/// `flow.consistency_bound` as configured; [`ConsistencyBound::resolve`] gives δ for a
/// flow, so that a config whose `flow` is changed in code gets the new mode's default.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum ConsistencyBound {
    /// Absent: [`DEFAULT_CONSISTENCY_BOUND`] in the concurrent flow and in the sequential
    /// flow with delayed plans, off in the sequential flow without delay.
    #[default]
    ModeDefault,
    /// null or `"off"`.
    Off,
    /// δ [m].
    Metres(f64),
}

impl ConsistencyBound {
    /// δ [m] in `flow` with plans delayed by `delay_steps` sampling steps
    /// (`communication.delay_steps`); `None`: off.
    pub fn resolve(self, flow: &FlowMode, delay_steps: usize) -> Option<f64> {
        match (self, flow) {
            (ConsistencyBound::ModeDefault, FlowMode::Concurrent) => Some(DEFAULT_CONSISTENCY_BOUND),
            (ConsistencyBound::ModeDefault, FlowMode::Sequential { .. }) if delay_steps > 0 => {
                Some(DEFAULT_CONSISTENCY_BOUND)
            }
            (ConsistencyBound::ModeDefault, FlowMode::Sequential { .. }) | (ConsistencyBound::Off, _) => None,
            (ConsistencyBound::Metres(d), _) => Some(d),
        }
    }
}

/// The solve order of the agents (`flow`, default `{"mode": "sequential"}` in index order).
#[derive(Clone, Debug, PartialEq)]
pub enum FlowMode {
    /// The paper's round-robin (Figs. 3–4): agents solve in `order`; later agents use
    /// the fresh plans of earlier ones. `flow.order`: a permutation of the scenario's
    /// 0-based agent indices (checked when the controller is bound to a scenario);
    /// `None` (absent or null, the default): index order.
    Sequential { order: Option<Vec<usize>> },
    /// All agents solve at once (in parallel threads) on the previous step's plans.
    Concurrent,
}

impl Default for FlowMode {
    fn default() -> Self {
        FlowMode::Sequential { order: None }
    }
}

/// The `flow` section (repeated indices are reported here, the permutation by
/// [`order_issues`]): the mode, `consistency_bound` and `consistency_penalty`.
pub(super) fn parse_flow(w: &mut Reader, top: &Map<String, Value>) -> (FlowMode, ConsistencyBound, f64) {
    let mut flow = FlowMode::default();
    let mut bound = ConsistencyBound::ModeDefault;
    let mut penalty = DEFAULT_CONSISTENCY_PENALTY;
    if let Some(f) = top.get("flow") {
        if let Some(m) = w.object(f, "flow", &["mode", "order", "consistency_bound", "consistency_penalty"]) {
            bound = match m.get("consistency_bound") {
                None => ConsistencyBound::ModeDefault,
                Some(Value::Null) => ConsistencyBound::Off,
                Some(Value::String(x)) if x == "off" => ConsistencyBound::Off,
                Some(v) => match v.as_f64() {
                    Some(x) if x > 0.0 && x <= MAX_CONSISTENCY_BOUND => ConsistencyBound::Metres(x),
                    _ => {
                        w.err(
                            "flow.consistency_bound",
                            format!("must be null or \"off\" (off) or a distance in (0, {MAX_CONSISTENCY_BOUND}] m, got {v}"),
                        );
                        ConsistencyBound::Off
                    }
                },
            };
            if let Some(v) = m.get("consistency_penalty") {
                match v.as_f64() {
                    Some(x) if x > 0.0 && x <= MAX_CONSISTENCY_PENALTY => penalty = x,
                    _ => w.err(
                        "flow.consistency_penalty",
                        format!("must be a penalty per metre in (0, {MAX_CONSISTENCY_PENALTY:e}], got {v}"),
                    ),
                }
            }
            match w.string_or(m, "flow", "mode", "sequential").as_str() {
                "sequential" => {
                    let order = match m.get("order") {
                        None | Some(Value::Null) => None,
                        Some(Value::Array(items)) => {
                            let mut out = Vec::new();
                            for (k, it) in items.iter().enumerate() {
                                match it.as_u64() {
                                    Some(x) => {
                                        if out.contains(&(x as usize)) {
                                            w.err(format!("flow.order[{k}]"), format!("agent {x} appears twice"));
                                        }
                                        out.push(x as usize);
                                    }
                                    None => w.err(
                                        format!("flow.order[{k}]"),
                                        format!("must be a 0-based agent index, got {it}"),
                                    ),
                                }
                            }
                            Some(out)
                        }
                        Some(other) => {
                            w.err("flow.order", format!("must be an array of agent indices, got {}", type_name(other)));
                            None
                        }
                    };
                    flow = FlowMode::Sequential { order };
                }
                "concurrent" => {
                    if m.contains_key("order") {
                        w.err("flow.order", "does not apply to the concurrent flow");
                    }
                    flow = FlowMode::Concurrent;
                }
                other => w.err("flow.mode", format!("unknown flow `{other}`; expected sequential or concurrent")),
            }
        }
    }
    (flow, bound, penalty)
}

/// A sequential order must name every agent of a scenario of `n_agents` exactly once.
pub(super) fn order_issues(flow: &FlowMode, n_agents: usize) -> Vec<ConfigIssue> {
    let FlowMode::Sequential { order: Some(order) } = flow else { return Vec::new() };
    let mut issues = Vec::new();
    for (k, &i) in order.iter().enumerate() {
        if i >= n_agents {
            issues.push(ConfigIssue {
                path: format!("flow.order[{k}]"),
                message: format!("agent {i} does not exist (the scenario has agents 0..{n_agents})"),
            });
        }
    }
    if order.len() != n_agents {
        issues.push(ConfigIssue {
            path: "flow.order".into(),
            message: format!(
                "must be a permutation of the scenario's agents 0..{n_agents} ({n_agents} indices), got {} indices \
                 (null or absent: index order, for any agent count)",
                order.len()
            ),
        });
    }
    issues
}

/// The `flow` section as JSON (`consistency_bound` unless it is the mode's default, so
/// that a default config writes what it always wrote and reads back the same).
pub(super) fn flow_to_json(flow: &FlowMode, consistency_bound: ConsistencyBound, penalty: f64) -> Value {
    let mut v = match flow {
        FlowMode::Sequential { order } => json!({"mode": "sequential", "order": order}),
        FlowMode::Concurrent => json!({"mode": "concurrent"}),
    };
    match consistency_bound {
        ConsistencyBound::ModeDefault => {}
        ConsistencyBound::Off => v["consistency_bound"] = json!("off"),
        ConsistencyBound::Metres(x) => v["consistency_bound"] = json!(x),
    }
    if penalty != DEFAULT_CONSISTENCY_PENALTY {
        v["consistency_penalty"] = json!(penalty);
    }
    v
}
