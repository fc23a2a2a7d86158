//! The episode statistics of the margins, as the episode metrics report them: per agent
//! and kind ([`MarginStats`]), per kind over all agents ([`KindTotal`]) and per pair
//! ([`PairMetrics`]). Margins are in metres (the singularity margin in radians), times
//! in seconds. A minimum of +∞ means the margin was never evaluated (no neighbours, no
//! obstacles, no pitch); it serialises as `null`.

use serde::{Serialize, Serializer};

/// Counts for one limit (hard or tightened).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ViolationStats {
    /// Substeps at whose end the limit was violated.
    pub violating_substeps: u64,
    /// Their total length [s].
    pub violation_time: f64,
    /// End of the first violating substep [s]; `None` while there was none.
    pub first_violation_time: Option<f64>,
}

impl ViolationStats {
    pub(super) fn record(&mut self, violated: bool, t: f64, dt: f64) {
        if violated {
            self.violating_substeps += 1;
            self.violation_time += dt;
            if self.first_violation_time.is_none() {
                self.first_violation_time = Some(t);
            }
        }
    }
}

/// Episode statistics of one margin (an agent's kind, or one pair).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MarginStats {
    /// Minimum over the substeps; +∞ (`null`) when never evaluated.
    #[serde(serialize_with = "finite_or_null")]
    pub min: f64,
    /// Against the hard limit of Problem 1 (violated when margin ≤ 0).
    pub hard: ViolationStats,
    /// Against the ε-tightened set Z_i (violated when margin < ε).
    pub tight: ViolationStats,
}

impl Default for MarginStats {
    fn default() -> Self {
        MarginStats { min: f64::INFINITY, hard: ViolationStats::default(), tight: ViolationStats::default() }
    }
}

impl MarginStats {
    pub(super) fn record(&mut self, margin: f64, eps: f64, t: f64, dt: f64) {
        if margin < self.min {
            self.min = margin;
        }
        self.hard.record(margin <= 0.0, t, dt);
        self.tight.record(margin < eps, t, dt);
    }
}

/// One kind's episode totals over all agents (`totals` of the episode metrics).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct KindTotal {
    /// Minimum of the agents' minima; +∞ (`null`) when no agent has this margin.
    #[serde(serialize_with = "finite_or_null")]
    pub min: f64,
    /// Σ over agents of their hard-violating substeps.
    pub hard_violating_substeps: u64,
    /// Σ over agents of their tight-violating substeps.
    pub tight_violating_substeps: u64,
    /// Σ over agents of their hard violation time [s].
    pub hard_violation_time: f64,
    /// The earliest hard violation of any agent [s]; `None` while there was none.
    pub first_violation_time: Option<f64>,
    /// Σ over agents of their substeps in contact, for the kinds that have contacts
    /// (collision, obstacle, boundary), filled by the world: the monitor sees margins
    /// only. `None`, and absent from the JSON, for connectivity and singularity.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub contact_substeps: Option<u64>,
}

/// The statistics of an agent pair's margin.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AgentPair {
    /// Collision pairs: a < b. Connectivity pairs: b ∈ N_a, judged against a's d_a.
    pub a: usize,
    pub b: usize,
    #[serde(serialize_with = "finite_or_null")]
    pub min: f64,
    pub hard: ViolationStats,
    pub tight: ViolationStats,
}

impl AgentPair {
    pub(super) fn new(a: usize, b: usize, s: MarginStats) -> AgentPair {
        AgentPair { a, b, min: s.min, hard: s.hard, tight: s.tight }
    }
}

/// The statistics of an agent's clearance to one obstacle.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ObstaclePair {
    pub agent: usize,
    pub obstacle: usize,
    #[serde(serialize_with = "finite_or_null")]
    pub min: f64,
    pub hard: ViolationStats,
    pub tight: ViolationStats,
}

/// Every pair's statistics (`pairs` of the episode metrics).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PairMetrics {
    /// Every agent pair (a < b), in (a, b) order; with `reach`, the pairs that came
    /// within it.
    pub collision: Vec<AgentPair>,
    /// Every (i, j), j ∈ N_i, in the order of i and N_i.
    pub connectivity: Vec<AgentPair>,
    /// Every (agent, obstacle), agent-major; with `reach`, the pairs that came within it.
    pub obstacle: Vec<ObstaclePair>,
    /// Worlds of more than `ALL_PAIRS_MAX_AGENTS` agents list only the pairs that came
    /// within reach (their statistics are exact; a pair not listed stayed beyond reach at
    /// every substep). `None`, and absent from the JSON, when every pair is listed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reach: Option<PairReach>,
}

/// The reach of the listed pairs ([`PairMetrics::reach`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct PairReach {
    /// Agent pairs whose centres came within this distance [m] (the largest d_i, at least
    /// 2 max r_i + ε + 1 cm).
    pub collision: f64,
    /// Agent–obstacle pairs whose margin came within this [m] (the largest b_i, at least ε).
    pub obstacle: f64,
}

/// A margin's minimum as JSON: the number, or `null` when it is not finite (+∞: never
/// evaluated).
pub(crate) fn finite_or_null<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
    if x.is_finite() {
        s.serialize_f64(*x)
    } else {
        s.serialize_none()
    }
}
