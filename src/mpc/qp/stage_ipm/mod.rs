//! A structure-exploiting interior-point solver for conic QPs with optimal-control
//! structure (the lifted FHOCP QP, `solver.qp_solver = "riccati"`).
//!
//! Stage k owns its state x_k (none at k = 0, where the state is measured) and its
//! "controls" v_k (the inputs u_k followed by slacks), the dynamics
//! x_{k+1} = A_k x_k + B_k u_k + c_k couple consecutive stages, and every cost term and
//! every inequality row reads the variables of one stage only. A primal-dual
//! interior-point method (CVXOPT's coneqp scheme: Mehrotra predictor-corrector with full
//! residuals, Nesterov–Todd scaling of the second-order cones, the standard
//! symmetric-cone formulation) then needs, per iteration, one solve of an
//! equality-constrained LQ problem whose stage Hessians are H_k + G_kᵀW_k⁻²G_k: a Riccati
//! recursion costs O(N (n + m)³) instead of a sparse LDLᵀ of the whole KKT matrix.
//!
//! The solver reads the data Clarabel gets (P, q, A, b and the cone list in Clarabel's
//! order) plus a map from each variable to its stage, checks that the structure holds
//! (`load`, refusing with a [`QpRefusal`] otherwise), and solves the same problem:
//! min ½xᵀPx + qᵀx s.t. Ax + s = b, s ∈ K. It has no infeasibility detection: an
//! infeasible or unbounded QP ends in `MaxIterations` or `NumericalError`, and the
//! caller hands such a QP to Clarabel, which recognises it.
//!
//! This file holds the solver's type, settings and statuses and the interior-point
//! loop (start, residuals, stopping, step); [`layout`] the structure read at load,
//! [`newton`] the Newton system, [`riccati`] its stagewise factorization and solve,
//! [`cones`] the cone operations. All buffers are reused across solves; a solve
//! allocates nothing once the buffers have grown to the problem's size.

mod cones;
mod layout;
mod newton;
mod riccati;

pub(crate) use layout::column_offsets;
pub use layout::{Csc, QpRefusal, StageMap, Triplets};

use cones::{shift_into_cone, Scaling};
use layout::{Data, Layout};
use newton::{add_product, Kkt, REFINE_BELOW, REFINE_NEAR};
use riccati::Factors;

/// Iterations after which a structured solve counts as stalled and the QP goes to
/// Clarabel: the paper's QPs converge in 14–25 (median 16); the 1–2 % that do not are
/// stalls (complementarity closing before feasibility), better handed over than iterated.
pub const STALL_ITERATIONS: u32 = 50;

/// AlmostSolved: every residual within this factor of the tolerance (dimensionless; 5e-5
/// relative with the shipped 1e-7, Clarabel's reduced gap tolerance).
pub const REDUCED_TOLERANCE_FACTOR: f64 = 500.0;

/// Once the best iterate is within the reduced tolerance, this many iterations without
/// a better one end the solve as AlmostSolved: near the optimum the W⁻² entries reach
/// ~1e12 and the iterates can degrade rather than converge, and a few iterations tell.
const STALL_AFTER_BEST: u32 = 5;

/// Fraction of the step to the cone boundary taken (dimensionless): the usual 0.99 keeps
/// the iterates strictly interior with a margin that the next scaling needs.
const STEP_FRACTION: f64 = 0.99;

/// The step is halved (dimensionless factor) while round-off in the step length still
/// leaves the new point outside the cone's interior, at most `MAX_BACKTRACKS` times
/// (2⁻³⁰ ≈ 1e-9 of the step: a direction that short is a numerical failure).
const BACKTRACK_FACTOR: f64 = 0.5;
const MAX_BACKTRACKS: u32 = 30;

/// Mehrotra's centering heuristic σ = (gap after the affine step / gap)³.
const CENTERING_EXPONENT: i32 = 3;

