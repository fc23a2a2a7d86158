//! Exact safety margins of the paper's Problem 1, evaluated in f64 from exact geometry at
//! every physics substep, and their aggregation per control step and per episode.
//!
//! A margin is positive when the specification holds. Each kind is judged against two
//! limits: the hard limit of Problem 1 (violation: margin ≤ 0, since Problem 1's
//! inequalities are strict) and the ε-tightened set Z_i (violation: margin < ε).
//!
//! Every agent's margin of each kind is its exact minimum over all its partners, at every
//! substep. The per-pair statistics are kept for every pair in worlds of up to
//! [`ALL_PAIRS_MAX_AGENTS`] agents ([`PairTable::All`], an all-pairs loop, O(N²) per
//! substep) and for the pairs that come within reach in larger ones ([`PairTable::Near`],
//! spatial grids, O(N); `near.rs`).

pub mod grid;
mod near;
mod rows;
mod stats;

use std::collections::BTreeMap;
use std::f64::consts::FRAC_PI_2;

use serde::Serialize;

pub use rows::KindRows;
pub use stats::{AgentPair, KindTotal, MarginStats, ObstaclePair, PairMetrics, PairReach, ViolationStats};

use crate::config::Scenario;
use crate::geometry::dist;
pub(crate) use stats::finite_or_null;

/// The specifications of Problem 1 that have a geometric margin.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kind {
    /// Spec. 2: ‖p_i − p_j‖ − (r_i + r_j), all j ≠ i.
    Collision = 0,
    /// Spec. 3: d_i − ‖p_i − p_j‖, j ∈ N_i.
    Connectivity = 1,
    /// Spec. 4: ‖p_i − p_O‖ − (r_i + r_O).
    Obstacle = 2,
    /// Spec. 5: r_W − r_i − ‖p_i − p_W‖.
    Boundary = 3,
    /// Spec. 6: π/2 − |θ_i| (rigid bodies; absent for the unicycle).
    Singularity = 4,
}

pub const KINDS: [Kind; 5] = [Kind::Collision, Kind::Connectivity, Kind::Obstacle, Kind::Boundary, Kind::Singularity];

impl Kind {
    pub fn name(self) -> &'static str {
        match self {
            Kind::Collision => "collision",
            Kind::Connectivity => "connectivity",
            Kind::Obstacle => "obstacle",
            Kind::Boundary => "boundary",
            Kind::Singularity => "singularity",
        }
    }
}

/// The kinds' names in the order of [`KINDS`] (the order of the RL task's `costs` and
/// `margins` rows).
pub fn kind_names() -> [&'static str; 5] {
    KINDS.map(Kind::name)
}

/// One value per kind, as named fields (serialised as an object keyed by [`Kind::name`]).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PerKind<T> {
    pub collision: T,
    pub connectivity: T,
    pub obstacle: T,
    pub boundary: T,
    pub singularity: T,
}

impl<T> PerKind<T> {
    /// `f(kind)` for each kind, in the order of [`KINDS`].
    pub fn from_fn(mut f: impl FnMut(Kind) -> T) -> PerKind<T> {
        PerKind {
            collision: f(Kind::Collision),
            connectivity: f(Kind::Connectivity),
            obstacle: f(Kind::Obstacle),
            boundary: f(Kind::Boundary),
            singularity: f(Kind::Singularity),
        }
    }

    pub fn get(&self, kind: Kind) -> &T {
        match kind {
            Kind::Collision => &self.collision,
            Kind::Connectivity => &self.connectivity,
            Kind::Obstacle => &self.obstacle,
            Kind::Boundary => &self.boundary,
            Kind::Singularity => &self.singularity,
        }
    }
}

/// Margins of one substep, per agent and kind (min over the agent's partners), with
/// +∞ where a kind has no partner (no neighbours, no obstacles, no pitch).
#[derive(Clone, Debug, PartialEq)]
pub struct Margins {
    /// `per_agent[kind][i]`.
    pub per_agent: KindRows<f64>,
}

