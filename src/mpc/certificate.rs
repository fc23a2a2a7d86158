//! The theory certificate: every constant Theorem 2 needs, computed (or taken from the
//! config, labelled as such) for each agent of a scenario, and whether the theorem's
//! conditions hold. [`design_agent`] is the same computation as the controller uses,
//! so the certificate describes exactly the controller that runs.

use nalgebra::DMatrix;
use serde::Serialize;

use super::config::{Constant, ControllerConfig, Horizon, SpeedLimit, TerminalWeight, MAX_GROWTH_EXPONENT};
use super::terminal::{discrete_lqr, equilibrium_input, linearise_at_goal, Lqr};
use super::tube::{guarantee, largest_admissible_disturbance, TighteningProfile};
use super::MpcError;
use crate::config::{ConfigError, ConfigIssue, Scenario};
use crate::dynamics::{rk4_step, Dynamics};
use crate::geometry::dist;
use crate::rng::Rng;

/// The per-agent design constants the controller runs with.
#[derive(Clone, Debug)]
pub struct AgentDesign {
    pub agent: usize,
    /// h, T_p and N on the scenario the design is for.
    pub horizon: Horizon,
    /// P of V(e) = eᵀPe.
    pub p: DMatrix<f64>,
    /// K of κ(e) = u_eq + K e, when the linearisation at the goal is stabilizable.
    pub terminal_gain: Option<DMatrix<f64>>,
    pub u_eq: Vec<f64>,
    pub lqr: LqrSummary,
    pub eps_omega: f64,
    pub eps_omega_source: String,
    pub eps_psi: Option<f64>,
    pub eps_psi_source: String,
    pub lipschitz_g: f64,
    pub lipschitz_g_source: String,
    pub lipschitz_v: Option<f64>,
    pub lipschitz_v_source: String,
    pub disturbance_bound: f64,
    pub disturbance_bound_source: String,
    /// ū, the agent's input bound (read by the `incremental` tightening).
    pub input_bound: f64,
    /// The controller's `speed_limit` resolved on the scenario [m/s] (`None`: off).
    pub speed_limit: Option<f64>,
}

#[derive(Clone, Debug, Serialize)]
pub struct LqrSummary {
    pub stabilizable: bool,
    pub statement: String,
    pub controllability_rank: usize,
    pub spectral_radius: Option<f64>,
}

/// A number and where it came from ("user", "estimate: …", "computed: …").
#[derive(Clone, Debug, Serialize)]
pub struct Labelled {
    pub value: Option<f64>,
    pub source: String,
}

#[derive(Clone, Debug, Serialize)]
pub struct TubeStage {
    /// s − t_k [s].
    pub time: f64,
    /// ρ(s) of the configured tightening (`paper`: (w̄/L_g)(e^{L_g s} − 1)).
    pub radius: f64,
    /// True when E_i ⊖ X_s is empty (reasons listed).
    pub tightened_set_empty: bool,
    pub empty_because: Vec<String>,
}

