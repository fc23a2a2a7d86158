//! Many worlds stepped together (rayon), each an [`Env`] (a world and its task), with
//! automatic resets that keep each env's final observation and episode record.
//!
//! Resets are transactional. With randomisation, each env holds the scenario of its next
//! episode, generated when its current episode starts; a step whose auto-resets would need
//! one the generator could not find is refused before any env moves, and a reset that
//! cannot generate a selected env's scenario changes no env.

use std::sync::Arc;

use rayon::prelude::*;

use crate::config::{ConfigError, ConfigIssue, Scenario};
use crate::interrupt;
use crate::world::{ActionError, EpisodeRecord, World};

use super::settings::{invalid, TaskSettings};
use super::task::{StepRows, Task};

/// One world and its task.
pub struct Env {
    pub world: World,
    pub task: Task,
    /// With randomisation: (seed, scenario or the generator's error) of the episode that
    /// the next `reset(None)` starts; None until the first reset, and without randomisation.
    next: Option<(u64, Result<Scenario, ConfigError>)>,
}

impl Env {
    pub fn new(scenario: Scenario, settings: TaskSettings) -> Result<Env, ConfigError> {
        let world = World::new(scenario);
        let task = Task::new(settings, &world)?;
        Ok(Env { world, task, next: None })
    }

    /// The scenario of the episode `reset(seed)` starts: the one generated ahead for
    /// `reset(None)`, else generated now. Changes nothing.
    fn start(&self, seed: Option<u64>) -> Result<Start, ConfigError> {
        let s = self.task.peek_seed(seed);
        match &self.next {
            Some((ns, Ok(_))) if seed.is_none() && *ns == s => Ok(Start::Ahead),
            Some((ns, Err(e))) if seed.is_none() && *ns == s => Err(e.clone()),
            _ => Ok(Start::Now(self.task.episode_scenario(self.world.n_agents(), s).transpose()?.map(Box::new))),
        }
    }

    /// Start the episode that `start(seed)` prepared, and generate the next one's scenario.
    fn reset_with(&mut self, seed: Option<u64>, start: Start) -> Vec<f32> {
        let scenario = match start {
            Start::Ahead => self.next.take().and_then(|(_, r)| r.ok()),
            Start::Now(sc) => sc.map(|b| *b),
        };
        let obs = self.task.reset_on(&mut self.world, seed, scenario);
        let s = self.task.peek_seed(None);
        self.next = self.task.episode_scenario(self.world.n_agents(), s).map(|r| (s, r));
        obs
    }

    /// The generator's error for this env's next episode, if it found no scenario.
    fn next_error(&self) -> Option<(u64, &ConfigError)> {
        match &self.next {
            Some((s, Err(e))) => Some((*s, e)),
            _ => None,
        }
    }
}

/// Where the scenario of an episode about to start comes from.
enum Start {
    /// `Env::next`, generated when the previous episode started.
    Ahead,
    /// Generated for this reset (None without randomisation).
    Now(Option<Box<Scenario>>),
}

/// `e` with every issue's message prefixed by `prefix`.
fn prefixed(prefix: &str, e: &ConfigError) -> ConfigError {
    ConfigError::Invalid(
        e.issues()
            .into_iter()
            .map(|i| ConfigIssue { path: i.path, message: format!("{prefix}{}", i.message) })
            .collect(),
    )
}

