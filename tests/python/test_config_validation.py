"""One test per condition a scenario or controller config must satisfy.

Each test breaks one condition of a valid config and checks that the ConfigError names
the field path and the violated condition. Paths follow `agents[2].radius`. A count
outside its range is reported with the range, never clamped; a controller is checked
against the scenario it is bound to (its h, agents and model) before anything runs.
"""

from __future__ import annotations

import json
import math

import pytest
import swarmpc
from conftest import REPO, SCENARIOS, has_issue, issues_of

CONTROLLERS = REPO / "configs" / "controllers"
PAPER = SCENARIOS / "paper_unicycle.json"


def test_base_configs_are_valid(rigid, unicycle):
    assert swarmpc.load_config(rigid).n_agents == 3
    assert swarmpc.load_config(unicycle).model == "unicycle"


def test_config_error_is_a_value_error_and_a_swarmpc_error():
    assert issubclass(swarmpc.ConfigError, ValueError)
    assert issubclass(swarmpc.ConfigError, swarmpc.SwarmpcError)
    assert issubclass(swarmpc.ActionError, ValueError)
    assert issubclass(swarmpc.SolverError, RuntimeError)
    assert issubclass(swarmpc.InternalError, RuntimeError)
    assert issubclass(swarmpc.SwarmpcError, Exception)


def test_issues_are_path_message_pairs(rigid):
    rigid["agents"][2]["radius"] = -1.0
    issues = issues_of(rigid)
    assert all(isinstance(p, str) and isinstance(m, str) for p, m in issues)
    assert has_issue(issues, "agents[2].radius", "> 0")


def test_json_syntax_error_reports_line_and_column():
    text = '{\n  "name": "broken",\n  "agents": [,]\n}\n'
    with pytest.raises(swarmpc.ConfigError) as info:
        swarmpc.Config.from_json(text)
    msg = str(info.value).lower()
    assert "line 3" in msg and "column" in msg


def test_errors_from_a_file_name_the_file(tmp_path):
    path = tmp_path / "broken_scenario.json"
    path.write_text('{"name": "x", "agents": [}')
    with pytest.raises(swarmpc.ConfigError) as info:
        swarmpc.load_config(path)
    assert "broken_scenario.json" in str(info.value)
    assert "line 1" in str(info.value).lower()


def test_missing_file_is_a_config_error_naming_the_file(tmp_path):
    with pytest.raises(swarmpc.ConfigError) as info:
        swarmpc.load_config(tmp_path / "nope.json")
    assert "nope.json" in str(info.value)


def test_unknown_field_is_rejected_with_a_suggestion(rigid):
    rigid["agents"][0]["raduis"] = 0.5
    rigid["workspce"] = {"radius": 3}
    issues = issues_of(rigid)
    assert has_issue(issues, "agents[0].raduis", "unknown", "radius")
    assert has_issue(issues, "workspce", "unknown", "workspace")


@pytest.mark.parametrize(
    ("where", "value", "path"),
    [
        (("agents", 1, "radius"), "big", "agents[1].radius"),
        (("epsilon",), [0.1], "epsilon"),
        (("timing", "substeps"), 2.5, "timing.substeps"),
        (("agents", 0, "initial"), "origin", "agents[0].initial"),
        (("agents", 2, "name"), 7, "agents[2].name"),
    ],
)
def test_wrong_type_is_reported_at_its_path(rigid, where, value, path):
    _set(rigid, where, value)
    assert has_issue(issues_of(rigid), path, "must")


@pytest.mark.parametrize(
    ("where", "value", "path"),
    [
        (("epsilon",), -0.1, "epsilon"),
        (("timing", "control_period"), 0.0, "timing.control_period"),
        (("agents", 2, "input_bound"), -1.0, "agents[2].input_bound"),
        (("agents", 1, "dynamics", "mass"), 0.0, "agents[1].dynamics.mass"),
        (("workspace", "radius"), -5.0, "workspace.radius"),
        (("obstacles", 0, "radius"), 0.0, "obstacles[0].radius"),
        (("episode", "duration"), -1.0, "episode.duration"),
    ],
)
def test_out_of_range_value_is_reported_at_its_path(rigid, where, value, path):
    _set(rigid, where, value)
    assert has_issue(issues_of(rigid), path)