impl Margins {
    pub fn new(n: usize) -> Self {
        Margins { per_agent: KindRows::new(n, f64::INFINITY) }
    }
    pub fn fill(&mut self, v: f64) {
        self.per_agent.fill(v);
    }
    pub fn get(&self, kind: Kind, i: usize) -> f64 {
        self.per_agent[kind as usize][i]
    }
}

pub use crate::config::limits::ALL_PAIRS_MAX_AGENTS;

/// Room above 2 r_max + ε in the reach of [`PairTable::Near`] for the close-pair lists of
/// [`SafetyMonitor::record_with_close_pairs`] [m]: a larger threshold is answered by the
/// (exact, O(N²)) all-pairs search.
pub const CLOSE_REACH: f64 = 0.01;

/// Which pairs a monitor keeps statistics for (the agents' minima are exact either way).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PairTable {
    /// Every agent pair and agent–obstacle pair: an all-pairs loop per substep.
    All,
    /// The pairs that come within reach (`PairMetrics::reach`): spatial grids, O(N).
    Near,
}

impl PairTable {
    /// The table a world of `n_agents` uses.
    pub fn for_agents(n_agents: usize) -> PairTable {
        if n_agents <= ALL_PAIRS_MAX_AGENTS {
            PairTable::All
        } else {
            PairTable::Near
        }
    }
}

/// Static geometry the margins need, extracted once from the scenario.
#[derive(Clone, Debug)]
pub struct SafetySpec {
    pub radii: Vec<f64>,
    pub sensing_ranges: Vec<f64>,
    /// b_i (the reach of [`PairTable::Near`]'s agent–obstacle pairs).
    pub detection_ranges: Vec<f64>,
    pub neighbours: Vec<Vec<usize>>,
    pub obstacles: Vec<([f64; 3], f64)>,
    pub workspace_center: [f64; 3],
    pub workspace_radius: f64,
    pub epsilon: f64,
}

impl SafetySpec {
    pub fn from_scenario(s: &Scenario) -> Self {
        SafetySpec {
            radii: s.agents.iter().map(|a| a.radius).collect(),
            sensing_ranges: s.agents.iter().map(|a| a.sensing_range).collect(),
            detection_ranges: s.agents.iter().map(|a| a.detection_range).collect(),
            neighbours: s.neighbours.clone(),
            obstacles: s.obstacles.iter().map(|o| (o.center, o.radius)).collect(),
            workspace_center: s.workspace.center,
            workspace_radius: s.workspace.radius,
            epsilon: s.epsilon,
        }
    }
}

/// Per-pair index of the upper triangle (i < j) of an n × n matrix.
#[inline]
pub fn pair_index(n: usize, i: usize, j: usize) -> usize {
    debug_assert!(i < j && j < n);
    i * n - i * (i + 1) / 2 + (j - i - 1)
}

/// Episode accumulator: the metrics of `World::episode_metrics`.
#[derive(Clone, Debug)]
pub struct SafetyMonitor {
    spec: SafetySpec,
    n: usize,
    /// `agent_min[kind][i]`: agent i's minimum margin of the kind so far (+∞: never
    /// evaluated). Dense f64 rows, apart from the violation counts, so that a substep
    /// streams 8 bytes per agent and kind (the counts are written on a violation only).
    agent_min: KindRows<f64>,
    /// `agent_violations[kind][i]`: (hard, tight) violation counts.
    agent_violations: KindRows<(ViolationStats, ViolationStats)>,
    /// Minimum collision margin of each agent pair (i < j), indexed by [`pair_index`]:
    /// a dense f64 per pair, so that the all-pairs loop streams 8 bytes per pair.
    pair_min: Vec<f64>,
    /// (hard, tight) violation counts of the pairs that ever violated, by pair index.
    pair_violations: BTreeMap<usize, (ViolationStats, ViolationStats)>,
    /// (i, j) for j ∈ N_i, in the order of i and N_i.
    connectivity_pairs: Vec<(u32, u32)>,
    /// Each connectivity pair's minimum margin (dense, as `agent_min`).
    connectivity_min: Vec<f64>,
    /// (hard, tight) violation counts of each connectivity pair (dense, as
    /// `agent_violations`: a broken range is common under exploration, and a lookup per
    /// violating pair and substep in a sparse map cost more than the memory).
    connectivity_violations: Vec<(ViolationStats, ViolationStats)>,
    /// `obstacle_pairs[i * L + l]`.
    pub obstacle_pairs: Vec<MarginStats>,
    pub substeps: u64,
    /// Scratch for the current substep.
    current: Margins,
    /// The grids and sparse pair statistics of [`PairTable::Near`].
    near: Option<Box<near::Near>>,
}

