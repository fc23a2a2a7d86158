//! Nominal dynamics models f(z, u) of the paper, with analytic Jacobians.
//!
//! One file per model; adding a model is adding a file, one `mod` line and one arm in
//! [`DynamicsModel`]. The same trait serves the world (plant-vs-model checks, state
//! conversion) and the MPC (prediction and linearisation).

pub mod rigid_body;
pub mod unicycle;

pub use rigid_body::RigidBody;
pub use unicycle::Unicycle;

/// Largest state / input dimension of any model (stack buffers use it).
pub const MAX_STATE: usize = 12;
pub const MAX_INPUT: usize = 6;

/// A continuous-time nominal model ż = f(z, u) in the paper's coordinates.
///
/// Matrices are dense row-major slices: `a` is n_state × n_state, `b` is
/// n_state × n_input.
pub trait Dynamics: Send + Sync + std::fmt::Debug {
    /// Registry name used in configs (`dynamics.model`).
    fn name(&self) -> &'static str;
    fn n_state(&self) -> usize;
    fn n_input(&self) -> usize;
    /// True when the model lives in the plane z = 0 (positions have z = 0).
    fn planar(&self) -> bool;
    /// Names of the state components, in order (CSV headers, plots).
    fn state_names(&self) -> &'static [&'static str];
    /// Names of the input components, in order.
    fn input_names(&self) -> &'static [&'static str];
    /// ż = f(z, u).
    fn f(&self, z: &[f64], u: &[f64], dz: &mut [f64]);
    /// ∂f/∂z and ∂f/∂u at (z, u).
    fn jacobians(&self, z: &[f64], u: &[f64], a: &mut [f64], b: &mut [f64]);
    /// Indices of the position components p (2 for planar models, 3 otherwise).
    fn position_indices(&self) -> &'static [usize];
    /// Indices of angle components that are wrapped to (−π, π] in errors.
    fn wrapped_angle_indices(&self) -> &'static [usize];
    /// Index of the pitch θ whose |θ| < π/2 keeps J(q) well defined, if the model has one.
    fn pitch_index(&self) -> Option<usize>;
    /// Dimension of the additive disturbance, and where it enters ż.
    /// The disturbance vector w (length `disturbance_dim`) is added to ż at
    /// `state_offset_of_disturbance() ..`.
    fn disturbance_dim(&self) -> usize;
    fn disturbance_offset(&self) -> usize;

    /// An a-priori bound on the nominal speed ‖ṗ‖ under inputs with ‖u‖ ≤ `input_bound`,
    /// if the model has one (a controller omits constraints no prediction can reach).
    fn speed_bound(&self, _input_bound: f64) -> Option<f64> {
        None
    }

    /// The k-th of a few constant inputs that leave the current position in different
    /// directions within one sampling interval (into `u`; false past the last): the
    /// fallback chain's escape when no input meets Z_i
    /// ([`crate::mpc::Fallback::Escape`]). None by default.
    fn escape_input(&self, _k: usize, _input_bound: f64, _u: &mut [f64]) -> bool {
        false
    }

    /// The input component that is the agent's speed (|ṗ| = |u_c| without disturbance),
    /// if the model has one: a controller's `speed_limit` bounds it.
    fn speed_input(&self) -> Option<usize> {
        None
    }

    /// The state components that are the agent's velocity ṗ (same order as
    /// [`Dynamics::position_indices`]), for models whose speed is a state rather than an
    /// input: a controller's `speed_limit` bounds ‖ṗ‖ along its plans. ṗ must be affine in
    /// time over a sampling interval of constant input (as the rigid body's is): the limit
    /// is imposed at the stage points only, where the convex ‖ṗ‖ of such an interval is
    /// largest.
    fn velocity_indices(&self) -> Option<&'static [usize]> {
        None
    }

    /// Coefficients [a, b] of a bound ρ(s) = a·s + b·s² on how far the constrained
    /// outputs (the position; the pitch where the model has one) of a trajectory with a
    /// disturbance ‖w‖ ≤ `disturbance_bound` can be from the nominal one under the same
    /// inputs (‖u‖ ≤ `input_bound`) after time s, from the model's structure, if it has
    /// one (the `incremental` tightening). It must hold for every state and input.
    fn deviation_bound(&self, _disturbance_bound: f64, _input_bound: f64) -> Option<[f64; 2]> {
        None
    }

    /// A second starting point for an MPC's sequential convex programming, for models
    /// whose linearisation at rest cannot see the manoeuvre to the goal: an input
    /// sequence (`inputs`, N × n_input row-major, N = inputs.len() / n_input) that steers
    /// from `state` towards `goal` with ‖u_k‖ ≤ `input_bound`, each input held over one
    /// `sample_period` of `substeps` RK4 steps. Returns false, leaving `inputs` alone,
    /// when the model has none.
    fn goal_directed_inputs(
        &self,
        _state: &[f64],
        _goal: &[f64],
        _input_bound: f64,
        _sample_period: f64,
        _substeps: usize,
        _inputs: &mut [f64],
    ) -> bool {
        false
    }

    /// The brake: an input, held over one sampling interval of length `h`, that brings the
    /// agent towards rest without passing it, with ‖u‖ ≤ `input_bound`, from `state` and
    /// the hold input `hold` (u_eq). A controller's brake plan applies it afresh at every
    /// interval of its rollout. The default, for kinematic models, is u = 0: zero speed,
    /// no turning.
    fn safe_stop_input(&self, _state: &[f64], _hold: &[f64], _input_bound: f64, _h: f64, u: &mut [f64]) {
        u.iter_mut().for_each(|x| *x = 0.0);
    }

    /// Position p as a 3-vector (z = 0 for planar models).
    fn position(&self, z: &[f64]) -> [f64; 3] {
        let idx = self.position_indices();
        let mut p = [0.0; 3];
        for (k, &i) in idx.iter().enumerate() {
            p[k] = z[i];
        }
        p
    }

    /// Error e = z − z_des with the wrapped angles mapped to (−π, π].
    fn error(&self, z: &[f64], z_des: &[f64], e: &mut [f64]) {
        for i in 0..self.n_state() {
            e[i] = z[i] - z_des[i];
        }
        for &i in self.wrapped_angle_indices() {
            e[i] = wrap_angle(e[i]);
        }
    }
}

