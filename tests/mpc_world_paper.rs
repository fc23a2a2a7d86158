//! The DNMPC in closed loop with the Rapier world on the paper's section 5 scenario;
//! the world's substep safety metrics are the judge.

mod common;

use swarmpc::mpc::ControllerConfig;
use swarmpc::rollout::{run, Plant};
use swarmpc::safety::Kind;
use swarmpc::Scenario;

fn paper() -> Scenario {
    common::paper_scenario(10.0)
}

/// The authors' variant (inter-agent constraints on the first 2 stages) reaches every
/// goal with zero hard violations at substep resolution.
#[test]
fn authors_variant_reaches_all_goals_in_the_world_without_hard_violations() {
    let cfg =
        ControllerConfig::from_path(std::path::Path::new("configs/controllers/paper_dnmpc_authors_code.json")).unwrap();
    let log = run(&paper(), &cfg, Plant::World, Some(60), None).unwrap();
    let m = log.episode_metrics.as_ref().unwrap();
    assert!(m.all_goals_reached, "{m}");
    for kind in [Kind::Boundary, Kind::Collision, Kind::Connectivity, Kind::Obstacle] {
        assert_eq!(m.totals.get(kind).hard_violating_substeps, 0, "{}: {:?}", kind.name(), m.totals.get(kind));
    }
    let ubar = 8.0 * 2f64.sqrt();
    for u in &log.inputs {
        for a in u.chunks(2) {
            assert!((a[0] * a[0] + a[1] * a[1]).sqrt() <= ubar + 1e-9);
        }
    }
    assert!(log.to_json()["diagnostics"][0]["reports"].is_array());
}

/// The paper's formulation (inter-agent and connectivity constraints over the whole
/// horizon, paper_dnmpc.json) in the world: every goal reached within 10 s; neighbour
/// distances in [1.01, 1.99], pair distances ≥ 1.01, obstacle centre distances ≥ 1.51 at
/// substep resolution (the world's tightened limits: margin ≥ ε); ‖u‖ ≤ ū; V_i below
/// ε_Ω from some time on.
#[test]
fn paper_formulation_reaches_all_goals_in_the_world_within_the_papers_bounds() {
    let cfg = ControllerConfig::from_path(std::path::Path::new("configs/controllers/paper_dnmpc.json")).unwrap();
    assert_eq!(cfg.inter_agent_stages, None);
    let log = run(&paper(), &cfg, Plant::World, Some(100), None).unwrap();
    let m = log.episode_metrics.as_ref().unwrap();
    assert!(m.all_goals_reached, "{m}");
    for kind in [Kind::Boundary, Kind::Collision, Kind::Connectivity, Kind::Obstacle] {
        assert_eq!(m.totals.get(kind).hard_violating_substeps, 0, "{}: {:?}", kind.name(), m.totals.get(kind));
        assert_eq!(m.totals.get(kind).tight_violating_substeps, 0, "{}: {:?}", kind.name(), m.totals.get(kind));
    }
    let ubar = 8.0 * 2f64.sqrt();
    for u in &log.inputs {
        for a in u.chunks(2) {
            assert!((a[0] * a[0] + a[1] * a[1]).sqrt() <= ubar + 1e-9);
        }
    }
    for i in 0..3 {
        let last = log.lyapunov.last().unwrap()[i];
        assert!(last < log.eps_omega[i], "agent {i}: V = {last}");
    }
}

