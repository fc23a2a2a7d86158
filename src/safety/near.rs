//! The margins of large worlds in O(N) per substep ([`PairTable::Near`]): a uniform grid
//! of the agents (rebuilt each substep) and one of the obstacles (built once) find the
//! pairs within reach; each agent's minimum over *all* its partners stays exact through
//! a shell search for the agents that have no partner within reach.
//!
//! What is kept per pair: the agent pairs whose centres came within `reach` (the largest
//! sensing range, at least 2 r_max + ε) and the agent–obstacle pairs whose margin came
//! within `obstacle_reach` (the largest detection range, at least ε) at some substep, with
//! their exact statistics: a pair's margin at a substep when it is beyond reach exceeds
//! its margin at any substep within reach, and ε is within reach, so the minimum and the
//! violation counts of a listed pair are those of the all-pairs evaluation. A pair that
//! is not listed never came within reach. Every margin is computed with the arithmetic of
//! the all-pairs loop (`dist(p_a, p_b) − (r_a + r_b)`, a < b), so the per-agent minima are
//! the same numbers bit for bit.
//!
//! [`PairTable::Near`]: super::PairTable::Near

use super::grid::{cell_for_reach, Grid, Key};
use super::{pair_index, MarginStats, SafetySpec, ViolationStats};
use crate::geometry::dist;
use std::collections::BTreeMap;

/// The grids and the sparse pair statistics of a [`PairTable::Near`](super::PairTable) monitor.
#[derive(Clone, Debug)]
pub(super) struct Near {
    /// Agent pairs are listed when their centres come within this distance [m].
    pub reach: f64,
    /// Agent–obstacle pairs are listed when their margin comes within this [m].
    pub obstacle_reach: f64,
    r_max: f64,
    cell: f64,
    agents: Grid,
    keys: Vec<Option<Key>>,
    /// Per agent a: (b, minimum) of its listed pairs with b > a, sorted by b.
    pub pair_mins: Vec<Vec<(u32, f64)>>,
    /// Obstacles of radius at most `obstacle_reach`, gridded by centre; `big` lists the
    /// others.
    obstacles: Grid,
    small: Vec<u32>,
    big: Vec<u32>,
    /// The largest radius of the gridded obstacles: a gridded obstacle within reach of an
    /// agent has its centre within `obstacle_reach + r_max + r_cut` of it (the cell width),
    /// so the cells are as small as the obstacles allow.
    r_cut: f64,
    /// Per agent: (obstacle, statistics) of its listed obstacle pairs, sorted by obstacle.
    pub obstacle_stats: Vec<Vec<(u32, MarginStats)>>,
}

/// How many agents ahead the per-agent pair lists are prefetched.
const PREFETCH_AHEAD: usize = 4;

/// Insert-or-get in a list sorted by its first member.
#[inline]
fn entry<T>(list: &mut Vec<(u32, T)>, key: u32, fresh: impl FnOnce() -> T) -> &mut T {
    let at = match list.binary_search_by_key(&key, |e| e.0) {
        Ok(k) => k,
        Err(k) => {
            list.insert(k, (key, fresh()));
            k
        }
    };
    &mut list[at].1
}

/// The collision margin of agents a and b exactly as the all-pairs loop computes it.
#[inline]
fn pair_margin(positions: &[[f64; 3]], radii: &[f64], i: usize, j: usize) -> f64 {
    let (a, b) = if i < j { (i, j) } else { (j, i) };
    dist(positions[a], positions[b]) - (radii[a] + radii[b])
}

impl Near {
    pub fn new(spec: &SafetySpec) -> Near {
        let n = spec.radii.len();
        let eps = spec.epsilon.max(0.0);
        let r_max = spec.radii.iter().cloned().fold(0.0, f64::max);
        let d_max = spec.sensing_ranges.iter().cloned().fold(0.0, f64::max);
        let b_max = spec.detection_ranges.iter().cloned().fold(0.0, f64::max);
        let reach = d_max.max(2.0 * r_max + eps + super::CLOSE_REACH);
        let obstacle_reach = b_max.max(eps);
        let (mut small, mut big) = (Vec::new(), Vec::new());
        let mut r_cut: f64 = 0.0;
        for (l, (_, r)) in spec.obstacles.iter().enumerate() {
            if *r <= obstacle_reach {
                small.push(l as u32);
                r_cut = r_cut.max(*r);
            } else {
                big.push(l as u32)
            }
        }
        let mut obstacles = Grid::default();
        obstacles
            .build(small.iter().map(|&l| spec.obstacles[l as usize].0), cell_for_reach(obstacle_reach + r_max + r_cut));
        if !obstacles.usable() {
            // cannot happen for validated scenarios; every obstacle is then checked directly
            big = (0..spec.obstacles.len() as u32).collect();
            small.clear();
        }
        Near {
            reach,
            obstacle_reach,
            r_max,
            cell: cell_for_reach(reach),
            agents: Grid::default(),
            keys: Vec::with_capacity(n),
            pair_mins: vec![Vec::new(); n],
            obstacles,
            small,
            big,
            r_cut,
            obstacle_stats: vec![Vec::new(); n],
        }
    }