#[derive(Clone, Debug, Serialize)]
pub struct TerminalReport {
    /// "lqr" or "user".
    pub method: String,
    pub stabilizable: bool,
    pub statement: String,
    pub controllability_rank: usize,
    pub spectral_radius: Option<f64>,
    pub p: Vec<Vec<f64>>,
    pub k: Option<Vec<Vec<f64>>>,
    pub u_eq: Vec<f64>,
    pub lambda_max_p: f64,
    pub lambda_min_p: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct AgentCertificate {
    pub agent: usize,
    pub name: String,
    pub model: String,
    pub terminal: TerminalReport,
    pub lipschitz_g: Labelled,
    pub lipschitz_v: Labelled,
    pub eps_psi: Labelled,
    pub eps_omega: Labelled,
    pub disturbance_bound: Labelled,
    /// The `tightening` option and what its ρ(s) guarantees.
    pub tightening: String,
    pub tightening_guarantee: String,
    pub tube: Vec<TubeStage>,
    pub tightened_sets_empty_at_any_stage: bool,
    /// 1-based stage of the first empty tightened set.
    pub first_empty_stage: Option<usize>,
    /// Theorem 2 condition 3 (eq. upper_bound).
    pub largest_admissible_disturbance: Option<f64>,
    pub condition3_holds: Option<bool>,
    /// sqrt(ε_Ω / λ_max(P)) (Remark after Theorem 2).
    pub ultimate_bound: f64,
    /// Whether an agent outside the sensing range at a sample can reach the collision
    /// distance before the next one.
    pub unsensed_encounter: EncounterReport,
}

/// Encounters with agents not yet sensed. R_i(t_k) holds the agents within d_i at the
/// sample, so an agent j beyond d_i is in none of i's constraints until t_{k+1}. With
/// speeds ‖ṗ‖ ≤ v̄ + w̄ (the model's speed bound, or the controller's `speed_limit`, plus
/// the disturbance), the distance can fall by at most (v̄_i + w̄_i + v̄_j + w̄_j)·h in one
/// period: the encounter is safe before it is sensed when that is at most
/// d_i − r_i − r_j − ε for every j. Where it is not, no input chosen at t_k accounts for
/// an agent that collides before t_{k+1}, which no controller with this information can
/// rule out; the paper's guarantees assume it away.
#[derive(Clone, Debug, Serialize)]
pub struct EncounterReport {
    /// v̄_i + w̄_i [m/s]; `None` for a model without an a-priori speed bound.
    pub speed_bound: Option<f64>,
    /// The largest (v̄_i + w̄_i + v̄_j + w̄_j)·h over j [m].
    pub closing_per_period: Option<f64>,
    /// min over j of d_i − r_i − r_j − ε [m]: the room between the sensing range and the
    /// collision distance.
    pub room: f64,
    pub holds: Option<bool>,
    /// The largest `speed_limit` shared by every agent for which it holds [m/s]
    /// (`None`: no such limit, or no speed bound).
    pub speed_limit_that_holds: Option<f64>,
    pub statement: String,
}

/// The largest v̄ shared by every agent for which agent `i`'s encounter condition holds:
/// (v̄ + w̄_i)·h + (v̄ + w̄_j)·h ≤ d_i − r_i − r_j − ε for every j ≠ i (`None`: no other
/// agent). May be ≤ 0: no limit does it.
fn sensing_limit_of(scenario: &Scenario, i: usize, h: f64) -> Option<f64> {
    sensing_limits(scenario, h).nth(i).flatten()
}

/// [`sensing_limit_of`] for every agent in turn, in O(N) (each agent's worst other j is
/// the largest or, for that agent itself, the second largest r_j + w̄_j·h).
fn sensing_limits(scenario: &Scenario, h: f64) -> impl Iterator<Item = Option<f64>> + '_ {
    let x = |j: usize| scenario.agents[j].radius + scenario.disturbance_of(j).bound() * h;
    let (mut first, mut second) = ((f64::NEG_INFINITY, usize::MAX), f64::NEG_INFINITY);
    for j in 0..scenario.n_agents() {
        let v = x(j);
        if v > first.0 {
            second = first.0;
            first = (v, j);
        } else if v > second {
            second = v;
        }
    }
    (0..scenario.n_agents()).map(move |i| {
        let worst = if i == first.1 { second } else { first.0 };
        let a = &scenario.agents[i];
        let own = a.radius + scenario.epsilon + scenario.disturbance_of(i).bound() * h;
        worst.is_finite().then(|| 0.5 * (a.sensing_range - own - worst) / h)
    })
}

/// The controller's `speed_limit` on `scenario` at sample period `h` (`None`: off);
/// `"sensing"` is the smallest of the agents' [`sensing_limit_of`] (off for one agent).
pub(crate) fn resolve_speed_limit(
    cfg: &ControllerConfig,
    scenario: &Scenario,
    h: f64,
) -> Result<Option<f64>, MpcError> {
    match cfg.speed_limit {
        SpeedLimit::Off => Ok(None),
        SpeedLimit::Fixed(v) => Ok(Some(v)),
        SpeedLimit::Sensing => {
            let limit = sensing_limits(scenario, h).flatten().reduce(f64::min);
            match limit {
                Some(l) if l <= 0.0 => Err(MpcError::Config(ConfigError::Invalid(vec![ConfigIssue {
                    path: "speed_limit".into(),
                    message: format!(
                        "\"sensing\": no positive speed keeps an agent outside the sensing range from reaching the collision distance within one period on this scenario (d_i − r_i − r_j − ε is within the disturbance's drift over h; the bound works out to {l:.4} m/s)"
                    ),
                }]))),
                l => Ok(l),
            }
        }
    }
}

