//! The ranges of the scenario's numeric fields, in one place: validation checks every
//! field against them (naming the field and the range), the field docs in `scenario.rs`
//! cite them, the random generator checks its ranges against them, and the memory a
//! world would hold is estimated here and refused above [`MEMORY_LIMIT_BYTES`].
//!
//! The ranges are wide — far beyond any robot swarm — and finite: inside them no
//! product the plant or the controller forms overflows (squares of lengths stay below
//! 1e11, accelerations ū/m + ‖g‖ + w̄ below 1e10), an angle keeps sub-microradian
//! resolution, and the unwrapped heading still moves when ω dt is added to it.

use std::fmt;

/// A closed or half-open interval with its unit, for range checks and their messages.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limit {
    pub lo: f64,
    /// true: x > lo; false: x >= lo.
    pub lo_open: bool,
    pub hi: f64,
    /// Unit for messages ("m", "s", ""), empty when dimensionless.
    pub unit: &'static str,
}

impl Limit {
    const fn open(lo: f64, hi: f64, unit: &'static str) -> Limit {
        Limit { lo, lo_open: true, hi, unit }
    }
    const fn closed(lo: f64, hi: f64, unit: &'static str) -> Limit {
        Limit { lo, lo_open: false, hi, unit }
    }

    /// x lies in the interval (false for NaN).
    pub fn contains(&self, x: f64) -> bool {
        let above = if self.lo_open { x > self.lo } else { x >= self.lo };
        above && x <= self.hi
    }

    /// Why `x` is outside, in the words of the existing messages: "must be > 0" for a
    /// lower bound of 0, "must be <= 100000 m" above, the whole interval otherwise.
    pub fn violation(&self, x: f64) -> Option<String> {
        if self.contains(x) {
            return None;
        }
        let unit = if self.unit.is_empty() { String::new() } else { format!(" {}", self.unit) };
        let above = if self.lo_open { x > self.lo } else { x >= self.lo };
        let got = number(x);
        Some(if above && self.lo >= 0.0 {
            format!("must be <= {}{unit}, got {got}", number(self.hi))
        } else if !above && self.lo == 0.0 {
            format!("must be {} 0, got {got}", if self.lo_open { ">" } else { ">=" })
        } else if self.lo > 0.0 && x <= 0.0 {
            format!("must be > 0 (in {self}), got {got}")
        } else {
            format!("must be in {self}, got {got}")
        })
    }
}

/// A number as in messages: plain (`0.001`, `100000`), exponent form beyond (`1e308`).
pub fn number(x: f64) -> String {
    if x != 0.0 && x.is_finite() && !(1e-4..1e16).contains(&x.abs()) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

impl fmt::Display for Limit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let open = if self.lo_open { "(" } else { "[" };
        write!(f, "{open}{}, {}]", number(self.lo), number(self.hi))?;
        if !self.unit.is_empty() {
            write!(f, " {}", self.unit)?;
        }
        Ok(())
    }
}

/// Largest length [m]: workspace radius, |coordinate| of a centre, radii, ε, goal
/// position tolerance, sensing noise (100 km).
pub const MAX_LENGTH: f64 = 1e5;
/// Smallest radius [m] of the workspace, an obstacle or an agent (1 mm).
pub const MIN_RADIUS: f64 = 1e-3;
/// Largest sensing or detection range [m]: a workspace diameter.
pub const MAX_RANGE: f64 = 2.0 * MAX_LENGTH;
/// Largest |angle| [rad] of a configured heading, roll or yaw, and of a disturbance's
/// phase (resolution there is still ~1e-13 rad).
pub const MAX_ANGLE: f64 = 1e3;

