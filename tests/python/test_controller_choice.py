"""A controller for a scenario of any agent count and model: the `auto` default
(`swarmpc.controllers.default_controller`) everywhere a controller is taken, the flow
order checked at load, and the acceptance suites' shape."""

from __future__ import annotations

import json

import numpy as np
import pytest
import swarmpc
from conftest import SCENARIOS
from swarmpc import ConfigError
from swarmpc.controllers import default_controller, resolve_controller
from swarmpc.evaluation.instances import build_instance
from swarmpc.evaluation.suite import load_suite
from swarmpc.policies import DnmpcPolicy, make_policy
from swarmpc.scenarios import random_scenario


def test_the_default_controller_follows_the_scenario():
    assert default_controller(SCENARIOS / "paper_unicycle.json") == "paper"
    assert default_controller(SCENARIOS / "rigid3d_swap4.json") == "rigid3d"
    for n in (3, 5, 8):
        assert default_controller(random_scenario(n, 1, seed=n, model="unicycle")) == "unicycle"
    assert default_controller(random_scenario(4, 1, seed=1, model="rigid_body")) == "rigid_body"
    with pytest.raises(ConfigError, match="chosen by the scenario"):
        resolve_controller("auto")
    text, label = resolve_controller("auto", random_scenario(5, 1, seed=2, model="unicycle"))
    assert label == "unicycle" and '"unicycle_dnmpc"' in text


def test_the_dnmpc_policy_runs_on_any_agent_count_by_default():
    policy = make_policy("dnmpc")
    for n in (3, 5):
        cfg = random_scenario(n, 1, seed=10 + n, model="unicycle")
        world = swarmpc.World(cfg)
        world.reset(0)
        policy.reset(world, 0)
        assert policy.controller_label == "unicycle"
        for _ in range(3):
            u = policy.act()
            assert u.shape == (n, 2)
            world.step(u)
    # the same policy object, bound to the paper's world, takes the paper's controller
    world = swarmpc.World(swarmpc.load_config(SCENARIOS / "paper_unicycle.json"))
    world.reset(0)
    policy.reset(world, 0)
    assert policy.controller_label == "paper"


def test_the_paper_order_on_another_agent_count_fails_at_load_naming_flow_order():
    cfg = random_scenario(5, 1, seed=3, model="unicycle")
    world = swarmpc.World(cfg)
    world.reset(0)
    with pytest.raises(ConfigError) as e:
        DnmpcPolicy(world, controller="paper")
    issues = dict(e.value.issues)
    assert "flow.order" in issues, e.value.issues
    assert "permutation" in issues["flow.order"] and "0..5" in issues["flow.order"]
    assert "index order" in issues["flow.order"]
    with pytest.raises(ConfigError, match=r"flow\.order"):
        swarmpc.run_dnmpc(cfg, "paper", steps=1)


def test_run_dnmpc_and_certify_default_to_the_scenario_controller():
    cfg = random_scenario(4, 1, seed=4, model="unicycle")
    run = swarmpc.run_dnmpc(cfg, steps=5, seed=0)
    assert run.controller == "unicycle" and run.states.shape == (6, 4, 3)
    cert = swarmpc.certify(cfg)
    assert len(cert["agents"]) == 4


def test_the_acceptance_suites_cover_what_they_promise():
    paper = load_suite("paper_perturbations")
    assert len(paper.scenarios) >= 40
    assert {e.model for e in paper.scenarios} == {"unicycle"}
    phases = {e.perturb.get("disturbance_phase") for e in paper.scenarios}
    assert len([p for p in phases if p != "random"]) == 8
    scales = {e.perturb["disturbance_bound"]["certified"] for e in paper.scenarios}
    assert max(scales) == 1.0, "within the certified w_bar"
    labels = " ".join(str(e.controller) for e in paper.scenarios)
    for what in ("concurrent", "delay_steps", "drop_probability"):
        assert what in labels
    gen = load_suite("generated")
    assert {e.model for e in gen.scenarios} == {"unicycle", "rigid_body"}
    counts = {e.generate["agents"] for e in gen.scenarios if e.generate}
    assert min(counts) == 3 and max(counts) == 16
    assert all(e.generate and e.generate["obstacles_on_paths"] >= 1 for e in gen.scenarios)
    assert all(e.controller["deadlock"]["resolution"] == "rotate_goal" for e in gen.scenarios)
    assert all(e.controller["guidance"]["mode"] == "visibility" for e in gen.scenarios)
    assert all(e.controller["formation"] == {"mode": "rigid_motion", "path": "map"} for e in gen.scenarios)
    # every generated case of seed 0 builds a valid instance
    for e in gen.scenarios:
        inst = build_instance(e, 0)
        assert inst.config.n_agents == e.generate["agents"]


