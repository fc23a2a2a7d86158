//! The `formation` section: the moving goal an agent steers for while its formation
//! travels from the start configuration to the goal configuration.
//!
//! ```json
//! "formation": {"mode": "off"}                                  // the default
//! "formation": {"mode": "rigid_motion", "speed": 1.0, "lead": 1.0}
//! ```
//!
//! `rigid_motion` (`mpc::formation`): when the controller is bound to a scenario, the
//! rigid motion (a translation and a rotation about z) that best maps the agents' start
//! positions onto their goal positions is fitted (least squares). Every agent then steers
//! for its own point of the start configuration carried along that motion, the
//! translation and the rotation advancing together at `speed` along the longest agent's
//! path, `lead` seconds ahead of the current time; the part of a goal the motion does not
//! explain is added in proportion. From the time the motion ends the agent steers for
//! its own goal. The FHOCP and its constraints are unchanged: only the goal of the cost
//! moves, so that neighbours keep their relative places on the way (no pair has to pass
//! through another where the straight lines to the goals cross) and arrive together.

use serde_json::{json, Map, Value};

use crate::config::limits::Limit;
use crate::config::reader::Reader;

/// `formation.speed` [m/s].
pub const SPEED: Limit = Limit { lo: 0.0, lo_open: true, hi: 1e5, unit: "m/s" };
/// `formation.lead` [s].
pub const LEAD: Limit = Limit { lo: 0.0, lo_open: false, hi: 1e5, unit: "s" };

/// The formation reference (`formation`, default off).
#[derive(Clone, Debug, PartialEq, Default)]
pub enum Formation {
    /// Agents steer for their own goals from the start (the paper's controller).
    #[default]
    Off,
    /// The start configuration carried along the fitted rigid motion (the module doc).
    RigidMotion {
        /// `formation.speed`: the speed of the longest agent's reference path [m/s], in
        /// (0, 1e5], default 1.
        speed: f64,
        /// `formation.lead`: how far ahead of the current time the steered-for point of
        /// the reference lies [s], in [0, 1e5], default 1.
        lead: f64,
    },
}

const KEYS: &[&str] = &["mode", "speed", "lead"];

/// The `formation` section.
pub(super) fn parse_formation(w: &mut Reader, top: &Map<String, Value>) -> Formation {
    let Some(d) = top.get("formation") else { return Formation::Off };
    let Some(m) = w.object(d, "formation", KEYS) else { return Formation::Off };
    let p = "formation";
    match w.string_or(m, p, "mode", "off").as_str() {
        "off" => {
            for k in &KEYS[1..] {
                if m.contains_key(*k) {
                    w.err(format!("formation.{k}"), "applies to mode `rigid_motion` only");
                }
            }
            Formation::Off
        }
        "rigid_motion" => Formation::RigidMotion {
            speed: w.limited_or(m, p, "speed", 1.0, &SPEED),
            lead: w.limited_or(m, p, "lead", 1.0, &LEAD),
        },
        other => {
            w.err("formation.mode", format!("unknown mode `{other}`; expected off or rigid_motion"));
            Formation::Off
        }
    }
}

/// The `formation` section as JSON.
pub(super) fn formation_to_json(f: &Formation) -> Value {
    match f {
        Formation::Off => json!({"mode": "off"}),
        Formation::RigidMotion { speed, lead } => json!({"mode": "rigid_motion", "speed": speed, "lead": lead}),
    }
}
