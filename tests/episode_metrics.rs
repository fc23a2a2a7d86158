//! The episode metrics are one typed record serialised with serde: its JSON (what Python
//! receives as a dict) has the README's keys, integer counts, `null` for a minimum that
//! was never evaluated and for times that did not happen, contact fields only for the
//! kinds with contacts, and the values of the world's own bookkeeping.

mod common;

use std::collections::BTreeSet;

use common::*;
use serde_json::{json, Value};
use swarmpc::safety::Kind;
use swarmpc::world::{ContactEvent, EpisodeMetrics, World};

/// The keys of a JSON object.
fn keys(v: &Value) -> BTreeSet<&str> {
    v.as_object().unwrap_or_else(|| panic!("not an object: {v}")).keys().map(String::as_str).collect()
}

fn set<'a>(k: &[&'a str]) -> BTreeSet<&'a str> {
    k.iter().copied().collect()
}

/// `got` agrees with `want` on every key `want` names (recursively; arrays element by
/// element and of the same length; numbers of the same type and value).
fn assert_matches(got: &Value, want: &Value, path: &str) {
    match (got, want) {
        (Value::Object(g), Value::Object(w)) => {
            for (k, wv) in w {
                let gv = g.get(k).unwrap_or_else(|| panic!("{path}.{k} missing in {got}"));
                assert_matches(gv, wv, &format!("{path}.{k}"));
            }
        }
        (Value::Array(g), Value::Array(w)) => {
            assert_eq!(g.len(), w.len(), "{path}: {got} against {want}");
            for (n, (gv, wv)) in g.iter().zip(w).enumerate() {
                assert_matches(gv, wv, &format!("{path}[{n}]"));
            }
        }
        _ => assert_eq!(got, want, "{path}"),
    }
}

const CONTACT_MARGIN: [&str; 5] = ["min", "hard", "tight", "contact_substeps", "contact_time"];
const MARGIN: [&str; 3] = ["min", "hard", "tight"];
const CONTACT_TOTAL: [&str; 6] = [
    "min",
    "hard_violating_substeps",
    "tight_violating_substeps",
    "hard_violation_time",
    "first_violation_time",
    "contact_substeps",
];

/// The key structure every record has, whatever the world.
fn assert_structure(m: &EpisodeMetrics, n_obstacles: usize, dt: f64) {
    let v = m.to_json();
    assert_eq!(v, serde_json::to_value(m).unwrap());
    assert_eq!(m.to_string(), v.to_string());
    assert_eq!(
        keys(&v),
        set(&[
            "time",
            "steps",
            "substeps",
            "epsilon",
            "agents",
            "totals",
            "pairs",
            "contacts",
            "all_goals_reached",
            "stalled_agents",
            "deadlock"
        ])
    );
    assert!(v["steps"].is_u64() && v["substeps"].is_u64() && v["time"].is_f64());
    let n = m.agents.len();
    for a in v["agents"].as_array().unwrap() {
        assert_eq!(
            keys(a),
            set(&[
                "name",
                "goal_reached",
                "time_to_goal",
                "control_effort",
                "saturation_count",
                "stalled",
                "stall_time",
                "first_stall_time",
                "margins"
            ])
        );
        assert!(a["saturation_count"].is_u64() && a["control_effort"].is_f64());
        let margins = &a["margins"];
        assert_eq!(keys(margins), set(&["collision", "connectivity", "obstacle", "boundary", "singularity"]));
        for kind in ["collision", "obstacle", "boundary"] {
            assert_eq!(keys(&margins[kind]), set(&CONTACT_MARGIN), "{kind}");
            assert!(margins[kind]["contact_substeps"].is_u64() && margins[kind]["contact_time"].is_f64());
        }
        for kind in ["connectivity", "singularity"] {
            assert_eq!(keys(&margins[kind]), set(&MARGIN), "{kind}");
        }
        for kind in ["collision", "connectivity", "obstacle", "boundary", "singularity"] {
            for limit in ["hard", "tight"] {
                let l = &margins[kind][limit];
                assert_eq!(keys(l), set(&["violating_substeps", "violation_time", "first_violation_time"]));
                assert!(l["violating_substeps"].is_u64() && l["violation_time"].is_f64());
            }
        }
    }
    for kind in ["collision", "obstacle", "boundary"] {
        assert_eq!(keys(&v["totals"][kind]), set(&CONTACT_TOTAL), "{kind}");
        assert!(v["totals"][kind]["contact_substeps"].is_u64());
    }
    for kind in ["connectivity", "singularity"] {
        assert_eq!(keys(&v["totals"][kind]), set(&CONTACT_TOTAL[..5]), "{kind}");
    }
    let pairs = &v["pairs"];
    assert_eq!(keys(pairs), set(&["collision", "connectivity", "obstacle"]));
    assert_eq!(pairs["collision"].as_array().unwrap().len(), n * (n - 1) / 2);
    assert_eq!(pairs["obstacle"].as_array().unwrap().len(), n * n_obstacles);
    for p in pairs["collision"].as_array().unwrap().iter().chain(pairs["connectivity"].as_array().unwrap()) {
        assert_eq!(keys(p), set(&["a", "b", "min", "hard", "tight"]));
    }
    for p in pairs["obstacle"].as_array().unwrap() {
        assert_eq!(keys(p), set(&["agent", "obstacle", "min", "hard", "tight"]));
    }
    for c in v["contacts"].as_array().unwrap() {
        assert_eq!(keys(c), set(&["kind", "a", "b", "start", "stop"]));
    }
    // contact time is counted in substeps of the world's substep length; totals are sums
    for kind in [Kind::Collision, Kind::Obstacle, Kind::Boundary] {
        let per_agent: u64 = m.agents.iter().map(|a| a.margins.get(kind).contact_substeps.unwrap()).sum();
        assert_eq!(m.totals.get(kind).contact_substeps, Some(per_agent), "{}", kind.name());
        for a in &m.agents {
            let s = a.margins.get(kind);
            assert_eq!(s.contact_time, Some(s.contact_substeps.unwrap() as f64 * dt), "{}", kind.name());
        }
    }
}

