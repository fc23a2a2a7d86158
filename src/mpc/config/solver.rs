//! The `solver` section: the sequential convex programming (SCP) of each FHOCP solve and
//! the solver of its QP/SOCP subproblems.
//!
//! ```json
//! "solver": {"max_iterations": 3, "time_budget": null, "trust_region": 4.0, "tube_penalty": 0.02,
//!            "qp_iterative_refinement": false, "predicted_tolerance": 1e-4}
//! ```
//! The defaults are the settings every shipped controller shares (the stage-structured
//! solver on the lifted QP with screening); a shipped file states only its own choices.

use serde_json::{json, Map, Value};

use crate::config::limits::{Limit, MAX_LENGTH};
use crate::config::reader::Reader;

/// `solver.time_budget` [s]: a day per solve is no budget in practice.
pub const TIME_BUDGET: Limit = Limit { lo: 0.0, lo_open: true, hi: 86_400.0, unit: "s" };
/// Trust regions and the step tolerance [input units] (the input bound's range).
pub const INPUT_STEP: Limit = Limit { lo: 0.0, lo_open: true, hi: 1e6, unit: "" };
/// Penalty weights: beyond 1e9 the QP's linear term dwarfs its Hessian and the
/// interior point loses its dual residual.
pub const PENALTY: Limit = Limit { lo: 0.0, lo_open: true, hi: 1e9, unit: "" };
/// Relative tolerances (dimensionless).
pub const RELATIVE_TOLERANCE: Limit = Limit { lo: 0.0, lo_open: true, hi: 1.0, unit: "" };
/// `solver.qp_screening` [m, rad for pitch].
pub const SCREENING: Limit = Limit { lo: 0.0, lo_open: false, hi: MAX_LENGTH, unit: "m" };

/// `solver.feasibility_tolerance` [m, rad for pitch].
pub const FEASIBILITY: Limit = Limit { lo: 0.0, lo_open: true, hi: MAX_LENGTH, unit: "m" };

/// Upper bound of `solver.max_iterations`: each SCP iteration is a QP solve; the shipped
/// controllers use 3–6 and the benchmark's converged reference solve 200.
pub const MAX_SCP_ITERATIONS: u64 = 1000;

/// Upper bound of `solver.qp_max_iterations`: interior points converge in tens of
/// iterations (Clarabel's own limit is 200); one that has not in 10 000 will not.
pub const MAX_QP_ITERATIONS: u64 = 10_000;

/// Upper bound of `solver.qp_equilibrate_iterations`: Ruiz equilibration settles in a
/// few passes (Clarabel's default is 10).
pub const MAX_EQUILIBRATE_ITERATIONS: u64 = 100;

/// Which solver takes each SCP subproblem (QP/SOCP).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum QpSolver {
    /// Clarabel (general sparse interior point, with infeasibility detection).
    Clarabel,
    /// The stage-structured interior point of [`crate::mpc::qp`] (Riccati
    /// recursion on the lifted QP; needs `qp_lifted_states`). A QP it does not solve
    /// goes to Clarabel, and the report counts it (`qp_solver_fallbacks`).
    Riccati,
}

