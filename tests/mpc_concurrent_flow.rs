//! The concurrent flow with the plan-consistency constraint (`flow.consistency_bound`):
//! each agent's applied plan stays within δ of the plan it published one step earlier,
//! and the paper scenario in the concurrent flow, judged by the world at substep
//! resolution.

mod common;

use swarmpc::mpc::config::{FlowMode, DEFAULT_CONSISTENCY_BOUND};
use swarmpc::mpc::{ControllerConfig, DnmpcPolicy};
use swarmpc::rollout::{run, Plant};
use swarmpc::safety::Kind;
use swarmpc::world::World;

/// The paper controller with `flow` replaced by `flow` (JSON).
fn paper_with_flow(flow: serde_json::Value) -> ControllerConfig {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/controllers/paper_dnmpc.json");
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
    v["flow"] = flow;
    ControllerConfig::from_value(&v).unwrap()
}

#[test]
fn the_consistency_bound_defaults_on_where_every_plan_read_is_old() {
    let c = paper_with_flow(serde_json::json!({"mode": "concurrent"}));
    assert_eq!((c.flow.clone(), c.consistency_bound()), (FlowMode::Concurrent, Some(DEFAULT_CONSISTENCY_BOUND)));
    let off = paper_with_flow(serde_json::json!({"mode": "concurrent", "consistency_bound": null}));
    assert_eq!(off.consistency_bound(), None);
    let seq = paper_with_flow(serde_json::json!({"mode": "sequential", "order": [2, 0, 1]}));
    assert_eq!(seq.consistency_bound(), None);
    // delayed plans: in the sequential flow too, every plan an agent reads is old
    let mut delayed = seq.clone();
    delayed.communication.delay_steps = 1;
    assert_eq!(delayed.consistency_bound(), Some(DEFAULT_CONSISTENCY_BOUND));
    delayed.consistency_bound = swarmpc::mpc::config::ConsistencyBound::Off;
    assert_eq!(delayed.consistency_bound(), None);
    // the default follows the flow the config holds, also when the flow is set in code
    let mut switched = seq.clone();
    switched.flow = FlowMode::Concurrent;
    assert_eq!(switched.consistency_bound(), Some(DEFAULT_CONSISTENCY_BOUND));
    let mut back_to_seq = c.clone();
    back_to_seq.flow = FlowMode::Sequential { order: None };
    assert_eq!(back_to_seq.consistency_bound(), None);
    // an explicit choice stays in either flow
    let mut off_seq = off.clone();
    off_seq.flow = FlowMode::Sequential { order: None };
    assert_eq!((off.consistency_bound(), off_seq.consistency_bound()), (None, None));
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/controllers/paper_dnmpc.json");
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
    for bad in [serde_json::json!(0.0), serde_json::json!(-0.1), serde_json::json!(11.0), serde_json::json!("big")] {
        v["flow"] = serde_json::json!({"mode": "concurrent", "consistency_bound": bad});
        let err = ControllerConfig::from_value(&v).unwrap_err().to_string();
        assert!(err.contains("flow.consistency_bound"), "{err}");
    }
    // the JSON form reads back to the same config
    let back = ControllerConfig::from_value(&c.to_json()).unwrap();
    assert_eq!(back.consistency_bound, c.consistency_bound);
    let custom = paper_with_flow(serde_json::json!({"mode": "sequential", "consistency_bound": 0.2}));
    assert_eq!(ControllerConfig::from_value(&custom.to_json()).unwrap().consistency_bound(), Some(0.2));
    let back_off = ControllerConfig::from_value(&off.to_json()).unwrap();
    assert_eq!((back_off.consistency_bound, back_off.consistency_bound()), (off.consistency_bound, None));
}

/// Over `steps` control steps of the paper scenario in the concurrent flow with
/// `flow.consistency_penalty` = `penalty`: the largest distance between an agent's applied
/// plan and its previous published plan at the inter-sample points the two share (the
/// shift by one interval), the number of points compared, and the solves that fell back.
fn largest_plan_change(penalty: f64, steps: usize) -> (f64, usize, usize) {
    let s = common::paper_scenario(10.0);
    let cfg = paper_with_flow(serde_json::json!({"mode": "concurrent", "consistency_penalty": penalty}));
    let mut policy = DnmpcPolicy::new(&s, &cfg).unwrap();
    policy.reset(None);
    let mut world = World::new(s.clone());
    world.reset(None);
    let mut prev: Vec<Option<Vec<[f64; 3]>>> = vec![None; s.n_agents()];
    let (mut worst, mut checked, mut fallbacks): (f64, usize, usize) = (0.0, 0, 0);
    for _ in 0..steps {
        let views: Vec<_> = (0..s.n_agents()).map(|i| world.local_view(i)).collect();
        let (u, diag) = policy.act(&views).unwrap();
        fallbacks += diag.reports.iter().filter(|r| r.fallback != swarmpc::mpc::Fallback::None).count();
        let plans: Vec<Vec<[f64; 3]>> =
            policy.published_plans().into_iter().map(|p| p.unwrap().positions.clone()).collect();
        for (i, plan) in plans.iter().enumerate() {
            if let Some(old) = &prev[i] {
                let shift = 4; // intersample_points: one sampling interval
                for s in 1..plan.len() - shift {
                    worst = worst.max(swarmpc::geometry::dist(plan[s], old[s + shift]));
                    checked += 1;
                }
            }
        }
        prev = plans.into_iter().map(Some).collect();
        world.step(&u).unwrap();
    }
    (worst, checked, fallbacks)
}

