//! The stage-structured QP solver (`swarmpc::mpc::qp::StageIpm`) tested as a solver, on
//! its own: seeded random staged QPs solved by it and by Clarabel (the general sparse
//! interior point it falls back to), its refusals, and its non-Solved statuses.
//!
//! The random QPs have 2 to 20 stages, the dynamics x_{k+1} = A_k x_k + B_k u_k + c_k as
//! the leading equality rows, box bounds on every state and input (some tight enough to
//! be active at the optimum, some not), general rows, second-order cones within a stage,
//! slack variables in blocks of one to three that soften a row or a cone (so the solver
//! eliminates them blockwise), stage costs of deficient rank (directions without
//! curvature, held by the bounds), duplicated and parallel rows, and the variables in a
//! random order. Each is built around a strictly feasible point, so it has an optimum.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use swarmpc::mpc::qp::{QpRefusal, StageIpm, StageIpmSettings, StageIpmStatus, REDUCED_TOLERANCE_FACTOR};
use swarmpc::rng::Rng;

/// Tolerance of the structured solves below (relative residuals and gap).
const TOL: f64 = 1e-9;
/// Random problems solved.
const N_RANDOM: u64 = 200;
/// Objective agreement with Clarabel: |f − f_Clarabel| ≤ OBJ_TOL · max(1, |f_Clarabel|).
const OBJ_TOL: f64 = 1e-6;
/// Primal residual ‖(Ax − b) on the zero cone, cone violation of b − Ax‖∞ / (1 + ‖b‖∞)
/// and dual residual ‖Px + q + Aᵀz‖∞ / (1 + ‖q‖∞), for both solvers.
const RES_TOL: f64 = 1e-8;
/// Complementarity (b − Ax)ᵀz / max(1, |f|) and the dual cone's violation by z.
const GAP_TOL: f64 = 1e-6;

/// A conic QP min ½xᵀPx + qᵀx s.t. Ax + s = b, s ∈ K in Clarabel's form, with its stages.
#[derive(Clone)]
struct Problem {
    nx: Vec<usize>,
    nv: Vec<usize>,
    nb: Vec<usize>,
    map: Vec<(usize, usize)>,
    /// Upper-triangle entries of P (row ≤ column).
    p: Vec<(usize, usize, f64)>,
    q: Vec<f64>,
    rows: Vec<Vec<(usize, f64)>>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
}

impl Problem {
    fn n(&self) -> usize {
        self.q.len()
    }

    /// P as upper-triangular CSC (rows increasing within a column).
    fn p_csc(&self) -> (Vec<usize>, Vec<usize>, Vec<f64>) {
        let mut entries = self.p.clone();
        entries.sort_by_key(|&(r, c, _)| (c, r));
        let mut colptr = vec![0; self.n() + 1];
        for &(_, c, _) in &entries {
            colptr[c + 1] += 1;
        }
        for j in 0..self.n() {
            colptr[j + 1] += colptr[j];
        }
        (colptr, entries.iter().map(|e| e.0).collect(), entries.iter().map(|e| e.2).collect())
    }

    /// A as triplets in row order (entries within a row as given).
    fn a_triplets(&self) -> (Vec<usize>, Vec<usize>, Vec<f64>) {
        let (mut rows, mut cols, mut vals) = (vec![], vec![], vec![]);
        for (r, row) in self.rows.iter().enumerate() {
            for &(c, v) in row {
                rows.push(r);
                cols.push(c);
                vals.push(v);
            }
        }
        (rows, cols, vals)
    }

    fn load(&self, ipm: &mut StageIpm) -> Result<(), QpRefusal> {
        let (pc, pr, pv) = self.p_csc();
        let (ar, ac, av) = self.a_triplets();
        ipm.load(
            &self.nx,
            &self.nv,
            &self.nb,
            &self.map,
            (&pc, &pr, &pv),
            &self.q,
            (&ar, &ac, &av),
            &self.b,
            &self.cones,
        )
    }