/// Wrap an angle to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::PI;
    if a > -PI && a <= PI {
        return a;
    }
    let two_pi = 2.0 * PI;
    let mut r = (a + PI).rem_euclid(two_pi) - PI;
    if r <= -PI {
        r += two_pi;
    }
    r
}

/// The models available to configs, as a closed enum so that worlds and controllers
/// can dispatch without boxing in the hot loop.
#[derive(Clone, Debug, PartialEq)]
pub enum DynamicsModel {
    Unicycle(Unicycle),
    RigidBody(RigidBody),
}

impl DynamicsModel {
    pub fn as_dyn(&self) -> &dyn Dynamics {
        match self {
            DynamicsModel::Unicycle(m) => m,
            DynamicsModel::RigidBody(m) => m,
        }
    }
}

/// One classical RK4 step of ż = f(z, u) + w with u, w held constant over `h`
/// (zero-order hold). `w` is in disturbance coordinates (see [`Dynamics::disturbance_dim`]).
pub fn rk4_step(model: &dyn Dynamics, z: &[f64], u: &[f64], w: Option<&[f64]>, h: f64, out: &mut [f64]) {
    let n = model.n_state();
    debug_assert!(n <= MAX_STATE);
    let mut k1 = [0.0; MAX_STATE];
    let mut k2 = [0.0; MAX_STATE];
    let mut k3 = [0.0; MAX_STATE];
    let mut k4 = [0.0; MAX_STATE];
    let mut tmp = [0.0; MAX_STATE];
    let add_w = |k: &mut [f64]| {
        if let Some(w) = w {
            let off = model.disturbance_offset();
            for (j, wj) in w.iter().enumerate() {
                k[off + j] += wj;
            }
        }
    };
    model.f(&z[..n], u, &mut k1[..n]);
    add_w(&mut k1[..n]);
    for i in 0..n {
        tmp[i] = z[i] + 0.5 * h * k1[i];
    }
    model.f(&tmp[..n], u, &mut k2[..n]);
    add_w(&mut k2[..n]);
    for i in 0..n {
        tmp[i] = z[i] + 0.5 * h * k2[i];
    }
    model.f(&tmp[..n], u, &mut k3[..n]);
    add_w(&mut k3[..n]);
    for i in 0..n {
        tmp[i] = z[i] + h * k3[i];
    }
    model.f(&tmp[..n], u, &mut k4[..n]);
    add_w(&mut k4[..n]);
    for i in 0..n {
        out[i] = z[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
}

#[cfg(test)]
pub(crate) mod test_util {
    use super::*;

    /// Max abs difference between analytic Jacobians and central finite differences.
    pub fn jacobian_fd_error(m: &dyn Dynamics, z: &[f64], u: &[f64]) -> f64 {
        let n = m.n_state();
        let k = m.n_input();
        let mut a = vec![0.0; n * n];
        let mut b = vec![0.0; n * k];
        m.jacobians(z, u, &mut a, &mut b);
        let eps = 1e-6;
        let mut worst: f64 = 0.0;
        let mut fp = vec![0.0; n];
        let mut fm = vec![0.0; n];
        for j in 0..n {
            let mut zp = z.to_vec();
            let mut zm = z.to_vec();
            zp[j] += eps;
            zm[j] -= eps;
            m.f(&zp, u, &mut fp);
            m.f(&zm, u, &mut fm);
            for i in 0..n {
                let fd = (fp[i] - fm[i]) / (2.0 * eps);
                worst = worst.max((fd - a[i * n + j]).abs());
            }
        }
        for j in 0..k {
            let mut up = u.to_vec();
            let mut um = u.to_vec();
            up[j] += eps;
            um[j] -= eps;
            m.f(z, &up, &mut fp);
            m.f(z, &um, &mut fm);
            for i in 0..n {
                let fd = (fp[i] - fm[i]) / (2.0 * eps);
                worst = worst.max((fd - b[i * k + j]).abs());
            }
        }
        worst
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn every_state_and_input_component_has_one_name() {
        let rigid = RigidBody::solid_sphere(1.0, 0.5);
        for m in [&Unicycle as &dyn Dynamics, &rigid] {
            assert_eq!(m.state_names().len(), m.n_state(), "{}", m.name());
            assert_eq!(m.input_names().len(), m.n_input(), "{}", m.name());
            let mut names = m.state_names().to_vec();
            names.sort_unstable();
            names.dedup();
            assert_eq!(names.len(), m.n_state(), "{}: state names repeat", m.name());
            assert_eq!(m.position_indices().len(), if m.planar() { 2 } else { 3 }, "{}", m.name());
        }
    }

    #[test]
    fn wrap_angle_maps_to_half_open_interval() {
        assert_eq!(wrap_angle(0.3), 0.3);
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(2.0 * PI + 0.1) - 0.1).abs() < 1e-12);
        assert!((wrap_angle(-2.0 * PI - 0.1) + 0.1).abs() < 1e-12);
    }
}
