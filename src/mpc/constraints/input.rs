//! Input rows: the input set U_i = {‖u‖ ≤ ū} of ū(s) ∈ U_i (eqs. mpc_constrained_set
//! and mathcal_WU) as one second-order cone per interval, and the SCP's box trust
//! region |u − ū| ≤ δ around the linearisation inputs (not part of the paper's FHOCP:
//! it keeps each step where the linearisation is trusted).

use clarabel::solver::SupportedConeT;

use super::{Linearisation, RowSink};

/// The trust region ū_j − δ ≤ u_j ≤ ū_j + δ of every input column, as two rows of the
/// nonnegative cone the caller closes. With a speed limit (`speed` = (component c, v̄)),
/// the columns of component c are also held to [−v̄, v̄]: the box becomes its
/// intersection with that interval (the same two rows; a linearisation point beyond v̄ + δ
/// leaves the one point v̄ or −v̄).
pub(crate) fn trust_region_rows(sink: &mut RowSink, lin: &Linearisation, delta: f64, speed: Option<(usize, f64)>) {
    for j in 0..lin.nu() {
        // (upper bound, minus the lower bound), as the rows read them
        let (mut hi, mut neg_lo) = (lin.ubar[j] + delta, -lin.ubar[j] + delta);
        if let Some((c, v)) = speed {
            if j % lin.m == c {
                let lo = (-neg_lo).max(-v).min(v);
                hi = hi.min(v).max(lo);
                neg_lo = -lo;
            }
        }
        sink.entry(j, 1.0);
        sink.end_row(hi);
        sink.entry(j, -1.0);
        sink.end_row(neg_lo);
    }
}

/// ‖u_k‖ ≤ ū for every interval k, one cone each.
pub(crate) fn norm_cones(sink: &mut RowSink, horizon: usize, m: usize, input_bound: f64) {
    for k in 0..horizon {
        sink.end_row(input_bound);
        for c in 0..m {
            sink.entry(k * m + c, -1.0);
            sink.end_row(0.0);
        }
        sink.cone(SupportedConeT::SecondOrderConeT(m + 1), m + 1);
    }
}
