"""A low level that observes the stiffness: the env's softness key, the preset that
conditions on it, its demonstrations, checkpoints and evaluation."""

import json

import gymnasium as gym
import numpy as np
import pytest
import torch

import sadem  # noqa: F401  (registers the envs)
from sadem.agents.checkpoint import load_low_level
from sadem.cli import main
from sadem.envs.manipulate import SOFTNESS
from sadem.sim.stiffness import softness
from sadem.training.demonstrations import Demonstrations

PRESET = "cpu-object-stiffness"


def test_softness_is_zero_for_rigid_objects_and_grows_with_the_compliance():
    assert softness(float("inf")) == 0.0
    assert softness(40.0) == pytest.approx(0.5)
    assert softness(160.0) == pytest.approx(0.2)
    values = [softness(k) for k in (1000.0, 160.0, 80.0, 40.0, 1.0)]
    assert values == sorted(values) and 0.0 < values[0] and values[-1] < 1.0
    with pytest.raises(ValueError, match="must be > 0, got -3.0"):
        softness(-3.0)


def test_the_env_observes_the_softness_only_when_asked():
    plain = gym.make("sadem/Manipulate-v0", n_object_points=32, n_env_points=32)
    assert SOFTNESS not in plain.reset(seed=0)[0]
    plain.close()
    env = gym.make(
        "sadem/Manipulate-v0", n_object_points=32, n_env_points=32, observe_stiffness=True
    )
    for stiffness in ("rigid", "soft"):
        obs, info = env.reset(seed=1, options={"stiffness": stiffness})
        assert env.observation_space.contains(obs)
        assert obs[SOFTNESS].shape == (1,)
        assert obs[SOFTNESS][0] == pytest.approx(softness(info["k_s"]))
        obs, *_ = env.step(env.action_space.sample())
        assert obs[SOFTNESS][0] == pytest.approx(softness(info["k_s"]))
    env.close()


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    root = tmp_path_factory.mktemp("stiffness")
    paths = {}
    for name, extra in (("observed", ["--observe-stiffness"]), ("blind", [])):
        paths[name] = root / f"{name}.npz"
        argv = ["demos", "build", "--out", str(paths[name]), "--episodes", "2", "--keep", "all"]
        assert main([*argv, *extra, "--no-progress"]) == 0
    return paths


def _train(out, demos, *extra):
    argv = ["train", "low", "--out", str(out), "--preset", PRESET, "--objects", "single"]
    argv += ["--total-steps", "24", "--learning-starts", "8", "--checkpoint-every", "24"]
    argv += ["--eval-every", "0", "--demos", str(demos), "--demo-ratio", "0.5"]
    return main([*argv, *extra, "--no-progress"])


def _scores(model, obs, value):
    """Actor parameters and critic scores of every object point with softness ``value``."""
    policy = model.policy
    seen = {k: torch.as_tensor(np.asarray(v))[None] for k, v in obs.items()}
    seen[SOFTNESS] = torch.tensor([[value]], dtype=torch.float32)
    with torch.no_grad():
        return policy.point_scores(policy.batch(seen))


def test_a_stiffness_run_trains_on_its_demonstrations_and_its_agent_sees_the_softness(
    demos, tmp_path, capsys
):
    recorded = Demonstrations.load(demos["observed"])
    assert recorded.config.observe_stiffness
    for store in (recorded.demonstrated.obs, recorded.demonstrated.next_obs):
        assert (
            (store[SOFTNESS] == 0.0)
            | ((store[SOFTNESS] >= softness(1000.0)) & (store[SOFTNESS] <= softness(100.0)))
        ).all()
    # Demonstrations without the key are refused by name, before anything is written.
    assert _train(tmp_path / "blind", demos["blind"]) != 0
    error = capsys.readouterr().err
    assert "no 'softness' observation" in error and "--observe-stiffness" in error
    assert not (tmp_path / "blind").exists()

    assert _train(tmp_path / "critic", demos["observed"]) == 0
    assert _train(tmp_path / "actor", demos["observed"], "--condition-actor") == 0
    config = json.loads((tmp_path / "actor" / "config.json").read_text())
    assert config["agent"]["condition_actor"] is True
    assert SOFTNESS in config["agent"]["spec"]["conditions"]

    env = gym.make("sadem/Manipulate-v0", n_object_points=128, n_env_points=128)
    obs, _ = env.reset(seed=3)
    env.close()
    critic_only = load_low_level(tmp_path / "critic", PRESET)
    assert critic_only.env_kwargs()["observe_stiffness"] is True
    params_rigid, q_rigid = _scores(critic_only.model, obs, 0.0)
    params_soft, q_soft = _scores(critic_only.model, obs, 0.4)
    assert not torch.allclose(q_rigid, q_soft)  # the critic is conditioned on it ...
    assert torch.equal(params_rigid, params_soft)  # ... the actor is not
    both = load_low_level(tmp_path / "actor", PRESET).model
    assert not torch.allclose(_scores(both, obs, 0.0)[0], _scores(both, obs, 0.4)[0])

    # Evaluation builds the env the checkpoint observes.
    argv = ["eval", "low", "--checkpoint", str(tmp_path / "critic"), "--episodes", "1"]
    assert main([*argv, "--json"]) == 0
    assert json.loads(capsys.readouterr().out.splitlines()[-1])["episodes"] == 1
