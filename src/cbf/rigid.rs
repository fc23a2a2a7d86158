//! The rigid body's filter: one QP in u = [f; τ] with the exponential-CBF rows (soft,
//! one slack each), the exact one-step rows in f (hard) and ‖u‖ ≤ ū; then the
//! relaxation without the hard connectivity rows, then the braking law.

use super::one_step::{rigid_rows, RigidRow};
use super::qp::{Row, SmallQp};
use super::{clip_to_ball, AgentReport, CbfFilter, FilterStatus};
use crate::geometry::{dot, norm, scale, sub};
use crate::safety::Kind;
use crate::world::LocalView;

const M: usize = 6;

/// A linear row on the force (first three inputs).
fn force_row(a: [f64; 3]) -> Vec<f64> {
    vec![a[0], a[1], a[2], 0.0, 0.0, 0.0]
}

/// Soft rows a·f − δ ≤ b of the exponential CBF, ḧ + (k1 + k2) ḣ + k1 k2 h ≥ 0 per
/// barrier, with the kind (for its slack weight).
fn soft_rows(f: &CbfFilter, view: &LocalView) -> Vec<(Kind, [f64; 3], f64)> {
    let i = view.agent;
    let me = &f.agents[i];
    let o = &f.options;
    let (k1, k2) = (o.rigid_gains[0], o.rigid_gains[1]);
    let (ksum, kprod) = (k1 + k2, k1 * k2);
    let z = &view.state;
    let p = [z[0], z[1], z[2]];
    let v = [z[6], z[7], z[8]];
    let g = me.gravity;
    let inv_m = 1.0 / me.mass;
    let unit = |x: [f64; 3]| {
        let d = norm(x);
        if d > 0.0 {
            (scale(x, 1.0 / d), d)
        } else {
            ([1.0, 0.0, 0.0], 0.0)
        }
    };
    let mut rows = Vec::new();
    for ob in &view.obstacles {
        let (n, d) = unit(sub(p, ob.center));
        let h = d - me.radius - ob.radius - o.margin;
        let hd = dot(n, v);
        rows.push((Kind::Obstacle, scale(n, -inv_m), ksum * hd + kprod * h + dot(n, g)));
    }
    for pair in f.pairs(view, Kind::Collision) {
        let s = &view.sensed[pair.sensed];
        let vr = sub(v, [s.state[6], s.state[7], s.state[8]]);
        let (n, d) = unit(sub(p, s.position));
        let h = pair.share * (d - me.radius - s.radius - o.margin);
        let hd = pair.share * dot(n, vr);
        rows.push((Kind::Collision, scale(n, -inv_m), ksum * hd + kprod * h));
    }
    {
        let (n, d) = unit(sub(p, view.workspace.center));
        let h = view.workspace.radius - me.radius - o.margin - d;
        let hd = -dot(n, v);
        let tangential = (dot(v, v) - hd * hd).max(0.0) / d.max(1e-9);
        rows.push((Kind::Boundary, scale(n, inv_m), -dot(n, g) - tangential + ksum * hd + kprod * h));
    }
    for pair in f.pairs(view, Kind::Connectivity) {
        let s = &view.sensed[pair.sensed];
        let vr = sub(v, [s.state[6], s.state[7], s.state[8]]);
        let (n, d) = unit(sub(p, s.position));
        let big_d = f.agents[i].sensing_range.min(f.agents[s.index].sensing_range);
        let h = pair.share * (big_d - o.margin - d);
        let hd = -pair.share * dot(n, vr);
        let tangential = pair.share * (dot(vr, vr) - dot(n, vr).powi(2)).max(0.0) / d.max(1e-9);
        rows.push((Kind::Connectivity, scale(n, inv_m), -tangential + ksum * hd + kprod * h));
    }
    rows
}

/// The cone ‖w + c f‖ ≤ r − head·x of a `Ball` row (`head`: the slack's coefficient, or
/// none).
fn ball_cone(head: Vec<f64>, r: f64, w: &[f64; 3], c: f64) -> Vec<Row> {
    let n = head.len();
    let mut cone = vec![(head, r)];
    for k in 0..3 {
        let mut a = vec![0.0; n];
        a[k] = -c;
        cone.push((a, w[k]));
    }
    cone
}

