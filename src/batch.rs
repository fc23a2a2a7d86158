//! The learning task on top of a [`World`] (observations, rewards, costs, terminations,
//! episode seeding and scenario randomisation) and many worlds stepped together (rayon).
//!
//! [`Task`] holds everything of an episode that is not physics, so that the single
//! environment (Python `navigation_v0`, whose `world` is a `swarmpc.World`) and the
//! batch ([`Batch`], Python `VectorEnv`) run the very same code: a batch of B worlds
//! equals B single environments with the same seeds, bit for bit.
//!
//! Seeding: `reset(Some(s))` starts a seed sequence at s (episode seed s); every later
//! `reset(None)` — including automatic resets in a batch — takes the next seed of that
//! sequence. Seeds drive the world's random disturbance and sensing noise and, with
//! randomisation on, the scenario generator.

use rayon::prelude::*;
use serde::Deserialize;
use serde_json::Value;

use crate::config::random::{random_scenario, RandomRanges};
use crate::config::{ConfigError, ConfigIssue, Scenario};
use crate::dynamics::MAX_STATE;
use crate::observation::{ObservationSpec, Observer};
use crate::rng::Rng;
use crate::safety::{Kind, KINDS};
use crate::world::{ActionError, StepReport, World};

/// Reward weights: r_i = −(e'Qe + u'Ru)·h − Σ_kind penalty_kind·[violated] + goal_bonus·[goal first reached].
#[derive(Clone, Debug, Deserialize)]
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
}

fn kind_index(name: &str, path: &str) -> Result<usize, ConfigError> {
    KINDS.iter().position(|k| k.name() == name).ok_or_else(|| {
        invalid(
            path,
            format!("unknown kind `{name}`; expected one of collision, connectivity, obstacle, boundary, singularity"),
        )
    })
}

fn invalid(path: &str, message: String) -> ConfigError {
    ConfigError::Invalid(vec![ConfigIssue { path: path.into(), message }])
}

impl TaskSettings {
    pub fn from_json_str(text: &str) -> Result<TaskSettings, ConfigError> {
        serde_json::from_str(text).map_err(|e| invalid("settings", e.to_string()))
    }
}

/// Settings checked against one scenario, in the form the inner loop uses.
#[derive(Clone, Debug)]
struct Resolved {
    max_cycles: usize,
    q: Vec<f64>,
    r: Vec<f64>,
    penalty: [f64; 5],
    goal_bonus: f64,
    terminate_on_goal: bool,
    settle_time: f64,
    terminate_kinds: [bool; 5],
    cost_kinds: [bool; 5],
    randomize: Option<(usize, RandomRanges)>,
}

impl Resolved {
    fn new(s: &TaskSettings, sc: &Scenario) -> Result<Resolved, ConfigError> {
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
        })
    }
}

/// What one step of the task returns, per agent (row-major over agents).
#[derive(Clone, Debug)]
pub struct StepOut {
    /// n_agents × obs_dim.
    pub obs: Vec<f32>,
    pub reward: Vec<f64>,
    /// Sum over the cost kinds of `costs`.
    pub cost: Vec<f64>,
    /// n_agents × 5: 1 where the hard limit of that kind was violated this step.
    pub costs: Vec<f64>,
    /// n_agents × 5: the step's minimum margins (+∞ where a kind has no partner).
    pub margins: Vec<f64>,
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
    pub goal_reached: Vec<bool>,
    /// The world's own report (applied inputs, tightened violations, contacts).
    pub report: StepReport,
}

/// The non-physics state of an episode.
#[derive(Clone, Debug)]
pub struct Task {
    settings: TaskSettings,
    resolved: Resolved,
    pub observer: Observer,
    base_seed: u64,
    episode: u64,
    started: bool,
    /// Terminated or truncated agents (they receive zero input until the next reset).
    done: Vec<bool>,
    goal_paid: Vec<bool>,
    scratch: Vec<f64>,
}

