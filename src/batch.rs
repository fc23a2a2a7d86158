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

use std::sync::Arc;

use rayon::prelude::*;
use serde::Deserialize;
use serde_json::Value;

use crate::config::random::{random_scenario, RandomRanges};
use crate::config::{ConfigError, ConfigIssue, Scenario};
use crate::dynamics::MAX_STATE;
use crate::observation::{ObservationSpec, Observer};
use crate::rng::Rng;
use crate::safety::{Kind, KINDS};
use crate::world::{ActionError, EpisodeRecord, LocalView, StepReport, World};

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

impl StepOut {
    fn empty() -> StepOut {
        StepOut {
            obs: Vec::new(),
            reward: Vec::new(),
            cost: Vec::new(),
            costs: Vec::new(),
            margins: Vec::new(),
            terminated: Vec::new(),
            truncated: Vec::new(),
            goal_reached: Vec::new(),
            report: StepReport::empty(),
        }
    }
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
    /// The last step's outputs (buffers reused from step to step).
    out: StepOut,
    /// Scratch local view for the observations.
    view: Option<LocalView>,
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
            out: StepOut::empty(),
            view: None,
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

    /// Observations of every agent into `out` (n_agents × obs_dim), reusing a scratch view.
    fn observe_into(observer: &Observer, view: &mut Option<LocalView>, world: &World, out: &mut Vec<f32>) {
        let d = observer.dim(world);
        out.clear();
        out.resize(world.n_agents() * d, 0.0);
        for (i, o) in out.chunks_mut(d).enumerate() {
            match view {
                Some(v) => world.local_view_into(i, v),
                None => *view = Some(world.local_view(i)),
            }
            observer.observe_view(world, view.as_ref().expect("view set above"), o);
        }
    }

    /// The outputs of the last [`Task::step_in_place`] (or [`Task::step`]).
    pub fn last_out(&self) -> &StepOut {
        &self.out
    }

    /// One control step. Agents already done get zero input, zero reward and zero cost.
    pub fn step(&mut self, world: &mut World, actions: &[f64]) -> Result<StepOut, ActionError> {
        self.step_in_place(world, actions).cloned()
    }