def test_the_generator_places_obstacles_on_the_agents_paths():
    cfg = random_scenario(3, 1, seed=1, model="unicycle", obstacles_on_paths=2, path_obstacle_radius=[0.5, 0.6])
    obstacles = json.loads(cfg.to_json())["obstacles"]
    assert len(obstacles) == 3 and all(0.5 <= o["radius"] <= 0.6 for o in obstacles[1:])


def test_suites_need_no_flow_order_patch():
    for name in ("smoke", "standard"):
        for e in load_suite(name).scenarios:
            assert "order" not in str(e.controller), (name, e.id)


def test_swarmpc_run_takes_the_scenario_controller_and_rejects_the_paper_order_at_load(tmp_path, capsys):
    from swarmpc.cli import main

    path = tmp_path / "five.json"
    path.write_text(random_scenario(5, 1, seed=5, model="unicycle").to_json(), encoding="utf-8")
    assert main(["run", str(path), "--policy", "dnmpc", "--steps", "3", "--out", str(tmp_path / "out")]) == 0
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert "unicycle" in json.dumps(metrics)
    capsys.readouterr()
    assert main(["run", str(path), "--policy", "dnmpc", "--controller", "paper", "--out", str(tmp_path / "o2")]) == 2
    assert "flow.order" in capsys.readouterr().err


def test_the_rigid_body_controller_judges_iterates_over_its_whole_horizon():
    # The generated rigid_body_8 case, seed 2 (30 s). Without the speed limit (bodies
    # coasting at several m/s) and judged over its first two intervals only, an applied
    # input leaves a neighbour pair splitting around an obstacle a few intervals later
    # (hard connectivity and obstacle substeps); judged over the whole horizon, every goal
    # is reached without one. The shipped controller (whole horizon, ‖ṗ‖ ≤ 2 m/s) reaches
    # every goal without one, and so does the speed limit with the two-interval rule.
    # The suite's guidance and formation reference are turned off here (the controller as
    # shipped): guidance keeps the pair from splitting even with the two-interval rule and
    # no limit.
    inst = build_instance(load_suite("generated").scenario("rigid_body_8"), 2)
    assert inst.controller["solver"]["safety_intervals"] == 10
    assert inst.controller["speed_limit"] == 2.0
    shipped = json.loads(json.dumps(inst.controller))
    shipped["guidance"] = {"mode": "off"}
    shipped["formation"] = {"mode": "off"}

    def run(controller, steps=inst.steps):
        r = swarmpc.run_dnmpc(inst.config, controller, steps=steps, seed=inst.world_seed)
        m = r.episode_metrics
        return m["all_goals_reached"], {k: v["hard_violating_substeps"] for k, v in m["totals"].items()}

    def variant(**changes):
        c = json.loads(json.dumps(shipped))
        if "guidance" in changes:
            c["guidance"] = changes["guidance"]
        if "safety_intervals" in changes:
            c["solver"]["safety_intervals"] = changes["safety_intervals"]
        if "speed_limit" in changes:
            c["speed_limit"] = changes["speed_limit"]
        return c

    for controller in (shipped, variant(speed_limit=None), variant(safety_intervals=2)):
        goals, hard = run(controller)
        assert goals and not any(hard.values()), hard
    _, hard_two = run(variant(speed_limit=None, safety_intervals=2), steps=20)  # splits within 2 s
    assert hard_two["connectivity"] > 0, hard_two
    _, hard_guided = run(variant(speed_limit=None, safety_intervals=2, guidance=inst.controller["guidance"]), steps=20)
    assert not any(hard_guided.values()), hard_guided


