//! Guarantees of the world: plant agrees with the nominal model, the boundary contains
//! dynamic agents, contacts are reported, sensing is accurate, replay is bit-identical.

mod common;

use common::*;
use serde_json::json;
use swarmpc::dynamics::{rk4_step, wrap_angle};
use swarmpc::safety::Kind;
use swarmpc::world::{ActionError, ContactKind, World};

/// Run plant and RK4 model side by side under a fixed input sequence; returns the max
/// state error after one control step and after 1 s.
fn plant_vs_model(v: serde_json::Value, inputs: impl Fn(usize) -> Vec<f64>) -> (f64, f64) {
    let s = scenario(&v);
    let h = s.timing.control_period;
    let mut world = World::new(s.clone());
    let model = s.agents[0].dynamics.clone();
    let m = model.as_dyn();
    let ns = m.n_state();
    let n = s.n_agents();
    let mut z: Vec<Vec<f64>> = (0..n).map(|i| s.agents[i].initial.clone()).collect();
    let (mut one_step, mut one_second) = (0.0, 0.0);
    for k in 0..10 {
        let u = inputs(k);
        world.step(&u).unwrap();
        let nu = m.n_input();
        for i in 0..n {
            // integrate the nominal model with a fine RK4 (10 sub-steps per h)
            for _ in 0..10 {
                let mut next = vec![0.0; ns];
                rk4_step(m, &z[i], &u[i * nu..(i + 1) * nu], None, h / 10.0, &mut next);
                z[i] = next;
            }
        }
        let states = world.states();
        let mut err: f64 = 0.0;
        for i in 0..n {
            let mut e = vec![0.0; ns];
            m.error(&states[i * ns..(i + 1) * ns], &z[i], &mut e);
            err = err.max(e.iter().map(|x| x.abs()).fold(0.0, f64::max));
        }
        if k == 0 {
            one_step = err;
        }
        one_second = err;
    }
    (one_step, one_second)
}

#[test]
fn rigid_body_plant_matches_nominal_model_without_disturbance() {
    // force and body torque on three axes: exercises translation, J_q and the gyroscopic term
    let (e1, e10) = plant_vs_model(two_rigid_bodies(), |k| {
        let s = (k as f64 * 0.3).sin();
        vec![3.0, -2.0 * s, 1.0, 0.2, -0.1, 0.15 * s, -1.0, 2.0, 0.5, 0.05, 0.1, -0.2]
    });
    println!("rigid body plant vs RK4 model: one step {e1:.3e}, 1 s {e10:.3e}");
    assert!(e1 < 2e-3, "one-step error {e1}");
    assert!(e10 < 2e-2, "1 s error {e10}");
}

#[test]
fn unicycle_plant_matches_nominal_model_without_disturbance() {
    let (e1, e10) = plant_vs_model(two_unicycles(), |k| vec![8.0, 4.0 - 0.5 * k as f64, 5.0, -3.0]);
    println!("unicycle plant vs RK4 model: one step {e1:.3e}, 1 s {e10:.3e}");
    assert!(e1 < 1e-4, "one-step error {e1}");
    assert!(e10 < 1e-3, "1 s error {e10}");
}

