"""The physics check: scripted reference strategies on rigid and soft objects.

``sadem check-physics`` runs each strategy of :mod:`sadem.policies.scripted` for
``seeds`` episodes per object, once rigid and once soft, and reports success rates. It
is the simulation's acceptance test: a rigid box must be pokeable and flippable, and a
soft one must resist poking (paper Fig. 2, Table 2).

The episodes are drawn as in training: the env randomizes mass, floor friction, size
scale, ``k_s`` of a soft object and (``layout="random"``) the panels per reset; only the
object, its stiffness kind and the action type are pinned. One env runs every episode
(its scene cache then compiles each object once). ``soft_model`` picks the stiffness
model (:data:`sadem.sim.stiffness.SOFT_MODELS`); under ``flex`` the soft episodes run
on a deformable box (:mod:`sadem.sim.flex`, single-box objects only), about a hundred
times slower than the other models.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

from sadem.core.types import ACTION_TYPES, STIFFNESS_KINDS
from sadem.evaluation.rollout import run_episode
from sadem.policies.scripted import ScriptedPolicy
from sadem.sim.objects import ObjectSpec

SEED_OFFSET = 10_000

Rates = dict[str, dict[str, float]]
"""``{"rigid": {"poke": r, "flip": r}, "soft": {...}}``."""


def run_strategy(
    env: gym.Env,
    strategy: str,
    stiffness: str,
    seeds: int,
    object_name: str | None = None,
    progress: bool = False,
) -> float:
    """Success rate of a scripted strategy over ``seeds`` episodes of ``env`` (seeds from
    :data:`SEED_OFFSET`), on ``object_name`` (None: the env's draw)."""
    policy = ScriptedPolicy(strategy)
    options = {"stiffness": stiffness, "action_type": strategy}
    if object_name is not None:
        options["object"] = object_name
    desc = f"{object_name or 'any'} {stiffness} {strategy}"
    episodes = tqdm(range(seeds), desc=desc, leave=False, disable=not progress)
    wins = sum(
        bool(run_episode(env, policy, SEED_OFFSET + i, options).info["is_success"])
        for i in episodes
    )
    return wins / seeds


def check_physics(
    seeds: int = 20,
    progress: bool = False,
    objects: str | list | tuple | ObjectSpec = "single",
    layout: str = "fixed",
    soft_model: str = "torque",
) -> dict:
    """Success rates of the scripted poke and flip on rigid and soft objects.

    Args:
        seeds: episodes per object, stiffness kind and strategy (>= 1).
        progress: show progress bars.
        objects: an object set, an object name or a list (as ``ManipulateEnv`` takes).
        layout: panel layout, ``fixed`` or ``random``.
        soft_model: ``torque``, ``contact``, ``both`` or ``flex``.

    Returns:
        ``{"rigid": {"poke": r, "flip": r}, "soft": {...}}`` over all episodes; with more
        than one object also ``"objects": {name: {"rigid": {...}, "soft": {...}}}``, the
        same rates per object (every object runs ``seeds`` episodes per cell, so the
        top-level rate is the mean of the per-object ones).

    Raises:
        ValueError: ``seeds`` < 1, an unknown object, layout or soft model, or under
            ``flex`` an object without a flex version (before any episode runs).
    """
    if seeds < 1:
        raise ValueError(f"seeds must be >= 1, got {seeds}")
    env = gym.make(
        "sadem/Manipulate-v0", objects=objects, layout=layout, soft_model=soft_model
    ).unwrapped
    names = [obj.name for obj in env.objects]
    try:
        per_object = {
            name: {
                stiffness: {
                    strategy: run_strategy(env, strategy, stiffness, seeds, name, progress)
                    for strategy in ACTION_TYPES
                }
                for stiffness in STIFFNESS_KINDS
            }
            for name in names
        }
    finally:
        env.close()
    result: dict = {
        stiffness: {
            strategy: float(np.mean([rates[stiffness][strategy] for rates in per_object.values()]))
            for strategy in ACTION_TYPES
        }
        for stiffness in STIFFNESS_KINDS
    }
    if len(names) > 1:
        result["objects"] = per_object
    return result
