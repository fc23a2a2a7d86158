//! The decentralised information flow (section 4, Remark after Assumption 4 and Figs.
//! 3–4): who solves when, which plans each agent has when it solves, communication
//! faults, and the bytes each agent receives.
//!
//! - `sequential`: agents solve one after another in the configured order; an agent
//!   receives the plans its predecessors published this step and the previous plans
//!   of the others.
//! - `concurrent`: every agent solves on the previous step's plans (in parallel threads,
//!   rayon); deterministic because nothing solved this step is shared. Each agent's
//!   plan then stays near its previous one (`flow.consistency_bound` δ, on by default
//!   here and in the sequential flow with delayed plans) and the constraints against the
//!   others' one-step-old plans are tightened by δ (by a·δ for plans a steps old: delays,
//!   drops; from two steps on also by how far the plan misses the other's measured
//!   position), in the FHOCP's constraint instances.
//!
//! Each agent receives plans only from the agents in its local view (R_i(t_k) ∪ N_i).
//!
//! With the controller's `shield`, each applied input passes the one-step safety filter
//! on the agent's own view: in the sequential flow right after the agent's solve, knowing
//! the inputs of the predecessors whose plan of this step it received; in the concurrent
//! flow after every solve, knowing none.

use std::collections::VecDeque;

use rayon::prelude::*;
use serde::Serialize;

use super::certificate::design_agent;
use super::config::{Communication, ControllerConfig, FlowMode};
use super::deadlock::DeadlockResolver;
use super::fhocp::ShieldReport;
use super::fhocp::{Capacity, DnmpcController, SolveReport};
use super::formation::FormationReference;
use super::guidance::Guide;
use super::plans::{Plan, PlanInbox};
use super::MpcError;
use crate::cbf::CbfFilter;
use crate::config::Scenario;
use crate::rng::Rng;
use crate::world::{view_capacities, LocalView};

/// Per-step diagnostics of all agents (indexed by agent).
#[derive(Clone, Debug, Serialize)]
pub struct StepDiagnostics {
    pub time: f64,
    pub reports: Vec<SolveReport>,
    /// Plan bytes each agent received this step.
    pub bytes_received: Vec<usize>,
    /// The paper's downstream bandwidth 12 × 32 bit × |R_i| × (T_p/h) × f [bit/s].
    pub paper_bandwidth_bits_per_s: Vec<f64>,
    /// Measured: bytes_received × 8 × f [bit/s].
    pub measured_bandwidth_bits_per_s: Vec<f64>,
    /// Plans dropped by the fault model this step (sender → receiver messages).
    pub dropped_messages: usize,
    /// Per agent: it solved for a deadlock-resolution detour goal this step (all false
    /// with `deadlock.resolution` off).
    pub detour: Vec<bool>,
    /// Per agent: it solved for a guidance goal on the path around its obstacles this
    /// step (all false with `guidance.mode` off).
    pub guided: Vec<bool>,
}

/// The DNMPC of all agents of a scenario: one controller per agent plus the plan
/// exchange between them.
pub struct DnmpcPolicy {
    controllers: Vec<DnmpcController>,
    inboxes: Vec<PlanInbox>,
    history: Vec<VecDeque<Plan>>,
    order: Vec<usize>,
    mode: FlowMode,
    comm: Communication,
    rng: Rng,
    deadlock: Option<DeadlockResolver>,
    guide: Option<Guide>,
    formation: Option<FormationReference>,
    step: u64,
    n_input: usize,
    horizon_ratio: f64,
    frequency: f64,
    /// The one-step safety filter of every applied input (`shield`; None: off).
    shield: Option<CbfFilter>,
}

impl DnmpcPolicy {
    pub fn new(scenario: &Scenario, cfg: &ControllerConfig) -> Result<Self, MpcError> {
        let n_agents = scenario.n_agents();
        let horizon = cfg.check_against(scenario)?;
        let mut controllers = Vec::with_capacity(n_agents);
        let capacity = view_capacities(scenario);
        for i in 0..n_agents {
            let design = design_agent(cfg, scenario, i)?;
            let mut c = DnmpcController::new(cfg, scenario.agents[i].dynamics.clone(), design)?;
            // sized for what agent i can sense, not for N (see `world::view_capacity`)
            c.reserve_for(Capacity {
                others: capacity[i],
                neighbours: scenario.neighbours[i].len(),
                obstacles: scenario.obstacles.len(),
            });
            controllers.push(c);
        }
        // check_against made `order` a permutation of the agents
        let order = match &cfg.flow {
            FlowMode::Sequential { order: Some(o) } => o.clone(),
            _ => (0..n_agents).collect(),
        };
        Ok(DnmpcPolicy {
            controllers,
            inboxes: vec![PlanInbox::new(n_agents); n_agents],
            history: vec![VecDeque::new(); n_agents],
            order,
            mode: cfg.flow.clone(),
            comm: cfg.communication.clone(),
            rng: Rng::derive(cfg.communication.seed, 0xD809),
            deadlock: DeadlockResolver::new(&cfg.deadlock, scenario),
            guide: Guide::new(&cfg.guidance, scenario),
            formation: FormationReference::new(&cfg.formation, scenario),
            step: 0,
            n_input: scenario.agents[0].dynamics.as_dyn().n_input(),
            horizon_ratio: horizon.steps as f64,
            frequency: 1.0 / horizon.sample_period,
            shield: cfg.shield.clone().map(|o| CbfFilter::new(scenario, o)),
        })
    }

