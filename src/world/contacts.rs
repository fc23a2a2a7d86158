//! Rapier contacts mapped to the project's pairs (agent–agent, agent–obstacle,
//! agent–boundary), confirmed on the exact geometry at each substep's end, with start
//! and stop times (see DEVELOPERS.md, "Contacts versus exact margins").

use rapier3d_f64::prelude::*;
use serde::Serialize;

use super::World;
use crate::geometry::dist;
use crate::safety::{Kind, KindRows};

/// A pair is in contact when Rapier's deepest contact point is closer than this [m]
/// (the solver's allowed penetration is 1 mm; resting bodies sit at ~1e-4).
pub const CONTACT_DISTANCE: f64 = 1e-3;

/// Agent pairs whose monitored clearance is within this of [`CONTACT_DISTANCE`] get the
/// exact contact test (the monitor's clearance and the contact gap round differently).
pub(super) const CLOSE_SLACK: f64 = 1e-9;

/// The margin kinds whose pairs can be in contact (the kinds of [`ContactKind`]).
pub(super) const CONTACT_KINDS: [Kind; 3] = [Kind::Collision, Kind::Obstacle, Kind::Boundary];

/// What a collider is, stored in its `user_data`: kind in the high 64 bits, index low.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum ColliderKind {
    Agent(usize),
    Obstacle(usize),
    Boundary,
}

const TAG_AGENT: u128 = 1;
const TAG_OBSTACLE: u128 = 2;
const TAG_BOUNDARY: u128 = 3;

impl ColliderKind {
    pub fn encode(self) -> u128 {
        match self {
            ColliderKind::Agent(i) => (TAG_AGENT << 64) | i as u128,
            ColliderKind::Obstacle(i) => (TAG_OBSTACLE << 64) | i as u128,
            ColliderKind::Boundary => TAG_BOUNDARY << 64,
        }
    }
    pub fn decode(data: u128) -> Option<Self> {
        let idx = (data & u64::MAX as u128) as usize;
        match data >> 64 {
            TAG_AGENT => Some(ColliderKind::Agent(idx)),
            TAG_OBSTACLE => Some(ColliderKind::Obstacle(idx)),
            TAG_BOUNDARY => Some(ColliderKind::Boundary),
            _ => None,
        }
    }
    pub fn is_obstacle(data: u128) -> bool {
        data >> 64 == TAG_OBSTACLE
    }
}

/// The kind of a contact pair (serialised as its [`ContactKind::name`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ContactKind {
    Agent,
    Obstacle,
    Boundary,
}

impl ContactKind {
    pub fn name(self) -> &'static str {
        match self {
            ContactKind::Agent => "agent",
            ContactKind::Obstacle => "obstacle",
            ContactKind::Boundary => "boundary",
        }
    }
}

/// A contact starting or stopping at `time` between agent `a` and `b` (an agent index
/// for `Agent`, an obstacle index for `Obstacle`, 0 for `Boundary`).
#[derive(Clone, Debug, PartialEq)]
pub struct ContactEvent {
    pub kind: ContactKind,
    pub a: usize,
    pub b: usize,
    pub started: bool,
    pub time: f64,
}

/// A contact over an interval, as the episode metrics list it (`contacts`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ContactInterval {
    pub kind: ContactKind,
    /// The agent (the lower index for `Agent`).
    pub a: usize,
    /// The other agent (`Agent`), the obstacle (`Obstacle`), 0 (`Boundary`).
    pub b: usize,
    /// End of the first substep in contact [s].
    pub start: f64,
    /// End of the first substep out of contact [s]; `None` while it lasts.
    pub stop: Option<f64>,
}