impl Task {
    pub fn new(settings: TaskSettings, world: &World) -> Result<Task, ConfigError> {
        let sc = world.scenario();
        let resolved = Resolved::new(&settings, sc)?;
        let mut spec = ObservationSpec::default_for(sc);
        let o = &settings.observation;
        if resolved.randomize.is_some() {
            // Neighbour sets change with the scenario: room for every other agent, up to 8.
            spec.max_neighbours = (sc.n_agents() - 1).clamp(1, 8);
            spec.k_obstacles = resolved.randomize.as_ref().map_or(1, |r| r.0).clamp(1, 4);
        }
        spec.max_neighbours = o.max_neighbours.unwrap_or(spec.max_neighbours);
        spec.k_agents = o.k_agents.unwrap_or(spec.k_agents);
        spec.k_obstacles = o.k_obstacles.unwrap_or(spec.k_obstacles);
        let n = world.n_agents();
        Ok(Task {
            observer: Observer::new(spec, world),
            base_seed: sc.seed,
            episode: 0,
            started: false,
            done: vec![false; n],
            goal_paid: vec![false; n],
            scratch: vec![0.0; n * world.n_input()],
            settings,
            resolved,
        })
    }

    pub fn settings(&self) -> &TaskSettings {
        &self.settings
    }
    pub fn max_cycles(&self) -> usize {
        self.resolved.max_cycles
    }
    pub fn obs_dim(&self, world: &World) -> usize {
        self.observer.dim(world)
    }
    pub fn done(&self) -> &[bool] {
        &self.done
    }
    pub fn all_done(&self) -> bool {
        self.done.iter().all(|&d| d)
    }
    pub fn randomized(&self) -> bool {
        self.resolved.randomize.is_some()
    }

    /// The seed of the episode that the next `reset(seed)` starts.
    fn next_seed(&mut self, seed: Option<u64>) -> u64 {
        match seed {
            Some(s) => {
                self.base_seed = s;
                self.episode = 0;
            }
            None if !self.started => self.episode = 0,
            None => self.episode += 1,
        }
        self.started = true;
        if self.episode == 0 {
            self.base_seed
        } else {
            Rng::derive(self.base_seed, self.episode).next_u64()
        }
    }

    /// Start an episode; with randomisation on, `world` is rebuilt on a fresh scenario.
    /// Returns the initial observations (n_agents × obs_dim).
    pub fn reset(&mut self, world: &mut World, seed: Option<u64>) -> Result<Vec<f32>, ConfigError> {
        let s = self.next_seed(seed);
        if let Some((n_obstacles, ranges)) = &self.resolved.randomize {
            let sc = random_scenario(world.n_agents(), *n_obstacles, s, ranges)?;
            *world = World::new(sc);
        }
        world.reset(Some(s));
        self.observer.reset(world);
        self.done.iter_mut().for_each(|d| *d = false);
        self.goal_paid.iter_mut().for_each(|d| *d = false);
        Ok(self.observe_all(world))
    }

    pub fn observe_all(&self, world: &World) -> Vec<f32> {
        let d = self.obs_dim(world);
        let mut out = vec![0.0f32; world.n_agents() * d];
        for (i, o) in out.chunks_mut(d).enumerate() {
            self.observer.observe(world, i, o);
        }
        out
    }

