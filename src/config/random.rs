//! Random feasible scenarios by rejection sampling: every returned scenario passes the
//! same validation as a config file.
//!
//! Agents start in a connected cluster (each placed within 0.9 d of an earlier one, so
//! N_i = R_i(0) is non-empty) and their goals are the same cluster moved to the
//! antipodal side of the workspace and turned about z, which keeps every neighbour's goal
//! within d_i (Definition 2). Obstacles are then drawn away from starts and goals.

use serde_json::{json, Value};

use super::limits::{self, Limit};
use super::reader::{join, Reader};
use super::{ConfigError, ConfigIssue, Scenario};
use crate::rng::Rng;

/// Upper bound of `max_tries`: each try places every agent and obstacle (up to 200 draws
/// each) and validates the result, so 100 000 tries of the default sizes take tens of
/// seconds; ranges that fail that often leave too little room to succeed.
pub const MAX_TRIES: u64 = 100_000;

/// Upper bound of `n_agents` and of `n_obstacles` of [`random_scenario`]: a try costs
/// O(n²) placements checks (1000 agents: about 10⁸ distances per try).
pub const MAX_RANDOM_COUNT: usize = 1000;

/// Draws of a random direction before a candidate is given up (a draw fails with
/// probability 1e-9: only a broken generator reaches this).
const MAX_DIRECTION_DRAWS: usize = 64;

/// Where along its start→goal segment an obstacle on an agent's path is centred.
const PATH_FRACTION: [f64; 2] = [0.3, 0.7];

/// Ranges accepted by [`random_scenario`] (JSON keys of the same names).
#[derive(Clone, Debug, PartialEq)]
pub struct RandomRanges {
    /// "unicycle" (planar) or "rigid_body" (default).
    pub model: String,
    /// r_W [m]; default 10; in [`limits::RADIUS`] ([1e-3, 1e5] m).
    pub workspace_radius: f64,
    /// [lo, hi] of r_i [m], 0 < lo <= hi; default [0.3, 0.5]; both in [`limits::RADIUS`].
    pub agent_radius: [f64; 2],
    /// [lo, hi] of r_O [m]; default [0.5, 1.5]; both in [`limits::RADIUS`].
    pub obstacle_radius: [f64; 2],
    /// d_i = factor · 2 · max_j r_j; [lo, hi] with 1 < lo <= hi <= 1000; default [2, 3].
    pub sensing_factor: [f64; 2],
    /// ū_i; default 5 (unicycle) or 10 (rigid body); in [`limits::INPUT_BOUND`].
    pub input_bound: f64,
    /// Candidates drawn before giving up; in 1..=[`MAX_TRIES`], default 1000.
    pub max_tries: u64,
    /// ε [m]; default 0.01; in [`limits::EPSILON`].
    pub epsilon: f64,
    /// Episode duration [s] (at h = 0.1 s); default 20; in (0, 10⁶] s.
    pub duration: f64,
    /// Obstacles centred on the agents' straight start→goal segments, besides the
    /// `n_obstacles` placed anywhere; in 0..=[`MAX_RANDOM_COUNT`], default 0. Each lies
    /// on a randomly chosen agent's segment at a fraction in [0.3, 0.7] of it, clear of
    /// every start and goal by r_i + r_O + ε + 0.1 m and of the other obstacles.
    pub obstacles_on_paths: usize,
    /// [lo, hi] of the radius of an obstacle on a path [m], 0 < lo <= hi; default
    /// [0.4, 0.8]; both in [`limits::RADIUS`].
    pub path_obstacle_radius: [f64; 2],
}

/// `sensing_factor`'s bounds.
const SENSING_FACTOR: Limit = Limit { lo: 1.0, lo_open: true, hi: 1e3, unit: "" };
/// `duration`'s bounds: [`limits::MAX_EPISODE_STEPS`] steps of the generated h = 0.1 s.
const DURATION: Limit = Limit { lo: 0.0, lo_open: true, hi: limits::MAX_EPISODE_STEPS * 0.1, unit: "s" };

