//! The episode's metrics: one typed record ([`EpisodeMetrics`]) built from the safety
//! monitor's statistics and the world's own bookkeeping (contacts, effort, saturation,
//! goal status), serialised with serde. Its JSON (`to_json`) is what Python receives as
//! a dict and the README's metrics table describes.
//!
//! Units: times in seconds, margins in metres (the singularity margin in radians).
//! Conventions: a minimum `min` of +∞ means the margin was never evaluated (no
//! neighbours, no obstacles, no pitch) and is `null` in the JSON; `None` times (first
//! violation, time to goal, a contact's stop) are `null`; contact fields exist only for
//! the kinds that have contacts (collision, obstacle, boundary).

use std::fmt;

use serde::Serialize;
use serde_json::Value;

use super::contacts::CONTACT_KINDS;
use super::stall::StallTracker;
use super::{ContactInterval, World};
use crate::safety::{finite_or_null, KindRows, KindTotal, PairMetrics, PerKind, SafetyMonitor, ViolationStats};

/// An episode's metrics so far ([`World::episode_metrics`], [`EpisodeRecord::metrics`]).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EpisodeMetrics {
    /// Time at the end of the last control step [s] (0 after reset).
    pub time: f64,
    /// Control steps taken.
    pub steps: usize,
    /// Physics substeps at whose ends the margins were evaluated.
    pub substeps: u64,
    /// ε of the tightened sets Z_i [m].
    pub epsilon: f64,
    /// Per agent, in the scenario's order.
    pub agents: Vec<AgentMetrics>,
    /// Per kind, over all agents.
    pub totals: KindTotals,
    /// Per agent pair (collision, connectivity) and agent–obstacle pair.
    pub pairs: PairMetrics,
    /// Every contact of the episode, in order of start (open ones have `stop: None`).
    pub contacts: Vec<ContactInterval>,
    /// Every agent is within its goal tolerances at the last control step.
    pub all_goals_reached: bool,
    /// Agents stalled at the last control step (`stall.rs`: off the goal position and
    /// moved less than 0.1 r_i over the last 2 s).
    pub stalled_agents: usize,
    /// Some agent is off its goal position at the last control step and every such
    /// agent is stalled.
    pub deadlock: bool,
}

/// One agent's metrics.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AgentMetrics {
    /// The agent's name in the scenario.
    pub name: String,
    /// Within its goal tolerances at the last control step.
    pub goal_reached: bool,
    /// The time since which it has stayed within its goal tolerances [s]; `None` while
    /// outside them.
    pub time_to_goal: Option<f64>,
    /// ∫‖u_i‖² dt of the applied (projected) inputs.
    pub control_effort: f64,
    /// Control steps whose input was projected onto ‖u_i‖ ≤ ū_i.
    pub saturation_count: u64,
    /// Stalled at the last control step (`stall.rs`).
    pub stalled: bool,
    /// Time spent stalled: stalled control steps × h [s].
    pub stall_time: f64,
    /// The first control step at which it was stalled [s]; `None` if never.
    pub first_stall_time: Option<f64>,
    /// The agent's margin statistics per kind (min over its partners at each substep).
    pub margins: AgentMargins,
}

/// One agent's statistics of one kind's margin.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct KindMargin {
    /// Minimum over the substeps; +∞ (`null`) when never evaluated.
    #[serde(serialize_with = "finite_or_null")]
    pub min: f64,
    /// Against the hard limit of Problem 1 (violated when margin ≤ 0).
    pub hard: ViolationStats,
    /// Against the ε-tightened set Z_i (violated when margin < ε).
    pub tight: ViolationStats,
    /// Substeps at whose end the agent was in contact of this kind (collision, obstacle,
    /// boundary; `None`, and absent from the JSON, for the other kinds).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub contact_substeps: Option<u64>,
    /// `contact_substeps` × the substep length [s].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub contact_time: Option<f64>,
}

/// An agent's margin statistics, one field per kind.
pub type AgentMargins = PerKind<KindMargin>;

/// The totals over all agents, one field per kind.
pub type KindTotals = PerKind<KindTotal>;

impl EpisodeMetrics {
    /// The JSON form (serde): what Python receives as a dict.
    pub fn to_json(&self) -> Value {
        serde_json::to_value(self).expect("episode metrics have string keys only")
    }
}

impl fmt::Display for EpisodeMetrics {
    /// The JSON form, compact.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.to_json())
    }
}

impl World {
    /// Episode metrics so far (see the README's metrics table).
    pub fn episode_metrics(&self) -> EpisodeMetrics {
        self.metrics_parts().metrics()
    }

    /// The episode's metrics record, taken out of the world (no copy): for a world that is
    /// reset right after, as a batch does at an episode's end. Until that reset, the
    /// world's own metrics start from empty.
    pub fn take_episode(&mut self) -> EpisodeRecord {
        let fresh = SafetyMonitor::with_pair_table(self.monitor.spec().clone(), self.monitor.pair_table());
        EpisodeRecord {
            monitor: std::mem::replace(&mut self.monitor, fresh),
            contact_substeps: std::mem::take(&mut self.contact_substeps),
            contact_log: std::mem::take(&mut self.contact_log),
            effort: self.effort.clone(),
            saturation_count: self.saturation_count.clone(),
            settled_since: self.settled_since.clone(),
            stall: StallSummary::of(&self.stall, self.scenario.timing.control_period),
            names: self.scenario.agents.iter().map(|a| a.name.clone()).collect(),
            time: self.time,
            steps: self.step_count,
            dt: self.scenario.timing.control_period / self.scenario.timing.substeps as f64,
            epsilon: self.scenario.epsilon,
        }
    }

