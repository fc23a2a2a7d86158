//! The scenario data model and its parser. Units are SI, angles radians. Each field's
//! doc gives its unit, default and range (`limits.rs` holds the ranges; `validate.rs`
//! checks them).

use serde_json::{json, Value};

use super::reader::{index, join, Reader};
use crate::dynamics::{Dynamics, DynamicsModel, RigidBody, Unicycle};

/// The spherical workspace B(p_W, r_W).
#[derive(Clone, Debug, PartialEq)]
pub struct Workspace {
    /// p_W [m]; default [0, 0, 0]; each coordinate in [`limits::COORDINATE`](super::limits::COORDINATE) (±1e5 m).
    pub center: [f64; 3],
    /// r_W [m]; required; in [`limits::RADIUS`](super::limits::RADIUS) ([1e-3, 1e5] m).
    pub radius: f64,
}

/// A static spherical obstacle B(p_O, r_O), unknown a priori to the agents.
#[derive(Clone, Debug, PartialEq)]
pub struct Obstacle {
    /// p_O [m] (2 or 3 entries); required; each coordinate in [`limits::COORDINATE`](super::limits::COORDINATE).
    pub center: [f64; 3],
    /// r_O [m]; required; in [`limits::RADIUS`](super::limits::RADIUS) ([1e-3, 1e5] m).
    pub radius: f64,
}

/// An additive disturbance w(t) entering the state derivative (see
/// [`Dynamics::disturbance_dim`] for where it enters each model).
#[derive(Clone, Debug, PartialEq)]
pub enum Disturbance {
    None,
    /// w(t) = amplitude · sin(frequency · t + phase) · direction (the paper's model).
    /// In the units of the model's w ([`Dynamics::disturbance_dim`]); sup ‖w‖ =
    /// |amplitude| · ‖direction‖ must lie in [`limits::DISTURBANCE`](super::limits::DISTURBANCE) ([0, 1e6]).
    Sinusoidal {
        /// Required; in [0, 1e6].
        amplitude: f64,
        /// [rad/s]; default 1; in [`limits::FREQUENCY`](super::limits::FREQUENCY) ([0, 1e6] rad/s).
        frequency: f64,
        /// [rad]; default 0; in [`limits::ANGLE`](super::limits::ANGLE) (±1e3 rad).
        phase: f64,
        /// Required; one entry per disturbance component, each in ±1e6.
        direction: Vec<f64>,
    },
    /// w drawn uniformly in the ball ‖w‖ ≤ bound, redrawn every physics substep, seeded.
    Uniform {
        /// Required; in [`limits::DISTURBANCE`](super::limits::DISTURBANCE) ([0, 1e6]).
        bound: f64,
    },
    /// w(t) = value.
    Constant {
        /// Required; one entry per component, each in ±1e6, ‖value‖ <= 1e6.
        value: Vec<f64>,
    },
}

impl Disturbance {
    /// w̄ = sup_t ‖w(t)‖, the bound used by the theory (Theorem condition 3).
    pub fn bound(&self) -> f64 {
        match self {
            Disturbance::None => 0.0,
            Disturbance::Sinusoidal { amplitude, direction, .. } => {
                amplitude.abs() * direction.iter().map(|x| x * x).sum::<f64>().sqrt()
            }
            Disturbance::Uniform { bound } => *bound,
            Disturbance::Constant { value } => value.iter().map(|x| x * x).sum::<f64>().sqrt(),
        }
    }

    pub fn to_json(&self) -> Value {
        match self {
            Disturbance::None => json!({"model": "none"}),
            Disturbance::Sinusoidal { amplitude, frequency, phase, direction } => json!({
                "model": "sinusoidal", "amplitude": amplitude, "frequency": frequency,
                "phase": phase, "direction": direction}),
            Disturbance::Uniform { bound } => json!({"model": "uniform", "bound": bound}),
            Disturbance::Constant { value } => json!({"model": "constant", "value": value}),
        }
    }
}

/// Differences between the plant (Rapier) and the nominal model (rigid bodies only).
#[derive(Clone, Debug, PartialEq)]
pub struct Mismatch {
    /// True mass = mass_scale × nominal mass; default 1; in [`limits::MISMATCH_SCALE`](super::limits::MISMATCH_SCALE)
    /// ([1e-3, 1e3]).
    pub mass_scale: f64,
    /// True principal inertia = inertia_scale × nominal inertia; default 1; in
    /// [1e-3, 1e3].
    pub inertia_scale: f64,
    /// Unmodelled linear damping [1/s] (Rapier's linear damping); default 0; in
    /// [`limits::DAMPING`](super::limits::DAMPING) ([0, 1e3] 1/s).
    pub linear_damping: f64,
    /// Unmodelled angular damping [1/s]; default 0; in [0, 1e3] 1/s.
    pub angular_damping: f64,
}

