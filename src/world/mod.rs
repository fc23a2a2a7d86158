//! The simulated world: agents, obstacles and the workspace boundary in Rapier, with
//! disturbances, model mismatch, contact reporting, ray-cast obstacle sensing and the
//! exact safety monitor. Worlds of kinematic unicycles integrate their poses as Rapier
//! would without running its pipeline (see DEVELOPERS.md, "Kinematic worlds").
//!
//! ```no_run
//! use swarmpc::{Scenario, world::World};
//! let scenario = Scenario::from_path("configs/scenarios/paper_unicycle.json".as_ref()).unwrap();
//! let mut world = World::new(scenario);
//! world.reset(Some(0));
//! let actions = vec![0.0; world.n_agents() * world.n_input()];
//! let report = world.step(&actions).unwrap();
//! println!("t = {}, min obstacle clearance of agent 0: {}", report.time,
//!     report.margins.get(swarmpc::safety::Kind::Obstacle, 0));
//! ```

pub mod boundary;
pub mod contacts;
pub mod disturbance;
pub mod sensing;
pub mod view;

use std::collections::BTreeMap;

use rapier3d_f64::parry::query::RayCast;
use rapier3d_f64::parry::shape::Ball;
use rapier3d_f64::prelude::*;
use serde_json::{json, Value};

pub use contacts::{ContactEvent, ContactInterval, ContactKind};
pub use view::{LocalView, ReconstructedObstacle, SensedAgent};

use crate::config::Scenario;
use crate::dynamics::rigid_body::{euler_from_quaternion, quaternion_from_euler};
use crate::dynamics::{Dynamics, DynamicsModel, MAX_STATE};
use crate::geometry::{dist, fibonacci_directions, ring_directions};
use crate::rng::Rng;
use crate::safety::{Kind, Margins, SafetyMonitor, SafetySpec, KINDS};
use contacts::ColliderKind;
use sensing::SphereFit;

/// Natural frequency [Hz] of contacts with fixed bodies (Rapier's default is 60).
const STATIC_CONTACT_FREQUENCY: f64 = 240.0;

/// A pair is in contact when Rapier's deepest contact point is closer than this [m]
/// (the solver's allowed penetration is 1 mm; resting bodies sit at ~1e-4).
pub const CONTACT_DISTANCE: f64 = 1e-3;

/// Agent pairs whose monitored clearance is within this of [`CONTACT_DISTANCE`] get the
/// exact contact test (the monitor's clearance and the contact gap round differently).
const CLOSE_SLACK: f64 = 1e-9;

/// Why a step was refused. The world is unchanged when a step returns an error.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ActionError {
    #[error("actions must have {expected} values (n_agents × n_input = {n_agents} × {n_input}), got {got}")]
    Shape { expected: usize, got: usize, n_agents: usize, n_input: usize },
    #[error("actions[{agent}][{component}] is {value}: inputs must be finite")]
    NonFinite { agent: usize, component: usize, value: f64 },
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
    pub violations: [Vec<bool>; 5],
    /// Same against the ε-tightened set Z_i.
    pub violations_tight: [Vec<bool>; 5],
    /// `in_contact[kind][i]`: Rapier reported agent i in contact (kinds collision,
    /// obstacle, boundary) at some substep of this step.
    pub in_contact: [Vec<bool>; 5],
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
            violations: Default::default(),
            violations_tight: Default::default(),
            in_contact: Default::default(),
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
        for k in 0..5 {
            fill(&mut self.margins.per_agent[k], n, f64::INFINITY);
            fill(&mut self.violations[k], n, false);
            fill(&mut self.violations_tight[k], n, false);
            fill(&mut self.in_contact[k], n, false);
        }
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
    for _ in 0..k {
        if max_lin != f64::MAX {
            let n = v.length();
            if n > max_lin {
                v *= max_lin / n;
            }
        }
        t += v * hs;
    }
    *p = [t.x, t.y, t.z];
}

/// Per-agent plant data that Rapier does not hold.
#[derive(Clone, Debug)]
struct Plant {
    /// The Rapier body (rigid bodies; invalid in kinematic worlds, which have none).
    body: RigidBodyHandle,
    /// Unwrapped heading of a unicycle (Rapier's rotation gives it modulo 2π).
    heading: f64,
    true_mass: f64,
    true_inertia: [f64; 3],
}