/// Sequential-convex-programming settings (`solver`).
#[derive(Clone, Debug, PartialEq)]
pub struct SolverSettings {
    /// `max_iterations`: SCP iterations per solve (each one QP/SOCP); in
    /// 1..=[`MAX_SCP_ITERATIONS`], default 8.
    pub max_iterations: usize,
    /// `time_budget`: wall-clock budget per solve [s], in (0, 86400]; the SCP stops after the
    /// iteration in progress (status `time_budget`). `None` (JSON `null`, the default):
    /// no budget, so a run's result never depends on the machine's speed or load. A
    /// budget suits real-time use; when it triggers, results are no longer reproducible
    /// across machines.
    pub time_budget: Option<f64>,
    /// `trust_region`: initial trust-region half-width on each input component (∞-norm)
    /// [input units], in (0, 1e6], default 4.
    pub trust_region: f64,
    /// `min_trust_region`: the SCP stops when the trust region shrinks below this
    /// [input units], in (0, 1e6], default 1e-3.
    pub min_trust_region: f64,
    /// `tolerance`: stop when the accepted step's ∞-norm is below this [input units],
    /// in (0, 1e6], default 1e-4.
    pub tolerance: f64,
    /// `slack_penalty`: exact (L1) penalty weight on state-constraint slacks [cost per
    /// metre (radian for pitch)], in (0, 1e9], default 1000.
    pub slack_penalty: f64,
    /// `tube_penalty`: penalty weight on the part of a violation inside the tube
    /// (between the tightened and the untightened constraint) [cost per metre], in
    /// (0, 1e9] and <= slack_penalty, default 10. With the paper's constants the tightened
    /// sets are empty late in the horizon, so this part is often unavoidable; a lower
    /// weight keeps it from dominating the cost while Z_i itself keeps the full exact
    /// penalty.
    pub tube_penalty: f64,
    /// `hard_tube_intervals`: sampling intervals, from the first, whose tube part keeps
    /// the full `slack_penalty`; in 0..=N (0..=100 at load, 0..=N when the controller is
    /// bound to a scenario), default 1. Only the first interval's input is applied before the next
    /// solve, and its tube (ρ(h), 0.016 m with the paper's constants) is what keeps the
    /// real state inside Z_i against w until then; later intervals are re-planned and
    /// their (often empty) tightened sets get `tube_penalty`.
    pub hard_tube_intervals: usize,
    /// `terminal_penalty`: exact penalty weight on the soft terminal-set slack, in
    /// (0, 1e9], default 100.
    pub terminal_penalty: f64,
    /// `qp_max_iterations`: interior-point iteration limit of each QP solve (Clarabel;
    /// the structured solver uses at most `qp::STALL_ITERATIONS` = 50 of them
    /// before handing over); in 1..=[`MAX_QP_ITERATIONS`], default 100.
    pub qp_max_iterations: u32,
    /// `qp_iterative_refinement`: Clarabel's iterative refinement of the KKT solves
    /// (default true). Off saves ~25 % of the QP time on the small unicycle QPs with
    /// unchanged closed-loop outcomes; the larger, denser 6-DOF QPs stall without it
    /// (InsufficientProgress).
    pub qp_iterative_refinement: bool,
    /// `qp_tolerance`: gap and feasibility tolerances of the QP solve (Clarabel's
    /// tol_gap_abs, tol_gap_rel, tol_feas; the structured solver's relative residual and
    /// gap tolerance), in (0, 1], default 1e-7. The QP is one linearisation of an SCP: its
    /// optimum is only as good as the model, and the merit test decides acceptance.
    pub qp_tolerance: f64,
    /// `qp_equilibrate_iterations`: Clarabel's Ruiz equilibration passes (0: off); in
    /// 0..=[`MAX_EQUILIBRATE_ITERATIONS`], default 10.
    pub qp_equilibrate_iterations: u32,
    /// `predicted_tolerance`: the SCP stops after an accepted step whose predicted merit
    /// decrease is below this fraction of 1 + |merit|, in (0, 1] (default 1e-9: only when
    /// nothing is left; the shipped controllers stop earlier, at 1e-4 and 1e-3).
    pub predicted_tolerance: f64,
    /// `qp_lifted_states`: stage states as QP variables tied by the linearised dynamics
    /// (equality rows), so each state row reads only its interval's z_k and u_k: the same
    /// QP as the condensed single-shooting one (its optimum is identical up to
    /// round-off) with a block-sparse KKT system instead of rows dense in all earlier
    /// inputs (default true; false: the condensed QP, for `qp_solver = "clarabel"`).
    pub qp_lifted_states: bool,
    /// `qp_solver`: the subproblem solver, `"riccati"` (the default) or `"clarabel"`.
    pub qp_solver: QpSolver,
    /// `qp_screening`: constraint screening of the QP, a margin in [0, 1e5] in the
    /// constraint's units (metres; radians for pitch), default 0.1. A state-constraint row whose
    /// margin at the SCP's linearisation point exceeds it is left out of the QP; the
    /// QP's solution is then checked against every row left out (its linearised form,
    /// with the solution's slacks), and the ones it violates are added and the QP solved
    /// again. The QP without a row is a relaxation of the full one, so a solution that
    /// meets every row left out is the full QP's optimum: the step is unchanged, only its
    /// cost. The plan-consistency rows (`flow.consistency_bound` δ), whose margin never
    /// exceeds δ, are screened at min(τ, δ/2). `None` (JSON `null`): every row is in the QP.
    pub qp_screening: Option<f64>,
    /// `feasibility_tolerance`: the largest violation of the untightened Z_i by the
    /// nonlinear rollout over the applied interval that still counts as safe [m; rad for
    /// pitch], in (0, 1e5], default 1e-6. An iterate beyond it is not applied (the fallback
    /// chain of `SolveReport::fallback`) and its solve is not `converged`.
    pub feasibility_tolerance: f64,
    /// `safety_iterations`: SCP iterations allowed beyond `max_iterations` while the
    /// iterate's applied interval violates Z_i, in 0..=[`MAX_SCP_ITERATIONS`], default 10.
    /// They run only in that case, so a solve whose iterate is safe is unchanged by them.
    pub safety_iterations: usize,
    /// `safety_intervals`: sampling intervals k over which the safe-application rule
    /// first judges the iterate and ũ (an iterate that leaves Z_i within k intervals gives
    /// way to a ũ that does not; `fhocp/safety.rs`), in 1..=100, more than N meaning the
    /// whole horizon; default 2 (1: the applied interval only). The safety iterations
    /// run while the iterate violates Z_i within those k intervals.
    pub safety_intervals: usize,
    /// `trust_region_retries`: rejected steps per solve that do not use up one of the
    /// `max_iterations` (or `safety_iterations`), in 0..=[`MAX_SCP_ITERATIONS`], default
    /// 0. A rejected step halves the trust region and the SCP solves again from the same
    /// iterate; without retries a solve that starts with steps too long for the nonlinear
    /// merit can spend every iteration shrinking the region and end where it began (a
    /// unicycle at rest: the first QP steps from standing are rejected, the solve keeps
    /// u = 0, and so does the next one). Every QP still counts in
    /// `SolveReport::scp_iterations`.
    pub trust_region_retries: usize,
    /// `escape_inputs`: when neither the iterate, ũ nor the brake meets Z_i over the
    /// applied interval, try the model's escape inputs (constant over that interval, the
    /// brake after it; [`crate::dynamics::Dynamics::escape_input`]) before the least
    /// violating input is applied (default true; the unicycle has them, the rigid body
    /// none).
    pub escape_inputs: bool,
    /// `prefer_horizon_safe`: before the judgment over `safety_intervals` k < N, an
    /// iterate that leaves Z_i anywhere in the horizon gives way to a ũ that stays
    /// inside it over the whole horizon (default false). ũ of a horizon-safe plan is the
    /// candidate that recursive feasibility rests on, so this keeps that chain wherever
    /// it exists, while an iterate that is safe over k intervals only is still applied
    /// when ũ is not horizon-safe either. No effect when k ≥ N. On in `paper_guided`.
    pub prefer_horizon_safe: bool,
}

