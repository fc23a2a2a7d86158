//! The simulated world (Rapier): agents, obstacles, boundary, disturbances, contacts,
//! sensing.

pub mod view;
pub use view::{LocalView, ReconstructedObstacle, SensedAgent};
