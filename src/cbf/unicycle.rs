//! The unicycle's filter: a QP in u = [v, ω] with first-order CBF rows on the look-ahead
//! point q = p + ℓ (cos θ, sin θ) (q̇ = v e_θ + ℓ ω e_θ⊥, affine in u; a disc of radius
//! r + ℓ around q contains the agent), then the exact one-step rows at the QP's ω, which
//! are convex in v: v moves from the QP's value towards the feasible interval.

use super::one_step::{unicycle_rows, SpeedRow, UnicycleRows};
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

/// Heading rates tried when no speed is safe at the nominal one: a uniform grid over
/// [−ū, ū] (endpoints included).
const TURN_RATES: usize = 41;
/// Speeds per heading rate of the search with the exact obstacle rows: a uniform grid
/// over [−v_max, v_max].
const EXACT_SPEEDS: usize = 41;

/// The safe speed at heading rate `omega` closest to `v_nom` under the convex rows, None
/// when no |v| ≤ v_max is safe there.
fn safe_speed(
    f: &CbfFilter,
    view: &LocalView,
    omega: f64,
    v_nom: f64,
    bound: f64,
    which: UnicycleRows<'_>,
) -> Option<f64> {
    let rows = unicycle_rows(f, view, omega, f.options.hard_margin, which);
    let v_max = (bound * bound - omega * omega).max(0.0).sqrt();
    let target = v_nom.clamp(-v_max, v_max);
    if worst(&rows, target) <= 0.0 {
        return Some(target);
    }
    let anchor = if worst(&rows, 0.0) <= 0.0 { 0.0 } else { least_violating(&rows, v_max) };
    (worst(&rows, anchor) <= 0.0).then(|| bisect(&rows, anchor, target))
}

/// The rate of grid point k.
fn grid_rate(bound: f64, k: usize) -> f64 {
    bound * (2.0 * k as f64 / (TURN_RATES - 1) as f64 - 1.0)
}

/// The safe (v, ω) closest to `u_nom` with ω on the rate grid: by the convex rows (v from
/// [`safe_speed`]), or with `which.exact_obstacles` by every row on a speed grid too (the
/// exact obstacle limit is not convex in v). None when no grid point is safe.
fn turn(f: &CbfFilter, view: &LocalView, u_nom: &[f64], bound: f64, which: UnicycleRows<'_>) -> Option<Vec<f64>> {
    let mut best: Option<(f64, [f64; 2])> = None;
    let mut consider = |v: f64, omega: f64| {
        let d = (v - u_nom[0]).powi(2) + (omega - u_nom[1]).powi(2);
        if best.is_none_or(|(b, _)| d < b) {
            best = Some((d, [v, omega]));
        }
    };
    for k in 0..TURN_RATES {
        let omega = grid_rate(bound, k);
        if !which.exact_obstacles {
            if let Some(v) = safe_speed(f, view, omega, u_nom[0], bound, which) {
                consider(v, omega);
            }
            continue;
        }
        let rows = unicycle_rows(f, view, omega, f.options.hard_margin, which);
        let v_max = (bound * bound - omega * omega).max(0.0).sqrt();
        for j in 0..EXACT_SPEEDS {
            let v = v_max * (2.0 * j as f64 / (EXACT_SPEEDS - 1) as f64 - 1.0);
            if worst(&rows, v) <= 0.0 {
                consider(v, omega);
            }
        }
    }
    best.map(|(_, u)| u.to_vec())
}

/// No grid point is safe even without the connectivity rows: the input of the rate and
/// speed grids (and the nominal input) whose worst exact collision, obstacle and boundary
/// row is least violated, the nominal input's on ties.
fn least_violating_turn(
    f: &CbfFilter,
    view: &LocalView,
    u_nom: &[f64],
    bound: f64,
    known: &[Option<[f64; 2]>],
) -> Vec<f64> {
    let which = UnicycleRows { connectivity: false, exact_obstacles: true, known, reserve: 0.0 };
    let rows = unicycle_rows(f, view, u_nom[1], f.options.hard_margin, which);
    let mut best = (worst(&rows, u_nom[0]), [u_nom[0], u_nom[1]]);
    for k in 0..TURN_RATES {
        let omega = grid_rate(bound, k);
        let rows = unicycle_rows(f, view, omega, f.options.hard_margin, which);
        let v_max = (bound * bound - omega * omega).max(0.0).sqrt();
        for j in 0..EXACT_SPEEDS {
            let v = v_max * (2.0 * j as f64 / (EXACT_SPEEDS - 1) as f64 - 1.0);
            let w = worst(&rows, v);
            if w < best.0 {
                best = (w, [v, omega]);
            }
        }
    }
    best.1.to_vec()
}

