//! The plant: one control step of the world ([`World::step_into`]), the agents' inputs
//! and disturbances applied per substep (forces and torques on the Rapier bodies, or the
//! kinematic pose update `integrate_kinematic`) and the poses read back.

use rapier3d_f64::prelude::*;

use super::contacts::{ContactEvent, CLOSE_SLACK, CONTACT_DISTANCE};
use super::{disturbance, v3, World};
use crate::dynamics::rigid_body::euler_from_quaternion;
use crate::dynamics::{DynamicsModel, MAX_STATE};
use crate::safety::{KindRows, Margins};

/// Why a step was refused (`Shape`, `NonFinite`: the world is unchanged) or stopped
/// (`NonFiniteState`: the world needs `reset()`).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ActionError {
    #[error("actions must have {expected} values (n_agents × n_input = {n_agents} × {n_input}), got {got}")]
    Shape { expected: usize, got: usize, n_agents: usize, n_input: usize },
    #[error("actions[{agent}][{component}] is {value}: inputs must be finite")]
    NonFinite { agent: usize, component: usize, value: f64 },
    /// The integration produced a non-finite state (checked after every substep, before
    /// anything reads it). Inputs are finite and projected onto ‖u‖ ≤ ū and a validated
    /// scenario's disturbance is bounded, so this is the last line of defence against an
    /// overflow. The step stops at that substep and reports nothing: the world keeps the
    /// state of the failing substep, and every later step returns this same error until
    /// `reset()`.
    #[error(
        "agent {agent}: the plant's {quantity} became non-finite at t = {time} s (step {step}, substep {substep}); \
         the world stopped there and must be reset"
    )]
    NonFiniteState { agent: usize, quantity: &'static str, time: f64, step: usize, substep: usize },
}

/// What one control step did.
#[derive(Clone, Debug, PartialEq)]
pub struct StepReport {
    /// Time at the end of the step.
    pub time: f64,
    /// Index of the step (1 for the first step after reset).
    pub step: usize,
    /// Inputs actually applied (after projection onto ‖u‖ ≤ ū), row-major.
    pub applied: Vec<f64>,
    pub saturated: Vec<bool>,
    /// Minimum over this step's substeps of each agent's margin per kind.
    pub margins: Margins,
    /// `violations[kind][i]`: a hard limit of Problem 1 was violated at some substep.
    pub violations: KindRows<bool>,
    /// Same against the ε-tightened set Z_i.
    pub violations_tight: KindRows<bool>,
    /// `in_contact[kind][i]`: Rapier reported agent i in contact (kinds collision,
    /// obstacle, boundary) at some substep of this step.
    pub in_contact: KindRows<bool>,
    pub contacts: Vec<ContactEvent>,
}

impl StepReport {
    /// A report with no agents (buffers grow on the first `World::step_into`).
    pub fn empty() -> StepReport {
        StepReport {
            time: 0.0,
            step: 0,
            applied: Vec::new(),
            saturated: Vec::new(),
            margins: Margins::new(0),
            violations: KindRows::default(),
            violations_tight: KindRows::default(),
            in_contact: KindRows::default(),
            contacts: Vec::new(),
        }
    }

    /// Clear for a step of `n` agents, keeping the buffers.
    fn reset(&mut self, n: usize) {
        fn fill<T: Copy>(v: &mut Vec<T>, n: usize, x: T) {
            v.clear();
            v.resize(n, x);
        }
        self.applied.clear();
        fill(&mut self.saturated, n, false);
        self.margins.per_agent.reset(n, f64::INFINITY);
        self.violations.reset(n, false);
        self.violations_tight.reset(n, false);
        self.in_contact.reset(n, false);
        self.contacts.clear();
    }
}

