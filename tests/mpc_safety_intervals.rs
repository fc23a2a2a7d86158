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

#[test]
fn prefer_horizon_safe_is_a_boolean_off_by_default() {
    assert!(!paper_with([2, 0, 1], serde_json::json!({})).solver.prefer_horizon_safe);
    let on = paper_with([2, 0, 1], serde_json::json!({"prefer_horizon_safe": true}));
    assert!(on.solver.prefer_horizon_safe);
    assert!(ControllerConfig::from_value(&on.to_json()).unwrap().solver.prefer_horizon_safe);
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/controllers/paper_dnmpc.json");
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
    for bad in [serde_json::json!(1), serde_json::json!("yes"), serde_json::json!(null)] {
        v["solver"]["prefer_horizon_safe"] = bad.clone();
        let err = ControllerConfig::from_value(&v).unwrap_err().to_string();
        assert!(err.contains("solver.prefer_horizon_safe"), "{bad}: {err}");
    }
}

/// The paper scenario under w = 0.0289 sin(2t + π)[1, 1, 1] (the `phase4pi4_w0.5` case of
/// the `paper_perturbations` suite: half the certified bound in norm): with the two-interval
/// rule agents 1 and 2 collide (−0.011 m, a pair that was beyond sensing range 0.2 s
/// before); preferring the horizon-safe ũ to an iterate that leaves Z_i later in its
/// horizon, the run has no hard violation. On the unperturbed paper scenario the option
/// changes nothing.
#[test]
fn preferring_the_horizon_safe_candidate_removes_the_phase_pi_collision() {
    let mut sc = common::paper_scenario(10.0);
    if let swarmpc::config::Disturbance::Sinusoidal { amplitude, phase, .. } = &mut sc.disturbance {
        *amplitude = 0.028_886_275_964_552_19;
        #[allow(
            clippy::approx_constant,
            reason = "the suite's phase: π rounded to 11 decimals, as scripts/make_suites.py writes it"
        )]
        {
            *phase = 3.14159265359;
        }
    } else {
        panic!("the paper scenario's disturbance is sinusoidal");
    }
    let outcome = |solver: serde_json::Value, sc: &swarmpc::config::Scenario| {
        let log = run(sc, &paper_with([2, 0, 1], solver), Plant::World, Some(100), None).unwrap();
        let m = log.episode_metrics.as_ref().unwrap();
        let hard = |k: Kind| m.totals.get(k).hard_violating_substeps;
        (hard(Kind::Collision), hard(Kind::Connectivity) + hard(Kind::Obstacle) + hard(Kind::Boundary), log.applied)
    };
    let two = outcome(serde_json::json!({}), &sc);
    assert!(two.0 > 0, "the two-interval rule no longer collides here: {:?}", (two.0, two.1));
    let horizon = outcome(serde_json::json!({"prefer_horizon_safe": true}), &sc);
    assert_eq!((horizon.0, horizon.1), (0, 0));
    let paper = common::paper_scenario(10.0);
    assert_eq!(
        outcome(serde_json::json!({}), &paper).2,
        outcome(serde_json::json!({"prefer_horizon_safe": true}), &paper).2
    );
}
