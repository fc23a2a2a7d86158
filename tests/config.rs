//! Scenario and controller configs: the shipped files are valid and faithful, and
//! round-trip; every count has a stated range and a value outside it is reported with
//! its field path, never clamped; a controller is checked against the scenario it is
//! bound to, whose h it takes.

use std::f64::consts::SQRT_2;
use std::path::Path;

use serde_json::{json, Value};
use swarmpc::config::Disturbance;
use swarmpc::mpc::config::{Horizon, QpSolver, SolverSettings};
use swarmpc::mpc::{ControllerConfig, DnmpcPolicy, MpcError};
use swarmpc::{ConfigError, Scenario};

fn load(name: &str) -> Scenario {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/scenarios").join(name);
    Scenario::from_path(&p).unwrap_or_else(|e| panic!("{name}: {e}"))
}

#[test]
fn every_shipped_scenario_validates_and_round_trips() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/scenarios");
    let mut n = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().and_then(|e| e.to_str()) != Some("json") {
            continue;
        }
        let s = Scenario::from_path(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        let again = Scenario::from_value(&s.to_json()).unwrap();
        assert_eq!(s, again, "{} does not round-trip", p.display());
        n += 1;
    }
    assert!(n >= 3);
}

#[test]
fn paper_scenario_is_the_papers_section_5() {
    let s = load("paper_unicycle.json");
    assert_eq!(s.n_agents(), 3);
    assert_eq!(s.model().name(), "unicycle");
    for a in &s.agents {
        assert_eq!((a.radius, a.sensing_range, a.detection_range), (0.5, 2.0, 4.0));
        assert!((a.input_bound - 8.0 * SQRT_2).abs() < 1e-12);
    }
    assert_eq!(s.epsilon, 0.01);
    assert_eq!(s.timing.control_period, 0.1);
    // N_1 = {2, 3}, N_2 = N_3 = {1} (0-based here), and that is also R_i(0)
    assert_eq!(s.neighbours, vec![vec![1, 2], vec![0], vec![0]]);
    assert_eq!(swarmpc::config::default_neighbours(&s.agents), s.neighbours);
    let starts: Vec<&[f64]> = s.agents.iter().map(|a| a.initial.as_slice()).collect();
    assert_eq!(starts, vec![&[-6.0, 3.5, 0.0][..], &[-6.0, 2.3, 0.0], &[-6.0, 4.7, 0.0]]);
    let goals: Vec<&[f64]> = s.agents.iter().map(|a| a.goal.as_slice()).collect();
    assert_eq!(goals, vec![&[6.0, 3.5, 0.0][..], &[6.0, 2.3, 0.0], &[6.0, 4.7, 0.0]]);
    let obs: Vec<([f64; 3], f64)> = s.obstacles.iter().map(|o| (o.center, o.radius)).collect();
    assert_eq!(obs, vec![([0.0, 2.0, 0.0], 1.0), ([0.0, 5.5, 0.0], 1.0)]);
    match &s.disturbance {
        Disturbance::Sinusoidal { amplitude, frequency, phase, direction } => {
            assert_eq!((*amplitude, *frequency, *phase), (0.1, 2.0, 0.0));
            assert_eq!(direction, &vec![1.0, 1.0, 1.0]);
        }
        other => panic!("paper disturbance is 0.1 sin(2t)[1,1,1], got {other:?}"),
    }
}

#[test]
fn rigid_swap_scenario_translates_two_pairs_in_opposite_directions_with_mass_mismatch() {
    let s = load("rigid3d_swap4.json");
    assert_eq!(s.n_agents(), 4);
    assert!(s.obstacles.len() >= 3);
    assert_eq!(s.model().name(), "rigid_body");
    for (i, a) in s.agents.iter().enumerate() {
        // pair 0/1 moves +x, pair 2/3 moves -x, by the same translation (distances within a pair kept)
        let dx = if i < 2 { 9.7 } else { -9.7 };
        assert!((a.goal[0] - a.initial[0] - dx).abs() < 1e-9, "{}", a.name);
        for k in 1..3 {
            assert!((a.goal[k] - a.initial[k]).abs() < 1e-9, "{}", a.name);
        }
        assert!((a.mismatch.mass_scale - 1.0).abs() <= 0.1 + 1e-12 && a.mismatch.mass_scale != 1.0);
    }
    assert!(
        s.agents.iter().any(|a| a.mismatch.mass_scale > 1.0) && s.agents.iter().any(|a| a.mismatch.mass_scale < 1.0)
    );
    assert!(s.disturbance.bound() > 0.0);
}

