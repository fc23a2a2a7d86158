//! The CBF filter's guarantee, checked on many random states and adversarial nominal
//! inputs of both models (near-contact pairs, agents at the workspace boundary and at
//! obstacles, stretched neighbour links, fast rigid bodies, gravity).
//!
//! "Unsafe": the one-step prediction of the joint input — every agent's own motion under
//! its input held over one control period, by the plant's integration without
//! disturbance, at every physics substep — violates a hard limit of Problem 1: agent–
//! agent collision (every pair), agent–obstacle, workspace boundary, or connectivity to
//! N_i (margin ≤ 0). The prediction here is written independently of the filter: RK4
//! sub-steps of the nominal model and Rapier's symplectic Euler for the rigid body, the
//! midpoint-heading update for the unicycle. The views hold the true obstacles (ideal
//! sensing).
//!
//! Promises: (1) an output the filter reports `safe` for every agent is safe; (2) for
//! unicycles, whose v = 0 is safe in every safe state, the output is always safe;
//! (3) for a rigid body alone among obstacles, whenever any of many sampled inputs is
//! safe, so is the filter's output; (4) without the soft barriers (the DNMPC's `shield`)
//! promises (1) and (2) hold and an input reported `nominal` passes unchanged.

mod common;

use serde_json::{json, Value};
use swarmpc::cbf::{CbfFilter, CbfOptions, FilterStatus};
use swarmpc::dynamics::rk4_step;
use swarmpc::rng::Rng;
use swarmpc::world::{AgentStates, LocalView, ReconstructedObstacle};
use swarmpc::Scenario;

struct States {
    z: Vec<Vec<f64>>,
    rigid: bool,
}

impl AgentStates for States {
    fn time(&self) -> f64 {
        0.0
    }
    fn n_state(&self) -> usize {
        self.z[0].len()
    }
    fn position(&self, j: usize) -> [f64; 3] {
        let z = &self.z[j];
        if self.rigid {
            [z[0], z[1], z[2]]
        } else {
            [z[0], z[1], 0.0]
        }
    }
    fn state_into(&self, j: usize, z: &mut [f64]) {
        z.copy_from_slice(&self.z[j]);
    }
}

type Obstacles = Vec<([f64; 3], f64)>;

fn views(s: &Scenario, states: &States, obstacles: &Obstacles) -> Vec<LocalView> {
    (0..s.n_agents())
        .map(|i| {
            let mut v = LocalView::empty(i, s.workspace.clone());
            let obs = obstacles.iter().enumerate().map(|(id, (c, r))| ReconstructedObstacle {
                id,
                center: *c,
                radius: *r,
                n_points: 10,
                rms_residual: 0.0,
            });
            v.fill(s, i, states, 0..s.n_agents(), obs);
            v
        })
        .collect()
}

/// Four agents in a row, both models: neighbour pairs 0 ↔ 1 and 2 ↔ 3, and with
/// `one_sided` also 1 → 2 (agent 2 does not list 1, so agent 1 alone keeps that link).
fn base(rigid: bool, gravity: f64, one_sided: bool) -> Scenario {
    let agents: Vec<Value> = (0..4)
        .map(|k| {
            let x = -2.25 + 1.5 * k as f64;
            if rigid {
                json!({"name": format!("a{k}"), "radius": 0.4, "sensing_range": 2.0, "detection_range": 3.0,
                    "dynamics": {"model": "rigid_body", "mass": 2.0, "inertia": [0.1, 0.1, 0.1],
                        "gravity": [0.0, 0.0, -gravity]},
                    "input_bound": 40.0, "initial": [x, 0, 0, 0, 0, 0], "goal": [x, 2.0, 0, 0, 0, 0]})
            } else {
                json!({"name": format!("a{k}"), "radius": 0.4, "sensing_range": 2.0, "detection_range": 3.0,
                    "dynamics": {"model": "unicycle"}, "input_bound": 4.0,
                    "initial": [x, 0, 0], "goal": [x, 2.0, 0]})
            }
        })
        .collect();
    let second = if one_sided { json!(["a0", "a2"]) } else { json!(["a0"]) };
    let v = json!({"workspace": {"center": [0, 0, 0], "radius": 5.0}, "agents": agents,
        "neighbours": [["a1"], second, ["a3"], ["a2"]],
        "timing": {"control_period": if rigid { 0.05 } else { 0.1 }, "substeps": if rigid { 5 } else { 10 }}});
    common::scenario(&v)
}

