//! The cones' side of the interior-point method: Nesterov–Todd scaling of the
//! nonnegative rows and the second-order cones ([`Scaling`]), W, W⁻¹, W² and W⁻²
//! applied in factored form, the step length to the cone boundary, the interior and
//! determinant tests, and the shift of the starting point into the cone.
//!
//! W, W⁻¹, W² and W⁻² are never formed as dense matrices: near the cone boundary
//! cond(W) = (v₀ + ‖v₁‖)², and a dense W²·W⁻² ≠ I breaks the Newton equations. A cone's
//! W = η(2vvᵀ − J) is applied from v and η.

use super::layout::Soc;
use super::StageIpm;

/// Largest second-order cone handled (rows): the cone kernels work on stack buffers of
/// this size. The largest cone the DNMPC builds is the 6-DOF terminal cone of 13 rows.
pub(super) const MAX_SOC: usize = 16;

/// Step lengths are capped at this (dimensionless) when no cone boundary lies along the
/// direction, so that the caller's products stay finite.
const STEP_CAP: f64 = 1e30;

/// The starting point is shifted into the cone unless it is already this far inside
/// (smallest eigenvalue above this margin, in the units of s and z).
const SHIFT_MARGIN: f64 = 1e-8;

/// |a| below this counts as a = 0 in the step length's quadratic a α² + 2b α + c (then
/// the boundary crossing is the linear equation's root).
const QUADRATIC_ZERO: f64 = 1e-300;

/// The NT scaling at the current iterate.
#[derive(Default)]
pub(super) struct Scaling {
    /// Nonnegative rows: z/s (W⁻²) and its square root (W⁻¹).
    pub(super) wlin: Vec<f64>,
    pub(super) wroot: Vec<f64>,
    /// Cones: W = η(2vvᵀ − J), applied in this factored form. v is stored per row (like
    /// s and z), η per cone.
    pub(super) wv: Vec<f64>,
    pub(super) weta: Vec<f64>,
    /// The scaled point λ = W z = W⁻¹ s.
    pub(super) lam: Vec<f64>,
}

impl Scaling {
    pub(super) fn size(&mut self, n_lin: usize, m_rows: usize, n_socs: usize) {
        super::reset(&mut self.lam, m_rows);
        super::reset(&mut self.wlin, n_lin);
        super::reset(&mut self.wroot, n_lin);
        super::reset(&mut self.wv, m_rows);
        super::reset(&mut self.weta, n_socs);
    }

    pub(super) fn capacity(&self) -> usize {
        self.wlin.capacity() + self.wroot.capacity() + self.wv.capacity() + self.weta.capacity() + self.lam.capacity()
    }
}

impl StageIpm {
    pub(super) fn set_identity_scaling(&mut self) {
        let nt = &mut self.nt;
        nt.wlin.iter_mut().for_each(|w| *w = 1.0);
        nt.wroot.iter_mut().for_each(|w| *w = 1.0);
        for c in 0..self.lay.socs.len() {
            let sc = self.lay.socs[c];
            nt.weta[c] = 1.0;
            for i in 0..sc.dim {
                nt.wv[sc.start + i] = if i == 0 { 1.0 } else { 0.0 };
            }
        }
        for r in 0..nt.lam.len() {
            nt.lam[r] = 1.0;
        }
    }

