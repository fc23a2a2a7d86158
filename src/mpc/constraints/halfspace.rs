//! Rows that are linear after linearisation, in the QP's nonnegative cone: the part of
//! ē(s) ∈ E_{i,s−t_k} (eq. mpc_constrained_set, tightened by ρ_s as in eq.
//! b_restricted_constraint_set) that bounds a distance from below or an angle.
//!
//! - Inter-agent ‖p − p_j(s)‖ ≥ r_i + r_j + ε + ρ and obstacle ‖p − p_O‖ ≥ r_i + r_O +
//!   ε + ρ (Z_i's collision bounds, Problem 1 items 2 and 4) as half-spaces tangent at
//!   the iterate: nᵀ(p − c) ≥ bound + ρ_s + δ with n the unit normal from c to p̄. An
//!   inner approximation: a point meeting the half-space meets the distance bound;
//!   δ = [`intersample_margin`] keeps the chord to the next point outside too.
//! - The pitch bound |θ| ≤ π/2 − ε − ρ of rigid bodies (Problem 1 item 6: J(q) stays
//!   defined) as the two rows ±θ ≤ bound.
//!
//! Every row carries the nominal slack w of its (constraint, interval), the tightened
//! one also the tube slack t where the mask says so.

use super::{Instance, Kind, Linearisation, RowSink, StateRows, ROW_NOMINAL, ROW_TIGHT, ROW_TUBE_SLACK};

/// Extra clearance so that the straight chord between two consecutive points, each
/// at distance ≥ R + δ from a centre and at most L apart, stays at distance ≥ R:
/// (R + δ)² − (L/2)² ≥ R².
pub fn intersample_margin(required: f64, chord: f64) -> f64 {
    let r = required.max(0.0);
    (r * r + 0.25 * chord * chord).sqrt() - r
}

/// Signed separation margin at position p from the centre c, tightened by `rho`.
pub(crate) fn separation_margin(ins: &Instance, p: [f64; 3], c: [f64; 3], own_step: f64, rho: f64) -> f64 {
    let d = crate::geometry::dist(p, c);
    let req = ins.bound + rho;
    d - req - intersample_margin(req, own_step + ins.other_step)
}

/// Signed pitch margin of the pitch angle θ, tightened by `rho`.
pub(crate) fn pitch_margin(ins: &Instance, theta: f64, rho: f64) -> f64 {
    ins.bound - rho - theta.abs()
}

/// Violation of the separation half-space at the linearisation point's normal by the
/// linearised position `pl`, less `slack`.
#[allow(clippy::too_many_arguments, reason = "the row's linearisation data, read in the screening loop")]
pub(crate) fn separation_violation(
    ins: &Instance,
    dim: usize,
    pl: [f64; 3],
    pbar: [f64; 3],
    c: [f64; 3],
    own_step: f64,
    rho: f64,
    slack: f64,
) -> f64 {
    // the half-space at the linearisation point's normal
    let len = crate::geometry::dist(pbar, c);
    let mut lin = 0.0;
    for d in 0..dim {
        let nd = if len < 1e-9 { (d == 0) as u8 as f64 } else { (pbar[d] - c[d]) / len };
        lin += nd * (pl[d] - c[d]);
    }
    let r0 = ins.bound + rho;
    r0 + intersample_margin(r0, own_step + ins.other_step) - lin - slack
}

/// Violation of the pitch bound by the linearised pitch θ, less `slack`.
pub(crate) fn pitch_violation(ins: &Instance, theta: f64, rho: f64, slack: f64) -> f64 {
    theta.abs() - (ins.bound - rho) - slack
}

