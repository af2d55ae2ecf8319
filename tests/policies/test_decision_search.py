"""The decision search on Decide-v0: the best decision the env's own reward allows."""

import math

import gymnasium as gym
import numpy as np
import pytest

import sadem  # noqa: F401  (registers the ids)
from sadem.core.types import ACTION_TYPES
from sadem.envs.decide import DecideEnv, NormalizedDecisions
from sadem.policies.decision_search import DecisionSearchPolicy


def small_env(**kwargs) -> DecideEnv:
    kwargs.setdefault("n_env_points", 64)
    kwargs.setdefault("n_grasp_points", 32)
    kwargs.setdefault("maps", {})
    return gym.make("sadem/Decide-v0", **kwargs).unwrapped


@pytest.fixture(scope="module")
def env():
    return small_env(objects="train")


def random_decision(env: DecideEnv, rng: np.random.Generator) -> np.ndarray:
    a = rng.uniform(env.action_space.low, env.action_space.high)
    a[0] = rng.integers(env.n_plane_points)
    return a.astype(np.float32)


def test_the_search_beats_every_sampled_decision_and_steps_as_it_scored(env):
    rng = np.random.default_rng(0)
    search = DecisionSearchPolicy(env, normalized=False)
    for seed in range(4):
        obs, _ = env.reset(seed=seed)
        action = search.act(obs)
        best, info = env.evaluate(action)
        assert not info["collides"] and info["D_ori"] < 0.1
        sampled = [env.evaluate(random_decision(env, rng))[0] for _ in range(200)]
        # The suggested poses themselves (nearest plane point, exact yaw) are candidates.
        for action_type in ACTION_TYPES:
            suggested = env.suggested(action_type)
            plane = obs["env_points"][: env.n_plane_points, :2]
            index = int(np.argmin(np.linalg.norm(plane - suggested.pos[:2], axis=1)))
            yaw = math.atan2(suggested.rot[1, 0], suggested.rot[0, 0]) % (2 * math.pi)
            kind = 1.0 if action_type == "flip" else -1.0
            sampled.append(env.evaluate(np.array([index, 0, 0, yaw, kind], np.float32))[0])
        assert best >= max(sampled) - 1e-9, (seed, best, max(sampled))
        _, reward, terminated, _, _ = env.step(action)
        assert terminated and reward == pytest.approx(best)


def test_the_decision_table_is_the_reward_before_collisions(env):
    rng = np.random.default_rng(1)
    env.reset(seed=5)
    yaws = np.linspace(0.0, 2 * math.pi, 8, endpoint=False)
    table = env.upright_decisions(yaws)
    assert table.success.shape == (env.n_plane_points, 8)
    assert table.reward.shape == (2, env.n_plane_points, 8)
    for _ in range(40):
        t, i, j = rng.integers(2), rng.integers(env.n_plane_points), rng.integers(8)
        kind = 1.0 if ACTION_TYPES[t] == "flip" else -1.0
        reward, info = env.evaluate(np.array([i, 0, 0, yaws[j], kind], np.float32))
        assert info["S"] == pytest.approx(table.success[i, j], abs=1e-6)
        assert reward == pytest.approx(table.reward[t, i, j] + info["R_col"], abs=1e-6)


def test_evaluating_does_not_take_the_decision(env):
    obs, _ = env.reset(seed=2)
    action = random_decision(env, np.random.default_rng(2))
    first = env.evaluate(action)[0]
    assert env.evaluate(action)[0] == first
    _, reward, *_ = env.step(action)
    assert reward == first
    with pytest.raises(RuntimeError, match="episode has ended"):
        env.step(action)


def test_normalized_actions_step_the_wrapped_env():
    wrapped = NormalizedDecisions(small_env())
    search = DecisionSearchPolicy(wrapped.unwrapped)
    obs, _ = wrapped.reset(seed=0)
    action = search.act(obs)
    assert wrapped.action_space.contains(action)
    expected = wrapped.unwrapped.evaluate(wrapped.action(action))[0]
    assert wrapped.step(action)[1] == pytest.approx(expected)


def test_bad_arguments_get_clear_errors(env):
    with pytest.raises(ValueError, match="unwrapped DecideEnv, got NormalizedDecisions"):
        DecisionSearchPolicy(NormalizedDecisions(env))
    with pytest.raises(ValueError, match="n_yaws must be >= 1, got 0"):
        DecisionSearchPolicy(env, n_yaws=0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="yaws must be a non-empty finite array"):
        env.upright_decisions(np.array([0.0, np.nan]))
