//! What one FHOCP solve hands back: the input to apply, the plan to publish and the
//! report of how the SCP went (status, residuals, fallback and why, margins of the
//! applied plan, QP sizes and solver counters).

use clarabel::solver::SolverStatus;
use serde::Serialize;

use crate::mpc::plans::Plan;

/// Why the SCP stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SolveStatus {
    /// Both tolerances met: the step or the predicted merit decrease is below its
    /// tolerance (stationary for the penalised FHOCP) and the nonlinear rollout meets the
    /// untightened Z_i over the applied interval (`solver.feasibility_tolerance`).
    Converged,
    /// Stationary (no step decreases the merit) but the applied interval still violates
    /// Z_i: a local infeasibility of the SCP; the fallback chain decides what is applied.
    Infeasible,
    IterationLimit,
    TimeBudget,
    /// The trust region shrank below its minimum (no acceptable step).
    TrustRegionCollapsed,
    /// A QP failed; the best accepted iterate (or the fallback) is applied.
    QpFailed,
}

/// What was applied instead of the SCP's iterate (the fallback chain: ũ, then the
/// model's brake, then its escape inputs, then the least violating of them all; see
/// [`FallbackReason`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Fallback {
    None,
    /// ũ: the previous applied plan shifted one step, κ tail (or the hold input without κ).
    ShiftedCandidate,
    /// No previous optimum: the hold input (u_eq: zero for the unicycle) over the horizon.
    HoldInput,
    /// The model's brake ([`crate::dynamics::Dynamics::safe_stop_input`], applied afresh
    /// at each interval of its rollout; rigid body: the hold input minus the force and
    /// torque that stop it within an interval, shortened to the bound; unicycle: zero
    /// speed) over the whole horizon: applied when neither the iterate nor ũ meets Z_i over the
    /// applied interval and the brake does, or when the plan to apply is not finite (then
    /// the next solve starts from the hold input).
    SafeStop,
    /// One of the model's escape inputs ([`crate::dynamics::Dynamics::escape_input`]) over
    /// the applied interval, then the brake: applied when neither the iterate, ũ nor the
    /// brake meets Z_i over the applied interval and an escape input does, or violates it
    /// least (`solver.escape_inputs`).
    Escape,
}

/// Why the SCP's iterate was not applied.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FallbackReason {
    None,
    /// No QP step was accepted (a QP failed first).
    QpFailed,
    /// The iterate violates the untightened Z_i (nonlinear rollout, beyond
    /// `solver.feasibility_tolerance`) over the intervals the safe-application rule
    /// judges: the applied one, the first `solver.safety_intervals`, or with
    /// `solver.prefer_horizon_safe` the whole horizon.
    UnsafeIterate,
    /// The plan to apply was not finite.
    NotFinite,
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
    /// QPs solved by the SCP, retried rejected steps (`solver.trust_region_retries`)
    /// included.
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
    /// Largest violation of the untightened Z_i by the nominal prediction over the
    /// applied (first) sampling interval alone [m; rad for pitch], 0 when it meets them:
    /// the feasibility residual of the applied input. Above
    /// `solver.feasibility_tolerance` only when `applied_safe` is false.
    pub applied_interval_violation: f64,
    /// Stationarity residual of the last QP: its predicted merit decrease over
    /// 1 + |merit| (compared with `solver.predicted_tolerance`); 0 before any QP.
    pub stationarity: f64,
    /// ∞-norm of the last QP's step [input units] (compared with `solver.tolerance`).
    pub step_norm: f64,
    /// SCP iterations beyond `solver.max_iterations` spent because the iterate's applied
    /// interval violated Z_i (`solver.safety_iterations`; each retried rejected step
    /// among them counts too).
    pub safety_iterations: usize,
    /// Violation of Z_i by ũ (the shifted candidate, nonlinear rollout) over the applied
    /// interval and over the whole horizon [m; rad for pitch].
    pub candidate_violation: f64,
    pub candidate_horizon_violation: f64,
    /// ‖ŵ‖, the disturbance estimate this solve predicted with (`disturbance_estimate`;
    /// 0 when off or before the first estimate).
    pub disturbance_estimate: f64,
    pub terminal_slack: f64,
    /// A hard terminal cone made the QP infeasible and was softened.
    pub terminal_softened: bool,
    pub fallback: Fallback,
    pub fallback_reason: FallbackReason,
    /// The applied interval meets Z_i (`applied_interval_violation` within
    /// `solver.feasibility_tolerance`); false: no input of the chain did, and the least
    /// violating one is applied.
    pub applied_safe: bool,
    pub margins: Margins,
    /// J_i of the applied plan and the penalised merit.
    pub cost: f64,
    pub merit: f64,
    /// V_i(e_i(t_k)) = eᵀPe at the measured state.
    pub lyapunov: f64,
    /// The SCP started from the model's goal-directed candidate
    /// ([`crate::dynamics::Dynamics::goal_directed_inputs`]) instead of ũ.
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
    /// What the `shield` did with this solve's input (absent with the shield off).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shield: Option<ShieldReport>,
}

/// The one-step safety filter's outcome for one agent's input (`shield`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ShieldReport {
    /// `nominal` (the input met every one-step row and was applied as it is), `qp` (the
    /// filter's QP, with `shield.soft_barriers` on), `projected`, `turned`, `relaxed`,
    /// `brake` or `stop` ([`crate::cbf::FilterStatus`]).
    pub status: &'static str,
    /// ‖u_applied − u_solve‖: 0 when the shield kept the input.
    pub correction: f64,
    /// Smallest slack of the one-step rows at the applied input [m], ≥ 0 when every row
    /// holds.
    pub one_step_margin: f64,
    /// Every one-step row holds at the applied input.
    pub safe: bool,
    /// Wall time of the shield for this input [s] (machine-dependent; never feeds back).
    pub wall_time_s: f64,
}

impl SolveReport {
    /// A report before any work: status IterationLimit, no fallback, zero counts.
    /// `qp_status` is passed in so a reused report keeps its string's allocation.
    pub(super) fn blank(agent: usize, qp_status: String) -> SolveReport {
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
            applied_interval_violation: 0.0,
            stationarity: 0.0,
            step_norm: 0.0,
            safety_iterations: 0,
            candidate_violation: 0.0,
            candidate_horizon_violation: 0.0,
            disturbance_estimate: 0.0,
            terminal_slack: 0.0,
            terminal_softened: false,
            fallback: Fallback::None,
            fallback_reason: FallbackReason::None,
            applied_safe: true,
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
            shield: None,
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

/// Clarabel's status as the report names it (no allocation).
pub(super) fn status_name(status: SolverStatus) -> &'static str {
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
