//! Dense kernels on small row-major matrices: Cholesky factorisation (plain and with a
//! diagonal-shift fallback), the solve with its factor, and the inverse of a small
//! symmetric positive definite matrix. They serve the structured QP solver's Riccati
//! recursion and slack elimination (`mpc::qp`), where the matrices are a stage's inputs
//! (a few rows) or a block of slacks (one or two rows), so plain loops beat a general
//! library call. Everything else in the crate that factors a matrix once (terminal
//! design, certificate) uses nalgebra.
//!
//! The factor's diagonal holds 1/L_ii rather than L_ii, so the solves multiply instead of
//! divide.
//!
//! Also here: the overflow-safe Euclidean norm and ball projection that every norm of
//! user-influenced data goes through (an action of 1e300 has a finite norm), and
//! nalgebra's iterative decompositions with an iteration bound (SVD, symmetric
//! eigenvalues), which without one never return on a matrix holding NaN.

use nalgebra::{DMatrix, DVector, SymmetricEigen, SVD};

/// Diagonal shifts tried, in order, when a matrix fails to factor, relative to its
/// largest diagonal entry (dimensionless). Near a QP's optimum the Newton system's
/// Hessian mixes W⁻² entries over many orders of magnitude and becomes numerically
/// semidefinite; the smallest shift that restores a factor perturbs the solve least, and
/// 1e-8 is where the perturbation would start to show in the tolerances (1e-7 shipped).
const CHOLESKY_SHIFTS: [f64; 3] = [1e-12, 1e-10, 1e-8];

/// Floor of the largest diagonal entry that the shifts are relative to, so that a zero
/// matrix still gets a positive (if tiny) shift.
const SHIFT_SCALE_FLOOR: f64 = 1e-300;

/// A 2 × 2 matrix is inverted in closed form only while its determinant is at least
/// this fraction of the diagonal product (dimensionless: 1 − ρ² for correlation ρ);
/// below it the closed form cancels catastrophically and Cholesky with its shifts is used.
const MIN_RELATIVE_DET_2X2: f64 = 1e-14;

/// Iteration bound of the decompositions below (nalgebra counts the QR sweeps of all
/// blocks together): a 12 × 12 matrix converges in a few dozen; 10 000 only stops a
/// computation that will not converge (the same bound as the Schur form in
/// `mpc::terminal`).
pub const MAX_DECOMPOSITION_ITERATIONS: usize = 10_000;

/// ‖x‖₂ without overflow or underflow. Where the plain sum of squares is a normal finite
/// number this is sqrt(Σ x²) bit for bit; otherwise (a component beyond ~1e154, or all
/// below ~1e-154) the vector is scaled by max |x_k| first. NaN in gives NaN, ±∞ gives ∞.
pub fn norm(x: &[f64]) -> f64 {
    let s = x.iter().map(|v| v * v).sum::<f64>();
    if s.is_finite() && s >= f64::MIN_POSITIVE {
        return s.sqrt();
    }
    scaled_norm(x)
}

fn scaled_norm(x: &[f64]) -> f64 {
    let amax = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if amax == 0.0 || !amax.is_finite() {
        return if x.iter().any(|v| v.is_nan()) { f64::NAN } else { amax };
    }
    amax * x.iter().map(|v| (v / amax) * (v / amax)).sum::<f64>().sqrt()
}

/// Project `x` onto the ball ‖x‖ ≤ `bound` along its own direction; true when it lay
/// outside. Bit for bit `x *= bound / ‖x‖` where the plain sum of squares is a normal
/// finite number; beyond that x is rescaled by max |x_k| first, so [1e300, 1e300] lands
/// on the bound at 45°, not at 0 (non-finite x is left alone: callers reject it).
pub fn project_onto_ball(x: &mut [f64], bound: f64) -> bool {
    let s = x.iter().map(|v| v * v).sum::<f64>();
    if s.is_finite() && s >= f64::MIN_POSITIVE {
        let norm = s.sqrt();
        if norm > bound {
            let f = bound / norm;
            x.iter_mut().for_each(|v| *v *= f);
            return true;
        }
        return false;
    }
    // x = amax · y with max |y_k| = 1: ‖x‖ = amax ‖y‖ may exceed f64 (‖[MAX, MAX]‖),
    // the direction y / ‖y‖ never does
    let amax = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if amax == 0.0 || !amax.is_finite() || x.iter().any(|v| v.is_nan()) {
        return false;
    }
    let ny = x.iter().map(|v| (v / amax) * (v / amax)).sum::<f64>().sqrt();
    if !(amax * ny > bound) {
        return false;
    }
    let f = bound / ny;
    x.iter_mut().for_each(|v| *v = (*v / amax) * f);
    true
}

