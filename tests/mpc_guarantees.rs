//! DNMPC promises that need no world: the certificate reproduces the paper's numbers,
//! the terminal ingredients exist exactly where the theory says, failure paths are
//! reported (never a panic), and both flows and the fault options work.

mod common;

use swarmpc::mpc::config::{FlowMode, SpeedLimit, TerminalConstraint};
use swarmpc::mpc::{
    certify, design_agent, ControllerConfig, DnmpcController, Fallback, FallbackReason, PlanInbox, SolveStatus,
};
use swarmpc::rollout::{ideal_local_view, run, Plant};
use swarmpc::Scenario;

fn paper_scenario() -> Scenario {
    common::paper_scenario(10.0)
}

fn rigid_scenario() -> Scenario {
    Scenario::from_json_str(
        r#"{"name": "two_spheres", "workspace": {"center": [0, 0, 0], "radius": 10},
        "agents": [
          {"radius": 0.5, "sensing_range": 3.0, "input_bound": 10, "initial": [-2, 0, 0, 0, 0, 0], "goal": [-0.5, 0.5, 0.3, 0, 0, 0.2]},
          {"radius": 0.5, "sensing_range": 3.0, "input_bound": 10, "initial": [-0.8, 0, 0, 0, 0, 0], "goal": [0.8, 0.5, 0, 0, 0, 0]}
        ],
        "obstacles": [{"center": [0, -2, 0], "radius": 0.5}],
        "disturbance": {"model": "uniform", "bound": 0.0001},
        "timing": {"control_period": 0.1, "substeps": 10}}"#,
    )
    .unwrap()
}

#[test]
fn certificate_reproduces_the_papers_theorem_numbers() {
    let scenario = paper_scenario();
    let mut cfg = ControllerConfig::paper();
    // paper_dnmpc.json reads w̄ as the paper does: the scalar amplitude 0.1.
    assert_eq!(cfg.theory.disturbance_bound, Some(0.1));
    let cert = certify(&scenario, &cfg).unwrap();
    let a = &cert.agents[0];
    assert_eq!(format!("{:.4}", a.largest_admissible_disturbance.unwrap()), "0.1001");
    assert_eq!(a.condition3_holds, Some(true));
    // The guide's 0.016 … 2.002 (ρ(0.5) = 0.84146, printed there as 0.842).
    for (t, want) in a.tube.iter().zip([0.016, 0.053, 0.141, 0.350, 0.842, 2.002]) {
        assert!((t.radius - want).abs() < 1e-3, "ρ({}) = {}", t.time, t.radius);
    }
    assert_eq!(format!("{:.3}", a.tube[5].radius), "2.002");
    // The neighbour annulus [1.01 + ρ, 1.99 − ρ] is empty once ρ > 0.49: stages 5 and 6.
    assert_eq!(a.first_empty_stage, Some(5));
    assert!(!a.terminal.stabilizable && a.terminal.statement.contains("not stabilizable"));
    // λ_max of the symmetrised P (the paper's 0.4710 is σ_max of the unsymmetrised one).
    assert!((a.terminal.lambda_max_p - 0.4669).abs() < 1e-4);
    assert!((a.ultimate_bound - (0.0035f64 / 0.4669).sqrt()).abs() < 1e-4);
    // The scenario's w(t) = 0.1 sin(2t)[1,1,1] has ‖w‖ ≤ 0.1·√3 > 0.1001.
    cfg.theory.disturbance_bound = None;
    let cert = certify(&scenario, &cfg).unwrap();
    assert_eq!(cert.agents[0].condition3_holds, Some(false));
    assert!(cert.to_json()["agents"][0]["tube"].is_array());
}

