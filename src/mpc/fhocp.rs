//! One agent's FHOCP (eqs. mpc_position_based_cost_2 – mpc_terminal_set), solved by
//! sequential convex programming; each SOCP goes to the stage-structured interior point
//! of [`super::stage_ipm`] (`solver.qp_solver = "riccati"`, the shipped controllers) or
//! to Clarabel (the default in code, and the fallback of the structured solver).
//!
//! Each SCP iteration linearises the RK4 prediction model about the current iterate
//! (single shooting: the predicted states are affine in the inputs through the
//! sensitivities ∂z_s/∂u) and solves one SOCP:
//! - cost Σ_k h (eᵀQe + uᵀRu) + e_Nᵀ P e_N (the integral of F_i by the rectangle rule
//!   at the stage points, plus V_i);
//! - ‖u_k‖ ≤ ū as a second-order cone (U_i);
//! - at every inter-sample point s (M per interval, the last one being the stage
//!   point), tightened by ρ(s) (E_i ⊖ X_s, eq. b_restricted_constraint_set):
//!   connectivity ‖p − p_j(s)‖ ≤ d_i − ε − ρ and workspace ‖p − p_W‖ ≤ r_W − r_i − ε − ρ
//!   as cones; inter-agent ‖p − p_j(s)‖ ≥ r_i + r_j + ε + ρ and obstacle
//!   ‖p − p_O‖ ≥ r_i + r_O + ε + ρ as half-spaces tangent at the iterate (an inner
//!   approximation: a point meeting the half-space meets the distance constraint),
//!   with an inter-sample margin for the chord between consecutive points; pitch
//!   |θ| ≤ π/2 − ε − ρ for rigid bodies;
//! - the terminal set e_Nᵀ P e_N ≤ ε_Ω as the cone ‖Lᵀe_N‖ ≤ √ε_Ω (hard / soft / off);
//! - a box trust region on the inputs.
//! State constraints carry two slacks per (constraint, sampling interval) under L1
//! penalties, so the SOCP is always feasible: w, the violation of the untightened Z_i
//! (`slack_penalty`, at every inter-sample point), and t, the rest of the tightened
//! violation (≤ ρ_s; the full penalty on the first `hard_tube_intervals`, whose input
//! is applied, `tube_penalty` later, where the paper's tightened sets are empty —
//! ρ(T_p) = 2.0 m with its constants). Charging the tube part of late-stage
//! violations the full penalty made the obstacle gap and the neighbour annulus look
//! closed and deadlocked the paper scenario. The penalised merit decides acceptance,
//! and a step may not increase the violation of the applied interval's constraints
//! by the nonlinear rollout (a safety filter against linearisation error).
//! The warm start is the paper's admissible candidate ũ (feasibility appendix, eq.
//! optimal_input_t_plus_one_with_disturbances): the previous optimum shifted by one
//! step with κ as its tail.
//!
//! Speed and memory (issue 4):
//! - `solver.qp_lifted_states` (on in the paper controllers) writes the same SOCP with
//!   the stage states z_1..z_N as extra variables tied by the linearised dynamics
//!   z_{k+1} = z̄_{k+1} + Φ(z_k − z̄_k) + Γ(u_k − ū_k) (a zero cone), so that a row at an
//!   inter-sample point of interval k reads only z_k and u_k through the local
//!   sensitivities Φ_s, Γ_s instead of every earlier input through S_s: fewer nonzeros
//!   and a block-sparse KKT system (the 6-DOF rows were dense in 60 inputs). The
//!   optimum is the condensed one's up to round-off; the merit, the model cost and the
//!   acceptance test are unchanged.
//! - `solver.predicted_tolerance` stops the SCP after an accepted step whose predicted
//!   merit decrease is below that fraction of 1 + |merit| (1e-4 in the paper
//!   controllers: the first QP from a good warm start usually suffices). Both stay off
//!   in `rigid_body_dnmpc.json`: on `rigid3d_swap4` either one (≈ 2.6× faster together
//!   on two 6-DOF bodies) sends a neighbour pair around the other side of the central
//!   obstacle, 156–170 hard connectivity substeps where the default has none.
//! - `solver.qp_solver = "riccati"` hands the lifted SOCP to [`super::stage_ipm`] (one
//!   Riccati recursion per Newton system); a QP it does not solve goes to Clarabel and
//!   is counted in `SolveReport::qp_solver_fallbacks`.
//! - One Clarabel solver per agent is kept and updated in place (`update_P/q/A/b`)
//!   while the QP's sparsity pattern (its signature: cone sizes, row, variable and
//!   nonzero counts) is unchanged; presolve leaves our finite b alone, so updates are
//!   allowed. A new pattern (rows pruned or unpruned by reach, a body sensed) rebuilds
//!   it. All buffers live in the per-agent `Workspace`, sized once by
//!   [`DnmpcController::reserve`]; [`DnmpcController::solve_into`] writes into a reused
//!   [`SolveOutput`]. Apart from rebuilds, the only allocations left in a solve are
//!   Clarabel's (its timer map, one per QP): tests/mpc_alloc.rs counts them.

use std::time::Instant;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use serde::Serialize;

use super::certificate::AgentDesign;
use super::config::{ControllerConfig, QpSolver, TerminalConstraint};
use super::discretize::rk4_step_with_jacobians;
use super::plans::{Plan, PlanInbox};
use super::tube::TighteningProfile;
use super::MpcError;
use crate::dynamics::{rk4_step, Dynamics, DynamicsModel};
use crate::world::LocalView;

/// Why the SCP stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SolveStatus {
    /// Step below tolerance or no predicted improvement left.
    Converged,
    IterationLimit,
    TimeBudget,
    /// The trust region shrank below its minimum (no acceptable step).
    TrustRegionCollapsed,
    /// A QP failed; the best accepted iterate (or the fallback) is applied.
    QpFailed,
}

/// What was applied when the optimisation did not produce an iterate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Fallback {
    None,
    /// ũ: previous optimum shifted one step, κ tail (or the hold input without κ).
    ShiftedCandidate,
    /// No previous optimum: the hold input (u_eq: zero for the unicycle) over the horizon.
    HoldInput,
}

/// Minimum margins of the applied plan to the untightened constraints Z_i over all
/// inter-sample points (negative: violated by the nominal prediction). `None` when the
/// constraint kind is absent.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Margins {
    pub inter_agent: Option<f64>,
    pub connectivity: Option<f64>,
    pub obstacle: Option<f64>,
    pub workspace: Option<f64>,
    pub pitch: Option<f64>,
    /// √ε_Ω − ‖Lᵀe_N‖ (negative: the predicted terminal state is outside Ω).
    pub terminal: Option<f64>,
}

/// The diagnostics of one FHOCP solve.
#[derive(Clone, Debug, Serialize)]
pub struct SolveReport {
    pub agent: usize,
    pub time: f64,
    pub status: SolveStatus,
    /// Clarabel's status of the last QP.
    pub qp_status: String,
    pub scp_iterations: usize,
    pub qp_iterations: u32,
    pub wall_time_s: f64,
    /// Largest slack of the state constraints in the last accepted QP.
    pub max_slack: f64,
    /// Largest slack beyond the tube (a violation of the untightened Z_i) in that QP.
    pub max_nominal_slack: f64,
    /// Largest violation of the tightened constraints by the applied nominal plan.
    pub max_tightened_violation: f64,
    /// Largest violation of the untightened Z_i by the applied nominal plan.
    pub max_nominal_violation: f64,
    pub terminal_slack: f64,
    /// A hard terminal cone made the QP infeasible and was softened.
    pub terminal_softened: bool,
    pub fallback: Fallback,
    pub margins: Margins,
    /// J_i of the applied plan and the penalised merit.
    pub cost: f64,
    pub merit: f64,
    /// V_i(e_i(t_k)) = eᵀPe at the measured state.
    pub lyapunov: f64,
    /// The SCP started from the goal-directed candidate (unicycle) instead of ũ.
    pub goal_directed_start: bool,
    /// QPs of this solve whose solver workspace was (re)built, the one allocating path:
    /// Clarabel rebuilt (a new sparsity pattern) or the structured solver's buffers grown
    /// (a QP larger than any before).
    pub solver_rebuilds: usize,
    /// Wall time inside the QP solver(s) (setup + solve) over all QPs of this solve [s].
    pub qp_wall_time_s: f64,
    /// QPs of this solve that the structured solver (`qp_solver = "riccati"`) did not
    /// solve and handed to Clarabel.
    pub qp_solver_fallbacks: usize,
    /// QPs solved again because their solution violated a row that screening
    /// (`solver.qp_screening`) had left out; each re-solve carries the violated rows.
    pub qp_screening_resolves: usize,
    /// State-constraint rows screening left out of the last QP (its solution met them).
    pub qp_screened_rows: usize,
    /// Size of the last QP: variables, constraint rows, cones, nonzeros of A.
    pub qp_variables: usize,
    pub qp_rows: usize,
    pub qp_cones: usize,
    pub qp_nonzeros: usize,
}

impl SolveReport {
    /// A report before any work: status IterationLimit, no fallback, zero counts.
    /// `qp_status` is passed in so a reused report keeps its string's allocation.
    fn blank(agent: usize, qp_status: String) -> SolveReport {
        SolveReport {
            agent,
            time: 0.0,
            status: SolveStatus::IterationLimit,
            qp_status,
            scp_iterations: 0,
            qp_iterations: 0,
            wall_time_s: 0.0,
            max_slack: 0.0,
            max_nominal_slack: 0.0,
            max_tightened_violation: 0.0,
            max_nominal_violation: 0.0,
            terminal_slack: 0.0,
            terminal_softened: false,
            fallback: Fallback::None,
            margins: Margins::default(),
            cost: 0.0,
            merit: 0.0,
            lyapunov: 0.0,
            goal_directed_start: false,
            solver_rebuilds: 0,
            qp_wall_time_s: 0.0,
            qp_solver_fallbacks: 0,
            qp_screening_resolves: 0,
            qp_screened_rows: 0,
            qp_variables: 0,
            qp_rows: 0,
            qp_cones: 0,
            qp_nonzeros: 0,
        }
    }
}

/// The result of one solve: the input to apply over [t_k, t_k + h) and the plan to
/// publish.
#[derive(Clone, Debug)]
pub struct SolveOutput {
    pub input: Vec<f64>,
    pub plan: Plan,
    pub report: SolveReport,
}

const RHO_CAP: f64 = 1e3;

/// Violation of the applied interval's constraints below which a step counts as safe [m].
const FIRST_INTERVAL_TOL: f64 = 1e-6;

/// Re-solves of one SCP iteration's QP after screened rows were found violated, before
/// every row goes back into the QP.
const MAX_SCREENING_RESOLVES: usize = 2;

/// Violation of a screened row at the QP's solution above which it goes back in.
const SCREENING_TOL: f64 = 1e-9;

/// No QP column (a slack that no row of the QP uses).
const NO_COL: usize = usize::MAX;

/// The tightened row (Z_i ⊖ X_s) is present at this point.
const ROW_TIGHT: u8 = 1;
/// The untightened row (Z_i, slack w only) is present.
const ROW_NOMINAL: u8 = 2;
/// The tightened row carries the tube slack t (else w only: full penalty).
const ROW_TUBE_SLACK: u8 = 4;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    InterAgent,
    Obstacle,
    Connectivity,
    Workspace,
    Pitch,
}