def test_the_unicycle_controller_retries_rejected_steps_and_the_swarm_moves():
    # The shipped unicycle controller retries a rejected SCP step with a halved trust
    # region without using up an iteration (3 per solve) and judges iterates over its
    # whole horizon (6 intervals). On the 16-unicycle swarm, whose agents start at rest
    # in front of obstacles, that reaches every goal in 6 s without a hard violation; a
    # report's QP count (retries included) then exceeds max_iterations.
    text, label = resolve_controller("auto", SCENARIOS / "unicycle_swarm16.json")
    ctrl = json.loads(text)
    assert label == "unicycle"
    assert ctrl["solver"]["trust_region_retries"] == 3 and ctrl["solver"]["safety_intervals"] == 6
    run = swarmpc.run_dnmpc(SCENARIOS / "unicycle_swarm16.json", "auto")
    m = run.episode_metrics
    assert m["all_goals_reached"]
    assert not any(v["hard_violating_substeps"] for v in m["totals"].values()), m["totals"]
    assert max(r["scp_iterations"] for r in run.reports()) > ctrl["solver"]["max_iterations"]


@pytest.mark.parametrize("bad", [-1, 1001, 0.5, "3", None])
def test_trust_region_retries_outside_its_range_is_a_config_error_naming_it(bad):
    text, _ = resolve_controller("unicycle")
    ctrl = json.loads(text)
    ctrl["solver"]["trust_region_retries"] = bad
    cfg = random_scenario(3, 1, seed=1, model="unicycle")
    with pytest.raises(ConfigError) as e:
        swarmpc.run_dnmpc(cfg, ctrl, steps=1)
    assert "solver.trust_region_retries" in dict(e.value.issues), e.value.issues


def test_a_sensing_speed_limit_holds_the_encounter_condition_and_every_applied_speed():
    cfg = swarmpc.load_config(SCENARIOS / "paper_unicycle.json")
    base = json.loads(resolve_controller("paper", cfg)[0])
    assert base.get("speed_limit") is None
    plain = swarmpc.certify(cfg, base)["agents"][0]["unsensed_encounter"]
    assert plain["holds"] is False and plain["room"] == pytest.approx(0.99)
    limited = dict(base, speed_limit="sensing")
    for a in swarmpc.certify(cfg, limited)["agents"]:
        assert a["unsensed_encounter"]["holds"] is True
    run = swarmpc.run_dnmpc(cfg, limited, steps=20, seed=0)
    assert abs(run.applied[:, :, 0]).max() <= plain["speed_limit_that_holds"] + 1e-12
    with pytest.raises(ConfigError, match="speed_limit"):
        swarmpc.run_dnmpc(cfg, dict(base, speed_limit=-1.0), steps=1, seed=0)
    # on the rigid body the limit is a cone on the state's velocity ṗ
    rigid = swarmpc.load_config(SCENARIOS / "rigid3d_swap4.json")
    rigid_base = json.loads(resolve_controller("rigid3d", rigid)[0])
    free = swarmpc.run_dnmpc(rigid, rigid_base, steps=30, seed=0)
    slow = swarmpc.run_dnmpc(rigid, dict(rigid_base, speed_limit=1.0), steps=30, seed=0)

    def top_speed(r: swarmpc.RunResult) -> float:
        return float(np.linalg.norm(np.asarray(r.states)[:, :, 6:9], axis=2).max())

    assert top_speed(free) > 2.0
    # the plans keep ‖ṗ‖ ≤ 1; two bodies are 10 % lighter than the model and w is bounded
    # by 0.05, so within one interval (h = 0.05 s, ū = 10 N, m = 2 kg) the world's speed
    # exceeds the plan's by at most (ū/(0.9 m) − ū/m + w̄)·h ≈ 0.030 m/s
    assert top_speed(slow) <= 1.0 + (10 / 1.8 - 10 / 2 + 0.05) * 0.05


