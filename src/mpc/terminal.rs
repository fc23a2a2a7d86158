//! Terminal ingredients (Assumptions psi–psi_omega, Remark aux_control_stabilizability):
//! the equilibrium input at the goal, the discrete-time linearisation of the RK4
//! prediction model there, its stabilizability, and — when it is stabilizable — the
//! discrete LQR (DARE solved by fixed-point iteration) giving P and κ(e) = u_eq + K e.

use nalgebra::DMatrix;

use super::discretize::rk4_step_with_jacobians;
use crate::dynamics::Dynamics;

/// The linearisation z⁺ ≈ A z + B u of the sampled model at (z_goal, u_eq).
#[derive(Clone, Debug)]
pub struct GoalLinearisation {
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    /// u_eq with f(z_goal, u_eq) = 0 (zero for the unicycle, gravity compensation for a rigid body).
    pub u_eq: Vec<f64>,
    /// rank of [B, AB, …, A^{n−1}B].
    pub controllability_rank: usize,
}

/// Result of the DARE, or why there is none.
#[derive(Clone, Debug)]
pub enum Lqr {
    Stabilizing {
        /// DARE solution (discrete cost weights Q·h, R·h, consistent with the FHOCP).
        p: DMatrix<f64>,
        /// u = u_eq + K e.
        k: DMatrix<f64>,
        /// Spectral radius of A + BK (< 1).
        spectral_radius: f64,
        iterations: usize,
    },
    NotStabilizable {
        reason: String,
    },
}

/// u_eq solving f(z, u) = 0 in least squares (f is affine in u for every model here);
/// `None` when the residual is not zero (the goal is not an equilibrium).
pub fn equilibrium_input(model: &dyn Dynamics, z_goal: &[f64]) -> Option<Vec<f64>> {
    let n = model.n_state();
    let m = model.n_input();
    let u0 = vec![0.0; m];
    let mut f0 = vec![0.0; n];
    model.f(z_goal, &u0, &mut f0);
    let mut a = vec![0.0; n * n];
    let mut b = vec![0.0; n * m];
    model.jacobians(z_goal, &u0, &mut a, &mut b);
    let bm = DMatrix::from_row_slice(n, m, &b);
    let rhs = -DMatrix::from_column_slice(n, 1, &f0);
    let svd = crate::linalg::svd(bm, true, true)?;
    let u = svd.solve(&rhs, 1e-12).ok()?;
    let mut f = vec![0.0; n];
    let uv: Vec<f64> = u.iter().copied().collect();
    model.f(z_goal, &uv, &mut f);
    if f.iter().map(|x| x.abs()).fold(0.0, f64::max) > 1e-9 {
        return None;
    }
    Some(uv)
}

/// Discrete linearisation of M RK4 sub-steps of length h / M at (z_goal, u_eq).
pub fn linearise_at_goal(
    model: &dyn Dynamics,
    z_goal: &[f64],
    u_eq: &[f64],
    h: f64,
    substeps: usize,
) -> GoalLinearisation {
    let n = model.n_state();
    let m = model.n_input();
    let dt = h / substeps as f64;
    let mut z = z_goal.to_vec();
    let mut a = DMatrix::<f64>::identity(n, n);
    let mut b = DMatrix::<f64>::zeros(n, m);
    let (mut out, mut pz, mut pu) = (vec![0.0; n], vec![0.0; n * n], vec![0.0; n * m]);
    for _ in 0..substeps {
        rk4_step_with_jacobians(model, &z, u_eq, None, dt, &mut out, &mut pz, &mut pu);
        let phz = DMatrix::from_row_slice(n, n, &pz);
        let phu = DMatrix::from_row_slice(n, m, &pu);
        b = &phz * &b + phu;
        a = &phz * &a;
        z.copy_from_slice(&out);
    }
    let mut ctrb = DMatrix::<f64>::zeros(n, n * m);
    let mut blk = b.clone();
    for i in 0..n {
        ctrb.view_mut((0, i * m), (n, m)).copy_from(&blk);
        blk = &a * &blk;
    }
    // rank 0 when the SVD has no answer (a non-finite linearisation: the design refuses it)
    let controllability_rank = match crate::linalg::singular_values(&ctrb) {
        Some(sv) => {
            let smax = sv.max();
            sv.iter().filter(|s| **s > 1e-9 * smax.max(1e-300)).count()
        }
        None => 0,
    };
    GoalLinearisation { a, b, u_eq: u_eq.to_vec(), controllability_rank }
}

