//! The optimal-control structure of a loaded QP and the problem data in stage order.
//!
//! `load` reads Clarabel's form of the QP (P upper-triangular CSC, A as row-ordered triplets, b, the
//! cone list) and a map from each variable to its stage, checks the structure, and builds once what every
//! iteration reads: stage dimensions, offsets and index maps ([`Layout`]) and the stage-ordered data
//! ([`Data`]: dense stage Hessians of P, P in CSR, the dynamics blocks A_k, B_k, c_k, the inequality rows
//! G in CSR with their transpose, each cone's dense G block). The Riccati side then groups the slacks into
//! blocks (`find_separable_blocks`), the Newton side places every Hessian term (`place_hessian_terms`).
//! A QP without the structure is refused with its reason ([`QpRefusal`]).

use clarabel::solver::SupportedConeT;

use super::cones::MAX_SOC;
use super::{reset, StageIpm};

/// Why [`StageIpm::load`] refused a QP (the caller then solves it another way). Rows are
/// numbered as in the given A and b, cones by their place in the given cone list,
/// variables by their index in q.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum QpRefusal {
    #[error("the stage lists are empty")]
    NoStages,
    #[error("{what}: expected {expected}, got {got}")]
    DimensionMismatch { what: &'static str, expected: usize, got: usize },
    #[error("stage 0 has {nx} states (its state is measured, not a variable)")]
    InitialState { nx: usize },
    #[error("stage {stage} has {nb} inputs but only {nv} controls")]
    InputsExceedControls { stage: usize, nb: usize, nv: usize },
    #[error("variable {var} maps to ({stage}, {local}), outside the stages")]
    VariableOutsideStages { var: usize, stage: usize, local: usize },
    #[error("variables {first} and {var} both map to ({stage}, {local})")]
    VariableRepeated { first: usize, var: usize, stage: usize, local: usize },
    #[error("P couples variables {row} and {col} of stages {stages:?}")]
    CostSpansStages { row: usize, col: usize, stages: (usize, usize) },
    #[error("the first cone is not the zero cone of the {expected} dynamics rows")]
    NoDynamicsCone { expected: usize },
    #[error("row {row} is no dynamics row x_(k+1),i − A x_k − B u_k = c")]
    NotDynamics { row: usize },
    #[error("row {row} repeats the dynamics of state {state} of stage {stage}")]
    DynamicsRepeated { row: usize, stage: usize, state: usize },
    #[error("dynamics row {row} reads variable {var}, a control beyond the inputs")]
    SlackInDynamics { row: usize, var: usize },
    #[error("cone {cone} is of a kind not handled (zero cone after the first, exponential, power, semidefinite)")]
    UnsupportedCone { cone: usize },
    #[error("cone {cone} is a nonnegative cone after a second-order cone")]
    NonnegativeAfterSoc { cone: usize },
    #[error("row {row} reads stages {stages:?}")]
    RowSpansStages { row: usize, stages: (usize, usize) },
    #[error("the rows of cone {cone} read stages {stages:?}")]
    ConeSpansStages { cone: usize, stages: (usize, usize) },
    #[error("second-order cone {cone} has dimension {dim} (1 to {max} handled)", max = MAX_SOC)]
    ConeDimension { cone: usize, dim: usize },
    #[error("A's entries do not fill the cones' {rows} rows in row order ({unread} entries left over)")]
    RowsOutOfOrder { rows: usize, unread: usize },
    #[error("stage {stage}: slacks of two blocks share a Hessian entry")]
    SlackBlocks { stage: usize },
}

/// Where each original variable lives: (stage, index within the stage's [x; v]).
pub type StageMap = [(usize, usize)];

/// A second-order cone of the inequality rows.
#[derive(Clone, Copy, Debug)]
pub(super) struct Soc {
    /// First row (within the inequality rows) and dimension.
    pub(super) start: usize,
    pub(super) dim: usize,
    pub(super) stage: usize,
    /// Offset of its dense G block (dim × nc) over the nc stage-local columns listed at
    /// `gcols[coff..coff + nc]` (the union of its rows' patterns).
    pub(super) goff: usize,
    pub(super) coff: usize,
    pub(super) nc: usize,
}

