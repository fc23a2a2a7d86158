//! Refactors keep behaviour: trajectories of every shipped scenario × controller pair, of
//! the nominal closed loop and of random scenarios (world, RL task and DNMPC) hash to the
//! values recorded in `tests/data/bit_identity.json`. The hashes cover the bits of every
//! state, input, Lyapunov value, observation, reward, cost and margin, and the episode
//! metrics; wall-clock times are left out.
//!
//! A deliberate behaviour change re-records the file with `SWARMPC_BLESS=1 cargo test
//! --release --test bit_identity` (and says why in its commit).

use std::collections::BTreeMap;
use std::path::Path;

use serde_json::Value;
use swarmpc::config::random::{random_scenario, RandomRanges};
use swarmpc::mpc::{ControllerConfig, StepDiagnostics};
use swarmpc::rng::Rng;
use swarmpc::rollout::{run, Plant, RunLog};
use swarmpc::task::{Batch, TaskSettings};
use swarmpc::Scenario;

const GOLDEN: &str = "tests/data/bit_identity.json";

/// FNV-1a over 64-bit words.
struct Hasher(u64);

impl Hasher {
    fn new() -> Hasher {
        Hasher(0xcbf2_9ce4_8422_2325)
    }
    fn word(&mut self, w: u64) {
        for b in w.to_le_bytes() {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    fn f64s(&mut self, xs: &[f64]) {
        self.word(xs.len() as u64);
        xs.iter().for_each(|x| self.word(x.to_bits()));
    }
    fn f32s(&mut self, xs: &[f32]) {
        self.word(xs.len() as u64);
        xs.iter().for_each(|x| self.word(u64::from(x.to_bits())));
    }
    fn bools(&mut self, xs: &[bool]) {
        self.word(xs.len() as u64);
        xs.iter().for_each(|&x| self.word(u64::from(x)));
    }
    fn text(&mut self, s: &str) {
        self.word(s.len() as u64);
        s.bytes().for_each(|b| self.word(u64::from(b)));
    }
    fn hex(&self) -> String {
        format!("{:016x}", self.0)
    }
}

fn scenario(name: &str) -> Scenario {
    Scenario::from_path(&Path::new("configs/scenarios").join(name)).unwrap()
}

fn controller(name: &str) -> ControllerConfig {
    ControllerConfig::from_path(&Path::new("configs/controllers").join(name)).unwrap()
}

fn hash_run(
    times: &[f64],
    states: &[Vec<f64>],
    inputs: &[Vec<f64>],
    lyapunov: &[Vec<f64>],
    diagnostics: &[StepDiagnostics],
    metrics: &str,
) -> String {
    let mut h = Hasher::new();
    h.f64s(times);
    states.iter().for_each(|s| h.f64s(s));
    inputs.iter().for_each(|u| h.f64s(u));
    lyapunov.iter().for_each(|v| h.f64s(v));
    for d in diagnostics {
        for r in &d.reports {
            h.text(&format!("{:?}", r.status));
            h.text(&format!("{:?}", r.fallback));
            h.word(r.scp_iterations as u64);
            h.word(u64::from(r.qp_iterations));
            h.f64s(&[r.max_slack, r.max_tightened_violation, r.merit, r.cost, r.lyapunov]);
        }
    }
    h.text(metrics);
    h.hex()
}

/// A metrics value without its wall-clock entries and without the stall fields.
fn without_timings(mut v: Value) -> String {
    if let Some(o) = v.as_object_mut() {
        o.retain(|k, _| !k.starts_with("solve_time"));
    }
    without_stall(&mut v);
    v.to_string()
}

/// Episode metrics without the stall fields (`world::stall`): they are a function of the
/// hashed states, and leaving them out keeps the recorded hashes of the metrics text.
fn without_stall(v: &mut Value) {
    let Some(o) = v.as_object_mut() else { return };
    o.remove("stalled_agents");
    o.remove("deadlock");
    if let Some(Value::Array(agents)) = o.get_mut("agents") {
        for a in agents.iter_mut().filter_map(Value::as_object_mut) {
            for k in ["stalled", "stall_time", "first_stall_time"] {
                a.remove(k);
            }
        }
    }
}

fn hash_world_log(log: &RunLog) -> String {
    let m = without_timings(serde_json::to_value(&log.episode_metrics).unwrap());
    hash_run(&log.times, &log.states, &log.inputs, &log.lyapunov, &log.diagnostics, &m)
}

fn random(model: &str, n_agents: usize, n_obstacles: usize, seed: u64) -> Scenario {
    let ranges = RandomRanges::from_json_str(&format!(r#"{{"model": "{model}"}}"#)).unwrap();
    random_scenario(n_agents, n_obstacles, seed, &ranges).unwrap()
}

/// The RL task on a batch of worlds under seeded uniform actions in [-ū, ū], with the
/// batch's automatic resets.
fn hash_batch(scenario: &Scenario, settings: &str, steps: usize) -> String {
    let settings = TaskSettings::from_json_str(settings).unwrap();
    let mut batch = Batch::new(scenario.clone(), settings, 3, 11).unwrap();
    let (n_envs, n_agents, m) = (batch.num_envs(), batch.n_agents(), batch.n_input());
    let mut rng = Rng::new(5);
    let mut h = Hasher::new();
    let mut actions = vec![0.0; n_envs * n_agents * m];
    for _ in 0..steps {
        for (k, a) in actions.iter_mut().enumerate() {
            let bound = scenario.agents[(k / m) % n_agents].input_bound;
            *a = bound * (2.0 * rng.uniform() - 1.0);
        }
        let out = batch.step(&actions).unwrap();
        h.f32s(&out.obs);
        h.f64s(&out.reward);
        h.f64s(&out.cost);
        h.f64s(&out.costs);
        h.f64s(&out.margins);
        h.bools(&out.terminated);
        h.bools(&out.truncated);
        h.bools(&out.goal_reached);
        h.bools(&out.done);
    }
    h.f32s(&batch.final_obs);
    for m in batch.final_metrics.iter().flatten() {
        let mut v = m.metrics().to_json();
        without_stall(&mut v);
        h.text(&v.to_string());
    }
    h.hex()
}

fn cases() -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    let pairs = [
        ("paper_unicycle.json", "paper_dnmpc.json", None),
        ("paper_unicycle.json", "paper_dnmpc_authors_code.json", None),
        ("rigid3d_swap4.json", "rigid3d_dnmpc.json", Some(60)),
        ("rigid3d_gravity_ring8.json", "rigid3d_dnmpc.json", Some(40)),
    ];
    for (s, c, steps) in pairs {
        let log = run(&scenario(s), &controller(c), Plant::World, steps, None).unwrap();
        out.insert(format!("world/{s}/{c}"), hash_world_log(&log));
    }
    let paper = scenario("paper_unicycle.json");
    let log = run(&paper, &controller("paper_dnmpc.json"), Plant::World, Some(40), Some(3)).unwrap();
    out.insert("world/paper_unicycle.json/paper_dnmpc.json/seed3".into(), hash_world_log(&log));
    let log =
        run(&paper, &controller("paper_dnmpc.json"), Plant::Nominal { fine_substeps: 10 }, Some(100), None).unwrap();
    let m = without_timings(serde_json::to_value(&log.nominal_metrics).unwrap());
    let h = hash_run(&log.times, &log.states, &log.inputs, &log.lyapunov, &log.diagnostics, &m);
    out.insert("nominal/paper_unicycle.json/paper_dnmpc.json".into(), h);

    // Random scenarios: the DNMPC of each model (the paper controller needs 3 agents for
    // its flow order) and the RL task.
    let uni = random("unicycle", 3, 2, 7);
    let log = run(&uni, &controller("paper_dnmpc.json"), Plant::World, Some(30), None).unwrap();
    out.insert("world/random_unicycle_3_2_7/paper_dnmpc.json".into(), hash_world_log(&log));
    for seed in [1, 2] {
        let rb = random("rigid_body", 4, 2, seed);
        let mut cfg = controller("rigid_body_dnmpc.json");
        cfg.sample_period = Some(rb.timing.control_period);
        let log = run(&rb, &cfg, Plant::World, Some(30), None).unwrap();
        out.insert(format!("world/random_rigid_body_4_2_{seed}/rigid_body_dnmpc.json"), hash_world_log(&log));
    }
    let task = r#"{"max_cycles": 40}"#;
    let randomized = r#"{"max_cycles": 25, "randomize": {"n_obstacles": 2}}"#;
    out.insert("batch/paper_unicycle.json".into(), hash_batch(&paper, task, 90));
    out.insert("batch/rigid3d_swap4.json".into(), hash_batch(&scenario("rigid3d_swap4.json"), task, 90));
    for (model, n, seed) in [("unicycle", 5, 3), ("rigid_body", 5, 4), ("rigid_body", 8, 5)] {
        let s = random(model, n, 3, seed);
        out.insert(format!("batch/random_{model}_{n}_3_{seed}"), hash_batch(&s, task, 60));
    }
    out.insert(
        "batch/rigid3d_swap4.json/randomized".into(),
        hash_batch(&scenario("rigid3d_swap4.json"), randomized, 60),
    );
    out
}

#[test]
fn trajectories_are_bit_identical_to_the_recorded_ones() {
    let got = cases();
    if std::env::var_os("SWARMPC_BLESS").is_some() {
        let v: Value = serde_json::to_value(&got).unwrap();
        std::fs::write(GOLDEN, serde_json::to_string_pretty(&v).unwrap() + "\n").unwrap();
        return;
    }
    let text = std::fs::read_to_string(GOLDEN).expect("tests/data/bit_identity.json (record with SWARMPC_BLESS=1)");
    let want: BTreeMap<String, String> = serde_json::from_str(&text).unwrap();
    let differ: Vec<_> = want
        .iter()
        .filter(|(k, v)| got.get(*k) != Some(v))
        .map(|(k, v)| format!("{k}: recorded {v}, now {:?}", got.get(k)))
        .collect();
    assert!(differ.is_empty(), "trajectories changed:\n{}", differ.join("\n"));
    assert_eq!(got.len(), want.len(), "cases added or lost: now {:?}", got.keys().collect::<Vec<_>>());
}
