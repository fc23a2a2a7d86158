//! The non-physics state of an episode ([`Task`]): observations, rewards, costs,
//! terminations, the episode seed sequence and scenario randomisation.

use crate::config::perturb::perturb_starts;
use crate::config::random::random_scenario;
use crate::config::{ConfigError, Scenario};
use crate::rng::Rng;
use crate::safety::KINDS;
use crate::world::{ActionError, StepReport, World};

use super::observation::{ObservationSpec, ObserveScratch, Observer};
use super::settings::{Resolved, TaskSettings};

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

/// The stream of [`Rng::derive`] that seeds an episode's start perturbation.
const START_PERTURBATION_STREAM: u64 = 0x57A7;

/// The non-physics state of an episode.
#[derive(Clone, Debug)]
pub struct Task {
    settings: TaskSettings,
    resolved: Resolved,
    pub observer: Observer,
    /// The scenario whose starts are perturbed (set with a start perturbation and no
    /// randomisation).
    base: Option<Box<Scenario>>,
    base_seed: u64,
    episode: u64,
    started: bool,
    /// Terminated or truncated agents (they receive zero input until the next reset).
    done: Vec<bool>,
    goal_paid: Vec<bool>,
    scratch: Vec<f64>,
    /// The last step's outputs (buffers reused from step to step).
    out: StepOut,
    /// Scratch of the observations' candidate agents and orderings.
    order: ObserveScratch,
}

impl Task {
    /// Hint this task's and its world's fields into cache, reading nothing: the first
    /// stage of [`crate::prefetch`].
    pub fn prefetch_fields(&self, world: &World) {
        crate::prefetch::value(self);
        world.prefetch_fields();
    }