/// Stage dimensions, offsets and the index maps of a loaded QP.
#[derive(Default)]
pub(super) struct Layout {
    pub(super) n_stages: usize,
    pub(super) nx: Vec<usize>,
    pub(super) nv: Vec<usize>,
    /// Leading entries of v_k that enter the dynamics (the inputs).
    pub(super) nb: Vec<usize>,
    /// Stage-ordered index of stage k's first variable.
    pub(super) off: Vec<usize>,
    pub(super) dim: usize,
    /// Original variable index → stage-ordered index.
    pub(super) perm: Vec<usize>,
    /// Offsets of stage k's dense Hessian in `Data::h0` and of its dynamics blocks
    /// c_k, D_k in `Data`.
    pub(super) hoff: Vec<usize>,
    pub(super) coff: Vec<usize>,
    pub(super) doff: Vec<usize>,
    /// First row of D_k in `Data::d_ptr`.
    pub(super) drow: Vec<usize>,
    /// Stage of each inequality row; the first `n_lin` rows are nonnegative, the cones
    /// follow.
    pub(super) row_stage: Vec<usize>,
    pub(super) n_lin: usize,
    pub(super) socs: Vec<Soc>,
    pub(super) gcols: Vec<usize>,
    // --- separable variables (v beyond the inputs): eliminated blockwise before the
    // Riccati recursion; blocks are the groups of them that share a row or a cost term.
    /// Stage-ordered indices of the separable variables, grouped by block.
    pub(super) sig_idx: Vec<usize>,
    /// Blocks (start in sig_idx, length), stage k's at blk_ptr[k]..blk_ptr[k+1].
    pub(super) blk: Vec<(usize, usize)>,
    pub(super) blk_ptr: Vec<usize>,
    /// Per block: offsets of H_σσ⁻¹ (len²) and of T = H_σσ⁻¹ H_σy (len × ny) in the
    /// factors.
    pub(super) lsig_off: Vec<usize>,
    pub(super) tsig_off: Vec<usize>,
    /// Per variable: (block, position in the block) for a separable one (load only).
    pub(super) sig_pos: Vec<(usize, usize)>,
    // --- the pieces of H = P + GᵀW⁻²G in `Factors::hq`: reduced stage Hessians over
    // y = (x, u) ((nx + nb)² each, at hroff), then per block H_σσ (upper triangle, at
    // hq_ss + lsig_off) and H_σy (len × ny, at hq_sy + tsig_off).
    pub(super) hroff: Vec<usize>,
    pub(super) hq_ss: usize,
    pub(super) hq_sy: usize,
    /// Places in `hq` of the upper-triangle entry pairs of each nonnegative row (in the
    /// order of `hessian`'s pair loop; load only) and of each cone's nc × nc Gram matrix
    /// (upper triangle, from cone_toff).
    pub(super) row_tgt: Vec<usize>,
    /// Start of each place's terms in `Data::hq_terms`.
    pub(super) hq_ptr: Vec<usize>,
    pub(super) cone_tgt: Vec<usize>,
    pub(super) cone_toff: Vec<usize>,
    /// Riccati offsets per stage: P_k (nx²), K_k (nb × nx), the input Cholesky factor
    /// (nb²) and the reduced gradient (nx + nb).
    pub(super) xoff_p: Vec<usize>,
    pub(super) koff: Vec<usize>,
    pub(super) loff: Vec<usize>,
    pub(super) groff: Vec<usize>,
}

