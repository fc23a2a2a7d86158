//! The safe-application rule: the input applied over [t_k, t_k + h) must meet the
//! untightened constraints Z_i (collision, obstacle, workspace, connectivity, pitch) at
//! every inter-sample point of the nonlinear rollout over that interval, against the
//! other agents' plans, within `solver.feasibility_tolerance`. Safety is not traded
//! against cost: an iterate that violates them is not applied, and the fallback chain
//! takes its place:
//! 1. ũ, the previous applied plan shifted by one interval with κ (or the hold input) as
//!    its tail — the paper's admissible candidate (feasibility appendix), safe on the
//!    nominal model whenever the previous plan was;
//! 2. the model's brake ([`crate::dynamics::Dynamics::safe_stop_input`]) over the horizon;
//! 3. the model's escape inputs ([`crate::dynamics::Dynamics::escape_input`], with
//!    `solver.escape_inputs`): each constant over the applied interval, the brake after
//!    it; the least violating of them;
//! 4. when none of them is safe, the least violating of the iterate, ũ, the brake and
//!    that escape (`SolveReport::applied_safe` false).
//!
//! With `solver.safety_intervals` k > 1 the rule looks k intervals ahead first: an iterate
//! that leaves Z_i within its first k intervals gives way to ũ when ũ stays inside Z_i over
//! them (a plan whose applied interval is safe but whose next intervals collide would
//! leave the next solve with no safe input); when neither does, the rule above decides.
//! With `solver.prefer_horizon_safe` (and k < N) the rule looks over the whole horizon
//! before that: an iterate that leaves Z_i anywhere in it gives way to a ũ that stays
//! inside it throughout, the candidate whose shift stays admissible at the next sample.
//!
//! Each fallback is reported (`fallback`, `fallback_reason`), and the rule also reports
//! ũ's violations, so that recursive feasibility can be checked run by run.

use super::report::{Fallback, FallbackReason, SolveReport};
use super::DnmpcController;
use crate::world::LocalView;

/// Which input of the chain is applied.
#[derive(Clone, Copy, PartialEq)]
enum Choice {
    Iterate,
    Candidate,
    Stop,
    Escape,
}

impl DnmpcController {
    /// Largest violation of the untightened Z_i by the states `zs` (a rollout from the
    /// measured state) at the inter-sample points of the first `intervals` sampling
    /// intervals; +∞ when a state there is not finite (0: every constraint met).
    ///
    /// The inter-sample margin of the separation constraints uses this plan's own
    /// largest step between consecutive points (exact for the plan being checked), not
    /// the a-priori bound the QP rows use for every plan: the check is then the same for
    /// both agents of a pair (own step + the other plan's largest step), which is what
    /// makes ũ of a feasible plan feasible against plans made against it.
    pub(super) fn nominal_violation(&self, zs: &[f64], intervals: usize) -> f64 {
        let n = self.n;
        let last = (intervals * self.sub).min(self.points() - 1);
        if !zs[..(last + 1) * n].iter().all(|x| x.is_finite()) {
            return f64::INFINITY;
        }
        let dynm = self.model.as_dyn();
        let own_step = (0..last)
            .map(|s| {
                crate::geometry::dist(
                    dynm.position(&zs[s * n..(s + 1) * n]),
                    dynm.position(&zs[(s + 1) * n..(s + 2) * n]),
                )
            })
            .fold(0.0, f64::max);
        let mut worst: f64 = 0.0;
        for (inst, ins) in self.ws.instances.iter().enumerate() {
            // Z_i itself: neither the plan-consistency bound, the speed limit nor the
            // tightening for the age of another agent's plan
            if !ins.kind.is_safety() {
                continue;
            }
            let rho = ins.untightened_rho();
            for s in 1..=ins.active_points.min(last) {
                worst = worst.max(-self.margin_with(inst, s, &zs[s * n..(s + 1) * n], own_step, rho));
            }
        }
        worst
    }

