//! `disturbance_estimate`: the controller reads the last interval's average disturbance
//! off its prediction error and predicts the applied interval with it. Checked against
//! the disturbance the world applies (constant and the paper's sinusoid), with the paper's
//! closed-loop claims on the paper scenario, and for the option's config handling.

mod common;

use swarmpc::config::Disturbance;
use swarmpc::mpc::ControllerConfig;
use swarmpc::rollout::{run, Plant, RunLog};
use swarmpc::safety::Kind;
use swarmpc::Scenario;

fn paper_with_estimate(gain: Option<f64>) -> ControllerConfig {
    let mut v = ControllerConfig::paper().to_json();
    v["disturbance_estimate"] = serde_json::json!(gain);
    ControllerConfig::from_value(&v).unwrap()
}

/// ‖ŵ‖ of agent i at each step.
fn estimates(log: &RunLog, i: usize) -> Vec<f64> {
    log.diagnostics.iter().map(|d| d.reports[i].disturbance_estimate).collect()
}

/// The controller's own prediction model as the plant: RK4 in 4 sub-steps per period,
/// the controller's inter-sample points.
const MODEL_PLANT: Plant = Plant::Nominal { fine_substeps: 4 };

#[test]
fn a_constant_disturbance_is_read_off_the_prediction_error_from_the_second_solve() {
    let mut sc: Scenario = common::paper_scenario(3.0);
    let w = [0.03, -0.02, 0.01];
    sc.disturbance = Disturbance::Constant { value: w.to_vec() };
    let norm = w.iter().map(|x| x * x).sum::<f64>().sqrt();
    // on the controller's own model the reading is exact (to its fixed-point iterations)
    let log = run(&sc, &paper_with_estimate(Some(1.0)), MODEL_PLANT, Some(30), None).unwrap();
    for i in 0..3 {
        let est = estimates(&log, i);
        assert_eq!(est[0], 0.0, "agent {i}: no estimate before a first interval");
        for (k, e) in est.iter().enumerate().skip(1) {
            assert!((e - norm).abs() < 1e-6 * norm, "agent {i} step {k}: ‖ŵ‖ {e} against ‖w‖ {norm}");
        }
    }
    // in the world, whose kinematic unicycles move in 10 substeps of constant velocity,
    // the reading also takes up that integration against RK4: up to 2.3e-3 m/s at the
    // paper scenario's fastest turns, measured without any disturbance
    let world = run(&sc, &paper_with_estimate(Some(1.0)), Plant::World, Some(30), None).unwrap();
    for i in 0..3 {
        for (k, e) in estimates(&world, i).iter().enumerate().skip(1) {
            assert!((e - norm).abs() < 3e-3, "agent {i} step {k}: ‖ŵ‖ {e} against ‖w‖ {norm}");
        }
    }
    let off = run(&sc, &paper_with_estimate(None), Plant::World, Some(30), None).unwrap();
    assert!((0..3).all(|i| estimates(&off, i).iter().all(|&e| e == 0.0)));
}

#[test]
fn the_paper_disturbance_is_read_as_its_interval_average_capped_at_the_design_bound() {
    // w(t) = 0.1 sin(2t) [1, 1, 1] (‖w‖ up to 0.173) against the controller's w̄ = 0.1:
    // each reading is the interval's average of the plant's piecewise-constant w, whose
    // norm is capped at w̄
    let sc = common::paper_scenario(4.0);
    let (amp, freq) = match &sc.disturbance {
        Disturbance::Sinusoidal { amplitude, frequency, .. } => (*amplitude, *frequency),
        other => panic!("the paper scenario's disturbance changed: {other:?}"),
    };
    let cfg = paper_with_estimate(Some(1.0));
    let log = run(&sc, &cfg, MODEL_PLANT, Some(40), None).unwrap();
    let h = log.control_period;
    let w_bar = 0.1;
    let mut capped = 0;
    for i in 0..3 {
        for (k, e) in estimates(&log, i).iter().enumerate().skip(1) {
            let t0 = (k - 1) as f64 * h;
            let avg = (0..4).map(|j| amp * (freq * (t0 + j as f64 * h / 4.0)).sin()).sum::<f64>() / 4.0;
            let expected = (avg.abs() * 3f64.sqrt()).min(w_bar);
            capped += (expected == w_bar) as usize;
            // the reading is the constant w that reproduces the interval's end state;
            // with w_θ varying within the interval the path bends otherwise, by
            // O(v h Δw_θ): 1.2e-3 m/s at the most here
            assert!((e - expected).abs() < 2e-3, "agent {i} step {k}: ‖ŵ‖ {e} against {expected}");
        }
    }
    assert!(capped > 0, "the run passes through the cap");
}

#[test]
fn with_the_estimate_the_paper_scenario_reaches_every_goal_without_a_hard_violation() {
    // every agent reaches its goal and no hard violation, at substep resolution (the
    // paper's claim of no tight violation does not carry over: an obstacle margin comes
    // within ε for a few substeps)
    let log =
        run(&common::paper_scenario(10.0), &paper_with_estimate(Some(1.0)), Plant::World, Some(100), None).unwrap();
    let m = log.episode_metrics.as_ref().unwrap();
    assert!(
        m.agents.iter().all(|a| a.goal_reached),
        "{:?}",
        m.agents.iter().map(|a| a.goal_reached).collect::<Vec<_>>()
    );
    for k in [Kind::Boundary, Kind::Collision, Kind::Connectivity, Kind::Obstacle] {
        let t = m.totals.get(k);
        assert_eq!(t.hard_violating_substeps, 0, "{k:?} min {}", t.min);
    }
}

#[test]
fn the_estimate_is_off_by_default_and_its_gain_is_checked_at_load() {
    assert_eq!(ControllerConfig::paper().disturbance_estimate, None);
    let on = paper_with_estimate(Some(0.5));
    assert_eq!(ControllerConfig::from_value(&on.to_json()).unwrap().disturbance_estimate, Some(0.5));
    for bad in [serde_json::json!(0.0), serde_json::json!(1.5), serde_json::json!(-0.1), serde_json::json!("on")] {
        let mut v = ControllerConfig::paper().to_json();
        v["disturbance_estimate"] = bad.clone();
        let err = ControllerConfig::from_value(&v).unwrap_err().to_string();
        assert!(err.contains("disturbance_estimate"), "{bad}: {err}");
    }
    // off, the run is the one without the key, bit for bit
    let sc = common::paper_scenario(2.0);
    let a = run(&sc, &ControllerConfig::paper(), Plant::World, Some(20), None).unwrap();
    let b = run(&sc, &paper_with_estimate(None), Plant::World, Some(20), None).unwrap();
    assert_eq!(a.states, b.states);
}
