"""Success-map trials (Sec. IV-B): one low-level episode toward a given target pose.

:func:`make_trial_fn` gives the picklable trial function that
:func:`sadem.reward.success_map.build_success_map` runs in worker processes: the
scripted strategies, or a trained low-level checkpoint, run in an env that gives the
checkpoint the observation and action it was trained with. Each worker process compiles
one env per object and observation and loads each checkpoint once.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np

from sadem.agents.checkpoint import load_low_level, require_level
from sadem.envs.manipulate import ManipulateEnv
from sadem.evaluation.rollout import run_episode
from sadem.policies.base import Policy
from sadem.policies.checkpoint import checkpoint_policy
from sadem.policies.scripted import ScriptedPolicy

_ENVS: dict[tuple[str, tuple[tuple[str, Any], ...]], ManipulateEnv] = {}
_POLICIES: dict[str, tuple[Policy, dict[str, Any]]] = {}


def _trial_env(object_name: str, env_kwargs: dict[str, Any] | None = None) -> ManipulateEnv:
    key = (object_name, tuple(sorted((env_kwargs or {}).items())))
    if key not in _ENVS:
        _ENVS[key] = ManipulateEnv(objects=[object_name], **(env_kwargs or {}))
    return _ENVS[key]


def run_trial(
    policy: Policy,
    object_name: str,
    strategy: str,
    k_s: float,
    target: tuple[float, float, float],
    seed: int,
    env_kwargs: dict[str, Any] | None = None,
) -> bool:
    """One episode from a random non-graspable pose to the upright pose ``target`` =
    ``(x, y, yaw)``, with action type ``strategy`` and stiffness ``k_s`` (inf: rigid), in
    Manipulate-v0 built with ``env_kwargs`` (cloud sizes, action mode)."""
    k_s = float(k_s)
    options = {"action_type": strategy, "target": tuple(target)}
    options.update({"stiffness": "rigid"} if np.isinf(k_s) else {"stiffness": "soft", "k_s": k_s})
    result = run_episode(_trial_env(object_name, env_kwargs), policy, seed, options)
    return bool(result.info["is_success"])


def _scripted_trial(object_name, strategy, k_s, target, seed) -> bool:
    return run_trial(ScriptedPolicy(strategy), object_name, strategy, k_s, target, seed)


def _checkpoint_trial(path: str, object_name, strategy, k_s, target, seed) -> bool:
    if path not in _POLICIES:
        checkpoint = load_low_level(path)
        require_level(checkpoint, "low")
        _POLICIES[path] = checkpoint_policy(checkpoint.model), checkpoint.env_kwargs()
    policy, env_kwargs = _POLICIES[path]
    return run_trial(policy, object_name, strategy, k_s, target, seed, env_kwargs)


def make_trial_fn(policy: str) -> Callable[..., bool]:
    """A picklable trial function: ``"scripted"`` (the strategy of the map's action
    type) or the path of a low-level checkpoint (or run directory)."""
    if policy == "scripted":
        return _scripted_trial
    return partial(_checkpoint_trial, str(policy))