    /// One control step. Agents already done get zero input, zero reward and zero cost.
    pub fn step(&mut self, world: &mut World, actions: &[f64]) -> Result<StepOut, ActionError> {
        let n = world.n_agents();
        let m = world.n_input();
        let ns = world.n_state();
        if actions.len() != n * m {
            return Err(ActionError::Shape { expected: n * m, got: actions.len(), n_agents: n, n_input: m });
        }
        self.scratch.copy_from_slice(actions);
        for i in 0..n {
            if self.done[i] {
                self.scratch[i * m..(i + 1) * m].iter_mut().for_each(|x| *x = 0.0);
            }
        }
        self.observer.before_step(world);
        let report = world.step(&self.scratch)?;
        self.observer.after_step(world, &report.applied);
        let rs = &self.resolved;
        let h = world.scenario().timing.control_period;
        let settled = world.settled_since();
        let mut out = StepOut {
            obs: self.observe_all(world),
            reward: vec![0.0; n],
            cost: vec![0.0; n],
            costs: vec![0.0; n * 5],
            margins: vec![0.0; n * 5],
            terminated: vec![false; n],
            truncated: vec![false; n],
            goal_reached: settled.iter().map(Option::is_some).collect(),
            report,
        };
        let model = world.model();
        let mut e = [0.0; MAX_STATE];
        let truncate = world.step_count() >= rs.max_cycles;
        for i in 0..n {
            for k in KINDS {
                out.margins[i * 5 + k as usize] = out.report.margins.get(k, i);
            }
            if self.done[i] {
                continue;
            }
            let sc = world.scenario();
            model.error(&world.state(i), &sc.agents[i].goal, &mut e[..ns]);
            let u = &out.report.applied[i * m..(i + 1) * m];
            let running: f64 = (0..ns).map(|c| rs.q[c] * e[c] * e[c]).sum::<f64>()
                + (0..m).map(|c| rs.r[c] * u[c] * u[c]).sum::<f64>();
            let mut reward = -running * h;
            let mut terminate = false;
            for k in KINDS {
                let kk = k as usize;
                if out.report.violations[kk][i] {
                    reward -= rs.penalty[kk];
                    terminate |= rs.terminate_kinds[kk];
                    if rs.cost_kinds[kk] {
                        out.costs[i * 5 + kk] = 1.0;
                        out.cost[i] += 1.0;
                    }
                }
            }
            if out.goal_reached[i] && !self.goal_paid[i] {
                self.goal_paid[i] = true;
                reward += rs.goal_bonus;
            }
            if rs.terminate_on_goal {
                if let Some(t0) = settled[i] {
                    terminate |= world.time() - t0 >= rs.settle_time - 1e-9;
                }
            }
            out.reward[i] = reward;
            out.terminated[i] = terminate;
            out.truncated[i] = !terminate && truncate;
            self.done[i] = terminate || truncate;
        }
        Ok(out)
    }
}

/// The margins' kind order in `costs` and `margins` rows.
pub fn kind_names() -> [&'static str; 5] {
    KINDS.map(Kind::name)
}

/// One world and its task.
pub struct Env {
    pub world: World,
    pub task: Task,
}

impl Env {
    pub fn new(scenario: Scenario, settings: TaskSettings) -> Result<Env, ConfigError> {
        let world = World::new(scenario);
        let task = Task::new(settings, &world)?;
        Ok(Env { world, task })
    }
}

/// Outputs of one batched step, arrays of shape (num_envs, n_agents, …) flattened.
#[derive(Clone, Debug, Default)]
pub struct BatchOut {
    pub obs: Vec<f32>,
    pub reward: Vec<f64>,
    pub cost: Vec<f64>,
    pub costs: Vec<f64>,
    pub margins: Vec<f64>,
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
    pub goal_reached: Vec<bool>,
    /// (num_envs,): the episode ended this step and the env was reset.
    pub done: Vec<bool>,
}

/// Many worlds stepped together; an env whose agents are all done is reset at once,
/// keeping its final observation and episode metrics.
pub struct Batch {
    pub envs: Vec<Env>,
    n_agents: usize,
    n_input: usize,
    obs_dim: usize,
    /// (num_envs × n_agents × obs_dim): the last observation of each env's previous episode.
    pub final_obs: Vec<f32>,
    pub final_metrics: Vec<Option<Value>>,
}

impl Batch {
    /// `num_envs` copies of `scenario`; env b's seed sequence starts at `seed + b`.
    pub fn new(scenario: Scenario, settings: TaskSettings, num_envs: usize, seed: u64) -> Result<Batch, ConfigError> {
        if num_envs == 0 {
            return Err(invalid("num_envs", "must be >= 1".into()));
        }
        let first = Env::new(scenario.clone(), settings.clone())?;
        let (n_agents, n_input, obs_dim) =
            (first.world.n_agents(), first.world.n_input(), first.task.obs_dim(&first.world));
        let mut envs = vec![first];
        envs.extend(
            (1..num_envs)
                .into_par_iter()
                .map(|_| Env::new(scenario.clone(), settings.clone()))
                .collect::<Result<Vec<_>, _>>()?,
        );
        let mut b = Batch {
            final_obs: vec![0.0; num_envs * n_agents * obs_dim],
            final_metrics: vec![None; num_envs],
            envs,
            n_agents,
            n_input,
            obs_dim,
        };
        b.reset(Some(seed), None)?;
        Ok(b)
    }

