//! The exact one-step rows: agent i's share of the hard limits of Problem 1 at every
//! physics substep t_k = k h / S of the coming control period, for its input held over
//! the period. A row's *violation* is ≤ 0 when it holds.
//!
//! Positions predicted by the plant's own integration:
//! - rigid body: p(t) = p + v t + c(t) (f/m + g) with c(t) ∈ [½t², ½t² + ½ (h/S) t]
//!   (the exact ZOH solution and Rapier's symplectic Euler, one solver substep or more);
//!   every row is imposed at both ends of the interval, and holds in between (a row is
//!   convex in c);
//! - unicycle: p(t_k) = p + v G_k(ω), G_k = Σ_{m<k} (h/S) (cos, sin)(θ + ω (m + ½) h/S),
//!   the world's midpoint-heading update; for a fixed ω every row is convex in v.
//!
//! Outside-a-ball limits use the tangent half-space n·(p(t) − c) ≥ R at the current
//! direction n (implies ‖p(t) − c‖ ≥ R). Pairs split the budget (see [`super::Pair`]):
//! with both agents holding their rows, the pair's limit holds for the pair. With
//! `robust_disturbance` each agent's rows are tightened by its own disturbance reach
//! (w̄ c(t) for the rigid body; w̄ t + |v| w̄ t²/2 for the unicycle, whose heading drifts
//! too; plus κ ū/m c(t) for a rigid body's mass uncertainty κ), and a non-mutual partner's
//! reach covers its worst input and disturbance.

use super::{CbfFilter, Pair};
use crate::geometry::{add, dot, norm, scale, sub};
use crate::safety::Kind;
use crate::world::LocalView;

/// One rigid-body row in the force f: `Half`: a·f ≤ b; `Ball`: ‖w + c f‖ ≤ r.
#[derive(Clone, Debug)]
pub enum RigidRow {
    Half { kind: Kind, a: [f64; 3], b: f64 },
    Ball { kind: Kind, w: [f64; 3], c: f64, r: f64 },
}

impl RigidRow {
    pub fn kind(&self) -> Kind {
        match self {
            RigidRow::Half { kind, .. } | RigidRow::Ball { kind, .. } => *kind,
        }
    }
    pub fn violation(&self, f: &[f64]) -> f64 {
        let f = [f[0], f[1], f[2]];
        match self {
            RigidRow::Half { a, b, .. } => dot(*a, f) - b,
            RigidRow::Ball { w, c, r, .. } => norm(add(*w, scale(f, *c))) - r,
        }
    }
    /// The row holds for every ‖f‖ ≤ `bound` (it can never be active).
    pub fn slack_for_all(&self, bound: f64) -> bool {
        match self {
            RigidRow::Half { a, b, .. } => norm(*a) * bound <= *b,
            RigidRow::Ball { w, c, r, .. } => norm(*w) + c.abs() * bound <= *r,
        }
    }
}

/// One unicycle row in v at a fixed ω: `Half`: g v − e |v| + s ≥ 0; `Ball`:
/// ‖w + v G‖ + e |v| ≤ r; `Outside`: ‖w + v G‖ − e |v| ≥ r (planar vectors). `Outside`,
/// the exact obstacle limit, is not convex in v; the others are.
#[derive(Clone, Debug)]
pub enum SpeedRow {
    Half { kind: Kind, g: f64, e: f64, s: f64 },
    Ball { kind: Kind, w: [f64; 2], gk: [f64; 2], e: f64, r: f64 },
    Outside { kind: Kind, w: [f64; 2], gk: [f64; 2], e: f64, r: f64 },
}