/// The paper's 100 s run (Fig. V zoom): with the disturbance 0.1 sin 2t, every V_i falls
/// below ε_Ω within 10 s and stays there through 100 s; no hard or tightened violation.
#[test]
fn paper_formulation_keeps_every_agent_in_the_terminal_set_over_100s() {
    let cfg = ControllerConfig::from_path(std::path::Path::new("configs/controllers/paper_dnmpc.json")).unwrap();
    let mut sc = paper();
    sc.episode.duration = 100.0;
    let log = run(&sc, &cfg, Plant::World, Some(1000), None).unwrap();
    let m = log.episode_metrics.as_ref().unwrap();
    assert!(m.all_goals_reached, "{m}");
    for kind in [Kind::Boundary, Kind::Collision, Kind::Connectivity, Kind::Obstacle] {
        assert_eq!(m.totals.get(kind).tight_violating_substeps, 0, "{}: {:?}", kind.name(), m.totals.get(kind));
    }
    for i in 0..3 {
        let after: Vec<(f64, f64)> =
            log.times.iter().zip(&log.lyapunov).filter(|(t, _)| **t >= 10.0).map(|(t, v)| (*t, v[i])).collect();
        let worst = after.iter().cloned().fold((0.0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
        assert!(
            worst.1 < log.eps_omega[i],
            "agent {i}: V = {} at t = {} (ε_Ω = {})",
            worst.1,
            worst.0,
            log.eps_omega[i]
        );
    }
}

/// Measurement helper (not a check): CONFIG=path STEPS=n TUBEPEN=x, prints the world's
/// episode metrics and solve times.
#[test]
#[ignore]
fn explore_world() {
    let path = std::env::var("CONFIG").unwrap_or_else(|_| "configs/controllers/paper_dnmpc.json".into());
    let mut cfg = ControllerConfig::from_path(std::path::Path::new(&path)).unwrap();
    let envf = |k: &str| std::env::var(k).ok().and_then(|s| s.parse::<f64>().ok());
    if let Some(v) = envf("TUBEPEN") {
        cfg.solver.tube_penalty = v;
    }
    if let Some(v) = envf("SLACKPEN") {
        cfg.solver.slack_penalty = v;
    }
    if let Some(v) = envf("ITERS") {
        cfg.solver.max_iterations = v as usize;
    }
    if let Some(v) = envf("TR") {
        cfg.solver.trust_region = v;
    }
    let steps = envf("STEPS").map_or(100, |v| v as usize);
    let mut sc = paper();
    sc.episode.duration = steps as f64 * 0.1;
    let log = run(&sc, &cfg, Plant::World, Some(steps), None).unwrap();
    for k in (0..log.states.len()).step_by(5) {
        let s = &log.states[k];
        let r: Vec<String> =
            (0..3).map(|i| format!("({:.2},{:.2},{:.2})", s[3 * i], s[3 * i + 1], s[3 * i + 2])).collect();
        eprintln!("t={:.1} {} V={:.4?}", log.times[k], r.join(" "), log.lyapunov[k]);
    }
    let m = log.episode_metrics.as_ref().unwrap();
    eprintln!("goals {} totals {}", m.all_goals_reached, serde_json::to_value(&m.totals).unwrap());
    if std::env::var("VIOL").is_ok() {
        for (k, d) in log.diagnostics.iter().enumerate() {
            for r in &d.reports {
                let bad = [r.margins.obstacle, r.margins.inter_agent, r.margins.connectivity]
                    .iter()
                    .any(|m| m.is_some_and(|m| m < 0.0));
                if bad || r.max_nominal_slack > 1e-6 {
                    eprintln!(
                        "  viol t={:.1} a{} {:?} hold {:?} gd {} nom {:.4} margins {:?}",
                        log.times[k],
                        r.agent,
                        r.status,
                        r.fallback,
                        r.goal_directed_start,
                        r.max_nominal_slack,
                        r.margins
                    );
                }
            }
        }
    }
    if let Some((t0, t1)) = std::env::var("SHOW")
        .ok()
        .and_then(|s| s.split_once(',').map(|(a, b)| (a.parse::<f64>().unwrap(), b.parse::<f64>().unwrap())))
    {
        for (k, d) in log.diagnostics.iter().enumerate() {
            if log.times[k] < t0 || log.times[k] > t1 {
                continue;
            }
            let s = &log.states[k];
            for r in &d.reports {
                let i = r.agent;
                eprintln!(
                    "  t={:.1} a{} z=({:.3},{:.3},{:.2}) {:?}/{} fb {:?} slack {:.3} nom {:.4} tightviol {:.4} margins {:?} u={:.2?}",
                    r.time, i, s[3 * i], s[3 * i + 1], s[3 * i + 2], r.status, r.scp_iterations, r.fallback, r.max_slack, r.max_nominal_slack, r.max_tightened_violation, r.margins, &log.inputs[k][2 * i..2 * i + 2]
                );
            }
        }
    }
    let reps: Vec<_> = log.diagnostics.iter().flat_map(|d| d.reports.iter()).collect();
    let nr = reps.len() as f64;
    let avg = |f: &dyn Fn(&swarmpc::mpc::SolveReport) -> f64| reps.iter().map(|r| f(r)).sum::<f64>() / nr;
    eprintln!(
        "per solve: wall {:.2} ms, in Clarabel {:.2} ms, SCP iterations {:.2}, QP iterations {:.1}, rebuilds {:.2}; last QP vars {:.0} rows {:.0} cones {:.0} nnz {:.0}",
        1e3 * avg(&|r| r.wall_time_s), 1e3 * avg(&|r| r.qp_wall_time_s), avg(&|r| r.scp_iterations as f64), avg(&|r| r.qp_iterations as f64),
        avg(&|r| r.solver_rebuilds as f64), avg(&|r| r.qp_variables as f64), avg(&|r| r.qp_rows as f64), avg(&|r| r.qp_cones as f64), avg(&|r| r.qp_nonzeros as f64)
    );
    let mut worst_u: f64 = 0.0;
    for u in &log.inputs {
        for a in u.chunks(2) {
            worst_u = worst_u.max((a[0] * a[0] + a[1] * a[1]).sqrt());
        }
    }
    // first time after which V_i < eps_omega for good
    let n = log.lyapunov.len();
    let stay: Vec<Option<f64>> = (0..3)
        .map(|i| {
            let mut k = n;
            while k > 0 && log.lyapunov[k - 1][i] < log.eps_omega[i] {
                k -= 1;
            }
            (k < n).then(|| log.times[k])
        })
        .collect();
    for i in 0..3 {
        let above: Vec<String> = (0..n)
            .filter(|&k| log.times[k] > 5.0 && log.lyapunov[k][i] >= log.eps_omega[i])
            .take(8)
            .map(|k| format!("{:.1}:{:.4}", log.times[k], log.lyapunov[k][i]))
            .collect();
        eprintln!("agent {i}: V >= eps_omega after 5 s at {above:?}");
    }
    eprintln!(
        "max|u| {worst_u:.4} V stays below eps_omega from {stay:?}; solve median/p90/max {:.2}/{:.2}/{:.2} ms",
        log.solve_time_median_s * 1e3,
        log.solve_time_p90_s * 1e3,
        log.solve_time_max_s * 1e3
    );
}