/// The world façade: the one type users step.
pub struct World {
    scenario: Scenario,
    model: DynamicsModel,
    physics: PhysicsWorld,
    plants: Vec<Plant>,
    boundary: boundary::BoundaryShape,
    seed: u64,
    time: f64,
    step_count: usize,
    disturbance_rngs: Vec<Rng>,
    sensing_rngs: Vec<Rng>,
    directions: Vec<[f64; 3]>,
    /// `fits[i][l]`: agent i's reconstruction of obstacle l.
    fits: Vec<Vec<SphereFit>>,
    last_scan: Vec<Vec<[f64; 3]>>,
    monitor: SafetyMonitor,
    open_contacts: BTreeMap<(ContactKind, usize, usize), f64>,
    contact_log: Vec<ContactInterval>,
    effort: Vec<f64>,
    /// `contact_substeps[kind][i]`.
    contact_substeps: [Vec<u64>; 5],
    /// Scratch for the (kind, agent) pairs in contact at one substep.
    touch_scratch: Vec<(usize, usize)>,
    /// Scratch for the pairs in contact at the end of one substep (sorted).
    active_scratch: Vec<(ContactKind, usize, usize)>,
    /// Scratch for the agent pairs whose clearance is within reach of a contact.
    close_pairs: Vec<(usize, usize)>,
    /// All agents are kinematic unicycles: their poses are integrated here, exactly as
    /// Rapier's solver would, and Rapier holds no agent (see DEVELOPERS.md).
    kinematic: bool,
    /// Obstacle colliders as (pose, ball), for the ray casts.
    obstacle_shapes: Vec<(Pose, Ball)>,
    /// `reconstructed[i][l]`: agent i's fit of obstacle l, refreshed when it gets points.
    reconstructed: Vec<Vec<Option<ReconstructedObstacle>>>,
    /// Scratch for the obstacles within an agent's detection range.
    /// Scratch for the obstacles within an agent's detection range, with their fits'
    /// point counts before the scan.
    ray_candidates: Vec<(usize, usize)>,
    saturation_count: Vec<u64>,
    settled_since: Vec<Option<f64>>,
    positions: Vec<[f64; 3]>,
    pitches: Vec<f64>,
    /// Uniform grid of the agents (cell, agent), sorted, for the sensed-agent search of
    /// large worlds (more than [`GRID_MIN_AGENTS`]); cells are wider than every d_i.
    grid: Vec<([i64; 3], usize)>,
    grid_cell: f64,
}

/// Worlds with more agents than this find the agents within d_i through a uniform grid.
const GRID_MIN_AGENTS: usize = 64;

