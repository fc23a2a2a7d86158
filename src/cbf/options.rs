//! The CBF filter's options: gains, class-K parameters, margins, slack weights and QP
//! settings, read from JSON with range checks; every problem is reported with its field
//! path (`slack_weights.connectivity: must be > 0, got -1`).

use serde_json::{json, Value};

use crate::config::reader::{join, Obj, Reader};
use crate::config::ConfigError;
use crate::safety::Kind;

/// Slack weight of each barrier kind in the QP: the larger, the later a barrier gives way
/// when the soft rows conflict. Connectivity has the lowest priority by default.
#[derive(Clone, Debug, PartialEq)]
pub struct SlackWeights {
    pub collision: f64,
    pub obstacle: f64,
    pub boundary: f64,
    pub connectivity: f64,
}

impl SlackWeights {
    /// The weight of a barrier of `kind`'s slack (the pitch singularity has no barrier and
    /// shares the connectivity weight).
    pub fn of(&self, kind: Kind) -> f64 {
        match kind {
            Kind::Collision => self.collision,
            Kind::Obstacle => self.obstacle,
            Kind::Boundary => self.boundary,
            _ => self.connectivity,
        }
    }
}

/// Settings of [`super::CbfFilter`]; `CbfOptions::default()` is what `{}` gives.
#[derive(Clone, Debug, PartialEq)]
pub struct CbfOptions {
    /// Class-K gain α(h) = gain · h of the first-order CBF (unicycle look-ahead point) [1/s];
    /// in (0, 1000], default 2.
    pub gain: f64,
    /// Poles (k1, k2) of the exponential CBF of the rigid body, ḧ + (k1 + k2) ḣ + k1 k2 h ≥ 0
    /// [1/s]; each in (0, 1000], default [2, 4].
    pub rigid_gains: [f64; 2],
    /// Look-ahead distance ℓ of the unicycle's controlled point q = p + ℓ (cos θ, sin θ) [m];
    /// in (0, 1], default 0.05.
    pub lookahead: f64,
    /// Extra clearance the soft (continuous-time) barriers keep [m]; in [0, 1], default 0.02.
    pub margin: f64,
    /// Clearance the exact one-step rows keep beyond the hard limits, covering the QP
    /// solver's tolerance [m]; in [0, 0.1], default 1e-6.
    pub hard_margin: f64,
    /// Unicycles: extra clearance [m] to the obstacles and the workspace boundary at the
    /// end of the control period, wherever some input allows it: the filter looks for an
    /// input with the reserve first, then without it. At w̄h, an agent that ends a
    /// period with its reserve can stand still next to a static limit over the next one
    /// under the worst disturbance. In [0, 0.1], default 0 (no reserve tier). The rigid
    /// body's filter does not use it.
    pub reserve: f64,
    /// Tighten the one-step rows by the reach of the scenario's disturbance bound w̄ (the
    /// guarantee then holds for the disturbed plant too); default true.
    pub robust_disturbance: bool,
    /// Relative uncertainty κ of the rigid bodies' masses: the one-step rows allow the
    /// true acceleration to differ from f/m by up to κ ‖f‖/m; in [0, 0.5], default 0.
    pub mass_uncertainty: f64,
    pub slack_weights: SlackWeights,
    /// Clarabel's gap and feasibility tolerance; in [1e-12, 1e-4], default 1e-9.
    pub qp_tolerance: f64,
    /// Clarabel's iteration limit; in 1..=1000, default 100.
    pub qp_max_iterations: u32,
    /// Use the soft (continuous-time) barriers; default true. Off, the filter keeps a
    /// nominal input that satisfies every exact one-step row unchanged and only moves one
    /// that does not (the shield of a planner that already keeps clear of the limits).
    pub soft_barriers: bool,
}

impl Default for CbfOptions {
    fn default() -> Self {
        CbfOptions {
            gain: 2.0,
            rigid_gains: [2.0, 4.0],
            lookahead: 0.05,
            margin: 0.02,
            hard_margin: 1e-6,
            reserve: 0.0,
            robust_disturbance: true,
            mass_uncertainty: 0.0,
            slack_weights: SlackWeights { collision: 1e4, obstacle: 1e4, boundary: 1e4, connectivity: 1e2 },
            qp_tolerance: 1e-9,
            qp_max_iterations: 100,
            soft_barriers: true,
        }
    }
}

const KEYS: &[&str] = &[
    "gain",
    "rigid_gains",
    "lookahead",
    "margin",
    "hard_margin",
    "reserve",
    "robust_disturbance",
    "mass_uncertainty",
    "slack_weights",
    "qp_tolerance",
    "qp_max_iterations",
    "soft_barriers",
];
const WEIGHT_KEYS: &[&str] = &["collision", "obstacle", "boundary", "connectivity"];

/// A number in `[lo, hi]` (`lo_open`: in `(lo, hi]`), reported with the range otherwise.
fn ranged(r: &mut Reader, m: &Obj, path: &str, key: &str, default: f64, (lo, hi): (f64, f64), lo_open: bool) -> f64 {
    let x = r.f64_or(m, path, key, default);
    let ok = if lo_open { x > lo } else { x >= lo } && x <= hi;
    if !ok {
        let open = if lo_open { "(" } else { "[" };
        r.err(join(path, key), format!("must be in {open}{lo}, {hi}], got {x}"));
        return default;
    }
    x
}

impl CbfOptions {
    /// Parse options from JSON text (`""` or `{}`: the defaults).
    pub fn from_json_str(text: &str) -> Result<CbfOptions, ConfigError> {
        if text.trim().is_empty() {
            return Ok(CbfOptions::default());
        }
        let v: Value = serde_json::from_str(text).map_err(|e| ConfigError::Syntax {
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        })?;
        CbfOptions::from_value(&v)
    }

