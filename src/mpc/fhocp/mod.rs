//! One agent's FHOCP (eqs. mpc_position_based_cost_2 – mpc_terminal_set), solved by
//! sequential convex programming; each SOCP goes to the stage-structured interior point
//! of [`super::qp`] (`solver.qp_solver = "riccati"`, the shipped controllers) or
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
//!
//! State constraints carry two slacks per (constraint, sampling interval) under L1
//! penalties, so the SOCP is always feasible: w, the violation of the untightened Z_i
//! (`slack_penalty`, at every inter-sample point), and t, the rest of the tightened
//! violation (≤ ρ_s; the full penalty on the first `hard_tube_intervals`, whose input
//! is applied, `tube_penalty` later, where the paper's tightened sets are empty —
//! ρ(T_p) = 2.0 m with its constants). Charging the tube part of late-stage
//! violations the full penalty would make the obstacle gap and the neighbour annulus
//! look closed and deadlock the paper scenario. The penalised merit decides acceptance,
//! and a step may not increase the violation of the applied interval's constraints
//! by the nonlinear rollout (a safety filter against linearisation error).
//! The warm start is the paper's admissible candidate ũ (feasibility appendix, eq.
//! optimal_input_t_plus_one_with_disturbances): the previous optimum shifted by one
//! step with κ as its tail. After the SCP, the safe-application rule (`safety`) holds the
//! applied interval to the untightened Z_i on the nonlinear rollout: an iterate that
//! violates it gets up to `solver.safety_iterations` more iterations and is otherwise
//! replaced by ũ, the model's brake, an escape input, or the least violating of them (reported).
//!
//! Speed and memory:
//! - `solver.qp_lifted_states` (on in the paper controllers) writes the same SOCP with
//!   the stage states z_1..z_N as extra variables tied by the linearised dynamics
//!   z_{k+1} = z̄_{k+1} + Φ(z_k − z̄_k) + Γ(u_k − ū_k) (a zero cone), so that a row at an
//!   inter-sample point of interval k reads only z_k and u_k through the local
//!   sensitivities Φ_s, Γ_s instead of every earlier input through S_s: fewer nonzeros
//!   and a block-sparse KKT system (condensed, a 6-DOF row is dense in 60 inputs). The
//!   optimum is the condensed one's up to round-off; the merit, the model cost and the
//!   acceptance test are unchanged.
//! - `solver.predicted_tolerance` stops the SCP after an accepted step whose predicted
//!   merit decrease is below that fraction of 1 + |merit| (1e-4 in the paper
//!   controllers: the first QP from a good warm start usually suffices). Both stay off
//!   in `rigid_body_dnmpc.json`: on `rigid3d_swap4` either one (≈ 2.6× faster together
//!   on two 6-DOF bodies) sends a neighbour pair around the other side of the central
//!   obstacle, 156–170 hard connectivity substeps where the default has none.
//! - `solver.qp_solver = "riccati"` hands the lifted SOCP to [`super::qp`] (one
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
//!
//! Where the parts live: `report` (what a solve returns), `workspace` (the buffers),
//! `warm_start` (ũ and the goal-directed start), `rollout` (the nominal prediction and
//! its sensitivities), `instances` (the state constraints of a solve and their rows),
//! `screening` (rows left out of the QP and restored), `merit` (J_i, the penalised
//! merit, the margins), `qp_build` (the SOCP, its rows written by the families of
//! `mpc::constraints`), `solve` (the QP solvers) and `safety` (the safe-application rule
//! and its fallback chain). This file holds the
//! controller, its construction and the SCP loop.

mod estimate;
mod instances;
mod merit;
mod qp_build;
mod report;
mod rollout;
mod safety;
mod screening;
mod solve;
mod warm_start;
mod workspace;

use std::time::Instant;

use clarabel::solver::SolverStatus;

pub use self::report::{Fallback, FallbackReason, Margins, ShieldReport, SolveOutput, SolveReport, SolveStatus};
pub use self::workspace::{workspace_bytes, Capacity};
pub use crate::mpc::constraints::intersample_margin;

use self::merit::quad;
use self::report::status_name;
use self::solve::CachedSolver;
use self::workspace::{Workspace, NO_COL};
use super::certificate::AgentDesign;
use super::config::{ControllerConfig, TerminalConstraint};
use super::plans::{Plan, PlanInbox};
use super::qp;
use super::tube::TighteningProfile;
use super::MpcError;
use crate::dynamics::DynamicsModel;
use crate::mpc::constraints::Kind;
use crate::world::LocalView;

/// Cap on the tightening ρ(s) [m] (see [`DnmpcController::new`]).
const RHO_CAP: f64 = 1e3;