impl World {
    /// Build a world from a validated scenario and reset it with the scenario's seed.
    pub fn new(scenario: Scenario) -> World {
        let model = scenario.agents[0].dynamics.clone();
        let thickness = scenario.workspace.radius.max(1.0);
        let boundary = boundary::BoundaryShape::shared(scenario.workspace.radius - boundary::SKIN, thickness);
        let n = scenario.n_agents();
        let directions = if model.as_dyn().planar() {
            ring_directions(scenario.sensing.rays as usize)
        } else {
            fibonacci_directions(scenario.sensing.rays as usize)
        };
        let seed = scenario.seed;
        let mut w = World {
            monitor: SafetyMonitor::new(SafetySpec::from_scenario(&scenario)),
            model,
            physics: PhysicsWorld::new(),
            plants: Vec::new(),
            boundary,
            seed,
            time: 0.0,
            step_count: 0,
            disturbance_rngs: Vec::new(),
            sensing_rngs: Vec::new(),
            directions,
            fits: Vec::new(),
            last_scan: vec![Vec::new(); n],
            open_contacts: BTreeMap::new(),
            contact_log: Vec::new(),
            effort: vec![0.0; n],
            contact_substeps: std::array::from_fn(|_| vec![0; n]),
            touch_scratch: Vec::new(),
            active_scratch: Vec::new(),
            close_pairs: Vec::new(),
            kinematic: matches!(scenario.agents[0].dynamics, DynamicsModel::Unicycle(_)),
            obstacle_shapes: Vec::new(),
            reconstructed: Vec::new(),
            ray_candidates: Vec::new(),
            grid: Vec::new(),
            grid_cell: 0.0,
            saturation_count: vec![0; n],
            settled_since: vec![None; n],
            positions: vec![[0.0; 3]; n],
            pitches: vec![0.0; n],
            scenario,
        };
        w.reset(None);
        w
    }

    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }
    pub fn model(&self) -> &dyn Dynamics {
        self.model.as_dyn()
    }
    pub fn n_agents(&self) -> usize {
        self.scenario.n_agents()
    }
    pub fn n_state(&self) -> usize {
        self.model().n_state()
    }
    pub fn n_input(&self) -> usize {
        self.model().n_input()
    }
    pub fn time(&self) -> f64 {
        self.time
    }
    pub fn step_count(&self) -> usize {
        self.step_count
    }
    pub fn seed(&self) -> u64 {
        self.seed
    }
    /// How far inside the exact sphere r_W the physical wall may lie [m]: the tiles'
    /// skin plus their sagitta. Rigid-body boundary contacts can start this much before
    /// the exact boundary margin reaches 0 (kinematic worlds judge boundary contacts on
    /// the exact sphere; see DEVELOPERS.md).
    pub fn boundary_inset(&self) -> f64 {
        self.boundary.sagitta + boundary::SKIN
    }

    /// Rebuild the world at t = 0 from the scenario. Same seed ⇒ bit-identical replay.
    pub fn reset(&mut self, seed: Option<u64>) {
        let s = &self.scenario;
        let seed = seed.unwrap_or(s.seed);
        self.seed = seed;
        let n = s.n_agents();
        let substep = s.timing.control_period / s.timing.substeps as f64;
        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::ZERO; // gravity is per agent (dynamics.gravity), applied as a force
        physics.integration_parameters.dt = substep;
        // Stiff static contacts: the boundary and obstacles are walls, not cushions.
        physics.integration_parameters.static_contact_softness = SpringCoefficients::new(STATIC_CONTACT_FREQUENCY, 1.0);
        // The obstacles as Rapier places their colliders (a fixed body at the centre, identity
        // rotation): the ray casts of `scan` use these poses.
        self.obstacle_shapes.clear();
        self.obstacle_shapes.extend(
            s.obstacles.iter().map(|o| (Pose::from_parts(v3(o.center), Rotation::IDENTITY), Ball::new(o.radius))),
        );

        // Kinematic worlds hold no Rapier bodies at all: poses are integrated in
        // `integrate_kinematic`, contacts decided on the exact geometry, rays cast on the
        // obstacle balls directly.
        let kinematic = self.kinematic;
        // Fixed obstacles.
        for (l, o) in s.obstacles.iter().enumerate().filter(|_| !kinematic) {
            let body = physics.insert_body(RigidBodyBuilder::fixed().translation(v3(o.center)));
            let col = ColliderBuilder::ball(o.radius)
                .density(0.0)
                .user_data(ColliderKind::Obstacle(l).encode())
                .friction(0.0);
            physics.insert_collider(col, Some(body));
        }
        // Workspace boundary: thick convex tiles (see boundary.rs).
        // A free collider (no parent body): attaching a collider to a body makes Rapier
        // recompute the compound's CCD thickness over every tile, ~0.15 ms per reset.
        if !kinematic {
            let col = ColliderBuilder::new(self.boundary.shape.clone())
                .translation(v3(s.workspace.center))
                .density(0.0)
                .user_data(ColliderKind::Boundary.encode())
                .friction(0.0);
            physics.insert_collider(col, None);
        }

        // Agents.
        let mut plants = Vec::with_capacity(n);
        for (i, a) in s.agents.iter().enumerate() {
            let z = &a.initial;
            if kinematic {
                self.positions[i] = [z[0], z[1], 0.0];
                plants.push(Plant {
                    body: RigidBodyHandle::invalid(),
                    heading: z[2],
                    true_mass: 0.0,
                    true_inertia: [0.0; 3],
                });
                continue;
            }
            let (builder, mass, inertia) = match &a.dynamics {
                DynamicsModel::Unicycle(_) => {
                    let rot = Rotation::from_rotation_z(z[2]);
                    // soft-CCD widens the broad phase along the motion, so the pair of a
                    // fast kinematic agent exists by the substep in which it touches
                    let b = RigidBodyBuilder::kinematic_velocity_based()
                        .pose(Pose::from_parts(Vector::new(z[0], z[1], 0.0), rot))
                        .soft_ccd_prediction(a.radius);
                    (b, 0.0, [0.0; 3])
                }
                DynamicsModel::RigidBody(rb) => {
                    let q = quaternion_from_euler(z[3], z[4], z[5]);
                    let rot = Rotation::from_xyzw(q[1], q[2], q[3], q[0]).normalize();
                    let mass = rb.mass * a.mismatch.mass_scale;
                    let inertia = rb.inertia.map(|x| x * a.mismatch.inertia_scale);
                    let w_world = rot * Vector::new(z[9], z[10], z[11]);
                    let b = RigidBodyBuilder::dynamic()
                        .pose(Pose::from_parts(Vector::new(z[0], z[1], z[2]), rot))
                        .linvel(Vector::new(z[6], z[7], z[8]))
                        .angvel(w_world)
                        .additional_mass_properties(MassProperties::new(Vector::ZERO, mass, v3(inertia)))
                        .linear_damping(a.mismatch.linear_damping)
                        .angular_damping(a.mismatch.angular_damping)
                        .ccd_enabled(true)
                        .soft_ccd_prediction(a.radius)
                        .can_sleep(false);
                    (b, mass, inertia)
                }
            };
            let body = physics.insert_body(builder.user_data(i as u128));
            let col = ColliderBuilder::ball(a.radius)
                .density(0.0)
                .friction(0.0)
                .restitution(0.0)
                .active_collision_types(ActiveCollisionTypes::all())
                .user_data(ColliderKind::Agent(i).encode());
            physics.insert_collider(col, Some(body));
            let heading = if matches!(a.dynamics, DynamicsModel::Unicycle(_)) { z[2] } else { 0.0 };
            plants.push(Plant { body, heading, true_mass: mass, true_inertia: inertia });
        }
        // Populate the broad phase and narrow phase without integrating.
        if !kinematic {
            physics.detect_collisions(&(), &());
        }

        self.physics = physics;
        self.plants = plants;
        self.time = 0.0;
        self.step_count = 0;
        self.disturbance_rngs = (0..n).map(|i| Rng::derive(seed, 1_000 + i as u64)).collect();
        self.sensing_rngs = (0..n).map(|i| Rng::derive(seed, 2_000 + i as u64)).collect();
        let planar = self.model.as_dyn().planar();
        let cap = s.sensing.max_points as usize;
        self.fits = (0..n).map(|_| (0..s.obstacles.len()).map(|_| SphereFit::new(planar, cap)).collect()).collect();
        self.reconstructed = vec![vec![None; s.obstacles.len()]; n];
        self.monitor = SafetyMonitor::new(SafetySpec::from_scenario(s));
        self.open_contacts.clear();
        self.contact_log.clear();
        self.effort = vec![0.0; n];
        self.contact_substeps = std::array::from_fn(|_| vec![0; n]);
        self.saturation_count = vec![0; n];
        self.settled_since = vec![None; n];
        self.refresh_geometry();
        self.scan();
        self.update_goal_status();
        self.update_grid();
    }

    /// Rebuild the agent grid (large worlds only) after the positions changed.
    fn update_grid(&mut self) {
        let n = self.n_agents();
        self.grid.clear();
        if n <= GRID_MIN_AGENTS {
            return;
        }
        let d = self.scenario.agents.iter().map(|a| a.sensing_range).fold(0.0, f64::max);
        // wider than d by a margin, so that rounding cannot put two agents closer than d
        // two cells apart
        self.grid_cell = d * (1.0 + 1e-9) + 1e-9;
        let cell = self.grid_cell;
        self.grid.extend(self.positions.iter().enumerate().map(|(i, p)| (grid_key(*p, cell), i)));
        self.grid.sort_unstable();
    }

    /// z_i(t) of every agent, row-major (n_agents × n_state), in the paper's coordinates.
    pub fn states(&self) -> Vec<f64> {
        let ns = self.n_state();
        let mut out = vec![0.0; self.n_agents() * ns];
        for i in 0..self.n_agents() {
            self.state_into(i, &mut out[i * ns..(i + 1) * ns]);
        }
        out
    }

    pub fn state(&self, i: usize) -> Vec<f64> {
        let mut z = vec![0.0; self.n_state()];
        self.state_into(i, &mut z);
        z
    }

    /// z_i(t) written into `z` (length n_state).
    pub fn state_into_slice(&self, i: usize, z: &mut [f64]) {
        self.state_into(i, z);
    }

    /// Convert Rapier's pose and world-frame velocities to the paper's z_i.
    fn state_into(&self, i: usize, z: &mut [f64]) {
        let p = &self.plants[i];
        match &self.model {
            DynamicsModel::Unicycle(_) => {
                z[0] = self.positions[i][0];
                z[1] = self.positions[i][1];
                z[2] = p.heading;
            }
            DynamicsModel::RigidBody(_) => {
                let b = &self.physics.bodies[p.body];
                let t = b.translation();
                let r = *b.rotation();
                let e = euler_from_quaternion(r.w, r.x, r.y, r.z);
                let v = b.linvel();
                let wb = r.inverse() * b.angvel(); // body rate ω = Rᵀ ω_world
                z[..12].copy_from_slice(&[t.x, t.y, t.z, e[0], e[1], e[2], v.x, v.y, v.z, wb.x, wb.y, wb.z]);
            }
        }
    }

    pub fn positions(&self) -> &[[f64; 3]] {
        &self.positions
    }

    fn refresh_geometry(&mut self) {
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
    /// they have their size). On error, the world and `report` are unchanged.
    pub fn step_into(&mut self, actions: &[f64], report: &mut StepReport) -> Result<(), ActionError> {
        let n = self.n_agents();
        let m = self.n_input();
        if actions.len() != n * m {
            return Err(ActionError::Shape { expected: n * m, got: actions.len(), n_agents: n, n_input: m });
        }
        if let Some(k) = actions.iter().position(|x| !x.is_finite()) {
            return Err(ActionError::NonFinite { agent: k / m, component: k % m, value: actions[k] });
        }
        report.reset(n);
        // Project onto ‖u‖ ≤ ū (the input set U_i).
        let applied = &mut report.applied;
        applied.extend_from_slice(actions);
        for i in 0..n {
            let u = &mut applied[i * m..(i + 1) * m];
            let norm = u.iter().map(|x| x * x).sum::<f64>().sqrt();
            let bound = self.scenario.agents[i].input_bound;
            if norm > bound {
                let s = bound / norm;
                u.iter_mut().for_each(|x| *x *= s);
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
            let t_start = t0 + s as f64 * dt;
            let t_mid = t_start + 0.5 * dt;
            for i in 0..n {
                let u = &report.applied[i * m..(i + 1) * m];
                let dist_model = self.scenario.disturbance_of(i);
                disturbance::sample(dist_model, t_mid, dim, &mut self.disturbance_rngs[i], &mut w);
                self.apply_input(i, u, &w[..dim], dt);
            }
            let t_end = t0 + (s + 1) as f64 * dt;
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
                self.physics.step();
                self.refresh_geometry();
                self.update_contacts(t_end, &mut report.contacts);
                let pitches = Some(self.pitches.as_slice());
                self.monitor.record(&self.positions, pitches, t_end, dt);
            }
            // (kind, agent) pairs in contact at this substep, each counted once
            self.touch_scratch.clear();
            for &(kind, a, b) in self.open_contacts.keys() {
                let k = contact_kind_to_safety(kind) as usize;
                self.touch_scratch.push((k, a));
                if kind == ContactKind::Agent {
                    self.touch_scratch.push((k, b));
                }
            }
            self.touch_scratch.sort_unstable();
            self.touch_scratch.dedup();
            for &(k, i) in &self.touch_scratch {
                self.contact_substeps[k][i] += 1;
                report.in_contact[k][i] = true;
            }
            let cur = self.monitor.current();
            for kind in KINDS {
                let k = kind as usize;
                let row = &cur.per_agent[k];
                let (mins, hard, tight) =
                    (&mut report.margins.per_agent[k], &mut report.violations[k], &mut report.violations_tight[k]);
                for i in 0..n {
                    let v = row[i];
                    if v < mins[i] {
                        mins[i] = v;
                    }
                    hard[i] |= v <= 0.0;
                    tight[i] |= v < eps;
                }
            }
        }
        self.step_count += 1;
        self.time = self.step_count as f64 * h;
        report.time = self.time;
        report.step = self.step_count;
        self.scan();
        self.update_goal_status();
        self.update_grid();
        Ok(())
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

    /// Contact bookkeeping at the end of a substep (rigid bodies). Rapier's narrow phase
    /// gives the candidate pairs; a pair is in contact when it touches within
    /// [`CONTACT_DISTANCE`]: measured on the exact spheres for agent–agent and
    /// agent–obstacle pairs (at the substep's end), and by Rapier's deepest contact point
    /// for the tiled boundary (the physical wall). Rapier's own collision events are not
    /// used: they also fire on predictive contacts, e.g. one substep before a fast body
    /// touches.
    fn update_contacts(&mut self, t: f64, out: &mut Vec<ContactEvent>) {
        let colliders = &self.physics.colliders;
        let radius = |i: usize| self.scenario.agents[i].radius;
        let mut active = std::mem::take(&mut self.active_scratch);
        active.clear();
        for pair in self.physics.contact_pairs() {
            let Some(key) = contacts::classify_pair(colliders, pair.collider1, pair.collider2) else { continue };
            let gap = match key {
                (ContactKind::Agent, i, j) => dist(self.positions[i], self.positions[j]) - radius(i) - radius(j),
                (ContactKind::Obstacle, i, l) => {
                    let o = &self.scenario.obstacles[l];
                    dist(self.positions[i], o.center) - radius(i) - o.radius
                }
                (ContactKind::Boundary, _, _) => pair.find_deepest_contact().map_or(f64::INFINITY, |(_, c)| c.dist),
            };
            if gap <= CONTACT_DISTANCE {
                active.push(key);
            }
        }
        self.apply_active_contacts(&mut active, t, out);
        self.active_scratch = active;
    }

    /// Contact bookkeeping at the end of a substep (kinematic unicycles), on the exact
    /// geometry only: agent–agent and agent–obstacle spheres, and the exact workspace
    /// sphere, each in contact when its clearance is at most [`CONTACT_DISTANCE`].
    /// Kinematic bodies do not react to contacts, so there is no physical wall to consult.
    fn update_contacts_exact(&mut self, t: f64, out: &mut Vec<ContactEvent>) {
        let radius = |i: usize| self.scenario.agents[i].radius;
        let mut active = std::mem::take(&mut self.active_scratch);
        active.clear();
        for &(i, j) in &self.close_pairs {
            if dist(self.positions[i], self.positions[j]) - radius(i) - radius(j) <= CONTACT_DISTANCE {
                active.push((ContactKind::Agent, i, j));
            }
        }
        let boundary = &self.monitor.current().per_agent[Kind::Boundary as usize];
        for i in 0..self.n_agents() {
            for (l, o) in self.scenario.obstacles.iter().enumerate() {
                if dist(self.positions[i], o.center) - radius(i) - o.radius <= CONTACT_DISTANCE {
                    active.push((ContactKind::Obstacle, i, l));
                }
            }
            if boundary[i] <= CONTACT_DISTANCE {
                active.push((ContactKind::Boundary, i, 0));
            }
        }
        self.apply_active_contacts(&mut active, t, out);
        self.active_scratch = active;
    }

    /// Start and stop events: the changes between the open contacts and `active`.
    fn apply_active_contacts(
        &mut self,
        active: &mut Vec<(ContactKind, usize, usize)>,
        t: f64,
        out: &mut Vec<ContactEvent>,
    ) {
        active.sort_unstable();
        active.dedup();
        if !self.open_contacts.is_empty() {
            let stopped: Vec<_> =
                self.open_contacts.keys().filter(|k| active.binary_search(k).is_err()).copied().collect();
            for key in stopped {
                self.open_contacts.remove(&key);
                if let Some(iv) =
                    self.contact_log.iter_mut().rev().find(|iv| (iv.kind, iv.a, iv.b) == key && iv.stop.is_none())
                {
                    iv.stop = Some(t);
                }
                out.push(ContactEvent { kind: key.0, a: key.1, b: key.2, started: false, time: t });
            }
        }
        for &key in active.iter() {
            if let std::collections::btree_map::Entry::Vacant(e) = self.open_contacts.entry(key) {
                e.insert(t);
                self.contact_log.push(ContactInterval { kind: key.0, a: key.1, b: key.2, start: t, stop: None });
                out.push(ContactEvent { kind: key.0, a: key.1, b: key.2, started: true, time: t });
            }
        }
    }

    /// Ray-cast obstacle sensing of every agent (once per control step). Each ray is cast
    /// on every obstacle ball within reach (the same `Ball::cast_ray` at the same collider
    /// pose that Rapier's query pipeline calls) and keeps the nearest hit before b_i.
    fn scan(&mut self) {
        let n = self.n_agents();
        let noise = self.scenario.sensing.noise_std;
        let planar = self.model.as_dyn().planar();
        for i in 0..n {
            self.last_scan[i].clear();
            let b = self.scenario.agents[i].detection_range;
            // No obstacle surface within b_i: no ray can hit, skip casting (same result,
            // and the noise stream is only drawn on hits, so replay is unchanged).
            let p = self.positions[i];
            if !self.scenario.obstacles.iter().any(|o| dist(p, o.center) - o.radius < b) {
                continue;
            }
            // obstacles a ray of length b could reach (with room for rounding)
            self.ray_candidates.clear();
            let reach = b * (1.0 + 1e-9) + 1e-9;
            let fits = &self.fits[i];
            self.ray_candidates.extend(
                self.scenario
                    .obstacles
                    .iter()
                    .enumerate()
                    .filter(|(_, o)| dist(p, o.center) - o.radius < reach)
                    .map(|(l, _)| (l, fits[l].n_points)),
            );
            let mut added = false;
            let origin = v3(p);
            for d in &self.directions {
                let ray = Ray::new(origin, v3(*d));
                // solid = false: an agent inside an obstacle still sees its surface.
                let mut best: Option<(usize, f64)> = None;
                for &(l, _) in &self.ray_candidates {
                    let (pose, ball) = &self.obstacle_shapes[l];
                    let max = best.map_or(b, |x| x.1);
                    if let Some(toi) = ball.cast_ray(pose, &ray, max, false) {
                        if best.is_none_or(|x| toi < x.1) {
                            best = Some((l, toi));
                        }
                    }
                }
                let Some((l, toi)) = best.filter(|x| x.1 < b) else { continue };
                let mut q = [origin.x + d[0] * toi, origin.y + d[1] * toi, origin.z + d[2] * toi];
                if noise > 0.0 {
                    let rng = &mut self.sensing_rngs[i];
                    q[0] += noise * rng.normal();
                    q[1] += noise * rng.normal();
                    if !planar {
                        q[2] += noise * rng.normal();
                    }
                }
                self.fits[i][l].add(q);
                self.last_scan[i].push(q);
                added = true;
            }
            if added {
                // refresh the fits that got points (fits are cumulative: the others keep theirs)
                for &(l, before) in &self.ray_candidates {
                    if self.fits[i][l].n_points != before {
                        self.reconstructed[i][l] = self.fits[i][l].reconstruct(l);
                    }
                }
            }
        }
    }

    /// "Goal reached" bookkeeping: the time since which agent i has stayed within the
    /// goal tolerances (position, wrapped angles, speed), checked at control steps.
    fn update_goal_status(&mut self) {
        let ns = self.n_state();
        let mut z = [0.0; MAX_STATE];
        for i in 0..self.n_agents() {
            self.state_into(i, &mut z[..ns]);
            let within = self.within_goal(&z[..ns], &self.scenario.agents[i].goal, &self.scenario.episode);
            match (within, self.settled_since[i]) {
                (true, None) => self.settled_since[i] = Some(self.time),
                (false, _) => self.settled_since[i] = None,
                _ => {}
            }
        }
    }

    fn within_goal(&self, z: &[f64], goal: &[f64], ep: &crate::config::Episode) -> bool {
        let m = self.model();
        let mut e = [0.0; MAX_STATE];
        m.error(z, goal, &mut e);
        let pe = m.position_indices().iter().map(|&k| e[k] * e[k]).sum::<f64>().sqrt();
        let ang_ok = m
            .wrapped_angle_indices()
            .iter()
            .chain(m.pitch_index().iter())
            .all(|&k| e[k].abs() <= ep.goal_angle_tolerance);
        let speed_ok = match self.model {
            DynamicsModel::RigidBody(_) => (z[6] * z[6] + z[7] * z[7] + z[8] * z[8]).sqrt() <= ep.goal_speed_tolerance,
            DynamicsModel::Unicycle(_) => true,
        };
        pe <= ep.goal_position_tolerance && ang_ok && speed_ok
    }

    /// The local view of agent i: all a decentralised controller may read.
    pub fn local_view(&self, i: usize) -> LocalView {
        let mut view = LocalView {
            agent: i,
            time: 0.0,
            state: Vec::new(),
            goal: Vec::new(),
            radius: 0.0,
            sensing_range: 0.0,
            detection_range: 0.0,
            input_bound: 0.0,
            epsilon: 0.0,
            neighbours: Vec::new(),
            sensed: Vec::new(),
            obstacles: Vec::new(),
            workspace: self.scenario.workspace.clone(),
        };
        self.local_view_into(i, &mut view);
        view
    }

    /// [`World::local_view`] written into `view`, reusing its buffers.
    pub fn local_view_into(&self, i: usize, view: &mut LocalView) {
        let a = &self.scenario.agents[i];
        let ns = self.n_state();
        let neighbours = &self.scenario.neighbours[i];
        view.agent = i;
        view.time = self.time;
        view.state.clear();
        view.state.resize(ns, 0.0);
        self.state_into(i, &mut view.state);
        view.goal.clear();
        view.goal.extend_from_slice(&a.goal);
        view.radius = a.radius;
        view.sensing_range = a.sensing_range;
        view.detection_range = a.detection_range;
        view.input_bound = a.input_bound;
        view.epsilon = self.scenario.epsilon;
        view.neighbours.clear();
        view.neighbours.extend_from_slice(neighbours);
        let mut k = 0;
        let p_i = self.positions[i];
        // candidates j in index order: every agent, or (large worlds) those in the 27
        // cells around i and N_i
        let mut near = Vec::new();
        if !self.grid.is_empty() {
            let c = grid_key(p_i, self.grid_cell);
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        let key = [c[0] + dx, c[1] + dy, c[2] + dz];
                        let lo = self.grid.partition_point(|e| e.0 < key);
                        near.extend(self.grid[lo..].iter().take_while(|e| e.0 == key).map(|e| e.1));
                    }
                }
            }
            near.extend_from_slice(neighbours);
            near.sort_unstable();
            near.dedup();
        }
        let all = self.grid.is_empty();
        let candidates = (0..if all { self.n_agents() } else { near.len() }).map(|k| if all { k } else { near[k] });
        for j in candidates {
            let b = &self.scenario.agents[j];
            if j == i {
                continue;
            }
            let in_range = dist(p_i, self.positions[j]) < a.sensing_range;
            let is_neighbour = neighbours.contains(&j);
            if in_range || is_neighbour {
                if k == view.sensed.len() {
                    view.sensed.push(SensedAgent {
                        index: j,
                        radius: 0.0,
                        state: Vec::with_capacity(ns),
                        position: [0.0; 3],
                        is_neighbour: false,
                        in_range: false,
                    });
                }
                let s = &mut view.sensed[k];
                s.index = j;
                s.radius = b.radius;
                s.state.clear();
                s.state.resize(ns, 0.0);
                self.state_into(j, &mut s.state);
                s.position = self.positions[j];
                s.is_neighbour = is_neighbour;
                s.in_range = in_range;
                k += 1;
            }
        }
        view.sensed.truncate(k);
        view.obstacles.clear();
        view.obstacles.extend(self.reconstructed[i].iter().flatten().cloned());
        view.workspace.clone_from(&self.scenario.workspace);
    }

    /// Surface points agent i sensed in the last scan.
    pub fn sensed_points(&self, i: usize) -> &[[f64; 3]] {
        &self.last_scan[i]
    }

    pub fn contacts(&self) -> &[ContactInterval] {
        &self.contact_log
    }

    pub fn monitor(&self) -> &SafetyMonitor {
        &self.monitor
    }

    /// Per agent, the time since which it has stayed within its goal tolerances
    /// (`None` while outside them), as of the last control step.
    pub fn settled_since(&self) -> &[Option<f64>] {
        &self.settled_since
    }

    /// Episode metrics so far (see the README's metrics table).
    pub fn episode_metrics(&self) -> Value {
        self.metrics_parts().to_json()
    }

    /// The episode's metrics record, taken out of the world (no copy): for a world that is
    /// reset right after, as a batch does at an episode's end. Until that reset, the
    /// world's own metrics start from empty.
    pub fn take_episode(&mut self) -> EpisodeRecord {
        let fresh = SafetyMonitor::new(self.monitor.spec().clone());
        EpisodeRecord {
            monitor: std::mem::replace(&mut self.monitor, fresh),
            contact_substeps: std::mem::take(&mut self.contact_substeps),
            contact_log: std::mem::take(&mut self.contact_log),
            effort: self.effort.clone(),
            saturation_count: self.saturation_count.clone(),
            settled_since: self.settled_since.clone(),
            names: self.scenario.agents.iter().map(|a| a.name.clone()).collect(),
            time: self.time,
            steps: self.step_count,
            dt: self.scenario.timing.control_period / self.scenario.timing.substeps as f64,
            epsilon: self.scenario.epsilon,
        }
    }

    fn metrics_parts(&self) -> MetricsParts<'_> {
        MetricsParts {
            monitor: &self.monitor,
            contact_substeps: &self.contact_substeps,
            contact_log: &self.contact_log,
            effort: &self.effort,
            saturation_count: &self.saturation_count,
            settled_since: &self.settled_since,
            names: self.scenario.agents.iter().map(|a| a.name.as_str()).collect(),
            time: self.time,
            steps: self.step_count,
            dt: self.scenario.timing.control_period / self.scenario.timing.substeps as f64,
            epsilon: self.scenario.epsilon,
        }
    }
}

