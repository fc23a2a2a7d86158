//! The episode's metrics, built from the safety monitor's statistics and the world's
//! own bookkeeping (contacts, effort, saturation, goal status).

use serde_json::{json, Value};

use super::{ContactInterval, World};
use crate::safety::{Kind, SafetyMonitor};

impl World {
    /// Episode metrics so far (see the README's metrics table).
    pub fn episode_metrics(&self) -> Value {
        self.metrics_parts().to_json()
    }

    /// The episode's metrics record, taken out of the world (no copy): for a world that is
    /// reset right after, as a batch does at an episode's end. Until that reset, the
    /// world's own metrics start from empty.
    pub fn take_episode(&mut self) -> EpisodeRecord {
        let fresh = SafetyMonitor::new(self.monitor.spec().clone());
        EpisodeRecord {
            monitor: std::mem::replace(&mut self.monitor, fresh),
            contact_substeps: std::mem::take(&mut self.contact_substeps),
            contact_log: std::mem::take(&mut self.contact_log),
            effort: self.effort.clone(),
            saturation_count: self.saturation_count.clone(),
            settled_since: self.settled_since.clone(),
            names: self.scenario.agents.iter().map(|a| a.name.clone()).collect(),
            time: self.time,
            steps: self.step_count,
            dt: self.scenario.timing.control_period / self.scenario.timing.substeps as f64,
            epsilon: self.scenario.epsilon,
        }
    }

    fn metrics_parts(&self) -> MetricsParts<'_> {
        MetricsParts {
            monitor: &self.monitor,
            contact_substeps: &self.contact_substeps,
            contact_log: &self.contact_log,
            effort: &self.effort,
            saturation_count: &self.saturation_count,
            settled_since: &self.settled_since,
            names: self.scenario.agents.iter().map(|a| a.name.as_str()).collect(),
            time: self.time,
            steps: self.step_count,
            dt: self.scenario.timing.control_period / self.scenario.timing.substeps as f64,
            epsilon: self.scenario.epsilon,
        }
    }
}

/// What an episode's metrics are made of, taken out of a world at the episode's end
/// ([`World::take_episode`]): the JSON is built only when asked for ([`EpisodeRecord::to_json`]).
#[derive(Clone, Debug)]
pub struct EpisodeRecord {
    monitor: SafetyMonitor,
    contact_substeps: [Vec<u64>; 5],
    contact_log: Vec<ContactInterval>,
    effort: Vec<f64>,
    saturation_count: Vec<u64>,
    settled_since: Vec<Option<f64>>,
    names: Vec<String>,
    time: f64,
    steps: usize,
    dt: f64,
    epsilon: f64,
}

impl EpisodeRecord {
    /// The metrics, exactly as [`World::episode_metrics`] gave them at the episode's end.
    pub fn to_json(&self) -> Value {
        MetricsParts {
            monitor: &self.monitor,
            contact_substeps: &self.contact_substeps,
            contact_log: &self.contact_log,
            effort: &self.effort,
            saturation_count: &self.saturation_count,
            settled_since: &self.settled_since,
            names: self.names.iter().map(String::as_str).collect(),
            time: self.time,
            steps: self.steps,
            dt: self.dt,
            epsilon: self.epsilon,
        }
        .to_json()
    }
}

struct MetricsParts<'a> {
    monitor: &'a SafetyMonitor,
    contact_substeps: &'a [Vec<u64>; 5],
    contact_log: &'a [ContactInterval],
    effort: &'a [f64],
    saturation_count: &'a [u64],
    settled_since: &'a [Option<f64>],
    names: Vec<&'a str>,
    time: f64,
    steps: usize,
    dt: f64,
    epsilon: f64,
}

impl MetricsParts<'_> {
    fn to_json(&self) -> Value {
        let mut safety = self.monitor.to_json();
        let dt = self.dt;
        let n = self.names.len();
        for i in 0..n {
            for kind in [Kind::Collision, Kind::Obstacle, Kind::Boundary] {
                let c = self.contact_substeps[kind as usize][i];
                safety["agents"][i][kind.name()]["contact_substeps"] = json!(c);
                safety["agents"][i][kind.name()]["contact_time"] = json!(c as f64 * dt);
            }
        }
        for kind in [Kind::Collision, Kind::Obstacle, Kind::Boundary] {
            let total: u64 = self.contact_substeps[kind as usize].iter().sum();
            safety["totals"][kind.name()]["contact_substeps"] = json!(total);
        }
        let agents: Vec<Value> = (0..n)
            .map(|i| {
                json!({
                    "name": self.names[i],
                    "goal_reached": self.settled_since[i].is_some(),
                    "time_to_goal": self.settled_since[i],
                    "control_effort": self.effort[i],
                    "saturation_count": self.saturation_count[i],
                    "margins": safety["agents"][i],
                })
            })
            .collect();
        let contacts: Vec<Value> = self
            .contact_log
            .iter()
            .map(|c| json!({"kind": c.kind.name(), "a": c.a, "b": c.b, "start": c.start, "stop": c.stop}))
            .collect();
        json!({
            "time": self.time,
            "steps": self.steps,
            "substeps": self.monitor.substeps,
            "epsilon": self.epsilon,
            "agents": agents,
            "totals": safety["totals"],
            "pairs": safety["pairs"],
            "contacts": contacts,
            "all_goals_reached": self.settled_since.iter().all(|s| s.is_some()),
        })
    }
}