#[derive(Clone, Debug)]
struct Instance {
    kind: Kind,
    /// r_i + r_j + ε, r_i + r_O + ε, d_i − ε, r_W − r_i − ε, π/2 − ε (untightened bound).
    bound: f64,
    /// Constrained at inter-sample points 1..=active_points.
    active_points: usize,
    /// Largest displacement of the other body between consecutive points [m].
    other_step: f64,
}

/// What one QP solve returned (the solution is in `Workspace::qp_x`).
struct QpRun {
    /// Clarabel was (re)built for this QP.
    rebuilt: bool,
    /// None: Clarabel's setup failed.
    status: Option<SolverStatus>,
    iterations: u32,
    /// The structured solver did not solve it; Clarabel did.
    fallback: bool,
}

struct CachedSolver {
    signature: Vec<usize>,
    solver: DefaultSolver<f64>,
}

/// Preallocated buffers of one agent's controller.
#[derive(Default)]
struct Workspace {
    ubar: Vec<f64>,
    ucand: Vec<f64>,
    /// The previous optimum (valid when `DnmpcController::previous` is set).
    uprev: Vec<f64>,
    zbar: Vec<f64>,
    zcand: Vec<f64>,
    sens: Vec<f64>,
    /// Per point s: ∂z_s/∂z_k (n × n) and ∂z_s/∂u_k (n × m) from the stage point k that
    /// starts its interval (the lifted QP's local sensitivities).
    phi: Vec<f64>,
    gam: Vec<f64>,
    instances: Vec<Instance>,
    centers: Vec<[f64; 3]>,
    /// Per (instance, point): which rows the FHOCP has (ROW_* bits); the merit and the
    /// margins read these.
    rows: Vec<u8>,
    /// The subset the current QP carries (`solver.qp_screening` leaves out rows far
    /// from active; equal to `rows` without screening).
    qp_rows: Vec<u8>,
    /// Screened rows near active at the last QP's solution (`restore_violated_rows`).
    near: Vec<u8>,
    /// QP columns of the tube slack t and the nominal slack w per (instance, interval)
    /// (`NO_COL`: no row of the QP uses it, so it is left out), their stage order in
    /// the QP (all t, then all w), and how many of them there are.
    tcol: Vec<usize>,
    wcol: Vec<usize>,
    n_slack_cols: usize,
    /// Per point: how far the last QP's solution moved the position from its
    /// linearisation point (screening keeps rows within that much more of active).
    moved: Vec<f64>,
    // QP data: triplets in row order, then CSC.
    a_rows: Vec<usize>,
    a_cols: Vec<usize>,
    a_vals: Vec<f64>,
    b: Vec<f64>,
    q: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
    a_colptr: Vec<usize>,
    a_rowval: Vec<usize>,
    a_nzval: Vec<f64>,
    p_colptr: Vec<usize>,
    p_rowval: Vec<usize>,
    p_nzval: Vec<f64>,
    hess: Vec<f64>,
    grad: Vec<f64>,
    tmp: Vec<f64>,
    count: Vec<usize>,
    signature: Vec<usize>,
    /// The last QP's solution (original variable order), status and iterations.
    qp_x: Vec<f64>,
    /// Stage map of the lifted QP for the structured solver.
    stage_map: Vec<(usize, usize)>,
    stage_nx: Vec<usize>,
    stage_nv: Vec<usize>,
    stage_nb: Vec<usize>,
}

/// The DNMPC controller of one agent. It reads only a [`LocalView`] and the plans in
/// its [`PlanInbox`] at run time; the design constants come from the config and
/// [`AgentDesign`] (computed offline by [`super::certificate::design_agent`]).
pub struct DnmpcController {
    agent: usize,
    model: DynamicsModel,
    cfg: ControllerConfig,
    design: AgentDesign,
    n: usize,
    m: usize,
    horizon: usize,
    sub: usize,
    dt_sub: f64,
    q: Vec<f64>,
    r: Vec<f64>,
    p: Vec<f64>,
    /// Lᵀ with P = L Lᵀ (row-major), so that eᵀPe = ‖Lᵀe‖².
    terminal_factor: Vec<f64>,
    /// κ gain K (m×n row-major), when one exists.
    gain: Option<Vec<f64>>,
    /// ρ at each inter-sample point s = 0..=N·M.
    rho: Vec<f64>,
    /// t_k of the previous optimum (its inputs are in `ws.uprev`).
    previous: Option<f64>,
    ws: Workspace,
    cache: Option<CachedSolver>,
    ipm: super::stage_ipm::StageIpm,
}

