//! Deadlock resolution (`deadlock` section, `config::DeadlockResolution`): each agent
//! watches its own position and, when it stalls away from its goal, steers for a while
//! to a rotated intermediate goal; with `yield` on, an agent parked on its goal steps
//! aside for a stalled agent next to it (see the section's doc for the rules).
//!
//! The resolver only edits the goal of the agent's own [`LocalView`] before its solve;
//! the FHOCP is unchanged. With the resolution off no view is copied or edited.

use std::collections::VecDeque;

use super::config::DeadlockResolution;
use super::goal_frame::GoalFrame;
use crate::config::Scenario;
use crate::world::LocalView;

/// An active detour: end time, position goal, heading, and whether it is a yield (which
/// does not end when the agent is on its own goal).
#[derive(Clone, Copy, Debug)]
struct Detour {
    until: f64,
    target: [f64; 3],
    heading: f64,
    yielding: bool,
}

/// Per-agent stall watch and detour goals of one run.
#[derive(Clone, Debug)]
pub struct DeadlockResolver {
    window: f64,
    displacement: f64,
    angle: f64,
    distance: f64,
    hold: f64,
    yield_parked: bool,
    /// The scenario's goal position tolerance [m].
    tolerance: f64,
    frame: GoalFrame,
    /// Per agent: (time, position) of the control steps within the window.
    history: Vec<VecDeque<(f64, [f64; 3])>>,
    /// Per agent: the detour's end time, position goal and heading, while one is active.
    detour: Vec<Option<Detour>>,
    /// Per agent: off its goal and stalled by the window rule at its last step (the flag
    /// it sends with its plan).
    stalled: Vec<bool>,
    /// Per agent: detours started since reset.
    pub detours: Vec<u64>,
}

impl DeadlockResolver {
    /// The resolver of `cfg` on `scenario`, `None` when the resolution is off.
    pub fn new(cfg: &DeadlockResolution, scenario: &Scenario) -> Option<DeadlockResolver> {
        let DeadlockResolution::RotateGoal { window, displacement, angle, distance, hold, yield_parked } = *cfg else {
            return None;
        };
        let n = scenario.n_agents();
        Some(DeadlockResolver {
            window,
            displacement,
            angle,
            distance,
            hold,
            yield_parked,
            tolerance: scenario.episode.goal_position_tolerance,
            frame: GoalFrame::new(scenario),
            history: vec![VecDeque::new(); n],
            detour: vec![None; n],
            stalled: vec![false; n],
            detours: vec![0; n],
        })
    }

    /// Forget every history and detour.
    pub fn reset(&mut self) {
        self.history.iter_mut().for_each(VecDeque::clear);
        self.detour.iter_mut().for_each(|d| *d = None);
        self.stalled.iter_mut().for_each(|s| *s = false);
        self.detours.iter_mut().for_each(|d| *d = 0);
    }

    /// Whether agent i is on a detour (as of its last [`DeadlockResolver::view_for`]).
    pub fn on_detour(&self, i: usize) -> bool {
        self.detour[i].is_some()
    }

    /// Agent `view.agent`'s view with its goal replaced by the detour goal, or `None`
    /// when it keeps its own goal this step. Call once per agent and sampling step.
    pub fn view_for(&mut self, view: &LocalView) -> Option<LocalView> {
        let i = view.agent;
        let (t, p, g) = (view.time, self.frame.position(&view.state), self.frame.position(&view.goal));
        let to_goal = crate::geometry::sub(g, p);
        let dist = crate::geometry::norm(to_goal);
        if let Some(d) = self.detour[i] {
            if t >= d.until - 1e-9 || (dist <= self.tolerance && !d.yielding) {
                self.detour[i] = None;
                // a fresh window: the agent gets T to make headway from here
                self.history[i].clear();
            }
        }
        let h = &mut self.history[i];
        h.push_back((t, p));
        while h.len() > 1 && h[1].0 <= t - self.window + 1e-9 {
            h.pop_front();
        }
        let (t0, p0) = h[0];
        let moved = crate::geometry::norm(crate::geometry::sub(p, p0));
        let still = t - t0 >= self.window - 1e-9 && moved < self.displacement * view.radius;
        self.stalled[i] = still && dist > self.tolerance;
        if self.detour[i].is_none() && self.stalled[i] {
            let (s, c) = self.angle.sin_cos();
            let scale = self.distance.min(dist) / dist;
            let d = [(c * to_goal[0] - s * to_goal[1]) * scale, (s * to_goal[0] + c * to_goal[1]) * scale];
            let target = [p[0] + d[0], p[1] + d[1], p[2] + to_goal[2] * scale];
            self.detour[i] = Some(Detour { until: t + self.hold, target, heading: d[1].atan2(d[0]), yielding: false });
            self.detours[i] += 1;
        } else if self.detour[i].is_none() && self.yield_parked && dist <= self.tolerance {
            // the nearest stalled agent within a radius r_i of surface gap, if any
            let blocked = view
                .sensed
                .iter()
                .filter(|o| o.index != i && self.stalled.get(o.index).copied().unwrap_or(false))
                .map(|o| (crate::geometry::norm(crate::geometry::sub(p, o.position)) - view.radius - o.radius, o))
                .filter(|(gap, _)| *gap <= view.radius)
                .min_by(|a, b| a.0.total_cmp(&b.0));
            if let Some((_, o)) = blocked {
                let away = crate::geometry::sub(p, o.position);
                let len = (away[0] * away[0] + away[1] * away[1]).sqrt();
                if len > 0.0 {
                    let step = (view.radius + o.radius) / len;
                    let d = [-away[1] * step, away[0] * step];
                    let target = [p[0] + d[0], p[1] + d[1], p[2]];
                    self.detour[i] =
                        Some(Detour { until: t + self.hold, target, heading: d[1].atan2(d[0]), yielding: true });
                    self.detours[i] += 1;
                }
            }
        }
        let Detour { target, heading, .. } = self.detour[i]?;
        Some(self.frame.with_goal(view, target, heading))
    }
}