/// The project's key of a Rapier contact pair; `None` for pairs the project ignores.
pub fn classify_pair(
    colliders: &ColliderSet,
    h1: ColliderHandle,
    h2: ColliderHandle,
) -> Option<(ContactKind, usize, usize)> {
    let k1 = ColliderKind::decode(colliders.get(h1)?.user_data)?;
    let k2 = ColliderKind::decode(colliders.get(h2)?.user_data)?;
    Some(match (k1, k2) {
        (ColliderKind::Agent(i), ColliderKind::Agent(j)) => (ContactKind::Agent, i.min(j), i.max(j)),
        (ColliderKind::Agent(i), ColliderKind::Obstacle(l)) | (ColliderKind::Obstacle(l), ColliderKind::Agent(i)) => {
            (ContactKind::Obstacle, i, l)
        }
        (ColliderKind::Agent(i), ColliderKind::Boundary) | (ColliderKind::Boundary, ColliderKind::Agent(i)) => {
            (ContactKind::Boundary, i, 0)
        }
        _ => return None,
    })
}

impl World {
    /// Contact bookkeeping at the end of a substep (rigid bodies). Rapier's narrow phase
    /// gives the candidate pairs; a pair is in contact when it touches within
    /// [`CONTACT_DISTANCE`]: measured on the exact spheres for agent–agent and
    /// agent–obstacle pairs (at the substep's end), and by Rapier's deepest contact point
    /// for the tiled boundary (the physical wall). Rapier's own collision events are not
    /// used: they also fire on predictive contacts, e.g. one substep before a fast body
    /// touches.
    pub(super) fn update_contacts(&mut self, t: f64, out: &mut Vec<ContactEvent>) {
        let colliders = &self.physics.colliders;
        let radius = |i: usize| self.scenario.agents[i].radius;
        let mut active = std::mem::take(&mut self.active_scratch);
        active.clear();
        for pair in self.physics.contact_pairs() {
            let Some(key) = classify_pair(colliders, pair.collider1, pair.collider2) else { continue };
            let gap = match key {
                (ContactKind::Agent, i, j) => dist(self.positions[i], self.positions[j]) - radius(i) - radius(j),
                (ContactKind::Obstacle, i, l) => {
                    let o = &self.scenario.obstacles[l];
                    dist(self.positions[i], o.center) - radius(i) - o.radius
                }
                (ContactKind::Boundary, _, _) => pair.find_deepest_contact().map_or(f64::INFINITY, |(_, c)| c.dist),
            };
            if gap <= CONTACT_DISTANCE {
                active.push(key);
            }
        }
        self.apply_active_contacts(&mut active, t, out);
        self.active_scratch = active;
    }

    /// Contact bookkeeping at the end of a substep (kinematic unicycles), on the exact
    /// geometry only: agent–agent and agent–obstacle spheres, and the exact workspace
    /// sphere, each in contact when its clearance is at most [`CONTACT_DISTANCE`].
    /// Kinematic bodies do not react to contacts, so there is no physical wall to consult.
    pub(super) fn update_contacts_exact(&mut self, t: f64, out: &mut Vec<ContactEvent>) {
        let radius = |i: usize| self.scenario.agents[i].radius;
        let mut active = std::mem::take(&mut self.active_scratch);
        active.clear();
        for &(i, j) in &self.close_pairs {
            if dist(self.positions[i], self.positions[j]) - radius(i) - radius(j) <= CONTACT_DISTANCE {
                active.push((ContactKind::Agent, i, j));
            }
        }
        let boundary = &self.monitor.current().per_agent[Kind::Boundary as usize];
        let obstacle = &self.monitor.current().per_agent[Kind::Obstacle as usize];
        let mut candidates = std::mem::take(&mut self.near_obstacles);
        for i in 0..self.n_agents() {
            // the agent's exact minimum over its obstacles rules out a contact unless it is
            // within reach (the slack covers the other order of the subtraction)
            if obstacle[i] <= CONTACT_DISTANCE + CLOSE_SLACK {
                let p = self.positions[i];
                let mut touch = |l: usize| {
                    let o = &self.scenario.obstacles[l];
                    if dist(p, o.center) - radius(i) - o.radius <= CONTACT_DISTANCE {
                        active.push((ContactKind::Obstacle, i, l));
                    }
                };
                // an obstacle in contact has its surface within r_i + CONTACT_DISTANCE of
                // p: among the rays' candidates when that is inside their reach
                match &self.obstacle_index {
                    Some(index) if radius(i) + 2.0 * CONTACT_DISTANCE < index.reach() => {
                        index.candidates(p, self.scenario.obstacles.len(), &mut candidates);
                        candidates.iter().for_each(|&l| touch(l as usize));
                    }
                    _ => (0..self.scenario.obstacles.len()).for_each(touch),
                }
            }
            if boundary[i] <= CONTACT_DISTANCE {
                active.push((ContactKind::Boundary, i, 0));
            }
        }
        self.near_obstacles = candidates;
        self.apply_active_contacts(&mut active, t, out);
        self.active_scratch = active;
    }