    fn clarabel(&self) -> (SolverStatus, Vec<f64>, Vec<f64>) {
        let n = self.n();
        let (pc, pr, pv) = self.p_csc();
        let p = CscMatrix::new(n, n, pc, pr, pv);
        let mut cols: Vec<Vec<(usize, f64)>> = vec![vec![]; n];
        for (r, row) in self.rows.iter().enumerate() {
            for &(c, v) in row {
                cols[c].push((r, v));
            }
        }
        let mut colptr = vec![0];
        let (mut rowval, mut nzval) = (vec![], vec![]);
        for col in &cols {
            for &(r, v) in col {
                rowval.push(r);
                nzval.push(v);
            }
            colptr.push(rowval.len());
        }
        let a = CscMatrix::new(self.rows.len(), n, colptr, rowval, nzval);
        let settings = DefaultSettings::<f64> {
            verbose: false,
            max_iter: 200,
            tol_gap_abs: 1e-9,
            tol_gap_rel: 1e-9,
            tol_feas: 1e-9,
            ..DefaultSettings::default()
        };
        let mut solver = DefaultSolver::new(&p, &self.q, &a, &self.b, &self.cones, settings).expect("a valid QP");
        solver.solve();
        let sol = &solver.solution;
        (sol.status, sol.x.clone(), sol.z.clone())
    }

    fn objective(&self, x: &[f64]) -> f64 {
        let mut f: f64 = self.q.iter().zip(x).map(|(q, x)| q * x).sum();
        for &(r, c, v) in &self.p {
            f += if r == c { 0.5 * v * x[r] * x[r] } else { v * x[r] * x[c] };
        }
        f
    }

    /// b − Ax.
    fn slack(&self, x: &[f64]) -> Vec<f64> {
        self.rows.iter().zip(&self.b).map(|(row, b)| b - row.iter().map(|&(c, v)| v * x[c]).sum::<f64>()).collect()
    }

    /// Calls `f(cone, rows)` for each cone with its row range.
    fn for_cones(&self, mut f: impl FnMut(&SupportedConeT<f64>, std::ops::Range<usize>)) {
        let mut r = 0;
        for cone in &self.cones {
            let d = match cone {
                SupportedConeT::ZeroConeT(d)
                | SupportedConeT::NonnegativeConeT(d)
                | SupportedConeT::SecondOrderConeT(d) => *d,
                _ => unreachable!("only these cones are generated"),
            };
            f(cone, r..r + d);
            r += d;
        }
    }

    /// Worst violation of Ax + s = b, s ∈ K, relative to 1 + ‖b‖∞.
    fn primal_residual(&self, x: &[f64]) -> f64 {
        let s = self.slack(x);
        let mut worst: f64 = 0.0;
        self.for_cones(|cone, rg| match cone {
            SupportedConeT::ZeroConeT(_) => worst = s[rg].iter().fold(worst, |w, v| w.max(v.abs())),
            SupportedConeT::NonnegativeConeT(_) => worst = s[rg].iter().fold(worst, |w, v| w.max(-v)),
            _ => worst = worst.max(norm(&s[rg.start + 1..rg.end]) - s[rg.start]),
        });
        worst / (1.0 + inf_norm(&self.b))
    }

    /// ‖Px + q + Aᵀz‖∞ relative to 1 + ‖q‖∞.
    fn dual_residual(&self, x: &[f64], z: &[f64]) -> f64 {
        let mut r = self.q.clone();
        for &(i, j, v) in &self.p {
            r[i] += v * x[j];
            if i != j {
                r[j] += v * x[i];
            }
        }
        for (row, zr) in self.rows.iter().zip(z) {
            for &(c, v) in row {
                r[c] += v * zr;
            }
        }
        inf_norm(&r) / (1.0 + inf_norm(&self.q))
    }

    /// The larger of the complementarity |(b − Ax)ᵀz| / max(1, |f|) and the dual cone's
    /// violation by z.
    fn gap(&self, x: &[f64], z: &[f64]) -> f64 {
        let s = self.slack(x);
        let mut gap: f64 = s.iter().zip(z).map(|(s, z)| s * z).sum::<f64>().abs() / self.objective(x).abs().max(1.0);
        self.for_cones(|cone, rg| match cone {
            SupportedConeT::ZeroConeT(_) => {}
            SupportedConeT::NonnegativeConeT(_) => gap = z[rg].iter().fold(gap, |g, v| g.max(-v)),
            _ => gap = gap.max(norm(&z[rg.start + 1..rg.end]) - z[rg.start]),
        });
        gap
    }
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |a, b| a.max(b.abs()))
}

fn pick(rng: &mut Rng, n: usize) -> usize {
    (rng.next_u64() % n as u64) as usize
}

/// One constraint row: its entries (column, value) and its right-hand side.
type Row = (Vec<(usize, f64)>, f64);

