//! Controller configs (`configs/controllers/*.json`): serde_json in, a validated
//! [`ControllerConfig`] out, with every problem reported at once at its field path
//! (`cost.Q.matrix[1]: must have 3 elements, got 2`), in the style of the scenario
//! configs (`crate::config`).
//!
//! Schema (all fields optional unless marked; units SI):
//! ```json
//! {
//!   "name": "paper_dnmpc", "description": "...",
//!   "sample_period": 0.1,            // h [s], must equal the scenario's control period
//!   "prediction_horizon": 0.6,       // T_p [s], an integer multiple of h
//!   "cost": {
//!     "Q": {"matrix": [[..]], "scale": 0.7, "symmetrize": true},   // or [[..]] or {"diag": [..]}
//!     "R": {"diag": [5, 1], "scale": 0.005},
//!     "P": {"matrix": [[..]], "scale": 0.5, "symmetrize": true}    // or "lqr"
//!   },
//!   "terminal": {"constraint": "hard" | "soft" | "off", "eps_omega": 0.0035, "eps_psi": 0.0582},
//!   "tightening": "paper" | "none" | {"schedule": [rho_1, .., rho_N]},
//!   "theory": {"lipschitz_g": 8.5883 | "estimate", "lipschitz_v": 0.0471 | "estimate",
//!              "disturbance_bound": null | 0.1, "samples": 2000, "speed_max": 5, "rate_max": 5},
//!   "intersample_points": 4,         // constrained points per sampling interval (>= 1)
//!   "inter_agent_stages": null,      // null: whole horizon; k: only the first k stages
//!   "flow": {"mode": "sequential", "order": [2, 0, 1]} | {"mode": "concurrent"},
//!   "communication": {"delay_steps": 0, "drop_probability": 0.0, "seed": 0},
//!   "solver": {"max_iterations": 8, "time_budget": null | 0.02, "trust_region": 4.0,
//!              "min_trust_region": 1e-3, "tolerance": 1e-4, "slack_penalty": 1000, "tube_penalty": 10,
//!              "hard_tube_intervals": 1, "terminal_penalty": 100, "qp_max_iterations": 100,
//!              "qp_iterative_refinement": true, "qp_tolerance": 1e-7, "qp_equilibrate_iterations": 10,
//!              "predicted_tolerance": 1e-9, "qp_lifted_states": false,
//!              "qp_solver": "clarabel" | "riccati", "qp_screening": null | 0.5}
//! }
//! ```

use serde_json::{Map, Value};

use crate::config::reader::{join, type_name, Reader};
use crate::config::{ConfigError, ConfigIssue};

/// A dense square matrix, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct SquareMatrix {
    pub dim: usize,
    pub data: Vec<f64>,
}

impl SquareMatrix {
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.data[i * self.dim + j]
    }
    pub fn to_nalgebra(&self) -> nalgebra::DMatrix<f64> {
        nalgebra::DMatrix::from_row_slice(self.dim, self.dim, &self.data)
    }
    pub fn from_nalgebra(m: &nalgebra::DMatrix<f64>) -> Self {
        let dim = m.nrows();
        let mut data = vec![0.0; dim * dim];
        for i in 0..dim {
            for j in 0..dim {
                data[i * dim + j] = m[(i, j)];
            }
        }
        SquareMatrix { dim, data }
    }
    pub fn rows(&self) -> Vec<Vec<f64>> {
        (0..self.dim).map(|i| self.data[i * self.dim..(i + 1) * self.dim].to_vec()).collect()
    }
}

/// The terminal weight P of V(e) = eᵀPe.
#[derive(Clone, Debug, PartialEq)]
pub enum TerminalWeight {
    /// User-given P.
    Matrix(SquareMatrix),
    /// P from the discrete-time LQR (DARE) of the linearisation at the goal; only for
    /// models whose linearisation is stabilizable (the rigid body, not the unicycle).
    Lqr,
}

/// How the terminal set Ω = {eᵀPe ≤ ε_Ω} (eq. mpc_terminal_set) enters the FHOCP.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum TerminalConstraint {
    /// A hard second-order cone; when the QP is infeasible the solve is retried soft
    /// and the report says so.
    Hard,
    /// The same cone with a slack under an exact (L1) penalty.
    Soft,
    /// No terminal constraint (terminal cost only).
    Off,
}

/// Which solver takes each SCP subproblem (QP/SOCP).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum QpSolver {
    /// Clarabel (general sparse interior point, with infeasibility detection).
    Clarabel,
    /// The stage-structured interior point of [`super::stage_ipm`] (Riccati recursion on
    /// the lifted QP; needs `qp_lifted_states`). A QP it does not solve goes to Clarabel,
    /// and the report counts it (`qp_solver_fallbacks`).
    Riccati,
}

/// The constraint tightening E ⊖ X_s of eq. (b_restricted_constraint_set).
#[derive(Clone, Debug, PartialEq)]
pub enum Tightening {
    /// ρ(s) = (w̄ / L_g)(e^{L_g s} − 1) (Lemma diff_state_from_same_conditions).
    Paper,
    /// No tightening (nominal MPC).
    None,
    /// ρ at the stage times h, 2h, …, T_p; linear in between, ρ(0) = 0.
    Schedule(Vec<f64>),
}