/// What an episode's metrics are made of, taken out of a world at the episode's end
/// ([`World::take_episode`]): the JSON is built only when asked for ([`EpisodeRecord::to_json`]).
#[derive(Clone, Debug)]
pub struct EpisodeRecord {
    monitor: SafetyMonitor,
    contact_substeps: [Vec<u64>; 5],
    contact_log: Vec<ContactInterval>,
    effort: Vec<f64>,
    saturation_count: Vec<u64>,
    settled_since: Vec<Option<f64>>,
    names: Vec<String>,
    time: f64,
    steps: usize,
    dt: f64,
    epsilon: f64,
}

impl EpisodeRecord {
    /// The metrics, exactly as [`World::episode_metrics`] gave them at the episode's end.
    pub fn to_json(&self) -> Value {
        MetricsParts {
            monitor: &self.monitor,
            contact_substeps: &self.contact_substeps,
            contact_log: &self.contact_log,
            effort: &self.effort,
            saturation_count: &self.saturation_count,
            settled_since: &self.settled_since,
            names: self.names.iter().map(String::as_str).collect(),
            time: self.time,
            steps: self.steps,
            dt: self.dt,
            epsilon: self.epsilon,
        }
        .to_json()
    }
}

struct MetricsParts<'a> {
    monitor: &'a SafetyMonitor,
    contact_substeps: &'a [Vec<u64>; 5],
    contact_log: &'a [ContactInterval],
    effort: &'a [f64],
    saturation_count: &'a [u64],
    settled_since: &'a [Option<f64>],
    names: Vec<&'a str>,
    time: f64,
    steps: usize,
    dt: f64,
    epsilon: f64,
}

