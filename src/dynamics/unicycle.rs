//! The paper's section 5 unicycle: ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω.
//! State z = [x, y, θ], input u = [v, ω]; the disturbance enters all three state
//! derivatives (the paper's w(t)·[1, 1, 1]).

use super::{rk4_step, wrap_angle, Dynamics};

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
    /// |v| ≤ ‖u‖ ≤ ū: the speed is an input component.
    fn speed_bound(&self, input_bound: f64) -> Option<f64> {
        Some(input_bound)
    }
    /// v.
    fn speed_input(&self) -> Option<usize> {
        Some(0)
    }
    /// v ∈ ±{0.02, 0.1, 0.2}·ū with ω ∈ {0, ±0.4, ±0.8}·ū (‖u‖ ≤ 0.83 ū): forwards and
    /// backwards, straight and turning, so that one of them moves a standing unicycle away
    /// from a constraint its heading is tangent to (at v ≈ 0 the linearisation cannot see
    /// that). The slow ones (0.02 ū: 2.3 cm per interval on the paper scenario) serve an
    /// agent wedged between an obstacle and a neighbour, where the others overshoot.
    fn escape_input(&self, k: usize, input_bound: f64, u: &mut [f64]) -> bool {
        const V: [f64; 6] = [-0.2, -0.1, -0.02, 0.02, 0.1, 0.2];
        const W: [f64; 5] = [-0.8, -0.4, 0.0, 0.4, 0.8];
        if k >= V.len() * W.len() {
            return false;
        }
        u[0] = V[k / W.len()] * input_bound;
        u[1] = W[k % W.len()] * input_bound;
        true
    }
    /// Same inputs, so both trajectories have the same v (|v| ≤ ū): the heading error
    /// obeys |Δθ̇| = |w_θ| ≤ w̄, so |Δθ(s)| ≤ w̄s; the position error obeys
    /// ‖Δṗ‖ ≤ |v|·‖(cos θ', sin θ') − (cos θ, sin θ)‖ + ‖w_p‖ ≤ ū|Δθ| + w̄ (the chord
    /// 2|sin(Δθ/2)| ≤ |Δθ|), so ‖Δp(s)‖ ≤ w̄s + ūw̄s²/2.
    fn deviation_bound(&self, disturbance_bound: f64, input_bound: f64) -> Option<[f64; 2]> {
        Some([disturbance_bound, 0.5 * input_bound * disturbance_bound])
    }
    /// Turn towards the goal and go: linearised at v ≈ 0 the position is insensitive to
    /// the heading, so an SCP started from a standing candidate cannot see a turn. Per
    /// interval, ω turns the heading to the goal bearing within the interval and
    /// v = min(dist/h, ū) scaled by cos(heading error); near the goal (5 cm) it turns
    /// to the goal heading.
    fn goal_directed_inputs(
        &self,
        state: &[f64],
        goal: &[f64],
        input_bound: f64,
        sample_period: f64,
        substeps: usize,
        inputs: &mut [f64],
    ) -> bool {
        let h = sample_period;
        let ub = input_bound;
        let dt_sub = sample_period / substeps as f64;
        let mut z = [state[0], state[1], state[2]];
        let mut next = [0.0; 3];
        for k in 0..inputs.len() / 2 {
            let (dx, dy) = (goal[0] - z[0], goal[1] - z[1]);
            let dist = (dx * dx + dy * dy).sqrt();
            let (mut v, mut w) = if dist < 0.05 {
                (0.0, wrap_angle(goal[2] - z[2]) / h)
            } else {
                let herr = wrap_angle(dy.atan2(dx) - z[2]);
                ((dist / h).min(ub) * herr.cos().max(0.0), herr / h)
            };
            let norm = (v * v + w * w).sqrt();
            if norm > ub {
                v *= ub / norm;
                w *= ub / norm;
            }
            inputs[2 * k] = v;
            inputs[2 * k + 1] = w;
            for _ in 0..substeps {
                rk4_step(self, &z, &[v, w], None, dt_sub, &mut next);
                z = next;
            }
        }
        true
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

    #[test]
    fn goal_directed_inputs_stay_in_the_input_ball_and_approach_the_goal() {
        let m = Unicycle;
        let (z0, goal, ub, h, sub) = ([0.0, 0.0, 0.0], [0.0, 3.0, 0.0], 2.0, 0.1, 5);
        let mut u = vec![0.0; 10 * 2];
        assert!(m.goal_directed_inputs(&z0, &goal, ub, h, sub, &mut u));
        let mut z = z0;
        let mut next = [0.0; 3];
        for uk in u.chunks(2) {
            assert!((uk[0] * uk[0] + uk[1] * uk[1]).sqrt() <= ub * (1.0 + 1e-12));
            for _ in 0..sub {
                rk4_step(&m, &z, uk, None, h / sub as f64, &mut next);
                z = next;
            }
        }
        let dist = ((z[0] - goal[0]).powi(2) + (z[1] - goal[1]).powi(2)).sqrt();
        assert!(dist < 2.5, "ends {dist} m from the goal, 3 m at the start");
        assert_eq!(m.speed_bound(ub), Some(ub));
    }
}