#[test]
fn a_3d_scenario_with_8_or_more_agents_and_gravity_ships() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/scenarios");
    let found = std::fs::read_dir(dir).unwrap().filter_map(|e| Scenario::from_path(&e.unwrap().path()).ok()).any(|s| {
        s.n_agents() >= 8
            && s.agents
                .iter()
                .all(|a| matches!(&a.dynamics, swarmpc::dynamics::DynamicsModel::RigidBody(rb) if rb.gravity[2] < 0.0))
    });
    assert!(found);
}

#[test]
fn syntax_errors_name_line_and_column() {
    let e = Scenario::from_json_str("{\n  \"workspace\": {\"radius\": 3,}\n}").unwrap_err();
    match e {
        swarmpc::ConfigError::Syntax { line, column, .. } => assert_eq!((line, column), (2, 29)), // the `}` after the trailing comma
        other => panic!("{other:?}"),
    }
}

#[test]
fn all_violations_are_reported_at_once_with_paths() {
    let v = serde_json::json!({
        "workspace": {"center": [0, 0, 0], "radius": 10},
        "agents": [
            {"name": "a", "radius": -1, "initial": [0, 0, 0, 0, 0, 0], "goal": [5, 0, 0, 0, 0, 0]},
            {"name": "b", "raduis": 0.5, "initial": [1.5, 0, 0, 0, 2.0, 0], "goal": [5, 1.5, 0, 0, 0, 0]}
        ]
    });
    let e = Scenario::from_value(&v).unwrap_err();
    let text = e.to_string();
    for needle in [
        "agents[0].radius: must be > 0",
        "agents[1].raduis: unknown field; did you mean `radius`?",
        "agents[1].initial[4]",
    ] {
        assert!(text.contains(needle), "missing `{needle}` in:\n{text}");
    }
    assert!(e.issues().len() >= 3);
}

// ---------------------------------------------------------------- shared helpers

fn repo(path: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(path)
}

fn json_file(path: &str) -> Value {
    serde_json::from_str(&std::fs::read_to_string(repo(path)).unwrap()).unwrap()
}

/// `v` with the value at the dotted `path` set (objects on the way are created).
fn set(mut v: Value, path: &str, x: Value) -> Value {
    let mut at = &mut v;
    let keys: Vec<&str> = path.split('.').collect();
    for k in &keys[..keys.len() - 1] {
        if at.get(*k).is_none() {
            at[*k] = json!({});
        }
        at = &mut at[*k];
    }
    at[keys[keys.len() - 1]] = x;
    v
}

/// The issue at `path` whose message contains every one of `words` (fails otherwise).
fn assert_issue(err: &ConfigError, path: &str, words: &[&str]) {
    let issues = err.issues();
    assert!(
        issues.iter().any(|i| i.path == path && words.iter().all(|w| i.message.contains(w))),
        "no issue at `{path}` containing {words:?} in {issues:?}"
    );
}

/// The paper scenario's JSON with `path` set to `x`, parsed.
fn paper_scenario_with(path: &str, x: Value) -> Result<Scenario, ConfigError> {
    Scenario::from_value(&set(json_file("configs/scenarios/paper_unicycle.json"), path, x))
}

/// The paper controller's JSON with `path` set to `x`, parsed.
fn paper_controller_with(path: &str, x: Value) -> Result<ControllerConfig, ConfigError> {
    ControllerConfig::from_value(&set(json_file("configs/controllers/paper_dnmpc.json"), path, x))
}

/// The paper controller with `path` set to `x`, checked against the paper scenario.
fn bound_paper_controller_with(path: &str, x: Value) -> Result<Horizon, ConfigError> {
    paper_controller_with(path, x).unwrap().check_against(&load("paper_unicycle.json"))
}

fn shipped_controllers() -> Vec<(String, ControllerConfig)> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(repo("configs/controllers")).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().and_then(|e| e.to_str()) == Some("json") {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            let c = ControllerConfig::from_path(&p).unwrap_or_else(|e| panic!("{name}: {e}"));
            out.push((name, c));
        }
    }
    out.sort_by(|a, b| a.0.cmp(&b.0));
    assert!(out.len() >= 4);
    out
}

// ---------------------------------------------------------------- scenario ranges

#[test]
fn timing_substeps_outside_their_range_are_reported_not_clamped() {
    for bad in [0u64, swarmpc::config::MAX_SUBSTEPS + 1] {
        let err = paper_scenario_with("timing.substeps", json!(bad)).unwrap_err();
        assert_issue(&err, "timing.substeps", &["must be in 1..=1000", &format!("got {bad}")]);
    }
    assert_eq!(paper_scenario_with("timing.substeps", json!(1000)).unwrap().timing.substeps, 1000);
}

#[test]
fn sensing_rays_outside_their_range_are_reported_not_clamped() {
    for bad in [0u64, swarmpc::config::MAX_RAYS + 1, u64::from(u32::MAX) + 1] {
        let err = paper_scenario_with("sensing.rays", json!(bad)).unwrap_err();
        assert_issue(&err, "sensing.rays", &["must be in 1..=100000", &format!("got {bad}")]);
    }
}

