//! Time the DNMPC steps of a scenario in closed loop with the world:
//! `cargo run --release --example dnmpc_swarm -- SCENARIO.json CONTROLLER.json [STEPS] [concurrent]`.
//! Prints per step the wall time of `DnmpcPolicy::act` and of building the local views,
//! and per agent the median and p90 of the solve times.

use std::path::Path;
use std::time::Instant;

use swarmpc::mpc::config::FlowMode;
use swarmpc::mpc::{ControllerConfig, DnmpcPolicy};
use swarmpc::world::World;
use swarmpc::Scenario;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let scenario = Scenario::from_path(Path::new(&args[1])).unwrap();
    let mut cfg = ControllerConfig::from_path(Path::new(&args[2])).unwrap();
    let steps: usize = args.get(3).map_or(10, |s| s.parse().unwrap());
    if args.get(4).is_some_and(|s| s == "concurrent") {
        cfg.flow = FlowMode::Concurrent;
    }
    let t = Instant::now();
    let mut policy = DnmpcPolicy::new(&scenario, &cfg).unwrap();
    let build = t.elapsed().as_secs_f64();
    let mut world = World::new(scenario.clone());
    let (mut acts, mut views_t, mut solves) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..steps {
        let t = Instant::now();
        let views: Vec<_> = (0..world.n_agents()).map(|i| world.local_view(i)).collect();
        views_t.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        let (u, diag) = policy.act(&views).unwrap();
        acts.push(t.elapsed().as_secs_f64());
        solves.extend(diag.reports.iter().map(|r| r.wall_time_s));
        world.step(&u).unwrap();
    }
    solves.sort_by(f64::total_cmp);
    let q = |p: f64| solves[((solves.len() - 1) as f64 * p).round() as usize];
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    println!(
        "{} agents: build {:.3} s, act {:.3} ms/step, views {:.3} ms/step, solve median {:.3} ms p90 {:.3} ms, act/agent {:.3} ms",
        scenario.n_agents(),
        build,
        1e3 * mean(&acts),
        1e3 * mean(&views_t),
        1e3 * q(0.5),
        1e3 * q(0.9),
        1e3 * mean(&acts) / scenario.n_agents() as f64
    );
}