/// How a structured solve ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StageIpmStatus {
    /// Every residual and the duality gap within the tolerance; `solution` is that iterate.
    Solved,
    /// The best iterate met the tolerance only within `REDUCED_TOLERANCE_FACTOR` (as
    /// Clarabel's AlmostSolved) before the iterates degraded or the limit was reached;
    /// `solution` holds that best iterate.
    AlmostSolved,
    /// No QP is loaded (none yet, or the last `load` refused one).
    NotStaged,
    /// A Riccati factorization lost positive definiteness, the scaling or the step found
    /// no interior point, or a residual was not finite.
    NumericalError,
    /// The iteration limit was reached with no iterate within the reduced tolerance.
    MaxIterations,
}

/// Settings of a structured solve.
#[derive(Clone, Copy, Debug)]
pub struct StageIpmSettings {
    pub max_iterations: u32,
    /// Relative tolerance on the residuals and the duality gap.
    pub tolerance: f64,
}

/// The primal-dual iterate (x, y, s, z), its Newton directions and its residuals.
#[derive(Default)]
struct Iterates {
    x: Vec<f64>,
    y: Vec<f64>,
    s: Vec<f64>,
    z: Vec<f64>,
    dx: Vec<f64>,
    dy: Vec<f64>,
    ds: Vec<f64>,
    dz: Vec<f64>,
    /// The affine (predictor) direction.
    dxa: Vec<f64>,
    dsa: Vec<f64>,
    dza: Vec<f64>,
    rx: Vec<f64>,
    ry: Vec<f64>,
    rz: Vec<f64>,
}

impl Iterates {
    fn size(&mut self, o: usize, n_eq: usize, m_rows: usize) {
        for v in [&mut self.s, &mut self.z, &mut self.ds, &mut self.dz, &mut self.dsa, &mut self.dza, &mut self.rz] {
            reset(v, m_rows);
        }
        for v in [&mut self.x, &mut self.dx, &mut self.dxa, &mut self.rx] {
            reset(v, o);
        }
        for v in [&mut self.y, &mut self.dy, &mut self.ry] {
            reset(v, n_eq);
        }
    }

    fn capacity(&self) -> usize {
        [
            &self.x, &self.y, &self.s, &self.z, &self.dx, &self.dy, &self.ds, &self.dz, &self.dxa, &self.dsa,
            &self.dza, &self.rx, &self.ry, &self.rz,
        ]
        .iter()
        .map(|v| v.capacity())
        .sum()
    }
}

/// Buffers whose contents do not outlive the call that fills them.
#[derive(Default)]
struct Scratch {
    /// Riccati solve: reduced gradients (per stage), H_σσ⁻¹ g_σ (per separable
    /// variable), the cost-to-go gradients p_k and the feedforward inputs.
    gr: Vec<f64>,
    gsig: Vec<f64>,
    pv: Vec<f64>,
    kff: Vec<f64>,
    /// The Hessian's and the factorization's dense blocks.
    tm: Vec<f64>,
    tm2: Vec<f64>,
    chol_tmp: Vec<f64>,
    /// Load: union-find parents and per-column or per-place cursors.
    uf: Vec<usize>,
}

impl Scratch {
    fn capacity(&self) -> usize {
        self.gr.capacity()
            + self.gsig.capacity()
            + self.pv.capacity()
            + self.kff.capacity()
            + self.tm.capacity()
            + self.tm2.capacity()
            + self.chol_tmp.capacity()
            + self.uf.capacity()
    }
}

/// The structured solver: the loaded problem, its iterate, the factorization and the
/// reusable buffers.
#[derive(Default)]
pub struct StageIpm {
    lay: Layout,
    data: Data,
    it: Iterates,
    nt: Scaling,
    fac: Factors,
    kkt: Kkt,
    work: Scratch,
    /// Solution in the original variable order.
    pub solution: Vec<f64>,
    pub iterations: u32,
    /// Where the last solve failed (for diagnostics).
    pub failure: &'static str,
}

