//! Per-agent observation vectors for learning agents, built from the agent's
//! [`LocalView`] only (plus its own last applied input), so an observation carries
//! nothing the agent could not sense. The task reads the same data from the world
//! without building the views ([`Observer::observe_world_with`], equal bit for bit).
//!
//! Layout (float32, D = 2 for planar models, 3 otherwise; fixed size per scenario and
//! [`ObservationSpec`]), in this order:
//!
//! | block | size | content |
//! |---|---|---|
//! | `error` | n_state | e = z_i − z_i,des, angles wrapped to (−π, π] (rigid bodies: the last 6 are ṗ_i, ω_i, the own velocities) |
//! | `last_input` | n_input | u_i applied in the previous step / ū_i (unicycle: its velocities v, ω) |
//! | `neighbours` | max_neighbours × (2 + 2D) | per j ∈ N_i in N_i's order: mask, p_j − p_i, v_j − v_i, connectivity margin d_i − ‖p_j − p_i‖ |
//! | `agents` | k_agents × (2 + 2D) | the k nearest agents in R_i(t) (within d_i): mask, p_j − p_i, v_j − v_i, clearance ‖p_j − p_i‖ − r_i − r_j |
//! | `obstacles` | k_obstacles × (2 + D + 1) | the k nearest reconstructed obstacles: mask, ĉ − p_i, r̂, clearance ‖ĉ − p_i‖ − r_i − r̂ |
//! | `boundary` | 1 + D | r_W − r_i − ‖p_i − p_W‖, p_W − p_i |
//!
//! Padding slots are all zeros (mask 0). Velocities v_j come from the sensed state for
//! rigid bodies (ṗ_j); the kinematic unicycle's state has none, so for it v_j is the
//! finite difference of p_j over the last control period (0 at reset: Assumption 3).

use crate::config::Scenario;
use crate::dynamics::{Dynamics, DynamicsModel, MAX_STATE};
use crate::geometry::dist;
use crate::world::{LocalView, World};

/// Sizes of the padded blocks.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ObservationSpec {
    /// Slots for N_i (neighbours beyond this many are left out, in N_i's order).
    pub max_neighbours: usize,
    /// Slots for the nearest agents within the sensing range d_i.
    pub k_agents: usize,
    /// Slots for the nearest reconstructed obstacles.
    pub k_obstacles: usize,
}

impl ObservationSpec {
    /// Defaults: room for every N_i of the scenario, the 4 nearest agents, and every
    /// obstacle up to 4 (capped by what exists).
    pub fn default_for(s: &Scenario) -> ObservationSpec {
        let n = s.n_agents();
        let max_n = s.neighbours.iter().map(Vec::len).max().unwrap_or(0);
        ObservationSpec {
            max_neighbours: max_n.clamp(1, 8),
            k_agents: (n.saturating_sub(1)).clamp(1, 4),
            k_obstacles: s.obstacles.len().clamp(1, 4),
        }
    }

    /// Named blocks as (name, offset, length, slot size).
    pub fn layout(&self, model: &dyn Dynamics) -> Vec<(&'static str, usize, usize, usize)> {
        let d = spatial_dim(model);
        let blocks = [
            ("error", 1, model.n_state()),
            ("last_input", 1, model.n_input()),
            ("neighbours", self.max_neighbours, 2 + 2 * d),
            ("agents", self.k_agents, 2 + 2 * d),
            ("obstacles", self.k_obstacles, 3 + d),
            ("boundary", 1, 1 + d),
        ];
        let mut off = 0;
        blocks
            .iter()
            .map(|&(name, slots, size)| {
                let b = (name, off, slots * size, size);
                off += slots * size;
                b
            })
            .collect()
    }

    pub fn dim(&self, model: &dyn Dynamics) -> usize {
        self.layout(model).iter().map(|b| b.2).sum()
    }
}