#[test]
fn rigid_body_terminal_ingredients_come_from_lqr() {
    let scenario = rigid_scenario();
    let cfg = ControllerConfig::rigid_body();
    let cert = certify(&scenario, &cfg).unwrap();
    for a in &cert.agents {
        assert!(a.terminal.stabilizable, "{}", a.terminal.statement);
        assert!(a.terminal.spectral_radius.unwrap() < 1.0);
        assert!(a.lipschitz_g.source.starts_with("estimate"));
        assert!(a.eps_psi.value.unwrap() > 0.0, "{:?}", a.eps_psi);
        assert!(a.eps_omega.value.unwrap() > 0.0);
    }
}

#[test]
fn hard_terminal_set_out_of_reach_is_softened_and_reported() {
    let scenario = paper_scenario();
    let mut cfg = ControllerConfig::paper();
    cfg.terminal_constraint = TerminalConstraint::Hard;
    let mut c = common::controller(&cfg, &scenario, 0);
    let out = c.solve(&common::first_view(&scenario, 0), &PlanInbox::new(3)).unwrap();
    assert!(out.report.terminal_softened, "{:?}", out.report);
    assert!(out.report.margins.terminal.unwrap() < 0.0);
}

#[test]
fn impossible_constraint_is_softened_never_a_panic() {
    let scenario = paper_scenario();
    let cfg = ControllerConfig::paper();
    let mut c = common::controller(&cfg, &scenario, 0);
    let mut view = common::first_view(&scenario, 0);
    // An obstacle centred on the agent: clearance 1.51 is impossible within 0.1 s.
    view.obstacles.push(swarmpc::world::ReconstructedObstacle {
        id: 9,
        center: [-6.0, 3.5, 0.0],
        radius: 1.0,
        n_points: 10,
        rms_residual: 0.0,
    });
    let out = c.solve(&view, &PlanInbox::new(3)).unwrap();
    assert!(out.report.max_slack > 0.1 && out.report.max_nominal_slack > 0.1, "{:?}", out.report);
    assert!(out.report.margins.obstacle.unwrap() < 0.0);
    assert!(out.input.iter().all(|x| x.is_finite()));
    // Bad input is an error, not a panic.
    view.state[0] = f64::NAN;
    assert!(c.solve(&view, &PlanInbox::new(3)).is_err());
}

#[test]
fn qp_failure_falls_back_to_hold_then_to_the_shifted_candidate() {
    let scenario = paper_scenario();
    let mut cfg = ControllerConfig::paper();
    cfg.solver.qp_max_iterations = 1; // Clarabel cannot converge in one iteration
    let mut c = common::controller(&cfg, &scenario, 0);
    let view = common::first_view(&scenario, 0);
    let out = c.solve(&view, &PlanInbox::new(3)).unwrap();
    assert_eq!(out.report.status, SolveStatus::QpFailed);
    assert_eq!(out.report.fallback, Fallback::HoldInput);
    assert_eq!(out.input, vec![0.0, 0.0]);
    let mut next = view.clone();
    next.time = 0.1;
    let out = c.solve(&next, &PlanInbox::new(3)).unwrap();
    assert_eq!(out.report.fallback, Fallback::ShiftedCandidate);
}