impl Default for Mismatch {
    fn default() -> Self {
        Mismatch { mass_scale: 1.0, inertia_scale: 1.0, linear_damping: 0.0, angular_damping: 0.0 }
    }
}

/// One agent: a sphere B(p_i, r_i) with its sensing, dynamics and task.
#[derive(Clone, Debug, PartialEq)]
pub struct AgentConfig {
    /// Default `agent_<i>`; unique.
    pub name: String,
    /// r_i [m]; default 0.5; in [`limits::RADIUS`](super::limits::RADIUS) ([1e-3, 1e5] m) and < r_W.
    pub radius: f64,
    /// d_i [m]: agents closer than this are sensed (R_i(t)); default 4 r_i; in
    /// [`limits::RANGE`](super::limits::RANGE) ((0, 2e5] m) and > max_ij (r_i + r_j) (Assumption 2).
    pub sensing_range: f64,
    /// b_i [m]: obstacle surface points closer than this are sensed; default 8 r_i; in
    /// (0, 2e5] m and > r_i.
    pub detection_range: f64,
    /// Default a rigid body of 1 kg (mass in [`limits::MASS`](super::limits::MASS) [1e-3, 1e6] kg, inertia
    /// default 2/5 m r² in [`limits::INERTIA`](super::limits::INERTIA) [1e-12, 1e18] kg·m², gravity default 0
    /// with each component in [`limits::GRAVITY`](super::limits::GRAVITY) ±1e3 m/s²).
    pub dynamics: DynamicsModel,
    /// ū_i: ‖u‖ ≤ ū_i; default 10; in [`limits::INPUT_BOUND`](super::limits::INPUT_BOUND) ((0, 1e6]).
    pub input_bound: f64,
    /// Full initial state z_i(0) in the paper's coordinates; required. Positions inside
    /// the workspace (Definition 1), headings/roll/yaw in [`limits::ANGLE`](super::limits::ANGLE) (±1e3 rad).
    pub initial: Vec<f64>,
    /// Full desired state z_i,des (velocities zero); required; the same ranges.
    pub goal: Vec<f64>,
    /// Per-agent disturbance; `None` uses the scenario's.
    pub disturbance: Option<Disturbance>,
    pub mismatch: Mismatch,
}

/// Control sampling and physics resolution.
#[derive(Clone, Debug, PartialEq)]
pub struct Timing {
    /// h [s]: inputs are held constant over one control period (zero-order hold); in
    /// [`limits::CONTROL_PERIOD`](super::limits::CONTROL_PERIOD) ([1e-4, 10] s), default 0.1. A controller bound to the
    /// scenario runs at this period.
    pub control_period: f64,
    /// Physics substeps per control period (safety metrics are evaluated at each); in
    /// 1..=[`MAX_SUBSTEPS`], default 10.
    pub substeps: u32,
}

/// Upper bound of `timing.substeps`: 1000 substeps of h = 0.1 s are a 0.1 ms physics
/// step, far below the time scales of the agents and of the stiffest contact (240 Hz);
/// more only slows the world down.
pub const MAX_SUBSTEPS: u64 = 1000;

/// Episode length and goal tolerances.
#[derive(Clone, Debug, PartialEq)]
pub struct Episode {
    /// Episode duration [s]; the number of control steps is duration / h rounded, so it
    /// must be at least h / 2 (one step) and at most [`limits::MAX_EPISODE_STEPS`](super::limits::MAX_EPISODE_STEPS) (10⁷)
    /// steps; default 10.
    pub duration: f64,
    /// ‖p − p_des‖ tolerance [m] for "goal reached"; default 0.1; in
    /// [`limits::POSITION_TOLERANCE`](super::limits::POSITION_TOLERANCE) ((0, 1e5] m).
    pub goal_position_tolerance: f64,
    /// Max wrapped angle error [rad] for "goal reached"; default 0.1; in
    /// [`limits::ANGLE_TOLERANCE`](super::limits::ANGLE_TOLERANCE) ((0, π] rad).
    pub goal_angle_tolerance: f64,
    /// Max speed ‖ṗ‖ [m/s] for "goal reached" (rigid bodies); default 0.1; in
    /// [`limits::SPEED_TOLERANCE`](super::limits::SPEED_TOLERANCE) ((0, 1e5] m/s).
    pub goal_speed_tolerance: f64,
}

