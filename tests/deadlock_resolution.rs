//! The deadlock resolution (`deadlock.resolution = "rotate_goal"`): off by default and in
//! the paper controller; a stalled agent gets a rotated intermediate goal for `hold`
//! seconds and its own goal back afterwards; in a head-on swap of two unicycles, which
//! stalls for good without it, it lets both agents reach their goals.

mod common;

use common::*;
use serde_json::{json, Value};
use swarmpc::mpc::config::DeadlockResolution;
use swarmpc::mpc::deadlock::DeadlockResolver;
use swarmpc::mpc::ControllerConfig;
use swarmpc::rollout::{run, Plant};

/// The controller `v` with the resolution on at its defaults.
fn with_resolution(mut v: Value) -> ControllerConfig {
    v["deadlock"] = json!({"resolution": "rotate_goal"});
    ControllerConfig::from_value(&v).unwrap()
}

/// Two neighbouring unicycles 1.2 m apart (d = 2 m) with an obstacle centred between
/// their straight lines to the goals: to keep connectivity both must pass on one side,
/// and the symmetric SCP stops both in front of it.
fn blocked() -> swarmpc::Scenario {
    scenario(&json!({
        "workspace": {"center": [0, 0, 0], "radius": 20.0},
        "obstacles": [{"center": [0, 0, 0], "radius": 0.8}],
        "agents": [
            {"name": "a", "radius": 0.5, "sensing_range": 2.0, "detection_range": 4.0, "input_bound": 5.0,
             "dynamics": {"model": "unicycle"}, "initial": [-5, 0.6, 0], "goal": [5, 0.6, 0]},
            {"name": "b", "radius": 0.5, "sensing_range": 2.0, "detection_range": 4.0, "input_bound": 5.0,
             "dynamics": {"model": "unicycle"}, "initial": [-5, -0.6, 0], "goal": [5, -0.6, 0]}
        ],
        "timing": {"control_period": 0.1, "substeps": 10},
        "episode": {"duration": 30.0}
    }))
}

#[test]
fn resolution_is_off_by_default_and_in_the_paper_controller() {
    assert_eq!(ControllerConfig::paper().deadlock, DeadlockResolution::Off);
    let mut v = shipped_controller("paper_dnmpc.json");
    v.as_object_mut().unwrap().remove("deadlock");
    assert_eq!(ControllerConfig::from_value(&v).unwrap().deadlock, DeadlockResolution::Off);
    assert!(DeadlockResolver::new(&DeadlockResolution::Off, &blocked()).is_none());
    // the round trip keeps the settings
    let c = with_resolution(shipped_controller("unicycle_dnmpc.json"));
    assert_eq!(ControllerConfig::from_value(&c.to_json()).unwrap().deadlock, c.deadlock);
}

#[test]
fn bad_settings_are_config_errors_at_their_field() {
    for (section, path) in [
        (json!({"resolution": "wiggle"}), "deadlock.resolution"),
        (json!({"resolution": "rotate_goal", "angle": 4.0}), "deadlock.angle"),
        (json!({"resolution": "rotate_goal", "window": 0.0}), "deadlock.window"),
        (json!({"resolution": "off", "hold": 1.0}), "deadlock.hold"),
        (json!({"resolution": "rotate_goal", "speed": 1.0}), "deadlock.speed"),
        (json!({"resolution": "rotate_goal", "yield": 1}), "deadlock.yield"),
        (json!({"resolution": "off", "yield": true}), "deadlock.yield"),
    ] {
        let mut v = shipped_controller("unicycle_dnmpc.json");
        v["deadlock"] = section.clone();
        let err = ControllerConfig::from_value(&v).unwrap_err();
        assert!(err.issues().iter().any(|i| i.path == path), "{section}: {err:?}");
    }
}

#[test]
fn a_stalled_agent_steers_to_the_rotated_goal_for_the_hold_time() {
    let s = blocked();
    let cfg = with_resolution(shipped_controller("unicycle_dnmpc.json"));
    let mut r = DeadlockResolver::new(&cfg.deadlock, &s).unwrap();
    let mut view = first_view(&s, 0);
    assert_eq!(
        cfg.deadlock,
        DeadlockResolution::RotateGoal {
            window: 2.0,
            displacement: 0.1,
            angle: 2.0,
            distance: 2.0,
            hold: 3.0,
            yield_parked: false
        }
    );
    // standing still at (-5, 0.6), 10 m from the goal: no detour before the 2 s window
    let mut first = None;
    for k in 0..=60 {
        view.time = k as f64 * 0.1;
        if let Some(v) = r.view_for(&view) {
            first.get_or_insert((view.time, v.goal.clone()));
        } else if first.is_some() {
            // the detour ended after `hold`, and a fresh window must pass before the next
            assert!(view.time >= 2.0 + 3.0 - 1e-9, "detour ended early at {}", view.time);
            break;
        }
    }
    let (t, goal) = first.expect("a detour started");
    assert!((t - 2.0).abs() < 1e-9, "detour at {t}");
    // the direction to the goal (+x) rotated by 2 rad, 2 m out, the heading along it
    assert!((goal[0] - (-5.0 + 2.0 * 2.0f64.cos())).abs() < 1e-12, "{goal:?}");
    assert!((goal[1] - (0.6 + 2.0 * 2.0f64.sin())).abs() < 1e-12, "{goal:?}");
    assert!((goal[2] - 2.0).abs() < 1e-12, "{goal:?}");
    assert_eq!(r.detours[0], 1);
    // an agent on its goal never detours
    let mut at_goal = first_view(&s, 1);
    at_goal.state[..2].copy_from_slice(&at_goal.goal[..2]);
    for k in 0..60 {
        at_goal.time = k as f64 * 0.1;
        assert!(r.view_for(&at_goal).is_none());
    }
}

