//! `solver.safety_intervals`: the safe-application rule judging the iterate and ũ over k
//! sampling intervals before the one-interval rule, on the paper scenario in a solve
//! order other than the paper's, judged by the world at substep resolution.

mod common;

use swarmpc::mpc::ControllerConfig;
use swarmpc::rollout::{run, Plant};
use swarmpc::safety::Kind;

/// The paper controller with the sequential `order` and `solver` keys from `solver`.
fn paper_with(order: [usize; 3], solver: serde_json::Value) -> ControllerConfig {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/controllers/paper_dnmpc.json");
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
    v["flow"] = serde_json::json!({"mode": "sequential", "order": order});
    for (k, x) in solver.as_object().unwrap() {
        v["solver"][k] = x.clone();
    }
    ControllerConfig::from_value(&v).unwrap()
}

fn hard_substeps(cfg: &ControllerConfig) -> (bool, u64) {
    let log = run(&common::paper_scenario(10.0), cfg, Plant::World, Some(100), None).unwrap();
    let m = log.episode_metrics.as_ref().unwrap();
    let hard = [Kind::Boundary, Kind::Collision, Kind::Connectivity, Kind::Obstacle]
        .iter()
        .map(|&k| m.totals.get(k).hard_violating_substeps)
        .sum();
    (m.all_goals_reached, hard)
}

#[test]
fn safety_intervals_parse_with_their_default_and_range() {
    let c = paper_with([2, 0, 1], serde_json::json!({}));
    assert_eq!(c.solver.safety_intervals, 2);
    let two = paper_with([2, 0, 1], serde_json::json!({"safety_intervals": 2}));
    assert_eq!(two.solver.safety_intervals, 2);
    assert_eq!(ControllerConfig::from_value(&two.to_json()).unwrap().solver.safety_intervals, 2);
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/controllers/paper_dnmpc.json");
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
    for bad in [serde_json::json!(0), serde_json::json!(101), serde_json::json!(1.5), serde_json::json!("all")] {
        v["solver"]["safety_intervals"] = bad.clone();
        let err = ControllerConfig::from_value(&v).unwrap_err().to_string();
        assert!(err.contains("solver.safety_intervals"), "{bad}: {err}");
    }
}

/// In the order [1, 2, 0] the one-interval rule (k = 1) applies plans whose later
/// intervals leave Z_i, and the run ends with hard violations and no goal reached; looking
/// two intervals ahead (the default), the same scenario reaches every goal without a hard
/// violation. The paper's order [2, 0, 1] succeeds either way.
#[test]
fn looking_two_intervals_ahead_keeps_the_order_120_safe() {
    let one = hard_substeps(&paper_with([1, 2, 0], serde_json::json!({"safety_intervals": 1})));
    assert!(!one.0 && one.1 > 0, "{one:?}");
    let two = hard_substeps(&paper_with([1, 2, 0], serde_json::json!({})));
    assert_eq!(two, (true, 0));
    for k in [1, 2] {
        let paper = hard_substeps(&paper_with([2, 0, 1], serde_json::json!({"safety_intervals": k})));
        assert_eq!(paper, (true, 0), "k = {k}");
    }
}