#[test]
fn sequential_flow_passes_fresh_plans_and_concurrent_flow_is_deterministic() {
    let scenario = paper_scenario();
    let cfg = ControllerConfig::paper();
    let log = run(&scenario, &cfg, Plant::Nominal { fine_substeps: 4 }, Some(3), None).unwrap();
    // Order 3, 1, 2: agent 3 (index 2) solves first with no plans at step 0; agent 1
    // then receives agent 3's fresh plan.
    let d0 = &log.diagnostics[0];
    assert_eq!(d0.bytes_received[2], 0);
    assert!(d0.bytes_received[0] > 0);
    assert!(d0.paper_bandwidth_bits_per_s[0] > 0.0);

    let mut conc = cfg.clone();
    conc.flow = FlowMode::Concurrent;
    let a = run(&scenario, &conc, Plant::Nominal { fine_substeps: 4 }, Some(3), None).unwrap();
    let b = run(&scenario, &conc, Plant::Nominal { fine_substeps: 4 }, Some(3), None).unwrap();
    assert_eq!(a.states, b.states);
    assert!(a.diagnostics[0].bytes_received.iter().all(|x| *x == 0));
    assert!(a.diagnostics[1].bytes_received.iter().all(|x| *x > 0));

    let mut faulty = cfg.clone();
    faulty.communication.delay_steps = 2;
    let f = run(&scenario, &faulty, Plant::Nominal { fine_substeps: 4 }, Some(4), None).unwrap();
    assert!(f.diagnostics[1].bytes_received.iter().all(|x| *x == 0));
    assert!(f.diagnostics[2].bytes_received.iter().sum::<usize>() > 0);
    let mut dropped = cfg;
    dropped.communication.drop_probability = 1.0;
    let g = run(&scenario, &dropped, Plant::Nominal { fine_substeps: 4 }, Some(3), None).unwrap();
    assert!(g.diagnostics.iter().all(|d| d.bytes_received.iter().all(|x| *x == 0)));
    assert!(g.diagnostics[1].dropped_messages > 0);
}

#[test]
fn rigid_bodies_move_towards_their_goals_without_violations() {
    let scenario = rigid_scenario();
    let cfg = ControllerConfig::rigid_body();
    let log = run(&scenario, &cfg, Plant::Nominal { fine_substeps: 10 }, Some(15), None).unwrap();
    let m = log.nominal_metrics.as_ref().unwrap();
    eprintln!("{}", serde_json::to_string(m).unwrap());
    assert!(m.min_pair_gap > 0.0 && m.min_obstacle_gap > 0.0);
    for i in 0..2 {
        assert!(log.lyapunov.last().unwrap()[i] < log.lyapunov[0][i]);
    }
    // The one fallback: agent 0 solves first at t = 0, before agent 1 has published a
    // plan, so agent 1 is taken to stand still; the whole-horizon rule of the controller
    // (`solver.safety_intervals` = N) rejects the plan that would drive into that standing
    // position late in the horizon and holds. From the next step on both plan normally.
    let fallbacks: Vec<(f64, usize, Fallback, FallbackReason)> = log
        .diagnostics
        .iter()
        .flat_map(|d| d.reports.iter().map(move |r| (d.time, r.agent, r.fallback, r.fallback_reason)))
        .filter(|f| f.2 != Fallback::None)
        .collect();
    assert_eq!(fallbacks, vec![(0.0, 0, Fallback::HoldInput, FallbackReason::UnsafeIterate)]);
    assert_eq!(m.fallback_solves, 1);
    // judged over two intervals only, the first plan passes and no solve falls back
    let mut two = cfg.clone();
    two.solver.safety_intervals = 2;
    let log2 = run(&scenario, &two, Plant::Nominal { fine_substeps: 10 }, Some(15), None).unwrap();
    let m2 = log2.nominal_metrics.as_ref().unwrap();
    assert!(m2.min_pair_gap > 0.0 && m2.min_obstacle_gap > 0.0);
    assert_eq!(m2.fallback_solves, 0);
}