impl MetricsParts<'_> {
    fn to_json(&self) -> Value {
        let mut safety = self.monitor.to_json();
        let dt = self.dt;
        let n = self.names.len();
        for i in 0..n {
            for kind in [Kind::Collision, Kind::Obstacle, Kind::Boundary] {
                let c = self.contact_substeps[kind as usize][i];
                safety["agents"][i][kind.name()]["contact_substeps"] = json!(c);
                safety["agents"][i][kind.name()]["contact_time"] = json!(c as f64 * dt);
            }
        }
        for kind in [Kind::Collision, Kind::Obstacle, Kind::Boundary] {
            let total: u64 = self.contact_substeps[kind as usize].iter().sum();
            safety["totals"][kind.name()]["contact_substeps"] = json!(total);
        }
        let agents: Vec<Value> = (0..n)
            .map(|i| {
                json!({
                    "name": self.names[i],
                    "goal_reached": self.settled_since[i].is_some(),
                    "time_to_goal": self.settled_since[i],
                    "control_effort": self.effort[i],
                    "saturation_count": self.saturation_count[i],
                    "margins": safety["agents"][i],
                })
            })
            .collect();
        let contacts: Vec<Value> = self
            .contact_log
            .iter()
            .map(|c| json!({"kind": c.kind.name(), "a": c.a, "b": c.b, "start": c.start, "stop": c.stop}))
            .collect();
        json!({
            "time": self.time,
            "steps": self.steps,
            "substeps": self.monitor.substeps,
            "epsilon": self.epsilon,
            "agents": agents,
            "totals": safety["totals"],
            "pairs": safety["pairs"],
            "contacts": contacts,
            "all_goals_reached": self.settled_since.iter().all(|s| s.is_some()),
        })
    }
}