impl SafetyMonitor {
    /// Hint the blocks a substep's record reads into cache (see [`crate::prefetch`]).
    pub fn prefetch(&self) {
        use crate::prefetch::slice;
        slice(&self.spec.radii);
        slice(&self.spec.sensing_ranges);
        slice(&self.spec.detection_ranges);
        slice(&self.spec.obstacles);
        slice(self.agent_min.as_slice());
        slice(self.agent_violations.as_slice());
        slice(self.current.per_agent.as_slice());
        slice(&self.pair_min);
        slice(&self.connectivity_pairs);
        slice(&self.connectivity_min);
        slice(&self.connectivity_violations);
        slice(&self.obstacle_pairs);
    }

    /// A monitor with the pair table of its size ([`PairTable::for_agents`]).
    pub fn new(spec: SafetySpec) -> Self {
        let table = PairTable::for_agents(spec.radii.len());
        SafetyMonitor::with_pair_table(spec, table)
    }

    pub fn with_pair_table(spec: SafetySpec, table: PairTable) -> Self {
        let n = spec.radii.len();
        let all = table == PairTable::All;
        let connectivity_pairs: Vec<(u32, u32)> = spec
            .neighbours
            .iter()
            .enumerate()
            .flat_map(|(i, set)| set.iter().map(move |&j| (i as u32, j as u32)))
            .collect();
        let l = spec.obstacles.len();
        SafetyMonitor {
            n,
            agent_min: KindRows::new(n, f64::INFINITY),
            agent_violations: KindRows::new(n, Default::default()),
            pair_min: if all { vec![f64::INFINITY; n * n.saturating_sub(1) / 2] } else { Vec::new() },
            pair_violations: BTreeMap::new(),
            connectivity_min: vec![f64::INFINITY; connectivity_pairs.len()],
            connectivity_violations: vec![Default::default(); connectivity_pairs.len()],
            connectivity_pairs,
            obstacle_pairs: if all { vec![MarginStats::default(); n * l] } else { Vec::new() },
            substeps: 0,
            current: Margins::new(n),
            near: (!all).then(|| Box::new(near::Near::new(&spec))),
            spec,
        }
    }

    pub fn pair_table(&self) -> PairTable {
        if self.near.is_some() {
            PairTable::Near
        } else {
            PairTable::All
        }
    }

    /// The reach within which [`PairTable::Near`] lists pairs; `None` for
    /// [`PairTable::All`].
    pub fn pair_reach(&self) -> Option<PairReach> {
        self.near.as_ref().map(|n| PairReach { collision: n.reach, obstacle: n.obstacle_reach })
    }

    pub fn spec(&self) -> &SafetySpec {
        &self.spec
    }

    /// Episode statistics of the agent pair (i, j), i < j; `None` for a pair that
    /// [`PairTable::Near`] does not list (it never came within reach).
    pub fn collision_pair(&self, i: usize, j: usize) -> Option<MarginStats> {
        let k = pair_index(self.n, i, j);
        let min = match &self.near {
            None => self.pair_min[k],
            Some(near) => {
                let list = &near.pair_mins[i];
                list[list.binary_search_by_key(&(j as u32), |e| e.0).ok()?].1
            }
        };
        let (hard, tight) = self.pair_violations.get(&k).cloned().unwrap_or_default();
        Some(MarginStats { min, hard, tight })
    }

    /// Evaluate all margins at one substep ending at time `t` (duration `dt`) and fold
    /// them into the episode statistics. Returns the substep's per-agent margins.
    pub fn record(&mut self, positions: &[[f64; 3]], pitches: Option<&[f64]>, t: f64, dt: f64) -> &Margins {
        self.record_inner(positions, pitches, t, dt, None);
        &self.current
    }