/// The lifted QP (stage states as variables, `solver.qp_lifted_states`) is the condensed
/// single-shooting QP in other coordinates: one SCP iteration from the same warm start
/// gives the same input (up to the interior-point tolerance), for the unicycle and the
/// 6-DOF rigid body.
#[test]
fn lifted_and_condensed_qps_give_the_same_step() {
    for (scenario, base) in
        [(paper_scenario(), ControllerConfig::paper()), (rigid_scenario(), ControllerConfig::rigid_body())]
    {
        for i in 0..scenario.n_agents() {
            let view = common::first_view(&scenario, i);
            let mut inputs = Vec::new();
            for lifted in [false, true] {
                let mut cfg = base.clone();
                cfg.solver.max_iterations = 1;
                cfg.solver.qp_lifted_states = lifted;
                let design = design_agent(&cfg, &scenario, i).unwrap();
                let mut c = DnmpcController::new(&cfg, scenario.agents[i].dynamics.clone(), design).unwrap();
                let out = c.solve(&view, &PlanInbox::new(scenario.n_agents())).unwrap();
                assert_eq!(out.report.fallback, Fallback::None, "{} agent {i} lifted {lifted}", cfg.name);
                inputs.push((out.input, out.report.merit));
            }
            let (a, b) = (&inputs[0], &inputs[1]);
            // Interior-point accuracy (tolerance 1e-7) at an active input cone ‖u‖ = ū
            // is ~1e-5 relative to ū.
            let tol = 1e-4 * (1.0 + view.input_bound);
            for (x, y) in a.0.iter().zip(&b.0) {
                assert!((x - y).abs() < tol, "{} agent {i}: condensed {:?} lifted {:?}", base.name, a.0, b.0);
            }
            assert!((a.1 - b.1).abs() < 1e-4 * (1.0 + a.1.abs()), "{} agent {i}: merit {} vs {}", base.name, a.1, b.1);
        }
    }
}

