//! Structured QP solvers for the DNMPC's SCP subproblems.
//!
//! [`StageIpm`] is a stage-structured interior-point method for conic QPs with
//! optimal-control structure (dynamics coupling consecutive stages, every other row and
//! cone within one stage); the DNMPC hands it the lifted QP and falls back to Clarabel
//! when it refuses the structure ([`QpRefusal`]) or does not reach a solution.

mod stage_ipm;

pub(crate) use stage_ipm::column_offsets;
pub use stage_ipm::{
    Csc, QpRefusal, StageIpm, StageIpmSettings, StageIpmStatus, StageMap, Triplets, REDUCED_TOLERANCE_FACTOR,
    STALL_ITERATIONS,
};