    /// [`Task::step`] into the task's own output buffers (no allocation once sized).
    pub fn step_in_place(&mut self, world: &mut World, actions: &[f64]) -> Result<&StepOut, ActionError> {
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
        world.step_into(&self.scratch, &mut self.out.report)?;
        self.observer.after_step(world, &self.out.report.applied);
        let rs = &self.resolved;
        let h = world.scenario().timing.control_period;
        let settled = world.settled_since();
        let out = &mut self.out;
        Self::observe_into(&self.observer, &mut self.view, world, &mut out.obs);
        fn fill<T: Copy>(v: &mut Vec<T>, n: usize, x: T) {
            v.clear();
            v.resize(n, x);
        }
        fill(&mut out.reward, n, 0.0);
        fill(&mut out.cost, n, 0.0);
        fill(&mut out.costs, n * 5, 0.0);
        fill(&mut out.margins, n * 5, 0.0);
        fill(&mut out.terminated, n, false);
        fill(&mut out.truncated, n, false);
        out.goal_reached.clear();
        out.goal_reached.extend(settled.iter().map(Option::is_some));
        let model = world.model();
        let mut z = [0.0; MAX_STATE];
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
            world.state_into_slice(i, &mut z[..ns]);
            model.error(&z[..ns], &sc.agents[i].goal, &mut e[..ns]);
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
        Ok(&self.out)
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
    /// Each env's previous episode's metrics record (`to_json` gives the metrics).
    pub final_metrics: Vec<Option<Arc<EpisodeRecord>>>,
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
        let d = self.obs_dim;
        let mut o = BatchOut {
            obs: vec![0.0; nb * n * d],
            reward: vec![0.0; nb * n],
            cost: vec![0.0; nb * n],
            costs: vec![0.0; nb * n * 5],
            margins: vec![0.0; nb * n * 5],
            terminated: vec![false; nb * n],
            truncated: vec![false; nb * n],
            goal_reached: vec![false; nb * n],
            done: vec![false; nb],
        };
        // Each env writes its rows of the outputs where it runs (one rayon task per chunk
        // of envs, so that small worlds are not dominated by task overhead).
        let rows = Rows {
            obs: o.obs.chunks_mut(n * d),
            reward: o.reward.chunks_mut(n),
            cost: o.cost.chunks_mut(n),
            costs: o.costs.chunks_mut(n * 5),
            margins: o.margins.chunks_mut(n * 5),
            terminated: o.terminated.chunks_mut(n),
            truncated: o.truncated.chunks_mut(n),
            goal_reached: o.goal_reached.chunks_mut(n),
            done: o.done.iter_mut(),
            final_obs: self.final_obs.chunks_mut(n * d),
            final_metrics: self.final_metrics.iter_mut(),
        };
        let jobs: Vec<_> = self.envs.iter_mut().zip(actions.chunks(n * m)).zip(rows).collect();
        let results: Vec<Result<(), String>> = jobs
            .into_par_iter()
            .with_min_len(ENVS_PER_TASK)
            .map(|((e, a), r)| {
                let out = e.task.step_in_place(&mut e.world, a).map_err(|x| x.to_string())?;
                r.obs.copy_from_slice(&out.obs);
                r.reward.copy_from_slice(&out.reward);
                r.cost.copy_from_slice(&out.cost);
                r.costs.copy_from_slice(&out.costs);
                r.margins.copy_from_slice(&out.margins);
                r.terminated.copy_from_slice(&out.terminated);
                r.truncated.copy_from_slice(&out.truncated);
                r.goal_reached.copy_from_slice(&out.goal_reached);
                if e.task.all_done() {
                    *r.final_metrics = Some(Arc::new(e.world.take_episode()));
                    r.final_obs.copy_from_slice(r.obs);
                    let reset_obs = e.task.reset(&mut e.world, None).map_err(|x| x.to_string())?;
                    r.obs.copy_from_slice(&reset_obs);
                    *r.done = true;
                }
                Ok(())
            })
            .collect();
        for (b, r) in results.into_iter().enumerate() {
            // Errors here are resets of randomised scenarios that the generator could
            // not satisfy; reported as a shape-free action error would hide them, so panic
            // (the binding turns it into InternalError with the message).
            r.unwrap_or_else(|msg| panic!("env {b}: {msg}"));
        }
        Ok(o)
    }
}

/// Envs per rayon task in [`Batch::step`].
const ENVS_PER_TASK: usize = 8;

/// One env's rows of a batched step's outputs, as iterators over all envs' rows.
struct Rows<'a> {
    obs: std::slice::ChunksMut<'a, f32>,
    reward: std::slice::ChunksMut<'a, f64>,
    cost: std::slice::ChunksMut<'a, f64>,
    costs: std::slice::ChunksMut<'a, f64>,
    margins: std::slice::ChunksMut<'a, f64>,
    terminated: std::slice::ChunksMut<'a, bool>,
    truncated: std::slice::ChunksMut<'a, bool>,
    goal_reached: std::slice::ChunksMut<'a, bool>,
    done: std::slice::IterMut<'a, bool>,
    final_obs: std::slice::ChunksMut<'a, f32>,
    final_metrics: std::slice::IterMut<'a, Option<Arc<EpisodeRecord>>>,
}

struct Row<'a> {
    obs: &'a mut [f32],
    reward: &'a mut [f64],
    cost: &'a mut [f64],
    costs: &'a mut [f64],
    margins: &'a mut [f64],
    terminated: &'a mut [bool],
    truncated: &'a mut [bool],
    goal_reached: &'a mut [bool],
    done: &'a mut bool,
    final_obs: &'a mut [f32],
    final_metrics: &'a mut Option<Arc<EpisodeRecord>>,
}

impl<'a> Iterator for Rows<'a> {
    type Item = Row<'a>;
    fn next(&mut self) -> Option<Row<'a>> {
        Some(Row {
            obs: self.obs.next()?,
            reward: self.reward.next()?,
            cost: self.cost.next()?,
            costs: self.costs.next()?,
            margins: self.margins.next()?,
            terminated: self.terminated.next()?,
            truncated: self.truncated.next()?,
            goal_reached: self.goal_reached.next()?,
            done: self.done.next()?,
            final_obs: self.final_obs.next()?,
            final_metrics: self.final_metrics.next()?,
        })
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
