//! Formation reference (`formation.mode = "rigid_motion"`): off by default and in the
//! shipped controllers; with it on, the reference carries the start configuration along
//! the fitted rigid motion (starts at σ = 0, goals at σ = 1, every distance kept where the
//! goals are a rigid image of the starts), and a ring of unicycles that must turn half
//! a revolution on its way, which deadlocks on the straight lines to the goals, reaches
//! every goal with it. With `path: map` the formation's centroid goes around the
//! scenario's obstacles grown by the formation's radius, and the same ring with an obstacle
//! on its way, which the straight reference drives into a deadlock, passes it. Reference
//! points inside a reconstructed obstacle (grown) are moved sideways onto its surface
//! (`deflect`), which takes a line of unicycles past an obstacle on its middle agent's
//! way that stops it without.

mod common;

use common::*;
use serde_json::{json, Value};
use swarmpc::mpc::config::{Formation, FormationPath};
use swarmpc::mpc::formation::FormationReference;
use swarmpc::mpc::ControllerConfig;
use swarmpc::rollout::{run, Plant};

fn with_formation(mut v: Value) -> ControllerConfig {
    v["formation"] = json!({"mode": "rigid_motion"});
    ControllerConfig::from_value(&v).unwrap()
}

fn with(mut v: Value, key: &str, section: Value) -> Value {
    v[key] = section;
    v
}

/// `n` unicycles on a ring of radius 1.2 m about (−4, 0), their goals the same ring about
/// (4, 0) turned by `turn` (d = 2 m: ring neighbours are neighbours), no obstacles.
fn ring(n: usize, turn: f64) -> swarmpc::Scenario {
    ring_around(n, turn, &[])
}

/// [`ring`] with obstacles (centre, radius).
fn ring_around(n: usize, turn: f64, obstacles: &[([f64; 3], f64)]) -> swarmpc::Scenario {
    let agents: Vec<Value> = (0..n)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / n as f64;
            let (s, g) = (a.sin_cos(), (a + turn).sin_cos());
            json!({"name": format!("a{k}"), "radius": 0.3, "sensing_range": 2.0, "detection_range": 4.0,
                   "input_bound": 5.0, "dynamics": {"model": "unicycle"},
                   "initial": [-4.0 + 1.2 * s.1, 1.2 * s.0, 0.0], "goal": [4.0 + 1.2 * g.1, 1.2 * g.0, 0.0]})
        })
        .collect();
    scenario(&json!({
        "workspace": {"center": [0, 0, 0], "radius": 9.0},
        "obstacles": obstacles.iter().map(|(c, r)| json!({"center": c, "radius": r})).collect::<Vec<_>>(),
        "agents": agents,
        "episode": {"duration": 25.0},
        "timing": {"control_period": 0.1, "substeps": 10}
    }))
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[test]
fn the_formation_reference_is_off_by_default_and_bad_settings_are_config_errors() {
    assert_eq!(ControllerConfig::paper().formation, Formation::Off);
    for name in ["paper_dnmpc.json", "paper_shielded_dnmpc.json", "unicycle_dnmpc.json", "rigid_body_dnmpc.json"] {
        let c = ControllerConfig::from_value(&shipped_controller(name)).unwrap();
        assert_eq!(c.formation, Formation::Off, "{name}");
    }
    assert!(FormationReference::new(&Formation::Off, &ring(6, 1.0)).is_none());
    let c = with_formation(shipped_controller("unicycle_dnmpc.json"));
    assert_eq!(
        c.formation,
        Formation::RigidMotion { speed: 1.0, lead: 1.0, path: FormationPath::Straight, deflect: Some(0.2) }
    );
    let m = ControllerConfig::from_value(&with(
        shipped_controller("unicycle_dnmpc.json"),
        "formation",
        json!({"mode": "rigid_motion", "path": "map"}),
    ))
    .unwrap();
    assert_eq!(
        m.formation,
        Formation::RigidMotion {
            speed: 1.0,
            lead: 1.0,
            path: FormationPath::Map { clearance: 0.2 },
            deflect: Some(0.2)
        }
    );
    for (value, expected) in [(json!("off"), None), (Value::Null, None), (json!(0.5), Some(0.5)), (json!(0), Some(0.0))]
    {
        let v = with(
            shipped_controller("unicycle_dnmpc.json"),
            "formation",
            json!({"mode": "rigid_motion", "deflect": value}),
        );
        let d = ControllerConfig::from_value(&v).unwrap();
        assert!(matches!(d.formation, Formation::RigidMotion { deflect, .. } if deflect == expected), "{value}");
        assert_eq!(ControllerConfig::from_value(&d.to_json()).unwrap().formation, d.formation, "{value}");
    }
    assert_eq!(ControllerConfig::from_value(&m.to_json()).unwrap().formation, m.formation);
    assert_eq!(ControllerConfig::from_value(&c.to_json()).unwrap().formation, c.formation);
    for (section, path) in [
        (json!({"mode": "affine"}), "formation.mode"),
        (json!({"mode": "rigid_motion", "speed": 0.0}), "formation.speed"),
        (json!({"mode": "rigid_motion", "lead": -1.0}), "formation.lead"),
        (json!({"mode": "off", "speed": 1.0}), "formation.speed"),
        (json!({"mode": "rigid_motion", "leader": 0}), "formation.leader"),
        (json!({"mode": "rigid_motion", "path": "spline"}), "formation.path"),
        (json!({"mode": "rigid_motion", "clearance": 0.5}), "formation.clearance"),
        (json!({"mode": "rigid_motion", "path": "map", "clearance": -0.1}), "formation.clearance"),
        (json!({"mode": "rigid_motion", "deflect": -0.1}), "formation.deflect"),
        (json!({"mode": "rigid_motion", "deflect": "on"}), "formation.deflect"),
        (json!({"mode": "rigid_motion", "deflect": true}), "formation.deflect"),
        (json!({"mode": "off", "deflect": 0.2}), "formation.deflect"),
    ] {
        let mut v = shipped_controller("unicycle_dnmpc.json");
        v["formation"] = section.clone();
        let err = ControllerConfig::from_value(&v).unwrap_err();
        assert!(err.issues().iter().any(|i| i.path == path), "{section}: {err:?}");
    }
}