def test_wrong_state_length_is_reported(rigid):
    rigid["agents"][1]["initial"] = [1.5, 0.0, 0.0]
    assert has_issue(issues_of(rigid), "agents[1].initial", "6 or 12")


def test_agents_overlapping_at_t0_violate_definition_1(rigid):
    rigid["agents"][1]["initial"][0] = 0.6  # 0.6 m from a0, r_0 + r_1 = 1.0
    assert has_issue(issues_of(rigid), "agents[0].initial", "agents 0 and 1", "definition 1")


def test_agents_touching_within_epsilon_violate_definition_1(rigid):
    rigid["agents"][1]["initial"][0] = 1.005  # clearance 0.005 < epsilon = 0.01
    assert has_issue(issues_of(rigid), "agents[0].initial", "agents 0 and 1")


def test_agent_inside_an_obstacle_violates_definition_1(rigid):
    rigid["obstacles"][0]["center"] = [3.0, 0.5, 0.0]
    assert has_issue(issues_of(rigid), "agents[2].initial", "obstacles[0]", "definition 1")


def test_agent_outside_the_workspace_violates_definition_1(rigid):
    rigid["workspace"]["radius"] = 3.2  # a2 is 3 m from the centre, needs <= 3.2 - 0.5 - eps
    assert has_issue(issues_of(rigid), "agents[2].initial", "workspace", "definition 1")


@pytest.mark.parametrize("theta", [math.pi / 2, -1.6, math.pi / 2 - 0.005])
def test_pitch_at_or_beyond_the_singularity_is_rejected(rigid, theta):
    rigid["agents"][1]["initial"][4] = theta
    assert has_issue(issues_of(rigid), "agents[1].initial[4]", "pitch", "definition 1")


def test_pitch_of_a_goal_at_the_singularity_violates_definition_2(rigid):
    rigid["agents"][0]["goal"][4] = -math.pi / 2
    assert has_issue(issues_of(rigid), "agents[0].goal[4]", "pitch", "definition 2")


def test_colliding_goals_violate_definition_2(rigid):
    rigid["agents"][1]["goal"][0] = 0.3
    assert has_issue(issues_of(rigid), "agents[0].goal", "agents 0 and 1", "definition 2")


def test_goal_inside_an_obstacle_violates_definition_2(rigid):
    rigid["obstacles"][0]["center"] = [3.0, -3.0, 0.0]
    assert has_issue(issues_of(rigid), "agents[2].goal", "obstacles[0]", "definition 2")


def test_neighbours_goals_farther_than_d_violate_definition_2(rigid):
    rigid["agents"][2]["goal"][0] = 5.0  # 3.5 m from a1's goal, d = 2
    issues = issues_of(rigid)
    assert any(
        p in ("agents[1].goal", "agents[2].goal") and "goal" in m and "definition 2" in m.lower() for p, m in issues
    ), issues


def test_explicit_neighbours_goals_farther_than_d_name_the_neighbour_set(rigid):
    rigid["neighbours"] = [["a1"], ["a0", "a2"], ["a1"]]
    rigid["agents"][2]["goal"][0] = 5.0
    assert has_issue(issues_of(rigid), "neighbours[2]", "goal")


def test_explicit_neighbours_out_of_range_at_t0_are_rejected(rigid):
    rigid["neighbours"] = [["a2"], ["a0"], ["a0"]]  # a0-a2 are 3 m apart, d = 2
    assert has_issue(issues_of(rigid), "neighbours[0]", "start")


def test_empty_explicit_neighbour_set_violates_assumption_3(rigid):
    rigid["neighbours"] = [["a1"], ["a0"], []]
    assert has_issue(issues_of(rigid), "neighbours[2]", "no neighbours", "assumption 3")


