//! The equality-constrained LQ problem of a Newton step, solved over the stages.
//!
//! The separable variables (the slacks: controls beyond the inputs, in blocks that share
//! a row or a cost entry) are eliminated first, block by block, leaving per stage the
//! reduced Hessian over y = (x, u): H_yy − H_yσ H_σσ⁻¹ H_σy. A backward Riccati
//! recursion over those (controls: the inputs) factors the LQ problem
//! ([`Factors`]); `riccati_solve` then runs the backward pass for the gradient and the
//! forward pass for the step, recovering the slacks and the dynamics multipliers. Both
//! cost O(N (n + m)³) instead of a sparse LDLᵀ of the whole KKT matrix.
//!
//! At load, `find_separable_blocks` groups the slacks (union-find over shared rows,
//! cones and cost entries) and `size_riccati` sizes the factors.

use super::cones::MAX_SOC;
use super::layout::Layout;
use super::{reset, StageIpm};
use crate::linalg::{chol_solve, chol_solve_rows, cholesky_regularised, invert_spd};

/// Added to the diagonal of every slack block H_σσ and every input block Q_uu before
/// they are factored (in the units of the Hessian, whose entries here are O(1) to
/// ~1e12): a slack or input without curvature (a linear penalty, a row whose W⁻² is
/// still tiny) then has a factor instead of a zero pivot, far below anything that moves
/// the solution at the tolerances used (1e-7 and tighter).
const PIVOT_SHIFT: f64 = 1e-11;

/// The factorization of a Newton step's LQ problem, valid until the next `factor`.
#[derive(Default)]
pub(super) struct Factors {
    /// The pieces of H = P + GᵀW⁻²G the elimination needs (layout in `Layout`): reduced
    /// stage Hessians over y = (x, u) (upper triangles until `eliminate_separable`),
    /// then per block H_σσ (upper triangle) and H_σy.
    pub(super) hq: Vec<f64>,
    /// Per block: H_σσ⁻¹ (len², explicit: the blocks have 1 or 2 rows) and
    /// T = H_σσ⁻¹ H_σy (len × ny).
    pub(super) lsig: Vec<f64>,
    pub(super) tsig: Vec<f64>,
    /// Per stage: the cost-to-go Hessian P_k (nx²), the feedback K_k = −Q_uu⁻¹Q_ux
    /// (nb × nx) and the Cholesky factor of Q_uu (nb², lower, 1/L_ii on the diagonal).
    pub(super) pk: Vec<f64>,
    pub(super) kk: Vec<f64>,
    pub(super) lvv: Vec<f64>,
}

impl Factors {
    pub(super) fn capacity(&self) -> usize {
        self.hq.capacity()
            + self.lsig.capacity()
            + self.tsig.capacity()
            + self.pk.capacity()
            + self.kk.capacity()
            + self.lvv.capacity()
    }
}

impl StageIpm {
    /// Eliminate the separable blocks: H_yy − H_yσ H_σσ⁻¹ H_σy per stage. False when a
    /// block is not positive definite.
    pub(super) fn eliminate_separable(&mut self) -> bool {
        let (lay, fac) = (&self.lay, &mut self.fac);
        let (hr, rest) = fac.hq.split_at_mut(lay.hq_ss);
        let (hss, hsy) = rest.split_at_mut(lay.hq_sy - lay.hq_ss);
        for k in 0..lay.n_stages {
            let ny = lay.nx[k] + lay.nb[k];
            let hr = &mut hr[lay.hroff[k]..lay.hroff[k] + ny * ny];
            for i in 1..ny {
                for j in 0..i {
                    hr[i * ny + j] = hr[j * ny + i];
                }
            }
            for bi in lay.blk_ptr[k]..lay.blk_ptr[k + 1] {
                let len = lay.blk[bi].1;
                let (lo, to) = (lay.lsig_off[bi], lay.tsig_off[bi]);
                let lsig = &mut fac.lsig[lo..lo + len * len];
                let hs = &hss[lo..lo + len * len];
                for a in 0..len {
                    for c in 0..len {
                        lsig[a * len + c] = hs[a.min(c) * len + a.max(c)];
                    }
                    lsig[a * len + a] += PIVOT_SHIFT;
                }
                if !invert_spd(lsig, len, &mut self.work.chol_tmp) {
                    return false;
                }
                // T = H_σσ⁻¹ H_σy
                let hsy = &hsy[to..to + len * ny];
                let tsig = &mut fac.tsig[to..to + len * ny];
                for a in 0..len {
                    for c in 0..ny {
                        let mut acc = 0.0;
                        for b in 0..len {
                            acc += lsig[a * len + b] * hsy[b * ny + c];
                        }
                        tsig[a * ny + c] = acc;
                    }
                }
                // hr −= H_yσ T
                for i in 0..ny {
                    let hri = &mut hr[i * ny..(i + 1) * ny];
                    for a in 0..len {
                        let hia = hsy[a * ny + i];
                        if hia == 0.0 {
                            continue;
                        }
                        for (h, t) in hri.iter_mut().zip(&tsig[a * ny..(a + 1) * ny]) {
                            *h -= hia * t;
                        }
                    }
                }
            }
        }
        true
    }

