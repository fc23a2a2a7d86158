//! A decentralised control-barrier-function safety filter: per agent, one small QP
//! (Clarabel) that changes a nominal input u_nom as little as possible,
//! min ‖u − u_nom‖² + slack costs, subject to the barriers of Problem 1 (agent–agent
//! collision, obstacles, the workspace boundary, connectivity to N_i) and ‖u‖ ≤ ū_i.
//! An agent reads only its [`LocalView`] (own state, the agents it senses with their
//! states, its reconstructed obstacles, the workspace) and static scenario data (radii,
//! masses, input bounds, sensing ranges, N_j, the disturbance bound w̄).
//!
//! Two layers of constraints, documented in full in DEVELOPERS.md ("The CBF filter"):
//! - **Soft barriers** shape the motion ahead of time: a first-order CBF
//!   ḣ ≥ −gain · h on the unicycle's look-ahead point q = p + ℓ(cos θ, sin θ) (q̇ is
//!   affine in (v, ω) with an invertible map), and the exponential CBF
//!   ḧ + (k1 + k2) ḣ + k1 k2 h ≥ 0 of the rigid body's position (relative degree 2).
//!   Each row has its own slack, weighted per kind (connectivity lowest).
//! - **Exact one-step rows** ([`one_step`]): the positions the plant's own integration
//!   predicts at every physics substep of the coming control period (inputs held, no
//!   disturbance, or its worst case when `robust_disturbance`) satisfy the hard limits.
//!   Outside-a-ball limits (collision, obstacle) are replaced by the tangent half-space at
//!   the current position (an inner approximation); inside-a-ball limits (boundary,
//!   connectivity) are kept as exact second-order cones. A pair of agents that sense each
//!   other (or are mutual neighbours) splits the pair's budget in halves, so the two
//!   filtered agents together keep the pair's limit; a partner that does not see i is
//!   covered by its worst-case motion (‖u_j‖ ≤ ū_j).
//!
//! Rigid body: the rows are linear / conic in the force and go into the QP as hard
//! constraints; if that QP is infeasible the hard connectivity rows are dropped
//! (`relaxed`), then a braking law takes over (`brake`); with `soft_barriers` off the
//! infeasible QP gives way instead to the input violating the rows least, each kind's
//! violation weighted by its slack weight (`relaxed` when only connectivity rows are
//! violated, `stop` otherwise). Unicycle: the QP holds the soft
//! rows; with its ω fixed the one-step rows are convex in v, and v is moved towards the
//! feasible interval (`projected`); v = 0 is in it whenever the state is safe and w̄ = 0.
//! Where no speed is safe at the QP's ω (a disturbance pushing the agent towards a limit
//! it can only leave by turning), the safe (v, ω) closest to the QP's input over a grid of
//! heading rates is taken (`turned`), then the same without the connectivity rows
//! (`relaxed`), else the least-violating speed (`stop`). With `soft_barriers` off there
//! is no QP: the nominal input is kept wherever it meets every one-step row.
//! Every output is checked against the one-step rows with no margin; the report says
//! whether it holds (`safe`). Deterministic: no time budget, no randomness.

pub mod one_step;
mod options;
mod qp;
mod rigid;
mod unicycle;

pub use options::{CbfOptions, SlackWeights};

use std::time::Instant;

use crate::config::{ConfigError, Scenario};
use crate::dynamics::DynamicsModel;
use crate::safety::Kind;
use crate::world::LocalView;

/// How an agent's input was obtained.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FilterStatus {
    /// The QP's solution, which satisfies every one-step row.
    Qp,
    /// `soft_barriers` off: the nominal input, which satisfies every one-step row, as it
    /// is (no QP).
    Nominal,
    /// Unicycle: the QP's v moved into the feasible interval at the QP's ω.
    Projected,
    /// No input met every hard row (rigid body: the QP was infeasible; unicycle: no speed
    /// at any heading rate tried); the hard connectivity rows (the lowest priority) were
    /// dropped.
    Relaxed,
    /// Rigid body: no QP was feasible; the braking law (stop within one period).
    Brake,
    /// Unicycle: no v is safe at the QP's ω, but one is at another heading rate of a
    /// grid over [−ū, ū]: the safe (v, ω) of that grid closest to the nominal input.
    Turned,
    /// No input met the collision, obstacle and boundary rows even without the
    /// connectivity rows: the least-violating one (unicycle: over the rate and speed grids;
    /// rigid body with `soft_barriers` off: the least-violation QP).
    Stop,
}

