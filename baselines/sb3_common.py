"""Training and evaluation of the learned baselines (PPO, SAC) with Stable-Baselines3 on the
native batched env, shared by `baselines.ppo` and `baselines.sac`.

Training runs on `swarmpc.sb3.SB3VecEnv` (every agent of every world is one SB3 env slot,
one parameter set for all agents) behind `TrainVecEnv` (actions in [-1, 1] scaled to
±ū_i; an optional per-step bonus while an agent is within its goal tolerances), SB3's
VecMonitor (raw per-agent returns) and VecNormalize (observations and rewards; the
observation statistics are saved frozen beside the model). `SafetyMetricsCallback` logs
to TensorBoard the return, the success rate (all goals reached at the episode's end) and
every safety kind's hard-violation substeps, violation time, contact substeps and minimum
margin, read from the world's metrics in the final infos ("episode_metrics").

Evaluation runs every policy from the identical initial state of each seed, on the
scenario's own episode length and default reward weights, with the observation settings
the checkpoint was trained with.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import os
import platform
import shlex
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import swarmpc
from swarmpc import _core
from swarmpc.config import load_config
from swarmpc.navigation import NavigationConfig, find_scenario
from swarmpc.policies.learned import SB3Policy, checkpoint_dir, load_policy, map_actions, require_sb3
from swarmpc.rewards import KINDS

# --------------------------------------------------------------------------- presets


@dataclass(frozen=True)
class Preset:
    """What a training run uses beside the scenario: task options (NavigationConfig
    fields), the goal-holding bonus, the number of worlds and each algorithm's SB3
    hyperparameters."""

    env: Mapping[str, Any] = field(default_factory=dict)
    goal_hold_bonus: float = 0.0
    #: Per-step shaping −h·(w_p‖e_p‖ + w_a Σ|e_angle| + w_v‖ṗ‖) from the observation's
    #: error block: unlike the quadratic running cost it keeps pulling within 1 m of the goal.
    distance_weight: float = 0.0
    angle_weight: float = 0.0
    speed_weight: float = 0.0
    #: How a policy output a ∈ [-1, 1] becomes u / ū: "linear" (a) or "signed_square"
    #: (a·|a|: fine inputs near zero, so exploration noise stays small at the goal).
    action_map: str = "linear"
    #: Per input component, a factor on the mapped action (None: all 1). Rigid bodies share
    #: one ‖u‖ ≤ ū ball between force and torque, and a torque of ū turns a body at tens of
    #: rad/s²; a small torque factor keeps exploration from spinning the bodies.
    action_scale: tuple[float, ...] | None = None
    num_worlds: int = 16
    ppo: Mapping[str, Any] = field(default_factory=dict)
    sac: Mapping[str, Any] = field(default_factory=dict)


_PPO_DEFAULT: dict[str, Any] = {
    "n_steps": 128,
    "batch_size": 512,
    "n_epochs": 5,
    "learning_rate": 1e-3,
    "gamma": 0.98,
    "gae_lambda": 0.95,
    "clip_range": 0.2,
    "ent_coef": 0.0,
    "max_grad_norm": 0.5,
    "policy_kwargs": {"net_arch": [64, 64], "log_std_init": -1.0},
}
_SAC_DEFAULT: dict[str, Any] = {
    "learning_rate": 1e-3,
    "buffer_size": 200_000,
    "learning_starts": 2_000,
    "batch_size": 256,
    "gamma": 0.98,
    "tau": 0.02,
    "train_freq": 1,
    "gradient_steps": 4,
    "policy_kwargs": {"net_arch": [64, 64]},
}

#: Presets by scenario name (the config's `name`); other scenarios get `Preset()`.
PRESETS: dict[str, Preset] = {
    # Unicycles pass through obstacles (kinematic), so low penalties let PPO learn to
    # reach the goals' neighbourhood first; the safety metrics (and a shield) show what that
    # costs. With all penalties 0 it learned worse (agents collide and stall).
    "paper_unicycle": Preset(
        env={
            "reward": {"q": 0.1, "collision": 1.0, "obstacle": 1.0, "boundary": 1.0, "connectivity": 0.1},
            "start_perturbation": {"toward_goal": [0.0, 0.9], "position_std": 0.2, "angle_std": 0.2},
        },
        goal_hold_bonus=2.0,
        distance_weight=2.0,
        angle_weight=2.0,
        action_map="signed_square",
        num_worlds=32,
        ppo={
            "n_steps": 64,
            "batch_size": 1024,
            "n_epochs": 10,
            "policy_kwargs": {"net_arch": [64, 64], "log_std_init": -1.5},
        },
    ),
    # Rigid bodies: torques scaled to a tenth of the mapped action (see `action_scale`), a
    # wider net and a smaller step size; without these PPO learned neither to hold the
    # bodies' attitude nor to settle at the goals within 1.5 M steps.
    "rigid3d_swap4": Preset(
        env={
            "reward": {"q": 0.1, "collision": 1.0, "obstacle": 1.0, "boundary": 1.0, "connectivity": 0.1},
            "start_perturbation": {"toward_goal": [0.0, 0.9], "position_std": 0.1, "angle_std": 0.05},
        },
        goal_hold_bonus=2.0,
        distance_weight=2.0,
        angle_weight=2.0,
        speed_weight=1.0,
        action_map="signed_square",
        action_scale=(1.0, 1.0, 1.0, 0.1, 0.1, 0.1),
        num_worlds=12,
        ppo={
            "n_steps": 128,
            "batch_size": 1536,
            "n_epochs": 5,
            "learning_rate": 3e-4,
            "policy_kwargs": {"net_arch": [128, 128], "log_std_init": -1.0},
        },
    ),
}


def resolve_scenario(config: str) -> Path:
    """A scenario file: a path, or a shipped name with or without `.json`."""
    p = Path(config)
    if p.is_file():
        return p
    name = config if config.endswith(".json") else f"{config}.json"
    return find_scenario(name)


def preset_for(cfg: _core.Config) -> Preset:
    return PRESETS.get(cfg.name, Preset())


def hyperparameters(algo: str, preset: Preset) -> dict[str, Any]:
    base = {"ppo": _PPO_DEFAULT, "sac": _SAC_DEFAULT}[algo]
    hp = json.loads(json.dumps(base))
    hp.update(json.loads(json.dumps(getattr(preset, algo))))
    return hp


def observation_settings(cfg: _core.Config, env: Mapping[str, Any]) -> dict[str, Any]:
    """The observation slot counts of `env`'s options on `cfg`, pinned as numbers, so the
    policy's observation size stays the same on any scenario of the same model."""
    settings = NavigationConfig.from_kwargs(config=cfg, **env).settings()
    layout = {name: (length, size) for name, _, length, size in _core.observation_layout(cfg, json.dumps(settings))}
    slots = {
        k: layout[b][0] // layout[b][1]
        for k, b in (("max_neighbours", "neighbours"), ("k_agents", "agents"), ("k_obstacles", "obstacles"))
    }
    return {"observation": slots}