    pub fn num_envs(&self) -> usize {
        self.envs.len()
    }
    pub fn n_agents(&self) -> usize {
        self.n_agents
    }
    pub fn n_input(&self) -> usize {
        self.n_input
    }
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Reset the envs in `indices` (all when `None`). With `seed = Some(s)`, env b's
    /// sequence restarts at s + b; otherwise each takes its next seed. Returns the
    /// observations of all envs (num_envs × n_agents × obs_dim).
    pub fn reset(&mut self, seed: Option<u64>, indices: Option<&[usize]>) -> Result<Vec<f32>, ConfigError> {
        let nb = self.envs.len();
        let mut selected = vec![indices.is_none(); nb];
        if let Some(ix) = indices {
            for &b in ix {
                if b >= nb {
                    return Err(invalid("indices", format!("env index {b} out of range 0..{nb}")));
                }
                selected[b] = true;
            }
        }
        let per = self.n_agents * self.obs_dim;
        let results: Vec<Result<Option<Vec<f32>>, ConfigError>> = self
            .envs
            .par_iter_mut()
            .enumerate()
            .map(|(b, e)| {
                if selected[b] {
                    e.task.reset(&mut e.world, seed.map(|s| s.wrapping_add(b as u64))).map(Some)
                } else {
                    Ok(None)
                }
            })
            .collect();
        let mut obs = vec![0.0f32; nb * per];
        for (b, r) in results.into_iter().enumerate() {
            let o = match r? {
                Some(o) => o,
                None => self.envs[b].task.observe_all(&self.envs[b].world),
            };
            obs[b * per..(b + 1) * per].copy_from_slice(&o);
        }
        Ok(obs)
    }