fn unit(rng: &mut Rng, dim: usize) -> [f64; 3] {
    loop {
        let mut x = [rng.normal(), rng.normal(), if dim == 3 { rng.normal() } else { 0.0 }];
        let n = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
        if n > 1e-6 {
            x.iter_mut().for_each(|c| *c /= n);
            return x;
        }
    }
}

fn add(a: [f64; 3], b: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2]]
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Smallest hard margin over every limit of Problem 1 for positions `p`.
fn hard_margin(s: &Scenario, p: &[[f64; 3]], obstacles: &Obstacles) -> f64 {
    let mut m = f64::INFINITY;
    let n = p.len();
    for i in 0..n {
        let ri = s.agents[i].radius;
        for j in i + 1..n {
            m = m.min(dist(p[i], p[j]) - ri - s.agents[j].radius);
        }
        for &j in &s.neighbours[i] {
            m = m.min(s.agents[i].sensing_range - dist(p[i], p[j]));
        }
        for (c, r) in obstacles {
            m = m.min(dist(p[i], *c) - ri - r);
        }
        m = m.min(s.workspace.radius - ri - dist(p[i], s.workspace.center));
    }
    m
}

/// A random state with every hard limit holding, built to sit near the limits.
fn random_state(s: &Scenario, rng: &mut Rng, rigid: bool) -> Option<(States, Obstacles)> {
    let n = s.n_agents();
    let dim = if rigid { 3 } else { 2 };
    let r_w = s.workspace.radius;
    let mut p: Vec<[f64; 3]> = Vec::new();
    for i in 0..n {
        let ri = s.agents[i].radius;
        let pi = match (i, rng.range(0.0, 1.0)) {
            (0, x) if x < 0.4 => add([0.0; 3], unit(rng, dim), r_w - ri - rng.range(1e-4, 0.1)),
            (0, _) => add([0.0; 3], unit(rng, dim), rng.range(0.0, r_w - ri - 0.1)),
            (_, x) if x < 0.5 => {
                // near contact with the previous agent
                add(p[i - 1], unit(rng, dim), ri + s.agents[i - 1].radius + rng.range(1e-4, 0.1))
            }
            (_, x) if x < 0.8 => {
                // a stretched link to the previous agent
                add(
                    p[i - 1],
                    unit(rng, dim),
                    s.agents[i].sensing_range.min(s.agents[i - 1].sensing_range) - rng.range(1e-4, 0.1),
                )
            }
            _ => add(p[i - 1], unit(rng, dim), rng.range(0.9, 1.9)),
        };
        p.push(pi);
    }
    let mut obstacles = Vec::new();
    for _ in 0..rng.range(0.0, 3.99) as usize {
        let k = rng.range(0.0, n as f64 - 1e-9) as usize;
        let r = rng.range(0.2, 1.0);
        let c = add(p[k], unit(rng, dim), s.agents[k].radius + r + rng.range(1e-4, 0.15));
        obstacles.push((c, r));
    }
    if hard_margin(s, &p, &obstacles) <= 1e-9 {
        return None;
    }
    let z = p
        .iter()
        .map(|pi| {
            if rigid {
                let speed = rng.range(0.0, 3.0);
                let v = add([0.0; 3], unit(rng, 3), speed);
                vec![
                    pi[0],
                    pi[1],
                    pi[2],
                    rng.range(-0.3, 0.3),
                    rng.range(-0.3, 0.3),
                    rng.range(-3.0, 3.0),
                    v[0],
                    v[1],
                    v[2],
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                ]
            } else {
                vec![pi[0], pi[1], rng.range(-10.0, 10.0)]
            }
        })
        .collect();
    Some((States { z, rigid }, obstacles))
}

/// Adversarial nominal inputs: uniform in the box (the `random` policy), or the full
/// bound pointed at a hazard.
fn random_inputs(s: &Scenario, rng: &mut Rng, rigid: bool) -> Vec<f64> {
    let m = if rigid { 6 } else { 2 };
    let mut u = Vec::new();
    for a in &s.agents {
        let b = a.input_bound;
        if rng.range(0.0, 1.0) < 0.5 {
            u.extend((0..m).map(|_| rng.range(-b, b)));
        } else {
            let d = unit(rng, if rigid { 3 } else { 2 });
            if rigid {
                u.extend([b * d[0], b * d[1], b * d[2], 0.0, 0.0, 0.0]);
            } else {
                u.extend([b * d[0], b * d[1]]);
            }
        }
    }
    u
}

