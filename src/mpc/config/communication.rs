//! The `communication` section: faults applied to the plans the agents exchange.
//!
//! ```json
//! "communication": {"delay_steps": 0, "drop_probability": 0.0, "seed": 0}
//! ```

use serde_json::{json, Map, Value};

use crate::config::reader::Reader;

/// Upper bound of `communication.delay_steps`: 1000 sampling steps (100 s at h = 0.1 s)
/// is ten times the longest horizon (N <= 100), so such a plan predicts nothing about
/// the present; the plans in transit are kept per agent.
pub const MAX_DELAY_STEPS: u64 = 1000;

/// Communication faults applied to published plans.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Communication {
    /// `communication.delay_steps`: plans arrive this many sampling steps late; in
    /// 0..=[`MAX_DELAY_STEPS`], default 0.
    pub delay_steps: usize,
    /// `communication.drop_probability`: each (sender, receiver, step) message is lost
    /// with this probability; in [0, 1], default 0.
    pub drop_probability: f64,
    /// `communication.seed`: seed of the drop draws (crate::rng::Rng); any u64, default 0.
    pub seed: u64,
}

/// The `communication` section.
pub(super) fn parse_communication(w: &mut Reader, top: &Map<String, Value>) -> Communication {
    let mut communication = Communication::default();
    if let Some(c) = top.get("communication") {
        if let Some(m) = w.object(c, "communication", &["delay_steps", "drop_probability", "seed"]) {
            communication.delay_steps = w.count_or(m, "communication", "delay_steps", 0, 0..=MAX_DELAY_STEPS) as usize;
            communication.drop_probability = w.f64_or(m, "communication", "drop_probability", 0.0);
            if !(0.0..=1.0).contains(&communication.drop_probability) {
                w.err(
                    "communication.drop_probability",
                    format!("must be in [0, 1], got {}", communication.drop_probability),
                );
            }
            communication.seed = w.uint_or(m, "communication", "seed", 0);
        }
    }
    communication
}

/// The `communication` section as JSON.
pub(super) fn communication_to_json(c: &Communication) -> Value {
    json!({"delay_steps": c.delay_steps, "drop_probability": c.drop_probability, "seed": c.seed})
}