impl DnmpcController {
    pub fn new(cfg: &ControllerConfig, model: DynamicsModel, design: AgentDesign) -> Result<Self, MpcError> {
        let dynm = model.as_dyn();
        let (n, m) = (dynm.n_state(), dynm.n_input());
        if cfg.q.dim != n || cfg.r.dim != m || design.p.nrows() != n {
            return Err(MpcError::Design {
                agent: design.agent,
                message: format!("Q/R/P do not fit the model ({n} states, {m} inputs)"),
            });
        }
        let horizon = design.horizon.steps;
        let sub = cfg.intersample_points.max(1);
        let dt_sub = design.horizon.sample_period / sub as f64;
        let chol = design
            .p
            .clone()
            .cholesky()
            .ok_or_else(|| MpcError::Design { agent: design.agent, message: "P is not positive definite".into() })?;
        let lt = chol.l().transpose();
        let mut terminal_factor = vec![0.0; n * n];
        let mut p = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                terminal_factor[i * n + j] = lt[(i, j)];
                p[i * n + j] = design.p[(i, j)];
            }
        }
        let gain = design.terminal_gain.as_ref().map(|k| {
            let mut g = vec![0.0; m * n];
            for i in 0..m {
                for j in 0..n {
                    g[i * n + j] = k[(i, j)];
                }
            }
            g
        });
        let profile = TighteningProfile::new(
            cfg.tightening.clone(),
            design.disturbance_bound,
            design.lipschitz_g,
            design.horizon.sample_period,
        );
        // ρ is capped at a scale of the problem (1e3 m): beyond it every tightened set is
        // empty anyway, and the cap keeps the QP data well scaled (no huge finite b).
        let rho = (0..=horizon * sub).map(|s| profile.radius(s as f64 * dt_sub).min(RHO_CAP)).collect();
        let points = horizon * sub + 1;
        let nu = horizon * m;
        let ws = Workspace {
            ubar: vec![0.0; nu],
            ucand: vec![0.0; nu],
            uprev: vec![0.0; nu],
            zbar: vec![0.0; points * n],
            zcand: vec![0.0; points * n],
            sens: vec![0.0; points * n * nu],
            phi: vec![0.0; points * n * n],
            gam: vec![0.0; points * n * m],
            hess: vec![0.0; nu * nu],
            grad: vec![0.0; nu],
            tmp: vec![0.0; n * nu],
            ..Default::default()
        };
        Ok(DnmpcController {
            agent: design.agent,
            model,
            cfg: cfg.clone(),
            design,
            n,
            m,
            horizon,
            sub,
            dt_sub,
            q: cfg.q.data.clone(),
            r: cfg.r.data.clone(),
            p,
            terminal_factor,
            gain,
            rho,
            previous: None,
            ws,
            cache: None,
            ipm: Default::default(),
        })
    }

    /// The input sequence u_0..u_{N−1} (N × m, row-major) of the last solve's applied
    /// plan (the one whose positions were published); None before the first solve.
    pub fn planned_inputs(&self) -> Option<&[f64]> {
        self.previous.map(|_| &self.ws.uprev[..])
    }

    pub fn agent(&self) -> usize {
        self.agent
    }
    pub fn design(&self) -> &AgentDesign {
        &self.design
    }
    /// h [s], the scenario's control period (the design's time grid).
    pub fn sample_period(&self) -> f64 {
        self.design.horizon.sample_period
    }
    /// Size the workspace for up to `n_agents` agents (this one included) and
    /// `n_obstacles` obstacles, so that the buffers never grow during a run (the
    /// policy calls it with the scenario's counts). Without it they grow on first use.
    pub fn reserve(&mut self, n_agents: usize, n_obstacles: usize) {
        let (n, m, big_n) = (self.n, self.m, self.horizon);
        let nu = big_n * m;
        let pts = self.points();
        let dim = self.model.as_dyn().position_indices().len();
        // Inter-agent + connectivity per other agent, obstacles, workspace, pitch.
        let inst = 2 * n_agents.saturating_sub(1) + n_obstacles + 2;
        // (+ the lifted states and their dynamics rows, whether used or not.)
        let nv = nu + 2 * inst * big_n + 1 + big_n * n;
        // At most a tightened and an untightened row group of dim + 1 rows per point.
        let point_rows = inst * pts * 2 * (dim + 1);
        let rows = 2 * nu + (nv - nu) + point_rows + big_n * (m + 1) + n + 1 + big_n * n;
        let per_row = nu.max(n + m) + 2;
        let entries =
            2 * nu + (nv - nu) + point_rows * per_row + big_n * m + n * nu.max(n) + 1 + big_n * n * (1 + n + m);
        let cones = 3 + big_n + inst * pts * 2;
        let ws = &mut self.ws;
        let grow = |v: &mut Vec<usize>, k: usize| v.reserve(k.saturating_sub(v.len()));
        ws.instances.reserve(inst.saturating_sub(ws.instances.len()));
        ws.centers.reserve((inst * pts).saturating_sub(ws.centers.len()));
        ws.rows.reserve((inst * pts).saturating_sub(ws.rows.len()));
        ws.qp_rows.reserve((inst * pts).saturating_sub(ws.qp_rows.len()));
        ws.near.reserve((inst * pts).saturating_sub(ws.near.len()));
        ws.moved.reserve(pts.saturating_sub(ws.moved.len()));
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
        let p_nnz = nu * (nu + 1) / 2 + big_n * n * (n + 1) / 2;
        grow(&mut ws.p_rowval, p_nnz);
        ws.p_nzval.reserve(p_nnz.saturating_sub(ws.p_nzval.len()));
    }

    /// Forget the previous optimum (episode reset).
    pub fn reset(&mut self) {
        self.previous = None;
        // the screening margins adapt to the last QP's moves: episode state too
        self.ws.moved.iter_mut().for_each(|x| *x = 0.0);
    }

    /// (penalty on the tube part of a violation, penalty on the part beyond the tube).
    fn penalties(&self) -> (f64, f64) {
        let nominal = self.cfg.solver.slack_penalty;
        (self.cfg.solver.tube_penalty.min(nominal), nominal)
    }

    /// The tube penalty of sampling interval k (the full penalty on the first
    /// `hard_tube_intervals`).
    fn tube_penalty_at(&self, k: usize) -> f64 {
        let (tube, nominal) = self.penalties();
        if k < self.cfg.solver.hard_tube_intervals {
            nominal
        } else {
            tube
        }
    }

    fn points(&self) -> usize {
        self.horizon * self.sub + 1
    }

    /// V_i(e) = eᵀPe of a state.
    pub fn lyapunov(&self, z: &[f64], goal: &[f64]) -> f64 {
        let n = self.n;
        let mut e = [0.0; crate::dynamics::MAX_STATE];
        self.model.as_dyn().error(z, goal, &mut e[..n]);
        quad(&self.p, &e[..n], n)
    }

    /// z̄ and its input sensitivities along the current plan ū from z0.
    fn rollout_plan(&mut self, z0: &[f64]) {
        rollout(
            self.model.as_dyn(),
            z0,
            &self.ws.ubar,
            self.horizon,
            self.sub,
            self.dt_sub,
            &mut self.ws.zbar,
            Some((&mut self.ws.sens, &mut self.ws.phi, &mut self.ws.gam)),
        );
    }

    /// The states along the candidate inputs from z0 (no sensitivities).
    fn rollout_candidate(&mut self, z0: &[f64]) {
        rollout(self.model.as_dyn(), z0, &self.ws.ucand, self.horizon, self.sub, self.dt_sub, &mut self.ws.zcand, None);
    }

    /// An output buffer sized for this controller, for [`Self::solve_into`].
    pub fn new_output(&self) -> SolveOutput {
        let points = self.points();
        SolveOutput {
            input: Vec::with_capacity(self.m),
            plan: Plan {
                agent: self.agent,
                step: 0,
                start_time: 0.0,
                dt: self.dt_sub,
                dim: self.model.as_dyn().position_indices().len(),
                positions: Vec::with_capacity(points),
            },
            report: SolveReport::blank(self.agent, String::with_capacity(32)),
        }
    }

    /// Solve the FHOCP at the sampling time of `view`, with the plans received so far.
    pub fn solve(&mut self, view: &LocalView, inbox: &PlanInbox) -> Result<SolveOutput, MpcError> {
        let mut out = self.new_output();
        self.solve_into(view, inbox, &mut out)?;
        Ok(out)
    }

    /// [`Self::solve`] into a reused output buffer (from [`Self::new_output`]). Once the
    /// buffers have grown to the problem's size, a solve whose QP sparsity pattern
    /// matches the previous one allocates nothing (tests/mpc_alloc.rs counts); a pattern
    /// change rebuilds the Clarabel solver, which allocates.
    pub fn solve_into(&mut self, view: &LocalView, inbox: &PlanInbox, out: &mut SolveOutput) -> Result<(), MpcError> {
        let t0 = Instant::now();
        let (n, m) = (self.n, self.m);
        if view.state.len() != n || view.goal.len() != n || view.state.iter().chain(&view.goal).any(|x| !x.is_finite())
        {
            return Err(MpcError::BadView {
                agent: self.agent,
                message: format!("state and goal must be {n} finite numbers"),
            });
        }
        let nu = self.horizon * m;
        let ubound = view.input_bound;
        self.set_warm_start(view);
        let fallback_kind = if self.previous.is_some() { Fallback::ShiftedCandidate } else { Fallback::HoldInput };
        self.collect_instances(view, inbox);
        self.select_rows(view);

        let mut qp_status = std::mem::take(&mut out.report.qp_status);
        qp_status.clear();
        let report = &mut out.report;
        *report = SolveReport {
            time: view.time,
            lyapunov: self.lyapunov(&view.state, &view.goal),
            ..SolveReport::blank(self.agent, qp_status)
        };

        self.rollout_plan(&view.state);
        let own_step = self.own_step_bound(ubound);
        let (mut cost, mut merit, mut first_viol) = self.merit(&self.ws.zbar, &self.ws.ubar, view, own_step);
        // A second starting point for the unicycle: linearised at v ≈ 0 its position is
        // insensitive to the heading, so an SCP started from a standing candidate cannot
        // see a turn-then-go manoeuvre. The better of the two (by merit) starts the SCP;
        // ũ remains the fallback.
        if self.unicycle_goal_directed_candidate(view) {
            self.rollout_candidate(&view.state);
            let (c2, m2, f2) = self.merit(&self.ws.zcand, &self.ws.ucand, view, own_step);
            if m2 < merit && f2 <= first_viol.max(FIRST_INTERVAL_TOL) {
                first_viol = f2;
                std::mem::swap(&mut self.ws.ubar, &mut self.ws.ucand);
                self.rollout_plan(&view.state);
                cost = c2;
                merit = m2;
                report.goal_directed_start = true;
            }
        }
        let mut terminal = self.cfg.terminal_constraint;
        let mut delta = self.cfg.solver.trust_region;
        let mut accepted_any = false;
        let mut failed = false;
        for it in 0..self.cfg.solver.max_iterations {
            if it > 0 && self.cfg.solver.time_budget.is_some_and(|b| t0.elapsed().as_secs_f64() > b) {
                report.status = SolveStatus::TimeBudget;
                break;
            }
            report.scp_iterations = it + 1;
            self.screen_rows(own_step);
            let mut resolves = 0;
            let run = loop {
                self.build_qp(view, delta, terminal, own_step);
                report.qp_variables = self.ws.q.len();
                report.qp_rows = self.ws.b.len();
                report.qp_cones = self.ws.cones.len();
                report.qp_nonzeros = self.ws.a_vals.len();
                let tq = Instant::now();
                let run = self.run_qp();
                report.qp_wall_time_s += tq.elapsed().as_secs_f64();
                report.solver_rebuilds += run.rebuilt as usize;
                report.qp_solver_fallbacks += run.fallback as usize;
                if !matches!(run.status, Some(SolverStatus::Solved | SolverStatus::AlmostSolved)) {
                    break run;
                }
                // Rows left out that the solution violates go back in, and the QP is
                // solved again; after MAX_SCREENING_RESOLVES every row goes back.
                let restored = self.restore_violated_rows(own_step);
                if restored == 0 {
                    break run;
                }
                report.qp_iterations += run.iterations;
                report.qp_screening_resolves += 1;
                resolves += 1;
                if resolves >= MAX_SCREENING_RESOLVES {
                    self.ws.qp_rows.copy_from_slice(&self.ws.rows);
                }
            };
            report.qp_screened_rows = self.screened_row_count();
            let Some(qp_status) = run.status else {
                failed = true;
                report.qp_status.clear();
                report.qp_status.push_str("setup_failed");
                break;
            };
            let sol_x = &self.ws.qp_x;
            report.qp_status.clear();
            report.qp_status.push_str(status_name(qp_status));
            report.qp_iterations += run.iterations;
            match qp_status {
                SolverStatus::Solved | SolverStatus::AlmostSolved => {}
                SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible
                    if terminal == TerminalConstraint::Hard =>
                {
                    terminal = TerminalConstraint::Soft;
                    report.terminal_softened = true;
                    continue;
                }
                _ => {
                    failed = true;
                    break;
                }
            }
            if sol_x.iter().any(|x| !x.is_finite()) {
                failed = true;
                break;
            }
            // Candidate inputs, projected onto the input ball against round-off.
            self.ws.ucand.copy_from_slice(&sol_x[..nu]);
            for k in 0..self.horizon {
                let uk = &mut self.ws.ucand[k * m..(k + 1) * m];
                let norm = uk.iter().map(|x| x * x).sum::<f64>().sqrt();
                if norm > ubound {
                    uk.iter_mut().for_each(|x| *x *= ubound / norm);
                }
            }
            let n_slack = self.ws.instances.len() * self.horizon;
            let col = |c: usize| if c == NO_COL { 0.0 } else { sol_x[c].max(0.0) };
            let (tcol, wcol) = (&self.ws.tcol, &self.ws.wcol);
            let slack_max = (0..n_slack).map(|i| col(tcol[i]) + col(wcol[i])).fold(0.0f64, f64::max);
            let slack_sum: f64 = (0..n_slack).map(|i| self.tube_penalty_at(i % self.horizon) * col(tcol[i])).sum();
            let excess_sum: f64 = (0..n_slack).map(|i| col(wcol[i])).sum();
            let excess_max = (0..n_slack).map(|i| col(wcol[i])).fold(0.0f64, f64::max);
            let t_slack =
                if terminal == TerminalConstraint::Soft { sol_x[nu + self.ws.n_slack_cols].max(0.0) } else { 0.0 };
            let lam_nominal = self.penalties().1;
            let model_merit = self.model_cost(view)
                + slack_sum
                + lam_nominal * excess_sum
                + self.cfg.solver.terminal_penalty * t_slack;
            let step = self.ws.ucand.iter().zip(&self.ws.ubar).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            self.rollout_candidate(&view.state);
            let (cost_new, merit_new, first_new) = self.merit(&self.ws.zcand, &self.ws.ucand, view, own_step);
            let predicted = merit - model_merit;
            let actual = merit - merit_new;
            let small = self.cfg.solver.predicted_tolerance * (1.0 + merit.abs());
            // A step must not make the applied interval less safe: the violation of
            // its (hard) constraints by the nonlinear rollout may not grow. The merit
            // alone can trade a linearisation error there against cost; this filter
            // keeps the applied input at least as safe as the starting candidate (ũ,
            // admissible by the feasibility appendix). Not in the paper (which assumes
            // an exact solver).
            let safe = first_new <= first_viol.max(FIRST_INTERVAL_TOL);
            let accept = safe && if predicted <= small { actual >= -small } else { actual >= 0.1 * predicted };
            if accept {
                std::mem::swap(&mut self.ws.ubar, &mut self.ws.ucand);
                std::mem::swap(&mut self.ws.zbar, &mut self.ws.zcand);
                cost = cost_new;
                merit = merit_new;
                first_viol = first_new;
                accepted_any = true;
                report.max_slack = slack_max.max(0.0);
                report.max_nominal_slack = excess_max.max(0.0);
                report.terminal_slack = t_slack;
                if predicted <= small || step < self.cfg.solver.tolerance {
                    report.status = SolveStatus::Converged;
                    break;
                }
                if actual > 0.75 * predicted && step > 0.9 * delta {
                    delta = (2.0 * delta).min(1e3);
                }
                self.rollout_plan(&view.state);
            } else {
                if predicted <= small && safe {
                    report.status = SolveStatus::Converged;
                    break;
                }
                delta = 0.5 * delta.min(step);
                if delta < self.cfg.solver.min_trust_region {
                    report.status = SolveStatus::TrustRegionCollapsed;
                    break;
                }
            }
        }
        if failed {
            report.status = SolveStatus::QpFailed;
            if !accepted_any {
                // ũ (or the hold input) is what ubar holds: the warm start.
                report.fallback = fallback_kind;
            }
        }
        // Final nominal plan of the applied inputs (zbar is the rollout of ubar).
        report.cost = cost;
        report.merit = merit;
        self.fill_margins(view, own_step, report);
        if !accepted_any {
            // No accepted QP: report the slack the applied plan needs (its violations
            // of the tightened and the untightened constraints).
            report.max_slack = report.max_tightened_violation;
            report.max_nominal_slack = report.max_nominal_violation;
        }
        out.input.clear();
        out.input.extend_from_slice(&self.ws.ubar[..m]);
        let dynm = self.model.as_dyn();
        let plan = &mut out.plan;
        plan.agent = self.agent;
        plan.step = (view.time / self.sample_period()).round().max(0.0) as u64;
        plan.start_time = view.time;
        plan.dt = self.dt_sub;
        plan.dim = dynm.position_indices().len();
        plan.positions.clear();
        plan.positions.extend((0..self.points()).map(|s| dynm.position(&self.ws.zbar[s * n..(s + 1) * n])));
        self.ws.uprev.copy_from_slice(&self.ws.ubar);
        self.previous = Some(view.time);
        out.report.wall_time_s = t0.elapsed().as_secs_f64();
        Ok(())
    }

    /// ũ of the feasibility appendix: shift the previous optimum by one step and append
    /// κ(ē(t_k + T_p − h)) (or the hold input u_eq where no κ exists: for the unicycle
    /// u = 0 keeps the state, the equilibrium of the goal's linearisation).
    fn set_warm_start(&mut self, view: &LocalView) {
        let (n, m, big_n) = (self.n, self.m, self.horizon);
        let h = self.sample_period();
        let shifted = match self.previous {
            Some(t_prev) if (view.time - t_prev - h).abs() < 1e-6 * h.max(1.0) => {
                self.ws.ubar[..(big_n - 1) * m].copy_from_slice(&self.ws.uprev[m..]);
                true
            }
            _ => false,
        };
        if !shifted {
            for k in 0..big_n {
                self.ws.ubar[k * m..(k + 1) * m].copy_from_slice(&self.design.u_eq);
            }
        }
        // Tail: κ at the predicted state after N − 1 shifted intervals.
        let tail = &mut [0.0; crate::dynamics::MAX_INPUT][..m];
        tail.copy_from_slice(&self.design.u_eq);
        if let (Some(k_gain), true) = (&self.gain, shifted) {
            let dynm = self.model.as_dyn();
            let mut zbuf = [0.0; crate::dynamics::MAX_STATE];
            let mut nbuf = [0.0; crate::dynamics::MAX_STATE];
            let (z, next) = (&mut zbuf[..n], &mut nbuf[..n]);
            z.copy_from_slice(&view.state);
            for k in 0..big_n - 1 {
                for _ in 0..self.sub {
                    rk4_step(dynm, z, &self.ws.ubar[k * m..(k + 1) * m], None, self.dt_sub, next);
                    z.copy_from_slice(next);
                }
            }
            let mut ebuf = [0.0; crate::dynamics::MAX_STATE];
            let e = &mut ebuf[..n];
            dynm.error(z, &view.goal, e);
            for i in 0..m {
                tail[i] += (0..n).map(|j| k_gain[i * n + j] * e[j]).sum::<f64>();
            }
        }
        self.ws.ubar[(big_n - 1) * m..].copy_from_slice(tail);
        let ub = view.input_bound;
        for k in 0..big_n {
            let uk = &mut self.ws.ubar[k * m..(k + 1) * m];
            let norm = uk.iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm > ub && norm > 0.0 {
                uk.iter_mut().for_each(|x| *x *= ub / norm);
            }
        }
    }

    /// Fill `ucand` with a turn-towards-the-goal-and-go input sequence (unicycle only):
    /// ω turns the heading to the goal bearing within one interval, v = min(dist/h, ū)
    /// scaled by cos(heading error); near the goal it turns to the goal heading.
    fn unicycle_goal_directed_candidate(&mut self, view: &LocalView) -> bool {
        if self.model.as_dyn().name() != "unicycle" {
            return false;
        }
        let h = self.sample_period();
        let ub = view.input_bound;
        let mut z = [view.state[0], view.state[1], view.state[2]];
        let mut next = [0.0; 3];
        for k in 0..self.horizon {
            let (dx, dy) = (view.goal[0] - z[0], view.goal[1] - z[1]);
            let dist = (dx * dx + dy * dy).sqrt();
            let (mut v, mut w) = if dist < 0.05 {
                (0.0, crate::dynamics::wrap_angle(view.goal[2] - z[2]) / h)
            } else {
                let herr = crate::dynamics::wrap_angle(dy.atan2(dx) - z[2]);
                ((dist / h).min(ub) * herr.cos().max(0.0), herr / h)
            };
            let norm = (v * v + w * w).sqrt();
            if norm > ub {
                v *= ub / norm;
                w *= ub / norm;
            }
            self.ws.ucand[2 * k] = v;
            self.ws.ucand[2 * k + 1] = w;
            for _ in 0..self.sub {
                rk4_step(self.model.as_dyn(), &z, &[v, w], None, self.dt_sub, &mut next);
                z = next;
            }
        }
        true
    }

    /// The constraint instances of this solve and the other bodies' positions at every
    /// inter-sample point (from their published plans; a sensed agent without a plan is
    /// assumed to hold its measured position).
    fn collect_instances(&mut self, view: &LocalView, inbox: &PlanInbox) {
        let pts = self.points();
        let eps = view.epsilon;
        let inter_points = self.cfg.inter_agent_stages.map(|k| (k.min(self.horizon)) * self.sub).unwrap_or(pts - 1);
        self.ws.instances.clear();
        self.ws.centers.clear();
        let all = pts - 1;
        for other in &view.sensed {
            let plan = inbox.get(other.index).filter(|p| p.agent == other.index);
            let start = self.ws.centers.len();
            for s in 0..pts {
                let t = view.time + s as f64 * self.dt_sub;
                self.ws.centers.push(plan.map(|p| p.position_at(t)).unwrap_or(other.position));
            }
            let step = (start..start + pts - 1)
                .map(|i| crate::geometry::dist(self.ws.centers[i], self.ws.centers[i + 1]))
                .fold(0.0, f64::max);
            self.ws.instances.push(Instance {
                kind: Kind::InterAgent,
                bound: view.radius + other.radius + eps,
                active_points: inter_points,
                other_step: step,
            });
            if other.is_neighbour {
                self.ws.centers.extend_from_within(start..start + pts);
                self.ws.instances.push(Instance {
                    kind: Kind::Connectivity,
                    bound: view.sensing_range - eps,
                    active_points: inter_points,
                    other_step: step,
                });
            }
        }
        // Constraints that no predicted point can reach are omitted (exactly: they are
        // inactive at every point). This needs an a-priori speed bound, which only the
        // unicycle has (|v| ≤ ‖u‖ ≤ ū): reach ≤ ū·T_p.
        let reach = self.speed_bound(view.input_bound).map(|v| v * self.design.horizon.prediction_horizon);
        let rho_max = self.rho.iter().copied().fold(0.0, f64::max);
        let p0 = self.model.as_dyn().position(&view.state);
        let own_step = self.speed_bound(view.input_bound).map_or(0.0, |v| v * self.dt_sub);
        for o in &view.obstacles {
            let bound = view.radius + o.radius + eps;
            if let Some(r) = reach {
                let need = bound + rho_max + intersample_margin(bound + rho_max, own_step);
                if crate::geometry::dist(p0, o.center) - r > need {
                    continue;
                }
            }
            self.ws.centers.extend(std::iter::repeat(o.center).take(pts));
            self.ws.instances.push(Instance {
                kind: Kind::Obstacle,
                bound: view.radius + o.radius + eps,
                active_points: all,
                other_step: 0.0,
            });
        }
        let ws_bound = view.workspace.radius - view.radius - eps;
        let ws_inactive =
            reach.is_some_and(|r| crate::geometry::dist(p0, view.workspace.center) + r < ws_bound - rho_max);
        if !ws_inactive {
            self.ws.centers.extend(std::iter::repeat(view.workspace.center).take(pts));
            self.ws.instances.push(Instance {
                kind: Kind::Workspace,
                bound: ws_bound,
                active_points: all,
                other_step: 0.0,
            });
        }
        if self.model.as_dyn().pitch_index().is_some() {
            self.ws.centers.extend(std::iter::repeat([0.0; 3]).take(pts));
            self.ws.instances.push(Instance {
                kind: Kind::Pitch,
                bound: std::f64::consts::FRAC_PI_2 - eps,
                active_points: all,
                other_step: 0.0,
            });
        }
    }

    /// Which rows each (constraint, point) contributes to the QP:
    /// - intervals k < `hard_tube_intervals` (or ρ_s = 0): the tightened row alone with
    ///   the full-penalty slack w (t and w would cost the same);
    /// - later intervals: the untightened row (w) at every inter-sample point — the
    ///   continuous-time guarantee concerns Z_i — and the tightened row (t + w) at the
    ///   stage point only (the paper's discrete constraint; the tube part costs only
    ///   `tube_penalty` there, so intermediate tightened rows would add size, not
    ///   safety — a choice of this implementation);
    /// - rows that no nominal trajectory can activate are dropped (exactly: for the
    ///   unicycle ‖p(t_s) − p(t_k)‖ ≤ ū·s·h/M).
    fn select_rows(&mut self, view: &LocalView) {
        let pts = self.points();
        let hard = self.cfg.solver.hard_tube_intervals;
        let speed = self.speed_bound(view.input_bound);
        let p0 = self.model.as_dyn().position(&view.state);
        let own_step = speed.map_or(0.0, |v| v * self.dt_sub);
        self.ws.rows.clear();
        self.ws.rows.resize(self.ws.instances.len() * pts, 0);
        for inst in 0..self.ws.instances.len() {
            let ins = &self.ws.instances[inst];
            for s in 1..=ins.active_points.min(pts - 1) {
                let k = (s - 1) / self.sub;
                let rho = self.rho[s];
                let mut mask = if k < hard || rho <= 0.0 {
                    ROW_TIGHT
                } else if s % self.sub == 0 {
                    ROW_TIGHT | ROW_TUBE_SLACK | ROW_NOMINAL
                } else {
                    ROW_NOMINAL
                };
                if let Some(v) = speed {
                    let reach = v * s as f64 * self.dt_sub;
                    let d = crate::geometry::dist(p0, self.ws.centers[inst * pts + s]);
                    let needed = |r: f64| match ins.kind {
                        Kind::InterAgent | Kind::Obstacle => {
                            let req = ins.bound + r;
                            d - reach <= req + intersample_margin(req, own_step + ins.other_step)
                        }
                        Kind::Connectivity | Kind::Workspace => d + reach >= ins.bound - r,
                        Kind::Pitch => true,
                    };
                    if mask & ROW_TIGHT != 0 && !needed(rho) {
                        mask &= !(ROW_TIGHT | ROW_TUBE_SLACK);
                    }
                    if mask & ROW_NOMINAL != 0 && !needed(0.0) {
                        mask &= !ROW_NOMINAL;
                    }
                }
                self.ws.rows[inst * pts + s] = mask;
            }
        }
    }

    /// The rows of the next QP: those of `rows`, less (with `solver.qp_screening` = τ)
    /// each row whose margin at the linearisation point z̄ exceeds τ.
    fn screen_rows(&mut self, own_step: f64) {
        let ws = &mut self.ws;
        ws.qp_rows.clear();
        ws.qp_rows.extend_from_slice(&ws.rows);
        let Some(tau) = self.cfg.solver.qp_screening else { return };
        let (n, pts) = (self.n, self.points());
        self.ws.moved.resize(pts, 0.0);
        for inst in 0..self.ws.instances.len() {
            for s in 1..pts {
                let mask = self.ws.rows[inst * pts + s];
                if mask == 0 {
                    continue;
                }
                let tau = tau + self.ws.moved[s];
                let z = &self.ws.zbar[s * n..(s + 1) * n];
                let mut keep = mask;
                if mask & ROW_TIGHT != 0 && self.tightened_margin(inst, s, z, own_step) > tau {
                    keep &= !(ROW_TIGHT | ROW_TUBE_SLACK);
                }
                if mask & ROW_NOMINAL != 0 && self.margin_with(inst, s, z, own_step, 0.0) > tau {
                    keep &= !ROW_NOMINAL;
                }
                self.ws.qp_rows[inst * pts + s] = keep;
            }
        }
    }

    /// State-constraint rows (tightened or untightened, per instance and point) that the
    /// FHOCP has and the current QP does not.
    fn screened_row_count(&self) -> usize {
        let bits = |m: u8| (m & ROW_TIGHT != 0) as usize + (m & ROW_NOMINAL != 0) as usize;
        self.ws.rows.iter().zip(&self.ws.qp_rows).map(|(&a, &b)| bits(a) - bits(b)).sum()
    }

    /// Check the QP solution `ws.qp_x` against every screened row, in the QP's own
    /// linearised form with the solution's slacks of that constraint and interval, and
    /// return how many it violates (by more than `SCREENING_TOL`). When some are, every
    /// screened row within the screening margin of active at the solution goes back into
    /// `qp_rows` with them (rows about to become active after the re-solve: fewer
    /// cascades of re-solves).
    fn restore_violated_rows(&mut self, own_step: f64) -> usize {
        let near = self.cfg.solver.qp_screening.unwrap_or(0.0);
        let (n, m, big_n, sub) = (self.n, self.m, self.horizon, self.sub);
        let nu = big_n * m;
        let pts = self.points();
        let n_inst = self.ws.instances.len();
        let lifted = self.cfg.solver.qp_lifted_states;
        let dynm = self.model.as_dyn();
        let pidx = dynm.position_indices();
        let ws = &mut self.ws;
        let x = &ws.qp_x;
        // the lifted states follow the slacks (and the terminal slack, if any)
        let zcol0 = x.len().saturating_sub(big_n * n);
        let mut restored = 0;
        let mut zl = [0.0; crate::dynamics::MAX_STATE];
        ws.moved.resize(pts, 0.0);
        ws.near.clear();
        ws.near.resize(ws.rows.len(), 0);
        for s in 1..pts {
            // the QP's linearised state at point s
            let k = (s - 1) / sub;
            zl[..n].copy_from_slice(&ws.zbar[s * n..(s + 1) * n]);
            if lifted {
                let phi = &ws.phi[s * n * n..(s + 1) * n * n];
                let gam = &ws.gam[s * n * m..(s + 1) * n * m];
                for i in 0..n {
                    if k >= 1 {
                        for l in 0..n {
                            zl[i] += phi[i * n + l] * (x[zcol0 + (k - 1) * n + l] - ws.zbar[k * sub * n + l]);
                        }
                    }
                    for c in 0..m {
                        zl[i] += gam[i * m + c] * (x[k * m + c] - ws.ubar[k * m + c]);
                    }
                }
            } else {
                let sens = &ws.sens[s * n * nu..(s + 1) * n * nu];
                for i in 0..n {
                    for j in 0..(k + 1) * m {
                        zl[i] += sens[i * nu + j] * (x[j] - ws.ubar[j]);
                    }
                }
            }
            let pl = dynm.position(&zl[..n]);
            let pbar = dynm.position(&ws.zbar[s * n..(s + 1) * n]);
            ws.moved[s] = crate::geometry::dist(pl, pbar);
            for inst in 0..n_inst {
                let (full, have) = (ws.rows[inst * pts + s], ws.qp_rows[inst * pts + s]);
                let missing = full & !have;
                if missing & (ROW_TIGHT | ROW_NOMINAL) == 0 {
                    continue;
                }
                let ins = &ws.instances[inst];
                let c = ws.centers[inst * pts + s];
                let value = |c: usize| if c == NO_COL { 0.0 } else { x[c] };
                let t = value(ws.tcol[inst * big_n + k]);
                let w = value(ws.wcol[inst * big_n + k]);
                for tight in [true, false] {
                    let bit = if tight { ROW_TIGHT } else { ROW_NOMINAL };
                    if missing & bit == 0 {
                        continue;
                    }
                    let rho = if tight { self.rho[s] } else { 0.0 };
                    let slack = w + if tight && full & ROW_TUBE_SLACK != 0 { t } else { 0.0 };
                    let violation = match ins.kind {
                        Kind::InterAgent | Kind::Obstacle => {
                            // the half-space at the linearisation point's normal
                            let len = crate::geometry::dist(pbar, c);
                            let mut lin = 0.0;
                            for d in 0..pidx.len() {
                                let nd = if len < 1e-9 { (d == 0) as u8 as f64 } else { (pbar[d] - c[d]) / len };
                                lin += nd * (pl[d] - c[d]);
                            }
                            let r0 = ins.bound + rho;
                            r0 + intersample_margin(r0, own_step + ins.other_step) - lin - slack
                        }
                        Kind::Connectivity | Kind::Workspace => {
                            crate::geometry::dist(pl, c) - (ins.bound - rho) - slack
                        }
                        Kind::Pitch => zl[dynm.pitch_index().unwrap_or(0)].abs() - (ins.bound - rho) - slack,
                    };
                    if violation > -near {
                        let add = if tight { ROW_TIGHT | (full & ROW_TUBE_SLACK) } else { ROW_NOMINAL };
                        ws.near[inst * pts + s] |= add;
                        restored += (violation > SCREENING_TOL) as usize;
                    }
                }
            }
        }
        if restored > 0 {
            for (q, n) in ws.qp_rows.iter_mut().zip(&ws.near) {
                *q |= n;
            }
        }
        restored
    }

    /// An a-priori bound on the nominal speed ‖ṗ‖: ū for the unicycle (v is an input
    /// component); none for rigid bodies.
    fn speed_bound(&self, ubound: f64) -> Option<f64> {
        (self.model.as_dyn().name() == "unicycle").then_some(ubound)
    }

    /// Upper bound on the own displacement between consecutive inter-sample points:
    /// ū·h/M for the unicycle (|v| ≤ ‖u‖ ≤ ū); otherwise 1.5× the warm start's largest
    /// displacement (a heuristic: rigid-body speed has no a-priori bound).
    fn own_step_bound(&self, ubound: f64) -> f64 {
        if let Some(v) = self.speed_bound(ubound) {
            return v * self.dt_sub;
        }
        let n = self.n;
        let dynm = self.model.as_dyn();
        let mut worst: f64 = 0.0;
        for s in 0..self.points() - 1 {
            let a = dynm.position(&self.ws.zbar[s * n..(s + 1) * n]);
            let b = dynm.position(&self.ws.zbar[(s + 1) * n..(s + 2) * n]);
            worst = worst.max(crate::geometry::dist(a, b));
        }
        1.5 * worst + 0.01
    }

    /// Signed tightened margin of instance `inst` at point s for state z (≥ 0: met).
    /// For distance-type constraints also returns (distance, centre).
    fn tightened_margin(&self, inst: usize, s: usize, z: &[f64], own_step: f64) -> f64 {
        self.margin_with(inst, s, z, own_step, self.rho[s])
    }

    /// Signed margin of instance `inst` at point s for state z, tightened by `rho`
    /// (0: the untightened Z_i).
    fn margin_with(&self, inst: usize, s: usize, z: &[f64], own_step: f64, rho: f64) -> f64 {
        let ins = &self.ws.instances[inst];
        let dynm = self.model.as_dyn();
        let c = self.ws.centers[inst * self.points() + s];
        match ins.kind {
            Kind::InterAgent | Kind::Obstacle => {
                let d = crate::geometry::dist(dynm.position(z), c);
                let req = ins.bound + rho;
                d - req - intersample_margin(req, own_step + ins.other_step)
            }
            Kind::Connectivity | Kind::Workspace => ins.bound - rho - crate::geometry::dist(dynm.position(z), c),
            Kind::Pitch => ins.bound - rho - z[dynm.pitch_index().unwrap_or(0)].abs(),
        }
    }

    /// J_i of a rollout and the L1-penalised merit (per constraint and interval, the
    /// largest tightened violation; plus the terminal-set excess).
    /// Also returns the largest violation of the first `max(hard_tube_intervals, 1)`
    /// intervals' full-penalty rows (the applied interval's safety).
    fn merit(&self, zs: &[f64], us: &[f64], view: &LocalView, own_step: f64) -> (f64, f64, f64) {
        let (n, m) = (self.n, self.m);
        let dynm = self.model.as_dyn();
        let h = self.sample_period();
        let mut e = [0.0; crate::dynamics::MAX_STATE];
        let mut cost = 0.0;
        for k in 0..self.horizon {
            dynm.error(&zs[k * self.sub * n..(k * self.sub + 1) * n], &view.goal, &mut e[..n]);
            cost += h * (quad(&self.q, &e[..n], n) + quad(&self.r, &us[k * m..(k + 1) * m], m));
        }
        let zn = &zs[self.horizon * self.sub * n..(self.horizon * self.sub + 1) * n];
        dynm.error(zn, &view.goal, &mut e[..n]);
        cost += quad(&self.p, &e[..n], n);
        let mut penalty = 0.0;
        let lam_nominal = self.penalties().1;
        let mut first: f64 = 0.0;
        for inst in 0..self.ws.instances.len() {
            let active = self.ws.instances[inst].active_points;
            for k in 0..self.horizon {
                // The QP's slacks at their optimum for these inputs: w (violation of
                // the untightened Z_i, full penalty) and t (the rest of the tightened
                // violation, at most ρ_s, tube penalty), both per interval.
                let (mut w, mut tight): (f64, f64) = (0.0, 0.0);
                for j in 1..=self.sub {
                    let s = k * self.sub + j;
                    if s > active {
                        break;
                    }
                    let z = &zs[s * n..(s + 1) * n];
                    let mask = self.ws.rows[inst * self.points() + s];
                    if mask & ROW_TIGHT != 0 {
                        let v = -self.tightened_margin(inst, s, z, own_step);
                        if mask & ROW_TUBE_SLACK != 0 {
                            tight = tight.max(v);
                        } else {
                            w = w.max(v);
                        }
                    }
                    if mask & ROW_NOMINAL != 0 {
                        w = w.max(-self.margin_with(inst, s, z, own_step, 0.0));
                    }
                }
                penalty += self.tube_penalty_at(k) * (tight - w).max(0.0) + lam_nominal * w;
                if k < self.cfg.solver.hard_tube_intervals.max(1) {
                    first = first.max(w);
                }
            }
        }
        if self.cfg.terminal_constraint != TerminalConstraint::Off {
            let excess = (quad(&self.p, &e[..n], n).sqrt() - self.design.eps_omega.sqrt()).max(0.0);
            penalty += self.cfg.solver.terminal_penalty * excess;
        }
        (cost, cost + penalty, first)
    }

    /// Cost of the linearised prediction at inputs `u` (the QP's model of J_i).
    fn model_cost(&self, view: &LocalView) -> f64 {
        let (n, m, nu) = (self.n, self.m, self.horizon * self.m);
        let u = &self.ws.ucand;
        let dynm = self.model.as_dyn();
        let h = self.sample_period();
        let mut e = [0.0; crate::dynamics::MAX_STATE];
        let mut cost = 0.0;
        for k in 0..=self.horizon {
            let s = k * self.sub;
            dynm.error(&self.ws.zbar[s * n..(s + 1) * n], &view.goal, &mut e[..n]);
            let sens = &self.ws.sens[s * n * nu..(s + 1) * n * nu];
            for i in 0..n {
                let mut d = 0.0;
                for j in 0..(k * m).min(nu) {
                    d += sens[i * nu + j] * (u[j] - self.ws.ubar[j]);
                }
                e[i] += d;
            }
            if k < self.horizon {
                cost += h * (quad(&self.q, &e[..n], n) + quad(&self.r, &u[k * m..(k + 1) * m], m));
            } else {
                cost += quad(&self.p, &e[..n], n);
            }
        }
        cost
    }

    /// Assemble the SOCP around (ubar, zbar, sens) into the workspace buffers.
    fn build_qp(&mut self, view: &LocalView, delta: f64, terminal: TerminalConstraint, own_step: f64) {
        let (n, m, big_n, sub) = (self.n, self.m, self.horizon, self.sub);
        let nu = big_n * m;
        let pts = self.points();
        let n_inst = self.ws.instances.len();
        let n_slack = n_inst * big_n;
        let soft = terminal == TerminalConstraint::Soft;
        // u, tube slacks t (one per constraint and interval), nominal slacks w (the
        // violation of the untightened Z_i), terminal slack. At every point s the
        // tightened row carries t + w and (where ρ_s > 0) an untightened row carries w
        // alone: at the optimum w = max(−c_s, 0) and t ≤ ρ_s, so the tube part of a
        // violation costs λ_tube and the part beyond the tube λ_nominal, exactly per
        // point (not a choice of the paper, whose tightened problem is assumed
        // feasible: see the reading guide).
        // Lifted (`solver.qp_lifted_states`): the stage states z_1..z_N are variables too
        // (after the slacks), tied by the linearised dynamics as equality rows, and every
        // state row reads z_k and u_k of its interval through the local sensitivities
        // Φ_s, Γ_s instead of all earlier inputs through S_s. The same QP (its optimum
        // is the condensed one's), with a block-sparse KKT system.
        let lifted = self.cfg.solver.qp_lifted_states;
        // Slack columns that some row uses: t where an interval has a tightened row
        // with the tube slack, w where it has any row (every row carries w).
        self.ws.tcol.clear();
        self.ws.tcol.resize(n_slack, NO_COL);
        self.ws.wcol.clear();
        self.ws.wcol.resize(n_slack, NO_COL);
        for inst in 0..n_inst {
            for s in 1..pts {
                let mask = self.ws.qp_rows[inst * pts + s];
                let k = (s - 1) / sub;
                if mask & ROW_TUBE_SLACK != 0 {
                    self.ws.tcol[inst * big_n + k] = 0;
                }
                if mask != 0 {
                    self.ws.wcol[inst * big_n + k] = 0;
                }
            }
        }
        let mut next = nu;
        for slot in self.ws.tcol.iter_mut().chain(self.ws.wcol.iter_mut()) {
            if *slot != NO_COL {
                *slot = next;
                next += 1;
            }
        }
        self.ws.n_slack_cols = next - nu;
        let nv_base = next + soft as usize;
        let nv = nv_base + if lifted { big_n * n } else { 0 };
        let zcol = |k: usize| nv_base + (k - 1) * n;
        let dynm = self.model.as_dyn();
        let pidx = dynm.position_indices();
        let dim = pidx.len();
        let h = self.sample_period();
        let (lam_tube, lam_nominal) = self.penalties();
        let hard_tube = self.cfg.solver.hard_tube_intervals;
        let ws = &mut self.ws;
        ws.a_rows.clear();
        ws.a_cols.clear();
        ws.a_vals.clear();
        ws.b.clear();
        ws.cones.clear();
        ws.signature.clear();
        let mut row = 0usize;
        macro_rules! entry {
            ($c:expr, $v:expr) => {{
                ws.a_rows.push(row);
                ws.a_cols.push($c);
                ws.a_vals.push($v);
            }};
        }
        // Lifted: the entries of the linearised aᵀz_s (a on the state, `$sign` applied)
        // on z_k and u_k of s's interval; returns Σ coefficient × linearisation point, so
        // that aᵀz_s ≈ aᵀz̄_s + entries·x − returned.
        macro_rules! lifted_row {
            ($a:expr, $s:expr, $sign:expr) => {{
                let (a, s, sign): (&[f64], usize, f64) = ($a, $s, $sign);
                let k = (s - 1) / sub;
                let phi = &ws.phi[s * n * n..(s + 1) * n * n];
                let gam = &ws.gam[s * n * m..(s + 1) * n * m];
                let mut cst = 0.0;
                if k >= 1 {
                    for l in 0..n {
                        let mut g = 0.0;
                        for i in 0..n {
                            if a[i] != 0.0 {
                                g += a[i] * phi[i * n + l];
                            }
                        }
                        entry!(zcol(k) + l, sign * g);
                        cst += g * ws.zbar[k * sub * n + l];
                    }
                }
                for c in 0..m {
                    let mut g = 0.0;
                    for i in 0..n {
                        if a[i] != 0.0 {
                            g += a[i] * gam[i * m + c];
                        }
                    }
                    entry!(k * m + c, sign * g);
                    cst += g * ws.ubar[k * m + c];
                }
                cst
            }};
        }
        let (tcol, wcol) = (&ws.tcol, &ws.wcol);
        let slack_col = |inst: usize, k: usize| tcol[inst * big_n + k];
        let nom_col = |inst: usize, k: usize| wcol[inst * big_n + k];
        // --- lifted: the linearised dynamics z_{k+1} = z̄_{k+1} + Φ(z_k − z̄_k) + Γ(u_k − ū_k) ---
        if lifted {
            for k in 0..big_n {
                let se = (k + 1) * sub;
                let phi = &ws.phi[se * n * n..(se + 1) * n * n];
                let gam = &ws.gam[se * n * m..(se + 1) * n * m];
                for i in 0..n {
                    let mut rhs = ws.zbar[se * n + i];
                    if k >= 1 {
                        for l in 0..n {
                            entry!(zcol(k) + l, -phi[i * n + l]);
                            rhs -= phi[i * n + l] * ws.zbar[k * sub * n + l];
                        }
                    }
                    for c in 0..m {
                        entry!(k * m + c, -gam[i * m + c]);
                        rhs -= gam[i * m + c] * ws.ubar[k * m + c];
                    }
                    entry!(zcol(k + 1) + i, 1.0);
                    ws.b.push(rhs);
                    row += 1;
                }
            }
            ws.cones.push(SupportedConeT::ZeroConeT(big_n * n));
            ws.signature.push(big_n * n + 1_000_000);
        }
        let mut unit = [0.0; crate::dynamics::MAX_STATE];
        // --- nonnegative block ---
        let nonneg_start = row;
        for j in 0..nu {
            entry!(j, 1.0);
            ws.b.push(ws.ubar[j] + delta);
            row += 1;
            entry!(j, -1.0);
            ws.b.push(-ws.ubar[j] + delta);
            row += 1;
        }
        for c in nu..nv_base {
            entry!(c, -1.0);
            ws.b.push(0.0);
            row += 1;
        }
        for inst in 0..n_inst {
            let kind = ws.instances[inst].kind;
            let active = ws.instances[inst].active_points;
            if !matches!(kind, Kind::InterAgent | Kind::Obstacle | Kind::Pitch) {
                continue;
            }
            for s in 1..=active.min(pts - 1) {
                let mask = ws.qp_rows[inst * pts + s];
                if mask == 0 {
                    continue;
                }
                let k = (s - 1) / sub;
                let ncols = (k + 1) * m;
                let sens = &ws.sens[s * n * nu..(s + 1) * n * nu];
                let z = &ws.zbar[s * n..(s + 1) * n];
                let rho = self.rho[s];
                let bound = ws.instances[inst].bound;
                if kind == Kind::Pitch {
                    let ip = dynm.pitch_index().unwrap_or(0);
                    let su: f64 = if lifted { 0.0 } else { (0..ncols).map(|j| sens[ip * nu + j] * ws.ubar[j]).sum() };
                    for tube in [true, false] {
                        if mask & (if tube { ROW_TIGHT } else { ROW_NOMINAL }) == 0 {
                            continue;
                        }
                        let lim = if tube { bound - rho } else { bound };
                        for sign in [1.0, -1.0] {
                            let su = if lifted {
                                unit[..n].iter_mut().for_each(|x| *x = 0.0);
                                unit[ip] = 1.0;
                                lifted_row!(&unit[..n], s, sign)
                            } else {
                                for j in 0..ncols {
                                    entry!(j, sign * sens[ip * nu + j]);
                                }
                                su
                            };
                            if tube && mask & ROW_TUBE_SLACK != 0 {
                                entry!(slack_col(inst, k), -1.0);
                            }
                            entry!(nom_col(inst, k), -1.0);
                            ws.b.push(lim - sign * z[ip] + sign * su);
                            row += 1;
                        }
                    }
                    continue;
                }
                let c = ws.centers[inst * pts + s];
                let p = dynm.position(z);
                let mut nrm = [p[0] - c[0], p[1] - c[1], p[2] - c[2]];
                let len = (nrm[0] * nrm[0] + nrm[1] * nrm[1] + nrm[2] * nrm[2]).sqrt();
                if len < 1e-9 {
                    nrm = [1.0, 0.0, 0.0];
                } else {
                    nrm.iter_mut().for_each(|x| *x /= len);
                }
                let chord = own_step + ws.instances[inst].other_step;
                let n_off: f64 = (0..dim).map(|d| nrm[d] * (p[d] - c[d])).sum();
                let mut nsu = 0.0;
                if !lifted {
                    for j in 0..ncols {
                        let mut g = 0.0;
                        for (d, &pi) in pidx.iter().enumerate() {
                            g += nrm[d] * sens[pi * nu + j];
                        }
                        nsu += g * ws.ubar[j];
                    }
                }
                // n'(p̄ + S_p(u − ū) − c) + t + w ≥ req(ρ_s), and + w ≥ req(0).
                for tube in [true, false] {
                    if mask & (if tube { ROW_TIGHT } else { ROW_NOMINAL }) == 0 {
                        continue;
                    }
                    let r0 = if tube { bound + rho } else { bound };
                    let req = r0 + intersample_margin(r0, chord);
                    if lifted {
                        unit[..n].iter_mut().for_each(|x| *x = 0.0);
                        for (d, &pi) in pidx.iter().enumerate() {
                            unit[pi] = nrm[d];
                        }
                        nsu = lifted_row!(&unit[..n], s, -1.0);
                    } else {
                        for j in 0..ncols {
                            let mut g = 0.0;
                            for (d, &pi) in pidx.iter().enumerate() {
                                g += nrm[d] * sens[pi * nu + j];
                            }
                            entry!(j, -g);
                        }
                    }
                    if tube && mask & ROW_TUBE_SLACK != 0 {
                        entry!(slack_col(inst, k), -1.0);
                    }
                    entry!(nom_col(inst, k), -1.0);
                    ws.b.push(n_off - req - nsu);
                    row += 1;
                }
            }
        }
        let n_nonneg = row - nonneg_start;
        ws.cones.push(SupportedConeT::NonnegativeConeT(n_nonneg));
        ws.signature.push(n_nonneg);
        // --- input cones ‖u_k‖ ≤ ū ---
        for k in 0..big_n {
            ws.b.push(view.input_bound);
            row += 1;
            for c in 0..m {
                entry!(k * m + c, -1.0);
                ws.b.push(0.0);
                row += 1;
            }
            ws.cones.push(SupportedConeT::SecondOrderConeT(m + 1));
            ws.signature.push(m + 1);
        }
        // --- connectivity and workspace cones ---
        for inst in 0..n_inst {
            let kind = ws.instances[inst].kind;
            if !matches!(kind, Kind::Connectivity | Kind::Workspace) {
                continue;
            }
            let active = ws.instances[inst].active_points;
            for s in 1..=active.min(pts - 1) {
                let mask = ws.qp_rows[inst * pts + s];
                if mask == 0 {
                    continue;
                }
                let k = (s - 1) / sub;
                let ncols = (k + 1) * m;
                let sens = &ws.sens[s * n * nu..(s + 1) * n * nu];
                let z = &ws.zbar[s * n..(s + 1) * n];
                let c = ws.centers[inst * pts + s];
                let p = dynm.position(z);
                let rho = self.rho[s];
                // ‖p − c‖ ≤ bound − ρ_s + t + w, and ‖p − c‖ ≤ bound + w.
                for tube in [true, false] {
                    if mask & (if tube { ROW_TIGHT } else { ROW_NOMINAL }) == 0 {
                        continue;
                    }
                    if tube && mask & ROW_TUBE_SLACK != 0 {
                        entry!(slack_col(inst, k), -1.0);
                    }
                    entry!(nom_col(inst, k), -1.0);
                    ws.b.push(ws.instances[inst].bound - if tube { rho } else { 0.0 });
                    row += 1;
                    for (d, &pi) in pidx.iter().enumerate() {
                        let mut su = 0.0;
                        if lifted {
                            unit[..n].iter_mut().for_each(|x| *x = 0.0);
                            unit[pi] = 1.0;
                            su = lifted_row!(&unit[..n], s, -1.0);
                        } else {
                            for j in 0..ncols {
                                su += sens[pi * nu + j] * ws.ubar[j];
                                entry!(j, -sens[pi * nu + j]);
                            }
                        }
                        ws.b.push(p[d] - su - c[d]);
                        row += 1;
                    }
                    ws.cones.push(SupportedConeT::SecondOrderConeT(dim + 1));
                    ws.signature.push(dim + 1);
                }
            }
        }
        // --- terminal cone ‖Lᵀ e_N‖ ≤ √ε_Ω (+ t) ---
        let s_n = big_n * sub;
        let mut e = [0.0; crate::dynamics::MAX_STATE];
        dynm.error(&ws.zbar[s_n * n..(s_n + 1) * n], &view.goal, &mut e[..n]);
        if terminal != TerminalConstraint::Off {
            if soft {
                entry!(nv_base - 1, -1.0);
            }
            ws.b.push(self.design.eps_omega.sqrt());
            row += 1;
            let sens = &ws.sens[s_n * n * nu..(s_n + 1) * n * nu];
            for i in 0..n {
                if lifted {
                    // Lᵀ(ē_N + z_N − z̄_N)
                    let mut off = 0.0;
                    for l in 0..n {
                        let lt = self.terminal_factor[i * n + l];
                        off += lt * (e[l] - ws.zbar[s_n * n + l]);
                        entry!(zcol(big_n) + l, -lt);
                    }
                    ws.b.push(off);
                    row += 1;
                    continue;
                }
                // row i of Lᵀ S_N, and Lᵀ(ē_N − S_N ū)
                let mut off = 0.0;
                for l in 0..n {
                    off += self.terminal_factor[i * n + l] * e[l];
                }
                for j in 0..nu {
                    let mut g = 0.0;
                    for l in 0..n {
                        g += self.terminal_factor[i * n + l] * sens[l * nu + j];
                    }
                    off -= g * ws.ubar[j];
                    entry!(j, -g);
                }
                ws.b.push(off);
                row += 1;
            }
            ws.cones.push(SupportedConeT::SecondOrderConeT(n + 1));
            ws.signature.push(n + 1 + 1000 * soft as usize);
        }
        ws.signature.push(nv);
        ws.signature.push(row);
        ws.signature.push(ws.a_vals.len());
        // --- CSC of A by a stable counting sort on the column (rows stay increasing) ---
        super::stage_ipm::column_offsets(&ws.a_cols, nv, &mut ws.count);
        ws.a_colptr.clear();
        ws.a_colptr.extend_from_slice(&ws.count);
        let nnz = ws.a_vals.len();
        ws.a_rowval.clear();
        ws.a_rowval.resize(nnz, 0);
        ws.a_nzval.clear();
        ws.a_nzval.resize(nnz, 0.0);
        for idx in 0..nnz {
            let c = ws.a_cols[idx];
            let dst = ws.count[c];
            ws.a_rowval[dst] = ws.a_rows[idx];
            ws.a_nzval[dst] = ws.a_vals[idx];
            ws.count[c] += 1;
        }

        if lifted {
            // --- cost: Σ_k w_k (c_k + z_k)ᵀW_k(c_k + z_k) + h Σ u_kᵀRu_k, c_k = ē_k − z̄_k ---
            let sym = |w: &[f64], i: usize, j: usize, d: usize| 0.5 * (w[i * d + j] + w[j * d + i]);
            ws.q.clear();
            ws.q.extend(std::iter::repeat_n(0.0, nu));
            for idx in (0..n_slack).filter(|&i| ws.tcol[i] != NO_COL) {
                ws.q.push(if idx % big_n < hard_tube { lam_nominal } else { lam_tube });
            }
            ws.q.extend(ws.wcol.iter().filter(|&&c| c != NO_COL).map(|_| lam_nominal));
            if soft {
                ws.q.push(self.cfg.solver.terminal_penalty);
            }
            for k in 1..=big_n {
                let s = k * sub;
                let (wmat, weight) = if k < big_n { (&self.q, h) } else { (&self.p, 1.0) };
                dynm.error(&ws.zbar[s * n..(s + 1) * n], &view.goal, &mut e[..n]);
                for i in 0..n {
                    let mut acc = 0.0;
                    for l in 0..n {
                        acc += sym(wmat, i, l, n) * (e[l] - ws.zbar[s * n + l]);
                    }
                    ws.q.push(2.0 * weight * acc);
                }
            }
            ws.p_colptr.clear();
            ws.p_rowval.clear();
            ws.p_nzval.clear();
            ws.p_colptr.push(0);
            for col in 0..nv {
                if col < nu {
                    let (k, b) = (col / m, col % m);
                    for a in 0..=b {
                        ws.p_rowval.push(k * m + a);
                        ws.p_nzval.push(2.0 * h * sym(&self.r, a, b, m));
                    }
                } else if col >= nv_base {
                    let k = (col - nv_base) / n + 1;
                    let j = (col - nv_base) % n;
                    let (wmat, weight) = if k < big_n { (&self.q, h) } else { (&self.p, 1.0) };
                    for i in 0..=j {
                        ws.p_rowval.push(zcol(k) + i);
                        ws.p_nzval.push(2.0 * weight * sym(wmat, i, j, n));
                    }
                }
                ws.p_colptr.push(ws.p_rowval.len());
            }
            return;
        }
        // --- cost: H = Σ h S_kᵀQS_k + S_NᵀPS_N + h blockdiag(R), g = Σ h S_kᵀQc_k + S_NᵀPc_N ---
        ws.hess.iter_mut().for_each(|x| *x = 0.0);
        ws.grad.iter_mut().for_each(|x| *x = 0.0);
        for k in 1..=big_n {
            let s = k * sub;
            let (wmat, weight) = if k < big_n { (&self.q, h) } else { (&self.p, 1.0) };
            let sens = &ws.sens[s * n * nu..(s + 1) * n * nu];
            let ncols = (k * m).min(nu);
            dynm.error(&ws.zbar[s * n..(s + 1) * n], &view.goal, &mut e[..n]);
            // c = ē − S ū
            let mut cvec = [0.0; crate::dynamics::MAX_STATE];
            for i in 0..n {
                cvec[i] = e[i] - (0..ncols).map(|j| sens[i * nu + j] * ws.ubar[j]).sum::<f64>();
            }
            // tmp = W S (n × ncols)
            for i in 0..n {
                for j in 0..ncols {
                    let mut acc = 0.0;
                    for l in 0..n {
                        acc += wmat[i * n + l] * sens[l * nu + j];
                    }
                    ws.tmp[i * nu + j] = acc;
                }
            }
            for a in 0..ncols {
                for bcol in a..ncols {
                    let mut acc = 0.0;
                    for l in 0..n {
                        acc += sens[l * nu + a] * ws.tmp[l * nu + bcol];
                    }
                    ws.hess[a * nu + bcol] += weight * acc;
                }
                let mut acc = 0.0;
                for l in 0..n {
                    acc += ws.tmp[l * nu + a] * cvec[l];
                }
                ws.grad[a] += weight * acc;
            }
        }
        for k in 0..big_n {
            for a in 0..m {
                for bcol in a..m {
                    ws.hess[(k * m + a) * nu + k * m + bcol] += h * self.r[a * m + bcol];
                }
            }
        }
        ws.q.clear();
        ws.q.extend(ws.grad.iter().map(|g| 2.0 * g));
        for idx in (0..n_slack).filter(|&i| ws.tcol[i] != NO_COL) {
            ws.q.push(if idx % big_n < hard_tube { lam_nominal } else { lam_tube });
        }
        ws.q.extend(ws.wcol.iter().filter(|&&c| c != NO_COL).map(|_| lam_nominal));
        if soft {
            ws.q.push(self.cfg.solver.terminal_penalty);
        }
        // Upper triangle of 2H, column-major, the full u block (constant pattern).
        ws.p_colptr.clear();
        ws.p_rowval.clear();
        ws.p_nzval.clear();
        ws.p_colptr.push(0);
        for col in 0..nv {
            if col < nu {
                for r in 0..=col {
                    ws.p_rowval.push(r);
                    ws.p_nzval.push(2.0 * ws.hess[r * nu + col]);
                }
            }
            ws.p_colptr.push(ws.p_rowval.len());
        }
    }

    /// Solve the assembled QP with the configured solver (the structured one falls back
    /// to Clarabel); the solution is left in `ws.qp_x`.
    fn run_qp(&mut self) -> QpRun {
        if self.cfg.solver.qp_solver == QpSolver::Riccati && self.cfg.solver.qp_lifted_states {
            let capacity = self.ipm.capacity();
            let loaded = self.load_stage_qp();
            // Buffers that grew (a QP larger than any before) count as a solver rebuild:
            // the one allocating path, as with Clarabel.
            let grew = self.ipm.capacity() != capacity;
            if loaded {
                let settings = super::stage_ipm::StageIpmSettings {
                    max_iterations: self.cfg.solver.qp_max_iterations.min(super::stage_ipm::STALL_ITERATIONS),
                    tolerance: self.cfg.solver.qp_tolerance,
                };
                let status = self.ipm.solve(&settings);
                let solved = match status {
                    super::stage_ipm::StageIpmStatus::Solved => Some(SolverStatus::Solved),
                    super::stage_ipm::StageIpmStatus::AlmostSolved => Some(SolverStatus::AlmostSolved),
                    _ => None,
                };
                if solved.is_some() {
                    self.ws.qp_x.clear();
                    self.ws.qp_x.extend_from_slice(&self.ipm.solution);
                    return QpRun { rebuilt: grew, status: solved, iterations: self.ipm.iterations, fallback: false };
                }
            }
            let mut run = self.run_clarabel();
            run.rebuilt |= grew;
            run.fallback = true;
            return run;
        }
        self.run_clarabel()
    }

    /// Hand the assembled lifted QP to the structured solver: stage k = 0..N−1 owns z_k
    /// (none at k = 0) and [u_k, tube slacks, nominal slacks] of interval k; stage N owns
    /// z_N and the terminal slack.
    fn load_stage_qp(&mut self) -> bool {
        let (n, m, big_n) = (self.n, self.m, self.horizon);
        let n_inst = self.ws.instances.len();
        let nu = big_n * m;
        let nv_total = self.ws.q.len();
        let nv_base = nu + self.ws.n_slack_cols;
        let soft = nv_total == nv_base + 1 + big_n * n;
        if !soft && nv_total != nv_base + big_n * n {
            return false;
        }
        let ws = &mut self.ws;
        let nxk = |k: usize| if k == 0 { 0 } else { n };
        ws.stage_nx.clear();
        ws.stage_nv.clear();
        ws.stage_nb.clear();
        for k in 0..=big_n {
            ws.stage_nx.push(nxk(k));
            ws.stage_nv.push(if k < big_n { m } else { soft as usize });
            ws.stage_nb.push(if k < big_n { m } else { 0 });
        }
        ws.stage_map.clear();
        ws.stage_map.resize(nv_total, (0, 0));
        for col in 0..nu {
            let k = col / m;
            ws.stage_map[col] = (k, nxk(k) + col % m);
        }
        // the slacks of interval k join stage k after its inputs (t, then w)
        for tube in [true, false] {
            for inst_k in 0..n_inst * big_n {
                let c = if tube { ws.tcol[inst_k] } else { ws.wcol[inst_k] };
                if c != NO_COL {
                    let k = inst_k % big_n;
                    ws.stage_map[c] = (k, nxk(k) + ws.stage_nv[k]);
                    ws.stage_nv[k] += 1;
                }
            }
        }
        if soft {
            ws.stage_map[nv_base] = (big_n, n);
        }
        for col in nv_base + soft as usize..nv_total {
            let j = col - nv_base - soft as usize;
            ws.stage_map[col] = (j / n + 1, j % n);
        }
        self.ipm.load(
            &ws.stage_nx,
            &ws.stage_nv,
            &ws.stage_nb,
            &ws.stage_map,
            (&ws.p_colptr, &ws.p_rowval, &ws.p_nzval),
            &ws.q,
            (&ws.a_rows, &ws.a_cols, &ws.a_vals),
            &ws.b,
            &ws.cones,
        )
    }

    /// Solve the assembled QP with Clarabel, updating the cached solver in place when the
    /// structure is unchanged and presolve left the problem as given.
    fn run_clarabel(&mut self) -> QpRun {
        let rebuilt = self.clarabel_solve();
        match self.cache.as_ref() {
            None => QpRun { rebuilt, status: None, iterations: 0, fallback: false },
            Some(cache) => {
                let sol = &cache.solver.solution;
                self.ws.qp_x.clear();
                self.ws.qp_x.extend_from_slice(&sol.x);
                QpRun { rebuilt, status: Some(sol.status), iterations: sol.iterations, fallback: false }
            }
        }
    }

    /// Returns whether the solver was rebuilt.
    fn clarabel_solve(&mut self) -> bool {
        let ws = &self.ws;
        let nv = ws.q.len();
        let rows = ws.b.len();
        if let Some(cache) = self.cache.as_mut() {
            if cache.signature == ws.signature && cache.solver.is_data_update_allowed() {
                let ok = cache.solver.update_P(&ws.p_nzval).is_ok()
                    && cache.solver.update_q(&ws.q).is_ok()
                    && cache.solver.update_A(&ws.a_nzval).is_ok()
                    && cache.solver.update_b(&ws.b).is_ok();
                if ok {
                    cache.solver.solve();
                    return false;
                }
            }
        }
        let p = CscMatrix::new(nv, nv, ws.p_colptr.clone(), ws.p_rowval.clone(), ws.p_nzval.clone());
        let a = CscMatrix::new(rows, nv, ws.a_colptr.clone(), ws.a_rowval.clone(), ws.a_nzval.clone());
        let mut settings = DefaultSettings::<f64>::default();
        settings.verbose = false;
        settings.max_iter = self.cfg.solver.qp_max_iterations;
        let tol = self.cfg.solver.qp_tolerance;
        settings.tol_gap_abs = tol;
        settings.tol_gap_rel = tol;
        settings.tol_feas = tol;
        settings.equilibrate_enable = self.cfg.solver.qp_equilibrate_iterations > 0;
        settings.equilibrate_max_iter = self.cfg.solver.qp_equilibrate_iterations.max(1);
        settings.iterative_refinement_enable = self.cfg.solver.qp_iterative_refinement;
        match DefaultSolver::new(&p, &ws.q, &a, &ws.b, &ws.cones, settings) {
            Ok(mut solver) => {
                solver.solve();
                self.cache = Some(CachedSolver { signature: ws.signature.clone(), solver });
            }
            Err(_) => self.cache = None,
        }
        true
    }

    fn fill_margins(&self, view: &LocalView, own_step: f64, report: &mut SolveReport) {
        let n = self.n;
        let pts = self.points();
        let dynm = self.model.as_dyn();
        let mut mg = Margins::default();
        let mut worst_tight: f64 = 0.0;
        let mut worst_nominal: f64 = 0.0;
        let upd = |slot: &mut Option<f64>, v: f64| *slot = Some(slot.map_or(v, |x: f64| x.min(v)));
        for (inst, ins) in self.ws.instances.iter().enumerate() {
            for s in 1..=ins.active_points.min(pts - 1) {
                let z = &self.ws.zbar[s * n..(s + 1) * n];
                worst_tight = worst_tight.max(-self.tightened_margin(inst, s, z, own_step));
                worst_nominal = worst_nominal.max(-self.margin_with(inst, s, z, own_step, 0.0));
                let c = self.ws.centers[inst * pts + s];
                let d = crate::geometry::dist(dynm.position(z), c);
                match ins.kind {
                    Kind::InterAgent => upd(&mut mg.inter_agent, d - ins.bound),
                    Kind::Obstacle => upd(&mut mg.obstacle, d - ins.bound),
                    Kind::Connectivity => upd(&mut mg.connectivity, ins.bound - d),
                    Kind::Workspace => upd(&mut mg.workspace, ins.bound - d),
                    Kind::Pitch => upd(&mut mg.pitch, ins.bound - z[dynm.pitch_index().unwrap_or(0)].abs()),
                }
            }
        }
        let s_n = self.horizon * self.sub;
        let mut e = [0.0; crate::dynamics::MAX_STATE];
        dynm.error(&self.ws.zbar[s_n * n..(s_n + 1) * n], &view.goal, &mut e[..n]);
        mg.terminal = Some(self.design.eps_omega.sqrt() - quad(&self.p, &e[..n], n).sqrt());
        report.margins = mg;
        report.max_tightened_violation = worst_tight;
        report.max_nominal_violation = worst_nominal;
    }
}

