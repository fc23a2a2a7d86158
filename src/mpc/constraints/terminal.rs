//! The terminal set ē(t_k + T_p) ∈ Ω_i of eq. mpc_terminal_set, with Ω_i = {e : V_i(e) =
//! eᵀPe ≤ ε_Ω} (defined after Assumption psi_omega), as the cone ‖Lᵀe_N‖ ≤ √ε_Ω with
//! P = L Lᵀ. Softened (`TerminalConstraint::Soft`, or a hard cone that made the QP
//! infeasible) the bound becomes √ε_Ω + t with a penalised slack t ≥ 0; the paper's
//! FHOCP has it hard.

use clarabel::solver::SupportedConeT;

use super::{Linearisation, RowSink};
use crate::dynamics::Dynamics;

/// The terminal set's data: Lᵀ (n × n, row-major), ε_Ω, and the QP column of the soft
/// slack (None: hard).
pub(crate) struct TerminalSet<'a> {
    pub(crate) factor: &'a [f64],
    pub(crate) eps_omega: f64,
    pub(crate) slack_col: Option<usize>,
}

/// Write the terminal cone about the linearisation's terminal state, for the goal
/// `goal`.
pub(crate) fn write_cone(
    sink: &mut RowSink,
    lin: &Linearisation,
    model: &dyn Dynamics,
    goal: &[f64],
    set: &TerminalSet,
) {
    let (n, nu, big_n) = (lin.n, lin.nu(), lin.horizon);
    let lifted = lin.lifted;
    let s_n = big_n * lin.sub;
    let mut e = [0.0; crate::dynamics::MAX_STATE];
    model.error(lin.z(s_n), goal, &mut e[..n]);
    if let Some(col) = set.slack_col {
        sink.entry(col, -1.0);
    }
    sink.end_row(set.eps_omega.sqrt());
    let sens = lin.sens_at(s_n);
    for i in 0..n {
        if lifted {
            // Lᵀ(ē_N + z_N − z̄_N)
            let mut off = 0.0;
            for l in 0..n {
                let lt = set.factor[i * n + l];
                off += lt * (e[l] - lin.zbar[s_n * n + l]);
                sink.entry(lin.zcol(big_n) + l, -lt);
            }
            sink.end_row(off);
            continue;
        }
        // row i of Lᵀ S_N, and Lᵀ(ē_N − S_N ū)
        let mut off = 0.0;
        for l in 0..n {
            off += set.factor[i * n + l] * e[l];
        }
        for j in 0..nu {
            let mut g = 0.0;
            for l in 0..n {
                g += set.factor[i * n + l] * sens[l * nu + j];
            }
            off -= g * lin.ubar[j];
            sink.entry(j, -g);
        }
        sink.end_row(off);
    }
    let soft = set.slack_col.is_some();
    sink.cone(SupportedConeT::SecondOrderConeT(n + 1), n + 1 + 1000 * soft as usize);
}