    /// Backward Riccati over the reduced matrices (controls: the inputs). False when an
    /// input block Q_uu is not positive definite even after the shifts.
    pub(super) fn riccati_factor(&mut self) -> bool {
        let (lay, data, fac, work) = (&self.lay, &self.data, &mut self.fac, &mut self.work);
        let ns = lay.n_stages;
        for k in (0..ns).rev() {
            let (nxk, nbk) = (lay.nx[k], lay.nb[k]);
            let ny = nxk + nbk;
            let hro = lay.hroff[k];
            // Q blocks in tm2 (ny × ny): start from the reduced H_k.
            work.tm2[..ny * ny].copy_from_slice(&fac.hq[hro..hro + ny * ny]);
            if k + 1 < ns {
                let nx1 = lay.nx[k + 1];
                let f = &fac.pk[lay.xoff_p[k + 1]..lay.xoff_p[k + 1] + nx1 * nx1];
                // D = [A B] (nx1 × ny, built at load; its nonzeros by row); add Dᵀ F D.
                // Every product skips the zero entries of F and D: each sum gets the same
                // nonzero terms in the same order.
                let rows = &data.d_ptr[lay.drow[k]..][..nx1 + 1];
                let drow = |l: usize| &data.d_nz[rows[l]..rows[l + 1]];
                work.tm[..nx1 * ny].iter_mut().for_each(|x| *x = 0.0);
                for (i, tr) in work.tm[..nx1 * ny].chunks_exact_mut(ny.max(1)).enumerate() {
                    for (l, &fil) in f[i * nx1..(i + 1) * nx1].iter().enumerate() {
                        if fil == 0.0 {
                            continue;
                        }
                        for &(j, d) in drow(l) {
                            tr[j] += fil * d;
                        }
                    }
                }
                // Rows of the state part need only their Q_xx columns: the block Q_xu is
                // never read (K and P_k read Q_ux, Q_uu and Q_xx).
                for l in 0..nx1 {
                    let tr = &work.tm[l * ny..(l + 1) * ny];
                    for &(i, di) in drow(l) {
                        let width = if i < nxk { nxk } else { ny };
                        let qr = &mut work.tm2[i * ny..i * ny + width];
                        for (q, t) in qr.iter_mut().zip(tr) {
                            *q += di * t;
                        }
                    }
                }
            }
            // Quu → Cholesky (lower, row-major) in lvv.
            let q = &work.tm2[..ny * ny];
            let lvv = &mut fac.lvv[lay.loff[k]..][..nbk * nbk];
            for (i, lrow) in lvv.chunks_exact_mut(nbk.max(1)).enumerate() {
                lrow.copy_from_slice(&q[(nxk + i) * ny + nxk..(nxk + i + 1) * ny]);
                lrow[i] += PIVOT_SHIFT;
            }
            if !cholesky_regularised(lvv, nbk, &mut work.chol_tmp) {
                return false;
            }
            // K = −Quu⁻¹ Qux (nb × nx): the rows of Qux solved in place.
            let kk = &mut fac.kk[lay.koff[k]..][..nbk * nxk];
            for (i, krow) in kk.chunks_exact_mut(nxk.max(1)).enumerate() {
                krow.copy_from_slice(&q[(nxk + i) * ny..(nxk + i) * ny + nxk]);
            }
            chol_solve_rows(lvv, nbk, kk, nxk);
            kk.iter_mut().for_each(|x| *x = -*x);
            // P_k = Qxx + Quxᵀ K, row by row: each entry adds its terms in the order of l,
            // the rows of K read contiguously.
            let pk = &mut fac.pk[lay.xoff_p[k]..][..nxk * nxk];
            for (i, prow) in pk.chunks_exact_mut(nxk.max(1)).enumerate() {
                prow.copy_from_slice(&q[i * ny..i * ny + nxk]);
                for (l, krow) in kk.chunks_exact(nxk.max(1)).enumerate() {
                    let a = q[(nxk + l) * ny + i];
                    for (p, kv) in prow.iter_mut().zip(krow) {
                        *p += a * kv;
                    }
                }
            }
            for i in 0..nxk {
                for j in 0..i {
                    let v = 0.5 * (pk[i * nxk + j] + pk[j * nxk + i]);
                    pk[i * nxk + j] = v;
                    pk[j * nxk + i] = v;
                }
            }
        }
        true
    }