/// The QP's data in stage order.
#[derive(Default)]
pub(super) struct Data {
    /// Dense stage Hessians of ½xᵀPx ((nx+nv)² each, at `Layout::hoff`).
    pub(super) h0: Vec<f64>,
    /// P in CSR over the stage-ordered variables (its nonzeros only: the dense stage
    /// blocks are mostly zero), for the products with P.
    pub(super) p_ptr: Vec<usize>,
    pub(super) p_col: Vec<usize>,
    pub(super) p_val: Vec<f64>,
    pub(super) q: Vec<f64>,
    /// Dynamics x_{k+1} = D_k (x_k, u_k) + c_k: D_k = [A_k B_k] (nx_{k+1} × (nx_k + nb_k),
    /// row-major) and c_k.
    pub(super) c_dyn: Vec<f64>,
    pub(super) d_dyn: Vec<f64>,
    /// The nonzeros of each row of the D_k (rows of all stages in order, at
    /// `Layout::drow`): (column, value). A rigid body's D_k has 30 of its 216 entries
    /// nonzero, and the Riccati products skip the rest.
    pub(super) d_ptr: Vec<usize>,
    pub(super) d_nz: Vec<(usize, f64)>,
    /// Inequality rows G (CSR over stage-ordered columns, each row's entries sorted by
    /// column) and h; nonnegative rows first.
    pub(super) g_ptr: Vec<usize>,
    pub(super) g_col: Vec<usize>,
    pub(super) g_val: Vec<f64>,
    pub(super) g_h: Vec<f64>,
    /// Gᵀ (CSC of G: per column its rows in increasing order): the products Gᵀz gather
    /// per column, rather than scatter per row into entries that many rows share (a
    /// chain of dependent stores); the sums keep the row order.
    pub(super) gt_ptr: Vec<usize>,
    pub(super) gt_entry: Vec<(usize, f64)>,
    /// Each cone's dense G block (at `Soc::goff`).
    pub(super) gdense: Vec<f64>,
    /// P's share of the Hessian pieces (laid out as `Factors::hq`).
    pub(super) hq0: Vec<f64>,
    /// The nonnegative rows' terms gathered per place in `hq` (from `Layout::hq_ptr`; in
    /// row order): (row, g_a, g_b) adds (z/s)_row g_a g_b.
    pub(super) hq_terms: Vec<(usize, f64, f64)>,
}

impl Layout {
    pub(super) fn capacity(&self) -> usize {
        let index_lists = [
            &self.nx,
            &self.nv,
            &self.nb,
            &self.off,
            &self.perm,
            &self.hoff,
            &self.coff,
            &self.doff,
            &self.drow,
            &self.row_stage,
            &self.gcols,
            &self.sig_idx,
            &self.blk_ptr,
            &self.lsig_off,
            &self.tsig_off,
            &self.hroff,
            &self.row_tgt,
            &self.hq_ptr,
            &self.cone_tgt,
            &self.cone_toff,
            &self.xoff_p,
            &self.koff,
            &self.loff,
            &self.groff,
        ];
        index_lists.iter().map(|v| v.capacity()).sum::<usize>()
            + self.socs.capacity()
            + self.blk.capacity()
            + self.sig_pos.capacity()
    }

    pub(super) fn stage_of(&self, j: usize) -> usize {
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
}

impl Data {
    pub(super) fn capacity(&self) -> usize {
        let values =
            [&self.h0, &self.p_val, &self.q, &self.c_dyn, &self.d_dyn, &self.g_val, &self.g_h, &self.gdense, &self.hq0];
        let indices = [&self.p_ptr, &self.p_col, &self.g_ptr, &self.g_col, &self.gt_ptr, &self.d_ptr];
        values.iter().map(|v| v.capacity()).sum::<usize>()
            + indices.iter().map(|v| v.capacity()).sum::<usize>()
            + self.gt_entry.capacity()
            + self.d_nz.capacity()
            + self.hq_terms.capacity()
    }
}

/// The cost in Clarabel's form: P upper-triangular CSC (column pointers, row indices,
/// values).
pub type Csc<'a> = (&'a [usize], &'a [usize], &'a [f64]);
/// A in Clarabel's rows as triplets in row order (rows, columns, values).
pub type Triplets<'a> = (&'a [usize], &'a [usize], &'a [f64]);

