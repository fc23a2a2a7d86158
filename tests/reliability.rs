//! Promises about numerics and failure modes: a huge input saturates along its direction,
//! a non-finite plant state is a typed error naming the agent (and the world then refuses
//! to step until reset), the DNMPC never emits a non-finite input (its last resort is a
//! brake, reported as `safe_stop`), every solve reports the applied interval's violation,
//! and the certificate's iterative parts end with a typed error instead of spinning.

mod common;

use std::f64::consts::SQRT_2;

use swarmpc::mpc::{certify, ControllerConfig, Fallback, MpcError, PlanInbox};
use swarmpc::world::{ActionError, World};
use swarmpc::Scenario;

/// The paper controller with penalties so small that its iterates ignore the constraints.
fn cheap_paper_controller() -> ControllerConfig {
    let mut cheap = ControllerConfig::paper();
    cheap.solver.slack_penalty = 1e-3;
    cheap.solver.tube_penalty = 1e-3;
    cheap
}

fn paper() -> Scenario {
    common::paper_scenario(10.0)
}

#[test]
fn an_input_request_beyond_1e154_saturates_along_its_direction_not_to_zero() {
    let mut w = World::new(paper());
    assert!((w.scenario().agents[0].input_bound - 8.0 * SQRT_2).abs() < 1e-12);
    let mut u = vec![0.0; 6];
    u[0] = 1e300;
    u[1] = 1e300;
    u[2] = -f64::MAX;
    let r = w.step(&u).unwrap();
    assert!(r.saturated[0] && r.saturated[1] && !r.saturated[2], "{:?}", r.saturated);
    assert!((r.applied[0] - 8.0).abs() < 1e-12 && (r.applied[1] - 8.0).abs() < 1e-12, "{:?}", r.applied);
    assert!((r.applied[2] + 8.0 * SQRT_2).abs() < 1e-12 && r.applied[3] == 0.0, "{:?}", r.applied);
    // and the first agent moved: v = ω = 8 for 0.1 s is a chord of 2 sin(0.4) = 0.78 m
    let p = w.positions()[0];
    let moved = ((p[0] + 6.0).powi(2) + (p[1] - 3.5).powi(2)).sqrt();
    assert!((moved - 0.779).abs() < 0.05, "{p:?}");
}

#[test]
fn a_non_finite_state_stops_the_step_with_a_typed_error_naming_the_agent() {
    // A scenario that no validation passes (h = 1e308 s), built directly: the plant
    // overflows in the second substep of the first step.
    let mut s = paper();
    s.timing.control_period = 1e308;
    s.disturbance = swarmpc::config::Disturbance::None; // headings stay 0
    assert!(Scenario::from_value(&s.to_json()).is_err(), "validation refuses it");
    let mut w = World::new(s);
    let mut u = vec![0.0; 6];
    u[2] = 8.0; // agent 1 drives at 8 m/s (capped at ū = 11.3)
    let err = w.step(&u).unwrap_err();
    match &err {
        ActionError::NonFiniteState { agent, quantity, step, substep, .. } => {
            // 8 m/s for 1e307 s per substep: x passes f64::MAX in the third substep
            assert_eq!((*agent, *quantity, *step, *substep), (1, "position", 1, 2), "{err}");
        }
        other => panic!("{other:?}"),
    }
    assert!(err.to_string().contains("agent 1") && err.to_string().contains("must be reset"), "{err}");
    // the world stopped there: no step counted, and every later step is the same error
    assert_eq!(w.step_count(), 0);
    assert_eq!(w.step(&[0.0; 6]).unwrap_err(), err);
    assert_eq!(w.step(&u).unwrap_err(), err);
    // reset clears it, and the world steps again
    w.reset(Some(0));
    assert!(w.states().iter().all(|x| x.is_finite()));
    assert!(w.step(&[0.0; 6]).is_ok());
}

fn rigid_scenario() -> Scenario {
    common::scenario(&common::two_rigid_bodies())
}

