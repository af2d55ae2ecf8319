"""A training run's settings and directory.

A run directory holds::

    config.json           resolved configuration: run settings, agent preset, versions,
                          and the changes made when it was resumed
    checkpoints/model_<steps>.zip
    replay_buffer.npz     replay buffer of the latest checkpoint (filled part only)
    latest.json           {"steps": ..., "model": "checkpoints/model_<steps>.zip"}
    evals.jsonl           one line per periodic evaluation
    tb/                   TensorBoard logs

Every file is written to a temporary name and renamed (:mod:`sadem.core.io`), so an
interrupted run never leaves a half-written checkpoint behind.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import gymnasium as gym
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv

from sadem.agents.config import AgentConfig
from sadem.core.types import check_choice
from sadem.envs.manipulate import SOFTNESS
from sadem.evaluation.rollout import Record, decision_record
from sadem.policies.scripted import HINT, ScriptedHint

MANIPULATE = "sadem/Manipulate-v0"
DECIDE = "sadem/Decide-v0"
SYNTHETIC = "synthetic"
ABLATIONS = ("no-stiffness", "no-memory", "discrete-reward")
"""The high-level ablations of Sec. V-A (``RunConfig.ablation``)."""
REPLAY_BUFFER = "replay_buffer.npz"
CONFIG = "config.json"

WORLD = "v2"
"""The simulated world the envs hold (``docs/results.md``: v2 has compliant contacts with
``k_s`` in [100, 1000] N/m and success up to the shape's turns; v1 had the torque model
at 40-160 N/m). A run records it, and a resume refuses a run of another world, whose
replay buffer and schedule hold another world's transitions."""


