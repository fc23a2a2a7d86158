//! The Newton (KKT) system of an interior-point step.
//!
//! With the NT scaling W, a step solves
//! P Δx + EᵀΔy + GᵀΔz = −r_x, EΔx = −r_y, GΔx + Δs = −r_z, λ∘(WΔz + W⁻¹Δs) = d_c.
//! Δs is eliminated through the linearised complementarity and Δz through W⁻², which
//! leaves the LQ problem with Hessian H = P + GᵀW⁻²G over the stages (formed here in
//! the pieces the slack elimination reads, and factored by the Riccati recursion).
//! Near the optimum H is rounded with W⁻² entries up to ~1e12, which loses the dual
//! residual; the directions are then refined on the unreduced system (`kkt_residual`,
//! `add_product`): refining the reduced LQ system does not recover it.
//!
//! At load, `place_hessian_terms` gives every pair of variables that a cost entry, a
//! nonnegative row or a cone couples its place in H's pieces, so that `hessian` sums
//! each entry in a fixed order without searching.

use super::cones::{w_apply, winv_apply, MAX_SOC};
use super::layout::{Data, Layout, QpRefusal};
use super::{inf_norm, reset, StageIpm};

/// Iterative-refinement corrections per Newton direction at most. A single correction
/// leaves the degenerate screened QPs at tolerance 1e-10 at AlmostSolved (6e-5, inside
/// an active trust-region bound: the cross-solver merit test of tests/mpc_guarantees.rs);
/// three reach Solved, and each one only runs while it pays ([`REFINE_MIN_REDUCTION`]).
const REFINE_STEPS: usize = 3;

/// A correction is kept up only while it at least halves the error of the Newton system
/// (dimensionless ratio): a correction that does less has hit the rounding floor of the
/// factored H, and more of them only cost solves.
const REFINE_MIN_REDUCTION: f64 = 0.5;

/// Newton directions are refined once the worst residual is within this factor of the
/// tolerance (dimensionless): farther out, the linear-solve error is far below the
/// residuals and refinement would only cost solves.
pub(super) const REFINE_NEAR: f64 = 1e4;

/// The Newton-system errors (dual, primal) below which a direction is not refined, as a
/// fraction of the convergence tolerances (dimensionless): a hundredth keeps the
/// linear-solve error out of the convergence test.
pub(super) const REFINE_BELOW: f64 = 0.01;

/// Right-hand sides, solutions and refinement state of the Newton system.
#[derive(Default)]
pub(super) struct Kkt {
    /// Gradient and dynamics offsets of the LQ problem handed to `riccati_solve`.
    pub(super) grad: Vec<f64>,
    pub(super) cvec: Vec<f64>,
    /// Right-hand side of a KKT solve and the saved first solution (refinement).
    pub(super) kx: Vec<f64>,
    pub(super) ky: Vec<f64>,
    pub(super) kz: Vec<f64>,
    pub(super) sx: Vec<f64>,
    pub(super) sy: Vec<f64>,
    pub(super) sz: Vec<f64>,
    /// Row-sized products: t3 = λ \ d_c (the cone right-hand side), G x or W²·; t4 =
    /// W(λ \ d_c).
    pub(super) t3: Vec<f64>,
    pub(super) t4: Vec<f64>,
    /// Newton-system errors (dual, primal) below which a direction is not refined.
    pub(super) refine_below: (f64, f64),
    /// Whether this iteration's directions are refined.
    pub(super) refine_now: bool,
}

impl Kkt {
    pub(super) fn size(&mut self, o: usize, n_eq: usize, m_rows: usize) {
        for v in [&mut self.t3, &mut self.t4, &mut self.kz, &mut self.sz] {
            reset(v, m_rows);
        }
        for v in [&mut self.grad, &mut self.kx, &mut self.sx] {
            reset(v, o);
        }
        for v in [&mut self.cvec, &mut self.ky, &mut self.sy] {
            reset(v, n_eq);
        }
    }

