//! The tube of Lemma `diff_state_from_same_conditions`: the distance between the
//! disturbed and the nominal state after time s is at most
//! ρ(s) = (w̄ / L_g)(e^{L_g s} − 1), and the FHOCP constrains the nominal prediction to
//! E ⊖ X_s (eq. b_restricted_constraint_set), i.e. every state constraint is tightened
//! by ρ(s).

use super::config::Tightening;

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

/// The tightening radius at each time of a prediction, as the FHOCP applies it.
#[derive(Clone, Debug)]
pub struct TighteningProfile {
    kind: Tightening,
    disturbance_bound: f64,
    lipschitz_g: f64,
    sample_period: f64,
}

impl TighteningProfile {
    pub fn new(kind: Tightening, disturbance_bound: f64, lipschitz_g: f64, sample_period: f64) -> Self {
        TighteningProfile { kind, disturbance_bound, lipschitz_g, sample_period }
    }

    /// The radius by which state constraints are tightened at prediction time s ≥ 0.
    pub fn radius(&self, s: f64) -> f64 {
        match &self.kind {
            Tightening::None => 0.0,
            Tightening::Paper => tube_radius(self.disturbance_bound, self.lipschitz_g, s),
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
    fn schedule_interpolates_between_stages() {
        let t = TighteningProfile::new(Tightening::Schedule(vec![0.1, 0.3]), 0.0, 1.0, 0.1);
        assert_eq!(t.radius(0.0), 0.0);
        assert!((t.radius(0.05) - 0.05).abs() < 1e-12);
        assert!((t.radius(0.15) - 0.2).abs() < 1e-12);
        assert!((t.radius(0.5) - 0.3).abs() < 1e-12);
        assert_eq!(TighteningProfile::new(Tightening::None, 0.1, 8.0, 0.1).radius(0.6), 0.0);
    }
}