impl StageIpm {
    /// Sum of the buffers' capacities: a change across `load` means it allocated.
    pub fn capacity(&self) -> usize {
        self.lay.capacity()
            + self.data.capacity()
            + self.it.capacity()
            + self.nt.capacity()
            + self.fac.capacity()
            + self.kkt.capacity()
            + self.work.capacity()
            + self.solution.capacity()
    }

    /// Multipliers of the dynamics rows at the last iterate, in stage order (the row of
    /// state i of stage k + 1 at Σ_{j≤k} nx_{j+1} + i): those of `solution` after
    /// `Solved`.
    pub fn equality_duals(&self) -> &[f64] {
        &self.it.y
    }

    /// Multipliers of the inequality rows (in the given row order, after the dynamics
    /// rows) at the last iterate: those of `solution` after `Solved`.
    pub fn cone_duals(&self) -> &[f64] {
        &self.it.z
    }

    /// Size the iterates, the scaling and the Newton system's vectors.
    fn size_iterates(&mut self, n_eq: usize) {
        let (o, m_rows) = (self.lay.dim, self.data.g_h.len());
        self.it.size(o, n_eq, m_rows);
        self.nt.size(self.lay.n_lin, m_rows, self.lay.socs.len());
        self.kkt.size(o, n_eq, m_rows);
    }

    fn n_eq(&self) -> usize {
        self.it.y.len()
    }

    /// Degree of the cone (nonnegative rows + second-order cones).
    fn degree(&self) -> f64 {
        (self.lay.n_lin + self.lay.socs.len()) as f64
    }