impl StageIpm {
    /// Load the conic QP (Clarabel's form: `P` upper-triangular CSC, `A` as row-ordered
    /// triplets, `b`, `cones`) with `map` giving each variable's stage and local index,
    /// `nx`/`nv` the stage sizes and `nb` the inputs entering the dynamics. The first
    /// cone must be the zero cone of the dynamics x_{k+1} = A_k x_k + B_k u_k + c_k
    /// (one row per state of stages 1.., +1 on x_{k+1}), followed by nonnegative cones
    /// and then second-order cones, each row and each cone within one stage. A problem
    /// without that structure is refused with the reason (and [`StageIpm::solve`] then
    /// returns `NotStaged` until a load succeeds).
    #[allow(clippy::too_many_arguments, reason = "Clarabel's (P, q, A, b, cones) with the stage sizes and map")]
    pub fn load(
        &mut self,
        nx: &[usize],
        nv: &[usize],
        nb: &[usize],
        map: &StageMap,
        p: Csc,
        q: &[f64],
        a: Triplets,
        b: &[f64],
        cones: &[SupportedConeT<f64>],
    ) -> Result<(), QpRefusal> {
        let mut parts = || {
            check_shapes(map.len(), p, a, b, cones)?;
            self.load_stages(nx, nv, nb, map, q.len())?;
            self.load_cost(map, p, q)?;
            let (t, n_eq) = self.load_dynamics(map, a, b, cones.first())?;
            self.load_rows(map, a, b, cones, t, n_eq)?;
            self.size_iterates(n_eq);
            self.find_separable_blocks();
            self.place_hessian_terms()?;
            self.size_riccati(map.len());
            Ok(())
        };
        let loaded = parts();
        if loaded.is_err() {
            self.lay.n_stages = 0;
        }
        loaded
    }

    /// Stage sizes and offsets, and the stage-ordered index of each variable.
    fn load_stages(
        &mut self,
        nx: &[usize],
        nv: &[usize],
        nb: &[usize],
        map: &StageMap,
        nq: usize,
    ) -> Result<(), QpRefusal> {
        let ns = nx.len();
        if ns == 0 {
            return Err(QpRefusal::NoStages);
        }
        for (what, got) in [("stages of nv", nv.len()), ("stages of nb", nb.len())] {
            if got != ns {
                return Err(QpRefusal::DimensionMismatch { what, expected: ns, got });
            }
        }
        if nx[0] != 0 {
            return Err(QpRefusal::InitialState { nx: nx[0] });
        }
        if nq != map.len() {
            return Err(QpRefusal::DimensionMismatch { what: "entries of q", expected: map.len(), got: nq });
        }
        let lay = &mut self.lay;
        lay.n_stages = ns;
        lay.nx.clear();
        lay.nx.extend_from_slice(nx);
        lay.nv.clear();
        lay.nv.extend_from_slice(nv);
        lay.nb.clear();
        lay.nb.extend_from_slice(nb);
        lay.off.clear();
        lay.hoff.clear();
        let mut o = 0;
        let mut ho = 0;
        for k in 0..ns {
            if nb[k] > nv[k] {
                return Err(QpRefusal::InputsExceedControls { stage: k, nb: nb[k], nv: nv[k] });
            }
            lay.off.push(o);
            lay.hoff.push(ho);
            o += nx[k] + nv[k];
            ho += (nx[k] + nv[k]) * (nx[k] + nv[k]);
        }
        lay.dim = o;
        if map.len() != o {
            return Err(QpRefusal::DimensionMismatch { what: "variables in the stages", expected: map.len(), got: o });
        }
        lay.perm.clear();
        // first original variable at each stage-ordered index (to find repeats)
        let seen = &mut self.work.uf;
        seen.clear();
        seen.resize(o, usize::MAX);
        for (var, &(k, l)) in map.iter().enumerate() {
            if k >= ns || l >= nx[k] + nv[k] {
                return Err(QpRefusal::VariableOutsideStages { var, stage: k, local: l });
            }
            let g = lay.off[k] + l;
            if seen[g] != usize::MAX {
                return Err(QpRefusal::VariableRepeated { first: seen[g], var, stage: k, local: l });
            }
            seen[g] = var;
            lay.perm.push(g);
        }
        Ok(())
    }

