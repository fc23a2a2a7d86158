//! The nominal rollout along a plan: the RK4 prediction model (eq. diff_mpc, M RK4
//! sub-steps per sampling interval) from the measured state, and, about the plan the
//! QP is linearised at, the sensitivities of every inter-sample point to the inputs
//! (single shooting, S_s = ∂z_s/∂u) and to the stage point that starts its interval
//! (Φ_s = ∂z_s/∂z_k, Γ_s = ∂z_s/∂u_k, read by the lifted QP).

use super::DnmpcController;
use crate::dynamics::{rk4_step, Dynamics};
use crate::mpc::discretize::rk4_step_with_jacobians;

impl DnmpcController {
    /// z̄ and its input sensitivities along the current plan ū from z0.
    pub(super) fn rollout_plan(&mut self, z0: &[f64]) {
        let w = self.disturbance_estimate();
        rollout(
            self.model.as_dyn(),
            z0,
            &self.ws.ubar,
            w.slice(),
            self.horizon,
            self.sub,
            self.dt_sub,
            &mut self.ws.zbar,
            Some((&mut self.ws.sens, &mut self.ws.phi, &mut self.ws.gam)),
        );
    }

    /// The states along the candidate inputs from z0 (no sensitivities).
    pub(super) fn rollout_candidate(&mut self, z0: &[f64]) {
        let w = self.disturbance_estimate();
        let (model, u) = (self.model.as_dyn(), &self.ws.ucand);
        rollout(model, z0, u, w.slice(), self.horizon, self.sub, self.dt_sub, &mut self.ws.zcand, None);
    }
}