    pub fn n_agents(&self) -> usize {
        self.controllers.len()
    }
    pub fn controller(&self, i: usize) -> Option<&DnmpcController> {
        self.controllers.get(i)
    }
    /// The latest plan each agent published.
    pub fn published_plans(&self) -> Vec<Option<&Plan>> {
        self.history.iter().map(|h| h.back()).collect()
    }

    /// Start a new episode: forget optima and plans; reseed the fault draws.
    pub fn reset(&mut self, seed: Option<u64>) {
        self.controllers.iter_mut().for_each(|c| c.reset());
        self.inboxes.iter_mut().for_each(|b| b.clear());
        self.history.iter_mut().for_each(|h| h.clear());
        self.rng = Rng::derive(seed.unwrap_or(self.comm.seed), 0xD809);
        if let Some(d) = &mut self.deadlock {
            d.reset();
        }
        self.step = 0;
    }

    /// Deliver to `receiver` the newest plan of each agent in its view that is at least
    /// `delay_steps` old, unless the message is dropped.
    fn deliver(&mut self, receiver: usize, view: &LocalView, dropped: &mut usize) -> usize {
        let mut bytes = 0;
        for other in &view.sensed {
            let j = other.index;
            if j >= self.history.len() || j == receiver {
                continue;
            }
            if self.comm.drop_probability > 0.0 && self.rng.uniform() < self.comm.drop_probability {
                *dropped += 1;
                continue;
            }
            let limit = self.step.saturating_sub(self.comm.delay_steps as u64);
            if self.comm.delay_steps as u64 > self.step {
                continue;
            }
            if let Some(plan) = self.history[j].iter().rev().find(|p| p.step <= limit) {
                bytes += self.inboxes[receiver].deliver(plan);
            }
        }
        bytes
    }

    fn publish(&mut self, plan: Plan) {
        let keep = self.comm.delay_steps + 2;
        let h = &mut self.history[plan.agent];
        h.push_back(plan);
        while h.len() > keep {
            h.pop_front();
        }
    }

    /// Agent i's input (in `inputs`) through the shield on its own (true) view, knowing
    /// the inputs `known` of others; its report records what the shield did.
    fn shield_input(
        &mut self,
        i: usize,
        view: &LocalView,
        inputs: &mut [f64],
        reports: &mut [Option<SolveReport>],
        known: &[Option<[f64; 2]>],
    ) {
        let Some(shield) = &self.shield else { return };
        let m = self.n_input;
        let u = &mut inputs[i * m..(i + 1) * m];
        let (x, r) = shield.filter_agent_known(view, u, known);
        if r.correction > 0.0 {
            self.controllers[i].set_applied_input(&x);
        }
        u.copy_from_slice(&x);
        if let Some(report) = &mut reports[i] {
            report.shield = Some(ShieldReport {
                status: r.status.name(),
                correction: r.correction,
                one_step_margin: r.one_step_margin,
                safe: r.safe,
                wall_time_s: r.solve_time_s,
            });
        }
    }