    pub(super) fn capacity(&self) -> usize {
        self.grad.capacity()
            + self.cvec.capacity()
            + self.kx.capacity()
            + self.ky.capacity()
            + self.kz.capacity()
            + self.sx.capacity()
            + self.sy.capacity()
            + self.sz.capacity()
            + self.t3.capacity()
            + self.t4.capacity()
    }
}

impl StageIpm {
    /// The Newton-system Hessian H = P + GᵀW⁻²G is only ever needed as the pieces the
    /// elimination reads: per stage the upper triangle of H_yy, per block the upper
    /// triangle of H_σσ and H_σy (no other pair of a stage's variables shares a row or
    /// a cost entry). They live side by side in `hq` (H_yy at hroff, H_σσ at
    /// hq_ss + lsig_off, H_σy at hq_sy + tsig_off), and every pair a cost entry, a
    /// nonnegative row or a cone contributes to gets its place in `hq` here, once,
    /// instead of a dense (nx+nv)² stage Hessian per iteration.
    pub(super) fn place_hessian_terms(&mut self) -> Result<(), QpRefusal> {
        let (lay, data) = (&mut self.lay, &mut self.data);
        let (ns, o) = (lay.n_stages, lay.dim);
        lay.sig_pos.clear();
        lay.sig_pos.resize(o, (usize::MAX, 0));
        for k in 0..ns {
            for bi in lay.blk_ptr[k]..lay.blk_ptr[k + 1] {
                let (st, len) = lay.blk[bi];
                for a in 0..len {
                    lay.sig_pos[lay.sig_idx[st + a]] = (bi, a);
                }
            }
        }
        let n_hq = lay.hq_sy + self.fac.tsig.len();
        reset(&mut data.hq0, n_hq);
        reset(&mut self.fac.hq, n_hq);
        for k in 0..ns {
            let sd = lay.nx[k] + lay.nv[k];
            for i in 0..sd {
                for j in i..sd {
                    let h = data.h0[lay.hoff[k] + i * sd + j];
                    if h != 0.0 {
                        let Some(t) = lay.hq_target(k, i, j) else { return Err(QpRefusal::SlackBlocks { stage: k }) };
                        data.hq0[t] += h;
                    }
                }
            }
        }
        lay.row_tgt.clear();
        for r in 0..lay.n_lin {
            let k = lay.row_stage[r];
            let o = lay.off[k];
            let (p0, p1) = (data.g_ptr[r], data.g_ptr[r + 1]);
            for a in p0..p1 {
                for bb in a..p1 {
                    let Some(t) = lay.hq_target(k, data.g_col[a] - o, data.g_col[bb] - o) else {
                        return Err(QpRefusal::SlackBlocks { stage: k });
                    };
                    lay.row_tgt.push(t);
                }
            }
        }
        lay.hq_ptr.clear();
        lay.hq_ptr.resize(n_hq + 1, 0);
        for &t in &lay.row_tgt {
            lay.hq_ptr[t + 1] += 1;
        }
        for t in 0..n_hq {
            lay.hq_ptr[t + 1] += lay.hq_ptr[t];
        }
        data.hq_terms.clear();
        data.hq_terms.resize(lay.row_tgt.len(), (0, 0.0, 0.0));
        {
            // fill in row order (uf as the per-place cursor)
            let uf = &mut self.work.uf;
            uf.clear();
            uf.extend_from_slice(&lay.hq_ptr[..n_hq]);
            let mut p = 0;
            for r in 0..lay.n_lin {
                let (p0, p1) = (data.g_ptr[r], data.g_ptr[r + 1]);
                for a in p0..p1 {
                    for bb in a..p1 {
                        let t = lay.row_tgt[p];
                        data.hq_terms[uf[t]] = (r, data.g_val[a], data.g_val[bb]);
                        uf[t] += 1;
                        p += 1;
                    }
                }
            }
        }
        lay.cone_tgt.clear();
        lay.cone_toff.clear();
        for c in 0..lay.socs.len() {
            let sc = lay.socs[c];
            lay.cone_toff.push(lay.cone_tgt.len());
            for a in 0..sc.nc {
                for bb in a..sc.nc {
                    let (la, lb) = (lay.gcols[sc.coff + a], lay.gcols[sc.coff + bb]);
                    let Some(t) = lay.hq_target(sc.stage, la, lb) else {
                        return Err(QpRefusal::SlackBlocks { stage: sc.stage });
                    };
                    lay.cone_tgt.push(t);
                }
            }
        }
        Ok(())
    }

