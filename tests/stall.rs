//! Stall detection (`world::stall`): an agent off its goal that moves less than 0.1 r_i
//! over 2 s is stalled, whether it stands still or oscillates in place; an agent that
//! drives towards its goal, detours, or waits at its goal is not; an episode whose every
//! off-goal agent is stalled ends in deadlock, and the counts reach the episode metrics.

mod common;

use common::*;
use serde_json::json;
use swarmpc::world::stall::STALL_WINDOW;
use swarmpc::world::World;

/// Three unicycles, h = 0.1 s: `still` (off its goal), `driver` (heading at its goal
/// 20 m away) and `home` (starting on its goal).
fn world() -> World {
    let v = json!({
        "workspace": {"center": [0, 0, 0], "radius": 40.0},
        "agents": [
            {"name": "still", "radius": 0.5, "sensing_range": 30.0, "detection_range": 4.0, "input_bound": 20.0,
             "dynamics": {"model": "unicycle"}, "initial": [-5, 10, 0], "goal": [5, 10, 0]},
            {"name": "driver", "radius": 0.5, "sensing_range": 30.0, "detection_range": 4.0, "input_bound": 20.0,
             "dynamics": {"model": "unicycle"}, "initial": [-10, 0, 0], "goal": [10, 0, 0]},
            {"name": "home", "radius": 0.5, "sensing_range": 30.0, "detection_range": 4.0, "input_bound": 20.0,
             "dynamics": {"model": "unicycle"}, "initial": [0, -10, 0], "goal": [0, -10, 0]}
        ],
        "timing": {"control_period": 0.1, "substeps": 10},
        "episode": {"duration": 10.0}
    });
    World::new(scenario(&v))
}

#[test]
fn a_still_or_oscillating_agent_off_its_goal_is_stalled_after_the_window() {
    let mut w = world();
    let window = (STALL_WINDOW / 0.1).round() as usize;
    for k in 0..40 {
        // `still` oscillates: 0.2 m/s forward and back, 0.5 s each (net motion over 2 s: 0)
        let v_still = if (k / 5) % 2 == 0 { 0.2 } else { -0.2 };
        w.step(&[v_still, 0.0, 1.0, 0.0, 0.0, 0.0]).unwrap();
        let stalled = w.stalled().to_vec();
        if k + 1 < window {
            assert_eq!(stalled, [false, false, false], "no stall before the window is full (step {k})");
        } else {
            assert_eq!(stalled, [true, false, false], "step {k}");
        }
    }
    let m = w.episode_metrics();
    assert!(m.agents[0].stalled && !m.agents[1].stalled && !m.agents[2].stalled);
    assert_eq!(m.stalled_agents, 1);
    // `driver` is off its goal and moving: not a deadlock
    assert!(!m.deadlock);
    assert_eq!(m.agents[0].first_stall_time, Some(window as f64 * 0.1));
    let stalled_steps = 40 - window + 1;
    assert!((m.agents[0].stall_time - stalled_steps as f64 * 0.1).abs() < 1e-9, "{}", m.agents[0].stall_time);
    assert_eq!(m.agents[1].first_stall_time, None);
    assert_eq!(m.agents[2].stall_time, 0.0);
}

#[test]
fn every_off_goal_agent_stalled_is_a_deadlock_and_moving_again_ends_the_stall() {
    let mut w = world();
    for _ in 0..30 {
        w.step(&[0.0; 6]).unwrap();
    }
    let m = w.episode_metrics();
    assert_eq!(m.stalled_agents, 2, "`still` and `driver` stand off their goals; `home` is on it");
    assert!(m.deadlock);
    let json = m.to_json();
    assert_eq!(json["deadlock"], json!(true));
    assert_eq!(json["agents"][1]["stalled"], json!(true));
    // `driver` drives at 1 m/s: after one step it is no longer stalled
    w.step(&[0.0, 0.0, 1.0, 0.0, 0.0, 0.0]).unwrap();
    assert_eq!(w.stalled(), [true, false, false]);
    let m = w.episode_metrics();
    assert!(!m.deadlock);
    assert!(m.agents[1].first_stall_time.is_some() && m.agents[1].stall_time > 0.0);
    // the record a batch takes out at an episode's end carries the same stall status
    let record = w.take_episode();
    assert_eq!(record.metrics().agents[1].stall_time, m.agents[1].stall_time);
    assert_eq!(record.metrics().stalled_agents, 1);
    w.reset(None);
    assert_eq!(w.episode_metrics().stalled_agents, 0);
    assert_eq!(w.episode_metrics().agents[0].stall_time, 0.0);
}
