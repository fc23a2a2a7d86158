//! Recursive feasibility as the paper argues it (feasibility appendix): on the nominal
//! model without disturbance, the shifted candidate ũ of a feasible plan (the plan
//! shifted by one interval, the terminal law κ — the hold input where the model has no
//! κ — as its tail) is feasible at the next sample. The plant here integrates exactly
//! as the prediction does (M RK4 sub-steps per interval), so the measured state at
//! t_k + h is the plan's, and every solve reports ũ's violation of Z_i
//! (`candidate_horizon_violation`).
//!
//! The argument needs the other agents' plans to have been made against this agent's
//! plan: it is checked at the solves where this agent's previous plan and every plan it
//! receives met Z_i over their whole horizon, and where the agents it senses are those
//! it sensed at its previous solve (an agent entering the sensing range had no
//! constraint against this plan).

mod common;

use swarmpc::dynamics::rk4_step;
use swarmpc::mpc::{ControllerConfig, Fallback, PlanInbox};
use swarmpc::rollout::ideal_local_view;
use swarmpc::Scenario;

/// Largest violation counted as met [m]: round-off of the plan interpolation.
const TOL: f64 = 1e-9;

/// Run the sequential flow in `order` for `steps` samples on the exact prediction model;
/// return (solves checked, largest violation of ũ among them, solves in all).
fn run(scenario: &Scenario, cfg: &ControllerConfig, order: &[usize], steps: usize) -> (usize, f64, usize) {
    let n = scenario.n_agents();
    let mut controllers: Vec<_> = (0..n).map(|i| common::controller(cfg, scenario, i)).collect();
    let mut states: Vec<Vec<f64>> = scenario.agents.iter().map(|a| a.initial.clone()).collect();
    let mut seen = vec![vec![false; scenario.obstacles.len()]; n];
    let mut inbox = PlanInbox::new(n);
    let h = scenario.timing.control_period;
    let sub = cfg.intersample_points.max(1);
    // per agent: did its last applied plan meet Z_i over the horizon, and whom it sensed
    let mut feasible = vec![false; n];
    let mut sensed: Vec<Option<Vec<usize>>> = vec![None; n];
    let (mut checked, mut worst, mut solves) = (0, 0.0f64, 0);
    for k in 0..steps {
        let t = k as f64 * h;
        let mut inputs = vec![Vec::new(); n];
        for &i in order {
            let view = ideal_local_view(scenario, &states, i, t, &mut seen[i]);
            let now: Vec<usize> = view.sensed.iter().map(|s| s.index).collect();
            let others_feasible = now.iter().all(|&j| feasible[j]);
            let out = controllers[i].solve(&view, &inbox).unwrap();
            solves += 1;
            if feasible[i] && others_feasible && sensed[i].as_ref() == Some(&now) {
                checked += 1;
                worst = worst.max(out.report.candidate_horizon_violation);
                assert!(
                    out.report.candidate_horizon_violation <= TOL,
                    "agent {i} t {t:.1}: ũ of a feasible plan violates Z_i by {} ({:?})",
                    out.report.candidate_horizon_violation,
                    out.report
                );
                // ũ is then safe, so no solve here needs the brake
                assert_ne!(out.report.fallback, Fallback::SafeStop, "agent {i} t {t:.1}");
            }
            feasible[i] = out.report.max_nominal_violation <= TOL;
            sensed[i] = Some(now);
            inbox.deliver(&out.plan);
            inputs[i] = out.input;
        }
        for i in 0..n {
            let model = scenario.agents[i].dynamics.as_dyn();
            let mut z = states[i].clone();
            let mut next = vec![0.0; z.len()];
            for _ in 0..sub {
                rk4_step(model, &z, &inputs[i], None, h / sub as f64, &mut next);
                z.copy_from_slice(&next);
            }
            states[i] = z;
        }
    }
    (checked, worst, solves)
}

#[test]
fn the_shifted_candidate_of_a_feasible_unicycle_plan_is_feasible() {
    let mut scenario = common::paper_scenario(4.0);
    scenario.disturbance = swarmpc::config::Disturbance::None;
    let (checked, worst, solves) = run(&scenario, &ControllerConfig::paper(), &[2, 0, 1], 40);
    // most solves meet the premise (the pass through the obstacle gap included)
    assert!(checked * 2 > solves, "only {checked} of {solves} solves checked");
    assert!(worst <= TOL, "{worst}");
}

#[test]
fn the_shifted_candidate_with_the_terminal_law_of_a_feasible_rigid_body_plan_is_feasible() {
    // Two 6-DOF bodies crossing near each other: κ (LQR at the goal) is the tail.
    let mut v = common::two_rigid_bodies();
    v["agents"][1]["initial"] = serde_json::json!([5, 1.5, 0, 0, 0, 0]);
    v["agents"][1]["goal"] = serde_json::json!([-5, 1.5, 0, 0, 0, 0]);
    let scenario = common::scenario(&v);
    let cfg = ControllerConfig::rigid_body();
    assert!(swarmpc::mpc::design_agent(&cfg, &scenario, 0).unwrap().terminal_gain.is_some());
    let (checked, worst, solves) = run(&scenario, &cfg, &[0, 1], 15);
    assert!(checked * 2 > solves, "only {checked} of {solves} solves checked");
    assert!(worst <= TOL, "{worst}");
}
