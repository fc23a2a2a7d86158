//! Shared builders for the integration tests.
#![allow(dead_code, reason = "each test binary uses its own subset of these builders")]

use serde_json::{json, Value};
use swarmpc::mpc::{design_agent, ControllerConfig, DnmpcController};
use swarmpc::rollout::ideal_local_view;
use swarmpc::world::LocalView;
use swarmpc::Scenario;

/// The shipped controller config `configs/controllers/<name>` as JSON.
pub fn shipped_controller(name: &str) -> Value {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/controllers").join(name);
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// Two rigid-body agents far apart in a big workspace, no obstacles, no disturbance.
pub fn two_rigid_bodies() -> Value {
    json!({
        "workspace": {"center": [0, 0, 0], "radius": 20.0},
        "agents": [
            {"name": "a", "radius": 0.5, "sensing_range": 30.0, "detection_range": 4.0, "input_bound": 10.0,
             "dynamics": {"model": "rigid_body", "mass": 2.0, "inertia": [0.2, 0.3, 0.4]},
             "initial": [-5, 0, 0, 0, 0, 0], "goal": [5, 0, 0, 0, 0, 0]},
            {"name": "b", "radius": 0.5, "sensing_range": 30.0, "detection_range": 4.0, "input_bound": 10.0,
             "dynamics": {"model": "rigid_body", "mass": 2.0, "inertia": [0.2, 0.3, 0.4]},
             "initial": [5, 5, 0, 0, 0, 0], "goal": [-5, 5, 0, 0, 0, 0]}
        ],
        "timing": {"control_period": 0.1, "substeps": 10}
    })
}

pub fn two_unicycles() -> Value {
    json!({
        "workspace": {"center": [0, 0, 0], "radius": 20.0},
        "agents": [
            {"name": "a", "radius": 0.5, "sensing_range": 30.0, "detection_range": 4.0, "input_bound": 20.0,
             "dynamics": {"model": "unicycle"}, "initial": [-5, 0, 0.3], "goal": [5, 0, 0]},
            {"name": "b", "radius": 0.5, "sensing_range": 30.0, "detection_range": 4.0, "input_bound": 20.0,
             "dynamics": {"model": "unicycle"}, "initial": [5, 5, 0], "goal": [-5, 5, 0]}
        ],
        "timing": {"control_period": 0.1, "substeps": 10}
    })
}

pub fn scenario(v: &Value) -> Scenario {
    Scenario::from_value(v).unwrap_or_else(|e| panic!("test scenario invalid: {e}"))
}

pub fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// The shipped paper scenario (configs/scenarios/paper_unicycle.json) with its episode
/// length set to `duration` seconds.
pub fn paper_scenario(duration: f64) -> Scenario {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/scenarios/paper_unicycle.json");
    let mut s = Scenario::from_path(&p).unwrap_or_else(|e| panic!("{e}"));
    s.episode.duration = duration;
    s
}

/// Agent i's controller for `cfg`, designed for `scenario`.
pub fn controller(cfg: &ControllerConfig, scenario: &Scenario, i: usize) -> DnmpcController {
    let design = design_agent(cfg, scenario, i).unwrap();
    DnmpcController::new(cfg, scenario.agents[i].dynamics.clone(), design).unwrap()
}

/// Agent i's ideal local view of the scenario's initial states at t = 0.
pub fn first_view(scenario: &Scenario, i: usize) -> LocalView {
    let states: Vec<Vec<f64>> = scenario.agents.iter().map(|a| a.initial.clone()).collect();
    let mut seen = vec![false; scenario.obstacles.len()];
    ideal_local_view(scenario, &states, i, 0.0, &mut seen)
}