pub fn spatial_dim(model: &dyn Dynamics) -> usize {
    if model.planar() {
        2
    } else {
        3
    }
}

/// Scratch of [`Observer::observe_view_with`] and [`Observer::observe_world_with`]: the
/// sensed agents in range (distance, order, p_j, v_j, r_j) and the reconstructed
/// obstacles (clearance, order, centre, radius), sorted per observation, and the grid's
/// candidate agents.
#[derive(Clone, Debug, Default)]
pub struct ObserveScratch {
    agents: Vec<NearAgent>,
    obstacles: Vec<NearObstacle>,
    candidates: Vec<usize>,
}

/// A sensed agent in range: distance, order in the view, p_j, v_j, r_j.
#[derive(Clone, Copy, Debug)]
struct NearAgent(f64, usize, [f64; 3], [f64; 3], f64);

/// A reconstructed obstacle: clearance, order in the view, centre, radius.
#[derive(Clone, Copy, Debug)]
struct NearObstacle(f64, usize, [f64; 3], f64);

impl ObserveScratch {
    pub fn prefetch(&self) {
        crate::prefetch::slice(&self.agents);
        crate::prefetch::slice(&self.obstacles);
        crate::prefetch::slice(&self.candidates);
    }
}

/// Agent i's own part of an observation: its goal error and the data its slots are
/// taken relative to.
struct Own<'a> {
    i: usize,
    error: &'a [f64],
    input_bound: f64,
    position: [f64; 3],
    velocity: [f64; 3],
    radius: f64,
    sensing_range: f64,
    workspace: &'a crate::config::Workspace,
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

/// What an observation needs beyond the local view: each agent's own last input and
/// the velocity estimate of kinematic agents. Updated by the caller around each step.
#[derive(Clone, Debug)]
pub struct Observer {
    pub spec: ObservationSpec,
    /// Row-major n_agents × n_input, the inputs applied in the previous step.
    last_input: Vec<f64>,
    /// Finite-difference velocities (used for models whose state has none).
    velocities: Vec<[f64; 3]>,
    positions_before: Vec<[f64; 3]>,
}

impl Observer {
    pub fn prefetch(&self) {
        use crate::prefetch::slice;
        slice(&self.last_input);
        slice(&self.velocities);
        slice(&self.positions_before);
    }

    pub fn new(spec: ObservationSpec, world: &World) -> Observer {
        let n = world.n_agents();
        Observer {
            spec,
            last_input: vec![0.0; n * world.n_input()],
            velocities: vec![[0.0; 3]; n],
            positions_before: vec![[0.0; 3]; n],
        }
    }

    pub fn dim(&self, world: &World) -> usize {
        self.spec.dim(world.model())
    }

    /// After a reset: no previous input, velocities zero.
    pub fn reset(&mut self, world: &World) {
        let n = world.n_agents();
        self.last_input.clear();
        self.last_input.resize(n * world.n_input(), 0.0);
        self.velocities.clear();
        self.velocities.resize(n, [0.0; 3]);
        self.positions_before.clear();
        self.positions_before.extend_from_slice(world.positions());
    }

    /// Call just before `world.step`.
    pub fn before_step(&mut self, world: &World) {
        self.positions_before.clear();
        self.positions_before.extend_from_slice(world.positions());
    }

    /// Call just after `world.step` with the inputs it applied.
    pub fn after_step(&mut self, world: &World, applied: &[f64]) {
        self.last_input.copy_from_slice(applied);
        let h = world.scenario().timing.control_period;
        for (v, (p, q)) in self.velocities.iter_mut().zip(world.positions().iter().zip(&self.positions_before)) {
            *v = [(p[0] - q[0]) / h, (p[1] - q[1]) / h, (p[2] - q[2]) / h];
        }
    }

    fn velocity(&self, model: &DynamicsModel, index: usize, state: &[f64]) -> [f64; 3] {
        match model {
            DynamicsModel::RigidBody(_) => [state[6], state[7], state[8]],
            DynamicsModel::Unicycle(_) => self.velocities[index],
        }
    }