    pub fn from_value(v: &Value) -> Result<CbfOptions, ConfigError> {
        let mut r = Reader::default();
        let d = CbfOptions::default();
        let Some(m) = r.object(v, "", KEYS) else {
            return Err(ConfigError::Invalid(r.issues));
        };
        let gain = ranged(&mut r, m, "", "gain", d.gain, (0.0, 1000.0), true);
        let mut rigid_gains = d.rigid_gains;
        if let Some(g) = m.get("rigid_gains") {
            if let Some(x) = r.vector(g, "rigid_gains", &[2]) {
                for (k, &xk) in x.iter().enumerate() {
                    if xk > 0.0 && xk <= 1000.0 {
                        rigid_gains[k] = xk;
                    } else {
                        r.err(format!("rigid_gains[{k}]"), format!("must be in (0, 1000], got {xk}"));
                    }
                }
            }
        }
        let lookahead = ranged(&mut r, m, "", "lookahead", d.lookahead, (0.0, 1.0), true);
        let margin = ranged(&mut r, m, "", "margin", d.margin, (0.0, 1.0), false);
        let hard_margin = ranged(&mut r, m, "", "hard_margin", d.hard_margin, (0.0, 0.1), false);
        let reserve = ranged(&mut r, m, "", "reserve", d.reserve, (0.0, 0.1), false);
        let robust_disturbance = r.bool_or(m, "", "robust_disturbance", d.robust_disturbance);
        let mass_uncertainty = ranged(&mut r, m, "", "mass_uncertainty", d.mass_uncertainty, (0.0, 0.5), false);
        let mut slack_weights = d.slack_weights.clone();
        if let Some(w) = m.get("slack_weights") {
            if let Some(wm) = r.object(w, "slack_weights", WEIGHT_KEYS) {
                let p = "slack_weights";
                let dw = &d.slack_weights;
                slack_weights.collision = ranged(&mut r, wm, p, "collision", dw.collision, (0.0, 1e8), true);
                slack_weights.obstacle = ranged(&mut r, wm, p, "obstacle", dw.obstacle, (0.0, 1e8), true);
                slack_weights.boundary = ranged(&mut r, wm, p, "boundary", dw.boundary, (0.0, 1e8), true);
                slack_weights.connectivity = ranged(&mut r, wm, p, "connectivity", dw.connectivity, (0.0, 1e8), true);
            }
        }
        let qp_tolerance = ranged(&mut r, m, "", "qp_tolerance", d.qp_tolerance, (1e-12, 1e-4), false);
        let qp_max_iterations = r.count_or(m, "", "qp_max_iterations", d.qp_max_iterations as u64, 1..=1000) as u32;
        let soft_barriers = r.bool_or(m, "", "soft_barriers", d.soft_barriers);
        if !r.issues.is_empty() {
            return Err(ConfigError::Invalid(r.issues));
        }
        Ok(CbfOptions {
            gain,
            rigid_gains,
            lookahead,
            margin,
            hard_margin,
            reserve,
            robust_disturbance,
            mass_uncertainty,
            slack_weights,
            qp_tolerance,
            qp_max_iterations,
            soft_barriers,
        })
    }

    /// The options as JSON, every field written out (round-trips through `from_value`).
    pub fn to_json(&self) -> Value {
        let w = &self.slack_weights;
        json!({
            "gain": self.gain, "rigid_gains": self.rigid_gains, "lookahead": self.lookahead,
            "margin": self.margin, "hard_margin": self.hard_margin, "reserve": self.reserve,
            "robust_disturbance": self.robust_disturbance, "mass_uncertainty": self.mass_uncertainty,
            "slack_weights": {"collision": w.collision, "obstacle": w.obstacle, "boundary": w.boundary,
                "connectivity": w.connectivity},
            "qp_tolerance": self.qp_tolerance, "qp_max_iterations": self.qp_max_iterations,
            "soft_barriers": self.soft_barriers,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ConfigIssue;

    fn paths(text: &str) -> Vec<String> {
        match CbfOptions::from_json_str(text) {
            Err(ConfigError::Invalid(v)) => v.into_iter().map(|i: ConfigIssue| i.path).collect(),
            other => panic!("expected Invalid, got {other:?}"),
        }
    }

    #[test]
    fn empty_options_are_the_defaults_and_round_trip() {
        assert_eq!(CbfOptions::from_json_str("").unwrap(), CbfOptions::default());
        assert_eq!(CbfOptions::from_json_str("{}").unwrap(), CbfOptions::default());
        let d = CbfOptions::default();
        assert_eq!(CbfOptions::from_value(&d.to_json()).unwrap(), d);
    }

    #[test]
    fn out_of_range_options_name_their_field_paths() {
        let p = paths(
            r#"{"gain": 0, "rigid_gains": [1, -2], "lookahead": 2, "hard_margin": -1, "reserve": 0.2,
               "slack_weights": {"connectivity": -1, "colision": 1}, "qp_max_iterations": 0, "gian": 1}"#,
        );
        for want in [
            "gain",
            "rigid_gains[1]",
            "lookahead",
            "hard_margin",
            "reserve",
            "slack_weights.connectivity",
            "slack_weights.colision",
            "qp_max_iterations",
            "gian",
        ] {
            assert!(p.iter().any(|x| x == want), "{want} not in {p:?}");
        }
        assert!(matches!(CbfOptions::from_json_str("{"), Err(ConfigError::Syntax { .. })));
        assert_eq!(paths("[]"), vec![String::new()]);
    }
}