impl FilterStatus {
    pub fn name(self) -> &'static str {
        match self {
            FilterStatus::Qp => "qp",
            FilterStatus::Nominal => "nominal",
            FilterStatus::Projected => "projected",
            FilterStatus::Relaxed => "relaxed",
            FilterStatus::Brake => "brake",
            FilterStatus::Turned => "turned",
            FilterStatus::Stop => "stop",
        }
    }
    /// True for the fallbacks (the agent's hard rows could not all be met by the QP).
    pub fn is_fallback(self) -> bool {
        matches!(self, FilterStatus::Relaxed | FilterStatus::Brake | FilterStatus::Stop)
    }
}

/// One agent's filter outcome.
#[derive(Clone, Debug, PartialEq)]
pub struct AgentReport {
    pub status: FilterStatus,
    /// The output satisfies every one-step row with no margin (see [`one_step`]).
    pub safe: bool,
    /// Smallest slack of the one-step rows at the output [m] (+∞ without rows).
    pub one_step_margin: f64,
    /// Clarabel's status of the last QP solved ("none" when none was).
    pub qp_status: &'static str,
    pub qp_iterations: u32,
    /// QPs solved (the relaxation is a second one).
    pub qp_solves: u32,
    /// Barriers considered (soft rows) and one-step rows that can be active.
    pub soft_rows: usize,
    pub hard_rows: usize,
    /// Largest soft-row slack of the QP's solution.
    pub max_slack: f64,
    /// ‖u − u_nom‖.
    pub correction: f64,
    /// Wall time of this agent's filter [s] (machine-dependent; never feeds back).
    pub solve_time_s: f64,
}

/// Static data of one agent that the filter may use (scenario data, not sensing).
#[derive(Clone, Debug)]
pub(crate) struct AgentStatic {
    pub radius: f64,
    pub sensing_range: f64,
    pub input_bound: f64,
    /// Nominal mass and gravity (rigid bodies; 1 and 0 for unicycles).
    pub mass: f64,
    pub gravity: [f64; 3],
    /// w̄ of the agent's disturbance (0 unless `robust_disturbance`).
    pub w_bar: f64,
}

/// A partner j of agent i in a pairwise barrier, with the budget share i holds.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Pair {
    /// Index of j in the view's `sensed` list.
    pub sensed: usize,
    /// Share of the pair's budget agent i holds: ½ when j runs the same rule for the
    /// pair, 1 when j does not see i (then j's worst-case motion is subtracted).
    pub share: f64,
    pub mutual: bool,
}

/// The filter of every agent of one scenario.
#[derive(Clone, Debug)]
pub struct CbfFilter {
    pub options: CbfOptions,
    pub(crate) agents: Vec<AgentStatic>,
    pub(crate) neighbours: Vec<Vec<usize>>,
    pub(crate) rigid: bool,
    pub(crate) period: f64,
    pub(crate) substeps: usize,
}

impl CbfFilter {
    pub fn new(scenario: &Scenario, options: CbfOptions) -> CbfFilter {
        let agents = scenario
            .agents
            .iter()
            .enumerate()
            .map(|(i, a)| {
                let (mass, gravity) = match &a.dynamics {
                    DynamicsModel::RigidBody(rb) => (rb.mass, rb.gravity),
                    DynamicsModel::Unicycle(_) => (1.0, [0.0; 3]),
                };
                let w_bar = if options.robust_disturbance { scenario.disturbance_of(i).bound() } else { 0.0 };
                AgentStatic {
                    radius: a.radius,
                    sensing_range: a.sensing_range,
                    input_bound: a.input_bound,
                    mass,
                    gravity,
                    w_bar,
                }
            })
            .collect();
        CbfFilter {
            options,
            agents,
            neighbours: scenario.neighbours.clone(),
            rigid: matches!(scenario.agents[0].dynamics, DynamicsModel::RigidBody(_)),
            period: scenario.timing.control_period,
            substeps: scenario.timing.substeps as usize,
        }
    }

