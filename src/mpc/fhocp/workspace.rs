//! The preallocated buffers of one agent's controller: the plan and its linearisation,
//! the constraint instances and their row masks, the QP data (triplets, CSC, cost) and
//! the structured solver's stage map. [`DnmpcController::reserve`] sizes them once, so
//! that a solve allocates nothing while the QP's pattern is unchanged.

use clarabel::solver::SupportedConeT;

use super::DnmpcController;
use crate::mpc::constraints::Instance;

/// No QP column (a slack that no row of the QP uses).
pub(super) const NO_COL: usize = usize::MAX;

/// Preallocated buffers of one agent's controller.
#[derive(Default)]
pub(super) struct Workspace {
    pub(super) ubar: Vec<f64>,
    pub(super) ucand: Vec<f64>,
    /// ũ of this solve (the warm start before the SCP), kept for the fallback chain.
    pub(super) ushift: Vec<f64>,
    /// The previous optimum (valid when `DnmpcController::previous` is set).
    pub(super) uprev: Vec<f64>,
    pub(super) zbar: Vec<f64>,
    pub(super) zcand: Vec<f64>,
    pub(super) sens: Vec<f64>,
    /// Per point s: ∂z_s/∂z_k (n × n) and ∂z_s/∂u_k (n × m) from the stage point k that
    /// starts its interval (the lifted QP's local sensitivities).
    pub(super) phi: Vec<f64>,
    pub(super) gam: Vec<f64>,
    pub(super) instances: Vec<Instance>,
    pub(super) centers: Vec<[f64; 3]>,
    /// The positions of the plan this agent published last (kept with
    /// `flow.consistency_bound` only; valid when `DnmpcController::previous` is set).
    pub(super) published: Vec<[f64; 3]>,
    /// Per (instance, point): which rows the FHOCP has (ROW_* bits); the merit and the
    /// margins read these.
    pub(super) rows: Vec<u8>,
    /// The subset the current QP carries (`solver.qp_screening` leaves out rows far
    /// from active; equal to `rows` without screening).
    pub(super) qp_rows: Vec<u8>,
    /// Screened rows near active at the last QP's solution (`restore_violated_rows`).
    pub(super) near: Vec<u8>,
    /// QP columns of the tube slack t and the nominal slack w per (instance, interval)
    /// (`NO_COL`: no row of the QP uses it, so it is left out), their stage order in
    /// the QP (all t, then all w), and how many of them there are.
    pub(super) tcol: Vec<usize>,
    pub(super) wcol: Vec<usize>,
    pub(super) n_slack_cols: usize,
    /// Per point: how far the last QP's solution moved the position from its
    /// linearisation point (screening keeps rows within that much more of active).
    pub(super) moved: Vec<f64>,
    // QP data: triplets in row order, then CSC.
    pub(super) a_rows: Vec<usize>,
    pub(super) a_cols: Vec<usize>,
    pub(super) a_vals: Vec<f64>,
    pub(super) b: Vec<f64>,
    pub(super) q: Vec<f64>,
    pub(super) cones: Vec<SupportedConeT<f64>>,
    pub(super) a_colptr: Vec<usize>,
    pub(super) a_rowval: Vec<usize>,
    pub(super) a_nzval: Vec<f64>,
    pub(super) p_colptr: Vec<usize>,
    pub(super) p_rowval: Vec<usize>,
    pub(super) p_nzval: Vec<f64>,
    pub(super) hess: Vec<f64>,
    pub(super) grad: Vec<f64>,
    pub(super) tmp: Vec<f64>,
    pub(super) count: Vec<usize>,
    pub(super) signature: Vec<usize>,
    /// The last QP's solution (original variable order), status and iterations.
    pub(super) qp_x: Vec<f64>,
    /// Stage map of the lifted QP for the structured solver.
    pub(super) stage_map: Vec<(usize, usize)>,
    pub(super) stage_nx: Vec<usize>,
    pub(super) stage_nv: Vec<usize>,
    pub(super) stage_nb: Vec<usize>,
}

/// What one agent's workspace is sized for: the other agents its local view can hold
/// (each an inter-agent constraint), its neighbours (each a connectivity constraint too)
/// and the obstacles it can know.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Capacity {
    pub others: usize,
    pub neighbours: usize,
    pub obstacles: usize,
}

impl DnmpcController {
    /// Size the workspace for up to `n_agents` agents (this one included) and
    /// `n_obstacles` obstacles, every other agent a neighbour, so that the buffers never
    /// grow during a run. Without it they grow on first use.
    pub fn reserve(&mut self, n_agents: usize, n_obstacles: usize) {
        let others = n_agents.saturating_sub(1);
        self.reserve_for(Capacity { others, neighbours: others, obstacles: n_obstacles });
    }