#[test]
fn a_plan_that_is_not_finite_is_replaced_by_the_models_brake() {
    let scenario = rigid_scenario();
    let cfg = ControllerConfig::rigid_body();
    let mut c = common::controller(&cfg, &scenario, 0);
    let mut view = common::first_view(&scenario, 0);
    // a finite but absurd body rate: ω × Iω overflows in the prediction
    view.state[9] = 1e200;
    view.state[10] = 1e200;
    view.state[6] = 2.0;
    let out = c.solve(&view, &PlanInbox::new(2)).unwrap();
    assert_eq!(out.report.fallback, Fallback::SafeStop, "{:?}", out.report);
    let u = &out.input;
    assert!(u.iter().all(|x| x.is_finite()), "{u:?}");
    let norm = u.iter().map(|x| x * x).sum::<f64>().sqrt();
    assert!(norm <= view.input_bound * (1.0 + 1e-12), "{norm}");
    // it brakes: the torque opposes ω, the force does not push along ṗ
    assert!(u[3] < 0.0, "{u:?}");
    assert!(u[0] <= 0.0, "{u:?}");
    assert!(out.plan.positions.iter().flatten().all(|x| x.is_finite()));
    // serialised under the snake-case name the reports use
    assert_eq!(serde_json::to_value(Fallback::SafeStop).unwrap(), "safe_stop");
    // the next solve from an ordinary state does not start from the broken plan
    let mut next = common::first_view(&scenario, 0);
    next.time = 0.1;
    let out = c.solve(&next, &PlanInbox::new(2)).unwrap();
    assert_ne!(out.report.fallback, Fallback::SafeStop);
    assert!(out.input.iter().all(|x| x.is_finite()));
}

/// The rigid body's brake, held over one interval as a controller's brake plan holds it:
/// a body that can stop within the interval is brought to rest there (not driven
/// backwards), and a faster one decelerates at the bound along its momentum.
#[test]
fn the_rigid_body_brake_stops_within_an_interval_instead_of_reversing() {
    use swarmpc::dynamics::{rk4_step, Dynamics, RigidBody};
    let body = RigidBody { mass: 2.0, inertia: [0.1, 0.1, 0.1], gravity: [0.0; 3] };
    let (h, ubar) = (0.1, 10.0);
    let hold = [0.0; 6];
    let step = |z: &[f64], u: &[f64]| {
        let mut z = z.to_vec();
        let mut next = vec![0.0; 12];
        for _ in 0..4 {
            rk4_step(&body, &z, u, None, h / 4.0, &mut next);
            z.copy_from_slice(&next);
        }
        z
    };
    let speed = |z: &[f64]| (z[6] * z[6] + z[7] * z[7] + z[8] * z[8]).sqrt();
    // 0.3 m/s along x and y: the brake needs m·v/h = 6 N, within the bound
    let mut slow = vec![0.0; 12];
    slow[6] = 0.3;
    slow[7] = 0.3;
    let mut u = [0.0; 6];
    body.safe_stop_input(&slow, &hold, ubar, h, &mut u);
    let after = step(&slow, &u);
    assert!(speed(&after) < 1e-12, "{after:?}");
    // 4 m/s: the full bound against ṗ, Δv = ū·h/m = 0.5 m/s, no reversal; then on to rest
    let mut fast = vec![0.0; 12];
    fast[6] = 4.0;
    body.safe_stop_input(&fast, &hold, ubar, h, &mut u);
    assert!((u[0] + ubar).abs() < 1e-12 && u[1..].iter().all(|x| *x == 0.0), "{u:?}");
    let mut z = step(&fast, &u);
    assert!((z[6] - 3.5).abs() < 1e-12, "{z:?}");
    let mut intervals = 1;
    while speed(&z) > 1e-12 {
        body.safe_stop_input(&z, &hold, ubar, h, &mut u);
        z = step(&z, &u);
        assert!(z[6] >= -1e-12, "reversed: {z:?}");
        intervals += 1;
        assert!(intervals <= 8, "{z:?}");
    }
    assert_eq!(intervals, 8, "4 m/s at 5 m/s² stops in 0.8 s");
}

#[test]
fn every_solve_reports_the_applied_intervals_violation() {
    let scenario = paper();
    let cfg = ControllerConfig::paper();
    let mut c = common::controller(&cfg, &scenario, 0);
    let view = common::first_view(&scenario, 0);
    let out = c.solve(&view, &PlanInbox::new(3)).unwrap();
    assert_eq!(out.report.applied_interval_violation, 0.0, "{:?}", out.report);
    // an obstacle on the agent: the first interval cannot meet Z_i
    let mut c = common::controller(&cfg, &scenario, 0);
    let mut view = common::first_view(&scenario, 0);
    view.obstacles.push(swarmpc::world::ReconstructedObstacle {
        id: 9,
        center: [-6.0, 3.5, 0.0],
        radius: 1.0,
        n_points: 10,
        rms_residual: 0.0,
    });
    let out = c.solve(&view, &PlanInbox::new(3)).unwrap();
    let v = out.report.applied_interval_violation;
    assert!(v > 1.0 && v <= out.report.max_nominal_violation, "{v} {:?}", out.report);
}

