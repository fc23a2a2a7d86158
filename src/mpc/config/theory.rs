//! The `theory` section: the constants of Theorem 2 and how the certificate estimates the
//! ones not given.
//!
//! ```json
//! "theory": {"lipschitz_g": 8.5883, "lipschitz_v": "estimate", "disturbance_bound": 0.1,
//!            "samples": 2000, "speed_max": 5, "rate_max": 5}
//! ```

use serde_json::{json, Map, Value};

use crate::config::limits::{Limit, DISTURBANCE};
use crate::config::reader::{join, Reader};

/// `theory.lipschitz_g` [1/s]: ρ(s) grows as e^{L_g s}, so beyond 1e4 1/s the tube
/// overflows within 0.07 s (L_g · T_p is also checked against [`MAX_GROWTH_EXPONENT`]).
pub const LIPSCHITZ_G: Limit = Limit { lo: 0.0, lo_open: true, hi: 1e4, unit: "1/s" };
/// `theory.lipschitz_v` (units of V per unit of e).
pub const LIPSCHITZ_V: Limit = Limit { lo: 0.0, lo_open: true, hi: 1e9, unit: "" };
/// `theory.speed_max` [m/s].
pub const SPEED_MAX: Limit = Limit { lo: 0.0, lo_open: true, hi: 1e5, unit: "m/s" };
/// `theory.rate_max` [rad/s] (about 10⁵ rpm).
pub const RATE_MAX: Limit = Limit { lo: 0.0, lo_open: true, hi: 1e4, unit: "rad/s" };
/// Largest L_g · T_p: e^700 ≈ 1e304 is the last power of e below f64's range, so the tube
/// ρ(T_p) = (w̄/L_g)(e^{L_g T_p} − 1) is finite up to it (checked when bound to a scenario,
/// and on an estimated L_g by the certificate).
pub const MAX_GROWTH_EXPONENT: f64 = 700.0;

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
    /// `theory.lipschitz_g`: L_g of eq. (lipsitch_g_i) [1/s], in (0, 1e4] with
    /// L_g · T_p <= 700, or `"estimate"` (default): the sampled maximum of ‖∂f/∂z‖₂.
    pub lipschitz_g: Constant,
    /// `theory.lipschitz_v`: L_V of Lemma V_Lipschitz_e_0, in (0, 1e9], or `"estimate"` (default):
    /// 2 λ_max(P) sqrt(ε_Ψ / λ_min(P)).
    pub lipschitz_v: Constant,
    /// `theory.disturbance_bound`: w̄ in [0, 1e6] (in the units of the model's disturbance);
    /// `None` (null, the default) uses the scenario disturbance's bound sup_t ‖w(t)‖.
    pub disturbance_bound: Option<f64>,
    /// `theory.samples`: sampled states and inputs of the L_g estimate; in
    /// 1..=[`MAX_THEORY_SAMPLES`], default 2000.
    pub samples: usize,
    /// `theory.speed_max`: box of the sampled velocities of the L_g estimate (rigid body)
    /// [m/s], in (0, 1e5], default 5.
    pub speed_max: f64,
    /// `theory.rate_max`: box of the sampled body rates of the L_g estimate (rigid body)
    /// [rad/s], in (0, 1e4], default 5.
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

fn parse_constant(w: &mut Reader, m: &Map<String, Value>, path: &str, key: &str, limit: &Limit) -> Constant {
    match m.get(key) {
        None => Constant::Estimate,
        Some(Value::String(s)) if s == "estimate" => Constant::Estimate,
        Some(v) => match w.number(v, &join(path, key)) {
            Some(x) if limit.contains(x) => Constant::User(x),
            Some(x) => {
                w.err(join(path, key), format!("must be in {limit} or \"estimate\", got {x}"));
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
            theory.lipschitz_g = parse_constant(w, m, "theory", "lipschitz_g", &LIPSCHITZ_G);
            theory.lipschitz_v = parse_constant(w, m, "theory", "lipschitz_v", &LIPSCHITZ_V);
            theory.disturbance_bound = match m.get("disturbance_bound") {
                None | Some(Value::Null) => None,
                Some(v) => match w.number(v, "theory.disturbance_bound") {
                    Some(x) if DISTURBANCE.contains(x) => Some(x),
                    Some(x) => {
                        w.err("theory.disturbance_bound", DISTURBANCE.violation(x).unwrap_or_default());
                        None
                    }
                    None => None,
                },
            };
            theory.samples = w.count_or(m, "theory", "samples", d.samples as u64, 1..=MAX_THEORY_SAMPLES) as usize;
            theory.speed_max = w.limited_or(m, "theory", "speed_max", d.speed_max, &SPEED_MAX);
            theory.rate_max = w.limited_or(m, "theory", "rate_max", d.rate_max, &RATE_MAX);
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