    /// Spec. 2 for every agent (`c[i]`, min over all j ≠ i) and the listed pairs'
    /// statistics; with `close`, the pairs with margin ≤ its threshold, in (i, j) order.
    #[allow(clippy::too_many_arguments, reason = "the monitor's state, split for the borrow checker")]
    pub fn collisions(
        &mut self,
        positions: &[[f64; 3]],
        radii: &[f64],
        eps: f64,
        t: f64,
        dt: f64,
        c: &mut [f64],
        violations: &mut BTreeMap<usize, (ViolationStats, ViolationStats)>,
        mut close: Option<(f64, &mut Vec<(usize, usize)>)>,
    ) {
        let n = positions.len();
        let reach = self.reach;
        let reach2 = {
            let r = reach * (1.0 + 1e-9);
            r * r
        };
        self.agents.build(positions.iter().copied(), self.cell);
        let fits = close.as_ref().is_none_or(|(th, _)| 2.0 * self.r_max + th.max(0.0) < reach);
        let grid = self.agents.usable() && fits;
        self.keys.clear();
        self.keys.extend(positions.iter().map(|p| if grid { self.agents.key(*p) } else { None }));
        let Near { agents, keys, pair_mins, .. } = self;
        for i in 0..n {
            // most of i's listed pairs have a = i: its list a few agents ahead is fetched
            // while this one's pairs are visited (a hint; large worlds miss it otherwise)
            if let Some(ahead) = pair_mins.get(i + PREFETCH_AHEAD) {
                crate::prefetch::slice(ahead);
            }
            let p_i = positions[i];
            let mut c_i = c[i];
            // every pair once: j > i in i's own cell, every j in the 13 cells after it
            // (the pair's margin, minimum and counts are keyed by (min, max), and the
            // distance is symmetric bit for bit, so the visiting order changes nothing)
            let mut visit = |j: usize| {
                let p_j = positions[j];
                let (dx, dy, dz) = (p_i[0] - p_j[0], p_i[1] - p_j[1], p_i[2] - p_j[2]);
                if dx * dx + dy * dy + dz * dz > reach2 {
                    return;
                }
                let d = dist(p_i, p_j);
                if d > reach {
                    return;
                }
                let (a, b) = if i < j { (i, j) } else { (j, i) };
                let m = d - (radii[a] + radii[b]);
                let min = entry(&mut pair_mins[a], b as u32, || f64::INFINITY);
                if m < *min {
                    *min = m;
                }
                if m <= 0.0 || m < eps {
                    let v = violations.entry(pair_index(n, a, b)).or_default();
                    v.0.record(m <= 0.0, t, dt);
                    v.1.record(m < eps, t, dt);
                }
                if let Some((th, list)) = close.as_mut() {
                    if m <= *th {
                        list.push((a, b));
                    }
                }
                c_i = c_i.min(m);
                c[j] = c[j].min(m);
            };
            match keys[i] {
                Some(key) => {
                    for &j in agents.items(key) {
                        if j as usize > i {
                            visit(j as usize);
                        }
                    }
                    agents.for_each_forward(key, |items| items.iter().for_each(|&j| visit(j as usize)));
                }
                None => (i + 1..n).for_each(visit),
            }
            c[i] = c_i;
        }
        if let Some((_, list)) = close.as_mut() {
            list.sort_unstable();
        }
        // agents with no partner within reach: the exact minimum over every partner
        for i in 0..n {
            let bound = reach - (radii[i] + self.r_max);
            if c[i] <= bound {
                continue;
            }
            let margin =
                |j: u32| if j as usize == i { f64::INFINITY } else { pair_margin(positions, radii, i, j as usize) };
            c[i] = match self.keys[i] {
                Some(key) => self.agents.min_over_all(key, radii[i] + self.r_max, n, c[i], margin),
                None => (0..n as u32).map(margin).fold(c[i], f64::min),
            };
        }
    }

    /// Spec. 4 for every agent (`o[i]`, min over all obstacles) and the listed pairs'
    /// statistics.
    #[allow(clippy::too_many_arguments, reason = "the monitor's state, split for the borrow checker")]
    pub fn obstacles(
        &mut self,
        positions: &[[f64; 3]],
        radii: &[f64],
        obstacles: &[([f64; 3], f64)],
        eps: f64,
        t: f64,
        dt: f64,
        o: &mut [f64],
    ) {
        if obstacles.is_empty() {
            return;
        }
        let reach = self.obstacle_reach;
        let Near { obstacles: grid, small, big, obstacle_stats, r_cut, .. } = self;
        for (i, &p) in positions.iter().enumerate() {
            if let Some(ahead) = obstacle_stats.get(i + PREFETCH_AHEAD) {
                crate::prefetch::slice(ahead);
            }
            let r_i = radii[i];
            let margin = |l: usize| dist(p, obstacles[l].0) - (r_i + obstacles[l].1);
            let stats = &mut obstacle_stats[i];
            let mut best = f64::INFINITY;
            let mut visit = |l: usize| {
                let m = margin(l);
                if m <= reach {
                    entry(stats, l as u32, MarginStats::default).record(m, eps, t, dt);
                }
                best = best.min(m);
            };
            let key = if small.is_empty() { None } else { grid.key(p) };
            match key {
                Some(key) => {
                    grid.for_each_adjacent(key, |items| items.iter().for_each(|&s| visit(small[s as usize] as usize)))
                }
                None => small.iter().for_each(|&l| visit(l as usize)),
            }
            big.iter().for_each(|&l| visit(l as usize));
            if best > reach {
                if let Some(key) = key {
                    // no obstacle within reach: the nearest one through the shells
                    best =
                        grid.min_over_all(key, r_i + *r_cut, small.len(), best, |s| margin(small[s as usize] as usize));
                }
            }
            o[i] = best;
        }
    }
}