    /// Step every env with `actions` (num_envs × n_agents × n_input, finite: checked).
    pub fn step(&mut self, actions: &[f64]) -> Result<BatchOut, ActionError> {
        let (nb, n, m) = (self.envs.len(), self.n_agents, self.n_input);
        if actions.len() != nb * n * m {
            return Err(ActionError::Shape { expected: nb * n * m, got: actions.len(), n_agents: n, n_input: m });
        }
        if let Some(k) = actions.iter().position(|x| !x.is_finite()) {
            return Err(ActionError::NonFinite { agent: (k / m) % n, component: k % m, value: actions[k] });
        }
        type One = Result<(StepOut, Option<(Vec<f32>, Value)>), String>;
        let results: Vec<One> = self
            .envs
            .par_iter_mut()
            .zip(actions.par_chunks(n * m))
            .map(|(e, a)| {
                let mut out = e.task.step(&mut e.world, a).map_err(|x| x.to_string())?;
                let mut fin = None;
                if e.task.all_done() {
                    let metrics = e.world.episode_metrics();
                    let reset_obs = e.task.reset(&mut e.world, None).map_err(|x| x.to_string())?;
                    fin = Some((std::mem::replace(&mut out.obs, reset_obs), metrics));
                }
                Ok((out, fin))
            })
            .collect();
        let d = self.obs_dim;
        let mut o = BatchOut {
            obs: Vec::with_capacity(nb * n * d),
            reward: Vec::with_capacity(nb * n),
            cost: Vec::with_capacity(nb * n),
            costs: Vec::with_capacity(nb * n * 5),
            margins: Vec::with_capacity(nb * n * 5),
            terminated: Vec::with_capacity(nb * n),
            truncated: Vec::with_capacity(nb * n),
            goal_reached: Vec::with_capacity(nb * n),
            done: Vec::with_capacity(nb),
        };
        for (b, r) in results.into_iter().enumerate() {
            // Errors here are resets of randomised scenarios that the generator could
            // not satisfy; reported as a shape-free action error would hide them, so panic
            // (the binding turns it into InternalError with the message).
            let (out, fin) = r.unwrap_or_else(|msg| panic!("env {b}: {msg}"));
            o.obs.extend_from_slice(&out.obs);
            o.reward.extend_from_slice(&out.reward);
            o.cost.extend_from_slice(&out.cost);
            o.costs.extend_from_slice(&out.costs);
            o.margins.extend_from_slice(&out.margins);
            o.terminated.extend_from_slice(&out.terminated);
            o.truncated.extend_from_slice(&out.truncated);
            o.goal_reached.extend_from_slice(&out.goal_reached);
            o.done.push(fin.is_some());
            if let Some((final_obs, metrics)) = fin {
                self.final_obs[b * n * d..(b + 1) * n * d].copy_from_slice(&final_obs);
                self.final_metrics[b] = Some(metrics);
            }
        }
        Ok(o)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scenario() -> Scenario {
        Scenario::from_path(concat!(env!("CARGO_MANIFEST_DIR"), "/configs/scenarios/paper_unicycle.json").as_ref())
            .unwrap()
    }

    #[test]
    fn batch_equals_single_envs_bit_for_bit() {
        let settings = TaskSettings { max_cycles: Some(7), ..Default::default() };
        let mut batch = Batch::new(scenario(), settings.clone(), 3, 11).unwrap();
        let mut singles: Vec<Env> = (0..3).map(|_| Env::new(scenario(), settings.clone()).unwrap()).collect();
        for (b, e) in singles.iter_mut().enumerate() {
            e.task.reset(&mut e.world, Some(11 + b as u64)).unwrap();
        }
        let (n, m) = (batch.n_agents(), batch.n_input());
        let mut rng = Rng::new(5);
        for step in 0..16 {
            let actions: Vec<f64> = (0..3 * n * m).map(|_| rng.range(-3.0, 3.0)).collect();
            let bo = batch.step(&actions).unwrap();
            let per = n * batch.obs_dim();
            for (b, e) in singles.iter_mut().enumerate() {
                let so = e.task.step(&mut e.world, &actions[b * n * m..(b + 1) * n * m]).unwrap();
                assert_eq!(&bo.reward[b * n..(b + 1) * n], &so.reward[..], "step {step} env {b}");
                if e.task.all_done() {
                    assert!(bo.done[b]);
                    assert_eq!(&batch.final_obs[b * per..(b + 1) * per], &so.obs[..]);
                    let o = e.task.reset(&mut e.world, None).unwrap();
                    assert_eq!(&bo.obs[b * per..(b + 1) * per], &o[..]);
                } else {
                    assert!(!bo.done[b]);
                    assert_eq!(&bo.obs[b * per..(b + 1) * per], &so.obs[..]);
                }
            }
        }
    }

    #[test]
    fn randomised_resets_are_seeded() {
        let settings: TaskSettings = TaskSettings::from_json_str(r#"{"randomize": {"n_obstacles": 2}}"#).unwrap();
        let mut a = Env::new(scenario(), settings.clone()).unwrap();
        let mut b = Env::new(scenario(), settings).unwrap();
        let oa = a.task.reset(&mut a.world, Some(3)).unwrap();
        let ob = b.task.reset(&mut b.world, Some(3)).unwrap();
        assert_eq!(oa, ob);
        assert_eq!(a.world.scenario(), b.world.scenario());
        assert_ne!(a.world.scenario().agents[0].initial, scenario().agents[0].initial);
        let first = a.world.scenario().clone();
        a.task.reset(&mut a.world, None).unwrap();
        assert_ne!(&first, a.world.scenario());
    }

    #[test]
    fn unknown_settings_are_rejected_by_name() {
        let e = TaskSettings::from_json_str(r#"{"max_cycle": 3}"#).unwrap_err().to_string();
        assert!(e.contains("max_cycle"), "{e}");
        let s = TaskSettings::from_json_str(r#"{"terminate_on_violation": ["colision"]}"#).unwrap();
        let w = World::new(scenario());
        assert!(Task::new(s, &w).unwrap_err().to_string().contains("colision"));
    }
}
