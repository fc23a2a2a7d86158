//! The prediction model ė = g_i(e, u) of eq. diff_mpc as equality rows of the lifted QP
//! (`solver.qp_lifted_states`): the stage states z_1..z_N are variables tied by the
//! linearised RK4 model z_{k+1} = z̄_{k+1} + Φ(z_k − z̄_k) + Γ(u_k − ū_k) (z_0 is the
//! measured state, so interval 0 reads u_0 only). The condensed QP has no such rows:
//! there the states are affine in the inputs through S_s.

use clarabel::solver::SupportedConeT;

use super::{Linearisation, RowSink};

/// The N·n dynamics rows, closed as the zero cone (first in the row order).
pub(crate) fn write_rows(sink: &mut RowSink, lin: &Linearisation) {
    let (n, m, sub, big_n) = (lin.n, lin.m, lin.sub, lin.horizon);
    for k in 0..big_n {
        let se = (k + 1) * sub;
        let phi = &lin.phi[se * n * n..(se + 1) * n * n];
        let gam = &lin.gam[se * n * m..(se + 1) * n * m];
        for i in 0..n {
            let mut rhs = lin.zbar[se * n + i];
            if k >= 1 {
                for l in 0..n {
                    sink.entry(lin.zcol(k) + l, -phi[i * n + l]);
                    rhs -= phi[i * n + l] * lin.zbar[k * sub * n + l];
                }
            }
            for c in 0..m {
                sink.entry(k * m + c, -gam[i * m + c]);
                rhs -= gam[i * m + c] * lin.ubar[k * m + c];
            }
            sink.entry(lin.zcol(k + 1) + i, 1.0);
            sink.end_row(rhs);
        }
    }
    sink.cone(SupportedConeT::ZeroConeT(big_n * n), big_n * n + 1_000_000);
}