impl SpeedRow {
    pub fn kind(&self) -> Kind {
        match self {
            SpeedRow::Half { kind, .. } | SpeedRow::Ball { kind, .. } | SpeedRow::Outside { kind, .. } => *kind,
        }
    }
    pub fn violation(&self, v: f64) -> f64 {
        match self {
            SpeedRow::Half { g, e, s, .. } => e * v.abs() - g * v - s,
            SpeedRow::Ball { w, gk, e, r, .. } => {
                let x = [w[0] + v * gk[0], w[1] + v * gk[1]];
                (x[0] * x[0] + x[1] * x[1]).sqrt() + e * v.abs() - r
            }
            SpeedRow::Outside { w, gk, e, r, .. } => {
                let x = [w[0] + v * gk[0], w[1] + v * gk[1]];
                r + e * v.abs() - (x[0] * x[0] + x[1] * x[1]).sqrt()
            }
        }
    }
}

/// Unit vector and length of `x` (an arbitrary unit vector for x = 0).
fn direction(x: [f64; 3]) -> ([f64; 3], f64) {
    let d = norm(x);
    if d > 0.0 {
        (scale(x, 1.0 / d), d)
    } else {
        ([1.0, 0.0, 0.0], 0.0)
    }
}

/// The connectivity limit of a pair: min(d_i, d_j), so that both agents' specs hold.
fn pair_range(f: &CbfFilter, i: usize, j: usize) -> f64 {
    f.agents[i].sensing_range.min(f.agents[j].sensing_range)
}

/// The rigid body's rows at `margin` beyond the hard limits; `connectivity` false leaves
/// the connectivity rows out (the relaxation).
pub fn rigid_rows(f: &CbfFilter, view: &LocalView, margin: f64, connectivity: bool) -> Vec<RigidRow> {
    let i = view.agent;
    let me = &f.agents[i];
    let z = &view.state;
    let p = [z[0], z[1], z[2]];
    let v = [z[6], z[7], z[8]];
    let g = me.gravity;
    let dt = f.period / f.substeps as f64;
    let mut rows = Vec::new();
    let collisions = f.pairs(view, Kind::Collision);
    let links = if connectivity { f.pairs(view, Kind::Connectivity) } else { Vec::new() };
    for t in f.substep_times() {
        let c_hi = 0.5 * t * t + 0.5 * dt * t;
        let kappa = f.options.mass_uncertainty;
        let wr = (me.w_bar + kappa * me.input_bound / me.mass) * c_hi;
        for c in [0.5 * t * t, c_hi] {
            let cm = c / me.mass;
            for o in &view.obstacles {
                let (n, d) = direction(sub(p, o.center));
                let b = d - (me.radius + o.radius) + t * dot(n, v) + c * dot(n, g) - margin - wr;
                rows.push(RigidRow::Half { kind: Kind::Obstacle, a: scale(n, -cm), b });
            }
            for pair in &collisions {
                let s = &view.sensed[pair.sensed];
                let vj = [s.state[6], s.state[7], s.state[8]];
                let (n, d) = direction(sub(p, s.position));
                let gap = d - (me.radius + s.radius) + t * dot(n, sub(v, vj));
                let b = if pair.mutual {
                    0.5 * (gap - margin) - wr
                } else {
                    let other = &f.agents[s.index];
                    gap - c * other.input_bound / other.mass
                        - (other.w_bar + kappa * other.input_bound / other.mass) * c_hi
                        - margin
                        - wr
                };
                rows.push(RigidRow::Half { kind: Kind::Collision, a: scale(n, -cm), b });
            }
            let rel = sub(p, view.workspace.center);
            let w = add(add(rel, scale(v, t)), scale(g, c));
            let r = view.workspace.radius - me.radius - margin - wr;
            rows.push(RigidRow::Ball { kind: Kind::Boundary, w, c: cm, r });
            for pair in &links {
                let s = &view.sensed[pair.sensed];
                let vj = [s.state[6], s.state[7], s.state[8]];
                let big_d = pair_range(f, i, s.index);
                let x = add(sub(p, s.position), scale(sub(v, vj), t));
                let (w, r) = if pair.mutual {
                    (scale(x, 0.5), 0.5 * (big_d - margin) - wr)
                } else {
                    let other = &f.agents[s.index];
                    (
                        x,
                        big_d
                            - margin
                            - c * other.input_bound / other.mass
                            - (other.w_bar + kappa * other.input_bound / other.mass) * c_hi
                            - wr,
                    )
                };
                rows.push(RigidRow::Ball { kind: Kind::Connectivity, w, c: cm, r });
            }
        }
    }
    rows
}

