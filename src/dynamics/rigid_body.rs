//! The paper's second-order Lagrangian rigid body (eq. system):
//!   ẋ = J(q) v,   v̇ = M⁻¹(−C v − g + u) + w̃
//! with x = [p; φ θ ψ] (ZYX Euler angles), v = [ṗ; ω] where ω is the body rate that
//! J_q maps to Euler rates, u = [f; τ] (world-frame force, body-frame torque).
//! M = diag(m I₃, I_b) with principal inertia I_b, C v = [0; ω × I_b ω], g = [−m g_vec; 0].
//! State z = [p(3), q(3), ṗ(3), ω(3)]; the disturbance w̃ (6) enters v̇.

use super::Dynamics;

#[derive(Clone, Debug, PartialEq)]
pub struct RigidBody {
    /// Mass m [kg].
    pub mass: f64,
    /// Principal moments of inertia [kg m²] in the body frame.
    pub inertia: [f64; 3],
    /// Gravitational acceleration [m/s²] in the world frame (zero: no gravity).
    pub gravity: [f64; 3],
}

impl RigidBody {
    /// A solid sphere of radius `r` and mass `m`: I = 2/5 m r².
    pub fn solid_sphere(mass: f64, radius: f64) -> Self {
        let i = 0.4 * mass * radius * radius;
        RigidBody { mass, inertia: [i, i, i], gravity: [0.0; 3] }
    }
}

/// J_q(φ, θ): body rates → ZYX Euler-angle rates.
pub fn euler_rate_matrix(phi: f64, theta: f64) -> [[f64; 3]; 3] {
    let (sp, cp) = phi.sin_cos();
    let (st, ct) = theta.sin_cos();
    let tt = st / ct;
    [[1.0, sp * tt, cp * tt], [0.0, cp, -sp], [0.0, sp / ct, cp / ct]]
}

impl Dynamics for RigidBody {
    fn name(&self) -> &'static str {
        "rigid_body"
    }

    /// Brake: the hold input (gravity compensation) minus b = [m ṗ; I_b ω] / h, the
    /// force and torque that stop the body within the interval (gyroscopic coupling
    /// aside), with b shortened to the bound ū where it is longer; the result projected
    /// onto ‖u‖ ≤ ū. The hold input alone at rest or when the velocities are not finite.
    /// Held over an interval it decelerates at the bound until the body can stop, and
    /// then stops it instead of reversing it.
    fn safe_stop_input(&self, state: &[f64], hold: &[f64], input_bound: f64, h: f64, u: &mut [f64]) {
        u.copy_from_slice(hold);
        let mut b = [0.0; 6];
        for i in 0..3 {
            b[i] = self.mass * state[6 + i] / h;
            b[3 + i] = self.inertia[i] * state[9 + i] / h;
        }
        let size = crate::linalg::norm(&b);
        if size.is_finite() && size > 0.0 {
            let scale = if size > input_bound { input_bound / size } else { 1.0 };
            for (x, bi) in u.iter_mut().zip(&b) {
                *x -= scale * bi;
            }
        }
        if !u.iter().all(|x| x.is_finite()) {
            u.iter_mut().for_each(|x| *x = 0.0);
        }
        crate::linalg::project_onto_ball(u, input_bound);
    }
    fn n_state(&self) -> usize {
        12
    }
    fn n_input(&self) -> usize {
        6
    }
    fn planar(&self) -> bool {
        false
    }
    fn state_names(&self) -> &'static [&'static str] {
        &["px", "py", "pz", "phi", "theta", "psi", "vx", "vy", "vz", "wx", "wy", "wz"]
    }
    fn input_names(&self) -> &'static [&'static str] {
        &["fx", "fy", "fz", "tx", "ty", "tz"]
    }
    fn f(&self, z: &[f64], u: &[f64], dz: &mut [f64]) {
        let jq = euler_rate_matrix(z[3], z[4]);
        let w = [z[9], z[10], z[11]];
        for i in 0..3 {
            dz[i] = z[6 + i];
            dz[3 + i] = jq[i][0] * w[0] + jq[i][1] * w[1] + jq[i][2] * w[2];
            dz[6 + i] = u[i] / self.mass + self.gravity[i];
        }
        let iw = [self.inertia[0] * w[0], self.inertia[1] * w[1], self.inertia[2] * w[2]];
        let gyro = cross(w, iw);
        for i in 0..3 {
            dz[9 + i] = (u[3 + i] - gyro[i]) / self.inertia[i];
        }
    }
    fn jacobians(&self, z: &[f64], _u: &[f64], a: &mut [f64], b: &mut [f64]) {
        const N: usize = 12;
        a.iter_mut().for_each(|x| *x = 0.0);
        b.iter_mut().for_each(|x| *x = 0.0);
        let (phi, theta) = (z[3], z[4]);
        let (sp, cp) = phi.sin_cos();
        let (st, ct) = theta.sin_cos();
        let tt = st / ct;
        let w = [z[9], z[10], z[11]];
        // ṗ = v_lin
        for i in 0..3 {
            a[i * N + 6 + i] = 1.0;
        }
        // q̇ = J_q(φ, θ) ω
        let jq = euler_rate_matrix(phi, theta);
        let d_dphi = [[0.0, cp * tt, -sp * tt], [0.0, -sp, -cp], [0.0, cp / ct, -sp / ct]];
        let sec2 = 1.0 / (ct * ct);
        let d_dtheta = [[0.0, sp * sec2, cp * sec2], [0.0, 0.0, 0.0], [0.0, sp * tt / ct, cp * tt / ct]];
        for i in 0..3 {
            let row = 3 + i;
            a[row * N + 3] = d_dphi[i][0] * w[0] + d_dphi[i][1] * w[1] + d_dphi[i][2] * w[2];
            a[row * N + 4] = d_dtheta[i][0] * w[0] + d_dtheta[i][1] * w[1] + d_dtheta[i][2] * w[2];
            for j in 0..3 {
                a[row * N + 9 + j] = jq[i][j];
            }
        }
        // ω̇ = I⁻¹(τ − ω × Iω): ∂/∂ω = −I⁻¹ (skew(ω) I − skew(Iω))
        let inn = self.inertia;
        let iw = [inn[0] * w[0], inn[1] * w[1], inn[2] * w[2]];
        let sw = skew(w);
        let siw = skew(iw);
        for i in 0..3 {
            for j in 0..3 {
                let d = sw[i][j] * inn[j] - siw[i][j];
                a[(9 + i) * N + 9 + j] = -d / inn[i];
            }
        }
        // inputs
        for i in 0..3 {
            b[(6 + i) * 6 + i] = 1.0 / self.mass;
            b[(9 + i) * 6 + 3 + i] = 1.0 / inn[i];
        }
    }
    fn position_indices(&self) -> &'static [usize] {
        &[0, 1, 2]
    }
    /// ṗ (world frame).
    fn velocity_indices(&self) -> Option<&'static [usize]> {
        Some(&[6, 7, 8])
    }
    fn wrapped_angle_indices(&self) -> &'static [usize] {
        // φ and ψ wrap; θ lives in (−π/2, π/2) by Problem 1 spec. 6.
        &[3, 5]
    }
    fn pitch_index(&self) -> Option<usize> {
        Some(4)
    }
    fn disturbance_dim(&self) -> usize {
        6
    }
    fn disturbance_offset(&self) -> usize {
        6
    }
}

