//! Semantic checks: the paper's Definition 1 at t = 0, Definition 2 for the goals,
//! Assumptions 2 and 3, and ranges. Every violation is reported with its path.

use std::f64::consts::FRAC_PI_2;

use super::reader::{index, join, Reader};
use super::scenario::{Disturbance, Scenario};
use crate::geometry::dist;

fn positive(r: &mut Reader, path: String, x: f64) {
    if !(x > 0.0) {
        r.err(path, format!("must be > 0, got {x}"));
    }
}

fn non_negative(r: &mut Reader, path: String, x: f64) {
    if !(x >= 0.0) {
        r.err(path, format!("must be >= 0, got {x}"));
    }
}

fn check_disturbance(r: &mut Reader, path: &str, d: &Disturbance, dim: usize, model: &str) {
    match d {
        Disturbance::None => {}
        Disturbance::Sinusoidal { amplitude, frequency, direction, .. } => {
            non_negative(r, join(path, "amplitude"), *amplitude);
            non_negative(r, join(path, "frequency"), *frequency);
            if direction.len() != dim {
                r.err(
                    join(path, "direction"),
                    format!("must have {dim} elements for the `{model}` model, got {}", direction.len()),
                );
            }
        }
        Disturbance::Uniform { bound } => non_negative(r, join(path, "bound"), *bound),
        Disturbance::Constant { value } => {
            if value.len() != dim {
                r.err(
                    join(path, "value"),
                    format!("must have {dim} elements for the `{model}` model, got {}", value.len()),
                );
            }
        }
    }
}

pub(super) fn validate(r: &mut Reader, s: &Scenario) {
    let eps = s.epsilon;
    positive(r, "epsilon".into(), eps);
    positive(r, "workspace.radius".into(), s.workspace.radius);
    positive(r, "timing.control_period".into(), s.timing.control_period);
    positive(r, "episode.duration".into(), s.episode.duration);
    let (duration, h) = (s.episode.duration, s.timing.control_period);
    if duration > 0.0 && h > 0.0 && (duration / h).round() < 1.0 {
        r.err(
            "episode.duration",
            format!(
                "must be >= h/2 = {} s (one control step of timing.control_period = {h} s), got {duration}",
                h / 2.0
            ),
        );
    }
    positive(r, "episode.goal_position_tolerance".into(), s.episode.goal_position_tolerance);
    positive(r, "episode.goal_angle_tolerance".into(), s.episode.goal_angle_tolerance);
    positive(r, "episode.goal_speed_tolerance".into(), s.episode.goal_speed_tolerance);
    non_negative(r, "sensing.noise_std".into(), s.sensing.noise_std);
    for (l, o) in s.obstacles.iter().enumerate() {
        positive(r, join(&index("obstacles", l), "radius"), o.radius);
    }
    if s.agents.is_empty() {
        r.err("agents", "must contain at least 2 agents (the paper's N >= 2), got 0");
        return;
    }
    if s.agents.len() < 2 {
        r.err("agents", format!("must contain at least 2 agents (the paper's N >= 2), got {}", s.agents.len()));
    }
    let model0 = s.agents[0].dynamics.as_dyn().name();
    check_disturbance(r, "disturbance", &s.disturbance, s.agents[0].dynamics.as_dyn().disturbance_dim(), model0);

    // Names unique.
    for (i, a) in s.agents.iter().enumerate() {
        if s.agents[..i].iter().any(|b| b.name == a.name) {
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
        positive(r, join(&p, "radius"), a.radius);
        positive(r, join(&p, "input_bound"), a.input_bound);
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
            positive(r, join(&dp, "mass"), rb.mass);
            for k in 0..3 {
                positive(r, index(&join(&dp, "inertia"), k), rb.inertia[k]);
            }
            positive(r, join(&join(&p, "mismatch"), "mass_scale"), a.mismatch.mass_scale);
            positive(r, join(&join(&p, "mismatch"), "inertia_scale"), a.mismatch.inertia_scale);
            non_negative(r, join(&join(&p, "mismatch"), "linear_damping"), a.mismatch.linear_damping);
            non_negative(r, join(&join(&p, "mismatch"), "angular_damping"), a.mismatch.angular_damping);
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