/// Radii of the workspace, obstacles and agents [m].
pub const RADIUS: Limit = Limit::closed(MIN_RADIUS, MAX_LENGTH, "m");
/// |coordinate| of the workspace's and the obstacles' centres [m].
pub const COORDINATE: Limit = Limit::closed(-MAX_LENGTH, MAX_LENGTH, "m");
/// d_i and b_i [m] (and d_i > max (r_i + r_j), b_i > r_i, checked separately).
pub const RANGE: Limit = Limit::open(0.0, MAX_RANGE, "m");
/// |heading|, |roll|, |yaw| at the start and the goal [rad] (pitch: |θ| < π/2 − ε).
pub const ANGLE: Limit = Limit::closed(-MAX_ANGLE, MAX_ANGLE, "rad");
/// ε, the margin of Z_i [m] (also an angle margin for the pitch, π/2 − ε).
pub const EPSILON: Limit = Limit::open(0.0, MAX_LENGTH, "m");
/// ū_i: the input bound [N and N·m for a rigid body, m/s and rad/s for a unicycle]; below
/// 1e-6 the projection onto ‖u‖ ≤ ū_i of a large request would underflow to zero.
pub const INPUT_BOUND: Limit = Limit::closed(1e-6, 1e6, "");
/// Mass of a rigid body [kg].
pub const MASS: Limit = Limit::closed(1e-3, 1e6, "kg");
/// Each principal inertia [kg·m²]; covers the default 2/5 m r² of every mass and radius
/// in range.
pub const INERTIA: Limit = Limit::closed(1e-12, 1e18, "kg·m²");
/// Each component of gravity [m/s²] (100 g).
pub const GRAVITY: Limit = Limit::closed(-1e3, 1e3, "m/s²");
/// The plant's mass and inertia scales against the nominal model.
pub const MISMATCH_SCALE: Limit = Limit::closed(1e-3, 1e3, "");
/// Unmodelled linear and angular damping [1/s].
pub const DAMPING: Limit = Limit::closed(0.0, 1e3, "1/s");
/// sup_t ‖w(t)‖ and every component and amplitude of a disturbance [m/s or m/s², rad/s
/// or rad/s², the model's w].
pub const DISTURBANCE: Limit = Limit::closed(0.0, 1e6, "");
/// Each component of a disturbance's direction or value (the bound ‖w‖ is checked
/// against [`DISTURBANCE`] as well).
pub const DISTURBANCE_COMPONENT: Limit = Limit::closed(-1e6, 1e6, "");
/// Angular frequency of a sinusoidal disturbance [rad/s].
pub const FREQUENCY: Limit = Limit::closed(0.0, 1e6, "rad/s");
/// h, the control period [s].
pub const CONTROL_PERIOD: Limit = Limit::closed(1e-4, 10.0, "s");
/// Most control steps in an episode (duration / h): 10⁷ steps are 11.6 days at h = 0.1 s.
pub const MAX_EPISODE_STEPS: f64 = 1e7;
/// Goal position tolerance [m] and sensing noise standard deviation [m].
pub const POSITION_TOLERANCE: Limit = Limit::open(0.0, MAX_LENGTH, "m");
/// Sensing noise standard deviation [m].
pub const NOISE: Limit = Limit::closed(0.0, MAX_LENGTH, "m");
/// Goal angle tolerance [rad]: a wrapped angle error is at most π.
pub const ANGLE_TOLERANCE: Limit = Limit::open(0.0, std::f64::consts::PI, "rad");
/// Goal speed tolerance [m/s].
pub const SPEED_TOLERANCE: Limit = Limit::open(0.0, 1e5, "m/s");

/// Memory a config may ask for [bytes]: a world (a scenario's estimate), a controller
/// bound to a scenario (all agents' workspaces) or a batch of worlds, estimated at load
/// (4 GiB).
pub const MEMORY_LIMIT_BYTES: u64 = 4 << 30;

/// Bytes as "5.2 GiB" for messages.
pub fn gib(bytes: f64) -> String {
    format!("{:.2} GiB", bytes / (1u64 << 30) as f64)
}

/// Most agents in a scenario. The world's step costs O(N) (spatial grids), loading a
/// scenario O(N²) (the pairwise checks of Definitions 1–2 and the default N_i): about a
/// second at this size.
pub const MAX_AGENTS: usize = 10_000;

/// Worlds of up to this many agents keep every agent pair's and agent–obstacle pair's
/// statistics (N(N−1)/2 and N·L entries); larger ones those of the pairs that come within
/// reach (`safety::PairTable`).
pub const ALL_PAIRS_MAX_AGENTS: usize = 64;

/// Listed pairs per agent assumed by the estimate of a large world's sparse pair table.
pub const NEAR_PAIRS_PER_AGENT: f64 = 64.0;

/// A world's fixed part [bytes]: Rapier's pipeline, sets and parameters, the step
/// report's and the views' buffers, before any per-agent data.
pub const WORLD_BASE_BYTES: f64 = 65_536.0;

