//! The disturbance estimate (`disturbance_estimate` α): at each solve the controller
//! compares the measured state with the one-interval prediction from the last solve's
//! state and applied input and reads the constant disturbance of that interval off the
//! difference: ŵ_raw with z(t_k) = φ(z(t_{k−1}), u_{k−1}, ŵ_raw) on the model's
//! disturbance components (the first-order reading (z(t_k) − φ(·, 0))_w / h and two
//! fixed-point corrections), caps ‖ŵ_raw‖ at the design bound w̄, and filters it,
//! ŵ ← (1 − α) ŵ + α ŵ_raw (the first estimate is taken as it is). Every prediction of the
//! solve (the SCP's rollouts and sensitivities, ũ, the brake and escape candidates, the
//! published plan) then integrates ż = f(z, u) + ŵ over the first sampling interval, the
//! one whose input is applied and which the safe-application rule judges, and the
//! nominal model after it: a disturbance is predictable from the last interval for about
//! one interval, and the later stages stay the paper's (held over the whole horizon, ŵ
//! deadlocked more runs of the perturbation suite; bench/RESULTS.md). Off (None), the
//! model is the paper's nominal one and nothing here runs.
//!
//! The estimate also takes up model mismatch (a body heavier than the controller
//! assumes) and the world's integration against RK4; the cap keeps a collision's impulse
//! from turning into a disturbance no certificate covers. The tube ρ(s) and the
//! certificate still use w̄: the estimate shrinks the error the tube has to cover, it
//! does not change the guarantee.

use super::DnmpcController;
use crate::dynamics::{rk4_step, MAX_INPUT, MAX_STATE};
use crate::world::LocalView;

/// The largest disturbance dimension of a model (the rigid body's force and torque).
const MAX_W: usize = 6;

/// Fixed-point corrections of each interval's reading.
const ESTIMATE_CORRECTIONS: usize = 2;

/// ŵ and what the next solve needs to update it.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Estimate {
    w: [f64; MAX_W],
    dim: usize,
    /// ŵ exists (after the second solve of an uninterrupted run).
    active: bool,
    /// t_k, z(t_k) and the input applied from t_k by the last solve.
    last: Option<(f64, [f64; MAX_STATE], [f64; MAX_INPUT])>,
}

impl Estimate {
    /// ŵ for the predictions, None while there is none.
    pub(super) fn slice(&self) -> Option<&[f64]> {
        self.active.then_some(&self.w[..self.dim])
    }

    /// ‖ŵ‖ (0 while there is none).
    pub(super) fn norm(&self) -> f64 {
        self.slice().map_or(0.0, |w| w.iter().map(|x| x * x).sum::<f64>().sqrt())
    }
}

impl DnmpcController {
    /// Update ŵ from the measured state at the start of a solve. A solve that does not
    /// follow the last one by one sampling period (a reset, a skipped step) drops ŵ.
    pub(super) fn update_estimate(&mut self, view: &LocalView) {
        let Some(gain) = self.cfg.disturbance_estimate else {
            return;
        };
        let (n, m, h) = (self.n, self.m, self.sample_period());
        let dynm = self.model.as_dyn();
        let (off, dim) = (dynm.disturbance_offset(), dynm.disturbance_dim().min(MAX_W));
        let last = self.est.last.take();
        let Some((_, z0, u)) = last.filter(|(t, ..)| (view.time - t - h).abs() <= 1e-6 * h) else {
            self.est = Estimate { dim, ..Estimate::default() };
            return;
        };
        // the first-order reading (z − φ(z, u, 0))_w / h, then fixed-point corrections
        // w ← w + (z − φ(z, u, w))_w / h, which take up what the state dependence of f
        // adds within the interval (a heading disturbance bends the path)
        let mut raw = [0.0; MAX_W];
        for pass in 0..=ESTIMATE_CORRECTIONS {
            let w = (pass > 0).then_some(&raw[..dim]);
            let (mut z, mut next) = (z0, [0.0; MAX_STATE]);
            for _ in 0..self.sub {
                rk4_step(dynm, &z[..n], &u[..m], w, self.dt_sub, &mut next[..n]);
                z[..n].copy_from_slice(&next[..n]);
            }
            for (j, r) in raw[..dim].iter_mut().enumerate() {
                *r += (view.state[off + j] - z[off + j]) / h;
            }
        }
        let norm = raw[..dim].iter().map(|x| x * x).sum::<f64>().sqrt();
        if !norm.is_finite() {
            self.est = Estimate { dim, ..Estimate::default() };
            return;
        }
        let cap = self.design.disturbance_bound.max(0.0);
        if norm > cap {
            let s = if norm > 0.0 { cap / norm } else { 0.0 };
            raw[..dim].iter_mut().for_each(|r| *r *= s);
        }
        let est = &mut self.est;
        est.dim = dim;
        if est.active {
            for (w, r) in est.w[..dim].iter_mut().zip(&raw[..dim]) {
                *w = (1.0 - gain) * *w + gain * r;
            }
        } else {
            est.w = raw;
            est.active = true;
        }
    }

    /// Keep the state and the applied input of this solve for the next estimate.
    pub(super) fn record_for_estimate(&mut self, view: &LocalView) {
        if self.cfg.disturbance_estimate.is_none() {
            return;
        }
        let (n, m) = (self.n, self.m);
        let (mut z, mut u) = ([0.0; MAX_STATE], [0.0; MAX_INPUT]);
        z[..n].copy_from_slice(&view.state[..n]);
        u[..m].copy_from_slice(&self.ws.ubar[..m]);
        self.est.last = Some((view.time, z, u));
    }

    /// The input actually applied from the last solve's t_k, when something after the
    /// solve (the `shield`) changed it: the next estimate then reads the disturbance off
    /// the input the plant received, not the one the solve chose.
    pub fn set_applied_input(&mut self, u: &[f64]) {
        if let Some((_, _, last)) = &mut self.est.last {
            let m = self.m.min(u.len());
            last[..m].copy_from_slice(&u[..m]);
        }
    }

    /// ŵ for this solve's predictions (a copy, so that rollouts can borrow the workspace).
    pub(super) fn disturbance_estimate(&self) -> Estimate {
        self.est
    }
}
