"""n-step return windows of the hybrid agent's replay buffer."""

import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env

from sadem.agents.config import get_preset, make_model
from sadem.agents.td3 import HybridReplayBuffer
from sadem.envs.synthetic import PerPointPushEnv

GAMMA = 0.5


def _buffer(n_step, size=16):
    env = PerPointPushEnv(8, 8)
    return HybridReplayBuffer(
        size, env.observation_space, env.action_space, "cpu", n_step=n_step, gamma=GAMMA
    ), env


def _fill(buffer, env, ends, n):
    """``n`` transitions with reward ``t`` at step ``t``; ``ends``: ``{t: "terminated" |
    "truncated"}``. Returns each transition's next observation."""
    nexts = []
    for t in range(n):
        obs, _ = env.reset(seed=t)
        nxt, _ = env.reset(seed=100 + t)
        end = ends.get(t)
        info = [{"TimeLimit.truncated": end == "truncated"}]
        batch = {k: np.asarray(v)[None] for k, v in obs.items()}
        next_batch = {k: np.asarray(v)[None] for k, v in nxt.items()}
        action = np.array([[0.0, 1.0, 0.0, 0.0]], np.float32)
        buffer.add(
            batch, next_batch, action, np.array([float(t)]), np.array([end is not None]), info
        )
        nexts.append(next_batch)
    return nexts


def test_windows_sum_discounted_rewards_and_stop_at_episode_ends_and_the_newest():
    buffer, env = _buffer(n_step=3)
    ends = {3: "terminated", 5: "truncated"}
    nexts = _fill(buffer, env, ends, 8)
    samples = buffer._get_samples(np.arange(8))
    # (first, last) of each window: episodes are 0-3, 4-5, 6-7 (7 the newest, open).
    windows = [(0, 2), (1, 3), (2, 3), (3, 3), (4, 5), (5, 5), (6, 7), (7, 7)]
    for i, (first, last) in enumerate(windows):
        steps = np.arange(first, last + 1)
        assert samples.rewards[i, 0].item() == pytest.approx(sum(GAMMA ** (steps - first) * steps))
        assert samples.discounts[i, 0].item() == pytest.approx(GAMMA ** len(steps))
        key = "object_points"
        np.testing.assert_allclose(
            samples.next_observations[key][i].numpy(), nexts[last][key][0], atol=2e-3
        )
        # Terminated windows do not bootstrap; truncated ones do.
        assert samples.dones[i, 0].item() == float(ends.get(last) == "terminated")


def test_one_step_windows_are_the_plain_transitions_and_a_full_buffer_wraps():
    one, env = _buffer(n_step=1)
    _fill(one, env, {}, 5)
    samples = one._get_samples(np.arange(5))
    np.testing.assert_allclose(samples.rewards[:, 0].numpy(), np.arange(5.0))
    np.testing.assert_allclose(samples.discounts[:, 0].numpy(), GAMMA)
    wrapped, env = _buffer(n_step=3, size=4)
    _fill(wrapped, env, {}, 6)  # slots hold steps 4, 5, 2, 3; the oldest is slot 2
    assert wrapped.full and wrapped.pos == 2
    samples = wrapped._get_samples(np.array([2, 3, 0, 1]))
    # Step 2's window is 2, 3, 4 (across the wrap); step 4's stops at 5, the newest.
    expected = [2 + 3 * GAMMA + 4 * GAMMA**2, 3 + 4 * GAMMA + 5 * GAMMA**2, 4 + 5 * GAMMA, 5]
    np.testing.assert_allclose(samples.rewards[:, 0].numpy(), expected, rtol=1e-6)


def test_an_n_step_agent_trains_and_keeps_its_setting_through_save_and_load(tmp_path):
    env = make_vec_env(lambda: PerPointPushEnv(16, 16), seed=0)
    model = make_model(get_preset("cpu", learning_starts=16, buffer_size=200, n_step=3), env)
    assert model.replay_buffer.n_step == 3
    model.learn(48)
    model.save(tmp_path / "m.zip")
    loaded = type(model).load(tmp_path / "m.zip", env=env)
    assert loaded.n_step == 3 and loaded.replay_buffer.n_step == 3
    with pytest.raises(ValueError, match="n_step must be >= 1, got 0"):
        make_model(get_preset("cpu", n_step=0), env)