/// One physics step of a kinematic (velocity-based) body's translation, computed as
/// Rapier's solver does it: `num_solver_iterations` solver substeps, each capping the
/// speed at the maximal linear velocity and adding v·dt/k. Same operations in the same
/// order, so the result is bit for bit the pose Rapier would give (tests/world.rs).
fn integrate_kinematic(p: &mut [f64; 3], linvel: Vector, params: &IntegrationParameters) {
    let k = params.num_solver_iterations;
    let hs = params.dt / k as f64;
    let max_lin = params.max_linear_velocity();
    let mut v = linvel;
    let mut t = v3(*p);
    if max_lin == f64::MAX || v.length() <= max_lin {
        // no substep caps v (it never changes), so each adds the same v·dt/k: the
        // same sums without re-measuring ‖v‖ k times
        for _ in 0..k {
            t += v * hs;
        }
        *p = [t.x, t.y, t.z];
        return;
    }
    for _ in 0..k {
        if max_lin != f64::MAX {
            let n = v.length();
            if n > max_lin {
                if n.is_finite() {
                    v *= max_lin / n;
                } else {
                    // ‖v‖² overflowed (a huge disturbance): Rapier's formula would give
                    // v = 0; cap along v's direction with the overflow-safe norm.
                    let n = crate::geometry::norm([v.x, v.y, v.z]);
                    v = (v / n) * max_lin;
                }
            }
        }
        t += v * hs;
    }
    *p = [t.x, t.y, t.z];
}

impl World {
    /// Read the agents' positions (and rigid bodies' pitches) back from Rapier.
    pub(super) fn refresh_geometry(&mut self) {
        if self.kinematic {
            return; // `positions` is the kinematic agents' own pose
        }
        for (i, p) in self.plants.iter().enumerate() {
            let b = &self.physics.bodies[p.body];
            let t = b.translation();
            self.positions[i] = [t.x, t.y, t.z];
            if let DynamicsModel::RigidBody(_) = self.model {
                let r = *b.rotation();
                self.pitches[i] = euler_from_quaternion(r.w, r.x, r.y, r.z)[1];
            }
        }
    }

    /// Advance one control period h with `actions` (row-major n_agents × n_input) held
    /// constant (zero-order hold) over `timing.substeps` physics substeps.
    pub fn step(&mut self, actions: &[f64]) -> Result<StepReport, ActionError> {
        let mut report = StepReport::empty();
        self.step_into(actions, &mut report)?;
        Ok(report)
    }

