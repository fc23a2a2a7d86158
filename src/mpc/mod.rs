//! The paper's robust decentralized NMPC (section 4): per-agent FHOCPs with tightened
//! constraints and terminal sets, solved by sequential convex programming (each SOCP by
//! the stage-structured interior point of [`qp`], Clarabel as its fallback),
//! exchanged plans in a sequential or concurrent flow, and the theory certificate of
//! Theorem 2.
//!
//! Data flow: [`config`] (controller JSON) → [`certificate::design_agent`] (terminal
//! ingredients, L_g, ε values) → [`fhocp::DnmpcController`] (one agent: LocalView +
//! received plans → input, plan, report; its QP rows are written by `constraints`, one
//! file per constraint family) → [`flow::DnmpcPolicy`] (all agents: order,
//! plan exchange, faults, bandwidth). The closed loops (world or nominal plant) are
//! `crate::rollout`'s.

pub mod certificate;
pub mod config;
mod constraints;
pub mod deadlock;
pub mod discretize;
pub mod fhocp;
pub mod flow;
pub mod formation;
mod goal_frame;
pub mod guidance;
pub mod plans;
pub mod qp;
pub mod terminal;
pub mod tube;

pub use certificate::{certify, design_agent, AgentDesign, Certificate};
pub use config::ControllerConfig;
pub use fhocp::{DnmpcController, Fallback, FallbackReason, SolveOutput, SolveReport, SolveStatus};
pub use flow::{DnmpcPolicy, StepDiagnostics};
pub use plans::{Plan, PlanInbox};
pub use tube::{largest_admissible_disturbance, tube_radius};

use crate::config::ConfigError;

/// Why a controller could not be built or run.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum MpcError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("agent {agent} does not exist (the scenario has {n_agents} agents)")]
    BadAgent { agent: usize, n_agents: usize },
    #[error("agent {agent}: cannot design the controller: {message}")]
    Design { agent: usize, message: String },
    #[error("agent {agent}: bad local view: {message}")]
    BadView { agent: usize, message: String },
    #[error("flow: {0}")]
    Flow(String),
}
