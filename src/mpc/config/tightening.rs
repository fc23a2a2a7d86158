//! The `tightening` section: the constraint tightening E ⊖ X_s of eq.
//! (b_restricted_constraint_set), by the tube radius ρ(s) at time s into the horizon.
//!
//! ```json
//! "tightening": "paper"   // or "incremental", "none", or {"schedule": [rho_1, .., rho_N]}
//! ```

use serde_json::{json, Map, Value};

use crate::config::reader::Reader;
use crate::config::ConfigIssue;

/// The constraint tightening E ⊖ X_s of eq. (b_restricted_constraint_set)
/// (`tightening`, default `"paper"`).
#[derive(Clone, Debug, PartialEq)]
pub enum Tightening {
    /// ρ(s) = (w̄ / L_g)(e^{L_g s} − 1) (Lemma diff_state_from_same_conditions).
    Paper,
    /// ρ(s) from the model's own bound on the deviation of the constrained outputs
    /// ([`crate::dynamics::Dynamics::deviation_bound`]; unicycle: w̄s + ūw̄s²/2) instead
    /// of the global Lipschitz bound: a model without one is refused when the controller
    /// is bound to a scenario.
    Incremental,
    /// No tightening (nominal MPC).
    None,
    /// ρ [m] at the stage times h, 2h, …, T_p (one radius per stage, each in [0, 1e5]; the
    /// length is checked against N when the controller is bound to a scenario); linear
    /// in between, ρ(0) = 0.
    Schedule(Vec<f64>),
}

/// The `tightening` section (the schedule's length is checked by [`schedule_issue`]).
pub(super) fn parse_tightening(w: &mut Reader, top: &Map<String, Value>) -> Tightening {
    match top.get("tightening") {
        None => Tightening::Paper,
        Some(Value::String(s)) if s == "paper" => Tightening::Paper,
        Some(Value::String(s)) if s == "none" => Tightening::None,
        Some(Value::String(s)) if s == "incremental" => Tightening::Incremental,
        Some(Value::String(s)) => {
            w.err(
                "tightening",
                format!(
                    "unknown value `{s}`; expected \"paper\", \"incremental\", \"none\" or {{\"schedule\": [...]}}"
                ),
            );
            Tightening::Paper
        }
        Some(x) => match w.object(x, "tightening", &["schedule"]) {
            Some(m) => match m.get("schedule") {
                None => {
                    w.err("tightening.schedule", "is required");
                    Tightening::Paper
                }
                Some(s) => match w.vector(s, "tightening.schedule", &[]) {
                    Some(s) => {
                        let limit = crate::config::limits::NOISE; // [0, MAX_LENGTH] m
                        if let Some((k, x)) = s.iter().enumerate().find(|(_, x)| !limit.contains(**x)) {
                            let message = limit.violation(*x).unwrap_or_default();
                            w.err(format!("tightening.schedule[{k}]"), message);
                        }
                        Tightening::Schedule(s)
                    }
                    None => Tightening::Paper,
                },
            },
            None => Tightening::Paper,
        },
    }
}

/// `incremental` needs the scenario's model to bound its own deviation.
pub(super) fn model_issue(t: &Tightening, model: &dyn crate::dynamics::Dynamics) -> Option<ConfigIssue> {
    match t {
        Tightening::Incremental if model.deviation_bound(1.0, 1.0).is_none() => Some(ConfigIssue {
            path: "tightening".into(),
            message: format!(
                "`incremental` needs a model with a deviation bound (the unicycle has one); the scenario's `{}` model has none: use \"paper\" or a schedule",
                model.name()
            ),
        }),
        _ => None,
    }
}

/// A schedule must give one radius per stage of a horizon of `horizon_steps` stages.
pub(super) fn schedule_issue(t: &Tightening, horizon_steps: usize) -> Option<ConfigIssue> {
    match t {
        Tightening::Schedule(s) if s.len() != horizon_steps => Some(ConfigIssue {
            path: "tightening.schedule".into(),
            message: format!("must have one radius per stage ({horizon_steps}), got {}", s.len()),
        }),
        _ => None,
    }
}

/// The option's name (`paper`, `incremental`, `none`, `schedule`).
pub fn tightening_name(t: &Tightening) -> &'static str {
    match t {
        Tightening::Paper => "paper",
        Tightening::Incremental => "incremental",
        Tightening::None => "none",
        Tightening::Schedule(_) => "schedule",
    }
}

/// The `tightening` section as JSON.
pub(super) fn tightening_to_json(t: &Tightening) -> Value {
    match t {
        Tightening::Paper => json!("paper"),
        Tightening::None => json!("none"),
        Tightening::Incremental => json!("incremental"),
        Tightening::Schedule(s) => json!({"schedule": s}),
    }
}