impl Default for SolverSettings {
    fn default() -> Self {
        SolverSettings {
            max_iterations: 8,
            time_budget: None,
            trust_region: 4.0,
            min_trust_region: 1e-3,
            tolerance: 1e-4,
            slack_penalty: 1000.0,
            tube_penalty: 10.0,
            hard_tube_intervals: 1,
            terminal_penalty: 100.0,
            qp_max_iterations: 100,
            qp_iterative_refinement: true,
            qp_tolerance: 1e-7,
            qp_equilibrate_iterations: 10,
            predicted_tolerance: 1e-9,
            qp_lifted_states: true,
            qp_solver: QpSolver::Riccati,
            qp_screening: Some(0.1),
            feasibility_tolerance: 1e-6,
            safety_intervals: 2,
            safety_iterations: 10,
            trust_region_retries: 0,
            escape_inputs: true,
            prefer_horizon_safe: false,
        }
    }
}

const KEYS: &[&str] = &[
    "max_iterations",
    "time_budget",
    "trust_region",
    "min_trust_region",
    "tolerance",
    "slack_penalty",
    "tube_penalty",
    "hard_tube_intervals",
    "terminal_penalty",
    "qp_max_iterations",
    "qp_iterative_refinement",
    "qp_tolerance",
    "qp_equilibrate_iterations",
    "predicted_tolerance",
    "qp_lifted_states",
    "qp_solver",
    "qp_screening",
    "feasibility_tolerance",
    "safety_iterations",
    "safety_intervals",
    "trust_region_retries",
    "escape_inputs",
    "prefer_horizon_safe",
];