#[test]
fn the_reference_carries_the_starts_rigidly_onto_the_goals() {
    let turn = 2.5;
    let s = ring(6, turn);
    let cfg = with_formation(shipped_controller("unicycle_dnmpc.json"));
    let f = FormationReference::new(&cfg.formation, &s).unwrap();
    assert!((f.angle() - turn).abs() < 1e-12, "{}", f.angle());
    let pos = |z: &[f64]| [z[0], z[1], 0.0];
    for (i, a) in s.agents.iter().enumerate() {
        assert!(dist(f.point(i, 0.0), pos(&a.initial)) < 1e-12);
        assert!(dist(f.point(i, 1.0), pos(&a.goal)) < 1e-12);
    }
    // every pair keeps its distance all the way (straight lines to the goals would bring
    // the ring's opposite agents within 1.2·2·|cos(turn/2)| = 0.76 m of each other)
    for k in 0..=20 {
        let sigma = k as f64 / 20.0;
        for i in 0..6 {
            for j in i + 1..6 {
                let d0 = dist(pos(&s.agents[i].initial), pos(&s.agents[j].initial));
                assert!((dist(f.point(i, sigma), f.point(j, sigma)) - d0).abs() < 1e-9, "σ {sigma}, pair {i} {j}");
            }
        }
    }
    // 1 m/s along the longest path: 8 m of translation plus the turn's arc, less than
    // their sum
    let t = f.duration();
    assert!(t > 8.0 && t < 8.0 + 1.2 * turn, "{t}");
    // the steered-for point lies `lead` (1 s) ahead, heading along the reference path;
    // once the motion is over the agent keeps its own goal
    let v = first_view(&s, 2);
    let moved = f.view_for(&v).expect("the motion has not ended");
    let target = f.point(2, 1.0 / t);
    assert!(dist([moved.goal[0], moved.goal[1], 0.0], target) < 1e-12);
    let ahead = f.point(2, 1.0 / t + 1e-3);
    assert!((moved.goal[2] - (ahead[1] - target[1]).atan2(ahead[0] - target[0])).abs() < 1e-12);
    let mut late = v.clone();
    late.time = t - 0.5;
    assert!(f.view_for(&late).is_none());
}

