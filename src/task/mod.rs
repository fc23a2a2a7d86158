//! The learning task on top of a [`World`](crate::world::World) (observations, rewards,
//! costs, terminations, episode seeding and scenario randomisation) and many worlds
//! stepped together (rayon).
//!
//! [`Task`] holds everything of an episode that is not physics, so that the single
//! environment (Python `navigation_v0`, whose `world` is a `swarmpc.World`) and the
//! batch ([`Batch`], Python `VectorEnv`) run the very same code: a batch of B worlds
//! equals B single environments with the same seeds, bit for bit.
//!
//! Seeding: `reset(Some(s))` starts a seed sequence at s (episode seed s); every later
//! `reset(None)` — including automatic resets in a batch — takes the next seed of that
//! sequence. Seeds drive the world's random disturbance and sensing noise and, with
//! randomisation on, the scenario generator.
//!
//! Files: `settings.rs` (the task's JSON settings and their resolution against a
//! scenario), `task.rs` ([`Task`]), `observation.rs` (the observation vector),
//! `batch.rs` ([`Env`], [`Batch`]).

mod batch;
pub mod observation;
mod settings;
#[allow(clippy::module_inception, reason = "each file is named after what it holds; task.rs holds Task")]
mod task;

pub use batch::{Batch, BatchError, BatchOut, Env};
pub use observation::{ObservationSpec, Observer};
pub use settings::{ObservationSettings, RandomizeSettings, RewardSettings, TaskSettings};
pub use task::{StepOut, StepRows, Task};

/// The paper's scenario, for the unit tests.
#[cfg(test)]
fn paper_scenario() -> crate::config::Scenario {
    crate::config::Scenario::from_path(
        concat!(env!("CARGO_MANIFEST_DIR"), "/configs/scenarios/paper_unicycle.json").as_ref(),
    )
    .unwrap()
}
