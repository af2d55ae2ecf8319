"""The lookahead demonstrator: it leaves the env as it found it, never does worse than the
scripted strategies on a scene, and does better on some."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import sadem  # noqa: F401  (registers the envs)
from sadem.envs.manipulate import STATE_SPEC
from sadem.evaluation.rollout import run_episode
from sadem.policies.lookahead import LookaheadPolicy
from sadem.policies.scripted import ScriptedPolicy

SEEDS = range(1_000_000, 1_000_008)


@pytest.fixture(scope="module")
def env():
    env = gym.make("sadem/Manipulate-v0", objects="single", n_object_points=64, n_env_points=64)
    yield env
    env.close()


def _state(env) -> np.ndarray:
    m, d = env.unwrapped._scene.model, env.unwrapped._scene.data
    state = np.empty(mujoco.mj_stateSize(m, STATE_SPEC))
    mujoco.mj_getState(m, d, state, STATE_SPEC)
    return state


def test_act_leaves_the_env_in_the_state_it_found(env):
    policy = LookaheadPolicy(env.unwrapped, candidates=3, search_steps=1)
    obs, _ = env.reset(seed=SEEDS[0])
    before, steps = _state(env), env.unwrapped._steps
    action = policy.act(obs)
    assert policy.rollouts >= 1
    np.testing.assert_array_equal(_state(env), before)
    assert env.unwrapped._steps == steps and action.shape == (4,)


def test_it_succeeds_wherever_the_scripted_strategies_do_and_in_a_scene_they_fail(env):
    policy = LookaheadPolicy(env.unwrapped, candidates=8, search_steps=2)
    scripted = [run_episode(env, ScriptedPolicy(), seed).info["is_success"] for seed in SEEDS]
    lookahead = [run_episode(env, policy, seed).info["is_success"] for seed in SEEDS]
    assert not all(scripted), "the scenes must include one the scripted strategies fail"
    assert all(la for s, la in zip(scripted, lookahead, strict=True) if s)
    assert sum(lookahead) > sum(scripted)


def test_a_wrapped_env_is_refused(env):
    with pytest.raises(TypeError, match="unwrapped ManipulateEnv"):
        LookaheadPolicy(env)
    with pytest.raises(ValueError, match="candidates and search_steps must be >= 0"):
        LookaheadPolicy(env.unwrapped, candidates=-1)