impl super::Scenario {
    /// The bytes a world of this scenario holds (see [`world_memory`]) and the field
    /// whose term is the largest.
    pub fn memory_estimate(&self) -> (f64, &'static str) {
        world_memory(
            self.n_agents(),
            self.obstacles.len(),
            self.sensed_obstacles_estimate(),
            self.sensing.rays as usize,
            self.sensing.max_points as usize,
            self.neighbours.iter().map(Vec::len).sum(),
        )
    }

    /// Σ over agents of the obstacles whose surface lies within b_i of the agent's route
    /// (the segment from its start to its goal): the fits a world is expected to hold. An
    /// estimate: an agent driven off its route senses others.
    pub fn sensed_obstacles_estimate(&self) -> usize {
        let mut count = 0;
        for a in &self.agents {
            let m = a.dynamics.as_dyn();
            if a.initial.len() != m.n_state() || a.goal.len() != m.n_state() {
                count += self.obstacles.len(); // malformed (reported elsewhere): every obstacle
                continue;
            }
            let (p, q) = (m.position(&a.initial), m.position(&a.goal));
            let d = crate::geometry::sub(q, p);
            let dd = crate::geometry::dot(d, d);
            for o in &self.obstacles {
                let t = if dd > 0.0 {
                    (crate::geometry::dot(crate::geometry::sub(o.center, p), d) / dd).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let x = crate::geometry::add(p, crate::geometry::scale(d, t));
                count += (crate::geometry::dist(x, o.center) - o.radius < a.detection_range) as usize;
            }
        }
        count
    }
}

/// What a world of this shape holds, in bytes (an estimate of the buffers that grow
/// with the config; Rapier's per-body data at a flat rate): the safety monitor's pair
/// statistics (up to [`ALL_PAIRS_MAX_AGENTS`] agents every pair's, N(N−1)/2 minima and
/// N·L statistics; beyond, [`NEAR_PAIRS_PER_AGENT`] listed pairs per agent and each
/// sensed obstacle's), per sensed (agent, obstacle) pair (`sensed`, see
/// [`Scenario::sensed_obstacles_estimate`](super::Scenario::sensed_obstacles_estimate))
/// its sphere fit with up to `max_points` kept points, per agent the last scan of up to
/// `rays` points, the rays' directions, and per (i, j ∈ N_i) pair its range statistics.
/// The largest term names the field to lower.
pub fn world_memory(
    n_agents: usize,
    n_obstacles: usize,
    sensed: usize,
    rays: usize,
    max_points: usize,
    neighbour_pairs: usize,
) -> (f64, &'static str) {
    let (n, l, sensed, rays, pts) =
        (n_agents as f64, n_obstacles as f64, sensed as f64, rays as f64, max_points as f64);
    let pairs = if n_agents <= ALL_PAIRS_MAX_AGENTS {
        // the minima and the per-pair contact bookkeeping, and every obstacle pair's statistics
        8.0 * n * (n - 1.0) / 2.0 * 3.0 + 72.0 * n * l
    } else {
        // the grids, the listed agent pairs (index and minimum) and obstacle pairs
        n * (96.0 + 16.0 * NEAR_PAIRS_PER_AGENT) + 80.0 * sensed
    };
    let fits = sensed * (64.0 + 256.0 + 24.0 * pts);
    let scans = 24.0 * rays * (n + 1.0);
    let bodies = WORLD_BASE_BYTES + 4096.0 * n + 1024.0 * l;
    // the pair, its minimum and its (hard, tight) counts
    let ranges = 80.0 * neighbour_pairs as f64;
    let terms = [
        (pairs, "agents"),
        (fits, "sensing.max_points"),
        (scans, "sensing.rays"),
        (bodies, "agents"),
        (ranges, "neighbours"),
    ];
    let worst = terms.iter().fold(terms[0], |a, b| if b.0 > a.0 { *b } else { a });
    (pairs + fits + scans + bodies + ranges, worst.1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits_state_their_interval_and_unit() {
        assert_eq!(RADIUS.violation(0.5), None);
        assert_eq!(RADIUS.violation(2e5).unwrap(), "must be <= 100000 m, got 200000");
        assert_eq!(RADIUS.violation(1e-4).unwrap(), "must be in [0.001, 100000] m, got 0.0001");
        assert_eq!(EPSILON.violation(0.0).unwrap(), "must be > 0, got 0");
        assert_eq!(DAMPING.violation(-1.0).unwrap(), "must be >= 0, got -1");
        assert!(RADIUS.violation(f64::NAN).is_some());
        assert_eq!(gib(MEMORY_LIMIT_BYTES as f64), "4.00 GiB");
    }
}
