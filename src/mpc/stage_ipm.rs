//! A structure-exploiting interior-point solver for the lifted FHOCP QP
//! (`solver.qp_solver = "riccati"`).
//!
//! The lifted SCP subproblem is a conic QP with optimal-control structure: stage k owns
//! its state x_k (z_k; none at k = 0, where the state is measured) and its "controls"
//! v_k (the inputs u_k followed by the slacks of interval k; at the last stage the
//! terminal slack), the dynamics x_{k+1} = A_k x_k + B_k v_k + c_k couple consecutive
//! stages, and every cost term and every inequality row reads the variables of one
//! stage only. A primal-dual interior-point method (Mehrotra predictor-corrector,
//! Nesterov–Todd scaling of the second-order cones, the standard symmetric-cone
//! formulation) then needs, per iteration, one solve of an equality-constrained LQ
//! problem whose stage Hessians are H_k + G_kᵀW_k⁻²G_k: a Riccati recursion costs
//! O(N (n + m)³) instead of a sparse LDLᵀ of the whole KKT matrix.
//!
//! The solver reads the same data Clarabel gets (P, q, A, b and the cone list in
//! Clarabel's order) plus a map from each variable to its stage, checks that the
//! structure holds (every row within one stage, the zero cone being the dynamics),
//! and solves the same problem: min ½xᵀPx + qᵀx s.t. Ax + s = b, s ∈ K. Its solution is
//! checked against Clarabel's in `tests/mpc_guarantees.rs`. It has no infeasibility
//! detection: a QP it does not solve within its iteration limit is handed to Clarabel
//! (the fallback reported per solve), so infeasible hard terminal cones are still
//! recognised and softened as before.
//!
//! All buffers are reused across solves; a solve allocates nothing once the buffers
//! have grown to the problem's size.

use clarabel::solver::SupportedConeT;

/// Largest second-order cone handled (the 6-DOF terminal cone has 13 rows).
const MAX_SOC: usize = 16;

/// Iterations after which a structured solve counts as stalled and the QP goes to
/// Clarabel: the paper's QPs converge in 14–25 (median 16); the 1–2 % that do not are
/// stalls (complementarity closing before feasibility), better handed over than iterated.
/// Iterative-refinement corrections per Newton direction at most (each one only while
/// it halves the error).
const REFINE_STEPS: usize = 3;

pub const STALL_ITERATIONS: u32 = 50;

/// AlmostSolved: every residual within this factor of the tolerance (5e-5 relative with
/// the shipped 1e-7, Clarabel's reduced gap tolerance).
const REDUCED_TOLERANCE_FACTOR: f64 = 500.0;

/// Newton directions are refined once the worst residual is within this factor of the
/// tolerance (earlier, the linear-solve error is far below the residuals).
const REFINE_NEAR: f64 = 1e4;

/// Why a structured solve stopped without an optimum.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StageIpmStatus {
    Solved,
    /// The best iterate met the tolerance only within `REDUCED_TOLERANCE_FACTOR` (as
    /// Clarabel's AlmostSolved) before the iterates degraded or the limit was reached.
    AlmostSolved,
    /// The problem does not have stage structure (a row spanning stages, an unknown cone).
    NotStaged,
    /// A Riccati factorization lost positive definiteness or a number was not finite.
    NumericalError,
    MaxIterations,
}

/// Settings of a structured solve.
#[derive(Clone, Copy, Debug)]
pub struct StageIpmSettings {
    pub max_iterations: u32,
    /// Relative tolerance on the residuals and the duality gap.
    pub tolerance: f64,
}

#[derive(Clone, Copy, Debug)]
struct Soc {
    /// First row (within the inequality rows) and dimension.
    start: usize,
    dim: usize,
    stage: usize,
    /// Offset of its dense G block (dim × nc) over the nc stage-local columns listed at
    /// `gcols[coff..coff + nc]` (the union of its rows' patterns).
    goff: usize,
    coff: usize,
    nc: usize,
}

/// The problem's linear operators, borrowed field by field from a [`StageIpm`] (`kkt!`) so
/// that its iterates and residual buffers stay free to borrow.
macro_rules! kkt {
    ($s:ident) => {
        Kkt {
            nx: &$s.nx,
            nb: &$s.nb,
            off: &$s.off,
            p_ptr: &$s.p_ptr,
            p_col: &$s.p_col,
            p_val: &$s.p_val,
            a_dyn: &$s.a_dyn,
            b_dyn: &$s.b_dyn,
            aoff: &$s.aoff,
            boff: &$s.boff,
            g_ptr: &$s.g_ptr,
            g_col: &$s.g_col,
            g_val: &$s.g_val,
            gt_ptr: &$s.gt_ptr,
            gt_entry: &$s.gt_entry,
        }
    };
}

/// Problem data in stage order and the solver's reusable buffers.
#[derive(Default)]
pub struct StageIpm {
    // --- structure ---
    n_stages: usize,
    nx: Vec<usize>,
    nv: Vec<usize>,
    /// Leading entries of v_k that enter the dynamics (the inputs).
    nb: Vec<usize>,
    off: Vec<usize>,
    dim: usize,
    /// Original variable index → stage-ordered index.
    perm: Vec<usize>,
    // --- data ---
    /// Dense stage Hessians of ½xᵀPx ((nx+nv)² each) and their offsets.
    h0: Vec<f64>,
    hoff: Vec<usize>,
    /// P in CSR over the stage-ordered variables (its nonzeros only: the dense stage
    /// blocks are mostly zero), for the products with P.
    p_ptr: Vec<usize>,
    p_col: Vec<usize>,
    p_val: Vec<f64>,
    q: Vec<f64>,
    /// Dynamics blocks: A_k (nx_{k+1} × nx_k), B_k (nx_{k+1} × nb_k), c_k.
    a_dyn: Vec<f64>,
    b_dyn: Vec<f64>,
    c_dyn: Vec<f64>,
    aoff: Vec<usize>,
    boff: Vec<usize>,
    coff: Vec<usize>,
    /// D_k = [A_k B_k] (nx_{k+1} × (nx_k + nb_k), row-major), for the Riccati factorization.
    d_dyn: Vec<f64>,
    doff: Vec<usize>,
    /// Inequality rows G (CSR over stage-ordered columns) and h; nonnegative rows first.
    g_ptr: Vec<usize>,
    g_col: Vec<usize>,
    g_val: Vec<f64>,
    g_h: Vec<f64>,
    /// Gᵀ (CSC of G: per column its rows in increasing order): the products Gᵀz gather
    /// per column, rather than scatter per row into entries that many rows share (a
    /// chain of dependent stores); the sums keep the row order.
    gt_ptr: Vec<usize>,
    gt_entry: Vec<(usize, f64)>,
    row_stage: Vec<usize>,
    n_lin: usize,
    socs: Vec<Soc>,
    gdense: Vec<f64>,
    gcols: Vec<usize>,
    // --- iterates and directions ---
    x: Vec<f64>,
    y: Vec<f64>,
    s: Vec<f64>,
    z: Vec<f64>,
    dx: Vec<f64>,
    dy: Vec<f64>,
    ds: Vec<f64>,
    dz: Vec<f64>,
    dxa: Vec<f64>,
    dsa: Vec<f64>,
    dza: Vec<f64>,
    rx: Vec<f64>,
    ry: Vec<f64>,
    rz: Vec<f64>,
    lam: Vec<f64>,
    /// Nonnegative rows: z/s (W⁻²); cones: W, W⁻¹, W⁻².
    wlin: Vec<f64>,
    wroot: Vec<f64>,
    /// Cones: W = η(2vvᵀ − J), applied in this factored form (dense W² or W⁻² loses
    /// accuracy near the cone boundary, where cond(W) = (v₀ + ‖v₁‖)²). v is stored
    /// per row (like s and z), η per cone.
    wv: Vec<f64>,
    weta: Vec<f64>,
    // --- Riccati ---
    pk: Vec<f64>,
    pv: Vec<f64>,
    kk: Vec<f64>,
    lvv: Vec<f64>,
    kff: Vec<f64>,
    xoff_p: Vec<usize>,
    koff: Vec<usize>,
    loff: Vec<usize>,
    grad: Vec<f64>,
    cvec: Vec<f64>,
    t1: Vec<f64>,
    t2: Vec<f64>,
    t3: Vec<f64>,
    t4: Vec<f64>,
    /// Right-hand side of a KKT solve and the saved first solution (refinement).
    kx: Vec<f64>,
    ky: Vec<f64>,
    kz: Vec<f64>,
    sx: Vec<f64>,
    sy: Vec<f64>,
    sz: Vec<f64>,
    tm: Vec<f64>,
    tm2: Vec<f64>,
    // --- separable variables (v beyond the inputs): eliminated blockwise before the
    // Riccati recursion; blocks are the groups of them that share a row or a cost term.
    /// Stage-ordered indices of the separable variables, grouped by block.
    sig_idx: Vec<usize>,
    /// Blocks (start in sig_idx, length), stage k's at blk_ptr[k]..blk_ptr[k+1].
    blk: Vec<(usize, usize)>,
    blk_ptr: Vec<usize>,
    /// Per block: H_σσ⁻¹ (len², explicit: the blocks have 1 or 2 rows) and
    /// T = H_σσ⁻¹ H_σy (len × ny).
    lsig: Vec<f64>,
    tsig: Vec<f64>,
    lsig_off: Vec<usize>,
    tsig_off: Vec<usize>,
    /// Per separable variable: H_σσ⁻¹ g_σ of the current solve.
    gsig: Vec<f64>,
    /// The pieces of H = P + GᵀW⁻²G the elimination needs (see `load`): reduced stage
    /// Hessians over y = (x, u) ((nx + nb)² each, at hroff; upper triangles until
    /// `eliminate_separable`), then per block H_σσ (upper triangle, at hq_ss + lsig_off)
    /// and H_σy (len × ny, at hq_sy + tsig_off); `hq0` holds P's share.
    hq: Vec<f64>,
    hq0: Vec<f64>,
    hq_ss: usize,
    hq_sy: usize,
    hroff: Vec<usize>,
    /// Places in `hq` of the upper-triangle entry pairs of each nonnegative row (in the
    /// order of `hessian`'s pair loop) and of each cone's nc × nc Gram matrix (upper
    /// triangle, from cone_toff).
    row_tgt: Vec<usize>,
    /// The nonnegative rows' terms gathered per place in `hq` (from hq_ptr; in row
    /// order): (row, g_a, g_b) adds (z/s)_row g_a g_b.
    hq_ptr: Vec<usize>,
    hq_terms: Vec<(usize, f64, f64)>,
    cone_tgt: Vec<usize>,
    cone_toff: Vec<usize>,
    /// Per variable: (block, position in the block) for a separable one (load only).
    sig_pos: Vec<(usize, usize)>,
    gr: Vec<f64>,
    groff: Vec<usize>,
    uf: Vec<usize>,
    chol_tmp: Vec<f64>,
    /// Newton-system errors (dual, primal) below which a direction is not refined: a
    /// hundredth of the convergence tolerances.
    refine_below: (f64, f64),
    refine_now: bool,
    /// Solution in the original variable order.
    pub solution: Vec<f64>,
    pub iterations: u32,
    /// Where the last solve failed (for diagnostics).
    pub failure: &'static str,
}