/// G_k(ω) of the unicycle's midpoint-heading update, k = 1..=S.
pub fn unicycle_displacements(f: &CbfFilter, theta: f64, omega: f64) -> Vec<[f64; 2]> {
    let dt = f.period / f.substeps as f64;
    let mut acc = [0.0; 2];
    (0..f.substeps)
        .map(|m| {
            let (s, c) = (theta + omega * (m as f64 + 0.5) * dt).sin_cos();
            acc = [acc[0] + dt * c, acc[1] + dt * s];
            acc
        })
        .collect()
}

/// Which rows [`unicycle_rows`] writes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UnicycleRows<'a> {
    /// The connectivity rows (false: the relaxation leaves them out).
    pub connectivity: bool,
    /// Obstacles as the exact limit `Outside` (not convex in v) instead of the tangent
    /// half-space at the current direction (convex, an inner approximation).
    pub exact_obstacles: bool,
    /// `known[j]`: the input agent j applies over this period, when agent i has it (empty:
    /// none known). A pair with a known partner is held against the partner's predicted
    /// positions, its worst disturbance included, with the whole budget instead of half.
    pub known: &'a [Option<[f64; 2]>],
    /// Extra clearance [m] on the obstacle and boundary rows at the period's last
    /// substep: the filter's reserve tier (`CbfOptions::reserve`).
    pub reserve: f64,
}

impl UnicycleRows<'_> {
    /// Every row, obstacles by their tangent half-spaces: the convex rows.
    pub fn convex(known: &[Option<[f64; 2]>]) -> UnicycleRows<'_> {
        UnicycleRows { connectivity: true, exact_obstacles: false, known, reserve: 0.0 }
    }

    /// The same rows with `reserve` more clearance on the obstacle and boundary rows at
    /// the period's end.
    pub fn with_reserve(self, reserve: f64) -> Self {
        UnicycleRows { reserve, ..self }
    }
}

/// A sensed unicycle's planar positions at the substeps of the coming period under its
/// known input `u` (the world's midpoint-heading update).
fn predicted_partner(f: &CbfFilter, state: &[f64], u: [f64; 2]) -> Vec<[f64; 3]> {
    unicycle_displacements(f, state[2], u[1])
        .iter()
        .map(|g| [state[0] + u[0] * g[0], state[1] + u[0] * g[1], 0.0])
        .collect()
}