def test_agent_with_nobody_within_d_at_t0_violates_assumption_3(rigid):
    rigid["agents"][2]["initial"][0] = 6.0
    rigid["agents"][2]["goal"][0] = 6.0
    assert has_issue(issues_of(rigid), "agents[2].initial", "no neighbours", "assumption 3")


def test_unknown_neighbour_name_is_rejected(rigid):
    rigid["neighbours"] = [["a1"], ["a0", "a9"], ["a1"]]
    assert has_issue(issues_of(rigid), "neighbours[1][1]", "a9")


def test_nonzero_initial_velocity_violates_assumption_3(rigid):
    rigid["agents"][0]["initial"] = [0.0] * 6 + [0.1, 0.0, 0.0, 0.0, 0.0, 0.0]
    assert has_issue(issues_of(rigid), "agents[0].initial", "assumption 3")


def test_sensing_range_not_above_the_largest_radius_sum_violates_assumption_2(rigid):
    rigid["agents"][0]["sensing_range"] = 1.0  # = r_i + r_j
    assert has_issue(issues_of(rigid), "agents[0].sensing_range", "assumption 2")


def test_detection_range_not_above_the_radius_is_rejected(rigid):
    rigid["agents"][1]["detection_range"] = 0.5
    assert has_issue(issues_of(rigid), "agents[1].detection_range", "r_i")


def test_agent_radius_not_below_the_workspace_radius_is_rejected(rigid):
    rigid["agents"][0]["radius"] = 10.0
    assert has_issue(issues_of(rigid), "agents[0].radius", "r_w")


def test_mixed_dynamics_models_are_rejected(rigid):
    rigid["agents"][1]["dynamics"] = {"model": "unicycle"}
    rigid["agents"][1]["initial"] = [1.5, 0.0, 0.0]
    rigid["agents"][1]["goal"] = [1.5, -3.0, 0.0]
    assert has_issue(issues_of(rigid), "agents[1].dynamics.model", "share one dynamics model")


def test_all_violations_are_reported_at_once(rigid):
    rigid["agents"][0]["detection_range"] = 0.2
    rigid["agents"][1]["raduis"] = 0.5
    rigid["agents"][2]["radius"] = 0.0
    rigid["agents"][2]["input_bound"] = -1.0
    rigid["epsilon"] = -0.5
    issues = issues_of(rigid)
    for path in [
        "agents[0].detection_range",
        "agents[1].raduis",
        "agents[2].radius",
        "agents[2].input_bound",
        "epsilon",
    ]:
        assert any(p == path for p, _ in issues), (path, issues)
    with pytest.raises(swarmpc.ConfigError) as raised:
        swarmpc.load_config(rigid)
    msg = str(raised.value)
    assert "agents[2].radius" in msg and "agents[0].detection_range" in msg


def test_unicycle_rejects_rigid_body_parameters(unicycle):
    unicycle["agents"][0]["dynamics"]["mass"] = 1.0
    assert has_issue(issues_of(unicycle), "agents[0].dynamics.mass", "unicycle")


def test_load_config_accepts_a_config_and_json_round_trips(rigid):
    cfg = swarmpc.load_config(rigid)
    assert swarmpc.load_config(cfg) is cfg
    again = swarmpc.Config.from_json(cfg.to_json())
    assert again.to_json() == cfg.to_json()
    assert json.loads(cfg.to_json())["name"] == "row3"


def test_a_dict_with_nan_is_a_config_error_not_a_silent_null(rigid):
    rigid["agents"][0]["radius"] = float("nan")
    with pytest.raises(swarmpc.ConfigError, match="JSON"):
        swarmpc.load_config(rigid)


def test_load_config_rejects_other_types():
    with pytest.raises(TypeError):
        swarmpc.load_config(42)


@pytest.mark.parametrize(
    ("where", "value", "limit"),
    [
        (("timing", "substeps"), 0, "1..=1000"),
        (("timing", "substeps"), 1001, "1..=1000"),
        (("sensing", "rays"), 0, "1..=100000"),
        (("sensing", "rays"), 2**32, "1..=100000"),
        (("sensing", "max_points"), 0, "1..=10000"),
        (("sensing", "max_points"), 10001, "1..=10000"),
    ],
)
def test_a_count_outside_its_range_is_reported_not_clamped(unicycle, where, value, limit):
    unicycle.setdefault(where[0], {})
    _set(unicycle, where, value)
    assert has_issue(issues_of(unicycle), ".".join(where), f"must be in {limit}", f"got {value}")