/// The spectral radius of a square matrix: from the real Schur form with a bounded
/// number of QR sweeps (nalgebra's `complex_eigenvalues` iterates without limit and did
/// not return for the closed loop of a hovering rigid body), else by Gelfand's formula
/// ρ(M) = lim ‖M^k‖^(1/k) with k = 2^40 reached by repeated squaring (rescaled at each
/// squaring so nothing overflows).
pub fn spectral_radius(m: &DMatrix<f64>) -> f64 {
    if let Some(schur) = nalgebra::linalg::Schur::try_new(m.clone(), f64::EPSILON, 10_000) {
        return schur.complex_eigenvalues().iter().map(|c| c.norm()).fold(0.0, f64::max);
    }
    // log ρ ≈ (log ‖M^k‖) / k; track M^k / s_k with log s_k accumulated.
    let mut p = m.clone();
    let mut log_scale = 0.0;
    let mut k = 1.0f64;
    for _ in 0..40 {
        let norm = p.norm();
        if norm == 0.0 || !norm.is_finite() {
            return if norm == 0.0 { 0.0 } else { f64::INFINITY };
        }
        p /= norm;
        log_scale += norm.ln();
        p = &p * &p;
        log_scale *= 2.0;
        k *= 2.0;
    }
    ((log_scale + p.norm().ln()) / k).exp()
}

/// A mode of A with |λ| ≥ 1 that B cannot reach (the PBH test: rank [A − λI, B] < n),
/// as (λ, that rank); None when (A, B) is stabilizable (or A's eigenvalues are not
/// available, when the DARE iteration decides).
pub fn unstabilizable_mode(a: &DMatrix<f64>, b: &DMatrix<f64>) -> Option<(nalgebra::Complex<f64>, usize)> {
    use nalgebra::Complex;
    let n = a.nrows();
    let schur = nalgebra::linalg::Schur::try_new(a.clone(), f64::EPSILON, 10_000)?;
    let scale = a.norm().max(b.norm()).max(1.0);
    for lambda in schur.complex_eigenvalues().iter() {
        if lambda.norm() < 1.0 - 1e-9 {
            continue;
        }
        let mut m = DMatrix::<Complex<f64>>::zeros(n, n + b.ncols());
        for i in 0..n {
            for j in 0..n {
                m[(i, j)] = Complex::new(a[(i, j)], 0.0) - if i == j { *lambda } else { Complex::new(0.0, 0.0) };
            }
            for j in 0..b.ncols() {
                m[(i, n + j)] = Complex::new(b[(i, j)], 0.0);
            }
        }
        // bounded like the Schur form above (the same tolerance as nalgebra's `svd`)
        let svd = nalgebra::linalg::SVD::try_new(
            m,
            false,
            false,
            5.0 * f64::EPSILON,
            crate::linalg::MAX_DECOMPOSITION_ITERATIONS,
        )?;
        let rank = svd.singular_values.iter().filter(|&&s| s > 1e-9 * scale).count();
        if rank < n {
            return Some((*lambda, rank));
        }
    }
    None
}

/// Discrete LQR by DARE iteration P ← Q + AᵀPA − AᵀPB(R + BᵀPB)⁻¹BᵀPA, after the PBH
/// test (an unreachable mode with |λ| ≥ 1 ends it at once: the iteration would only
/// grow P for its 20,000 steps).
pub fn discrete_lqr(lin: &GoalLinearisation, q: &DMatrix<f64>, r: &DMatrix<f64>) -> Lqr {
    let (a, b) = (&lin.a, &lin.b);
    if let Some((lambda, rank)) = unstabilizable_mode(a, b) {
        return Lqr::NotStabilizable {
            reason: format!(
                "the linearisation at the goal is not stabilizable: its mode λ = {:.6}{:+.6}i (|λ| = {:.6} >= 1) is \
                 uncontrollable (PBH rank of [A − λI, B] is {rank} of {}; controllability rank {})",
                lambda.re,
                lambda.im,
                lambda.norm(),
                a.nrows(),
                lin.controllability_rank
            ),
        };
    }
    let mut p = q.clone();
    let at = a.transpose();
    let bt = b.transpose();
    for it in 1..=20_000 {
        crate::interrupt::checkpoint();
        let s = r + &bt * &p * b;
        let Some(s_inv) = s.clone().try_inverse() else {
            return Lqr::NotStabilizable { reason: "R + BᵀPB became singular in the DARE iteration".into() };
        };
        let next = q + &at * &p * a - &at * &p * b * &s_inv * &bt * &p * a;
        let next = (&next + next.transpose()) * 0.5;
        let change = (&next - &p).norm() / next.norm().max(1e-300);
        p = next;
        if !p.iter().all(|x| x.is_finite()) || p.norm() > 1e12 {
            break;
        }
        if change < 1e-12 {
            let s_inv = (r + &bt * &p * b).try_inverse().unwrap_or_else(|| DMatrix::zeros(b.ncols(), b.ncols()));
            let k = -(s_inv * &bt * &p * a);
            let closed = a + b * &k;
            let spectral_radius = spectral_radius(&closed);
            if spectral_radius < 1.0 - 1e-9 {
                return Lqr::Stabilizing { p, k, spectral_radius, iterations: it };
            }
            return Lqr::NotStabilizable {
                reason: format!("the DARE converged but A + BK has spectral radius {spectral_radius:.6} >= 1"),
            };
        }
    }
    let n = lin.a.nrows();
    Lqr::NotStabilizable {
        reason: format!(
            "the linearisation at the goal is not stabilizable: the DARE iteration diverges (controllability rank {} of {n}; \
             an uncontrollable mode with |λ| = 1 remains)",
            lin.controllability_rank
        ),
    }
}

