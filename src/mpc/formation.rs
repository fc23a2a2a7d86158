//! Formation reference (`formation` section, `config::Formation`): the start
//! configuration carried along the rigid motion that best maps it onto the goal
//! configuration, and the point of it each agent steers for instead of its own goal
//! (see the section's doc).
//!
//! The motion is fitted once, from the scenario, when the policy is built: the
//! translation of the centroid and the rotation about z (through the centroid) that
//! minimise Σ‖R(φ)(s_i − c_s) + c_g − g_i‖² over the agents' start and goal positions
//! s_i, g_i (the planar Procrustes angle). Agent i's reference at progress σ ∈ [0, 1]
//! is c_s + σ(c_g − c_s) + R(σφ)(s_i − c_s) + σ e_i, where e_i is the part of g_i the
//! motion leaves unexplained, so that σ = 0 is the start and σ = 1 the goal exactly.
//! Progress is shared time: σ(t) = t / T with T the longest reference path divided by
//! `speed`, so every agent computes the same σ without exchanging anything.
//!
//! With `path: map` the centroid's part c_s + σ(c_g − c_s) is replaced by the point at
//! the fraction σ of the shortest path from c_s to c_g around the scenario's obstacles,
//! each grown by the formation's radius ρ = max_i ‖s_i − c_s‖ + r_i plus the clearance
//! (the visibility graph of `mpc::guidance`; an obstacle that already holds c_s or c_g
//! grown is shrunk to pass just inside it, as there).

use super::config::{Formation, FormationPath, Guidance};
use super::goal_frame::GoalFrame;
use super::guidance::{grown_ball, Ball, Guide};
use crate::config::Scenario;
use crate::world::{LocalView, ReconstructedObstacle};

/// Offsets [m] within which the two ends of a deflection count as equally near.
const TIE: f64 = 1e-9;

/// Samples of a reference path when its length is measured.
const LENGTH_SAMPLES: usize = 64;

/// The formation reference of one run.
#[derive(Clone, Debug)]
pub struct FormationReference {
    lead: f64,
    /// `formation.deflect`: the clearance of the reference points from reconstructed
    /// obstacles, `None`: off.
    deflect: Option<f64>,
    frame: GoalFrame,
    c_start: [f64; 3],
    c_goal: [f64; 3],
    angle: f64,
    /// Per agent: start position relative to the start centroid.
    rel: Vec<[f64; 3]>,
    /// Per agent: goal position minus the fitted motion's image of its start.
    residual: Vec<[f64; 3]>,
    /// T: the time the motion takes [s].
    duration: f64,
    /// With `path: map`: the centroid's path (polyline) and its length, where it goes
    /// around obstacles.
    centre_path: Option<(Vec<[f64; 3]>, f64)>,
}

fn rotate_z(p: [f64; 3], angle: f64) -> [f64; 3] {
    let (s, c) = angle.sin_cos();
    [c * p[0] - s * p[1], s * p[0] + c * p[1], p[2]]
}

impl FormationReference {
    /// The reference of `cfg` on `scenario`, `None` when it is off.
    pub fn new(cfg: &Formation, scenario: &Scenario) -> Option<FormationReference> {
        use crate::geometry::{add, norm, scale, sub};
        let Formation::RigidMotion { speed, lead, path, deflect } = *cfg else { return None };
        let frame = GoalFrame::new(scenario);
        let n = scenario.n_agents();
        let starts: Vec<[f64; 3]> = scenario.agents.iter().map(|a| frame.position(&a.initial)).collect();
        let goals: Vec<[f64; 3]> = scenario.agents.iter().map(|a| frame.position(&a.goal)).collect();
        let mean = |ps: &[[f64; 3]]| scale(ps.iter().fold([0.0; 3], |acc, p| add(acc, *p)), 1.0 / n as f64);
        let (c_start, c_goal) = (mean(&starts), mean(&goals));
        let rel: Vec<[f64; 3]> = starts.iter().map(|s| sub(*s, c_start)).collect();
        let (mut cross, mut dot) = (0.0, 0.0);
        for (a, g) in rel.iter().zip(&goals) {
            let b = sub(*g, c_goal);
            cross += a[0] * b[1] - a[1] * b[0];
            dot += a[0] * b[0] + a[1] * b[1];
        }
        let angle = if cross == 0.0 && dot == 0.0 { 0.0 } else { cross.atan2(dot) };
        let residual: Vec<[f64; 3]> =
            rel.iter().zip(&goals).map(|(a, g)| sub(*g, add(c_goal, rotate_z(*a, angle)))).collect();
        let mut out = FormationReference {
            lead,
            deflect,
            frame,
            c_start,
            c_goal,
            angle,
            rel,
            residual,
            duration: 0.0,
            centre_path: None,
        };
        if let FormationPath::Map { clearance } = path {
            out.centre_path = centre_path(scenario, c_start, c_goal, &out.rel, clearance);
        }
        let longest = (0..n)
            .map(|i| {
                (0..LENGTH_SAMPLES)
                    .map(|k| {
                        let (s0, s1) = (k as f64 / LENGTH_SAMPLES as f64, (k + 1) as f64 / LENGTH_SAMPLES as f64);
                        norm(sub(out.point(i, s1), out.point(i, s0)))
                    })
                    .sum::<f64>()
            })
            .fold(0.0, f64::max);
        out.duration = longest / speed;
        Some(out)
    }