def test_an_episode_shorter_than_one_control_step_is_rejected(unicycle):
    unicycle["episode"]["duration"] = 0.04
    assert has_issue(issues_of(unicycle), "episode.duration", "h/2", "got 0.04")


# ------------------------------------------------------------------ controller configs


def paper_controller() -> dict:
    return json.loads((CONTROLLERS / "paper_dnmpc.json").read_text())


def controller_issues(controller: dict, scenario=PAPER) -> list[tuple[str, str]]:
    """The (path, message) issues of a controller bound to `scenario` (fails if it fits)."""
    with pytest.raises(swarmpc.ConfigError) as info:
        swarmpc.certify(scenario, controller=controller)
    return [(str(p), str(m)) for p, m in info.value.issues]


@pytest.mark.parametrize(
    ("where", "value", "words"),
    [
        (("solver", "qp_max_iterations"), 20000, ["must be in 1..=10000", "got 20000"]),
        (("solver", "qp_equilibrate_iterations"), 101, ["must be in 0..=100", "got 101"]),
        (("solver", "max_iterations"), 0, ["must be in 1..=1000", "got 0"]),
        (("theory", "samples"), 1_000_001, ["must be in 1..=1000000", "got 1000001"]),
        (("communication", "delay_steps"), 1001, ["must be in 0..=1000", "got 1001"]),
        (("intersample_points",), 17, ["must be in 1..=16", "got 17"]),
        (("prediction_horizon",), 10.1, ["at most 100 steps", "101 steps"]),
        (("prediction_horizon",), 0.65, ["integer multiple of h", "got 0.65"]),
        (("inter_agent_stages",), 7, ["must be in 1..=6", "got 7"]),
        (("solver", "hard_tube_intervals"), 7, ["must be in 0..=6", "got 7"]),
        (("solver", "tube_penalty"), 2000.0, ["slack_penalty", "got 2000"]),
        (("tightening",), {"schedule": [0.1, 0.2]}, ["one radius per stage (6)", "got 2"]),
    ],
)
def test_a_controller_value_out_of_range_is_a_config_error_naming_the_field(where, value, words):
    c = paper_controller()
    _set(c, where, value)
    path = ".".join(where) + (".schedule" if where == ("tightening",) else "")
    assert has_issue(controller_issues(c), path, *words)


def test_a_controller_without_sample_period_runs_at_the_scenarios_h():
    for name in ("paper_dnmpc", "paper_dnmpc_authors_code", "rigid3d_dnmpc", "rigid_body_dnmpc"):
        assert "sample_period" not in json.loads((CONTROLLERS / f"{name}.json").read_text()), name
    cert = swarmpc.certify(SCENARIOS / "rigid3d_swap4.json", controller="rigid3d")
    assert (cert["sample_period"], cert["prediction_horizon"], len(cert["agents"][0]["tube"])) == (0.05, 0.5, 10)


def test_a_sample_period_other_than_the_scenarios_h_is_a_config_error():
    c = paper_controller()
    c["sample_period"] = 0.05
    assert has_issue(controller_issues(c), "sample_period", "timing.control_period (0.1 s)", "got 0.05")
    c["sample_period"] = 0.1
    assert swarmpc.certify(PAPER, controller=c)["sample_period"] == 0.1


def test_a_flow_order_that_is_not_a_permutation_of_the_agents_is_a_config_error():
    from swarmpc.policies import DnmpcPolicy

    c = paper_controller()
    c["flow"]["order"] = [0, 1]
    assert has_issue(controller_issues(c), "flow.order", "permutation", "0..3")
    with pytest.raises(swarmpc.ConfigError, match=r"flow\.order"):
        DnmpcPolicy(swarmpc.World(swarmpc.load_config(PAPER)), controller=c)