/// Ray-cast obstacle sensing.
#[derive(Clone, Debug, PartialEq)]
pub struct Sensing {
    /// Rays per agent per control step (a ring in the plane for planar models,
    /// a Fibonacci sphere otherwise); in 1..=[`MAX_RAYS`], default 64.
    pub rays: u32,
    /// Standard deviation [m] of isotropic Gaussian noise added to each sensed point;
    /// in [`limits::NOISE`](super::limits::NOISE) ([0, 1e5] m), default 0.
    pub noise_std: f64,
    /// Sensed points kept per agent and obstacle for rendering (the fit uses all); in
    /// 1..=[`MAX_KEPT_POINTS`], default 256.
    pub max_points: u32,
}

/// Upper bound of `sensing.rays`: 100 000 rays on a Fibonacci sphere are 0.65° apart,
/// as dense as a 64-beam lidar's scan; every ray is cast each control step for each agent.
pub const MAX_RAYS: u64 = 100_000;

/// Upper bound of `sensing.max_points`: a plot shows a few thousand points per obstacle
/// at most, and the buffer is held for every agent and obstacle pair.
pub const MAX_KEPT_POINTS: u64 = 10_000;

/// A validated scenario.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    pub name: String,
    pub description: String,
    /// Default seed for `reset()` without a seed; any u64, default 0.
    pub seed: u64,
    pub workspace: Workspace,
    pub obstacles: Vec<Obstacle>,
    pub agents: Vec<AgentConfig>,
    /// ε [m], the margin of the constraint set Z_i; default 0.01; in
    /// [`limits::EPSILON`](super::limits::EPSILON) ((0, 1e5] m).
    pub epsilon: f64,
    pub disturbance: Disturbance,
    pub timing: Timing,
    pub episode: Episode,
    pub sensing: Sensing,
    /// N_i as agent indices: explicit, or R_i(0) by the paper's definition.
    pub neighbours: Vec<Vec<usize>>,
    pub neighbours_explicit: bool,
}

pub const TOP_KEYS: &[&str] = &[
    "name",
    "description",
    "seed",
    "workspace",
    "obstacles",
    "agents",
    "epsilon",
    "disturbance",
    "timing",
    "episode",
    "sensing",
    "neighbours",
];
const AGENT_KEYS: &[&str] = &[
    "name",
    "radius",
    "sensing_range",
    "detection_range",
    "dynamics",
    "input_bound",
    "initial",
    "goal",
    "disturbance",
    "mismatch",
];

impl Scenario {
    pub fn n_agents(&self) -> usize {
        self.agents.len()
    }
    pub fn model(&self) -> &dyn Dynamics {
        self.agents[0].dynamics.as_dyn()
    }
    pub fn steps(&self) -> usize {
        (self.episode.duration / self.timing.control_period).round() as usize
    }
    /// The disturbance acting on agent `i`.
    pub fn disturbance_of(&self, i: usize) -> &Disturbance {
        self.agents[i].disturbance.as_ref().unwrap_or(&self.disturbance)
    }

