//! Per-agent observation vectors for learning agents, built from the agent's
//! [`LocalView`] only (plus its own last applied input), so an observation carries
//! nothing the agent could not sense.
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

/// Scratch of [`Observer::observe_view_with`]: (distance, index) of the sensed agents
/// in range and of the reconstructed obstacles, sorted per observation.
#[derive(Clone, Debug, Default)]
pub struct ObserveScratch {
    agents: Vec<(f64, usize)>,
    obstacles: Vec<(f64, usize)>,
}

impl ObserveScratch {
    pub fn prefetch(&self) {
        crate::prefetch::slice(&self.agents);
        crate::prefetch::slice(&self.obstacles);
    }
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
        let model_enum = &world.scenario().agents[i].dynamics;
        let model = world.model();
        let d = spatial_dim(model);
        out.iter_mut().for_each(|x| *x = 0.0);
        let mut k = 0;
        let mut put = |out: &mut [f32], x: f64| {
            out[k] = x as f32;
            k += 1;
        };
        // error and last input
        let ns = model.n_state();
        let mut e = [0.0; MAX_STATE];
        model.error(&view.state, &view.goal, &mut e[..ns]);
        for &x in &e[..ns] {
            put(out, x);
        }
        let m = model.n_input();
        for &u in &self.last_input[i * m..(i + 1) * m] {
            put(out, u / view.input_bound);
        }
        let p_i = world.positions()[i];
        let v_i = self.velocity(model_enum, i, &view.state);
        let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
        let norm = |a: [f64; 3]| (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
        let agent_slot = 2 + 2 * d;
        // neighbours, in N_i's order
        let base = k;
        for (slot, &j) in view.neighbours.iter().take(self.spec.max_neighbours).enumerate() {
            let Some(s) = view.sensed.iter().find(|s| s.index == j) else { continue };
            let dp = sub(s.position, p_i);
            let dv = sub(self.velocity(model_enum, j, &s.state), v_i);
            let o = &mut out[base + slot * agent_slot..base + (slot + 1) * agent_slot];
            write_agent_slot(o, d, dp, dv, view.sensing_range - norm(dp));
        }
        k = base + self.spec.max_neighbours * agent_slot;
        // nearest agents within d_i
        let near = &mut scratch.agents;
        near.clear();
        near.extend(
            view.sensed.iter().enumerate().filter(|(_, s)| s.in_range).map(|(n, s)| (norm(sub(s.position, p_i)), n)),
        );
        near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let base = k;
        for (slot, &(dist, n)) in near.iter().take(self.spec.k_agents).enumerate() {
            let s = &view.sensed[n];
            let dp = sub(s.position, p_i);
            let dv = sub(self.velocity(model_enum, s.index, &s.state), v_i);
            let o = &mut out[base + slot * agent_slot..base + (slot + 1) * agent_slot];
            write_agent_slot(o, d, dp, dv, dist - view.radius - s.radius);
        }
        k = base + self.spec.k_agents * agent_slot;
        // nearest reconstructed obstacles by clearance
        let obstacle_slot = 3 + d;
        let obs = &mut scratch.obstacles;
        obs.clear();
        obs.extend(
            view.obstacles.iter().enumerate().map(|(n, o)| (norm(sub(o.center, p_i)) - view.radius - o.radius, n)),
        );
        obs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let base = k;
        for (slot, &(clearance, n)) in obs.iter().take(self.spec.k_obstacles).enumerate() {
            let ob = &view.obstacles[n];
            let dc = sub(ob.center, p_i);
            let o = &mut out[base + slot * obstacle_slot..base + (slot + 1) * obstacle_slot];
            o[0] = 1.0;
            for c in 0..d {
                o[1 + c] = dc[c] as f32;
            }
            o[1 + d] = ob.radius as f32;
            o[2 + d] = clearance as f32;
        }
        k = base + self.spec.k_obstacles * obstacle_slot;
        // workspace boundary (known a priori)
        let to_center = sub(view.workspace.center, p_i);
        out[k] = (view.workspace.radius - view.radius - norm(to_center)) as f32;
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