    /// Solve the LQ problem with gradient `grad` and dynamics offsets `cvec` over the
    /// factored Hessians: the step in dx, the dynamics multipliers in dy.
    pub(super) fn riccati_solve(&mut self) {
        let (lay, data, fac, work, kkt, it) =
            (&self.lay, &self.data, &self.fac, &mut self.work, &self.kkt, &mut self.it);
        let ns = lay.n_stages;
        // Reduced gradients g_y − H_yσ H_σσ⁻¹ g_σ.
        let hsy_all = &fac.hq[lay.hq_sy..];
        for k in 0..ns {
            let ny = lay.nx[k] + lay.nb[k];
            let o = lay.off[k];
            let gr = &mut work.gr[lay.groff[k]..lay.groff[k] + ny];
            gr.copy_from_slice(&kkt.grad[o..o + ny]);
            for bi in lay.blk_ptr[k]..lay.blk_ptr[k + 1] {
                let (st, len) = lay.blk[bi];
                let lsig = &fac.lsig[lay.lsig_off[bi]..][..len * len];
                let idx = &lay.sig_idx[st..st + len];
                let gsig = &mut work.gsig[st..st + len];
                for (g, lrow) in gsig.iter_mut().zip(lsig.chunks_exact(len)) {
                    let mut acc = 0.0;
                    for (l, &j) in lrow.iter().zip(idx) {
                        acc += l * kkt.grad[j];
                    }
                    *g = acc;
                }
                let hsy = &hsy_all[lay.tsig_off[bi]..][..len * ny];
                for (i, g) in gr.iter_mut().enumerate() {
                    let mut acc = 0.0;
                    for (a, &gs) in gsig.iter().enumerate() {
                        acc += hsy[a * ny + i] * gs;
                    }
                    *g -= acc;
                }
            }
        }
        // Backward: p_k (in pv) and kff; the stage gradient q = (q_x, q_u) accumulates
        // Dᵀ(P_{k+1} c_k + p_{k+1}) in place.
        let mut vo = work.kff.len();
        let mut xo = work.pv.len();
        for k in (0..ns).rev() {
            let (nxk, nbk) = (lay.nx[k], lay.nb[k]);
            let ny = nxk + nbk;
            vo -= nbk;
            xo -= nxk;
            let q = &mut work.gr[lay.groff[k]..lay.groff[k] + ny];
            if k + 1 < ns {
                let nx1 = lay.nx[k + 1];
                let f = &fac.pk[lay.xoff_p[k + 1]..][..nx1 * nx1];
                let p1 = &work.pv[xo + nxk..][..nx1];
                let c = &kkt.cvec[lay.coff[k]..][..nx1];
                let dm = &data.d_dyn[lay.doff[k]..][..nx1 * ny];
                for (l, &p) in p1.iter().enumerate() {
                    let (frow, drow) = (&f[l * nx1..(l + 1) * nx1], &dm[l * ny..(l + 1) * ny]);
                    let mut fl = p;
                    for (fv, cv) in frow.iter().zip(c) {
                        fl += fv * cv;
                    }
                    for (qi, di) in q.iter_mut().zip(drow) {
                        *qi += di * fl;
                    }
                }
            }
            let (qx, qu) = q.split_at(nxk);
            // kff = −Quu⁻¹ qu
            let kff = &mut work.kff[vo..vo + nbk];
            kff.copy_from_slice(qu);
            chol_solve(&fac.lvv[lay.loff[k]..][..nbk * nbk], nbk, kff);
            kff.iter_mut().for_each(|x| *x = -*x);
            // p_k = qx + Kᵀ qu
            let kk = &fac.kk[lay.koff[k]..][..nbk * nxk];
            for (i, (p, &qxi)) in work.pv[xo..xo + nxk].iter_mut().zip(qx).enumerate() {
                let mut acc = qxi;
                for (l, &qul) in qu.iter().enumerate() {
                    acc += kk[l * nxk + i] * qul;
                }
                *p = acc;
            }
        }
        // Forward.
        let (mut vo, mut xo, mut e) = (0, 0, 0);
        for k in 0..ns {
            let (nxk, nbk) = (lay.nx[k], lay.nb[k]);
            let ny = nxk + nbk;
            let o = lay.off[k];
            let kk = &fac.kk[lay.koff[k]..][..nbk * nxk];
            let (xk, uk) = it.dx[o..o + ny].split_at_mut(nxk);
            for (i, (u, &kf)) in uk.iter_mut().zip(&work.kff[vo..vo + nbk]).enumerate() {
                let mut acc = kf;
                for (kv, xv) in kk[i * nxk..(i + 1) * nxk].iter().zip(&*xk) {
                    acc += kv * xv;
                }
                *u = acc;
            }
            // separable: σ = −(H_σσ⁻¹g_σ + T y)
            for bi in lay.blk_ptr[k]..lay.blk_ptr[k + 1] {
                let (st, len) = lay.blk[bi];
                let tsig = &fac.tsig[lay.tsig_off[bi]..][..len * ny];
                for a in 0..len {
                    let y = &it.dx[o..o + ny];
                    let acc =
                        tsig[a * ny..(a + 1) * ny].iter().zip(y).fold(work.gsig[st + a], |acc, (t, x)| acc + t * x);
                    it.dx[lay.sig_idx[st + a]] = -acc;
                }
            }
            if k + 1 < ns {
                let nx1 = lay.nx[k + 1];
                let (head, tail) = it.dx.split_at_mut(lay.off[k + 1]);
                let (y, x1) = (&head[o..o + ny], &mut tail[..nx1]);
                let dm = &data.d_dyn[lay.doff[k]..][..nx1 * ny];
                let c = &kkt.cvec[lay.coff[k]..][..nx1];
                for (i, (xi, &ci)) in x1.iter_mut().zip(c).enumerate() {
                    let mut acc = ci;
                    for (dv, yv) in dm[i * ny..(i + 1) * ny].iter().zip(y) {
                        acc += dv * yv;
                    }
                    *xi = acc;
                }
                // multiplier of the dynamics rows: y_k = −(P_{k+1} x_{k+1} + p_{k+1})
                let f = &fac.pk[lay.xoff_p[k + 1]..][..nx1 * nx1];
                let p1 = &work.pv[xo + nxk..xo + nxk + nx1];
                for (i, (dy, &p)) in it.dy[e..e + nx1].iter_mut().zip(p1).enumerate() {
                    let mut acc = p;
                    for (fv, xv) in f[i * nx1..(i + 1) * nx1].iter().zip(&*x1) {
                        acc += fv * xv;
                    }
                    *dy = -acc;
                }
                e += nx1;
            }
            vo += nbk;
            xo += nxk;
        }
    }