impl RandomRanges {
    pub fn from_json_str(text: &str) -> Result<RandomRanges, ConfigError> {
        let v = super::reader::parse_json(text, "ranges")?;
        let mut r = Reader::default();
        let keys = [
            "model",
            "workspace_radius",
            "agent_radius",
            "obstacle_radius",
            "sensing_factor",
            "input_bound",
            "max_tries",
            "epsilon",
            "duration",
            "obstacles_on_paths",
            "path_obstacle_radius",
        ];
        let p = "ranges";
        let Some(m) = r.object(&v, p, &keys) else {
            return Err(ConfigError::Invalid(r.issues));
        };
        let model = r.string_or(m, p, "model", "rigid_body");
        if model != "rigid_body" && model != "unicycle" {
            r.err(join(p, "model"), format!("must be `unicycle` or `rigid_body`, got `{model}`"));
        }
        let pair = |r: &mut Reader, key: &str, default: [f64; 2], limit: &Limit| -> [f64; 2] {
            match m.get(key) {
                None => default,
                Some(v) => match r.vector(v, &join(p, key), &[2]) {
                    Some(x) => {
                        if !(x[0] > 0.0 && x[0] <= x[1]) {
                            r.err(
                                join(p, key),
                                format!("must be [lo, hi] with 0 < lo <= hi, got [{}, {}]", x[0], x[1]),
                            );
                        }
                        for (k, x) in x.iter().enumerate() {
                            if x.is_finite() && *x > 0.0 && !limit.contains(*x) {
                                r.err(format!("{}[{k}]", join(p, key)), format!("must be in {limit}, got {x}"));
                            }
                        }
                        [x[0], x[1]]
                    }
                    None => default,
                },
            }
        };
        let agent_radius = pair(&mut r, "agent_radius", [0.3, 0.5], &limits::RADIUS);
        let obstacle_radius = pair(&mut r, "obstacle_radius", [0.5, 1.5], &limits::RADIUS);
        let sensing_factor = pair(&mut r, "sensing_factor", [2.0, 3.0], &SENSING_FACTOR);
        let path_obstacle_radius = pair(&mut r, "path_obstacle_radius", [0.4, 0.8], &limits::RADIUS);
        if sensing_factor[0] <= 1.0 {
            r.err(
                join(p, "sensing_factor"),
                format!("lo must be > 1 so that d_i > max(r_i + r_j), got {}", sensing_factor[0]),
            );
        }
        let default_bound = if model == "unicycle" { 5.0 } else { 10.0 };
        let out = RandomRanges {
            workspace_radius: r.f64_or(m, p, "workspace_radius", 10.0),
            input_bound: r.f64_or(m, p, "input_bound", default_bound),
            max_tries: r.count_or(m, p, "max_tries", 1000, 1..=MAX_TRIES),
            epsilon: r.f64_or(m, p, "epsilon", 0.01),
            duration: r.f64_or(m, p, "duration", 20.0),
            obstacles_on_paths: r.count_or(m, p, "obstacles_on_paths", 0, 0..=MAX_RANDOM_COUNT as u64) as usize,
            path_obstacle_radius,
            model,
            agent_radius,
            obstacle_radius,
            sensing_factor,
        };
        for (key, x, limit) in [
            ("workspace_radius", out.workspace_radius, limits::RADIUS),
            ("input_bound", out.input_bound, limits::INPUT_BOUND),
            ("epsilon", out.epsilon, limits::EPSILON),
            ("duration", out.duration, DURATION),
        ] {
            if let Some(message) = limit.violation(x) {
                r.err(join(p, key), message);
            }
        }
        if r.issues.is_empty() {
            Ok(out)
        } else {
            Err(ConfigError::Invalid(r.issues))
        }
    }
}

/// A unit direction (in the plane for planar models); `None` after
/// `MAX_DIRECTION_DRAWS` draws too close to 0 to normalise.
fn random_direction(rng: &mut Rng, planar: bool) -> Option<[f64; 3]> {
    if planar {
        let a = rng.range(0.0, 2.0 * std::f64::consts::PI);
        return Some([a.cos(), a.sin(), 0.0]);
    }
    let mut v = [0.0; 3];
    for _ in 0..MAX_DIRECTION_DRAWS {
        rng.in_ball(3, 1.0, &mut v);
        let n = crate::geometry::norm(v);
        if n > 1e-3 {
            return Some(crate::geometry::scale(v, 1.0 / n));
        }
    }
    None
}

/// Whether an obstacle (centre `c`, radius `ro`) keeps 0.1 m beyond the clearance
/// r_i + r_O + ε from every point of `sets` (each agent's start, goal: radius `radii[i]`)
/// and does not overlap the obstacles already placed.
fn obstacle_fits(
    c: [f64; 3],
    ro: f64,
    sets: &[&[[f64; 3]]],
    radii: &[f64],
    placed: &[([f64; 3], f64)],
    eps: f64,
) -> bool {
    sets.iter().all(|pts| pts.iter().zip(radii).all(|(p, r)| crate::geometry::dist(*p, c) >= r + ro + eps + 0.1))
        && placed.iter().all(|(oc, orad)| crate::geometry::dist(*oc, c) >= ro + orad)
}