    /// The scenario as JSON, in the same schema the parser reads (round-trips).
    pub fn to_json(&self) -> Value {
        let agents: Vec<Value> = self
            .agents
            .iter()
            .map(|a| {
                let dynamics = match &a.dynamics {
                    DynamicsModel::Unicycle(_) => json!({"model": "unicycle"}),
                    DynamicsModel::RigidBody(rb) => json!({"model": "rigid_body", "mass": rb.mass,
                        "inertia": rb.inertia, "gravity": rb.gravity}),
                };
                let mut v = json!({
                    "name": a.name, "radius": a.radius, "sensing_range": a.sensing_range,
                    "detection_range": a.detection_range, "dynamics": dynamics,
                    "input_bound": a.input_bound, "initial": a.initial, "goal": a.goal,
                    "mismatch": {"mass_scale": a.mismatch.mass_scale, "inertia_scale": a.mismatch.inertia_scale,
                        "linear_damping": a.mismatch.linear_damping, "angular_damping": a.mismatch.angular_damping},
                });
                if let Some(d) = &a.disturbance {
                    v["disturbance"] = d.to_json();
                }
                v
            })
            .collect();
        let mut v = json!({
            "name": self.name, "description": self.description, "seed": self.seed,
            "workspace": {"center": self.workspace.center, "radius": self.workspace.radius},
            "obstacles": self.obstacles.iter().map(|o| json!({"center": o.center, "radius": o.radius})).collect::<Vec<_>>(),
            "agents": agents, "epsilon": self.epsilon, "disturbance": self.disturbance.to_json(),
            "timing": {"control_period": self.timing.control_period, "substeps": self.timing.substeps},
            "episode": {"duration": self.episode.duration, "goal_position_tolerance": self.episode.goal_position_tolerance,
                "goal_angle_tolerance": self.episode.goal_angle_tolerance, "goal_speed_tolerance": self.episode.goal_speed_tolerance},
            "sensing": {"rays": self.sensing.rays, "noise_std": self.sensing.noise_std, "max_points": self.sensing.max_points},
        });
        if self.neighbours_explicit {
            v["neighbours"] = json!(self.neighbours);
        }
        v
    }
}

fn parse_disturbance(r: &mut Reader, v: &Value, path: &str) -> Option<Disturbance> {
    let keys = ["model", "amplitude", "frequency", "phase", "direction", "bound", "value"];
    let m = r.object(v, path, &keys)?;
    let model = r.string_or(m, path, "model", "none");
    let allowed: &[&str] = match model.as_str() {
        "none" => &["model"],
        "sinusoidal" => &["model", "amplitude", "frequency", "phase", "direction"],
        "uniform" => &["model", "bound"],
        "constant" => &["model", "value"],
        other => {
            r.err(
                join(path, "model"),
                format!("unknown disturbance model `{other}`; expected none, sinusoidal, uniform or constant"),
            );
            return None;
        }
    };
    for k in m.keys() {
        if keys.contains(&k.as_str()) && !allowed.contains(&k.as_str()) {
            r.err(join(path, k), format!("does not apply to the `{model}` disturbance model"));
        }
    }
    Some(match model.as_str() {
        "none" => Disturbance::None,
        "sinusoidal" => {
            let amplitude = r.f64_req(m, path, "amplitude")?;
            let frequency = r.f64_or(m, path, "frequency", 1.0);
            let phase = r.f64_or(m, path, "phase", 0.0);
            let direction = r.vector_req(m, path, "direction", &[])?;
            Disturbance::Sinusoidal { amplitude, frequency, phase, direction }
        }
        "uniform" => Disturbance::Uniform { bound: r.f64_req(m, path, "bound")? },
        _ => Disturbance::Constant { value: r.vector_req(m, path, "value", &[])? },
    })
}

fn parse_dynamics(r: &mut Reader, v: &Value, path: &str, radius: f64) -> Option<DynamicsModel> {
    let m = r.object(v, path, &["model", "mass", "inertia", "gravity"])?;
    let model = r.string_or(m, path, "model", "rigid_body");
    match model.as_str() {
        "unicycle" => {
            for k in ["mass", "inertia", "gravity"] {
                if m.contains_key(k) {
                    r.err(join(path, k), "does not apply to the `unicycle` model (kinematic)");
                }
            }
            Some(DynamicsModel::Unicycle(Unicycle))
        }
        "rigid_body" => {
            let mass = r.f64_or(m, path, "mass", 1.0);
            let default_i = 0.4 * mass * radius * radius;
            let inertia = r.vec3_or(m, path, "inertia", [default_i; 3]);
            let gravity = r.vec3_or(m, path, "gravity", [0.0; 3]);
            Some(DynamicsModel::RigidBody(RigidBody { mass, inertia, gravity }))
        }
        other => {
            r.err(join(path, "model"), format!("unknown dynamics model `{other}`; expected unicycle or rigid_body"));
            None
        }
    }
}

/// Expand a configured pose (or full state) to the model's full state.
fn parse_state(
    r: &mut Reader,
    m: &serde_json::Map<String, Value>,
    path: &str,
    key: &str,
    model: &dyn Dynamics,
) -> Option<Vec<f64>> {
    let n = model.n_state();
    let pose = match model.name() {
        "rigid_body" => 6,
        _ => n,
    };
    let lens: Vec<usize> = if pose == n { vec![n] } else { vec![pose, n] };
    let mut v = r.vector_req(m, path, key, &lens)?;
    v.resize(n, 0.0);
    Some(v)
}

