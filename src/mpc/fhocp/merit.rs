//! How good a plan is: the constraint margins at each inter-sample point, J_i of a
//! rollout (the rectangle rule for ∫F_i plus V_i, eqs. mpc_position_based_cost_2,
//! F_i_def, V_i_def) and the L1-penalised merit that decides whether an SCP step is
//! accepted, the QP's linearised model of J_i (its predicted decrease), and the
//! margins of the applied plan for the report.

use super::report::{Margins, SolveReport};
use super::DnmpcController;
use crate::mpc::config::TerminalConstraint;
use crate::mpc::constraints::{Kind, ROW_NOMINAL, ROW_TIGHT, ROW_TUBE_SLACK};
use crate::world::LocalView;

impl DnmpcController {
    /// Signed tightened margin of instance `inst` at point s for state z (≥ 0: met).
    pub(super) fn tightened_margin(&self, inst: usize, s: usize, z: &[f64], own_step: f64) -> f64 {
        self.margin_with(inst, s, z, own_step, self.rho[s])
    }

    /// Signed margin of instance `inst` at point s for state z, tightened by `rho`
    /// (0: the untightened Z_i).
    pub(super) fn margin_with(&self, inst: usize, s: usize, z: &[f64], own_step: f64, rho: f64) -> f64 {
        let c = self.ws.centers[inst * self.points() + s];
        self.ws.instances[inst].margin(self.model.as_dyn(), z, c, own_step, rho)
    }

    /// J_i of a rollout and the L1-penalised merit (per constraint and interval, the
    /// largest tightened violation; plus the terminal-set excess).
    /// Also returns the largest violation of the first `max(hard_tube_intervals, 1)`
    /// intervals' full-penalty rows (the applied interval's safety).
    pub(super) fn merit(&self, zs: &[f64], us: &[f64], view: &LocalView, own_step: f64) -> (f64, f64, f64) {
        let (n, m) = (self.n, self.m);
        let dynm = self.model.as_dyn();
        let h = self.sample_period();
        let mut e = [0.0; crate::dynamics::MAX_STATE];
        let mut cost = 0.0;
        for k in 0..self.horizon {
            dynm.error(&zs[k * self.sub * n..(k * self.sub + 1) * n], &view.goal, &mut e[..n]);
            cost += h * (quad(&self.q, &e[..n], n) + quad(&self.r, &us[k * m..(k + 1) * m], m));
        }
        let zn = &zs[self.horizon * self.sub * n..(self.horizon * self.sub + 1) * n];
        dynm.error(zn, &view.goal, &mut e[..n]);
        cost += quad(&self.p, &e[..n], n);
        let mut penalty = 0.0;
        let mut first: f64 = 0.0;
        for inst in 0..self.ws.instances.len() {
            let active = self.ws.instances[inst].active_points;
            let lam_nominal = self.nominal_penalty(inst);
            for k in 0..self.horizon {
                // The QP's slacks at their optimum for these inputs: w (violation of
                // the untightened Z_i, full penalty) and t (the rest of the tightened
                // violation, at most ρ_s, tube penalty), both per interval.
                let (mut w, mut tight): (f64, f64) = (0.0, 0.0);
                for j in 1..=self.sub {
                    let s = k * self.sub + j;
                    if s > active {
                        break;
                    }
                    let z = &zs[s * n..(s + 1) * n];
                    let mask = self.ws.rows[inst * self.points() + s];
                    if mask & ROW_TIGHT != 0 {
                        let v = -self.tightened_margin(inst, s, z, own_step);
                        if mask & ROW_TUBE_SLACK != 0 {
                            tight = tight.max(v);
                        } else {
                            w = w.max(v);
                        }
                    }
                    if mask & ROW_NOMINAL != 0 {
                        w = w.max(-self.margin_with(inst, s, z, own_step, 0.0));
                    }
                }
                penalty += self.tube_penalty_at(k) * (tight - w).max(0.0) + lam_nominal * w;
                // (the consistency bound and the speed limit are no safety constraints of
                // the applied interval)
                if k < self.cfg.solver.hard_tube_intervals.max(1) && self.ws.instances[inst].kind.is_safety() {
                    first = first.max(w);
                }
            }
        }
        if self.cfg.terminal_constraint != TerminalConstraint::Off {
            let excess = (quad(&self.p, &e[..n], n).sqrt() - self.design.eps_omega.sqrt()).max(0.0);
            penalty += self.cfg.solver.terminal_penalty * excess;
        }
        (cost, cost + penalty, first)
    }

