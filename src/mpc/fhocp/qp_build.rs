//! Assembling one SCP iteration's SOCP about the plan (ū, z̄ and its sensitivities) into
//! the workspace, in Clarabel's form: min ½xᵀPx + qᵀx s.t. Ax + s = b, s in the cones.
//!
//! Variables: the inputs u, the tube slacks t (one per constraint and interval), the
//! nominal slacks w (the violation of the untightened Z_i), the terminal slack (soft
//! terminal set) and, lifted, the stage states z_1..z_N. At every point s the tightened
//! row carries t + w and (where ρ_s > 0) an untightened row carries w alone: at the
//! optimum w = max(−c_s, 0) and t ≤ ρ_s, so the tube part of a violation costs λ_tube
//! and the part beyond the tube λ_nominal, exactly per point (not a choice of the
//! paper, whose tightened problem is assumed feasible: see the reading guide).
//! Lifted (`solver.qp_lifted_states`), the stage states are tied by the linearised
//! dynamics as equality rows, and every state row reads z_k and u_k of its interval
//! through the local sensitivities Φ_s, Γ_s instead of all earlier inputs through S_s.
//! The same QP (its optimum is the condensed one's), with a block-sparse KKT system.
//!
//! The steps, in row order: slack columns, the constraint families of
//! [`crate::mpc::constraints`] (dynamics, then the nonnegative cone: trust region,
//! slack signs, half-spaces; then the input cones, the distance cones, the terminal
//! cone), A in CSC, and the cost (lifted or condensed).

use clarabel::solver::SupportedConeT;

use super::workspace::NO_COL;
use super::DnmpcController;
use crate::mpc::config::TerminalConstraint;
use crate::mpc::constraints::terminal::TerminalSet;
use crate::mpc::constraints::{self, Kind, Linearisation, RowSink, StateRows, ROW_TUBE_SLACK};
use crate::world::LocalView;

impl DnmpcController {
    /// Assemble the SOCP around (ubar, zbar, sens) into the workspace buffers.
    pub(super) fn build_qp(&mut self, view: &LocalView, delta: f64, terminal: TerminalConstraint, own_step: f64) {
        let (n, big_n) = (self.n, self.horizon);
        let nu = big_n * self.m;
        let soft = terminal == TerminalConstraint::Soft;
        let lifted = self.cfg.solver.qp_lifted_states;
        self.assign_slack_columns();
        let nv_base = nu + self.ws.n_slack_cols + soft as usize;
        let nv = nv_base + if lifted { big_n * n } else { 0 };
        let rows = self.write_constraints(view, delta, terminal, own_step, nv_base);
        self.ws.signature.push(nv);
        self.ws.signature.push(rows);
        self.ws.signature.push(self.ws.a_vals.len());
        self.compress_constraints(nv);
        if lifted {
            self.lifted_cost(view, soft, nv_base, nv);
        } else {
            self.condensed_cost(view, soft, nv);
        }
    }

    /// Slack columns that some row uses: t where an interval has a tightened row with
    /// the tube slack, w where it has any row (every row carries w); all t, then all w,
    /// after the inputs.
    fn assign_slack_columns(&mut self) {
        let (big_n, sub) = (self.horizon, self.sub);
        let nu = big_n * self.m;
        let pts = self.points();
        let n_inst = self.ws.instances.len();
        let n_slack = n_inst * big_n;
        self.ws.tcol.clear();
        self.ws.tcol.resize(n_slack, NO_COL);
        self.ws.wcol.clear();
        self.ws.wcol.resize(n_slack, NO_COL);
        for inst in 0..n_inst {
            for s in 1..pts {
                let mask = self.ws.qp_rows[inst * pts + s];
                let k = (s - 1) / sub;
                if mask & ROW_TUBE_SLACK != 0 {
                    self.ws.tcol[inst * big_n + k] = 0;
                }
                if mask != 0 {
                    self.ws.wcol[inst * big_n + k] = 0;
                }
            }
        }
        let mut next = nu;
        for slot in self.ws.tcol.iter_mut().chain(self.ws.wcol.iter_mut()) {
            if *slot != NO_COL {
                *slot = next;
                next += 1;
            }
        }
        self.ws.n_slack_cols = next - nu;
    }