def test_the_disturbance_estimate_is_reported_per_solve_and_its_gain_is_checked():
    cfg = swarmpc.load_config(SCENARIOS / "paper_unicycle.json")
    base = json.loads(resolve_controller("paper", cfg)[0])
    assert base.get("disturbance_estimate") is None
    off = swarmpc.run_dnmpc(cfg, base, steps=5, seed=0)
    assert all(r["disturbance_estimate"] == 0.0 for r in off.reports())
    on = swarmpc.run_dnmpc(cfg, dict(base, disturbance_estimate=1.0), steps=5, seed=0)
    est = [r["disturbance_estimate"] for r in on.reports() if r["agent"] == 0]
    # none at the first solve, then the paper's w = 0.1 sin(2t) [1, 1, 1] capped at w̄ = 0.1
    assert est[0] == 0.0 and all(0.0 < e <= 0.1 + 1e-12 for e in est[1:]), est
    assert not np.array_equal(on.states, off.states)
    for bad in (0.0, 2.0, "yes"):
        with pytest.raises(ConfigError) as e:
            swarmpc.run_dnmpc(cfg, dict(base, disturbance_estimate=bad), steps=1, seed=0)
        assert "disturbance_estimate" in dict(e.value.issues), e.value.issues


def test_paper_robust_is_the_paper_controller_with_the_sensing_limit_and_the_estimate():
    cfg = swarmpc.load_config(SCENARIOS / "paper_unicycle.json")
    paper = json.loads(resolve_controller("paper", cfg)[0])
    robust = json.loads(resolve_controller("paper_robust", cfg)[0])
    assert (robust["speed_limit"], robust["disturbance_estimate"]) == ("sensing", 1.0)
    extra = {"name", "description", "speed_limit", "disturbance_estimate"}
    assert {k: v for k, v in robust.items() if k not in extra} == {k: v for k, v in paper.items() if k not in extra}
    limit = swarmpc.certify(cfg, "paper")["agents"][0]["unsensed_encounter"]["speed_limit_that_holds"]
    assert all(a["unsensed_encounter"]["holds"] for a in swarmpc.certify(cfg, "paper_robust")["agents"])
    run = swarmpc.run_dnmpc(cfg, "paper_robust", steps=30, seed=0)
    assert abs(run.applied[:, :, 0]).max() <= limit + 1e-12
    est = [r["disturbance_estimate"] for r in run.reports()]
    assert max(est) > 0.0


def test_paper_guided_is_paper_robust_with_guidance_and_the_horizon_rule():
    cfg = swarmpc.load_config(SCENARIOS / "paper_unicycle.json")
    robust = json.loads(resolve_controller("paper_robust", cfg)[0])
    guided = json.loads(resolve_controller("paper_guided", cfg)[0])
    # resolve_controller gives the files as written: an absent key is its code default
    assert guided["guidance"] == {"mode": "visibility"} and "guidance" not in robust
    assert guided["solver"]["prefer_horizon_safe"] is True and "prefer_horizon_safe" not in robust["solver"]

    def rest(c: dict) -> dict:
        out = {k: v for k, v in c.items() if k not in {"name", "description", "guidance"}}
        out["solver"] = {k: v for k, v in c["solver"].items() if k != "prefer_horizon_safe"}
        return out

    assert rest(guided) == rest(robust)
    run = swarmpc.run_dnmpc(cfg, "paper_guided", steps=100, seed=0)
    em = run.episode_metrics
    assert em["all_goals_reached"]
    for kind in ("collision", "connectivity", "obstacle", "boundary"):
        assert em["totals"][kind]["tight_violating_substeps"] == 0, (kind, em["totals"][kind])
    # the guidance steers around the obstacles on the agents' lines to their goals
    assert sum(int(x) for d in run.diagnostics for x in d.get("guided", [])) > 0