/// The [`EncounterReport`] of agent `i` (`speed_limit`: the controller's).
fn encounter_report(scenario: &Scenario, i: usize, h: f64, speed_limit: Option<f64>) -> EncounterReport {
    let eps = scenario.epsilon;
    let a = &scenario.agents[i];
    let disturbance = |j: usize| scenario.disturbance_of(j).bound();
    let speed = |j: usize| {
        let b = &scenario.agents[j];
        b.dynamics.as_dyn().speed_bound(b.input_bound).map(|v| speed_limit.map_or(v, |l| v.min(l)) + disturbance(j))
    };
    let others = (0..scenario.n_agents()).filter(|&j| j != i);
    // every j's part of the slack enters as r_j (+ its own speed term): the worst j maximises it
    let r_max = others.clone().map(|j| scenario.agents[j].radius).fold(f64::NEG_INFINITY, f64::max);
    let room = if r_max.is_finite() { a.sensing_range - a.radius - r_max - eps } else { f64::INFINITY };
    let none = |statement: String| EncounterReport {
        speed_bound: None,
        closing_per_period: None,
        room,
        holds: None,
        speed_limit_that_holds: None,
        statement,
    };
    if !room.is_finite() {
        return none("a single agent: no encounters".into());
    }
    let Some(vi) = speed(i) else {
        return none(format!(
            "the `{}` model has no a-priori speed bound (its speed is a state): not checked",
            a.dynamics.as_dyn().name()
        ));
    };
    let mut worst = f64::NEG_INFINITY; // max over j of r_j + (v̄_j + w̄_j)·h
    let mut vmax = f64::NEG_INFINITY;
    for j in others {
        let Some(vj) = speed(j) else {
            return none(format!("agent {j} has no a-priori speed bound: not checked"));
        };
        worst = worst.max(scenario.agents[j].radius + vj * h);
        vmax = vmax.max(vj);
    }
    let slack = a.sensing_range - a.radius - eps - vi * h - worst;
    let closing = (vi + vmax) * h;
    let limit = sensing_limit_of(scenario, i, h).filter(|l| *l > 0.0);
    // round-off: the `"sensing"` limit meets the condition with equality
    let holds = slack >= -1e-9 * (1.0 + room.abs());
    let statement = if holds {
        format!(
            "holds: an agent beyond d_i closes at most {closing:.4} m per period against {room:.4} m of room; it cannot reach the collision distance before it is sensed"
        )
    } else {
        format!(
            "FAILS: an agent beyond d_i can close up to {closing:.4} m in one period against {room:.4} m of room, so it can reach the collision distance before any input accounts for it{}",
            limit.map_or(String::new(), |l| format!("; a speed_limit of {l:.4} m/s for every agent makes it hold"))
        )
    };
    EncounterReport {
        speed_bound: Some(vi),
        closing_per_period: Some(closing),
        room,
        holds: Some(holds),
        speed_limit_that_holds: limit,
        statement,
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct Certificate {
    pub controller: String,
    pub scenario: String,
    pub sample_period: f64,
    pub prediction_horizon: f64,
    pub agents: Vec<AgentCertificate>,
    pub notes: Vec<String>,
}

impl Certificate {
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or(serde_json::Value::Null)
    }
}

fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows()).map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect()).collect()
}