    /// Nesterov–Todd scaling at (s, z): nonnegative rows W² = s/z; cones
    /// W = η(2vvᵀ − J) with W z = W⁻¹ s = λ. False when (s, z) is not interior.
    pub(super) fn update_scaling(&mut self) -> bool {
        let (it, nt) = (&self.it, &mut self.nt);
        let nl = self.lay.n_lin;
        let lin = it.s[..nl].iter().zip(&it.z[..nl]).zip(nt.wlin.iter_mut().zip(&mut nt.wroot)).zip(&mut nt.lam);
        for (((&s, &z), (wl, wr)), l) in lin {
            if !(s > 0.0 && z > 0.0) {
                return false;
            }
            *wl = z / s;
            *wr = (z / s).sqrt();
            *l = (s * z).sqrt();
        }
        for c in 0..self.lay.socs.len() {
            let sc = self.lay.socs[c];
            let d = sc.dim;
            let s = &it.s[sc.start..sc.start + d];
            let z = &it.z[sc.start..sc.start + d];
            let sjs = soc_det(s);
            let zjz = soc_det(z);
            if !(sjs > 0.0 && zjz > 0.0 && s[0] > 0.0 && z[0] > 0.0) {
                return false;
            }
            let (sn, zn) = (sjs.sqrt(), zjz.sqrt());
            // the normalised s̄ = s/√(sᵀJs), z̄ = z/√(zᵀJz), each divided once
            let (mut sb, mut zb) = ([0.0; MAX_SOC], [0.0; MAX_SOC]);
            let mut dot = 0.0;
            for i in 0..d {
                (sb[i], zb[i]) = (s[i] / sn, z[i] / zn);
                dot += sb[i] * zb[i];
            }
            let gamma = ((1.0 + dot) / 2.0).sqrt();
            let eta = (sjs / zjz).sqrt().sqrt();
            // w̄ = (s̄ + J z̄) / (2γ), then v = (w̄ + e)/√(2(w̄₀ + 1)), the square root of
            // the scaling point's quadratic representation (vᵀJv = 1).
            let v = &mut nt.wv[sc.start..sc.start + d];
            v[0] = (sb[0] + zb[0]) / (2.0 * gamma);
            for i in 1..d {
                v[i] = (sb[i] - zb[i]) / (2.0 * gamma);
            }
            let vs = (2.0 * (v[0] + 1.0)).sqrt();
            v[0] += 1.0;
            for x in v.iter_mut() {
                *x /= vs;
            }
            nt.weta[c] = eta;
            // λ = W z
            w_apply(v, eta, z, &mut nt.lam[sc.start..sc.start + d]);
        }
        true
    }

    /// t3 = W² dz (`from_dz`) or W² sz.
    pub(super) fn apply_wsq(&mut self, from_dz: bool) {
        let (nt, kkt) = (&self.nt, &mut self.kkt);
        let v = if from_dz { &self.it.dz } else { &kkt.sz };
        for ((t, x), w) in kkt.t3.iter_mut().zip(v).zip(&nt.wlin) {
            *t = x / w;
        }
        let mut tmp = [0.0; MAX_SOC];
        for c in 0..self.lay.socs.len() {
            let sc = self.lay.socs[c];
            let d = sc.dim;
            let (wv, eta) = (&nt.wv[sc.start..sc.start + d], nt.weta[c]);
            w_apply(wv, eta, &v[sc.start..sc.start + d], &mut tmp[..d]);
            w_apply(wv, eta, &tmp[..d], &mut kkt.t3[sc.start..sc.start + d]);
        }
    }

    /// dz = W⁻² ds.
    pub(super) fn apply_wsq_inv_ds_into_dz(&mut self) {
        let (nt, it) = (&self.nt, &mut self.it);
        for ((dz, w), ds) in it.dz.iter_mut().zip(&nt.wlin).zip(&it.ds) {
            *dz = w * ds;
        }
        for c in 0..self.lay.socs.len() {
            let sc = self.lay.socs[c];
            let d = sc.dim;
            let (wv, eta) = (&nt.wv[sc.start..sc.start + d], nt.weta[c]);
            let mut tmp = [0.0; MAX_SOC];
            winv_apply(wv, eta, &it.ds[sc.start..sc.start + d], &mut tmp[..d]);
            winv_apply(wv, eta, &tmp[..d], &mut it.dz[sc.start..sc.start + d]);
        }
    }

    /// s + αΔs and z + αΔz strictly inside the cone.
    pub(super) fn interior_after(&self, alpha: f64) -> bool {
        let it = &self.it;
        let nl = self.lay.n_lin;
        let lin = it.s[..nl].iter().zip(&it.ds).zip(it.z.iter().zip(&it.dz));
        for ((s, ds), (z, dz)) in lin {
            if !(s + alpha * ds > 0.0 && z + alpha * dz > 0.0) {
                return false;
            }
        }
        let mut buf = [0.0; MAX_SOC];
        for sc in &self.lay.socs {
            let d = sc.dim;
            for (v, dv) in [(&it.s, &it.ds), (&it.z, &it.dz)] {
                for i in 0..d {
                    buf[i] = v[sc.start + i] + alpha * dv[sc.start + i];
                }
                if !soc_interior(&buf[..d]) {
                    return false;
                }
            }
        }
        true
    }