# --------------------------------------------------------------------------- envs


def make_train_env(cfg: _core.Config, env_options: Mapping[str, Any], seed: int, preset: Preset) -> Any:
    """SB3VecEnv on `cfg` with actions in [-1, 1], the goal-holding bonus and the
    distance shaping of `preset`."""
    num_worlds = preset.num_worlds
    require_sb3()
    from gymnasium import spaces as gym_spaces
    from swarmpc.sb3 import SB3VecEnv

    class TrainVecEnv(SB3VecEnv):
        """Actions in [-1, 1]^m, scaled to ±ū_i; reward + `goal_hold_bonus` per step an
        agent is within its goal tolerances (the env's `goal_reached` flag), minus the
        distance shaping."""

        render_mode = None  # SB3 warns when a VecEnv has none

        def __init__(self) -> None:
            super().__init__(cfg, num_envs=num_worlds, seed=seed, **env_options)
            m = self.venv.n_input
            self.action_space = gym_spaces.Box(-1.0, 1.0, shape=(m,), dtype=np.float32)
            self.scale = np.asarray(cfg.input_bounds, dtype=np.float64)[None, :, None]
            self.bonus = float(preset.goal_hold_bonus)
            self.h = float(cfg.control_period)
            self.pos_ix = list(cfg.position_indices)
            self.ang_ix = list(cfg.wrapped_angle_indices)
            self.vel_ix = [6, 7, 8] if cfg.model == "rigid_body" else []
            self.weights = (preset.distance_weight, preset.angle_weight, preset.speed_weight)
            step = self.venv.step

            def capture(actions: np.ndarray) -> Any:
                out = step(actions)
                self.last_goal_reached = out[4]["goal_reached"]
                return out

            setattr(self.venv, "step", capture)  # noqa: B010 (an instance attribute over the method)

        def step_async(self, actions: np.ndarray) -> None:
            a = map_actions(np.asarray(actions, dtype=np.float64), preset.action_map, preset.action_scale)
            super().step_async(a.reshape(self.n_worlds, self.n_agents, -1) * self.scale)

        def step_wait(self) -> Any:
            obs, rew, dones, infos = super().step_wait()
            if self.bonus:
                rew = rew + np.float32(self.bonus) * self.last_goal_reached.ravel().astype(np.float32)
            if any(self.weights):
                e = obs.astype(np.float64)
                if dones.any():
                    e = e.copy()
                    for k in np.flatnonzero(dones):
                        e[k] = infos[k]["terminal_observation"]
                wp, wa, wv = self.weights
                shaping = wp * np.linalg.norm(e[:, self.pos_ix], axis=1) + wa * np.abs(e[:, self.ang_ix]).sum(axis=1)
                if self.vel_ix:
                    shaping += wv * np.linalg.norm(e[:, self.vel_ix], axis=1)
                rew = rew - (self.h * shaping).astype(np.float32)
            return obs, rew, dones, infos

    return TrainVecEnv()


