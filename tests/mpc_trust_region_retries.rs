//! `solver.trust_region_retries`: rejected SCP steps that halve the trust region without
//! using up an iteration. Parsed with its default and range; on the 16-unicycle swarm
//! (configs/scenarios/unicycle_swarm16.json), whose agents start at rest in front of
//! obstacles, the shipped `unicycle` controller (3 retries) reaches every goal without a
//! hard violation, and the same controller without retries stalls: its standing agents
//! spend their iterations on rejected steps and keep u = 0.

use std::path::Path;

use swarmpc::mpc::{ControllerConfig, DnmpcPolicy};
use swarmpc::rollout::{run, Plant};
use swarmpc::safety::KINDS;
use swarmpc::world::World;
use swarmpc::Scenario;

fn unicycle_controller(retries: Option<serde_json::Value>) -> Result<ControllerConfig, String> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/controllers/unicycle_dnmpc.json");
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
    match retries {
        Some(r) => v["solver"]["trust_region_retries"] = r,
        None => {
            v["solver"].as_object_mut().unwrap().remove("trust_region_retries");
        }
    }
    ControllerConfig::from_value(&v).map_err(|e| e.to_string())
}

fn swarm16() -> Scenario {
    Scenario::from_path(&Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/scenarios/unicycle_swarm16.json")).unwrap()
}

#[test]
fn trust_region_retries_parse_with_their_default_and_range() {
    assert_eq!(unicycle_controller(None).unwrap().solver.trust_region_retries, 0);
    let shipped = unicycle_controller(Some(serde_json::json!(3))).unwrap();
    assert_eq!(shipped.solver.trust_region_retries, 3);
    // the key survives the round trip through JSON
    assert_eq!(ControllerConfig::from_value(&shipped.to_json()).unwrap().solver.trust_region_retries, 3);
    for bad in [serde_json::json!(-1), serde_json::json!(1001), serde_json::json!(0.5), serde_json::json!("3")] {
        let err = unicycle_controller(Some(bad.clone())).unwrap_err();
        assert!(err.contains("solver.trust_region_retries"), "{bad}: {err}");
    }
}

/// The first solve of the swarm's standing agents: with retries some of them need more
/// QPs than iterations and leave rest; without, every QP beyond the first counts and the
/// front agents keep their zero input.
#[test]
fn retried_steps_let_a_standing_unicycle_start() {
    let s = swarm16();
    let world = World::new(s.clone());
    let views: Vec<_> = (0..16).map(|i| world.local_view(i)).collect();
    let speeds = |cfg: &ControllerConfig| {
        let mut policy = DnmpcPolicy::new(&s, cfg).unwrap();
        let (u, diag) = policy.act(&views).unwrap();
        let qps: Vec<usize> = diag.reports.iter().map(|r| r.scp_iterations).collect();
        (u.chunks(2).map(|a| a[0].abs()).collect::<Vec<f64>>(), qps)
    };
    let with = unicycle_controller(Some(serde_json::json!(3))).unwrap();
    let max_qps = with.solver.max_iterations + with.solver.safety_iterations + 3;
    let (v3, qps3) = speeds(&with);
    let (v0, qps0) = speeds(&unicycle_controller(Some(serde_json::json!(0))).unwrap());
    assert!(qps3.iter().all(|&q| q <= max_qps), "{qps3:?}");
    let without = unicycle_controller(Some(serde_json::json!(0))).unwrap();
    let limit0 = without.solver.max_iterations + without.solver.safety_iterations;
    assert!(qps0.iter().all(|&q| q <= limit0), "{qps0:?}");
    let moving = |v: &[f64]| v.iter().filter(|&&x| x > 1e-3).count();
    assert!(moving(&v3) > moving(&v0), "speeds with retries {v3:?}, without {v0:?}");
}

fn closed_loop(cfg: &ControllerConfig) -> (usize, u64) {
    let log = run(&swarm16(), cfg, Plant::World, None, None).unwrap();
    let m = log.episode_metrics.as_ref().unwrap();
    let goals = m.agents.iter().filter(|a| a.goal_reached).count();
    let hard = KINDS.iter().map(|&k| m.totals.get(k).hard_violating_substeps).sum();
    (goals, hard)
}

/// Both of the controller's departures from the paper's solver settings matter here:
/// without retries the swarm stalls short of most goals (11 of 16), and with retries but
/// the two-interval safe-application rule it reaches more and collides (7 hard substeps).
#[test]
fn the_unicycle_swarm_reaches_its_goals_with_retries_and_the_whole_horizon_rule() {
    assert_eq!(closed_loop(&unicycle_controller(Some(serde_json::json!(3))).unwrap()), (16, 0));
    let (goals, _) = closed_loop(&unicycle_controller(Some(serde_json::json!(0))).unwrap());
    assert!(goals < 16, "{goals} goals without retries");
    let mut two = unicycle_controller(Some(serde_json::json!(3))).unwrap();
    two.solver.safety_intervals = 2;
    let (_, hard) = closed_loop(&two);
    assert!(hard > 0, "no hard violation with the two-interval rule");
}