    /// Separable blocks: union-find over the non-input v entries sharing a row, a cone or
    /// a cost entry.
    pub(super) fn find_separable_blocks(&mut self) {
        let (lay, data, uf) = (&mut self.lay, &self.data, &mut self.work.uf);
        let o = lay.dim;
        uf.clear();
        uf.extend(0..o);
        for r in 0..data.g_h.len() {
            let mut first: Option<usize> = None;
            for idx in data.g_ptr[r]..data.g_ptr[r + 1] {
                let j = data.g_col[idx];
                if lay.is_sig(j) {
                    match first {
                        None => first = Some(j),
                        Some(f) => uf_union(uf, f, j),
                    }
                }
            }
        }
        for c in 0..lay.socs.len() {
            // a cone couples all its rows
            let sc = lay.socs[c];
            let mut first: Option<usize> = None;
            for rr in sc.start..sc.start + sc.dim {
                for idx in data.g_ptr[rr]..data.g_ptr[rr + 1] {
                    let j = data.g_col[idx];
                    if lay.is_sig(j) {
                        match first {
                            None => first = Some(j),
                            Some(f) => uf_union(uf, f, j),
                        }
                    }
                }
            }
        }
        let ns = lay.n_stages;
        for k in 0..ns {
            let sd = lay.nx[k] + lay.nv[k];
            let ny = lay.nx[k] + lay.nb[k];
            for i in ny..sd {
                for j in ny..i {
                    if data.h0[lay.hoff[k] + i * sd + j] != 0.0 {
                        uf_union(uf, lay.off[k] + i, lay.off[k] + j);
                    }
                }
            }
        }
        lay.sig_idx.clear();
        lay.blk.clear();
        lay.blk_ptr.clear();
        lay.lsig_off.clear();
        lay.tsig_off.clear();
        let (mut lso, mut tso) = (0, 0);
        for k in 0..ns {
            lay.blk_ptr.push(lay.blk.len());
            let ny = lay.nx[k] + lay.nb[k];
            let lo = lay.off[k] + ny;
            let hi = lay.off[k] + lay.nx[k] + lay.nv[k];
            for j in lo..hi {
                let root = uf_find(uf, j);
                if root != j && (lo..j).any(|i| uf_find(uf, i) == root) {
                    continue; // its block was emitted with its first member
                }
                let start = lay.sig_idx.len();
                for i in j..hi {
                    if uf_find(uf, i) == root {
                        lay.sig_idx.push(i);
                    }
                }
                let len = lay.sig_idx.len() - start;
                lay.blk.push((start, len));
                lay.lsig_off.push(lso);
                lay.tsig_off.push(tso);
                lso += len * len;
                tso += len * ny;
            }
        }
        lay.blk_ptr.push(lay.blk.len());
        reset(&mut self.fac.lsig, lso);
        reset(&mut self.fac.tsig, tso);
        reset(&mut self.work.gsig, lay.sig_idx.len());
        lay.hroff.clear();
        lay.groff.clear();
        let (mut hro, mut gro) = (0, 0);
        for k in 0..ns {
            let ny = lay.nx[k] + lay.nb[k];
            lay.hroff.push(hro);
            lay.groff.push(gro);
            hro += ny * ny;
            gro += ny;
        }
        reset(&mut self.work.gr, gro);
        lay.hq_ss = hro;
        lay.hq_sy = hro + lso;
    }

