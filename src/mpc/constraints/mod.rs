//! The FHOCP's constraints (the paper's eqs. mpc_constrained_set and mpc_terminal_set:
//! ē(s) ∈ E_{i,s−t_k}, ū(s) ∈ U_i, ē(t_k + T_p) ∈ Ω_i), one file per family as the QP
//! writes them:
//! - [`dynamics`]: the prediction model (eq. diff_mpc) as equality rows of the lifted QP;
//! - [`halfspace`]: what is linear after linearisation, in the nonnegative cone: the
//!   inter-agent and obstacle bounds of Z_i as half-spaces tangent at the iterate, and
//!   the pitch bound |θ| ≤ π/2 − ε;
//! - [`cone`]: the connectivity and workspace bounds of Z_i, distance bounds that stay
//!   second-order cones ‖p − c‖ ≤ bound;
//! - [`input`]: the input set U_i (eq. mathcal_WU: ‖u_k‖ ≤ ū as a cone) and the SCP's
//!   box trust region;
//! - [`terminal`]: the terminal set Ω_i = {e_Nᵀ P e_N ≤ ε_Ω} as ‖Lᵀe_N‖ ≤ √ε_Ω (hard or
//!   soft).
//!
//! The state constraints are tightened by ρ(s), the radius of X_{i,s−t_k} (eq.
//! b_restricted_constraint_set: E_{i,s−t_k} = E_i ⊖ X_{i,s−t_k}). A state constraint is
//! an [`Instance`] (its kind and untightened bound) evaluated at the inter-sample points;
//! the `ROW_*` bits say which of its rows a point carries. Every family writes its rows
//! through [`RowSink`] about the [`Linearisation`] of the plan, in the order the QP
//! builder calls them (the order is part of the QP and of its solution's bits).

pub mod cone;
pub mod dynamics;
pub mod halfspace;
pub mod input;
pub mod terminal;

use clarabel::solver::SupportedConeT;

pub use halfspace::intersample_margin;

use crate::dynamics::Dynamics;

/// The tightened row (Z_i ⊖ X_s) is present at this point.
pub(crate) const ROW_TIGHT: u8 = 1;
/// The untightened row (Z_i, slack w only) is present.
pub(crate) const ROW_NOMINAL: u8 = 2;
/// The tightened row carries the tube slack t (else w only: full penalty).
pub(crate) const ROW_TUBE_SLACK: u8 = 4;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Kind {
    InterAgent,
    Obstacle,
    Connectivity,
    Workspace,
    Pitch,
    /// ‖p(s) − p̄_prev(s)‖ ≤ δ: the plan stays within `flow.consistency_bound` of the
    /// plan this agent published one step earlier (a cone like connectivity; not a
    /// safety constraint: the safe-application rule does not check it).
    Consistency,
    /// ‖ṗ(s)‖ ≤ v̄: the controller's `speed_limit` on a model whose velocity is a state
    /// (the rigid body; a cone on the velocity components, centre 0). A design bound of
    /// the plans, not a safety constraint: the safe-application rule does not check it.
    Speed,
}

impl Kind {
    /// Whether the constraint is part of Z_i (what the safe-application rule, the
    /// applied-interval residual and the reported margins judge).
    pub(crate) fn is_safety(self) -> bool {
        !matches!(self, Kind::Consistency | Kind::Speed)
    }
}

#[derive(Clone, Debug)]
pub(crate) struct Instance {
    pub(crate) kind: Kind,
    /// r_i + r_j + ε, r_i + r_O + ε, d_i − ε, r_W − r_i − ε, π/2 − ε (untightened bound).
    pub(crate) bound: f64,
    /// Constrained at inter-sample points 1..=active_points.
    pub(crate) active_points: usize,
    /// Largest displacement of the other body between consecutive points [m].
    pub(crate) other_step: f64,
    /// How much `bound` is tightened for the age of the other agent's plan (a·δ with
    /// `flow.consistency_bound` δ; 0 otherwise) [m]: the QP and the merit use `bound`,
    /// the safe-application rule and the reported margins the untightened Z_i.
    pub(crate) plan_margin: f64,
}

