//! Seeded perturbations of a scenario's starts, for training curricula and robustness
//! draws: every agent's start is moved one drawn fraction of the way to its goal, then
//! shifted by Gaussian noise in its position and wrapped-angle components; the draw is
//! repeated until the scenario passes validation (starts clear of obstacles, of each other
//! and of the boundary, Assumption 3's limits), so every perturbed scenario is one the
//! paper's method admits.

use super::random::MAX_TRIES;
use super::{ConfigError, ConfigIssue, Scenario};
use crate::rng::Rng;

/// How the starts are perturbed (JSON keys of the same names).
#[derive(Clone, Debug, PartialEq)]
pub struct StartPerturbation {
    /// Standard deviation [m] of the Gaussian shift of each position component; in [0, 1e3].
    pub position_std: f64,
    /// Standard deviation [rad] of the Gaussian shift of each wrapped angle; in [0, 10].
    pub angle_std: f64,
    /// [lo, hi] ⊂ [0, 1]: every start is moved the same fraction α ~ U(lo, hi) of the way
    /// from the scenario's start to its goal (in the model's error coordinates, angles wrapped)
    /// before the noise; [0, 0] keeps the scenario's starts.
    pub toward_goal: [f64; 2],
    /// Draws tried before giving up; in [1, 100000].
    pub max_tries: u64,
}

impl Default for StartPerturbation {
    fn default() -> Self {
        StartPerturbation { position_std: 0.0, angle_std: 0.0, toward_goal: [0.0, 0.0], max_tries: 100 }
    }
}

impl StartPerturbation {
    /// The problems of these settings, each at `prefix.field`.
    pub fn issues(&self, prefix: &str) -> Vec<ConfigIssue> {
        let mut out = Vec::new();
        let mut bad = |field: &str, message: String| {
            out.push(ConfigIssue { path: format!("{prefix}.{field}"), message });
        };
        if !(self.position_std.is_finite() && (0.0..=1e3).contains(&self.position_std)) {
            bad("position_std", format!("must be in [0, 1000] m, got {}", self.position_std));
        }
        if !(self.angle_std.is_finite() && (0.0..=10.0).contains(&self.angle_std)) {
            bad("angle_std", format!("must be in [0, 10] rad, got {}", self.angle_std));
        }
        let [lo, hi] = self.toward_goal;
        if !(lo.is_finite() && hi.is_finite() && 0.0 <= lo && lo <= hi && hi <= 1.0) {
            bad("toward_goal", format!("must be [lo, hi] with 0 <= lo <= hi <= 1, got [{lo}, {hi}]"));
        }
        if !(1..=MAX_TRIES).contains(&self.max_tries) {
            bad("max_tries", format!("must be in 1..={}, got {}", MAX_TRIES, self.max_tries));
        }
        out
    }

    /// True when these settings change nothing.
    pub fn is_identity(&self) -> bool {
        self.position_std == 0.0 && self.angle_std == 0.0 && self.toward_goal == [0.0, 0.0]
    }
}

/// `sc` with its starts perturbed by `p`, seeded by `seed`: the first of up to
/// `p.max_tries` draws that passes validation, or a `ConfigError` with the last rejection.
/// Pure: the same scenario, seed and settings give the same result.
pub fn perturb_starts(sc: &Scenario, seed: u64, p: &StartPerturbation) -> Result<Scenario, ConfigError> {
    let issues = p.issues("start_perturbation");
    if !issues.is_empty() {
        return Err(ConfigError::Invalid(issues));
    }
    if p.is_identity() {
        return Ok(sc.clone());
    }
    let model = sc.model();
    let n = model.n_state();
    let (pos, ang) = (model.position_indices(), model.wrapped_angle_indices());
    let mut rng = Rng::new(seed);
    let mut error = vec![0.0; n];
    let mut last = String::new();
    for _ in 0..p.max_tries {
        crate::interrupt::checkpoint();
        let mut draw = sc.clone();
        // one fraction for all agents: the formation keeps its shape along the way
        let alpha = rng.range(p.toward_goal[0], p.toward_goal[1]);
        for agent in &mut draw.agents {
            model.error(&agent.initial, &agent.goal, &mut error);
            for k in 0..n {
                agent.initial[k] = agent.goal[k] + (1.0 - alpha) * error[k];
            }
            for &k in pos {
                agent.initial[k] += p.position_std * rng.normal();
            }
            for &k in ang {
                agent.initial[k] += p.angle_std * rng.normal();
            }
        }
        match Scenario::from_value(&draw.to_json()) {
            Ok(s) => return Ok(s),
            Err(e) => last = e.to_string(),
        }
    }
    Err(ConfigError::Invalid(vec![ConfigIssue {
        path: "start_perturbation".into(),
        message: format!(
            "no valid perturbation of {}'s starts in {} draws; last rejection: {last}",
            sc.name, p.max_tries
        ),
    }]))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper_scenario() -> Scenario {
        Scenario::from_path(concat!(env!("CARGO_MANIFEST_DIR"), "/configs/scenarios/paper_unicycle.json").as_ref())
            .unwrap()
    }

    #[test]
    fn identity_settings_keep_the_scenario() {
        let sc = paper_scenario();
        assert_eq!(perturb_starts(&sc, 3, &StartPerturbation::default()).unwrap().to_json(), sc.to_json());
    }

    #[test]
    fn draws_are_seeded_valid_and_within_the_fraction() {
        let sc = paper_scenario();
        let p = StartPerturbation { position_std: 0.2, angle_std: 0.1, toward_goal: [0.5, 0.9], max_tries: 100 };
        let a = perturb_starts(&sc, 7, &p).unwrap();
        assert_eq!(a.to_json(), perturb_starts(&sc, 7, &p).unwrap().to_json());
        assert_ne!(a.to_json(), perturb_starts(&sc, 8, &p).unwrap().to_json());
        for (new, old) in a.agents.iter().zip(&sc.agents) {
            // the paper's starts are 12 m from their goals along x: α ∈ [0.5, 0.9] leaves
            // 1.2 .. 6 m, and the noise (σ = 0.2 m) moves that by well under 1.2 m
            let left = new.goal[0] - new.initial[0];
            assert!((0.0..7.2).contains(&left), "{left}");
            assert_eq!(new.goal, old.goal);
        }
    }

    #[test]
    fn bad_settings_name_the_field() {
        let p = StartPerturbation { toward_goal: [0.6, 0.2], position_std: -1.0, ..Default::default() };
        let e = perturb_starts(&paper_scenario(), 0, &p).unwrap_err().to_string();
        assert!(e.contains("start_perturbation.toward_goal") && e.contains("start_perturbation.position_std"), "{e}");
    }

    #[test]
    fn an_impossible_draw_is_an_error_with_the_last_rejection() {
        // σ = 1000 m puts every start far outside the 10 m workspace
        let p = StartPerturbation { position_std: 1e3, max_tries: 5, ..Default::default() };
        let e = perturb_starts(&paper_scenario(), 0, &p).unwrap_err().to_string();
        assert!(e.contains("no valid perturbation") && e.contains("5 draws"), "{e}");
    }
}
