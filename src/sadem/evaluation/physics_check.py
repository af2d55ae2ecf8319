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

Besides the rates, the check can report what a world's designer needs to judge it:
the median peak force of the gripper on the object per cell (``forces``), the soft
rates per band of ``k_s`` (``bands``: the stiffness range cut into equal log bands), and
the outcomes' chaos (``chaos``: the share of episodes whose success changes when every
push of the strategy is turned by +0.5 or -0.5 degrees about the vertical). Any scene or
primitive constant, and the soft range, can be overridden (``scene``, ``primitive``,
``k_range``) to compare a candidate world with the default on the same seeds.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import gymnasium as gym
import numpy as np
from scipy.spatial.transform import Rotation
from tqdm.auto import tqdm

from sadem.core.types import ACTION_TYPES, STIFFNESS_KINDS
from sadem.envs.episode import Randomization
from sadem.evaluation.rollout import run_episode
from sadem.policies.scripted import ScriptedPolicy
from sadem.sim.objects import ObjectSpec
from sadem.sim.primitive import PrimitiveConfig
from sadem.sim.scene import SceneConfig
from sadem.sim.stiffness import StiffnessRange

SEED_OFFSET = 10_000
CHAOS_TURN = 0.5
"""Degrees by which the chaos figure turns every push about the vertical."""

Rates = dict[str, dict[str, float]]
"""``{"rigid": {"poke": r, "flip": r}, "soft": {...}}``."""


class Outcome(NamedTuple):
    """One episode of the check: whether it succeeded, the object's ``k_s`` and the
    largest normal force (N, summed over the contacts) of the gripper on the object at
    a control tick of its pushes."""

    success: bool
    k_s: float
    peak_force: float


class TurnedPolicy:
    """``policy`` with every push direction turned by ``degrees`` about world z."""

    def __init__(self, policy: ScriptedPolicy, degrees: float) -> None:
        self.policy = policy
        self.turn = Rotation.from_euler("z", degrees, degrees=True).as_matrix()

    def act(self, obs: dict) -> np.ndarray:
        action = np.array(self.policy.act(obs), dtype=np.float64)
        action[1:4] = self.turn @ action[1:4]
        return action.astype(np.float32)


def run_cell(
    env: gym.Env,
    strategy: str,
    stiffness: str,
    seeds: int,
    object_name: str | None = None,
    progress: bool = False,
    turn: float = 0.0,
) -> list[Outcome]:
    """The outcomes of a scripted strategy over ``seeds`` episodes of ``env`` (seeds from
    :data:`SEED_OFFSET`), on ``object_name`` (None: the env's draw), every push turned by
    ``turn`` degrees about the vertical."""
    policy = ScriptedPolicy(strategy)
    actor = TurnedPolicy(policy, turn) if turn else policy
    options = {"stiffness": stiffness, "action_type": strategy}
    if object_name is not None:
        options["object"] = object_name
    desc = f"{object_name or 'any'} {stiffness} {strategy}"
    episodes = tqdm(range(seeds), desc=desc, leave=False, disable=not progress)
    peak = 0.0

    def watch() -> None:
        # Read at every control tick of the pushes; the env itself tracks no force.
        nonlocal peak
        peak = max(peak, env.unwrapped.scene.gripper_normal_force())

    outcomes = []
    previous, env.unwrapped.on_tick = env.unwrapped.on_tick, watch
    try:
        for i in episodes:
            peak = 0.0
            info = run_episode(env, actor, SEED_OFFSET + i, options).info
            outcomes.append(Outcome(bool(info["is_success"]), float(info["k_s"]), peak))
    finally:
        env.unwrapped.on_tick = previous
    return outcomes


def run_strategy(
    env: gym.Env,
    strategy: str,
    stiffness: str,
    seeds: int,
    object_name: str | None = None,
    progress: bool = False,
) -> float:
    """Success rate of :func:`run_cell`."""
    outcomes = run_cell(env, strategy, stiffness, seeds, object_name, progress)
    return sum(o.success for o in outcomes) / seeds


def k_bands(stiffness: StiffnessRange, n: int) -> np.ndarray:
    """``n + 1`` edges (N/m) cutting the soft range into ``n`` equal log bands."""
    return np.exp(np.linspace(np.log(stiffness.k_low), np.log(stiffness.k_high), n + 1))