    /// Parse `options_json` (see [`CbfOptions`]) and build the filter.
    pub fn from_json(scenario: &Scenario, options_json: &str) -> Result<CbfFilter, ConfigError> {
        Ok(CbfFilter::new(scenario, CbfOptions::from_json_str(options_json)?))
    }

    pub fn n_agents(&self) -> usize {
        self.agents.len()
    }

    /// The pairs of agent i's view: collision with every sensed agent, connectivity with
    /// N_i. A pair is mutual when j sees i: i ∈ R_j (‖p_i − p_j‖ < d_j) or i ∈ N_j for
    /// collision, i ∈ N_j for connectivity.
    pub(crate) fn pairs(&self, view: &LocalView, kind: Kind) -> Vec<Pair> {
        let i = view.agent;
        let p_i = own_position(view);
        view.sensed
            .iter()
            .enumerate()
            .filter(|(_, s)| kind == Kind::Collision || s.is_neighbour)
            .map(|(k, s)| {
                let j = s.index;
                let j_lists_i = self.neighbours[j].contains(&i);
                let mutual = match kind {
                    Kind::Collision => {
                        j_lists_i || crate::geometry::dist(p_i, s.position) < self.agents[j].sensing_range
                    }
                    _ => j_lists_i,
                };
                Pair { sensed: k, share: if mutual { 0.5 } else { 1.0 }, mutual }
            })
            .collect()
    }

    /// Filter every agent's nominal input (`u_nom`: n_agents × n_input, row-major) on its
    /// own view (`views[i]` is agent i's). Returns the inputs and one report per agent.
    pub fn filter(&self, views: &[LocalView], u_nom: &[f64]) -> (Vec<f64>, Vec<AgentReport>) {
        let m = if self.rigid { 6 } else { 2 };
        let mut out = vec![0.0; u_nom.len()];
        let mut reports = Vec::with_capacity(views.len());
        for (i, view) in views.iter().enumerate() {
            let nominal = &u_nom[i * m..(i + 1) * m];
            let (u, report) = self.filter_agent(view, nominal);
            out[i * m..(i + 1) * m].copy_from_slice(&u);
            reports.push(report);
        }
        (out, reports)
    }

    /// One agent's filter (see the module doc).
    pub fn filter_agent(&self, view: &LocalView, u_nom: &[f64]) -> (Vec<f64>, AgentReport) {
        self.filter_agent_known(view, u_nom, &[])
    }

    /// [`CbfFilter::filter_agent`] knowing the inputs other agents apply over this
    /// period: `known[j]` for agent j (unicycles: a pair with a known partner is held
    /// against the partner's predicted motion with the whole budget; rigid bodies ignore
    /// it and split every pair).
    pub fn filter_agent_known(
        &self,
        view: &LocalView,
        u_nom: &[f64],
        known: &[Option<[f64; 2]>],
    ) -> (Vec<f64>, AgentReport) {
        let start = Instant::now();
        let (u, mut report) =
            if self.rigid { rigid::filter(self, view, u_nom) } else { unicycle::filter(self, view, u_nom, known) };
        report.correction = u.iter().zip(u_nom).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
        report.solve_time_s = start.elapsed().as_secs_f64();
        (u, report)
    }

    /// Substep times t_k = k · h / S, k = 1..=S, of one control period.
    pub(crate) fn substep_times(&self) -> impl Iterator<Item = f64> + '_ {
        let dt = self.period / self.substeps as f64;
        (1..=self.substeps).map(move |k| k as f64 * dt)
    }
}

/// ‖u‖ ≤ ū, exactly: scale onto the ball when the solver's answer lies outside it.
pub(crate) fn clip_to_ball(u: &mut [f64], bound: f64) {
    let norm = u.iter().map(|x| x * x).sum::<f64>().sqrt();
    if norm > bound {
        let s = bound / norm;
        u.iter_mut().for_each(|x| *x *= s);
    }
}

/// p_i of a view as a 3-vector (z = 0 for planar models: the first two state entries).
pub(crate) fn own_position(view: &LocalView) -> [f64; 3] {
    if view.state.len() == 3 {
        [view.state[0], view.state[1], 0.0]
    } else {
        [view.state[0], view.state[1], view.state[2]]
    }
}