fn contact_kind_to_safety(k: ContactKind) -> Kind {
    match k {
        ContactKind::Agent => Kind::Collision,
        ContactKind::Obstacle => Kind::Obstacle,
        ContactKind::Boundary => Kind::Boundary,
    }
}

/// The grid cell of a point for cells of width `cell`.
fn grid_key(p: [f64; 3], cell: f64) -> [i64; 3] {
    p.map(|x| (x / cell).floor() as i64)
}

#[inline]
fn v3(a: [f64; 3]) -> Vector {
    Vector::new(a[0], a[1], a[2])
}

#[cfg(test)]
mod tests {
    use super::*;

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

    /// Large worlds search the sensed agents through a grid: the views must equal the
    /// all-agents search.
    #[test]
    fn grid_search_gives_the_same_local_views() {
        let cols = 12;
        let agents: Vec<_> = (0..cols * cols)
            .map(|k| {
                let (x, y) = ((k % cols) as f64 * 1.5 - 8.0, (k / cols) as f64 * 1.5 - 8.0);
                serde_json::json!({"name": format!("a{k}"), "radius": 0.5, "sensing_range": 2.0 + 0.01 * (k % 7) as f64,
                    "detection_range": 3.0, "dynamics": {"model": "unicycle"}, "input_bound": 5.0,
                    "initial": [x, y, 0.0], "goal": [x + 1.0, y, 0.0]})
            })
            .collect();
        let v = serde_json::json!({"workspace": {"center": [0, 0, 0], "radius": 40.0}, "obstacles": [],
            "agents": agents, "timing": {"control_period": 0.1, "substeps": 2}});
        let mut world = World::new(Scenario::from_value(&v).unwrap());
        assert!(!world.grid.is_empty());
        let mut rng = Rng::new(1);
        for _ in 0..30 {
            let u: Vec<f64> = (0..2 * cols * cols).map(|_| rng.range(-4.0, 4.0)).collect();
            world.step(&u).unwrap();
            let mut brute = std::mem::take(&mut world.grid);
            let all: Vec<_> = (0..world.n_agents()).map(|i| world.local_view(i)).collect();
            std::mem::swap(&mut world.grid, &mut brute);
            for (i, view) in all.iter().enumerate() {
                assert_eq!(&world.local_view(i), view, "agent {i}");
            }
        }
    }
}