impl Instance {
    /// The `rho` at which [`Self::margin`] is the margin to the untightened Z_i (the
    /// plan-age tightening undone: separation bounds add ρ, distance bounds subtract it).
    pub(crate) fn untightened_rho(&self) -> f64 {
        -self.plan_margin
    }

    /// The bound of Z_i without the plan-age tightening.
    pub(crate) fn nominal_bound(&self) -> f64 {
        match self.kind {
            Kind::InterAgent | Kind::Obstacle => self.bound - self.plan_margin,
            _ => self.bound + self.plan_margin,
        }
    }

    /// The point of state z that this constraint bounds: the velocity ṗ for
    /// [`Kind::Speed`], the position otherwise.
    pub(crate) fn point(&self, model: &dyn Dynamics, z: &[f64]) -> [f64; 3] {
        if self.kind == Kind::Speed {
            let mut v = [0.0; 3];
            for (k, &j) in model.velocity_indices().unwrap_or(&[]).iter().enumerate() {
                v[k] = z[j];
            }
            v
        } else {
            model.position(z)
        }
    }

    /// Signed margin of this constraint for state z with the other body (or the
    /// workspace centre) at `c`, tightened by `rho` (0: the untightened Z_i); ≥ 0: met.
    pub(crate) fn margin(&self, model: &dyn Dynamics, z: &[f64], c: [f64; 3], own_step: f64, rho: f64) -> f64 {
        match self.kind {
            Kind::InterAgent | Kind::Obstacle => {
                halfspace::separation_margin(self, model.position(z), c, own_step, rho)
            }
            Kind::Connectivity | Kind::Workspace | Kind::Consistency | Kind::Speed => {
                cone::distance_margin(self, self.point(model, z), c, rho)
            }
            Kind::Pitch => halfspace::pitch_margin(self, z[model.pitch_index().unwrap_or(0)], rho),
        }
    }

    /// Violation of this constraint's row in the QP's own linearised form, at the
    /// linearised state `zl` (position `pl`) with the linearisation point's position
    /// `pbar`, less the row's slack (> 0: violated).
    #[allow(clippy::too_many_arguments, reason = "the row's linearisation data, read in the screening loop")]
    pub(crate) fn linearised_violation(
        &self,
        model: &dyn Dynamics,
        zl: &[f64],
        pl: [f64; 3],
        pbar: [f64; 3],
        c: [f64; 3],
        own_step: f64,
        rho: f64,
        slack: f64,
    ) -> f64 {
        match self.kind {
            Kind::InterAgent | Kind::Obstacle => {
                halfspace::separation_violation(self, model.position_indices().len(), pl, pbar, c, own_step, rho, slack)
            }
            Kind::Connectivity | Kind::Workspace | Kind::Consistency => {
                cone::distance_violation(self, pl, c, rho, slack)
            }
            Kind::Speed => cone::distance_violation(self, self.point(model, zl), c, rho, slack),
            Kind::Pitch => halfspace::pitch_violation(self, zl[model.pitch_index().unwrap_or(0)], rho, slack),
        }
    }
}

/// The constraint data of one QP as it is written: A as row-ordered triplets, b, the
/// cone list and the pattern signature (the cached Clarabel solver is updated in place
/// while it is unchanged).
pub(crate) struct RowSink<'a> {
    pub(crate) a_rows: &'a mut Vec<usize>,
    pub(crate) a_cols: &'a mut Vec<usize>,
    pub(crate) a_vals: &'a mut Vec<f64>,
    pub(crate) b: &'a mut Vec<f64>,
    pub(crate) cones: &'a mut Vec<SupportedConeT<f64>>,
    pub(crate) signature: &'a mut Vec<usize>,
    /// The row being written.
    pub(crate) row: usize,
}

impl RowSink<'_> {
    /// A[row, col] = val.
    #[inline]
    pub(crate) fn entry(&mut self, col: usize, val: f64) {
        self.a_rows.push(self.row);
        self.a_cols.push(col);
        self.a_vals.push(val);
    }

    /// Close the current row with b[row] = rhs.
    #[inline]
    pub(crate) fn end_row(&mut self, rhs: f64) {
        self.b.push(rhs);
        self.row += 1;
    }

    /// Close a cone over the rows written since the last one; `signature` is its entry
    /// in the pattern signature.
    pub(crate) fn cone(&mut self, cone: SupportedConeT<f64>, signature: usize) {
        self.cones.push(cone);
        self.signature.push(signature);
    }
}