/// The structured interior point (`solver.qp_solver = "riccati"`) solves the same QP as
/// Clarabel: one SCP iteration from the same warm start gives the same input and merit,
/// at states along a closed loop (active input cones, obstacle and neighbour rows,
/// published plans), for the unicycle and the 6-DOF rigid body. It must solve these
/// QPs itself (no fallback to Clarabel), or the comparison would be Clarabel against
/// itself. Constraint screening (`solver.qp_screening`) must not change the step
/// either: with the structured solver at the shipped margin, and with Clarabel at 0
/// (every row with a positive margin left out, so that solutions violate screened
/// rows and the re-solve path runs; Clarabel because the re-solved QPs of that extreme
/// are the degenerate ones on which the structured solver stops at AlmostSolved,
/// whose accuracy the merit comparison cannot tell from a different step). Both must
/// have left rows out and the latter re-solved.
#[test]
fn structured_and_clarabel_qp_solvers_give_the_same_step() {
    use swarmpc::dynamics::rk4_step;
    use swarmpc::mpc::config::{QpSolver, SpeedLimit};
    let mut total_resolves = 0;
    for (scenario, base, steps) in
        [(paper_scenario(), ControllerConfig::paper(), 40), (rigid_scenario(), ControllerConfig::rigid_body(), 20)]
    {
        let n = scenario.n_agents();
        let shipped = base.solver.qp_screening.expect("the shipped controllers screen rows");
        let mut cfgs = Vec::new();
        for (solver, screening) in [
            (QpSolver::Clarabel, None),
            (QpSolver::Riccati, None),
            (QpSolver::Riccati, Some(shipped)),
            (QpSolver::Clarabel, Some(0.0)),
        ] {
            let mut cfg = base.clone();
            cfg.solver.qp_lifted_states = true;
            cfg.solver.qp_solver = solver;
            cfg.solver.qp_screening = screening;
            // One QP step is compared; the closed loop driving the states is the SCP
            // without the extra iterations on unsafe iterates (with them it reaches
            // states whose QPs sit at an active trust-region bound, where the merits
            // of the two solvers differ by 4e-4 relative at this QP tolerance).
            cfg.solver.safety_iterations = 0;
            cfgs.push(cfg);
        }
        let mut left_out = vec![0; cfgs.len()];
        let mut resolves = vec![0; cfgs.len()];
        let designs: Vec<_> = (0..n).map(|i| design_agent(&cfgs[0], &scenario, i).unwrap()).collect();
        // The closed loop is driven by the Clarabel controllers.
        let mut drivers: Vec<DnmpcController> = (0..n)
            .map(|i| DnmpcController::new(&cfgs[0], scenario.agents[i].dynamics.clone(), designs[i].clone()).unwrap())
            .collect();
        let mut states: Vec<Vec<f64>> = scenario.agents.iter().map(|a| a.initial.clone()).collect();
        let mut seen = vec![vec![false; scenario.obstacles.len()]; n];
        let mut inbox = PlanInbox::new(n);
        let h = scenario.timing.control_period;
        let mut compared = 0;
        for k in 0..steps {
            let t = k as f64 * h;
            let views: Vec<_> = (0..n).map(|i| ideal_local_view(&scenario, &states, i, t, &mut seen[i])).collect();
            let mut inputs = Vec::new();
            for i in 0..n {
                if k % 4 == 1 {
                    let mut step = Vec::new();
                    for cfg in &cfgs {
                        let mut one = cfg.clone();
                        one.solver.max_iterations = 1;
                        // Tight QP tolerance: inputs at an active trust-region bound sit
                        // ~tol·1e2 inside it, and the merit's sensitivity there (slack
                        // penalty 1000 through the geometry) is ~1e4 per unit input.
                        // With the rigid body's speed cones (‖ṗ‖ ≤ v̄, at rest at their
                        // apex) Clarabel stops short of 1e-10 (InsufficientProgress at
                        // t = 0.1 s); 1e-9 is as tight as it gets there.
                        one.solver.qp_tolerance = if base.speed_limit == SpeedLimit::Off { 1e-10 } else { 1e-9 };
                        let mut c = DnmpcController::new(&one, scenario.agents[i].dynamics.clone(), designs[i].clone())
                            .unwrap();
                        let out = c.solve(&views[i], &inbox).unwrap();
                        assert_eq!(
                            out.report.fallback,
                            Fallback::None,
                            "{} agent {i} t {t:.1} {:?} {:?}: {}",
                            base.name,
                            cfg.solver.qp_solver,
                            cfg.solver.qp_screening,
                            out.report.qp_status
                        );
                        assert_eq!(out.report.qp_solver_fallbacks, 0, "{} agent {i} t {t:.1}", base.name);
                        let c = step.len();
                        left_out[c] += out.report.qp_screened_rows;
                        resolves[c] += out.report.qp_screening_resolves;
                        step.push((out.input, out.report.merit));
                    }
                    let a = &step[0];
                    for (c, b) in step.iter().enumerate().skip(1) {
                        let what = format!("{} agent {i} t {t:.1} variant {c}", base.name);
                        let tol = 1e-4 * (1.0 + views[i].input_bound);
                        for (x, y) in a.0.iter().zip(&b.0) {
                            assert!((x - y).abs() < tol, "{what}: clarabel {:?} riccati {:?}", a.0, b.0);
                        }
                        assert!(
                            (a.1 - b.1).abs() < 1e-4 * (1.0 + a.1.abs()),
                            "{what}: merit {} vs {} (inputs {:?} vs {:?})",
                            a.1,
                            b.1,
                            a.0,
                            b.0
                        );
                    }
                    compared += 1;
                }
                let out = drivers[i].solve(&views[i], &inbox).unwrap();
                inbox.deliver(&out.plan);
                inputs.push(out.input);
            }
            for i in 0..n {
                let mut next = vec![0.0; states[i].len()];
                rk4_step(scenario.agents[i].dynamics.as_dyn(), &states[i], &inputs[i], None, h, &mut next);
                states[i] = next;
            }
        }
        assert!(compared >= 10, "{compared}");
        assert_eq!((left_out[0], left_out[1]), (0, 0), "{}", base.name);
        assert!(left_out[2] > 0 && left_out[3] > 0, "{}: rows left out {left_out:?}", base.name);
        assert_eq!(resolves[..2], [0, 0], "{}", base.name);
        total_resolves += resolves[3];
    }
    // (the 6-DOF pair moves too little per step for its screened rows to come back)
    assert!(total_resolves > 0, "the re-solve path never ran");
}