fn parse_agent(r: &mut Reader, v: &Value, path: &str, i: usize) -> Option<AgentConfig> {
    let m = r.object(v, path, AGENT_KEYS)?;
    let name = r.string_or(m, path, "name", &format!("agent_{i}"));
    let radius = r.f64_or(m, path, "radius", 0.5);
    let sensing_range = r.f64_or(m, path, "sensing_range", 4.0 * radius);
    let detection_range = r.f64_or(m, path, "detection_range", 8.0 * radius);
    let dynamics = match m.get("dynamics") {
        Some(d) => parse_dynamics(r, d, &join(path, "dynamics"), radius),
        None => Some(DynamicsModel::RigidBody(RigidBody::solid_sphere(1.0, radius))),
    };
    let input_bound = r.f64_or(m, path, "input_bound", 10.0);
    let disturbance = match m.get("disturbance") {
        Some(d) => Some(parse_disturbance(r, d, &join(path, "disturbance"))?),
        None => None,
    };
    let mut mismatch = Mismatch::default();
    if let Some(mm) = m.get("mismatch") {
        let mp = join(path, "mismatch");
        if let Some(o) = r.object(mm, &mp, &["mass_scale", "inertia_scale", "linear_damping", "angular_damping"]) {
            mismatch.mass_scale = r.f64_or(o, &mp, "mass_scale", 1.0);
            mismatch.inertia_scale = r.f64_or(o, &mp, "inertia_scale", 1.0);
            mismatch.linear_damping = r.f64_or(o, &mp, "linear_damping", 0.0);
            mismatch.angular_damping = r.f64_or(o, &mp, "angular_damping", 0.0);
        }
    }
    let dynamics = dynamics?;
    let initial = parse_state(r, m, path, "initial", dynamics.as_dyn());
    let goal = parse_state(r, m, path, "goal", dynamics.as_dyn());
    Some(AgentConfig {
        name,
        radius,
        sensing_range,
        detection_range,
        dynamics,
        input_bound,
        initial: initial?,
        goal: goal?,
        disturbance,
        mismatch,
    })
}

fn parse_neighbours(r: &mut Reader, v: &Value, agents: &[AgentConfig]) -> Option<Vec<Vec<usize>>> {
    let path = "neighbours";
    let list = r.array(v, path)?;
    if list.len() != agents.len() {
        r.err(path, format!("must list one neighbour set per agent ({}), got {}", agents.len(), list.len()));
        return None;
    }
    let mut out = Vec::with_capacity(list.len());
    for (i, set) in list.iter().enumerate() {
        let p = index(path, i);
        let items = r.array(set, &p)?;
        let mut ids = Vec::new();
        for (k, item) in items.iter().enumerate() {
            let pk = index(&p, k);
            let id = match item {
                Value::String(s) => agents.iter().position(|a| &a.name == s).or_else(|| {
                    r.err(&pk, format!("no agent named `{s}`"));
                    None
                }),
                Value::Number(n) => match n.as_u64() {
                    Some(x) if (x as usize) < agents.len() => Some(x as usize),
                    _ => {
                        r.err(&pk, format!("agent index must be in 0..{}, got {n}", agents.len()));
                        None
                    }
                },
                _ => {
                    r.err(&pk, "must be an agent name or a 0-based agent index");
                    None
                }
            };
            if let Some(id) = id {
                if id == i {
                    r.err(&pk, "an agent cannot be its own neighbour");
                } else if !ids.contains(&id) {
                    ids.push(id);
                }
            }
        }
        ids.sort_unstable();
        out.push(ids);
    }
    Some(out)
}

/// N_i = R_i(0) = { j ≠ i : ‖p_i(0) − p_j(0)‖ < d_i } (the paper's definition).
pub fn default_neighbours(agents: &[AgentConfig]) -> Vec<Vec<usize>> {
    let pos: Vec<[f64; 3]> = agents.iter().map(|a| a.dynamics.as_dyn().position(&a.initial)).collect();
    (0..agents.len())
        .map(|i| {
            (0..agents.len())
                .filter(|&j| j != i && crate::geometry::dist(pos[i], pos[j]) < agents[i].sensing_range)
                .collect()
        })
        .collect()
}

