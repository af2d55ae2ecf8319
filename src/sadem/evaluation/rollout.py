"""The one episode loop: every evaluation, demo, physics check, success-map trial and
benchmark runs its episodes through :func:`run_episode`.

:func:`evaluate` runs seeded episodes of a policy and summarizes them the way every
table of the package reports them (success overall, rigid / soft, poke / flip, steps,
final distance, objects lost, ends upright).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

from sadem.policies.base import EpisodicPolicy, Policy

OnAction = Callable[[int, dict, np.ndarray, dict], None]
"""Called as ``on_action(step, obs, action, info)`` before each step is executed; ``info``
is the one of the reset or of the previous step."""


class EpisodeResult(NamedTuple):
    """What one episode did: its final ``info``, the number of ``steps`` and the ``return``."""

    info: dict[str, Any]
    steps: int
    total_reward: float

    def record(self) -> dict[str, Any]:
        """The per-episode record of :func:`evaluate`."""
        info = self.info
        return {
            "success": bool(info.get("is_success", False)),
            "steps": self.steps,
            "final_distance": float(info.get("distance", float("nan"))),
            "stiffness": info.get("stiffness"),
            "action_type": info.get("action_type"),
            "object": info.get("object"),
            "out_of_bounds": bool(info.get("out_of_bounds", False)),
            "upright": bool(info.get("upright", False)),
            "mujoco_warnings": int(info.get("mujoco_warnings", 0)),
            "floor_friction": info.get("floor_friction"),
        }


def decision_record(result: EpisodeResult) -> dict[str, Any]:
    """The per-episode record of a high-level decision (``sadem/Decide-v0``): its
    ``success`` is the map-predicted success S of the chosen pose and type (Eq. 5)."""
    info = result.info
    return {
        "success": float(info["S"]),
        "steps": result.steps,
        "final_distance": float(info["D_pos"]),
        "stiffness": info["stiffness"],
        "action_type": info["action_type"],
        "object": info["object"],
        "out_of_bounds": bool(info["collides"]),
        "upright": bool(info["D_ori"] < 0.35),
        "reward": result.total_reward,
    }


Record = Callable[[EpisodeResult], dict[str, Any]]


def run_episode(
    env: gym.Env,
    policy: Policy,
    seed: int,
    options: dict[str, Any] | None = None,
    on_action: OnAction | None = None,
) -> EpisodeResult:
    """Reset ``env`` with ``seed`` and ``options`` (and an episodic ``policy``) and act
    with ``policy`` until the episode terminates or is truncated."""
    obs, info = env.reset(seed=int(seed), options=options)
    if isinstance(policy, EpisodicPolicy):
        policy.reset()
    steps, total = 0, 0.0
    done = False
    while not done:
        action = policy.act(obs)
        if on_action is not None:
            on_action(steps, obs, action, info)
        obs, reward, terminated, truncated, info = env.step(action)
        steps += 1
        total += float(reward)
        done = terminated or truncated
    return EpisodeResult(info, steps, total)


def evaluate(
    policy: Policy,
    env: gym.Env,
    episodes: int,
    seed: int,
    options: dict[str, Any] | None = None,
    progress: bool = False,
    record: Record = EpisodeResult.record,
) -> dict[str, Any]:
    """Episodes ``i = 0 .. episodes - 1`` reset with seed ``seed + i`` and ``options``.

    ``record`` turns an episode into its record (:meth:`EpisodeResult.record` for the
    low level, :func:`decision_record` for Decide-v0, whose "success" is then the mean
    map-predicted success and "out of bounds" a colliding plan).

    Returns ``success_rate``, ``success_rate_rigid`` / ``_soft`` and ``success_rate_poke``
    / ``_flip`` (``None`` when no episode had that stiffness or action type),
    ``episodes``, ``mean_steps``, ``mean_final_distance``, ``out_of_bounds`` (episodes
    that lost the object), ``upright_rate`` (episodes that end with the object z up, on
    target or not) and the per-episode ``records``.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    records = [
        record(run_episode(env, policy, seed + i, options))
        for i in tqdm(range(episodes), desc="eval", disable=not progress, leave=False)
    ]
    return summarize(records)


def summarize(records: list[dict[str, Any]]) -> dict[str, Any]:
    """The summary of :func:`evaluate` over per-episode ``records``."""

    def rate(rows: list[dict[str, Any]], key: str = "success") -> float | None:
        return float(np.mean([r[key] for r in rows])) if rows else None

    def where(key: str, value: str) -> list[dict[str, Any]]:
        return [r for r in records if r[key] == value]

    return {
        "success_rate": rate(records),
        "success_rate_rigid": rate(where("stiffness", "rigid")),
        "success_rate_soft": rate(where("stiffness", "soft")),
        "success_rate_poke": rate(where("action_type", "poke")),
        "success_rate_flip": rate(where("action_type", "flip")),
        "episodes": len(records),
        "mean_steps": float(np.mean([r["steps"] for r in records])),
        "mean_final_distance": float(np.mean([r["final_distance"] for r in records])),
        "out_of_bounds": sum(r["out_of_bounds"] for r in records),
        "upright_rate": rate(records, "upright"),
        "records": records,
    }


def format_summary(result: dict[str, Any]) -> str:
    """The summary of :func:`evaluate` as an aligned two-column table."""

    def pct(v: float | None) -> str:
        return "-" if v is None else f"{100 * v:.1f} %"

    rows = [
        ("episodes", str(result["episodes"])),
        ("success rate", pct(result["success_rate"])),
        ("success rate (rigid)", pct(result["success_rate_rigid"])),
        ("success rate (soft)", pct(result["success_rate_soft"])),
        ("success rate (poke)", pct(result.get("success_rate_poke"))),
        ("success rate (flip)", pct(result.get("success_rate_flip"))),
        ("mean steps", f"{result['mean_steps']:.2f}"),
        ("mean final distance", f"{100 * result['mean_final_distance']:.2f} cm"),
        ("ends upright (on target or not)", pct(result.get("upright_rate"))),
        ("object lost (episodes)", str(result.get("out_of_bounds", "-"))),
    ]
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)
