"""One SA-DEM episode: probe, decide, manipulate, on one simulated scene.

``sadem/Decide-v0`` stages the scene and presses the object (T presses); the high-level
policy decides a target pose and the strategy; ``sadem/Manipulate-v0`` continues the same
scene (the object the robot pressed is the object it then pokes) toward that target
with that strategy, for at most 10 steps. Success: the grasp condition holds and the mean
point distance to the decided target is below 3 cm.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sadem.core.geometry import Pose
from sadem.envs.decide import DecideEnv, NormalizedDecisions
from sadem.envs.manipulate import ManipulateEnv
from sadem.evaluation.rollout import EpisodeResult, OnAction, run_episode
from sadem.policies.base import Policy


@dataclass
class PipelineResult:
    """What one episode did: the decision, every low-level step and the outcome."""

    seed: int
    object: str
    stiffness: str
    k_s: float
    action_type: str
    planned_pos: list[float]
    planned_quat: list[float]
    planned_yaw: float
    """theta_z of the decided pose (rad, [0, 2 pi)): the success map's third axis."""
    map_success: float
    """S of Eq. 5 at the decided pose and type (what the high level was trained on)."""
    success: bool
    """The low level reached the decided target (grasp condition, < 3 cm)."""
    final_distance: float
    steps: int
    out_of_bounds: bool
    upright: bool
    low_steps: list[dict[str, Any]] = field(default_factory=list)
    seconds: dict[str, float] = field(default_factory=dict)

    def record(self) -> dict[str, Any]:
        return dict(vars(self))


Execute = Callable[[Policy, int, dict[str, Any], OnAction], EpisodeResult]
"""Runs the low level: ``execute(policy, seed, reset_options, on_action)``; the default
is :func:`~sadem.evaluation.rollout.run_episode` on the manipulation env (a recorder that
films the episode is another)."""


def run_pipeline_episode(
    decide: NormalizedDecisions,
    manipulate: ManipulateEnv,
    high: Policy,
    low: Policy,
    seed: int,
    options: dict[str, Any] | None = None,
    execute: Execute | None = None,
) -> PipelineResult:
    """Run one episode from ``decide.reset(seed=seed, options=options)``.

    ``decide`` is Decide-v0 in the high-level policy's action units (the trained agents
    act through :class:`~sadem.envs.decide.NormalizedDecisions`); ``manipulate`` must
    share its objects and scene settings.
    """
    base: DecideEnv = decide.unwrapped
    start = time.perf_counter()
    obs, _ = decide.reset(seed=int(seed), options=options)
    probed = time.perf_counter()
    _, _, _, _, decision = decide.step(high.act(obs))
    decided = time.perf_counter()
    target = Pose(np.asarray(decision["planned_pos"]), np.asarray(decision["planned_quat"]))
    steps: list[dict[str, Any]] = []

    def log(step: int, obs: dict, action: np.ndarray, info: dict) -> None:
        index = int(round(float(action[0])))
        steps.append(
            {
                "point": np.asarray(obs["object_points"][index], dtype=float).round(4).tolist(),
                "direction": np.asarray(action[1:4], dtype=float).round(4).tolist(),
                "distance_before": float(info["distance"]),
            }
        )

    def run(policy: Policy, seed: int, reset: dict[str, Any], on_action: OnAction) -> EpisodeResult:
        return run_episode(manipulate, policy, seed, reset, on_action=on_action)

    reset = {"episode": base.episode, "target": target, "action_type": decision["action_type"]}
    result = (execute or run)(low, seed, reset, log)
    done = time.perf_counter()
    info = result.info
    return PipelineResult(
        seed=int(seed),
        object=info["object"],
        stiffness=info["stiffness"],
        k_s=float(info["k_s"]),
        action_type=decision["action_type"],
        planned_pos=target.pos.round(4).tolist(),
        planned_quat=target.quat.round(4).tolist(),
        planned_yaw=round(float(decision["planned_yaw"]), 4),
        map_success=float(decision["S"]),
        success=bool(info["is_success"]),
        final_distance=float(info["distance"]),
        steps=result.steps,
        out_of_bounds=bool(info["out_of_bounds"]),
        upright=bool(info["upright"]),
        low_steps=steps,
        seconds={
            "probe": probed - start,
            "decide": decided - probed,
            "manipulate": done - decided,
        },
    )


def summarize(results: list[PipelineResult]) -> dict[str, Any]:
    """``map_success``, ``executed_success`` (overall and by stiffness) and the type
    chosen by stiffness, ``{"rigid": {"poke": n, "flip": n}, "soft": {...}}``."""

    def mean(values: list[float]) -> float | None:
        return float(np.mean(values)) if values else None

    by = {k: [r for r in results if r.stiffness == k] for k in ("rigid", "soft")}
    return {
        "episodes": len(results),
        "map_success": mean([r.map_success for r in results]),
        "executed_success": mean([float(r.success) for r in results]),
        "executed_success_rigid": mean([float(r.success) for r in by["rigid"]]),
        "executed_success_soft": mean([float(r.success) for r in by["soft"]]),
        "type_by_stiffness": {
            k: {t: sum(r.action_type == t for r in rows) for t in ("poke", "flip")}
            for k, rows in by.items()
        },
        "mean_final_distance": mean([r.final_distance for r in results]),
        "seconds_per_episode": mean([sum(r.seconds.values()) for r in results]),
    }