    /// [`World::step`] writing into `report` (its buffers are reused: no allocation once
    /// they have their size). On a refused action the world and `report` are unchanged;
    /// on [`ActionError::NonFiniteState`] the world stopped inside the step (see there).
    pub fn step_into(&mut self, actions: &[f64], report: &mut StepReport) -> Result<(), ActionError> {
        if let Some(e) = &self.failed {
            return Err(e.clone());
        }
        let n = self.n_agents();
        let m = self.n_input();
        if actions.len() != n * m {
            return Err(ActionError::Shape { expected: n * m, got: actions.len(), n_agents: n, n_input: m });
        }
        if let Some(k) = actions.iter().position(|x| !x.is_finite()) {
            return Err(ActionError::NonFinite { agent: k / m, component: k % m, value: actions[k] });
        }
        report.reset(n);
        // Project onto ‖u‖ ≤ ū (the input set U_i), overflow-safe: a request of 1e300
        // saturates along its direction.
        let applied = &mut report.applied;
        applied.extend_from_slice(actions);
        for i in 0..n {
            let u = &mut applied[i * m..(i + 1) * m];
            if crate::linalg::project_onto_ball(u, self.scenario.agents[i].input_bound) {
                report.saturated[i] = true;
                self.saturation_count[i] += 1;
            }
        }
        let h = self.scenario.timing.control_period;
        let substeps = self.scenario.timing.substeps as usize;
        let dt = h / substeps as f64;
        for i in 0..n {
            self.effort[i] += report.applied[i * m..(i + 1) * m].iter().map(|x| x * x).sum::<f64>() * h;
        }
        let t0 = self.step_count as f64 * h;
        let eps = self.scenario.epsilon;
        let mut w = [0.0; MAX_STATE];
        let dim = self.model.as_dyn().disturbance_dim();
        for s in 0..substeps {
            crate::interrupt::checkpoint();
            let t_start = t0 + s as f64 * dt;
            let t_mid = t_start + 0.5 * dt;
            for i in 0..n {
                let u = &report.applied[i * m..(i + 1) * m];
                let dist_model = self.scenario.disturbance_of(i);
                disturbance::sample(dist_model, t_mid, dim, &mut self.disturbance_rngs[i], &mut w);
                self.apply_input(i, u, &w[..dim], dt);
            }
            let t_end = t0 + (s + 1) as f64 * dt;
            if !self.kinematic {
                self.physics.step();
                self.refresh_geometry();
            }
            if let Some(e) = self.non_finite_state(t_end, s) {
                self.failed = Some(e.clone());
                return Err(e);
            }
            if self.kinematic {
                // margins first: the monitor also finds the agent pairs near contact
                self.monitor.record_with_close_pairs(
                    &self.positions,
                    None,
                    t_end,
                    dt,
                    CONTACT_DISTANCE + CLOSE_SLACK,
                    &mut self.close_pairs,
                );
                self.update_contacts_exact(t_end, &mut report.contacts);
            } else {
                self.update_contacts(t_end, &mut report.contacts);
                let pitches = Some(self.pitches.as_slice());
                self.monitor.record(&self.positions, pitches, t_end, dt);
            }
            self.count_touches(&mut report.in_contact);
            // Every (kind, agent) at once: the tables share their kind-major layout.
            let cur = self.monitor.current().per_agent.as_slice();
            let mins = report.margins.per_agent.as_mut_slice();
            let hard = report.violations.as_mut_slice();
            let tight = report.violations_tight.as_mut_slice();
            let n = cur.len();
            let rows = mins[..n].iter_mut().zip(&mut hard[..n]).zip(&mut tight[..n]);
            for (&v, ((min, hard), tight)) in cur.iter().zip(rows) {
                if v < *min {
                    *min = v;
                }
                *hard |= v <= 0.0;
                *tight |= v < eps;
            }
        }
        self.step_count += 1;
        self.time = self.step_count as f64 * h;
        report.time = self.time;
        report.step = self.step_count;
        self.scan();
        self.update_goal_status();
        self.update_stall_status();
        self.update_grid();
        Ok(())
    }

    /// The first agent whose plant state is not finite after a substep ending at `t_end`.
    fn non_finite_state(&self, t_end: f64, substep: usize) -> Option<ActionError> {
        let fail = |agent, quantity| {
            Some(ActionError::NonFiniteState { agent, quantity, time: t_end, step: self.step_count + 1, substep })
        };
        for (i, p) in self.positions.iter().enumerate() {
            if !p.iter().all(|x| x.is_finite()) {
                return fail(i, "position");
            }
            if self.kinematic {
                if !self.plants[i].heading.is_finite() {
                    return fail(i, "heading");
                }
                continue;
            }
            let b = &self.physics.bodies[self.plants[i].body];
            let (r, v, w) = (b.rotation(), b.linvel(), b.angvel());
            if ![r.x, r.y, r.z, r.w].iter().all(|x| x.is_finite()) {
                return fail(i, "attitude");
            }
            if !v.is_finite() {
                return fail(i, "velocity");
            }
            if !w.is_finite() {
                return fail(i, "angular velocity");
            }
        }
        None
    }