    /// Dense stage Hessians of P, P in CSR over the stage order, and q in stage order.
    fn load_cost(&mut self, map: &StageMap, p: Csc, q: &[f64]) -> Result<(), QpRefusal> {
        let (lay, data) = (&self.lay, &mut self.data);
        let (nx, nv) = (&lay.nx, &lay.nv);
        let ho = lay.hoff[lay.n_stages - 1] + (nx[lay.n_stages - 1] + nv[lay.n_stages - 1]).pow(2);
        reset(&mut data.h0, ho);
        reset(&mut data.q, lay.dim);
        for (j, &qj) in q.iter().enumerate() {
            data.q[lay.perm[j]] = qj;
        }
        let (pcol, prow, pval) = p;
        for c in 0..map.len() {
            for idx in pcol[c]..pcol[c + 1] {
                let r = prow[idx];
                let (gi, gj) = (lay.perm[r], lay.perm[c]);
                let (ki, kj) = (map[r].0, map[c].0);
                if ki != kj {
                    return Err(QpRefusal::CostSpansStages { row: r, col: c, stages: (ki, kj) });
                }
                let sd = nx[ki] + nv[ki];
                let (li, lj) = (gi - lay.off[ki], gj - lay.off[ki]);
                let base = lay.hoff[ki];
                data.h0[base + li * sd + lj] += pval[idx];
                if li != lj {
                    data.h0[base + lj * sd + li] += pval[idx];
                }
            }
        }
        data.p_ptr.clear();
        data.p_col.clear();
        data.p_val.clear();
        data.p_ptr.push(0);
        for k in 0..lay.n_stages {
            let sd = nx[k] + nv[k];
            for i in 0..sd {
                for j in 0..sd {
                    let h = data.h0[lay.hoff[k] + i * sd + j];
                    if h != 0.0 {
                        data.p_col.push(lay.off[k] + j);
                        data.p_val.push(h);
                    }
                }
                data.p_ptr.push(data.p_col.len());
            }
        }
        Ok(())
    }

