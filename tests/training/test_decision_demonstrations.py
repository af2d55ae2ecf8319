"""High-level demonstrations: the decision search's Decide-v0 decisions, recorded and
cloned by the high-level agent."""

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
import torch

import sadem  # noqa: F401  (registers the envs)
from sadem.agents.config import get_preset
from sadem.envs.decide import NormalizedDecisions
from sadem.policies.decision_search import DecisionSearchPolicy
from sadem.training.demonstrations import (
    SEED_BASE,
    DemonstrationConfig,
    Demonstrations,
    build_demonstrations,
)
from sadem.training.loop import train
from sadem.training.run import RunConfig

SEARCH = DemonstrationConfig(
    objects="train", n_object_points=32, n_env_points=64, episodes=3, policy="search"
)
AGENT = get_preset("high-cpu", learning_starts=100, n_object_points=32, n_env_points=64)


@pytest.fixture(scope="module")
def decisions(tmp_path_factory):
    path = tmp_path_factory.mktemp("decisions") / "d.npz"
    build_demonstrations(path, SEARCH, progress=False)
    return path


def test_every_searched_decision_is_kept_in_the_agents_units(decisions):
    demos = Demonstrations.load(decisions)
    assert demos.episodes_played == demos.episodes_kept == len(demos) == 3
    assert demos.config.env_id == "sadem/Decide-v0"
    assert set(demos.demonstrated.obs) >= {"env_points", "contact_clouds", "grasp_points"}
    assert demos.demonstrated.actions.shape == (3, 5) and demos.demonstrated.dones.all()
    env = NormalizedDecisions(
        gym.make("sadem/Decide-v0", objects="train", n_env_points=64, n_grasp_points=32)
    )
    search = DecisionSearchPolicy(env.unwrapped)
    for i, action in enumerate(demos.demonstrated.actions):
        obs, _ = env.reset(seed=SEED_BASE + i)
        np.testing.assert_allclose(action, search.act(obs), atol=1e-6)
        assert env.action_space.contains(action)


def test_a_search_build_refuses_settings_decide_v0_does_not_have():
    with pytest.raises(ValueError, match="no adhesive or observe_stiffness setting"):
        replace(SEARCH, adhesive=True)
    with pytest.raises(ValueError, match="observe_stiffness=True"):
        replace(SEARCH, observe_stiffness=True)
    with pytest.raises(ValueError, match="action_type='poke'"):
        replace(SEARCH, action_type="poke")


def test_the_high_level_agent_clones_the_searched_decisions(decisions, tmp_path):
    run = RunConfig(
        preset="high-cpu",
        env="sadem/Decide-v0",
        objects="train",
        total_steps=2,
        checkpoint_every=2,
        eval_every=0,
        demos=str(decisions),
    )
    agent = replace(AGENT, demo_ratio=0.5, bc_weight=0.1)
    model = train(run, tmp_path / "high", agent=agent, progress=False)
    samples = model.demo_buffer.sample(3)
    obs = model.policy.batch(samples.observations, samples.geometry)
    before = model.bc_loss(obs, samples.actions, 3).item()
    optimizer = torch.optim.Adam(model.actor.parameters(), lr=1e-2)
    for _ in range(40):
        loss = model.bc_loss(obs, samples.actions, 3)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    # Bounded parameters are cloned by their squared error, which can reach 0.
    assert model.bc_loss(obs, samples.actions, 3).item() < 0.25 * before


def test_decisions_serve_only_high_level_runs_and_the_reverse(decisions, tmp_path):
    low = RunConfig(total_steps=2, checkpoint_every=2, eval_every=0, demos=str(decisions))
    with pytest.raises(
        ValueError, match="holds sadem/Decide-v0 transitions .* trains on sadem/Manipulate-v0"
    ):
        train(low, tmp_path / "low", agent=get_preset("cpu"), progress=False)
    assert not (tmp_path / "low").exists()
    points = tmp_path / "points.npz"
    build_demonstrations(
        points,
        DemonstrationConfig(n_object_points=32, n_env_points=32, episodes=1, keep="all"),
        progress=False,
    )
    high = RunConfig(
        preset="high-cpu", env="sadem/Decide-v0", total_steps=2, eval_every=0, demos=str(points)
    )
    with pytest.raises(ValueError, match="holds sadem/Manipulate-v0 transitions"):
        train(high, tmp_path / "high", agent=AGENT, progress=False)