    /// Write every constraint row (A as row-ordered triplets, b, the cones and their
    /// signature) and return the number of rows. The slacks t, w and the terminal slack
    /// are the columns nu..nv_base.
    fn write_constraints(
        &mut self,
        view: &LocalView,
        delta: f64,
        terminal: TerminalConstraint,
        own_step: f64,
        nv_base: usize,
    ) -> usize {
        let (n, m, big_n) = (self.n, self.m, self.horizon);
        let nu = big_n * m;
        let pts = self.points();
        let lifted = self.cfg.solver.qp_lifted_states;
        let soft = terminal == TerminalConstraint::Soft;
        let dynm = self.model.as_dyn();
        let speed = self.speed_limit();
        let ws = &mut self.ws;
        ws.a_rows.clear();
        ws.a_cols.clear();
        ws.a_vals.clear();
        ws.b.clear();
        ws.cones.clear();
        ws.signature.clear();
        let mut sink = RowSink {
            a_rows: &mut ws.a_rows,
            a_cols: &mut ws.a_cols,
            a_vals: &mut ws.a_vals,
            b: &mut ws.b,
            cones: &mut ws.cones,
            signature: &mut ws.signature,
            row: 0,
        };
        let lin = Linearisation {
            n,
            m,
            horizon: big_n,
            sub: self.sub,
            zbar: &ws.zbar,
            ubar: &ws.ubar,
            sens: &ws.sens,
            phi: &ws.phi,
            gam: &ws.gam,
            lifted,
            z_col0: nv_base,
        };
        let rows = StateRows {
            model: dynm,
            instances: &ws.instances,
            centers: &ws.centers,
            mask: &ws.qp_rows,
            rho: &self.rho,
            tcol: &ws.tcol,
            wcol: &ws.wcol,
            points: pts,
            horizon: big_n,
            own_step,
        };
        if lifted {
            constraints::dynamics::write_rows(&mut sink, &lin);
        }
        // --- nonnegative block ---
        let nonneg_start = sink.row;
        constraints::input::trust_region_rows(&mut sink, &lin, delta, speed);
        // t, w and the terminal slack are ≥ 0
        for c in nu..nv_base {
            sink.entry(c, -1.0);
            sink.end_row(0.0);
        }
        constraints::halfspace::write_rows(&mut sink, &lin, &rows);
        let n_nonneg = sink.row - nonneg_start;
        sink.cone(SupportedConeT::NonnegativeConeT(n_nonneg), n_nonneg);
        // --- second-order cones ---
        constraints::input::norm_cones(&mut sink, big_n, m, view.input_bound);
        constraints::cone::write_rows(&mut sink, &lin, &rows);
        if terminal != TerminalConstraint::Off {
            let set = TerminalSet {
                factor: &self.terminal_factor,
                eps_omega: self.design.eps_omega,
                slack_col: soft.then_some(nv_base - 1),
            };
            constraints::terminal::write_cone(&mut sink, &lin, dynm, &view.goal, &set);
        }
        sink.row
    }

    /// CSC of A by a stable counting sort on the column (rows stay increasing).
    fn compress_constraints(&mut self, nv: usize) {
        let ws = &mut self.ws;
        crate::mpc::qp::column_offsets(&ws.a_cols, nv, &mut ws.count);
        ws.a_colptr.clear();
        ws.a_colptr.extend_from_slice(&ws.count);
        let nnz = ws.a_vals.len();
        ws.a_rowval.clear();
        ws.a_rowval.resize(nnz, 0);
        ws.a_nzval.clear();
        ws.a_nzval.resize(nnz, 0.0);
        for idx in 0..nnz {
            let c = ws.a_cols[idx];
            let dst = ws.count[c];
            ws.a_rowval[dst] = ws.a_rows[idx];
            ws.a_nzval[dst] = ws.a_vals[idx];
            ws.count[c] += 1;
        }
    }

    /// The linear cost of the slacks, after that of the inputs: λ per t (the full
    /// penalty on the first `hard_tube_intervals`), λ_nominal per w, and the terminal
    /// penalty when the terminal set is soft.
    fn push_slack_costs(&mut self, soft: bool) {
        let big_n = self.horizon;
        let n_slack = self.ws.instances.len() * big_n;
        let (lam_tube, lam_nominal) = self.penalties();
        let hard_tube = self.cfg.solver.hard_tube_intervals;
        let lam_consistency = self.cfg.consistency_penalty;
        let ws = &mut self.ws;
        for idx in (0..n_slack).filter(|&i| ws.tcol[i] != NO_COL) {
            ws.q.push(if idx % big_n < hard_tube { lam_nominal } else { lam_tube });
        }
        for idx in (0..n_slack).filter(|&i| ws.wcol[i] != NO_COL) {
            let inst = idx / big_n;
            ws.q.push(if ws.instances[inst].kind == Kind::Consistency { lam_consistency } else { lam_nominal });
        }
        if soft {
            ws.q.push(self.cfg.solver.terminal_penalty);
        }
    }