    /// [`SafetyMonitor::record`] that also lists the agent pairs (i < j) whose collision
    /// margin is at most `threshold`, in (i, j) order.
    pub fn record_with_close_pairs(
        &mut self,
        positions: &[[f64; 3]],
        pitches: Option<&[f64]>,
        t: f64,
        dt: f64,
        threshold: f64,
        close: &mut Vec<(usize, usize)>,
    ) -> &Margins {
        close.clear();
        self.record_inner(positions, pitches, t, dt, Some((threshold, close)));
        &self.current
    }

    /// The per-agent margins of the last recorded substep.
    pub fn current(&self) -> &Margins {
        &self.current
    }

    fn record_inner(
        &mut self,
        positions: &[[f64; 3]],
        pitches: Option<&[f64]>,
        t: f64,
        dt: f64,
        close: Option<(f64, &mut Vec<(usize, usize)>)>,
    ) {
        let n = self.n;
        let eps = self.spec.epsilon;
        self.current.fill(f64::INFINITY);
        if let Some(near) = self.near.as_mut() {
            let [c, _, o, ..] = self.current.per_agent.rows_mut();
            let radii = &self.spec.radii;
            near.collisions(positions, radii, eps, t, dt, c, &mut self.pair_violations, close);
            near.obstacles(positions, radii, &self.spec.obstacles, eps, t, dt, o);
        } else {
            self.collisions_all(positions, t, dt, close);
        }
        let cur = &mut self.current.per_agent;
        // Spec. 3: connectivity with N_i (judged against agent i's own d_i).
        let c = &mut cur[Kind::Connectivity as usize];
        for (k, (&(i, j), min)) in self.connectivity_pairs.iter().zip(self.connectivity_min.iter_mut()).enumerate() {
            let (i, j) = (i as usize, j as usize);
            let m = self.spec.sensing_ranges[i] - dist(positions[i], positions[j]);
            // MarginStats::record, split as for the agents
            if m < *min {
                *min = m;
            }
            if m <= 0.0 || m < eps {
                let v = &mut self.connectivity_violations[k];
                v.0.record(m <= 0.0, t, dt);
                v.1.record(m < eps, t, dt);
            }
            c[i] = lower(c[i], m);
        }
        // Spec. 4: obstacles (all pairs; `Near` has evaluated them above).
        let l = if self.near.is_some() { 0 } else { self.spec.obstacles.len() };
        for i in 0..n {
            for (k, (c, r)) in self.spec.obstacles[..l].iter().enumerate() {
                let m = dist(positions[i], *c) - (self.spec.radii[i] + r);
                self.obstacle_pairs[i * l + k].record(m, eps, t, dt);
                let o = &mut cur[Kind::Obstacle as usize];
                o[i] = lower(o[i], m);
            }
            // Spec. 5: workspace boundary.
            cur[Kind::Boundary as usize][i] =
                self.spec.workspace_radius - self.spec.radii[i] - dist(positions[i], self.spec.workspace_center);
            // Spec. 6: singularity.
            if let Some(th) = pitches {
                cur[Kind::Singularity as usize][i] = FRAC_PI_2 - th[i].abs();
            }
        }
        for kind in KINDS {
            let k = kind as usize;
            let row = &cur[k][..n];
            for (i, (min, &m)) in self.agent_min[k].iter_mut().zip(row).enumerate() {
                // MarginStats::record, split (a margin that is not finite is not recorded)
                if !m.is_finite() {
                    continue;
                }
                if m < *min {
                    *min = m;
                }
                if m <= 0.0 || m < eps {
                    let v = &mut self.agent_violations[k][i];
                    v.0.record(m <= 0.0, t, dt);
                    v.1.record(m < eps, t, dt);
                }
            }
        }
        self.substeps += 1;
    }

