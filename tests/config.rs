//! Scenario configs: the shipped files are valid and faithful, and round-trip.

use std::f64::consts::SQRT_2;

use swarmpc::config::Disturbance;
use swarmpc::Scenario;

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