#[test]
fn no_agent_leaves_the_workspace_under_maximal_outward_force() {
    let mut v = json!({
        "workspace": {"center": [1.0, -2.0, 0.5], "radius": 6.0},
        "agents": [], "timing": {"control_period": 0.05, "substeps": 5}
    });
    // 6 agents near the centre, each pushed outward (plus a tangential component on some)
    let dirs =
        [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [0.577, 0.577, -0.577]];
    let mut agents = Vec::new();
    for (i, d) in dirs.iter().enumerate() {
        let p = [1.0 + 1.2 * d[0], -2.0 + 1.2 * d[1], 0.5 + 1.2 * d[2]];
        agents.push(json!({"name": format!("a{i}"), "radius": 0.4, "sensing_range": 20.0, "detection_range": 2.0,
            "input_bound": 10.0, "dynamics": {"model": "rigid_body", "mass": 1.0},
            "initial": [p[0], p[1], p[2], 0, 0, 0], "goal": [p[0], p[1], p[2], 0, 0, 0]}));
    }
    v["agents"] = json!(agents);
    let s = scenario(&v);
    let mut world = World::new(s.clone());
    let center = s.workspace.center;
    let mut worst: f64 = f64::INFINITY;
    let mut boundary_contacts = 0;
    for k in 0..200 {
        let mut u = Vec::new();
        for (i, d) in dirs.iter().enumerate() {
            // maximal outward force ‖f‖ = ū, with a rotating tangential part for half the agents
            let tang = if i % 2 == 0 { 0.0 } else { 0.6 * (k as f64 * 0.2).sin() };
            let f = [d[0] + tang * d[1], d[1] - tang * d[0], d[2]];
            let nf = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
            u.extend_from_slice(&[10.0 * f[0] / nf, 10.0 * f[1] / nf, 10.0 * f[2] / nf, 0.0, 0.0, 0.0]);
        }
        let r = world.step(&u).unwrap();
        boundary_contacts += r.contacts.iter().filter(|c| c.kind == ContactKind::Boundary && c.started).count();
        for (i, p) in world.positions().iter().enumerate() {
            let d = swarmpc::geometry::dist(*p, center);
            // the whole body stays inside: ‖p − p_W‖ + r_i ≤ r_W
            worst = worst.min(s.workspace.radius - (d + s.agents[i].radius));
        }
    }
    assert!((world.time() - 10.0).abs() < 1e-9);
    println!("worst body-to-boundary clearance over 10 s: {worst:.3e} m; boundary contacts: {boundary_contacts}");
    assert!(worst >= 0.0, "an agent left the workspace by {}", -worst);
    assert!(boundary_contacts >= 6, "every agent should have hit the boundary");
    // the exact metric agrees that nobody crossed the hard limit
    let m = world.episode_metrics();
    assert_eq!(m.totals.boundary.hard_violating_substeps, 0);
}