/// The singular values of `m`, descending (nalgebra's `singular_values`, bit for bit),
/// or `None` when `m` holds a non-finite entry or the iteration does not converge within
/// [`MAX_DECOMPOSITION_ITERATIONS`].
pub fn singular_values(m: &DMatrix<f64>) -> Option<DVector<f64>> {
    svd(m.clone(), false, false).map(|d| d.singular_values)
}

/// nalgebra's `svd(compute_u, compute_v)` (same tolerance, so the same result) with the
/// iteration bound; `None` on a non-finite entry or without convergence.
pub fn svd(m: DMatrix<f64>, compute_u: bool, compute_v: bool) -> Option<SVD<f64, nalgebra::Dyn, nalgebra::Dyn>> {
    if !m.iter().all(|x| x.is_finite()) {
        return None;
    }
    SVD::try_new(m, compute_u, compute_v, 5.0 * f64::EPSILON, MAX_DECOMPOSITION_ITERATIONS)
}

/// The eigenvalues of the symmetric matrix `m` (its lower triangle; nalgebra's
/// `symmetric_eigenvalues`, bit for bit), or `None` when `m` holds a non-finite entry or
/// the iteration does not converge within [`MAX_DECOMPOSITION_ITERATIONS`].
pub fn symmetric_eigenvalues(m: &DMatrix<f64>) -> Option<DVector<f64>> {
    if !m.iter().all(|x| x.is_finite()) {
        return None;
    }
    SymmetricEigen::try_new(m.clone(), f64::EPSILON, MAX_DECOMPOSITION_ITERATIONS).map(|e| e.eigenvalues)
}

/// In-place Cholesky of a row-major symmetric matrix (lower triangle; the diagonal holds
/// 1/L_ii for the solves): false if not PD.
pub fn cholesky(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = a[j * n + j];
        for l in 0..j {
            d -= a[j * n + l] * a[j * n + l];
        }
        if !(d > 0.0) || !d.is_finite() {
            return false;
        }
        let inv = 1.0 / d.sqrt();
        a[j * n + j] = inv;
        for i in j + 1..n {
            let mut v = a[i * n + j];
            for l in 0..j {
                v -= a[i * n + l] * a[j * n + l];
            }
            a[i * n + j] = v * inv;
        }
    }
    true
}

/// Cholesky with a fallback: when the matrix is numerically semidefinite, retry with the
/// diagonal shifts of `CHOLESKY_SHIFTS` relative to the largest diagonal entry. `tmp`
/// is scratch (it holds the original matrix afterwards).
pub fn cholesky_regularised(a: &mut [f64], n: usize, tmp: &mut Vec<f64>) -> bool {
    tmp.clear();
    tmp.extend_from_slice(a);
    if cholesky(a, n) {
        return true;
    }
    let dmax = (0..n).map(|i| tmp[i * n + i].abs()).fold(0.0, f64::max).max(SHIFT_SCALE_FLOOR);
    for rel in CHOLESKY_SHIFTS {
        a.copy_from_slice(tmp);
        for i in 0..n {
            a[i * n + i] += rel * dmax;
        }
        if cholesky(a, n) {
            return true;
        }
    }
    false
}

/// Invert a small symmetric positive definite matrix in place (closed forms for 1 × 1
/// and 2 × 2, Cholesky otherwise; `tmp` is scratch): false if it is not PD even after
/// the shifts of [`cholesky_regularised`].
pub fn invert_spd(a: &mut [f64], n: usize, tmp: &mut Vec<f64>) -> bool {
    match n {
        0 => true,
        1 if a[0] > 0.0 && a[0].is_finite() => {
            a[0] = 1.0 / a[0];
            true
        }
        2 => {
            let (p, q, r) = (a[0], 0.5 * (a[1] + a[2]), a[3]);
            let det = p * r - q * q;
            if p > 0.0 && det > MIN_RELATIVE_DET_2X2 * p * r && det.is_finite() {
                a[0] = r / det;
                a[1] = -q / det;
                a[2] = -q / det;
                a[3] = p / det;
                return true;
            }
            invert_by_cholesky(a, n, tmp)
        }
        _ => invert_by_cholesky(a, n, tmp),
    }
}

