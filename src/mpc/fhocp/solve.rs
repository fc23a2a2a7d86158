//! Solving one assembled QP: the stage-structured interior point
//! ([`crate::mpc::qp`], `solver.qp_solver = "riccati"` with the lifted QP) with
//! Clarabel as its fallback, or Clarabel alone. One Clarabel solver per agent is kept
//! and updated in place (`update_P/q/A/b`) while the QP's pattern signature is
//! unchanged; a new pattern rebuilds it. The solution is left in `Workspace::qp_x`.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus};

use super::workspace::NO_COL;
use super::DnmpcController;
use crate::mpc::config::QpSolver;
use crate::mpc::qp;

/// What one QP solve returned (the solution is in `Workspace::qp_x`).
pub(super) struct QpRun {
    /// Clarabel was (re)built for this QP.
    pub(super) rebuilt: bool,
    /// None: Clarabel's setup failed.
    pub(super) status: Option<SolverStatus>,
    pub(super) iterations: u32,
    /// The structured solver did not solve it; Clarabel did.
    pub(super) fallback: bool,
}

/// The agent's Clarabel solver and the pattern signature its data was built for.
pub(super) struct CachedSolver {
    pub(super) signature: Vec<usize>,
    pub(super) solver: DefaultSolver<f64>,
}

impl DnmpcController {
    /// Solve the assembled QP with the configured solver (the structured one falls back
    /// to Clarabel); the solution is left in `ws.qp_x`.
    pub(super) fn run_qp(&mut self) -> QpRun {
        if self.cfg.solver.qp_solver == QpSolver::Riccati && self.cfg.solver.qp_lifted_states {
            let capacity = self.ipm.capacity();
            let loaded = self.load_stage_qp();
            // Buffers that grew (a QP larger than any before) count as a solver rebuild:
            // the one allocating path, as with Clarabel.
            let grew = self.ipm.capacity() != capacity;
            if loaded {
                let settings = qp::StageIpmSettings {
                    max_iterations: self.cfg.solver.qp_max_iterations.min(qp::STALL_ITERATIONS),
                    tolerance: self.cfg.solver.qp_tolerance,
                };
                let status = self.ipm.solve(&settings);
                let solved = match status {
                    qp::StageIpmStatus::Solved => Some(SolverStatus::Solved),
                    qp::StageIpmStatus::AlmostSolved => Some(SolverStatus::AlmostSolved),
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
        ) == Ok(())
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
        let tol = self.cfg.solver.qp_tolerance;
        let settings = DefaultSettings::<f64> {
            verbose: false,
            max_iter: self.cfg.solver.qp_max_iterations,
            tol_gap_abs: tol,
            tol_gap_rel: tol,
            tol_feas: tol,
            equilibrate_enable: self.cfg.solver.qp_equilibrate_iterations > 0,
            equilibrate_max_iter: self.cfg.solver.qp_equilibrate_iterations.max(1),
            iterative_refinement_enable: self.cfg.solver.qp_iterative_refinement,
            ..DefaultSettings::default()
        };
        match DefaultSolver::new(&p, &ws.q, &a, &ws.b, &ws.cones, settings) {
            Ok(mut solver) => {
                solver.solve();
                self.cache = Some(CachedSolver { signature: ws.signature.clone(), solver });
            }
            Err(_) => self.cache = None,
        }
        true
    }
}
