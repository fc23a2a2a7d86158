//! What one agent may know: its local view. Controllers (the DNMPC of `mpc/`, the
//! simple reference laws) read only this type, so "no global information" is enforced
//! by construction: there is no path from a `LocalView` to the world. Views are built
//! here ([`LocalView::fill`]) from any [`AgentStates`]: the world's ([`World::local_view`];
//! large worlds find the sensed agents through a uniform grid of the agents) or the
//! nominal plant's true states.

use super::World;
use crate::config::{Scenario, Workspace};
use crate::geometry::dist;
use crate::safety::grid::cell_for_reach;

/// Worlds with more agents than this find the agents within d_i through a uniform grid.
const GRID_MIN_AGENTS: usize = 64;

/// The most other agents agent i's local view can hold while no two agents overlap:
/// N_i plus the agents within d_i, capped at N − 1. Disjoint spheres of radius r (the
/// smallest agent radius) with centres within d_i of p_i, agent i's own included, lie in
/// the ball of radius d_i + r, so at most ((d_i + r)/r)^dim − 1 others are in range (dim
/// 2 for planar models). It depends on the agent's neighbourhood, not on N: what the
/// DNMPC sizes each agent's workspace for. A view with more (overlapping agents) is
/// still handled; the buffers then grow.
pub fn view_capacity(scenario: &Scenario, i: usize) -> usize {
    capacity_with(scenario, i, smallest_radius(scenario))
}

/// [`view_capacity`] of every agent (the smallest radius found once).
pub fn view_capacities(scenario: &Scenario) -> Vec<usize> {
    let r = smallest_radius(scenario);
    (0..scenario.n_agents()).map(|i| capacity_with(scenario, i, r)).collect()
}

fn smallest_radius(scenario: &Scenario) -> f64 {
    scenario.agents.iter().map(|a| a.radius).fold(f64::INFINITY, f64::min)
}

fn capacity_with(scenario: &Scenario, i: usize, r: f64) -> usize {
    let others = scenario.n_agents().saturating_sub(1);
    let dim = if scenario.model().planar() { 2 } else { 3 };
    let ratio = (scenario.agents[i].sensing_range + r) / r;
    let packed = ratio.powi(dim).floor() - 1.0;
    let bound = scenario.neighbours[i].len() as f64 + packed.max(0.0);
    if bound.is_finite() && bound < others as f64 {
        bound as usize
    } else {
        others
    }
}

/// The measured state of another agent j ∈ R_i(t) ∪ N_i (Assumption 4, item 1).
#[derive(Clone, Debug, PartialEq)]
pub struct SensedAgent {
    /// Index of agent j in the scenario.
    pub index: usize,
    /// r_j [m].
    pub radius: f64,
    /// z_j(t) in the paper's coordinates.
    pub state: Vec<f64>,
    /// p_j(t).
    pub position: [f64; 3],
    /// True when j ∈ N_i (a neighbour whose connectivity must be kept).
    pub is_neighbour: bool,
    /// True when j ∈ R_i(t) (within d_i now).
    pub in_range: bool,
}

/// An obstacle as agent i reconstructed it from its sensed surface points
/// (least-squares sphere fit; circle fit in the plane for planar models).
#[derive(Clone, Debug, PartialEq)]
pub struct ReconstructedObstacle {
    /// Stable id of the obstacle (data association is ideal: the ray knows what it hit).
    pub id: usize,
    pub center: [f64; 3],
    pub radius: f64,
    /// Surface points used by the fit so far.
    pub n_points: usize,
    /// RMS distance of the points to the fitted surface [m].
    pub rms_residual: f64,
}