/// Write the inter-agent, obstacle and pitch rows of every instance and point, in
/// instance order (they belong to the nonnegative cone the caller closes).
pub(crate) fn write_rows(sink: &mut RowSink, lin: &Linearisation, rows: &StateRows) {
    let (n, m, sub, nu) = (lin.n, lin.m, lin.sub, lin.nu());
    let lifted = lin.lifted;
    let pts = rows.points;
    let dynm = rows.model;
    let pidx = dynm.position_indices();
    let dim = pidx.len();
    let mut unit = [0.0; crate::dynamics::MAX_STATE];
    for inst in 0..rows.instances.len() {
        let kind = rows.instances[inst].kind;
        let active = rows.instances[inst].active_points;
        if !matches!(kind, Kind::InterAgent | Kind::Obstacle | Kind::Pitch) {
            continue;
        }
        for s in 1..=active.min(pts - 1) {
            let mask = rows.mask[inst * pts + s];
            if mask == 0 {
                continue;
            }
            let k = (s - 1) / sub;
            let ncols = (k + 1) * m;
            let sens = lin.sens_at(s);
            let z = lin.z(s);
            let rho = rows.rho[s];
            let bound = rows.instances[inst].bound;
            if kind == Kind::Pitch {
                let ip = dynm.pitch_index().unwrap_or(0);
                let su: f64 = if lifted { 0.0 } else { (0..ncols).map(|j| sens[ip * nu + j] * lin.ubar[j]).sum() };
                for tube in [true, false] {
                    if mask & (if tube { ROW_TIGHT } else { ROW_NOMINAL }) == 0 {
                        continue;
                    }
                    let lim = if tube { bound - rho } else { bound };
                    for sign in [1.0, -1.0] {
                        let su = if lifted {
                            unit[..n].iter_mut().for_each(|x| *x = 0.0);
                            unit[ip] = 1.0;
                            lin.lifted_row(sink, &unit[..n], s, sign)
                        } else {
                            for j in 0..ncols {
                                sink.entry(j, sign * sens[ip * nu + j]);
                            }
                            su
                        };
                        if tube && mask & ROW_TUBE_SLACK != 0 {
                            sink.entry(rows.tube_col(inst, k), -1.0);
                        }
                        sink.entry(rows.nominal_col(inst, k), -1.0);
                        sink.end_row(lim - sign * z[ip] + sign * su);
                    }
                }
                continue;
            }
            let c = rows.centers[inst * pts + s];
            let p = dynm.position(z);
            let mut nrm = [p[0] - c[0], p[1] - c[1], p[2] - c[2]];
            let len = (nrm[0] * nrm[0] + nrm[1] * nrm[1] + nrm[2] * nrm[2]).sqrt();
            if len < 1e-9 {
                nrm = [1.0, 0.0, 0.0];
            } else {
                nrm.iter_mut().for_each(|x| *x /= len);
            }
            let chord = rows.own_step + rows.instances[inst].other_step;
            let n_off: f64 = (0..dim).map(|d| nrm[d] * (p[d] - c[d])).sum();
            let mut nsu = 0.0;
            if !lifted {
                for j in 0..ncols {
                    let mut g = 0.0;
                    for (d, &pi) in pidx.iter().enumerate() {
                        g += nrm[d] * sens[pi * nu + j];
                    }
                    nsu += g * lin.ubar[j];
                }
            }
            // n'(p̄ + S_p(u − ū) − c) + t + w ≥ req(ρ_s), and + w ≥ req(0).
            for tube in [true, false] {
                if mask & (if tube { ROW_TIGHT } else { ROW_NOMINAL }) == 0 {
                    continue;
                }
                let r0 = if tube { bound + rho } else { bound };
                let req = r0 + intersample_margin(r0, chord);
                if lifted {
                    unit[..n].iter_mut().for_each(|x| *x = 0.0);
                    for (d, &pi) in pidx.iter().enumerate() {
                        unit[pi] = nrm[d];
                    }
                    nsu = lin.lifted_row(sink, &unit[..n], s, -1.0);
                } else {
                    for j in 0..ncols {
                        let mut g = 0.0;
                        for (d, &pi) in pidx.iter().enumerate() {
                            g += nrm[d] * sens[pi * nu + j];
                        }
                        sink.entry(j, -g);
                    }
                }
                if tube && mask & ROW_TUBE_SLACK != 0 {
                    sink.entry(rows.tube_col(inst, k), -1.0);
                }
                sink.entry(rows.nominal_col(inst, k), -1.0);
                sink.end_row(n_off - req - nsu);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intersample_margin_keeps_the_chord_outside() {
        let d = intersample_margin(1.51, 0.4);
        assert!(((1.51 + d) * (1.51 + d) - 0.04 - 1.51 * 1.51).abs() < 1e-12);
        assert_eq!(intersample_margin(1.0, 0.0), 0.0);
    }
}
