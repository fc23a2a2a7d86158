//! The `formation` section: the moving goal an agent steers for while its formation
//! travels from the start configuration to the goal configuration.
//!
//! ```json
//! "formation": {"mode": "off"}                                  // the default
//! "formation": {"mode": "rigid_motion", "speed": 1.0, "lead": 1.0, "path": "straight"}
//! "formation": {"mode": "rigid_motion", "path": "map", "clearance": 0.2}
//! "formation": {"mode": "rigid_motion", "deflect": "off"}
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
//!
//! `path`: `straight` (default) moves the centroid along the straight line from the
//! start centroid to the goal centroid; `map` along the shortest path around the
//! scenario's obstacles, each grown by the formation's radius (the largest distance of an
//! agent's surface from the start centroid) plus `clearance`, inside the workspace less
//! that radius (the straight line where no such path exists). `map` reads the scenario's
//! obstacle list, which the agents otherwise only know from their own sensing.
//!
//! `deflect` (default 0.2 m; `"off"` or null: off): a reference point that lies inside
//! an obstacle the agent has reconstructed from its own scans, grown by the agent's
//! radius plus this clearance, is moved sideways to the reference's motion onto the
//! grown surface, on the side of the obstacle it lies on (planar models: past every grown
//! obstacle overlapping that one on its sideways line, to the nearer free end): the
//! formation parts around obstacles it meets instead of pressing its agents onto them.

use serde_json::{json, Map, Value};

use crate::config::limits::Limit;
use crate::config::reader::Reader;

/// `formation.speed` [m/s].
pub const SPEED: Limit = Limit { lo: 0.0, lo_open: true, hi: 1e5, unit: "m/s" };
/// `formation.lead` [s].
pub const LEAD: Limit = Limit { lo: 0.0, lo_open: false, hi: 1e5, unit: "s" };
/// `formation.clearance` [m].
pub const CLEARANCE: Limit = Limit { lo: 0.0, lo_open: false, hi: 1e3, unit: "m" };
/// `formation.deflect` [m].
pub const DEFLECT: Limit = Limit { lo: 0.0, lo_open: false, hi: 1e3, unit: "m" };
/// Default `formation.deflect` [m].
pub const DEFAULT_DEFLECT: f64 = 0.2;

/// `formation.path`: how the formation's centroid travels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FormationPath {
    /// The straight line from the start centroid to the goal centroid.
    Straight,
    /// The shortest path around the scenario's obstacles grown by the formation's
    /// radius plus `clearance` [m] (in [0, 1e3], default 0.2).
    Map { clearance: f64 },
}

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
        /// `formation.path` (default `straight`) and, for `map`, `formation.clearance`.
        path: FormationPath,
        /// `formation.deflect`: the clearance [m] in [0, 1e3] by which reference points
        /// are moved off the reconstructed obstacles (default 0.2), `None`: off.
        deflect: Option<f64>,
    },
}

const KEYS: &[&str] = &["mode", "speed", "lead", "path", "clearance", "deflect"];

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
        "rigid_motion" => {
            let speed = w.limited_or(m, p, "speed", 1.0, &SPEED);
            let lead = w.limited_or(m, p, "lead", 1.0, &LEAD);
            let path = match w.string_or(m, p, "path", "straight").as_str() {
                "straight" => {
                    if m.contains_key("clearance") {
                        w.err("formation.clearance", "applies to path `map` only");
                    }
                    FormationPath::Straight
                }
                "map" => FormationPath::Map { clearance: w.limited_or(m, p, "clearance", 0.2, &CLEARANCE) },
                other => {
                    w.err("formation.path", format!("unknown path `{other}`; expected straight or map"));
                    FormationPath::Straight
                }
            };
            let deflect = match m.get("deflect") {
                None => Some(DEFAULT_DEFLECT),
                Some(Value::Null) => None,
                Some(Value::String(x)) if x == "off" => None,
                Some(Value::String(x)) => {
                    w.err(
                        "formation.deflect",
                        format!("unknown value `{x}`; expected a clearance in metres or \"off\""),
                    );
                    None
                }
                Some(_) => Some(w.limited_or(m, p, "deflect", DEFAULT_DEFLECT, &DEFLECT)),
            };
            Formation::RigidMotion { speed, lead, path, deflect }
        }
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
        Formation::RigidMotion { speed, lead, path, deflect } => {
            let mut v = json!({"mode": "rigid_motion", "speed": speed, "lead": lead, "path": "straight"});
            if let FormationPath::Map { clearance } = path {
                v["path"] = json!("map");
                v["clearance"] = json!(clearance);
            }
            v["deflect"] = match deflect {
                Some(x) => json!(x),
                None => json!("off"),
            };
            v
        }
    }
}