#[test]
fn a_reference_point_inside_a_reconstructed_obstacle_is_moved_sideways_onto_its_grown_surface() {
    use swarmpc::world::ReconstructedObstacle;
    let s = ring(6, 2.5);
    let on = with_formation(shipped_controller("unicycle_dnmpc.json"));
    let off = ControllerConfig::from_value(&with(
        shipped_controller("unicycle_dnmpc.json"),
        "formation",
        json!({"mode": "rigid_motion", "deflect": "off"}),
    ))
    .unwrap();
    let (f_on, f_off) =
        (FormationReference::new(&on.formation, &s).unwrap(), FormationReference::new(&off.formation, &s).unwrap());
    let sigma = 1.0 / f_on.duration();
    let target = f_on.point(2, sigma);
    let ahead = f_on.point(2, sigma + 1e-3);
    let dir = [ahead[0] - target[0], ahead[1] - target[1]];
    let len = dir[0].hypot(dir[1]);
    let (t, n) = ([dir[0] / len, dir[1] / len], [-dir[1] / len, dir[0] / len]);
    let goal = |f: &FormationReference, v: &swarmpc::world::LocalView| {
        let g = f.view_for(v).expect("the motion has not ended").goal;
        [g[0], g[1], 0.0]
    };
    for (along, beside) in [(0.1, 0.2), (-0.3, -0.1), (0.0, 0.05)] {
        // an obstacle of radius 0.4 whose centre lies `along` the motion and `beside` it
        // from the reference point; grown by the agent's 0.3 m and the clearance 0.2 m
        let c = [target[0] - along * t[0] - beside * n[0], target[1] - along * t[1] - beside * n[1], 0.0];
        let mut v = first_view(&s, 2);
        v.obstacles = vec![ReconstructedObstacle { id: 0, center: c, radius: 0.4, n_points: 12, rms_residual: 0.0 }];
        let g = goal(&f_on, &v);
        assert!((dist(g, c) - 0.9).abs() < 1e-9, "{along} {beside}: {}", dist(g, c));
        let shift = [g[0] - target[0], g[1] - target[1]];
        assert!((shift[0] * t[0] + shift[1] * t[1]).abs() < 1e-9, "sideways only");
        assert!((shift[0] * n[0] + shift[1] * n[1]) * beside > 0.0, "on the side the point lies on");
        assert!(dist(goal(&f_off, &v), target) < 1e-12, "off: the reference point itself");
        // an obstacle that leaves the point outside its grown surface changes nothing
        v.obstacles[0].center = [target[0] + 0.95 * n[0], target[1] + 0.95 * n[1], 0.0];
        assert!(dist(goal(&f_on, &v), target) < 1e-12);
    }
    // two obstacles whose grown discs overlap across the point's sideways line: the point
    // moves past both, to the nearer free end of their union, 1.2 m to the right, where
    // moving off the first alone (0.6 m to the left) would land inside the second
    let at = |b: f64| [target[0] + b * n[0], target[1] + b * n[1], 0.0];
    let mut v = first_view(&s, 2);
    v.obstacles = vec![
        ReconstructedObstacle { id: 0, center: at(-0.3), radius: 0.4, n_points: 12, rms_residual: 0.0 },
        ReconstructedObstacle { id: 1, center: at(1.0), radius: 0.2, n_points: 12, rms_residual: 0.0 },
    ];
    let g = goal(&f_on, &v);
    assert!(dist(g, at(-1.2)) < 1e-9, "{g:?}");
    // a point on an obstacle's centre line goes to the left of its motion
    v.obstacles = vec![ReconstructedObstacle { id: 0, center: target, radius: 0.4, n_points: 12, rms_residual: 0.0 }];
    assert!(dist(goal(&f_on, &v), at(0.9)) < 1e-9);
    for o in &v.obstacles {
        assert!(dist(g, o.center) >= o.radius + 0.5 - 1e-9);
    }
}