#[test]
fn sensing_max_points_outside_their_range_are_reported_not_clamped() {
    for bad in [0u64, swarmpc::config::MAX_KEPT_POINTS + 1] {
        let err = paper_scenario_with("sensing.max_points", json!(bad)).unwrap_err();
        assert_issue(&err, "sensing.max_points", &["must be in 1..=10000", &format!("got {bad}")]);
    }
}

#[test]
fn an_episode_shorter_than_half_a_control_period_is_reported() {
    let err = paper_scenario_with("episode.duration", json!(0.04)).unwrap_err();
    assert_issue(&err, "episode.duration", &["h/2 = 0.05", "got 0.04"]);
    assert_eq!(paper_scenario_with("episode.duration", json!(0.06)).unwrap().steps(), 1);
}

// ---------------------------------------------------------------- controller ranges

#[test]
fn solver_qp_max_iterations_outside_their_range_are_reported_not_clamped() {
    for bad in [0, 20_000] {
        let err = paper_controller_with("solver.qp_max_iterations", json!(bad)).unwrap_err();
        assert_issue(&err, "solver.qp_max_iterations", &["must be in 1..=10000", &format!("got {bad}")]);
    }
    let e = paper_controller_with("solver.qp_max_iterations", json!(20_000)).unwrap_err();
    assert!(e.to_string().contains("solver.qp_max_iterations: must be in 1..=10000, got 20000"), "{e}");
}

#[test]
fn solver_qp_equilibrate_iterations_outside_their_range_are_reported_not_clamped() {
    let err = paper_controller_with("solver.qp_equilibrate_iterations", json!(101)).unwrap_err();
    assert_issue(&err, "solver.qp_equilibrate_iterations", &["must be in 0..=100", "got 101"]);
    let ok = paper_controller_with("solver.qp_equilibrate_iterations", json!(0)).unwrap();
    assert_eq!(ok.solver.qp_equilibrate_iterations, 0);
}

#[test]
fn solver_max_iterations_outside_their_range_are_reported() {
    for bad in [0, 1001] {
        let err = paper_controller_with("solver.max_iterations", json!(bad)).unwrap_err();
        assert_issue(&err, "solver.max_iterations", &["must be in 1..=1000", &format!("got {bad}")]);
    }
}

#[test]
fn theory_samples_outside_their_range_are_reported_not_clamped() {
    for bad in [0, 1_000_001] {
        let err = paper_controller_with("theory.samples", json!(bad)).unwrap_err();
        assert_issue(&err, "theory.samples", &["must be in 1..=1000000", &format!("got {bad}")]);
    }
}

#[test]
fn communication_delay_steps_outside_their_range_are_reported_not_clamped() {
    let err = paper_controller_with("communication.delay_steps", json!(1001)).unwrap_err();
    assert_issue(&err, "communication.delay_steps", &["must be in 0..=1000", "got 1001"]);
}

#[test]
fn intersample_points_outside_their_range_are_reported() {
    for bad in [0, 17] {
        let err = paper_controller_with("intersample_points", json!(bad)).unwrap_err();
        assert_issue(&err, "intersample_points", &["must be in 1..=16", &format!("got {bad}")]);
    }
}

#[test]
fn a_horizon_of_more_than_100_steps_is_reported() {
    // with h in the file the check runs at load, without it when bound to the scenario
    let err = paper_controller_with("prediction_horizon", json!(10.1)).unwrap();
    let err = err.check_against(&load("paper_unicycle.json")).unwrap_err();
    assert_issue(&err, "prediction_horizon", &["at most 100 steps", "got 10.1 (101 steps)"]);
    let v = set(json_file("configs/controllers/paper_dnmpc.json"), "prediction_horizon", json!(10.1));
    let err = ControllerConfig::from_value(&set(v, "sample_period", json!(0.1))).unwrap_err();
    assert_issue(&err, "prediction_horizon", &["at most 100 steps"]);
    assert_eq!(bound_paper_controller_with("prediction_horizon", json!(10.0)).unwrap().steps, 100);
}

#[test]
fn a_horizon_that_is_not_a_multiple_of_h_is_reported_when_bound() {
    let err = bound_paper_controller_with("prediction_horizon", json!(0.65)).unwrap_err();
    assert_issue(&err, "prediction_horizon", &["integer multiple of h (0.1 s)", "got 0.65"]);
}