/// A user value or an estimate computed by the certificate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Constant {
    User(f64),
    Estimate,
}

#[derive(Clone, Debug, PartialEq)]
pub enum FlowMode {
    /// The paper's round-robin (Figs. 3–4): agents solve in `order`; later agents use
    /// the fresh plans of earlier ones. `None`: index order.
    Sequential { order: Option<Vec<usize>> },
    /// All agents solve at once (in parallel threads) on the previous step's plans.
    Concurrent,
}

/// Communication faults applied to published plans.
#[derive(Clone, Debug, PartialEq)]
pub struct Communication {
    /// Plans arrive this many sampling steps late.
    pub delay_steps: usize,
    /// Each (sender, receiver, step) message is lost with this probability.
    pub drop_probability: f64,
    /// Seed of the drop draws (crate::rng::Rng).
    pub seed: u64,
}

/// Theory constants (Theorem 2) and how the certificate estimates missing ones.
#[derive(Clone, Debug, PartialEq)]
pub struct Theory {
    /// L_g of eq. (lipsitch_g_i).
    pub lipschitz_g: Constant,
    /// L_V of Lemma V_Lipschitz_e_0.
    pub lipschitz_v: Constant,
    /// w̄ override; `None` uses the scenario disturbance's bound.
    pub disturbance_bound: Option<f64>,
    /// Samples for the L_g estimate.
    pub samples: usize,
    /// Box for sampled velocities when estimating L_g (rigid body) [m/s], [rad/s].
    pub speed_max: f64,
    pub rate_max: f64,
}

/// Sequential-convex-programming settings.
#[derive(Clone, Debug, PartialEq)]
pub struct SolverSettings {
    /// SCP iterations per solve (each one QP/SOCP), ≥ 1.
    pub max_iterations: usize,
    /// Wall-clock budget per solve [s]; the SCP stops after the iteration in progress
    /// (status `time_budget`). `None` (JSON `null`, the default): no budget, so a run's
    /// result never depends on the machine's speed or load. A budget suits real-time use;
    /// when it triggers, results are no longer reproducible across machines.
    pub time_budget: Option<f64>,
    /// Initial trust-region half-width on each input component (∞-norm) [input units].
    pub trust_region: f64,
    /// The SCP stops when the trust region shrinks below this.
    pub min_trust_region: f64,
    /// Stop when the accepted step's ∞-norm is below this.
    pub tolerance: f64,
    /// Exact (L1) penalty weight on state-constraint slacks.
    pub slack_penalty: f64,
    /// Penalty weight on the part of a violation inside the tube (between the tightened
    /// and the untightened constraint); ≤ slack_penalty. With the paper's constants the
    /// tightened sets are empty late in the horizon, so this part is often unavoidable;
    /// a lower weight keeps it from dominating the cost while Z_i itself keeps the
    /// full exact penalty.
    pub tube_penalty: f64,
    /// Sampling intervals, from the first, whose tube part keeps the full
    /// `slack_penalty` (default 1). Only the first interval's input is applied before
    /// the next solve, and its tube (ρ(h), 0.016 m with the paper's constants) is what
    /// keeps the real state inside Z_i against w until then; later intervals are
    /// re-planned and their (often empty) tightened sets get `tube_penalty`.
    pub hard_tube_intervals: usize,
    /// Exact penalty weight on the soft terminal-set slack.
    pub terminal_penalty: f64,
    /// Interior-point iteration limit of each QP solve (Clarabel; the structured solver
    /// uses at most `stage_ipm::STALL_ITERATIONS` = 50 of them before handing over).
    pub qp_max_iterations: u32,
    /// Clarabel's iterative refinement of the KKT solves (default true). Off saves
    /// ~25 % of the QP time on the small unicycle QPs with unchanged closed-loop
    /// outcomes; the larger, denser 6-DOF QPs stall without it (InsufficientProgress).
    pub qp_iterative_refinement: bool,
    /// Gap and feasibility tolerances of the QP solve (Clarabel's tol_gap_abs,
    /// tol_gap_rel, tol_feas; the structured solver's relative residual and gap
    /// tolerance; default 1e-7). The QP is one linearisation of an SCP: its optimum is
    /// only as good as the model, and the merit test decides acceptance.
    pub qp_tolerance: f64,
    /// Clarabel's Ruiz equilibration passes (0: off; default 10).
    pub qp_equilibrate_iterations: u32,
    /// The SCP stops after an accepted step whose predicted merit decrease is below
    /// this fraction of 1 + |merit| (default 1e-9: only when nothing is left).
    pub predicted_tolerance: f64,
    /// Stage states as QP variables tied by the linearised dynamics (equality rows), so
    /// each state row reads only its interval's z_k and u_k: the same QP as the
    /// condensed single-shooting one (its optimum is identical up to round-off) with a
    /// block-sparse KKT system instead of rows dense in all earlier inputs (default
    /// false).
    pub qp_lifted_states: bool,
    /// The subproblem solver (default Clarabel).
    pub qp_solver: QpSolver,
    /// Constraint screening of the QP, a margin in the constraint's units (metres;
    /// radians for pitch). A state-constraint row whose margin at the SCP's
    /// linearisation point exceeds it is left out of the QP; the QP's solution is then
    /// checked against every row left out (its linearised form, with the solution's
    /// slacks), and the ones it violates are added and the QP solved again. The QP
    /// without a row is a relaxation of the full one, so a solution that meets every
    /// row left out is the full QP's optimum: the step is unchanged, only its cost.
    /// `None` (JSON `null`, the default): every row is in the QP.
    pub qp_screening: Option<f64>,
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
            qp_lifted_states: false,
            qp_solver: QpSolver::Clarabel,
            qp_screening: None,
        }
    }
}