/// The independent one-step prediction: smallest hard margin over the period's substeps.
fn predicted_margin(s: &Scenario, states: &States, u: &[f64], obstacles: &Obstacles, symplectic: bool) -> f64 {
    let model = s.model();
    let (m, ns) = (model.n_input(), model.n_state());
    let h = s.timing.control_period;
    let steps = s.timing.substeps as usize;
    let dt = h / steps as f64;
    let mut z: Vec<Vec<f64>> = states.z.clone();
    let mut worst = f64::INFINITY;
    for _ in 0..steps {
        for (i, zi) in z.iter_mut().enumerate() {
            let ui = &u[i * m..(i + 1) * m];
            if states.rigid {
                let a = s.agents[i].dynamics.as_dyn();
                let mut dz = vec![0.0; ns];
                if symplectic {
                    a.f(zi, ui, &mut dz);
                    for k in 0..3 {
                        zi[6 + k] += dt * dz[6 + k];
                        zi[k] += dt * zi[6 + k];
                    }
                } else {
                    let mut out = vec![0.0; ns];
                    rk4_step(a, zi, ui, None, dt, &mut out);
                    zi.copy_from_slice(&out);
                }
            } else {
                let mid = zi[2] + 0.5 * ui[1] * dt;
                zi[0] += dt * ui[0] * mid.cos();
                zi[1] += dt * ui[0] * mid.sin();
                zi[2] += ui[1] * dt;
            }
        }
        let p: Vec<[f64; 3]> =
            z.iter().map(|zi| if states.rigid { [zi[0], zi[1], zi[2]] } else { [zi[0], zi[1], 0.0] }).collect();
        worst = worst.min(hard_margin(s, &p, obstacles));
    }
    worst
}

/// Random states and inputs; returns (trials, agent fallbacks). `always_safe`: assert that
/// every output is safe and no agent falls back.
fn check_joint(s: &Scenario, rigid: bool, always_safe: bool, trials: usize, seed: u64) -> (usize, usize) {
    check_joint_with(s, rigid, always_safe, trials, seed, CbfOptions::default())
}

/// [`check_joint`] with `options`; without soft barriers also: an input reported
/// `nominal` is the nominal one, bit for bit.
fn check_joint_with(
    s: &Scenario,
    rigid: bool,
    always_safe: bool,
    trials: usize,
    seed: u64,
    options: CbfOptions,
) -> (usize, usize) {
    let soft = options.soft_barriers;
    let f = CbfFilter::new(s, options);
    let mut rng = Rng::new(seed);
    let (mut done, mut fallbacks, mut safe_trials) = (0, 0, 0);
    while done < trials {
        let Some((states, obstacles)) = random_state(s, &mut rng, rigid) else { continue };
        done += 1;
        let vs = views(s, &states, &obstacles);
        let u_nom = random_inputs(s, &mut rng, rigid);
        let (u, reports) = f.filter(&vs, &u_nom);
        let all_safe = reports.iter().all(|r| r.safe);
        fallbacks += reports.iter().filter(|r| r.status.is_fallback()).count();
        if always_safe {
            assert!(all_safe, "trial {done}: a unicycle output is not safe: {reports:?}");
            assert!(reports.iter().all(|r| !r.status.is_fallback()), "trial {done}: {reports:?}");
        }
        for i in 0..s.n_agents() {
            let m = u.len() / s.n_agents();
            let norm = u[i * m..(i + 1) * m].iter().map(|x| x * x).sum::<f64>().sqrt();
            assert!(norm <= s.agents[i].input_bound * (1.0 + 1e-12), "input bound of agent {i}");
        }
        if !soft {
            let m = u.len() / s.n_agents();
            for (i, r) in reports.iter().enumerate() {
                let (a, b) = (&u[i * m..(i + 1) * m], &u_nom[i * m..(i + 1) * m]);
                // (a nominal input beyond ū is first scaled onto the input ball)
                if b.iter().map(|x| x * x).sum::<f64>().sqrt() <= s.agents[i].input_bound {
                    let kept = a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
                    if r.status == FilterStatus::Nominal {
                        assert!(kept && r.correction == 0.0, "trial {done}, agent {i}: {r:?}");
                    } else if !kept {
                        assert!(r.correction > 0.0, "trial {done}, agent {i}: {r:?}");
                    }
                }
            }
        }
        safe_trials += usize::from(all_safe);
        if all_safe {
            for symplectic in [false, true] {
                if !rigid && symplectic {
                    continue;
                }
                let margin = predicted_margin(s, &states, &u, &obstacles, symplectic);
                assert!(
                    margin > 0.0,
                    "trial {done} (symplectic {symplectic}): unsafe output, margin {margin}, {reports:?}"
                );
            }
        }
        // determinism: the same views and inputs give the same bits
        let (again, _) = f.filter(&vs, &u_nom);
        assert!(u.iter().zip(&again).all(|(a, b)| a.to_bits() == b.to_bits()));
    }
    // the soundness check above ran on most trials
    assert!(safe_trials > done / 2, "only {safe_trials} of {done} trials had every agent safe");
    (done, fallbacks)
}