    /// Spec. 2 for every pair ([`PairTable::All`]).
    fn collisions_all(
        &mut self,
        positions: &[[f64; 3]],
        t: f64,
        dt: f64,
        mut close: Option<(f64, &mut Vec<(usize, usize)>)>,
    ) {
        let n = self.n;
        let eps = self.spec.epsilon;
        let cur = &mut self.current.per_agent;
        // Spec. 2: inter-agent clearance, all pairs.
        let radii = &self.spec.radii;
        let floor = close.as_ref().map_or(eps, |(th, _)| th.max(eps)).max(0.0);
        let c = &mut cur[Kind::Collision as usize];
        // Seed each agent's minimum with its index neighbours' margins (the same values
        // the loop computes for those pairs, so the minima are unchanged): finite bounds
        // from the start let the loop skip the far pairs.
        for i in 1..n {
            let m = dist(positions[i - 1], positions[i]) - (radii[i - 1] + radii[i]);
            c[i - 1] = lower(c[i - 1], m);
            c[i] = lower(c[i], m);
        }
        for i in 0..n {
            let (p_i, r_i) = (positions[i], radii[i]);
            let mut c_i = c[i];
            let first = if i + 1 < n { pair_index(n, i, i + 1) } else { 0 };
            for j in (i + 1)..n {
                let k = first + (j - i - 1);
                // Skip the square root when the pair cannot matter: its margin is then
                // above every threshold it is compared with (this pair's minimum, both
                // agents' minima of this substep, 0, ε and the close-pair threshold),
                // by a slack far above rounding, so no result depends on the skip.
                let r = r_i + radii[j];
                let p_j = positions[j];
                let (dx, dy, dz) = (p_i[0] - p_j[0], p_i[1] - p_j[1], p_i[2] - p_j[2]);
                let d2 = dx * dx + dy * dy + dz * dz;
                let top = upper(upper(upper(self.pair_min[k], c_i), c[j]), floor);
                if top.is_finite() {
                    let bound = top + r + 1e-9 * (1.0 + r.abs() + top.abs());
                    if bound > 0.0 && d2 > bound * bound {
                        continue;
                    }
                }
                let m = dist(p_i, p_j) - r;
                if m < self.pair_min[k] {
                    self.pair_min[k] = m;
                }
                if m <= 0.0 || m < eps {
                    let v = self.pair_violations.entry(k).or_default();
                    v.0.record(m <= 0.0, t, dt);
                    v.1.record(m < eps, t, dt);
                }
                if let Some((th, list)) = close.as_mut() {
                    if m <= *th {
                        list.push((i, j));
                    }
                }
                c_i = lower(c_i, m);
                c[j] = lower(c[j], m);
            }
            c[i] = c_i;
        }
    }

    /// Agent i's episode statistics of one kind.
    pub fn agent(&self, kind: Kind, i: usize) -> MarginStats {
        let k = kind as usize;
        let (hard, tight) = self.agent_violations[k][i].clone();
        MarginStats { min: self.agent_min[k][i], hard, tight }
    }

    /// One kind's totals over all agents (`contact_substeps` is the world's to fill).
    pub fn total(&self, kind: Kind) -> KindTotal {
        let k = kind as usize;
        let v = &self.agent_violations[k];
        KindTotal {
            min: self.agent_min[k].iter().copied().fold(f64::INFINITY, f64::min),
            hard_violating_substeps: v.iter().map(|s| s.0.violating_substeps).sum::<u64>(),
            tight_violating_substeps: v.iter().map(|s| s.1.violating_substeps).sum::<u64>(),
            hard_violation_time: v.iter().map(|s| s.0.violation_time).sum::<f64>(),
            first_violation_time: v
                .iter()
                .filter_map(|s| s.0.first_violation_time)
                .fold(None, |a: Option<f64>, t| Some(a.map_or(t, |a| a.min(t)))),
            contact_substeps: None,
        }
    }

