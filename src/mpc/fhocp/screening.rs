//! QP-row screening (`solver.qp_screening` = τ): a row whose margin at the
//! linearisation point exceeds τ (min(τ, δ/2) for the plan-consistency rows, whose
//! margin never exceeds δ) plus how far the previous QP moved that point is left
//! out of the QP; the solution is then checked against every row left out, in the
//! QP's own linearised form with its slacks, and violated rows go back in with the
//! near-active ones for a re-solve. A relaxation whose solution is feasible for the
//! full QP is its optimum, so screening does not change the QP's solution. The merit,
//! the margins and the reports read the full row set (`Workspace::rows`); only the QP
//! builder reads `Workspace::qp_rows`.

use super::workspace::NO_COL;
use super::DnmpcController;
use crate::mpc::constraints::{Kind, ROW_NOMINAL, ROW_TIGHT, ROW_TUBE_SLACK};

/// Violation of a screened row at the QP's solution above which it goes back in.
const SCREENING_TOL: f64 = 1e-9;

impl DnmpcController {
    /// The rows of the next QP: those of `rows`, less (with `solver.qp_screening` = τ)
    /// each row whose margin at the linearisation point z̄ exceeds τ.
    pub(super) fn screen_rows(&mut self, own_step: f64) {
        let ws = &mut self.ws;
        ws.qp_rows.clear();
        ws.qp_rows.extend_from_slice(&ws.rows);
        let Some(tau) = self.cfg.solver.qp_screening else { return };
        let (n, pts) = (self.n, self.points());
        self.ws.moved.resize(pts, 0.0);
        for inst in 0..self.ws.instances.len() {
            // a consistency row's margin is at most its bound δ (at the previous plan's
            // own point), so τ ≥ δ would keep every one: those rows use min(τ, δ/2)
            let ins = &self.ws.instances[inst];
            let tau_kind = if ins.kind == Kind::Consistency { tau.min(0.5 * ins.bound) } else { tau };
            for s in 1..pts {
                let mask = self.ws.rows[inst * pts + s];
                if mask == 0 {
                    continue;
                }
                let tau = tau_kind + self.ws.moved[s];
                let z = &self.ws.zbar[s * n..(s + 1) * n];
                let mut keep = mask;
                if mask & ROW_TIGHT != 0 && self.tightened_margin(inst, s, z, own_step) > tau {
                    keep &= !(ROW_TIGHT | ROW_TUBE_SLACK);
                }
                if mask & ROW_NOMINAL != 0 && self.margin_with(inst, s, z, own_step, 0.0) > tau {
                    keep &= !ROW_NOMINAL;
                }
                self.ws.qp_rows[inst * pts + s] = keep;
            }
        }
    }

    /// State-constraint rows (tightened or untightened, per instance and point) that the
    /// FHOCP has and the current QP does not.
    pub(super) fn screened_row_count(&self) -> usize {
        let bits = |m: u8| (m & ROW_TIGHT != 0) as usize + (m & ROW_NOMINAL != 0) as usize;
        self.ws.rows.iter().zip(&self.ws.qp_rows).map(|(&a, &b)| bits(a) - bits(b)).sum()
    }

    /// Check the QP solution `ws.qp_x` against every screened row, in the QP's own
    /// linearised form with the solution's slacks of that constraint and interval, and
    /// return how many it violates (by more than `SCREENING_TOL`). When some are, every
    /// screened row within the screening margin of active at the solution goes back into
    /// `qp_rows` with them (rows about to become active after the re-solve: fewer
    /// cascades of re-solves).
    pub(super) fn restore_violated_rows(&mut self, own_step: f64) -> usize {
        let near = self.cfg.solver.qp_screening.unwrap_or(0.0);
        let (n, m, big_n, sub) = (self.n, self.m, self.horizon, self.sub);
        let nu = big_n * m;
        let pts = self.points();
        let n_inst = self.ws.instances.len();
        let lifted = self.cfg.solver.qp_lifted_states;
        let dynm = self.model.as_dyn();
        let ws = &mut self.ws;
        let x = &ws.qp_x;
        // the lifted states follow the slacks (and the terminal slack, if any)
        let zcol0 = x.len().saturating_sub(big_n * n);
        let mut restored = 0;
        let mut zl = [0.0; crate::dynamics::MAX_STATE];
        ws.moved.resize(pts, 0.0);
        ws.near.clear();
        ws.near.resize(ws.rows.len(), 0);
        for s in 1..pts {
            // the QP's linearised state at point s
            let k = (s - 1) / sub;
            zl[..n].copy_from_slice(&ws.zbar[s * n..(s + 1) * n]);
            if lifted {
                let phi = &ws.phi[s * n * n..(s + 1) * n * n];
                let gam = &ws.gam[s * n * m..(s + 1) * n * m];
                for i in 0..n {
                    if k >= 1 {
                        for l in 0..n {
                            zl[i] += phi[i * n + l] * (x[zcol0 + (k - 1) * n + l] - ws.zbar[k * sub * n + l]);
                        }
                    }
                    for c in 0..m {
                        zl[i] += gam[i * m + c] * (x[k * m + c] - ws.ubar[k * m + c]);
                    }
                }
            } else {
                let sens = &ws.sens[s * n * nu..(s + 1) * n * nu];
                for i in 0..n {
                    for j in 0..(k + 1) * m {
                        zl[i] += sens[i * nu + j] * (x[j] - ws.ubar[j]);
                    }
                }
            }
            let pl = dynm.position(&zl[..n]);
            let pbar = dynm.position(&ws.zbar[s * n..(s + 1) * n]);
            ws.moved[s] = crate::geometry::dist(pl, pbar);
            for inst in 0..n_inst {
                let (full, have) = (ws.rows[inst * pts + s], ws.qp_rows[inst * pts + s]);
                let missing = full & !have;
                if missing & (ROW_TIGHT | ROW_NOMINAL) == 0 {
                    continue;
                }
                let ins = &ws.instances[inst];
                let c = ws.centers[inst * pts + s];
                let value = |c: usize| if c == NO_COL { 0.0 } else { x[c] };
                let t = value(ws.tcol[inst * big_n + k]);
                let w = value(ws.wcol[inst * big_n + k]);
                for tight in [true, false] {
                    let bit = if tight { ROW_TIGHT } else { ROW_NOMINAL };
                    if missing & bit == 0 {
                        continue;
                    }
                    let rho = if tight { self.rho[s] } else { 0.0 };
                    let slack = w + if tight && full & ROW_TUBE_SLACK != 0 { t } else { 0.0 };
                    let violation = ins.linearised_violation(dynm, &zl[..n], pl, pbar, c, own_step, rho, slack);
                    let near = if ins.kind == Kind::Consistency { near.min(0.5 * ins.bound) } else { near };
                    if violation > -near {
                        let add = if tight { ROW_TIGHT | (full & ROW_TUBE_SLACK) } else { ROW_NOMINAL };
                        ws.near[inst * pts + s] |= add;
                        restored += (violation > SCREENING_TOL) as usize;
                    }
                }
            }
        }
        if restored > 0 {
            for (q, n) in ws.qp_rows.iter_mut().zip(&ws.near) {
                *q |= n;
            }
        }
        restored
    }
}