    /// Largest α with s + αΔs and z + αΔz in the cone (∞ capped at [`STEP_CAP`]).
    pub(super) fn step_length(&self, ds: &[f64], dz: &[f64]) -> f64 {
        let it = &self.it;
        let mut alpha = f64::INFINITY;
        let nl = self.lay.n_lin;
        for ((s, &ds), (z, &dz)) in it.s[..nl].iter().zip(ds).zip(it.z.iter().zip(dz)) {
            if ds < 0.0 {
                alpha = alpha.min(-s / ds);
            }
            if dz < 0.0 {
                alpha = alpha.min(-z / dz);
            }
        }
        for sc in &self.lay.socs {
            let rg = sc.start..sc.start + sc.dim;
            alpha = alpha.min(soc_step(&it.s[rg.clone()], &ds[rg.clone()]));
            alpha = alpha.min(soc_step(&it.z[rg.clone()], &dz[rg]));
        }
        alpha.min(STEP_CAP)
    }
}

/// Shift v into the interior: v + (1 + α)e where α = −(smallest eigenvalue), unless v is
/// already [`SHIFT_MARGIN`] inside (CVXOPT's coneqp start).
pub(super) fn shift_into_cone(v: &mut [f64], n_lin: usize, socs: &[Soc]) {
    let mut alpha = f64::NEG_INFINITY;
    for &x in &v[..n_lin] {
        alpha = alpha.max(-x);
    }
    for sc in socs {
        let x = &v[sc.start..sc.start + sc.dim];
        let nrm = x[1..].iter().map(|a| a * a).sum::<f64>().sqrt();
        alpha = alpha.max(nrm - x[0]);
    }
    if alpha >= -SHIFT_MARGIN {
        let shift = 1.0 + alpha.max(0.0);
        for x in &mut v[..n_lin] {
            *x += shift;
        }
        for sc in socs {
            v[sc.start] += shift;
        }
    }
}

// The cone kernels below run a few times per cone and Newton solve on 3-dimensional
// cones mostly: inlined, with that case in straight-line code (the same sums in the same
// order as the general loops, so the same results).

/// out = W x with W = η(2vvᵀ − J).
#[inline]
pub(super) fn w_apply(v: &[f64], eta: f64, x: &[f64], out: &mut [f64]) {
    if let ([v0, v1, v2], [x0, x1, x2], [o0, o1, o2]) = (v, x, &mut *out) {
        let vx = v0 * x0 + v1 * x1 + v2 * x2;
        *o0 = eta * (2.0 * v0 * vx - x0);
        *o1 = eta * (2.0 * v1 * vx + x1);
        *o2 = eta * (2.0 * v2 * vx + x2);
        return;
    }
    let vx: f64 = v.iter().zip(x).map(|(a, b)| a * b).sum();
    out[0] = eta * (2.0 * v[0] * vx - x[0]);
    for i in 1..v.len() {
        out[i] = eta * (2.0 * v[i] * vx + x[i]);
    }
}

/// out = W⁻¹ x = η⁻¹(2Jv(Jv)ᵀ − J) x.
#[inline]
pub(super) fn winv_apply(v: &[f64], eta: f64, x: &[f64], out: &mut [f64]) {
    if let ([v0, v1, v2], [x0, x1, x2], [o0, o1, o2]) = (v, x, &mut *out) {
        let jvx = v0 * x0 - (v1 * x1 + v2 * x2);
        let ie = 1.0 / eta;
        let c = 2.0 * jvx * ie;
        *o0 = c * v0 - x0 * ie;
        *o1 = x1 * ie - c * v1;
        *o2 = x2 * ie - c * v2;
        return;
    }
    let jvx: f64 = v[0] * x[0] - v[1..].iter().zip(&x[1..]).map(|(a, b)| a * b).sum::<f64>();
    let ie = 1.0 / eta;
    let c = 2.0 * jvx * ie;
    out[0] = c * v[0] - x[0] * ie;
    for i in 1..v.len() {
        out[i] = x[i] * ie - c * v[i];
    }
}