def safety_scalars(metrics: Mapping[str, Any]) -> dict[str, float]:
    """Scalars of one episode's metrics: success, goal fraction and, per kind, hard-violation
    substeps and time, contact substeps (kinds with contacts) and the minimum margin."""
    agents = metrics["agents"]
    out = {
        "success": float(metrics["all_goals_reached"]),
        "goals_reached": float(np.mean([a["goal_reached"] for a in agents])),
        "control_effort": float(np.mean([a["control_effort"] for a in agents])),
    }
    for kind in KINDS:
        t = metrics["totals"][kind]
        out[f"{kind}/hard_violating_substeps"] = float(t["hard_violating_substeps"])
        out[f"{kind}/hard_violation_time"] = float(t["hard_violation_time"])
        if t.get("contact_substeps") is not None:
            out[f"{kind}/contact_substeps"] = float(t["contact_substeps"])
        if t["min"] is not None:
            out[f"{kind}/min_margin"] = float(t["min"])
    return out


def safety_callback() -> Any:
    """An SB3 callback logging `safety_scalars` of every finished episode (means per log
    dump: `episode/success_rate`, `safety/<kind>/...`) and the per-agent return."""
    require_sb3()
    from stable_baselines3.common.callbacks import BaseCallback

    class SafetyMetricsCallback(BaseCallback):
        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                ep = info.get("episode")
                if ep is not None:
                    self.logger.record_mean("episode/return", float(ep["r"]))
                metrics = info.get("episode_metrics")
                if metrics is None:
                    continue
                for key, value in safety_scalars(metrics).items():
                    name = (
                        "episode/success_rate"
                        if key == "success"
                        else ("episode/" if "/" not in key else "safety/") + key
                    )
                    self.logger.record_mean(name, value)
            return True

        def _on_training_end(self) -> None:
            self.logger.dump(self.num_timesteps)

    return SafetyMetricsCallback()


# --------------------------------------------------------------------------- evaluation