    /// Size the workspace for a local view of at most `cap` (the policy passes
    /// [`crate::world::view_capacity`]: what agent i can sense, not the scenario's N).
    pub fn reserve_for(&mut self, cap: Capacity) {
        let pts = self.points();
        let dim = self.model.as_dyn().position_indices().len();
        let lifted = self.cfg.solver.qp_lifted_states;
        let Sizes { inst, nv, rows, entries, cones, p_nnz, .. } =
            Sizes::new(self.n, self.m, self.horizon, pts, dim, cap, lifted);
        let big_n = self.horizon;
        let ws = &mut self.ws;
        let grow = |v: &mut Vec<usize>, k: usize| v.reserve(k.saturating_sub(v.len()));
        ws.instances.reserve(inst.saturating_sub(ws.instances.len()));
        ws.centers.reserve((inst * pts).saturating_sub(ws.centers.len()));
        ws.rows.reserve((inst * pts).saturating_sub(ws.rows.len()));
        ws.qp_rows.reserve((inst * pts).saturating_sub(ws.qp_rows.len()));
        ws.near.reserve((inst * pts).saturating_sub(ws.near.len()));
        ws.moved.reserve(pts.saturating_sub(ws.moved.len()));
        ws.published.reserve(pts.saturating_sub(ws.published.len()));
        grow(&mut ws.tcol, inst * big_n);
        grow(&mut ws.wcol, inst * big_n);
        grow(&mut ws.a_rows, entries);
        grow(&mut ws.a_cols, entries);
        grow(&mut ws.a_rowval, entries);
        ws.a_vals.reserve(entries.saturating_sub(ws.a_vals.len()));
        ws.a_nzval.reserve(entries.saturating_sub(ws.a_nzval.len()));
        ws.b.reserve(rows.saturating_sub(ws.b.len()));
        ws.q.reserve(nv.saturating_sub(ws.q.len()));
        ws.cones.reserve(cones.saturating_sub(ws.cones.len()));
        grow(&mut ws.signature, cones + 3);
        grow(&mut ws.a_colptr, nv + 1);
        grow(&mut ws.count, nv + 1);
        grow(&mut ws.p_colptr, nv + 1);
        grow(&mut ws.p_rowval, p_nnz);
        ws.p_nzval.reserve(p_nnz.saturating_sub(ws.p_nzval.len()));
    }
}

/// The buffer sizes of one agent's workspace (counts of entries), as `reserve` sizes
/// them and [`workspace_bytes`] estimates them.
struct Sizes {
    inst: usize,
    nv: usize,
    rows: usize,
    entries: usize,
    cones: usize,
    p_nnz: usize,
    /// The fixed buffers of `DnmpcController::new`: sensitivities, Hessian, trajectories.
    fixed: usize,
}

impl Sizes {
    fn new(n: usize, m: usize, big_n: usize, pts: usize, dim: usize, cap: Capacity, lifted: bool) -> Sizes {
        let nu = big_n * m;
        // Inter-agent per other agent, connectivity per neighbour, obstacles, workspace,
        // pitch, plan consistency.
        let inst = cap.others + cap.neighbours + cap.obstacles + 3;
        // (+ the lifted states and their dynamics rows, whether used or not.)
        let nv = nu + 2 * inst * big_n + 1 + big_n * n;
        // At most a tightened and an untightened row group of dim + 1 rows per point.
        let point_rows = inst * pts * 2 * (dim + 1);
        let rows = 2 * nu + (nv - nu) + point_rows + big_n * (m + 1) + n + 1 + big_n * n;
        // A row of the lifted QP reads z_k and u_k of its interval (and two slacks); a
        // condensed row, every input.
        let per_row = if lifted { n + m + 2 } else { nu.max(n + m) + 2 };
        let entries =
            2 * nu + (nv - nu) + point_rows * per_row + big_n * m + n * nu.max(n) + 1 + big_n * n * (1 + n + m);
        let cones = 3 + big_n + inst * pts * 2;
        let p_nnz = nu * (nu + 1) / 2 + big_n * n * (n + 1) / 2;
        let fixed = pts * n * (nu + n + m + 2) + nu * nu + n * nu + 5 * nu;
        Sizes { inst, nv, rows, entries, cones, p_nnz, fixed }
    }
}

/// Bytes one agent's FHOCP workspace holds once reserved (every count × 8 bytes): for
/// the model's n states and m inputs, a horizon of `big_n` stages with `pts` constrained
/// points, a local view of at most `cap`, and the lifted or the condensed QP. Computed
/// in f64 so that a config far beyond memory gives a large number, not an overflow.
pub fn workspace_bytes(n: usize, m: usize, big_n: usize, pts: usize, dim: usize, cap: Capacity, lifted: bool) -> f64 {
    // saturating counts: beyond usize the estimate is already far above any limit
    let nu = (big_n as f64) * m as f64;
    let inst = cap.others as f64 + cap.neighbours as f64 + cap.obstacles as f64 + 2.0;
    let (nf, mf, bn, pf, df) = (n as f64, m as f64, big_n as f64, pts as f64, dim as f64);
    if inst * pf * nu < 1e15 {
        let s = Sizes::new(n, m, big_n, pts, dim, cap, lifted);
        // rows/cols/values of A twice (triplets and CSC), b, q, cones, P, the row lists
        let words = 5 * s.entries + s.rows + 4 * (s.nv + 1) + 2 * s.cones + 2 * s.p_nnz + 5 * s.inst * pts + s.fixed;
        return 8.0 * words as f64;
    }
    let point_rows = inst * pf * 2.0 * (df + 1.0);
    let per_row = if lifted { nf + mf + 2.0 } else { nu.max(nf + mf) + 2.0 };
    8.0 * (5.0 * point_rows * per_row + pf * nf * nu + bn * nf * nf)
}
