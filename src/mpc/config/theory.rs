//! The `theory` section: the constants of Theorem 2 and how the certificate estimates the
//! ones not given.
//!
//! ```json
//! "theory": {"lipschitz_g": 8.5883, "lipschitz_v": "estimate", "disturbance_bound": 0.1,
//!            "samples": 2000, "speed_max": 5, "rate_max": 5}
//! ```

use serde_json::{json, Map, Value};

use crate::config::reader::{join, Reader};

/// Upper bound of `theory.samples`: each sample is an SVD of the n×n Jacobian, so a
/// million of them already take seconds per agent at design time, and the sampled
/// maximum has long stopped growing by then.
pub const MAX_THEORY_SAMPLES: u64 = 1_000_000;

/// A user value or an estimate computed by the certificate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Constant {
    User(f64),
    Estimate,
}

/// Theory constants (Theorem 2) and how the certificate estimates missing ones.
#[derive(Clone, Debug, PartialEq)]
pub struct Theory {
    /// `theory.lipschitz_g`: L_g of eq. (lipsitch_g_i) [1/s], > 0, or `"estimate"`
    /// (default): the sampled maximum of ‖∂f/∂z‖₂.
    pub lipschitz_g: Constant,
    /// `theory.lipschitz_v`: L_V of Lemma V_Lipschitz_e_0, > 0, or `"estimate"` (default):
    /// 2 λ_max(P) sqrt(ε_Ψ / λ_min(P)).
    pub lipschitz_v: Constant,
    /// `theory.disturbance_bound`: w̄ >= 0 (in the units of the model's disturbance);
    /// `None` (null, the default) uses the scenario disturbance's bound sup_t ‖w(t)‖.
    pub disturbance_bound: Option<f64>,
    /// `theory.samples`: sampled states and inputs of the L_g estimate; in
    /// 1..=[`MAX_THEORY_SAMPLES`], default 2000.
    pub samples: usize,
    /// `theory.speed_max`: box of the sampled velocities of the L_g estimate (rigid body)
    /// [m/s], > 0, default 5.
    pub speed_max: f64,
    /// `theory.rate_max`: box of the sampled body rates of the L_g estimate (rigid body)
    /// [rad/s], > 0, default 5.
    pub rate_max: f64,
}

impl Default for Theory {
    fn default() -> Self {
        Theory {
            lipschitz_g: Constant::Estimate,
            lipschitz_v: Constant::Estimate,
            disturbance_bound: None,
            samples: 2000,
            speed_max: 5.0,
            rate_max: 5.0,
        }
    }
}

fn parse_constant(w: &mut Reader, m: &Map<String, Value>, path: &str, key: &str) -> Constant {
    match m.get(key) {
        None => Constant::Estimate,
        Some(Value::String(s)) if s == "estimate" => Constant::Estimate,
        Some(v) => match w.number(v, &join(path, key)) {
            Some(x) if x > 0.0 => Constant::User(x),
            Some(x) => {
                w.err(join(path, key), format!("must be > 0 or \"estimate\", got {x}"));
                Constant::Estimate
            }
            None => Constant::Estimate,
        },
    }
}

/// The `theory` section.
pub(super) fn parse_theory(w: &mut Reader, top: &Map<String, Value>) -> Theory {
    let mut theory = Theory::default();
    if let Some(t) = top.get("theory") {
        let keys = ["lipschitz_g", "lipschitz_v", "disturbance_bound", "samples", "speed_max", "rate_max"];
        if let Some(m) = w.object(t, "theory", &keys) {
            let d = Theory::default();
            theory.lipschitz_g = parse_constant(w, m, "theory", "lipschitz_g");
            theory.lipschitz_v = parse_constant(w, m, "theory", "lipschitz_v");
            theory.disturbance_bound = match m.get("disturbance_bound") {
                None | Some(Value::Null) => None,
                Some(v) => match w.number(v, "theory.disturbance_bound") {
                    Some(x) if x >= 0.0 => Some(x),
                    Some(x) => {
                        w.err("theory.disturbance_bound", format!("must be >= 0, got {x}"));
                        None
                    }
                    None => None,
                },
            };
            theory.samples = w.count_or(m, "theory", "samples", d.samples as u64, 1..=MAX_THEORY_SAMPLES) as usize;
            theory.speed_max = w.positive_or(m, "theory", "speed_max", d.speed_max);
            theory.rate_max = w.positive_or(m, "theory", "rate_max", d.rate_max);
        }
    }
    theory
}

/// The `theory` section as JSON.
pub(super) fn theory_to_json(t: &Theory) -> Value {
    let constant = |c: Constant| match c {
        Constant::User(x) => json!(x),
        Constant::Estimate => json!("estimate"),
    };
    json!({"lipschitz_g": constant(t.lipschitz_g), "lipschitz_v": constant(t.lipschitz_v),
        "disturbance_bound": t.disturbance_bound, "samples": t.samples,
        "speed_max": t.speed_max, "rate_max": t.rate_max})
}