    fn metrics_parts(&self) -> MetricsParts<'_> {
        MetricsParts {
            monitor: &self.monitor,
            contact_substeps: &self.contact_substeps,
            contact_log: &self.contact_log,
            effort: &self.effort,
            saturation_count: &self.saturation_count,
            settled_since: &self.settled_since,
            stall: StallSummary::of(&self.stall, self.scenario.timing.control_period),
            names: self.scenario.agents.iter().map(|a| a.name.as_str()).collect(),
            time: self.time,
            steps: self.step_count,
            dt: self.scenario.timing.control_period / self.scenario.timing.substeps as f64,
            epsilon: self.scenario.epsilon,
        }
    }
}

/// What an episode's metrics are made of, taken out of a world at the episode's end
/// ([`World::take_episode`]): the record is built only when asked for
/// ([`EpisodeRecord::metrics`]).
#[derive(Clone, Debug)]
pub struct EpisodeRecord {
    monitor: SafetyMonitor,
    contact_substeps: KindRows<u64>,
    contact_log: Vec<ContactInterval>,
    effort: Vec<f64>,
    saturation_count: Vec<u64>,
    settled_since: Vec<Option<f64>>,
    stall: StallSummary,
    names: Vec<String>,
    time: f64,
    steps: usize,
    dt: f64,
    epsilon: f64,
}

impl EpisodeRecord {
    /// The metrics, exactly as [`World::episode_metrics`] gave them at the episode's end.
    pub fn metrics(&self) -> EpisodeMetrics {
        MetricsParts {
            monitor: &self.monitor,
            contact_substeps: &self.contact_substeps,
            contact_log: &self.contact_log,
            effort: &self.effort,
            saturation_count: &self.saturation_count,
            settled_since: &self.settled_since,
            stall: self.stall.clone(),
            names: self.names.iter().map(String::as_str).collect(),
            time: self.time,
            steps: self.steps,
            dt: self.dt,
            epsilon: self.epsilon,
        }
        .metrics()
    }
}

struct MetricsParts<'a> {
    monitor: &'a SafetyMonitor,
    contact_substeps: &'a KindRows<u64>,
    contact_log: &'a [ContactInterval],
    effort: &'a [f64],
    saturation_count: &'a [u64],
    settled_since: &'a [Option<f64>],
    stall: StallSummary,
    names: Vec<&'a str>,
    time: f64,
    steps: usize,
    /// The substep length [s].
    dt: f64,
    epsilon: f64,
}

/// The stall status of an episode's agents (the tracker without its position window).
#[derive(Clone, Debug)]
struct StallSummary {
    stalled: Vec<bool>,
    off_goal: Vec<bool>,
    stall_time: Vec<f64>,
    first_stall: Vec<Option<f64>>,
}

impl StallSummary {
    fn of(t: &StallTracker, control_period: f64) -> StallSummary {
        StallSummary {
            stalled: t.stalled.clone(),
            off_goal: t.off_goal.clone(),
            stall_time: t.stalled_steps.iter().map(|&k| k as f64 * control_period).collect(),
            first_stall: t.first_stall.clone(),
        }
    }
}

impl MetricsParts<'_> {
    fn metrics(&self) -> EpisodeMetrics {
        let dt = self.dt;
        let agents = (0..self.names.len())
            .map(|i| AgentMetrics {
                name: self.names[i].to_string(),
                goal_reached: self.settled_since[i].is_some(),
                time_to_goal: self.settled_since[i],
                control_effort: self.effort[i],
                saturation_count: self.saturation_count[i],
                stalled: self.stall.stalled[i],
                stall_time: self.stall.stall_time[i],
                first_stall_time: self.stall.first_stall[i],
                margins: PerKind::from_fn(|kind| {
                    let s = self.monitor.agent(kind, i);
                    let contact = CONTACT_KINDS.contains(&kind).then(|| self.contact_substeps[kind as usize][i]);
                    KindMargin {
                        min: s.min,
                        hard: s.hard,
                        tight: s.tight,
                        contact_substeps: contact,
                        contact_time: contact.map(|c| c as f64 * dt),
                    }
                }),
            })
            .collect();
        let totals = PerKind::from_fn(|kind| KindTotal {
            contact_substeps: CONTACT_KINDS
                .contains(&kind)
                .then(|| self.contact_substeps[kind as usize].iter().sum::<u64>()),
            ..self.monitor.total(kind)
        });
        EpisodeMetrics {
            time: self.time,
            steps: self.steps,
            substeps: self.monitor.substeps,
            epsilon: self.epsilon,
            agents,
            totals,
            pairs: self.monitor.pairs(),
            contacts: self.contact_log.to_vec(),
            all_goals_reached: self.settled_since.iter().all(|s| s.is_some()),
            stalled_agents: self.stall.stalled.iter().filter(|&&s| s).count(),
            deadlock: self.stall.off_goal.iter().any(|&o| o)
                && self.stall.off_goal.iter().zip(&self.stall.stalled).all(|(&o, &s)| !o || s),
        }
    }
}