/// Contact intervals as the metrics list them, from a world's start and stop events.
fn intervals(events: &[ContactEvent]) -> Value {
    let mut out: Vec<Value> = Vec::new();
    for e in events {
        if e.started {
            out.push(json!({"kind": e.kind.name(), "a": e.a, "b": e.b, "start": e.time, "stop": null}));
        } else {
            let open = out
                .iter_mut()
                .rev()
                .find(|c| c["kind"] == e.kind.name() && c["a"] == e.a && c["b"] == e.b && c["stop"].is_null())
                .expect("a stop follows its start");
            open["stop"] = json!(e.time);
        }
    }
    Value::Array(out)
}

/// Two rigid bodies pushed together and apart: a contact with start and stop, tight
/// violations of the collision margin, no obstacles (their minimum is `null`).
#[test]
fn rigid_body_metrics_serialise_to_the_documented_json() {
    let v = json!({
        "workspace": {"center": [0, 0, 0], "radius": 20.0},
        "agents": [
            {"name": "a", "radius": 0.5, "sensing_range": 10.0, "detection_range": 3.0, "input_bound": 10.0,
             "dynamics": {"model": "rigid_body", "mass": 1.0}, "initial": [-3, 0, 0, 0, 0, 0], "goal": [3, 0, 0, 0, 0, 0]},
            {"name": "b", "radius": 0.5, "sensing_range": 10.0, "detection_range": 3.0, "input_bound": 10.0,
             "dynamics": {"model": "rigid_body", "mass": 1.0}, "initial": [3, 0, 0, 0, 0, 0], "goal": [-3, 0, 0, 0, 0, 0]}
        ]
    });
    let mut world = World::new(scenario(&v));
    let mut events = Vec::new();
    for k in 0..30 {
        let f = if k < 15 { 4.0 } else { -6.0 };
        let r = world.step(&[f, 0.0, 0.0, 0.0, 0.0, 0.0, -f, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
        events.extend(r.contacts);
    }
    let m = world.episode_metrics();
    let dt = 0.1 / 10.0;
    assert_structure(&m, 0, dt);
    let c = m.agents[0].margins.collision.contact_substeps.unwrap();
    assert!(c > 0);
    let collision = world.monitor().collision_pair(0, 1).unwrap().min;
    assert!(collision < 1e-3);
    // the monitor's own statistics of the agents' collision margins
    let s0 = world.monitor().agent(Kind::Collision, 0);
    let s1 = world.monitor().agent(Kind::Collision, 1);
    let first = match (s0.hard.first_violation_time, s1.hard.first_violation_time) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    };
    let want = json!({
        "steps": 30,
        "substeps": 300,
        "epsilon": world.scenario().epsilon,
        "all_goals_reached": false,
        "contacts": intervals(&events),
        "agents": [
            {"name": "a", "goal_reached": false, "time_to_goal": null, "saturation_count": 0,
             "margins": {
                "collision": {"contact_substeps": c, "contact_time": c as f64 * dt, "min": s0.min,
                              "hard": {"violating_substeps": s0.hard.violating_substeps,
                                       "violation_time": s0.hard.violation_time,
                                       "first_violation_time": s0.hard.first_violation_time},
                              "tight": {"violating_substeps": s0.tight.violating_substeps,
                                        "first_violation_time": s0.tight.first_violation_time}},
                "obstacle": {"min": null, "contact_substeps": 0, "contact_time": 0.0,
                             "hard": {"violating_substeps": 0, "first_violation_time": null},
                             "tight": {"violating_substeps": 0, "first_violation_time": null}},
                "boundary": {"contact_substeps": 0}}},
            {"name": "b", "margins": {"collision": {"contact_substeps": c}, "obstacle": {"min": null}}}
        ],
        "totals": {
            "collision": {"contact_substeps": 2 * c, "min": collision, "first_violation_time": first,
                          "hard_violating_substeps": s0.hard.violating_substeps + s1.hard.violating_substeps,
                          "tight_violating_substeps": s0.tight.violating_substeps + s1.tight.violating_substeps},
            "obstacle": {"min": null, "hard_violating_substeps": 0, "hard_violation_time": 0.0,
                         "first_violation_time": null, "contact_substeps": 0},
            "boundary": {"contact_substeps": 0, "hard_violating_substeps": 0}
        },
        "pairs": {"collision": [{"a": 0, "b": 1, "min": collision}], "obstacle": []}
    });
    assert_matches(&m.to_json(), &want, "metrics");
    assert_eq!(m.contacts.len(), 1);
    assert!(m.contacts[0].stop.is_some());
    assert!(m.totals.collision.tight_violating_substeps > 0);
    // the record a batch takes at an episode's end gives the same metrics
    assert_eq!(world.take_episode().metrics(), m);
}

/// A kinematic unicycle driven through an obstacle (negative margins and an obstacle
/// contact, open at first, then closed) beside one that rests on its goal; unicycles
/// have no pitch, so their singularity minimum is `null`.
#[test]
fn unicycle_metrics_serialise_to_the_documented_json() {
    let v = json!({
        "workspace": {"center": [0, 0, 0], "radius": 20.0},
        "obstacles": [{"center": [0.0, 0.0, 0.0], "radius": 1.0}],
        "agents": [
            {"name": "a", "radius": 0.5, "sensing_range": 30.0, "detection_range": 4.0, "input_bound": 20.0,
             "dynamics": {"model": "unicycle"}, "initial": [-4, 0, 0], "goal": [4, 0, 0]},
            {"name": "b", "radius": 0.5, "sensing_range": 30.0, "detection_range": 4.0, "input_bound": 20.0,
             "dynamics": {"model": "unicycle"}, "initial": [-4, 5, 0], "goal": [-4, 5, 0]}
        ]
    });
    let mut world = World::new(scenario(&v));
    let dt = 0.1 / 10.0;
    let mut events = Vec::new();
    for half in 0..2 {
        for _ in 0..9 {
            events.extend(world.step(&[4.0, 0.0, 0.0, 0.0]).unwrap().contacts);
        }
        let m = world.episode_metrics();
        assert_structure(&m, 1, dt);
        let obstacle = &m.agents[0].margins.obstacle;
        assert!(obstacle.min < 0.0 && obstacle.hard.violating_substeps > 0);
        let first = obstacle.hard.first_violation_time.unwrap();
        let stop = if half == 0 { Value::Null } else { json!(events.last().unwrap().time) };
        let want = json!({
            "time": world.time(),
            "steps": 9 * (half + 1),
            "substeps": 90 * (half + 1),
            "all_goals_reached": false,
            "contacts": [{"kind": "obstacle", "a": 0, "b": 0, "start": events[0].time, "stop": stop}],
            "agents": [
                {"name": "a", "goal_reached": false, "time_to_goal": null,
                 "margins": {"singularity": {"min": null, "hard": {"violating_substeps": 0, "first_violation_time": null}},
                             "obstacle": {"min": obstacle.min, "hard": {"first_violation_time": first}}}},
                {"name": "b", "goal_reached": true, "time_to_goal": 0.0, "control_effort": 0.0,
                 "margins": {"singularity": {"min": null}, "obstacle": {"contact_substeps": 0},
                             "collision": {"hard": {"violating_substeps": 0}}}}
            ],
            "totals": {
                "singularity": {"min": null, "hard_violating_substeps": 0, "first_violation_time": null},
                "obstacle": {"min": obstacle.min, "first_violation_time": first,
                             "hard_violating_substeps": obstacle.hard.violating_substeps}
            },
            "pairs": {
                "collision": [{"a": 0, "b": 1, "hard": {"violating_substeps": 0}}],
                "connectivity": [{"a": 0, "b": 1}, {"a": 1, "b": 0}],
                "obstacle": [{"agent": 0, "obstacle": 0, "min": obstacle.min}, {"agent": 1, "obstacle": 0}]
            }
        });
        assert_matches(&m.to_json(), &want, "metrics");
        assert_eq!(m.contacts[0].stop.is_none(), half == 0);
    }
    assert_eq!(events.len(), 2, "{events:?}");
    assert_eq!(intervals(&events), world.episode_metrics().to_json()["contacts"]);
}