/// Sampled max of ‖∂f/∂z‖₂ over the constraint set × input set (an estimate, not a bound),
/// or why there is none (a sampled Jacobian that is not finite, or an SVD that does not
/// converge within `linalg::MAX_DECOMPOSITION_ITERATIONS`).
pub fn estimate_lipschitz_g(
    model: &dyn Dynamics,
    input_bound: f64,
    cfg: &ControllerConfig,
    epsilon: f64,
    seed: u64,
) -> Result<f64, String> {
    let n = model.n_state();
    let m = model.n_input();
    let mut rng = Rng::derive(seed, 0x4C47);
    let mut z = vec![0.0; n];
    let mut u = vec![0.0; m];
    let mut a = vec![0.0; n * n];
    let mut b = vec![0.0; n * m];
    let pitch_max = (std::f64::consts::FRAC_PI_2 - epsilon).min(1.0);
    let mut worst: f64 = 0.0;
    for _ in 0..cfg.theory.samples {
        crate::interrupt::checkpoint();
        for (i, zi) in z.iter_mut().enumerate() {
            *zi = if model.wrapped_angle_indices().contains(&i) {
                rng.range(-std::f64::consts::PI, std::f64::consts::PI)
            } else if Some(i) == model.pitch_index() {
                rng.range(-pitch_max, pitch_max)
            } else if model.position_indices().contains(&i) {
                0.0 // f does not depend on p
            } else if i >= n / 2 + 3 && n == 12 {
                rng.range(-cfg.theory.rate_max, cfg.theory.rate_max)
            } else {
                rng.range(-cfg.theory.speed_max, cfg.theory.speed_max)
            };
        }
        rng.in_ball(m, input_bound, &mut u);
        model.jacobians(&z, &u, &mut a, &mut b);
        let Some(sv) = crate::linalg::singular_values(&DMatrix::from_row_slice(n, n, &a)) else {
            return Err(format!(
                "the sampled ∂f/∂z at z = {z:?} is not finite or its SVD does not converge (theory.speed_max = {}, \
                 theory.rate_max = {})",
                cfg.theory.speed_max, cfg.theory.rate_max
            ));
        };
        worst = worst.max(sv.max());
    }
    Ok(worst)
}

/// λ_max and λ_min of a symmetric P, or the design error saying why there are none.
fn eigen_range(p: &DMatrix<f64>, agent: usize) -> Result<(f64, f64), MpcError> {
    match crate::linalg::symmetric_eigenvalues(p) {
        Some(ev) => Ok((ev.max(), ev.min())),
        None => Err(MpcError::Design {
            agent,
            message: "the terminal weight P is not finite or its eigenvalues do not converge".into(),
        }),
    }
}

