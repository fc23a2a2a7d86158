//! The `deadlock` section: what an agent does when it stalls away from its goal.
//!
//! ```json
//! "deadlock": {"resolution": "off"}                     // the default
//! "deadlock": {"resolution": "rotate_goal", "window": 2.0, "displacement": 0.1,
//!              "angle": 2.0, "distance": 2.0, "hold": 3.0, "yield": false}
//! ```
//!
//! `rotate_goal` (`mpc::deadlock`): an agent off its goal position that moved less than
//! `displacement` · r_i over the last `window` seconds steers for `hold` seconds to an
//! intermediate goal: its own position plus the direction to its goal rotated by
//! `angle` counter-clockwise about the z axis, `distance` metres out (at most the
//! distance to the goal); the goal's heading (planar models, which move along it) points
//! along the detour, its other components are kept. Each agent decides from
//! its own state only. Every agent turning the same way breaks the symmetric standoffs
//! of a pair or a formation in front of an obstacle (a right-of-way rule).
//!
//! With `yield` on, an agent parked on its goal also gives way: when an agent it senses
//! within r_i + r_j + r_i of it (surface gap at most r_i) is stalled by the rule above,
//! it steps r_i + r_j sideways for `hold` seconds (the direction from the stalled agent
//! to it, turned 90° counter-clockwise about z) and then returns to its goal. The stall
//! is the one fact an agent learns of another beyond its sensing: a flag sent with its
//! plan.

use serde_json::{json, Map, Value};

use crate::config::limits::Limit;
use crate::config::reader::Reader;

/// `deadlock.window` [s].
pub const WINDOW: Limit = Limit { lo: 0.0, lo_open: true, hi: 1e4, unit: "s" };
/// `deadlock.displacement` (a fraction of r_i).
pub const DISPLACEMENT: Limit = Limit { lo: 0.0, lo_open: true, hi: 100.0, unit: "" };
/// `deadlock.angle` [rad]: a half turn at most.
pub const ANGLE: Limit = Limit { lo: 0.0, lo_open: true, hi: std::f64::consts::PI, unit: "rad" };
/// `deadlock.distance` [m].
pub const DISTANCE: Limit = Limit { lo: 0.0, lo_open: true, hi: 1e5, unit: "m" };
/// `deadlock.hold` [s].
pub const HOLD: Limit = Limit { lo: 0.0, lo_open: true, hi: 1e4, unit: "s" };

/// The deadlock resolution (`deadlock`, default off).
#[derive(Clone, Debug, PartialEq, Default)]
pub enum DeadlockResolution {
    /// Agents keep their goals (the paper's controller).
    #[default]
    Off,
    /// The rotated intermediate goal of the module doc.
    RotateGoal {
        /// `deadlock.window`: T [s], in (0, 1e4], default 2.
        window: f64,
        /// `deadlock.displacement`: the stall threshold as a fraction of r_i, in (0, 100],
        /// default 0.1.
        displacement: f64,
        /// `deadlock.angle`: the rotation of the goal direction [rad], in (0, π], default
        /// 2.0 (about 115°: past the tangent of an obstacle the agent is pressed against).
        angle: f64,
        /// `deadlock.distance`: how far out the intermediate goal lies [m], in (0, 1e5],
        /// default 2.
        distance: f64,
        /// `deadlock.hold`: how long the agent keeps the intermediate goal [s], in
        /// (0, 1e4], default 3.
        hold: f64,
        /// `deadlock.yield`: agents parked on their goals step aside for a stalled
        /// agent next to them; default false.
        yield_parked: bool,
    },
}

const KEYS: &[&str] = &["resolution", "window", "displacement", "angle", "distance", "hold", "yield"];

/// The `deadlock` section.
pub(super) fn parse_deadlock(w: &mut Reader, top: &Map<String, Value>) -> DeadlockResolution {
    let Some(d) = top.get("deadlock") else { return DeadlockResolution::Off };
    let Some(m) = w.object(d, "deadlock", KEYS) else { return DeadlockResolution::Off };
    let p = "deadlock";
    match w.string_or(m, p, "resolution", "off").as_str() {
        "off" => {
            for k in &KEYS[1..] {
                if m.contains_key(*k) {
                    w.err(format!("deadlock.{k}"), "applies to resolution `rotate_goal` only");
                }
            }
            DeadlockResolution::Off
        }
        "rotate_goal" => DeadlockResolution::RotateGoal {
            window: w.limited_or(m, p, "window", 2.0, &WINDOW),
            displacement: w.limited_or(m, p, "displacement", 0.1, &DISPLACEMENT),
            angle: w.limited_or(m, p, "angle", 2.0, &ANGLE),
            distance: w.limited_or(m, p, "distance", 2.0, &DISTANCE),
            hold: w.limited_or(m, p, "hold", 3.0, &HOLD),
            yield_parked: w.bool_or(m, p, "yield", false),
        },
        other => {
            w.err("deadlock.resolution", format!("unknown resolution `{other}`; expected off or rotate_goal"));
            DeadlockResolution::Off
        }
    }
}

/// The `deadlock` section as JSON.
pub(super) fn deadlock_to_json(d: &DeadlockResolution) -> Value {
    match d {
        DeadlockResolution::Off => json!({"resolution": "off"}),
        DeadlockResolution::RotateGoal { window, displacement, angle, distance, hold, yield_parked } => json!({
            "resolution": "rotate_goal", "window": window, "displacement": displacement,
            "angle": angle, "distance": distance, "hold": hold, "yield": yield_parked
        }),
    }
}
