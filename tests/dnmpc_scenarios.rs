//! The reference policy solves every shipped 3D scenario (VMAS-style): the DNMPC with
//! `configs/controllers/rigid3d_dnmpc.json`, in closed loop with the Rapier world for
//! the scenario's whole episode, reaches every goal with zero hard violations of any
//! kind at substep resolution and never exceeds its input bound; with a `speed_limit` its
//! bodies also keep ‖ṗ‖ ≤ v̄.

use std::path::Path;

use swarmpc::mpc::ControllerConfig;
use swarmpc::rollout::{run, Plant};
use swarmpc::safety::Kind;
use swarmpc::Scenario;

fn solves(scenario_file: &str) {
    let scenario = Scenario::from_path(&Path::new("configs/scenarios").join(scenario_file)).unwrap();
    let cfg = ControllerConfig::from_path(Path::new("configs/controllers/rigid3d_dnmpc.json")).unwrap();
    let log = run(&scenario, &cfg, Plant::World, None, None).unwrap();
    let m = log.episode_metrics.as_ref().unwrap();
    assert!(m.all_goals_reached, "{scenario_file}: {m}");
    for kind in [Kind::Boundary, Kind::Collision, Kind::Connectivity, Kind::Obstacle, Kind::Singularity] {
        let total = m.totals.get(kind);
        assert_eq!(total.hard_violating_substeps, 0, "{scenario_file} {}: {total:?}", kind.name());
    }
    for (k, u) in log.inputs.iter().enumerate() {
        for (i, a) in u.chunks(6).enumerate() {
            let norm = a.iter().map(|x| x * x).sum::<f64>().sqrt();
            let ubar = scenario.agents[i].input_bound;
            assert!(norm <= ubar + 1e-9, "{scenario_file}: step {k} agent {i}: |u| = {norm} > {ubar}");
        }
    }
}

#[test]
fn dnmpc_solves_rigid3d_swap4() {
    solves("rigid3d_swap4.json");
}

#[test]
fn dnmpc_solves_rigid3d_gravity_ring8() {
    solves("rigid3d_gravity_ring8.json");
}

/// The largest ‖ṗ‖ of any agent in any logged state.
fn top_speed(states: &[Vec<f64>]) -> f64 {
    states
        .iter()
        .flat_map(|z| z.chunks(12))
        .map(|a| (a[6] * a[6] + a[7] * a[7] + a[8] * a[8]).sqrt())
        .fold(0.0, f64::max)
}

#[test]
fn a_speed_limit_bounds_the_rigid_bodies_velocity_and_keeps_the_swap_safe() {
    let scenario = Scenario::from_path(Path::new("configs/scenarios/rigid3d_swap4.json")).unwrap();
    let path = Path::new("configs/controllers/rigid3d_dnmpc.json");
    let free = run(&scenario, &ControllerConfig::from_path(path).unwrap(), Plant::World, None, None).unwrap();
    let limit = 2.0;
    // without the limit the swap runs faster than it (4.9 m/s), so the bound below can fail
    assert!(top_speed(&free.states) > 2.0 * limit, "{}", top_speed(&free.states));
    let mut value: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    value["speed_limit"] = serde_json::json!(limit);
    let cfg = ControllerConfig::from_value(&value).unwrap();
    let log = run(&scenario, &cfg, Plant::World, None, None).unwrap();
    // the plans keep ‖ṗ‖ ≤ v̄ (a soft cone, penalised like Z_i); two bodies are 10 % lighter
    // than the model and w is bounded by 0.05, so within one interval (h = 0.05 s, ū = 10 N,
    // m = 2 kg) the world's speed exceeds the plan's by at most (ū/(0.9 m) − ū/m + w̄)·h
    let top = top_speed(&log.states);
    assert!(top <= limit + (10.0 / 1.8 - 10.0 / 2.0 + 0.05) * 0.05, "{top}");
    let m = log.episode_metrics.as_ref().unwrap();
    assert!(m.all_goals_reached, "{m}");
    for kind in [Kind::Boundary, Kind::Collision, Kind::Connectivity, Kind::Obstacle, Kind::Singularity] {
        assert_eq!(m.totals.get(kind).hard_violating_substeps, 0, "{}", kind.name());
    }
}
