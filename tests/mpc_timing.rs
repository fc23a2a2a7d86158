//! Solve-time measurement (not an assertion): run in release,
//! `cargo test --release --test mpc_timing -- --ignored --nocapture`.
//! Prints per-solve wall time (median, p90, max) for the paper scenario (nominal
//! plant and Rapier world) and for two 6-DOF rigid bodies with horizon 10.

mod common;

use std::time::Instant;

use swarmpc::mpc::ControllerConfig;
use swarmpc::rollout::{run, Plant};
use swarmpc::Scenario;

fn paper(duration: f64) -> Scenario {
    common::paper_scenario(duration)
}

/// Per-solve averages of a run: wall, Clarabel, SCP and QP iterations, rebuilds, QP size.
fn breakdown(diagnostics: &[swarmpc::mpc::StepDiagnostics]) -> String {
    let reps: Vec<_> = diagnostics.iter().flat_map(|d| d.reports.iter()).collect();
    let nr = reps.len().max(1) as f64;
    let avg = |f: &dyn Fn(&swarmpc::mpc::SolveReport) -> f64| reps.iter().map(|r| f(r)).sum::<f64>() / nr;
    let mut statuses: std::collections::BTreeMap<String, usize> = Default::default();
    for r in &reps {
        *statuses.entry(format!("{:?}/{}", r.status, r.qp_status)).or_default() += 1;
    }
    // Clarabel time of one-QP solves that updated the solver in place vs rebuilt it.
    let one = |rebuilt: bool| {
        let v: Vec<f64> = reps
            .iter()
            .filter(|r| r.scp_iterations == 1 && (r.solver_rebuilds > 0) == rebuilt)
            .map(|r| r.qp_wall_time_s)
            .collect();
        (1e3 * v.iter().sum::<f64>() / v.len().max(1) as f64, v.len())
    };
    let (upd, rbd) = (one(false), one(true));
    let fallbacks: usize = reps.iter().map(|r| r.qp_solver_fallbacks).sum();
    let resolves: usize = reps.iter().map(|r| r.qp_screening_resolves).sum();
    let screened = reps.iter().map(|r| r.qp_screened_rows as f64).sum::<f64>() / reps.len().max(1) as f64;
    let mut scp_hist: std::collections::BTreeMap<usize, usize> = Default::default();
    for r in &reps {
        *scp_hist.entry(r.scp_iterations).or_default() += 1;
    }
    format!(
        "{statuses:?}; SCP iterations {scp_hist:?}; screening re-solves {resolves}, rows left out {screened:.0}; structured-solver fallbacks {}; one-QP solves: updated {:.3} ms (n = {}), rebuilt {:.3} ms (n = {})\n  per solve: wall {:.3} ms, Clarabel {:.3} ms, SCP it {:.2}, QP it {:.1}, rebuilds {:.2}; QP vars {:.0} rows {:.0} cones {:.0} nnz {:.0}",
        fallbacks,
        upd.0,
        upd.1,
        rbd.0,
        rbd.1,
        1e3 * avg(&|r| r.wall_time_s),
        1e3 * avg(&|r| r.qp_wall_time_s),
        avg(&|r| r.scp_iterations as f64),
        avg(&|r| r.qp_iterations as f64),
        avg(&|r| r.solver_rebuilds as f64),
        avg(&|r| r.qp_variables as f64),
        avg(&|r| r.qp_rows as f64),
        avg(&|r| r.qp_cones as f64),
        avg(&|r| r.qp_nonzeros as f64)
    )
}

/// Measurement overrides from the environment: QPTOL, EQUIL, PREDTOL, ITERS, LIFTED, QPREFINE,
/// QPSOLVER=riccati|clarabel.
fn overrides(mut cfg: ControllerConfig) -> ControllerConfig {
    let envf = |k: &str| std::env::var(k).ok().and_then(|s| s.parse::<f64>().ok());
    if let Some(v) = envf("QPTOL") {
        cfg.solver.qp_tolerance = v;
    }
    if let Some(v) = envf("EQUIL") {
        cfg.solver.qp_equilibrate_iterations = v as u32;
    }
    if let Some(v) = envf("PREDTOL") {
        cfg.solver.predicted_tolerance = v;
    }
    if let Some(v) = envf("ITERS") {
        cfg.solver.max_iterations = v as usize;
    }
    if let Some(v) = envf("LIFTED") {
        cfg.solver.qp_lifted_states = v > 0.0;
    }
    match std::env::var("QPSOLVER").as_deref() {
        Ok("riccati") => {
            cfg.solver.qp_lifted_states = true;
            cfg.solver.qp_solver = swarmpc::mpc::config::QpSolver::Riccati;
        }
        Ok("clarabel") => cfg.solver.qp_solver = swarmpc::mpc::config::QpSolver::Clarabel,
        _ => {}
    }
    if let Some(v) = envf("TRUST") {
        cfg.solver.trust_region = v;
    }
    if let Some(v) = envf("QPSCREEN") {
        cfg.solver.qp_screening = (v >= 0.0).then_some(v);
    }
    if let Some(v) = envf("QPREFINE") {
        cfg.solver.qp_iterative_refinement = v > 0.0;
    }
    cfg
}