/// Safety is not traded against cost: with penalties so low that the optimum drives into
/// trouble, a first iterate that leaves Z_i in its second interval gives way to ũ (the
/// default `solver.safety_intervals` 2). With the one-interval rule: an obstacle appears
/// right ahead of the previous plan, the iterate's applied interval violates Z_i, so it
/// is not applied; ũ (the old plan, shifted)
/// violates too, so the brake is applied; at the next sample ũ (the brake plan, shifted)
/// is safe and applied. Each is reported, and the run summary counts them.
#[test]
fn an_unsafe_iterate_is_not_applied_and_the_chain_is_reported() {
    use swarmpc::mpc::{FallbackReason, SolveStatus};
    let scenario = paper();
    let mut cheap = cheap_paper_controller();
    let view = common::first_view(&scenario, 0);
    // Looking two intervals ahead (the default), the first iterate already leaves Z_i in
    // its second interval, so ũ (the hold input at a cold start) is applied instead.
    let mut ahead = common::controller(&cheap, &scenario, 0);
    let r = ahead.solve(&view, &PlanInbox::new(3)).unwrap().report;
    assert_eq!((r.fallback, r.fallback_reason), (Fallback::HoldInput, FallbackReason::UnsafeIterate), "{r:?}");
    assert!(r.applied_safe && r.candidate_violation == 0.0, "{r:?}");
    // The one-interval chain from here on.
    cheap.solver.safety_intervals = 1;
    let mut c = common::controller(&cheap, &scenario, 0);
    let first = c.solve(&view, &PlanInbox::new(3)).unwrap();
    assert_eq!(first.report.fallback, Fallback::None, "{:?}", first.report);
    // the state at t = h, exactly as predicted (M RK4 sub-steps)
    let model = scenario.agents[0].dynamics.as_dyn();
    let sub = cheap.intersample_points;
    let mut z = view.state.clone();
    let mut next = vec![0.0; 3];
    for _ in 0..sub {
        swarmpc::dynamics::rk4_step(model, &z, &first.input, None, 0.1 / sub as f64, &mut next);
        z.copy_from_slice(&next);
    }
    // an obstacle that ũ's first interval (the old plan's second) enters by 0.1 m
    let (p1, p2) = (first.plan.positions[sub], first.plan.positions[2 * sub]);
    let d = ((p2[0] - p1[0]).powi(2) + (p2[1] - p1[1]).powi(2)).sqrt();
    assert!(d > 0.3, "the first plan moves: {d}");
    let dir = [(p2[0] - p1[0]) / d, (p2[1] - p1[1]) / d];
    let bound = 0.5 + 0.3 + scenario.epsilon;
    let centre = [p2[0] + dir[0] * (bound - 0.1), p2[1] + dir[1] * (bound - 0.1), 0.0];
    let mut second = view.clone();
    second.time = 0.1;
    second.state = z;
    second.obstacles.push(swarmpc::world::ReconstructedObstacle {
        id: 9,
        center: centre,
        radius: 0.3,
        n_points: 10,
        rms_residual: 0.0,
    });
    let out = c.solve(&second, &PlanInbox::new(3)).unwrap();
    let r = &out.report;
    assert_eq!((r.fallback, r.fallback_reason), (Fallback::SafeStop, FallbackReason::UnsafeIterate), "{r:?}");
    assert!(r.candidate_violation > 0.05, "ũ enters the obstacle: {r:?}");
    assert!(r.applied_safe && r.applied_interval_violation == 0.0, "{r:?}");
    assert_eq!(out.input, vec![0.0, 0.0]);
    assert!(r.safety_iterations > 0 && r.status != SolveStatus::Converged, "{r:?}");
    // the brake's plan is published, and ũ of it is safe at the next sample
    let mut third = second.clone();
    third.time = 0.2;
    let out = c.solve(&third, &PlanInbox::new(3)).unwrap();
    assert!(out.report.candidate_violation == 0.0, "{:?}", out.report);
    assert!(out.report.applied_safe);
    // a closed loop with those penalties through the paper's obstacle gap: the summary
    // counts every fallback, reason, unconverged solve and the largest applied residual
    let log =
        swarmpc::rollout::run(&scenario, &cheap, swarmpc::rollout::Plant::Nominal { fine_substeps: 4 }, Some(25), None)
            .unwrap();
    let reports: Vec<_> = log.diagnostics.iter().flat_map(|d| d.reports.iter()).collect();
    let s = swarmpc::rollout::RunSummary::new(&scenario, &log);
    let fallbacks = reports.iter().filter(|r| r.fallback != Fallback::None).count();
    let unsafe_iterates = reports.iter().filter(|r| r.fallback_reason == FallbackReason::UnsafeIterate).count();
    assert!(fallbacks > 0 && unsafe_iterates > 0);
    assert_eq!(s.fallback_solves, Some(fallbacks));
    assert_eq!(s.fallback_reasons.as_ref().and_then(|m| m.get("unsafe_iterate")).copied(), Some(unsafe_iterates));
    assert_eq!(s.unconverged_solves, Some(reports.iter().filter(|r| r.status != SolveStatus::Converged).count()));
    assert_eq!(s.unsafe_applied_solves, Some(reports.iter().filter(|r| !r.applied_safe).count()));
    let worst = reports.iter().map(|r| r.applied_interval_violation).fold(0.0, f64::max);
    assert_eq!(s.max_applied_violation, Some(worst));
}

