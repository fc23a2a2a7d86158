//! What one agent may know: its local view. Controllers (the DNMPC of `mpc/`, the
//! simple reference laws) read only this type, so "no global information" is enforced
//! by construction: there is no path from a `LocalView` to the world.

use crate::config::Workspace;

/// The measured state of another agent j ∈ R_i(t) ∪ N_i (Assumption 4, item 1).
#[derive(Clone, Debug, PartialEq)]
pub struct SensedAgent {
    /// Index of agent j in the scenario.
    pub index: usize,
    /// r_j [m].
    pub radius: f64,
    /// z_j(t) in the paper's coordinates.
    pub state: Vec<f64>,
    /// p_j(t).
    pub position: [f64; 3],
    /// True when j ∈ N_i (a neighbour whose connectivity must be kept).
    pub is_neighbour: bool,
    /// True when j ∈ R_i(t) (within d_i now).
    pub in_range: bool,
}

/// An obstacle as agent i reconstructed it from its sensed surface points
/// (least-squares sphere fit; circle fit in the plane for planar models).
#[derive(Clone, Debug, PartialEq)]
pub struct ReconstructedObstacle {
    /// Stable id of the obstacle (data association is ideal: the ray knows what it hit).
    pub id: usize,
    pub center: [f64; 3],
    pub radius: f64,
    /// Surface points used by the fit so far.
    pub n_points: usize,
    /// RMS distance of the points to the fitted surface [m].
    pub rms_residual: f64,
}

/// Everything agent i knows at a sampling time t_k.
#[derive(Clone, Debug, PartialEq)]
pub struct LocalView {
    pub agent: usize,
    pub time: f64,
    /// Own z_i(t_k) and z_i,des.
    pub state: Vec<f64>,
    pub goal: Vec<f64>,
    pub radius: f64,
    pub sensing_range: f64,
    pub detection_range: f64,
    pub input_bound: f64,
    /// ε of Z_i.
    pub epsilon: f64,
    /// N_i (fixed from t = 0), as agent indices.
    pub neighbours: Vec<usize>,
    /// Agents in R_i(t_k) ∪ N_i, sorted by index.
    pub sensed: Vec<SensedAgent>,
    /// Obstacles reconstructed so far (only those with enough points for a fit).
    pub obstacles: Vec<ReconstructedObstacle>,
    /// The workspace boundary B(p_W, r_W) (known a priori).
    pub workspace: Workspace,
}
