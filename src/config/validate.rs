//! Semantic checks: the paper's Definition 1 at t = 0, Definition 2 for the goals,
//! Assumptions 2 and 3, and ranges. Every violation is reported with its path.

use std::f64::consts::FRAC_PI_2;

use super::limits::{self, Limit};
use super::reader::{index, join, Reader};
use super::scenario::{Disturbance, Scenario};
use crate::geometry::dist;

fn check(r: &mut Reader, path: impl Into<String>, x: f64, limit: &Limit) {
    if let Some(message) = limit.violation(x) {
        r.err(path, message);
    }
}

fn check_each(r: &mut Reader, path: &str, xs: &[f64], limit: &Limit) {
    for (k, x) in xs.iter().enumerate() {
        check(r, index(path, k), *x, limit);
    }
}

fn check_disturbance(r: &mut Reader, path: &str, d: &Disturbance, dim: usize, model: &str) {
    match d {
        Disturbance::None => {}
        Disturbance::Sinusoidal { amplitude, frequency, phase, direction } => {
            check(r, join(path, "amplitude"), *amplitude, &limits::DISTURBANCE);
            check(r, join(path, "frequency"), *frequency, &limits::FREQUENCY);
            check(r, join(path, "phase"), *phase, &limits::ANGLE);
            check_each(r, &join(path, "direction"), direction, &limits::DISTURBANCE_COMPONENT);
            if direction.len() != dim {
                r.err(
                    join(path, "direction"),
                    format!("must have {dim} elements for the `{model}` model, got {}", direction.len()),
                );
            }
        }
        Disturbance::Uniform { bound } => check(r, join(path, "bound"), *bound, &limits::DISTURBANCE),
        Disturbance::Constant { value } => {
            check_each(r, &join(path, "value"), value, &limits::DISTURBANCE_COMPONENT);
            if value.len() != dim {
                r.err(
                    join(path, "value"),
                    format!("must have {dim} elements for the `{model}` model, got {}", value.len()),
                );
            }
        }
    }
    // sup_t ‖w(t)‖ itself (amplitude · ‖direction‖ may exceed the limit of either factor)
    let bound = d.bound();
    if !matches!(d, Disturbance::Uniform { .. }) && !limits::DISTURBANCE.contains(bound) {
        r.err(path, format!("sup_t ‖w(t)‖ = {bound} must be <= {}", limits::DISTURBANCE.hi));
    }
}

/// The memory a world of this scenario would hold, refused above the limit.
fn check_memory(r: &mut Reader, s: &Scenario) {
    let (bytes, field) = s.memory_estimate();
    if bytes > limits::MEMORY_LIMIT_BYTES as f64 {
        r.err(
            field,
            format!(
                "the world would hold about {} ({} agents, {} obstacles, {} rays, {} kept points), above the limit of {} \
                 (config::limits::MEMORY_LIMIT_BYTES)",
                limits::gib(bytes),
                s.n_agents(),
                s.obstacles.len(),
                s.sensing.rays,
                s.sensing.max_points,
                limits::gib(limits::MEMORY_LIMIT_BYTES as f64)
            ),
        );
    }
}