#[test]
fn stage_counts_beyond_the_horizon_are_reported_when_bound() {
    let err = bound_paper_controller_with("inter_agent_stages", json!(7)).unwrap_err();
    assert_issue(&err, "inter_agent_stages", &["must be in 1..=6", "got 7"]);
    let err = bound_paper_controller_with("solver.hard_tube_intervals", json!(7)).unwrap_err();
    assert_issue(&err, "solver.hard_tube_intervals", &["must be in 0..=6", "got 7"]);
    let err = bound_paper_controller_with("tightening", json!({"schedule": [0.1, 0.2]})).unwrap_err();
    assert_issue(&err, "tightening.schedule", &["one radius per stage (6)", "got 2"]);
}

#[test]
fn a_tube_penalty_above_the_slack_penalty_is_reported() {
    let err = paper_controller_with("solver.tube_penalty", json!(2000.0)).unwrap_err();
    assert_issue(&err, "solver.tube_penalty", &["<= solver.slack_penalty (1000)", "got 2000"]);
}

// ---------------------------------------------------------------- binding to a scenario

#[test]
fn a_controller_without_sample_period_takes_the_scenarios_h() {
    let paper = ControllerConfig::paper();
    assert_eq!(paper.sample_period, None);
    let h = paper.check_against(&load("paper_unicycle.json")).unwrap();
    assert_eq!(h, Horizon { sample_period: 0.1, prediction_horizon: 0.6, steps: 6 });
    let rigid3d = ControllerConfig::from_path(&repo("configs/controllers/rigid3d_dnmpc.json")).unwrap();
    let h = rigid3d.check_against(&load("rigid3d_swap4.json")).unwrap();
    assert_eq!(h, Horizon { sample_period: 0.05, prediction_horizon: 0.5, steps: 10 });
    // the default T_p is 6 h of the scenario
    let mut v = json_file("configs/controllers/rigid3d_dnmpc.json");
    v.as_object_mut().unwrap().remove("prediction_horizon");
    let h = ControllerConfig::from_value(&v).unwrap().check_against(&load("rigid3d_swap4.json")).unwrap();
    assert_eq!((h.steps, h.prediction_horizon), (6, 6.0 * 0.05));
}

#[test]
fn a_sample_period_that_differs_from_the_scenarios_h_is_a_config_error() {
    let err = bound_paper_controller_with("sample_period", json!(0.05)).unwrap_err();
    assert_issue(&err, "sample_period", &["timing.control_period (0.1 s)", "got 0.05"]);
    assert!(bound_paper_controller_with("sample_period", json!(0.1)).is_ok());
    // the policy and the certificate refuse it the same way
    let cfg = paper_controller_with("sample_period", json!(0.05)).unwrap();
    let scenario = load("paper_unicycle.json");
    assert!(
        matches!(DnmpcPolicy::new(&scenario, &cfg), Err(MpcError::Config(e)) if e.issues()[0].path == "sample_period")
    );
    assert!(matches!(swarmpc::mpc::certify(&scenario, &cfg), Err(MpcError::Config(_))));
}

#[test]
fn every_shipped_pairing_binds_and_no_shipped_controller_repeats_h() {
    let pairs = [
        ("paper_dnmpc.json", "paper_unicycle.json"),
        ("paper_dnmpc_authors_code.json", "paper_unicycle.json"),
        ("paper_robust_dnmpc.json", "paper_unicycle.json"),
        ("paper_guided_dnmpc.json", "paper_unicycle.json"),
        ("rigid3d_dnmpc.json", "rigid3d_swap4.json"),
        ("rigid3d_dnmpc.json", "rigid3d_gravity_ring8.json"),
    ];
    for (c, s) in pairs {
        let cfg = ControllerConfig::from_path(&repo("configs/controllers").join(c)).unwrap();
        cfg.check_against(&load(s)).unwrap_or_else(|e| panic!("{c} on {s}: {e}"));
    }
    let ranges = swarmpc::config::random::RandomRanges::from_json_str(r#"{"model": "rigid_body"}"#).unwrap();
    let generated = swarmpc::config::random::random_scenario(4, 2, 1, &ranges).unwrap();
    ControllerConfig::rigid_body().check_against(&generated).unwrap();
    for (name, c) in shipped_controllers() {
        assert_eq!(c.sample_period, None, "{name} repeats the scenario's h");
    }
}

#[test]
fn a_flow_order_that_is_not_a_permutation_of_the_agents_is_a_config_error() {
    let err = bound_paper_controller_with("flow.order", json!([0, 1])).unwrap_err();
    assert_issue(&err, "flow.order", &["permutation", "0..3", "got 2 indices"]);
    let err = bound_paper_controller_with("flow.order", json!([0, 1, 3])).unwrap_err();
    assert_issue(&err, "flow.order[2]", &["agent 3 does not exist"]);
    // before any controller is designed
    let cfg = paper_controller_with("flow.order", json!([0, 1])).unwrap();
    let r = DnmpcPolicy::new(&load("paper_unicycle.json"), &cfg);
    assert!(matches!(r, Err(MpcError::Config(e)) if e.issues()[0].path == "flow.order"));
}

#[test]
fn a_controller_for_another_model_is_a_config_error_naming_the_model() {
    let err = ControllerConfig::rigid_body().check_against(&load("paper_unicycle.json")).unwrap_err();
    assert_issue(&err, "cost.Q", &["12×12", "`unicycle` model has 3 states"]);
    assert_issue(&err, "cost.R", &["6×6", "`unicycle` model has 2 inputs"]);
    let err = ControllerConfig::paper().check_against(&load("rigid3d_swap4.json")).unwrap_err();
    assert_issue(&err, "cost.P", &["`rigid_body` model has 12 states"]);
}

// ---------------------------------------------------------------- defaults and round trips

#[test]
fn every_shipped_controller_round_trips_through_to_json() {
    for (name, c) in shipped_controllers() {
        let again = ControllerConfig::from_value(&c.to_json()).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(again, c, "{name} does not round-trip");
    }
}

/// The leaves of a JSON value by dotted path.
fn leaves(v: &Value, path: String, out: &mut Vec<(String, Value)>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                leaves(x, if path.is_empty() { k.clone() } else { format!("{path}.{k}") }, out);
            }
        }
        other => out.push((path, other.clone())),
    }
}