fn invert_by_cholesky(a: &mut [f64], n: usize, tmp: &mut Vec<f64>) -> bool {
    if !cholesky_regularised(a, n, tmp) {
        return false;
    }
    // tmp holds the original; reuse it for the inverse, column by column.
    tmp.clear();
    tmp.resize(n * n + n, 0.0);
    for c in 0..n {
        let col = &mut tmp[n * n..];
        col.iter_mut().for_each(|x| *x = 0.0);
        col[c] = 1.0;
        chol_solve(a, n, col);
        for r in 0..n {
            tmp[r * n + c] = tmp[n * n + r];
        }
    }
    a.copy_from_slice(&tmp[..n * n]);
    true
}

/// Solve (L Lᵀ) x = b in place, with L from [`cholesky`].
pub fn chol_solve(l: &[f64], n: usize, b: &mut [f64]) {
    for i in 0..n {
        let mut v = b[i];
        for j in 0..i {
            v -= l[i * n + j] * b[j];
        }
        b[i] = v * l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut v = b[i];
        for j in i + 1..n {
            v -= l[j * n + i] * b[j];
        }
        b[i] = v * l[i * n + i];
    }
}

/// Solve (L Lᵀ) X = B in place for an n × m row-major B, with L from [`cholesky`]: each
/// column gets the operations of [`chol_solve`] in the same order, so the result is that
/// of m calls, bit for bit, with the rows read contiguously.
pub fn chol_solve_rows(l: &[f64], n: usize, b: &mut [f64], m: usize) {
    if m == 0 {
        return;
    }
    for i in 0..n {
        let (done, rest) = b.split_at_mut(i * m);
        let bi = &mut rest[..m];
        for j in 0..i {
            let lij = l[i * n + j];
            for (v, bj) in bi.iter_mut().zip(&done[j * m..(j + 1) * m]) {
                *v -= lij * bj;
            }
        }
        let d = l[i * n + i];
        bi.iter_mut().for_each(|v| *v *= d);
    }
    for i in (0..n).rev() {
        let (head, later) = b.split_at_mut((i + 1) * m);
        let bi = &mut head[i * m..];
        for j in i + 1..n {
            let lji = l[j * n + i];
            for (v, bj) in bi.iter_mut().zip(&later[(j - i - 1) * m..(j - i) * m]) {
                *v -= lji * bj;
            }
        }
        let d = l[i * n + i];
        bi.iter_mut().for_each(|v| *v *= d);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_row_solve_equals_column_solves_bit_for_bit() {
        let mut tmp = Vec::new();
        let (n, m) = (4, 3);
        let mut l = vec![5.0, 1.0, 0.3, 0.2, 1.0, 4.0, 0.7, 0.1, 0.3, 0.7, 3.0, 0.4, 0.2, 0.1, 0.4, 2.0];
        assert!(cholesky_regularised(&mut l, n, &mut tmp));
        let b: Vec<f64> = (0..n * m).map(|k| (k as f64 * 0.37).sin() * 1e3).collect();
        let mut rows = b.clone();
        chol_solve_rows(&l, n, &mut rows, m);
        for c in 0..m {
            let mut col: Vec<f64> = (0..n).map(|r| b[r * m + c]).collect();
            chol_solve(&l, n, &mut col);
            for r in 0..n {
                assert_eq!(rows[r * m + c].to_bits(), col[r].to_bits(), "row {r} column {c}");
            }
        }
    }

    #[test]
    fn small_spd_inverses_are_inverses() {
        let mut tmp = Vec::new();
        for m in [vec![2.5], vec![4.0, 1.0, 1.0, 3.0], vec![4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0]] {
            let n = (m.len() as f64).sqrt() as usize;
            let mut inv = m.clone();
            assert!(invert_spd(&mut inv, n, &mut tmp));
            for i in 0..n {
                for j in 0..n {
                    let v: f64 = (0..n).map(|l| m[i * n + l] * inv[l * n + j]).sum();
                    assert!((v - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12, "{m:?}");
                }
            }
        }
        let mut bad = vec![1.0, 2.0, 2.0, 1.0];
        assert!(!invert_spd(&mut bad, 2, &mut tmp));
    }

    #[test]
    fn cholesky_solves_a_spd_system() {
        let mut a = vec![4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0];
        let orig = a.clone();
        assert!(cholesky(&mut a, 3));
        let mut b = vec![1.0, 2.0, 3.0];
        chol_solve(&a, 3, &mut b);
        for i in 0..3 {
            let v: f64 = (0..3).map(|j| orig[i * 3 + j] * b[j]).sum();
            assert!((v - [1.0, 2.0, 3.0][i]).abs() < 1e-12);
        }
        let mut bad = vec![1.0, 2.0, 2.0, 1.0];
        assert!(!cholesky(&mut bad, 2));
    }

    #[test]
    fn a_semidefinite_matrix_factors_after_a_shift() {
        // rank one: plain Cholesky fails on the second pivot, a relative shift rescues it
        let mut a = vec![1.0, 1.0, 1.0, 1.0];
        let mut plain = a.clone();
        assert!(!cholesky(&mut plain, 2));
        let mut tmp = Vec::new();
        assert!(cholesky_regularised(&mut a, 2, &mut tmp));
        let mut b = vec![1.0, 1.0];
        chol_solve(&a, 2, &mut b);
        // x solves the shifted system; along the range of A it is the exact solution
        let residual = (b[0] + b[1] - 1.0).abs();
        assert!(b.iter().all(|v| v.is_finite()) && residual < 1e-6, "{b:?}");
    }

    #[test]
    fn norms_do_not_overflow_or_underflow_and_match_the_plain_formula_elsewhere() {
        assert_eq!(norm(&[3.0, 4.0]), 5.0);
        let plain = |x: &[f64]| x.iter().map(|v| v * v).sum::<f64>().sqrt();
        for x in [[0.1, -2.3, 7.7], [1e150, 1e-3, -4.0], [1e-150, 2e-150, 0.0]] {
            assert_eq!(norm(&x).to_bits(), plain(&x).to_bits(), "{x:?}");
        }
        let big = norm(&[1e300, 1e300]);
        assert!((big / (1e300 * std::f64::consts::SQRT_2) - 1.0).abs() < 1e-15, "{big}");
        let tiny = norm(&[3e-300, 4e-300]);
        assert!((tiny / 5e-300 - 1.0).abs() < 1e-15, "{tiny}");
        assert_eq!(norm(&[0.0, -0.0]), 0.0);
        assert!(norm(&[f64::NAN, 1e300]).is_nan());
        assert_eq!(norm(&[f64::INFINITY, 1.0]), f64::INFINITY);
        assert_eq!(norm(&[f64::MAX, f64::MAX]), f64::INFINITY);
    }

    #[test]
    fn projection_saturates_huge_inputs_along_their_direction() {
        let b = 8.0 * std::f64::consts::SQRT_2;
        let mut u = [1e300, 1e300];
        assert!(project_onto_ball(&mut u, b));
        assert!((u[0] - 8.0).abs() < 1e-12 && (u[1] - 8.0).abs() < 1e-12, "{u:?}");
        let mut u = [-f64::MAX, 0.0, f64::MAX];
        assert!(project_onto_ball(&mut u, 2.0));
        assert!((norm(&u) - 2.0).abs() < 1e-12 && u[0] < 0.0 && u[1] == 0.0 && u[2] > 0.0, "{u:?}");
        // inside the ball: untouched; outside at ordinary sizes: x · (bound / ‖x‖)
        let mut u = [1.0, 2.0];
        assert!(!project_onto_ball(&mut u, 3.0) && u == [1.0, 2.0]);
        let mut u = [30.0, 40.0];
        let f = 5.0 / 50.0;
        assert!(project_onto_ball(&mut u, 5.0) && u == [30.0 * f, 40.0 * f]);
    }

    #[test]
    fn bounded_decompositions_refuse_non_finite_matrices() {
        let m = DMatrix::from_row_slice(2, 2, &[2.0, 1.0, 1.0, 3.0]);
        assert_eq!(singular_values(&m).unwrap(), m.singular_values());
        assert_eq!(symmetric_eigenvalues(&m).unwrap(), m.symmetric_eigenvalues());
        let bad = DMatrix::from_row_slice(2, 2, &[f64::NAN, 1.0, 1.0, 3.0]);
        assert!(singular_values(&bad).is_none() && symmetric_eigenvalues(&bad).is_none());
        let inf = DMatrix::from_row_slice(2, 2, &[f64::INFINITY, 1.0, 1.0, 3.0]);
        assert!(svd(inf, true, true).is_none());
    }
}