class UniformRandomPolicy:
    """Actions drawn uniformly in the input box [-ū_i, ū_i]^m (seeded per episode)."""

    def reset(self, env_or_world: Any, seed: int | None = None) -> None:
        cfg = getattr(env_or_world, "config", None) or env_or_world.world.config
        self._high = np.broadcast_to(
            np.asarray(cfg.input_bounds, dtype=np.float64)[:, None], (cfg.n_agents, cfg.n_input)
        )
        self._rng = np.random.default_rng(seed)

    def act(self, observations: Any) -> np.ndarray:
        return self._rng.uniform(-self._high, self._high)


def baseline_policy(name: str, cfg: _core.Config) -> Any:
    from swarmpc.policies import DnmpcPolicy, GoalPDPolicy, ZeroPolicy

    if name == "zero":
        return ZeroPolicy()
    if name == "random":
        return UniformRandomPolicy()
    if name == "goal_pd":
        return GoalPDPolicy()
    if name == "dnmpc":
        return DnmpcPolicy(controller="paper" if cfg.model == "unicycle" else "rigid3d")
    raise ValueError(f"unknown comparison policy {name!r}; expected zero, random, goal_pd or dnmpc")


def perturb_starts(cfg: _core.Config, seed: int, position: float, angle: float) -> _core.Config:
    """`cfg` with each agent's initial position and angles shifted by seeded Gaussian noise
    (standard deviations `position` [m], `angle` [rad]); redrawn until the scenario passes
    validation (starts clear of obstacles, each other and the boundary)."""
    if position == 0 and angle == 0:
        return cfg
    base = json.loads(cfg.to_json())
    rng = np.random.default_rng([int(seed), 0x5A17])
    pos_ix, ang_ix = list(cfg.position_indices), list(cfg.wrapped_angle_indices)
    last: Exception | None = None
    for _ in range(100):
        data = json.loads(json.dumps(base))
        for agent in data["agents"]:
            z = agent["initial"]
            for k in pos_ix:
                z[k] += float(rng.normal(0.0, position))
            for k in ang_ix:
                z[k] += float(rng.normal(0.0, angle))
        try:
            return _core.Config.from_json(json.dumps(data))
        except _core.ConfigError as e:
            last = e
    raise ValueError(f"no valid perturbation of {cfg.name}'s starts in 100 draws: {last}")


def run_episode(cfg: _core.Config, policy: Any, seed: int, settings_json: str) -> dict[str, Any]:
    """One episode of the scenario's length from the seed's initial state; the policy gets
    the task observations (learned policies) or the world's states (the others)."""
    world = _core.World(cfg)
    task = _core.Task(world, settings_json)
    obs = task.reset(world, seed)
    policy.reset(world, seed)
    learned = isinstance(policy, SB3Policy)
    ret = np.zeros(cfg.n_agents)
    t0 = time.perf_counter()
    for _ in range(task.max_cycles):
        out = task.step(world, np.asarray(policy.act(obs if learned else world.states), dtype=np.float64))
        obs = out["obs"]
        ret += out["reward"]
    row = safety_scalars(world.episode_metrics())
    row["return"] = float(ret.mean())
    row["seconds_per_step"] = (time.perf_counter() - t0) / task.max_cycles
    return row


def evaluation_settings(obs_settings: Mapping[str, Any]) -> str:
    """The scenario's own episode and default reward, with the checkpoint's observation slots."""
    return json.dumps({"observation": dict(obs_settings["observation"])})


def evaluate(
    cfg: _core.Config,
    policies: Mapping[str, Callable[[], Any]],
    episodes: int,
    seed: int,
    obs_settings: Mapping[str, Any],
    start_noise: tuple[float, float] = (0.0, 0.0),
) -> dict[str, Any]:
    """Per policy: the mean of every scalar over seeds seed .. seed + episodes - 1 (the
    minimum margins: their minimum), plus the success count. Every policy starts each seed
    from the same state (the seed's `perturb_starts` of `cfg` with `start_noise`)."""
    settings = evaluation_settings(obs_settings)
    configs = [perturb_starts(cfg, seed + k, *start_noise) for k in range(episodes)]
    result: dict[str, Any] = {}
    for name, factory in policies.items():
        policy = factory()
        rows = [run_episode(configs[k], policy, seed + k, settings) for k in range(episodes)]
        agg: dict[str, float] = {}
        for key in sorted({k for r in rows for k in r}):
            vals = [r[key] for r in rows if key in r]
            agg[key] = float(np.min(vals)) if key.endswith("min_margin") else float(np.mean(vals))
        agg["successes"] = int(sum(r["success"] for r in rows))
        agg["episodes"] = episodes
        result[name] = agg
        print(f"  {name:>8}: success {agg['successes']}/{episodes}, return {agg['return']:.2f}", flush=True)
    return result