#[test]
fn a_setting_every_shipped_controller_shares_is_the_code_default() {
    let shipped: Vec<Vec<(String, Value)>> = shipped_controllers()
        .iter()
        .map(|(_, c)| {
            let mut l = Vec::new();
            leaves(&c.to_json(), String::new(), &mut l);
            l
        })
        .collect();
    let minimal = json!({"cost": {"Q": {"diag": [1, 1, 1]}, "R": {"diag": [1, 1]}, "P": "lqr"}});
    let mut defaults = Vec::new();
    leaves(&ControllerConfig::from_value(&minimal).unwrap().to_json(), String::new(), &mut defaults);
    let mut shared = 0;
    for (path, default) in defaults.iter().filter(|(p, _)| !p.starts_with("cost")) {
        let values: Vec<&Value> = shipped.iter().map(|l| &l.iter().find(|(p, _)| p == path).unwrap().1).collect();
        if values.iter().all(|v| *v == values[0]) {
            assert_eq!(
                values[0], default,
                "every shipped controller sets `{path}` to {}; the code default is {default}",
                values[0]
            );
            shared += 1;
        }
    }
    assert!(shared >= 10, "{shared}");
    let d = SolverSettings::default();
    assert_eq!((d.qp_solver, d.qp_lifted_states, d.qp_screening), (QpSolver::Riccati, true, Some(0.1)));
}

// ---------------------------------------------------------------- totality of validation

/// The JSON of `file` with the value at the JSON pointer `at` replaced by `x`, parsed.
fn file_with(file: &str, at: &str, x: Value) -> Result<Scenario, ConfigError> {
    let mut v = json_file(file);
    *v.pointer_mut(at).unwrap_or_else(|| panic!("{at} not in {file}")) = x;
    Scenario::from_value(&v)
}