def test_a_controller_for_another_model_is_a_config_error_naming_the_model():
    rigid = json.loads((CONTROLLERS / "rigid_body_dnmpc.json").read_text())
    issues = controller_issues(rigid)
    assert has_issue(issues, "cost.Q", "`unicycle` model has 3 states")
    assert has_issue(issues, "cost.R", "`unicycle` model has 2 inputs")


def _set(cfg, where, value):
    obj = cfg
    for key in where[:-1]:
        obj = obj[key]
    obj[where[-1]] = value


def test_controller_settings_are_the_configs_resolved_values():
    from swarmpc import _core

    text = (CONTROLLERS / "rigid3d_dnmpc.json").read_text()
    s = _core.controller_settings(text)
    assert s["sample_period"] is None and s["prediction_horizon"] == 0.5
    assert (s["solver"]["qp_solver"], s["solver"]["qp_lifted_states"], s["solver"]["qp_screening"]) == (
        "riccati",
        True,
        0.1,
    )
    assert len(s["cost"]["Q"]) == 12 and s["intersample_points"] == 3
    with pytest.raises(swarmpc.ConfigError, match=r"solver\.qp_max_iterations"):
        _core.controller_settings(json.dumps({**json.loads(text), "solver": {"qp_max_iterations": 0}}))


# ------------------------------------------------------------------ totality of validation


@pytest.mark.parametrize(
    ("where", "value", "words"),
    [
        (("timing", "control_period"), 1e308, ["must be <= 10 s", "got 1e308"]),
        (("agents", 0, "dynamics", "gravity"), [0.0, 0.0, -1e308], ["[-1000, 1000] m/s²"]),
        (("agents", 0, "dynamics", "mass"), 1e300, ["must be <= 1000000 kg"]),
        (("agents", 0, "input_bound"), 1e300, ["must be <= 1000000"]),
        (("workspace", "radius"), 1e300, ["must be <= 100000 m"]),
        (("episode", "duration"), 1e12, ["at most 10000000 control steps"]),
    ],
)
def test_a_scenario_value_outside_its_physical_range_names_the_field_and_limit(rigid, where, value, words):
    _set(rigid, where, value)
    path = ".".join(str(k) for k in where)
    path = path.replace("agents.0", "agents[0]")
    if where[-1] == "gravity":
        path += "[2]"
    assert has_issue(issues_of(rigid), path, *words)


def test_a_huge_disturbance_is_refused_at_load(unicycle):
    unicycle["disturbance"] = {"model": "constant", "value": [1e300, 0.0, 0.0]}
    assert has_issue(issues_of(unicycle), "disturbance.value[0]", "[-1000000, 1000000]")


def test_a_repeated_key_in_a_config_file_names_the_field(tmp_path):
    text = PAPER.read_text().replace('"epsilon"', '"epsilon": 0.5, "epsilon"', 1)
    path = tmp_path / "twice.json"
    path.write_text(text)
    with pytest.raises(swarmpc.ConfigError) as info:
        swarmpc.load_config(str(path))
    assert any(p == "epsilon" and "duplicate key" in m for p, m in info.value.issues), info.value.issues


@pytest.mark.parametrize(
    ("where", "value", "words"),
    [
        (("theory", "rate_max"), 1e308, ["must be <= 10000 rad/s"]),
        (("theory", "lipschitz_g"), 1e308, ["(0, 10000] 1/s"]),
        (("solver", "slack_penalty"), 1e308, ["must be <= 1000000000"]),
    ],
)
def test_a_controller_value_outside_its_physical_range_names_the_field_and_limit(where, value, words):
    c = paper_controller()
    _set(c, where, value)
    assert has_issue(controller_issues(c), ".".join(where), *words)


def test_a_rigid_body_controller_with_the_largest_rate_box_fails_fast_not_forever(rigid):
    c = json.loads((CONTROLLERS / "rigid_body_dnmpc.json").read_text())
    c["theory"]["rate_max"] = 1e4
    c["theory"]["samples"] = 100
    with pytest.raises(swarmpc.SolverError, match="overflows"):
        swarmpc.certify(rigid, controller=c)
