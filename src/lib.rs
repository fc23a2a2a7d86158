//! swarmpc: spherical rigid-body agents among spherical obstacles in a spherical
//! workspace (Rapier), exact safety metrics, and the paper's decentralized NMPC.
//!
//! The pure core has no Python dependency; `src/python/` (feature `python`) is the
//! binding layer only.

pub mod config;
pub mod dynamics;
pub mod geometry;
pub mod interrupt;
pub mod linalg;
pub mod prefetch;
pub mod rng;
pub mod safety;

pub use config::{ConfigError, ConfigIssue, Scenario};
pub mod cbf;
pub mod mpc;
pub mod rollout;
pub mod task;
pub mod world;

#[cfg(feature = "python")]
mod python;
