//! The zero-order-hold discretisation the FHOCP predicts with: each sampling interval
//! of length h is split into `intersample_points` classical RK4 sub-steps
//! ([`crate::dynamics::rk4_step`] with step h / M), whose end points are the
//! constrained inter-sample points. The discrete Jacobians are those of the RK4 map
//! itself (chain rule through the four stages), so the linearisation is exact to
//! first order for the discrete model the controller predicts with.

use crate::dynamics::{rk4_step, Dynamics, MAX_INPUT, MAX_STATE};

const NN: usize = MAX_STATE * MAX_STATE;
const NM: usize = MAX_STATE * MAX_INPUT;

/// One RK4 step of length `dt` from (z, u) under the constant disturbance `w` (None: 0),
/// with ∂z⁺/∂z (n×n) and ∂z⁺/∂u (n×m), row-major. The state `out` equals
/// `rk4_step(model, z, u, w, dt)` bit for bit.
#[allow(clippy::too_many_arguments, reason = "the step's inputs and its three outputs")]
pub fn rk4_step_with_jacobians(
    model: &dyn Dynamics,
    z: &[f64],
    u: &[f64],
    w: Option<&[f64]>,
    dt: f64,
    out: &mut [f64],
    phi_z: &mut [f64],
    phi_u: &mut [f64],
) {
    let n = model.n_state();
    let m = model.n_input();
    rk4_step(model, z, u, w, dt, out);

    let mut k = [0.0; MAX_STATE];
    let mut zs = [0.0; MAX_STATE];
    let mut a = [0.0; NN];
    let mut b = [0.0; NM];
    // dk/dz and dk/du of the previous stage, and the running RK4 sums.
    let mut dkz = [0.0; NN];
    let mut dku = [0.0; NM];
    let mut sum_z = [0.0; NN];
    let mut sum_u = [0.0; NM];
    let mut tmp_z = [0.0; NN];
    let mut tmp_u = [0.0; NM];
    zs[..n].copy_from_slice(&z[..n]);
    let coef_stage = [0.0, 0.5, 0.5, 1.0];
    let weight = [1.0, 2.0, 2.0, 1.0];
    for stage in 0..4 {
        if stage > 0 {
            let c = coef_stage[stage] * dt;
            for i in 0..n {
                zs[i] = z[i] + c * k[i];
            }
            // d(stage point)/dz = I + c dk_prev/dz; d/du = c dk_prev/du
            for i in 0..n {
                for j in 0..n {
                    tmp_z[i * n + j] = c * dkz[i * n + j] + if i == j { 1.0 } else { 0.0 };
                }
                for j in 0..m {
                    tmp_u[i * m + j] = c * dku[i * m + j];
                }
            }
        } else {
            for i in 0..n {
                for j in 0..n {
                    tmp_z[i * n + j] = if i == j { 1.0 } else { 0.0 };
                }
                for j in 0..m {
                    tmp_u[i * m + j] = 0.0;
                }
            }
        }
        model.f(&zs[..n], u, &mut k[..n]);
        if let Some(w) = w {
            // the next stage point moves with w; the Jacobians of f do not see it
            let off = model.disturbance_offset();
            for (j, wj) in w.iter().enumerate() {
                k[off + j] += wj;
            }
        }
        model.jacobians(&zs[..n], u, &mut a[..n * n], &mut b[..n * m]);
        // dk/dz = A · d(stage point)/dz ; dk/du = A · d(stage point)/du + B, row by row
        // over the nonzeros of A (a rigid body's A is mostly zero): each entry adds its
        // nonzero terms in the order of l.
        for i in 0..n {
            let (dz_row, du_row) = (&mut dkz[i * n..(i + 1) * n], &mut dku[i * m..(i + 1) * m]);
            dz_row.iter_mut().for_each(|x| *x = 0.0);
            du_row.copy_from_slice(&b[i * m..(i + 1) * m]);
            for (l, &ail) in a[i * n..(i + 1) * n].iter().enumerate() {
                if ail == 0.0 {
                    continue;
                }
                for (d, t) in dz_row.iter_mut().zip(&tmp_z[l * n..(l + 1) * n]) {
                    *d += ail * t;
                }
                for (d, t) in du_row.iter_mut().zip(&tmp_u[l * m..(l + 1) * m]) {
                    *d += ail * t;
                }
            }
        }
        let w = weight[stage];
        for x in 0..n * n {
            sum_z[x] += w * dkz[x];
        }
        for x in 0..n * m {
            sum_u[x] += w * dku[x];
        }
    }
    for i in 0..n {
        for j in 0..n {
            phi_z[i * n + j] = dt / 6.0 * sum_z[i * n + j] + if i == j { 1.0 } else { 0.0 };
        }
        for j in 0..m {
            phi_u[i * m + j] = dt / 6.0 * sum_u[i * m + j];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::{RigidBody, Unicycle};

    fn fd_check(model: &dyn Dynamics, z: &[f64], u: &[f64], w: Option<&[f64]>, dt: f64) -> f64 {
        let n = model.n_state();
        let m = model.n_input();
        let mut out = vec![0.0; n];
        let mut pz = vec![0.0; n * n];
        let mut pu = vec![0.0; n * m];
        rk4_step_with_jacobians(model, z, u, w, dt, &mut out, &mut pz, &mut pu);
        let mut plain = vec![0.0; n];
        rk4_step(model, z, u, w, dt, &mut plain);
        assert_eq!(out, plain);
        let eps = 1e-6;
        let mut worst: f64 = 0.0;
        let (mut op, mut om) = (vec![0.0; n], vec![0.0; n]);
        for j in 0..n + m {
            let (mut zp, mut zm, mut up, mut um) = (z.to_vec(), z.to_vec(), u.to_vec(), u.to_vec());
            if j < n {
                zp[j] += eps;
                zm[j] -= eps;
            } else {
                up[j - n] += eps;
                um[j - n] -= eps;
            }
            rk4_step(model, &zp, &up, w, dt, &mut op);
            rk4_step(model, &zm, &um, w, dt, &mut om);
            for i in 0..n {
                let fd = (op[i] - om[i]) / (2.0 * eps);
                let an = if j < n { pz[i * n + j] } else { pu[i * m + j - n] };
                worst = worst.max((fd - an).abs());
            }
        }
        worst
    }

    #[test]
    fn rk4_jacobians_match_finite_differences_of_the_rk4_map() {
        // without and with a disturbance (the estimate's), which moves the stage points
        for (wu, wr) in [(None, None), (Some(&[0.05, -0.03, 0.2][..]), Some(&[0.1, -0.2, 0.3, 0.05, 0.0, -0.1][..]))] {
            assert!(fd_check(&Unicycle, &[0.3, -1.0, 0.9], &[7.0, -3.0], wu, 0.1) < 1e-7);
            let rb = RigidBody::solid_sphere(1.3, 0.5);
            let z = [0.1, 0.2, -0.3, 0.2, -0.4, 1.0, 0.5, -0.2, 0.1, 0.7, -0.3, 0.4];
            let u = [1.0, -2.0, 0.5, 0.1, 0.2, -0.3];
            assert!(fd_check(&rb, &z, &u, wr, 0.05) < 1e-6);
        }
    }
}