#[test]
fn scripted_rigid_body_collision_reports_contact_events() {
    // two rigid bodies on a head-on course along x: Rapier stops them at contact, so the
    // collision shows as contact events and contact time with a margin of ~0
    let v = json!({
        "workspace": {"center": [0, 0, 0], "radius": 20.0},
        "obstacles": [{"center": [0.0, 6.0, 0.0], "radius": 1.0}],
        "agents": [
            {"name": "a", "radius": 0.5, "sensing_range": 10.0, "detection_range": 3.0, "input_bound": 10.0,
             "dynamics": {"model": "rigid_body", "mass": 1.0}, "initial": [-3, 0, 0, 0, 0, 0], "goal": [3, 0, 0, 0, 0, 0]},
            {"name": "b", "radius": 0.5, "sensing_range": 10.0, "detection_range": 3.0, "input_bound": 10.0,
             "dynamics": {"model": "rigid_body", "mass": 1.0}, "initial": [3, 0, 0, 0, 0, 0], "goal": [-3, 0, 0, 0, 0, 0]}
        ]
    });
    let mut world = World::new(scenario(&v));
    let mut started = None;
    let mut stopped = None;
    let mut contact_steps = 0;
    for k in 0..30 {
        // push together for 1.5 s (they meet at ~1.1 s and stay pressed), then apart
        let f = if k < 15 { 4.0 } else { -6.0 };
        let r = world.step(&[f, 0.0, 0.0, 0.0, 0.0, 0.0, -f, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
        for c in &r.contacts {
            assert_eq!((c.kind, c.a, c.b), (ContactKind::Agent, 0, 1));
            if c.started && started.is_none() {
                started = Some(c.time);
            }
            if !c.started {
                stopped = Some(c.time);
            }
        }
        if r.in_contact[Kind::Collision as usize][0] {
            assert!(r.in_contact[Kind::Collision as usize][1]);
            // in contact means touching: the exact clearance is within CONTACT_DISTANCE
            assert!(r.margins.get(Kind::Collision, 0) <= swarmpc::world::CONTACT_DISTANCE);
            contact_steps += 1;
        }
    }
    let (t0, t1) = (started.expect("contact start"), stopped.expect("contact stop"));
    assert!(t0 > 0.5 && t0 < 1.5 && t1 > 1.5 && t1 < 2.0, "contact from {t0} to {t1}");
    assert!(contact_steps >= 3, "{contact_steps}");
    let m = world.episode_metrics();
    let contacts = &m.contacts;
    assert_eq!(contacts.len(), 1);
    assert_eq!(contacts[0].kind, ContactKind::Agent);
    assert!((contacts[0].start - t0).abs() < 1e-12);
    assert!(m.agents[0].margins.collision.contact_substeps.unwrap() > 0);
    assert!(m.totals.collision.min < 1e-3);
    assert!(m.totals.collision.tight_violating_substeps > 0);
    // never near the obstacle
    assert_eq!(m.totals.obstacle.hard_violating_substeps, 0);
    assert_eq!(m.totals.obstacle.contact_substeps, Some(0));
}

#[test]
fn kinematic_unicycles_pass_through_obstacles_and_the_metrics_show_it() {
    // a unicycle driven straight through an obstacle: kinematic bodies do not respond to
    // contacts, so the exact margin goes negative and contact events start and stop
    let v = json!({
        "workspace": {"center": [0, 0, 0], "radius": 20.0},
        "obstacles": [{"center": [0.0, 0.0, 0.0], "radius": 1.0}],
        "agents": [
            {"name": "a", "radius": 0.5, "sensing_range": 30.0, "detection_range": 4.0, "input_bound": 20.0,
             "dynamics": {"model": "unicycle"}, "initial": [-4, 0, 0], "goal": [4, 0, 0]},
            {"name": "b", "radius": 0.5, "sensing_range": 30.0, "detection_range": 4.0, "input_bound": 20.0,
             "dynamics": {"model": "unicycle"}, "initial": [-4, 5, 0], "goal": [4, 5, 0]}
        ]
    });
    let mut world = World::new(scenario(&v));
    let mut events = Vec::new();
    for _ in 0..20 {
        let r = world.step(&[4.0, 0.0, 4.0, 0.0]).unwrap();
        events.extend(r.contacts);
    }
    // agent 0 travels 8 m at 4 m/s: enters at x = −1.5 (t = 0.625), leaves at x = 1.5 (t = 1.375)
    let start = events.iter().find(|c| c.started).expect("start");
    let stop = events.iter().find(|c| !c.started).expect("stop");
    assert_eq!((start.kind, start.a, start.b), (ContactKind::Obstacle, 0, 0));
    // event times are the ends of the first substeps in / out of contact (0.01 s substeps)
    assert!((start.time - 0.63).abs() < 1e-9, "start {}", start.time);
    assert!((stop.time - 1.38).abs() < 1e-9, "stop {}", stop.time);
    let m = world.episode_metrics();
    let hard = &m.agents[0].margins.obstacle.hard;
    // margin ≤ 0 while ‖x‖ ≤ 1.5: 0.75 s of the 2 s, at 0.01 s substeps
    assert!((hard.violation_time - 0.75).abs() <= 0.021, "{hard:?}");
    assert!((hard.first_violation_time.unwrap() - 0.63).abs() <= 0.011);
    assert!((m.agents[0].margins.obstacle.min + 1.5).abs() < 1e-9);
    assert_eq!(m.agents[1].margins.obstacle.hard.violating_substeps, 0);
}

/// Kinematic worlds with many obstacles (the rays' obstacle grid) find every
/// agent–obstacle contact: at each step (one substep) an agent is reported in contact with
/// an obstacle exactly when some obstacle's exact clearance is within CONTACT_DISTANCE.
#[test]
fn kinematic_obstacle_contacts_of_worlds_with_many_obstacles_are_all_found() {
    use swarmpc::rng::Rng;
    use swarmpc::world::CONTACT_DISTANCE;
    let mut rng = Rng::new(11);
    let obstacles: Vec<_> = (0..40)
        .map(|k| json!({"center": [-18.0 + 0.9 * k as f64, rng.range(-1.5, 1.5), 0.0], "radius": rng.range(0.1, 0.4)}))
        .collect();
    let agents: Vec<_> = (0..12)
        .map(|k| {
            json!({"name": format!("a{k}"), "radius": 0.3, "sensing_range": 40.0, "detection_range": 2.0,
            "input_bound": 3.0, "dynamics": {"model": "unicycle"},
            "initial": [-16.0 + 3.0 * k as f64, if k % 2 == 0 { 4.0 } else { -4.0 }, 0.0],
            "goal": [-15.0 + 3.0 * k as f64, if k % 2 == 0 { 5.0 } else { -5.0 }, 0.0]})
        })
        .collect();
    let v = json!({"workspace": {"center": [0, 0, 0], "radius": 30.0}, "obstacles": obstacles, "agents": agents,
        "timing": {"control_period": 0.05, "substeps": 1}, "sensing": {"rays": 8}});
    let s = scenario(&v);
    let mut world = World::new(s.clone());
    let n = world.n_agents();
    let mut touching = 0;
    for step in 0..400 {
        // towards the row of obstacles and back (headings turn slowly)
        let u: Vec<f64> = (0..n)
            .flat_map(|i| [if (step / 100) % 2 == 0 { 1.5 } else { -1.5 }, if i % 2 == 0 { -0.4 } else { 0.4 }])
            .collect();
        let r = world.step(&u).unwrap();
        for i in 0..n {
            let p = world.positions()[i];
            let want = s.obstacles.iter().any(|o| {
                let d =
                    ((p[0] - o.center[0]).powi(2) + (p[1] - o.center[1]).powi(2) + (p[2] - o.center[2]).powi(2)).sqrt();
                d - 0.3 - o.radius <= CONTACT_DISTANCE
            });
            assert_eq!(r.in_contact[Kind::Obstacle as usize][i], want, "agent {i} at step {step}");
            touching += want as usize;
        }
    }
    assert!(touching > 50, "agents touched obstacles ({touching})");
}

#[test]
fn obstacle_reconstruction_is_accurate_range_limited_and_respects_occlusion() {
    let v = json!({
        "workspace": {"center": [0, 0, 0], "radius": 30.0},
        "obstacles": [
            {"center": [3.0, 0.0, 0.0], "radius": 1.0},
            {"center": [7.0, 0.0, 0.0], "radius": 1.5},
            {"center": [0.0, 0.0, 9.0], "radius": 1.0}
        ],
        "agents": [
            {"name": "a", "radius": 0.5, "sensing_range": 30.0, "detection_range": 6.0, "input_bound": 1.0,
             "dynamics": {"model": "rigid_body"}, "initial": [0, 0, 0, 0, 0, 0], "goal": [0, 0, -2, 0, 0, 0]},
            {"name": "b", "radius": 0.5, "sensing_range": 30.0, "detection_range": 6.0, "input_bound": 1.0,
             "dynamics": {"model": "rigid_body"}, "initial": [-5, 0, 0, 0, 0, 0], "goal": [-5, 0, -2, 0, 0, 0]}
        ],
        "sensing": {"rays": 4000}
    });
    let s = scenario(&v);
    let world = World::new(s);
    let view = world.local_view(0);
    // obstacle 0 (distance 2..4) is seen and reconstructed within 1e-3
    let o0 = view.obstacles.iter().find(|o| o.id == 0).expect("obstacle 0 reconstructed");
    assert!(swarmpc::geometry::dist(o0.center, [3.0, 0.0, 0.0]) < 1e-3, "{:?}", o0.center);
    assert!((o0.radius - 1.0).abs() < 1e-3);
    assert!(o0.n_points >= 4);
    // obstacle 1 lies behind obstacle 0 along +x, and its near surface (5.5) is within b = 6:
    // only points not hidden by obstacle 0 may be seen
    for p in world.sensed_points(0) {
        let d = swarmpc::geometry::norm(*p);
        assert!(d <= 6.0 + 1e-9, "point beyond b_i: {d}");
        // every sensed point lies on some obstacle surface
        let on0 = (swarmpc::geometry::dist(*p, [3.0, 0.0, 0.0]) - 1.0).abs() < 1e-9;
        let on1 = (swarmpc::geometry::dist(*p, [7.0, 0.0, 0.0]) - 1.5).abs() < 1e-9;
        assert!(on0 || on1);
        if on1 {
            // the segment from the agent to the point must not cross obstacle 0
            let t = (p[0] * 3.0) / swarmpc::geometry::dot(*p, *p);
            let closest = swarmpc::geometry::scale(*p, t.clamp(0.0, 1.0));
            assert!(swarmpc::geometry::dist(closest, [3.0, 0.0, 0.0]) >= 1.0 - 1e-9, "occluded point seen: {p:?}");
        }
    }
    // obstacle 2 is 8 m away (surface) > b = 6: not detected
    assert!(view.obstacles.iter().all(|o| o.id != 2));
    // agent b at x = −5 sees nothing within 6 m (nearest surface is 7 m away)
    assert!(world.local_view(1).obstacles.is_empty());
    assert!(world.sensed_points(1).is_empty());
}

#[test]
fn noisy_sensing_is_seeded_and_still_close() {
    let mut v = json!({
        "workspace": {"center": [0, 0, 0], "radius": 30.0},
        "obstacles": [{"center": [3.0, 0.0, 0.0], "radius": 1.0}],
        "agents": [
            {"name": "a", "radius": 0.5, "sensing_range": 30.0, "detection_range": 6.0,
             "dynamics": {"model": "rigid_body"}, "initial": [0, 0, 0, 0, 0, 0], "goal": [0, 0, -2, 0, 0, 0]},
            {"name": "b", "radius": 0.5, "sensing_range": 30.0, "detection_range": 6.0,
             "dynamics": {"model": "rigid_body"}, "initial": [-5, 0, 0, 0, 0, 0], "goal": [-5, 0, -2, 0, 0, 0]}
        ],
        "sensing": {"rays": 2000, "noise_std": 0.01}
    });
    let mut w1 = World::new(scenario(&v));
    let mut w2 = World::new(scenario(&v));
    for _ in 0..5 {
        w1.step(&[0.0; 12]).unwrap();
        w2.step(&[0.0; 12]).unwrap();
    }
    let (a, b) = (w1.local_view(0), w2.local_view(0));
    assert_eq!(a.obstacles, b.obstacles, "same seed, same noisy reconstruction");
    let o = &a.obstacles[0];
    assert!(swarmpc::geometry::dist(o.center, [3.0, 0.0, 0.0]) < 0.1 && (o.radius - 1.0).abs() < 0.1);
    assert!(o.rms_residual > 0.001, "noise must show in the residual");
    v["seed"] = json!(99);
    let w3 = World::new(scenario(&v));
    assert_ne!(w3.sensed_points(0), w1.sensed_points(0));
}

#[test]
fn replay_is_bit_identical_for_the_same_seed() {
    let mut v = two_rigid_bodies();
    v["disturbance"] = json!({"model": "uniform", "bound": 0.5});
    v["agents"][0]["mismatch"] = json!({"mass_scale": 1.1, "linear_damping": 0.1});
    let s = scenario(&v);
    let run = |seed: u64| {
        let mut w = World::new(s.clone());
        w.reset(Some(seed));
        let mut trace = Vec::new();
        for k in 0..40 {
            let a = (k as f64 * 0.37).sin();
            w.step(&[a, 1.0, -a, 0.1, 0.0, a, -1.0, a, 0.5, 0.0, 0.2, -0.1]).unwrap();
            trace.extend(w.states());
        }
        trace
    };
    let (a, b, c) = (run(7), run(7), run(8));
    assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()), "same seed must replay bit for bit");
    assert!(max_abs_diff(&a, &c) > 1e-6, "another seed draws another disturbance");
    // reset() on a used world replays too
    let mut w = World::new(s.clone());
    w.step(&[1.0; 12]).unwrap();
    w.reset(Some(7));
    let mut trace = Vec::new();
    for k in 0..40 {
        let a = (k as f64 * 0.37).sin();
        w.step(&[a, 1.0, -a, 0.1, 0.0, a, -1.0, a, 0.5, 0.0, 0.2, -0.1]).unwrap();
        trace.extend(w.states());
    }
    assert!(trace.iter().zip(&a).all(|(x, y)| x.to_bits() == y.to_bits()));
}