    /// Cost of the linearised prediction at inputs `u` (the QP's model of J_i).
    pub(super) fn model_cost(&self, view: &LocalView) -> f64 {
        let (n, m, nu) = (self.n, self.m, self.horizon * self.m);
        let u = &self.ws.ucand;
        let dynm = self.model.as_dyn();
        let h = self.sample_period();
        let mut e = [0.0; crate::dynamics::MAX_STATE];
        let mut cost = 0.0;
        for k in 0..=self.horizon {
            let s = k * self.sub;
            dynm.error(&self.ws.zbar[s * n..(s + 1) * n], &view.goal, &mut e[..n]);
            let sens = &self.ws.sens[s * n * nu..(s + 1) * n * nu];
            for i in 0..n {
                let mut d = 0.0;
                for j in 0..(k * m).min(nu) {
                    d += sens[i * nu + j] * (u[j] - self.ws.ubar[j]);
                }
                e[i] += d;
            }
            if k < self.horizon {
                cost += h * (quad(&self.q, &e[..n], n) + quad(&self.r, &u[k * m..(k + 1) * m], m));
            } else {
                cost += quad(&self.p, &e[..n], n);
            }
        }
        cost
    }

    /// The margins of the applied plan (z̄) to Z_i and Ω_i and its largest violations of
    /// the tightened and the untightened constraints, into the report.
    pub(super) fn fill_margins(&self, view: &LocalView, own_step: f64, report: &mut SolveReport) {
        let n = self.n;
        let pts = self.points();
        let dynm = self.model.as_dyn();
        let mut mg = Margins::default();
        let mut worst_tight: f64 = 0.0;
        let mut worst_nominal: f64 = 0.0;
        let upd = |slot: &mut Option<f64>, v: f64| *slot = Some(slot.map_or(v, |x: f64| x.min(v)));
        for (inst, ins) in self.ws.instances.iter().enumerate() {
            if !ins.kind.is_safety() {
                continue;
            }
            let bound = ins.nominal_bound();
            for s in 1..=ins.active_points.min(pts - 1) {
                let z = &self.ws.zbar[s * n..(s + 1) * n];
                worst_tight = worst_tight.max(-self.tightened_margin(inst, s, z, own_step));
                let nominal = -self.margin_with(inst, s, z, own_step, ins.untightened_rho());
                worst_nominal = worst_nominal.max(nominal);
                let c = self.ws.centers[inst * pts + s];
                let d = crate::geometry::dist(dynm.position(z), c);
                match ins.kind {
                    Kind::InterAgent => upd(&mut mg.inter_agent, d - bound),
                    Kind::Obstacle => upd(&mut mg.obstacle, d - bound),
                    Kind::Connectivity => upd(&mut mg.connectivity, bound - d),
                    Kind::Workspace => upd(&mut mg.workspace, bound - d),
                    Kind::Pitch => upd(&mut mg.pitch, bound - z[dynm.pitch_index().unwrap_or(0)].abs()),
                    Kind::Consistency | Kind::Speed => {}
                }
            }
        }
        let s_n = self.horizon * self.sub;
        let mut e = [0.0; crate::dynamics::MAX_STATE];
        dynm.error(&self.ws.zbar[s_n * n..(s_n + 1) * n], &view.goal, &mut e[..n]);
        mg.terminal = Some(self.design.eps_omega.sqrt() - quad(&self.p, &e[..n], n).sqrt());
        report.margins = mg;
        report.max_tightened_violation = worst_tight;
        report.max_nominal_violation = worst_nominal;
        // the applied interval's residual by the safe-application rule's own check
        report.applied_interval_violation = self.nominal_violation(&self.ws.zbar, 1);
    }
}

/// xᵀWx for an n × n row-major W.
pub(super) fn quad(w: &[f64], x: &[f64], n: usize) -> f64 {
    let mut acc = 0.0;
    for i in 0..n {
        let mut row = 0.0;
        for j in 0..n {
            row += w[i * n + j] * x[j];
        }
        acc += x[i] * row;
    }
    acc
}