/// No grid point meets every row: of the grid points (and the nominal input) that meet
/// the collision, obstacle and boundary rows (exact obstacle limits), the one violating
/// the connectivity rows least, then the closest to `u_nom`; None when none does.
fn relax(f: &CbfFilter, view: &LocalView, u_nom: &[f64], bound: f64, known: &[Option<[f64; 2]>]) -> Option<Vec<f64>> {
    if f.pairs(view, Kind::Connectivity).is_empty() {
        return None;
    }
    let safety = UnicycleRows { connectivity: false, exact_obstacles: true, known, reserve: 0.0 };
    let every = UnicycleRows { connectivity: true, exact_obstacles: true, known, reserve: 0.0 };
    let mut best: Option<(f64, f64, [f64; 2])> = None;
    let mut consider = |safety_rows: &[SpeedRow], rows: &[SpeedRow], v: f64, omega: f64| {
        if worst(safety_rows, v) > 0.0 {
            return;
        }
        let c = worst(rows, v).max(0.0);
        let d = (v - u_nom[0]).powi(2) + (omega - u_nom[1]).powi(2);
        if best.is_none_or(|(bc, bd, _)| c < bc || (c == bc && d < bd)) {
            best = Some((c, d, [v, omega]));
        }
    };
    let (s0, r0) = (
        unicycle_rows(f, view, u_nom[1], f.options.hard_margin, safety),
        unicycle_rows(f, view, u_nom[1], f.options.hard_margin, every),
    );
    consider(&s0, &r0, u_nom[0], u_nom[1]);
    for k in 0..TURN_RATES {
        let omega = grid_rate(bound, k);
        let sr = unicycle_rows(f, view, omega, f.options.hard_margin, safety);
        let rr = unicycle_rows(f, view, omega, f.options.hard_margin, every);
        let v_max = (bound * bound - omega * omega).max(0.0).sqrt();
        for j in 0..EXACT_SPEEDS {
            let v = v_max * (2.0 * j as f64 / (EXACT_SPEEDS - 1) as f64 - 1.0);
            consider(&sr, &rr, v, omega);
        }
    }
    best.map(|(_, _, u)| u.to_vec())
}

pub(super) fn filter(
    f: &CbfFilter,
    view: &LocalView,
    u_nom: &[f64],
    known: &[Option<[f64; 2]>],
) -> (Vec<f64>, AgentReport) {
    let bound = f.agents[view.agent].input_bound;
    let soft = if f.options.soft_barriers { soft_rows(f, view) } else { Vec::new() };
    let (u, max_slack, qp_status, iterations) =
        if f.options.soft_barriers { solve(f, u_nom, bound, &soft) } else { (None, 0.0, "none", 0) };
    let mut u = u.unwrap_or_else(|| u_nom.to_vec());
    clip_to_ball(&mut u, bound);
    let rows = unicycle_rows(f, view, u[1], f.options.hard_margin, UnicycleRows::convex(known));
    let mut status = if f.options.soft_barriers { FilterStatus::Qp } else { FilterStatus::Nominal };
    // with a reserve, every row with the reserve first, then without it
    let reserve = f.options.reserve;
    let tiers: &[f64] = if reserve > 0.0 { &[reserve, 0.0] } else { &[0.0] };
    let mut resolved = false;
    for &r in tiers {
        let convex = UnicycleRows::convex(known).with_reserve(r);
        let holds = if r > 0.0 {
            worst(&unicycle_rows(f, view, u[1], f.options.hard_margin, convex), u[0]) <= 0.0
        } else {
            worst(&rows, u[0]) <= 0.0
        };
        if holds {
            resolved = true;
            break;
        }
        // every row at the QP's ω, then at other rates, then with the exact obstacle
        // limits on a grid of speeds too
        let exact = UnicycleRows { connectivity: true, exact_obstacles: true, known, reserve: r };
        let found = safe_speed(f, view, u[1], u[0], bound, convex)
            .map(|v| (FilterStatus::Projected, vec![v, u[1]]))
            .or_else(|| turn(f, view, &u, bound, convex).map(|x| (FilterStatus::Turned, x)))
            .or_else(|| turn(f, view, &u, bound, exact).map(|x| (FilterStatus::Turned, x)));
        if let Some((st, x)) = found {
            u = x;
            status = st;
            resolved = true;
            break;
        }
    }
    if !resolved {
        // the connectivity rows (the lowest priority) give way; else the least-violating
        // input
        match relax(f, view, &u, bound, known) {
            Some(x) => {
                u = x;
                status = FilterStatus::Relaxed;
            }
            None => {
                u = least_violating_turn(f, view, &u, bound, known);
                status = FilterStatus::Stop;
            }
        }
    }
    let margin = super::one_step::one_step_margin_known(f, view, &u, known);
    let report = AgentReport {
        status,
        safe: margin >= 0.0,
        one_step_margin: margin,
        qp_status,
        qp_iterations: iterations,
        qp_solves: u32::from(f.options.soft_barriers),
        soft_rows: soft.len(),
        hard_rows: rows.len(),
        max_slack,
        correction: 0.0,
        solve_time_s: 0.0,
    };
    (u, report)
}