def check_physics(
    seeds: int = 20,
    progress: bool = False,
    objects: str | list | tuple | ObjectSpec = "single",
    layout: str = "fixed",
    soft_model: str = "contact",
    scene: SceneConfig | None = None,
    primitive: PrimitiveConfig | None = None,
    k_range: tuple[float, float] | None = None,
    forces: bool = False,
    bands: int = 0,
    chaos: bool = False,
) -> dict:
    """Success rates of the scripted poke and flip on rigid and soft objects.

    Args:
        seeds: episodes per object, stiffness kind and strategy (>= 1).
        progress: show progress bars.
        objects: an object set, an object name or a list (as ``ManipulateEnv`` takes).
        layout: panel layout, ``fixed`` or ``random``.
        soft_model: ``torque``, ``contact``, ``both`` or ``flex``.
        scene: the scene's constants (default: the nominal ones with ``soft_model``).
        primitive: the push primitive's constants (default: the nominal ones).
        k_range: the soft objects' ``(k_low, k_high)`` in N/m (default: the nominal).
        forces: also report the median peak force per cell.
        bands: with ``bands`` > 0, also the soft rates per band of ``k_s``.
        chaos: also run every episode with its pushes turned by +-:data:`CHAOS_TURN`
            degrees and report the share of episodes whose outcome changes (3 times
            the episodes).

    Returns:
        ``{"rigid": {"poke": r, "flip": r}, "soft": {...}}`` over all episodes; with more
        than one object also ``"objects": {name: {"rigid": {...}, "soft": {...}}}``, the
        same rates per object (every object runs ``seeds`` episodes per cell, so the
        top-level rate is the mean of the per-object ones). ``forces`` adds
        ``"peak_force": {"rigid": {"poke": N, ...}, ...}``; ``bands`` adds
        ``"bands": [{"k_low", "k_high", "episodes", "poke", "flip"}, ...]`` (the soft
        episodes of every object whose ``k_s`` falls in the band, counted per strategy
        in ``"episodes"``; a rate is None where a band holds none); ``chaos`` adds
        ``"chaos"`` (a share) and per object ``"chaos"`` too.

    Raises:
        ValueError: ``seeds`` < 1, ``bands`` < 0, an unknown object, layout or soft
            model, or under ``flex`` an object without a flex version (before any
            episode runs).
    """
    if seeds < 1:
        raise ValueError(f"seeds must be >= 1, got {seeds}")
    if bands < 0:
        raise ValueError(f"bands must be >= 0, got {bands}")
    randomization = Randomization()
    if k_range is not None:
        randomization = Randomization(stiffness=StiffnessRange(*k_range))
    if scene is not None and scene.soft_model != soft_model:
        scene = dataclasses.replace(scene, soft_model=soft_model)
    env = gym.make(
        "sadem/Manipulate-v0",
        objects=objects,
        layout=layout,
        soft_model=soft_model,
        scene=scene,
        primitive=primitive,
        randomization=randomization,
    ).unwrapped
    names = [obj.name for obj in env.objects]
    turns = (0.0, CHAOS_TURN, -CHAOS_TURN) if chaos else (0.0,)
    try:
        runs = {
            (name, stiffness, strategy, turn): run_cell(
                env, strategy, stiffness, seeds, name, progress, turn
            )
            for name in names
            for stiffness in STIFFNESS_KINDS
            for strategy in ACTION_TYPES
            for turn in turns
        }
    finally:
        env.close()

    def rate(name: str, stiffness: str, strategy: str) -> float:
        return float(np.mean([o.success for o in runs[name, stiffness, strategy, 0.0]]))

    per_object = {
        name: {
            stiffness: {strategy: rate(name, stiffness, strategy) for strategy in ACTION_TYPES}
            for stiffness in STIFFNESS_KINDS
        }
        for name in names
    }
    result: dict = {
        stiffness: {
            strategy: float(np.mean([rates[stiffness][strategy] for rates in per_object.values()]))
            for strategy in ACTION_TYPES
        }
        for stiffness in STIFFNESS_KINDS
    }
    if forces:
        result["peak_force"] = {
            stiffness: {
                strategy: float(
                    np.median(
                        [o.peak_force for n in names for o in runs[n, stiffness, strategy, 0.0]]
                    )
                )
                for strategy in ACTION_TYPES
            }
            for stiffness in STIFFNESS_KINDS
        }
    if bands:
        edges = k_bands(randomization.stiffness, bands)
        rows = []
        for low, high in zip(edges[:-1], edges[1:], strict=True):
            row: dict = {"k_low": float(low), "k_high": float(high), "episodes": {}}
            for strategy in ACTION_TYPES:
                hits = [
                    o.success
                    for n in names
                    for o in runs[n, "soft", strategy, 0.0]
                    if low <= o.k_s <= high
                ]
                row["episodes"][strategy] = len(hits)
                row[strategy] = float(np.mean(hits)) if hits else None
            rows.append(row)
        result["bands"] = rows
    if chaos:

        def changed(name: str) -> list[bool]:
            return [
                any(runs[name, s, a, t][i].success != base.success for t in turns[1:])
                for s in STIFFNESS_KINDS
                for a in ACTION_TYPES
                for i, base in enumerate(runs[name, s, a, 0.0])
            ]

        flags = {name: changed(name) for name in names}
        result["chaos"] = float(np.mean([f for name in names for f in flags[name]]))
        for name in names:
            per_object[name]["chaos"] = float(np.mean(flags[name]))
    if len(names) > 1:
        result["objects"] = per_object
    return result