/// The input bound ‖u‖ ≤ ū as a cone over the first M of `n` variables.
fn input_ball(n: usize, bound: f64) -> Vec<Row> {
    let mut ball = vec![(vec![0.0; n], bound)];
    for k in 0..M {
        let mut a = vec![0.0; n];
        a[k] = -1.0;
        ball.push((a, 0.0));
    }
    ball
}

/// Assemble and solve the QP with the given hard rows; returns (u, max slack, report fields).
fn solve(
    f: &CbfFilter,
    u_nom: &[f64],
    bound: f64,
    soft: &[(Kind, [f64; 3], f64)],
    hard: &[&RigidRow],
) -> (Option<Vec<f64>>, f64, &'static str, u32) {
    let mut qp = SmallQp::new(M);
    qp.p_diag = vec![1.0; M];
    qp.q = u_nom.iter().map(|x| -x).collect();
    for (kind, a, b) in soft {
        let w = f.options.slack_weights.of(*kind);
        let slack = qp.add_variable(w, w);
        let mut row = force_row(*a);
        row.resize(slack + 1, 0.0);
        row[slack] = -1.0;
        qp.linear.push((row, *b));
        let mut nonneg = vec![0.0; slack + 1];
        nonneg[slack] = -1.0;
        qp.linear.push((nonneg, 0.0));
    }
    for row in hard {
        match row {
            RigidRow::Half { a, b, .. } => qp.linear.push((force_row(*a), *b)),
            RigidRow::Ball { w, c, r, .. } => qp.cones.push(ball_cone(vec![0.0; M], *r, w, *c)),
        }
    }
    qp.cones.push(input_ball(M, bound));
    let out = qp.solve(f.options.qp_tolerance, f.options.qp_max_iterations);
    let max_slack = out.x.as_ref().map_or(0.0, |x| x[M..].iter().fold(0.0, |a: f64, &s| a.max(s)));
    (out.x.map(|x| x[..M].to_vec()), max_slack, out.status, out.iterations)
}

