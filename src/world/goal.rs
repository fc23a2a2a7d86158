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

    /// Agent i's goal error e = z_i − z_i,des (wrapped angles) as of the last control
    /// step (length n_state): what the goal and stall status were judged on.
    pub fn goal_error(&self, i: usize) -> &[f64] {
        let ns = self.n_state();
        &self.goal_errors[i * ns..(i + 1) * ns]
    }

    /// "Goal reached" bookkeeping: the time since which agent i has stayed within the
    /// goal tolerances (position, wrapped angles, speed), checked at control steps. Also
    /// keeps each agent's goal error and whether it is off its goal position, for the
    /// stall status and the task's rewards.
    pub(super) fn update_goal_status(&mut self) {
        let ns = self.n_state();
        let n = self.n_agents();
        let mut z = [0.0; MAX_STATE];
        let mut errors = std::mem::take(&mut self.goal_errors);
        let mut off = std::mem::take(&mut self.stall_scratch);
        errors.clear();
        errors.resize(n * ns, 0.0);
        off.clear();
        let ep = &self.scenario.episode;
        for (i, e) in errors.chunks_exact_mut(ns).enumerate() {
            self.state_into(i, &mut z[..ns]);
            self.model().error(&z[..ns], &self.scenario.agents[i].goal, e);
            let (within, far) = self.within_goal(&z[..ns], e, ep);
            off.push(far);
            match (within, self.settled_since[i]) {
                (true, None) => self.settled_since[i] = Some(self.time),
                (false, _) => self.settled_since[i] = None,
                _ => {}
            }
        }
        self.goal_errors = errors;
        self.stall_scratch = off;
    }

    /// (within all goal tolerances, off the goal position) for state z with goal error e.
    fn within_goal(&self, z: &[f64], e: &[f64], ep: &crate::config::Episode) -> (bool, bool) {
        let m = self.model();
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
        let off = pe > ep.goal_position_tolerance;
        (pe <= ep.goal_position_tolerance && ang_ok && speed_ok, off)
    }
}
