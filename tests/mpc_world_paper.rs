//! The DNMPC in closed loop with the Rapier world on the paper's section 5 scenario;
//! the world's substep safety metrics are the judge.

use swarmpc::mpc::closed_loop::run;
use swarmpc::mpc::ControllerConfig;
use swarmpc::Scenario;

fn paper() -> Scenario {
    let agent = |name: &str, y: f64| {
        format!(
            r#"{{"name": "{name}", "radius": 0.5, "sensing_range": 2.0, "detection_range": 4.0, "dynamics": {{"model": "unicycle"}},
             "input_bound": 11.313708498984761, "initial": [-6.0, {y}, 0.0], "goal": [6.0, {y}, 0.0]}}"#
        )
    };
    Scenario::from_json_str(&format!(
        r#"{{"name": "paper_section5", "workspace": {{"center": [0.0, 3.5, 0.0], "radius": 20.0}},
        "obstacles": [{{"center": [0.0, 2.0], "radius": 1.0}}, {{"center": [0.0, 5.5], "radius": 1.0}}],
        "agents": [{}, {}, {}], "neighbours": [[1, 2], [0], [0]], "epsilon": 0.01,
        "disturbance": {{"model": "sinusoidal", "amplitude": 0.1, "frequency": 2.0, "direction": [1.0, 1.0, 1.0]}},
        "timing": {{"control_period": 0.1, "substeps": 10}}}}"#,
        agent("agent_1", 3.5),
        agent("agent_2", 2.3),
        agent("agent_3", 4.7)
    ))
    .unwrap()
}

/// The authors' variant (inter-agent constraints on the first 2 stages) reaches every
/// goal with zero hard violations at substep resolution.
#[test]
fn authors_variant_reaches_all_goals_in_the_world_without_hard_violations() {
    let cfg = ControllerConfig::from_path(std::path::Path::new("configs/controllers/paper_dnmpc_authors_code.json")).unwrap();
    let log = run(&paper(), &cfg, Some(60), None).unwrap();
    let m = &log.episode_metrics;
    assert_eq!(m["all_goals_reached"], true, "{m}");
    for kind in ["boundary", "collision", "connectivity", "obstacle"] {
        assert_eq!(m["totals"][kind]["hard_violating_substeps"], 0, "{kind}: {}", m["totals"][kind]);
    }
    let ubar = 8.0 * 2f64.sqrt();
    for u in &log.inputs {
        for a in u.chunks(2) {
            assert!((a[0] * a[0] + a[1] * a[1]).sqrt() <= ubar + 1e-9);
        }
    }
    assert!(log.to_json()["diagnostics"][0]["reports"].is_array());
}