#[test]
fn a_blocked_pair_deadlocks_without_the_resolution_and_reaches_its_goals_with_it() {
    let s = blocked();
    let off = ControllerConfig::from_value(&shipped_controller("unicycle_dnmpc.json")).unwrap();
    let on = with_resolution(shipped_controller("unicycle_dnmpc.json"));
    let log_off = run(&s, &off, Plant::World, None, None).unwrap();
    let log_on = run(&s, &on, Plant::World, None, None).unwrap();
    let (m_off, m_on) = (log_off.episode_metrics.unwrap(), log_on.episode_metrics.unwrap());
    // off: both stop in front of the obstacle for good, which the metrics report
    assert!(m_off.deadlock && m_off.stalled_agents == 2 && !m_off.all_goals_reached);
    assert!(log_off.diagnostics.iter().all(|d| d.detour.iter().all(|&x| !x)));
    // on: detours, then both goals, no stall at the end, and no hard violation
    assert!(log_on.diagnostics.iter().any(|d| d.detour.iter().all(|&x| x)));
    assert!(m_on.all_goals_reached && !m_on.deadlock && m_on.stalled_agents == 0, "{m_on}");
    for kind in [&m_on.totals.collision, &m_on.totals.obstacle, &m_on.totals.connectivity] {
        assert!(kind.min > 0.0 && kind.hard_violating_substeps == 0, "{m_on}");
    }
}

#[test]
fn with_yield_an_agent_parked_on_its_goal_steps_aside_for_a_stalled_neighbour() {
    let s = blocked();
    let mut v = shipped_controller("unicycle_dnmpc.json");
    v["deadlock"] = json!({"resolution": "rotate_goal", "yield": true});
    let on = ControllerConfig::from_value(&v).unwrap();
    assert!(matches!(on.deadlock, DeadlockResolution::RotateGoal { yield_parked: true, .. }));
    assert_eq!(ControllerConfig::from_value(&on.to_json()).unwrap().deadlock, on.deadlock);
    let off = with_resolution(shipped_controller("unicycle_dnmpc.json"));
    // b parked on its goal (5, -0.6); a standing 0.1 m from it (surface gap), off its goal
    let mut b = first_view(&s, 1);
    b.state[..2].copy_from_slice(&[5.0, -0.6]);
    let mut a = first_view(&s, 0);
    a.state[..2].copy_from_slice(&[3.9, -0.6]);
    let sensed_a = b.sensed.iter_mut().find(|o| o.index == 0).expect("b senses its neighbour");
    sensed_a.position = [3.9, -0.6, 0.0];
    sensed_a.state[..2].copy_from_slice(&[3.9, -0.6]);
    for (cfg, yields) in [(&off, false), (&on, true)] {
        let mut r = DeadlockResolver::new(&cfg.deadlock, &s).unwrap();
        let mut steps = Vec::new();
        for k in 0..=65 {
            a.time = k as f64 * 0.1;
            b.time = a.time;
            r.view_for(&a);
            if let Some(y) = r.view_for(&b) {
                steps.push((b.time, y.goal.clone()));
            }
        }
        if !yields {
            assert!(steps.is_empty(), "a parked agent without `yield` keeps its goal");
            continue;
        }
        // from the step a is flagged stalled (the 2 s window) for `hold` = 3 s
        let (t0, goal) = steps[0].clone();
        assert!((t0 - 2.0).abs() < 1e-9, "yield at {t0}");
        assert!((steps[steps.len() - 1].0 - (2.0 + 3.0 - 0.1)).abs() < 1e-9, "{:?}", steps.last());
        assert_eq!(steps.len(), 30);
        // r_a + r_b = 1 m sideways: from a to b is +x, turned counter-clockwise is +y
        assert!((goal[0] - 5.0).abs() < 1e-12 && (goal[1] - 0.4).abs() < 1e-12, "{goal:?}");
        assert!((goal[2] - std::f64::consts::FRAC_PI_2).abs() < 1e-12, "{goal:?}");
        assert_eq!(r.detours[1], 1);
    }
}
