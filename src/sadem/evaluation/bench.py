"""Speed of the simulation: env steps/s, overhead over bare physics, resets/s.

Seeded random-action episodes are timed twice over: each ``env.step`` as a whole, and,
inside it, every ``mujoco.mj_step`` call (a timer around the C call; two clock reads per
10-substep chunk, well under 1 % of the chunk). ``overhead_vs_physics`` is the step time
over the physics time of the same substeps (1.0: no overhead), so it is measured on the
same steps, under the same machine load, as ``env_steps_per_s``. The run is split into
``repeats`` blocks and each figure is the median over blocks, which keeps a burst of
load from another process out of it. ``soft_model`` times the env under another
stiffness model (:data:`sadem.sim.stiffness.SOFT_MODELS`): its soft episodes step with
compliant contacts instead of the torque correction, or both.
"""

from __future__ import annotations

import time

import gymnasium as gym
import mujoco
import numpy as np

import sadem.sim.primitive as primitive
from sadem.evaluation.rollout import run_episode
from sadem.policies.random import RandomPolicy


def bench_env(
    n_steps: int = 300,
    n_resets: int = 300,
    seed: int = 0,
    objects: str = "single",
    repeats: int = 3,
    soft_model: str = "contact",
) -> dict[str, float]:
    """Median figures over ``repeats`` blocks of ``n_steps`` steps and ``n_resets`` resets."""
    blocks = [
        _bench_block(n_steps, n_resets, seed + 1000 * r, objects, soft_model)
        for r in range(repeats)
    ]
    return {key: float(np.median([b[key] for b in blocks])) for key in blocks[0]}


class _PhysicsClock:
    """Stands in for ``mujoco.mj_step`` in the primitive and adds up the time spent in it."""

    def __init__(self) -> None:
        self.seconds = 0.0
        self.bare = mujoco.mj_step

    def __call__(self, m: mujoco.MjModel, d: mujoco.MjData, nstep: int = 1) -> None:
        start = time.perf_counter()
        self.bare(m, d, nstep)
        self.seconds += time.perf_counter() - start


class _TimedSteps(gym.Wrapper):
    """Adds up the wall-clock time of every ``step`` and the physics time inside it."""

    def __init__(self, env: gym.Env, clock: _PhysicsClock) -> None:
        super().__init__(env)
        self.clock = clock
        self.seconds = self.physics = 0.0

    def step(self, action):
        start, physics = time.perf_counter(), self.clock.seconds
        out = self.env.step(action)
        self.seconds += time.perf_counter() - start
        self.physics += self.clock.seconds - physics
        return out


def _bench_block(
    n_steps: int, n_resets: int, seed: int, objects: str, soft_model: str
) -> dict[str, float]:
    clock = _PhysicsClock()
    env = _TimedSteps(
        gym.make("sadem/Manipulate-v0", objects=objects, soft_model=soft_model).unwrapped,
        clock,
    )
    policy = RandomPolicy(seed)
    for i in range(3):  # compile and cache the scenes first
        run_episode(env, policy, seed + 99_999 + i)
    env.seconds = env.physics = 0.0
    primitive.mujoco.mj_step = clock
    try:
        done = 0
        while done < n_steps:
            done += run_episode(env, policy, seed + done).steps
    finally:
        primitive.mujoco.mj_step = clock.bare

    start = time.perf_counter()
    for i in range(n_resets):
        env.reset(seed=seed + i)
    reset_time = time.perf_counter() - start
    env.close()
    return {
        "env_steps_per_s": done / env.seconds,
        "overhead_vs_physics": env.seconds / env.physics,
        "resets_per_s": n_resets / reset_time,
    }