    /// The model's brake over the whole horizon, into `ucand`, and its rollout into
    /// `zcand`.
    pub(super) fn brake_candidate(&mut self, view: &LocalView) {
        self.brake_inputs(view, None);
        self.rollout_candidate(&view.state);
    }

    /// The model's brake over the whole horizon, into `ucand` (`first`: that input over the first interval, the brake from the second on).
    fn brake_inputs(&mut self, view: &LocalView, first: Option<&[f64]>) {
        let mut u = std::mem::take(&mut self.ws.ucand);
        self.brake_sequence(view, first, &mut u);
        self.ws.ucand = u;
    }

    /// The brake as a feedback along its own rollout: each interval's input is the
    /// model's brake ([`crate::dynamics::Dynamics::safe_stop_input`]) at the predicted
    /// state that starts it, so that a body that can stop within an interval stops there
    /// instead of being driven backwards by a brake held from the measured state.
    pub(super) fn brake_sequence(&self, view: &LocalView, first: Option<&[f64]>, u: &mut [f64]) {
        let (n, m) = (self.n, self.m);
        let dynm = self.model.as_dyn();
        let h = self.sample_period();
        let est = self.disturbance_estimate();
        let mut zbuf = [0.0; crate::dynamics::MAX_STATE];
        let mut nbuf = [0.0; crate::dynamics::MAX_STATE];
        let (z, next) = (&mut zbuf[..n], &mut nbuf[..n]);
        z.copy_from_slice(&view.state);
        for k in 0..self.horizon {
            let uk = &mut u[k * m..(k + 1) * m];
            match first {
                Some(f) if k == 0 => uk.copy_from_slice(f),
                _ => dynm.safe_stop_input(z, &self.design.u_eq, view.input_bound, h, uk),
            }
            if k + 1 < self.horizon {
                for _ in 0..self.sub {
                    let w = if k == 0 { est.slice() } else { None };
                    crate::dynamics::rk4_step(dynm, z, uk, w, self.dt_sub, next);
                    z.copy_from_slice(next);
                }
                if !z.iter().all(|x| x.is_finite()) {
                    // a prediction that overflows: brake from the measured state again
                    z.copy_from_slice(&view.state);
                }
            }
        }
    }

    /// The least violating (over the applied interval) of the model's escape inputs, each
    /// held over the first interval with the brake after it, into `ucand` and its rollout
    /// into `zcand`; returns its violation (+∞: the model has none, or escapes are off).
    fn escape_candidate(&mut self, view: &LocalView) -> f64 {
        let m = self.m;
        let mut best = (f64::INFINITY, [0.0; crate::dynamics::MAX_INPUT]);
        if !self.cfg.solver.escape_inputs {
            return best.0;
        }
        let limit = self.speed_limit();
        let mut u = [0.0; crate::dynamics::MAX_INPUT];
        let mut k = 0;
        while self.model.as_dyn().escape_input(k, view.input_bound, &mut u[..m]) {
            k += 1;
            super::warm_start::limit_speed(limit, m, &mut u[..m]);
            self.brake_inputs(view, Some(&u[..m]));
            self.rollout_candidate(&view.state);
            let v = self.nominal_violation(&self.ws.zcand, 1);
            if v < best.0 {
                best = (v, u);
            }
        }
        if best.0.is_finite() {
            self.brake_inputs(view, Some(&best.1[..m]));
            self.rollout_candidate(&view.state);
        }
        best.0
    }

    /// ũ (kept in `ushift`) into `ucand`, and its rollout into `zcand`.
    fn shifted_candidate(&mut self, view: &LocalView) {
        self.ws.ucand.copy_from_slice(&self.ws.ushift);
        self.rollout_candidate(&view.state);
    }

