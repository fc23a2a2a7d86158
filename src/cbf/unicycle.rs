//! The unicycle's filter: a QP in u = [v, ω] with first-order CBF rows on the look-ahead
//! point q = p + ℓ (cos θ, sin θ) (q̇ = v e_θ + ℓ ω e_θ⊥, affine in u; a disc of radius
//! r + ℓ around q contains the agent), then the exact one-step rows at the QP's ω, which
//! are convex in v: v moves from the QP's value towards the feasible interval.

use super::one_step::{unicycle_rows, SpeedRow};
use super::qp::SmallQp;
use super::{clip_to_ball, AgentReport, CbfFilter, FilterStatus};
use crate::geometry::{dot, norm, scale, sub};
use crate::safety::Kind;
use crate::world::LocalView;

const M: usize = 2;
/// Bisection steps on v: 2⁻⁶⁰ of the interval, below f64 resolution.
const BISECTIONS: usize = 60;

/// The look-ahead point of a planar state [x, y, θ].
fn lookahead(z: &[f64], l: f64) -> [f64; 3] {
    [z[0] + l * z[2].cos(), z[1] + l * z[2].sin(), 0.0]
}

/// Soft rows (a over [v, ω], b, kind): −n·q̇ − δ ≤ gain · h.
fn soft_rows(f: &CbfFilter, view: &LocalView) -> Vec<(Kind, [f64; 2], f64)> {
    let i = view.agent;
    let me = &f.agents[i];
    let o = &f.options;
    let l = o.lookahead;
    let z = &view.state;
    let q = lookahead(z, l);
    let e = [z[2].cos(), z[2].sin(), 0.0];
    let e_perp = [-z[2].sin(), z[2].cos(), 0.0];
    let unit = |x: [f64; 3]| {
        let d = norm(x);
        if d > 0.0 {
            (scale(x, 1.0 / d), d)
        } else {
            ([1.0, 0.0, 0.0], 0.0)
        }
    };
    // n·q̇ ≥ −gain h  ⇔  −(n·e) v − ℓ (n·e⊥) ω ≤ gain h
    let row = |kind: Kind, n: [f64; 3], h: f64| (kind, [-dot(n, e), -l * dot(n, e_perp)], o.gain * h);
    let mut rows = Vec::new();
    for ob in &view.obstacles {
        let (n, d) = unit(sub(q, [ob.center[0], ob.center[1], 0.0]));
        rows.push(row(Kind::Obstacle, n, d - me.radius - ob.radius - l - o.margin));
    }
    for pair in f.pairs(view, Kind::Collision) {
        let s = &view.sensed[pair.sensed];
        let (n, d) = unit(sub(q, lookahead(&s.state, l)));
        rows.push(row(Kind::Collision, n, pair.share * (d - me.radius - s.radius - 2.0 * l - o.margin)));
    }
    {
        let (n, d) = unit(sub(q, view.workspace.center));
        rows.push(row(Kind::Boundary, scale(n, -1.0), view.workspace.radius - me.radius - l - o.margin - d));
    }
    for pair in f.pairs(view, Kind::Connectivity) {
        let s = &view.sensed[pair.sensed];
        let (n, d) = unit(sub(q, lookahead(&s.state, l)));
        let big_d = me.sensing_range.min(f.agents[s.index].sensing_range);
        rows.push(row(Kind::Connectivity, scale(n, -1.0), pair.share * (big_d - 2.0 * l - o.margin - d)));
    }
    rows
}

fn solve(
    f: &CbfFilter,
    u_nom: &[f64],
    bound: f64,
    soft: &[(Kind, [f64; 2], f64)],
) -> (Option<Vec<f64>>, f64, &'static str, u32) {
    let mut qp = SmallQp::new(M);
    qp.p_diag = vec![1.0; M];
    qp.q = u_nom.iter().map(|x| -x).collect();
    for (kind, a, b) in soft {
        let w = f.options.slack_weights.of(*kind);
        let slack = qp.add_variable(w, w);
        let mut row = vec![0.0; slack + 1];
        row[0] = a[0];
        row[1] = a[1];
        row[slack] = -1.0;
        qp.linear.push((row, *b));
        let mut nonneg = vec![0.0; slack + 1];
        nonneg[slack] = -1.0;
        qp.linear.push((nonneg, 0.0));
    }
    qp.cones.push(vec![(vec![0.0; M], bound), (vec![-1.0, 0.0], 0.0), (vec![0.0, -1.0], 0.0)]);
    let out = qp.solve(f.options.qp_tolerance, f.options.qp_max_iterations);
    let max_slack = out.x.as_ref().map_or(0.0, |x| x[M..].iter().fold(0.0, |a: f64, &s| a.max(s)));
    (out.x.map(|x| x[..M].to_vec()), max_slack, out.status, out.iterations)
}

/// max over rows of the violation at speed v (≤ 0: every row holds).
fn worst(rows: &[SpeedRow], v: f64) -> f64 {
    rows.iter().map(|r| r.violation(v)).fold(f64::NEG_INFINITY, f64::max)
}

/// The feasible point between `ok` (worst ≤ 0) and `target` closest to `target`.
fn bisect(rows: &[SpeedRow], mut ok: f64, mut bad: f64) -> f64 {
    for _ in 0..BISECTIONS {
        let mid = 0.5 * (ok + bad);
        if worst(rows, mid) <= 0.0 {
            ok = mid;
        } else {
            bad = mid;
        }
    }
    ok
}

/// argmin over |v| ≤ v_max of the convex `worst` (golden-section search).
fn least_violating(rows: &[SpeedRow], v_max: f64) -> f64 {
    let r = 0.5 * (5f64.sqrt() - 1.0);
    let (mut a, mut b) = (-v_max, v_max);
    for _ in 0..BISECTIONS {
        let c = b - r * (b - a);
        let d = a + r * (b - a);
        if worst(rows, c) <= worst(rows, d) {
            b = d;
        } else {
            a = c;
        }
    }
    let v = 0.5 * (a + b);
    if worst(rows, 0.0) <= worst(rows, v) {
        0.0
    } else {
        v
    }
}

pub(super) fn filter(f: &CbfFilter, view: &LocalView, u_nom: &[f64]) -> (Vec<f64>, AgentReport) {
    let bound = f.agents[view.agent].input_bound;
    let soft = soft_rows(f, view);
    let (u, max_slack, qp_status, iterations) = solve(f, u_nom, bound, &soft);
    let mut u = u.unwrap_or_else(|| u_nom.to_vec());
    clip_to_ball(&mut u, bound);
    let rows = unicycle_rows(f, view, u[1], f.options.hard_margin);
    let mut status = FilterStatus::Qp;
    if worst(&rows, u[0]) > 0.0 {
        let v_max = (bound * bound - u[1] * u[1]).max(0.0).sqrt();
        let anchor = if worst(&rows, 0.0) <= 0.0 { 0.0 } else { least_violating(&rows, v_max) };
        if worst(&rows, anchor) <= 0.0 {
            u[0] = bisect(&rows, anchor, u[0]);
            status = FilterStatus::Projected;
        } else {
            u[0] = anchor;
            status = FilterStatus::Stop;
        }
    }
    let margin = super::one_step::one_step_margin(f, view, &u);
    let report = AgentReport {
        status,
        safe: margin >= 0.0,
        one_step_margin: margin,
        qp_status,
        qp_iterations: iterations,
        qp_solves: 1,
        soft_rows: soft.len(),
        hard_rows: rows.len(),
        max_slack,
        correction: 0.0,
        solve_time_s: 0.0,
    };
    (u, report)
}