/// The plan the QP is linearised about: z̄ at every inter-sample point, ū, the
/// sensitivities S_s = ∂z_s/∂u (condensed QP) and Φ_s, Γ_s from the stage point that
/// starts s's interval (lifted QP, whose stage states z_1..z_N are columns from
/// `z_col0` on).
pub(crate) struct Linearisation<'a> {
    pub(crate) n: usize,
    pub(crate) m: usize,
    pub(crate) horizon: usize,
    /// Inter-sample points per interval (M).
    pub(crate) sub: usize,
    pub(crate) zbar: &'a [f64],
    pub(crate) ubar: &'a [f64],
    pub(crate) sens: &'a [f64],
    pub(crate) phi: &'a [f64],
    pub(crate) gam: &'a [f64],
    pub(crate) lifted: bool,
    pub(crate) z_col0: usize,
}

impl Linearisation<'_> {
    /// Number of input columns N·m.
    pub(crate) fn nu(&self) -> usize {
        self.horizon * self.m
    }

    /// First column of the lifted stage state z_k (k ≥ 1).
    pub(crate) fn zcol(&self, k: usize) -> usize {
        self.z_col0 + (k - 1) * self.n
    }

    /// z̄_s.
    pub(crate) fn z(&self, s: usize) -> &[f64] {
        &self.zbar[s * self.n..(s + 1) * self.n]
    }

    /// S_s (n × N·m, row-major).
    pub(crate) fn sens_at(&self, s: usize) -> &[f64] {
        let (n, nu) = (self.n, self.nu());
        &self.sens[s * n * nu..(s + 1) * n * nu]
    }

    /// Lifted: the entries of the linearised aᵀz_s (a on the state, `sign` applied) on
    /// z_k and u_k of s's interval; returns Σ coefficient × linearisation point, so that
    /// aᵀz_s ≈ aᵀz̄_s + entries·x − returned.
    pub(crate) fn lifted_row(&self, sink: &mut RowSink, a: &[f64], s: usize, sign: f64) -> f64 {
        let (n, m, sub) = (self.n, self.m, self.sub);
        let k = (s - 1) / sub;
        let phi = &self.phi[s * n * n..(s + 1) * n * n];
        let gam = &self.gam[s * n * m..(s + 1) * n * m];
        let mut cst = 0.0;
        if k >= 1 {
            for l in 0..n {
                let mut g = 0.0;
                for i in 0..n {
                    if a[i] != 0.0 {
                        g += a[i] * phi[i * n + l];
                    }
                }
                sink.entry(self.zcol(k) + l, sign * g);
                cst += g * self.zbar[k * sub * n + l];
            }
        }
        for c in 0..m {
            let mut g = 0.0;
            for i in 0..n {
                if a[i] != 0.0 {
                    g += a[i] * gam[i * m + c];
                }
            }
            sink.entry(k * m + c, sign * g);
            cst += g * self.ubar[k * m + c];
        }
        cst
    }
}

/// The state constraints one QP carries: the instances, the other bodies' positions and
/// the rows per (instance, point), the tightening ρ(s), and the slack columns per
/// (instance, interval).
pub(crate) struct StateRows<'a> {
    pub(crate) model: &'a dyn Dynamics,
    pub(crate) instances: &'a [Instance],
    pub(crate) centers: &'a [[f64; 3]],
    /// ROW_* bits per (instance, point).
    pub(crate) mask: &'a [u8],
    pub(crate) rho: &'a [f64],
    pub(crate) tcol: &'a [usize],
    pub(crate) wcol: &'a [usize],
    pub(crate) points: usize,
    pub(crate) horizon: usize,
    /// Bound on the own displacement between consecutive points (the chord margin).
    pub(crate) own_step: f64,
}

impl StateRows<'_> {
    /// QP column of the tube slack t of (instance, interval k).
    pub(crate) fn tube_col(&self, inst: usize, k: usize) -> usize {
        self.tcol[inst * self.horizon + k]
    }

    /// QP column of the nominal slack w of (instance, interval k).
    pub(crate) fn nominal_col(&self, inst: usize, k: usize) -> usize {
        self.wcol[inst * self.horizon + k]
    }
}
