//! The margins of large worlds (`PairTable::Near`, spatial grids) against the all-pairs
//! evaluation: every agent's minimum per kind and substep bit for bit, every listed
//! pair's statistics, and the listed pairs exactly those that came within reach; on
//! random swarms up to N = 1000, pairs exactly at the reach and the cell edge, agents far
//! outside the workspace and beyond the grid's range.

use swarmpc::geometry::dist;
use swarmpc::rng::Rng;
use swarmpc::safety::{Kind, PairTable, SafetyMonitor, SafetySpec, KINDS};

fn spec(radii: Vec<f64>, obstacles: Vec<([f64; 3], f64)>, sensing: f64, detection: f64) -> SafetySpec {
    let n = radii.len();
    SafetySpec {
        radii,
        sensing_ranges: (0..n).map(|i| sensing * (1.0 - 0.1 * (i % 3) as f64)).collect(),
        detection_ranges: (0..n).map(|i| detection * (1.0 - 0.05 * (i % 4) as f64)).collect(),
        neighbours: (0..n).map(|i| vec![(i + 1) % n]).collect(),
        obstacles,
        workspace_center: [0.0; 3],
        workspace_radius: 30.0,
        epsilon: 0.05,
    }
}

/// Drives an `All` and a `Near` monitor through the same positions and checks that they
/// agree, with the brute-force "came within reach" sets.
struct Twin {
    all: SafetyMonitor,
    near: SafetyMonitor,
    within: Vec<bool>,
    obstacle_within: Vec<bool>,
    substeps: usize,
}

impl Twin {
    fn new(s: SafetySpec) -> Twin {
        let n = s.radii.len();
        let l = s.obstacles.len();
        Twin {
            all: SafetyMonitor::with_pair_table(s.clone(), PairTable::All),
            near: SafetyMonitor::with_pair_table(s, PairTable::Near),
            within: vec![false; n * n],
            obstacle_within: vec![false; n * l],
            substeps: 0,
        }
    }

    fn record(&mut self, pos: &[[f64; 3]], close_threshold: Option<f64>) {
        let t = 0.01 * (self.substeps + 1) as f64;
        let (mut ca, mut cn) = (Vec::new(), Vec::new());
        let (a, b) = match close_threshold {
            Some(th) => (
                self.all.record_with_close_pairs(pos, None, t, 0.01, th, &mut ca).clone(),
                self.near.record_with_close_pairs(pos, None, t, 0.01, th, &mut cn).clone(),
            ),
            None => (self.all.record(pos, None, t, 0.01).clone(), self.near.record(pos, None, t, 0.01).clone()),
        };
        self.substeps += 1;
        for kind in KINDS {
            for i in 0..pos.len() {
                let (x, y) = (a.get(kind, i), b.get(kind, i));
                assert_eq!(
                    x.to_bits(),
                    y.to_bits(),
                    "{} of agent {i} at substep {}: {x} vs {y}",
                    kind.name(),
                    self.substeps
                );
            }
        }
        assert_eq!(ca, cn, "close pairs");
        let reach = self.near.pair_reach().unwrap();
        let n = pos.len();
        let s = self.near.spec().clone();
        for i in 0..n {
            for j in (i + 1)..n {
                self.within[i * n + j] |= dist(pos[i], pos[j]) <= reach.collision;
            }
            for (l, (c, r)) in s.obstacles.iter().enumerate() {
                self.obstacle_within[i * s.obstacles.len() + l] |=
                    dist(pos[i], *c) - (s.radii[i] + r) <= reach.obstacle;
            }
        }
    }

    fn check_episode(&self) {
        let n = self.all.spec().radii.len();
        for kind in KINDS {
            for i in 0..n {
                assert_eq!(self.all.agent(kind, i), self.near.agent(kind, i), "{} agent {i}", kind.name());
            }
            assert_eq!(self.all.total(kind), self.near.total(kind));
        }
        let (pa, pn) = (self.all.pairs(), self.near.pairs());
        assert!(pa.reach.is_none() && pn.reach.is_some());
        let want: Vec<_> = pa.collision.iter().filter(|p| self.within[p.a * n + p.b]).cloned().collect();
        assert_eq!(pn.collision, want, "listed agent pairs");
        for p in &pa.collision {
            assert_eq!(self.near.collision_pair(p.a, p.b).is_some(), self.within[p.a * n + p.b]);
        }
        let l = self.all.spec().obstacles.len();
        let want: Vec<_> =
            pa.obstacle.iter().filter(|p| self.obstacle_within[p.agent * l + p.obstacle]).cloned().collect();
        assert_eq!(pn.obstacle, want, "listed obstacle pairs");
        assert_eq!(pa.connectivity, pn.connectivity);
    }
}

