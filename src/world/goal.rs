//! Goal status: the time since which each agent has stayed within its goal tolerances
//! (`episode.goal_position_tolerance`, `goal_angle_tolerance`, `goal_speed_tolerance`),
//! checked at every control step.

use super::World;
use crate::dynamics::{DynamicsModel, MAX_STATE};

impl World {
    /// Per agent, the time since which it has stayed within its goal tolerances
    /// (`None` while outside them), as of the last control step.
    pub fn settled_since(&self) -> &[Option<f64>] {
        &self.settled_since
    }

    /// "Goal reached" bookkeeping: the time since which agent i has stayed within the
    /// goal tolerances (position, wrapped angles, speed), checked at control steps.
    pub(super) fn update_goal_status(&mut self) {
        let ns = self.n_state();
        let mut z = [0.0; MAX_STATE];
        for i in 0..self.n_agents() {
            self.state_into(i, &mut z[..ns]);
            let within = self.within_goal(&z[..ns], &self.scenario.agents[i].goal, &self.scenario.episode);
            match (within, self.settled_since[i]) {
                (true, None) => self.settled_since[i] = Some(self.time),
                (false, _) => self.settled_since[i] = None,
                _ => {}
            }
        }
    }

    fn within_goal(&self, z: &[f64], goal: &[f64], ep: &crate::config::Episode) -> bool {
        let m = self.model();
        let mut e = [0.0; MAX_STATE];
        m.error(z, goal, &mut e);
        let pe = m.position_indices().iter().map(|&k| e[k] * e[k]).sum::<f64>().sqrt();
        let ang_ok = m
            .wrapped_angle_indices()
            .iter()
            .chain(m.pitch_index().iter())
            .all(|&k| e[k].abs() <= ep.goal_angle_tolerance);
        let speed_ok = match self.model {
            DynamicsModel::RigidBody(_) => (z[6] * z[6] + z[7] * z[7] + z[8] * z[8]).sqrt() <= ep.goal_speed_tolerance,
            DynamicsModel::Unicycle(_) => true,
        };
        pe <= ep.goal_position_tolerance && ang_ok && speed_ok
    }
}