fn qp_solver_name(s: QpSolver) -> &'static str {
    match s {
        QpSolver::Clarabel => "clarabel",
        QpSolver::Riccati => "riccati",
    }
}

/// The `solver` section (`hard_tube_intervals` <= N is checked when the controller is
/// bound to a scenario).
pub(super) fn parse_solver(w: &mut Reader, top: &Map<String, Value>) -> SolverSettings {
    let mut solver = SolverSettings::default();
    let Some(s) = top.get("solver") else { return solver };
    let Some(m) = w.object(s, "solver", KEYS) else { return solver };
    let d = SolverSettings::default();
    solver.max_iterations =
        w.count_or(m, "solver", "max_iterations", d.max_iterations as u64, 1..=MAX_SCP_ITERATIONS) as usize;
    solver.time_budget = match m.get("time_budget") {
        None => d.time_budget,
        Some(Value::Null) => None,
        Some(_) => Some(w.limited_or(m, "solver", "time_budget", 1.0, &TIME_BUDGET)),
    };
    solver.trust_region = w.limited_or(m, "solver", "trust_region", d.trust_region, &INPUT_STEP);
    solver.min_trust_region = w.limited_or(m, "solver", "min_trust_region", d.min_trust_region, &INPUT_STEP);
    solver.tolerance = w.limited_or(m, "solver", "tolerance", d.tolerance, &INPUT_STEP);
    solver.slack_penalty = w.limited_or(m, "solver", "slack_penalty", d.slack_penalty, &PENALTY);
    solver.terminal_penalty = w.limited_or(m, "solver", "terminal_penalty", d.terminal_penalty, &PENALTY);
    solver.tube_penalty = w.limited_or(m, "solver", "tube_penalty", d.tube_penalty, &PENALTY);
    solver.hard_tube_intervals = w.count_or(
        m,
        "solver",
        "hard_tube_intervals",
        d.hard_tube_intervals as u64,
        0..=super::MAX_HORIZON_STEPS as u64,
    ) as usize;
    solver.qp_iterative_refinement = w.bool_or(m, "solver", "qp_iterative_refinement", d.qp_iterative_refinement);
    solver.qp_max_iterations =
        w.count_or(m, "solver", "qp_max_iterations", d.qp_max_iterations as u64, 1..=MAX_QP_ITERATIONS) as u32;
    solver.qp_tolerance = w.limited_or(m, "solver", "qp_tolerance", d.qp_tolerance, &RELATIVE_TOLERANCE);
    solver.qp_equilibrate_iterations = w.count_or(
        m,
        "solver",
        "qp_equilibrate_iterations",
        d.qp_equilibrate_iterations as u64,
        0..=MAX_EQUILIBRATE_ITERATIONS,
    ) as u32;
    solver.predicted_tolerance =
        w.limited_or(m, "solver", "predicted_tolerance", d.predicted_tolerance, &RELATIVE_TOLERANCE);
    solver.qp_lifted_states = w.bool_or(m, "solver", "qp_lifted_states", d.qp_lifted_states);
    solver.qp_solver = match w.string_or(m, "solver", "qp_solver", qp_solver_name(d.qp_solver)).as_str() {
        "clarabel" => QpSolver::Clarabel,
        "riccati" => QpSolver::Riccati,
        other => {
            w.err("solver.qp_solver", format!("unknown value `{other}`; expected clarabel or riccati"));
            d.qp_solver
        }
    };
    solver.qp_screening = match m.get("qp_screening") {
        None => d.qp_screening,
        Some(Value::Null) => None,
        Some(v) => match w.number(v, "solver.qp_screening") {
            Some(x) if SCREENING.contains(x) => Some(x),
            Some(x) => {
                w.err("solver.qp_screening", format!("must be a number in {SCREENING} or null, got {x}"));
                None
            }
            None => None,
        },
    };
    solver.feasibility_tolerance =
        w.limited_or(m, "solver", "feasibility_tolerance", d.feasibility_tolerance, &FEASIBILITY);
    solver.safety_iterations =
        w.count_or(m, "solver", "safety_iterations", d.safety_iterations as u64, 0..=MAX_SCP_ITERATIONS) as usize;
    solver.safety_intervals =
        w.count_or(m, "solver", "safety_intervals", d.safety_intervals as u64, 1..=super::MAX_HORIZON_STEPS as u64)
            as usize;
    solver.trust_region_retries =
        w.count_or(m, "solver", "trust_region_retries", d.trust_region_retries as u64, 0..=MAX_SCP_ITERATIONS) as usize;
    solver.escape_inputs = w.bool_or(m, "solver", "escape_inputs", d.escape_inputs);
    solver.prefer_horizon_safe = w.bool_or(m, "solver", "prefer_horizon_safe", d.prefer_horizon_safe);
    if solver.tube_penalty > solver.slack_penalty {
        w.err(
            "solver.tube_penalty",
            format!(
                "must be <= solver.slack_penalty ({}): a violation inside the tube costs at most one outside it, got {}",
                solver.slack_penalty, solver.tube_penalty
            ),
        );
    }
    if solver.qp_solver == QpSolver::Riccati && !solver.qp_lifted_states {
        if m.contains_key("qp_solver") {
            w.err("solver.qp_solver", "`riccati` needs solver.qp_lifted_states = true (it solves the lifted QP)");
        } else {
            w.err(
                "solver.qp_lifted_states",
                "false (the condensed QP) needs solver.qp_solver = \"clarabel\": the default `riccati` solves the lifted QP only",
            );
        }
    }
    solver
}

/// The `solver` section as JSON.
pub(super) fn solver_to_json(s: &SolverSettings) -> Value {
    json!({"max_iterations": s.max_iterations, "time_budget": s.time_budget, "trust_region": s.trust_region,
        "min_trust_region": s.min_trust_region, "tolerance": s.tolerance, "slack_penalty": s.slack_penalty, "tube_penalty": s.tube_penalty,
        "hard_tube_intervals": s.hard_tube_intervals, "terminal_penalty": s.terminal_penalty, "qp_max_iterations": s.qp_max_iterations,
        "qp_iterative_refinement": s.qp_iterative_refinement, "qp_tolerance": s.qp_tolerance,
        "qp_equilibrate_iterations": s.qp_equilibrate_iterations, "predicted_tolerance": s.predicted_tolerance,
        "qp_lifted_states": s.qp_lifted_states, "qp_solver": s.qp_solver, "qp_screening": s.qp_screening,
        "feasibility_tolerance": s.feasibility_tolerance, "safety_iterations": s.safety_iterations,
        "safety_intervals": s.safety_intervals, "trust_region_retries": s.trust_region_retries,
        "escape_inputs": s.escape_inputs, "prefer_horizon_safe": s.prefer_horizon_safe})
}