    /// Solve the loaded problem. The solution (original order) is in `solution`: after
    /// `Solved` the optimum, after `AlmostSolved` the best iterate; after `MaxIterations`
    /// or `NumericalError` the best iterate evaluated (what it held before when none was),
    /// always finite.
    pub fn solve(&mut self, settings: &StageIpmSettings) -> StageIpmStatus {
        self.iterations = 0;
        if self.lay.n_stages == 0 {
            return StageIpmStatus::NotStaged;
        }
        self.failure = "";
        if !self.start() {
            self.failure = "initial factorization";
            return StageIpmStatus::NumericalError;
        }
        let nu = self.degree().max(1.0);
        let hnorm = inf_norm(&self.data.g_h).max(inf_norm(&self.data.c_dyn));
        let qnorm = inf_norm(&self.data.q);
        let tol = settings.tolerance;
        self.kkt.refine_below = (REFINE_BELOW * tol * (1.0 + qnorm), REFINE_BELOW * tol * (1.0 + hnorm));
        // The best iterate so far by its worst residual relative to the tolerance: near
        // the optimum the W⁻² entries reach ~1e12 and the Newton directions lose the dual
        // residual, so a solve that gets close and then degrades returns that iterate as
        // AlmostSolved (Clarabel's reduced tolerances), not a failure.
        let mut best = f64::INFINITY;
        let mut best_it = 0;
        let mut failure = StageIpmStatus::MaxIterations;
        'iterations: for it in 0..settings.max_iterations {
            crate::interrupt::checkpoint();
            self.iterations = it + 1;
            self.residuals();
            let gap: f64 = self.it.s.iter().zip(&self.it.z).map(|(a, b)| a * b).sum();
            let pcost = self.primal_cost();
            let pres = inf_norm(&self.it.rz).max(inf_norm(&self.it.ry));
            let dres = inf_norm(&self.it.rx);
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
            } else if best <= REDUCED_TOLERANCE_FACTOR && it >= best_it + STALL_AFTER_BEST {
                self.failure = "stalled near the optimum";
                break;
            }
            let mu = gap / nu;
            self.kkt.refine_now = ratio < REFINE_NEAR;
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
            self.it.dxa.copy_from_slice(&self.it.dx);
            self.it.dsa.copy_from_slice(&self.it.ds);
            self.it.dza.copy_from_slice(&self.it.dz);
            let a_aff = self.step_length(&self.it.dsa, &self.it.dza).min(1.0);
            let mut gap_aff = 0.0;
            let its = &self.it;
            for ((s, dsa), (z, dza)) in its.s.iter().zip(&its.dsa).zip(its.z.iter().zip(&its.dza)) {
                gap_aff += (s + a_aff * dsa) * (z + a_aff * dza);
            }
            let sigma = (gap_aff / gap).clamp(0.0, 1.0).powi(CENTERING_EXPONENT);
            // --- combined direction ---
            self.cone_rhs(sigma, mu, true);
            self.direction();
            let mut alpha = (STEP_FRACTION * self.step_length(&self.it.ds, &self.it.dz)).min(1.0);
            // Guard against round-off in the step length: the new point must be interior.
            let mut tries = 0;
            while !self.interior_after(alpha) {
                alpha *= BACKTRACK_FACTOR;
                tries += 1;
                if tries > MAX_BACKTRACKS {
                    self.failure = "no interior step";
                    failure = StageIpmStatus::NumericalError;
                    break 'iterations;
                }
            }
            self.step(alpha);
        }
        if best <= REDUCED_TOLERANCE_FACTOR {
            return StageIpmStatus::AlmostSolved; // `solution` holds the best iterate
        }
        failure
    }

    /// The starting point: the LQ solve with W = I, then s and z shifted into the cone.
    /// False when that first factorization fails.
    fn start(&mut self) -> bool {
        self.set_identity_scaling();
        if !self.factor() {
            return false;
        }
        // P x + Eᵀy + Gᵀ(Gx − h) = −q, E x = b  ⇒ gradient q − Gᵀh, dynamics c.
        let (data, kkt) = (&self.data, &mut self.kkt);
        for j in 0..self.lay.dim {
            kkt.grad[j] = data.q[j];
        }
        for r in 0..data.g_h.len() {
            let h = data.g_h[r];
            for idx in data.g_ptr[r]..data.g_ptr[r + 1] {
                kkt.grad[data.g_col[idx]] -= data.g_val[idx] * h;
            }
        }
        kkt.cvec.copy_from_slice(&data.c_dyn);
        self.riccati_solve();
        let it = &mut self.it;
        it.x.copy_from_slice(&it.dx);
        it.y.copy_from_slice(&it.dy);
        // s = h − Gx, z = Gx − h, then shifted into the interior.
        self.mul_g(true);
        let (data, it) = (&self.data, &mut self.it);
        for r in 0..data.g_h.len() {
            it.s[r] = data.g_h[r] - self.kkt.t3[r];
            it.z[r] = -it.s[r];
        }
        shift_into_cone(&mut it.s, self.lay.n_lin, &self.lay.socs);
        shift_into_cone(&mut it.z, self.lay.n_lin, &self.lay.socs);
        true
    }

    /// (x, y, s, z) += α (Δx, Δy, Δs, Δz).
    fn step(&mut self, alpha: f64) {
        let it = &mut self.it;
        for (v, d) in [(&mut it.x, &it.dx), (&mut it.y, &it.dy), (&mut it.s, &it.ds), (&mut it.z, &it.dz)] {
            for (v, d) in v.iter_mut().zip(d) {
                *v += alpha * d;
            }
        }
    }

    fn write_solution(&mut self) {
        for (j, &g) in self.lay.perm.iter().enumerate() {
            self.solution[j] = self.it.x[g];
        }
    }

    fn primal_cost(&self) -> f64 {
        let (data, x) = (&self.data, &self.it.x);
        let mut c = 0.0;
        for (i, (&xi, &qi)) in x.iter().zip(&data.q).enumerate() {
            let (p0, p1) = (data.p_ptr[i], data.p_ptr[i + 1]);
            let mut acc = 0.0;
            for (&j, &h) in data.p_col[p0..p1].iter().zip(&data.p_val[p0..p1]) {
                acc += h * x[j];
            }
            c += 0.5 * xi * acc + qi * xi;
        }
        c
    }

    /// r_x = Px + q + Eᵀy + Gᵀz, r_y = Ex − c (E x = x_{k+1} − A x_k − B v_k), r_z = Gx + s − h.
    fn residuals(&mut self) {
        let (data, it) = (&self.data, &mut self.it);
        it.rx.copy_from_slice(&data.q);
        for (ry, c) in it.ry.iter_mut().zip(&data.c_dyn) {
            *ry = -c;
        }
        for r in 0..data.g_h.len() {
            it.rz[r] = it.s[r] - data.g_h[r];
        }
        add_product(&self.lay, data, &it.x, &it.y, &it.z, &mut it.rx, &mut it.ry, &mut it.rz);
    }
}