#[test]
fn in_3d_a_reference_point_moves_off_a_reconstructed_obstacle_perpendicular_to_its_motion() {
    use swarmpc::world::ReconstructedObstacle;
    let s = scenario(&two_rigid_bodies());
    let cfg = with_formation(shipped_controller("rigid_body_dnmpc.json"));
    let f = FormationReference::new(&cfg.formation, &s).unwrap();
    let sigma = 1.0 / f.duration();
    let (target, ahead) = (f.point(0, sigma), f.point(0, sigma + 1e-3));
    let d = [ahead[0] - target[0], ahead[1] - target[1], ahead[2] - target[2]];
    let len = dist(ahead, target);
    let t = [d[0] / len, d[1] / len, d[2] / len];
    // a unit vector perpendicular to the motion, out of the plane of the starts and goals
    let n = [0.0, 0.0, 1.0];
    assert!(t[2].abs() < 1e-12);
    let c = [target[0] - 0.2 * t[0], target[1] - 0.2 * t[1], target[2] - 0.3];
    let mut v = first_view(&s, 0);
    v.obstacles = vec![ReconstructedObstacle { id: 0, center: c, radius: 0.6, n_points: 20, rms_residual: 0.0 }];
    let g = f.view_for(&v).expect("the motion has not ended").goal;
    let g = [g[0], g[1], g[2]];
    // grown by r = 0.5 m and the clearance 0.2 m
    assert!((dist(g, c) - 1.3).abs() < 1e-9, "{}", dist(g, c));
    let shift = [g[0] - target[0], g[1] - target[1], g[2] - target[2]];
    assert!((shift[0] * t[0] + shift[1] * t[1] + shift[2] * t[2]).abs() < 1e-9, "sideways only");
    let across = shift[0] * n[0] + shift[1] * n[1] + shift[2] * n[2];
    assert!(across > 0.0 && (across - dist(g, target)).abs() < 1e-9, "straight away from the centre's line");
}

/// `n` unicycles abreast, `gap` apart, driving 10 m along +x past an obstacle of radius
/// `radius` on the middle one's line.
fn abreast(n: usize, gap: f64, radius: f64) -> swarmpc::Scenario {
    let agents: Vec<Value> = (0..n)
        .map(|k| {
            let y = (k as f64 - (n - 1) as f64 / 2.0) * gap;
            json!({"name": format!("a{k}"), "radius": 0.3, "sensing_range": 2.0, "detection_range": 4.0,
                   "input_bound": 5.0, "dynamics": {"model": "unicycle"},
                   "initial": [-5.0, y, 0.0], "goal": [5.0, y, 0.0]})
        })
        .collect();
    scenario(&json!({
        "workspace": {"center": [0, 0, 0], "radius": 9.0},
        "obstacles": [{"center": [0.0, 0.0, 0.0], "radius": radius}],
        "agents": agents,
        "episode": {"duration": 25.0},
        "timing": {"control_period": 0.1, "substeps": 10}
    }))
}

#[test]
fn deflected_reference_points_take_a_formation_past_an_obstacle_that_stops_it_undeflected() {
    let off =
        with(shipped_controller("unicycle_dnmpc.json"), "formation", json!({"mode": "rigid_motion", "deflect": "off"}));
    let off = ControllerConfig::from_value(&off).unwrap();
    let on = with_formation(shipped_controller("unicycle_dnmpc.json"));
    for (n, gap, radius) in [(3, 1.2, 0.5), (5, 1.2, 0.6)] {
        let s = abreast(n, gap, radius);
        let m_off = run(&s, &off, Plant::World, None, None).unwrap().episode_metrics.unwrap();
        let m_on = run(&s, &on, Plant::World, None, None).unwrap().episode_metrics.unwrap();
        assert!(m_off.deadlock && !m_off.all_goals_reached, "{n} abreast: {m_off}");
        assert!(m_on.all_goals_reached && !m_on.deadlock, "{n} abreast: {m_on}");
        for kind in [&m_on.totals.collision, &m_on.totals.connectivity, &m_on.totals.obstacle] {
            assert!(kind.min > 0.0 && kind.hard_violating_substeps == 0, "{n} abreast: {m_on}");
        }
    }
}

