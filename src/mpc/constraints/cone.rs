//! Distance bounds from above, which stay second-order cones: the part of
//! ē(s) ∈ E_{i,s−t_k} (eq. mpc_constrained_set, tightened by ρ_s as in eq.
//! b_restricted_constraint_set) that keeps the agent near a point.
//!
//! - Connectivity ‖p − p_j(s)‖ ≤ d_i − ε − ρ to every neighbour (Problem 1 item 3);
//! - workspace containment ‖p − p_W‖ ≤ r_W − r_i − ε − ρ (Problem 1 item 5);
//! - plan consistency ‖p − p̄_prev(s)‖ ≤ δ (`flow.consistency_bound`, untightened rows
//!   only: a bound between two nominal plans, not on the disturbed state);
//! - the speed limit ‖ṗ‖ ≤ v̄ of models whose velocity is a state (`speed_limit`,
//!   untightened rows only: a design bound of the plan).
//!
//! Both are convex in p, so the QP keeps them as cones in the linearised position:
//! ‖p̄ + ∂p(x − x̄) − c‖ ≤ bound − ρ_s + t + w (tightened) and ≤ bound + w (untightened).

use clarabel::solver::SupportedConeT;

use super::{Instance, Kind, Linearisation, RowSink, StateRows, ROW_NOMINAL, ROW_TIGHT, ROW_TUBE_SLACK};

/// Signed margin of the distance bound at position p from the centre c, tightened by
/// `rho`.
pub(crate) fn distance_margin(ins: &Instance, p: [f64; 3], c: [f64; 3], rho: f64) -> f64 {
    ins.bound - rho - crate::geometry::dist(p, c)
}

/// Violation of the distance bound by the linearised position `pl`, less `slack`.
pub(crate) fn distance_violation(ins: &Instance, pl: [f64; 3], c: [f64; 3], rho: f64, slack: f64) -> f64 {
    crate::geometry::dist(pl, c) - (ins.bound - rho) - slack
}

/// Write the connectivity and workspace cones of every instance and point, in instance
/// order, one cone per row group.
pub(crate) fn write_rows(sink: &mut RowSink, lin: &Linearisation, rows: &StateRows) {
    let (n, m, sub, nu) = (lin.n, lin.m, lin.sub, lin.nu());
    let lifted = lin.lifted;
    let pts = rows.points;
    let dynm = rows.model;
    let pidx = dynm.position_indices();
    let mut unit = [0.0; crate::dynamics::MAX_STATE];
    for inst in 0..rows.instances.len() {
        let kind = rows.instances[inst].kind;
        if !matches!(kind, Kind::Connectivity | Kind::Workspace | Kind::Consistency | Kind::Speed) {
            continue;
        }
        // the components the cone bounds: ṗ for the speed limit, p otherwise
        let comps = if kind == Kind::Speed { dynm.velocity_indices().unwrap_or(pidx) } else { pidx };
        let active = rows.instances[inst].active_points;
        for s in 1..=active.min(pts - 1) {
            let mask = rows.mask[inst * pts + s];
            if mask == 0 {
                continue;
            }
            let k = (s - 1) / sub;
            let ncols = (k + 1) * m;
            let sens = lin.sens_at(s);
            let z = lin.z(s);
            let c = rows.centers[inst * pts + s];
            let p = rows.instances[inst].point(dynm, z);
            let rho = rows.rho[s];
            // ‖p − c‖ ≤ bound − ρ_s + t + w, and ‖p − c‖ ≤ bound + w.
            for tube in [true, false] {
                if mask & (if tube { ROW_TIGHT } else { ROW_NOMINAL }) == 0 {
                    continue;
                }
                if tube && mask & ROW_TUBE_SLACK != 0 {
                    sink.entry(rows.tube_col(inst, k), -1.0);
                }
                sink.entry(rows.nominal_col(inst, k), -1.0);
                sink.end_row(rows.instances[inst].bound - if tube { rho } else { 0.0 });
                for (d, &pi) in comps.iter().enumerate() {
                    let mut su = 0.0;
                    if lifted {
                        unit[..n].iter_mut().for_each(|x| *x = 0.0);
                        unit[pi] = 1.0;
                        su = lin.lifted_row(sink, &unit[..n], s, -1.0);
                    } else {
                        for j in 0..ncols {
                            su += sens[pi * nu + j] * lin.ubar[j];
                            sink.entry(j, -sens[pi * nu + j]);
                        }
                    }
                    sink.end_row(p[d] - su - c[d]);
                }
                sink.cone(SupportedConeT::SecondOrderConeT(comps.len() + 1), comps.len() + 1);
            }
        }
    }
}
