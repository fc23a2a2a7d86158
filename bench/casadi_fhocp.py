"""One agent's FHOCP of the DNMPC (src/mpc/fhocp/) as a CasADi NLP solved by IPOPT.

The problem is the one the Rust controller solves, written as the natural nonlinear
program instead of a sequence of convex programs:

- cost Σ_{k<N} h (e_kᵀQe_k + u_kᵀRu_k) + e_NᵀPe_N at the stage points (e with the
  wrapped angles measured from the current state's nearest goal branch);
- zero-order-hold inputs over N = T_p/h intervals, the nominal model integrated by RK4
  with M = `intersample_points` substeps of h/M per interval;
- multiple shooting: the stage states X_1..X_N are decision variables tied by RK4
  continuity constraints (X_0 is the measured state, a parameter);
- ‖u_k‖ ≤ ū as the smooth constraint u_kᵀu_k ≤ ū²;
- at every inter-sample point s (the same points as the Rust FHOCP) the state
  constraints of Z_i tightened by ρ(s): inter-agent and obstacle separation as the
  exact nonconvex distance constraints ‖p − c‖ ≥ bound + ρ + (inter-sample chord margin)
  (IPOPT handles them directly; the Rust SCP uses tangent half-spaces), connectivity and
  workspace ‖p − c‖ ≤ bound − ρ, pitch |θ| ≤ π/2 − ε − ρ for rigid bodies;
- the same exact-penalty slack structure: per (constraint, sampling interval) a slack w
  on the untightened rows (`slack_penalty`) and a slack t on the tube part of the
  tightened stage-point rows (`tube_penalty`; the first `hard_tube_intervals` carry the
  tightened row with w only, i.e. the full penalty);
- the terminal set eᵀPe ≤ ε_Ω, soft as eᵀPe ≤ (√ε_Ω + t_T)² with `terminal_penalty`·t_T
  (the Rust cone ‖Lᵀe‖ ≤ √ε_Ω + t_T written smoothly), hard, or off.

The solver is built once per agent (the structure is fixed: one slot per other agent and
a fixed number of obstacle slots, inactive slots parametrised away) and every solve only
changes parameters (measured state, goal branch, neighbours' plans, obstacle estimates,
the tightened bounds with their chord margins) and the warm start: the previous
solution shifted by one interval (inputs with the terminal feedback κ tail where one
exists, states rolled out from the measured state, slacks) and optionally the shifted
multipliers. The applied input is IPOPT's first input when it returns a solution (also
at its iteration limit); otherwise the shifted warm start (the paper's candidate ũ).
The goal's angle branch is fixed per solve from the measured state (the Rust FHOCP
wraps the error at every point; they differ only if a prediction turns through ±π
relative to the goal).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from swarmpc.model import wrap_angle

RHO_CAP = 1e3  # as src/mpc/fhocp/mod.rs
FAR = 100.0  # offset of an inactive separation slot's centre [m]


def intersample_margin(required: float, chord: float) -> float:
    """Clearance so that the chord between two points at ≥ R + δ stays at ≥ R."""
    r = max(required, 0.0)
    return math.sqrt(r * r + 0.25 * chord * chord) - r


def matrix_from_config(rows: Any, dim: int) -> np.ndarray:
    """A weight matrix as the core resolves it (`_core.controller_settings`: rows, scaled
    and symmetrised)."""
    a = np.asarray(rows, dtype=float)
    if a.shape != (dim, dim):
        raise ValueError(f"weight matrix has shape {a.shape}, expected {(dim, dim)}")
    return a


@dataclass
class Plan:
    """A published plan: positions at t0 + s·dt, s = 0..P (held outside)."""

    agent: int
    start_time: float
    dt: float
    positions: np.ndarray  # (P + 1, 3)

    def at(self, times: np.ndarray) -> np.ndarray:
        tp = self.start_time + self.dt * np.arange(len(self.positions))
        return np.stack([np.interp(times, tp, self.positions[:, d]) for d in range(3)], axis=1)


def unicycle_f(z, u):
    return ca.vertcat(u[0] * ca.cos(z[2]), u[0] * ca.sin(z[2]), u[1])


def rigid_body_f(mass: float, inertia: np.ndarray, gravity: np.ndarray):
    inertia = [float(x) for x in inertia]
    gravity = [float(x) for x in gravity]

    def f(z, u):
        phi, theta = z[3], z[4]
        w = z[9:12]
        sp, cp, st, ct = ca.sin(phi), ca.cos(phi), ca.sin(theta), ca.cos(theta)
        tt = st / ct
        eul = ca.vertcat(w[0] + sp * tt * w[1] + cp * tt * w[2], cp * w[1] - sp * w[2], (sp * w[1] + cp * w[2]) / ct)
        acc = ca.vertcat(*[u[i] / mass + gravity[i] for i in range(3)])
        iw = ca.vertcat(*[inertia[i] * w[i] for i in range(3)])
        gyro = ca.cross(w, iw)
        dw = ca.vertcat(*[(u[3 + i] - gyro[i]) / inertia[i] for i in range(3)])
        return ca.vertcat(z[6:9], eul, acc, dw)

    return f


def rk4(f, z, u, dt):
    k1 = f(z, u)
    k2 = f(z + 0.5 * dt * k1, u)
    k3 = f(z + 0.5 * dt * k2, u)
    k4 = f(z + dt * k3, u)
    return z + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


class CasadiAgent:
    """Agent i's FHOCP as a parametric IPOPT NLP, built once.

    ``controller`` is the config as the core resolves it (``_core.controller_settings``,
    every default filled in) and ``certificate`` its certificate on ``config``.
    """

    def __init__(
        self,
        config: Any,
        controller: dict,
        certificate: dict,
        agent: int,
        n_obstacle_slots: int,
        ipopt_options: dict,
        dual_warm_start: bool = False,
        jit: bool = False,
        guard: bool = True,
    ) -> None:
        self.i = agent
        self.model = config.model
        n, m = config.n_state, config.n_input
        self.n, self.m = n, m
        certificate_agent = certificate["agents"][agent]
        # h and T_p as the Rust controller resolved them (h is the scenario's)
        h = float(certificate["sample_period"])
        self.h = h
        self.N = N = round(float(certificate["prediction_horizon"]) / h)
        self.M = M = int(controller["intersample_points"])
        self.P = P = N * M
        self.dt = dt = h / M
        self.position_indices = list(config.position_indices)
        self.dim = len(self.position_indices)
        self.wrapped = list(config.wrapped_angle_indices)
        solver_cfg = controller["solver"]
        self.lam_nom = float(solver_cfg["slack_penalty"])
        self.lam_tube = float(solver_cfg["tube_penalty"])
        self.hard = int(solver_cfg["hard_tube_intervals"])
        self.lam_term = float(solver_cfg["terminal_penalty"])
        terminal = controller["terminal"]["constraint"]
        self.terminal = terminal
        ias = controller.get("inter_agent_stages")
        self.inter_points = P if ias is None else min(int(ias), N) * M
        self.Q = matrix_from_config(controller["cost"]["Q"], n)
        self.R = matrix_from_config(controller["cost"]["R"], m)
        term = certificate_agent["terminal"]
        self.Pm = np.asarray(term["p"], dtype=float)
        self.K = None if term.get("k") is None else np.asarray(term["k"], dtype=float)
        self.u_eq = np.asarray(term.get("u_eq") or np.zeros(m), dtype=float)
        self.eps_omega = float(certificate_agent["eps_omega"]["value"])
        wbar = float(certificate_agent["disturbance_bound"]["value"])
        lg = float(certificate_agent["lipschitz_g"]["value"])
        tight = controller["tightening"]
        s_times = dt * np.arange(P + 1)
        if tight == "paper":
            rho = wbar * s_times if abs(lg) < 1e-12 else wbar / lg * np.expm1(lg * s_times)
        elif tight == "none":
            rho = np.zeros(P + 1)
        else:
            stages = list(tight["schedule"])
            x = s_times / h

            def at(k):
                return 0.0 if k == 0 else stages[min(k - 1, len(stages) - 1)]

            rho = (
                np.array(
                    [
                        at(int(np.floor(v))) * (1 - (v - np.floor(v))) + at(int(np.floor(v)) + 1) * (v - np.floor(v))
                        for v in x
                    ]
                )
                if stages
                else np.zeros(P + 1)
            )
        self.rho = np.minimum(rho, RHO_CAP)
        self.ubar = float(config.input_bounds[agent])
        self.radius = float(config.radii[agent])
        self.eps = float(config.epsilon)
        self.others = [j for j in range(config.n_agents) if j != agent]
        self.n_obs = n_obstacle_slots
        if self.model == "unicycle":
            self.f = unicycle_f
        else:
            self.f = rigid_body_f(
                float(config.masses[agent]), np.asarray(config.inertias[agent]), np.asarray(config.gravity[agent])
            )
        self.dual_warm_start = dual_warm_start
        self.guard = guard
        t0 = time.perf_counter()
        self._build(ipopt_options, jit)
        self.build_time = time.perf_counter() - t0
        self.prev: dict | None = None
        self.prev_time: float | None = None

    # ------------------------------------------------------------------ structure

    def _row_kinds(self, s: int) -> tuple[bool, bool, bool]:
        """(tight row, tight row carries t, nominal row) at point s (fhocp/instances.rs
        select_rows, without the exact pruning of rows no trajectory can activate)."""
        k = (s - 1) // self.M
        if k < self.hard or self.rho[s] <= 0.0:
            return True, False, False
        return s % self.M == 0, s % self.M == 0, True

    def _build(self, opts: dict, jit: bool) -> None:
        n, m, N, M, P, dim = self.n, self.m, self.N, self.M, self.P, self.dim
        z = ca.SX.sym("z", n)
        u = ca.SX.sym("u", m)
        pts = []
        zz = z
        for _ in range(M):
            zz = rk4(self.f, zz, u, self.dt)
            pts.append(zz)
        interval = ca.Function("interval", [z, u], [ca.horzcat(*pts)])
        self.interval = interval
        # Rollout (x0, U) -> all P + 1 points, for plans and warm starts.
        x0s = ca.SX.sym("x0", n)
        Us = ca.SX.sym("U", m, N)
        cols = [x0s]
        zc = x0s
        for k in range(N):
            zk = interval(zc, Us[:, k])
            cols.extend(ca.horzsplit(zk))
            zc = zk[:, M - 1]
        self.rollout_fn = ca.Function("rollout", [x0s, Us], [ca.horzcat(*cols)])

        # Instances: per other agent a separation and a containment (connectivity) slot,
        # obstacle separation slots, the workspace containment, pitch for rigid bodies.
        self.inst = [("sep", j) for j in self.others] + [("cont", j) for j in self.others]
        self.inst += [("obs", o) for o in range(self.n_obs)] + [("ws", 0)]
        if self.model != "unicycle":
            self.inst.append(("pitch", 0))
        n_inst = len(self.inst)
        self.n_inst = n_inst

        # Parameters.
        pv: list[ca.SX] = []
        self.p_index: dict[str, slice] = {}

        def param(name: str, size: int) -> ca.SX:
            start = sum(int(x.numel()) for x in pv)
            v = ca.SX.sym(name, size)
            pv.append(v)
            self.p_index[name] = slice(start, start + size)
            return v

        x0 = param("x0", n)
        goal = param("goal", n)
        centres, bt, bn = {}, {}, {}
        for q, (kind, _j) in enumerate(self.inst):
            if kind == "pitch":
                continue
            centres[q] = ca.reshape(param(f"c{q}", dim * P), dim, P)
            bt[q] = param(f"bt{q}", P)
            bn[q] = param(f"bn{q}", P)
        p_all = ca.vertcat(*pv)
        self.n_p = int(p_all.numel())

        # Decision variables, one block per interval: U_k, X_{k+1}, t_k (k ≥ hard), w_k.
        xv, lbx, ubx = [], [], []
        self.x_blocks: list[slice] = []
        Uk, Xk, Tk, Wk = [], [], [], []
        off = 0
        for k in range(N):
            start = off
            uk = ca.SX.sym(f"u{k}", m)
            xk = ca.SX.sym(f"x{k + 1}", n)
            xv += [uk, xk]
            lbx += [-np.inf] * (m + n)
            ubx += [np.inf] * (m + n)
            off += m + n
            tk = None
            if k >= self.hard:
                tk = ca.SX.sym(f"t{k}", n_inst)
                xv.append(tk)
                lbx += [0.0] * n_inst
                ubx += [np.inf] * n_inst
                off += n_inst
            wk = ca.SX.sym(f"w{k}", n_inst)
            xv.append(wk)
            lbx += [0.0] * n_inst
            ubx += [np.inf] * n_inst
            off += n_inst
            self.x_blocks.append(slice(start, off))
            Uk.append(uk)
            Xk.append(xk)
            Tk.append(tk)
            Wk.append(wk)
        tT = ca.SX.sym("tT")
        xv.append(tT)
        lbx.append(0.0)
        ubx.append(np.inf if self.terminal == "soft" else 0.0)
        self.i_tT = off
        off += 1
        xall = ca.vertcat(*xv)
        self.n_x = off
        self.lbx, self.ubx = np.array(lbx), np.array(ubx)
        self.u_slices = [slice(b.start, b.start + m) for b in self.x_blocks]
        self.x_slices = [slice(b.start + m, b.start + m + n) for b in self.x_blocks]

        Qd, Rd, Pd = ca.DM(self.Q), ca.DM(self.R), ca.DM(self.Pm)

        def err(zs):
            return zs - goal

        pidx = self.position_indices
        lim = math.pi / 2 - self.eps

        def margins(q: int, kind: str, s: int, zs: ca.SX) -> tuple[list, list]:
            """(tightened, untightened) margins of instance q at point s (≥ 0: met);
            which of them the FHOCP carries follows `_row_kinds`."""
            if kind == "pitch":
                th = zs[4]
                lt = lim - self.rho[s]
                return [lt - th, lt + th], [lim - th, lim + th]
            d = ca.sqrt(ca.sumsqr(zs[pidx] - centres[q][:, s - 1]) + 1e-12)
            if kind in ("sep", "obs"):  # ‖p − c‖ ≥ b
                return [d - bt[q][s - 1]], [d - bn[q][s - 1]]
            return [bt[q][s - 1] - d], [bn[q][s - 1] - d]  # ‖p − c‖ ≤ b

        J = 0
        pen = 0
        g, lbg, ubg = [], [], []
        self.g_blocks: list[slice] = []
        goff = 0
        states = [x0, *Xk]
        for k in range(N):
            gstart = goff
            e = err(states[k])
            J += self.h * (ca.mtimes([e.T, Qd, e]) + ca.mtimes([Uk[k].T, Rd, Uk[k]]))
            inner = interval(states[k], Uk[k])
            g.append(Xk[k] - inner[:, M - 1])
            lbg += [0.0] * n
            ubg += [0.0] * n
            g.append(ca.dot(Uk[k], Uk[k]))
            lbg.append(-np.inf)
            ubg.append(self.ubar**2)
            goff += n + 1
            for q, (kind, _j) in enumerate(self.inst):
                wq = Wk[k][q]
                tq = Tk[k][q] if Tk[k] is not None else None
                for jj in range(1, M + 1):
                    s = k * M + jj
                    zs = Xk[k] if jj == M else inner[:, jj - 1]
                    has_t, t_slack, has_n = self._row_kinds(s)
                    tight, nominal = margins(q, kind, s, zs)
                    rows = []
                    if has_t:
                        rows += [c + (tq if t_slack else 0) + wq for c in tight]
                    if has_n:
                        rows += [c + wq for c in nominal]
                    g += rows
                    lbg += [0.0] * len(rows)
                    ubg += [np.inf] * len(rows)
                    goff += len(rows)
            if Tk[k] is not None:
                pen += self.lam_tube * ca.sum1(Tk[k])
            pen += self.lam_nom * ca.sum1(Wk[k])
            self.g_blocks.append(slice(gstart, goff))
        eN = err(Xk[N - 1])
        VN = ca.mtimes([eN.T, Pd, eN])
        J += VN
        if self.terminal != "off":
            g.append(VN - (math.sqrt(self.eps_omega) + tT) ** 2)
            lbg.append(-np.inf)
            ubg.append(0.0)
            goff += 1
            pen += self.lam_term * tT
        self.n_g = goff
        self.lbg, self.ubg = np.array(lbg), np.array(ubg)
        obj = J + pen
        self.cost_fn = ca.Function("cost", [xall, p_all], [J, obj])

        # The same J and exact-penalty merit of an input sequence alone, on its nonlinear
        # rollout from the measured state (the slacks at their optimum: per constraint and
        # interval w = the largest untightened violation, t = the rest of the tightened
        # one), as fhocp/merit.rs `merit` evaluates it; used to compare IPOPT's result with the
        # shifted candidate ũ.
        Us = ca.SX.sym("U", m, N)
        zr = self.rollout_fn(x0, Us)
        Jr = 0
        penr = 0
        for k in range(N):
            e = err(zr[:, k * M])
            Jr += self.h * (ca.mtimes([e.T, Qd, e]) + ca.mtimes([Us[:, k].T, Rd, Us[:, k]]))
            lam_k = self.lam_nom if k < self.hard else self.lam_tube
            for q, (kind, _j) in enumerate(self.inst):
                w_viol, t_viol = 0, 0
                for jj in range(1, M + 1):
                    s = k * M + jj
                    has_t, t_slack, has_n = self._row_kinds(s)
                    tight, nominal = margins(q, kind, s, zr[:, s])
                    if has_t:
                        for c in tight:
                            if t_slack:
                                t_viol = ca.fmax(t_viol, -c)
                            else:
                                w_viol = ca.fmax(w_viol, -c)
                    if has_n:
                        for c in nominal:
                            w_viol = ca.fmax(w_viol, -c)
                penr += lam_k * ca.fmax(t_viol - w_viol, 0) + self.lam_nom * w_viol
        eN = err(zr[:, P])
        VNr = ca.mtimes([eN.T, Pd, eN])
        Jr += VNr
        if self.terminal != "off":
            penr += self.lam_term * ca.fmax(ca.sqrt(VNr) - math.sqrt(self.eps_omega), 0)
        self.merit_fn = ca.Function("merit", [Us, p_all], [Jr, Jr + penr])
        nlp = {"x": xall, "p": p_all, "f": obj, "g": ca.vertcat(*g)}
        o = dict(opts)
        if jit:
            o.update({"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O1"], "verbose": False}})
        self.solver = ca.nlpsol(f"fhocp_{self.i}", "ipopt", nlp, o)

    # ------------------------------------------------------------------ per solve

    def _warm_start(self, view: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
        """Shifted previous solution (ũ of the feasibility appendix) or the hold input."""
        N = self.N
        x0 = np.asarray(view["state"], dtype=float)
        shifted = self.prev is not None and abs(view["time"] - self.prev_time - self.h) < 1e-6 * max(self.h, 1.0)
        U = np.tile(self.u_eq, (N, 1))
        xw = np.zeros(self.n_x)
        lam_g = lam_x = None
        if shifted:
            prev = self.prev
            U[: N - 1] = prev["U"][1:]
            if self.K is not None:
                zs = np.asarray(self.rollout_fn(x0, U.T))
                e = zs[:, (N - 1) * self.M] - np.asarray(view["goal"], dtype=float)
                for i in self.wrapped:
                    e[i] = wrap_angle(e[i])
                U[N - 1] = self.u_eq + self.K @ e
            # slacks and multipliers shifted by one interval (the last block repeats)
            for k in range(N):
                src = self.x_blocks[min(k + 1, N - 1)]
                dst = self.x_blocks[k]
                if (src.stop - src.start) == (dst.stop - dst.start):
                    xw[dst] = prev["x"][src]
            if self.dual_warm_start:
                lam_g = np.zeros(self.n_g)
                lam_x = np.zeros(self.n_x)
                for k in range(N):
                    src, dst = self.g_blocks[min(k + 1, N - 1)], self.g_blocks[k]
                    if (src.stop - src.start) == (dst.stop - dst.start):
                        lam_g[dst] = prev["lam_g"][src]
                    sx, dx = self.x_blocks[min(k + 1, N - 1)], self.x_blocks[k]
                    if (sx.stop - sx.start) == (dx.stop - dx.start):
                        lam_x[dx] = prev["lam_x"][sx]
                lam_g[self.g_blocks[-1].stop :] = prev["lam_g"][self.g_blocks[-1].stop :]
                lam_x[self.i_tT] = prev["lam_x"][self.i_tT]
            xw[self.i_tT] = prev["x"][self.i_tT]
        for k in range(N):
            nrm = np.linalg.norm(U[k])
            if nrm > self.ubar:
                U[k] *= self.ubar / nrm
        zs = np.asarray(self.rollout_fn(x0, U.T))
        for k in range(N):
            xw[self.u_slices[k]] = U[k]
            xw[self.x_slices[k]] = zs[:, (k + 1) * self.M]
        return xw, zs, lam_g, lam_x

    def _params(self, view: dict, plans: list[Plan | None], zs_warm: np.ndarray) -> np.ndarray:
        P, dim = self.P, self.dim
        p = np.zeros(self.n_p)
        x0 = np.asarray(view["state"], dtype=float)
        goal = np.asarray(view["goal"], dtype=float).copy()
        for i in self.wrapped:
            goal[i] = x0[i] - wrap_angle(x0[i] - goal[i])
        p[self.p_index["x0"]] = x0
        p[self.p_index["goal"]] = goal
        eps = float(view["epsilon"])
        p0 = x0[[0, 1, 2]] if dim == 3 else np.array([x0[0], x0[1], 0.0])
        if self.model == "unicycle":
            own_step = self.ubar * self.dt
        else:
            pos = zs_warm[:3, :]
            own_step = 1.5 * float(np.max(np.linalg.norm(np.diff(pos, axis=1), axis=0))) + 0.01
        rho = self.rho[1:]
        times = float(view["time"]) + self.dt * np.arange(P + 1)
        sensed = {int(o["index"]): o for o in view["sensed"]}
        obstacles = sorted(view["obstacles"], key=lambda o: float(np.linalg.norm(np.asarray(o["center"]) - p0)))
        self.dropped_obstacles = max(0, len(obstacles) - self.n_obs)
        ism = np.vectorize(intersample_margin)
        active = np.arange(1, P + 1) <= self.inter_points
        for q, (kind, j) in enumerate(self.inst):
            if kind == "pitch":
                continue
            cs = self.p_index[f"c{q}"]
            if kind in ("sep", "cont"):
                other = sensed.get(j)
                if other is None or (kind == "cont" and not other.get("is_neighbour", False)):
                    self._inactive(p, q, kind, p0)
                    continue
                plan = plans[j] if j < len(plans) else None
                if plan is not None:
                    c = plan.at(times)
                else:
                    c = np.tile(np.asarray(other["position"], dtype=float), (P + 1, 1))
                step = float(np.max(np.linalg.norm(np.diff(c, axis=0), axis=1))) if P > 0 else 0.0
                p[cs] = c[1:, :dim].T.reshape(-1, order="F")
                if kind == "sep":
                    b = self.radius + float(other["radius"]) + eps
                    bt = (b + rho) + ism(b + rho, own_step + step)
                    bn = b + ism(np.full(P, b), own_step + step)
                    bt = np.where(active, bt, -1.0)
                    bn = np.where(active, bn, -1.0)
                    # inactive points: a trivially met bound (−1 m)
                else:
                    b = float(view["sensing_range"]) - eps
                    bt = np.where(active, b - rho, 1e4)
                    bn = np.where(active, np.full(P, b), 1e4)
            elif kind == "obs":
                if j >= len(obstacles):
                    self._inactive(p, q, "sep", p0)
                    continue
                o = obstacles[j]
                c = np.asarray(o["center"], dtype=float)
                p[cs] = np.tile(c[:dim], P)
                b = self.radius + float(o["radius"]) + eps
                bt = (b + rho) + ism(b + rho, own_step)
                bn = b + ism(np.full(P, b), own_step)
            else:  # workspace
                ws = view["workspace"]
                c = np.asarray(ws["center"], dtype=float)
                p[cs] = np.tile(c[:dim], P)
                b = float(ws["radius"]) - self.radius - eps
                bt = b - rho
                bn = np.full(P, b)
            p[self.p_index[f"bt{q}"]] = bt
            p[self.p_index[f"bn{q}"]] = bn
        return p

    def _inactive(self, p: np.ndarray, q: int, kind: str, p0: np.ndarray) -> None:
        dim = self.dim
        c = p0[:dim].copy()
        if kind in ("sep", "obs"):
            c[0] += FAR
            bt = bn = np.zeros(self.P)
        else:
            bt = bn = np.full(self.P, 1e4)
        p[self.p_index[f"c{q}"]] = np.tile(c, self.P)
        p[self.p_index[f"bt{q}"]] = bt
        p[self.p_index[f"bn{q}"]] = bn

    def solve(self, view: dict, plans: list[Plan | None]) -> tuple[np.ndarray, Plan, dict]:
        """Solve at the view's sampling time; returns (input, published plan, info)."""
        t0 = time.perf_counter()
        xw, zs_warm, lam_g, lam_x = self._warm_start(view)
        p = self._params(view, plans, zs_warm)
        args = {"x0": xw, "p": p, "lbx": self.lbx, "ubx": self.ubx, "lbg": self.lbg, "ubg": self.ubg}
        if lam_g is not None:
            args["lam_g0"] = lam_g
            args["lam_x0"] = lam_x
        ts = time.perf_counter()
        sol = self.solver(**args)
        t_solver = time.perf_counter() - ts
        st = self.solver.stats()
        status = st.get("return_status", "?")
        x = np.asarray(sol["x"]).ravel()
        ok = np.all(np.isfinite(x)) and status in (
            "Solve_Succeeded",
            "Solved_To_Acceptable_Level",
            "Maximum_Iterations_Exceeded",
            "Maximum_CpuTime_Exceeded",
        )
        fallback = None
        if not ok:
            x = xw
            fallback = "solver_failed"
        U = np.stack([x[s] for s in self.u_slices])
        for k in range(self.N):
            nrm = np.linalg.norm(U[k])
            if nrm > self.ubar:
                U[k] *= self.ubar / nrm
        J, merit = (float(v) for v in self.merit_fn(U.T, p))
        if self.guard and fallback is None:
            # Never worse than the admissible candidate ũ (the shifted warm start): a
            # local NLP solver can end in a worse stationary point of the nonconvex
            # penalised problem than the point it started from.
            U_ws = np.stack([xw[s] for s in self.u_slices])
            J_ws, merit_ws = (float(v) for v in self.merit_fn(U_ws.T, p))
            if merit_ws < merit - 1e-9 * (1.0 + abs(merit)):
                U, J, merit, x = U_ws, J_ws, merit_ws, xw
                fallback = "kept_candidate"
        x0 = np.asarray(view["state"], dtype=float)
        zs = np.asarray(self.rollout_fn(x0, U.T))
        pos = np.zeros((self.P + 1, 3))
        pos[:, : self.dim] = zs[: self.dim, :].T
        plan = Plan(self.i, float(view["time"]), self.dt, pos)
        solved = fallback is None
        self.prev = {
            "U": U,
            "x": x,
            "lam_g": np.asarray(sol["lam_g"]).ravel() if solved else np.zeros(self.n_g),
            "lam_x": np.asarray(sol["lam_x"]).ravel() if solved else np.zeros(self.n_x),
        }
        self.prev_time = float(view["time"])
        wall = time.perf_counter() - t0
        info = {
            "agent": self.i,
            "time": float(view["time"]),
            "status": status,
            "fallback": fallback,
            "iterations": int(st.get("iter_count", -1)),
            "wall_time_s": wall,
            "solver_call_s": t_solver,
            "cost": J,
            "merit": merit,
            # IPOPT's slacks (None where its solution was not applied): the largest, and w of
            # the applied interval (the violation of its tightened rows the NLP accepts)
            "max_slack": float(max([0.0] + [float(np.max(x[b][self.m + self.n :])) for b in self.x_blocks]))
            if solved
            else None,
            "max_first_interval_slack": float(np.max(x[self.x_blocks[0]][self.m + self.n :], initial=0.0))
            if solved
            else None,
            "terminal_slack": float(x[self.i_tT]) if solved else None,
            "dropped_obstacles": self.dropped_obstacles,
        }
        return U[0].copy(), plan, info