/// Violation of the applied interval's constraints below which a step counts as safe [m].
const FIRST_INTERVAL_TOL: f64 = 1e-6;

/// Re-solves of one SCP iteration's QP after screened rows were found violated, before
/// every row goes back into the QP.
const MAX_SCREENING_RESOLVES: usize = 2;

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
    /// The disturbance estimate ŵ (`disturbance_estimate`; `estimate.rs`).
    est: estimate::Estimate,
    ws: Workspace,
    cache: Option<CachedSolver>,
    ipm: qp::StageIpm,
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
        )
        .with_model(model.as_dyn(), design.input_bound);
        // ρ is capped at a scale of the problem (1e3 m): beyond it every tightened set is
        // empty anyway, and the cap keeps the QP data well scaled (no huge finite b).
        let rho = (0..=horizon * sub).map(|s| profile.radius(s as f64 * dt_sub).min(RHO_CAP)).collect();
        let points = horizon * sub + 1;
        let nu = horizon * m;
        let ws = Workspace {
            ubar: vec![0.0; nu],
            ucand: vec![0.0; nu],
            ushift: vec![0.0; nu],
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
            est: Default::default(),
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

    /// Forget the previous optimum (episode reset).
    pub fn reset(&mut self) {
        self.previous = None;
        self.est = Default::default();
        // the screening margins adapt to the last QP's moves: episode state too
        self.ws.moved.iter_mut().for_each(|x| *x = 0.0);
    }

    /// (penalty on the tube part of a violation, penalty on the part beyond the tube).
    fn penalties(&self) -> (f64, f64) {
        let nominal = self.cfg.solver.slack_penalty;
        (self.cfg.solver.tube_penalty.min(nominal), nominal)
    }

    /// The penalty per metre on the untightened violation (slack w) of instance `inst`:
    /// `solver.slack_penalty`, and `flow.consistency_penalty` on the plan-consistency
    /// bound.
    fn nominal_penalty(&self, inst: usize) -> f64 {
        if self.ws.instances[inst].kind == Kind::Consistency {
            self.cfg.consistency_penalty
        } else {
            self.cfg.solver.slack_penalty
        }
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
        self.update_estimate(view);
        self.set_warm_start(view);
        self.ws.ushift.copy_from_slice(&self.ws.ubar);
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
        // A second starting point where the model offers one (the unicycle: linearised
        // at v ≈ 0 its position is insensitive to the heading, so an SCP started from a
        // standing candidate cannot see a turn-then-go manoeuvre). The better of the two
        // (by merit) starts the SCP; ũ remains the fallback.
        if self.goal_directed_candidate(view) {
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
        let max_iterations = self.cfg.solver.max_iterations;
        let feasibility_tol = self.cfg.solver.feasibility_tolerance;
        let max_retries = self.cfg.solver.trust_region_retries;
        // it_total counts every QP of the loop, `it` those that use up an iteration (a
        // rejected step within `trust_region_retries` does not).
        let (mut it_total, mut retries) = (0usize, 0usize);
        loop {
            let it = it_total - retries;
            if it >= max_iterations + self.cfg.solver.safety_iterations {
                break;
            }
            it_total += 1;
            // Beyond max_iterations the SCP goes on only while the iterate's applied
            // interval violates Z_i (safety iterations).
            if it >= max_iterations {
                let k = self.cfg.solver.safety_intervals.min(self.horizon);
                if self.nominal_violation(&self.ws.zbar, k) <= feasibility_tol {
                    break;
                }
                report.safety_iterations += 1;
            }
            crate::interrupt::checkpoint();
            if it_total > 1 && self.cfg.solver.time_budget.is_some_and(|b| t0.elapsed().as_secs_f64() > b) {
                report.status = SolveStatus::TimeBudget;
                break;
            }
            report.scp_iterations = it_total;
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
                crate::linalg::project_onto_ball(&mut self.ws.ucand[k * m..(k + 1) * m], ubound);
            }
            let n_slack = self.ws.instances.len() * self.horizon;
            let col = |c: usize| if c == NO_COL { 0.0 } else { sol_x[c].max(0.0) };
            let (tcol, wcol) = (&self.ws.tcol, &self.ws.wcol);
            // (the reported slacks are those of Z_i: the consistency bound's and the speed
            // limit's are left out; the speed limit's excess costs `slack_penalty`)
            let consistency = |i: usize| self.ws.instances[i / self.horizon].kind == Kind::Consistency;
            let safety = |i: usize| self.ws.instances[i / self.horizon].kind.is_safety();
            let slack_max =
                (0..n_slack).filter(|&i| safety(i)).map(|i| col(tcol[i]) + col(wcol[i])).fold(0.0f64, f64::max);
            let slack_sum: f64 = (0..n_slack).map(|i| self.tube_penalty_at(i % self.horizon) * col(tcol[i])).sum();
            let excess_sum: f64 = (0..n_slack).filter(|&i| !consistency(i)).map(|i| col(wcol[i])).sum();
            let consistency_sum: f64 = (0..n_slack)
                .filter(|&i| consistency(i))
                .map(|i| self.nominal_penalty(i / self.horizon) * col(wcol[i]))
                .sum();
            let excess_max = (0..n_slack).filter(|&i| safety(i)).map(|i| col(wcol[i])).fold(0.0f64, f64::max);
            let t_slack =
                if terminal == TerminalConstraint::Soft { sol_x[nu + self.ws.n_slack_cols].max(0.0) } else { 0.0 };
            let lam_nominal = self.penalties().1;
            let model_merit = self.model_cost(view)
                + slack_sum
                + lam_nominal * excess_sum
                + consistency_sum
                + self.cfg.solver.terminal_penalty * t_slack;
            let step = self.ws.ucand.iter().zip(&self.ws.ubar).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            self.rollout_candidate(&view.state);
            let (cost_new, merit_new, first_new) = self.merit(&self.ws.zcand, &self.ws.ucand, view, own_step);
            let predicted = merit - model_merit;
            let actual = merit - merit_new;
            let small = self.cfg.solver.predicted_tolerance * (1.0 + merit.abs());
            report.stationarity = predicted.max(0.0) / (1.0 + merit.abs());
            report.step_norm = step;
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
                if retries < max_retries {
                    retries += 1;
                }
            }
        }
        if failed {
            report.status = SolveStatus::QpFailed;
        }
        // Converged means both tolerances: stationary and safe over the applied interval.
        let applied_violation = self.nominal_violation(&self.ws.zbar, 1);
        if report.status == SolveStatus::Converged && applied_violation > feasibility_tol {
            report.status = SolveStatus::Infeasible;
        }
        self.apply_safely(view, failed && !accepted_any, fallback_kind, report);
        if report.fallback_reason != FallbackReason::None {
            (cost, merit, _) = self.merit(&self.ws.zbar, &self.ws.ubar, view, own_step);
        }
        // Final nominal plan of the applied inputs (zbar is the rollout of ubar).
        report.cost = cost;
        report.merit = merit;
        self.fill_margins(view, own_step, report);
        if !accepted_any || report.fallback != Fallback::None {
            // No accepted QP, or a fallback applied: report the slack the applied plan
            // needs (its violations of the tightened and the untightened constraints).
            report.max_slack = report.max_tightened_violation;
            report.max_nominal_slack = report.max_nominal_violation;
        }
        if !self.ws.ubar.iter().chain(&self.ws.zbar).all(|x| x.is_finite()) {
            self.safe_stop(view);
            let (c, mg, _) = self.merit(&self.ws.zbar, &self.ws.ubar, view, own_step);
            let report = &mut out.report;
            report.fallback = Fallback::SafeStop;
            report.fallback_reason = FallbackReason::NotFinite;
            (report.cost, report.merit) = (c, mg);
            self.fill_margins(view, own_step, report);
        }
        let report = &mut out.report;
        report.applied_safe = report.applied_interval_violation <= feasibility_tol;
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
        if self.cfg.consistency_bound().is_some() {
            self.ws.published.clone_from(&plan.positions);
        }
        // after a safe stop the next solve starts from the hold input, not from this plan
        self.previous = if report.fallback_reason == FallbackReason::NotFinite { None } else { Some(view.time) };
        self.record_for_estimate(view);
        report.disturbance_estimate = self.est.norm();
        report.wall_time_s = t0.elapsed().as_secs_f64();
        Ok(())
    }

    /// The last resort when the plan to apply is not finite: the model's brake over the
    /// whole horizon (as a feedback along its rollout, `brake_sequence`), and its rollout as the published plan (the
    /// measured position held where even that rollout is not finite).
    fn safe_stop(&mut self, view: &LocalView) {
        let n = self.n;
        let mut u = std::mem::take(&mut self.ws.ubar);
        self.brake_sequence(view, None, &mut u);
        self.ws.ubar = u;
        self.rollout_plan(&view.state);
        if !self.ws.zbar.iter().all(|x| x.is_finite()) {
            for s in 0..self.points() {
                self.ws.zbar[s * n..(s + 1) * n].copy_from_slice(&view.state);
            }
        }
    }
}
