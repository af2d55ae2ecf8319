"""Speed of the simulation: env steps/s, overhead over bare physics, resets/s.

Overhead is measured by running the same seeded episodes twice: once plainly, once
with ``mujoco.mj_step`` wrapped by a timer that adds only the time spent inside the
C call. The episodes are deterministic, so both runs make the same substeps, and
``overhead_vs_physics`` is the env step time over the physics time of those substeps
(1.0: no overhead at all).
"""

from __future__ import annotations

import time

import gymnasium as gym
import mujoco
import numpy as np

import sadem.sim.primitives as primitives


def _episodes(env, n_steps: int, seed: int) -> float:
    """Run ``n_steps`` env steps of random actions (seeded); return the seconds in step()."""
    rng = np.random.default_rng(seed)
    spent, done, episode = 0.0, 0, 0
    while done < n_steps:
        env.reset(seed=seed + episode)
        episode += 1
        terminated = truncated = False
        while not (terminated or truncated) and done < n_steps:
            action = np.r_[rng.integers(env.n_object_points), rng.normal(size=3)]
            start = time.perf_counter()
            _, _, terminated, truncated, _ = env.step(action)
            spent += time.perf_counter() - start
            done += 1
    return spent


def bench_env(n_steps: int = 300, n_resets: int = 300, seed: int = 0, objects: str = "single") -> dict[str, float]:
    env = gym.make("sadem/Manipulate-v0", objects=objects).unwrapped
    _episodes(env, 20, seed + 99_999)  # compile and cache the scenes first
    step_time = _episodes(env, n_steps, seed)

    physics = [0.0]
    bare = mujoco.mj_step

    def timed_step(m, d, nstep=1):
        start = time.perf_counter()
        bare(m, d, nstep)
        physics[0] += time.perf_counter() - start

    primitives.mujoco.mj_step = timed_step
    try:
        _episodes(env, n_steps, seed)
    finally:
        primitives.mujoco.mj_step = bare

    start = time.perf_counter()
    for i in range(n_resets):
        env.reset(seed=seed + i)
    reset_time = time.perf_counter() - start
    env.close()
    return {
        "env_steps_per_s": n_steps / step_time,
        "overhead_vs_physics": step_time / physics[0],
        "resets_per_s": n_resets / reset_time,
    }