fn random_swarm(n: usize, seed: u64, spread: f64) -> (SafetySpec, Vec<[f64; 3]>, Rng) {
    let mut rng = Rng::new(seed);
    let radii: Vec<f64> = (0..n).map(|_| rng.range(0.1, 0.5)).collect();
    let mut obstacles: Vec<_> = (0..n / 10 + 2)
        .map(|_| ([rng.range(-spread, spread), rng.range(-spread, spread), 0.0], rng.range(0.2, 1.5)))
        .collect();
    obstacles.push(([0.0, 0.0, 0.0], 12.0)); // larger than every detection range
    let pos = (0..n)
        .map(|k| {
            if k % 97 == 5 {
                // far outside the workspace, alone
                [rng.range(200.0, 900.0), rng.range(-900.0, 900.0), rng.range(-50.0, 50.0)]
            } else {
                [rng.range(-spread, spread), rng.range(-spread, spread), rng.range(-0.5, 0.5)]
            }
        })
        .collect();
    (spec(radii, obstacles, 2.5, 4.0), pos, rng)
}

#[test]
fn near_margins_equal_the_all_pairs_margins_on_random_swarms() {
    for (n, substeps, spread, seed) in [(100, 60, 8.0, 1), (300, 20, 30.0, 2), (1000, 6, 25.0, 3)] {
        let (s, mut pos, mut rng) = random_swarm(n, seed, spread);
        let mut twin = Twin::new(s);
        for step in 0..substeps {
            for p in pos.iter_mut() {
                p[0] += rng.range(-0.4, 0.4);
                p[1] += rng.range(-0.4, 0.4);
            }
            twin.record(&pos, (step % 2 == 0).then_some(0.001 + 1e-9));
        }
        twin.check_episode();
    }
}

/// Pairs exactly at the reach (centre distance = reach, as computed), on cell edges, and
/// agents on a line at the reach from each other: listed or not exactly as the plain
/// evaluation says.
#[test]
fn pairs_exactly_at_the_reach_and_on_cell_edges() {
    let n = 80;
    let radii = vec![0.25; n];
    let s = spec(radii, vec![([3.0, 0.0, 0.0], 0.5)], 2.0, 3.0);
    let mut twin = Twin::new(s);
    let reach = twin.near.pair_reach().unwrap().collision;
    let cell = swarmpc::safety::grid::cell_for_reach(reach);
    let mut pos: Vec<[f64; 3]> = (0..n).map(|k| [k as f64 * reach, 0.0, 0.0]).collect();
    twin.record(&pos, None);
    // on cell boundaries: multiples of the cell width, and just inside the reach
    for (k, p) in pos.iter_mut().enumerate() {
        *p = [(k / 2) as f64 * 7.0 * cell + (k % 2) as f64 * reach, (k % 3) as f64 * cell, 0.0];
    }
    twin.record(&pos, None);
    for (k, p) in pos.iter_mut().enumerate() {
        let a = 0.7 * k as f64;
        *p = [k as f64 * 2.0 * reach + reach * a.cos(), reach * a.sin(), 0.0];
    }
    twin.record(&pos, Some(0.001));
    twin.check_episode();
    assert!(twin.within.iter().any(|&w| w), "some pairs are exactly at the reach");
}

/// Agents far outside the workspace, some beyond the grid's coordinate range (the
/// all-pairs fallback), some alone: their minima over every partner stay exact.
#[test]
fn agents_far_outside_the_workspace_keep_exact_minima() {
    let n = 90;
    let mut rng = Rng::new(11);
    let radii: Vec<f64> = (0..n).map(|_| rng.range(0.1, 0.4)).collect();
    let obstacles = vec![([0.0, 0.0, 0.0], 1.0), ([5.0, 5.0, 0.0], 40.0), ([-4.0, 2.0, 0.0], 0.3)];
    let mut twin = Twin::new(spec(radii, obstacles, 2.0, 3.0));
    for round in 0..4 {
        let pos: Vec<[f64; 3]> = (0..n)
            .map(|k| match (k + round) % 9 {
                0 => [1e12 * rng.range(0.5, 1.0), 0.0, 0.0],
                1 => [rng.range(-1e4, 1e4), rng.range(-1e4, 1e4), rng.range(-1e4, 1e4)],
                _ => [rng.range(-6.0, 6.0), rng.range(-6.0, 6.0), 0.0],
            })
            .collect();
        twin.record(&pos, Some(0.001));
    }
    // two agents only, far apart: each one's minimum is the one pair's margin
    twin.check_episode();
    let mut lone = Twin::new(spec(vec![0.2; 70], vec![([1.0, 0.0, 0.0], 0.5)], 2.0, 3.0));
    let pos: Vec<[f64; 3]> = (0..70).map(|k| [k as f64 * 37.0, (k * k) as f64 * 3.0, 0.0]).collect();
    lone.record(&pos, None);
    lone.check_episode();
    assert!(lone.near.current().get(Kind::Collision, 0).is_finite());
}