#[test]
fn every_numeric_scenario_field_outside_its_range_is_reported_with_the_limit() {
    let uni = "configs/scenarios/paper_unicycle.json";
    let rigid = "configs/scenarios/rigid3d_gravity_ring8.json";
    let cases: &[(&str, &str, Value, &str, &str)] = &[
        // (file, pointer, value, field path, words of the message)
        (uni, "/timing/control_period", json!(1e308), "timing.control_period", "must be <= 10 s"),
        (uni, "/timing/control_period", json!(1e-6), "timing.control_period", "[0.0001, 10] s"),
        (uni, "/episode/duration", json!(1e12), "episode.duration", "at most 10000000 control steps"),
        (uni, "/episode/goal_angle_tolerance", json!(10.0), "episode.goal_angle_tolerance", "must be <= 3.14"),
        (uni, "/episode/goal_position_tolerance", json!(1e300), "episode.goal_position_tolerance", "<= 100000 m"),
        (uni, "/epsilon", json!(1e300), "epsilon", "must be <= 100000 m"),
        (uni, "/workspace/radius", json!(1e300), "workspace.radius", "must be <= 100000 m"),
        (uni, "/workspace/center", json!([1e300, 0, 0]), "workspace.center[0]", "[-100000, 100000] m"),
        (uni, "/obstacles/0/radius", json!(1e-9), "obstacles[0].radius", "[0.001, 100000] m"),
        (uni, "/obstacles/0/center", json!([0, -1e300]), "obstacles[0].center[1]", "[-100000, 100000] m"),
        (uni, "/agents/0/input_bound", json!(1e300), "agents[0].input_bound", "must be <= 1000000"),
        (uni, "/agents/0/sensing_range", json!(1e300), "agents[0].sensing_range", "must be <= 200000 m"),
        (uni, "/agents/0/detection_range", json!(1e300), "agents[0].detection_range", "must be <= 200000 m"),
        (uni, "/agents/0/initial/2", json!(1e300), "agents[0].initial[2]", "[-1000, 1000] rad"),
        (uni, "/agents/1/goal/2", json!(-1e6), "agents[1].goal[2]", "[-1000, 1000] rad"),
        (uni, "/disturbance/amplitude", json!(1e300), "disturbance.amplitude", "must be <= 1000000"),
        (uni, "/disturbance/frequency", json!(1e300), "disturbance.frequency", "<= 1000000 rad/s"),
        (uni, "/disturbance/direction", json!([1e300, 0, 0]), "disturbance.direction[0]", "[-1000000, 1000000]"),
        (
            uni,
            "/disturbance",
            json!({"model": "sinusoidal", "amplitude": 1e6, "direction": [1, 1, 1]}),
            "disturbance",
            "sup_t ‖w(t)‖",
        ),
        (uni, "/sensing/noise_std", json!(1e300), "sensing.noise_std", "must be <= 100000 m"),
        (
            rigid,
            "/agents/0/dynamics/gravity",
            json!([0, 0, -1e308]),
            "agents[0].dynamics.gravity[2]",
            "[-1000, 1000] m/s²",
        ),
        (rigid, "/agents/0/dynamics/mass", json!(1e300), "agents[0].dynamics.mass", "must be <= 1000000 kg"),
        (rigid, "/agents/0/dynamics/mass", json!(1e-9), "agents[0].dynamics.mass", "[0.001, 1000000] kg"),
        (rigid, "/agents/0/mismatch/linear_damping", json!(1e300), "agents[0].mismatch.linear_damping", "<= 1000 1/s"),
        (rigid, "/agents/0/mismatch/mass_scale", json!(1e9), "agents[0].mismatch.mass_scale", "must be <= 1000"),
        (rigid, "/agents/0/initial/3", json!(1e300), "agents[0].initial[3]", "[-1000, 1000] rad"),
        (rigid, "/disturbance/bound", json!(1e300), "disturbance.bound", "must be <= 1000000"),
        (rigid, "/episode/goal_speed_tolerance", json!(1e300), "episode.goal_speed_tolerance", "<= 100000 m/s"),
    ];
    for (file, at, x, path, words) in cases {
        let err = file_with(file, at, x.clone()).unwrap_err();
        assert_issue(&err, path, &[words]);
    }
    // the gravity message states the interval
    let err = file_with(rigid, "/agents/0/dynamics/gravity", json!([0, 0, -1e308])).unwrap_err();
    assert_issue(&err, "agents[0].dynamics.gravity[2]", &["[-1000, 1000] m/s²", "got -1e308"]);
}

#[test]
fn every_numeric_controller_field_outside_its_range_is_reported_with_the_limit() {
    let cases: &[(&str, Value, &str, &str)] = &[
        ("theory.rate_max", json!(1e308), "theory.rate_max", "must be <= 10000 rad/s"),
        ("theory.speed_max", json!(1e308), "theory.speed_max", "must be <= 100000 m/s"),
        ("theory.lipschitz_g", json!(1e308), "theory.lipschitz_g", "(0, 10000] 1/s"),
        ("theory.lipschitz_v", json!(1e308), "theory.lipschitz_v", "(0, 1000000000]"),
        ("theory.disturbance_bound", json!(1e308), "theory.disturbance_bound", "must be <= 1000000"),
        ("terminal.eps_omega", json!(1e308), "terminal.eps_omega", "must be <= 1000000"),
        ("solver.trust_region", json!(1e308), "solver.trust_region", "must be <= 1000000"),
        ("solver.min_trust_region", json!(1e308), "solver.min_trust_region", "must be <= 1000000"),
        ("solver.tolerance", json!(1e308), "solver.tolerance", "must be <= 1000000"),
        ("solver.slack_penalty", json!(1e308), "solver.slack_penalty", "must be <= 1000000000"),
        ("solver.terminal_penalty", json!(1e308), "solver.terminal_penalty", "must be <= 1000000000"),
        ("solver.qp_tolerance", json!(2.0), "solver.qp_tolerance", "must be <= 1"),
        ("solver.predicted_tolerance", json!(2.0), "solver.predicted_tolerance", "must be <= 1"),
        ("solver.time_budget", json!(1e308), "solver.time_budget", "must be <= 86400 s"),
        ("solver.qp_screening", json!(1e308), "solver.qp_screening", "[0, 100000] m"),
        ("solver.hard_tube_intervals", json!(1_000_000), "solver.hard_tube_intervals", "must be in 0..=100"),
        ("inter_agent_stages", json!(1_000_000), "inter_agent_stages", "1..=100"),
        ("tightening", json!({"schedule": [1e308]}), "tightening.schedule[0]", "must be <= 100000 m"),
        ("sample_period", json!(1e308), "sample_period", "must be <= 10 s"),
        ("prediction_horizon", json!(1e6), "prediction_horizon", "must be <= 1000 s"),
        ("cost.R", json!({"diag": [1e300, 1.0]}), "cost.R", "within ±1e9"),
        ("cost.R", json!({"diag": [1e-9, 1e9]}), "cost.R", "condition number"),
        ("cost.Q", json!({"diag": [1, 1, 1], "scale": 1e300}), "cost.Q.scale", "must be <= 1000000000"),
    ];
    for (path, x, at, words) in cases {
        let err = paper_controller_with(path, x.clone()).unwrap_err();
        assert_issue(&err, at, &[words]);
    }
}

