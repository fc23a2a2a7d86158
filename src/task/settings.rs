//! The task's settings (JSON keys of the same names) and their resolution against a
//! scenario.

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::config::perturb::StartPerturbation;
use crate::config::random::RandomRanges;
use crate::config::{ConfigError, ConfigIssue, Scenario};
use crate::safety::KINDS;

/// Reward weights: r_i = −(e'Qe + u'Ru)·h − Σ_kind penalty_kind·[violated] + goal_bonus·[goal first reached].
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct RewardSettings {
    /// Diagonal of Q: one value (all components) or n_state values. Default 0.5
    /// (≈ the diagonal of the paper's Q = 0.7 M).
    pub q: Vec<f64>,
    /// Diagonal of R: one value or n_input values. Default: unicycle 0.005·(5, 1) (the
    /// paper's R), rigid body 0.005.
    pub r: Option<Vec<f64>>,
    /// Penalty per step in which a hard limit of that kind was violated.
    pub collision: f64,
    pub connectivity: f64,
    pub obstacle: f64,
    pub boundary: f64,
    pub singularity: f64,
    /// Paid once, on the step an agent first reaches its goal (within tolerances).
    pub goal_bonus: f64,
}

impl Default for RewardSettings {
    fn default() -> Self {
        RewardSettings {
            q: vec![0.5],
            r: None,
            collision: 10.0,
            connectivity: 1.0,
            obstacle: 10.0,
            boundary: 10.0,
            singularity: 10.0,
            goal_bonus: 10.0,
        }
    }
}

#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObservationSettings {
    pub max_neighbours: Option<usize>,
    pub k_agents: Option<usize>,
    pub k_obstacles: Option<usize>,
}

/// Draw a fresh random scenario at each reset (seeded by the episode seed).
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RandomizeSettings {
    /// Obstacles per scenario; default the base config's count.
    pub n_obstacles: Option<usize>,
    /// The generator's ranges (`random_scenario`'s keys); `model` defaults to the base config's.
    pub ranges: Option<Value>,
}

/// Perturb each episode's starts (seeded by the episode seed; see
/// [`crate::config::perturb`]): a curriculum for training, robustness draws for evaluation.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StartPerturbationSettings {
    pub position_std: f64,
    pub angle_std: f64,
    pub toward_goal: [f64; 2],
    pub max_tries: u64,
}

impl Default for StartPerturbationSettings {
    fn default() -> Self {
        let d = StartPerturbation::default();
        StartPerturbationSettings {
            position_std: d.position_std,
            angle_std: d.angle_std,
            toward_goal: d.toward_goal,
            max_tries: d.max_tries,
        }
    }
}

/// Everything of the task that is not the scenario. JSON keys of the same names.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TaskSettings {
    /// Truncation after this many control steps; default the scenario's episode length.
    pub max_cycles: Option<usize>,
    pub observation: ObservationSettings,
    pub reward: RewardSettings,
    /// An agent terminates once it has stayed at its goal for `settle_time` seconds.
    pub terminate_on_goal: bool,
    pub settle_time: f64,
    /// Kinds ("collision", "obstacle", ...) whose hard violation terminates the agent.
    pub terminate_on_violation: Vec<String>,
    /// Kinds that count in `cost`; default all five.
    pub cost_kinds: Option<Vec<String>>,
    pub randomize: Option<RandomizeSettings>,
    /// Applied to every episode's scenario (the config's, or the randomised one).
    pub start_perturbation: Option<StartPerturbationSettings>,
}

fn kind_index(name: &str, path: &str) -> Result<usize, ConfigError> {
    KINDS.iter().position(|k| k.name() == name).ok_or_else(|| {
        invalid(
            path,
            format!("unknown kind `{name}`; expected one of collision, connectivity, obstacle, boundary, singularity"),
        )
    })
}

pub(super) fn invalid(path: &str, message: String) -> ConfigError {
    ConfigError::Invalid(vec![ConfigIssue { path: path.into(), message }])
}

impl TaskSettings {
    pub fn from_json_str(text: &str) -> Result<TaskSettings, ConfigError> {
        serde_json::from_str(text).map_err(|e| invalid("settings", e.to_string()))
    }
}