@dataclass(frozen=True)
class RunConfig:
    """Settings of one training run (the agent's are in :class:`AgentConfig`)."""

    preset: str = "cpu"
    objects: str = "single"
    stiffness: str = "mixed"
    action_type: str = "mixed"
    layout: str = "random"
    total_steps: int = 100_000
    seed: int = 0
    n_envs: int = 1
    checkpoint_every: int = 10_000
    eval_every: int = 10_000
    eval_episodes: int = 20
    env: str = MANIPULATE
    demos: str | list[str] | None = None
    """A demonstration file (``sadem demos build``) sampled with the online data, or a list
    of them (their transitions pooled)."""
    search_data: bool = False
    """Start the online replay buffer with the demonstration file's search transitions
    (a lookahead build with ``keep_search``)."""
    ablation: str | None = None
    """A high-level ablation (:data:`ABLATIONS`), or ``None`` for the full method."""
    adhesive: bool = False
    """The successive-adhesive baseline: the gripper does not return between steps."""
    world: str = WORLD
    """The world the run was trained in (:data:`WORLD` for new runs)."""

    def __post_init__(self) -> None:
        for name in ("total_steps", "n_envs", "checkpoint_every"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        for name in ("eval_every", "eval_episodes"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.search_data and (len(self.demo_files()) != 1 or self.n_envs != 1):
            raise ValueError(
                f"search_data needs one demonstration file and n_envs=1, got "
                f"demos={self.demos!r}, n_envs={self.n_envs}"
            )
        if self.ablation is not None:
            check_choice("ablation", self.ablation, ABLATIONS)
            if self.env != DECIDE:
                raise ValueError(f"ablation {self.ablation!r} applies to {DECIDE} runs")

    def demo_files(self) -> list[str]:
        """The demonstration files, none, one or several."""
        if self.demos is None:
            return []
        return [self.demos] if isinstance(self.demos, str) else list(self.demos)

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    def scene(self) -> dict[str, str]:
        """The scene settings (objects, stiffness, action type, layout) of the run."""
        return {
            "objects": self.objects,
            "stiffness": self.stiffness,
            "action_type": self.action_type,
            "layout": self.layout,
        }

    def trained_on(self) -> dict[str, str]:
        """What a checkpoint records of the run: its scene settings, and ``adhesive:
        "true"`` for a successive-adhesive run (scored without returns, as trained)."""
        return {**self.scene(), **({"adhesive": "true"} if self.adhesive else {})}


def _synthetic(run: RunConfig, agent: AgentConfig) -> gym.Env:
    from sadem.envs.synthetic import PerPointPushEnv

    return PerPointPushEnv(agent.n_object_points, agent.n_env_points, action_type=run.action_type)


def reads_hint(agent: AgentConfig) -> bool:
    """Whether ``agent`` reads the scripted strategies' proposal (:data:`HINT`)."""
    return any(HINT in cloud.features for cloud in agent.spec.clouds)


def _manipulate(run: RunConfig, agent: AgentConfig) -> gym.Env:
    env = gym.make(
        MANIPULATE,
        **run.scene(),
        n_object_points=agent.n_object_points,
        n_env_points=agent.n_env_points,
        action_mode=agent.action_mode,
        adhesive=run.adhesive,
        observe_stiffness=SOFTNESS in agent.spec.conditions,
    )
    return ScriptedHint(env) if reads_hint(agent) else env


def _decide(run: RunConfig, agent: AgentConfig) -> gym.Env:
    from sadem.envs.decide import HighLevelRewardConfig, NormalizedDecisions

    reward = HighLevelRewardConfig(continuous=run.ablation != "discrete-reward")
    env = gym.make(
        DECIDE,
        objects=run.objects,
        stiffness=run.stiffness,
        layout=run.layout,
        n_env_points=agent.n_env_points,
        n_grasp_points=agent.n_object_points,
        reward=reward,
    )
    return NormalizedDecisions(env)


ENVS: dict[str, Callable[[RunConfig, AgentConfig], gym.Env]] = {
    MANIPULATE: _manipulate,
    DECIDE: _decide,
    SYNTHETIC: _synthetic,
}
"""How a run builds its environment, by ``RunConfig.env``."""


RECORDS: dict[str, Record] = {DECIDE: decision_record}
"""How a run's evaluations record an episode, by ``RunConfig.env`` (default: the low
level's record)."""


def env_factory(run: RunConfig, agent: AgentConfig) -> Callable[[], gym.Env]:
    """A no-argument constructor of one training environment."""
    check_choice("env", run.env, ENVS)
    return lambda: ENVS[run.env](run, agent)


def make_vec(run: RunConfig, agent: AgentConfig, seed: int) -> VecEnv:
    """``n_envs`` environments (subprocesses when more than one), with SB3's Monitor."""
    cls = SubprocVecEnv if run.n_envs > 1 else DummyVecEnv
    return make_vec_env(env_factory(run, agent), n_envs=run.n_envs, seed=seed, vec_env_cls=cls)


def read_config(run_dir: Path) -> dict[str, Any]:
    """The raw ``config.json`` of a run directory."""
    path = Path(run_dir) / CONFIG
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir} is not a sadem run directory (no {CONFIG})")
    return json.loads(path.read_text())


def load_run_config(run_dir: Path) -> tuple[RunConfig, AgentConfig]:
    """The run and agent settings saved in a run directory."""
    data = read_config(run_dir)
    # Runs saved before the world was recorded were trained in world v1.
    run = {"world": "v1", **data["run"]}
    return RunConfig(**run), AgentConfig.from_dict(data["agent"])


def ablated(agent: AgentConfig, ablation: str | None) -> AgentConfig:
    """``agent`` with MI-EF's branches as ``ablation`` removes them: ``no-stiffness``
    drops the tactile encoder and its LSTM, ``no-memory`` keeps a single contact cloud
    (the last press) without the LSTM; ``discrete-reward`` changes the env, not the
    agent."""
    context = agent.spec.context
    if ablation in (None, "discrete-reward"):
        return agent
    if context is None:
        raise ValueError(f"ablation {ablation!r} needs an agent with MI-EF (e.g. high-cpu)")
    if ablation == "no-stiffness":
        context = replace(context, tactile=None)
    else:
        context = replace(context, memory=False)
    return replace(agent, spec=replace(agent.spec, context=context))