    /// Apply one agent's input and disturbance for one substep of length `dt`.
    fn apply_input(&mut self, i: usize, u: &[f64], w: &[f64], dt: f64) {
        let plant = &mut self.plants[i];
        match &self.model {
            DynamicsModel::Unicycle(_) => {
                // ẋ = v cos θ + w₁, ẏ = v sin θ + w₂, θ̇ = ω + w₃, as a velocity-based kinematic
                // body. The heading of the linear velocity is taken at the substep midpoint
                // (θ + θ̇ dt/2), which makes the straight-line position update second-order
                // accurate along the arc.
                let omega = u[1] + w[2];
                let mid = plant.heading + 0.5 * omega * dt;
                let (s, c) = mid.sin_cos();
                let linvel = Vector::new(u[0] * c + w[0], u[0] * s + w[1], 0.0);
                integrate_kinematic(&mut self.positions[i], linvel, &self.physics.integration_parameters);
                plant.heading += omega * dt;
            }
            DynamicsModel::RigidBody(rb) => {
                let body = &mut self.physics.bodies[plant.body];
                // v̇ = M⁻¹(u − C v − g) + w̃: world force f, body torque τ; w̃ scaled by the
                // true mass/inertia so it enters v̇ as specified.
                let rot = *body.rotation();
                let m = plant.true_mass;
                let inn = plant.true_inertia;
                let force = Vector::new(
                    u[0] + m * (w[0] + rb.gravity[0]),
                    u[1] + m * (w[1] + rb.gravity[1]),
                    u[2] + m * (w[2] + rb.gravity[2]),
                );
                let torque_body = Vector::new(u[3] + inn[0] * w[3], u[4] + inn[1] * w[4], u[5] + inn[2] * w[5]);
                body.reset_forces(false);
                body.reset_torques(false);
                body.add_force(force, true);
                body.add_torque(rot * torque_body, true);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// A velocity whose ‖v‖² overflows (a huge disturbance) is capped along its
    /// direction, not to zero as Rapier's formula would.
    #[test]
    fn the_kinematic_speed_cap_survives_a_velocity_whose_square_overflows() {
        let params = IntegrationParameters { dt: 0.01, ..IntegrationParameters::default() };
        let cap = params.max_linear_velocity();
        assert!(cap.is_finite() && cap < 1e6, "{cap}");
        let mut p = [1.0, 2.0, 0.0];
        integrate_kinematic(&mut p, Vector::new(1e300, 1e300, 0.0), &params);
        let moved = [p[0] - 1.0, p[1] - 2.0];
        let expect = cap * params.dt / std::f64::consts::SQRT_2;
        assert!((moved[0] - expect).abs() < 1e-9 * expect && (moved[1] - expect).abs() < 1e-9 * expect, "{p:?}");
    }

    /// `integrate_kinematic` must give exactly the translation Rapier's pipeline gives a
    /// velocity-based kinematic body (kinematic worlds rely on it to replay as before).
    #[test]
    fn kinematic_integration_is_bit_identical_to_rapier() {
        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::ZERO;
        physics.integration_parameters.dt = 0.1 / 7.0;
        let mut rng = Rng::new(3);
        let mut mine = Vec::new();
        let mut handles = Vec::new();
        for k in 0..6 {
            let p = [rng.range(-5.0, 5.0), rng.range(-5.0, 5.0), 0.0];
            let b = RigidBodyBuilder::kinematic_velocity_based()
                .pose(Pose::from_parts(v3(p), Rotation::from_rotation_z(0.3 * k as f64)))
                .soft_ccd_prediction(0.5);
            let h = physics.insert_body(b);
            // overlapping balls, as agents in a crowd
            physics.insert_collider(
                ColliderBuilder::ball(0.5).active_collision_types(ActiveCollisionTypes::all()),
                Some(h),
            );
            handles.push(h);
            mine.push(p);
        }
        for step in 0..300 {
            for (k, h) in handles.iter().enumerate() {
                // speeds up to 600 m/s: beyond Rapier's cap of 400
                let s = if step % 50 == 7 { 600.0 } else { 5.0 };
                let v = Vector::new(rng.range(-s, s), rng.range(-s, s), 0.0);
                physics.bodies[*h].set_linvel(v, true);
                physics.bodies[*h].set_angvel(Vector::new(0.0, 0.0, rng.range(-3.0, 3.0)), true);
                integrate_kinematic(&mut mine[k], v, &physics.integration_parameters);
            }
            physics.step();
            for (k, h) in handles.iter().enumerate() {
                let t = physics.bodies[*h].translation();
                assert_eq!([t.x, t.y, t.z], mine[k], "step {step} body {k}");
            }
        }
    }
}