/// Roll the RK4 model out over the horizon (M sub-steps per interval), under the
/// disturbance `w` over the first interval (None: the nominal model throughout),
/// optionally with
/// the sensitivities S_s = ∂z_s/∂u (n × N·m per point, row-major) and the local ones
/// Φ_s = ∂z_s/∂z_k, Γ_s = ∂z_s/∂u_k from the stage point k starting s's interval.
#[allow(clippy::too_many_arguments, reason = "the horizon's shape and the output buffers are separate borrows")]
fn rollout(
    model: &dyn Dynamics,
    z0: &[f64],
    u: &[f64],
    w: Option<&[f64]>,
    horizon: usize,
    sub: usize,
    dt: f64,
    zs: &mut [f64],
    sens: Option<(&mut [f64], &mut [f64], &mut [f64])>,
) {
    let n = model.n_state();
    let m = model.n_input();
    let nu = horizon * m;
    // w acts over the first sampling interval only
    let w_at = |k: usize| if k == 0 { w } else { None };
    zs[..n].copy_from_slice(&z0[..n]);
    match sens {
        None => {
            for k in 0..horizon {
                for j in 0..sub {
                    let s = k * sub + j;
                    let (head, tail) = zs.split_at_mut((s + 1) * n);
                    rk4_step(model, &head[s * n..], &u[k * m..(k + 1) * m], w_at(k), dt, &mut tail[..n]);
                }
            }
        }
        Some((sens, phi, gam)) => {
            let mut pz = [0.0; crate::dynamics::MAX_STATE * crate::dynamics::MAX_STATE];
            let mut pu = [0.0; crate::dynamics::MAX_STATE * crate::dynamics::MAX_INPUT];
            sens[..n * nu].iter_mut().for_each(|x| *x = 0.0);
            phi[..n * n].iter_mut().for_each(|x| *x = 0.0);
            gam[..n * m].iter_mut().for_each(|x| *x = 0.0);
            for k in 0..horizon {
                let ncols_prev = k * m;
                for j in 0..sub {
                    let s = k * sub + j;
                    {
                        let (head, tail) = zs.split_at_mut((s + 1) * n);
                        rk4_step_with_jacobians(
                            model,
                            &head[s * n..],
                            &u[k * m..(k + 1) * m],
                            w_at(k),
                            dt,
                            &mut tail[..n],
                            &mut pz[..n * n],
                            &mut pu[..n * m],
                        );
                    }
                    {
                        // Φ_{s+1} = Φ_z Φ_s, Γ_{s+1} = Φ_z Γ_s + Φ_u, from Φ = I, Γ = 0 at
                        // the interval's stage point.
                        let (ph, pt) = phi.split_at_mut((s + 1) * n * n);
                        let (gh, gt) = gam.split_at_mut((s + 1) * n * m);
                        let (pn, gn) = (&mut pt[..n * n], &mut gt[..n * m]);
                        let (pp, gp) = (&ph[s * n * n..], &gh[s * n * m..]);
                        for i in 0..n {
                            for c in 0..n {
                                pn[i * n + c] = if j == 0 {
                                    pz[i * n + c]
                                } else {
                                    (0..n).map(|l| pz[i * n + l] * pp[l * n + c]).sum()
                                };
                            }
                            for c in 0..m {
                                gn[i * m + c] = pu[i * m + c]
                                    + if j == 0 { 0.0 } else { (0..n).map(|l| pz[i * n + l] * gp[l * m + c]).sum() };
                            }
                        }
                    }
                    let (head, tail) = sens.split_at_mut((s + 1) * n * nu);
                    let prev = &head[s * n * nu..];
                    let next = &mut tail[..n * nu];
                    next.iter_mut().for_each(|x| *x = 0.0);
                    // S_{s+1} = Φ_z S_s + Φ_u E_k (only columns ≤ interval k are nonzero)
                    for i in 0..n {
                        for l in 0..n {
                            let a = pz[i * n + l];
                            if a == 0.0 {
                                continue;
                            }
                            for c in 0..ncols_prev + m {
                                next[i * nu + c] += a * prev[l * nu + c];
                            }
                        }
                        for c in 0..m {
                            next[i * nu + ncols_prev + c] += pu[i * m + c];
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sensitivities_match_finite_differences_of_the_rollout() {
        let model = crate::dynamics::Unicycle;
        let (h, sub, big_n) = (3usize, 2usize, 0.05);
        let _ = big_n;
        let n = 3;
        let m = 2;
        let nu = h * m;
        let u: Vec<f64> = vec![2.0, 0.5, 3.0, -1.0, 1.0, 2.0];
        let z0 = [0.0, 0.0, 0.3];
        let pts = h * sub + 1;
        let mut zs = vec![0.0; pts * n];
        let mut sens = vec![0.0; pts * n * nu];
        let mut phi = vec![0.0; pts * n * n];
        let mut gam = vec![0.0; pts * n * m];
        rollout(&model, &z0, &u, None, h, sub, 0.05, &mut zs, Some((&mut sens, &mut phi, &mut gam)));
        let mut zp = vec![0.0; pts * n];
        let mut zm = vec![0.0; pts * n];
        for j in 0..nu {
            let (mut up, mut um) = (u.clone(), u.clone());
            up[j] += 1e-6;
            um[j] -= 1e-6;
            rollout(&model, &z0, &up, None, h, sub, 0.05, &mut zp, None);
            rollout(&model, &z0, &um, None, h, sub, 0.05, &mut zm, None);
            for s in 0..pts {
                for i in 0..n {
                    let fd = (zp[s * n + i] - zm[s * n + i]) / 2e-6;
                    assert!((fd - sens[s * n * nu + i * nu + j]).abs() < 1e-6, "s {s} i {i} j {j}");
                }
            }
        }
        // The local sensitivities compose to the full ones: S_s = Φ_s S_{kM} + Γ_s E_k.
        for s in 1..pts {
            let k = (s - 1) / sub;
            for i in 0..n {
                for j in 0..nu {
                    let mut v: f64 =
                        (0..n).map(|l| phi[s * n * n + i * n + l] * sens[k * sub * n * nu + l * nu + j]).sum();
                    if j / m == k {
                        v += gam[s * n * m + i * m + j % m];
                    }
                    assert!((v - sens[s * n * nu + i * nu + j]).abs() < 1e-12, "s {s} i {i} j {j}");
                }
            }
        }
    }
}