/// Everything agent i knows at a sampling time t_k.
#[derive(Clone, Debug, PartialEq)]
pub struct LocalView {
    pub agent: usize,
    pub time: f64,
    /// Own z_i(t_k) and z_i,des.
    pub state: Vec<f64>,
    pub goal: Vec<f64>,
    pub radius: f64,
    pub sensing_range: f64,
    pub detection_range: f64,
    pub input_bound: f64,
    /// ε of Z_i.
    pub epsilon: f64,
    /// N_i (fixed from t = 0), as agent indices.
    pub neighbours: Vec<usize>,
    /// Agents in R_i(t_k) ∪ N_i, sorted by index.
    pub sensed: Vec<SensedAgent>,
    /// Obstacles reconstructed so far (only those with enough points for a fit).
    pub obstacles: Vec<ReconstructedObstacle>,
    /// The workspace boundary B(p_W, r_W) (known a priori).
    pub workspace: Workspace,
}

/// The agents' states at one time, as [`LocalView::fill`] reads them: the world's plant,
/// or the nominal plant's true states.
pub trait AgentStates {
    fn time(&self) -> f64;
    fn n_state(&self) -> usize;
    /// p_j(t).
    fn position(&self, j: usize) -> [f64; 3];
    /// z_j(t) written into `z` (length n_state).
    fn state_into(&self, j: usize, z: &mut [f64]);
}

impl LocalView {
    /// A view with empty buffers, to be filled by [`LocalView::fill`].
    pub fn empty(agent: usize, workspace: Workspace) -> LocalView {
        LocalView {
            agent,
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
            workspace,
        }
    }

    /// Agent i's view at `agents.time()`, reusing this view's buffers: own data, N_i, and
    /// every agent in R_i(t) ∪ N_i among `candidates` (increasing indices, a superset of
    /// R_i(t) ∪ N_i: all agents, or a grid neighbourhood plus N_i). The obstacles are
    /// what the caller's sensing gives: sphere fits of ray hits (the world) or the true
    /// obstacles (ideal sensing); sensing is the one thing in which the two plants'
    /// views differ.
    pub fn fill(
        &mut self,
        scenario: &Scenario,
        i: usize,
        agents: &impl AgentStates,
        candidates: impl Iterator<Item = usize>,
        obstacles: impl Iterator<Item = ReconstructedObstacle>,
    ) {
        let a = &scenario.agents[i];
        let ns = agents.n_state();
        let neighbours = &scenario.neighbours[i];
        self.agent = i;
        self.time = agents.time();
        self.state.clear();
        self.state.resize(ns, 0.0);
        agents.state_into(i, &mut self.state);
        self.goal.clear();
        self.goal.extend_from_slice(&a.goal);
        self.radius = a.radius;
        self.sensing_range = a.sensing_range;
        self.detection_range = a.detection_range;
        self.input_bound = a.input_bound;
        self.epsilon = scenario.epsilon;
        self.neighbours.clear();
        self.neighbours.extend_from_slice(neighbours);
        let mut k = 0;
        let p_i = agents.position(i);
        for j in candidates {
            let b = &scenario.agents[j];
            if j == i {
                continue;
            }
            let p_j = agents.position(j);
            let in_range = dist(p_i, p_j) < a.sensing_range;
            let is_neighbour = neighbours.contains(&j);
            if in_range || is_neighbour {
                if k == self.sensed.len() {
                    self.sensed.push(SensedAgent {
                        index: j,
                        radius: 0.0,
                        state: Vec::with_capacity(ns),
                        position: [0.0; 3],
                        is_neighbour: false,
                        in_range: false,
                    });
                }
                let s = &mut self.sensed[k];
                s.index = j;
                s.radius = b.radius;
                s.state.clear();
                s.state.resize(ns, 0.0);
                agents.state_into(j, &mut s.state);
                s.position = p_j;
                s.is_neighbour = is_neighbour;
                s.in_range = in_range;
                k += 1;
            }
        }
        self.sensed.truncate(k);
        self.obstacles.clear();
        self.obstacles.extend(obstacles);
        self.workspace.clone_from(&scenario.workspace);
    }
}

