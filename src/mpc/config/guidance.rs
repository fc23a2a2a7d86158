//! The `guidance` section: the goal an agent steers for while an obstacle it has
//! reconstructed blocks the straight line to its own goal.
//!
//! ```json
//! "guidance": {"mode": "off"}                                  // the default
//! "guidance": {"mode": "visibility", "clearance": 0.2, "lookahead": 1.5}
//! ```
//!
//! `visibility` (`mpc::guidance`): each agent computes, from its own view only, the
//! shortest path from its position to its goal around the obstacles it has
//! reconstructed, each grown by the agent's radius plus `clearance`, inside the
//! workspace (passing obstacles counter-clockwise about z where the two ways around are
//! within 30 % of each other); it steers for the point `lookahead` metres along that path (the goal's
//! heading, for planar models, along the path there). With the straight line clear the
//! agent keeps its own goal. The FHOCP and its constraints are unchanged: the path only
//! moves the goal of the cost, so the agent does not press into an obstacle that lies
//! between it and its goal (a local minimum of a short horizon).

use serde_json::{json, Map, Value};

use crate::config::limits::Limit;
use crate::config::reader::Reader;

/// `guidance.clearance` [m].
pub const CLEARANCE: Limit = Limit { lo: 0.0, lo_open: false, hi: 1e3, unit: "m" };
/// `guidance.lookahead` [m].
pub const LOOKAHEAD: Limit = Limit { lo: 0.0, lo_open: true, hi: 1e5, unit: "m" };

/// The goal guidance (`guidance`, default off).
#[derive(Clone, Debug, PartialEq, Default)]
pub enum Guidance {
    /// Agents steer for their own goals (the paper's controller).
    #[default]
    Off,
    /// The shortest path around the reconstructed obstacles (the module doc).
    Visibility {
        /// `guidance.clearance`: added to r_i + r_O when growing an obstacle [m], in
        /// [0, 1e3], default 0.2.
        clearance: f64,
        /// `guidance.lookahead`: how far along the path the steered-for point lies [m],
        /// in (0, 1e5], default 1.5.
        lookahead: f64,
    },
}

const KEYS: &[&str] = &["mode", "clearance", "lookahead"];

/// The `guidance` section.
pub(super) fn parse_guidance(w: &mut Reader, top: &Map<String, Value>) -> Guidance {
    let Some(d) = top.get("guidance") else { return Guidance::Off };
    let Some(m) = w.object(d, "guidance", KEYS) else { return Guidance::Off };
    let p = "guidance";
    match w.string_or(m, p, "mode", "off").as_str() {
        "off" => {
            for k in &KEYS[1..] {
                if m.contains_key(*k) {
                    w.err(format!("guidance.{k}"), "applies to mode `visibility` only");
                }
            }
            Guidance::Off
        }
        "visibility" => Guidance::Visibility {
            clearance: w.limited_or(m, p, "clearance", 0.2, &CLEARANCE),
            lookahead: w.limited_or(m, p, "lookahead", 1.5, &LOOKAHEAD),
        },
        other => {
            w.err("guidance.mode", format!("unknown mode `{other}`; expected off or visibility"));
            Guidance::Off
        }
    }
}

/// The `guidance` section as JSON.
pub(super) fn guidance_to_json(g: &Guidance) -> Value {
    match g {
        Guidance::Off => json!({"mode": "off"}),
        Guidance::Visibility { clearance, lookahead } => {
            json!({"mode": "visibility", "clearance": clearance, "lookahead": lookahead})
        }
    }
}
