//! One agent's small QP, min ½ xᵀ diag(p) x + qᵀx subject to linear rows a·x ≤ b and
//! second-order cones ‖b_tail − A_tail x‖ ≤ b₀ − a₀·x, assembled densely (a handful of
//! variables) and solved by Clarabel.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

/// A dense row a·x (relation and right-hand side given by the caller).
pub(crate) type Row = (Vec<f64>, f64);

#[derive(Default)]
pub(crate) struct SmallQp {
    pub nv: usize,
    /// Diagonal of P (P is diagonal: ‖u − u_nom‖² plus weighted slacks).
    pub p_diag: Vec<f64>,
    pub q: Vec<f64>,
    /// a·x ≤ b.
    pub linear: Vec<Row>,
    /// Each cone: rows (a_k, b_k) with s_k = b_k − a_k·x and s₀ ≥ ‖s₁..‖.
    pub cones: Vec<Vec<Row>>,
}

/// What a solve returned.
pub(crate) struct QpOutcome {
    /// The primal solution when Clarabel reports Solved or AlmostSolved.
    pub x: Option<Vec<f64>>,
    pub status: &'static str,
    pub iterations: u32,
}

fn status_name(s: SolverStatus) -> &'static str {
    match s {
        SolverStatus::Solved => "solved",
        SolverStatus::AlmostSolved => "almost_solved",
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => "infeasible",
        SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => "unbounded",
        SolverStatus::MaxIterations => "max_iterations",
        SolverStatus::MaxTime => "max_time",
        _ => "numerical_error",
    }
}

impl SmallQp {
    pub fn new(nv: usize) -> SmallQp {
        SmallQp { nv, p_diag: vec![0.0; nv], q: vec![0.0; nv], linear: Vec::new(), cones: Vec::new() }
    }

    /// A new variable (a slack) with cost ½ p x² + q x; returns its index. Rows added
    /// before it read 0 there.
    pub fn add_variable(&mut self, p: f64, q: f64) -> usize {
        self.nv += 1;
        self.p_diag.push(p);
        self.q.push(q);
        self.nv - 1
    }

    pub fn solve(&self, tolerance: f64, max_iter: u32) -> QpOutcome {
        let nv = self.nv;
        let rows: Vec<&Row> = self.linear.iter().chain(self.cones.iter().flatten()).collect();
        let m = rows.len();
        // CSC of A, column by column; P diagonal (upper triangle)
        let mut colptr = Vec::with_capacity(nv + 1);
        let mut rowval = Vec::new();
        let mut nzval = Vec::new();
        colptr.push(0);
        for c in 0..nv {
            for (r, row) in rows.iter().enumerate() {
                let v = row.0.get(c).copied().unwrap_or(0.0);
                if v != 0.0 {
                    rowval.push(r);
                    nzval.push(v);
                }
            }
            colptr.push(rowval.len());
        }
        let a = CscMatrix::new(m, nv, colptr, rowval, nzval);
        let p = CscMatrix::new(nv, nv, (0..=nv).collect(), (0..nv).collect(), self.p_diag.clone());
        let b: Vec<f64> = rows.iter().map(|r| r.1).collect();
        let mut cones = Vec::new();
        if !self.linear.is_empty() {
            cones.push(SupportedConeT::NonnegativeConeT(self.linear.len()));
        }
        for c in &self.cones {
            cones.push(SupportedConeT::SecondOrderConeT(c.len()));
        }
        let settings = DefaultSettings::<f64> {
            verbose: false,
            max_iter,
            tol_gap_abs: tolerance,
            tol_gap_rel: tolerance,
            tol_feas: tolerance,
            presolve_enable: false,
            ..DefaultSettings::default()
        };
        match DefaultSolver::new(&p, &self.q, &a, &b, &cones, settings) {
            Ok(mut solver) => {
                solver.solve();
                let sol = &solver.solution;
                let ok = matches!(sol.status, SolverStatus::Solved | SolverStatus::AlmostSolved);
                let x = ok.then(|| sol.x.clone()).filter(|x| x.iter().all(|v| v.is_finite()));
                QpOutcome { x, status: status_name(sol.status), iterations: sol.iterations }
            }
            Err(_) => QpOutcome { x: None, status: "setup_failed", iterations: 0 },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// min ½‖x − (2, 0)‖² s.t. x₀ ≤ 1 and ‖x‖ ≤ 3: the solution is (1, 0).
    #[test]
    fn solves_a_projection_with_a_row_and_a_cone() {
        let mut qp = SmallQp::new(2);
        qp.p_diag = vec![1.0, 1.0];
        qp.q = vec![-2.0, 0.0];
        qp.linear.push((vec![1.0, 0.0], 1.0));
        qp.cones.push(vec![(vec![0.0, 0.0], 3.0), (vec![-1.0, 0.0], 0.0), (vec![0.0, -1.0], 0.0)]);
        let out = qp.solve(1e-9, 100);
        let x = out.x.expect("solved");
        assert!((x[0] - 1.0).abs() < 1e-7 && x[1].abs() < 1e-7, "{x:?}");
        // x₀ ≤ −4 contradicts ‖x‖ ≤ 3
        qp.linear[0] = (vec![1.0, 0.0], -4.0);
        let out = qp.solve(1e-9, 100);
        assert!(out.x.is_none());
        assert_eq!(out.status, "infeasible");
    }
}