def evaluation_table(result: Mapping[str, Mapping[str, float]]) -> str:
    """A Markdown table: success, return and hard-violation substeps per kind."""
    head = "| policy | success | return | " + " | ".join(f"{k} hard substeps" for k in KINDS) + " |"
    lines = [head, "|" + "---|" * (3 + len(KINDS))]
    for name, r in result.items():
        cells = [f"{r['successes']}/{r['episodes']}", f"{r['return']:.1f}"]
        cells += [f"{r[f'{k}/hard_violating_substeps']:.1f}" for k in KINDS]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


# --------------------------------------------------------------------------- training


def versions() -> dict[str, str]:
    sb3 = require_sb3()
    import gymnasium
    import torch

    return {
        "python": platform.python_version(),
        "swarmpc": swarmpc.__version__,
        "stable_baselines3": sb3.__version__,
        "torch": torch.__version__,
        "gymnasium": gymnasium.__version__,
        "numpy": np.__version__,
        "platform": platform.platform(),
    }


def apply_overrides(preset: Preset, overrides: Sequence[str]) -> Preset:
    """`preset` with `KEY=JSON` overrides applied; KEY is a Preset field, or `ppo.NAME` /
    `sac.NAME` / `env.NAME` for one entry of those mappings (e.g. `ppo.n_epochs=10`)."""
    fields_: dict[str, Any] = {
        k: (dict(v) if isinstance(v, Mapping) else v) for k, v in dataclasses.asdict(preset).items()
    }
    for item in overrides:
        key, sep, text = item.partition("=")
        if not sep:
            raise ValueError(f"override {item!r} is not KEY=VALUE")
        try:
            value = json.loads(text)
        except json.JSONDecodeError:
            value = text
        head, _, name = key.partition(".")
        if head not in fields_ or (name and head not in ("env", "ppo", "sac")):
            raise ValueError(
                f"unknown override key {key!r}; expected one of {', '.join(fields_)} or env.NAME, ppo.NAME, sac.NAME"
            )
        if name:
            fields_[head][name] = value
        else:
            fields_[head] = value
    return Preset(**fields_)