pub(super) fn validate(r: &mut Reader, s: &Scenario) {
    let eps = s.epsilon;
    check(r, "epsilon", eps, &limits::EPSILON);
    check(r, "workspace.radius", s.workspace.radius, &limits::RADIUS);
    check_each(r, "workspace.center", &s.workspace.center, &limits::COORDINATE);
    check(r, "timing.control_period", s.timing.control_period, &limits::CONTROL_PERIOD);
    if !(s.episode.duration > 0.0) {
        r.err("episode.duration", format!("must be > 0, got {}", s.episode.duration));
    }
    let (duration, h) = (s.episode.duration, s.timing.control_period);
    if limits::CONTROL_PERIOD.contains(h) && duration / h > limits::MAX_EPISODE_STEPS {
        r.err(
            "episode.duration",
            format!(
                "must be at most {} control steps of timing.control_period = {h} s ({} s), got {duration}",
                limits::MAX_EPISODE_STEPS,
                limits::MAX_EPISODE_STEPS * h
            ),
        );
    }
    if duration > 0.0 && h > 0.0 && (duration / h).round() < 1.0 {
        r.err(
            "episode.duration",
            format!(
                "must be >= h/2 = {} s (one control step of timing.control_period = {h} s), got {duration}",
                h / 2.0
            ),
        );
    }
    check(r, "episode.goal_position_tolerance", s.episode.goal_position_tolerance, &limits::POSITION_TOLERANCE);
    check(r, "episode.goal_angle_tolerance", s.episode.goal_angle_tolerance, &limits::ANGLE_TOLERANCE);
    check(r, "episode.goal_speed_tolerance", s.episode.goal_speed_tolerance, &limits::SPEED_TOLERANCE);
    check(r, "sensing.noise_std", s.sensing.noise_std, &limits::NOISE);
    for (l, o) in s.obstacles.iter().enumerate() {
        check(r, join(&index("obstacles", l), "radius"), o.radius, &limits::RADIUS);
        check_each(r, &join(&index("obstacles", l), "center"), &o.center, &limits::COORDINATE);
    }
    if s.agents.len() > limits::MAX_AGENTS {
        // before the estimates and the pairwise checks, which grow with N·L and N²
        r.err("agents", format!("must contain at most {} agents, got {}", limits::MAX_AGENTS, s.agents.len()));
        return;
    }
    check_memory(r, s);
    if s.agents.is_empty() {
        r.err("agents", "must contain at least 2 agents (the paper's N >= 2), got 0");
        return;
    }
    if s.agents.len() < 2 {
        r.err("agents", format!("must contain at least 2 agents (the paper's N >= 2), got {}", s.agents.len()));
    }
    let model0 = s.agents[0].dynamics.as_dyn().name();
    check_disturbance(r, "disturbance", &s.disturbance, s.agents[0].dynamics.as_dyn().disturbance_dim(), model0);

    // Names unique (a set: N can be 10⁴).
    let mut seen = std::collections::BTreeSet::new();
    for (i, a) in s.agents.iter().enumerate() {
        if !seen.insert(a.name.as_str()) {
            r.err(join(&index("agents", i), "name"), format!("`{}` is used by another agent", a.name));
        }
    }

    let max_pair_radius = {
        let mut radii: Vec<f64> = s.agents.iter().map(|a| a.radius).collect();
        radii.sort_by(|a, b| b.partial_cmp(a).unwrap_or(std::cmp::Ordering::Equal));
        if radii.len() >= 2 {
            radii[0] + radii[1]
        } else {
            0.0
        }
    };

    for (i, a) in s.agents.iter().enumerate() {
        let p = index("agents", i);
        let m = a.dynamics.as_dyn();
        if m.name() != model0 {
            r.err(
                join(&join(&p, "dynamics"), "model"),
                format!(
                    "all agents of a world must share one dynamics model; agents[0] is `{model0}`, this is `{}`",
                    m.name()
                ),
            );
        }
        check(r, join(&p, "radius"), a.radius, &limits::RADIUS);
        check(r, join(&p, "input_bound"), a.input_bound, &limits::INPUT_BOUND);
        check(r, join(&p, "sensing_range"), a.sensing_range, &limits::RANGE);
        check(r, join(&p, "detection_range"), a.detection_range, &limits::RANGE);
        for key in ["initial", "goal"] {
            let z = if key == "initial" { &a.initial } else { &a.goal };
            for &k in m.wrapped_angle_indices() {
                check(r, index(&join(&p, key), k), z[k], &limits::ANGLE);
            }
        }
        if a.radius >= s.workspace.radius {
            r.err(join(&p, "radius"), format!("r_i = {} must be < r_W = {}", a.radius, s.workspace.radius));
        }
        if !(a.sensing_range > max_pair_radius) {
            r.err(
                join(&p, "sensing_range"),
                format!("d_i = {} must be > max_ij (r_i + r_j) = {} (Assumption 2)", a.sensing_range, max_pair_radius),
            );
        }
        if !(a.detection_range > a.radius) {
            r.err(join(&p, "detection_range"), format!("b_i = {} must be > r_i = {}", a.detection_range, a.radius));
        }
        if let crate::dynamics::DynamicsModel::RigidBody(rb) = &a.dynamics {
            let dp = join(&p, "dynamics");
            check(r, join(&dp, "mass"), rb.mass, &limits::MASS);
            check_each(r, &join(&dp, "inertia"), &rb.inertia, &limits::INERTIA);
            check_each(r, &join(&dp, "gravity"), &rb.gravity, &limits::GRAVITY);
            let mp = join(&p, "mismatch");
            check(r, join(&mp, "mass_scale"), a.mismatch.mass_scale, &limits::MISMATCH_SCALE);
            check(r, join(&mp, "inertia_scale"), a.mismatch.inertia_scale, &limits::MISMATCH_SCALE);
            check(r, join(&mp, "linear_damping"), a.mismatch.linear_damping, &limits::DAMPING);
            check(r, join(&mp, "angular_damping"), a.mismatch.angular_damping, &limits::DAMPING);
            // Assumption 3: v(0) = 0; desired velocities are zero by the paper's choice.
            if a.initial[6..].iter().any(|&v| v != 0.0) {
                r.err(join(&p, "initial"), "initial velocities must be 0 (Assumption 3: v_i(0) = 0)");
            }
            if a.goal[6..].iter().any(|&v| v != 0.0) {
                r.err(join(&p, "goal"), "desired velocities must be 0 (the paper's v_des = 0)");
            }
            for (key, z) in [("initial", &a.initial), ("goal", &a.goal)] {
                let theta = z[4];
                if !(theta.abs() < FRAC_PI_2 - eps) {
                    let which = if key == "initial" { "Definition 1" } else { "Definition 2" };
                    r.err(
                        index(&join(&p, key), 4),
                        format!(
                            "pitch |θ| = {:.6} must be < π/2 − ε = {:.6} ({which}, singularity-free)",
                            theta.abs(),
                            FRAC_PI_2 - eps
                        ),
                    );
                }
            }
        } else if a.mismatch != crate::config::Mismatch::default() {
            r.err(join(&p, "mismatch"), format!("model mismatch applies to rigid bodies only, not to `{}`", m.name()));
        }
        if let Some(d) = &a.disturbance {
            check_disturbance(r, &join(&p, "disturbance"), d, m.disturbance_dim(), m.name());
        }
    }

    // Definition 1 (t = 0) and Definition 2 (goals), with the margin ε of Z_i.
    for (key, which) in [("initial", "Definition 1 at t = 0"), ("goal", "Definition 2 (desired configuration)")] {
        let pos: Vec<[f64; 3]> = s
            .agents
            .iter()
            .map(|a| a.dynamics.as_dyn().position(if key == "initial" { &a.initial } else { &a.goal }))
            .collect();
        for i in 0..s.agents.len() {
            let p = join(&index("agents", i), key);
            let ri = s.agents[i].radius;
            for j in (i + 1)..s.agents.len() {
                let d = dist(pos[i], pos[j]);
                let need = ri + s.agents[j].radius + eps;
                if d < need {
                    r.err(
                        &p,
                        format!("agents {i} and {j} are {d:.6} apart, need >= r_i + r_j + ε = {need:.6} ({which})"),
                    );
                }
            }
            for (l, o) in s.obstacles.iter().enumerate() {
                let d = dist(pos[i], o.center);
                let need = ri + o.radius + eps;
                if d < need {
                    r.err(&p, format!("{d:.6} from obstacles[{l}], need >= r_i + r_O + ε = {need:.6} ({which})"));
                }
            }
            let dw = dist(pos[i], s.workspace.center);
            let lim = s.workspace.radius - ri - eps;
            if dw > lim {
                r.err(&p, format!("{dw:.6} from the workspace centre, need <= r_W − r_i − ε = {lim:.6} ({which})"));
            }
        }
        // Connectivity of N_i: at t = 0 N_i ⊆ R_i(0) (within d_i − ε); goals within d_i.
        for (i, set) in s.neighbours.iter().enumerate() {
            for &j in set {
                let d = dist(pos[i], pos[j]);
                let di = s.agents[i].sensing_range;
                let lim = if key == "initial" { di - eps } else { di };
                let ok = if key == "initial" { d <= lim } else { d < lim };
                if !ok {
                    let path = if s.neighbours_explicit { index("neighbours", i) } else { p_of(i, key) };
                    r.err(
                        path,
                        format!(
                            "neighbour {j} is {d:.6} from agent {i} at the {}, need {} d_i{} = {lim:.6} ({which})",
                            if key == "initial" { "start" } else { "goal" },
                            if key == "initial" { "<=" } else { "<" },
                            if key == "initial" { " − ε" } else { "" }
                        ),
                    );
                }
            }
        }
    }
    // Assumption 3: N_i non-empty.
    for (i, set) in s.neighbours.iter().enumerate() {
        if set.is_empty() {
            let path = if s.neighbours_explicit { index("neighbours", i) } else { p_of(i, "initial") };
            r.err(path, format!("agent {i} has no neighbours (Assumption 3 requires N_i non-empty; by default N_i = agents within d_i at t = 0)"));
        }
    }
}

fn p_of(i: usize, key: &str) -> String {
    join(&index("agents", i), key)
}