    /// The statistics of every pair: agent pairs, N_i and agent–obstacle (with
    /// [`PairTable::Near`], the agent and obstacle pairs that came within reach).
    pub fn pairs(&self) -> PairMetrics {
        let n = self.n;
        let mut collision = Vec::new();
        let connectivity = self
            .connectivity_pairs
            .iter()
            .enumerate()
            .map(|(k, &(i, j))| {
                let (hard, tight) = self.connectivity_violations[k].clone();
                AgentPair::new(i as usize, j as usize, MarginStats { min: self.connectivity_min[k], hard, tight })
            })
            .collect();
        let mut obstacle = Vec::new();
        let pair = |i: usize, j: usize, min: f64| {
            let (hard, tight) = self.pair_violations.get(&pair_index(n, i, j)).cloned().unwrap_or_default();
            AgentPair::new(i, j, MarginStats { min, hard, tight })
        };
        match &self.near {
            None => {
                for i in 0..n {
                    for j in (i + 1)..n {
                        collision.push(pair(i, j, self.pair_min[pair_index(n, i, j)]));
                    }
                }
                let l = self.spec.obstacles.len();
                obstacle.extend((0..n * l).map(|k| {
                    let s = &self.obstacle_pairs[k];
                    ObstaclePair {
                        agent: k / l.max(1),
                        obstacle: k % l.max(1),
                        min: s.min,
                        hard: s.hard.clone(),
                        tight: s.tight.clone(),
                    }
                }));
            }
            Some(near) => {
                for (i, list) in near.pair_mins.iter().enumerate() {
                    collision.extend(list.iter().map(|&(j, min)| pair(i, j as usize, min)));
                }
                for (i, list) in near.obstacle_stats.iter().enumerate() {
                    obstacle.extend(list.iter().map(|(l, s)| ObstaclePair {
                        agent: i,
                        obstacle: *l as usize,
                        min: s.min,
                        hard: s.hard.clone(),
                        tight: s.tight.clone(),
                    }));
                }
            }
        }
        PairMetrics { collision, connectivity, obstacle, reach: self.pair_reach() }
    }
}

/// The smaller of two margins, where the running minimum `a` is never NaN (it starts at
/// +∞ and only ever takes a smaller `b`): a compare and a select, the same value as
/// `f64::min` (which also handles a NaN `a`) in the monitor's loops.
#[inline(always)]
fn lower(a: f64, b: f64) -> f64 {
    if b < a {
        b
    } else {
        a
    }
}