    /// Riccati offsets and buffers (controls: the nb inputs), the scratch matrices and
    /// the solution.
    pub(super) fn size_riccati(&mut self, n_vars: usize) {
        let (lay, fac, work) = (&mut self.lay, &mut self.fac, &mut self.work);
        let (ns, nx, nv, nb) = (lay.n_stages, &lay.nx, &lay.nv, &lay.nb);
        lay.xoff_p.clear();
        lay.koff.clear();
        lay.loff.clear();
        let (mut po, mut kof, mut lof) = (0, 0, 0);
        for k in 0..ns {
            lay.xoff_p.push(po);
            lay.koff.push(kof);
            lay.loff.push(lof);
            po += nx[k] * nx[k];
            kof += nb[k] * nx[k];
            lof += nb[k] * nb[k];
        }
        reset(&mut fac.pk, po);
        reset(&mut fac.kk, kof);
        reset(&mut fac.lvv, lof);
        reset(&mut work.kff, nb.iter().sum());
        reset(&mut work.pv, nx.iter().sum());
        let maxsd = (0..ns).map(|k| nx[k] + nv[k]).max().unwrap_or(0);
        reset(&mut work.tm, maxsd * maxsd.max(MAX_SOC));
        reset(&mut work.tm2, maxsd * maxsd);
        reset(&mut self.solution, n_vars);
    }
}

impl Layout {
    /// Whether stage-ordered variable j is separable (a control beyond the inputs).
    fn is_sig(&self, j: usize) -> bool {
        let k = self.stage_of(j);
        j - self.off[k] >= self.nx[k] + self.nb[k]
    }
}

fn uf_find(p: &mut [usize], mut i: usize) -> usize {
    while p[i] != i {
        p[i] = p[p[i]];
        i = p[i];
    }
    i
}

fn uf_union(p: &mut [usize], a: usize, b: usize) {
    let (ra, rb) = (uf_find(p, a), uf_find(p, b));
    if ra != rb {
        p[ra.max(rb)] = ra.min(rb);
    }
}