fn rigid() -> Scenario {
    Scenario::from_json_str(
        r#"{"name": "two_spheres", "workspace": {"center": [0, 0, 0], "radius": 10},
        "agents": [
          {"radius": 0.5, "sensing_range": 3.0, "input_bound": 10, "initial": [-2, 0, 0, 0, 0, 0], "goal": [2, 0.5, 0.3, 0, 0, 0.2]},
          {"radius": 0.5, "sensing_range": 3.0, "input_bound": 10, "initial": [-0.8, 0, 0, 0, 0, 0], "goal": [3.2, 0.5, 0, 0, 0, 0]}
        ],
        "obstacles": [{"center": [0.5, 0.2, 0], "radius": 0.4}],
        "disturbance": {"model": "uniform", "bound": 0.0001},
        "timing": {"control_period": 0.1, "substeps": 10}}"#,
    )
    .unwrap()
}

#[test]
#[ignore]
fn print_solve_times() {
    for (name, cfg) in [
        ("paper_dnmpc", ControllerConfig::paper()),
        (
            "paper_dnmpc_authors_code",
            ControllerConfig::from_path(std::path::Path::new("configs/controllers/paper_dnmpc_authors_code.json"))
                .unwrap(),
        ),
    ] {
        let cfg = overrides(cfg);
        let t0 = Instant::now();
        let log = run(&paper(10.0), &cfg, Plant::Nominal { fine_substeps: 20 }, Some(100), None).unwrap();
        let m = log.nominal_metrics.as_ref().unwrap();
        println!(
            "{name} nominal 10 s: whole loop {:.3} s; solve median {:.3} ms p90 {:.3} ms max {:.3} ms; goals {:?} final errors {:.2?}; neighbour [{:.3}, {:.3}] obstacle-centre min {:.3}; softened {} fallback {}",
            t0.elapsed().as_secs_f64(), 1e3 * log.solve_time_median_s, 1e3 * log.solve_time_p90_s, 1e3 * log.solve_time_max_s,
            m.goal_reached, m.final_position_error, m.min_neighbour_distance, m.max_neighbour_distance, m.min_obstacle_center_distance,
            m.softened_solves, m.fallback_solves
        );
        println!("  {}", breakdown(&log.diagnostics));
        let t0 = Instant::now();
        match run(&paper(10.0), &cfg, Plant::World, Some(100), None) {
            Ok(w) => {
                println!(
                    "{name} world 10 s: whole loop {:.3} s; solve median {:.3} ms p90 {:.3} ms max {:.3} ms; all goals {}; totals {}",
                    t0.elapsed().as_secs_f64(),
                    1e3 * w.solve_time_median_s,
                    1e3 * w.solve_time_p90_s,
                    1e3 * w.solve_time_max_s,
                    w.episode_metrics.as_ref().unwrap().all_goals_reached,
                    serde_json::to_value(&w.episode_metrics.as_ref().unwrap().totals).unwrap()
                );
                println!("  {}", breakdown(&w.diagnostics));
            }
            Err(e) => println!("{name} world: {e}"),
        }
    }
    if std::env::var("SKIPRIGID").is_ok() {
        return;
    }
    let t0 = Instant::now();
    let log =
        run(&rigid(), &overrides(ControllerConfig::rigid_body()), Plant::Nominal { fine_substeps: 10 }, Some(50), None)
            .unwrap();
    let m = log.nominal_metrics.as_ref().unwrap();
    println!(
        "rigid_body_dnmpc (2 agents, horizon 10) nominal 5 s: whole loop {:.3} s; solve median {:.3} ms p90 {:.3} ms max {:.3} ms; goals {:?} errors {:.3?}; min pair gap {:.3} obstacle gap {:.3}; softened {} fallback {}",
        t0.elapsed().as_secs_f64(), 1e3 * log.solve_time_median_s, 1e3 * log.solve_time_p90_s, 1e3 * log.solve_time_max_s,
        m.goal_reached, m.final_position_error, m.min_pair_gap, m.min_obstacle_gap, m.softened_solves, m.fallback_solves
    );
    println!("  {}", breakdown(&log.diagnostics));
}