/// Clarabel's status as the report names it (no allocation).
fn status_name(status: SolverStatus) -> &'static str {
    match status {
        SolverStatus::Unsolved => "Unsolved",
        SolverStatus::Solved => "Solved",
        SolverStatus::PrimalInfeasible => "PrimalInfeasible",
        SolverStatus::DualInfeasible => "DualInfeasible",
        SolverStatus::AlmostSolved => "AlmostSolved",
        SolverStatus::AlmostPrimalInfeasible => "AlmostPrimalInfeasible",
        SolverStatus::AlmostDualInfeasible => "AlmostDualInfeasible",
        SolverStatus::MaxIterations => "MaxIterations",
        SolverStatus::MaxTime => "MaxTime",
        SolverStatus::NumericalError => "NumericalError",
        SolverStatus::InsufficientProgress => "InsufficientProgress",
        SolverStatus::CallbackTerminated => "CallbackTerminated",
    }
}

/// Extra clearance so that the straight chord between two consecutive points, each
/// at distance ≥ R + δ from a centre and at most L apart, stays at distance ≥ R:
/// (R + δ)² − (L/2)² ≥ R².
pub fn intersample_margin(required: f64, chord: f64) -> f64 {
    let r = required.max(0.0);
    (r * r + 0.25 * chord * chord).sqrt() - r
}

