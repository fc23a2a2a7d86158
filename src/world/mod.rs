//! The simulated world: agents, obstacles and the workspace boundary in Rapier, with
//! disturbances, model mismatch, contact reporting, ray-cast obstacle sensing and the
//! exact safety monitor. Worlds of kinematic unicycles integrate their poses as Rapier
//! would without running its pipeline (see DEVELOPERS.md, "Kinematic worlds").
//!
//! [`World::new`] and [`World::reset`] build the Rapier world (`build.rs`). One control
//! step, [`World::step_into`] (`plant.rs`):
//! 1. the actions are checked, projected onto ‖u_i‖ ≤ ū_i (saturations counted) and
//!    their effort ∫‖u_i‖² dt added;
//! 2. each physics substep draws every agent's disturbance at the substep's midpoint
//!    (`disturbance.rs`) and applies its input (`plant.rs`: force and torque on the Rapier
//!    body, or the kinematic pose update `integrate_kinematic`); rigid-body worlds then
//!    step Rapier, confirm its narrow-phase contacts on the exact geometry (`contacts.rs`)
//!    and record the exact margins in the [`SafetyMonitor`]; kinematic worlds record the
//!    margins first (the monitor also lists the agent pairs near contact) and decide
//!    contacts on the exact geometry alone. The substep's contacts, margins and
//!    violations are folded into the [`StepReport`]. Before any of that reads them, the
//!    agents' states are checked finite: a non-finite one stops the step with
//!    [`ActionError::NonFiniteState`] naming the agent, and the world refuses every
//!    further step until `reset()`;
//! 3. after the last substep every agent casts its rays and refits its obstacle spheres
//!    (`sensing.rs`), the goal and stall status are updated (`goal.rs`, `stall.rs`) and the agent grid of large
//!    worlds is rebuilt (`view.rs`).
//!
//! A controller then reads [`World::local_view`] (`view.rs`); the episode's metrics are
//! [`World::episode_metrics`] (`episode.rs`).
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
mod build;
pub mod contacts;
pub mod disturbance;
mod episode;
mod goal;
mod plant;
pub mod sensing;
pub mod stall;
pub mod view;

use rapier3d_f64::prelude::*;

pub use contacts::{ContactEvent, ContactInterval, ContactKind, CONTACT_DISTANCE};
pub use episode::{AgentMargins, AgentMetrics, EpisodeMetrics, EpisodeRecord, KindMargin, KindTotals};
pub use plant::{ActionError, StepReport};
pub use view::{view_capacities, view_capacity, AgentStates, LocalView, ReconstructedObstacle, SensedAgent};

use crate::config::Scenario;
use crate::dynamics::rigid_body::euler_from_quaternion;
use crate::dynamics::{Dynamics, DynamicsModel};
use crate::rng::Rng;
use crate::safety::SafetyMonitor;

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
    /// ‖d‖² of each ray direction (parry's `a`).
    direction_norms: Vec<f64>,
    /// Agent i's fits of the obstacles it has hit, sorted by obstacle.
    known: Vec<Vec<sensing::Known>>,
    last_scan: Vec<Vec<[f64; 3]>>,
    monitor: SafetyMonitor,
    /// The contacts open now, sorted by key, each with the index of its interval in
    /// `contact_log`.
    open_contacts: Vec<((ContactKind, usize, usize), usize)>,
    /// Scratch of the open contacts' update (the previous substep's list).
    open_scratch: Vec<((ContactKind, usize, usize), usize)>,
    contact_log: Vec<ContactInterval>,
    effort: Vec<f64>,
    /// `contact_substeps[kind][i]`.
    contact_substeps: crate::safety::KindRows<u64>,
    /// Scratch for the (kind, agent) pairs in contact at one substep.
    touch_scratch: Vec<(usize, usize)>,
    /// Scratch for the pairs in contact at the end of one substep (sorted).
    active_scratch: Vec<(ContactKind, usize, usize)>,
    /// Scratch for the agent pairs whose clearance is within reach of a contact.
    close_pairs: Vec<(usize, usize)>,
    /// All agents are kinematic unicycles: their poses are integrated here, exactly as
    /// Rapier's solver would, and Rapier holds no agent (see DEVELOPERS.md).
    kinematic: bool,
    /// The obstacles in a grid, for the rays of worlds with many obstacles
    /// (more than `sensing::GRID_MIN_OBSTACLES`).
    obstacle_index: Option<sensing::ObstacleIndex>,
    /// Scratch for the obstacles near an agent (a superset of those within reach of b_i)
    /// and those within reach, prepared for the rays.
    near_obstacles: Vec<u32>,
    ray_targets: Vec<sensing::RayTarget>,
    saturation_count: Vec<u64>,
    settled_since: Vec<Option<f64>>,
    /// Stall detection (`stall.rs`).
    stall: stall::StallTracker,
    /// The agents off their goal positions at the last control step (set with the goal
    /// status, read by the stall status).
    stall_scratch: Vec<bool>,
    /// Each agent's goal error at the last control step (n_agents × n_state).
    goal_errors: Vec<f64>,
    positions: Vec<[f64; 3]>,
    pitches: Vec<f64>,
    /// Uniform grid of the agents for the sensed-agent search of large worlds (more than
    /// `view::GRID_MIN_AGENTS`; empty otherwise); cells are wider than every d_i.
    grid: crate::safety::grid::Grid,
    /// Set when a step produced a non-finite state: every step returns it until `reset()`.
    failed: Option<ActionError>,
}