/// x₀² − ‖x₁‖² as (x₀ − ‖x₁‖)(x₀ + ‖x₁‖), without the cancellation near the boundary.
#[inline]
pub(super) fn soc_det(x: &[f64]) -> f64 {
    let r = soc_norm1(x);
    (x[0] - r) * (x[0] + r)
}

/// x strictly inside the second-order cone.
#[inline]
fn soc_interior(x: &[f64]) -> bool {
    let r = soc_norm1(x);
    x[0] - r > 0.0
}

/// ‖x₁‖ (x = (x₀, x₁)).
#[inline]
fn soc_norm1(x: &[f64]) -> f64 {
    if let [_, x1, x2] = x {
        return (x1 * x1 + x2 * x2).sqrt();
    }
    x[1..].iter().map(|v| v * v).sum::<f64>().sqrt()
}

/// Largest α ≥ 0 with x + αd in the second-order cone (x interior).
#[inline]
fn soc_step(x: &[f64], d: &[f64]) -> f64 {
    let (a, b) = if let ([x0, x1, x2], [d0, d1, d2]) = (x, d) {
        (d0 * d0 - (d1 * d1 + d2 * d2), x0 * d0 - (x1 * d1 + x2 * d2))
    } else {
        (
            d[0] * d[0] - d[1..].iter().map(|v| v * v).sum::<f64>(),
            x[0] * d[0] - x[1..].iter().zip(&d[1..]).map(|(p, q)| p * q).sum::<f64>(),
        )
    };
    let c = soc_det(x).max(0.0);
    // also the x0 + α d0 ≥ 0 branch
    let lin = if d[0] < 0.0 { -x[0] / d[0] } else { f64::INFINITY };
    let disc = b * b - a * c;
    let root = if a.abs() < QUADRATIC_ZERO {
        if b < 0.0 {
            -c / (2.0 * b)
        } else {
            f64::INFINITY
        }
    } else if disc < 0.0 {
        // no crossing (a > 0)
        f64::INFINITY
    } else if a > 0.0 && b >= 0.0 {
        f64::INFINITY
    } else {
        let den = -b + disc.sqrt();
        if den > 0.0 {
            c / den
        } else {
            0.0
        }
    };
    root.min(lin).max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nt_scaling_maps_z_and_s_to_the_same_point() {
        let mut ipm = StageIpm::default();
        ipm.lay.n_lin = 0;
        ipm.lay.socs.push(Soc { start: 0, dim: 3, stage: 0, goff: 0, coff: 0, nc: 0 });
        ipm.it.s = vec![2.0, 0.5, -0.7];
        ipm.it.z = vec![1.5, -0.3, 0.9];
        ipm.nt.lam = vec![0.0; 3];
        ipm.nt.wv = vec![0.0; 3];
        ipm.nt.weta = vec![0.0; 1];
        assert!(ipm.update_scaling());
        let (v, eta) = (&ipm.nt.wv, ipm.nt.weta[0]);
        let (mut wz, mut wis, mut back) = ([0.0; 3], [0.0; 3], [0.0; 3]);
        w_apply(v, eta, &ipm.it.z, &mut wz);
        winv_apply(v, eta, &ipm.it.s, &mut wis);
        for i in 0..3 {
            assert!((wz[i] - wis[i]).abs() < 1e-12, "{wz:?} vs {wis:?}");
            assert!((wz[i] - ipm.nt.lam[i]).abs() < 1e-12);
        }
        // W⁻¹(W x) = x
        let x = [0.3, -1.2, 2.5];
        w_apply(v, eta, &x, &mut wz);
        winv_apply(v, eta, &wz, &mut back);
        for i in 0..3 {
            assert!((back[i] - x[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn soc_step_stops_on_the_boundary() {
        let x = [2.0, 0.0, 0.0];
        let d = [0.0, 1.0, 0.0];
        assert!((soc_step(&x, &d) - 2.0).abs() < 1e-12);
        let d = [1.0, 0.5, 0.0];
        assert_eq!(soc_step(&x, &d), f64::INFINITY);
        let d = [-1.0, 0.0, 0.0];
        assert!((soc_step(&x, &d) - 2.0).abs() < 1e-12);
    }
}
