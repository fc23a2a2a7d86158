//! The state constraints of one solve: one instance per (kind, other body) — every
//! sensed agent (inter-agent), every neighbour (connectivity), the obstacles within
//! reach, the workspace boundary and the pitch bound — with the other bodies'
//! positions at every inter-sample point, and which rows each (instance, point)
//! contributes to the FHOCP.

use super::DnmpcController;
use crate::mpc::constraints::{intersample_margin, Instance, Kind, ROW_NOMINAL, ROW_TIGHT, ROW_TUBE_SLACK};
use crate::mpc::plans::PlanInbox;
use crate::world::LocalView;

/// The plan age (steps) from which the constraints against another agent's plan are also
/// tightened by how far the plan misses the agent's measured position. A plan one step old
/// (the concurrent flow) misses it by the last interval's disturbance, which the tube
/// covers; tightening those too closed the obstacle gap of the paper scenario in the
/// concurrent flow (bench/RESULTS.md).
const MISSED_MIN_AGE: u64 = 2;

impl DnmpcController {
    /// The constraint instances of this solve and the other bodies' positions at every
    /// inter-sample point (from their published plans; a sensed agent without a plan is
    /// assumed to hold its measured position).
    pub(super) fn collect_instances(&mut self, view: &LocalView, inbox: &PlanInbox) {
        let pts = self.points();
        let eps = view.epsilon;
        let inter_points = self.cfg.inter_agent_stages.map(|k| (k.min(self.horizon)) * self.sub).unwrap_or(pts - 1);
        self.ws.instances.clear();
        self.ws.centers.clear();
        let all = pts - 1;
        let h = self.sample_period();
        let now = (view.time / h).round().max(0.0) as u64;
        let delta = self.cfg.consistency_bound();
        for other in &view.sensed {
            let plan = inbox.get(other.index).filter(|p| p.agent == other.index);
            // A plan a ≥ 1 steps old may have moved by up to a·δ since (each of the
            // other's re-plans within δ of its previous one on their overlap; a plan
            // older than the horizon predicts nothing more) ...
            let plan_margin = match (delta, plan) {
                (Some(d), Some(p)) => {
                    let age = now.saturating_sub(p.step).min(self.horizon as u64);
                    if age < MISSED_MIN_AGE {
                        d * age as f64
                    } else {
                        // ... and a plan two or more steps old already misses the other's
                        // measured position by `missed`, which its re-plans since have
                        // changed: the other plans from where it is
                        let missed = crate::geometry::dist(p.position_at(view.time), other.position);
                        d * age as f64 + missed
                    }
                }
                _ => 0.0,
            };
            let start = self.ws.centers.len();
            for s in 0..pts {
                let t = view.time + s as f64 * self.dt_sub;
                self.ws.centers.push(plan.map(|p| p.position_at(t)).unwrap_or(other.position));
            }
            let step = (start..start + pts - 1)
                .map(|i| crate::geometry::dist(self.ws.centers[i], self.ws.centers[i + 1]))
                .fold(0.0, f64::max);
            let mut bound = view.radius + other.radius + eps;
            if plan_margin > 0.0 {
                bound += plan_margin;
            }
            self.ws.instances.push(Instance {
                kind: Kind::InterAgent,
                bound,
                active_points: inter_points,
                other_step: step,
                plan_margin,
            });
            if other.is_neighbour {
                self.ws.centers.extend_from_within(start..start + pts);
                let mut bound = view.sensing_range - eps;
                if plan_margin > 0.0 {
                    bound -= plan_margin;
                }
                self.ws.instances.push(Instance {
                    kind: Kind::Connectivity,
                    bound,
                    active_points: inter_points,
                    other_step: step,
                    plan_margin,
                });
            }
        }
        // Constraints that no predicted point can reach are omitted (exactly: they are
        // inactive at every point). This needs an a-priori speed bound v̄ from the model
        // (the unicycle has one: |v| ≤ ‖u‖ ≤ ū): reach ≤ v̄·T_p.
        let reach = self.speed_bound(view.input_bound).map(|v| v * self.design.horizon.prediction_horizon);
        let rho_max = self.rho.iter().copied().fold(0.0, f64::max);
        let p0 = self.model.as_dyn().position(&view.state);
        let own_step = self.speed_bound(view.input_bound).map_or(0.0, |v| v * self.dt_sub);
        for o in &view.obstacles {
            let bound = view.radius + o.radius + eps;
            if let Some(r) = reach {
                let need = bound + rho_max + intersample_margin(bound + rho_max, own_step);
                if crate::geometry::dist(p0, o.center) - r > need {
                    continue;
                }
            }
            self.ws.centers.extend(std::iter::repeat_n(o.center, pts));
            self.ws.instances.push(Instance {
                kind: Kind::Obstacle,
                bound: view.radius + o.radius + eps,
                active_points: all,
                other_step: 0.0,
                plan_margin: 0.0,
            });
        }
        let ws_bound = view.workspace.radius - view.radius - eps;
        let ws_inactive =
            reach.is_some_and(|r| crate::geometry::dist(p0, view.workspace.center) + r < ws_bound - rho_max);
        if !ws_inactive {
            self.ws.centers.extend(std::iter::repeat_n(view.workspace.center, pts));
            self.ws.instances.push(Instance {
                kind: Kind::Workspace,
                bound: ws_bound,
                active_points: all,
                other_step: 0.0,
                plan_margin: 0.0,
            });
        }
        if self.model.as_dyn().pitch_index().is_some() {
            self.ws.centers.extend(std::iter::repeat_n([0.0; 3], pts));
            self.ws.instances.push(Instance {
                kind: Kind::Pitch,
                bound: std::f64::consts::FRAC_PI_2 - eps,
                active_points: all,
                other_step: 0.0,
                plan_margin: 0.0,
            });
        }
        // The speed limit of a model whose velocity is a state: ‖ṗ‖ ≤ v̄ (rows at the
        // stage points, `select_rows`).
        if let (Some(v), Some(_)) = (self.design.speed_limit, self.model.as_dyn().velocity_indices()) {
            self.ws.centers.extend(std::iter::repeat_n([0.0; 3], pts));
            self.ws.instances.push(Instance {
                kind: Kind::Speed,
                bound: v,
                active_points: all,
                other_step: 0.0,
                plan_margin: 0.0,
            });
        }
        // The compatibility constraint: within δ of this agent's previous published plan
        // at the points both plans cover (the new plan's s is the old one's s + off).
        if let (Some(d), Some(prev)) = (delta, self.previous) {
            let off = ((view.time - prev) / self.dt_sub).round().max(0.0) as usize;
            let old = &self.ws.published;
            if off < pts - 1 && old.len() == pts {
                let overlap = pts - 1 - off;
                self.ws.centers.extend((0..pts).map(|s| old[(s + off).min(pts - 1)]));
                self.ws.instances.push(Instance {
                    kind: Kind::Consistency,
                    bound: d,
                    active_points: overlap,
                    other_step: 0.0,
                    plan_margin: 0.0,
                });
            }
        }
    }