    /// One sampling step: every agent solves its FHOCP from its local view; returns the
    /// inputs (n_agents × n_input, row-major) and the diagnostics.
    pub fn act(&mut self, views: &[LocalView]) -> Result<(Vec<f64>, StepDiagnostics), MpcError> {
        let n_agents = self.controllers.len();
        if views.len() != n_agents || views.iter().enumerate().any(|(i, v)| v.agent != i) {
            return Err(MpcError::Flow(format!("expected one local view per agent in index order ({n_agents})")));
        }
        let time = views[0].time;
        self.step = (time * self.frequency).round().max(0.0) as u64;
        let mut bytes = vec![0usize; n_agents];
        let mut dropped = 0usize;
        let mut reports: Vec<Option<SolveReport>> = vec![None; n_agents];
        let mut inputs = vec![0.0; n_agents * self.n_input];
        // Detour goals of the deadlock resolution (none when it is off).
        // Guidance goals first, then the deadlock resolution's detours from those.
        // The formation reference's goals before both (none when it is off).
        let formed: Vec<Option<LocalView>> = match &self.formation {
            Some(f) => views.iter().map(|v| f.view_for(v)).collect(),
            None => Vec::new(),
        };
        let after_formation = |i: usize| formed.get(i).and_then(Option::as_ref).unwrap_or(&views[i]);
        let guided: Vec<Option<LocalView>> = match &self.guide {
            Some(g) => (0..n_agents).map(|i| g.view_for(after_formation(i))).collect(),
            None => Vec::new(),
        };
        let after_guide = |i: usize| guided.get(i).and_then(Option::as_ref).unwrap_or_else(|| after_formation(i));
        let detoured: Vec<Option<LocalView>> = match &mut self.deadlock {
            Some(d) => (0..n_agents).map(|i| d.view_for(after_guide(i))).collect(),
            None => Vec::new(),
        };
        let detour: Vec<bool> = (0..n_agents).map(|i| detoured.get(i).is_some_and(Option::is_some)).collect();
        let guided_flags: Vec<bool> = (0..n_agents).map(|i| guided.get(i).is_some_and(Option::is_some)).collect();
        let view_of = |i: usize| detoured.get(i).and_then(Option::as_ref).unwrap_or_else(|| after_guide(i));
        match self.mode {
            FlowMode::Sequential { .. } => {
                let mut known: Vec<Option<[f64; 2]>> = Vec::new();
                for idx in 0..n_agents {
                    let i = self.order[idx];
                    bytes[i] = self.deliver(i, &views[i], &mut dropped);
                    let out = self.controllers[i].solve(view_of(i), &self.inboxes[i])?;
                    inputs[i * self.n_input..(i + 1) * self.n_input].copy_from_slice(&out.input);
                    reports[i] = Some(out.report);
                    self.publish(out.plan);
                    if self.shield.is_some() {
                        // the inputs of the predecessors whose plan of this step i holds
                        // (sent with the plan; planar models only)
                        known.clear();
                        if self.n_input == 2 {
                            known.resize(n_agents, None);
                            for &j in &self.order[..idx] {
                                if self.inboxes[i].get(j).is_some_and(|p| p.step == self.step) {
                                    let u = &inputs[j * 2..j * 2 + 2];
                                    known[j] = Some([u[0], u[1]]);
                                    bytes[i] += 16;
                                }
                            }
                        }
                        self.shield_input(i, &views[i], &mut inputs, &mut reports, &known);
                    }
                }
            }
            FlowMode::Concurrent => {
                for i in 0..n_agents {
                    bytes[i] = self.deliver(i, &views[i], &mut dropped);
                }
                let inboxes = &self.inboxes;
                let controllers = &mut self.controllers;
                // `parallel` keeps a watched caller polling for Ctrl-C while the pool solves.
                let outs: Vec<_> = crate::interrupt::parallel(|| {
                    let tok = crate::interrupt::token();
                    controllers
                        .par_iter_mut()
                        .enumerate()
                        .map(|(i, c)| tok.enter(|| c.solve(view_of(i), &inboxes[i])))
                        .collect()
                });
                for (i, out) in outs.into_iter().enumerate() {
                    let out = out?;
                    inputs[i * self.n_input..(i + 1) * self.n_input].copy_from_slice(&out.input);
                    reports[i] = Some(out.report);
                    self.publish(out.plan);
                }
            }
        }
        if matches!(self.mode, FlowMode::Concurrent) {
            // nobody knows another's input of this period: every pair is split
            for i in 0..n_agents {
                self.shield_input(i, &views[i], &mut inputs, &mut reports, &[]);
            }
        }
        let paper: Vec<f64> = views
            .iter()
            .map(|v| {
                12.0 * 32.0
                    * v.sensed.iter().filter(|s| s.in_range).count() as f64
                    * self.horizon_ratio
                    * self.frequency
            })
            .collect();
        let measured = bytes.iter().map(|b| *b as f64 * 8.0 * self.frequency).collect();
        let diag = StepDiagnostics {
            time,
            reports: reports.into_iter().flatten().collect(),
            bytes_received: bytes,
            paper_bandwidth_bits_per_s: paper,
            measured_bandwidth_bits_per_s: measured,
            dropped_messages: dropped,
            detour,
            guided: guided_flags,
        };
        Ok((inputs, diag))
    }
}