/// Where each original variable lives: (stage, index within the stage's [x; v]).
pub type StageMap = [(usize, usize)];

impl StageIpm {
    /// Load the conic QP (Clarabel's form: `P` upper-triangular CSC, `A` as row-ordered
    /// triplets, `b`, `cones`) with `map` giving each variable's stage and local index,
    /// `nx`/`nv` the stage sizes and `nb` the inputs entering the dynamics. Returns
    /// false when the problem lacks the structure (the caller uses Clarabel instead).
    #[allow(clippy::too_many_arguments)]
    pub fn load(
        &mut self,
        nx: &[usize],
        nv: &[usize],
        nb: &[usize],
        map: &StageMap,
        p: (&[usize], &[usize], &[f64]),
        q: &[f64],
        a: (&[usize], &[usize], &[f64]),
        b: &[f64],
        cones: &[SupportedConeT<f64>],
    ) -> bool {
        let ns = nx.len();
        if ns == 0 || nv.len() != ns || nb.len() != ns || nx[0] != 0 || q.len() != map.len() {
            return false;
        }
        self.n_stages = ns;
        self.nx.clear();
        self.nx.extend_from_slice(nx);
        self.nv.clear();
        self.nv.extend_from_slice(nv);
        self.nb.clear();
        self.nb.extend_from_slice(nb);
        self.off.clear();
        self.hoff.clear();
        let mut o = 0;
        let mut ho = 0;
        for k in 0..ns {
            if nb[k] > nv[k] {
                return false;
            }
            self.off.push(o);
            self.hoff.push(ho);
            o += nx[k] + nv[k];
            ho += (nx[k] + nv[k]) * (nx[k] + nv[k]);
        }
        self.dim = o;
        if map.len() != o {
            return false;
        }
        self.perm.clear();
        for &(k, l) in map {
            if k >= ns || l >= nx[k] + nv[k] {
                return false;
            }
            self.perm.push(self.off[k] + l);
        }
        // Cost.
        reset(&mut self.h0, ho);
        reset(&mut self.q, o);
        for (j, &qj) in q.iter().enumerate() {
            self.q[self.perm[j]] = qj;
        }
        let (pcol, prow, pval) = p;
        for c in 0..map.len() {
            for idx in pcol[c]..pcol[c + 1] {
                let r = prow[idx];
                let (gi, gj) = (self.perm[r], self.perm[c]);
                let (ki, kj) = (map[r].0, map[c].0);
                if ki != kj {
                    return false;
                }
                let sd = nx[ki] + nv[ki];
                let (li, lj) = (gi - self.off[ki], gj - self.off[ki]);
                let base = self.hoff[ki];
                self.h0[base + li * sd + lj] += pval[idx];
                if li != lj {
                    self.h0[base + lj * sd + li] += pval[idx];
                }
            }
        }
        self.p_ptr.clear();
        self.p_col.clear();
        self.p_val.clear();
        self.p_ptr.push(0);
        for k in 0..ns {
            let sd = nx[k] + nv[k];
            for i in 0..sd {
                for j in 0..sd {
                    let h = self.h0[self.hoff[k] + i * sd + j];
                    if h != 0.0 {
                        self.p_col.push(self.off[k] + j);
                        self.p_val.push(h);
                    }
                }
                self.p_ptr.push(self.p_col.len());
            }
        }
        // Dynamics blocks.
        self.aoff.clear();
        self.boff.clear();
        self.coff.clear();
        let (mut ao, mut bo, mut co) = (0, 0, 0);
        for k in 0..ns - 1 {
            self.aoff.push(ao);
            self.boff.push(bo);
            self.coff.push(co);
            ao += nx[k + 1] * nx[k];
            bo += nx[k + 1] * nb[k];
            co += nx[k + 1];
        }
        reset(&mut self.a_dyn, ao);
        reset(&mut self.b_dyn, bo);
        reset(&mut self.c_dyn, co);
        let n_eq: usize = nx[1..].iter().sum();
        let (arow, acol, aval) = a;
        let mut cone_iter = cones.iter();
        let first = cone_iter.next();
        match first {
            Some(SupportedConeT::ZeroConeT(d)) if *d == n_eq => {}
            _ => return false,
        }
        // Triplets are in row order: walk rows.
        let mut t = 0;
        let nnz = arow.len();
        for r in 0..n_eq {
            // Find the +1 entry on some x_{k+1}; the rest on stage k.
            let t0 = t;
            while t < nnz && arow[t] == r {
                t += 1;
            }
            let mut target: Option<(usize, usize)> = None;
            for idx in t0..t {
                let (k, l) = map[acol[idx]];
                if l < nx[k] && k >= 1 && aval[idx] == 1.0 && target.is_none() {
                    // candidate: the state of stage k, if all others are in stage k-1
                    let ok = (t0..t).all(|j| j == idx || map[acol[j]].0 == k - 1);
                    if ok {
                        target = Some((k, l));
                    }
                }
            }
            let Some((k1, i)) = target else { return false };
            let k = k1 - 1;
            self.c_dyn[self.coff[k] + i] = b[r];
            for idx in t0..t {
                let (kk, l) = map[acol[idx]];
                if kk == k1 {
                    continue;
                }
                if l < nx[k] {
                    self.a_dyn[self.aoff[k] + i * nx[k] + l] = -aval[idx];
                } else {
                    let v = l - nx[k];
                    if v >= nb[k] {
                        return false;
                    }
                    self.b_dyn[self.boff[k] + i * nb[k] + v] = -aval[idx];
                }
            }
        }
        self.doff.clear();
        let mut dof = 0;
        for k in 0..ns - 1 {
            self.doff.push(dof);
            dof += nx[k + 1] * (nx[k] + nb[k]);
        }
        reset(&mut self.d_dyn, dof);
        for k in 0..ns - 1 {
            let (nxk, nx1, nbk) = (nx[k], nx[k + 1], nb[k]);
            let ny = nxk + nbk;
            for i in 0..nx1 {
                for l in 0..nxk {
                    self.d_dyn[self.doff[k] + i * ny + l] = self.a_dyn[self.aoff[k] + i * nxk + l];
                }
                for c in 0..nbk {
                    self.d_dyn[self.doff[k] + i * ny + nxk + c] = self.b_dyn[self.boff[k] + i * nbk + c];
                }
            }
        }
        // Inequality rows.
        self.g_ptr.clear();
        self.g_col.clear();
        self.g_val.clear();
        self.g_h.clear();
        self.row_stage.clear();
        self.socs.clear();
        self.gcols.clear();
        self.g_ptr.push(0);
        let mut r = n_eq;
        let mut seen_soc = false;
        let mut goff = 0;
        self.n_lin = 0;
        for cone in cone_iter {
            let (d, is_soc) = match cone {
                SupportedConeT::NonnegativeConeT(d) if !seen_soc => (*d, false),
                SupportedConeT::SecondOrderConeT(d) => {
                    seen_soc = true;
                    (*d, true)
                }
                _ => return false,
            };
            let cone_start = self.g_h.len();
            let mut cone_stage: Option<usize> = None;
            for _ in 0..d {
                let t0 = t;
                while t < nnz && arow[t] == r {
                    t += 1;
                }
                let mut st: Option<usize> = None;
                for idx in t0..t {
                    let k = map[acol[idx]].0;
                    if st.is_some_and(|s| s != k) {
                        return false;
                    }
                    st = Some(k);
                    self.g_col.push(self.perm[acol[idx]]);
                    self.g_val.push(aval[idx]);
                }
                // sort the row's entries by column (insertion sort: a handful of entries)
                let rs = *self.g_ptr.last().unwrap_or(&0);
                for i in rs + 1..self.g_col.len() {
                    let mut j = i;
                    while j > rs && self.g_col[j - 1] > self.g_col[j] {
                        self.g_col.swap(j - 1, j);
                        self.g_val.swap(j - 1, j);
                        j -= 1;
                    }
                }
                self.g_ptr.push(self.g_col.len());
                self.g_h.push(b[r]);
                if is_soc && st.is_some() {
                    if cone_stage.is_some_and(|c| Some(c) != st) {
                        return false;
                    }
                    cone_stage = st;
                }
                self.row_stage.push(st.unwrap_or(0));
                r += 1;
            }
            if is_soc {
                if d == 0 || d > MAX_SOC {
                    return false;
                }
                let stage = cone_stage.unwrap_or(0);
                // rows without entries (a cone's constant first row) take the cone's stage
                for rr in cone_start..cone_start + d {
                    self.row_stage[rr] = stage;
                }
                let coff = self.gcols.len();
                let base = self.off[stage];
                for rr in cone_start..cone_start + d {
                    for idx in self.g_ptr[rr]..self.g_ptr[rr + 1] {
                        let l = self.g_col[idx] - base;
                        if !self.gcols[coff..].contains(&l) {
                            self.gcols.push(l);
                        }
                    }
                }
                self.gcols[coff..].sort_unstable();
                let nc = self.gcols.len() - coff;
                self.socs.push(Soc { start: cone_start, dim: d, stage, goff, coff, nc });
                goff += d * nc;
            } else {
                self.n_lin += d;
            }
        }
        if t != nnz || r != b.len() {
            return false;
        }
        reset(&mut self.gdense, goff);
        for c in 0..self.socs.len() {
            let sc = self.socs[c];
            let base = self.off[sc.stage];
            let cols = &self.gcols[sc.coff..sc.coff + sc.nc];
            for i in 0..sc.dim {
                let row = sc.start + i;
                for idx in self.g_ptr[row]..self.g_ptr[row + 1] {
                    let j = cols.iter().position(|&l| l == self.g_col[idx] - base).unwrap_or(0);
                    self.gdense[sc.goff + i * sc.nc + j] += self.g_val[idx];
                }
            }
        }
        let m_rows = self.g_h.len();
        column_offsets(&self.g_col, o, &mut self.gt_ptr);
        self.gt_entry.clear();
        self.gt_entry.resize(self.g_col.len(), (0, 0.0));
        self.uf.clear();
        self.uf.extend_from_slice(&self.gt_ptr[..o]);
        for r in 0..m_rows {
            for idx in self.g_ptr[r]..self.g_ptr[r + 1] {
                let c = self.g_col[idx];
                self.gt_entry[self.uf[c]] = (r, self.g_val[idx]);
                self.uf[c] += 1;
            }
        }
        for v in [
            &mut self.s,
            &mut self.z,
            &mut self.ds,
            &mut self.dz,
            &mut self.dsa,
            &mut self.dza,
            &mut self.rz,
            &mut self.lam,
            &mut self.t3,
            &mut self.t4,
            &mut self.kz,
            &mut self.sz,
        ] {
            reset(v, m_rows);
        }
        reset(&mut self.wlin, self.n_lin);
        reset(&mut self.wroot, self.n_lin);
        reset(&mut self.wv, m_rows);
        reset(&mut self.weta, self.socs.len());
        for v in [&mut self.x, &mut self.dx, &mut self.dxa, &mut self.rx, &mut self.grad, &mut self.t1, &mut self.t2] {
            reset(v, o);
        }
        reset(&mut self.kx, o);
        reset(&mut self.sx, o);
        for v in [&mut self.y, &mut self.dy, &mut self.ry, &mut self.cvec, &mut self.ky, &mut self.sy] {
            reset(v, n_eq);
        }
        // Separable blocks: union-find over the non-input v entries sharing a row or a
        // cost entry.
        self.uf.clear();
        self.uf.extend(0..o);
        let is_sig = |me: &Self, j: usize| -> bool {
            let k = me.stage_of(j);
            j - me.off[k] >= me.nx[k] + me.nb[k]
        };
        for r in 0..self.g_h.len() {
            let mut first: Option<usize> = None;
            for idx in self.g_ptr[r]..self.g_ptr[r + 1] {
                let j = self.g_col[idx];
                if is_sig(self, j) {
                    match first {
                        None => first = Some(j),
                        Some(f) => uf_union(&mut self.uf, f, j),
                    }
                }
            }
        }
        for c in 0..self.socs.len() {
            // a cone couples all its rows
            let sc = self.socs[c];
            let mut first: Option<usize> = None;
            for rr in sc.start..sc.start + sc.dim {
                for idx in self.g_ptr[rr]..self.g_ptr[rr + 1] {
                    let j = self.g_col[idx];
                    if is_sig(self, j) {
                        match first {
                            None => first = Some(j),
                            Some(f) => uf_union(&mut self.uf, f, j),
                        }
                    }
                }
            }
        }
        for k in 0..ns {
            let sd = nx[k] + nv[k];
            let ny = nx[k] + nb[k];
            for i in ny..sd {
                for j in ny..i {
                    if self.h0[self.hoff[k] + i * sd + j] != 0.0 {
                        uf_union(&mut self.uf, self.off[k] + i, self.off[k] + j);
                    }
                }
            }
        }
        self.sig_idx.clear();
        self.blk.clear();
        self.blk_ptr.clear();
        self.lsig_off.clear();
        self.tsig_off.clear();
        let (mut lso, mut tso) = (0, 0);
        for k in 0..ns {
            self.blk_ptr.push(self.blk.len());
            let ny = nx[k] + nb[k];
            let lo = self.off[k] + ny;
            let hi = self.off[k] + nx[k] + nv[k];
            for j in lo..hi {
                let root = uf_find(&mut self.uf, j);
                if root != j && (lo..j).any(|i| uf_find(&mut self.uf, i) == root) {
                    continue; // its block was emitted with its first member
                }
                let start = self.sig_idx.len();
                for i in j..hi {
                    if uf_find(&mut self.uf, i) == root {
                        self.sig_idx.push(i);
                    }
                }
                let len = self.sig_idx.len() - start;
                self.blk.push((start, len));
                self.lsig_off.push(lso);
                self.tsig_off.push(tso);
                lso += len * len;
                tso += len * ny;
            }
        }
        self.blk_ptr.push(self.blk.len());
        reset(&mut self.lsig, lso);
        reset(&mut self.tsig, tso);
        reset(&mut self.gsig, self.sig_idx.len());
        self.hroff.clear();
        self.groff.clear();
        let (mut hro, mut gro) = (0, 0);
        for k in 0..ns {
            let ny = nx[k] + nb[k];
            self.hroff.push(hro);
            self.groff.push(gro);
            hro += ny * ny;
            gro += ny;
        }
        reset(&mut self.gr, gro);
        // The Newton-system Hessian H = P + GᵀW⁻²G is only ever needed as the pieces the
        // elimination reads: per stage the upper triangle of H_yy, per block the upper
        // triangle of H_σσ and H_σy (no other pair of a stage's variables shares a row or
        // a cost entry). They live side by side in `hq` (H_yy at hroff, H_σσ at
        // hq_ss + lsig_off, H_σy at hq_sy + tsig_off), and every pair a cost entry, a
        // nonnegative row or a cone contributes to gets its place in `hq` here, once,
        // instead of a dense (nx+nv)² stage Hessian per iteration.
        self.sig_pos.clear();
        self.sig_pos.resize(o, (usize::MAX, 0));
        for k in 0..ns {
            for bi in self.blk_ptr[k]..self.blk_ptr[k + 1] {
                let (st, len) = self.blk[bi];
                for a in 0..len {
                    self.sig_pos[self.sig_idx[st + a]] = (bi, a);
                }
            }
        }
        self.hq_ss = hro;
        self.hq_sy = hro + lso;
        reset(&mut self.hq0, hro + lso + tso);
        reset(&mut self.hq, hro + lso + tso);
        for k in 0..ns {
            let sd = nx[k] + nv[k];
            for i in 0..sd {
                for j in i..sd {
                    let h = self.h0[self.hoff[k] + i * sd + j];
                    if h != 0.0 {
                        let Some(t) = self.hq_target(k, i, j) else { return false };
                        self.hq0[t] += h;
                    }
                }
            }
        }
        self.row_tgt.clear();
        for r in 0..self.n_lin {
            let k = self.row_stage[r];
            let o = self.off[k];
            let (p0, p1) = (self.g_ptr[r], self.g_ptr[r + 1]);
            for a in p0..p1 {
                for bb in a..p1 {
                    let Some(t) = self.hq_target(k, self.g_col[a] - o, self.g_col[bb] - o) else { return false };
                    self.row_tgt.push(t);
                }
            }
        }
        self.hq_ptr.clear();
        self.hq_ptr.resize(self.hq.len() + 1, 0);
        for &t in &self.row_tgt {
            self.hq_ptr[t + 1] += 1;
        }
        for t in 0..self.hq.len() {
            self.hq_ptr[t + 1] += self.hq_ptr[t];
        }
        self.hq_terms.clear();
        self.hq_terms.resize(self.row_tgt.len(), (0, 0.0, 0.0));
        {
            // fill in row order (uf as the per-place cursor)
            self.uf.clear();
            self.uf.extend_from_slice(&self.hq_ptr[..self.hq.len()]);
            let mut p = 0;
            for r in 0..self.n_lin {
                let (p0, p1) = (self.g_ptr[r], self.g_ptr[r + 1]);
                for a in p0..p1 {
                    for bb in a..p1 {
                        let t = self.row_tgt[p];
                        self.hq_terms[self.uf[t]] = (r, self.g_val[a], self.g_val[bb]);
                        self.uf[t] += 1;
                        p += 1;
                    }
                }
            }
        }
        self.cone_tgt.clear();
        self.cone_toff.clear();
        for c in 0..self.socs.len() {
            let sc = self.socs[c];
            self.cone_toff.push(self.cone_tgt.len());
            for a in 0..sc.nc {
                for bb in a..sc.nc {
                    let (la, lb) = (self.gcols[sc.coff + a], self.gcols[sc.coff + bb]);
                    let Some(t) = self.hq_target(sc.stage, la, lb) else { return false };
                    self.cone_tgt.push(t);
                }
            }
        }
        // Riccati buffers (controls: the nb inputs).
        self.xoff_p.clear();
        self.koff.clear();
        self.loff.clear();
        let (mut po, mut kof, mut lof) = (0, 0, 0);
        for k in 0..ns {
            self.xoff_p.push(po);
            self.koff.push(kof);
            self.loff.push(lof);
            po += nx[k] * nx[k];
            kof += nb[k] * nx[k];
            lof += nb[k] * nb[k];
        }
        reset(&mut self.pk, po);
        reset(&mut self.kk, kof);
        reset(&mut self.lvv, lof);
        reset(&mut self.kff, nb.iter().sum());
        reset(&mut self.pv, nx.iter().sum());
        let maxsd = (0..ns).map(|k| nx[k] + nv[k]).max().unwrap_or(0);
        reset(&mut self.tm, maxsd * maxsd.max(MAX_SOC));
        reset(&mut self.tm2, maxsd * maxsd);
        reset(&mut self.solution, map.len());
        true
    }