/// The controller's design constants for agent `agent` of `scenario`.
pub fn design_agent(cfg: &ControllerConfig, scenario: &Scenario, agent: usize) -> Result<AgentDesign, MpcError> {
    let Some(a) = scenario.agents.get(agent) else {
        return Err(MpcError::BadAgent { agent, n_agents: scenario.n_agents() });
    };
    let model = a.dynamics.as_dyn();
    let horizon = cfg.check_against(scenario)?;
    let (h, tp) = (horizon.sample_period, horizon.prediction_horizon);
    let q = cfg.q.to_nalgebra();
    let r = cfg.r.to_nalgebra();

    let u_eq = equilibrium_input(model, &a.goal).unwrap_or_else(|| vec![0.0; model.n_input()]);
    let lin = linearise_at_goal(model, &a.goal, &u_eq, h, cfg.intersample_points);
    if !lin.a.iter().chain(lin.b.iter()).all(|x| x.is_finite()) {
        return Err(MpcError::Design {
            agent,
            message: "the sampled model's linearisation at the goal is not finite".into(),
        });
    }
    let lqr = discrete_lqr(&lin, &(&q * h), &(&r * h));
    let (lqr_summary, lqr_p, lqr_k) = match &lqr {
        Lqr::Stabilizing { p, k, spectral_radius, iterations } => (
            LqrSummary {
                stabilizable: true,
                statement: format!(
                    "the linearisation at the goal is stabilizable; discrete LQR (DARE, {iterations} iterations) gives P and κ(e) = u_eq + K e with spectral radius {spectral_radius:.4}"
                ),
                controllability_rank: lin.controllability_rank,
                spectral_radius: Some(*spectral_radius),
            },
            Some(p.clone()),
            Some(k.clone()),
        ),
        Lqr::NotStabilizable { reason } => (
            LqrSummary {
                stabilizable: false,
                statement: format!("{reason}; no LQR terminal ingredients exist: the user-given P and ε values are used and no terminal feedback κ is available"),
                controllability_rank: lin.controllability_rank,
                spectral_radius: None,
            },
            None,
            None,
        ),
    };
    let p = match &cfg.p {
        TerminalWeight::Matrix(m) => m.to_nalgebra(),
        TerminalWeight::Lqr => lqr_p.clone().ok_or_else(|| MpcError::Design {
            agent,
            message: format!("cost.P = \"lqr\" but {}", lqr_summary.statement),
        })?,
    };
    // κ is only used with the P it was designed for (an LQR P); with a user P and a
    // stabilizable model it is still the LQR gain, reported as such.
    let terminal_gain = lqr_k;

    let (lipschitz_g, lipschitz_g_source) = match cfg.theory.lipschitz_g {
        Constant::User(x) => (x, "user".to_string()),
        Constant::Estimate => (
            estimate_lipschitz_g(model, a.input_bound, cfg, scenario.epsilon, scenario.seed)
                .map_err(|message| MpcError::Design { agent, message })?,
            format!(
                "estimate: max of ‖∂f/∂z‖₂ over {} sampled states/inputs (|θ| ≤ 1 rad, speeds ≤ {}, rates ≤ {})",
                cfg.theory.samples, cfg.theory.speed_max, cfg.theory.rate_max
            ),
        ),
    };
    // ρ(s) = (w̄/L_g)(e^{L_g s} − 1) must stay finite over the horizon
    if lipschitz_g * tp > MAX_GROWTH_EXPONENT {
        return Err(MpcError::Design {
            agent,
            message: format!(
                "L_g · T_p = {lipschitz_g:.4e} · {tp} exceeds {MAX_GROWTH_EXPONENT}: the tube radius e^(L_g T_p) overflows \
                 (L_g {lipschitz_g_source}); give theory.lipschitz_g or lower theory.speed_max / theory.rate_max"
            ),
        });
    }
    let (disturbance_bound, disturbance_bound_source) = match cfg.theory.disturbance_bound {
        Some(w) => (w, "user (theory.disturbance_bound)".to_string()),
        None => (scenario.disturbance_of(agent).bound(), "scenario: sup_t ‖w(t)‖".to_string()),
    };

    // ε_Ψ: user value, or the largest level set inside which κ respects the input bound
    // and the constraints tightened by ρ(T_p − h) (Assumption psi_psi: Ψ ⊂ Φ ⊂ E_{T_p−h}).
    let (eps_psi, eps_psi_source) = match (cfg.eps_psi, &terminal_gain, &cfg.p) {
        (Some(x), _, _) => (Some(x), "user".to_string()),
        (None, Some(k), TerminalWeight::Lqr) => {
            let rho = TighteningProfile::new(cfg.tightening.clone(), disturbance_bound, lipschitz_g, h)
                .with_model(model, a.input_bound)
                .radius(tp - h);
            let value = level_set_psi(cfg, h, scenario, agent, &p, k, &u_eq, rho);
            (Some(value), format!("computed: largest eᵀPe level set where κ meets ‖u‖ ≤ ū and the constraints tightened by ρ(T_p − h) = {rho:.4}, then checked (sampled) for the decrease condition (phi_psi)"))
        }
        _ => (None, "not available (no terminal feedback κ and no user value)".to_string()),
    };
    let (lambda_max, lambda_min) = eigen_range(&p, agent)?;
    let (lipschitz_v, lipschitz_v_source) = match (cfg.theory.lipschitz_v, eps_psi) {
        (Constant::User(x), _) => (Some(x), "user".to_string()),
        (Constant::Estimate, Some(e)) => (
            Some(2.0 * lambda_max * (e / lambda_min).sqrt()),
            "computed: 2 σ_max(P) sup_{e∈Ψ} ‖e‖ = 2 λ_max(P) sqrt(ε_Ψ / λ_min(P))".to_string(),
        ),
        _ => (None, "not available (needs ε_Ψ)".to_string()),
    };
    let (eps_omega, eps_omega_source) = match cfg.eps_omega {
        Some(x) => (x, "user".to_string()),
        None => match (eps_psi, lipschitz_v) {
            (Some(ep), Some(lv)) if ep > 0.0 => {
                let growth = lv / lipschitz_g * (lipschitz_g * h).exp_m1() * (lipschitz_g * (tp - h)).exp();
                let largest = ep - disturbance_bound * growth;
                if largest > 0.0 {
                    (largest, "computed: largest ε_Ω meeting Theorem condition 3 for the configured w̄".to_string())
                } else {
                    (
                        0.1 * ep,
                        "computed: 0.1 ε_Ψ (no ε_Ω > 0 meets Theorem condition 3 for the configured w̄)".to_string(),
                    )
                }
            }
            _ => (1e-3, "default 1e-3 (no positive ε_Ψ available: Ψ is empty or unknown)".to_string()),
        },
    };
    Ok(AgentDesign {
        agent,
        horizon,
        p,
        terminal_gain,
        u_eq,
        lqr: lqr_summary,
        eps_omega,
        eps_omega_source,
        eps_psi,
        eps_psi_source,
        lipschitz_g,
        lipschitz_g_source,
        lipschitz_v,
        lipschitz_v_source,
        disturbance_bound,
        disturbance_bound_source,
        input_bound: a.input_bound,
        speed_limit: resolve_speed_limit(cfg, scenario, h)?,
    })
}