#[test]
#[ignore]
fn print_rigid_scenarios_in_the_world() {
    for path in ["configs/scenarios/rigid3d_swap4.json", "configs/scenarios/rigid3d_gravity_ring8.json"] {
        let scenario = Scenario::from_path(std::path::Path::new(path)).unwrap();
        let t0 = Instant::now();
        let cfg = ControllerConfig::from_path(std::path::Path::new("configs/controllers/rigid3d_dnmpc.json")).unwrap();
        match run(&scenario, &cfg, Plant::World, None, None) {
            Ok(w) => println!(
                "{path}: {} steps in {:.1} s; solve median {:.2} ms p90 {:.2} ms max {:.2} ms; all_goals_reached {}; totals {}",
                w.inputs.len(), t0.elapsed().as_secs_f64(), 1e3 * w.solve_time_median_s, 1e3 * w.solve_time_p90_s, 1e3 * w.solve_time_max_s,
                w.episode_metrics.as_ref().unwrap().all_goals_reached, serde_json::to_value(&w.episode_metrics.as_ref().unwrap().totals).unwrap()
            ),
            Err(e) => println!("{path}: {e}"),
        }
    }
}

/// Measurement helper: SCEN=path STEPS=n (and the overrides above), per-solve breakdown and world totals.
#[test]
#[ignore]
fn explore_rigid_world() {
    let path = std::env::var("SCEN").unwrap_or_else(|_| "configs/scenarios/rigid3d_swap4.json".into());
    let steps: usize = std::env::var("STEPS").ok().and_then(|s| s.parse().ok()).unwrap_or(40);
    let scenario = Scenario::from_path(std::path::Path::new(&path)).unwrap();
    let mut cfg =
        overrides(ControllerConfig::from_path(std::path::Path::new("configs/controllers/rigid3d_dnmpc.json")).unwrap());
    if let Some(v) = std::env::var("ITERS").ok().and_then(|s| s.parse::<usize>().ok()) {
        cfg.solver.max_iterations = v;
    }
    if let Some(v) = std::env::var("TUBEPEN").ok().and_then(|s| s.parse::<f64>().ok()) {
        cfg.solver.tube_penalty = v;
    }
    if let Some(v) = std::env::var("HARD").ok().and_then(|s| s.parse::<usize>().ok()) {
        cfg.solver.hard_tube_intervals = v;
    }
    let t0 = Instant::now();
    let w = run(&scenario, &cfg, Plant::World, Some(steps), None).unwrap();
    let reps: Vec<_> = w.diagnostics.iter().flat_map(|d| d.reports.iter()).collect();
    let nr = reps.len() as f64;
    let avg = |f: &dyn Fn(&swarmpc::mpc::SolveReport) -> f64| reps.iter().map(|r| f(r)).sum::<f64>() / nr;
    println!(
        "{path}: {steps} steps in {:.1} s; median {:.1} ms; per solve: wall {:.1} ms, Clarabel {:.1} ms, SCP it {:.2}, QP it {:.1}, fallbacks {}; QP vars {:.0} rows {:.0} cones {:.0} nnz {:.0}",
        t0.elapsed().as_secs_f64(), 1e3 * w.solve_time_median_s, 1e3 * avg(&|r| r.wall_time_s), 1e3 * avg(&|r| r.qp_wall_time_s),
        avg(&|r| r.scp_iterations as f64), avg(&|r| r.qp_iterations as f64), reps.iter().filter(|r| r.fallback != swarmpc::mpc::Fallback::None).count(),
        avg(&|r| r.qp_variables as f64), avg(&|r| r.qp_rows as f64), avg(&|r| r.qp_cones as f64), avg(&|r| r.qp_nonzeros as f64)
    );
    for (k, d) in w.diagnostics.iter().enumerate() {
        for r in &d.reports {
            if r.margins.connectivity.is_some_and(|m| m < 0.0) || r.max_nominal_slack > 1e-4 {
                println!(
                    "  t={:.1} a{} {:?} {} it {} fb {:?} nom {:.3} margins {:?}",
                    w.times[k],
                    r.agent,
                    r.status,
                    r.qp_status,
                    r.qp_iterations,
                    r.fallback,
                    r.max_nominal_slack,
                    r.margins
                );
            }
        }
    }
    println!(
        "all_goals_reached {}; totals {}",
        w.episode_metrics.as_ref().unwrap().all_goals_reached,
        serde_json::to_value(&w.episode_metrics.as_ref().unwrap().totals).unwrap()
    );
}
