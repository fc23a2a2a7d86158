//! The `terminal` section: how the terminal set Ω = {eᵀPe ≤ ε_Ω} (eq. mpc_terminal_set)
//! enters the FHOCP, and the level sets ε_Ω ⊂ ε_Ψ of Assumption psi_psi.
//!
//! ```json
//! "terminal": {"constraint": "soft", "eps_omega": 0.0035, "eps_psi": 0.0582}
//! ```

use serde_json::{json, Map, Value};

use crate::config::limits::Limit;
use crate::config::reader::{join, Reader};

/// `terminal.eps_omega` and `terminal.eps_psi` (levels of V(e) = eᵀPe).
pub const LEVEL: Limit = Limit { lo: 0.0, lo_open: true, hi: 1e6, unit: "" };

/// How the terminal set Ω = {eᵀPe ≤ ε_Ω} (eq. mpc_terminal_set) enters the FHOCP
/// (`terminal.constraint`, default `soft`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum TerminalConstraint {
    /// A hard second-order cone; when the QP is infeasible the solve is retried soft
    /// and the report says so.
    Hard,
    /// The same cone with a slack under an exact (L1) penalty.
    Soft,
    /// No terminal constraint (terminal cost only).
    Off,
}

/// The parsed `terminal` section.
pub(super) struct Terminal {
    /// `terminal.constraint`: `hard`, `soft` or `off`; default `soft`.
    pub constraint: TerminalConstraint,
    /// `terminal.eps_omega`: ε_Ω in (0, 1e6], < ε_Ψ (Ω ⊂ Ψ). Required with a user-given P unless
    /// the constraint is `off`; `None` (null, the default) with P = "lqr": the
    /// certificate chooses the largest value meeting Theorem condition 3.
    pub eps_omega: Option<f64>,
    /// `terminal.eps_psi`: ε_Ψ in (0, 1e6]; `None` (null, the default): computed by the
    /// certificate from the terminal feedback (P = "lqr" only).
    pub eps_psi: Option<f64>,
}

/// The `terminal` section; `user_p`: P is a user-given matrix (then ε_Ω is required).
pub(super) fn parse_terminal(w: &mut Reader, top: &Map<String, Value>, user_p: bool) -> Terminal {
    let mut terminal_constraint = TerminalConstraint::Soft;
    let (mut eps_omega, mut eps_psi) = (None, None);
    if let Some(t) = top.get("terminal") {
        if let Some(m) = w.object(t, "terminal", &["constraint", "eps_omega", "eps_psi"]) {
            terminal_constraint = match w.string_or(m, "terminal", "constraint", "soft").as_str() {
                "hard" => TerminalConstraint::Hard,
                "soft" => TerminalConstraint::Soft,
                "off" => TerminalConstraint::Off,
                other => {
                    w.err("terminal.constraint", format!("unknown value `{other}`; expected hard, soft or off"));
                    TerminalConstraint::Soft
                }
            };
            for key in ["eps_omega", "eps_psi"] {
                let x = match m.get(key) {
                    None | Some(Value::Null) => None,
                    Some(v) => match w.number(v, &join("terminal", key)) {
                        Some(x) if LEVEL.contains(x) => Some(x),
                        Some(x) => {
                            w.err(join("terminal", key), LEVEL.violation(x).unwrap_or_default());
                            None
                        }
                        None => None,
                    },
                };
                if key == "eps_omega" {
                    eps_omega = x;
                } else {
                    eps_psi = x;
                }
            }
            if let (Some(o), Some(s)) = (eps_omega, eps_psi) {
                if o >= s {
                    w.err("terminal.eps_omega", format!("must be < eps_psi ({s}) since Ω ⊂ Ψ, got {o}"));
                }
            }
        }
    }
    if user_p && eps_omega.is_none() && terminal_constraint != TerminalConstraint::Off {
        w.err(
            "terminal.eps_omega",
            "is required with a user-given P (only P = \"lqr\" lets the certificate choose it)",
        );
    }
    Terminal { constraint: terminal_constraint, eps_omega, eps_psi }
}

/// The `terminal` section as JSON.
pub(super) fn terminal_to_json(constraint: TerminalConstraint, eps_omega: Option<f64>, eps_psi: Option<f64>) -> Value {
    json!({"constraint": constraint, "eps_omega": eps_omega, "eps_psi": eps_psi})
}