    /// The dynamics blocks from the leading zero cone's rows. Returns the cursor in A's
    /// triplets after those rows and their number.
    fn load_dynamics(
        &mut self,
        map: &StageMap,
        a: Triplets,
        b: &[f64],
        first: Option<&SupportedConeT<f64>>,
    ) -> Result<(usize, usize), QpRefusal> {
        let (lay, data) = (&mut self.lay, &mut self.data);
        let (ns, nx, nb) = (lay.n_stages, &lay.nx, &lay.nb);
        lay.doff.clear();
        lay.coff.clear();
        let (mut dof, mut co) = (0, 0);
        for k in 0..ns - 1 {
            lay.doff.push(dof);
            lay.coff.push(co);
            dof += nx[k + 1] * (nx[k] + nb[k]);
            co += nx[k + 1];
        }
        reset(&mut data.d_dyn, dof);
        reset(&mut data.c_dyn, co);
        let n_eq: usize = nx[1..].iter().sum();
        let (arow, acol, aval) = a;
        match first {
            Some(SupportedConeT::ZeroConeT(d)) if *d == n_eq => {}
            _ => return Err(QpRefusal::NoDynamicsCone { expected: n_eq }),
        }
        // first row read for each state of stages 1.. (to find repeats)
        let seen = &mut self.work.uf;
        seen.clear();
        seen.resize(n_eq, usize::MAX);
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
            let Some((k1, i)) = target else { return Err(QpRefusal::NotDynamics { row: r }) };
            let k = k1 - 1;
            if seen[lay.coff[k] + i] != usize::MAX {
                return Err(QpRefusal::DynamicsRepeated { row: r, stage: k1, state: i });
            }
            seen[lay.coff[k] + i] = r;
            data.c_dyn[lay.coff[k] + i] = b[r];
            for idx in t0..t {
                let (kk, l) = map[acol[idx]];
                if kk == k1 {
                    continue;
                }
                if l >= nx[k] + nb[k] {
                    return Err(QpRefusal::SlackInDynamics { row: r, var: acol[idx] });
                }
                data.d_dyn[lay.doff[k] + i * (nx[k] + nb[k]) + l] = -aval[idx];
            }
        }
        lay.drow.clear();
        data.d_ptr.clear();
        data.d_nz.clear();
        data.d_ptr.push(0);
        for k in 0..ns - 1 {
            lay.drow.push(data.d_ptr.len() - 1);
            let ny = nx[k] + nb[k];
            for row in data.d_dyn[lay.doff[k]..][..nx[k + 1] * ny].chunks_exact(ny.max(1)) {
                data.d_nz.extend(row.iter().enumerate().filter(|(_, v)| **v != 0.0).map(|(j, &v)| (j, v)));
                data.d_ptr.push(data.d_nz.len());
            }
        }
        Ok((t, n_eq))
    }

    /// The inequality rows (nonnegative cones, then second-order cones) from triplet `t`
    /// on: G in CSR with its row stages, the cone list with each cone's dense block, Gᵀ.
    fn load_rows(
        &mut self,
        map: &StageMap,
        a: Triplets,
        b: &[f64],
        cones: &[SupportedConeT<f64>],
        mut t: usize,
        n_eq: usize,
    ) -> Result<(), QpRefusal> {
        let (lay, data) = (&mut self.lay, &mut self.data);
        let (arow, acol, aval) = a;
        let nnz = arow.len();
        data.g_ptr.clear();
        data.g_col.clear();
        data.g_val.clear();
        data.g_h.clear();
        lay.row_stage.clear();
        lay.socs.clear();
        lay.gcols.clear();
        data.g_ptr.push(0);
        let mut r = n_eq;
        let mut seen_soc = false;
        let mut goff = 0;
        lay.n_lin = 0;
        for (ci, cone) in cones.iter().enumerate().skip(1) {
            let (d, is_soc) = match cone {
                SupportedConeT::NonnegativeConeT(d) if !seen_soc => (*d, false),
                SupportedConeT::SecondOrderConeT(d) => {
                    seen_soc = true;
                    (*d, true)
                }
                SupportedConeT::NonnegativeConeT(_) => return Err(QpRefusal::NonnegativeAfterSoc { cone: ci }),
                _ => return Err(QpRefusal::UnsupportedCone { cone: ci }),
            };
            let cone_start = data.g_h.len();
            let mut cone_stage: Option<usize> = None;
            for _ in 0..d {
                let t0 = t;
                while t < nnz && arow[t] == r {
                    t += 1;
                }
                let mut st: Option<usize> = None;
                for idx in t0..t {
                    let k = map[acol[idx]].0;
                    if let Some(s) = st.filter(|&s| s != k) {
                        return Err(QpRefusal::RowSpansStages { row: r, stages: (s, k) });
                    }
                    st = Some(k);
                    data.g_col.push(lay.perm[acol[idx]]);
                    data.g_val.push(aval[idx]);
                }
                // sort the row's entries by column (insertion sort: a handful of entries)
                let rs = *data.g_ptr.last().unwrap_or(&0);
                for i in rs + 1..data.g_col.len() {
                    let mut j = i;
                    while j > rs && data.g_col[j - 1] > data.g_col[j] {
                        data.g_col.swap(j - 1, j);
                        data.g_val.swap(j - 1, j);
                        j -= 1;
                    }
                }
                data.g_ptr.push(data.g_col.len());
                data.g_h.push(b[r]);
                if let (true, Some(s)) = (is_soc, st) {
                    if let Some(c) = cone_stage.filter(|&c| c != s) {
                        return Err(QpRefusal::ConeSpansStages { cone: ci, stages: (c, s) });
                    }
                    cone_stage = st;
                }
                lay.row_stage.push(st.unwrap_or(0));
                r += 1;
            }
            if is_soc {
                if d == 0 || d > MAX_SOC {
                    return Err(QpRefusal::ConeDimension { cone: ci, dim: d });
                }
                let stage = cone_stage.unwrap_or(0);
                // rows without entries (a cone's constant first row) take the cone's stage
                for rr in cone_start..cone_start + d {
                    lay.row_stage[rr] = stage;
                }
                let coff = lay.gcols.len();
                let base = lay.off[stage];
                for rr in cone_start..cone_start + d {
                    for idx in data.g_ptr[rr]..data.g_ptr[rr + 1] {
                        let l = data.g_col[idx] - base;
                        if !lay.gcols[coff..].contains(&l) {
                            lay.gcols.push(l);
                        }
                    }
                }
                lay.gcols[coff..].sort_unstable();
                let nc = lay.gcols.len() - coff;
                lay.socs.push(Soc { start: cone_start, dim: d, stage, goff, coff, nc });
                goff += d * nc;
            } else {
                lay.n_lin += d;
            }
        }
        if t != nnz || r != b.len() {
            return Err(QpRefusal::RowsOutOfOrder { rows: r, unread: nnz - t });
        }
        reset(&mut data.gdense, goff);
        for c in 0..lay.socs.len() {
            let sc = lay.socs[c];
            let base = lay.off[sc.stage];
            let cols = &lay.gcols[sc.coff..sc.coff + sc.nc];
            for i in 0..sc.dim {
                let row = sc.start + i;
                for idx in data.g_ptr[row]..data.g_ptr[row + 1] {
                    let j = cols.iter().position(|&l| l == data.g_col[idx] - base).unwrap_or(0);
                    data.gdense[sc.goff + i * sc.nc + j] += data.g_val[idx];
                }
            }
        }
        let (m_rows, o) = (data.g_h.len(), lay.dim);
        column_offsets(&data.g_col, o, &mut data.gt_ptr);
        data.gt_entry.clear();
        data.gt_entry.resize(data.g_col.len(), (0, 0.0));
        // per-column cursor
        let uf = &mut self.work.uf;
        uf.clear();
        uf.extend_from_slice(&data.gt_ptr[..o]);
        for r in 0..m_rows {
            for idx in data.g_ptr[r]..data.g_ptr[r + 1] {
                let c = data.g_col[idx];
                data.gt_entry[uf[c]] = (r, data.g_val[idx]);
                uf[c] += 1;
            }
        }
        Ok(())
    }
}

