//! The paper's section 5 scenario on the nominal model (no world): the DNMPC must
//! reach all goals with the specifications of Problem 1 met at fine resolution.

mod common;

use swarmpc::mpc::ControllerConfig;
use swarmpc::rollout::{run, Plant};
use swarmpc::Scenario;

fn paper_scenario(duration: f64) -> Scenario {
    common::paper_scenario(duration)
}

/// Problem 1's safety specifications over 10 s, checked at 20 sub-steps per interval.
#[test]
fn paper_scenario_keeps_connectivity_clearance_and_input_bound_between_samples() {
    let scenario = paper_scenario(10.0);
    let cfg = ControllerConfig::paper();
    let log = run(&scenario, &cfg, Plant::Nominal { fine_substeps: 20 }, Some(100), None).expect("runs");
    let m = log.nominal_metrics.as_ref().unwrap();
    eprintln!("{}", serde_json::to_string_pretty(m).unwrap());
    assert!(m.min_neighbour_distance >= 1.01 && m.max_neighbour_distance <= 1.99, "{m:?}");
    assert!(m.min_obstacle_center_distance >= 1.51, "{m:?}");
    assert!(m.max_input_norm <= 8.0 * 2f64.sqrt() + 1e-9);
    assert_eq!(m.fallback_solves, 0);
}

/// The paper's claim that all agents reach their goals, with the paper's whole-horizon
/// inter-agent and connectivity constraints. The agents deadlock in front of the obstacle
/// gap when the tube part of late-stage violations is charged the full penalty, which is
/// why `solver.hard_tube_intervals` / `tube_penalty` exist (see the config).
#[test]
fn paper_scenario_reaches_all_goals_in_10s() {
    let scenario = paper_scenario(10.0);
    let cfg = ControllerConfig::paper();
    let log = run(&scenario, &cfg, Plant::Nominal { fine_substeps: 20 }, Some(100), None).expect("runs");
    let metrics = log.nominal_metrics.as_ref().unwrap();
    assert!(metrics.goal_reached.iter().all(|g| *g), "{}: {:?}", cfg.name, metrics.final_position_error);
}

#[test]
#[ignore]
fn explore() {
    let scenario = paper_scenario(10.0);
    let mut cfg = ControllerConfig::paper();
    if std::env::var("NOTIGHT").is_ok() {
        cfg.tightening = swarmpc::mpc::config::Tightening::None;
    }
    if let Ok(k) = std::env::var("IASTAGES") {
        cfg.inter_agent_stages = k.parse().ok();
    }
    let envf = |k: &str| std::env::var(k).ok().and_then(|s| s.parse::<f64>().ok());
    if let Some(v) = envf("TUBEPEN") {
        cfg.solver.tube_penalty = v;
    }
    if let Some(v) = envf("SLACKPEN") {
        cfg.solver.slack_penalty = v;
    }
    if let Some(v) = envf("TR") {
        cfg.solver.trust_region = v;
    }
    if let Some(v) = envf("ITERS") {
        cfg.solver.max_iterations = v as usize;
    }
    let steps: usize = std::env::var("STEPS").ok().and_then(|s| s.parse().ok()).unwrap_or(100);
    let log = run(&scenario, &cfg, Plant::Nominal { fine_substeps: 20 }, Some(steps), None).expect("runs");
    for k in (0..log.states.len()).step_by(5) {
        let s = &log.states[k];
        let r: Vec<String> =
            (0..3).map(|i| format!("({:.2},{:.2},{:.2})", s[3 * i], s[3 * i + 1], s[3 * i + 2])).collect();
        let d = log.diagnostics.get(k);
        let extra = d
            .map(|d| {
                d.reports
                    .iter()
                    .map(|r| format!("{:?}/{}/{:.2}/{:.1e}", r.status, r.scp_iterations, r.max_slack, r.wall_time_s))
                    .collect::<Vec<_>>()
                    .join(" ")
            })
            .unwrap_or_default();
        eprintln!("t={:.1} {} V={:.3?} {}", log.times[k], r.join(" "), log.lyapunov[k], extra);
    }
    for k in 6..9 {
        if let Some(r) = log.diagnostics.get(k).and_then(|d| d.reports.iter().find(|r| r.agent == 2)) {
            eprintln!(
                "  a2 t={:.1} z={:.3?} {:?} fb {:?} gd {} nom {:.3} nomviol {:.3} margins {:?}",
                log.times[k],
                &log.states[k][6..9],
                r.status,
                r.fallback,
                r.goal_directed_start,
                r.max_nominal_slack,
                r.max_nominal_violation,
                r.margins
            );
        }
    }
    for k in 0..log.states.len() {
        let s = &log.states[k];
        for i in 0..3 {
            for c in [[0.0, 2.0], [0.0, 5.5]] {
                let d = ((s[3 * i] - c[0]).powi(2) + (s[3 * i + 1] - c[1]).powi(2)).sqrt();
                if d < 1.52 {
                    let r = log.diagnostics.get(k).map(|d| {
                        format!(
                            "{:?} fb {:?} gd {} nom {:.3} margins {:?}",
                            d.reports.iter().find(|r| r.agent == i).map(|r| r.status),
                            d.reports.iter().find(|r| r.agent == i).map(|r| r.fallback),
                            d.reports.iter().find(|r| r.agent == i).is_some_and(|r| r.goal_directed_start),
                            d.reports.iter().find(|r| r.agent == i).map_or(0.0, |r| r.max_nominal_slack),
                            d.reports.iter().find(|r| r.agent == i).map(|r| r.margins.clone())
                        )
                    });
                    eprintln!(
                        "  close t={:.1} a{i} d={d:.4} z=({:.3},{:.3},{:.2}) {}",
                        log.times[k],
                        s[3 * i],
                        s[3 * i + 1],
                        s[3 * i + 2],
                        r.unwrap_or_default()
                    );
                }
            }
        }
    }
    eprintln!("{}", serde_json::to_string_pretty(&log.nominal_metrics).unwrap());
}