def test_paper_shielded_is_paper_guided_with_the_shield():
    cfg = swarmpc.load_config(SCENARIOS / "paper_unicycle.json")
    guided = json.loads(resolve_controller("paper_guided", cfg)[0])
    shielded = json.loads(resolve_controller("paper_shielded", cfg)[0])
    assert shielded["shield"] == {"reserve": 0.01} and "shield" not in guided
    # besides the shield: a wider guidance clearance, no consistency bound, and the
    # smaller terminal set whose Omega lies inside the goal tolerance
    assert shielded["guidance"] == {**guided["guidance"], "clearance": 0.5}
    assert shielded["flow"] == {**guided["flow"], "consistency_bound": "off"}
    assert shielded["terminal"] == {**guided["terminal"], "eps_omega": 0.0015}
    drop = {"name", "description", "shield", "guidance", "flow", "terminal"}
    assert {k: v for k, v in shielded.items() if k not in drop} == {k: v for k, v in guided.items() if k not in drop}
    run = swarmpc.run_dnmpc(cfg, "paper_shielded", steps=100, seed=0)
    em = run.episode_metrics
    assert em["all_goals_reached"]
    for kind in ("collision", "connectivity", "obstacle", "boundary"):
        assert em["totals"][kind]["hard_violating_substeps"] == 0, (kind, em["totals"][kind])
    shields = [r["shield"] for d in run.diagnostics for r in d["reports"]]
    assert len(shields) == 300 and all(s["safe"] for s in shields)
    # the summary counts what the shield did; an input it kept is the solve's own
    counts = run.core_summary["shield_status"]
    assert sum(counts.values()) == 300 and counts.get("nominal", 0) > 0
    assert run.core_summary["shield_unsafe_inputs"] == 0
    assert all(s["correction"] == 0.0 for s in shields if s["status"] == "nominal")
    assert all(s["correction"] > 0.0 for s in shields if s["status"] != "nominal")
    # `swarmpc run` prints the counts, and diagnostics.csv has the shield's columns
    from swarmpc.runlog import format_summary

    line = next(x for x in format_summary(run.summary()) if x.strip().startswith("shield:"))
    assert f"nominal {counts['nominal']}" in line and "left outside the one-step rows 0" in line
    # without a shield the reports and the summary carry none
    plain = swarmpc.run_dnmpc(cfg, "paper_guided", steps=5, seed=0)
    assert not any(x.strip().startswith("shield:") for x in format_summary(plain.summary()))
    assert all("shield" not in r for d in plain.diagnostics for r in d["reports"])
    assert "shield_status" not in plain.core_summary


def _shielded_on_suite_case(entry_id, seed, patch=None):
    """paper_shielded (with `patch` merged) on a paper_perturbations case: whether every
    goal is reached, and the hard violating substeps per kind."""
    from swarmpc.evaluation.suite import merge_patch

    inst = build_instance(load_suite("paper_perturbations").scenario(entry_id), seed)
    c = json.loads(resolve_controller("paper_shielded", inst.config)[0])
    base = inst.controller
    if isinstance(base, str):
        base = json.loads(resolve_controller(base, inst.config)[0])
    c["communication"] = base["communication"]
    if patch:
        c = merge_patch(c, patch)
    run = swarmpc.run_dnmpc(inst.config, c, steps=inst.steps, seed=inst.world_seed)
    m = run.episode_metrics
    return m["all_goals_reached"], {k: v["hard_violating_substeps"] for k, v in m["totals"].items()}


def test_paper_shielded_reaches_the_goals_with_plans_two_steps_late():
    # The suite's delay2_0 case, seed 0: plans reach the neighbours two steps late. With
    # the shield holding each input against the measured states, the consistency bound
    # is not needed for safety; with it (the default for delayed plans) every plan stays
    # within 0.1 m of the one sent before and the agents are still short of their goals
    # at 10 s.
    inst = build_instance(load_suite("paper_perturbations").scenario("delay2_0"), 0)
    assert inst.controller["communication"]["delay_steps"] == 2
    goals, hard = _shielded_on_suite_case("delay2_0", 0)
    assert goals and not any(hard.values()), hard
    goals_bound, hard_bound = _shielded_on_suite_case("delay2_0", 0, {"flow": {"consistency_bound": None}})
    assert not goals_bound and not any(hard_bound.values()), hard_bound