    /// Lifted cost: Σ_k w_k (c_k + z_k)ᵀW_k(c_k + z_k) + h Σ u_kᵀRu_k, c_k = ē_k − z̄_k
    /// (W_k = Q with weight h for k < N, P with weight 1 at N).
    fn lifted_cost(&mut self, view: &LocalView, soft: bool, nv_base: usize, nv: usize) {
        let (n, m, big_n, sub) = (self.n, self.m, self.horizon, self.sub);
        let nu = big_n * m;
        let h = self.sample_period();
        let zcol = |k: usize| nv_base + (k - 1) * n;
        let sym = |w: &[f64], i: usize, j: usize, d: usize| 0.5 * (w[i * d + j] + w[j * d + i]);
        let mut e = [0.0; crate::dynamics::MAX_STATE];
        self.ws.q.clear();
        self.ws.q.extend(std::iter::repeat_n(0.0, nu));
        self.push_slack_costs(soft);
        let dynm = self.model.as_dyn();
        let ws = &mut self.ws;
        for k in 1..=big_n {
            let s = k * sub;
            let (wmat, weight) = if k < big_n { (&self.q, h) } else { (&self.p, 1.0) };
            dynm.error(&ws.zbar[s * n..(s + 1) * n], &view.goal, &mut e[..n]);
            for i in 0..n {
                let mut acc = 0.0;
                for l in 0..n {
                    acc += sym(wmat, i, l, n) * (e[l] - ws.zbar[s * n + l]);
                }
                ws.q.push(2.0 * weight * acc);
            }
        }
        ws.p_colptr.clear();
        ws.p_rowval.clear();
        ws.p_nzval.clear();
        ws.p_colptr.push(0);
        for col in 0..nv {
            if col < nu {
                let (k, b) = (col / m, col % m);
                for a in 0..=b {
                    ws.p_rowval.push(k * m + a);
                    ws.p_nzval.push(2.0 * h * sym(&self.r, a, b, m));
                }
            } else if col >= nv_base {
                let k = (col - nv_base) / n + 1;
                let j = (col - nv_base) % n;
                let (wmat, weight) = if k < big_n { (&self.q, h) } else { (&self.p, 1.0) };
                for i in 0..=j {
                    ws.p_rowval.push(zcol(k) + i);
                    ws.p_nzval.push(2.0 * weight * sym(wmat, i, j, n));
                }
            }
            ws.p_colptr.push(ws.p_rowval.len());
        }
    }

    /// Condensed cost: H = Σ h S_kᵀQS_k + S_NᵀPS_N + h blockdiag(R),
    /// g = Σ h S_kᵀQc_k + S_NᵀPc_N with c_k = ē_k − S_k ū; P holds the upper triangle of
    /// 2H (the full u block: a constant pattern), q = 2g.
    fn condensed_cost(&mut self, view: &LocalView, soft: bool, nv: usize) {
        let (n, m, big_n, sub) = (self.n, self.m, self.horizon, self.sub);
        let nu = big_n * m;
        let h = self.sample_period();
        let mut e = [0.0; crate::dynamics::MAX_STATE];
        let dynm = self.model.as_dyn();
        let ws = &mut self.ws;
        ws.hess.iter_mut().for_each(|x| *x = 0.0);
        ws.grad.iter_mut().for_each(|x| *x = 0.0);
        for k in 1..=big_n {
            let s = k * sub;
            let (wmat, weight) = if k < big_n { (&self.q, h) } else { (&self.p, 1.0) };
            let sens = &ws.sens[s * n * nu..(s + 1) * n * nu];
            let ncols = (k * m).min(nu);
            dynm.error(&ws.zbar[s * n..(s + 1) * n], &view.goal, &mut e[..n]);
            // c = ē − S ū
            let mut cvec = [0.0; crate::dynamics::MAX_STATE];
            for i in 0..n {
                cvec[i] = e[i] - (0..ncols).map(|j| sens[i * nu + j] * ws.ubar[j]).sum::<f64>();
            }
            // tmp = W S (n × ncols)
            for i in 0..n {
                for j in 0..ncols {
                    let mut acc = 0.0;
                    for l in 0..n {
                        acc += wmat[i * n + l] * sens[l * nu + j];
                    }
                    ws.tmp[i * nu + j] = acc;
                }
            }
            for a in 0..ncols {
                for bcol in a..ncols {
                    let mut acc = 0.0;
                    for l in 0..n {
                        acc += sens[l * nu + a] * ws.tmp[l * nu + bcol];
                    }
                    ws.hess[a * nu + bcol] += weight * acc;
                }
                let mut acc = 0.0;
                for l in 0..n {
                    acc += ws.tmp[l * nu + a] * cvec[l];
                }
                ws.grad[a] += weight * acc;
            }
        }
        for k in 0..big_n {
            for a in 0..m {
                for bcol in a..m {
                    ws.hess[(k * m + a) * nu + k * m + bcol] += h * self.r[a * m + bcol];
                }
            }
        }
        ws.q.clear();
        ws.q.extend(ws.grad.iter().map(|g| 2.0 * g));
        self.push_slack_costs(soft);
        // Upper triangle of 2H, column-major, the full u block (constant pattern).
        let ws = &mut self.ws;
        ws.p_colptr.clear();
        ws.p_rowval.clear();
        ws.p_nzval.clear();
        ws.p_colptr.push(0);
        for col in 0..nv {
            if col < nu {
                for r in 0..=col {
                    ws.p_rowval.push(r);
                    ws.p_nzval.push(2.0 * ws.hess[r * nu + col]);
                }
            }
            ws.p_colptr.push(ws.p_rowval.len());
        }
    }
}
