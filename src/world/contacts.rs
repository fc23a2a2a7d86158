//! Rapier contacts mapped to the project's pairs (agent–agent, agent–obstacle,
//! agent–boundary), with start and stop times.

use rapier3d_f64::prelude::*;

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

/// The kind of a contact pair.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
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

/// A contact over an interval; `stop` is `None` while it lasts.
#[derive(Clone, Debug, PartialEq)]
pub struct ContactInterval {
    pub kind: ContactKind,
    pub a: usize,
    pub b: usize,
    pub start: f64,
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