    /// Write agent i's observation into `out` (length [`Observer::dim`]).
    pub fn observe(&self, world: &World, i: usize, out: &mut [f32]) {
        let view = world.local_view(i);
        self.observe_view(world, &view, out);
    }

    /// [`Observer::observe`] from agent i's local view (`view.agent`), already built.
    pub fn observe_view(&self, world: &World, view: &LocalView, out: &mut [f32]) {
        self.observe_view_with(world, view, out, &mut ObserveScratch::default());
    }

    /// [`Observer::observe_view`] with caller-kept scratch for the distance orderings (no
    /// allocation per observation once it has grown).
    pub fn observe_view_with(&self, world: &World, view: &LocalView, out: &mut [f32], scratch: &mut ObserveScratch) {
        let i = view.agent;
        let model = world.model();
        let ns = model.n_state();
        let mut e = [0.0; MAX_STATE];
        model.error(&view.state, &view.goal, &mut e[..ns]);
        let model_enum = &world.scenario().agents[i].dynamics;
        let p_i = world.positions()[i];
        let own = Own {
            i,
            error: &e[..ns],
            input_bound: view.input_bound,
            position: p_i,
            velocity: self.velocity(model_enum, i, &view.state),
            radius: view.radius,
            sensing_range: view.sensing_range,
            workspace: &view.workspace,
        };
        let neighbours = view.neighbours.iter().map(|&j| {
            let s = view.sensed.iter().find(|s| s.index == j)?;
            Some((s.position, self.velocity(model_enum, j, &s.state)))
        });
        scratch.agents.clear();
        scratch.agents.extend(view.sensed.iter().enumerate().filter(|(_, s)| s.in_range).map(|(n, s)| {
            NearAgent(norm(sub(s.position, p_i)), n, s.position, self.velocity(model_enum, s.index, &s.state), s.radius)
        }));
        scratch.obstacles.clear();
        scratch.obstacles.extend(
            view.obstacles
                .iter()
                .enumerate()
                .map(|(n, o)| NearObstacle(norm(sub(o.center, p_i)) - view.radius - o.radius, n, o.center, o.radius)),
        );
        self.write(model, &own, neighbours, scratch, out);
    }

    /// [`Observer::observe`] of agent i read from the world directly, without building its
    /// local view: the same observation, bit for bit (the same data the view would copy:
    /// the world's goal error of its last control step, positions, velocities, radii, the
    /// agent's own obstacle fits). For readers that observe every agent at every step.
    pub fn observe_world_with(&self, world: &World, i: usize, out: &mut [f32], scratch: &mut ObserveScratch) {
        let sc = world.scenario();
        let a = &sc.agents[i];
        let pos = world.positions();
        let p_i = pos[i];
        let own = Own {
            i,
            error: world.goal_error(i),
            input_bound: a.input_bound,
            position: p_i,
            velocity: self.world_velocity(world, i),
            radius: a.radius,
            sensing_range: a.sensing_range,
            workspace: &sc.workspace,
        };
        // N_i never holds i itself, and every other agent is a candidate of the view
        let neighbours = sc.neighbours[i].iter().map(|&j| (j != i).then(|| (pos[j], self.world_velocity(world, j))));
        let mut candidates = std::mem::take(&mut scratch.candidates);
        scratch.agents.clear();
        world.for_each_view_candidate(i, &mut candidates, |j| {
            // the view's R_i(t) test, then the observation's own distance
            if j != i && dist(p_i, pos[j]) < a.sensing_range {
                let p_j = pos[j];
                scratch.agents.push(NearAgent(
                    norm(sub(p_j, p_i)),
                    j,
                    p_j,
                    self.world_velocity(world, j),
                    sc.agents[j].radius,
                ));
            }
        });
        scratch.candidates = candidates;
        scratch.obstacles.clear();
        scratch.obstacles.extend(
            world.fits(i).enumerate().map(|(n, (center, radius))| {
                NearObstacle(norm(sub(center, p_i)) - a.radius - radius, n, center, radius)
            }),
        );
        self.write(world.model(), &own, neighbours, scratch, out);
    }