/// A validated controller config (per-agent settings, shared by all agents of a run).
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerConfig {
    pub name: String,
    pub description: String,
    /// h [s].
    pub sample_period: f64,
    /// T_p [s].
    pub prediction_horizon: f64,
    /// N = T_p / h.
    pub horizon_steps: usize,
    /// Q of F(e, u) = eᵀQe + uᵀRu (eq. F_i_def), symmetric positive definite.
    pub q: SquareMatrix,
    /// R, symmetric positive definite.
    pub r: SquareMatrix,
    /// P of V(e) = eᵀPe (eq. V_i_def).
    pub p: TerminalWeight,
    pub terminal_constraint: TerminalConstraint,
    /// ε_Ω; `None` with P = "lqr": chosen by the certificate (largest value meeting
    /// Theorem condition 3).
    pub eps_omega: Option<f64>,
    /// ε_Ψ; `None` with P = "lqr": computed by the certificate.
    pub eps_psi: Option<f64>,
    pub tightening: Tightening,
    pub theory: Theory,
    pub intersample_points: usize,
    pub inter_agent_stages: Option<usize>,
    pub flow: FlowMode,
    pub communication: Communication,
    pub solver: SolverSettings,
}

// Matrices in controller configs (the JSON walker is the scenario config's `Reader`).

/// A square matrix: `[[..], ..]`, `{"matrix": [[..]], "scale", "symmetrize"}` or
/// `{"diag": [..], "scale"}`; checked symmetric positive definite.
fn matrix(w: &mut Reader, v: &Value, path: &str) -> Option<SquareMatrix> {
    let (rows_value, diag, scale, symmetrize, base) = match v {
        Value::Array(_) => (Some(v), None, 1.0, false, path.to_string()),
        Value::Object(_) => {
            let m = w.object(v, path, &["matrix", "diag", "scale", "symmetrize"])?;
            let scale = w.positive_or(m, path, "scale", 1.0);
            let symmetrize = match m.get("symmetrize") {
                None => false,
                Some(Value::Bool(b)) => *b,
                Some(other) => {
                    w.err(join(path, "symmetrize"), format!("must be true or false, got {}", type_name(other)));
                    false
                }
            };
            match (m.get("matrix"), m.get("diag")) {
                (Some(rows), None) => (Some(rows), None, scale, symmetrize, join(path, "matrix")),
                (None, Some(d)) => (None, w.vector(d, &join(path, "diag"), &[]), scale, symmetrize, join(path, "diag")),
                _ => {
                    w.err(path, "must give exactly one of `matrix` or `diag`");
                    return None;
                }
            }
        }
        other => {
            w.err(path, format!("must be a matrix (array of rows) or an object, got {}", type_name(other)));
            return None;
        }
    };
    let mut mat = if let Some(rows_value) = rows_value {
        let Value::Array(rows) = rows_value else {
            w.err(&base, format!("must be an array of rows, got {}", type_name(rows_value)));
            return None;
        };
        let dim = rows.len();
        if dim == 0 {
            w.err(&base, "must not be empty");
            return None;
        }
        let mut data = Vec::with_capacity(dim * dim);
        for (i, row) in rows.iter().enumerate() {
            let p = format!("{base}[{i}]");
            let r = w.vector(row, &p, &[])?;
            if r.len() != dim {
                w.err(p, format!("must have {dim} elements (a square matrix), got {}", r.len()));
                return None;
            }
            data.extend(r);
        }
        SquareMatrix { dim, data }
    } else {
        let d = diag?;
        if d.is_empty() {
            w.err(&base, "must not be empty");
            return None;
        }
        let dim = d.len();
        let mut data = vec![0.0; dim * dim];
        for (i, x) in d.iter().enumerate() {
            data[i * dim + i] = *x;
        }
        SquareMatrix { dim, data }
    };
    for x in mat.data.iter_mut() {
        *x *= scale;
    }
    let dim = mat.dim;
    if symmetrize {
        // The authors' M is not symmetric; a quadratic form only sees (A + Aᵀ)/2.
        let a = mat.data.clone();
        for i in 0..dim {
            for j in 0..dim {
                mat.data[i * dim + j] = 0.5 * (a[i * dim + j] + a[j * dim + i]);
            }
        }
    } else {
        let mut worst: f64 = 0.0;
        for i in 0..dim {
            for j in 0..dim {
                worst = worst.max((mat.get(i, j) - mat.get(j, i)).abs());
            }
        }
        if worst > 1e-12 {
            w.err(
                path,
                format!("must be symmetric (max |A - Aᵀ| = {worst:.3e}); set \"symmetrize\": true to use (A + Aᵀ)/2"),
            );
            return None;
        }
    }
    let lmin = mat.to_nalgebra().symmetric_eigenvalues().min();
    if !(lmin > 0.0) {
        w.err(path, format!("must be positive definite (smallest eigenvalue {lmin:.3e})"));
        return None;
    }
    Some(mat)
}

