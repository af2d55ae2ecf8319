"""The scripted strategies' proposal as an observation: the hint, its wrapper, and a
checkpoint that reads it acting on an env that does not give it."""

import gymnasium as gym
import numpy as np
import pytest

import sadem  # noqa: F401  (registers the envs)
from sadem.agents.checkpoint import load_low_level, save_checkpoint
from sadem.agents.config import get_preset, make_model
from sadem.agents.td3 import HybridReplayBuffer
from sadem.envs.manipulate import HINT
from sadem.policies.checkpoint import checkpoint_policy
from sadem.policies.scripted import ScriptedHint, ScriptedPolicy, scripted_hint
from sadem.training.run import RunConfig, make_vec, reads_hint

PRESET = "cpu-object-stiffness-hint"


def _env(hint: bool) -> gym.Env:
    env = gym.make(
        "sadem/Manipulate-v0", n_object_points=128, n_env_points=128, observe_stiffness=True
    )
    return ScriptedHint(env) if hint else env


def test_the_hint_marks_the_scripted_point_and_carries_its_direction():
    env = _env(hint=False)
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        action = ScriptedPolicy().act(obs)
        hint = scripted_hint(obs)
        assert hint.shape == (128, 4) and hint.dtype == np.float32
        assert int(np.argmax(hint[:, 0])) == int(action[0]) and hint[int(action[0]), 0] == 1.0
        np.testing.assert_allclose(hint[:, 1:], np.tile(action[1:], (128, 1)))
        far = np.linalg.norm(obs["object_points"] - obs["object_points"][int(action[0])], axis=1)
        assert (hint[far > 0.03, 0] < 1e-3).all()
    env.close()


def test_the_wrapper_adds_the_hint_within_its_space():
    env = _env(hint=True)
    obs, _ = env.reset(seed=4)
    assert env.observation_space.contains(obs)
    np.testing.assert_array_equal(obs[HINT], scripted_hint(obs))
    obs, *_ = env.step(ScriptedPolicy().act(obs))
    assert env.observation_space.contains(obs)
    np.testing.assert_array_equal(obs[HINT], scripted_hint(obs))
    env.close()


def test_a_hint_preset_trains_on_the_wrapped_env_and_acts_on_the_plain_one(tmp_path):
    agent = get_preset(PRESET)
    assert reads_hint(agent) and not reads_hint(get_preset("cpu-object-stiffness"))
    vec = make_vec(RunConfig(preset=PRESET), agent, seed=0)
    assert HINT in vec.observation_space.spaces
    model = make_model(agent, vec, seed=0)
    vec.close()
    path = save_checkpoint(model, tmp_path / "hint.zip", PRESET, {"objects": "single"})
    checkpoint = load_low_level(path)
    assert HINT not in checkpoint.env_kwargs()
    policy = checkpoint_policy(checkpoint.model)

    plain, wrapped = _env(hint=False), _env(hint=True)
    obs, _ = plain.reset(seed=5)
    given, _ = wrapped.reset(seed=5)
    np.testing.assert_array_equal(policy.act(obs), policy.act(given))
    np.testing.assert_array_equal(policy.point_scores(obs), policy.point_scores(given))
    plain.close()
    wrapped.close()


def test_goal_relabelling_refuses_an_observation_with_the_hint():
    space = _env(hint=True).observation_space
    with pytest.raises(ValueError, match="'scripted_hint' observation at the old goal"):
        HybridReplayBuffer(8, space, gym.spaces.Box(-1.0, 1.0, (4,)), relabel_ratio=0.5)