fn random_in_ball(rng: &mut Rng, planar: bool, radius: f64) -> [f64; 3] {
    let mut v = [0.0; 3];
    rng.in_ball(if planar { 2 } else { 3 }, radius, &mut v);
    v
}

/// One candidate; `None` when a placement step failed.
fn candidate(rng: &mut Rng, n_agents: usize, n_obstacles: usize, g: &RandomRanges, seed: u64) -> Option<Value> {
    use crate::geometry::{add, dist, sub};
    let planar = g.model == "unicycle";
    let eps = g.epsilon;
    let rw = g.workspace_radius;
    let radii: Vec<f64> = (0..n_agents).map(|_| rng.range(g.agent_radius[0], g.agent_radius[1])).collect();
    let rmax = radii.iter().cloned().fold(0.0, f64::max);
    let d = rng.range(g.sensing_factor[0], g.sensing_factor[1]) * 2.0 * rmax;
    let b = 2.0 * d;
    // connected start cluster
    let mut rel: Vec<[f64; 3]> = vec![[0.0; 3]];
    for i in 1..n_agents {
        let mut placed = None;
        for _ in 0..200 {
            let k = (rng.uniform() * i as f64) as usize;
            let lo = radii[k] + radii[i] + eps + 0.05;
            let hi = 0.9 * d;
            if lo >= hi {
                return None;
            }
            let p = add(rel[k], crate::geometry::scale(random_direction(rng, planar)?, rng.range(lo, hi)));
            if (0..i).all(|j| dist(p, rel[j]) >= radii[i] + radii[j] + eps + 0.05) {
                placed = Some(p);
                break;
            }
        }
        rel.push(placed?);
    }
    let centroid = crate::geometry::scale(rel.iter().fold([0.0; 3], |a, p| add(a, *p)), 1.0 / n_agents as f64);
    let rel: Vec<[f64; 3]> = rel.iter().map(|p| sub(*p, centroid)).collect();
    let extent = rel.iter().zip(&radii).map(|(p, r)| crate::geometry::norm(*p) + r).fold(0.0, f64::max);
    if extent + eps >= 0.45 * rw {
        return None;
    }
    let c0 = add(random_in_ball(rng, planar, 0.5 * rw - extent), [0.0; 3]);
    let offset = crate::geometry::scale(random_direction(rng, planar)?, 0.5 * rw - extent - 1e-3);
    let c_start = if crate::geometry::norm(c0) > 0.0 { c0 } else { offset };
    let c_start = if crate::geometry::norm(c_start) < 0.25 * rw { offset } else { c_start };
    let c_goal = crate::geometry::scale(c_start, -1.0);
    let yaw = rng.range(-std::f64::consts::PI, std::f64::consts::PI);
    let (sy, cy) = yaw.sin_cos();
    let starts: Vec<[f64; 3]> = rel.iter().map(|p| add(c_start, *p)).collect();
    let goals: Vec<[f64; 3]> =
        rel.iter().map(|p| add(c_goal, [cy * p[0] - sy * p[1], sy * p[0] + cy * p[1], p[2]])).collect();
    // obstacles away from starts and goals
    let mut obstacles: Vec<([f64; 3], f64)> = Vec::new();
    for _ in 0..n_obstacles {
        let mut placed = None;
        for _ in 0..200 {
            let ro = rng.range(g.obstacle_radius[0], g.obstacle_radius[1]);
            let c = random_in_ball(rng, planar, 0.85 * rw);
            if obstacle_fits(c, ro, &[&starts, &goals], &radii, &obstacles, eps) {
                placed = Some((c, ro));
                break;
            }
        }
        obstacles.push(placed?);
    }
    // obstacles on the straight start→goal segments (no draws when there are none)
    for _ in 0..g.obstacles_on_paths {
        let mut placed = None;
        for _ in 0..200 {
            let i = ((rng.uniform() * n_agents as f64) as usize).min(n_agents - 1);
            let t = rng.range(PATH_FRACTION[0], PATH_FRACTION[1]);
            let c = add(starts[i], crate::geometry::scale(sub(goals[i], starts[i]), t));
            let ro = rng.range(g.path_obstacle_radius[0], g.path_obstacle_radius[1]);
            if obstacle_fits(c, ro, &[&starts, &goals], &radii, &obstacles, eps) {
                placed = Some((c, ro));
                break;
            }
        }
        obstacles.push(placed?);
    }
    let agents: Vec<Value> = (0..n_agents)
        .map(|i| {
            let (s, gl) = (starts[i], goals[i]);
            let (initial, goal, dynamics) = if planar {
                let heading = rng.range(-std::f64::consts::PI, std::f64::consts::PI);
                (json!([s[0], s[1], heading]), json!([gl[0], gl[1], yaw]), json!({"model": "unicycle"}))
            } else {
                (
                    json!([s[0], s[1], s[2], 0, 0, 0]),
                    json!([gl[0], gl[1], gl[2], 0, 0, yaw]),
                    json!({"model": "rigid_body", "mass": 1.0}),
                )
            };
            json!({"name": format!("agent_{i}"), "radius": radii[i], "sensing_range": d, "detection_range": b,
                   "input_bound": g.input_bound, "dynamics": dynamics, "initial": initial, "goal": goal})
        })
        .collect();
    Some(json!({
        "name": format!("random_{n_agents}a_{n_obstacles}o_seed{seed}"),
        "description": format!("random_scenario(n_agents={n_agents}, n_obstacles={n_obstacles}, seed={seed})"),
        "seed": seed,
        "workspace": {"center": [0, 0, 0], "radius": rw},
        "obstacles": obstacles.iter().map(|(c, r)| json!({"center": c, "radius": r})).collect::<Vec<_>>(),
        "agents": agents,
        "epsilon": eps,
        "episode": {"duration": g.duration},
    }))
}