#[test]
fn bad_actions_are_rejected_and_leave_the_world_unchanged() {
    let mut w = World::new(scenario(&two_unicycles()));
    w.step(&[1.0, 0.1, 1.0, 0.0]).unwrap();
    let before = (w.time(), w.states(), w.episode_metrics());
    assert!(matches!(w.step(&[1.0, 0.0, 1.0]), Err(ActionError::Shape { expected: 4, got: 3, .. })));
    assert!(matches!(w.step(&[1.0, f64::NAN, 1.0, 0.0]), Err(ActionError::NonFinite { agent: 0, component: 1, .. })));
    assert!(matches!(
        w.step(&[1.0, 0.0, f64::INFINITY, 0.0]),
        Err(ActionError::NonFinite { agent: 1, component: 0, .. })
    ));
    assert_eq!(before, (w.time(), w.states(), w.episode_metrics()));
}

#[test]
fn inputs_beyond_the_bound_are_projected_and_counted() {
    let mut w = World::new(scenario(&two_unicycles()));
    let r = w.step(&[30.0, 40.0, 3.0, 4.0]).unwrap();
    // ū = 20: (30, 40) has norm 50 → (12, 16)
    assert!((r.applied[0] - 12.0).abs() < 1e-12 && (r.applied[1] - 16.0).abs() < 1e-12);
    assert_eq!(r.saturated, vec![true, false]);
    assert_eq!(&r.applied[2..], &[3.0, 4.0]);
    let m = w.episode_metrics();
    assert_eq!(m.agents[0].saturation_count, 1);
    assert_eq!(m.agents[1].saturation_count, 0);
    // effort ∫‖u‖² dt over one step of h = 0.1
    assert!((m.agents[0].control_effort - 400.0 * 0.1).abs() < 1e-9);
}