    /// The velocity of agent j an observation uses: ṗ_j of the state (rigid bodies) or
    /// the finite difference (kinematic models).
    fn world_velocity(&self, world: &World, j: usize) -> [f64; 3] {
        match world.model_enum() {
            DynamicsModel::RigidBody(_) => world.linear_velocity(j),
            DynamicsModel::Unicycle(_) => self.velocities[j],
        }
    }

    /// Write the observation of `own` (the module doc's layout): `neighbours` yields N_i's
    /// slots in order (None: not sensed), `scratch` holds the agents in range and the
    /// obstacles, unsorted.
    fn write(
        &self,
        model: &dyn Dynamics,
        own: &Own<'_>,
        neighbours: impl Iterator<Item = Option<([f64; 3], [f64; 3])>>,
        scratch: &mut ObserveScratch,
        out: &mut [f32],
    ) {
        let d = spatial_dim(model);
        out.iter_mut().for_each(|x| *x = 0.0);
        let mut k = 0;
        for &x in own.error {
            out[k] = x as f32;
            k += 1;
        }
        let m = model.n_input();
        for &u in &self.last_input[own.i * m..(own.i + 1) * m] {
            out[k] = (u / own.input_bound) as f32;
            k += 1;
        }
        let (p_i, v_i) = (own.position, own.velocity);
        let agent_slot = 2 + 2 * d;
        // neighbours, in N_i's order
        let base = k;
        for (slot, nb) in neighbours.take(self.spec.max_neighbours).enumerate() {
            let Some((p_j, v_j)) = nb else { continue };
            let dp = sub(p_j, p_i);
            let o = &mut out[base + slot * agent_slot..base + (slot + 1) * agent_slot];
            write_agent_slot(o, d, dp, sub(v_j, v_i), own.sensing_range - norm(dp));
        }
        k = base + self.spec.max_neighbours * agent_slot;
        // nearest agents within d_i
        let near = &mut scratch.agents;
        near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let base = k;
        for (slot, &NearAgent(dist, _, p_j, v_j, r_j)) in near.iter().take(self.spec.k_agents).enumerate() {
            let o = &mut out[base + slot * agent_slot..base + (slot + 1) * agent_slot];
            write_agent_slot(o, d, sub(p_j, p_i), sub(v_j, v_i), dist - own.radius - r_j);
        }
        k = base + self.spec.k_agents * agent_slot;
        // nearest reconstructed obstacles by clearance
        let obstacle_slot = 3 + d;
        let obs = &mut scratch.obstacles;
        obs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let base = k;
        for (slot, &NearObstacle(clearance, _, center, radius)) in obs.iter().take(self.spec.k_obstacles).enumerate() {
            let dc = sub(center, p_i);
            let o = &mut out[base + slot * obstacle_slot..base + (slot + 1) * obstacle_slot];
            o[0] = 1.0;
            for c in 0..d {
                o[1 + c] = dc[c] as f32;
            }
            o[1 + d] = radius as f32;
            o[2 + d] = clearance as f32;
        }
        k = base + self.spec.k_obstacles * obstacle_slot;
        // workspace boundary (known a priori)
        let to_center = sub(own.workspace.center, p_i);
        out[k] = (own.workspace.radius - own.radius - norm(to_center)) as f32;
        for c in 0..d {
            out[k + 1 + c] = to_center[c] as f32;
        }
        debug_assert_eq!(k + 1 + d, out.len());
    }
}