/// Mutual pairs only: v = 0 keeps every row, so every output is safe.
#[test]
fn unicycle_outputs_are_always_one_step_safe() {
    check_joint(&base(false, 0.0, false), false, true, 1500, 1);
}

/// A one-sided link must hold against the partner's worst motion, which a stretched
/// link cannot: then the agent reports it, and what it reports safe is safe.
#[test]
fn unicycle_outputs_reported_safe_are_safe_with_a_one_sided_link() {
    let (n, fallbacks) = check_joint(&base(false, 0.0, true), false, false, 800, 4);
    assert!(fallbacks > 0 && fallbacks < n, "{fallbacks} fallbacks in {n} trials");
}

/// Without the soft barriers (the DNMPC's `shield`): the same promises, and a nominal
/// input that meets every one-step row passes unchanged.
#[test]
fn without_soft_barriers_safe_inputs_pass_unchanged_and_outputs_stay_safe() {
    let veto = CbfOptions { soft_barriers: false, ..CbfOptions::default() };
    let (n, _) = check_joint_with(&base(false, 0.0, false), false, true, 1500, 11, veto.clone());
    assert_eq!(n, 1500);
    let (n, fallbacks) = check_joint_with(&base(false, 0.0, true), false, false, 800, 14, veto.clone());
    assert!(fallbacks < n, "{fallbacks} fallbacks in {n} trials");
    let (n, fallbacks) = check_joint_with(&base(true, 0.0, true), true, false, 600, 12, veto.clone());
    assert!(fallbacks < n, "{fallbacks} fallbacks in {n} trials of 4 agents");
    check_joint_with(&base(true, 9.81, false), true, false, 400, 13, veto.clone());
    // with a reserve tier first the unicycles' outputs stay safe
    let reserved = CbfOptions { reserve: 0.01, ..veto };
    let (n, _) = check_joint_with(&base(false, 0.0, false), false, true, 800, 15, reserved);
    assert_eq!(n, 800);
}

/// A unicycle skimming an obstacle under a disturbance that pushes it in: standing still
/// is not safe (the disturbance's reach over one period exceeds the gap), and neither is
/// any speed along its tangent heading at ω = 0; another heading rate is (`turned`), and
/// the output keeps the limit against the worst disturbance.
#[test]
fn a_unicycle_that_cannot_stop_safely_turns_away() {
    let v = json!({"workspace": {"center": [0, 0, 0], "radius": 10.0},
        "obstacles": [{"center": [0.0, 0.0, 0.0], "radius": 1.0}],
        "agents": [{"name": "a", "radius": 0.4, "sensing_range": 2.0, "detection_range": 3.0,
            "dynamics": {"model": "unicycle"}, "input_bound": 4.0,
            "initial": [0.0, -1.5, 0.0], "goal": [3.0, -1.5, 0.0]},
            {"name": "b", "radius": 0.4, "sensing_range": 2.0, "detection_range": 3.0,
            "dynamics": {"model": "unicycle"}, "input_bound": 4.0,
            "initial": [1.5, -2.2, 0.0], "goal": [4.5, -2.2, 0.0]}],
        "disturbance": {"model": "sinusoidal", "amplitude": 0.1, "frequency": 2.0, "phase": 0.0,
            "direction": [1.0, 1.0, 1.0]},
        "timing": {"control_period": 0.1, "substeps": 10}});
    let s = common::scenario(&v);
    // 5 mm from the obstacle, heading along its tangent; its neighbour 1.7 m away
    let states = States { z: vec![vec![0.0, -1.405, 0.0], vec![1.5, -2.2, 0.0]], rigid: false };
    let obstacles = vec![([0.0, 0.0, 0.0], 1.0)];
    let vs = views(&s, &states, &obstacles);
    let f = CbfFilter::new(&s, CbfOptions { soft_barriers: false, ..CbfOptions::default() });
    let w_bar = s.disturbance_of(0).bound();
    assert!(w_bar * 0.1 > 0.005, "the disturbance's reach over h exceeds the 5 mm gap");
    let (u, r) = f.filter_agent(&vs[0], &[0.0, 0.0]);
    assert_eq!(r.status, FilterStatus::Turned, "{r:?}");
    assert!(r.safe && r.one_step_margin >= 0.0, "{r:?}");
    assert!(u[1] != 0.0 && (u[0] * u[0] + u[1] * u[1]).sqrt() <= 4.0 * (1.0 + 1e-12), "{u:?}");
    // the planar clearance after the period, the disturbance's whole reach taken against it
    let mut z = [0.0, -1.405, 0.0];
    let dt = 0.01;
    for _ in 0..10 {
        let mid = z[2] + 0.5 * u[1] * dt;
        z = [z[0] + dt * u[0] * mid.cos(), z[1] + dt * u[0] * mid.sin(), z[2] + u[1] * dt];
    }
    let clearance = (z[0] * z[0] + z[1] * z[1]).sqrt() - 1.4;
    assert!(clearance > w_bar * 0.1, "clearance {clearance}");
}