/// A structured solve that fails (here: one interior-point iteration) goes to Clarabel,
/// and the report counts it; when Clarabel fails too, the documented fallback applies.
#[test]
fn structured_qp_failure_goes_to_clarabel_and_is_reported() {
    let scenario = paper_scenario();
    let mut cfg = ControllerConfig::paper();
    assert_eq!(cfg.solver.qp_solver, swarmpc::mpc::config::QpSolver::Riccati);
    let view = common::first_view(&scenario, 0);
    // Healthy: the structured solver takes the QP.
    let mut c = common::controller(&cfg, &scenario, 0);
    let out = c.solve(&view, &PlanInbox::new(3)).unwrap();
    assert_eq!(out.report.qp_solver_fallbacks, 0);
    assert_eq!(out.report.fallback, Fallback::None);
    // One iteration: neither solver converges; the hold input is applied and both
    // failures are in the report.
    cfg.solver.qp_max_iterations = 1;
    let mut c = common::controller(&cfg, &scenario, 0);
    let out = c.solve(&view, &PlanInbox::new(3)).unwrap();
    assert_eq!(out.report.qp_solver_fallbacks, 1);
    assert_eq!(out.report.status, SolveStatus::QpFailed);
    assert_eq!(out.report.fallback, Fallback::HoldInput);
}

/// `planned_inputs` is the input sequence of the applied plan: none before the first
/// solve, then N·m numbers whose first m are the applied input.
#[test]
fn planned_inputs_are_the_applied_plans_input_sequence() {
    let scenario = paper_scenario();
    let cfg = ControllerConfig::paper();
    let mut c = common::controller(&cfg, &scenario, 0);
    assert!(c.planned_inputs().is_none());
    let out = c.solve(&common::first_view(&scenario, 0), &PlanInbox::new(3)).unwrap();
    let seq = c.planned_inputs().unwrap();
    assert_eq!(seq.len(), c.design().horizon.steps * 2);
    assert_eq!(&seq[..2], &out.input[..]);
    c.reset();
    assert!(c.planned_inputs().is_none());
}

/// The paper's ρ(s) empties the tightened sets from stage 5 of the paper scenario; the
/// `incremental` tightening (the unicycle's own deviation bound) keeps every one of them
/// non-empty, `certify` states which guarantee each gives, and a model without such a
/// bound is refused with the field named.
#[test]
fn incremental_tightening_keeps_the_tightened_sets_non_empty_and_certify_says_why() {
    use swarmpc::mpc::config::Tightening;
    let scenario = paper_scenario();
    let paper = certify(&scenario, &ControllerConfig::paper()).unwrap();
    let a = &paper.agents[0];
    assert_eq!((a.first_empty_stage, a.tightening.as_str()), (Some(5), "paper"));
    assert!(a.tightening_guarantee.contains("Lipschitz"), "{}", a.tightening_guarantee);
    let mut cfg = ControllerConfig::paper();
    cfg.tightening = Tightening::Incremental;
    let cert = certify(&scenario, &cfg).unwrap();
    for a in &cert.agents {
        assert_eq!(a.first_empty_stage, None, "agent {}: {:?}", a.agent, a.tube);
        assert!(!a.tightened_sets_empty_at_any_stage);
        assert_eq!(a.tightening, "incremental");
        // ρ(T_p) = w̄T_p + ūw̄T_p²/2 with the configured w̄ = 0.1 and ū = 8√2
        let ub = 8.0 * std::f64::consts::SQRT_2;
        let want = 0.1 * 0.6 + 0.5 * ub * 0.1 * 0.36;
        assert!((a.tube.last().unwrap().radius - want).abs() < 1e-12, "{:?}", a.tube);
    }
    assert!(cert.notes.iter().any(|n| n.starts_with("tightening `incremental`")), "{:?}", cert.notes);
    // the controller runs with it (and its first interval's tube is the bound at h)
    let out = common::controller(&cfg, &scenario, 0).solve(&common::first_view(&scenario, 0), &PlanInbox::new(3));
    assert!(out.unwrap().input.iter().all(|x| x.is_finite()));
    // rigid bodies have no such bound: a config error naming the field
    let mut rigid = ControllerConfig::rigid_body();
    rigid.tightening = Tightening::Incremental;
    let err = certify(&rigid_scenario(), &rigid).unwrap_err().to_string();
    assert!(err.contains("tightening") && err.contains("rigid_body"), "{err}");
}