/// Why a batched step was refused; every env is then as before the call, except after
/// [`BatchError::Env`].
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum BatchError {
    #[error(transparent)]
    Action(#[from] ActionError),
    /// An env's next episode has no scenario (randomisation): its auto-reset could not run.
    #[error(transparent)]
    NextEpisode(ConfigError),
    /// An env's world refused its step after others had stepped (not an up-front check):
    /// the batch is half-stepped and must be reset.
    #[error("env {env}: {error}")]
    Env { env: usize, error: ActionError },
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
        let bytes = num_envs as f64 * scenario.memory_estimate().0;
        let limit = crate::config::limits::MEMORY_LIMIT_BYTES;
        if bytes > limit as f64 {
            let (per_world, gib) = (scenario.memory_estimate().0, crate::config::limits::gib);
            return Err(invalid(
                "num_envs",
                format!(
                    "{num_envs} worlds of about {} each would hold {}, above the limit of {} (config::limits::MEMORY_LIMIT_BYTES)",
                    gib(per_world),
                    gib(bytes),
                    gib(limit as f64)
                ),
            ));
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
    /// observations of all envs (num_envs × n_agents × obs_dim). On error (an index out of
    /// range, or no scenario for a selected env's episode) no env is changed.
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
        let seed_of = |b: usize| seed.map(|s| s.wrapping_add(b as u64));
        // Every scenario first (changing nothing), then the resets, which cannot fail.
        let starts: Vec<Option<Start>> = interrupt::parallel(|| {
            let tok = interrupt::token();
            self.envs
                .par_iter()
                .enumerate()
                .map(|(b, e)| {
                    if !selected[b] {
                        return Ok(None);
                    }
                    tok.enter(|| e.start(seed_of(b))).map(Some).map_err(|x| {
                        prefixed(&format!("env {b} (episode seed {}): ", e.task.peek_seed(seed_of(b))), &x)
                    })
                })
                .collect::<Result<_, _>>()
        })?;
        let per = self.n_agents * self.obs_dim;
        let results: Vec<Option<Vec<f32>>> = interrupt::parallel(|| {
            let tok = interrupt::token();
            self.envs
                .par_iter_mut()
                .zip(starts)
                .enumerate()
                .map(|(b, (e, st))| st.map(|st| tok.enter(|| e.reset_with(seed_of(b), st))))
                .collect()
        });
        let mut obs = vec![0.0f32; nb * per];
        for (b, r) in results.into_iter().enumerate() {
            let o = match r {
                Some(o) => o,
                None => self.envs[b].task.observe_all(&self.envs[b].world),
            };
            obs[b * per..(b + 1) * per].copy_from_slice(&o);
        }
        Ok(obs)
    }

    /// Step every env with `actions` (num_envs × n_agents × n_input, finite: checked).
    /// Refused, with every env as before the call, on bad actions or while an env's next
    /// episode has no scenario (randomisation; reset that env with another seed).
    pub fn step(&mut self, actions: &[f64]) -> Result<BatchOut, BatchError> {
        let (nb, n, m) = (self.envs.len(), self.n_agents, self.n_input);
        if actions.len() != nb * n * m {
            return Err(ActionError::Shape { expected: nb * n * m, got: actions.len(), n_agents: n, n_input: m }.into());
        }
        if let Some(k) = actions.iter().position(|x| !x.is_finite()) {
            return Err(ActionError::NonFinite { agent: (k / m) % n, component: k % m, value: actions[k] }.into());
        }
        if let Some((b, (s, e))) = self.envs.iter().enumerate().find_map(|(b, e)| Some((b, e.next_error()?))) {
            let prefix = format!(
                "env {b}: no scenario for its next episode (seed {s}), which its automatic reset needs, so no env was stepped; reset env {b} with another seed (reset(seed, indices=[{b}])): "
            );
            return Err(BatchError::NextEpisode(prefixed(&prefix, e)));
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
        let mut jobs: Vec<_> = self.envs.iter_mut().zip(actions.chunks(n * m)).zip(rows).map(Some).collect();
        let results: Vec<Result<(), ActionError>> = interrupt::parallel(|| {
            let tok = interrupt::token();
            let per_task = (nb / (4 * rayon::current_num_threads())).clamp(MIN_ENVS_PER_TASK, MAX_ENVS_PER_TASK);
            jobs.par_chunks_mut(per_task)
                .flat_map_iter(|chunk| {
                    let mut done = Vec::with_capacity(chunk.len());
                    for k in 0..chunk.len() {
                        // The memory of the envs after this one is fetched while it steps:
                        // the fields two envs ahead, then the blocks they point to one env
                        // ahead (their headers are in cache by then).
                        if let Some(((e2, _), _)) = chunk.get(k + 2).and_then(|j| j.as_ref()) {
                            e2.task.prefetch_fields(&e2.world);
                        }
                        if let Some(((e1, _), _)) = chunk.get(k + 1).and_then(|j| j.as_ref()) {
                            e1.task.prefetch(&e1.world);
                        }
                        let ((e, a), r) = chunk[k].take().expect("each job runs once");
                        done.push(tok.enter(|| step_env(e, a, r)));
                    }
                    done
                })
                .collect()
        });
        for (env, r) in results.into_iter().enumerate() {
            r.map_err(|error| BatchError::Env { env, error })?;
        }
        Ok(o)
    }
}

/// One env's step in [`Batch::step`], writing its rows (and resetting it when done).
fn step_env(e: &mut Env, a: &[f64], r: Row<'_>) -> Result<(), ActionError> {
    let rows = StepRows {
        obs: &mut *r.obs,
        reward: r.reward,
        cost: r.cost,
        costs: r.costs,
        margins: r.margins,
        terminated: r.terminated,
        truncated: r.truncated,
        goal_reached: r.goal_reached,
    };
    e.task.step_rows(&mut e.world, a, rows)?;
    if e.task.all_done() {
        // Checked before the step: the next episode's scenario exists, so this reset
        // cannot fail (an error here is a broken invariant).
        let start = e.start(None).expect("next episode checked before the step");
        *r.final_metrics = Some(Arc::new(e.world.take_episode()));
        r.final_obs.copy_from_slice(r.obs);
        let reset_obs = e.reset_with(None, start);
        r.obs.copy_from_slice(&reset_obs);
        *r.done = true;
    }
    Ok(())
}

/// Envs per rayon task in [`Batch::step`]: about four tasks per thread, within these
/// bounds (a task steps its envs in turn, prefetching ahead, so longer runs of envs lose
/// fewer prefetches at their starts; shorter ones balance the threads better).
const MIN_ENVS_PER_TASK: usize = 8;
const MAX_ENVS_PER_TASK: usize = 64;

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
    use crate::rng::Rng;
    use crate::task::paper_scenario;

    #[test]
    fn batch_equals_single_envs_bit_for_bit() {
        // 3 envs: one rayon task; 37: several tasks of several envs, each prefetching ahead
        for nb in [3, 37] {
            batch_equals_single_envs(nb);
        }
    }

    #[test]
    fn a_batch_gives_the_same_bits_on_any_number_of_threads() {
        let settings = TaskSettings { max_cycles: Some(5), ..Default::default() };
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let mut batch = Batch::new(paper_scenario(), settings.clone(), 37, 3).unwrap();
                let mut rng = Rng::new(9);
                let mut bits = Vec::new();
                for _ in 0..12 {
                    let actions: Vec<f64> = (0..37 * 6).map(|_| rng.range(-3.0, 3.0)).collect();
                    let o = batch.step(&actions).unwrap();
                    bits.extend(o.obs.iter().map(|x| x.to_bits() as u64));
                    bits.extend(o.reward.iter().chain(&o.cost).chain(&o.margins).map(|x| x.to_bits()));
                    bits.extend(o.done.iter().chain(&o.terminated).map(|&d| d as u64));
                }
                bits
            })
        };
        let one = run(1);
        assert_eq!(one, run(3));
        assert_eq!(one, run(8));
    }

    fn batch_equals_single_envs(nb: usize) {
        let settings = TaskSettings { max_cycles: Some(7), ..Default::default() };
        let mut batch = Batch::new(paper_scenario(), settings.clone(), nb, 11).unwrap();
        let mut singles: Vec<Env> = (0..nb).map(|_| Env::new(paper_scenario(), settings.clone()).unwrap()).collect();
        for (b, e) in singles.iter_mut().enumerate() {
            e.task.reset(&mut e.world, Some(11 + b as u64)).unwrap();
        }
        let (n, m) = (batch.n_agents(), batch.n_input());
        let mut rng = Rng::new(5);
        for step in 0..16 {
            let actions: Vec<f64> = (0..nb * n * m).map(|_| rng.range(-3.0, 3.0)).collect();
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
}