#[test]
fn rigid_body_outputs_reported_safe_are_one_step_safe() {
    let (n, fallbacks) = check_joint(&base(true, 0.0, true), true, false, 600, 2);
    // fallbacks happen (fast bodies next to a hazard) but are a minority
    assert!(fallbacks < n, "{fallbacks} fallbacks in {n} trials of 4 agents");
    check_joint(&base(true, 9.81, false), true, false, 400, 3);
}

/// Agent 0's own one-step margin against the obstacles and the boundary (both rigid-body
/// integrations), for its input `u0`.
fn own_margin(s: &Scenario, z0: &[f64], u0: &[f64], obstacles: &Obstacles) -> f64 {
    let h = s.timing.control_period;
    let steps = s.timing.substeps as usize;
    let dt = h / steps as f64;
    let a = s.agents[0].dynamics.as_dyn();
    let (ri, r_w) = (s.agents[0].radius, s.workspace.radius);
    let mut worst = f64::INFINITY;
    for symplectic in [false, true] {
        let mut z = z0.to_vec();
        for _ in 0..steps {
            if symplectic {
                let mut dz = vec![0.0; 12];
                a.f(&z, u0, &mut dz);
                for k in 0..3 {
                    z[6 + k] += dt * dz[6 + k];
                    z[k] += dt * z[6 + k];
                }
            } else {
                let mut out = vec![0.0; 12];
                rk4_step(a, &z, u0, None, dt, &mut out);
                z = out;
            }
            let p = [z[0], z[1], z[2]];
            worst = worst.min(r_w - ri - dist(p, s.workspace.center));
            for (c, r) in obstacles {
                worst = worst.min(dist(p, *c) - ri - r);
            }
        }
    }
    worst
}