def train(
    algo: str,
    config: str,
    steps: int,
    seed: int,
    out: Path,
    eval_episodes: int = 20,
    eval_seed: int = 0,
    compare: Sequence[str] = ("zero", "random"),
    overrides: Sequence[str] = (),
) -> dict[str, Any]:
    """Train `algo` on the scenario, save the checkpoint folder `out` (model.zip,
    normalization.json, card.json, tb/) and evaluate it against `compare`."""
    sb3 = require_sb3()
    import torch
    from stable_baselines3.common.running_mean_std import RunningMeanStd
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    torch.set_num_threads(1)
    path = resolve_scenario(config)
    cfg = load_config(path)
    preset = apply_overrides(preset_for(cfg), overrides)
    hp = hyperparameters(algo, preset)
    obs_settings = observation_settings(cfg, preset.env)
    env_options = dict(preset.env)
    env_options.update(obs_settings["observation"])
    out.mkdir(parents=True, exist_ok=True)
    venv = make_train_env(cfg, env_options, seed, preset)
    venv = VecNormalize(VecMonitor(venv), norm_obs=True, norm_reward=True, gamma=hp["gamma"], clip_obs=10.0)
    cls = {"ppo": sb3.PPO, "sac": sb3.SAC}[algo]
    model = cls("MlpPolicy", venv, seed=seed, device="cpu", tensorboard_log=str(out / "tb"), verbose=0, **hp)
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps, callback=safety_callback(), tb_log_name=algo, progress_bar=False)
    wall = time.perf_counter() - t0
    model.save(out / "model.zip", exclude=["replay_buffer"])
    rms = venv.obs_rms
    assert isinstance(rms, RunningMeanStd), "a Box observation space has one running mean"
    normalization = {
        "mean": rms.mean.tolist(),
        "var": rms.var.tolist(),
        "count": float(rms.count),
        "clip_obs": venv.clip_obs,
        "epsilon": venv.epsilon,
    }
    (out / "normalization.json").write_text(json.dumps(normalization))
    card: dict[str, Any] = {
        "algo": algo,
        "scenario": cfg.name,
        "scenario_file": str(path),
        "model": cfg.model,
        "command": "python -m baselines." + algo + " " + " ".join(shlex.quote(a) for a in sys.argv[1:]),
        "seed": seed,
        "steps": int(model.num_timesteps),
        "num_worlds": preset.num_worlds,
        "env_slots": preset.num_worlds * cfg.n_agents,
        "train_env": env_options,
        "shaping": {
            k: getattr(preset, k) for k in ("goal_hold_bonus", "distance_weight", "angle_weight", "speed_weight")
        },
        "action_map": preset.action_map,
        "action_scale": None if preset.action_scale is None else list(preset.action_scale),
        "hyperparameters": hp,
        "observation_settings": obs_settings,
        "wall_time_s": round(wall, 1),
        "cpu_count": os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
        "versions": versions(),
    }
    (out / "card.json").write_text(json.dumps(card, indent=2))
    if eval_episodes > 0:
        card["evaluation"] = evaluate_checkpoint(out, path, eval_episodes, eval_seed, compare)
        (out / "card.json").write_text(json.dumps(card, indent=2))
    (out / "card.md").write_text(card_markdown(card))
    return card


def card_markdown(card: Mapping[str, Any]) -> str:
    """The checkpoint card as Markdown: how to reproduce it and what it scored."""
    v = card["versions"]
    lines = [
        f"# {card['algo'].upper()} on `{card['scenario']}`",
        "",
        f"- command: `{card['command']}`",
        f"- seed {card['seed']}, {card['steps']} environment steps (agent transitions), "
        f"{card['num_worlds']} worlds × {card['env_slots'] // card['num_worlds']} agents = {card['env_slots']} SB3 env slots",
        f"- wall time {card['wall_time_s']} s on {card['cpu_count']} CPU cores (torch threads {card['torch_threads']})",
        f"- stable-baselines3 {v['stable_baselines3']}, torch {v['torch']}, gymnasium {v['gymnasium']}, "
        f"numpy {v['numpy']}, swarmpc {v['swarmpc']}, Python {v['python']}",
        f"- training task options: `{json.dumps(card['train_env'])}`; shaping `{json.dumps(card['shaping'])}`; "
        f"action map `{card['action_map']}`"
        + (f", action scale `{card['action_scale']}`" if card.get("action_scale") is not None else ""),
        f"- hyperparameters: `{json.dumps(card['hyperparameters'])}`",
    ]
    for ev in [card.get("evaluation"), *card.get("extra_evaluations", [])]:
        if not ev:
            continue
        lines += [
            "",
            f"## Evaluation on `{ev['scenario']}`, seeds {ev['seeds'][0]}–{ev['seeds'][1]}, start noise {ev.get('start_noise', [0, 0])} (m, rad)",
            "",
            "Success: every agent within its goal tolerances at the episode's last step. Return: per agent, "
            "the env's default reward weights. Hard substeps: per episode, summed over agents.",
            "",
            evaluation_table(ev["policies"]),
        ]
    return "\n".join(lines) + "\n"


