//! The `shield` section: the one-step safety filter every applied input passes through.
//!
//! ```json
//! "shield": null                                   // the default: off
//! "shield": {}                                     // on, with the filter's defaults below
//! "shield": {"robust_disturbance": true, "hard_margin": 1e-6, "soft_barriers": false}
//! ```
//!
//! On, each agent's input (the solve's, or its fallback's) goes through the exact
//! one-step rows of [`crate::cbf`] on the agent's own local view before it is applied:
//! the positions its plant's integration predicts at every physics substep of the coming
//! control period, under the disturbance bound w̄, keep its share of every hard limit
//! (collision, obstacle, boundary, connectivity). A pair of agents that see each other
//! splits the pair's budget in halves, so the pair's limit holds for the two shielded
//! agents together whatever plans they hold of each other: stale, delayed or dropped.
//! In the sequential flow an agent also has the inputs its predecessors apply over this
//! period, sent with their plans of this step (16 bytes each, counted in
//! `bytes_received`; none arrive with delayed or dropped plans): a unicycle pair with such
//! a partner is held against the partner's predicted motion, its worst disturbance
//! included, with the whole budget. An input that meets every row is applied unchanged. The keys are those of the CBF
//! filter's options (`CbfOptions`), with `soft_barriers` false by default here: the
//! planner already shapes the motion, the shield only vetoes.

use serde_json::{Map, Value};

use crate::cbf::CbfOptions;
use crate::config::reader::Reader;
use crate::config::ConfigIssue;

/// The `shield` section: `None` (null or absent) is off.
pub(super) fn parse_shield(w: &mut Reader, top: &Map<String, Value>) -> Option<CbfOptions> {
    let v = top.get("shield")?;
    match v {
        Value::Null => None,
        Value::Object(m) => {
            let mut m = m.clone();
            m.entry("soft_barriers").or_insert(Value::Bool(false));
            match CbfOptions::from_value(&Value::Object(m)) {
                Ok(o) => Some(o),
                Err(e) => {
                    for ConfigIssue { path, message } in e.issues() {
                        let path = if path.is_empty() { "shield".to_string() } else { format!("shield.{path}") };
                        w.err(path, message);
                    }
                    None
                }
            }
        }
        other => {
            w.err(
                "shield",
                format!("must be an object of filter options or null, got {}", crate::config::reader::type_name(other)),
            );
            None
        }
    }
}
