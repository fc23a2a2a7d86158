//! The tube of Lemma `diff_state_from_same_conditions`: the distance between the
//! disturbed and the nominal state after time s is at most
//! ρ(s) = (w̄ / L_g)(e^{L_g s} − 1), and the FHOCP constrains the nominal prediction to
//! E ⊖ X_s (eq. b_restricted_constraint_set), i.e. every state constraint is tightened
//! by ρ(s). The `incremental` option takes ρ(s) from the model's own deviation bound
//! instead ([`crate::dynamics::Dynamics::deviation_bound`]), which grows polynomially
//! where the Lipschitz bound grows as e^{L_g s}.

use super::config::Tightening;
use crate::dynamics::Dynamics;

/// ρ(s) = (w̄ / L_g)(e^{L_g s} − 1); the limit w̄·s as L_g → 0.
pub fn tube_radius(disturbance_bound: f64, lipschitz_g: f64, s: f64) -> f64 {
    if lipschitz_g.abs() < 1e-12 {
        return disturbance_bound * s;
    }
    disturbance_bound / lipschitz_g * (lipschitz_g * s).exp_m1()
}

/// Theorem 2, condition 3 (eq. upper_bound): the largest admissible w̄,
/// (ε_Ψ − ε_Ω) / ((L_V / L_g)(e^{L_g h} − 1) e^{L_g (T_p − h)}).
pub fn largest_admissible_disturbance(
    eps_psi: f64,
    eps_omega: f64,
    lipschitz_v: f64,
    lipschitz_g: f64,
    sample_period: f64,
    prediction_horizon: f64,
) -> f64 {
    let growth = lipschitz_v / lipschitz_g
        * (lipschitz_g * sample_period).exp_m1()
        * (lipschitz_g * (prediction_horizon - sample_period)).exp();
    (eps_psi - eps_omega) / growth
}

/// What a tightening option's radius guarantees, as `certify` states it.
pub fn guarantee(kind: &Tightening) -> &'static str {
    match kind {
        Tightening::Paper => "paper: ρ(s) = (w̄/L_g)(e^{L_g s} − 1) bounds the whole state's deviation from the nominal prediction (Lemma diff_state_from_same_conditions) when L_g is a Lipschitz constant of f; with an estimated L_g it is an estimate. Theorem 2 needs the tightened sets non-empty over the horizon.",
        Tightening::Incremental => "incremental: ρ(s) bounds the deviation of the constrained outputs (position; pitch) of every trajectory with ‖w‖ ≤ w̄ from the nominal prediction under the same inputs, from the model's structure (unicycle: ‖Δp(s)‖ ≤ w̄s + ūw̄s²/2), for every state and input: a real state that starts at the measured one stays within ρ(s) of the prediction, so a nominal plan in the tightened sets keeps the real one in Z_i. It does not bound the full state, so Theorem 2's condition 3 is still evaluated with L_g.",
        Tightening::None => "none: no tightening; the nominal plan meets Z_i, the disturbed state need not (nominal MPC, no robustness guarantee).",
        Tightening::Schedule(_) => "schedule: user radii; a guarantee only where they bound the deviation (not checked).",
    }
}

/// The tightening radius at each time of a prediction, as the FHOCP applies it.
#[derive(Clone, Debug)]
pub struct TighteningProfile {
    kind: Tightening,
    disturbance_bound: f64,
    lipschitz_g: f64,
    sample_period: f64,
    /// [a, b] of the model's deviation bound a·s + b·s² (`incremental`).
    deviation: Option<[f64; 2]>,
}

impl TighteningProfile {
    pub fn new(kind: Tightening, disturbance_bound: f64, lipschitz_g: f64, sample_period: f64) -> Self {
        TighteningProfile { kind, disturbance_bound, lipschitz_g, sample_period, deviation: None }
    }

    /// With the model's deviation bound for inputs ‖u‖ ≤ `input_bound` (read by the
    /// `incremental` tightening; without one its radius is infinite: every set empty).
    pub fn with_model(mut self, model: &dyn Dynamics, input_bound: f64) -> Self {
        self.deviation = model.deviation_bound(self.disturbance_bound, input_bound);
        self
    }

    /// The radius by which state constraints are tightened at prediction time s ≥ 0.
    pub fn radius(&self, s: f64) -> f64 {
        match &self.kind {
            Tightening::None => 0.0,
            Tightening::Paper => tube_radius(self.disturbance_bound, self.lipschitz_g, s),
            Tightening::Incremental => self.deviation.map_or(f64::INFINITY, |[a, b]| a * s + b * s * s),
            Tightening::Schedule(stages) => {
                // Stage values at h, 2h, …; linear in between, 0 at s = 0, held after T_p.
                let x = (s / self.sample_period).max(0.0);
                let k = x.floor() as usize;
                let at = |k: usize| if k == 0 { 0.0 } else { stages[(k - 1).min(stages.len() - 1)] };
                if stages.is_empty() {
                    return 0.0;
                }
                let frac = x - k as f64;
                at(k) * (1.0 - frac) + at(k + 1) * frac
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_constants_give_the_papers_tube_and_disturbance_bound() {
        // Paper section 5: L_g = 8.5883, L_V = 0.0471, ε_Ψ = 0.0582, ε_Ω = 0.0035, h = 0.1, T_p = 0.6.
        let w_max = largest_admissible_disturbance(0.0582, 0.0035, 0.0471, 8.5883, 0.1, 0.6);
        assert_eq!(format!("{w_max:.4}"), "0.1001");
        // The reading guide's values; ρ(0.5) = 0.84146 is printed there as 0.842.
        let want = [0.016, 0.053, 0.141, 0.350, 0.842, 2.002];
        for (k, w) in want.iter().enumerate() {
            let rho = tube_radius(0.1, 8.5883, 0.1 * (k + 1) as f64);
            assert!((rho - w).abs() < 1e-3, "stage {}: {rho}", k + 1);
        }
        assert_eq!(format!("{:.3}", tube_radius(0.1, 8.5883, 0.6)), "2.002");
    }

    #[test]
    fn incremental_radius_is_the_unicycles_deviation_bound() {
        let w = 0.1;
        let ub = 8.0 * 2f64.sqrt();
        let t =
            TighteningProfile::new(Tightening::Incremental, w, 8.5883, 0.1).with_model(&crate::dynamics::Unicycle, ub);
        for s in [0.0, 0.1, 0.35, 0.6] {
            assert!((t.radius(s) - (w * s + 0.5 * ub * w * s * s)).abs() < 1e-15, "{s}");
        }
        // 0.264 m at T_p = 0.6 s where the paper's ρ is 2.0 m
        assert!(t.radius(0.6) < 0.27 && tube_radius(w, 8.5883, 0.6) > 2.0);
        // without a model bound every tightened set is empty
        assert_eq!(TighteningProfile::new(Tightening::Incremental, w, 1.0, 0.1).radius(0.1), f64::INFINITY);
    }

    #[test]
    fn schedule_interpolates_between_stages() {
        let t = TighteningProfile::new(Tightening::Schedule(vec![0.1, 0.3]), 0.0, 1.0, 0.1);
        assert_eq!(t.radius(0.0), 0.0);
        assert!((t.radius(0.05) - 0.05).abs() < 1e-12);
        assert!((t.radius(0.15) - 0.2).abs() < 1e-12);
        assert!((t.radius(0.5) - 0.3).abs() < 1e-12);
        assert_eq!(TighteningProfile::new(Tightening::None, 0.1, 8.0, 0.1).radius(0.6), 0.0);
    }
}