def evaluate_checkpoint(
    checkpoint: Path | str,
    config: Path | str | None,
    episodes: int,
    seed: int,
    compare: Sequence[str],
    start_noise: tuple[float, float] = (0.0, 0.0),
) -> dict[str, Any]:
    """Evaluate a checkpoint (on its training scenario unless `config` is given) against
    the `compare` policies over the same seeds."""
    policy = load_policy(checkpoint)
    if config is not None:
        path = resolve_scenario(str(config))
    else:
        # the training file, else (a checkpoint from another machine) the shipped scenario of its name
        trained_on = Path(policy.card["scenario_file"])
        path = trained_on if trained_on.is_file() else resolve_scenario(policy.card["scenario"])
    cfg = load_config(path)
    factories: dict[str, Callable[[], Any]] = {policy.algo: lambda: policy}
    for name in compare:
        factories[name] = functools.partial(baseline_policy, name, cfg)
    print(
        f"evaluating {checkpoint} on {cfg.name}, seeds {seed}..{seed + episodes - 1}, start noise {start_noise}",
        flush=True,
    )
    result = evaluate(cfg, factories, episodes, seed, policy.card["observation_settings"], start_noise)
    return {
        "scenario": cfg.name,
        "episodes": episodes,
        "seeds": [seed, seed + episodes - 1],
        "start_noise": list(start_noise),
        "policies": result,
    }


# --------------------------------------------------------------------------- CLI


def main(algo: str, argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog=f"python -m baselines.{algo}",
        description=f"Train or evaluate the {algo.upper()} baseline (Stable-Baselines3, parameter sharing).",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    t = sub.add_parser("train", help="train on a scenario and write a checkpoint folder")
    t.add_argument(
        "--config", required=True, help="scenario JSON path or shipped name (paper_unicycle, rigid3d_swap4, ...)"
    )
    t.add_argument("--steps", type=int, required=True, help="environment steps (agent transitions)")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--out", type=Path, required=True, help="checkpoint folder to write")
    t.add_argument("--eval-episodes", type=int, default=20, help="evaluation seeds after training (0: none)")
    t.add_argument("--eval-seed", type=int, default=0)
    t.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=JSON",
        help="override the scenario's preset: num_worlds=32, goal_hold_bonus=1, env.max_cycles=80, ppo.n_epochs=10, ...",
    )
    e = sub.add_parser("evaluate", help="evaluate a checkpoint against reference policies")
    e.add_argument("--checkpoint", required=True, help="checkpoint folder (or its model.zip)")
    e.add_argument("--config", default=None, help="scenario (default: the one trained on)")
    e.add_argument("--episodes", type=int, default=20)
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--compare", default="zero,random", help="comma-separated: zero, random, goal_pd, dnmpc")
    e.add_argument(
        "--start-noise",
        default="0,0",
        metavar="POS,ANGLE",
        help="std of seeded Gaussian shifts of every start [m, rad], the same for every policy (default 0,0: the scenario's starts)",
    )
    e.add_argument("--json", type=Path, default=None, help="also write the results here")
    e.add_argument(
        "--record", action="store_true", help="append the results to the checkpoint's card (card.json, card.md)"
    )
    args = parser.parse_args(argv)
    try:
        require_sb3()
    except ImportError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if args.command == "train":
        card = train(
            algo, args.config, args.steps, args.seed, args.out, args.eval_episodes, args.eval_seed, overrides=args.set
        )
        print(f"wrote {args.out} ({card['steps']} steps in {card['wall_time_s']} s)")
        if "evaluation" in card:
            print(evaluation_table(card["evaluation"]["policies"]))
        return 0
    compare = [c for c in args.compare.split(",") if c]
    noise = tuple(float(x) for x in args.start_noise.split(","))
    if len(noise) != 2:
        parser.error("--start-noise takes POS,ANGLE")
    result = evaluate_checkpoint(args.checkpoint, args.config, args.episodes, args.seed, compare, (noise[0], noise[1]))
    print(evaluation_table(result["policies"]))
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=2))
    if args.record:
        folder = checkpoint_dir(args.checkpoint)
        card = json.loads((folder / "card.json").read_text())
        card.setdefault("extra_evaluations", []).append({"command": " ".join(sys.argv), **result})
        (folder / "card.json").write_text(json.dumps(card, indent=2))
        (folder / "card.md").write_text(card_markdown(card))
    return 0
