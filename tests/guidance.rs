//! Goal guidance (`guidance.mode = "visibility"`): off by default and in the shipped
//! controllers; with it on, an agent whose straight line to its goal is blocked by an
//! obstacle it has reconstructed steers for a point on the shortest path around it, and
//! a pair of unicycles that stalls for good in front of an obstacle without it reaches
//! its goals.

mod common;

use common::*;
use serde_json::{json, Value};
use swarmpc::mpc::config::Guidance;
use swarmpc::mpc::guidance::Guide;
use swarmpc::mpc::ControllerConfig;
use swarmpc::rollout::{run, Plant};
use swarmpc::world::ReconstructedObstacle;

fn with_guidance(mut v: Value) -> ControllerConfig {
    v["guidance"] = json!({"mode": "visibility"});
    ControllerConfig::from_value(&v).unwrap()
}

/// A unicycle 10 m from its goal with an obstacle of radius 0.8 m centred on the line,
/// and its neighbour 1.2 m beside it (d = 2 m), whose line passes 0.4 m from the
/// obstacle's surface: without guidance the pair stops in front of it for good.
fn one_blocked() -> swarmpc::Scenario {
    scenario(&json!({
        "workspace": {"center": [0, 0, 0], "radius": 20.0},
        "obstacles": [{"center": [0, 0, 0], "radius": 0.8}],
        "agents": [
            {"name": "a", "radius": 0.5, "sensing_range": 2.0, "detection_range": 4.0, "input_bound": 5.0,
             "dynamics": {"model": "unicycle"}, "initial": [-5, 0, 0], "goal": [5, 0, 0]},
            {"name": "b", "radius": 0.5, "sensing_range": 2.0, "detection_range": 4.0, "input_bound": 5.0,
             "dynamics": {"model": "unicycle"}, "initial": [-5, -1.2, 0], "goal": [5, -1.2, 0]}
        ],
        "timing": {"control_period": 0.1, "substeps": 10},
        "episode": {"duration": 20.0}
    }))
}

/// Agent 0's first view of `s` with the obstacle of `s` reconstructed exactly.
fn view_with_obstacle(s: &swarmpc::Scenario) -> swarmpc::world::LocalView {
    let mut v = first_view(s, 0);
    let o = &s.obstacles[0];
    v.obstacles =
        vec![ReconstructedObstacle { id: 0, center: o.center, radius: o.radius, n_points: 10, rms_residual: 0.0 }];
    v
}

#[test]
fn guidance_is_off_by_default_and_bad_settings_are_config_errors() {
    assert_eq!(ControllerConfig::paper().guidance, Guidance::Off);
    for name in ["paper_dnmpc.json", "unicycle_dnmpc.json", "rigid_body_dnmpc.json"] {
        assert_eq!(ControllerConfig::from_value(&shipped_controller(name)).unwrap().guidance, Guidance::Off, "{name}");
    }
    assert!(Guide::new(&Guidance::Off, &one_blocked()).is_none());
    let c = with_guidance(shipped_controller("unicycle_dnmpc.json"));
    assert_eq!(c.guidance, Guidance::Visibility { clearance: 0.2, lookahead: 1.5 });
    assert_eq!(ControllerConfig::from_value(&c.to_json()).unwrap().guidance, c.guidance);
    for (section, path) in [
        (json!({"mode": "potential"}), "guidance.mode"),
        (json!({"mode": "visibility", "lookahead": 0.0}), "guidance.lookahead"),
        (json!({"mode": "visibility", "clearance": -0.1}), "guidance.clearance"),
        (json!({"mode": "off", "lookahead": 1.0}), "guidance.lookahead"),
        (json!({"mode": "visibility", "side": "left"}), "guidance.side"),
    ] {
        let mut v = shipped_controller("unicycle_dnmpc.json");
        v["guidance"] = section.clone();
        let err = ControllerConfig::from_value(&v).unwrap_err();
        assert!(err.issues().iter().any(|i| i.path == path), "{section}: {err:?}");
    }
}