/// Rows of a random problem before they are put in cone order.
struct Rows {
    /// Nonnegative rows (entries, h): entries·x ≤ h.
    lin: Vec<Row>,
    /// Second-order cones: rows (entries, b) with b − entries·x in the cone.
    socs: Vec<Vec<Row>>,
}

/// A random staged QP built around a strictly feasible point.
fn random_problem(seed: u64) -> Problem {
    let mut rng = Rng::new(seed);
    let ns = 2 + pick(&mut rng, 19);
    let mut nx = vec![0];
    let mut nb = vec![1 + pick(&mut rng, 2)];
    for k in 1..ns {
        nx.push(1 + pick(&mut rng, 3));
        nb.push(if k + 1 < ns { pick(&mut rng, 3) } else { pick(&mut rng, 2) });
    }
    let n_slack: Vec<usize> = (0..ns).map(|_| pick(&mut rng, 4)).collect();
    let nv: Vec<usize> = (0..ns).map(|k| nb[k] + n_slack[k]).collect();
    let off: Vec<usize> = (0..ns).scan(0, |o, k| Some(std::mem::replace(o, *o + nx[k] + nv[k]))).collect();
    let dim = off[ns - 1] + nx[ns - 1] + nv[ns - 1];
    // stage order → original order: a random permutation
    let mut perm: Vec<usize> = (0..dim).collect();
    for i in (1..dim).rev() {
        perm.swap(i, pick(&mut rng, i + 1));
    }
    let col = |k: usize, l: usize| perm[off[k] + l];
    let mut map = vec![(0, 0); dim];
    for k in 0..ns {
        for l in 0..nx[k] + nv[k] {
            map[col(k, l)] = (k, l);
        }
    }
    // the feasible point (stage order) and the dynamics through it
    let mut point = vec![0.0; dim];
    let mut rows: Vec<Vec<(usize, f64)>> = vec![];
    let mut b = vec![];
    for k in 0..ns {
        for c in 0..nb[k] {
            point[off[k] + nx[k] + c] = 0.5 * rng.normal();
        }
        if k + 1 == ns {
            break;
        }
        for i in 0..nx[k + 1] {
            let mut row = vec![(col(k + 1, i), 1.0)];
            let mut next = 0.1 * rng.normal();
            b.push(next);
            for l in 0..nx[k] {
                let a = 0.3 * rng.normal() + if l == i { 0.8 } else { 0.0 };
                row.push((col(k, l), -a));
                next += a * point[off[k] + l];
            }
            for c in 0..nb[k] {
                let bb = 0.5 * rng.normal();
                row.push((col(k, nx[k] + c), -bb));
                next += bb * point[off[k] + nx[k] + c];
            }
            point[off[k + 1] + i] = next;
            rows.push(row);
        }
    }
    let n_eq = rows.len();
    let mut q = vec![0.0; dim];
    let mut p = vec![];
    let mut ineq = Rows { lin: vec![], socs: vec![] };
    let mut stage_index = vec![0; dim];
    for (g, &c) in perm.iter().enumerate() {
        stage_index[c] = g;
    }
    let dot =
        |row: &[(usize, f64)], point: &[f64]| -> f64 { row.iter().map(|&(c, v)| v * point[stage_index[c]]).sum() };
    for k in 0..ns {
        let ny = nx[k] + nb[k];
        let sd = nx[k] + nv[k];
        // cost: Mᵀ M of random rank (0 to ny) over y, sometimes reaching one slack
        let with_slack = n_slack[k] > 0 && rng.uniform() < 0.3;
        let cols_m = if with_slack { ny + 1 } else { ny };
        let rank = pick(&mut rng, ny + 1);
        let m: Vec<Vec<f64>> = (0..rank).map(|_| (0..cols_m).map(|_| rng.normal()).collect()).collect();
        for i in 0..cols_m {
            for j in i..cols_m {
                let v: f64 = m.iter().map(|r| r[i] * r[j]).sum();
                if v != 0.0 {
                    let (a, bb) = (col(k, i), col(k, j));
                    p.push((a.min(bb), a.max(bb), v));
                }
            }
        }
        for l in 0..ny {
            q[col(k, l)] = 2.0 * rng.normal();
        }
        // boxes on every state and input, some tight, some wide
        for l in 0..ny {
            let v = point[off[k] + l];
            let (lo, hi) = (v - rng.range(0.05, 3.0), v + rng.range(0.05, 3.0));
            ineq.lin.push((vec![(col(k, l), 1.0)], hi));
            ineq.lin.push((vec![(col(k, l), -1.0)], -lo));
        }
        let random_y_row = |rng: &mut Rng| -> Vec<(usize, f64)> {
            let mut row: Vec<(usize, f64)> = vec![];
            for l in 0..ny {
                if rng.uniform() < 0.6 {
                    row.push((col(k, l), rng.normal()));
                }
            }
            if row.is_empty() && ny > 0 {
                row.push((col(k, pick(rng, ny)), 1.0));
            }
            row
        };
        // general rows, some active at the point
        for _ in 0..pick(&mut rng, 3) {
            let row = random_y_row(&mut rng);
            let h = dot(&row, &point) + rng.range(0.001, 0.5);
            ineq.lin.push((row, h));
        }
        // hard second-order cones ‖F y − f‖ ≤ r
        if ny > 0 {
            for _ in 0..pick(&mut rng, 2) {
                let d = if k + 1 == ns && rng.uniform() < 0.2 { 13 } else { 2 + pick(&mut rng, 4) };
                let mut cone = vec![(vec![], 0.0)];
                let mut dev = 0.0;
                for _ in 1..d {
                    let row = random_y_row(&mut rng);
                    let f = dot(&row, &point) + 0.2 * rng.normal();
                    dev += (f - dot(&row, &point)).powi(2);
                    cone.push((row, f));
                }
                cone[0].1 = dev.sqrt() + rng.range(0.01, 0.5);
                ineq.socs.push(cone);
            }
        }
        // slack blocks of one to three, each softening one row (or, alone, one cone)
        let mut l = ny;
        while l < sd {
            let len = (1 + pick(&mut rng, 3)).min(sd - l);
            let block: Vec<usize> = (l..l + len).collect();
            l += len;
            for (i, &s) in block.iter().enumerate() {
                q[col(k, s)] = if i == 0 { rng.range(1.0, 100.0) } else { rng.range(0.1, 1.0) };
                ineq.lin.push((vec![(col(k, s), -1.0)], 0.0));
            }
            if len == 1 && ny > 0 && rng.uniform() < 0.3 {
                // ‖F y − f‖ ≤ r + σ, violated at the point without σ
                let s = block[0];
                let d = 2 + pick(&mut rng, 3);
                let mut cone = vec![(vec![(col(k, s), -1.0)], 0.0)];
                let mut dev = 0.0;
                for _ in 1..d {
                    let row = random_y_row(&mut rng);
                    let f = dot(&row, &point) + 0.3 * rng.normal();
                    dev += (f - dot(&row, &point)).powi(2);
                    cone.push((row, f));
                }
                let r = dev.sqrt() - rng.range(0.0, 0.5);
                cone[0].1 = r;
                point[off[k] + s] = (dev.sqrt() - r).max(0.0) + rng.range(0.01, 0.2);
                ineq.socs.push(cone);
                continue;
            }
            // g·y − Σσ ≤ h, violated at the point without the slacks; the later slacks capped
            let mut row = random_y_row(&mut rng);
            let gy = dot(&row, &point);
            let h = gy - rng.range(0.0, 0.5);
            for (i, &s) in block.iter().enumerate() {
                row.push((col(k, s), -1.0));
                let v = if i == 0 { (gy - h).max(0.0) } else { 0.0 } + rng.range(0.01, 0.2);
                point[off[k] + s] = v;
                if i > 0 {
                    ineq.lin.push((vec![(col(k, s), 1.0)], v + rng.range(0.1, 1.0)));
                }
            }
            ineq.lin.push((row, h));
        }
    }
    // degenerate rows: exact duplicates and scaled copies of hard rows
    for _ in 0..pick(&mut rng, 4) {
        let (row, h) = ineq.lin[pick(&mut rng, ineq.lin.len())].clone();
        let scale = if rng.uniform() < 0.5 { 1.0 } else { rng.range(0.5, 3.0) };
        ineq.lin.push((row.iter().map(|&(c, v)| (c, scale * v)).collect(), scale * h));
    }
    // rows in random order (entries within a row too), split into one or two nonnegative
    // cones, then the second-order cones
    for i in (1..ineq.lin.len()).rev() {
        ineq.lin.swap(i, pick(&mut rng, i + 1));
    }
    let mut cones = vec![SupportedConeT::ZeroConeT(n_eq)];
    let n_lin = ineq.lin.len();
    let split = if rng.uniform() < 0.5 { pick(&mut rng, n_lin) } else { 0 };
    for d in [split, n_lin - split] {
        if d > 0 {
            cones.push(SupportedConeT::NonnegativeConeT(d));
        }
    }
    for (mut row, h) in ineq.lin {
        for i in (1..row.len()).rev() {
            row.swap(i, pick(&mut rng, i + 1));
        }
        rows.push(row);
        b.push(h);
    }
    for cone in ineq.socs {
        cones.push(SupportedConeT::SecondOrderConeT(cone.len()));
        for (row, h) in cone {
            rows.push(row);
            b.push(h);
        }
    }
    Problem { nx, nv, nb, map, p, q, rows, b, cones }
}