const TOP_KEYS: &[&str] = &[
    "name",
    "description",
    "sample_period",
    "prediction_horizon",
    "cost",
    "terminal",
    "tightening",
    "theory",
    "intersample_points",
    "inter_agent_stages",
    "flow",
    "communication",
    "solver",
];

impl ControllerConfig {
    pub fn from_json_str(text: &str) -> Result<ControllerConfig, ConfigError> {
        let value: Value = serde_json::from_str(text).map_err(|e| ConfigError::Syntax {
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        })?;
        ControllerConfig::from_value(&value)
    }

    pub fn from_path(path: &std::path::Path) -> Result<ControllerConfig, ConfigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError::Io { path: path.display().to_string(), message: e.to_string() })?;
        ControllerConfig::from_json_str(&text)
    }

    /// The paper's section 5 controller (`configs/controllers/paper_dnmpc.json`),
    /// compiled in so that tests and the CLI need no file.
    pub fn paper() -> ControllerConfig {
        ControllerConfig::from_json_str(include_str!("../../configs/controllers/paper_dnmpc.json"))
            .expect("the bundled paper controller config is valid")
    }

    /// The 6-DOF rigid-body controller (`configs/controllers/rigid_body_dnmpc.json`).
    pub fn rigid_body() -> ControllerConfig {
        ControllerConfig::from_json_str(include_str!("../../configs/controllers/rigid_body_dnmpc.json"))
            .expect("the bundled rigid-body controller config is valid")
    }

    pub fn from_value(v: &Value) -> Result<ControllerConfig, ConfigError> {
        let mut w = Reader::default();
        let cfg = parse(&mut w, v);
        match cfg {
            Some(c) if w.issues.is_empty() => Ok(c),
            _ => {
                if w.issues.is_empty() {
                    w.err("", "invalid controller config");
                }
                Err(ConfigError::Invalid(w.issues))
            }
        }
    }

    /// Input dimension implied by R, state dimension implied by Q.
    pub fn n_state(&self) -> usize {
        self.q.dim
    }
    pub fn n_input(&self) -> usize {
        self.r.dim
    }

    /// Check that this config fits a model and a control period (called when a
    /// controller is built for a scenario).
    pub fn check_against(&self, n_state: usize, n_input: usize, control_period: f64) -> Result<(), ConfigError> {
        let mut issues = Vec::new();
        if self.q.dim != n_state {
            issues.push(ConfigIssue {
                path: "cost.Q".into(),
                message: format!("is {0}×{0} but the model has {n_state} states", self.q.dim),
            });
        }
        if self.r.dim != n_input {
            issues.push(ConfigIssue {
                path: "cost.R".into(),
                message: format!("is {0}×{0} but the model has {n_input} inputs", self.r.dim),
            });
        }
        if let TerminalWeight::Matrix(p) = &self.p {
            if p.dim != n_state {
                issues.push(ConfigIssue {
                    path: "cost.P".into(),
                    message: format!("is {0}×{0} but the model has {n_state} states", p.dim),
                });
            }
        }
        if (self.sample_period - control_period).abs() > 1e-9 {
            issues.push(ConfigIssue {
                path: "sample_period".into(),
                message: format!(
                    "is {} s but the scenario's timing.control_period is {control_period} s",
                    self.sample_period
                ),
            });
        }
        if issues.is_empty() {
            Ok(())
        } else {
            Err(ConfigError::Invalid(issues))
        }
    }

    /// The config as JSON (resolved values; matrices written out).
    pub fn to_json(&self) -> Value {
        use serde_json::json;
        let p = match &self.p {
            TerminalWeight::Matrix(m) => json!(m.rows()),
            TerminalWeight::Lqr => json!("lqr"),
        };
        let tightening = match &self.tightening {
            Tightening::Paper => json!("paper"),
            Tightening::None => json!("none"),
            Tightening::Schedule(s) => json!({"schedule": s}),
        };
        let constant = |c: Constant| match c {
            Constant::User(x) => json!(x),
            Constant::Estimate => json!("estimate"),
        };
        let flow = match &self.flow {
            FlowMode::Sequential { order } => json!({"mode": "sequential", "order": order}),
            FlowMode::Concurrent => json!({"mode": "concurrent"}),
        };
        let s = &self.solver;
        json!({
            "name": self.name, "description": self.description,
            "sample_period": self.sample_period, "prediction_horizon": self.prediction_horizon,
            "cost": {"Q": self.q.rows(), "R": self.r.rows(), "P": p},
            "terminal": {"constraint": self.terminal_constraint, "eps_omega": self.eps_omega, "eps_psi": self.eps_psi},
            "tightening": tightening,
            "theory": {"lipschitz_g": constant(self.theory.lipschitz_g), "lipschitz_v": constant(self.theory.lipschitz_v),
                "disturbance_bound": self.theory.disturbance_bound, "samples": self.theory.samples,
                "speed_max": self.theory.speed_max, "rate_max": self.theory.rate_max},
            "intersample_points": self.intersample_points,
            "inter_agent_stages": self.inter_agent_stages,
            "flow": flow,
            "communication": {"delay_steps": self.communication.delay_steps,
                "drop_probability": self.communication.drop_probability, "seed": self.communication.seed},
            "solver": {"max_iterations": s.max_iterations, "time_budget": s.time_budget, "trust_region": s.trust_region,
                "min_trust_region": s.min_trust_region, "tolerance": s.tolerance, "slack_penalty": s.slack_penalty, "tube_penalty": s.tube_penalty,
                "hard_tube_intervals": s.hard_tube_intervals, "terminal_penalty": s.terminal_penalty, "qp_max_iterations": s.qp_max_iterations,
                "qp_iterative_refinement": s.qp_iterative_refinement, "qp_tolerance": s.qp_tolerance,
                "qp_equilibrate_iterations": s.qp_equilibrate_iterations, "predicted_tolerance": s.predicted_tolerance,
                "qp_lifted_states": s.qp_lifted_states, "qp_solver": s.qp_solver, "qp_screening": s.qp_screening},
        })
    }
}