/// A random scenario that passes validation, or a `ConfigError` naming why none was
/// found within `max_tries` candidates.
pub fn random_scenario(
    n_agents: usize,
    n_obstacles: usize,
    seed: u64,
    ranges: &RandomRanges,
) -> Result<Scenario, ConfigError> {
    if !(2..=MAX_RANDOM_COUNT).contains(&n_agents) {
        return Err(ConfigError::Invalid(vec![ConfigIssue {
            path: "n_agents".into(),
            message: format!("must be in 2..={MAX_RANDOM_COUNT} (the paper's N >= 2), got {n_agents}"),
        }]));
    }
    if n_obstacles > MAX_RANDOM_COUNT {
        return Err(ConfigError::Invalid(vec![ConfigIssue {
            path: "n_obstacles".into(),
            message: format!("must be in 0..={MAX_RANDOM_COUNT}, got {n_obstacles}"),
        }]));
    }
    let mut rng = Rng::new(seed);
    let mut last = String::from("placement failed (agents or obstacles do not fit)");
    for _ in 0..ranges.max_tries {
        crate::interrupt::checkpoint();
        let Some(v) = candidate(&mut rng, n_agents, n_obstacles, ranges, seed) else {
            continue;
        };
        match Scenario::from_value(&v) {
            Ok(s) => return Ok(s),
            Err(e) => last = e.to_string(),
        }
    }
    Err(ConfigError::Invalid(vec![ConfigIssue {
        path: "ranges".into(),
        message: format!(
            "no valid scenario with {n_agents} agents and {n_obstacles} obstacles in {} tries; the ranges leave too little room (try a larger workspace_radius, fewer or smaller obstacles, or smaller agents). Last rejection: {last}",
            ranges.max_tries
        ),
    }]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generated_scenarios_validate_and_are_deterministic() {
        for model in ["rigid_body", "unicycle"] {
            let g = RandomRanges::from_json_str(&format!("{{\"model\": \"{model}\"}}")).unwrap();
            for seed in 0..10 {
                let a = random_scenario(5, 4, seed, &g).expect("feasible ranges");
                let b = random_scenario(5, 4, seed, &g).unwrap();
                assert_eq!(a, b);
                assert_eq!(a.n_agents(), 5);
                assert_eq!(a.obstacles.len(), 4);
                assert!(a.neighbours.iter().all(|s| !s.is_empty()));
            }
        }
    }

    fn position(s: &Scenario, z: &[f64]) -> [f64; 3] {
        let mut p = [0.0; 3];
        for (k, &j) in s.model().position_indices().iter().enumerate() {
            p[k] = z[j];
        }
        p
    }

    #[test]
    fn obstacles_on_paths_lie_on_a_start_goal_segment() {
        for model in ["rigid_body", "unicycle"] {
            let plain = RandomRanges::from_json_str(&format!("{{\"model\": \"{model}\"}}")).unwrap();
            let g =
                RandomRanges::from_json_str(&format!("{{\"model\": \"{model}\", \"obstacles_on_paths\": 2}}")).unwrap();
            for seed in 0..5 {
                let s = random_scenario(4, 1, seed, &g).expect("feasible ranges");
                assert_eq!(s.obstacles.len(), 3);
                for o in &s.obstacles[1..] {
                    assert!((0.4..=0.8).contains(&o.radius), "{}", o.radius);
                    let on_a_path = s.agents.iter().any(|a| {
                        let (p, q) = (position(&s, &a.initial), position(&s, &a.goal));
                        let d = crate::geometry::sub(q, p);
                        let t = crate::geometry::dot(crate::geometry::sub(o.center, p), d) / crate::geometry::dot(d, d);
                        let foot = crate::geometry::add(p, crate::geometry::scale(d, t));
                        (0.3 - 1e-9..=0.7 + 1e-9).contains(&t) && crate::geometry::dist(foot, o.center) < 1e-9
                    });
                    assert!(on_a_path, "seed {seed}: obstacle {:?} on no segment", o.center);
                }
                // without the option, the draws are those of the plain generator
                assert_eq!(random_scenario(4, 1, seed, &plain).unwrap(), random_scenario(4, 1, seed, &plain).unwrap());
            }
        }
        let e = RandomRanges::from_json_str(r#"{"path_obstacle_radius": [0.8, 0.4]}"#).unwrap_err().to_string();
        assert!(e.contains("ranges.path_obstacle_radius"), "{e}");
    }

    #[test]
    fn impossible_ranges_give_a_clear_error() {
        let g =
            RandomRanges::from_json_str(r#"{"workspace_radius": 3.0, "obstacle_radius": [2.5, 2.9], "max_tries": 20}"#)
                .unwrap();
        let e = random_scenario(4, 6, 1, &g).unwrap_err().to_string();
        assert!(e.contains("no valid scenario") && e.contains("20 tries"), "{e}");
        let bad = RandomRanges::from_json_str(r#"{"agent_radius": [0.5, 0.1], "colour": 1}"#).unwrap_err().to_string();
        assert!(bad.contains("ranges.agent_radius") && bad.contains("ranges.colour"), "{bad}");
    }

    #[test]
    fn max_tries_and_every_range_are_bounded_with_the_limit_in_the_message() {
        let e = RandomRanges::from_json_str(r#"{"max_tries": 100001}"#).unwrap_err().to_string();
        assert!(e.contains("ranges.max_tries: must be in 1..=100000, got 100001"), "{e}");
        let e = RandomRanges::from_json_str(r#"{"max_tries": 18446744073709551615}"#).unwrap_err().to_string();
        assert!(e.contains("ranges.max_tries"), "{e}");
        assert_eq!(RandomRanges::from_json_str(r#"{"max_tries": 100000}"#).unwrap().max_tries, MAX_TRIES);
        for (text, want) in [
            (r#"{"workspace_radius": 1e308}"#, "ranges.workspace_radius: must be <= 100000 m"),
            (r#"{"input_bound": 1e300}"#, "ranges.input_bound: must be <= 1000000"),
            (r#"{"duration": 1e12}"#, "ranges.duration: must be <= 1000000 s"),
            (r#"{"epsilon": 0}"#, "ranges.epsilon: must be > 0"),
            (r#"{"agent_radius": [0.1, 1e300]}"#, "ranges.agent_radius[1]: must be in [0.001, 100000] m"),
            (r#"{"sensing_factor": [2, 1e9]}"#, "ranges.sensing_factor[1]: must be in (1, 1000]"),
            (r#"{"model": "unicycle", "model": "rigid_body"}"#, "ranges.model: duplicate key"),
        ] {
            let e = RandomRanges::from_json_str(text).unwrap_err().to_string();
            assert!(e.contains(want), "{text}: {e}");
        }
        let g = RandomRanges::from_json_str("{}").unwrap();
        let e = random_scenario(1001, 0, 0, &g).unwrap_err().to_string();
        assert!(e.contains("n_agents: must be in 2..=1000"), "{e}");
        let e = random_scenario(3, 1001, 0, &g).unwrap_err().to_string();
        assert!(e.contains("n_obstacles: must be in 0..=1000"), "{e}");
    }

    #[test]
    fn impossible_ranges_with_the_most_tries_return_an_error() {
        // the agents cannot fit in the workspace: every try fails at once, and the
        // generator stops after max_tries (here the upper bound) with a ConfigError
        let g = RandomRanges::from_json_str(
            r#"{"workspace_radius": 1.0, "agent_radius": [0.4, 0.45], "max_tries": 100000}"#,
        )
        .unwrap();
        let e = random_scenario(6, 0, 3, &g).unwrap_err().to_string();
        assert!(e.contains("no valid scenario") && e.contains("100000 tries"), "{e}");
    }
}