/// Largest c with {eᵀPe ≤ c} ⊂ Φ (input bound under κ, tightened constraints at the
/// goal), shrunk until a sampled check of the discrete decrease condition
/// V(e⁺) − V(e) + h F(e, κ(e)) ≤ 0 passes on its boundary.
#[allow(clippy::too_many_arguments, reason = "one caller, which has each of these at hand")]
fn level_set_psi(
    cfg: &ControllerConfig,
    h: f64,
    scenario: &Scenario,
    agent: usize,
    p: &DMatrix<f64>,
    k: &DMatrix<f64>,
    u_eq: &[f64],
    rho: f64,
) -> f64 {
    let a = &scenario.agents[agent];
    let model = a.dynamics.as_dyn();
    let n = model.n_state();
    let Some(p_inv) = p.clone().try_inverse() else { return 0.0 };
    let ueq_norm = u_eq.iter().map(|x| x * x).sum::<f64>().sqrt();
    let kpk = k * &p_inv * k.transpose();
    let Some(ev) = crate::linalg::symmetric_eigenvalues(&kpk) else { return 0.0 };
    let sigma2 = ev.max().max(1e-300);
    let mut c = ((a.input_bound - ueq_norm).max(0.0)).powi(2) / sigma2;
    // Position deviation on the ellipsoid: sqrt(c λ_max(E_p P⁻¹ E_pᵀ)).
    let pidx = model.position_indices();
    let mut pp = DMatrix::<f64>::zeros(pidx.len(), pidx.len());
    for (r, &i) in pidx.iter().enumerate() {
        for (s, &j) in pidx.iter().enumerate() {
            pp[(r, s)] = p_inv[(i, j)];
        }
    }
    let Some(ev) = crate::linalg::symmetric_eigenvalues(&pp) else { return 0.0 };
    let lpp = ev.max().max(1e-300);
    let eps = scenario.epsilon;
    let g = model.position(&a.goal);
    let mut margins = Vec::new();
    for o in &scenario.obstacles {
        margins.push(dist(g, o.center) - (a.radius + o.radius + eps) - rho);
    }
    for (j, b) in scenario.agents.iter().enumerate() {
        if j == agent {
            continue;
        }
        let gj = b.dynamics.as_dyn().position(&b.goal);
        // both agents deviate: each gets half of the margin
        margins.push(0.5 * (dist(g, gj) - (a.radius + b.radius + eps)) - rho);
        if scenario.neighbours[agent].contains(&j) {
            margins.push(0.5 * ((a.sensing_range - eps) - dist(g, gj)) - rho);
        }
    }
    margins.push((scenario.workspace.radius - a.radius - eps) - dist(g, scenario.workspace.center) - rho);
    for mgn in margins {
        c = c.min(if mgn > 0.0 { mgn * mgn / lpp } else { 0.0 });
    }
    if let Some(ip) = model.pitch_index() {
        let mgn = std::f64::consts::FRAC_PI_2 - eps - a.goal[ip].abs() - rho;
        c = c.min(if mgn > 0.0 { mgn * mgn / p_inv[(ip, ip)].max(1e-300) } else { 0.0 });
    }
    if !(c > 0.0) {
        return 0.0;
    }
    // Sampled decrease check on the boundary {eᵀPe = c}.
    let q = cfg.q.to_nalgebra();
    let r = cfg.r.to_nalgebra();
    let mut rng = Rng::derive(scenario.seed, 0x5053);
    let chol = match p.clone().cholesky() {
        Some(ch) => ch,
        None => return c,
    };
    let l_inv_t = chol.l().transpose().try_inverse().unwrap_or_else(|| DMatrix::identity(n, n));
    let mut dir = vec![0.0; n];
    let mut z = vec![0.0; n];
    let mut zn = vec![0.0; n];
    let mut zc = vec![0.0; n];
    let mut en = vec![0.0; n];
    for _ in 0..20 {
        let mut ok = true;
        for _ in 0..200 {
            crate::interrupt::checkpoint();
            rng.in_ball(n, 1.0, &mut dir);
            let nrm = dir.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-12);
            let y = DMatrix::from_column_slice(n, 1, &dir) * (c.sqrt() / nrm);
            let e = &l_inv_t * y; // eᵀPe = c
            for i in 0..n {
                z[i] = a.goal[i] + e[i];
            }
            let u = DMatrix::from_column_slice(u_eq.len(), 1, u_eq) + k * &e;
            let uv: Vec<f64> = u.iter().copied().collect();
            // M RK4 sub-steps over one sampling interval, as predicted
            zc.copy_from_slice(&z);
            let sub = cfg.intersample_points;
            for _ in 0..sub {
                rk4_step(model, &zc, &uv, None, h / sub as f64, &mut zn);
                zc.copy_from_slice(&zn);
            }
            model.error(&zc, &a.goal, &mut en);
            let enm = DMatrix::from_column_slice(n, 1, &en);
            let v_next = (enm.transpose() * p * &enm)[(0, 0)];
            let du = &u - DMatrix::from_column_slice(u_eq.len(), 1, u_eq);
            let stage = (e.transpose() * &q * &e)[(0, 0)] + (du.transpose() * &r * &du)[(0, 0)];
            if v_next - c + h * stage > 1e-12 {
                ok = false;
                break;
            }
        }
        if ok {
            return c;
        }
        c *= 0.5;
    }
    c
}