    /// The time the motion takes [s] (0 when every agent starts on its goal).
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// The fitted rotation about z [rad], in (−π, π].
    pub fn angle(&self) -> f64 {
        self.angle
    }

    /// Agent i's reference position at progress `sigma` ∈ [0, 1].
    pub fn point(&self, i: usize, sigma: f64) -> [f64; 3] {
        use crate::geometry::{add, scale, sub};
        let moved = match &self.centre_path {
            Some((pts, len)) => along(pts, sigma * len),
            None => add(self.c_start, scale(sub(self.c_goal, self.c_start), sigma)),
        };
        add(add(moved, rotate_z(self.rel[i], sigma * self.angle)), scale(self.residual[i], sigma))
    }

    /// Agent `view.agent`'s view with its goal moved to its reference point `lead`
    /// seconds ahead (heading along the reference path for planar models), or `None`
    /// once the motion is over.
    pub fn view_for(&self, view: &LocalView) -> Option<LocalView> {
        let t = view.time + self.lead;
        let i = view.agent;
        let sigma = (t / self.duration).clamp(0.0, 1.0);
        if !(t < self.duration) {
            return None;
        }
        let mut target = self.point(i, sigma);
        let ahead = self.point(i, (sigma + 1e-3).min(1.0));
        let (dx, dy) = (ahead[0] - target[0], ahead[1] - target[1]);
        if let Some(clearance) = self.deflect {
            let planar = self.frame.heading_index.is_some();
            let dir = crate::geometry::sub(ahead, target);
            target = deflect(target, dir, &view.obstacles, view.radius, clearance, planar);
        }
        let heading =
            if dx == 0.0 && dy == 0.0 { self.frame.heading_index.map_or(0.0, |j| view.goal[j]) } else { dy.atan2(dx) };
        Some(self.frame.with_goal(view, target, heading))
    }
}

/// `q` moved off the obstacles grown by the agent's `radius` plus `clearance`, sideways
/// to the motion `dir`. Planar models ([`deflect_in_plane`]): to the nearest point of the
/// line through `q` perpendicular to `dir` outside every grown obstacle on that side's
/// way; 3D ([`deflect_radially`]): off each obstacle in turn, away from the axis along
/// `dir` through its centre. For one obstacle both put `q` onto its grown surface, on the
/// side of the line through its centre along `dir` that `q` lies on.
fn deflect(
    q: [f64; 3],
    dir: [f64; 3],
    obstacles: &[ReconstructedObstacle],
    radius: f64,
    clearance: f64,
    planar: bool,
) -> [f64; 3] {
    use crate::geometry::{norm, scale};
    let dir = if planar { [dir[0], dir[1], 0.0] } else { dir };
    let len = norm(dir);
    if !(len > 0.0) {
        return q;
    }
    let t = scale(dir, 1.0 / len);
    if planar {
        deflect_in_plane(q, t, obstacles, radius, clearance)
    } else {
        deflect_radially(q, t, obstacles, radius, clearance)
    }
}

