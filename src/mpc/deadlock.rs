//! Deadlock resolution (`deadlock` section, `config::DeadlockResolution`): each agent
//! watches its own position and, when it stalls away from its goal, steers for a while
//! to a rotated intermediate goal (see the section's doc for the rule).
//!
//! The resolver only edits the goal of the agent's own [`LocalView`] before its solve;
//! the FHOCP is unchanged. With the resolution off no view is copied or edited.

use std::collections::VecDeque;

use super::config::DeadlockResolution;
use crate::config::Scenario;
use crate::world::LocalView;

/// Per-agent stall watch and detour goals of one run.
#[derive(Clone, Debug)]
pub struct DeadlockResolver {
    window: f64,
    displacement: f64,
    angle: f64,
    distance: f64,
    hold: f64,
    /// The scenario's goal position tolerance [m].
    tolerance: f64,
    position_indices: &'static [usize],
    /// The heading's index in the state of planar models (unicycle), which can move
    /// along it only: the detour goal's heading points along the detour.
    heading_index: Option<usize>,
    /// Per agent: (time, position) of the control steps within the window.
    history: Vec<VecDeque<(f64, [f64; 3])>>,
    /// Per agent: the detour's end time, position goal and heading, while one is active.
    detour: Vec<Option<(f64, [f64; 3], f64)>>,
    /// Per agent: detours started since reset.
    pub detours: Vec<u64>,
}

impl DeadlockResolver {
    /// The resolver of `cfg` on `scenario`, `None` when the resolution is off.
    pub fn new(cfg: &DeadlockResolution, scenario: &Scenario) -> Option<DeadlockResolver> {
        let DeadlockResolution::RotateGoal { window, displacement, angle, distance, hold } = *cfg else {
            return None;
        };
        let n = scenario.n_agents();
        Some(DeadlockResolver {
            window,
            displacement,
            angle,
            distance,
            hold,
            tolerance: scenario.episode.goal_position_tolerance,
            position_indices: scenario.agents[0].dynamics.as_dyn().position_indices(),
            heading_index: {
                let m = scenario.agents[0].dynamics.as_dyn();
                if m.planar() {
                    m.wrapped_angle_indices().first().copied()
                } else {
                    None
                }
            },
            history: vec![VecDeque::new(); n],
            detour: vec![None; n],
            detours: vec![0; n],
        })
    }

    /// Forget every history and detour.
    pub fn reset(&mut self) {
        self.history.iter_mut().for_each(VecDeque::clear);
        self.detour.iter_mut().for_each(|d| *d = None);
        self.detours.iter_mut().for_each(|d| *d = 0);
    }

    /// Whether agent i is on a detour (as of its last [`DeadlockResolver::view_for`]).
    pub fn on_detour(&self, i: usize) -> bool {
        self.detour[i].is_some()
    }

    fn position(&self, z: &[f64]) -> [f64; 3] {
        let mut p = [0.0; 3];
        for (k, &j) in self.position_indices.iter().enumerate() {
            p[k] = z[j];
        }
        p
    }

    /// Agent `view.agent`'s view with its goal replaced by the detour goal, or `None`
    /// when it keeps its own goal this step. Call once per agent and sampling step.
    pub fn view_for(&mut self, view: &LocalView) -> Option<LocalView> {
        let i = view.agent;
        let (t, p, g) = (view.time, self.position(&view.state), self.position(&view.goal));
        let to_goal = crate::geometry::sub(g, p);
        let dist = crate::geometry::norm(to_goal);
        if let Some((until, _, _)) = self.detour[i] {
            if t >= until - 1e-9 || dist <= self.tolerance {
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
        if self.detour[i].is_none() && dist > self.tolerance {
            let (t0, p0) = h[0];
            let moved = crate::geometry::norm(crate::geometry::sub(p, p0));
            if t - t0 >= self.window - 1e-9 && moved < self.displacement * view.radius {
                let (s, c) = self.angle.sin_cos();
                let scale = self.distance.min(dist) / dist;
                let d = [(c * to_goal[0] - s * to_goal[1]) * scale, (s * to_goal[0] + c * to_goal[1]) * scale];
                let target = [p[0] + d[0], p[1] + d[1], p[2] + to_goal[2] * scale];
                self.detour[i] = Some((t + self.hold, target, d[1].atan2(d[0])));
                self.detours[i] += 1;
            }
        }
        let (_, target, heading) = self.detour[i]?;
        let mut out = view.clone();
        for (k, &j) in self.position_indices.iter().enumerate() {
            out.goal[j] = target[k];
        }
        if let Some(j) = self.heading_index {
            out.goal[j] = heading;
        }
        Some(out)
    }
}