    /// ũ in place of the iterate: `ucand`/`zcand` still hold it and its rollout
    /// (`shifted_candidate`), reported as the fallback `shifted_kind`.
    fn apply_candidate(&mut self, start_only: bool, shifted_kind: Fallback, report: &mut SolveReport) {
        if !start_only {
            report.fallback_reason = FallbackReason::UnsafeIterate;
        }
        report.fallback = shifted_kind;
        std::mem::swap(&mut self.ws.ubar, &mut self.ws.ucand);
        std::mem::swap(&mut self.ws.zbar, &mut self.ws.zcand);
    }

    /// Apply the rule to the SCP's result in `ubar`/`zbar` (`start_only`: a QP failed
    /// before any step was accepted, so `ubar` is the SCP's start point, reported as the
    /// fallback `shifted_kind` when it is applied). On return `ubar`/`zbar` hold what is
    /// applied, and the report says which and why.
    pub(super) fn apply_safely(
        &mut self,
        view: &LocalView,
        start_only: bool,
        shifted_kind: Fallback,
        report: &mut SolveReport,
    ) {
        let tol = self.cfg.solver.feasibility_tolerance;
        self.shifted_candidate(view);
        let v_cand = self.nominal_violation(&self.ws.zcand, 1);
        report.candidate_violation = v_cand;
        report.candidate_horizon_violation = self.nominal_violation(&self.ws.zcand, self.horizon);
        let v_iter = self.nominal_violation(&self.ws.zbar, 1);
        if start_only {
            report.fallback_reason = FallbackReason::QpFailed;
            report.fallback = shifted_kind;
        }
        let k = self.cfg.solver.safety_intervals.min(self.horizon);
        if self.cfg.solver.prefer_horizon_safe
            && k > 1
            && k < self.horizon
            && report.candidate_horizon_violation <= tol
            && self.nominal_violation(&self.ws.zbar, self.horizon) > tol
        {
            // ũ stays inside Z_i over the whole horizon and the iterate does not
            self.apply_candidate(start_only, shifted_kind, report);
            return;
        }
        if k > 1 {
            // judged over the first k intervals: an iterate whose later intervals leave
            // Z_i gives way to a ũ that stays inside it over them
            let v_iter_k = self.nominal_violation(&self.ws.zbar, k);
            if v_iter_k <= tol {
                return;
            }
            let v_cand_k = self.nominal_violation(&self.ws.zcand, k);
            if v_cand_k <= tol {
                self.apply_candidate(start_only, shifted_kind, report);
                return;
            }
        }
        if v_iter <= tol {
            return;
        }
        if !start_only {
            report.fallback_reason = FallbackReason::UnsafeIterate;
        }
        let choice = if v_cand <= tol {
            Choice::Candidate
        } else {
            self.brake_candidate(view);
            let v_stop = self.nominal_violation(&self.ws.zcand, 1);
            if v_stop <= tol {
                Choice::Stop
            } else {
                // ucand/zcand hold the best escape (if any) from here on
                let v_escape = self.escape_candidate(view);
                if v_escape <= tol {
                    Choice::Escape
                } else {
                    // the least violating, in the chain's order on ties
                    let least = v_iter.min(v_cand).min(v_stop).min(v_escape);
                    if v_iter == least {
                        Choice::Iterate
                    } else if v_cand == least {
                        Choice::Candidate
                    } else if v_stop == least {
                        Choice::Stop
                    } else {
                        Choice::Escape
                    }
                }
            }
        };
        match choice {
            Choice::Iterate => return,
            Choice::Candidate => {
                self.shifted_candidate(view);
                report.fallback = shifted_kind;
            }
            Choice::Stop => {
                // zcand may hold an escape's rollout
                self.brake_candidate(view);
                report.fallback = Fallback::SafeStop;
            }
            Choice::Escape => {
                // ucand/zcand hold the best escape and its rollout
                report.fallback = Fallback::Escape;
            }
        }
        std::mem::swap(&mut self.ws.ubar, &mut self.ws.ucand);
        std::mem::swap(&mut self.ws.zbar, &mut self.ws.zcand);
    }
}
