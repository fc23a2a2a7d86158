//! The `flow` section: in which order the agents solve and whose plans they read.
//!
//! ```json
//! "flow": {"mode": "sequential", "order": [2, 0, 1]}     // or {"mode": "concurrent"}
//! ```

use serde_json::{json, Map, Value};

use crate::config::reader::{type_name, Reader};
use crate::config::ConfigIssue;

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
/// [`order_issues`]).
pub(super) fn parse_flow(w: &mut Reader, top: &Map<String, Value>) -> FlowMode {
    let mut flow = FlowMode::default();
    if let Some(f) = top.get("flow") {
        if let Some(m) = w.object(f, "flow", &["mode", "order"]) {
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
    flow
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

/// The `flow` section as JSON.
pub(super) fn flow_to_json(flow: &FlowMode) -> Value {
    match flow {
        FlowMode::Sequential { order } => json!({"mode": "sequential", "order": order}),
        FlowMode::Concurrent => json!({"mode": "concurrent"}),
    }
}