    /// Sum of the buffers' capacities: a change across `load` means it allocated.
    pub fn capacity(&self) -> usize {
        self.nx.capacity()
            + self.nv.capacity()
            + self.nb.capacity()
            + self.off.capacity()
            + self.perm.capacity()
            + self.h0.capacity()
            + self.hoff.capacity()
            + self.p_ptr.capacity()
            + self.p_col.capacity()
            + self.p_val.capacity()
            + self.q.capacity()
            + self.a_dyn.capacity()
            + self.b_dyn.capacity()
            + self.c_dyn.capacity()
            + self.aoff.capacity()
            + self.boff.capacity()
            + self.coff.capacity()
            + self.g_ptr.capacity()
            + self.g_col.capacity()
            + self.g_val.capacity()
            + self.g_h.capacity()
            + self.row_stage.capacity()
            + self.socs.capacity()
            + self.gdense.capacity()
            + self.gcols.capacity()
            + self.x.capacity()
            + self.y.capacity()
            + self.s.capacity()
            + self.z.capacity()
            + self.dx.capacity()
            + self.dy.capacity()
            + self.ds.capacity()
            + self.dz.capacity()
            + self.dxa.capacity()
            + self.dsa.capacity()
            + self.dza.capacity()
            + self.rx.capacity()
            + self.ry.capacity()
            + self.rz.capacity()
            + self.lam.capacity()
            + self.wlin.capacity()
            + self.wroot.capacity()
            + self.wv.capacity()
            + self.weta.capacity()
            + self.pk.capacity()
            + self.pv.capacity()
            + self.kk.capacity()
            + self.lvv.capacity()
            + self.kff.capacity()
            + self.xoff_p.capacity()
            + self.koff.capacity()
            + self.loff.capacity()
            + self.grad.capacity()
            + self.cvec.capacity()
            + self.t1.capacity()
            + self.t2.capacity()
            + self.t3.capacity()
            + self.t4.capacity()
            + self.tm.capacity()
            + self.tm2.capacity()
            + self.sig_idx.capacity()
            + self.blk.capacity()
            + self.blk_ptr.capacity()
            + self.lsig.capacity()
            + self.tsig.capacity()
            + self.lsig_off.capacity()
            + self.tsig_off.capacity()
            + self.gsig.capacity()
            + self.hq.capacity()
            + self.hq0.capacity()
            + self.row_tgt.capacity()
            + self.hq_ptr.capacity()
            + self.hq_terms.capacity()
            + self.gt_ptr.capacity()
            + self.gt_entry.capacity()
            + self.cone_tgt.capacity()
            + self.cone_toff.capacity()
            + self.sig_pos.capacity()
            + self.hroff.capacity()
            + self.gr.capacity()
            + self.groff.capacity()
            + self.uf.capacity()
            + self.chol_tmp.capacity()
            + self.solution.capacity()
            + self.d_dyn.capacity()
            + self.doff.capacity()
            + self.kx.capacity()
            + self.ky.capacity()
            + self.kz.capacity()
            + self.sx.capacity()
            + self.sy.capacity()
            + self.sz.capacity()
    }