#[test]
fn a_user_lipschitz_constant_whose_tube_overflows_over_the_horizon_is_reported_when_bound() {
    // e^(L_g T_p) with L_g = 2000 1/s over T_p = 0.6 s is e^1200: beyond f64
    let err = bound_paper_controller_with("theory.lipschitz_g", json!(2000.0)).unwrap_err();
    assert_issue(&err, "theory.lipschitz_g", &["L_g · T_p", "must be <= 700"]);
    assert!(bound_paper_controller_with("theory.lipschitz_g", json!(1000.0)).is_ok());
}

#[test]
fn repeated_json_keys_are_config_errors_naming_the_field() {
    let text = std::fs::read_to_string(repo("configs/scenarios/paper_unicycle.json")).unwrap();
    let twice = text.replacen("\"epsilon\"", "\"epsilon\": 0.5, \"epsilon\"", 1);
    assert_ne!(twice, text);
    let err = Scenario::from_json_str(&twice).unwrap_err();
    assert_issue(&err, "epsilon", &["duplicate key"]);
    let nested = text.replacen("\"radius\"", "\"radius\": 9, \"radius\"", 1);
    let err = Scenario::from_json_str(&nested).unwrap_err();
    assert!(err.issues().iter().any(|i| i.message.contains("duplicate key") && i.path.ends_with(".radius")), "{err}");
    let c = std::fs::read_to_string(repo("configs/controllers/paper_dnmpc.json")).unwrap();
    let twice = c.replacen("\"solver\": {", "\"solver\": {\"max_iterations\": 1, ", 1);
    assert_ne!(twice, c);
    let err = ControllerConfig::from_json_str(&twice).unwrap_err();
    assert_issue(&err, "solver.max_iterations", &["duplicate key"]);
    // the files themselves have none
    assert!(Scenario::from_json_str(&text).is_ok() && ControllerConfig::from_json_str(&c).is_ok());
}

/// A scenario of `n` unicycles in a row (1 m apart) with `n_obstacles` obstacles far away.
fn row_scenario(n: usize, n_obstacles: usize, rays: usize, max_points: usize) -> Value {
    let agents: Vec<Value> = (0..n)
        .map(|i| {
            let x = i as f64 - n as f64 / 2.0;
            json!({"radius": 0.2, "sensing_range": 1.5, "dynamics": {"model": "unicycle"},
                   "initial": [x, 0, 0], "goal": [x, 1, 0]})
        })
        .collect();
    // obstacles in the middle of a short row: within every agent's default detection range
    // (8 r = 1.6 m) of its route
    let obstacles: Vec<Value> =
        (0..n_obstacles).map(|l| json!({"center": [-0.5 + (l % 7) as f64 * 0.01, 0.5, 0], "radius": 0.1})).collect();
    json!({"workspace": {"radius": 50000}, "agents": agents, "obstacles": obstacles,
           "sensing": {"rays": rays, "max_points": max_points}})
}