    /// Which rows each (constraint, point) contributes to the QP:
    /// - intervals k < `hard_tube_intervals` (or ρ_s = 0): the tightened row alone with
    ///   the full-penalty slack w (t and w would cost the same);
    /// - later intervals: the untightened row (w) at every inter-sample point — the
    ///   continuous-time guarantee concerns Z_i — and the tightened row (t + w) at the
    ///   stage point only (the paper's discrete constraint; the tube part costs only
    ///   `tube_penalty` there, so intermediate tightened rows would add size, not
    ///   safety — a choice of this implementation);
    /// - rows that no nominal trajectory can activate are dropped (exactly: for the
    ///   unicycle ‖p(t_s) − p(t_k)‖ ≤ ū·s·h/M).
    pub(super) fn select_rows(&mut self, view: &LocalView) {
        let pts = self.points();
        let hard = self.cfg.solver.hard_tube_intervals;
        let speed = self.speed_bound(view.input_bound);
        let p0 = self.model.as_dyn().position(&view.state);
        let own_step = speed.map_or(0.0, |v| v * self.dt_sub);
        self.ws.rows.clear();
        self.ws.rows.resize(self.ws.instances.len() * pts, 0);
        for inst in 0..self.ws.instances.len() {
            let ins = &self.ws.instances[inst];
            for s in 1..=ins.active_points.min(pts - 1) {
                let k = (s - 1) / self.sub;
                let rho = self.rho[s];
                let mut mask = if ins.kind == Kind::Speed && s % self.sub != 0 {
                    // the rigid body's ṗ is linear in time over an interval of constant
                    // force, so ‖ṗ‖ (convex) is largest at the interval's ends: the stage
                    // points bound it exactly
                    0
                } else if !ins.kind.is_safety() {
                    // between two nominal plans, or a design bound of the plan: never
                    // tightened by the tube
                    ROW_NOMINAL
                } else if k < hard || rho <= 0.0 {
                    ROW_TIGHT
                } else if s % self.sub == 0 {
                    ROW_TIGHT | ROW_TUBE_SLACK | ROW_NOMINAL
                } else {
                    ROW_NOMINAL
                };
                if let Some(v) = speed {
                    let reach = v * s as f64 * self.dt_sub;
                    let d = crate::geometry::dist(p0, self.ws.centers[inst * pts + s]);
                    let needed = |r: f64| match ins.kind {
                        Kind::InterAgent | Kind::Obstacle => {
                            let req = ins.bound + r;
                            d - reach <= req + intersample_margin(req, own_step + ins.other_step)
                        }
                        Kind::Connectivity | Kind::Workspace => d + reach >= ins.bound - r,
                        Kind::Consistency => d + reach >= ins.bound,
                        Kind::Pitch | Kind::Speed => true,
                    };
                    if mask & ROW_TIGHT != 0 && !needed(rho) {
                        mask &= !(ROW_TIGHT | ROW_TUBE_SLACK);
                    }
                    if mask & ROW_NOMINAL != 0 && !needed(0.0) {
                        mask &= !ROW_NOMINAL;
                    }
                }
                self.ws.rows[inst * pts + s] = mask;
            }
        }
    }

    /// An a-priori bound on the nominal speed ‖ṗ‖, where the model has one
    /// ([`crate::dynamics::Dynamics::speed_bound`]: ū for the unicycle, whose speed is an
    /// input component; none for rigid bodies).
    pub(super) fn speed_bound(&self, ubound: f64) -> Option<f64> {
        self.model.as_dyn().speed_bound(ubound)
    }

    /// Upper bound on the own displacement between consecutive inter-sample points:
    /// v̄·h/M with the model's speed bound v̄ (ū for the unicycle); otherwise 1.5× the warm
    /// start's largest displacement (a heuristic: rigid-body speed has no a-priori bound).
    pub(super) fn own_step_bound(&self, ubound: f64) -> f64 {
        if let Some(v) = self.speed_bound(ubound) {
            return v * self.dt_sub;
        }
        let n = self.n;
        let dynm = self.model.as_dyn();
        let mut worst: f64 = 0.0;
        for s in 0..self.points() - 1 {
            let a = dynm.position(&self.ws.zbar[s * n..(s + 1) * n]);
            let b = dynm.position(&self.ws.zbar[(s + 1) * n..(s + 2) * n]);
            worst = worst.max(crate::geometry::dist(a, b));
        }
        1.5 * worst + 0.01
    }
}
