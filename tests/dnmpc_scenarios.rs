//! The reference policy solves every shipped 3D scenario (VMAS-style): the DNMPC with
//! `configs/controllers/rigid3d_dnmpc.json`, in closed loop with the Rapier world for
//! the scenario's whole episode, reaches every goal with zero hard violations of any
//! kind at substep resolution and never exceeds its input bound.

use std::path::Path;

use swarmpc::mpc::ControllerConfig;
use swarmpc::rollout::{run, Plant};
use swarmpc::safety::Kind;
use swarmpc::Scenario;

fn solves(scenario_file: &str) {
    let scenario = Scenario::from_path(&Path::new("configs/scenarios").join(scenario_file)).unwrap();
    let cfg = ControllerConfig::from_path(Path::new("configs/controllers/rigid3d_dnmpc.json")).unwrap();
    let log = run(&scenario, &cfg, Plant::World, None, None).unwrap();
    let m = log.episode_metrics.as_ref().unwrap();
    assert!(m.all_goals_reached, "{scenario_file}: {m}");
    for kind in [Kind::Boundary, Kind::Collision, Kind::Connectivity, Kind::Obstacle, Kind::Singularity] {
        let total = m.totals.get(kind);
        assert_eq!(total.hard_violating_substeps, 0, "{scenario_file} {}: {total:?}", kind.name());
    }
    for (k, u) in log.inputs.iter().enumerate() {
        for (i, a) in u.chunks(6).enumerate() {
            let norm = a.iter().map(|x| x * x).sum::<f64>().sqrt();
            let ubar = scenario.agents[i].input_bound;
            assert!(norm <= ubar + 1e-9, "{scenario_file}: step {k} agent {i}: |u| = {norm} > {ubar}");
        }
    }
}

#[test]
fn dnmpc_solves_rigid3d_swap4() {
    solves("rigid3d_swap4.json");
}

#[test]
fn dnmpc_solves_rigid3d_gravity_ring8() {
    solves("rigid3d_gravity_ring8.json");
}