/// Index and length checks on the given arrays, so that reading them cannot go out of
/// bounds: P's column pointers and row indices, A's triplets, and b against the cones'
/// total dimension.
fn check_shapes(n: usize, p: Csc, a: Triplets, b: &[f64], cones: &[SupportedConeT<f64>]) -> Result<(), QpRefusal> {
    let (pcol, prow, pval) = p;
    let mismatch = |what, expected, got| Err(QpRefusal::DimensionMismatch { what, expected, got });
    if pcol.len() != n + 1 {
        return mismatch("column pointers of P", n + 1, pcol.len());
    }
    let pnz = pcol[n];
    if prow.len() < pnz || pval.len() < pnz || pcol.windows(2).any(|w| w[0] > w[1]) {
        return mismatch("entries of P", pnz, prow.len().min(pval.len()));
    }
    if let Some(&r) = prow[..pnz].iter().find(|&&r| r >= n) {
        return mismatch("row index of P below", n, r);
    }
    let (arow, acol, aval) = a;
    if acol.len() != arow.len() || aval.len() != arow.len() {
        return mismatch("entries of A's columns and values", arow.len(), acol.len().min(aval.len()));
    }
    if let Some(&c) = acol.iter().find(|&&c| c >= n) {
        return mismatch("column index of A below", n, c);
    }
    // the rows of the cones up to the first of a kind not handled (refused when read)
    let mut rows = 0;
    let mut all_handled = true;
    for cone in cones {
        match cone {
            SupportedConeT::ZeroConeT(d)
            | SupportedConeT::NonnegativeConeT(d)
            | SupportedConeT::SecondOrderConeT(d) => rows += d,
            _ => {
                all_handled = false;
                break;
            }
        }
    }
    if rows > b.len() || (all_handled && rows != b.len()) {
        return mismatch("rows of b (the cones' total dimension)", rows, b.len());
    }
    Ok(())
}

/// Start offsets (`ptr`, n + 1 entries) of each column's entries when the entries with
/// column indices `cols` are sorted by column (a counting sort's first pass: CSR to CSC).
pub(crate) fn column_offsets(cols: &[usize], n: usize, ptr: &mut Vec<usize>) {
    ptr.clear();
    ptr.resize(n + 1, 0);
    for &c in cols {
        ptr[c + 1] += 1;
    }
    for j in 0..n {
        ptr[j + 1] += ptr[j];
    }
}
