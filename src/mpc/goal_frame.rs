//! Where a model keeps its position and (planar models) heading in a state, for the
//! goal edits of the deadlock resolution and the guidance: both read an agent's
//! position and replace its goal's position and heading.

use crate::config::Scenario;
use crate::world::LocalView;

/// The position and heading indices of a scenario's model.
#[derive(Clone, Debug)]
pub(crate) struct GoalFrame {
    pub(crate) position_indices: &'static [usize],
    /// The heading's index in the state of planar models (unicycle), which can move
    /// along it only: an edited goal's heading points the way the agent is sent.
    pub(crate) heading_index: Option<usize>,
}

impl GoalFrame {
    pub(crate) fn new(scenario: &Scenario) -> GoalFrame {
        let m = scenario.agents[0].dynamics.as_dyn();
        GoalFrame {
            position_indices: m.position_indices(),
            heading_index: if m.planar() { m.wrapped_angle_indices().first().copied() } else { None },
        }
    }

    /// The position part of state `z`, zero-padded to 3D.
    pub(crate) fn position(&self, z: &[f64]) -> [f64; 3] {
        let mut p = [0.0; 3];
        for (k, &j) in self.position_indices.iter().enumerate() {
            p[k] = z[j];
        }
        p
    }

    /// `view` with its goal's position set to `target` and, for planar models, its
    /// heading to `heading`; the goal's other components are kept.
    pub(crate) fn with_goal(&self, view: &LocalView, target: [f64; 3], heading: f64) -> LocalView {
        let mut out = view.clone();
        for (k, &j) in self.position_indices.iter().enumerate() {
            out.goal[j] = target[k];
        }
        if let Some(j) = self.heading_index {
            out.goal[j] = heading;
        }
        out
    }
}