    /// Hint the blocks a [`Task::step_rows`] of this task and its world reads into cache:
    /// the second stage of [`crate::prefetch`], best issued a while after
    /// [`Task::prefetch_fields`].
    pub fn prefetch(&self, world: &World) {
        use crate::prefetch::slice;
        slice(&self.done);
        slice(&self.goal_paid);
        slice(&self.scratch);
        // a batch steps with `step_rows`, which writes its rows, not `out`'s: the report only
        let r = &self.out.report;
        slice(&r.applied);
        slice(&r.saturated);
        slice(r.margins.per_agent.as_slice());
        slice(r.violations.as_slice());
        slice(r.violations_tight.as_slice());
        slice(r.in_contact.as_slice());
        self.order.prefetch();
        self.observer.prefetch();
        world.prefetch();
    }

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
            base: (resolved.start_perturbation.is_some() && resolved.randomize.is_none()).then(|| Box::new(sc.clone())),
            base_seed: sc.seed,
            episode: 0,
            started: false,
            done: vec![false; n],
            goal_paid: vec![false; n],
            scratch: vec![0.0; n * world.n_input()],
            out: StepOut::empty(),
            order: ObserveScratch::default(),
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
    /// True when each episode may run on another scenario than the last (randomisation
    /// or start perturbation): the world is rebuilt at reset.
    pub fn varies_scenario(&self) -> bool {
        self.resolved.randomize.is_some() || self.resolved.start_perturbation.is_some()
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

    /// The seed of the episode that `reset(seed)` would start, without starting it.
    pub fn peek_seed(&self, seed: Option<u64>) -> u64 {
        match seed {
            Some(s) => s,
            None if !self.started => self.base_seed,
            None => Rng::derive(self.base_seed, self.episode + 1).next_u64(),
        }
    }

    /// The scenario of an episode of `n_agents` agents with seed `s` under randomisation
    /// and/or start perturbation (None without either); pure, so it can be generated
    /// ahead of the reset.
    pub fn episode_scenario(&self, n_agents: usize, s: u64) -> Option<Result<Scenario, ConfigError>> {
        let random = self
            .resolved
            .randomize
            .as_ref()
            .map(|(n_obstacles, ranges)| random_scenario(n_agents, *n_obstacles, s, ranges));
        let Some(p) = &self.resolved.start_perturbation else {
            return random;
        };
        // its own stream, so the generator's draws do not depend on the perturbation
        let seed = Rng::derive(s, START_PERTURBATION_STREAM).next_u64();
        Some(match random {
            Some(r) => r.and_then(|sc| perturb_starts(&sc, seed, p)),
            None => perturb_starts(self.base.as_deref().expect("kept when perturbing without randomisation"), seed, p),
        })
    }

    /// Start an episode; with randomisation on, `world` is rebuilt on a fresh scenario.
    /// Returns the initial observations (n_agents × obs_dim). On error (the generator
    /// found no scenario) the task and the world are unchanged.
    pub fn reset(&mut self, world: &mut World, seed: Option<u64>) -> Result<Vec<f32>, ConfigError> {
        let scenario = self.episode_scenario(world.n_agents(), self.peek_seed(seed)).transpose()?;
        Ok(self.reset_on(world, seed, scenario))
    }

    /// [`Task::reset`] with the episode's scenario already generated: `scenario` is what
    /// [`Task::episode_scenario`] gave for `peek_seed(seed)` (None without randomisation).
    pub fn reset_on(&mut self, world: &mut World, seed: Option<u64>, scenario: Option<Scenario>) -> Vec<f32> {
        let s = self.next_seed(seed);
        if let Some(sc) = scenario {
            *world = World::new(sc);
        }
        world.reset(Some(s));
        self.observer.reset(world);
        self.done.iter_mut().for_each(|d| *d = false);
        self.goal_paid.iter_mut().for_each(|d| *d = false);
        self.observe_all(world)
    }

    pub fn observe_all(&self, world: &World) -> Vec<f32> {
        let d = self.obs_dim(world);
        let mut out = vec![0.0f32; world.n_agents() * d];
        let mut scratch = ObserveScratch::default();
        for (i, o) in out.chunks_mut(d).enumerate() {
            self.observer.observe_world_with(world, i, o, &mut scratch);
        }
        out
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
        let (n, d) = (world.n_agents(), self.observer.dim(world));
        let out = &mut self.out;
        fn sized<T: Copy>(v: &mut Vec<T>, len: usize, x: T) -> Vec<T> {
            let mut v = std::mem::take(v);
            v.resize(len, x);
            v
        }
        // every row is overwritten whole (observe_view_with zeroes it first, `step_rows`
        // fills the others): only a change of size needs new elements
        let (mut obs, mut reward, mut cost, mut costs, mut margins) = (
            sized(&mut out.obs, n * d, 0.0),
            sized(&mut out.reward, n, 0.0),
            sized(&mut out.cost, n, 0.0),
            sized(&mut out.costs, n * 5, 0.0),
            sized(&mut out.margins, n * 5, 0.0),
        );
        let (mut terminated, mut truncated, mut goal_reached) = (
            sized(&mut out.terminated, n, false),
            sized(&mut out.truncated, n, false),
            sized(&mut out.goal_reached, n, false),
        );
        let r = self.step_rows(
            world,
            actions,
            StepRows {
                obs: &mut obs,
                reward: &mut reward,
                cost: &mut cost,
                costs: &mut costs,
                margins: &mut margins,
                terminated: &mut terminated,
                truncated: &mut truncated,
                goal_reached: &mut goal_reached,
            },
        );
        let out = &mut self.out;
        (out.obs, out.reward, out.cost, out.costs, out.margins) = (obs, reward, cost, costs, margins);
        (out.terminated, out.truncated, out.goal_reached) = (terminated, truncated, goal_reached);
        r.map(|()| &self.out)
    }

    /// One control step writing its per-agent outputs into `rows` (a batch's rows of its
    /// output arrays: one copy fewer than stepping in place and copying). The step's
    /// report is the task's own ([`Task::last_out`]`.report`), but the other fields of
    /// `last_out` keep the values of the last [`Task::step_in_place`]. On an error nothing
    /// is written to `rows`.
    pub fn step_rows(&mut self, world: &mut World, actions: &[f64], rows: StepRows<'_>) -> Result<(), ActionError> {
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
        let d = self.observer.dim(world);
        let report = &self.out.report;
        let StepRows { obs, reward, cost, costs, margins, terminated, truncated, goal_reached } = rows;
        assert!(
            obs.len() == n * d
                && [reward.len(), cost.len(), terminated.len(), truncated.len(), goal_reached.len()] == [n; 5],
            "step rows sized for {n} agents and observations of {d}"
        );
        assert!(costs.len() == n * 5 && margins.len() == n * 5, "step rows sized for {n} agents");
        reward.fill(0.0);
        cost.fill(0.0);
        costs.fill(0.0);
        terminated.fill(false);
        truncated.fill(false);
        for (g, s) in goal_reached.iter_mut().zip(settled) {
            *g = s.is_some();
        }
        let truncate = world.step_count() >= rs.max_cycles;
        // one pass over the agents: agent i's observation, then its reward (what both
        // read of agent i is still in cache)
        for i in 0..n {
            self.observer.observe_world_with(world, i, &mut obs[i * d..(i + 1) * d], &mut self.order);
            for k in KINDS {
                margins[i * 5 + k as usize] = report.margins.get(k, i);
            }
            if self.done[i] {
                continue;
            }
            // the goal error the world judged the goal status on (the same z and z_des)
            let e = world.goal_error(i);
            let u = &report.applied[i * m..(i + 1) * m];
            let running: f64 = (0..ns).map(|c| rs.q[c] * e[c] * e[c]).sum::<f64>()
                + (0..m).map(|c| rs.r[c] * u[c] * u[c]).sum::<f64>();
            let mut r = -running * h;
            let mut terminate = false;
            for k in KINDS {
                let kk = k as usize;
                if report.violations[kk][i] {
                    r -= rs.penalty[kk];
                    terminate |= rs.terminate_kinds[kk];
                    if rs.cost_kinds[kk] {
                        costs[i * 5 + kk] = 1.0;
                        cost[i] += 1.0;
                    }
                }
            }
            if goal_reached[i] && !self.goal_paid[i] {
                self.goal_paid[i] = true;
                r += rs.goal_bonus;
            }
            if rs.terminate_on_goal {
                if let Some(t0) = settled[i] {
                    terminate |= world.time() - t0 >= rs.settle_time - 1e-9;
                }
            }
            reward[i] = r;
            terminated[i] = terminate;
            truncated[i] = !terminate && truncate;
            self.done[i] = terminate || truncate;
        }
        Ok(())
    }
}

/// Where [`Task::step_rows`] writes one step's per-agent outputs (the fields of
/// [`StepOut`] without the report), each sized for the world's agents.
pub struct StepRows<'a> {
    /// n_agents × obs_dim.
    pub obs: &'a mut [f32],
    pub reward: &'a mut [f64],
    pub cost: &'a mut [f64],
    /// n_agents × 5.
    pub costs: &'a mut [f64],
    /// n_agents × 5.
    pub margins: &'a mut [f64],
    pub terminated: &'a mut [bool],
    pub truncated: &'a mut [bool],
    pub goal_reached: &'a mut [bool],
}

