//! Stall detection: agents that stop making headway while away from their goal, the
//! measured form of a deadlock.
//!
//! The rule, checked at every control step t_k once the episode is [`STALL_WINDOW`] old:
//! agent i is *stalled* at t_k when it is farther from its goal position than
//! `episode.goal_position_tolerance` and its position moved less than
//! [`STALL_DISPLACEMENT`] · r_i over the last [`STALL_WINDOW`] seconds,
//! ‖p_i(t_k) − p_i(t_k − T)‖ < 0.1 r_i (a mean speed below 0.1 r_i / T). Net displacement
//! rather than speed, so that an agent that oscillates in place counts as stalled and an
//! agent that detours around an obstacle does not. An episode ends in *deadlock* when
//! some agent is off its goal and every such agent is stalled at the last control step.
//!
//! The positions of the window are kept in one ring per agent, allocated at reset.

use super::World;

/// T: the window over which an agent must move [s].
pub const STALL_WINDOW: f64 = 2.0;
/// The displacement over the window below which an agent is stalled, as a fraction of
/// its radius.
pub const STALL_DISPLACEMENT: f64 = 0.1;

/// Per-agent stall bookkeeping over an episode.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StallTracker {
    /// Control steps in the window, W = max(1, round(T / h)).
    window: usize,
    /// `ring[i * (W + 1) + k]`: agent i's position at control step k mod (W + 1).
    ring: Vec<[f64; 3]>,
    /// Control steps recorded since reset (the initial state is step 0).
    recorded: usize,
    /// Stalled at the latest control step.
    pub(super) stalled: Vec<bool>,
    /// Farther than the goal position tolerance at the latest control step.
    pub(super) off_goal: Vec<bool>,
    /// Control steps at which the agent was stalled.
    pub(super) stalled_steps: Vec<u64>,
    /// Time of the first stalled control step.
    pub(super) first_stall: Vec<Option<f64>>,
}

impl StallTracker {
    pub(super) fn prefetch(&self) {
        use crate::prefetch::slice;
        slice(&self.stalled);
        slice(&self.off_goal);
        slice(&self.stalled_steps);
        slice(&self.first_stall);
    }

    pub(super) fn new(n_agents: usize, control_period: f64) -> StallTracker {
        let window = ((STALL_WINDOW / control_period).round() as usize).max(1);
        StallTracker {
            window,
            ring: vec![[0.0; 3]; n_agents * (window + 1)],
            recorded: 0,
            stalled: vec![false; n_agents],
            off_goal: vec![false; n_agents],
            stalled_steps: vec![0; n_agents],
            first_stall: vec![None; n_agents],
        }
    }

    /// Record the agents' positions at time `time`; `off_goal[i]`: agent i is farther
    /// from its goal position than the tolerance.
    fn record(&mut self, time: f64, positions: &[[f64; 3]], radii: impl Iterator<Item = f64>, off_goal: &[bool]) {
        let w1 = self.window + 1;
        let slot = self.recorded % w1;
        self.off_goal.copy_from_slice(off_goal);
        for (i, r) in radii.enumerate() {
            self.ring[i * w1 + slot] = positions[i];
            let stalled = self.recorded >= self.window && off_goal[i] && {
                let old = self.ring[i * w1 + (self.recorded - self.window) % w1];
                crate::geometry::norm(crate::geometry::sub(positions[i], old)) < STALL_DISPLACEMENT * r
            };
            self.stalled[i] = stalled;
            if stalled {
                self.stalled_steps[i] += 1;
                self.first_stall[i].get_or_insert(time);
            }
        }
        self.recorded += 1;
    }
}

impl World {
    /// Per agent, whether it is stalled at the latest control step (see the module doc).
    pub fn stalled(&self) -> &[bool] {
        &self.stall.stalled
    }

    /// Stall bookkeeping at a control step (after the goal status, which leaves in
    /// `stall_scratch` whether each agent is off its goal position).
    pub(super) fn update_stall_status(&mut self) {
        let radii = self.scenario.agents.iter().map(|a| a.radius);
        self.stall.record(self.time, &self.positions, radii, &self.stall_scratch);
    }
}