#[test]
fn the_target_lies_on_the_shortest_path_around_the_grown_obstacle() {
    let s = one_blocked();
    let cfg = with_guidance(shipped_controller("unicycle_dnmpc.json"));
    let g = Guide::new(&cfg.guidance, &s).unwrap();
    // nothing reconstructed yet: the agent keeps its goal
    assert!(g.target(&first_view(&s, 0)).is_none());
    let v = view_with_obstacle(&s);
    let (t, heading) = g.target(&v).expect("the line to the goal is blocked");
    // 1.5 m along the first edge, which runs from (-5, 0) to a vertex of the octagon
    // around the ball grown to R = 0.8 + 0.5 + 0.2 = 1.5 m
    let (dx, dy) = (t[0] + 5.0, t[1]);
    assert!(((dx * dx + dy * dy).sqrt() - 1.5).abs() < 1e-9, "{t:?}");
    // both ways around are equally long: the shared convention passes the obstacle
    // counter-clockwise, i.e. below it when heading along +x
    assert!(dy < -0.1, "the target turns off the blocked line, to the right: {t:?}");
    assert!((heading - dy.atan2(dx)).abs() < 1e-12);
    // the edge's line passes outside the grown ball: its distance from the centre
    let dist_line = (dx * 0.0 - dy * -5.0).abs() / (dx * dx + dy * dy).sqrt();
    assert!(dist_line > 1.5, "the edge cuts the grown ball: {dist_line}");
    // a goal with a clear line keeps the agent's own goal
    let mut clear = v.clone();
    clear.goal[1] = 3.0;
    clear.state[1] = 3.0;
    assert!(g.target(&clear).is_none());
    // the goal right behind the obstacle, within the look-ahead along the path: the
    // target is a point of the path before it, in clear sight (the line from the agent
    // passes outside the grown ball), below the obstacle
    let mut near = v.clone();
    near.state[0] = -1.6;
    near.goal[0] = 1.6;
    let (q, _) = g.target(&near).expect("blocked");
    let (ex, ey) = (q[0] + 1.6, q[1]);
    let l2 = ex * ex + ey * ey;
    assert!(l2.sqrt() <= 1.5 + 1e-9 && q[1] < -0.1, "{q:?}");
    let t_close = ((1.6 * ex) / l2).clamp(0.0, 1.0);
    let (cx, cy) = (-1.6 + ex * t_close, ey * t_close);
    assert!((cx * cx + cy * cy).sqrt() > 1.5, "the line to {q:?} cuts the grown ball");
    // an agent already inside its grown ball (0.2 m of clearance left) steers along a
    // line that does not come closer to the obstacle's centre than it is
    let mut pressed = v.clone();
    pressed.state[..2].copy_from_slice(&[-1.0, 0.9]);
    let (q, _) = g.target(&pressed).expect("blocked");
    let (ex, ey) = (q[0] + 1.0, q[1] - 0.9);
    let t_close = ((ex - 0.9 * ey) / (ex * ex + ey * ey)).clamp(0.0, 1.0);
    let (cx, cy) = (-1.0 + ex * t_close, 0.9 + ey * t_close);
    assert!((cx * cx + cy * cy).sqrt() >= (1.0f64 + 0.81).sqrt() * (1.0 - 1e-6), "{q:?}");
    // a planar agent ignores an obstacle that does not cut its plane
    let mut above = v.clone();
    above.obstacles[0].center[2] = 0.9;
    assert!(g.target(&above).is_none());
}

#[test]
fn unicycles_that_stall_in_front_of_an_obstacle_reach_their_goals_with_guidance() {
    let s = one_blocked();
    let off = ControllerConfig::from_value(&shipped_controller("unicycle_dnmpc.json")).unwrap();
    let on = with_guidance(shipped_controller("unicycle_dnmpc.json"));
    let log_off = run(&s, &off, Plant::World, None, None).unwrap();
    let log_on = run(&s, &on, Plant::World, None, None).unwrap();
    let (m_off, m_on) = (log_off.episode_metrics.unwrap(), log_on.episode_metrics.unwrap());
    assert!(m_off.deadlock && !m_off.all_goals_reached, "{m_off}");
    assert!(log_off.diagnostics.iter().all(|d| d.guided.iter().all(|&x| !x)));
    assert!(log_on.diagnostics.iter().any(|d| d.guided[0]));
    assert!(m_on.all_goals_reached && !m_on.deadlock, "{m_on}");
    for kind in [&m_on.totals.obstacle, &m_on.totals.collision, &m_on.totals.connectivity] {
        assert!(kind.min > 0.0 && kind.hard_violating_substeps == 0, "{m_on}");
    }
}

#[test]
fn a_rigid_body_steers_around_a_sphere_on_its_line_in_3d() {
    let mut v = two_rigid_bodies();
    v["obstacles"] = json!([{"center": [0, 0, 0], "radius": 0.8}]);
    let s = scenario(&v);
    let cfg = with_guidance(shipped_controller("rigid_body_dnmpc.json"));
    let g = Guide::new(&cfg.guidance, &s).unwrap();
    let view = view_with_obstacle(&s);
    let (t, _) = g.target(&view).expect("the line to the goal is blocked");
    // within the look-ahead, off the blocked axis, on a line from (-5, 0, 0) that passes
    // outside the sphere grown to R = 0.8 + 0.5 + 0.2 = 1.5 m
    let e = [t[0] + 5.0, t[1], t[2]];
    let len = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
    assert!(len <= 1.5 + 1e-9 && (t[1] * t[1] + t[2] * t[2]).sqrt() > 0.1, "{t:?}");
    let along = (5.0 * e[0] / (len * len)).clamp(0.0, 1.0);
    let q = [-5.0 + e[0] * along, e[1] * along, e[2] * along];
    assert!((q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt() > 1.5, "the line to {t:?} cuts the grown ball");
    // the agent 2 m above the sphere's top sees its goal over it: no guidance
    let mut over = view.clone();
    over.state[2] = 2.0;
    over.goal[2] = 2.0;
    assert!(g.target(&over).is_none());
}