    /// Stage Hessians H0_k + G_kᵀW_k⁻²G_k and the Riccati factorization. False when a
    /// reduced Hessian is not positive definite.
    pub(super) fn factor(&mut self) -> bool {
        self.hessian();
        self.eliminate_separable() && self.riccati_factor()
    }

    /// hq = P + Σ (z/s) g gᵀ over the nonnegative rows + (W⁻¹G_c)ᵀ(W⁻¹G_c) over the
    /// cones, in the pieces of `hq` (upper triangles), each entry summed in the order of
    /// the dense stage Hessian it replaces.
    fn hessian(&mut self) {
        let (lay, data, nt) = (&self.lay, &self.data, &self.nt);
        let hq = &mut self.fac.hq[..];
        for (t, h) in hq.iter_mut().enumerate() {
            let mut acc = data.hq0[t];
            for &(r, ga, gb) in &data.hq_terms[lay.hq_ptr[t]..lay.hq_ptr[t + 1]] {
                acc += nt.wlin[r] * ga * gb;
            }
            *h = acc;
        }
        for (c, sc) in lay.socs.iter().enumerate() {
            let (d, nc) = (sc.dim, sc.nc);
            let g = &data.gdense[sc.goff..sc.goff + d * nc];
            let v = &nt.wv[sc.start..sc.start + d];
            let ie = 1.0 / nt.weta[c];
            // tm = (W⁻¹G)ᵀ (nc × d, so that the Gram products below read rows), column j
            // of G mapped as `winv_apply` does
            let tm = &mut self.work.tm[..nc * d];
            for (j, out) in tm.chunks_exact_mut(d).enumerate() {
                let mut v1x1 = 0.0;
                for i in 1..d {
                    v1x1 += v[i] * g[i * nc + j];
                }
                let cj = 2.0 * (v[0] * g[j] - v1x1) * ie;
                out[0] = cj * v[0] - g[j] * ie;
                for i in 1..d {
                    out[i] = g[i * nc + j] * ie - cj * v[i];
                }
            }
            let mut tgt = lay.cone_tgt[lay.cone_toff[c]..].iter();
            for a in 0..nc {
                let ta = &tm[a * d..(a + 1) * d];
                for (tb, &t) in tm[a * d..].chunks_exact(d).zip(&mut tgt) {
                    let mut acc = 0.0;
                    for (x, y) in ta.iter().zip(tb) {
                        acc += x * y;
                    }
                    hq[t] += acc;
                }
            }
        }
    }

    /// t3 = G x (`use_x`) or G dx.
    pub(super) fn mul_g(&mut self, use_x: bool) {
        let data = &self.data;
        let v = if use_x { &self.it.x } else { &self.it.dx };
        for (r, t) in self.kkt.t3.iter_mut().enumerate() {
            let (p0, p1) = (data.g_ptr[r], data.g_ptr[r + 1]);
            let mut acc = 0.0;
            for (&c, &g) in data.g_col[p0..p1].iter().zip(&data.g_val[p0..p1]) {
                acc += g * v[c];
            }
            *t = acc;
        }
    }