#[test]
fn certificate_says_whether_an_agent_not_yet_sensed_can_collide_within_a_period() {
    let scenario = paper_scenario();
    let mut cfg = ControllerConfig::paper();
    let (ub, w, h) = (8.0 * 2f64.sqrt(), 0.1 * 3f64.sqrt(), 0.1);
    // d − r_i − r_j − ε = 2 − 1 − 0.01; both agents at ū plus ‖w‖ close 2.297 m per period
    let e = certify(&scenario, &cfg).unwrap().agents[0].unsensed_encounter.clone();
    assert_eq!(e.holds, Some(false), "{}", e.statement);
    assert!((e.room - 0.99).abs() < 1e-12);
    assert!((e.closing_per_period.unwrap() - 2.0 * (ub + w) * h).abs() < 1e-12);
    let limit = e.speed_limit_that_holds.unwrap();
    assert!((limit - 0.5 * (0.99 - 2.0 * w * h) / h).abs() < 1e-12, "{limit}");
    assert!(e.statement.contains("FAILS") && e.statement.contains("speed_limit"));
    // `"sensing"` resolves to that limit, and the condition then holds for every agent
    cfg.speed_limit = SpeedLimit::Sensing;
    for a in certify(&scenario, &cfg).unwrap().agents {
        let e = a.unsensed_encounter;
        assert_eq!(e.holds, Some(true), "{}", e.statement);
        assert!((e.speed_bound.unwrap() - (limit + w)).abs() < 1e-12);
    }
    assert_eq!(design_agent(&cfg, &scenario, 0).unwrap().speed_limit, Some(limit));
    // 1 % above it fails again
    cfg.speed_limit = SpeedLimit::Fixed(1.01 * limit);
    assert_eq!(certify(&scenario, &cfg).unwrap().agents[0].unsensed_encounter.holds, Some(false));
    // a rigid body has no a-priori speed bound: not checked, and said so
    let rigid = certify(&rigid_scenario(), &ControllerConfig::rigid_body()).unwrap();
    let e = &rigid.agents[0].unsensed_encounter;
    assert_eq!(e.holds, None);
    assert!(e.statement.contains("no a-priori speed bound"), "{}", e.statement);
}

#[test]
fn a_speed_limit_bounds_every_applied_speed() {
    let scenario = paper_scenario();
    let mut cfg = ControllerConfig::paper();
    cfg.speed_limit = SpeedLimit::Sensing;
    let limit = design_agent(&cfg, &scenario, 0).unwrap().speed_limit.unwrap();
    let log = run(&scenario, &cfg, Plant::Nominal { fine_substeps: 4 }, Some(30), None).unwrap();
    let fastest = log.applied.iter().flat_map(|u| u.chunks(2).map(|a| a[0].abs())).fold(0.0, f64::max);
    assert!(fastest <= limit + 1e-12, "applied |v| {fastest} above the limit {limit}");
    // the limit binds: without it the same run goes faster
    let free = run(&scenario, &ControllerConfig::paper(), Plant::Nominal { fine_substeps: 4 }, Some(30), None).unwrap();
    let fastest_free = free.applied.iter().flat_map(|u| u.chunks(2).map(|a| a[0].abs())).fold(0.0, f64::max);
    assert!(fastest_free > limit + 1.0, "{fastest_free}");
}