#[cfg(test)]
mod tests {
    use crate::task::{paper_scenario, Env, TaskSettings};

    #[test]
    fn step_rows_writes_what_step_in_place_gives_and_nothing_on_a_refused_action() {
        let mut a = Env::new(paper_scenario(), TaskSettings::default()).unwrap();
        let mut b = Env::new(paper_scenario(), TaskSettings::default()).unwrap();
        a.task.reset(&mut a.world, Some(4)).unwrap();
        b.task.reset(&mut b.world, Some(4)).unwrap();
        let (n, d) = (a.world.n_agents(), a.task.obs_dim(&a.world));
        let (mut obs, mut reward, mut cost, mut costs, mut margins) =
            (vec![7.0f32; n * d], vec![7.0; n], vec![7.0; n], vec![7.0; n * 5], vec![7.0; n * 5]);
        let (mut terminated, mut truncated, mut goal) = (vec![true; n], vec![true; n], vec![true; n]);
        macro_rules! rows {
            () => {
                super::StepRows {
                    obs: &mut obs,
                    reward: &mut reward,
                    cost: &mut cost,
                    costs: &mut costs,
                    margins: &mut margins,
                    terminated: &mut terminated,
                    truncated: &mut truncated,
                    goal_reached: &mut goal,
                }
            };
        }
        assert!(a.task.step_rows(&mut a.world, &[0.0; 3], rows!()).is_err());
        assert!(obs.iter().all(|&x| x == 7.0) && reward.iter().all(|&x| x == 7.0) && terminated.iter().all(|&x| x));
        for k in 0..5 {
            let u: Vec<f64> = (0..2 * n).map(|c| ((c + k) % 3) as f64 - 1.0).collect();
            a.task.step_rows(&mut a.world, &u, rows!()).unwrap();
            let o = b.task.step_in_place(&mut b.world, &u).unwrap();
            assert_eq!((&obs, &reward, &cost, &costs, &margins), (&o.obs, &o.reward, &o.cost, &o.costs, &o.margins));
            assert_eq!((&terminated, &truncated, &goal), (&o.terminated, &o.truncated, &o.goal_reached));
        }
    }

    #[test]
    fn randomised_resets_are_seeded() {
        let settings: TaskSettings = TaskSettings::from_json_str(r#"{"randomize": {"n_obstacles": 2}}"#).unwrap();
        let mut a = Env::new(paper_scenario(), settings.clone()).unwrap();
        let mut b = Env::new(paper_scenario(), settings).unwrap();
        let oa = a.task.reset(&mut a.world, Some(3)).unwrap();
        let ob = b.task.reset(&mut b.world, Some(3)).unwrap();
        assert_eq!(oa, ob);
        assert_eq!(a.world.scenario(), b.world.scenario());
        assert_ne!(a.world.scenario().agents[0].initial, paper_scenario().agents[0].initial);
        let first = a.world.scenario().clone();
        a.task.reset(&mut a.world, None).unwrap();
        assert_ne!(&first, a.world.scenario());
    }
}