#[test]
fn a_world_estimated_above_the_memory_limit_is_refused_at_load() {
    use swarmpc::config::limits::{world_memory, MEMORY_LIMIT_BYTES};
    let limit = MEMORY_LIMIT_BYTES as f64;
    // kept points dominate: find the obstacle count just above the limit
    let (n, pts) = (4, 10_000);
    let sensed = |l| Scenario::from_value(&row_scenario(n, l, 64, 1)).unwrap().sensed_obstacles_estimate();
    assert_eq!(sensed(10), n * 10, "every obstacle is within reach of every route");
    let l = (1..).find(|&l| world_memory(n, l, n * l, 64, pts, 0).0 > limit).unwrap();
    assert!(world_memory(n, l - 1, n * (l - 1), 64, pts, 0).0 <= limit);
    let err = Scenario::from_value(&row_scenario(n, l, 64, pts)).unwrap_err();
    assert_issue(&err, "sensing.max_points", &["above the limit of 4.00 GiB", "would hold about 4.00 GiB"]);
    assert!(Scenario::from_value(&row_scenario(n, l - 1, 64, pts)).is_ok());
    // the agents' count is bounded by MAX_AGENTS, below the memory limit of their own data
    let max = swarmpc::config::limits::MAX_AGENTS;
    assert!(world_memory(max, 0, 0, 64, 256, 8 * max).0 < limit / 8.0);
    // dense range statistics per (i, j ∈ N_i): a large explicit N_i is named as the cause
    let (bytes, field) = world_memory(100, 0, 0, 12, 16, 60_000_000);
    assert!(bytes > limit && field == "neighbours", "{bytes} {field}");
    let err = Scenario::from_value(&row_scenario(max + 1, 0, 64, 256)).unwrap_err();
    assert_issue(&err, "agents", &[&format!("must contain at most {max} agents, got {}", max + 1)]);
}

#[test]
fn a_controller_whose_workspaces_exceed_the_memory_limit_is_refused_when_bound() {
    use swarmpc::config::limits::MEMORY_LIMIT_BYTES;
    // 60 unicycles: the workspaces grow with N·M (points) × agents × N·m (dense rows)
    let s = Scenario::from_value(&row_scenario(60, 0, 64, 256)).unwrap();
    let mut cfg = paper_controller_with("prediction_horizon", json!(10.0)).unwrap();
    cfg.flow = swarmpc::mpc::config::FlowMode::Sequential { order: None };
    cfg.intersample_points = 16;
    let bytes = cfg.memory_estimate(&s, 100);
    assert!(bytes > MEMORY_LIMIT_BYTES as f64, "{bytes}");
    let err = cfg.check_against(&s).unwrap_err();
    assert_issue(&err, "prediction_horizon", &["workspaces would hold about", "above the limit of 4.00 GiB"]);
    // the shipped pairing is far below
    let paper = ControllerConfig::paper();
    let scenario = load("paper_unicycle.json");
    assert!(paper.memory_estimate(&scenario, 6) < 1e8);
}

#[test]
fn a_batch_of_worlds_above_the_memory_limit_is_refused() {
    use swarmpc::task::{Batch, TaskSettings};
    let s = load("paper_unicycle.json");
    let per_world = s.memory_estimate().0;
    let too_many = (swarmpc::config::limits::MEMORY_LIMIT_BYTES as f64 / per_world) as usize + 1;
    let err = Batch::new(s, TaskSettings::default(), too_many, 0).err().expect("refused");
    assert_issue(&err, "num_envs", &["above the limit of 4.00 GiB"]);
}

#[test]
fn a_speed_limit_is_a_positive_number_or_sensing() {
    for bad in [json!(0.0), json!(-1.0), json!("fast"), json!(true)] {
        let err = paper_controller_with("speed_limit", bad.clone()).unwrap_err();
        assert!(err.issues().iter().any(|i| i.path == "speed_limit"), "{bad}: {:?}", err.issues());
    }
    assert!(paper_controller_with("speed_limit", json!(4.5)).is_ok());
    bound_paper_controller_with("speed_limit", json!("sensing")).unwrap();
    // the rigid body's speed is a state: the limit binds as a cone on ṗ
    let mut rigid = json_file("configs/controllers/rigid_body_dnmpc.json");
    rigid["speed_limit"] = json!(1.0);
    ControllerConfig::from_value(&rigid).unwrap().check_against(&load("rigid3d_swap4.json")).unwrap();
    // "sensing" where the disturbance alone drifts two agents through the room between d_i
    // and the collision distance within one period (2 · 10√3 · 0.1 m > 0.99 m): no positive
    // limit, refused when the controller is designed
    let tight = paper_scenario_with("disturbance.amplitude", json!(10.0)).unwrap();
    let cfg = paper_controller_with("speed_limit", json!("sensing")).unwrap();
    let r = swarmpc::mpc::certify(&tight, &cfg);
    assert!(
        matches!(&r, Err(MpcError::Config(e)) if e.issues()[0].path == "speed_limit" && e.issues()[0].message.contains("no positive speed")),
        "{:?}",
        r.err()
    );
}

#[test]
fn escape_inputs_is_a_boolean_on_by_default() {
    assert!(ControllerConfig::paper().solver.escape_inputs);
    let off = paper_controller_with("solver.escape_inputs", json!(false)).unwrap();
    assert!(!off.solver.escape_inputs);
    assert_eq!(off.to_json()["solver"]["escape_inputs"], json!(false));
    let err = paper_controller_with("solver.escape_inputs", json!(1)).unwrap_err();
    assert!(err.issues().iter().any(|i| i.path == "solver.escape_inputs"), "{:?}", err.issues());
}