impl AgentStates for World {
    fn time(&self) -> f64 {
        self.time
    }
    fn n_state(&self) -> usize {
        World::n_state(self)
    }
    fn position(&self, j: usize) -> [f64; 3] {
        self.positions[j]
    }
    fn state_into(&self, j: usize, z: &mut [f64]) {
        World::state_into(self, j, z);
    }
}

impl World {
    /// The local view of agent i: all a decentralised controller may read.
    pub fn local_view(&self, i: usize) -> LocalView {
        let mut view = LocalView::empty(i, self.scenario.workspace.clone());
        self.local_view_into(i, &mut view);
        view
    }

    /// [`World::local_view`] written into `view`, reusing its buffers.
    pub fn local_view_into(&self, i: usize, view: &mut LocalView) {
        self.view_into(i, view, &mut Vec::new());
    }

    /// The candidates for agent i's sensed agents, in index order: every agent (true
    /// returned, `near` left empty) or, in large worlds, those in the 27 cells around i
    /// and N_i (false returned, the candidates in `near`).
    fn view_candidates(&self, i: usize, near: &mut Vec<usize>) -> bool {
        let key = if self.grid.usable() { self.grid.key(self.positions[i]) } else { None };
        near.clear();
        if let Some(key) = key {
            self.grid.for_each_adjacent(key, |items| near.extend(items.iter().map(|&j| j as usize)));
            near.extend_from_slice(&self.scenario.neighbours[i]);
            near.sort_unstable();
            near.dedup();
        }
        key.is_none()
    }

    /// `f(j)` for each candidate j of agent i's local view, in index order (the view keeps
    /// those in R_i(t) ∪ N_i), with `near` as scratch.
    pub(crate) fn for_each_view_candidate(&self, i: usize, near: &mut Vec<usize>, mut f: impl FnMut(usize)) {
        if self.view_candidates(i, near) {
            (0..self.n_agents()).for_each(&mut f);
        } else {
            near.iter().for_each(|&j| f(j));
        }
    }

    /// Centre and radius of each obstacle agent i has a fit of, in the order of its
    /// view's `obstacles`.
    pub(crate) fn fits(&self, i: usize) -> impl Iterator<Item = ([f64; 3], f64)> + '_ {
        self.known[i].iter().filter_map(|k| k.solved)
    }

    fn view_into(&self, i: usize, view: &mut LocalView, near: &mut Vec<usize>) {
        let all = self.view_candidates(i, near);
        let candidates = (0..if all { self.n_agents() } else { near.len() }).map(|k| if all { k } else { near[k] });
        view.fill(&self.scenario, i, self, candidates, self.known[i].iter().filter_map(|k| k.reconstruction()));
    }

    /// Rebuild the agent grid (large worlds only) after the positions changed.
    pub(super) fn update_grid(&mut self) {
        let n = self.n_agents();
        if n <= GRID_MIN_AGENTS {
            if self.grid.usable() {
                self.grid = Default::default();
            }
            return;
        }
        let d = self.scenario.agents.iter().map(|a| a.sensing_range).fold(0.0, f64::max);
        // agents within d of each other are in adjacent cells (see `safety::grid`)
        self.grid.build(self.positions.iter().copied(), cell_for_reach(d));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Scenario;
    use crate::rng::Rng;
    use crate::safety::grid::Grid;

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
        assert!(world.grid.usable());
        let mut rng = Rng::new(1);
        for _ in 0..30 {
            let u: Vec<f64> = (0..2 * cols * cols).map(|_| rng.range(-4.0, 4.0)).collect();
            world.step(&u).unwrap();
            let mut brute = Grid::default();
            std::mem::swap(&mut world.grid, &mut brute);
            let all: Vec<_> = (0..world.n_agents()).map(|i| world.local_view(i)).collect();
            std::mem::swap(&mut world.grid, &mut brute);
            for (i, view) in all.iter().enumerate() {
                assert_eq!(&world.local_view(i), view, "agent {i}");
            }
        }
    }
}