fn parse_constant(w: &mut Reader, m: &Map<String, Value>, path: &str, key: &str) -> Constant {
    match m.get(key) {
        None => Constant::Estimate,
        Some(Value::String(s)) if s == "estimate" => Constant::Estimate,
        Some(v) => match w.number(v, &join(path, key)) {
            Some(x) if x > 0.0 => Constant::User(x),
            Some(x) => {
                w.err(join(path, key), format!("must be > 0 or \"estimate\", got {x}"));
                Constant::Estimate
            }
            None => Constant::Estimate,
        },
    }
}

fn parse(w: &mut Reader, v: &Value) -> Option<ControllerConfig> {
    let top = w.object(v, "", TOP_KEYS)?;
    let name = w.string_or(top, "", "name", "dnmpc");
    let description = w.string_or(top, "", "description", "");
    let sample_period = w.positive_or(top, "", "sample_period", 0.1);
    let prediction_horizon = w.positive_or(top, "", "prediction_horizon", 6.0 * sample_period);
    let ratio = prediction_horizon / sample_period;
    let horizon_steps = ratio.round().max(1.0) as usize;
    if (ratio - ratio.round()).abs() > 1e-6 || ratio < 0.999 {
        w.err(
            "prediction_horizon",
            format!("must be a positive integer multiple of sample_period ({sample_period}), got {prediction_horizon}"),
        );
    }

    let (mut q, mut r, mut p) = (None, None, None);
    match top.get("cost") {
        None => w.err("cost", "is required (Q, R, P)"),
        Some(c) => {
            if let Some(m) = w.object(c, "cost", &["Q", "R", "P"]) {
                for key in ["Q", "R"] {
                    let path = join("cost", key);
                    let parsed = match m.get(key) {
                        None => {
                            w.err(&path, "is required");
                            None
                        }
                        Some(x) => matrix(w, x, &path),
                    };
                    if key == "Q" {
                        q = parsed;
                    } else {
                        r = parsed;
                    }
                }
                p = match m.get("P") {
                    None => {
                        w.err("cost.P", "is required (a matrix or \"lqr\")");
                        None
                    }
                    Some(Value::String(s)) if s == "lqr" => Some(TerminalWeight::Lqr),
                    Some(Value::String(s)) => {
                        w.err("cost.P", format!("unknown value `{s}`; expected a matrix or \"lqr\""));
                        None
                    }
                    Some(x) => matrix(w, x, "cost.P").map(TerminalWeight::Matrix),
                };
            }
        }
    }
    if let (Some(q), Some(TerminalWeight::Matrix(pm))) = (&q, &p) {
        if pm.dim != q.dim {
            w.err("cost.P", format!("is {0}×{0} but Q is {1}×{1}", pm.dim, q.dim));
        }
    }

    let mut terminal_constraint = TerminalConstraint::Soft;
    let (mut eps_omega, mut eps_psi) = (None, None);
    if let Some(t) = top.get("terminal") {
        if let Some(m) = w.object(t, "terminal", &["constraint", "eps_omega", "eps_psi"]) {
            terminal_constraint = match w.string_or(m, "terminal", "constraint", "soft").as_str() {
                "hard" => TerminalConstraint::Hard,
                "soft" => TerminalConstraint::Soft,
                "off" => TerminalConstraint::Off,
                other => {
                    w.err("terminal.constraint", format!("unknown value `{other}`; expected hard, soft or off"));
                    TerminalConstraint::Soft
                }
            };
            for key in ["eps_omega", "eps_psi"] {
                let x = match m.get(key) {
                    None | Some(Value::Null) => None,
                    Some(v) => match w.number(v, &join("terminal", key)) {
                        Some(x) if x > 0.0 => Some(x),
                        Some(x) => {
                            w.err(join("terminal", key), format!("must be > 0, got {x}"));
                            None
                        }
                        None => None,
                    },
                };
                if key == "eps_omega" {
                    eps_omega = x;
                } else {
                    eps_psi = x;
                }
            }
            if let (Some(o), Some(s)) = (eps_omega, eps_psi) {
                if o >= s {
                    w.err("terminal.eps_omega", format!("must be < eps_psi ({s}) since Ω ⊂ Ψ, got {o}"));
                }
            }
        }
    }
    if matches!(p, Some(TerminalWeight::Matrix(_)))
        && eps_omega.is_none()
        && terminal_constraint != TerminalConstraint::Off
    {
        w.err(
            "terminal.eps_omega",
            "is required with a user-given P (only P = \"lqr\" lets the certificate choose it)",
        );
    }

    let tightening = match top.get("tightening") {
        None => Tightening::Paper,
        Some(Value::String(s)) if s == "paper" => Tightening::Paper,
        Some(Value::String(s)) if s == "none" => Tightening::None,
        Some(Value::String(s)) => {
            w.err(
                "tightening",
                format!("unknown value `{s}`; expected \"paper\", \"none\" or {{\"schedule\": [...]}}"),
            );
            Tightening::Paper
        }
        Some(x) => match w.object(x, "tightening", &["schedule"]) {
            Some(m) => match m.get("schedule") {
                None => {
                    w.err("tightening.schedule", "is required");
                    Tightening::Paper
                }
                Some(s) => match w.vector(s, "tightening.schedule", &[]) {
                    Some(s) => {
                        if s.len() != horizon_steps {
                            w.err(
                                "tightening.schedule",
                                format!("must have one radius per stage ({horizon_steps}), got {}", s.len()),
                            );
                        }
                        if let Some((k, x)) = s.iter().enumerate().find(|(_, x)| **x < 0.0) {
                            w.err(format!("tightening.schedule[{k}]"), format!("must be >= 0, got {x}"));
                        }
                        Tightening::Schedule(s)
                    }
                    None => Tightening::Paper,
                },
            },
            None => Tightening::Paper,
        },
    };

    let mut theory = Theory {
        lipschitz_g: Constant::Estimate,
        lipschitz_v: Constant::Estimate,
        disturbance_bound: None,
        samples: 2000,
        speed_max: 5.0,
        rate_max: 5.0,
    };
    if let Some(t) = top.get("theory") {
        let keys = ["lipschitz_g", "lipschitz_v", "disturbance_bound", "samples", "speed_max", "rate_max"];
        if let Some(m) = w.object(t, "theory", &keys) {
            theory.lipschitz_g = parse_constant(w, m, "theory", "lipschitz_g");
            theory.lipschitz_v = parse_constant(w, m, "theory", "lipschitz_v");
            theory.disturbance_bound = match m.get("disturbance_bound") {
                None | Some(Value::Null) => None,
                Some(v) => match w.number(v, "theory.disturbance_bound") {
                    Some(x) if x >= 0.0 => Some(x),
                    Some(x) => {
                        w.err("theory.disturbance_bound", format!("must be >= 0, got {x}"));
                        None
                    }
                    None => None,
                },
            };
            theory.samples = w.uint_or(m, "theory", "samples", 2000).clamp(1, 1_000_000) as usize;
            theory.speed_max = w.positive_or(m, "theory", "speed_max", 5.0);
            theory.rate_max = w.positive_or(m, "theory", "rate_max", 5.0);
        }
    }

    let intersample_points = w.uint_or(top, "", "intersample_points", 4) as usize;
    if !(1..=16).contains(&intersample_points) {
        w.err("intersample_points", format!("must be in 1..=16, got {intersample_points}"));
    }
    let inter_agent_stages = match top.get("inter_agent_stages") {
        None | Some(Value::Null) => None,
        Some(v) => match v.as_u64() {
            Some(k) if k >= 1 => Some(k as usize),
            _ => {
                w.err("inter_agent_stages", format!("must be null (whole horizon) or an integer >= 1, got {v}"));
                None
            }
        },
    };

    let mut flow = FlowMode::Sequential { order: None };
    if let Some(f) = top.get("flow") {
        if let Some(m) = w.object(f, "flow", &["mode", "order"]) {
            match w.string_or(m, "flow", "mode", "sequential").as_str() {
                "sequential" => {
                    let order = match m.get("order") {
                        None | Some(Value::Null) => None,
                        Some(Value::Array(items)) => {
                            let mut out = Vec::new();
                            for (k, it) in items.iter().enumerate() {
                                match it.as_u64() {
                                    Some(x) => {
                                        if out.contains(&(x as usize)) {
                                            w.err(format!("flow.order[{k}]"), format!("agent {x} appears twice"));
                                        }
                                        out.push(x as usize);
                                    }
                                    None => w.err(
                                        format!("flow.order[{k}]"),
                                        format!("must be a 0-based agent index, got {it}"),
                                    ),
                                }
                            }
                            Some(out)
                        }
                        Some(other) => {
                            w.err("flow.order", format!("must be an array of agent indices, got {}", type_name(other)));
                            None
                        }
                    };
                    flow = FlowMode::Sequential { order };
                }
                "concurrent" => {
                    if m.contains_key("order") {
                        w.err("flow.order", "does not apply to the concurrent flow");
                    }
                    flow = FlowMode::Concurrent;
                }
                other => w.err("flow.mode", format!("unknown flow `{other}`; expected sequential or concurrent")),
            }
        }
    }

    let mut communication = Communication { delay_steps: 0, drop_probability: 0.0, seed: 0 };
    if let Some(c) = top.get("communication") {
        if let Some(m) = w.object(c, "communication", &["delay_steps", "drop_probability", "seed"]) {
            communication.delay_steps = w.uint_or(m, "communication", "delay_steps", 0).min(1000) as usize;
            communication.drop_probability = w.f64_or(m, "communication", "drop_probability", 0.0);
            if !(0.0..=1.0).contains(&communication.drop_probability) {
                w.err(
                    "communication.drop_probability",
                    format!("must be in [0, 1], got {}", communication.drop_probability),
                );
            }
            communication.seed = w.uint_or(m, "communication", "seed", 0);
        }
    }

    let mut solver = SolverSettings::default();
    if let Some(s) = top.get("solver") {
        let keys = [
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
        ];
        if let Some(m) = w.object(s, "solver", &keys) {
            let d = SolverSettings::default();
            solver.max_iterations = w.uint_or(m, "solver", "max_iterations", d.max_iterations as u64) as usize;
            if solver.max_iterations == 0 {
                w.err("solver.max_iterations", "must be >= 1");
            }
            solver.time_budget = match m.get("time_budget") {
                None | Some(Value::Null) => d.time_budget,
                Some(_) => Some(w.positive_or(m, "solver", "time_budget", 1.0)),
            };
            solver.trust_region = w.positive_or(m, "solver", "trust_region", d.trust_region);
            solver.min_trust_region = w.positive_or(m, "solver", "min_trust_region", d.min_trust_region);
            solver.tolerance = w.positive_or(m, "solver", "tolerance", d.tolerance);
            solver.slack_penalty = w.positive_or(m, "solver", "slack_penalty", d.slack_penalty);
            solver.terminal_penalty = w.positive_or(m, "solver", "terminal_penalty", d.terminal_penalty);
            solver.tube_penalty = w.positive_or(m, "solver", "tube_penalty", d.tube_penalty);
            solver.hard_tube_intervals =
                w.uint_or(m, "solver", "hard_tube_intervals", d.hard_tube_intervals as u64) as usize;
            solver.qp_iterative_refinement =
                w.bool_or(m, "solver", "qp_iterative_refinement", d.qp_iterative_refinement);
            solver.qp_max_iterations =
                w.uint_or(m, "solver", "qp_max_iterations", d.qp_max_iterations as u64).clamp(1, 10_000) as u32;
            solver.qp_tolerance = w.positive_or(m, "solver", "qp_tolerance", d.qp_tolerance);
            solver.qp_equilibrate_iterations =
                w.uint_or(m, "solver", "qp_equilibrate_iterations", d.qp_equilibrate_iterations as u64).min(100) as u32;
            solver.predicted_tolerance = w.positive_or(m, "solver", "predicted_tolerance", d.predicted_tolerance);
            solver.qp_lifted_states = w.bool_or(m, "solver", "qp_lifted_states", d.qp_lifted_states);
            solver.qp_solver = match w.string_or(m, "solver", "qp_solver", "clarabel").as_str() {
                "clarabel" => QpSolver::Clarabel,
                "riccati" => QpSolver::Riccati,
                other => {
                    w.err("solver.qp_solver", format!("unknown value `{other}`; expected clarabel or riccati"));
                    QpSolver::Clarabel
                }
            };
            solver.qp_screening = match m.get("qp_screening") {
                None | Some(Value::Null) => d.qp_screening,
                Some(v) => match w.number(v, "solver.qp_screening") {
                    Some(x) if x.is_finite() && x >= 0.0 => Some(x),
                    Some(x) => {
                        w.err("solver.qp_screening", format!("must be a finite number >= 0 or null, got {x}"));
                        None
                    }
                    None => None,
                },
            };
            if solver.qp_solver == QpSolver::Riccati && !solver.qp_lifted_states {
                w.err("solver.qp_solver", "`riccati` needs solver.qp_lifted_states = true (it solves the lifted QP)");
            }
        }
    }

    let (q, r, p) = (q?, r?, p?);
    Some(ControllerConfig {
        name,
        description,
        sample_period,
        prediction_horizon,
        horizon_steps,
        q,
        r,
        p,
        terminal_constraint,
        eps_omega,
        eps_psi,
        tightening,
        theory,
        intersample_points,
        inter_agent_stages,
        flow,
        communication,
        solver,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_config_is_the_authors_symmetrised_matrices() {
        let c = ControllerConfig::paper();
        assert_eq!(c.horizon_steps, 6);
        let TerminalWeight::Matrix(p) = &c.p else { panic!("P is a matrix") };
        // The paper prints λ_max(P) = 0.4710: that is σ_max of the unsymmetrised 0.5·M.
        // The quadratic form's matrix (0.5·M symmetrised) has λ_max = 0.4669.
        let lmax = p.to_nalgebra().symmetric_eigenvalues().max();
        assert!((lmax - 0.4669).abs() < 1e-4, "λ_max(P) = {lmax}");
        let m: nalgebra::DMatrix<f64> = nalgebra::DMatrix::from_row_slice(
            3,
            3,
            &[0.7349, 0.0506, 0.0034, 0.1260, 0.7349, 0.0710, 0.2113, 0.1336, 0.7349],
        ) * 0.5;
        let smax: f64 = m.singular_values().max();
        assert!((smax - 0.4710).abs() < 1e-4);
        assert!((c.q.get(0, 1) - 0.7 * 0.5 * (0.0506 + 0.1260)).abs() < 1e-12);
        assert!((c.r.get(0, 0) - 0.025).abs() < 1e-12 && (c.r.get(1, 1) - 0.005).abs() < 1e-12);
        assert_eq!(c.flow, FlowMode::Sequential { order: Some(vec![2, 0, 1]) });
        let rb = ControllerConfig::rigid_body();
        assert_eq!(rb.horizon_steps, 10);
        assert_eq!(rb.p, TerminalWeight::Lqr);
        // round trip through to_json
        let back = ControllerConfig::from_value(&c.to_json()).unwrap();
        assert_eq!(back.q, c.q);
        assert_eq!(back.tightening, c.tightening);
    }

    #[test]
    fn bad_values_are_reported_with_field_paths() {
        let text = r#"{"sample_period": 0.1, "prediction_horizon": 0.25,
            "cost": {"Q": [[1, 2], [0, 1]], "R": {"diag": [1, -1]}, "P": "lqq"},
            "terminal": {"constraint": "firm"}, "tightening": {"schedule": [0.1, -1]},
            "flow": {"mode": "sequential", "order": [0, 0]}, "solver": {"max_iterations": 0}, "extra": 1}"#;
        let err = ControllerConfig::from_json_str(text).unwrap_err();
        let paths: Vec<String> = err.issues().iter().map(|i| i.path.clone()).collect();
        for want in [
            "prediction_horizon",
            "cost.Q",
            "cost.R",
            "cost.P",
            "terminal.constraint",
            "tightening.schedule[1]",
            "flow.order[1]",
            "solver.max_iterations",
            "extra",
        ] {
            assert!(paths.iter().any(|p| p == want), "missing {want} in {paths:?}");
        }
        assert!(matches!(ControllerConfig::from_json_str("{"), Err(ConfigError::Syntax { .. })));
    }

    /// The paper controller with its `solver` object replaced by `solver` (JSON).
    fn with(solver: &str) -> Result<ControllerConfig, ConfigError> {
        let mut v: Value = serde_json::from_str(include_str!("../../configs/controllers/paper_dnmpc.json")).unwrap();
        v["solver"] = serde_json::from_str(solver).unwrap();
        ControllerConfig::from_value(&v)
    }

    #[test]
    fn time_budget_is_off_unless_set_and_must_be_positive() {
        assert_eq!(ControllerConfig::paper().solver.time_budget, None);
        assert_eq!(with(r#"{}"#).unwrap().solver.time_budget, None);
        assert_eq!(with(r#"{"time_budget": null}"#).unwrap().solver.time_budget, None);
        assert_eq!(with(r#"{"time_budget": 0.25}"#).unwrap().solver.time_budget, Some(0.25));
        let err = with(r#"{"time_budget": 0}"#).unwrap_err();
        assert!(err.issues().iter().any(|i| i.path == "solver.time_budget"), "{err:?}");
        // the round trip keeps "no budget"
        let c = with(r#"{"time_budget": null}"#).unwrap();
        assert_eq!(ControllerConfig::from_value(&c.to_json()).unwrap().solver.time_budget, None);
    }

    #[test]
    fn qp_screening_and_the_structured_solver_are_validated() {
        assert_eq!(ControllerConfig::paper().solver.qp_screening, Some(0.1));
        assert_eq!(with(r#"{}"#).unwrap().solver.qp_screening, None);
        assert_eq!(with(r#"{"qp_screening": null}"#).unwrap().solver.qp_screening, None);
        assert_eq!(with(r#"{"qp_screening": 0}"#).unwrap().solver.qp_screening, Some(0.0));
        for bad in [r#"{"qp_screening": -0.1}"#, r#"{"qp_screening": "far"}"#] {
            let err = with(bad).unwrap_err();
            assert!(err.issues().iter().any(|i| i.path == "solver.qp_screening"), "{bad}: {err:?}");
        }
        let err = with(r#"{"qp_solver": "riccati"}"#).unwrap_err();
        assert!(
            err.issues().iter().any(|i| i.path == "solver.qp_solver" && i.message.contains("qp_lifted_states")),
            "{err:?}"
        );
        let err = with(r#"{"qp_solver": "osqp"}"#).unwrap_err();
        assert!(err.issues().iter().any(|i| i.path == "solver.qp_solver"), "{err:?}");
        // the round trip keeps the margin
        let c = ControllerConfig::paper();
        assert_eq!(ControllerConfig::from_value(&c.to_json()).unwrap().solver.qp_screening, Some(0.1));
    }
}