#[test]
fn sinusoidal_disturbance_moves_a_resting_unicycle_as_integrated() {
    // paper's w = 0.1 sin(2t)[1,1,1]; with u = 0, x(t) = x0 + 0.05 (1 − cos 2t)
    let mut v = two_unicycles();
    v["disturbance"] = json!({"model": "sinusoidal", "amplitude": 0.1, "frequency": 2.0, "direction": [1, 1, 1]});
    let mut w = World::new(scenario(&v));
    for _ in 0..10 {
        w.step(&[0.0; 4]).unwrap();
    }
    let z = w.state(0);
    let expect = 0.05 * (1.0 - (2.0f64).cos());
    assert!((z[0] - (-5.0 + expect)).abs() < 1e-5, "x = {}", z[0]);
    assert!((z[1] - expect).abs() < 1e-5);
    assert!((wrap_angle(z[2] - 0.3) - expect).abs() < 1e-5);
}

#[test]
fn goal_reached_and_time_to_goal_are_reported() {
    // a unicycle starting on its goal stays there: reached at t = 0
    let mut v = two_unicycles();
    v["agents"][0]["goal"] = json!([-5, 0, 0.3]);
    let mut w = World::new(scenario(&v));
    for _ in 0..5 {
        w.step(&[0.0, 0.0, 0.0, 0.0]).unwrap();
    }
    let m = w.episode_metrics();
    assert!(m.agents[0].goal_reached);
    assert_eq!(m.agents[0].time_to_goal, Some(0.0));
    assert!(!m.agents[1].goal_reached);
    assert!(!m.all_goals_reached);
}
