//! Where the SCP starts: the paper's admissible candidate ũ (feasibility appendix, eq.
//! optimal_input_t_plus_one_with_disturbances): the previous optimum shifted by one
//! sampling interval with κ at the predicted terminal state as its tail, and a
//! model's goal-directed candidate (`Dynamics::goal_directed_inputs`) as a second
//! starting point.

use super::DnmpcController;
use crate::dynamics::rk4_step;
use crate::world::LocalView;

impl DnmpcController {
    /// ũ of the feasibility appendix: shift the previous optimum by one step and append
    /// κ(ē(t_k + T_p − h)) (or the hold input u_eq where no κ exists: for the unicycle
    /// u = 0 keeps the state, the equilibrium of the goal's linearisation).
    pub(super) fn set_warm_start(&mut self, view: &LocalView) {
        let (n, m, big_n) = (self.n, self.m, self.horizon);
        let h = self.sample_period();
        let shifted = match self.previous {
            Some(t_prev) if (view.time - t_prev - h).abs() < 1e-6 * h.max(1.0) => {
                self.ws.ubar[..(big_n - 1) * m].copy_from_slice(&self.ws.uprev[m..]);
                true
            }
            _ => false,
        };
        if !shifted {
            for k in 0..big_n {
                self.ws.ubar[k * m..(k + 1) * m].copy_from_slice(&self.design.u_eq);
            }
        }
        // Tail: κ at the predicted state after N − 1 shifted intervals.
        let tail = &mut [0.0; crate::dynamics::MAX_INPUT][..m];
        tail.copy_from_slice(&self.design.u_eq);
        if let (Some(k_gain), true) = (&self.gain, shifted) {
            let dynm = self.model.as_dyn();
            let est = self.disturbance_estimate();
            let mut zbuf = [0.0; crate::dynamics::MAX_STATE];
            let mut nbuf = [0.0; crate::dynamics::MAX_STATE];
            let (z, next) = (&mut zbuf[..n], &mut nbuf[..n]);
            z.copy_from_slice(&view.state);
            for k in 0..big_n - 1 {
                for _ in 0..self.sub {
                    let w = if k == 0 { est.slice() } else { None };
                    rk4_step(dynm, z, &self.ws.ubar[k * m..(k + 1) * m], w, self.dt_sub, next);
                    z.copy_from_slice(next);
                }
            }
            let mut ebuf = [0.0; crate::dynamics::MAX_STATE];
            let e = &mut ebuf[..n];
            dynm.error(z, &view.goal, e);
            for i in 0..m {
                tail[i] += (0..n).map(|j| k_gain[i * n + j] * e[j]).sum::<f64>();
            }
        }
        self.ws.ubar[(big_n - 1) * m..].copy_from_slice(tail);
        let ub = view.input_bound;
        for k in 0..big_n {
            // overflow-safe: a huge κ tail saturates along its direction instead of to 0
            crate::linalg::project_onto_ball(&mut self.ws.ubar[k * m..(k + 1) * m], ub);
        }
        limit_speed(self.speed_limit(), m, &mut self.ws.ubar);
    }

    /// (the speed input's component, `speed_limit`) when the controller has a limit.
    pub(super) fn speed_limit(&self) -> Option<(usize, f64)> {
        self.design.speed_limit.and_then(|v| self.model.as_dyn().speed_input().map(|c| (c, v)))
    }

    /// Fill `ucand` with the model's goal-directed input sequence, if it has one
    /// ([`crate::dynamics::Dynamics::goal_directed_inputs`]); false when it has none.
    pub(super) fn goal_directed_candidate(&mut self, view: &LocalView) -> bool {
        let found = self.model.as_dyn().goal_directed_inputs(
            &view.state,
            &view.goal,
            view.input_bound,
            self.sample_period(),
            self.sub,
            &mut self.ws.ucand,
        );
        limit_speed(self.speed_limit(), self.m, &mut self.ws.ucand);
        found
    }
}

/// Clip the speed component of every interval's input in `u` (intervals of `m`) to
/// [−v̄, v̄] (`limit` = (component, v̄); `None`: unchanged).
pub(super) fn limit_speed(limit: Option<(usize, f64)>, m: usize, u: &mut [f64]) {
    if let Some((c, v)) = limit {
        for x in u.iter_mut().skip(c).step_by(m) {
            *x = x.clamp(-v, v);
        }
    }
}
