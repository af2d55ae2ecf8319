"""Goal relabelling (hindsight replay) of the hybrid agent's replay buffer."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from stable_baselines3.common.env_util import make_vec_env

from sadem.agents.config import get_preset, make_model
from sadem.agents.relabel import relabel_flow, upright_cosine
from sadem.agents.td3 import HybridReplayBuffer
from sadem.core.geometry import kabsch_batch
from sadem.envs.synthetic import PerPointPushEnv

N = 32
rng = np.random.default_rng(0)
LOCAL = rng.uniform(-0.05, 0.05, (N, 3))  # an object's points in its own frame
TARGET = (Rotation.identity(), np.array([0.0, 0.0, 0.05]))  # z-up, as the env's targets


def _place(pose):
    rot, shift = pose
    return rot.apply(LOCAL) + shift


def _obs(pose, env):
    obs, _ = env.reset(seed=0)
    points = _place(pose)
    obs = {k: np.asarray(v)[None] for k, v in obs.items()}
    obs["object_points"] = points[None].astype(np.float32)
    obs["goal_flow"] = (_place(TARGET) - points)[None].astype(np.float32)
    return obs


LYING = (Rotation.from_euler("x", 90, degrees=True), np.array([0.1, 0.0, 0.03]))
TILTED = (Rotation.from_euler("x", 45, degrees=True), np.array([0.1, 0.02, 0.04]))
UPRIGHT = (Rotation.from_euler("xz", [5, 30], degrees=True), np.array([0.1, 0.05, 0.05]))


def _buffer(ratio, n_step=1):
    env = PerPointPushEnv(N, 8)
    buffer = HybridReplayBuffer(
        16, env.observation_space, env.action_space, "cpu", n_step=n_step, relabel_ratio=ratio
    )
    return buffer, env


def _episode(buffer, env, poses, rewards, ends):
    for t in range(len(poses) - 1):
        info = [{"TimeLimit.truncated": ends[t] == "truncated"}]
        buffer.add(
            _obs(poses[t], env),
            _obs(poses[t + 1], env),
            np.array([[0.0, 1.0, 0.0, 0.0]], np.float32),
            np.array([rewards[t]]),
            np.array([ends[t] is not None]),
            info,
        )


def test_kabsch_recovers_a_rigid_map_and_relabelled_flows_point_to_the_new_pose():
    rot = Rotation.from_euler("xyz", [20, -40, 75], degrees=True)
    shift = np.array([0.1, -0.2, 0.3])
    fitted_rot, fitted_shift = kabsch_batch(LOCAL[None], (rot.apply(LOCAL) + shift)[None])
    np.testing.assert_allclose(fitted_rot[0], rot.as_matrix(), atol=1e-9)
    np.testing.assert_allclose(fitted_shift[0], shift, atol=1e-9)
    # A state's map to the z-up target says how upright it is.
    points = _place(TILTED)
    goal_rot, goal_shift = kabsch_batch(points[None], _place(TARGET)[None])
    assert upright_cosine(goal_rot)[0] == pytest.approx(np.cos(np.deg2rad(45)))
    # Flows of another observation toward the pose of that state.
    other = _place(LYING)
    flow = relabel_flow(other[None], (_place(TARGET) - other)[None], goal_rot, goal_shift)
    np.testing.assert_allclose(flow[0], points - other, atol=1e-6)


def test_transitions_get_a_later_upright_state_as_goal_with_its_reward_and_end():
    buffer, env = _buffer(ratio=1.0)
    # lying -> tilted -> upright, 10 cm off the target: truncated.
    _episode(buffer, env, [LYING, TILTED, UPRIGHT], [-0.2, -0.1], [None, "truncated"])
    samples = buffer._get_samples(np.array([0, 1]))
    flows = samples.observations["goal_flow"].numpy()
    next_flows = samples.next_observations["goal_flow"].numpy()
    # Both transitions' only upright later state is the last one: the goal is its pose.
    np.testing.assert_allclose(flows[0], _place(UPRIGHT) - _place(LYING), atol=2e-3)
    np.testing.assert_allclose(next_flows[0], _place(UPRIGHT) - _place(TILTED), atol=2e-3)
    np.testing.assert_allclose(flows[1], _place(UPRIGHT) - _place(TILTED), atol=2e-3)
    np.testing.assert_allclose(next_flows[1], 0.0, atol=2e-3)
    distance = np.linalg.norm(_place(UPRIGHT) - _place(TILTED), axis=1).mean()
    assert samples.rewards[0, 0].item() == pytest.approx(-distance, abs=2e-3)
    assert samples.rewards[1, 0].item() == pytest.approx(0.0, abs=2e-3)
    # The tilted state is no success at any goal; reaching the goal state is one.
    assert samples.dones[:, 0].tolist() == [0.0, 1.0]
    # Without relabelling the stored transitions come back as they are.
    plain, env = _buffer(ratio=0.0)
    _episode(plain, env, [LYING, TILTED, UPRIGHT], [-0.2, -0.1], [None, "truncated"])
    samples = plain._get_samples(np.array([0, 1]))
    np.testing.assert_allclose(
        samples.observations["goal_flow"][0].numpy(), _place(TARGET) - _place(LYING), atol=2e-3
    )
    assert samples.rewards[:, 0].tolist() == pytest.approx([-0.2, -0.1])
    assert samples.dones[:, 0].tolist() == [0.0, 0.0]  # truncated, not terminated


def test_no_goal_from_other_episodes_from_tilted_states_or_from_outside_the_bin():
    buffer, env = _buffer(ratio=1.0)
    # Episode 1 ends tilted (truncated); episode 2 leaves the bin upright; episode 3,
    # later in the buffer, is upright: none is a goal for episode 1 or 2.
    _episode(buffer, env, [LYING, TILTED], [-0.2], ["truncated"])
    _episode(buffer, env, [TILTED, UPRIGHT], [-3.0], ["terminated"])
    _episode(buffer, env, [LYING, UPRIGHT], [-0.1], ["truncated"])
    samples = buffer._get_samples(np.array([0, 1, 2]))
    assert samples.rewards[:, 0].tolist()[:2] == pytest.approx([-0.2, -3.0])
    assert samples.dones[:, 0].tolist()[:2] == [0.0, 1.0]
    np.testing.assert_allclose(
        samples.observations["goal_flow"][1].numpy(), _place(TARGET) - _place(TILTED), atol=2e-3
    )
    assert samples.rewards[2, 0].item() == pytest.approx(0.0, abs=2e-3)  # relabelled


def test_a_relabelling_agent_trains_and_saves_its_ratio_and_bad_settings_are_refused(tmp_path):
    env = make_vec_env(lambda: PerPointPushEnv(16, 16), seed=0)
    model = make_model(
        get_preset("cpu", learning_starts=16, buffer_size=200, goal_relabel=0.5), env
    )
    assert model.replay_buffer.relabeling.ratio == 0.5
    model.learn(48)
    model.save(tmp_path / "m.zip")
    loaded = type(model).load(tmp_path / "m.zip", env=env)
    assert loaded.goal_relabel == 0.5 and loaded.replay_buffer.relabeling.ratio == 0.5
    with pytest.raises(ValueError, match="ratio must be in \\[0, 1\\], got 1.5"):
        _buffer(ratio=1.5)
    with pytest.raises(ValueError, match="needs one-step targets, not n_step 3"):
        _buffer(ratio=0.5, n_step=3)
    with pytest.raises(ValueError, match="goal_relabel 0.5 applies to the per-point agent"):
        make_model(get_preset("regress-object", goal_relabel=0.5), env)


def test_on_manipulate_v0_the_fitted_maps_say_what_the_env_says():
    # The premise: goal_flow is a rigid map to a z-up target, so a fit to one observation
    # tells whether the object is upright, and the flows' mean is near Eq. 7's distance.
    import gymnasium as gym

    from sadem.policies.scripted import ScriptedPolicy

    env = gym.make("sadem/Manipulate-v0", objects="single")
    policy = ScriptedPolicy()
    upright_seen = 0
    for seed in range(4):
        obs, _ = env.reset(seed=seed)
        for _ in range(10):
            obs, _, terminated, truncated, info = env.step(policy.act(obs))
            points = obs["object_points"][None]
            rot, _ = kabsch_batch(points, points + obs["goal_flow"][None])
            upright = upright_cosine(rot)[0] >= np.cos(np.deg2rad(20.0))
            assert upright == info["upright"]
            upright_seen += upright
            distance = np.linalg.norm(obs["goal_flow"], axis=1).mean()
            assert distance == pytest.approx(info["distance"], abs=0.02)
            if terminated or truncated:
                break
    env.close()
    assert upright_seen > 0