fn quad(w: &[f64], x: &[f64], n: usize) -> f64 {
    let mut acc = 0.0;
    for i in 0..n {
        let mut row = 0.0;
        for j in 0..n {
            row += w[i * n + j] * x[j];
        }
        acc += x[i] * row;
    }
    acc
}

/// Roll the RK4 model out over the horizon (M sub-steps per interval), optionally with
/// the sensitivities S_s = ∂z_s/∂u (n × N·m per point, row-major) and the local ones
/// Φ_s = ∂z_s/∂z_k, Γ_s = ∂z_s/∂u_k from the stage point k starting s's interval.
#[allow(clippy::too_many_arguments)]
fn rollout(
    model: &dyn Dynamics,
    z0: &[f64],
    u: &[f64],
    horizon: usize,
    sub: usize,
    dt: f64,
    zs: &mut [f64],
    sens: Option<(&mut [f64], &mut [f64], &mut [f64])>,
) {
    let n = model.n_state();
    let m = model.n_input();
    let nu = horizon * m;
    zs[..n].copy_from_slice(&z0[..n]);
    match sens {
        None => {
            for k in 0..horizon {
                for j in 0..sub {
                    let s = k * sub + j;
                    let (head, tail) = zs.split_at_mut((s + 1) * n);
                    rk4_step(model, &head[s * n..], &u[k * m..(k + 1) * m], None, dt, &mut tail[..n]);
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
        rollout(&model, &z0, &u, h, sub, 0.05, &mut zs, Some((&mut sens, &mut phi, &mut gam)));
        let mut zp = vec![0.0; pts * n];
        let mut zm = vec![0.0; pts * n];
        for j in 0..nu {
            let (mut up, mut um) = (u.clone(), u.clone());
            up[j] += 1e-6;
            um[j] -= 1e-6;
            rollout(&model, &z0, &up, h, sub, 0.05, &mut zp, None);
            rollout(&model, &z0, &um, h, sub, 0.05, &mut zm, None);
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

    #[test]
    fn intersample_margin_keeps_the_chord_outside() {
        let d = intersample_margin(1.51, 0.4);
        assert!(((1.51 + d) * (1.51 + d) - 0.04 - 1.51 * 1.51).abs() < 1e-12);
        assert_eq!(intersample_margin(1.0, 0.0), 0.0);
    }
}