fn write_agent_slot(o: &mut [f32], d: usize, dp: [f64; 3], dv: [f64; 3], margin: f64) {
    o[0] = 1.0;
    for c in 0..d {
        o[1 + c] = dp[c] as f32;
        o[1 + d + c] = dv[c] as f32;
    }
    o[1 + 2 * d] = margin as f32;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Scenario;
    use crate::rng::Rng;

    /// A lattice of `cols`² agents of `model` among obstacles (81 agents: more than the
    /// 64 above which the views search a grid of the agents).
    fn lattice(model: &str, cols: usize) -> Scenario {
        let agents: Vec<_> = (0..cols * cols)
            .map(|k| {
                let (x, y) = ((k % cols) as f64 * 1.5 - 6.0, (k / cols) as f64 * 1.5 - 6.0);
                let z = if model == "unicycle" { 0.0 } else { 0.3 * (k % 3) as f64 };
                let (initial, goal) = if model == "unicycle" {
                    (serde_json::json!([x, y, 0.1 * k as f64]), serde_json::json!([x + 1.0, y, 0.0]))
                } else {
                    let mut s = vec![0.0; 12];
                    s[..3].copy_from_slice(&[x, y, z]);
                    let mut g = s.clone();
                    g[0] += 1.0;
                    (serde_json::json!(s), serde_json::json!(g))
                };
                let dynamics = if model == "unicycle" {
                    serde_json::json!({"model": "unicycle"})
                } else {
                    serde_json::json!({"model": "rigid_body", "mass": 2.0, "inertia": [0.1, 0.1, 0.1]})
                };
                serde_json::json!({"name": format!("a{k}"), "radius": 0.4, "sensing_range": 2.0 + 0.01 * (k % 5) as f64,
                    "detection_range": 3.0, "dynamics": dynamics, "input_bound": 5.0,
                    "initial": initial, "goal": goal})
            })
            .collect();
        let obstacles: Vec<_> = (0..cols - 1)
            .map(|k| serde_json::json!({"center": [k as f64 * 1.5 - 5.25, -5.25 + 1.5 * (k % 3) as f64, 0.0], "radius": 0.3}))
            .collect();
        let v = serde_json::json!({"workspace": {"center": [0, 0, 0], "radius": 30.0}, "obstacles": obstacles,
            "agents": agents, "timing": {"control_period": 0.1, "substeps": 2}, "sensing": {"rays": 24}});
        Scenario::from_value(&v).unwrap()
    }

    /// Reading the world directly gives the observation its local view gives, bit for bit,
    /// in small and grid-searched worlds of both models, with obstacle fits.
    #[test]
    fn observing_the_world_directly_equals_observing_the_local_view() {
        for (model, cols) in [("unicycle", 4), ("unicycle", 9), ("rigid_body", 3), ("rigid_body", 9)] {
            let mut world = World::new(lattice(model, cols));
            let (n, m) = (world.n_agents(), world.n_input());
            let mut obs = Observer::new(ObservationSpec::default_for(world.scenario()), &world);
            obs.reset(&world);
            let d = obs.dim(&world);
            let mut rng = Rng::new(7);
            let mut scratch = ObserveScratch::default();
            let (mut a, mut b) = (vec![0.0f32; d], vec![0.0f32; d]);
            let mut fits = 0;
            for step in 0..12 {
                for i in 0..n {
                    obs.observe(&world, i, &mut a);
                    obs.observe_world_with(&world, i, &mut b, &mut scratch);
                    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    assert_eq!(bits(&a), bits(&b), "{model} {cols}x{cols}, step {step}, agent {i}");
                    fits += world.fits(i).count();
                }
                let u: Vec<f64> = (0..n * m).map(|_| rng.range(-2.0, 2.0)).collect();
                obs.before_step(&world);
                world.step(&u).unwrap();
                obs.after_step(&world, &u);
            }
            assert!(fits > 0, "{model}: no agent fitted an obstacle");
        }
    }
}