#[test]
fn a_ring_that_must_turn_half_a_revolution_reaches_its_goals_with_the_formation_reference() {
    let s = ring(6, std::f64::consts::PI);
    let off = ControllerConfig::from_value(&shipped_controller("unicycle_dnmpc.json")).unwrap();
    let on = with_formation(shipped_controller("unicycle_dnmpc.json"));
    let m_off = run(&s, &off, Plant::World, None, None).unwrap().episode_metrics.unwrap();
    let m_on = run(&s, &on, Plant::World, None, None).unwrap().episode_metrics.unwrap();
    assert!(m_off.deadlock && !m_off.all_goals_reached, "{m_off}");
    assert!(m_on.all_goals_reached && !m_on.deadlock, "{m_on}");
    for kind in [&m_on.totals.collision, &m_on.totals.connectivity, &m_on.totals.boundary] {
        assert!(kind.min > 0.0 && kind.hard_violating_substeps == 0, "{m_on}");
    }
    // the ring keeps its shape: no pair comes close to touching
    assert!(m_on.totals.collision.min > 0.3, "{m_on}");
}

#[test]
fn with_the_map_path_the_formation_goes_around_an_obstacle_on_its_way() {
    let turn = std::f64::consts::PI;
    let obstacle = ([0.0, 0.0, 0.0], 0.8);
    let s = ring_around(6, turn, &[obstacle]);
    let guided = with(shipped_controller("unicycle_dnmpc.json"), "guidance", json!({"mode": "visibility"}));
    let straight = with(guided.clone(), "formation", json!({"mode": "rigid_motion"}));
    let map = with(guided, "formation", json!({"mode": "rigid_motion", "path": "map"}));
    let (straight, map) =
        (ControllerConfig::from_value(&straight).unwrap(), ControllerConfig::from_value(&map).unwrap());
    // the reference: the formation's radius is 1.2 + 0.3 m; with the map path the
    // centroid stays 0.8 + 1.5 + 0.2 m (less the polygon's rounding) from the obstacle's
    // centre, where the straight path runs through it
    let fs = FormationReference::new(&straight.formation, &s).unwrap();
    let fm = FormationReference::new(&map.formation, &s).unwrap();
    let centroid = |f: &FormationReference, sigma: f64| {
        let p: Vec<[f64; 3]> = (0..6).map(|i| f.point(i, sigma)).collect();
        [p.iter().map(|q| q[0]).sum::<f64>() / 6.0, p.iter().map(|q| q[1]).sum::<f64>() / 6.0, 0.0]
    };
    let closest = |f: &FormationReference| {
        (0..=200).map(|k| dist(centroid(f, k as f64 / 200.0), obstacle.0)).fold(f64::INFINITY, f64::min)
    };
    assert!(closest(&fs) < 1e-9, "{}", closest(&fs));
    assert!(closest(&fm) > 2.5 * 0.99, "{}", closest(&fm));
    assert!(fm.duration() > fs.duration());
    for (i, a) in s.agents.iter().enumerate() {
        assert!(dist(fm.point(i, 1.0), [a.goal[0], a.goal[1], 0.0]) < 1e-12);
    }
    // closed loop: the straight reference stalls the ring in front of the obstacle, the
    // map path brings every agent home with room to spare
    let m_straight = run(&s, &straight, Plant::World, None, None).unwrap().episode_metrics.unwrap();
    let m_map = run(&s, &map, Plant::World, None, None).unwrap().episode_metrics.unwrap();
    assert!(m_straight.deadlock && !m_straight.all_goals_reached, "{m_straight}");
    assert!(m_map.all_goals_reached && !m_map.deadlock, "{m_map}");
    for kind in [&m_map.totals.collision, &m_map.totals.connectivity, &m_map.totals.obstacle] {
        assert!(kind.min > 0.1 && kind.hard_violating_substeps == 0, "{m_map}");
    }
}
