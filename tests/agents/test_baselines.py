"""The baselines as presets of the same training command: regress-contact and HACman."""

import json

import gymnasium as gym
import numpy as np
import pytest
import torch

import sadem  # noqa: F401  (registers the envs)
from sadem.agents.checkpoint import load_low_level
from sadem.agents.config import get_preset
from sadem.agents.hybrid import cloud_layout, cloud_xyz
from sadem.cli import main
from sadem.policies.checkpoint import PointScoringPolicy, checkpoint_policy


@pytest.mark.parametrize(
    ("preset", "action_type", "action_size", "scores"),
    [
        ("regress-cpu", "mixed", 6, False),
        ("regress-object", "mixed", 6, False),
        ("hacman-cpu", "poke", 4, True),
    ],
)
def test_a_baseline_trains_resumes_and_evaluates(
    tmp_path, capsys, preset, action_type, action_size, scores
):
    run = tmp_path / "run"
    argv = ["train", "low", "--preset", preset, "--action-type", action_type, "--out", str(run)]
    argv += ["--total-steps", "24", "--learning-starts", "8", "--checkpoint-every", "12"]
    argv += ["--eval-every", "0", "--no-progress"]
    assert main(argv) == 0
    assert main(["train", "low", "--resume", str(run), "--total-steps", "30", "--no-progress"]) == 0
    checkpoint = load_low_level(run, preset)
    assert checkpoint.model.num_timesteps == 30
    assert checkpoint.model.action_space.shape == (action_size,)
    assert isinstance(checkpoint_policy(checkpoint.model), PointScoringPolicy) is scores
    capsys.readouterr()
    assert main(["eval", "low", "--checkpoint", str(run), "--episodes", "2", "--json"]) == 0
    result = json.loads(capsys.readouterr().out.splitlines()[-1])
    assert result["episodes"] == 2 and result["action_type"] == action_type


def test_hacman_sees_the_scene_centred_in_the_unit_cube_without_action_type():
    env = gym.make("sadem/Manipulate-v0", n_object_points=128, n_env_points=128).unwrapped
    obs, _ = env.reset(seed=1)
    env.close()
    agent = get_preset("hacman-cpu")
    layout = cloud_layout(agent.spec, env.observation_space)
    tensors = {k: torch.as_tensor(np.asarray(v))[None] for k, v in obs.items()}
    xyz = cloud_xyz(tensors, layout)[0]
    assert xyz.abs().max() <= 1.0 and xyz.abs().max() > 0.999
    assert torch.allclose(xyz.mean(0), torch.zeros(3), atol=1e-5)
    assert layout.cond_dim == 0  # no action type, no stiffness
