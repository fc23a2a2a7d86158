//! The controller's `shield`: every applied input through the one-step safety filter of
//! the agent's own measured view, whatever plans the agent holds of the others.

mod common;

use serde_json::{json, Value};
use swarmpc::config::{ConfigError, Scenario};
use swarmpc::mpc::ControllerConfig;
use swarmpc::rollout::{run, Plant, RunLog};
use swarmpc::safety::Kind;

/// The shipped controller `name` with the top-level keys of `patch` replaced.
fn shipped_with(name: &str, patch: Value) -> Result<ControllerConfig, ConfigError> {
    let mut v = common::shipped_controller(&format!("{name}_dnmpc.json"));
    for (k, x) in patch.as_object().unwrap() {
        v[k] = x.clone();
    }
    ControllerConfig::from_value(&v)
}

fn issue_paths(r: Result<ControllerConfig, ConfigError>) -> Vec<String> {
    r.unwrap_err().issues().into_iter().map(|i| i.path).collect()
}

fn hard(log: &RunLog) -> [u64; 4] {
    let m = log.episode_metrics.as_ref().unwrap();
    [Kind::Collision, Kind::Connectivity, Kind::Obstacle, Kind::Boundary]
        .map(|k| m.totals.get(k).hard_violating_substeps)
}

/// The `delay2_0` case of the `paper_perturbations` suite (seed 0): the paper scenario
/// under w = 0.0578 sin(2t + 3.315)[1, 1, 1] (the certified bound in norm), every plan
/// arriving two steps late.
fn delay2_0() -> Scenario {
    let mut sc = common::paper_scenario(10.0);
    let swarmpc::config::Disturbance::Sinusoidal { amplitude, phase, .. } = &mut sc.disturbance else {
        panic!("the paper scenario's disturbance is sinusoidal");
    };
    *amplitude = 0.057_772_551_929_104_38;
    *phase = 3.315_125_736_729_413;
    sc
}

#[test]
fn the_shield_is_off_by_default_and_its_options_are_validated_at_their_paths() {
    assert!(ControllerConfig::paper().shield.is_none());
    assert!(shipped_with("paper_guided", json!({})).unwrap().shield.is_none());
    assert!(shipped_with("paper_guided", json!({"shield": null})).unwrap().shield.is_none());
    let on = shipped_with("paper_guided", json!({"shield": {}})).unwrap();
    let o = on.shield.clone().expect("an object turns the shield on");
    // a shield vetoes: no soft barriers unless asked for; the filter's other defaults
    assert!(!o.soft_barriers && o.robust_disturbance && o.hard_margin == 1e-6);
    let soft = shipped_with("paper_guided", json!({"shield": {"soft_barriers": true, "hard_margin": 0.01}})).unwrap();
    assert!(soft.shield.as_ref().is_some_and(|o| o.soft_barriers && o.hard_margin == 0.01));
    // the round trip keeps it, and a config without it writes none
    let back = ControllerConfig::from_value(&on.to_json()).unwrap();
    assert_eq!(back.shield, on.shield);
    assert!(ControllerConfig::paper().to_json().get("shield").is_none());
    let bad =
        issue_paths(shipped_with("paper_guided", json!({"shield": {"hard_margin": -1, "reserve": 0.5, "gian": 2}})));
    for want in ["shield.hard_margin", "shield.reserve", "shield.gian"] {
        assert!(bad.iter().any(|p| p == want), "{want} not in {bad:?}");
    }
    assert_eq!(issue_paths(shipped_with("paper_guided", json!({"shield": true}))), vec!["shield".to_string()]);
}

/// With plans two steps old the planner alone collides (agents 1 and 2, 4 substeps);
/// shielded, the same run has no hard violation of any kind, every input the shield kept
/// is the solve's own, and each report says what the shield did.
#[test]
fn the_shield_removes_the_collision_of_plans_two_steps_late() {
    let sc = delay2_0();
    let delayed = json!({"communication": {"delay_steps": 2, "drop_probability": 0.0, "seed": 0}});
    let plain = shipped_with("paper_guided", delayed.clone()).unwrap();
    let mut patch = delayed;
    patch["shield"] = json!({});
    let shielded = shipped_with("paper_guided", patch).unwrap();
    let a = run(&sc, &plain, Plant::World, Some(100), None).unwrap();
    assert!(hard(&a)[0] > 0, "the planner alone no longer collides here: {:?}", hard(&a));
    assert!(a.diagnostics.iter().all(|d| d.reports.iter().all(|r| r.shield.is_none())));
    let b = run(&sc, &shielded, Plant::World, Some(100), None).unwrap();
    assert_eq!(hard(&b), [0; 4]);
    let (mut kept, mut moved) = (0, 0);
    for (k, d) in b.diagnostics.iter().enumerate() {
        for r in &d.reports {
            let s = r.shield.as_ref().expect("every shielded solve reports");
            assert!(["nominal", "projected", "turned", "relaxed", "stop"].contains(&s.status), "{}", s.status);
            if s.status == "nominal" {
                assert_eq!(s.correction, 0.0);
                kept += 1;
            } else {
                assert!(s.correction > 0.0);
                moved += 1;
            }
            assert_eq!(s.safe, s.one_step_margin >= 0.0, "step {k}");
        }
    }
    assert!(kept > 0 && moved > 0, "kept {kept}, moved {moved}");
}

/// Deterministic: the same config and seed give the same shielded trajectory.
#[test]
fn shielded_runs_repeat_bit_for_bit() {
    let cfg = shipped_with("paper_guided", json!({"shield": {}})).unwrap();
    let sc = delay2_0();
    let a = run(&sc, &cfg, Plant::World, Some(30), Some(3)).unwrap();
    let b = run(&sc, &cfg, Plant::World, Some(30), Some(3)).unwrap();
    assert_eq!(a.states, b.states);
    assert_eq!(a.applied, b.applied);
}

/// In the concurrent flow nobody has another's input of this period, so every pair is
/// split: the paper scenario (and the suite's concurrent disturbance) runs shielded
/// without a hard violation, and every solve reports its shield.
#[test]
fn the_concurrent_flow_runs_shielded_without_a_hard_violation() {
    let cfg = shipped_with("paper_guided", json!({"flow": {"mode": "concurrent"}, "shield": {}})).unwrap();
    for sc in [common::paper_scenario(10.0), delay2_0()] {
        let log = run(&sc, &cfg, Plant::World, Some(100), None).unwrap();
        assert_eq!(hard(&log), [0; 4]);
        assert!(log.diagnostics.iter().all(|d| d.reports.iter().all(|r| r.shield.is_some())));
    }
}