impl World {
    /// Hint the façade's own fields (apart from Rapier's sets) into cache: the first
    /// stage of [`crate::prefetch`], which reads nothing, so that [`World::prefetch`]
    /// later finds the vectors' headers in cache.
    pub fn prefetch_fields(&self) {
        use crate::prefetch::value;
        value(&self.scenario);
        value(&self.model);
        value(&self.plants);
        value(&self.boundary);
        value(&self.seed);
        value(&self.time);
        value(&self.step_count);
        value(&self.disturbance_rngs);
        value(&self.sensing_rngs);
        value(&self.directions);
        value(&self.direction_norms);
        value(&self.known);
        value(&self.last_scan);
        value(&self.monitor);
        value(&self.open_contacts);
        value(&self.open_scratch);
        value(&self.contact_log);
        value(&self.effort);
        value(&self.contact_substeps);
        value(&self.touch_scratch);
        value(&self.active_scratch);
        value(&self.close_pairs);
        value(&self.kinematic);
        value(&self.obstacle_index);
        value(&self.near_obstacles);
        value(&self.ray_targets);
        value(&self.saturation_count);
        value(&self.settled_since);
        value(&self.stall);
        value(&self.stall_scratch);
        value(&self.goal_errors);
        value(&self.positions);
        value(&self.pitches);
        value(&self.grid);
        value(&self.failed);
    }

    /// Hint the per-agent blocks a step of this world reads into cache: the second stage
    /// of [`crate::prefetch`] (after [`World::prefetch_fields`]).
    pub fn prefetch(&self) {
        use crate::prefetch::slice;
        slice(&self.scenario.agents);
        slice(&self.plants);
        slice(&self.disturbance_rngs);
        slice(&self.sensing_rngs);
        slice(&self.directions);
        slice(&self.direction_norms);
        slice(&self.known);
        slice(&self.last_scan);
        slice(&self.open_contacts);
        slice(&self.open_scratch);
        slice(&self.effort);
        slice(self.contact_substeps.as_slice());
        slice(&self.touch_scratch);
        slice(&self.active_scratch);
        slice(&self.close_pairs);
        slice(&self.near_obstacles);
        slice(&self.ray_targets);
        slice(&self.saturation_count);
        slice(&self.settled_since);
        slice(&self.stall_scratch);
        slice(&self.goal_errors);
        slice(&self.positions);
        slice(&self.pitches);
        self.stall.prefetch();
        self.monitor.prefetch();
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

    /// The world's dynamics model (every agent's).
    pub fn model_enum(&self) -> &DynamicsModel {
        &self.model
    }

    /// ṗ_j of a rigid body (world frame), as in its state z_j; zero for kinematic agents,
    /// whose state has no velocity.
    pub fn linear_velocity(&self, j: usize) -> [f64; 3] {
        if self.kinematic {
            return [0.0; 3];
        }
        let v = self.physics.bodies[self.plants[j].body].linvel();
        [v.x, v.y, v.z]
    }

    pub fn positions(&self) -> &[[f64; 3]] {
        &self.positions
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
}

#[inline]
fn v3(a: [f64; 3]) -> Vector {
    Vector::new(a[0], a[1], a[2])
}
