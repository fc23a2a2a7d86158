"""The DNMPC's theory certificate (Theorem 2's ingredients) and its text form."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from . import _core
from .config import ConfigSource, load_config
from .controllers import DEFAULT_CONTROLLER, ControllerSource, resolve_controller


def certify(config: ConfigSource, controller: ControllerSource = DEFAULT_CONTROLLER) -> dict[str, Any]:
    """The theory certificate of ``controller`` on scenario ``config``.

    Per agent: terminal ingredients (LQR when the linearisation at the goal is
    stabilizable, else a statement that it is not and that user values are used),
    L_g, L_V, ε_Ψ, ε_Ω (each with its source), the tube radius ρ(s) per stage and
    whether the tightened sets are empty, Theorem condition 3 (the largest admissible
    w̄ and whether the configured w̄ satisfies it), the ultimate error bound, and
    whether an agent outside the sensing range can reach the collision distance within
    one period (``unsensed_encounter``).
    """
    cfg = load_config(config)
    text, _ = resolve_controller(controller, cfg)
    return _core.certify(cfg, text)


def format_certificate(cert: Mapping[str, Any]) -> list[str]:
    """The certificate as human-readable lines."""

    def num(x: Any, fmt: str = ".4g") -> str:
        return "n/a" if x is None else format(float(x), fmt)

    lines = [
        f"certificate: controller {cert.get('controller')}, scenario {cert.get('scenario')}",
        f"  h = {num(cert.get('sample_period'))} s, T_p = {num(cert.get('prediction_horizon'))} s",
    ]
    for a in cert.get("agents", []):
        term = a["terminal"]
        lines.append(f"  agent {a['agent']} ({a['name']}, {a['model']}):")
        lines.append(f"    terminal ingredients: {term['method']}; {term['statement']}")
        lines.append(f"      lambda_max(P) = {num(term['lambda_max_p'])}, lambda_min(P) = {num(term['lambda_min_p'])}")
        for key, label in (
            ("lipschitz_g", "L_g"),
            ("lipschitz_v", "L_V"),
            ("eps_psi", "eps_Psi"),
            ("eps_omega", "eps_Omega"),
            ("disturbance_bound", "w_bar"),
        ):
            v = a[key]
            lines.append(f"    {label:<10} = {num(v['value']):>10}   ({v['source']})")
        tube = a.get("tube", [])
        radii = ", ".join(f"{s['radius']:.4g}" for s in tube)
        if a.get("tightening"):
            lines.append(f"    tightening: {a['tightening_guarantee']}")
        lines.append(f"    tube radius rho(s) at s = h..T_p: {radii}")
        if tube:
            lines.append(f"    tube radius at T_p: {tube[-1]['radius']:.4g}")
        if a.get("tightened_sets_empty_at_any_stage"):
            stage = a.get("first_empty_stage")
            why = "; ".join(tube[stage - 1]["empty_because"]) if stage and stage <= len(tube) else ""
            lines.append(f"    tightened sets EMPTY from stage {stage}{': ' + why if why else ''}")
        else:
            lines.append("    tightened sets non-empty at every stage")
        holds = a.get("condition3_holds")
        verdict = "n/a" if holds is None else ("holds" if holds else "FAILS")
        lines.append(
            f"    Theorem condition 3: largest admissible w_bar = {num(a.get('largest_admissible_disturbance'))}, "
            f"configured {num(a['disturbance_bound']['value'])}: {verdict}"
        )
        lines.append(
            f"    ultimate error bound sqrt(eps_Omega / lambda_max(P)) = {num(a.get('ultimate_bound'))} "
            "(the paper's Remark; the radius of the largest ball inside Omega)"
        )
        enc = a.get("unsensed_encounter")
        if enc:
            lines.append(f"    agents not yet sensed: {enc['statement']}")
        lam_min = term.get("lambda_min_p")
        eps_omega = a["eps_omega"]["value"]
        if lam_min and eps_omega is not None and lam_min > 0:
            # V = eᵀPe ≤ ε_Ω implies ‖e‖² ≤ ε_Ω / λ_min(P) (Rayleigh): the bound on ‖e‖ itself.
            lines.append(
                f"    V <= eps_Omega implies |e| <= sqrt(eps_Omega / lambda_min(P)) = {math.sqrt(eps_omega / lam_min):.4g}"
            )
    for note in cert.get("notes", []):
        lines.append(f"  note: {note}")
    return lines


__all__ = ["certify", "format_certificate"]