fn settings(max_iterations: u32, tolerance: f64) -> StageIpmSettings {
    StageIpmSettings { max_iterations, tolerance }
}

#[test]
fn random_staged_qps_match_clarabel() {
    let mut ipm = StageIpm::default();
    let mut failures = vec![];
    let (mut worst_obj, mut worst_res, mut worst_gap, mut iterations) = (0.0f64, 0.0f64, 0.0f64, vec![]);
    let (mut clarabel_almost, mut active, mut inactive, mut rows, mut active_cones) = (0, 0, 0, 0, 0);
    for seed in 0..N_RANDOM {
        let qp = random_problem(seed);
        if let Err(e) = qp.load(&mut ipm) {
            failures.push(format!("seed {seed}: refused: {e}"));
            continue;
        }
        let status = ipm.solve(&settings(50, TOL));
        if status != StageIpmStatus::Solved {
            failures.push(format!("seed {seed}: {status:?} ({}) after {}", ipm.failure, ipm.iterations));
        }
        iterations.push(ipm.iterations);
        let x = ipm.solution.clone();
        let z: Vec<f64> = ipm.equality_duals().iter().chain(ipm.cone_duals()).copied().collect();
        let (cl_status, cl_x, cl_z) = qp.clarabel();
        // Clarabel ends a few of the degenerate ones at AlmostSolved with tolerances this
        // tight; its residuals are checked below either way
        match cl_status {
            SolverStatus::Solved => {}
            SolverStatus::AlmostSolved => clarabel_almost += 1,
            _ => failures.push(format!("seed {seed}: Clarabel {cl_status:?}")),
        }
        let (f, f_cl) = (qp.objective(&x), qp.objective(&cl_x));
        let obj = (f - f_cl).abs() / f_cl.abs().max(1.0);
        if obj > OBJ_TOL {
            failures.push(format!("seed {seed}: objective {f} against Clarabel's {f_cl} ({obj:.1e})"));
        }
        for (who, x, z) in [("structured", &x, &z), ("Clarabel", &cl_x, &cl_z)] {
            let (pres, dres, gap) = (qp.primal_residual(x), qp.dual_residual(x, z), qp.gap(x, z));
            if pres > RES_TOL || dres > RES_TOL || gap > GAP_TOL {
                failures.push(format!("seed {seed}: {who}: primal {pres:.1e}, dual {dres:.1e}, gap {gap:.1e}"));
            }
            worst_res = worst_res.max(pres).max(dres);
            worst_gap = worst_gap.max(gap);
        }
        worst_obj = worst_obj.max(obj);
        let slack = qp.slack(&x);
        qp.for_cones(|cone, rg| match cone {
            SupportedConeT::ZeroConeT(_) => {}
            SupportedConeT::NonnegativeConeT(_) => {
                rows += rg.len();
                active += slack[rg.clone()].iter().filter(|&&s| s < 1e-6).count();
                inactive += slack[rg].iter().filter(|&&s| s > 1e-3).count();
            }
            _ => active_cones += (slack[rg.start] - norm(&slack[rg.start + 1..rg.end]) < 1e-6) as usize,
        });
    }
    iterations.sort_unstable();
    println!(
        "{N_RANDOM} QPs: worst objective difference {worst_obj:.1e}, residual {worst_res:.1e}, gap {worst_gap:.1e}; \
         iterations median {} max {}; Clarabel AlmostSolved {clarabel_almost}; nonnegative rows {rows}, active \
         {active}, inactive {inactive}; active cones {active_cones}",
        iterations[iterations.len() / 2],
        iterations[iterations.len() - 1]
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    // the problems exercise both sides of the bounds
    assert!(active * 10 > rows && inactive * 10 > rows && active_cones > N_RANDOM as usize / 4);
}

/// min Σ ½(x_k² + u_k²) + ½u_k s.t. x_{k+1} = x_k + u_k + 0.1, |u_k| ≤ 1: one state and
/// one input per stage, variables in stage order (u_0 | x_1 u_1 | … | x_N).
fn chain(ns: usize) -> Problem {
    let nx: Vec<usize> = (0..ns).map(|k| (k > 0) as usize).collect();
    let nb: Vec<usize> = (0..ns).map(|k| (k + 1 < ns) as usize).collect();
    let off: Vec<usize> = (0..ns).scan(0, |o, k| Some(std::mem::replace(o, *o + nx[k] + nb[k]))).collect();
    let n = off[ns - 1] + 1;
    let map = (0..ns).flat_map(|k| (0..nx[k] + nb[k]).map(move |l| (k, l))).collect();
    let p = (0..n).map(|j| (j, j, 1.0)).collect();
    let mut q = vec![0.0; n];
    let (mut rows, mut b) = (vec![], vec![]);
    for k in 0..ns - 1 {
        let u = off[k] + nx[k];
        q[u] = 0.5;
        let mut row = vec![(off[k + 1], 1.0), (u, -1.0)];
        if k > 0 {
            row.push((off[k], -1.0));
        }
        rows.push(row);
        b.push(0.1);
    }
    for k in 0..ns - 1 {
        let u = off[k] + nx[k];
        rows.push(vec![(u, 1.0)]);
        rows.push(vec![(u, -1.0)]);
        b.extend([1.0, 1.0]);
    }
    let cones = vec![SupportedConeT::ZeroConeT(ns - 1), SupportedConeT::NonnegativeConeT(2 * (ns - 1))];
    Problem { nx, nv: nb.clone(), nb, map, p, q, rows, b, cones }
}

impl Problem {
    /// Add a nonnegative row entries·x ≤ h at the end of the last nonnegative cone.
    fn push_nonneg(&mut self, entries: Vec<(usize, f64)>, h: f64) {
        let last = self.cones.iter().rposition(|c| matches!(c, SupportedConeT::NonnegativeConeT(_))).unwrap();
        let (mut end, mut i) = (0, 0);
        self.for_cones(|_, rg| {
            if i <= last {
                end = rg.end;
            }
            i += 1;
        });
        let SupportedConeT::NonnegativeConeT(d) = &mut self.cones[last] else { unreachable!() };
        *d += 1;
        self.rows.insert(end, entries);
        self.b.insert(end, h);
    }

    /// Append a cone with its rows (entries, b).
    fn push_cone(&mut self, cone: SupportedConeT<f64>, rows: Vec<Row>) {
        self.cones.push(cone);
        for (row, h) in rows {
            self.rows.push(row);
            self.b.push(h);
        }
    }
}

#[test]
fn a_refused_qp_says_why_and_leaves_nothing_to_solve() {
    use QpRefusal::*;
    use SupportedConeT::*;
    // chain(4): u0 = 0 | x1 = 1, u1 = 2 | x2 = 3, u2 = 4 | x3 = 5; rows 0–2 dynamics, 3–8 bounds
    let base = chain(4);
    let soc_row = |c: usize| (vec![(c, 1.0)], 0.0);
    type Edit = Box<dyn Fn(&mut Problem)>;
    let cases: Vec<(&str, Edit, QpRefusal)> = vec![
        ("no stages", Box::new(|p| p.nx.clear()), NoStages),
        ("a state at stage 0", Box::new(|p| p.nx[0] = 1), InitialState { nx: 1 }),
        ("inputs beyond the controls", Box::new(|p| p.nb[1] = 2), InputsExceedControls { stage: 1, nb: 2, nv: 1 }),
        (
            "q longer than the variables",
            Box::new(|p| p.q.push(0.0)),
            DimensionMismatch { what: "column pointers of P", expected: 7, got: 8 },
        ),
        (
            "two variables in one place",
            Box::new(|p| p.map[1] = p.map[0]),
            VariableRepeated { first: 0, var: 1, stage: 0, local: 0 },
        ),
        (
            "a variable outside its stage",
            Box::new(|p| p.map[0] = (0, 1)),
            VariableOutsideStages { var: 0, stage: 0, local: 1 },
        ),
        (
            "a cost term across stages",
            Box::new(|p| p.p.push((0, 1, 0.1))),
            CostSpansStages { row: 0, col: 1, stages: (0, 1) },
        ),
        ("no leading zero cone", Box::new(|p| p.cones[0] = NonnegativeConeT(3)), NoDynamicsCone { expected: 3 }),
        ("a row that is not dynamics", Box::new(|p| p.rows[0][0].1 = 2.0), NotDynamics { row: 0 }),
        (
            "one state's dynamics twice",
            Box::new(|p| p.rows[1] = p.rows[0].clone()),
            DynamicsRepeated { row: 1, stage: 1, state: 0 },
        ),
        // u1 becomes a slack (a control beyond the inputs) that the dynamics read
        ("a slack in the dynamics", Box::new(|p| p.nb[1] = 0), SlackInDynamics { row: 1, var: 2 }),
        (
            "a row across stages",
            Box::new(|p| p.push_nonneg(vec![(0, 1.0), (1, 1.0)], 5.0)),
            RowSpansStages { row: 9, stages: (0, 1) },
        ),
        (
            "a cone across stages",
            Box::new(move |p| p.push_cone(SecondOrderConeT(3), vec![(vec![], 1.0), soc_row(0), soc_row(2)])),
            ConeSpansStages { cone: 2, stages: (0, 1) },
        ),
        (
            "a nonnegative cone after a second-order cone",
            Box::new(move |p| {
                p.push_cone(SecondOrderConeT(2), vec![(vec![], 1.0), soc_row(0)]);
                p.push_cone(NonnegativeConeT(1), vec![soc_row(2)]);
            }),
            NonnegativeAfterSoc { cone: 3 },
        ),
        (
            "an empty second-order cone",
            Box::new(|p| p.push_cone(SecondOrderConeT(0), vec![])),
            ConeDimension { cone: 2, dim: 0 },
        ),
        (
            "a second-order cone beyond the largest handled",
            Box::new(move |p| p.push_cone(SecondOrderConeT(17), (0..17).map(|_| soc_row(0)).collect())),
            ConeDimension { cone: 2, dim: 17 },
        ),
        (
            "an exponential cone",
            Box::new(move |p| p.push_cone(ExponentialConeT(), (0..3).map(|_| soc_row(0)).collect())),
            UnsupportedCone { cone: 2 },
        ),
        (
            "b shorter than the cones",
            Box::new(|p| {
                p.b.pop();
            }),
            DimensionMismatch { what: "rows of b (the cones' total dimension)", expected: 9, got: 8 },
        ),
    ];
    let mut ipm = StageIpm::default();
    assert_eq!(base.load(&mut ipm), Ok(()));
    assert_eq!(ipm.solve(&settings(50, TOL)), StageIpmStatus::Solved);
    let optimum = ipm.solution.clone();
    for (what, change, why) in cases {
        let mut qp = base.clone();
        change(&mut qp);
        assert_eq!(qp.load(&mut ipm), Err(why), "{what}");
        assert!(!why.to_string().is_empty());
        assert_eq!(ipm.solve(&settings(50, TOL)), StageIpmStatus::NotStaged, "{what}");
        // the solver is as good as new for the next QP
        assert_eq!(base.load(&mut ipm), Ok(()));
        assert_eq!(ipm.solve(&settings(50, TOL)), StageIpmStatus::Solved);
        assert_eq!(ipm.solution, optimum, "{what}");
    }
}

#[test]
fn iteration_limits_end_in_the_documented_statuses() {
    let mut ipm = StageIpm::default();
    let mut almost = 0;
    for seed in 0..20 {
        let qp = random_problem(1000 + seed);
        qp.load(&mut ipm).unwrap();
        assert_eq!(ipm.solve(&settings(50, TOL)), StageIpmStatus::Solved, "seed {seed}");
        let (n, optimum) = (ipm.iterations, ipm.solution.clone());
        let f_opt = qp.objective(&optimum);
        // the same limit repeats the solve; a lower one stops before the optimum
        assert_eq!(ipm.solve(&settings(n, TOL)), StageIpmStatus::Solved);
        assert_eq!(ipm.solution, optimum);
        for limit in 0..n {
            let status = ipm.solve(&settings(limit, TOL));
            assert_eq!(ipm.iterations, limit);
            assert!(ipm.solution.iter().all(|v| v.is_finite()), "seed {seed}, limit {limit}");
            match status {
                StageIpmStatus::MaxIterations => {}
                StageIpmStatus::AlmostSolved => {
                    // the best iterate, within REDUCED_TOLERANCE_FACTOR of the tolerance
                    almost += 1;
                    let reduced = REDUCED_TOLERANCE_FACTOR * TOL;
                    let x = &ipm.solution;
                    assert!(qp.primal_residual(x) <= reduced, "seed {seed}, limit {limit}");
                    let f = qp.objective(x);
                    assert!((f - f_opt).abs() <= 10.0 * reduced * f_opt.abs().max(1.0), "seed {seed}: {f} vs {f_opt}");
                }
                other => panic!("seed {seed}, limit {limit}: {other:?}"),
            }
        }
    }
    println!("{almost} of the shortened solves ended AlmostSolved");
    assert!(almost > 0, "no solve stopped within the reduced tolerance");
}

#[test]
fn infeasible_and_unbounded_qps_fail_without_a_non_finite_solution() {
    let mut cases = vec![];
    // u0 ≤ −2 against u0 ≥ −1
    let mut qp = chain(5);
    qp.push_nonneg(vec![(0, 1.0)], -2.0);
    cases.push(("infeasible bounds", qp));
    // a random QP with a state bounded above far below its lower bound
    let mut qp = random_problem(5);
    let x = qp.map.iter().position(|&(k, l)| k == 1 && l == 0).unwrap();
    qp.push_nonneg(vec![(x, 1.0)], -1e3);
    cases.push(("infeasible random", qp));
    // a second-order cone ‖u0‖ ≤ −1
    let mut qp = chain(3);
    qp.push_cone(SupportedConeT::SecondOrderConeT(2), vec![(vec![], -1.0), (vec![(0, 1.0)], 0.0)]);
    cases.push(("infeasible cone", qp));
    // min −u0 with u0 ≥ −1 only: the input has no cost curvature and no upper bound,
    // and x1 = u0 + 0.1 (the last state) costs nothing
    let mut qp = chain(2);
    qp.p.clear();
    qp.q = vec![-1.0, 0.0];
    qp.rows.remove(1);
    qp.b.remove(1);
    qp.cones[1] = SupportedConeT::NonnegativeConeT(1);
    cases.push(("unbounded", qp));
    let mut ipm = StageIpm::default();
    for (what, qp) in cases {
        assert_eq!(qp.load(&mut ipm), Ok(()), "{what}");
        let status = ipm.solve(&settings(50, TOL));
        assert!(matches!(status, StageIpmStatus::MaxIterations | StageIpmStatus::NumericalError), "{what}: {status:?}");
        assert!(ipm.solution.iter().all(|v| v.is_finite()), "{what}");
        println!("{what}: {status:?} after {} iterations ({})", ipm.iterations, ipm.failure);
    }
}

#[test]
fn a_non_finite_datum_is_a_numerical_error() {
    let mut ipm = StageIpm::default();
    let mut qp = chain(4);
    qp.q[0] = f64::NAN;
    assert_eq!(qp.load(&mut ipm), Ok(()));
    assert_eq!(ipm.solve(&settings(50, TOL)), StageIpmStatus::NumericalError);
    assert!(!ipm.failure.is_empty());
    assert!(ipm.solution.iter().all(|v| v.is_finite()));
}

#[test]
fn a_reused_solver_repeats_its_solves_bit_for_bit_and_stops_growing() {
    let (a, b) = (random_problem(7), random_problem(8));
    let solve = |ipm: &mut StageIpm, qp: &Problem| {
        qp.load(ipm).unwrap();
        assert_eq!(ipm.solve(&settings(50, TOL)), StageIpmStatus::Solved);
        (ipm.solution.clone(), ipm.iterations)
    };
    let mut fresh = StageIpm::default();
    let first = solve(&mut fresh, &a);
    let mut ipm = StageIpm::default();
    solve(&mut ipm, &b);
    solve(&mut ipm, &a);
    let capacity = ipm.capacity();
    solve(&mut ipm, &b);
    assert_eq!(solve(&mut ipm, &a), first);
    assert_eq!(ipm.capacity(), capacity, "a QP no larger than before allocated");
}