pub fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn skew(a: [f64; 3]) -> [[f64; 3]; 3] {
    [[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]]
}

/// Rotation matrix R = Rz(ψ) Ry(θ) Rx(φ) (body → world) of ZYX Euler angles.
pub fn rotation_from_euler(phi: f64, theta: f64, psi: f64) -> [[f64; 3]; 3] {
    let (sp, cp) = phi.sin_cos();
    let (st, ct) = theta.sin_cos();
    let (ss, cs) = psi.sin_cos();
    [
        [cs * ct, cs * st * sp - ss * cp, cs * st * cp + ss * sp],
        [ss * ct, ss * st * sp + cs * cp, ss * st * cp - cs * sp],
        [-st, ct * sp, ct * cp],
    ]
}

/// ZYX Euler angles (φ, θ, ψ) of a unit quaternion (w, x, y, z).
pub fn euler_from_quaternion(w: f64, x: f64, y: f64, z: f64) -> [f64; 3] {
    let sinp = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0);
    let theta = sinp.asin();
    let phi = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
    let psi = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    [phi, theta, psi]
}

/// Unit quaternion (w, x, y, z) of ZYX Euler angles.
pub fn quaternion_from_euler(phi: f64, theta: f64, psi: f64) -> [f64; 4] {
    let (sr, cr) = (0.5 * phi).sin_cos();
    let (sp, cp) = (0.5 * theta).sin_cos();
    let (sy, cy) = (0.5 * psi).sin_cos();
    [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::test_util::jacobian_fd_error;

    #[test]
    fn analytic_jacobians_match_finite_differences() {
        let m = RigidBody { mass: 1.3, inertia: [0.1, 0.2, 0.35], gravity: [0.0, 0.0, -9.81] };
        let z = [0.3, -1.0, 2.0, 0.4, -0.6, 2.5, 0.1, 0.2, -0.3, 0.7, -1.1, 0.4];
        let u = [1.0, -2.0, 0.5, 0.3, -0.2, 0.1];
        assert!(jacobian_fd_error(&m, &z, &u) < 1e-6);
    }

    #[test]
    fn euler_quaternion_round_trip_and_rotation_agree() {
        for &(p, t, s) in &[(0.3, -0.4, 2.0), (-2.5, 1.2, -0.7), (0.0, 0.0, 3.0)] {
            let q = quaternion_from_euler(p, t, s);
            let e = euler_from_quaternion(q[0], q[1], q[2], q[3]);
            assert!((e[0] - p).abs() < 1e-12 && (e[1] - t).abs() < 1e-12 && (e[2] - s).abs() < 1e-12);
            // quaternion rotation of e_x equals the first column of R
            let r = rotation_from_euler(p, t, s);
            let (w, x, y, z) = (q[0], q[1], q[2], q[3]);
            let col0 = [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)];
            for i in 0..3 {
                assert!((col0[i] - r[i][0]).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn euler_rates_match_rotation_derivative() {
        // Ṙ = R skew(ω_body) ⇒ finite-difference R along q̇ = J_q ω must match.
        let q = [0.3, -0.5, 1.1];
        let w = [0.4, -0.7, 0.2];
        let jq = euler_rate_matrix(q[0], q[1]);
        let qd: Vec<f64> = (0..3).map(|i| jq[i][0] * w[0] + jq[i][1] * w[1] + jq[i][2] * w[2]).collect();
        let h = 1e-6;
        let rp = rotation_from_euler(q[0] + h * qd[0], q[1] + h * qd[1], q[2] + h * qd[2]);
        let rm = rotation_from_euler(q[0] - h * qd[0], q[1] - h * qd[1], q[2] - h * qd[2]);
        let r = rotation_from_euler(q[0], q[1], q[2]);
        let s = skew(w);
        for i in 0..3 {
            for j in 0..3 {
                let fd = (rp[i][j] - rm[i][j]) / (2.0 * h);
                let an: f64 = (0..3).map(|k| r[i][k] * s[k][j]).sum();
                assert!((fd - an).abs() < 1e-7, "{i}{j}: {fd} vs {an}");
            }
        }
    }
}