fn norm_of(u: &[f64]) -> f64 {
    u.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// min ½‖u − u_nom‖² + Σ_kind w_kind t_kind over u and one slack t_kind ≥ 0 per kind, every
/// row relaxed by its kind's slack (weights: `slack_weights`, so connectivity gives way
/// first): the input that violates the one-step rows least. None if the solver fails.
fn least_violating(
    f: &CbfFilter,
    u_nom: &[f64],
    bound: f64,
    rows: &[&RigidRow],
) -> Option<(Vec<f64>, &'static str, u32)> {
    let mut qp = SmallQp::new(M);
    qp.p_diag = vec![1.0; M];
    qp.q = u_nom.iter().map(|x| -x).collect();
    let kinds = [Kind::Collision, Kind::Obstacle, Kind::Boundary, Kind::Connectivity];
    let slack: Vec<usize> = kinds
        .iter()
        .map(|&k| {
            let w = f.options.slack_weights.of(k);
            qp.add_variable(0.0, w)
        })
        .collect();
    let n = qp.nv;
    for &t in &slack {
        let mut nonneg = vec![0.0; n];
        nonneg[t] = -1.0;
        qp.linear.push((nonneg, 0.0));
    }
    for row in rows {
        let t = slack[kinds.iter().position(|&k| k == row.kind()).unwrap_or(3)];
        match row {
            RigidRow::Half { a, b, .. } => {
                let mut r = force_row(*a);
                r.resize(n, 0.0);
                r[t] = -1.0;
                qp.linear.push((r, *b));
            }
            RigidRow::Ball { w, c, r, .. } => {
                let mut head = vec![0.0; n];
                head[t] = -1.0;
                qp.cones.push(ball_cone(head, *r, w, *c));
            }
        }
    }
    qp.cones.push(input_ball(n, bound));
    let out = qp.solve(f.options.qp_tolerance, f.options.qp_max_iterations);
    out.x.map(|x| {
        let mut u = x[..M].to_vec();
        clip_to_ball(&mut u, bound);
        (u, out.status, out.iterations)
    })
}

/// Stop within one period where the input bound allows: f = m (−v / h − g), τ = 0.
fn brake(f: &CbfFilter, view: &LocalView) -> Vec<f64> {
    let me = &f.agents[view.agent];
    let z = &view.state;
    let mut u = vec![0.0; M];
    for k in 0..3 {
        u[k] = me.mass * (-z[6 + k] / f.period - me.gravity[k]);
    }
    clip_to_ball(&mut u, me.input_bound);
    u
}

pub(super) fn filter(f: &CbfFilter, view: &LocalView, u_nom: &[f64]) -> (Vec<f64>, AgentReport) {
    let bound = f.agents[view.agent].input_bound;
    let soft = if f.options.soft_barriers { soft_rows(f, view) } else { Vec::new() };
    let rows = rigid_rows(f, view, f.options.hard_margin, true);
    let active: Vec<&RigidRow> = rows.iter().filter(|r| !r.slack_for_all(bound)).collect();
    let check = |u: &[f64]| super::one_step::one_step_margin(f, view, u);
    let mut report = AgentReport {
        status: FilterStatus::Qp,
        safe: false,
        one_step_margin: f64::INFINITY,
        qp_status: "none",
        qp_iterations: 0,
        qp_solves: 0,
        soft_rows: soft.len(),
        hard_rows: active.len(),
        max_slack: 0.0,
        correction: 0.0,
        solve_time_s: 0.0,
    };
    if !f.options.soft_barriers && norm_of(u_nom) <= bound && active.iter().all(|r| r.violation(u_nom) <= 0.0) {
        // a nominal input that keeps every one-step row is kept as it is
        report.status = FilterStatus::Nominal;
        report.one_step_margin = check(u_nom);
        report.safe = report.one_step_margin >= 0.0;
        return (u_nom.to_vec(), report);
    }
    let stages: [(FilterStatus, bool); 2] = [(FilterStatus::Qp, true), (FilterStatus::Relaxed, false)];
    for (status, connectivity) in stages {
        if !connectivity && !active.iter().any(|r| r.kind() == Kind::Connectivity) {
            break;
        }
        if !connectivity && !f.options.soft_barriers {
            // a shield gives way by the least it can: every row stays, violated at least
            // cost (connectivity first, by the slack weights)
            if let Some((u, qp_status, iters)) = least_violating(f, u_nom, bound, &active) {
                report.qp_status = qp_status;
                report.qp_iterations = iters;
                report.qp_solves += 1;
                let others_ok = rigid_rows(f, view, 0.0, false).iter().all(|r| r.violation(&u) <= 0.0);
                report.status = if others_ok { FilterStatus::Relaxed } else { FilterStatus::Stop };
                report.one_step_margin = check(&u);
                report.safe = report.one_step_margin >= 0.0;
                return (u, report);
            }
            break;
        }
        let hard: Vec<&RigidRow> =
            active.iter().copied().filter(|r| connectivity || r.kind() != Kind::Connectivity).collect();
        let (u, slack, qp_status, iters) = solve(f, u_nom, bound, &soft, &hard);
        report.qp_status = qp_status;
        report.qp_iterations = iters;
        report.qp_solves += 1;
        if let Some(mut u) = u {
            clip_to_ball(&mut u, bound);
            // the rows this stage kept must hold exactly (no margin) at the clipped input
            let kept_ok = rigid_rows(f, view, 0.0, connectivity).iter().all(|r| r.violation(&u) <= 0.0);
            if kept_ok {
                report.status = status;
                report.max_slack = slack;
                report.one_step_margin = check(&u);
                report.safe = report.one_step_margin >= 0.0;
                return (u, report);
            }
        }
    }
    let u = brake(f, view);
    report.status = FilterStatus::Brake;
    report.one_step_margin = check(&u);
    report.safe = report.one_step_margin >= 0.0;
    (u, report)
}