/// A rigid body among obstacles at the boundary (its partner far away, at rest):
/// whenever one of many sampled inputs (or the full braking input) keeps its one-step
/// prediction safe, the filter's output does too.
#[test]
fn rigid_body_output_is_safe_whenever_a_sampled_input_is() {
    let agent = |name: &str, x: f64| {
        json!({"name": name, "radius": 0.4, "sensing_range": 30.0, "detection_range": 3.0,
            "dynamics": {"model": "rigid_body", "mass": 2.0, "inertia": [0.1, 0.1, 0.1]},
            "input_bound": 20.0, "initial": [x, 0, 0, 0, 0, 0], "goal": [x, 1, 0, 0, 0, 0]})
    };
    let v = json!({"workspace": {"center": [0, 0, 0], "radius": 5.0},
        "agents": [agent("a", 0.0), agent("b", -2.0)], "timing": {"control_period": 0.05, "substeps": 5}});
    let s = common::scenario(&v);
    let f = CbfFilter::new(&s, CbfOptions::default());
    let mut rng = Rng::new(7);
    let (mut exists, mut trials, mut brakes) = (0, 0, 0);
    while trials < 400 {
        let Some((mut states, obstacles)) = random_state(&s, &mut rng, true) else { continue };
        let pa = [states.z[0][0], states.z[0][1], states.z[0][2]];
        let na = (pa[0] * pa[0] + pa[1] * pa[1] + pa[2] * pa[2]).sqrt().max(1e-9);
        let pb = [-2.0 * pa[0] / na, -2.0 * pa[1] / na, -2.0 * pa[2] / na];
        if dist(pa, pb) < 3.0 || obstacles.iter().any(|(c, r)| dist(pb, *c) < r + 0.5) {
            continue;
        }
        states.z[1] = vec![pb[0], pb[1], pb[2], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        trials += 1;
        let z0 = states.z[0].clone();
        let bound = s.agents[0].input_bound;
        let mut candidates: Vec<Vec<f64>> = (0..300)
            .map(|_| {
                let d = unit(&mut rng, 3);
                let r = bound * rng.range(0.0, 1.0).cbrt();
                vec![r * d[0], r * d[1], r * d[2], 0.0, 0.0, 0.0]
            })
            .collect();
        let speed = (z0[6] * z0[6] + z0[7] * z0[7] + z0[8] * z0[8]).sqrt().max(1e-12);
        candidates.push(vec![-bound * z0[6] / speed, -bound * z0[7] / speed, -bound * z0[8] / speed, 0.0, 0.0, 0.0]);
        let any_safe = candidates.iter().any(|c| own_margin(&s, &z0, c, &obstacles) > 0.0);
        let vs = views(&s, &states, &obstacles);
        let u_nom = random_inputs(&s, &mut rng, true);
        let (u, reports) = f.filter(&vs, &u_nom);
        brakes += usize::from(reports[0].status == FilterStatus::Brake);
        if any_safe {
            exists += 1;
            let margin = own_margin(&s, &z0, &u[..6], &obstacles);
            assert!(
                margin > 0.0,
                "trial {trials}: a safe input exists but the output's margin is {margin}: {:?}",
                reports[0]
            );
        }
    }
    assert!(exists > trials / 2, "only {exists} of {trials} states had a safe sampled input");
    assert!(brakes < trials, "{brakes}");
}

#[test]
fn options_out_of_range_are_config_errors() {
    let s = base(false, 0.0, false);
    let e = CbfFilter::from_json(&s, r#"{"gain": -1}"#).unwrap_err();
    assert_eq!(e.issues()[0].path, "gain");
}

/// A follower 0.3 m behind a leader, both at 2.5 m/s along the line: splitting the gap, the
/// follower may close only half of it per period and is slowed; knowing the leader's input
/// (the sequential flow's predecessor), it keeps its own, and the pair stays apart.
#[test]
fn a_known_leader_input_lets_the_follower_keep_its_speed() {
    let v = json!({"workspace": {"center": [0, 0, 0], "radius": 10.0},
        "agents": [{"name": "follower", "radius": 0.4, "sensing_range": 2.0, "detection_range": 3.0,
            "dynamics": {"model": "unicycle"}, "input_bound": 4.0,
            "initial": [0.0, 0.0, 0.0], "goal": [5.0, 0.0, 0.0]},
            {"name": "leader", "radius": 0.4, "sensing_range": 2.0, "detection_range": 3.0,
            "dynamics": {"model": "unicycle"}, "input_bound": 4.0,
            "initial": [1.1, 0.0, 0.0], "goal": [6.1, 0.0, 0.0]}],
        "timing": {"control_period": 0.1, "substeps": 10}});
    let s = common::scenario(&v);
    let states = States { z: vec![vec![0.0, 0.0, 0.0], vec![1.1, 0.0, 0.0]], rigid: false };
    let vs = views(&s, &states, &Vec::new());
    let f = CbfFilter::new(&s, CbfOptions { soft_barriers: false, ..CbfOptions::default() });
    let u_nom = [2.5, 0.0];
    let (split, r) = f.filter_agent(&vs[0], &u_nom);
    assert_eq!(r.status, FilterStatus::Projected, "{r:?}");
    assert!(split[0] < 1.6 && split[0] > 1.4, "half of the 0.3 m gap per 0.1 s: {split:?}");
    let known = [None, Some([2.5, 0.0])];
    let (u, r) = f.filter_agent_known(&vs[0], &u_nom, &known);
    assert_eq!((r.status, u.as_slice()), (FilterStatus::Nominal, &u_nom[..]), "{r:?}");
    assert!(r.safe);
    let margin = predicted_margin(&s, &states, &[u[0], u[1], 2.5, 0.0], &Vec::new(), false);
    assert!(margin > 0.29, "{margin}");
    // a leader known to stand still leaves the follower the whole gap, not half of it:
    // 3.5 m/s is slowed to the 3 m/s that close 0.3 m in 0.1 s
    let (u, r) = f.filter_agent_known(&vs[0], &[3.5, 0.0], &[None, Some([0.0, 0.0])]);
    assert_eq!(r.status, FilterStatus::Projected);
    assert!((u[0] - 3.0).abs() < 1e-4, "{u:?}");
    let margin = predicted_margin(&s, &states, &[u[0], u[1], 0.0, 0.0], &Vec::new(), false);
    assert!((0.0..1e-3).contains(&margin), "the whole gap used: {margin}");
}

/// Two unicycles without disturbance; agent 0 at (x0, 0) heading +x at an obstacle of
/// radius 1 at the origin, agent 1 1.7 m to the side.
fn facing_an_obstacle(x0: f64, input_bound: f64) -> (Scenario, States, Obstacles) {
    let agent = |name: &str, p: [f64; 2]| {
        json!({"name": name, "radius": 0.4, "sensing_range": 2.0, "detection_range": 3.0,
            "dynamics": {"model": "unicycle"}, "input_bound": input_bound,
            "initial": [p[0], p[1], 0.0], "goal": [p[0] - 3.0, p[1], 0.0]})
    };
    let v = json!({"workspace": {"center": [0, 0, 0], "radius": 10.0},
        "obstacles": [{"center": [0.0, 0.0, 0.0], "radius": 1.0}],
        "agents": [agent("a", [x0, 0.0]), agent("b", [x0, -1.7])],
        "timing": {"control_period": 0.1, "substeps": 10}});
    let states = States { z: vec![vec![x0, 0.0, 0.0], vec![x0, -1.7, 0.0]], rigid: false };
    (common::scenario(&v), states, vec![([0.0, 0.0, 0.0], 1.0)])
}

/// The reserve: 3 cm from the obstacle and heading for it at 0.2 m/s, the agent may keep
/// its input without a reserve (the gap closes by 2 cm); with a 5 cm reserve it backs
/// off until the period ends 5 cm from the obstacle; where no input reaches the reserve
/// (|v| ≤ 0.1 m/s gains at most 1 cm) the filter falls back to the rows without it.
#[test]
fn a_reserve_is_kept_at_the_period_end_where_some_input_reaches_it() {
    let gap = 0.03;
    let u_nom = [0.2, 0.0];
    let plain = CbfOptions { soft_barriers: false, ..CbfOptions::default() };
    let reserved = CbfOptions { reserve: 0.05, ..plain.clone() };
    let (s, states, obstacles) = facing_an_obstacle(-(1.4 + gap), 4.0);
    let vs = views(&s, &states, &obstacles);
    let (u, r) = CbfFilter::new(&s, plain.clone()).filter_agent(&vs[0], &u_nom);
    assert_eq!((r.status, u.as_slice()), (FilterStatus::Nominal, &u_nom[..]), "{r:?}");
    let (u, r) = CbfFilter::new(&s, reserved.clone()).filter_agent(&vs[0], &u_nom);
    assert_eq!(r.status, FilterStatus::Projected, "{r:?}");
    assert!(r.safe && u[1] == 0.0 && (u[0] + 0.2).abs() < 1e-3, "{u:?}");
    // the clearance at the period's end (straight motion at ω = 0)
    let end = -(1.4 + gap) + u[0] * 0.1;
    assert!(-end - 1.4 >= 0.05 - 1e-5, "end clearance {}", -end - 1.4);
    // an input bound that cannot reach the reserve: the rows without it decide
    let (s, states, obstacles) = facing_an_obstacle(-(1.4 + gap), 0.1);
    let vs = views(&s, &states, &obstacles);
    let slow = [0.05, 0.0];
    let (u, r) = CbfFilter::new(&s, reserved).filter_agent(&vs[0], &slow);
    assert_eq!((r.status, u.as_slice()), (FilterStatus::Nominal, &slow[..]), "{r:?}");
    let (u_plain, _) = CbfFilter::new(&s, plain).filter_agent(&vs[0], &slow);
    assert_eq!(u, u_plain);
}