/// In the concurrent flow on the paper scenario, with the consistency bound enforced (a
/// penalty of 1e5 per metre), every agent's applied plan stays within δ of its previous
/// published plan at every inter-sample point the two share, step after step, up to the
/// SCP's linearisation error (2 mm), and no solve falls back. (With the default penalty
/// of 10 the bound yields; `print_largest_plan_changes`, bench/RESULTS.md.)
#[test]
fn each_applied_plan_stays_within_the_bound_of_the_previous_published_plan() {
    let delta = DEFAULT_CONSISTENCY_BOUND;
    let (worst, checked, fallbacks) = largest_plan_change(1e5, 40);
    assert_eq!(fallbacks, 0);
    assert!(checked > 1000, "{checked}");
    assert!(worst <= delta + 2e-3, "{worst} > {delta}");
    // the bound is active: the plans do move by about δ
    assert!(worst > 0.5 * delta, "{worst}");
}

/// The largest plan change over the 10 s run for the penalties of bench/RESULTS.md:
/// `cargo test --release --test mpc_concurrent_flow -- --ignored --nocapture`.
#[test]
#[ignore = "prints the table's numbers; not an assertion"]
fn print_largest_plan_changes() {
    for penalty in [10.0, 30.0, 100.0, 1000.0, 1e5] {
        let (worst, checked, fallbacks) = largest_plan_change(penalty, 100);
        println!("consistency_penalty {penalty}: largest plan change {worst:.4} m over {checked} points, {fallbacks} fallbacks");
    }
}

/// The paper scenario (10 s) in the concurrent flow with the default consistency bound:
/// every goal reached, no hard violation of any kind at substep resolution.
#[test]
fn paper_scenario_in_the_concurrent_flow_has_no_hard_violations() {
    let cfg = paper_with_flow(serde_json::json!({"mode": "concurrent"}));
    let log = run(&common::paper_scenario(10.0), &cfg, Plant::World, Some(100), None).unwrap();
    let m = log.episode_metrics.as_ref().unwrap();
    assert!(m.all_goals_reached, "{m}");
    for kind in [Kind::Boundary, Kind::Collision, Kind::Connectivity, Kind::Obstacle] {
        assert_eq!(m.totals.get(kind).hard_violating_substeps, 0, "{}: {:?}", kind.name(), m.totals.get(kind));
    }
}

/// The paper scenario (10 s) in its sequential order with every plan one step late
/// (`communication.delay_steps` 1): with the default consistency bound (on with delayed
/// plans) every goal is reached without a hard violation; with the bound off the agents
/// plan against each other's stale plans and collide.
#[test]
fn paper_scenario_with_delayed_plans_has_no_hard_violations() {
    let run_with = |bound: Option<serde_json::Value>| {
        let mut flow = serde_json::json!({"mode": "sequential", "order": [2, 0, 1]});
        if let Some(b) = bound {
            flow["consistency_bound"] = b;
        }
        let mut cfg = paper_with_flow(flow);
        cfg.communication.delay_steps = 1;
        let log = run(&common::paper_scenario(10.0), &cfg, Plant::World, Some(100), None).unwrap();
        log.episode_metrics.unwrap()
    };
    let m = run_with(None);
    assert!(m.all_goals_reached, "{m}");
    for kind in [Kind::Boundary, Kind::Collision, Kind::Connectivity, Kind::Obstacle] {
        assert_eq!(m.totals.get(kind).hard_violating_substeps, 0, "{}: {:?}", kind.name(), m.totals.get(kind));
    }
    let off = run_with(Some(serde_json::json!("off")));
    assert!(off.totals.get(Kind::Collision).hard_violating_substeps > 0, "{off}");
}

/// Plans two steps late (`communication.delay_steps` 2): the constraints against a plan
/// two or more steps old are tightened also by how far it misses its agent's measured
/// position, and the paper scenario has no collision and no obstacle contact (before that
/// tightening, 140 collision substeps down to −0.68 m). Not solved: connectivity still
/// breaks (16 substeps, down to −0.28 m) and no goal is reached (bench/RESULTS.md).
#[test]
fn with_plans_two_steps_late_the_paper_scenario_does_not_collide() {
    let mut cfg = paper_with_flow(serde_json::json!({"mode": "sequential", "order": [2, 0, 1]}));
    cfg.communication.delay_steps = 2;
    let log = run(&common::paper_scenario(10.0), &cfg, Plant::World, Some(100), None).unwrap();
    let m = log.episode_metrics.unwrap();
    for kind in [Kind::Collision, Kind::Obstacle, Kind::Boundary] {
        assert_eq!(m.totals.get(kind).hard_violating_substeps, 0, "{}: {:?}", kind.name(), m.totals.get(kind));
    }
}