#[cfg(test)]
mod tests {

    #[test]
    fn spectral_radius_matches_known_spectra() {
        // rotation by 30 degrees scaled by 0.9: eigenvalues 0.9 e^{±iπ/6}
        let (c, s) = (0.9 * (std::f64::consts::PI / 6.0).cos(), 0.9 * (std::f64::consts::PI / 6.0).sin());
        let m = DMatrix::from_row_slice(2, 2, &[c, -s, s, c]);
        assert!((super::spectral_radius(&m) - 0.9).abs() < 1e-12);
        // a Jordan block with eigenvalue 0.5 (non-normal: ‖M‖ > ρ)
        let j = DMatrix::from_row_slice(2, 2, &[0.5, 10.0, 0.0, 0.5]);
        assert!((super::spectral_radius(&j) - 0.5).abs() < 1e-9);
    }

    use super::*;
    use crate::dynamics::{RigidBody, Unicycle};

    #[test]
    fn pbh_test_finds_the_unreachable_unstable_modes_only() {
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        // the mode 2 is unstable and B cannot reach it
        let a = DMatrix::from_row_slice(2, 2, &[2.0, 0.0, 0.0, 0.5]);
        let (lambda, rank) = unstabilizable_mode(&a, &b).expect("not stabilizable");
        assert!((lambda.norm() - 2.0).abs() < 1e-12 && rank == 1, "{lambda} {rank}");
        // the unreachable mode 0.5 is stable, the unstable mode 2 reachable: stabilizable
        let a = DMatrix::from_row_slice(2, 2, &[0.5, 0.0, 0.0, 2.0]);
        assert!(unstabilizable_mode(&a, &b).is_none());
        // the unicycle at rest: A = I, B reaches 2 of 3 directions (λ = 1 on the circle)
        let lin = linearise_at_goal(&Unicycle, &[6.0, 3.5, 0.0], &[0.0, 0.0], 0.1, 4);
        let (lambda, rank) = unstabilizable_mode(&lin.a, &lin.b).expect("not stabilizable");
        assert!((lambda.norm() - 1.0).abs() < 1e-9 && rank == 2, "{lambda} {rank}");
    }

    #[test]
    fn unicycle_at_goal_is_not_stabilizable_rigid_body_is() {
        let u = Unicycle;
        let ueq = equilibrium_input(&u, &[6.0, 3.5, 0.0]).unwrap();
        assert_eq!(ueq, vec![0.0, 0.0]);
        let lin = linearise_at_goal(&u, &[6.0, 3.5, 0.0], &ueq, 0.1, 4);
        assert_eq!(lin.controllability_rank, 2);
        let q = DMatrix::identity(3, 3) * 0.1;
        let r = DMatrix::identity(2, 2) * 0.001;
        assert!(matches!(discrete_lqr(&lin, &q, &r), Lqr::NotStabilizable { .. }));

        let mut rb = RigidBody::solid_sphere(1.0, 0.5);
        rb.gravity = [0.0, 0.0, -9.81];
        let goal = [1.0, 2.0, 3.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let ueq = equilibrium_input(&rb, &goal).unwrap();
        assert!((ueq[2] - 9.81).abs() < 1e-9);
        let lin = linearise_at_goal(&rb, &goal, &ueq, 0.1, 3);
        assert_eq!(lin.controllability_rank, 12);
        let q = DMatrix::identity(12, 12) * 0.1;
        let r = DMatrix::identity(6, 6) * 0.001;
        match discrete_lqr(&lin, &q, &r) {
            Lqr::Stabilizing { spectral_radius, .. } => assert!(spectral_radius < 1.0),
            other => panic!("{other:?}"),
        }
    }
}