#[test]
fn an_estimated_lipschitz_constant_whose_tube_overflows_is_a_design_error_not_a_hang() {
    // rates up to the largest allowed value: the sampled ‖∂f/∂z‖ reaches ~1e4, and
    // e^(L_g T_p) with T_p = 1 s overflows; certify says so at once
    let scenario = rigid_scenario();
    let mut cfg = ControllerConfig::rigid_body();
    cfg.theory.rate_max = 1e4; // the upper end of theory.rate_max
    cfg.theory.samples = 200;
    let t = std::time::Instant::now();
    let err = certify(&scenario, &cfg).unwrap_err();
    assert!(matches!(err, MpcError::Design { agent: 0, .. }), "{err}");
    assert!(err.to_string().contains("overflows"), "{err}");
    assert!(t.elapsed().as_secs_f64() < 30.0);
}

/// When neither the iterate, ũ nor the brake keeps Z_i over the applied interval, the
/// model's escape inputs are tried before the least violating input is applied: a
/// unicycle standing with its heading across the direction in which a neighbour's plan
/// leaves it (at v = 0 its linearisation cannot see the turn) follows by turning while
/// it moves, where braking lets the neighbour's range break.
#[test]
fn an_escape_input_is_applied_when_no_input_of_the_chain_keeps_z() {
    use swarmpc::mpc::{FallbackReason, Plan};
    let scenario = paper();
    let mut cheap = cheap_paper_controller();
    cheap.solver.safety_intervals = 1;
    let view = common::first_view(&scenario, 0);
    // neighbour 1 (1.2 m away along −y) leaves along −y at 8.6 m/s: after one interval it
    // is 2.06 m away, beyond the bound d − ε = 1.99 m
    let speed = 8.6;
    let plan = Plan {
        agent: 1,
        step: 0,
        start_time: 0.0,
        dt: 0.025,
        dim: 2,
        positions: (0..=24).map(|s| [-6.0, 2.3 - speed * 0.025 * s as f64, 0.0]).collect(),
    };
    let mut inbox = PlanInbox::new(3);
    inbox.deliver(&plan);
    let mut c = common::controller(&cheap, &scenario, 0);
    let r = c.solve(&view, &inbox).unwrap().report;
    assert_eq!((r.fallback, r.fallback_reason), (Fallback::Escape, FallbackReason::UnsafeIterate), "{r:?}");
    // ũ is the hold input at a cold start, i.e. the brake: the escape breaks the range less
    assert!(r.candidate_violation > 0.05, "{r:?}");
    assert!(r.applied_interval_violation < 0.5 * r.candidate_violation, "{r:?}");
    // without escape inputs the chain ends at the least violating of the other three
    cheap.solver.escape_inputs = false;
    let mut c = common::controller(&cheap, &scenario, 0);
    let r0 = c.solve(&view, &inbox).unwrap().report;
    assert_ne!(r0.fallback, Fallback::Escape, "{r0:?}");
    assert!(r0.applied_interval_violation > r.applied_interval_violation, "{r0:?} {r:?}");
    assert_eq!(serde_json::to_value(Fallback::Escape).unwrap(), "escape");
}