    /// The cone part of the right-hand side: t3 = λ \ d_c with
    /// d_c = −λ∘λ (affine) or −λ∘λ − (W⁻¹Δs_a)∘(WΔz_a) + σμe (combined).
    pub(super) fn cone_rhs(&mut self, sigma: f64, mu: f64, combined: bool) {
        let (nt, it, t3) = (&self.nt, &self.it, &mut self.kkt.t3);
        let nl = self.lay.n_lin;
        if combined {
            let lin = t3[..nl].iter_mut().zip(&nt.lam).zip(&nt.wroot).zip(it.dsa.iter().zip(&it.dza));
            for (((t, &l), &ws), (&dsa, &dza)) in lin {
                // ws = sqrt(z/s) = W⁻¹
                let (a, b) = (dsa * ws, dza / ws);
                *t = (-l * l + (-a * b + sigma * mu)) / l;
            }
        } else {
            for (t, &l) in t3[..nl].iter_mut().zip(&nt.lam) {
                *t = -l * l / l;
            }
        }
        let mut u = [0.0; MAX_SOC];
        let mut v = [0.0; MAX_SOC];
        let mut dcv = [0.0; MAX_SOC];
        for c in 0..self.lay.socs.len() {
            let sc = self.lay.socs[c];
            let d = sc.dim;
            let lam = &nt.lam[sc.start..sc.start + d];
            // λ∘λ
            let ll0: f64 = lam.iter().map(|x| x * x).sum();
            dcv[0] = -ll0;
            for i in 1..d {
                dcv[i] = -2.0 * lam[0] * lam[i];
            }
            if combined {
                let (wv, eta) = (&nt.wv[sc.start..sc.start + d], nt.weta[c]);
                winv_apply(wv, eta, &it.dsa[sc.start..sc.start + d], &mut u[..d]);
                w_apply(wv, eta, &it.dza[sc.start..sc.start + d], &mut v[..d]);
                let uv0: f64 = (0..d).map(|i| u[i] * v[i]).sum();
                dcv[0] -= uv0;
                for i in 1..d {
                    dcv[i] -= u[0] * v[i] + v[0] * u[i];
                }
                dcv[0] += sigma * mu;
            }
            // λ \ d_c
            let det = super::cones::soc_det(lam);
            let l1r1: f64 = (1..d).map(|i| lam[i] * dcv[i]).sum();
            let u0 = (lam[0] * dcv[0] - l1r1) / det;
            t3[sc.start] = u0;
            for i in 1..d {
                t3[sc.start + i] = (dcv[i] - u0 * lam[i]) / lam[0];
            }
        }
    }