pub(super) fn parse(r: &mut Reader, v: &Value) -> Option<Scenario> {
    let top = r.object(v, "", TOP_KEYS)?;
    let name = r.string_or(top, "", "name", "scenario");
    let description = r.string_or(top, "", "description", "");
    let seed = r.uint_or(top, "", "seed", 0);

    let workspace = match top.get("workspace") {
        None => {
            r.err("workspace", "is required");
            None
        }
        Some(w) => r.object(w, "workspace", &["center", "radius"]).map(|m| Workspace {
            center: r.vec3_or(m, "workspace", "center", [0.0; 3]),
            radius: r.f64_req(m, "workspace", "radius").unwrap_or(f64::NAN),
        }),
    };

    let mut obstacles = Vec::new();
    if let Some(list) = top.get("obstacles") {
        if let Some(items) = r.array(list, "obstacles") {
            for (i, o) in items.iter().enumerate() {
                let p = index("obstacles", i);
                if let Some(m) = r.object(o, &p, &["center", "radius"]) {
                    let center = r.vector_req(m, &p, "center", &[2, 3]);
                    let radius = r.f64_req(m, &p, "radius");
                    if let (Some(c), Some(radius)) = (center, radius) {
                        let center = [c[0], c[1], c.get(2).copied().unwrap_or(0.0)];
                        obstacles.push(Obstacle { center, radius });
                    }
                }
            }
        }
    }

    let mut agents = Vec::new();
    let mut agents_ok = true;
    match top.get("agents") {
        None => {
            r.err("agents", "is required");
            agents_ok = false;
        }
        Some(list) => {
            if let Some(items) = r.array(list, "agents") {
                for (i, a) in items.iter().enumerate() {
                    match parse_agent(r, a, &index("agents", i), i) {
                        Some(a) => agents.push(a),
                        None => agents_ok = false,
                    }
                }
            } else {
                agents_ok = false;
            }
        }
    }

    let epsilon = r.f64_or(top, "", "epsilon", 0.01);
    let disturbance = match top.get("disturbance") {
        Some(d) => parse_disturbance(r, d, "disturbance").unwrap_or(Disturbance::None),
        None => Disturbance::None,
    };
    let mut timing = Timing { control_period: 0.1, substeps: 10 };
    if let Some(t) = top.get("timing") {
        if let Some(m) = r.object(t, "timing", &["control_period", "substeps"]) {
            timing.control_period = r.f64_or(m, "timing", "control_period", 0.1);
            timing.substeps = r.count_or(m, "timing", "substeps", 10, 1..=MAX_SUBSTEPS) as u32;
        }
    }
    let mut episode =
        Episode { duration: 10.0, goal_position_tolerance: 0.1, goal_angle_tolerance: 0.1, goal_speed_tolerance: 0.1 };
    if let Some(e) = top.get("episode") {
        let keys = ["duration", "goal_position_tolerance", "goal_angle_tolerance", "goal_speed_tolerance"];
        if let Some(m) = r.object(e, "episode", &keys) {
            episode.duration = r.f64_or(m, "episode", "duration", 10.0);
            episode.goal_position_tolerance = r.f64_or(m, "episode", "goal_position_tolerance", 0.1);
            episode.goal_angle_tolerance = r.f64_or(m, "episode", "goal_angle_tolerance", 0.1);
            episode.goal_speed_tolerance = r.f64_or(m, "episode", "goal_speed_tolerance", 0.1);
        }
    }
    let mut sensing = Sensing { rays: 64, noise_std: 0.0, max_points: 256 };
    if let Some(s) = top.get("sensing") {
        if let Some(m) = r.object(s, "sensing", &["rays", "noise_std", "max_points"]) {
            sensing.rays = r.count_or(m, "sensing", "rays", 64, 1..=MAX_RAYS) as u32;
            sensing.noise_std = r.f64_or(m, "sensing", "noise_std", 0.0);
            sensing.max_points = r.count_or(m, "sensing", "max_points", 256, 1..=MAX_KEPT_POINTS) as u32;
        }
    }

    let workspace = workspace?;
    if !agents_ok {
        return None;
    }
    let (neighbours, neighbours_explicit) = match top.get("neighbours") {
        Some(v) => (parse_neighbours(r, v, &agents)?, true),
        None => (default_neighbours(&agents), false),
    };
    Some(Scenario {
        name,
        description,
        seed,
        workspace,
        obstacles,
        agents,
        epsilon,
        disturbance,
        timing,
        episode,
        sensing,
        neighbours,
        neighbours_explicit,
    })
}