/// The larger of two margins that are never NaN ([`lower`]'s counterpart).
#[inline(always)]
fn upper(a: f64, b: f64) -> f64 {
    if b > a {
        b
    } else {
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> SafetySpec {
        SafetySpec {
            radii: vec![0.5, 0.5, 0.25],
            sensing_ranges: vec![2.0, 2.0, 2.0],
            detection_ranges: vec![3.0; 3],
            neighbours: vec![vec![1], vec![0], vec![0]],
            obstacles: vec![([5.0, 0.0, 0.0], 1.0)],
            workspace_center: [0.0; 3],
            workspace_radius: 10.0,
            epsilon: 0.01,
        }
    }

    /// The all-pairs loop skips far pairs: results must equal a plain evaluation.
    #[test]
    fn collision_margins_equal_the_plain_all_pairs_evaluation() {
        let n = 60;
        let mut rng = crate::rng::Rng::new(9);
        let radii: Vec<f64> = (0..n).map(|_| rng.range(0.1, 0.6)).collect();
        let s = SafetySpec {
            radii: radii.clone(),
            sensing_ranges: vec![2.0; n],
            detection_ranges: vec![3.0; n],
            neighbours: vec![vec![]; n],
            obstacles: vec![],
            workspace_center: [0.0; 3],
            workspace_radius: 100.0,
            epsilon: 0.05,
        };
        let mut m = SafetyMonitor::new(s);
        let mut pos: Vec<[f64; 3]> = (0..n).map(|_| [rng.range(-6.0, 6.0), rng.range(-6.0, 6.0), 0.0]).collect();
        let mut mins = vec![f64::INFINITY; n * (n - 1) / 2];
        let mut first_tight = vec![None; n * (n - 1) / 2];
        let mut hard_count = vec![0u64; n * (n - 1) / 2];
        let mut close = Vec::new();
        for step in 0..200 {
            for p in pos.iter_mut() {
                p[0] += rng.range(-0.3, 0.3);
                p[1] += rng.range(-0.3, 0.3);
            }
            let cur = m.record_with_close_pairs(&pos, None, step as f64, 0.01, 0.2, &mut close).clone();
            let mut want_close = Vec::new();
            for i in 0..n {
                let mut c_i = f64::INFINITY;
                for j in 0..n {
                    if j != i {
                        let g = dist(pos[i], pos[j]) - (radii[i.min(j)] + radii[i.max(j)]);
                        c_i = c_i.min(g);
                        if j > i {
                            let k = pair_index(n, i, j);
                            mins[k] = mins[k].min(g);
                            if g < 0.05 && first_tight[k].is_none() {
                                first_tight[k] = Some(step as f64);
                            }
                            hard_count[k] += (g <= 0.0) as u64;
                            if g <= 0.2 {
                                want_close.push((i, j));
                            }
                        }
                    }
                }
                assert_eq!(cur.get(Kind::Collision, i), c_i, "step {step} agent {i}");
            }
            assert_eq!(close, want_close);
        }
        for i in 0..n {
            for j in (i + 1)..n {
                let (got, k) = (m.collision_pair(i, j).unwrap(), pair_index(n, i, j));
                assert_eq!(got.min, mins[k]);
                assert_eq!(got.tight.first_violation_time, first_tight[k]);
                assert_eq!(got.hard.violating_substeps, hard_count[k]);
            }
        }
    }

    #[test]
    fn pair_index_is_dense_upper_triangle() {
        let n = 5;
        let mut seen = vec![false; n * (n - 1) / 2];
        for i in 0..n {
            for j in (i + 1)..n {
                let k = pair_index(n, i, j);
                assert!(!seen[k]);
                seen[k] = true;
            }
        }
        assert!(seen.iter().all(|&s| s));
    }

    #[test]
    fn margins_match_hand_computation() {
        let mut m = SafetyMonitor::new(spec());
        // agent 0 at origin, agent 1 at (1.005, 0, 0): clearance 0.005 (< ε, > 0);
        // agent 2 at (3.6, 0, 0): obstacle clearance 3.6→5 is 1.4 − 1.25 = 0.15;
        // connectivity 2 → 0: d − 3.6 = −1.6 (hard violation).
        let p = [[0.0, 0.0, 0.0], [1.005, 0.0, 0.0], [3.6, 0.0, 0.0]];
        let cur = m.record(&p, Some(&[0.0, 1.0, -1.6]), 0.01, 0.01).clone();
        assert!((cur.get(Kind::Collision, 0) - 0.005).abs() < 1e-12);
        assert!((cur.get(Kind::Collision, 2) - (2.595 - 0.75)).abs() < 1e-12);
        assert!((cur.get(Kind::Obstacle, 2) - 0.15).abs() < 1e-12);
        assert!((cur.get(Kind::Connectivity, 2) + 1.6).abs() < 1e-12);
        assert!((cur.get(Kind::Connectivity, 0) - (2.0 - 1.005)).abs() < 1e-12);
        assert!((cur.get(Kind::Boundary, 2) - (10.0 - 0.25 - 3.6)).abs() < 1e-12);
        assert!((cur.get(Kind::Singularity, 2) - (FRAC_PI_2 - 1.6)).abs() < 1e-12);
        let a0 = m.agent(Kind::Collision, 0);
        assert_eq!(a0.hard.violating_substeps, 0);
        assert_eq!(a0.tight.violating_substeps, 1);
        let a2 = m.agent(Kind::Connectivity, 2);
        assert_eq!(a2.hard.violating_substeps, 1);
        assert_eq!(a2.hard.first_violation_time, Some(0.01));
        assert_eq!(m.agent(Kind::Singularity, 2).hard.violating_substeps, 1);
        // exactly touching is a hard violation (Problem 1's inequalities are strict)
        let p2 = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [3.6, 0.0, 0.0]];
        m.record(&p2, None, 0.02, 0.01);
        assert_eq!(m.agent(Kind::Collision, 1).hard.violating_substeps, 1);
        assert!((m.agent(Kind::Collision, 1).hard.violation_time - 0.01).abs() < 1e-15);
        assert_eq!(m.substeps, 2);
    }
}