fn reset(v: &mut Vec<f64>, n: usize) {
    v.clear();
    v.resize(n, 0.0);
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |a, b| a.max(b.abs()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use clarabel::solver::SupportedConeT;

    /// min ½(x₁² + u²) s.t. x₁ = u + 1 and one constraint on u: variables [u, x₁], u in
    /// stage 0, x₁ the state of stage 1.
    fn tiny(
        cone_rows: &[(Vec<(usize, f64)>, f64)],
        cones: &[SupportedConeT<f64>],
    ) -> (Result<(), QpRefusal>, StageIpmStatus, Vec<f64>) {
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
        let st = ipm.solve(&StageIpmSettings { max_iterations: 50, tolerance: 1e-9 });
        (loaded, st, ipm.solution.clone())
    }

    #[test]
    fn solves_tiny_staged_qps_with_known_optima() {
        // unconstrained optimum u = −0.5; with u ≥ 0 (−u + s = 0): u = 0, x₁ = 1
        let (ok, st, x) = tiny(&[(vec![(0, -1.0)], 0.0)], &[SupportedConeT::NonnegativeConeT(1)]);
        assert!(ok.is_ok() && st == StageIpmStatus::Solved, "{st:?}");
        assert!(x[0].abs() < 1e-6 && (x[1] - 1.0).abs() < 1e-6, "{x:?}");
        // an inactive bound u ≤ 1: the unconstrained optimum
        let (ok, st, x) = tiny(&[(vec![(0, 1.0)], 1.0)], &[SupportedConeT::NonnegativeConeT(1)]);
        assert!(ok.is_ok() && st == StageIpmStatus::Solved, "{st:?}");
        assert!((x[0] + 0.5).abs() < 1e-6 && (x[1] - 0.5).abs() < 1e-6, "{x:?}");
        // ‖u‖ ≤ 0.3 as the cone (0.3, u): u = −0.3, x₁ = 0.7
        let (ok, st, x) = tiny(&[(vec![], 0.3), (vec![(0, -1.0)], 0.0)], &[SupportedConeT::SecondOrderConeT(2)]);
        assert!(ok.is_ok() && st == StageIpmStatus::Solved, "{st:?}");
        assert!((x[0] + 0.3).abs() < 1e-6 && (x[1] - 0.7).abs() < 1e-6, "{x:?}");
    }

    #[test]
    fn rejects_rows_that_span_stages() {
        // u + x₁ ≤ 1 reads stage 0 and stage 1: not staged, Clarabel takes such a QP
        let (ok, st, _) = tiny(&[(vec![(0, 1.0), (1, 1.0)], 1.0)], &[SupportedConeT::NonnegativeConeT(1)]);
        assert_eq!(ok, Err(QpRefusal::RowSpansStages { row: 1, stages: (0, 1) }));
        assert_eq!(st, StageIpmStatus::NotStaged);
        // a cone kind it does not handle
        let exp_rows = [(vec![(0, 1.0)], 1.0), (vec![], 1.0), (vec![], 1.0)];
        let (ok, _, _) = tiny(&exp_rows, &[SupportedConeT::ExponentialConeT()]);
        assert_eq!(ok, Err(QpRefusal::UnsupportedCone { cone: 1 }));
    }
}
