"""Success-map trials run a checkpoint in the env its observation was trained for."""

import math

import pytest

from sadem.agents.checkpoint import load_low_level, shipped_low_level
from sadem.envs.manipulate import HINT, ManipulateEnv
from sadem.evaluation.trials import make_trial_fn
from sadem.policies.checkpoint import checkpoint_policy


def test_env_kwargs_follow_the_checkpoint():
    checkpoint = load_low_level(shipped_low_level())
    kwargs = checkpoint.env_kwargs()
    spaces = checkpoint.model.observation_space.spaces
    assert kwargs["n_object_points"] == spaces["object_points"].shape[0]
    assert kwargs["n_env_points"] == spaces["env_points"].shape[0]
    env = ManipulateEnv(objects=["box"], **kwargs)
    obs, _ = env.reset(seed=0)
    # The env gives every key but the scripted proposal, which the policy adds itself.
    assert set(spaces) - set(obs) <= {HINT}
    assert checkpoint.model.observation_space.contains(
        checkpoint_policy(checkpoint.model).observe(obs)
    )
    env.close()


@pytest.mark.parametrize("k_s", [math.inf, 80.0])
def test_checkpoint_trial_runs_an_episode(k_s):
    trial = make_trial_fn(str(shipped_low_level()))
    outcome = trial("box", "poke", k_s, (0.0, 0.0, 0.0), 0)
    assert isinstance(outcome, bool)


def test_a_high_level_checkpoint_is_refused(tmp_path):
    from sadem.agents.checkpoint import shipped_high_level

    trial = make_trial_fn(str(shipped_high_level()))
    with pytest.raises(ValueError, match="high-level"):
        trial("box", "poke", math.inf, (0.0, 0.0, 0.0), 0)
