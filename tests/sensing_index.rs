//! Obstacle sensing of worlds with many obstacles (the obstacle grid and the inlined
//! ray–ball arithmetic) against a plain reference: every agent casts every ray with
//! parry's `Ball::cast_ray` on every obstacle, keeping the nearest hit strictly inside
//! b_i (lower index on ties). The sensed points must be the same bits at every step, and
//! the local views' reconstructions the fits of those points.

use rapier3d_f64::parry::query::{Ray, RayCast};
use rapier3d_f64::parry::shape::Ball;
use rapier3d_f64::prelude::{Pose, Rotation, Vector};
use swarmpc::geometry::{fibonacci_directions, ring_directions};
use swarmpc::rng::Rng;
use swarmpc::world::sensing::SphereFit;
use swarmpc::world::World;
use swarmpc::Scenario;

fn scenario(model: &str, seed: u64) -> Scenario {
    let mut rng = Rng::new(seed);
    let planar = model == "unicycle";
    let agents: Vec<_> = (0..10)
        .map(|k| {
            let (x, y) = ((k % 5) as f64 * 3.0 - 6.0, (k / 5) as f64 * 3.0 - 1.5);
            let dynamics = if planar {
                serde_json::json!({"model": "unicycle"})
            } else {
                serde_json::json!({"model": "rigid_body", "mass": 1.0, "inertia": [0.1, 0.1, 0.1], "gravity": [0.0, 0.0, 0.0]})
            };
            let (z0, zg) = if planar {
                (serde_json::json!([x, y, 0.3 * k as f64]), serde_json::json!([x + 1.0, y, 0.0]))
            } else {
                (serde_json::json!([x, y, 0.0, 0.0, 0.0, 0.0]), serde_json::json!([x + 1.0, y, 0.0, 0.0, 0.0, 0.0]))
            };
            serde_json::json!({"name": format!("a{k}"), "radius": 0.3, "sensing_range": 3.5,
                "detection_range": 2.0 + 0.2 * (k % 4) as f64, "dynamics": dynamics, "input_bound": 3.0,
                "initial": z0, "goal": zg})
        })
        .collect();
    // obstacles between the agents' rows and around them, several of them within reach
    let mut obstacles = Vec::new();
    while obstacles.len() < 48 {
        let c = [rng.range(-9.0, 9.0), rng.range(-6.0, 6.0), if planar { 0.0 } else { rng.range(-1.0, 1.0) }];
        let r = if obstacles.len() % 11 == 0 { 3.1 } else { rng.range(0.1, 0.6) };
        let clear = (0..10).all(|k| {
            let (x, y) = ((k % 5) as f64 * 3.0 - 6.0, (k / 5) as f64 * 3.0 - 1.5);
            [x, x + 1.0]
                .iter()
                .all(|&x| ((c[0] - x).powi(2) + (c[1] - y).powi(2) + c[2] * c[2]).sqrt() > r + 0.3 + 0.05)
        });
        if clear {
            obstacles.push(serde_json::json!({"center": c, "radius": r}));
        }
    }
    let v = serde_json::json!({"workspace": {"center": [0, 0, 0], "radius": 30.0}, "obstacles": obstacles,
        "agents": agents, "epsilon": 0.01, "timing": {"control_period": 0.1, "substeps": 2},
        "sensing": {"rays": 48, "noise_std": 0.0, "max_points": 64}});
    Scenario::from_value(&v).unwrap()
}

/// The reference scan of agent i at p.
fn reference_scan(s: &Scenario, directions: &[[f64; 3]], i: usize, p: [f64; 3]) -> Vec<(usize, [f64; 3])> {
    let b = s.agents[i].detection_range;
    let mut out = Vec::new();
    for d in directions {
        let ray = Ray::new(Vector::new(p[0], p[1], p[2]), Vector::new(d[0], d[1], d[2]));
        let mut best: Option<(usize, f64)> = None;
        for (l, o) in s.obstacles.iter().enumerate() {
            let pose = Pose::from_parts(Vector::new(o.center[0], o.center[1], o.center[2]), Rotation::IDENTITY);
            let max = best.map_or(b, |x| x.1);
            if let Some(toi) = Ball::new(o.radius).cast_ray(&pose, &ray, max, false) {
                if best.is_none_or(|x| toi < x.1) {
                    best = Some((l, toi));
                }
            }
        }
        if let Some((l, toi)) = best.filter(|x| x.1 < b) {
            out.push((l, [p[0] + d[0] * toi, p[1] + d[1] * toi, p[2] + d[2] * toi]));
        }
    }
    out
}

#[test]
fn sensed_points_equal_the_all_obstacles_parry_scan() {
    for (model, seed) in [("unicycle", 1), ("rigid_body", 2)] {
        let s = scenario(model, seed);
        let planar = model == "unicycle";
        let rays = s.sensing.rays as usize;
        let directions = if planar { ring_directions(rays) } else { fibonacci_directions(rays) };
        let mut world = World::new(s.clone());
        let (n, l, m) = (world.n_agents(), s.obstacles.len(), world.n_input());
        let mut fits: Vec<Vec<SphereFit>> =
            (0..n).map(|_| (0..l).map(|_| SphereFit::new(planar, 64)).collect()).collect();
        let mut rng = Rng::new(seed + 10);
        let mut hits = 0;
        for step in 0..40 {
            if step > 0 {
                let u: Vec<f64> = (0..n * m).map(|_| rng.range(-3.0, 3.0) / (m as f64).sqrt()).collect();
                world.step(&u).unwrap();
            }
            for i in 0..n {
                let want = reference_scan(&s, &directions, i, world.positions()[i]);
                let got = world.sensed_points(i);
                let bits = |q: &[f64; 3]| q.map(f64::to_bits);
                assert_eq!(
                    got.iter().map(bits).collect::<Vec<_>>(),
                    want.iter().map(|x| bits(&x.1)).collect::<Vec<_>>(),
                    "{model}: agent {i} at step {step}"
                );
                hits += want.len();
                for (o, q) in &want {
                    fits[i][*o].add(*q);
                }
                let reconstructed: Vec<_> = (0..l).filter_map(|o| fits[i][o].reconstruct(o)).collect();
                assert_eq!(world.local_view(i).obstacles, reconstructed, "{model}: agent {i} at step {step}");
            }
        }
        assert!(hits > 500, "{model}: the rays hit obstacles ({hits})");
    }
}
