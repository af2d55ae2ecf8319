"""The greedy policy's point selection from the twin critics (``sadem eval low --selection``)."""

import json

import torch
from stable_baselines3.common.env_util import make_vec_env

from sadem.agents.config import get_preset, make_model
from sadem.cli import main
from sadem.envs.synthetic import PerPointPushEnv


class Twins(torch.nn.Module):
    """A critic map with fixed scores ``q (n_critics, B, M)``."""

    def __init__(self, q):
        super().__init__()
        self.q = q

    def forward(self, batch, params, n=None, **_):
        return self.q[:n] if n else self.q


def test_the_greedy_policy_takes_the_best_point_by_the_selected_scores():
    env = make_vec_env(lambda: PerPointPushEnv(32, 32), n_envs=1, seed=0)
    policy = make_model(get_preset("cpu", buffer_size=500), env, seed=0).policy
    obs, _ = policy.obs_to_tensor(env.reset())
    batch = policy.batch(obs)
    q = torch.zeros(2, 1, 32)
    # Q1 is best at point 0, which Q2 finds worst; the min prefers 1, the mean 2.
    q[0, 0, :3] = torch.tensor([1.0, 0.6, 0.9])
    q[1, 0, :3] = torch.tensor([-1.0, 0.5, 0.3])
    policy.critic = Twins(q)
    for selection, point in (("q1", 0), ("min", 1), ("mean", 2)):
        policy.selection = selection
        assert policy.act(batch, deterministic=True)[0, 0].item() == point
    # Training draws from softmax(lambda Q1) whatever the selection.
    policy.selection = "min"
    draws = [policy.act(batch, deterministic=False)[0, 0].item() for _ in range(200)]
    assert draws.count(0) > draws.count(1)


def test_eval_low_records_the_selection_and_refuses_it_for_a_baseline(capsys):
    argv = ["eval", "low", "--objects", "single", "--episodes", "1", "--json"]
    assert main([*argv, "--selection", "min"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["selection"] == "min"
    assert main([*argv, "--baseline", "scripted", "--selection", "min"]) != 0
    assert "--selection applies to a trained agent" in capsys.readouterr().err
