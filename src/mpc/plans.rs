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
/// agent it has heard from (stale plans stay until replaced). Sparse: it holds the
/// senders it heard from, sorted by index, so its size is the agent's neighbourhood,
/// not the scenario's N.
#[derive(Clone, Debug, Default)]
pub struct PlanInbox {
    plans: Vec<Plan>,
}

impl PlanInbox {
    /// An empty inbox (`n_agents` is the scenario's count; senders of any index are
    /// accepted).
    pub fn new(_n_agents: usize) -> Self {
        PlanInbox::default()
    }
    pub fn get(&self, sender: usize) -> Option<&Plan> {
        self.plans.binary_search_by_key(&sender, |p| p.agent).ok().map(|k| &self.plans[k])
    }
    /// Store `plan` if it is newer than what is held; returns the bytes received.
    pub fn deliver(&mut self, plan: &Plan) -> usize {
        match self.plans.binary_search_by_key(&plan.agent, |p| p.agent) {
            Ok(k) if self.plans[k].step >= plan.step => 0,
            Ok(k) => {
                // reuses the held plan's buffer
                self.plans[k].clone_from(plan);
                plan.wire_bytes()
            }
            Err(k) => {
                self.plans.insert(k, plan.clone());
                plan.wire_bytes()
            }
        }
    }
    pub fn clear(&mut self) {
        self.plans.clear();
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
        assert!(inbox.get(0).is_none() && inbox.get(7).is_none());
        // senders arrive in any order and are found by index; an older plan is ignored
        let later = Plan { agent: 0, step: 4, ..p.clone() };
        let older = Plan { agent: 1, step: 2, ..p.clone() };
        assert_eq!(inbox.deliver(&later), later.wire_bytes());
        assert_eq!(inbox.deliver(&older), 0);
        assert_eq!((inbox.get(0).unwrap().step, inbox.get(1).unwrap().step), (4, 3));
        let newer = Plan { agent: 1, step: 5, positions: vec![[9.0; 3]], ..p.clone() };
        assert_eq!(inbox.deliver(&newer), newer.wire_bytes());
        assert_eq!(inbox.get(1), Some(&newer));
        inbox.clear();
        assert!(inbox.get(0).is_none());
    }
}