def test_paper_shielded_passes_obstacles_as_a_formation():
    # The suite's obstacle_radius_1 case, seed 0: obstacles of radii 0.97 and 0.94 leave
    # a gap of 1.59 m. Grown by r + 0.2 m the gap stays open in the guidance graph: the
    # upper agent takes it, its lower neighbour the way below the lower obstacle, and the
    # formation stalls stretched between them. Grown by r + 0.5 m (paper_shielded) the
    # gap is closed and all three pass below.
    goals, hard = _shielded_on_suite_case("obstacle_radius_1", 0)
    assert goals and not any(hard.values()), hard
    goals_narrow, hard_narrow = _shielded_on_suite_case("obstacle_radius_1", 0, {"guidance": {"clearance": 0.2}})
    assert not goals_narrow and not any(hard_narrow.values()), hard_narrow


def test_paper_shielded_keeps_a_pinned_agent_off_the_obstacle_with_its_reserve():
    # The suite's delay2_1 case, seed 3, with the guidance clearance at 0.3 m: an agent
    # facing the lower obstacle with a neighbour 2-3 cm behind it. Without the reserve
    # it gets within w_bar h of the obstacle, where no input keeps every row, and touches
    # it; with the reserve it ends each period w_bar h clear where it can, and the run
    # has no hard violation.
    narrow = {"guidance": {"clearance": 0.3}}
    _, hard = _shielded_on_suite_case("delay2_1", 3, narrow)
    assert not any(hard.values()), hard
    _, hard_without = _shielded_on_suite_case("delay2_1", 3, {**narrow, "shield": {"reserve": 0}})
    assert hard_without["obstacle"] > 0, hard_without


def _turning_ring(n: int = 6) -> swarmpc.Config:
    """n unicycles on a ring about (-4, 0), their goals the ring about (4, 0) turned by π."""
    agents = []
    for k in range(n):
        a = 2 * np.pi * k / n
        agents.append(
            {
                "name": f"a{k}",
                "radius": 0.3,
                "sensing_range": 2.0,
                "detection_range": 4.0,
                "input_bound": 5.0,
                "dynamics": {"model": "unicycle"},
                "initial": [-4 + 1.2 * np.cos(a), 1.2 * np.sin(a), 0.0],
                "goal": [4 + 1.2 * np.cos(a + np.pi), 1.2 * np.sin(a + np.pi), 0.0],
            }
        )
    doc = {
        "name": "turning_ring",
        "workspace": {"center": [0, 0, 0], "radius": 9.0},
        "obstacles": [],
        "agents": agents,
        "timing": {"control_period": 0.1, "substeps": 10},
        "episode": {"duration": 20.0},
    }
    return swarmpc.Config.from_json(json.dumps(doc))


def test_the_formation_reference_turns_a_ring_that_deadlocks_on_straight_lines():
    cfg = _turning_ring()
    base = json.loads(resolve_controller("unicycle", cfg)[0])
    assert "formation" not in base  # off unless asked for
    plain = swarmpc.run_dnmpc(cfg, base, steps=cfg.steps, seed=0).episode_metrics
    formed = swarmpc.run_dnmpc(cfg, {**base, "formation": {"mode": "rigid_motion"}}, steps=cfg.steps, seed=0)
    em = formed.episode_metrics
    assert plain["deadlock"] and not plain["all_goals_reached"]
    assert em["all_goals_reached"] and not em["deadlock"]
    assert all(em["totals"][k]["hard_violating_substeps"] == 0 for k in ("collision", "connectivity", "boundary"))


@pytest.mark.parametrize(
    "section, path",
    [
        ({"mode": "rigid_motion", "speed": 0}, "formation.speed"),
        ({"mode": "turn"}, "formation.mode"),
        ({"mode": "rigid_motion", "path": "spline"}, "formation.path"),
        ({"mode": "rigid_motion", "deflect": -0.5}, "formation.deflect"),
        ({"mode": "rigid_motion", "deflect": "sometimes"}, "formation.deflect"),
    ],
)
def test_bad_formation_settings_are_config_errors_naming_the_field(section, path):
    cfg = _turning_ring()
    base = json.loads(resolve_controller("unicycle", cfg)[0])
    with pytest.raises(ConfigError, match=path.replace(".", r"\.")):
        swarmpc.run_dnmpc(cfg, {**base, "formation": section}, steps=1, seed=0)