    /// The Newton direction for the full residuals (in both the affine and the combined
    /// step, as in CVXOPT's coneqp) and the cone right-hand side in t3 (λ \ d_c):
    /// ξ = r_z + W(λ\d_c); LQ solve with H = P + GᵀW⁻²G, gradient r_x + GᵀW⁻²ξ and
    /// dynamics −r_y; then Δz = W⁻²(GΔx + ξ) and
    /// Δs = W(λ\d_c) − W²Δz (the linearised complementarity, exactly).
    pub(super) fn direction(&mut self) {
        // wl = W(λ\d_c) in t4.
        let (nt, kkt) = (&self.nt, &mut self.kkt);
        for ((t4, t3), wr) in kkt.t4.iter_mut().zip(&kkt.t3).zip(&nt.wroot) {
            // W = sqrt(s/z) = 1/sqrt(wlin)
            *t4 = t3 / wr;
        }
        for c in 0..self.lay.socs.len() {
            let sc = self.lay.socs[c];
            let d = sc.dim;
            let (wv, eta) = (&nt.wv[sc.start..sc.start + d], nt.weta[c]);
            w_apply(wv, eta, &kkt.t3[sc.start..sc.start + d], &mut kkt.t4[sc.start..sc.start + d]);
        }
        let it = &self.it;
        kkt.kx.copy_from_slice(&it.rx);
        kkt.ky.copy_from_slice(&it.ry);
        for ((kz, rz), t4) in kkt.kz.iter_mut().zip(&it.rz).zip(&kkt.t4) {
            *kz = rz + t4;
        }
        self.solve_kkt();
        // Iterative refinement on the unreduced system: H = P + GᵀW⁻²G is formed in
        // floating point with W⁻² entries up to ~1e12 near the optimum, and the dual
        // residual is what that rounding loses (as in CVXOPT's coneqp for SOCPs). Only in
        // the last iterations (residuals within REFINE_NEAR of the tolerance), and only
        // when the first solve's error is not far below the tolerance.
        if !self.kkt.refine_now {
            self.apply_wsq(true);
            for ((ds, t4), t3) in self.it.ds.iter_mut().zip(&self.kkt.t4).zip(&self.kkt.t3) {
                *ds = t4 - t3;
            }
            return;
        }
        let (dtol, ptol) = self.kkt.refine_below;
        let mut last = f64::INFINITY;
        for _ in 0..REFINE_STEPS {
            let (it, kkt) = (&self.it, &mut self.kkt);
            kkt.sx.copy_from_slice(&it.dx);
            kkt.sy.copy_from_slice(&it.dy);
            kkt.sz.copy_from_slice(&it.dz);
            self.kkt_residual();
            let kkt = &self.kkt;
            let (de, pe) = (inf_norm(&kkt.kx), inf_norm(&kkt.ky).max(inf_norm(&kkt.kz)));
            // stop when accurate, or when a correction no longer reduces the error
            let err = (de / dtol).max(pe / ptol);
            if err <= 1.0 || err >= REFINE_MIN_REDUCTION * last {
                break;
            }
            last = err;
            self.solve_kkt();
            let (it, kkt) = (&mut self.it, &self.kkt);
            for (d, s) in [(&mut it.dx, &kkt.sx), (&mut it.dy, &kkt.sy), (&mut it.dz, &kkt.sz)] {
                for (d, s) in d.iter_mut().zip(s) {
                    *d += s;
                }
            }
        }
        // Δs = wl − W²Δz
        self.apply_wsq(true);
        for ((ds, t4), t3) in self.it.ds.iter_mut().zip(&self.kkt.t4).zip(&self.kkt.t3) {
            *ds = t4 - t3;
        }
    }

    /// Solve P Δx + EᵀΔy + GᵀΔz = −kx, EΔx = −ky, GΔx − W²Δz = −kz into dx, dy, dz:
    /// Δz = W⁻²(GΔx + kz), and the LQ problem with H = P + GᵀW⁻²G, gradient
    /// kx + GᵀW⁻²kz and dynamics −ky gives Δx, Δy.
    fn solve_kkt(&mut self) {
        self.it.ds.copy_from_slice(&self.kkt.kz);
        self.apply_wsq_inv_ds_into_dz();
        let n_eq = self.n_eq();
        let (data, it, kkt) = (&self.data, &self.it, &mut self.kkt);
        for (j, (g, &kx)) in kkt.grad.iter_mut().zip(&kkt.kx).enumerate() {
            let mut acc = kx;
            for &(r, v) in &data.gt_entry[data.gt_ptr[j]..data.gt_ptr[j + 1]] {
                acc += v * it.dz[r];
            }
            *g = acc;
        }
        for j in 0..n_eq {
            kkt.cvec[j] = -kkt.ky[j];
        }
        self.riccati_solve();
        self.mul_g(false);
        for ((ds, t3), kz) in self.it.ds.iter_mut().zip(&self.kkt.t3).zip(&self.kkt.kz) {
            *ds = t3 + kz;
        }
        self.apply_wsq_inv_ds_into_dz();
    }