    fn n_eq(&self) -> usize {
        self.y.len()
    }

    /// Degree of the cone (nonnegative rows + second-order cones).
    fn degree(&self) -> f64 {
        (self.n_lin + self.socs.len()) as f64
    }

    /// Solve the loaded problem. The solution (original order) is in `solution`.
    pub fn solve(&mut self, settings: &StageIpmSettings) -> StageIpmStatus {
        self.iterations = 0;
        if self.n_stages == 0 {
            return StageIpmStatus::NotStaged;
        }
        // --- initial point: the LQ solve with W = I, then shift s and z into the cone ---
        self.failure = "";
        self.set_identity_scaling();
        if !self.factor() {
            self.failure = "initial factorization";
            return StageIpmStatus::NumericalError;
        }
        // P x + Eᵀy + Gᵀ(Gx − h) = −q, E x = b  ⇒ gradient q − Gᵀh, dynamics c.
        for j in 0..self.dim {
            self.grad[j] = self.q[j];
        }
        for r in 0..self.g_h.len() {
            let h = self.g_h[r];
            for idx in self.g_ptr[r]..self.g_ptr[r + 1] {
                self.grad[self.g_col[idx]] -= self.g_val[idx] * h;
            }
        }
        self.cvec.copy_from_slice(&self.c_dyn);
        self.riccati_solve();
        self.x.copy_from_slice(&self.dx);
        self.y.copy_from_slice(&self.dy);
        // s = h − Gx, z = Gx − h, then shifted into the interior.
        self.mul_g(true);
        for r in 0..self.g_h.len() {
            self.s[r] = self.g_h[r] - self.t3[r];
            self.z[r] = -self.s[r];
        }
        shift_into_cone(&mut self.s, self.n_lin, &self.socs);
        shift_into_cone(&mut self.z, self.n_lin, &self.socs);

        let nu = self.degree().max(1.0);
        let hnorm = inf_norm(&self.g_h).max(inf_norm(&self.c_dyn));
        let qnorm = inf_norm(&self.q);
        let tol = settings.tolerance;
        self.refine_below = (0.01 * tol * (1.0 + qnorm), 0.01 * tol * (1.0 + hnorm));
        // The best iterate so far by its worst residual relative to the tolerance: near
        // the optimum the W⁻² entries reach ~1e12 and the Newton directions lose the dual
        // residual, so a solve that gets close and then degrades returns that iterate as
        // AlmostSolved (Clarabel's reduced tolerances), not a failure.
        let mut best = f64::INFINITY;
        let mut best_it = 0;
        let mut failure = StageIpmStatus::MaxIterations;
        'iterations: for it in 0..settings.max_iterations {
            self.iterations = it + 1;
            self.residuals();
            let gap: f64 = self.s.iter().zip(&self.z).map(|(a, b)| a * b).sum();
            let pcost = self.primal_cost();
            let pres = inf_norm(&self.rz).max(inf_norm(&self.ry));
            let dres = inf_norm(&self.rx);
            if !(gap.is_finite() && pres.is_finite() && dres.is_finite()) {
                self.failure = "residual not finite";
                failure = StageIpmStatus::NumericalError;
                break;
            }
            let ratio = (pres / (1.0 + hnorm)).max(dres / (1.0 + qnorm)).max(gap.max(0.0) / (1.0 + pcost.abs())) / tol;
            if ratio <= 1.0 {
                self.write_solution();
                return StageIpmStatus::Solved;
            }
            if ratio < best {
                best = ratio;
                best_it = it;
                self.write_solution();
            } else if best <= REDUCED_TOLERANCE_FACTOR && it >= best_it + 5 {
                self.failure = "stalled near the optimum";
                break;
            }
            let mu = gap / nu;
            self.refine_now = ratio < REFINE_NEAR;
            // --- scaling and factorization ---
            if !self.update_scaling() {
                self.failure = "scaling";
                failure = StageIpmStatus::NumericalError;
                break;
            }
            if !self.factor() {
                self.failure = "factorization";
                failure = StageIpmStatus::NumericalError;
                break;
            }
            // --- affine direction: d_c = −λ∘λ ---
            self.cone_rhs(0.0, 0.0, false);
            self.direction();
            self.dxa.copy_from_slice(&self.dx);
            self.dsa.copy_from_slice(&self.ds);
            self.dza.copy_from_slice(&self.dz);
            let a_aff = self.step_length(&self.dsa, &self.dza).min(1.0);
            let mut gap_aff = 0.0;
            for ((s, dsa), (z, dza)) in self.s.iter().zip(&self.dsa).zip(self.z.iter().zip(&self.dza)) {
                gap_aff += (s + a_aff * dsa) * (z + a_aff * dza);
            }
            let sigma = (gap_aff / gap).clamp(0.0, 1.0).powi(3);
            // --- combined direction ---
            self.cone_rhs(sigma, mu, true);
            self.direction();
            let mut alpha = (0.99 * self.step_length(&self.ds, &self.dz)).min(1.0);
            // Guard against round-off in the step length: the new point must be interior.
            let mut tries = 0;
            while !self.interior_after(alpha) {
                alpha *= 0.5;
                tries += 1;
                if tries > 30 {
                    self.failure = "no interior step";
                    failure = StageIpmStatus::NumericalError;
                    break 'iterations;
                }
            }
            for (v, d) in
                [(&mut self.x, &self.dx), (&mut self.y, &self.dy), (&mut self.s, &self.ds), (&mut self.z, &self.dz)]
            {
                for (v, d) in v.iter_mut().zip(d) {
                    *v += alpha * d;
                }
            }
        }
        if best <= REDUCED_TOLERANCE_FACTOR {
            return StageIpmStatus::AlmostSolved; // `solution` holds the best iterate
        }
        failure
    }

    fn write_solution(&mut self) {
        for (j, &g) in self.perm.iter().enumerate() {
            self.solution[j] = self.x[g];
        }
    }

    fn primal_cost(&self) -> f64 {
        let mut c = 0.0;
        for (i, (&xi, &qi)) in self.x.iter().zip(&self.q).enumerate() {
            let (p0, p1) = (self.p_ptr[i], self.p_ptr[i + 1]);
            let mut acc = 0.0;
            for (&j, &h) in self.p_col[p0..p1].iter().zip(&self.p_val[p0..p1]) {
                acc += h * self.x[j];
            }
            c += 0.5 * xi * acc + qi * xi;
        }
        c
    }

    /// t3 = G x (`use_x`) or G dx.
    fn mul_g(&mut self, use_x: bool) {
        let v = if use_x { &self.x } else { &self.dx };
        for (r, t) in self.t3.iter_mut().enumerate() {
            let (p0, p1) = (self.g_ptr[r], self.g_ptr[r + 1]);
            let mut acc = 0.0;
            for (&c, &g) in self.g_col[p0..p1].iter().zip(&self.g_val[p0..p1]) {
                acc += g * v[c];
            }
            *t = acc;
        }
    }

    /// r_x = Px + q + Eᵀy + Gᵀz, r_y = Ex − c (E x = x_{k+1} − A x_k − B v_k), r_z = Gx + s − h.
    fn residuals(&mut self) {
        self.rx.copy_from_slice(&self.q);
        for (ry, c) in self.ry.iter_mut().zip(&self.c_dyn) {
            *ry = -c;
        }
        for r in 0..self.g_h.len() {
            self.rz[r] = self.s[r] - self.g_h[r];
        }
        let kkt = kkt!(self);
        kkt.add_product(&self.x, &self.y, &self.z, &mut self.rx, &mut self.ry, &mut self.rz);
    }

    fn set_identity_scaling(&mut self) {
        self.wlin.iter_mut().for_each(|w| *w = 1.0);
        self.wroot.iter_mut().for_each(|w| *w = 1.0);
        for c in 0..self.socs.len() {
            let sc = self.socs[c];
            self.weta[c] = 1.0;
            for i in 0..sc.dim {
                self.wv[sc.start + i] = if i == 0 { 1.0 } else { 0.0 };
            }
        }
        for r in 0..self.lam.len() {
            self.lam[r] = 1.0;
        }
    }

    /// Nesterov–Todd scaling at (s, z): nonnegative rows W² = s/z; cones
    /// W = η(2vvᵀ − J) with W z = W⁻¹ s = λ.
    fn update_scaling(&mut self) -> bool {
        let nl = self.n_lin;
        let lin =
            self.s[..nl].iter().zip(&self.z[..nl]).zip(self.wlin.iter_mut().zip(&mut self.wroot)).zip(&mut self.lam);
        for (((&s, &z), (wl, wr)), l) in lin {
            if !(s > 0.0 && z > 0.0) {
                return false;
            }
            *wl = z / s;
            *wr = (z / s).sqrt();
            *l = (s * z).sqrt();
        }
        for c in 0..self.socs.len() {
            let sc = self.socs[c];
            let d = sc.dim;
            let s = &self.s[sc.start..sc.start + d];
            let z = &self.z[sc.start..sc.start + d];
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
            let v = &mut self.wv[sc.start..sc.start + d];
            v[0] = (sb[0] + zb[0]) / (2.0 * gamma);
            for i in 1..d {
                v[i] = (sb[i] - zb[i]) / (2.0 * gamma);
            }
            let vs = (2.0 * (v[0] + 1.0)).sqrt();
            v[0] += 1.0;
            for x in v.iter_mut() {
                *x /= vs;
            }
            self.weta[c] = eta;
            // λ = W z
            w_apply(v, eta, z, &mut self.lam[sc.start..sc.start + d]);
        }
        true
    }

    /// Stage Hessians H0_k + G_kᵀW_k⁻²G_k and the Riccati factorization. False when a
    /// reduced Hessian is not positive definite.
    fn factor(&mut self) -> bool {
        self.hessian();
        self.eliminate_separable() && self.riccati_factor()
    }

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

    /// hq = P + Σ (z/s) g gᵀ over the nonnegative rows + (W⁻¹G_c)ᵀ(W⁻¹G_c) over the
    /// cones, in the pieces of `hq` (upper triangles), each entry summed in the order of
    /// the dense stage Hessian it replaces.
    fn hessian(&mut self) {
        let hq = &mut self.hq[..];
        for (t, h) in hq.iter_mut().enumerate() {
            let mut acc = self.hq0[t];
            for &(r, ga, gb) in &self.hq_terms[self.hq_ptr[t]..self.hq_ptr[t + 1]] {
                acc += self.wlin[r] * ga * gb;
            }
            *h = acc;
        }
        for (c, sc) in self.socs.iter().enumerate() {
            let (d, nc) = (sc.dim, sc.nc);
            let g = &self.gdense[sc.goff..sc.goff + d * nc];
            let v = &self.wv[sc.start..sc.start + d];
            let ie = 1.0 / self.weta[c];
            // tm = (W⁻¹G)ᵀ (nc × d, so that the Gram products below read rows), column j
            // of G mapped as `winv_apply` does
            let tm = &mut self.tm[..nc * d];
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
            let mut tgt = self.cone_tgt[self.cone_toff[c]..].iter();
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

    fn eliminate_separable(&mut self) -> bool {
        // Eliminate the separable blocks: H_yy − H_yσ H_σσ⁻¹ H_σy per stage.
        let (hr, rest) = self.hq.split_at_mut(self.hq_ss);
        let (hss, hsy) = rest.split_at_mut(self.hq_sy - self.hq_ss);
        for k in 0..self.n_stages {
            let ny = self.nx[k] + self.nb[k];
            let hr = &mut hr[self.hroff[k]..self.hroff[k] + ny * ny];
            for i in 1..ny {
                for j in 0..i {
                    hr[i * ny + j] = hr[j * ny + i];
                }
            }
            for bi in self.blk_ptr[k]..self.blk_ptr[k + 1] {
                let len = self.blk[bi].1;
                let (lo, to) = (self.lsig_off[bi], self.tsig_off[bi]);
                let lsig = &mut self.lsig[lo..lo + len * len];
                let hs = &hss[lo..lo + len * len];
                for a in 0..len {
                    for c in 0..len {
                        lsig[a * len + c] = hs[a.min(c) * len + a.max(c)];
                    }
                    lsig[a * len + a] += 1e-11;
                }
                if !invert_spd(lsig, len, &mut self.chol_tmp) {
                    return false;
                }
                // T = H_σσ⁻¹ H_σy
                let hsy = &hsy[to..to + len * ny];
                let tsig = &mut self.tsig[to..to + len * ny];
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

    fn riccati_factor(&mut self) -> bool {
        // Backward Riccati over the reduced matrices (controls: the inputs).
        let ns = self.n_stages;
        for k in (0..ns).rev() {
            let (nxk, nbk) = (self.nx[k], self.nb[k]);
            let ny = nxk + nbk;
            let hro = self.hroff[k];
            // Q blocks in tm2 (ny × ny): start from the reduced H_k.
            self.tm2[..ny * ny].copy_from_slice(&self.hq[hro..hro + ny * ny]);
            if k + 1 < ns {
                let nx1 = self.nx[k + 1];
                let f = &self.pk[self.xoff_p[k + 1]..self.xoff_p[k + 1] + nx1 * nx1];
                // D = [A B] (nx1 × ny, row-major, built at load); add Dᵀ F D.
                let dm = &self.d_dyn[self.doff[k]..self.doff[k] + nx1 * ny];
                self.tm[..nx1 * ny].iter_mut().for_each(|x| *x = 0.0);
                for i in 0..nx1 {
                    for l in 0..nx1 {
                        let fil = f[i * nx1 + l];
                        let (tr, dr) = (&mut self.tm[i * ny..(i + 1) * ny], &dm[l * ny..(l + 1) * ny]);
                        for (t, d) in tr.iter_mut().zip(dr) {
                            *t += fil * d;
                        }
                    }
                }
                for l in 0..nx1 {
                    let tr = &self.tm[l * ny..(l + 1) * ny];
                    for i in 0..ny {
                        let di = dm[l * ny + i];
                        if di == 0.0 {
                            continue;
                        }
                        let qr = &mut self.tm2[i * ny..(i + 1) * ny];
                        for (q, t) in qr.iter_mut().zip(tr) {
                            *q += di * t;
                        }
                    }
                }
            }
            // Quu → Cholesky (lower, row-major) in lvv.
            let q = &self.tm2[..ny * ny];
            let lvv = &mut self.lvv[self.loff[k]..][..nbk * nbk];
            for (i, lrow) in lvv.chunks_exact_mut(nbk.max(1)).enumerate() {
                lrow.copy_from_slice(&q[(nxk + i) * ny + nxk..(nxk + i + 1) * ny]);
                lrow[i] += 1e-11;
            }
            if !cholesky_regularised(lvv, nbk, &mut self.chol_tmp) {
                return false;
            }
            // K = −Quu⁻¹ Qux (nb × nx), column by column.
            let kk = &mut self.kk[self.koff[k]..][..nbk * nxk];
            let col = &mut self.t1[..nbk];
            for j in 0..nxk {
                for (i, c) in col.iter_mut().enumerate() {
                    *c = q[(nxk + i) * ny + j];
                }
                chol_solve(lvv, nbk, col);
                for (i, c) in col.iter().enumerate() {
                    kk[i * nxk + j] = -c;
                }
            }
            // P_k = Qxx + Quxᵀ K
            let pk = &mut self.pk[self.xoff_p[k]..][..nxk * nxk];
            for i in 0..nxk {
                for j in 0..nxk {
                    let mut acc = q[i * ny + j];
                    for l in 0..nbk {
                        acc += q[(nxk + l) * ny + i] * kk[l * nxk + j];
                    }
                    pk[i * nxk + j] = acc;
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
    fn riccati_solve(&mut self) {
        let ns = self.n_stages;
        // Reduced gradients g_y − H_yσ H_σσ⁻¹ g_σ.
        let hsy_all = &self.hq[self.hq_sy..];
        for k in 0..ns {
            let ny = self.nx[k] + self.nb[k];
            let o = self.off[k];
            let gr = &mut self.gr[self.groff[k]..self.groff[k] + ny];
            gr.copy_from_slice(&self.grad[o..o + ny]);
            for bi in self.blk_ptr[k]..self.blk_ptr[k + 1] {
                let (st, len) = self.blk[bi];
                let lsig = &self.lsig[self.lsig_off[bi]..][..len * len];
                let idx = &self.sig_idx[st..st + len];
                let gsig = &mut self.gsig[st..st + len];
                for (g, lrow) in gsig.iter_mut().zip(lsig.chunks_exact(len)) {
                    let mut acc = 0.0;
                    for (l, &j) in lrow.iter().zip(idx) {
                        acc += l * self.grad[j];
                    }
                    *g = acc;
                }
                let hsy = &hsy_all[self.tsig_off[bi]..][..len * ny];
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
        let mut vo = self.kff.len();
        let mut xo = self.pv.len();
        for k in (0..ns).rev() {
            let (nxk, nbk) = (self.nx[k], self.nb[k]);
            let ny = nxk + nbk;
            vo -= nbk;
            xo -= nxk;
            let q = &mut self.gr[self.groff[k]..self.groff[k] + ny];
            if k + 1 < ns {
                let nx1 = self.nx[k + 1];
                let f = &self.pk[self.xoff_p[k + 1]..][..nx1 * nx1];
                let p1 = &self.pv[xo + nxk..][..nx1];
                let c = &self.cvec[self.coff[k]..][..nx1];
                let dm = &self.d_dyn[self.doff[k]..][..nx1 * ny];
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
            let kff = &mut self.kff[vo..vo + nbk];
            kff.copy_from_slice(qu);
            chol_solve(&self.lvv[self.loff[k]..][..nbk * nbk], nbk, kff);
            kff.iter_mut().for_each(|x| *x = -*x);
            // p_k = qx + Kᵀ qu
            let kk = &self.kk[self.koff[k]..][..nbk * nxk];
            for (i, (p, &qxi)) in self.pv[xo..xo + nxk].iter_mut().zip(qx).enumerate() {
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
            let (nxk, nbk) = (self.nx[k], self.nb[k]);
            let ny = nxk + nbk;
            let o = self.off[k];
            let kk = &self.kk[self.koff[k]..][..nbk * nxk];
            let (xk, uk) = self.dx[o..o + ny].split_at_mut(nxk);
            for (i, (u, &kf)) in uk.iter_mut().zip(&self.kff[vo..vo + nbk]).enumerate() {
                let mut acc = kf;
                for (kv, xv) in kk[i * nxk..(i + 1) * nxk].iter().zip(&*xk) {
                    acc += kv * xv;
                }
                *u = acc;
            }
            // separable: σ = −(H_σσ⁻¹g_σ + T y)
            for bi in self.blk_ptr[k]..self.blk_ptr[k + 1] {
                let (st, len) = self.blk[bi];
                let tsig = &self.tsig[self.tsig_off[bi]..][..len * ny];
                for a in 0..len {
                    let y = &self.dx[o..o + ny];
                    let acc =
                        tsig[a * ny..(a + 1) * ny].iter().zip(y).fold(self.gsig[st + a], |acc, (t, x)| acc + t * x);
                    self.dx[self.sig_idx[st + a]] = -acc;
                }
            }
            if k + 1 < ns {
                let nx1 = self.nx[k + 1];
                let (head, tail) = self.dx.split_at_mut(self.off[k + 1]);
                let (y, x1) = (&head[o..o + ny], &mut tail[..nx1]);
                let dm = &self.d_dyn[self.doff[k]..][..nx1 * ny];
                let c = &self.cvec[self.coff[k]..][..nx1];
                for (i, (xi, &ci)) in x1.iter_mut().zip(c).enumerate() {
                    let mut acc = ci;
                    for (dv, yv) in dm[i * ny..(i + 1) * ny].iter().zip(y) {
                        acc += dv * yv;
                    }
                    *xi = acc;
                }
                // multiplier of the dynamics rows: y_k = −(P_{k+1} x_{k+1} + p_{k+1})
                let f = &self.pk[self.xoff_p[k + 1]..][..nx1 * nx1];
                let p1 = &self.pv[xo + nxk..xo + nxk + nx1];
                for (i, (dy, &p)) in self.dy[e..e + nx1].iter_mut().zip(p1).enumerate() {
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

    fn stage_of(&self, j: usize) -> usize {
        match self.off[..self.n_stages].binary_search(&j) {
            Ok(mut k) => {
                // empty stages share an offset: take the last one starting here
                while k + 1 < self.n_stages && self.off[k + 1] == j {
                    k += 1;
                }
                k
            }
            Err(k) => k - 1,
        }
    }

    /// The cone part of the right-hand side: t3 = λ \ d_c with
    /// d_c = −λ∘λ (affine) or −λ∘λ − (W⁻¹Δs_a)∘(WΔz_a) + σμe (combined).
    fn cone_rhs(&mut self, sigma: f64, mu: f64, combined: bool) {
        let nl = self.n_lin;
        if combined {
            let lin = self.t3[..nl].iter_mut().zip(&self.lam).zip(&self.wroot).zip(self.dsa.iter().zip(&self.dza));
            for (((t, &l), &ws), (&dsa, &dza)) in lin {
                // ws = sqrt(z/s) = W⁻¹
                let (a, b) = (dsa * ws, dza / ws);
                *t = (-l * l + (-a * b + sigma * mu)) / l;
            }
        } else {
            for (t, &l) in self.t3[..nl].iter_mut().zip(&self.lam) {
                *t = -l * l / l;
            }
        }
        let mut u = [0.0; MAX_SOC];
        let mut v = [0.0; MAX_SOC];
        let mut dcv = [0.0; MAX_SOC];
        for c in 0..self.socs.len() {
            let sc = self.socs[c];
            let d = sc.dim;
            let lam = &self.lam[sc.start..sc.start + d];
            // λ∘λ
            let ll0: f64 = lam.iter().map(|x| x * x).sum();
            dcv[0] = -ll0;
            for i in 1..d {
                dcv[i] = -2.0 * lam[0] * lam[i];
            }
            if combined {
                let (wv, eta) = (&self.wv[sc.start..sc.start + d], self.weta[c]);
                winv_apply(wv, eta, &self.dsa[sc.start..sc.start + d], &mut u[..d]);
                w_apply(wv, eta, &self.dza[sc.start..sc.start + d], &mut v[..d]);
                let uv0: f64 = (0..d).map(|i| u[i] * v[i]).sum();
                dcv[0] -= uv0;
                for i in 1..d {
                    dcv[i] -= u[0] * v[i] + v[0] * u[i];
                }
                dcv[0] += sigma * mu;
            }
            // λ \ d_c
            let det = soc_det(lam);
            let l1r1: f64 = (1..d).map(|i| lam[i] * dcv[i]).sum();
            let u0 = (lam[0] * dcv[0] - l1r1) / det;
            self.t3[sc.start] = u0;
            for i in 1..d {
                self.t3[sc.start + i] = (dcv[i] - u0 * lam[i]) / lam[0];
            }
        }
    }

    /// The Newton direction for the full residuals (in both the affine and the combined
    /// step, as in CVXOPT's coneqp) and the cone right-hand side in t3 (λ \ d_c):
    /// ξ = r_z + W(λ\d_c); LQ solve with H = P + GᵀW⁻²G, gradient r_x + GᵀW⁻²ξ and
    /// dynamics −r_y; then Δz = W⁻²(GΔx + ξ) and
    /// Δs = W(λ\d_c) − W²Δz (the linearised complementarity, exactly).
    fn direction(&mut self) {
        // wl = W(λ\d_c) in t4.
        for ((t4, t3), wr) in self.t4.iter_mut().zip(&self.t3).zip(&self.wroot) {
            // W = sqrt(s/z) = 1/sqrt(wlin)
            *t4 = t3 / wr;
        }
        for c in 0..self.socs.len() {
            let sc = self.socs[c];
            let d = sc.dim;
            let (wv, eta) = (&self.wv[sc.start..sc.start + d], self.weta[c]);
            w_apply(wv, eta, &self.t3[sc.start..sc.start + d], &mut self.t4[sc.start..sc.start + d]);
        }
        self.kx.copy_from_slice(&self.rx);
        self.ky.copy_from_slice(&self.ry);
        for ((kz, rz), t4) in self.kz.iter_mut().zip(&self.rz).zip(&self.t4) {
            *kz = rz + t4;
        }
        self.solve_kkt();
        // One step of iterative refinement on the unreduced system: H = P + GᵀW⁻²G is
        // formed in floating point with W⁻² entries up to ~1e12 near the optimum, and the
        // dual residual is what that rounding loses (as in CVXOPT's coneqp for SOCPs).
        // Only in the last iterations (residuals within REFINE_NEAR of the tolerance), and
        // only when the first solve's error is not far below the tolerance.
        if !self.refine_now {
            self.apply_wsq(true);
            for ((ds, t4), t3) in self.ds.iter_mut().zip(&self.t4).zip(&self.t3) {
                *ds = t4 - t3;
            }
            return;
        }
        let (dtol, ptol) = self.refine_below;
        let mut last = f64::INFINITY;
        for _ in 0..REFINE_STEPS {
            self.sx.copy_from_slice(&self.dx);
            self.sy.copy_from_slice(&self.dy);
            self.sz.copy_from_slice(&self.dz);
            self.kkt_residual();
            let (de, pe) = (inf_norm(&self.kx), inf_norm(&self.ky).max(inf_norm(&self.kz)));
            // stop when accurate, or when a correction no longer reduces the error
            let err = (de / dtol).max(pe / ptol);
            if err <= 1.0 || err >= 0.5 * last {
                break;
            }
            last = err;
            self.solve_kkt();
            for (d, s) in [(&mut self.dx, &self.sx), (&mut self.dy, &self.sy), (&mut self.dz, &self.sz)] {
                for (d, s) in d.iter_mut().zip(s) {
                    *d += s;
                }
            }
        }
        // Δs = wl − W²Δz
        self.apply_wsq(true);
        for ((ds, t4), t3) in self.ds.iter_mut().zip(&self.t4).zip(&self.t3) {
            *ds = t4 - t3;
        }
    }

    /// Solve P Δx + EᵀΔy + GᵀΔz = −kx, EΔx = −ky, GΔx − W²Δz = −kz into dx, dy, dz:
    /// Δz = W⁻²(GΔx + kz), and the LQ problem with H = P + GᵀW⁻²G, gradient
    /// kx + GᵀW⁻²kz and dynamics −ky gives Δx, Δy.
    fn solve_kkt(&mut self) {
        self.ds.copy_from_slice(&self.kz);
        self.apply_wsq_inv_ds_into_dz();
        for (j, (g, &kx)) in self.grad.iter_mut().zip(&self.kx).enumerate() {
            let mut acc = kx;
            for &(r, v) in &self.gt_entry[self.gt_ptr[j]..self.gt_ptr[j + 1]] {
                acc += v * self.dz[r];
            }
            *g = acc;
        }
        for j in 0..self.n_eq() {
            self.cvec[j] = -self.ky[j];
        }
        self.riccati_solve();
        self.mul_g(false);
        for ((ds, t3), kz) in self.ds.iter_mut().zip(&self.t3).zip(&self.kz) {
            *ds = t3 + kz;
        }
        self.apply_wsq_inv_ds_into_dz();
    }

    /// The residual of the unreduced Newton system at (sx, sy, sz), as the right-hand
    /// side (kx, ky, kz) of the correction: kx = P sx + Eᵀsy + Gᵀsz + r_x,
    /// ky = E sx + r_y, kz = G sx − W² sz + (r_z + wl).
    fn kkt_residual(&mut self) {
        self.apply_wsq(false);
        self.kx.copy_from_slice(&self.rx);
        self.ky.copy_from_slice(&self.ry);
        for r in 0..self.g_h.len() {
            self.kz[r] = self.rz[r] + self.t4[r] - self.t3[r];
        }
        let kkt = kkt!(self);
        kkt.add_product(&self.sx, &self.sy, &self.sz, &mut self.kx, &mut self.ky, &mut self.kz);
    }

    /// t3 = W² dz (`from_dz`) or W² sz.
    fn apply_wsq(&mut self, from_dz: bool) {
        let v = if from_dz { &self.dz } else { &self.sz };
        for ((t, x), w) in self.t3.iter_mut().zip(v).zip(&self.wlin) {
            *t = x / w;
        }
        let mut tmp = [0.0; MAX_SOC];
        for c in 0..self.socs.len() {
            let sc = self.socs[c];
            let d = sc.dim;
            let (wv, eta) = (&self.wv[sc.start..sc.start + d], self.weta[c]);
            w_apply(wv, eta, &v[sc.start..sc.start + d], &mut tmp[..d]);
            w_apply(wv, eta, &tmp[..d], &mut self.t3[sc.start..sc.start + d]);
        }
    }

    fn apply_wsq_inv_ds_into_dz(&mut self) {
        for ((dz, w), ds) in self.dz.iter_mut().zip(&self.wlin).zip(&self.ds) {
            *dz = w * ds;
        }
        for c in 0..self.socs.len() {
            let sc = self.socs[c];
            let d = sc.dim;
            let (wv, eta) = (&self.wv[sc.start..sc.start + d], self.weta[c]);
            let mut tmp = [0.0; MAX_SOC];
            winv_apply(wv, eta, &self.ds[sc.start..sc.start + d], &mut tmp[..d]);
            winv_apply(wv, eta, &tmp[..d], &mut self.dz[sc.start..sc.start + d]);
        }
    }

    /// s + αΔs and z + αΔz strictly inside the cone.
    fn interior_after(&self, alpha: f64) -> bool {
        let nl = self.n_lin;
        let lin = self.s[..nl].iter().zip(&self.ds).zip(self.z.iter().zip(&self.dz));
        for ((s, ds), (z, dz)) in lin {
            if !(s + alpha * ds > 0.0 && z + alpha * dz > 0.0) {
                return false;
            }
        }
        let mut buf = [0.0; MAX_SOC];
        for sc in &self.socs {
            let d = sc.dim;
            for (v, dv) in [(&self.s, &self.ds), (&self.z, &self.dz)] {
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

    /// Largest α with s + αΔs and z + αΔz in the cone (∞ capped at 1e30).
    fn step_length(&self, ds: &[f64], dz: &[f64]) -> f64 {
        let mut alpha = f64::INFINITY;
        let nl = self.n_lin;
        for ((s, &ds), (z, &dz)) in self.s[..nl].iter().zip(ds).zip(self.z.iter().zip(dz)) {
            if ds < 0.0 {
                alpha = alpha.min(-s / ds);
            }
            if dz < 0.0 {
                alpha = alpha.min(-z / dz);
            }
        }
        for sc in &self.socs {
            let rg = sc.start..sc.start + sc.dim;
            alpha = alpha.min(soc_step(&self.s[rg.clone()], &ds[rg.clone()]));
            alpha = alpha.min(soc_step(&self.z[rg.clone()], &dz[rg]));
        }
        alpha.min(1e30)
    }
}

/// Start offsets (`ptr`, n + 1 entries) of each column's entries when the entries with
/// column indices `cols` are sorted by column (a counting sort's first pass: CSR to CSC).
pub(super) fn column_offsets(cols: &[usize], n: usize, ptr: &mut Vec<usize>) {
    ptr.clear();
    ptr.resize(n + 1, 0);
    for &c in cols {
        ptr[c + 1] += 1;
    }
    for j in 0..n {
        ptr[j + 1] += ptr[j];
    }
}

fn reset(v: &mut Vec<f64>, n: usize) {
    v.clear();
    v.resize(n, 0.0);
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |a, b| a.max(b.abs()))
}

/// Shift v into the interior: v + (1 + α)e where α = −(smallest eigenvalue), if α ≥ 0.
fn shift_into_cone(v: &mut [f64], n_lin: usize, socs: &[Soc]) {
    let mut alpha = f64::NEG_INFINITY;
    for &x in &v[..n_lin] {
        alpha = alpha.max(-x);
    }
    for sc in socs {
        let x = &v[sc.start..sc.start + sc.dim];
        let nrm = x[1..].iter().map(|a| a * a).sum::<f64>().sqrt();
        alpha = alpha.max(nrm - x[0]);
    }
    if alpha >= -1e-8 {
        let shift = 1.0 + alpha.max(0.0);
        for x in &mut v[..n_lin] {
            *x += shift;
        }
        for sc in socs {
            v[sc.start] += shift;
        }
    }
}

struct Kkt<'a> {
    nx: &'a [usize],
    nb: &'a [usize],
    off: &'a [usize],
    p_ptr: &'a [usize],
    p_col: &'a [usize],
    p_val: &'a [f64],
    a_dyn: &'a [f64],
    b_dyn: &'a [f64],
    aoff: &'a [usize],
    boff: &'a [usize],
    g_ptr: &'a [usize],
    g_col: &'a [usize],
    g_val: &'a [f64],
    gt_ptr: &'a [usize],
    gt_entry: &'a [(usize, f64)],
}

impl Kkt<'_> {
    /// out_x += P x + Eᵀy + Gᵀz, out_y += E x (E x = x_{k+1} − A x_k − B v_k), out_z += G x.
    fn add_product(&self, x: &[f64], y: &[f64], z: &[f64], out_x: &mut [f64], out_y: &mut [f64], out_z: &mut [f64]) {
        let ns = self.nx.len();
        for (i, ox) in out_x.iter_mut().enumerate() {
            let (p0, p1) = (self.p_ptr[i], self.p_ptr[i + 1]);
            let mut acc = 0.0;
            for (&j, &h) in self.p_col[p0..p1].iter().zip(&self.p_val[p0..p1]) {
                acc += h * x[j];
            }
            *ox += acc;
        }
        let mut e = 0;
        for k in 0..ns - 1 {
            let (nxk, nx1, nbk) = (self.nx[k], self.nx[k + 1], self.nb[k]);
            let a = &self.a_dyn[self.aoff[k]..];
            let b = &self.b_dyn[self.boff[k]..];
            let (ok, o1) = (self.off[k], self.off[k + 1]);
            for i in 0..nx1 {
                let yi = y[e + i];
                let mut acc = x[o1 + i];
                out_x[o1 + i] += yi;
                for l in 0..nxk {
                    acc -= a[i * nxk + l] * x[ok + l];
                    out_x[ok + l] -= a[i * nxk + l] * yi;
                }
                for c in 0..nbk {
                    acc -= b[i * nbk + c] * x[ok + nxk + c];
                    out_x[ok + nxk + c] -= b[i * nbk + c] * yi;
                }
                out_y[e + i] += acc;
            }
            e += nx1;
        }
        for (r, oz) in out_z.iter_mut().enumerate() {
            let (p0, p1) = (self.g_ptr[r], self.g_ptr[r + 1]);
            let mut acc = 0.0;
            for (&c, &g) in self.g_col[p0..p1].iter().zip(&self.g_val[p0..p1]) {
                acc += g * x[c];
            }
            *oz += acc;
        }
        for (j, ox) in out_x.iter_mut().enumerate() {
            let mut acc = *ox;
            for &(r, g) in &self.gt_entry[self.gt_ptr[j]..self.gt_ptr[j + 1]] {
                acc += g * z[r];
            }
            *ox = acc;
        }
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

// The cone kernels below run a few times per cone and Newton solve on 3-dimensional
// cones mostly: inlined, with that case in straight-line code (the same sums in the same
// order as the general loops, so the same results).

/// out = W x with W = η(2vvᵀ − J).
#[inline]
fn w_apply(v: &[f64], eta: f64, x: &[f64], out: &mut [f64]) {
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
fn winv_apply(v: &[f64], eta: f64, x: &[f64], out: &mut [f64]) {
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
fn soc_det(x: &[f64]) -> f64 {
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
    let root = if a.abs() < 1e-300 {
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

/// In-place Cholesky of a row-major symmetric matrix (lower triangle; the diagonal holds
/// 1/L_ii for the solves): false if not PD.
fn cholesky(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = a[j * n + j];
        for l in 0..j {
            d -= a[j * n + l] * a[j * n + l];
        }
        if !(d > 0.0) || !d.is_finite() {
            return false;
        }
        let inv = 1.0 / d.sqrt();
        a[j * n + j] = inv;
        for i in j + 1..n {
            let mut v = a[i * n + j];
            for l in 0..j {
                v -= a[i * n + l] * a[j * n + l];
            }
            a[i * n + j] = v * inv;
        }
    }
    true
}

/// Cholesky with a fallback: when the matrix is numerically semidefinite (W⁻² entries
/// spanning many orders of magnitude near the optimum), retry with a diagonal shift
/// of 1e-12, 1e-10, 1e-8 relative to the largest diagonal entry.
fn cholesky_regularised(a: &mut [f64], n: usize, tmp: &mut Vec<f64>) -> bool {
    tmp.clear();
    tmp.extend_from_slice(a);
    if cholesky(a, n) {
        return true;
    }
    let dmax = (0..n).map(|i| tmp[i * n + i].abs()).fold(0.0, f64::max).max(1e-300);
    for rel in [1e-12, 1e-10, 1e-8] {
        a.copy_from_slice(tmp);
        for i in 0..n {
            a[i * n + i] += rel * dmax;
        }
        if cholesky(a, n) {
            return true;
        }
    }
    false
}

/// Invert a small symmetric positive definite matrix in place (closed forms for 1 × 1
/// and 2 × 2, Cholesky otherwise; `tmp` is scratch): false if it is not PD even after
/// the shifts of `cholesky_regularised`.
fn invert_spd(a: &mut [f64], n: usize, tmp: &mut Vec<f64>) -> bool {
    match n {
        0 => true,
        1 if a[0] > 0.0 && a[0].is_finite() => {
            a[0] = 1.0 / a[0];
            true
        }
        2 => {
            let (p, q, r) = (a[0], 0.5 * (a[1] + a[2]), a[3]);
            let det = p * r - q * q;
            if p > 0.0 && det > 1e-14 * p * r && det.is_finite() {
                a[0] = r / det;
                a[1] = -q / det;
                a[2] = -q / det;
                a[3] = p / det;
                return true;
            }
            invert_by_cholesky(a, n, tmp)
        }
        _ => invert_by_cholesky(a, n, tmp),
    }
}

fn invert_by_cholesky(a: &mut [f64], n: usize, tmp: &mut Vec<f64>) -> bool {
    if !cholesky_regularised(a, n, tmp) {
        return false;
    }
    // tmp holds the original; reuse it for the inverse, column by column.
    tmp.clear();
    tmp.resize(n * n + n, 0.0);
    for c in 0..n {
        let col = &mut tmp[n * n..];
        col.iter_mut().for_each(|x| *x = 0.0);
        col[c] = 1.0;
        chol_solve(a, n, col);
        for r in 0..n {
            tmp[r * n + c] = tmp[n * n + r];
        }
    }
    a.copy_from_slice(&tmp[..n * n]);
    true
}

/// Solve (L Lᵀ) x = b in place.
fn chol_solve(l: &[f64], n: usize, b: &mut [f64]) {
    for i in 0..n {
        let mut v = b[i];
        for j in 0..i {
            v -= l[i * n + j] * b[j];
        }
        b[i] = v * l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut v = b[i];
        for j in i + 1..n {
            v -= l[j * n + i] * b[j];
        }
        b[i] = v * l[i * n + i];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nt_scaling_maps_z_and_s_to_the_same_point() {
        let mut ipm = StageIpm::default();
        ipm.n_lin = 0;
        ipm.socs.push(Soc { start: 0, dim: 3, stage: 0, goff: 0, coff: 0, nc: 0 });
        ipm.s = vec![2.0, 0.5, -0.7];
        ipm.z = vec![1.5, -0.3, 0.9];
        ipm.lam = vec![0.0; 3];
        ipm.wv = vec![0.0; 3];
        ipm.weta = vec![0.0; 1];
        assert!(ipm.update_scaling());
        let (v, eta) = (&ipm.wv, ipm.weta[0]);
        let (mut wz, mut wis, mut back) = ([0.0; 3], [0.0; 3], [0.0; 3]);
        w_apply(v, eta, &ipm.z, &mut wz);
        winv_apply(v, eta, &ipm.s, &mut wis);
        for i in 0..3 {
            assert!((wz[i] - wis[i]).abs() < 1e-12, "{wz:?} vs {wis:?}");
            assert!((wz[i] - ipm.lam[i]).abs() < 1e-12);
        }
        // W⁻¹(W x) = x
        let x = [0.3, -1.2, 2.5];
        w_apply(v, eta, &x, &mut wz);
        winv_apply(v, eta, &wz, &mut back);
        for i in 0..3 {
            assert!((back[i] - x[i]).abs() < 1e-12);
        }
    }

    /// min ½(x₁² + u²) s.t. x₁ = u + 1 and one constraint on u: variables [u, x₁], u in
    /// stage 0, x₁ the state of stage 1.
    fn tiny(cone_rows: &[(Vec<(usize, f64)>, f64)], cones: &[SupportedConeT<f64>]) -> (bool, StageIpmStatus, Vec<f64>) {
        let mut rows = vec![0usize, 0];
        let mut cols = vec![1usize, 0];
        let mut vals = vec![1.0, -1.0];
        let mut b = vec![1.0];
        for (r, (entries, rhs)) in cone_rows.iter().enumerate() {
            for &(c, v) in entries {
                rows.push(r + 1);
                cols.push(c);
                vals.push(v);
            }
            b.push(*rhs);
        }
        let mut all = vec![SupportedConeT::ZeroConeT(1)];
        all.extend_from_slice(cones);
        let mut ipm = StageIpm::default();
        let loaded = ipm.load(
            &[0, 1],
            &[1, 0],
            &[1, 0],
            &[(0, 0), (1, 0)],
            (&[0, 1, 2], &[0, 1], &[1.0, 1.0]),
            &[0.0, 0.0],
            (&rows, &cols, &vals),
            &b,
            &all,
        );
        if !loaded {
            return (false, StageIpmStatus::NotStaged, vec![]);
        }
        let st = ipm.solve(&StageIpmSettings { max_iterations: 50, tolerance: 1e-9 });
        (true, st, ipm.solution.clone())
    }

    #[test]
    fn solves_tiny_staged_qps_with_known_optima() {
        // unconstrained optimum u = −0.5; with u ≥ 0 (−u + s = 0): u = 0, x₁ = 1
        let (ok, st, x) = tiny(&[(vec![(0, -1.0)], 0.0)], &[SupportedConeT::NonnegativeConeT(1)]);
        assert!(ok && st == StageIpmStatus::Solved, "{st:?}");
        assert!(x[0].abs() < 1e-6 && (x[1] - 1.0).abs() < 1e-6, "{x:?}");
        // an inactive bound u ≤ 1: the unconstrained optimum
        let (ok, st, x) = tiny(&[(vec![(0, 1.0)], 1.0)], &[SupportedConeT::NonnegativeConeT(1)]);
        assert!(ok && st == StageIpmStatus::Solved, "{st:?}");
        assert!((x[0] + 0.5).abs() < 1e-6 && (x[1] - 0.5).abs() < 1e-6, "{x:?}");
        // ‖u‖ ≤ 0.3 as the cone (0.3, u): u = −0.3, x₁ = 0.7
        let (ok, st, x) = tiny(&[(vec![], 0.3), (vec![(0, -1.0)], 0.0)], &[SupportedConeT::SecondOrderConeT(2)]);
        assert!(ok && st == StageIpmStatus::Solved, "{st:?}");
        assert!((x[0] + 0.3).abs() < 1e-6 && (x[1] - 0.7).abs() < 1e-6, "{x:?}");
    }

    #[test]
    fn rejects_rows_that_span_stages() {
        // u + x₁ ≤ 1 reads stage 0 and stage 1: not staged, Clarabel takes such a QP
        let (ok, _, _) = tiny(&[(vec![(0, 1.0), (1, 1.0)], 1.0)], &[SupportedConeT::NonnegativeConeT(1)]);
        assert!(!ok);
        // a cone kind it does not handle
        let (ok, _, _) = tiny(&[(vec![(0, 1.0)], 1.0)], &[SupportedConeT::ExponentialConeT()]);
        assert!(!ok);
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

    #[test]
    fn small_spd_inverses_are_inverses() {
        let mut tmp = Vec::new();
        for m in [vec![2.5], vec![4.0, 1.0, 1.0, 3.0], vec![4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0]] {
            let n = (m.len() as f64).sqrt() as usize;
            let mut inv = m.clone();
            assert!(invert_spd(&mut inv, n, &mut tmp));
            for i in 0..n {
                for j in 0..n {
                    let v: f64 = (0..n).map(|l| m[i * n + l] * inv[l * n + j]).sum();
                    assert!((v - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12, "{m:?}");
                }
            }
        }
        let mut bad = vec![1.0, 2.0, 2.0, 1.0];
        assert!(!invert_spd(&mut bad, 2, &mut tmp));
    }

    #[test]
    fn cholesky_solves_a_spd_system() {
        let mut a = vec![4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0];
        let orig = a.clone();
        assert!(cholesky(&mut a, 3));
        let mut b = vec![1.0, 2.0, 3.0];
        chol_solve(&a, 3, &mut b);
        for i in 0..3 {
            let v: f64 = (0..3).map(|j| orig[i * 3 + j] * b[j]).sum();
            assert!((v - [1.0, 2.0, 3.0][i]).abs() < 1e-12);
        }
        let mut bad = vec![1.0, 2.0, 2.0, 1.0];
        assert!(!cholesky(&mut bad, 2));
    }
}
