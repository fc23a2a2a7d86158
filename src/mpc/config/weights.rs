//! The `cost` section: Q and R of the stage cost F(e, u) = eᵀQe + uᵀRu (eq. F_i_def) and
//! P of the terminal cost V(e) = eᵀPe (eq. V_i_def).
//!
//! ```json
//! "cost": {
//!   "Q": {"matrix": [[..]], "scale": 0.7, "symmetrize": true},   // or [[..]] or {"diag": [..]}
//!   "R": {"diag": [5, 1], "scale": 0.005},
//!   "P": {"matrix": [[..]], "scale": 0.5, "symmetrize": true}    // or "lqr"
//! }
//! ```
//! Every field is required. A matrix is `[[..], ..]` (rows), `{"matrix": [[..]]}` or
//! `{"diag": [..]}`, optionally with `"scale"` (> 0, default 1: the matrix is multiplied
//! by it) and `"symmetrize"` (default false: the matrix must be symmetric to 1e-12; true:
//! (A + Aᵀ)/2 is used). Each must be symmetric positive definite with every entry (after
//! scaling) in ±[`MAX_WEIGHT`] and a condition number λ_max/λ_min of at most
//! [`MAX_CONDITION`]; `scale` lies in (0, 1e9]. Q and P are n×n and R is m×m for the
//! scenario's model (checked when the controller is bound to a scenario).

use serde_json::{json, Map, Value};

use crate::config::limits::Limit;
use crate::config::reader::{join, type_name, Reader};

/// Largest |entry| of Q, R or P after scaling: the cost of an error of 1e5 m (the
/// largest workspace) stays below 1e19.
pub const MAX_WEIGHT: f64 = 1e9;
/// Largest λ_max/λ_min of Q, R or P: beyond it the QP's Hessian, and the DARE's
/// R + BᵀPB, are singular in f64 for practical purposes.
pub const MAX_CONDITION: f64 = 1e12;
/// `scale` of a matrix.
const SCALE: Limit = Limit { lo: 0.0, lo_open: true, hi: MAX_WEIGHT, unit: "" };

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

/// A square matrix: `[[..], ..]`, `{"matrix": [[..]], "scale", "symmetrize"}` or
/// `{"diag": [..], "scale"}`; checked symmetric positive definite.
fn matrix(w: &mut Reader, v: &Value, path: &str) -> Option<SquareMatrix> {
    let (rows_value, diag, scale, symmetrize, base) = match v {
        Value::Array(_) => (Some(v), None, 1.0, false, path.to_string()),
        Value::Object(_) => {
            let m = w.object(v, path, &["matrix", "diag", "scale", "symmetrize"])?;
            let scale = w.limited_or(m, path, "scale", 1.0, &SCALE);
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
    if let Some((k, x)) = mat.data.iter().enumerate().find(|(_, x)| !(x.abs() <= MAX_WEIGHT)) {
        let (i, j) = (k / dim, k % dim);
        w.err(path, format!("entry ({i}, {j}) is {x:e}: every entry (after scaling) must be within ±{MAX_WEIGHT:e}"));
        return None;
    }
    let Some(eigenvalues) = crate::linalg::symmetric_eigenvalues(&mat.to_nalgebra()) else {
        w.err(path, "its eigenvalues did not converge (the matrix is numerically broken)");
        return None;
    };
    let (lmin, lmax) = (eigenvalues.min(), eigenvalues.max());
    if !(lmin > 0.0) {
        w.err(path, format!("must be positive definite (smallest eigenvalue {lmin:.3e})"));
        return None;
    }
    if !(lmax / lmin <= MAX_CONDITION) {
        w.err(
            path,
            format!(
                "condition number λ_max/λ_min = {:.3e} ({lmax:.3e} / {lmin:.3e}) must be <= {MAX_CONDITION:e}",
                lmax / lmin
            ),
        );
        return None;
    }
    Some(mat)
}

/// The `cost` section: (Q, R, P), each `None` where it was missing or invalid (reported).
pub(super) fn parse_cost(
    w: &mut Reader,
    top: &Map<String, Value>,
) -> (Option<SquareMatrix>, Option<SquareMatrix>, Option<TerminalWeight>) {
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
    (q, r, p)
}

/// The `cost` section as JSON (matrices written out as rows).
pub(super) fn cost_to_json(q: &SquareMatrix, r: &SquareMatrix, p: &TerminalWeight) -> Value {
    let p = match p {
        TerminalWeight::Matrix(m) => json!(m.rows()),
        TerminalWeight::Lqr => json!("lqr"),
    };
    json!({"Q": q.rows(), "R": r.rows(), "P": p})
}
