//! The paper's section 5 unicycle: ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω.
//! State z = [x, y, θ], input u = [v, ω]; the disturbance enters all three state
//! derivatives (the paper's w(t)·[1, 1, 1]).

use super::Dynamics;

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Unicycle;

impl Dynamics for Unicycle {
    fn name(&self) -> &'static str {
        "unicycle"
    }
    fn n_state(&self) -> usize {
        3
    }
    fn n_input(&self) -> usize {
        2
    }
    fn planar(&self) -> bool {
        true
    }
    fn state_names(&self) -> &'static [&'static str] {
        &["x", "y", "theta"]
    }
    fn input_names(&self) -> &'static [&'static str] {
        &["v", "omega"]
    }
    fn f(&self, z: &[f64], u: &[f64], dz: &mut [f64]) {
        let (s, c) = z[2].sin_cos();
        dz[0] = u[0] * c;
        dz[1] = u[0] * s;
        dz[2] = u[1];
    }
    fn jacobians(&self, z: &[f64], u: &[f64], a: &mut [f64], b: &mut [f64]) {
        let (s, c) = z[2].sin_cos();
        a.iter_mut().for_each(|x| *x = 0.0);
        b.iter_mut().for_each(|x| *x = 0.0);
        a[2] = -u[0] * s; // ∂ẋ/∂θ
        a[3 + 2] = u[0] * c; // ∂ẏ/∂θ
        b[0] = c; // ∂ẋ/∂v
        b[2] = s; // ∂ẏ/∂v
        b[2 * 2 + 1] = 1.0; // ∂θ̇/∂ω
    }
    fn position_indices(&self) -> &'static [usize] {
        &[0, 1]
    }
    fn wrapped_angle_indices(&self) -> &'static [usize] {
        &[2]
    }
    fn pitch_index(&self) -> Option<usize> {
        None
    }
    fn disturbance_dim(&self) -> usize {
        3
    }
    fn disturbance_offset(&self) -> usize {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::test_util::jacobian_fd_error;

    #[test]
    fn analytic_jacobians_match_finite_differences() {
        let m = Unicycle;
        for (z, u) in [([0.1, -2.0, 0.7], [3.0, -1.2]), ([5.0, 1.0, -2.9], [-0.5, 4.0])] {
            assert!(jacobian_fd_error(&m, &z, &u) < 1e-7);
        }
    }
}