/// The unicycle's rows in v at the heading rate `omega`, at `margin` beyond the limits.
pub fn unicycle_rows(
    f: &CbfFilter,
    view: &LocalView,
    omega: f64,
    margin: f64,
    which: UnicycleRows<'_>,
) -> Vec<SpeedRow> {
    let i = view.agent;
    let me = &f.agents[i];
    let z = &view.state;
    let p = [z[0], z[1], 0.0];
    let gks = unicycle_displacements(f, z[2], omega);
    let collisions: Vec<Pair> = f.pairs(view, Kind::Collision);
    let links: Vec<Pair> = if which.connectivity { f.pairs(view, Kind::Connectivity) } else { Vec::new() };
    // the predicted positions of the sensed agents whose input is known
    let ahead: Vec<Option<Vec<[f64; 3]>>> = view
        .sensed
        .iter()
        .map(|sa| which.known.get(sa.index).copied().flatten().map(|u| predicted_partner(f, &sa.state, u)))
        .collect();
    let mut rows = Vec::new();
    for (k, gk) in gks.iter().enumerate() {
        let t = (k + 1) as f64 * f.period / f.substeps as f64;
        let wr = me.w_bar * t;
        // the static limits' margin: the reserve holds at the period's end, where the
        // next period starts
        let fixed = margin + if k + 1 == gks.len() { which.reserve } else { 0.0 };
        let e = me.w_bar * 0.5 * t * t;
        let g3 = [gk[0], gk[1], 0.0];
        for o in &view.obstacles {
            let rel = sub(p, [o.center[0], o.center[1], 0.0]);
            if which.exact_obstacles {
                let r = me.radius + o.radius + fixed + wr;
                rows.push(SpeedRow::Outside { kind: Kind::Obstacle, w: [rel[0], rel[1]], gk: *gk, e, r });
            } else {
                let (n, d) = direction(rel);
                let s = d - (me.radius + o.radius) - fixed - wr;
                rows.push(SpeedRow::Half { kind: Kind::Obstacle, g: dot(n, g3), e, s });
            }
        }
        for pair in &collisions {
            let sa = &view.sensed[pair.sensed];
            if let Some(pj) = &ahead[pair.sensed] {
                // the partner's own reach: its disturbance and its heading's drift
                let other = &f.agents[sa.index];
                let vj = which.known[sa.index].map_or(0.0, |u| u[0].abs());
                let reach_j = other.w_bar * t + other.w_bar * 0.5 * t * t * vj;
                let (n, d) = direction(sub(p, pj[k]));
                let s = d - (me.radius + sa.radius) - margin - wr - reach_j;
                rows.push(SpeedRow::Half { kind: Kind::Collision, g: dot(n, g3), e, s });
                continue;
            }
            let (n, d) = direction(sub(p, sa.position));
            let gap = d - (me.radius + sa.radius);
            let s = if pair.mutual {
                0.5 * (gap - margin) - wr
            } else {
                let other = &f.agents[sa.index];
                gap - margin - (other.input_bound + other.w_bar) * t - wr
            };
            rows.push(SpeedRow::Half { kind: Kind::Collision, g: dot(n, g3), e, s });
        }
        let rel = sub(p, view.workspace.center);
        let r = view.workspace.radius - me.radius - fixed - wr;
        rows.push(SpeedRow::Ball { kind: Kind::Boundary, w: [rel[0], rel[1]], gk: *gk, e, r });
        for pair in &links {
            let sa = &view.sensed[pair.sensed];
            let big_d = pair_range(f, i, sa.index);
            if let Some(pj) = &ahead[pair.sensed] {
                let other = &f.agents[sa.index];
                let vj = which.known[sa.index].map_or(0.0, |u| u[0].abs());
                let reach_j = other.w_bar * t + other.w_bar * 0.5 * t * t * vj;
                let x = sub(p, pj[k]);
                let r = big_d - margin - wr - reach_j;
                rows.push(SpeedRow::Ball { kind: Kind::Connectivity, w: [x[0], x[1]], gk: *gk, e, r });
                continue;
            }
            let x = sub(p, sa.position);
            let (w, r) = if pair.mutual {
                ([0.5 * x[0], 0.5 * x[1]], 0.5 * (big_d - margin) - wr)
            } else {
                let other = &f.agents[sa.index];
                ([x[0], x[1]], big_d - margin - (other.input_bound + other.w_bar) * t - wr)
            };
            rows.push(SpeedRow::Ball { kind: Kind::Connectivity, w, gk: *gk, e, r });
        }
    }
    rows
}

/// The smallest slack of agent i's one-step rows (no margin) at input `u`: ≥ 0 when
/// every row holds (+∞ without rows). Obstacles count by their exact limit.
pub fn one_step_margin(f: &CbfFilter, view: &LocalView, u: &[f64]) -> f64 {
    one_step_margin_known(f, view, u, &[])
}

/// [`one_step_margin`] with the inputs `known` of other agents (unicycles; see
/// [`UnicycleRows::known`]).
pub fn one_step_margin_known(f: &CbfFilter, view: &LocalView, u: &[f64], known: &[Option<[f64; 2]>]) -> f64 {
    if f.rigid {
        rigid_rows(f, view, 0.0, true).iter().map(|r| -r.violation(u)).fold(f64::INFINITY, f64::min)
    } else {
        let which = UnicycleRows { connectivity: true, exact_obstacles: true, known, reserve: 0.0 };
        unicycle_rows(f, view, u[1], 0.0, which).iter().map(|r| -r.violation(u[0])).fold(f64::INFINITY, f64::min)
    }
}
