//! What agents publish to each other (Assumption access_to_predicted_info_n): the
//! predicted position trajectory of the last FHOCP solution, at the inter-sample
//! resolution the constraints use.

/// A published plan: predicted positions p̄_j(t_k + s·dt), s = 0..positions.len().
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    pub agent: usize,
    /// Sampling step k at which the plan was computed.
    pub step: u64,
    /// t_k [s].
    pub start_time: f64,
    /// Spacing of the positions [s] (h / intersample_points).
    pub dt: f64,
    /// 2 for planar models, 3 otherwise (what is sent per point).
    pub dim: usize,
    pub positions: Vec<[f64; 3]>,
}

impl Plan {
    /// The plan's position at absolute time `t`: linear between points, held before
    /// the first and after the last point.
    pub fn position_at(&self, t: f64) -> [f64; 3] {
        let Some(last) = self.positions.last() else { return [0.0; 3] };
        if self.dt <= 0.0 {
            return *last;
        }
        let x = (t - self.start_time) / self.dt;
        if !(x > 0.0) {
            return self.positions[0];
        }
        let k = x.floor() as usize;
        if k + 1 >= self.positions.len() {
            return *last;
        }
        let f = x - k as f64;
        let (a, b) = (self.positions[k], self.positions[k + 1]);
        [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2])]
    }

    /// Bytes on the wire: the positions as f64, plus agent id (8), step (8), start time (8), dt (8).
    pub fn wire_bytes(&self) -> usize {
        32 + self.positions.len() * self.dim * 8
    }
}

/// The plans one agent holds, by sender index: the latest delivered plan of each
/// agent it has heard from (stale plans stay until replaced).
#[derive(Clone, Debug, Default)]
pub struct PlanInbox {
    plans: Vec<Option<Plan>>,
}

impl PlanInbox {
    pub fn new(n_agents: usize) -> Self {
        PlanInbox { plans: vec![None; n_agents] }
    }
    pub fn get(&self, sender: usize) -> Option<&Plan> {
        self.plans.get(sender).and_then(|p| p.as_ref())
    }
    /// Store `plan` if it is newer than what is held; returns the bytes received.
    pub fn deliver(&mut self, plan: &Plan) -> usize {
        if plan.agent >= self.plans.len() {
            self.plans.resize(plan.agent + 1, None);
        }
        let slot = &mut self.plans[plan.agent];
        match slot {
            Some(old) if old.step >= plan.step => 0,
            _ => {
                *slot = Some(plan.clone());
                plan.wire_bytes()
            }
        }
    }
    pub fn clear(&mut self) {
        self.plans.iter_mut().for_each(|p| *p = None);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plan_interpolates_and_holds() {
        let p = Plan {
            agent: 1,
            step: 3,
            start_time: 1.0,
            dt: 0.5,
            dim: 2,
            positions: vec![[0.0; 3], [1.0, 0.0, 0.0], [1.0, 2.0, 0.0]],
        };
        assert_eq!(p.position_at(0.0), [0.0; 3]);
        assert_eq!(p.position_at(1.25), [0.5, 0.0, 0.0]);
        assert_eq!(p.position_at(1.75), [1.0, 1.0, 0.0]);
        assert_eq!(p.position_at(9.0), [1.0, 2.0, 0.0]);
        assert_eq!(p.wire_bytes(), 32 + 3 * 2 * 8);
        let mut inbox = PlanInbox::new(3);
        assert_eq!(inbox.deliver(&p), p.wire_bytes());
        assert_eq!(inbox.deliver(&p), 0);
        assert_eq!(inbox.get(1).unwrap().step, 3);
    }
}