    /// Start and stop events: the changes between the open contacts and `active`.
    fn apply_active_contacts(
        &mut self,
        active: &mut Vec<(ContactKind, usize, usize)>,
        t: f64,
        out: &mut Vec<ContactEvent>,
    ) {
        active.sort_unstable();
        active.dedup();
        // Both lists are sorted by key: one merge finds the contacts that stopped (open,
        // not active) and those that started (active, not open), in key order.
        let open = std::mem::take(&mut self.open_contacts);
        let mut a = 0;
        for &(key, at) in &open {
            while a < active.len() && active[a] < key {
                a += 1;
            }
            if active.get(a) == Some(&key) {
                continue;
            }
            let is_open = |iv: &ContactInterval| (iv.kind, iv.a, iv.b) == key && iv.stop.is_none();
            // the interval pushed when the contact opened; the log may have been taken
            // since (`take_episode`), and then the latest open interval of this key is
            // searched (none in a fresh log)
            let iv = match self.contact_log.get(at) {
                Some(iv) if is_open(iv) => self.contact_log.get_mut(at),
                _ => self.contact_log.iter_mut().rev().find(|iv| is_open(iv)),
            };
            if let Some(iv) = iv {
                iv.stop = Some(t);
            }
            out.push(ContactEvent { kind: key.0, a: key.1, b: key.2, started: false, time: t });
        }
        let mut next = std::mem::take(&mut self.open_scratch);
        next.clear();
        let mut o = 0;
        for &key in active.iter() {
            while o < open.len() && open[o].0 < key {
                o += 1;
            }
            if let Some(&(k, at)) = open.get(o) {
                if k == key {
                    next.push((key, at));
                    continue;
                }
            }
            next.push((key, self.contact_log.len()));
            self.contact_log.push(ContactInterval { kind: key.0, a: key.1, b: key.2, start: t, stop: None });
            out.push(ContactEvent { kind: key.0, a: key.1, b: key.2, started: true, time: t });
        }
        self.open_contacts = next;
        self.open_scratch = open;
    }

    /// Count this substep's contacts: each (kind, agent) in an open contact once, into
    /// the episode's `contact_substeps` and the step's `in_contact`.
    pub(super) fn count_touches(&mut self, in_contact: &mut KindRows<bool>) {
        // (kind, agent) pairs in contact at this substep, each counted once
        self.touch_scratch.clear();
        for &((kind, a, b), _) in &self.open_contacts {
            let k = contact_kind_to_safety(kind) as usize;
            self.touch_scratch.push((k, a));
            if kind == ContactKind::Agent {
                self.touch_scratch.push((k, b));
            }
        }
        self.touch_scratch.sort_unstable();
        self.touch_scratch.dedup();
        for &(k, i) in &self.touch_scratch {
            self.contact_substeps[k][i] += 1;
            in_contact[k][i] = true;
        }
    }
}

fn contact_kind_to_safety(k: ContactKind) -> Kind {
    match k {
        ContactKind::Agent => Kind::Collision,
        ContactKind::Obstacle => Kind::Obstacle,
        ContactKind::Boundary => Kind::Boundary,
    }
}