    /// The residual of the unreduced Newton system at (sx, sy, sz), as the right-hand
    /// side (kx, ky, kz) of the correction: kx = P sx + Eᵀsy + Gᵀsz + r_x,
    /// ky = E sx + r_y, kz = G sx − W² sz + (r_z + wl).
    fn kkt_residual(&mut self) {
        self.apply_wsq(false);
        let (it, kkt) = (&self.it, &mut self.kkt);
        kkt.kx.copy_from_slice(&it.rx);
        kkt.ky.copy_from_slice(&it.ry);
        for r in 0..self.data.g_h.len() {
            kkt.kz[r] = it.rz[r] + kkt.t4[r] - kkt.t3[r];
        }
        add_product(&self.lay, &self.data, &kkt.sx, &kkt.sy, &kkt.sz, &mut kkt.kx, &mut kkt.ky, &mut kkt.kz);
    }
}

impl Layout {
    /// Place in `hq` of the (i, j) entry (stage-local, i ≤ j) of stage k's Hessian; None
    /// for two separable variables of different blocks (no row or cost entry couples them).
    #[inline]
    fn hq_target(&self, k: usize, i: usize, j: usize) -> Option<usize> {
        let ny = self.nx[k] + self.nb[k];
        let o = self.off[k];
        if j < ny {
            return Some(self.hroff[k] + i * ny + j);
        }
        let (bj, pj) = self.sig_pos[o + j];
        if i < ny {
            return Some(self.hq_sy + self.tsig_off[bj] + pj * ny + i);
        }
        let (bi, pi) = self.sig_pos[o + i];
        (bi == bj).then(|| self.hq_ss + self.lsig_off[bj] + pi * self.blk[bj].1 + pj)
    }
}

/// out_x += P x + Eᵀy + Gᵀz, out_y += E x (E x = x_{k+1} − A x_k − B v_k), out_z += G x.
#[allow(clippy::too_many_arguments, reason = "three input and three output blocks, each borrowed separately")]
pub(super) fn add_product(
    lay: &Layout,
    data: &Data,
    x: &[f64],
    y: &[f64],
    z: &[f64],
    out_x: &mut [f64],
    out_y: &mut [f64],
    out_z: &mut [f64],
) {
    let ns = lay.nx.len();
    for (i, ox) in out_x.iter_mut().enumerate() {
        let (p0, p1) = (data.p_ptr[i], data.p_ptr[i + 1]);
        let mut acc = 0.0;
        for (&j, &h) in data.p_col[p0..p1].iter().zip(&data.p_val[p0..p1]) {
            acc += h * x[j];
        }
        *ox += acc;
    }
    // The dynamics rows over the nonzeros of D_k = [A_k B_k] (column j of D_k is
    // variable off[k] + j).
    let mut e = 0;
    for k in 0..ns - 1 {
        let nx1 = lay.nx[k + 1];
        let (ok, o1) = (lay.off[k], lay.off[k + 1]);
        let rows = &data.d_ptr[lay.drow[k]..][..nx1 + 1];
        for i in 0..nx1 {
            let yi = y[e + i];
            let mut acc = x[o1 + i];
            out_x[o1 + i] += yi;
            for &(j, d) in &data.d_nz[rows[i]..rows[i + 1]] {
                acc -= d * x[ok + j];
                out_x[ok + j] -= d * yi;
            }
            out_y[e + i] += acc;
        }
        e += nx1;
    }
    for (r, oz) in out_z.iter_mut().enumerate() {
        let (p0, p1) = (data.g_ptr[r], data.g_ptr[r + 1]);
        let mut acc = 0.0;
        for (&c, &g) in data.g_col[p0..p1].iter().zip(&data.g_val[p0..p1]) {
            acc += g * x[c];
        }
        *oz += acc;
    }
    for (j, ox) in out_x.iter_mut().enumerate() {
        let mut acc = *ox;
        for &(r, g) in &data.gt_entry[data.gt_ptr[j]..data.gt_ptr[j + 1]] {
            acc += g * z[r];
        }
        *ox = acc;
    }
}