/// Along the line q + b·u, u = t turned left by 90° about z: each grown obstacle covers a
/// stretch of it; the stretches that contain `q`, and those that overlap them, merge, and
/// `q` goes to the nearer end of the merged stretch (within [`TIE`] of a tie, the end
/// along +u: the rounding of an obstacle centre that lies on `q`'s line does not pick
/// the side).
fn deflect_in_plane(
    q: [f64; 3],
    t: [f64; 3],
    obstacles: &[ReconstructedObstacle],
    radius: f64,
    clearance: f64,
) -> [f64; 3] {
    use crate::geometry::{dot, sub};
    let qf = [q[0], q[1], 0.0];
    let u = [-t[1], t[0], 0.0];
    // each obstacle's stretch [b_c − h, b_c + h] of the line
    let stretches: Vec<(f64, f64)> = obstacles
        .iter()
        .filter_map(|o| {
            let rel = sub([o.center[0], o.center[1], 0.0], qf);
            let (a, bc) = (dot(rel, t), dot(rel, u));
            let r = o.radius + radius + clearance;
            let h2 = r * r - a * a;
            (h2 > 0.0).then(|| (bc - h2.sqrt(), bc + h2.sqrt()))
        })
        .collect();
    let (mut lo, mut hi) = (0.0f64, 0.0f64);
    let mut grew = true;
    while grew {
        grew = false;
        for &(a, b) in &stretches {
            if a < hi && b > lo && (a < lo || b > hi) {
                (lo, hi) = (lo.min(a), hi.max(b));
                grew = true;
            }
        }
    }
    let b = if hi <= -lo + TIE { hi } else { lo };
    [q[0] + b * u[0], q[1] + b * u[1], q[2]]
}

/// Off each obstacle in turn (in the view's order) onto its grown surface, away from the
/// axis along `t` through its centre, keeping the component along `t`; a point on that
/// axis stays (no side to prefer in 3D).
fn deflect_radially(
    q: [f64; 3],
    t: [f64; 3],
    obstacles: &[ReconstructedObstacle],
    radius: f64,
    clearance: f64,
) -> [f64; 3] {
    use crate::geometry::{add, dot, norm, scale, sub};
    let mut out = q;
    for o in obstacles {
        let c = o.center;
        let big = o.radius + radius + clearance;
        let rel = sub(out, c);
        if norm(rel) >= big {
            continue;
        }
        let a = dot(rel, t);
        let side = sub(rel, scale(t, a));
        let b = norm(side);
        if !(b > 1e-9) {
            continue;
        }
        out = add(add(c, scale(t, a)), scale(scale(side, 1.0 / b), (big * big - a * a).max(0.0).sqrt()));
    }
    out
}

/// The point at arc length `at` along the polyline `pts` (its end beyond it).
fn along(pts: &[[f64; 3]], at: f64) -> [f64; 3] {
    use crate::geometry::{norm, sub};
    let mut left = at;
    for w in pts.windows(2) {
        let ab = sub(w[1], w[0]);
        let len = norm(ab);
        if len >= left && len > 0.0 {
            let f = left / len;
            return [w[0][0] + ab[0] * f, w[0][1] + ab[1] * f, w[0][2] + ab[2] * f];
        }
        left -= len;
    }
    pts[pts.len() - 1]
}

/// The shortest path of the centroid from `c_start` to `c_goal` around the scenario's
/// obstacles grown by the formation's radius plus `clearance` (planar models: their
/// cross-sections in the plane of the start centroid), and its length; `None` when the
/// straight line is clear or no path exists.
fn centre_path(
    scenario: &Scenario,
    c_start: [f64; 3],
    c_goal: [f64; 3],
    rel: &[[f64; 3]],
    clearance: f64,
) -> Option<(Vec<[f64; 3]>, f64)> {
    use crate::geometry::{norm, sub};
    let rho = rel.iter().zip(&scenario.agents).map(|(r, a)| norm(*r) + a.radius).fold(0.0, f64::max);
    let planar = scenario.agents[0].dynamics.as_dyn().planar();
    let balls: Vec<Ball> = scenario
        .obstacles
        .iter()
        .filter_map(|o| grown_ball(o.center, o.radius, [rho, clearance], planar, c_start, c_goal))
        .collect();
    if balls.is_empty() || super::guidance::clear(c_start, c_goal, &balls) {
        return None;
    }
    // the graph's vertices and the clockwise bias are the guidance's (its look-ahead is
    // not used here)
    let guide = Guide::new(&Guidance::Visibility { clearance, lookahead: 1.0 }, scenario)?;
    let ws = &scenario.workspace;
    let (nodes, path, _) = guide.shortest_path(c_start, c_goal, &balls, ws.center, ws.radius - rho)?;
    let pts: Vec<[f64; 3]> = path.iter().map(|&k| nodes[k]).collect();
    let len = pts.windows(2).map(|w| norm(sub(w[1], w[0]))).sum();
    Some((pts, len))
}
