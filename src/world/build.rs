//! Building the world: [`World::new`] and [`World::reset`], which rebuilds the Rapier
//! world (bodies, colliders, integration parameters) in a fixed insertion order, so that
//! the same seed replays bit for bit.

use rapier3d_f64::prelude::*;

use super::contacts::ColliderKind;
use super::{boundary, sensing, v3, Plant, World};
use crate::config::Scenario;
use crate::dynamics::rigid_body::quaternion_from_euler;
use crate::dynamics::DynamicsModel;
use crate::geometry::{fibonacci_directions, ring_directions};
use crate::rng::Rng;
use crate::safety::grid::Grid;
use crate::safety::{KindRows, SafetyMonitor, SafetySpec};

/// Natural frequency [Hz] of contacts with fixed bodies (Rapier's default is 60).
const STATIC_CONTACT_FREQUENCY: f64 = 240.0;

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
            direction_norms: directions.iter().map(|d| (d[0] * d[0]) + (d[1] * d[1]) + (d[2] * d[2])).collect(),
            directions,
            known: Vec::new(),
            last_scan: vec![Vec::new(); n],
            open_contacts: Vec::new(),
            open_scratch: Vec::new(),
            contact_log: Vec::new(),
            effort: vec![0.0; n],
            contact_substeps: KindRows::new(n, 0),
            touch_scratch: Vec::new(),
            active_scratch: Vec::new(),
            close_pairs: Vec::new(),
            kinematic: matches!(scenario.agents[0].dynamics, DynamicsModel::Unicycle(_)),
            obstacle_index: None,
            near_obstacles: Vec::new(),
            ray_targets: Vec::new(),
            grid: Grid::default(),
            failed: None,
            saturation_count: vec![0; n],
            settled_since: vec![None; n],
            stall: Default::default(),
            stall_scratch: Vec::with_capacity(n),
            goal_errors: Vec::new(),
            positions: vec![[0.0; 3]; n],
            pitches: vec![0.0; n],
            scenario,
        };
        w.reset(None);
        w
    }

    /// Rebuild the world at t = 0 from the scenario. Same seed ⇒ bit-identical replay.
    pub fn reset(&mut self, seed: Option<u64>) {
        let s = &self.scenario;
        let seed = seed.unwrap_or(s.seed);
        self.seed = seed;
        self.failed = None;
        let n = s.n_agents();
        let substep = s.timing.control_period / s.timing.substeps as f64;
        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::ZERO; // gravity is per agent (dynamics.gravity), applied as a force
        physics.integration_parameters.dt = substep;
        // Stiff static contacts: the boundary and obstacles are walls, not cushions.
        physics.integration_parameters.static_contact_softness = SpringCoefficients::new(STATIC_CONTACT_FREQUENCY, 1.0);
        // The obstacles in reach of the rays (b_i with its rounding room, as `scan` uses).
        self.obstacle_index = (s.obstacles.len() > sensing::GRID_MIN_OBSTACLES).then(|| {
            let b = s.agents.iter().map(|a| a.detection_range).fold(0.0, f64::max);
            sensing::ObstacleIndex::new(&s.obstacles, b * (1.0 + 1e-9) + 1e-9)
        });

        // Kinematic worlds hold no Rapier bodies at all: poses are integrated in
        // `integrate_kinematic`, contacts decided on the exact geometry, rays cast on the
        // obstacle balls directly.
        let kinematic = self.kinematic;
        // Fixed obstacles.
        // One shape per distinct radius, shared by the colliders that have it: Rapier's
        // broad and narrow phases read every collider's shape at every substep, and 10,000
        // balls each in their own heap block are 10,000 cache misses where one shared
        // ball is none (the shapes are never mutated, so the simulation is the same).
        let mut balls: std::collections::HashMap<u64, SharedShape> = std::collections::HashMap::new();
        let mut ball = |r: f64| balls.entry(r.to_bits()).or_insert_with(|| SharedShape::ball(r)).clone();
        for (l, o) in s.obstacles.iter().enumerate().filter(|_| !kinematic) {
            let body = physics.insert_body(RigidBodyBuilder::fixed().translation(v3(o.center)));
            let col = ColliderBuilder::new(ball(o.radius))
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
            let col = ColliderBuilder::new(ball(a.radius))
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
        self.known.clear();
        self.known.resize(n, Vec::new());
        self.monitor = SafetyMonitor::new(SafetySpec::from_scenario(s));
        self.open_contacts.clear();
        self.contact_log.clear();
        self.effort = vec![0.0; n];
        self.contact_substeps = KindRows::new(n, 0);
        self.saturation_count = vec![0; n];
        self.settled_since = vec![None; n];
        self.stall = super::stall::StallTracker::new(n, s.timing.control_period);
        self.refresh_geometry();
        self.scan();
        self.update_goal_status();
        self.update_stall_status();
        self.update_grid();
    }
}