/// `swarmpc certify`: the certificate of `cfg` on every agent of `scenario`.
pub fn certify(scenario: &Scenario, cfg: &ControllerConfig) -> Result<Certificate, MpcError> {
    let mut agents = Vec::new();
    let horizon = cfg.check_against(scenario)?;
    let (h, tp) = (horizon.sample_period, horizon.prediction_horizon);
    let eps = scenario.epsilon;
    for i in 0..scenario.n_agents() {
        let d = design_agent(cfg, scenario, i)?;
        let a = &scenario.agents[i];
        let model = a.dynamics.as_dyn();
        let profile = TighteningProfile::new(cfg.tightening.clone(), d.disturbance_bound, d.lipschitz_g, h)
            .with_model(model, a.input_bound);
        let mut tube = Vec::new();
        for k in 1..=horizon.steps {
            let s = h * k as f64;
            let rho = profile.radius(s);
            let mut why = Vec::new();
            for &j in &scenario.neighbours[i] {
                let b = &scenario.agents[j];
                let lo = a.radius + b.radius + eps + rho;
                let hi = a.sensing_range - eps - rho;
                if hi < lo {
                    why.push(format!("neighbour {j}: distance must be ≥ {lo:.3} and ≤ {hi:.3}"));
                }
            }
            let ws = scenario.workspace.radius - a.radius - eps - rho;
            if ws < 0.0 {
                why.push(format!("workspace: tightened radius {ws:.3} < 0"));
            }
            if model.pitch_index().is_some() && std::f64::consts::FRAC_PI_2 - eps - rho < 0.0 {
                why.push("pitch: tightened bound π/2 − ε − ρ < 0".to_string());
            }
            tube.push(TubeStage { time: s, radius: rho, tightened_set_empty: !why.is_empty(), empty_because: why });
        }
        let first_empty_stage = tube.iter().position(|t| t.tightened_set_empty).map(|k| k + 1);
        let (largest, holds) = match (d.eps_psi, d.lipschitz_v) {
            (Some(ep), Some(lv)) => {
                let w = largest_admissible_disturbance(ep, d.eps_omega, lv, d.lipschitz_g, h, tp);
                (Some(w), Some(d.disturbance_bound <= w))
            }
            _ => (None, None),
        };
        let (lmax, lmin) = eigen_range(&d.p, i)?;
        agents.push(AgentCertificate {
            agent: i,
            name: a.name.clone(),
            model: model.name().to_string(),
            terminal: TerminalReport {
                method: match cfg.p {
                    TerminalWeight::Lqr => "lqr".into(),
                    TerminalWeight::Matrix(_) => "user".into(),
                },
                stabilizable: d.lqr.stabilizable,
                statement: d.lqr.statement.clone(),
                controllability_rank: d.lqr.controllability_rank,
                spectral_radius: d.lqr.spectral_radius,
                p: rows(&d.p),
                k: d.terminal_gain.as_ref().map(rows),
                u_eq: d.u_eq.clone(),
                lambda_max_p: lmax,
                lambda_min_p: lmin,
            },
            lipschitz_g: Labelled { value: Some(d.lipschitz_g), source: d.lipschitz_g_source.clone() },
            lipschitz_v: Labelled { value: d.lipschitz_v, source: d.lipschitz_v_source.clone() },
            eps_psi: Labelled { value: d.eps_psi, source: d.eps_psi_source.clone() },
            eps_omega: Labelled { value: Some(d.eps_omega), source: d.eps_omega_source.clone() },
            disturbance_bound: Labelled {
                value: Some(d.disturbance_bound),
                source: d.disturbance_bound_source.clone(),
            },
            tightening: super::config::tightening_name(&cfg.tightening).to_string(),
            tightening_guarantee: guarantee(&cfg.tightening).to_string(),
            tightened_sets_empty_at_any_stage: first_empty_stage.is_some(),
            first_empty_stage,
            tube,
            largest_admissible_disturbance: largest,
            condition3_holds: holds,
            ultimate_bound: (d.eps_omega / lmax).sqrt(),
            unsensed_encounter: encounter_report(scenario, i, h, d.speed_limit),
        });
    }
    let mut notes = vec![
        format!("tightening `{}`: {}", super::config::tightening_name(&cfg.tightening), guarantee(&cfg.tightening)),
        "ρ(s) of `paper` uses L_g as configured or estimated; an estimate is a sampled maximum, not a bound.".to_string(),
        "Emptiness is checked for the neighbour annulus, the workspace and the pitch bound; obstacle and collision constraints alone never empty the set.".to_string(),
    ];
    if let crate::config::Disturbance::Sinusoidal { amplitude, direction, .. } = &scenario.disturbance {
        if direction.len() > 1 {
            notes.push(format!(
                "The scenario's w(t) = {amplitude}·sin(·)·direction has ‖w‖ ≤ {:.4}; the paper reads w̄ as the scalar amplitude {amplitude} (set theory.disturbance_bound to use that reading).",
                scenario.disturbance.bound()
            ));
        }
    }
    Ok(Certificate {
        controller: cfg.name.clone(),
        scenario: scenario.name.clone(),
        sample_period: h,
        prediction_horizon: tp,
        agents,
        notes,
    })
}