/// Settings checked against one scenario, in the form the inner loop uses.
#[derive(Clone, Debug)]
pub(super) struct Resolved {
    pub(super) max_cycles: usize,
    pub(super) q: Vec<f64>,
    pub(super) r: Vec<f64>,
    pub(super) penalty: [f64; 5],
    pub(super) goal_bonus: f64,
    pub(super) terminate_on_goal: bool,
    pub(super) settle_time: f64,
    pub(super) terminate_kinds: [bool; 5],
    pub(super) cost_kinds: [bool; 5],
    pub(super) randomize: Option<(usize, RandomRanges)>,
    pub(super) start_perturbation: Option<StartPerturbation>,
}

impl Resolved {
    pub(super) fn new(s: &TaskSettings, sc: &Scenario) -> Result<Resolved, ConfigError> {
        let model = sc.model();
        let broadcast = |v: &[f64], n: usize, path: &str| -> Result<Vec<f64>, ConfigError> {
            match v.len() {
                1 => Ok(vec![v[0]; n]),
                k if k == n => Ok(v.to_vec()),
                k => Err(invalid(path, format!("must have 1 or {n} values, got {k}"))),
            }
        };
        let q = broadcast(&s.reward.q, model.n_state(), "reward.q")?;
        let default_r = if model.name() == "unicycle" { vec![0.025, 0.005] } else { vec![0.005] };
        let r = broadcast(s.reward.r.as_deref().unwrap_or(&default_r), model.n_input(), "reward.r")?;
        if q.iter().chain(&r).any(|x| !(x.is_finite() && *x >= 0.0)) {
            return Err(invalid("reward", "q and r must be finite and >= 0".into()));
        }
        let mut terminate_kinds = [false; 5];
        for (n, k) in s.terminate_on_violation.iter().enumerate() {
            terminate_kinds[kind_index(k, &format!("terminate_on_violation[{n}]"))?] = true;
        }
        let mut cost_kinds = [true; 5];
        if let Some(list) = &s.cost_kinds {
            cost_kinds = [false; 5];
            for (n, k) in list.iter().enumerate() {
                cost_kinds[kind_index(k, &format!("cost_kinds[{n}]"))?] = true;
            }
        }
        let randomize = match &s.randomize {
            None => None,
            Some(rz) => {
                let mut ranges = rz.ranges.clone().unwrap_or_else(|| Value::Object(Default::default()));
                let Some(obj) = ranges.as_object_mut() else {
                    return Err(invalid("randomize.ranges", "must be an object".into()));
                };
                let base_model = model.name();
                match obj.get("model").and_then(Value::as_str) {
                    None => {
                        obj.insert("model".into(), Value::from(base_model));
                    }
                    Some(m) if m != base_model => {
                        return Err(invalid(
                            "randomize.ranges.model",
                            format!("must match the config's model `{base_model}` (spaces are fixed), got `{m}`"),
                        ));
                    }
                    _ => {}
                }
                let g = RandomRanges::from_json_str(&ranges.to_string())?;
                Some((rz.n_obstacles.unwrap_or(sc.obstacles.len()), g))
            }
        };
        let start_perturbation = match &s.start_perturbation {
            None => None,
            Some(sp) => {
                let p = StartPerturbation {
                    position_std: sp.position_std,
                    angle_std: sp.angle_std,
                    toward_goal: sp.toward_goal,
                    max_tries: sp.max_tries,
                };
                let issues = p.issues("start_perturbation");
                if !issues.is_empty() {
                    return Err(ConfigError::Invalid(issues));
                }
                Some(p)
            }
        };
        let max_cycles = s.max_cycles.unwrap_or_else(|| sc.steps());
        if max_cycles == 0 {
            return Err(invalid("max_cycles", "must be >= 1".into()));
        }
        let rw = &s.reward;
        Ok(Resolved {
            max_cycles,
            q,
            r,
            penalty: [rw.collision, rw.connectivity, rw.obstacle, rw.boundary, rw.singularity],
            goal_bonus: rw.goal_bonus,
            terminate_on_goal: s.terminate_on_goal,
            settle_time: s.settle_time,
            terminate_kinds,
            cost_kinds,
            randomize,
            start_perturbation,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::{paper_scenario, Task};
    use crate::world::World;

    #[test]
    fn unknown_settings_are_rejected_by_name() {
        let e = TaskSettings::from_json_str(r#"{"max_cycle": 3}"#).unwrap_err().to_string();
        assert!(e.contains("max_cycle"), "{e}");
        let s = TaskSettings::from_json_str(r#"{"terminate_on_violation": ["colision"]}"#).unwrap();
        let w = World::new(paper_scenario());
        assert!(Task::new(s, &w).unwrap_err().to_string().contains("colision"));
    }
}
