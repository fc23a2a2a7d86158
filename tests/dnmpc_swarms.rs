//! The shipped swarm scenarios (configs/scenarios/{unicycle,rigid3d}_swarm{16,32,64}.json,
//! scripts/make_scenarios.py): they load with lattice neighbour sets and obstacles at a
//! fixed density, the model's default controller accepts them at every size, one DNMPC
//! step of the 16-agent ones gives every agent a plan, and the concurrent flow on a swarm
//! is deterministic. Timing is measured in bench/scale.py, not here.

use std::path::Path;

use swarmpc::mpc::config::FlowMode;
use swarmpc::mpc::{ControllerConfig, DnmpcPolicy};
use swarmpc::world::{view_capacity, World};
use swarmpc::Scenario;

/// (scenario prefix, default controller of the model, lattice dimension).
const MODELS: [(&str, &str, usize); 2] =
    [("unicycle_swarm", "unicycle_dnmpc", 2), ("rigid3d_swarm", "rigid_body_dnmpc", 3)];

fn scenario(prefix: &str, n: usize) -> Scenario {
    let path = Path::new("configs/scenarios").join(format!("{prefix}{n}.json"));
    Scenario::from_path(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn start(s: &Scenario, i: usize) -> [f64; 3] {
    s.model().position(&s.agents[i].initial)
}

fn controller(name: &str) -> ControllerConfig {
    ControllerConfig::from_path(&Path::new("configs/controllers").join(format!("{name}.json"))).unwrap()
}

#[test]
fn swarm_scenarios_have_local_neighbour_sets_and_a_fixed_obstacle_density() {
    for (prefix, ctrl, dim) in MODELS {
        let cfg = controller(ctrl);
        for n in [16, 32, 64] {
            let s = scenario(prefix, n);
            assert_eq!(s.n_agents(), n, "{prefix}{n}");
            assert_eq!(4 * s.obstacles.len(), n, "{prefix}{n}: one obstacle per four agents");
            for (i, nb) in s.neighbours.iter().enumerate() {
                // the lattice neighbours: 1.5 m away, at most 2 per axis
                assert!(!nb.is_empty() && nb.len() <= 2 * dim, "{prefix}{n} agent {i}: {nb:?}");
                for &j in nb {
                    let d = swarmpc::geometry::dist(start(&s, i), start(&s, j));
                    assert!((d - 1.5).abs() < 1e-9, "{prefix}{n}: agents {i}, {j} are {d} m apart");
                }
            }
            // the controller accepts every size (its workspaces are sized by the local view)
            cfg.check_against(&s).unwrap_or_else(|e| panic!("{prefix}{n} with {ctrl}: {e}"));
        }
        // the 64-agent lattice has interior agents: all 2·dim lattice neighbours
        let full = scenario(prefix, 64).neighbours.iter().map(Vec::len).max().unwrap();
        assert_eq!(full, 2 * dim, "{prefix}");
    }
}

#[test]
fn the_view_capacity_is_local_where_the_packing_bound_is_below_n() {
    // unicycles r 0.5, d 2: at most ((2 + 0.5)/0.5)^2 - 1 = 24 agents in range, plus N_i
    let s = scenario("unicycle_swarm", 64);
    for i in 0..64 {
        assert_eq!(view_capacity(&s, i), 24 + s.neighbours[i].len(), "agent {i}");
    }
    // rigid bodies r 0.4, d 2: 215 in range, above the 63 others of the scenario
    let s = scenario("rigid3d_swarm", 64);
    assert!((0..64).all(|i| view_capacity(&s, i) == 63));
    // what the world senses stays within it
    let world = World::new(scenario("unicycle_swarm", 64));
    for i in 0..64 {
        assert!(world.local_view(i).sensed.len() <= view_capacity(world.scenario(), i));
    }
}

#[test]
fn one_dnmpc_step_on_the_16_agent_swarms_gives_every_agent_a_plan() {
    for (prefix, ctrl, _) in MODELS {
        let s = scenario(prefix, 16);
        let cfg = controller(ctrl);
        let mut policy = DnmpcPolicy::new(&s, &cfg).unwrap();
        let world = World::new(s.clone());
        let views: Vec<_> = (0..16).map(|i| world.local_view(i)).collect();
        let (u, diag) = policy.act(&views).unwrap();
        let m = s.model().n_input();
        assert_eq!(u.len(), 16 * m);
        assert_eq!(diag.reports.len(), 16);
        for (i, plan) in policy.published_plans().into_iter().enumerate() {
            let plan = plan.unwrap_or_else(|| panic!("{prefix}16: agent {i} published no plan"));
            assert_eq!(plan.agent, i);
            let steps = policy.controller(i).unwrap().design().horizon.steps;
            assert_eq!(plan.positions.len(), steps * cfg.intersample_points + 1, "{prefix}16 agent {i}");
            assert!(plan.positions.iter().flatten().all(|x| x.is_finite()));
            // the plan starts at the agent's position
            let p0 = start(&s, i);
            assert!(swarmpc::geometry::dist(plan.positions[0], p0) < 1e-9, "{prefix}16 agent {i}");
            let a = &u[i * m..(i + 1) * m];
            let norm = a.iter().map(|x| x * x).sum::<f64>().sqrt();
            assert!(norm <= s.agents[i].input_bound + 1e-9, "{prefix}16 agent {i}: |u| = {norm}");
            assert!(diag.reports[i].applied_safe, "{prefix}16 agent {i}: {:?}", diag.reports[i]);
        }
        // the sensed set is local: an agent of the lattice senses at most its 2·dim
        // neighbours and the diagonal ones that come within d
        assert!(views.iter().all(|v| v.sensed.len() <= 8 + 2), "{prefix}16");
    }
}

/// Inputs and published plans of `steps` concurrent-flow steps in closed loop with the
/// world, as bits.
fn concurrent_run(s: &Scenario, cfg: &ControllerConfig, seed: u64, steps: usize) -> Vec<u64> {
    let mut policy = DnmpcPolicy::new(s, cfg).unwrap();
    policy.reset(Some(seed));
    let mut world = World::new(s.clone());
    let mut bits = Vec::new();
    for _ in 0..steps {
        let views: Vec<_> = (0..s.n_agents()).map(|i| world.local_view(i)).collect();
        let (u, diag) = policy.act(&views).unwrap();
        bits.extend(u.iter().map(|x| x.to_bits()));
        bits.extend(diag.bytes_received.iter().map(|&b| b as u64));
        bits.push(diag.dropped_messages as u64);
        for plan in policy.published_plans().into_iter().flatten() {
            bits.extend(plan.positions.iter().flatten().map(|x| x.to_bits()));
        }
        world.step(&u).unwrap();
    }
    bits
}

#[test]
fn the_concurrent_flow_on_a_swarm_is_deterministic() {
    let s = scenario("unicycle_swarm", 16);
    let mut cfg = controller("unicycle_dnmpc");
    cfg.flow = FlowMode::Concurrent;
    // dropped messages draw from the seeded generator, so the seed matters
    cfg.communication.drop_probability = 0.2;
    let a = concurrent_run(&s, &cfg, 7, 4);
    let b = concurrent_run(&s, &cfg, 7, 4);
    assert!(a == b, "same seed, different bits");
    // and a different seed draws other drops
    assert!(concurrent_run(&s, &cfg, 8, 4) != a);
}
