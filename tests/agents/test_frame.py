"""The object-centric frame of the cpu-object preset: what the networks see."""

import gymnasium as gym
import numpy as np
import pytest
import torch

import sadem  # noqa: F401  (registers the envs)
from sadem.agents.config import get_preset
from sadem.agents.hybrid import build_batch, cloud_layout, cloud_xyz, geometry_parts
from sadem.nets.pointnet2 import farthest_point_sample, plan_geometry


@pytest.fixture(scope="module")
def scene():
    env = gym.make("sadem/Manipulate-v0", n_object_points=128, n_env_points=128).unwrapped
    obs, _ = env.reset(seed=4)
    env.close()
    return env.observation_space, {k: torch.as_tensor(np.asarray(v))[None] for k, v in obs.items()}


def test_the_backbone_puts_most_centres_on_the_object(scene):
    space, obs = scene
    world, framed = get_preset("cpu"), get_preset("cpu-object")
    layout = cloud_layout(world.spec, space)
    xyz = cloud_xyz(obs, layout)
    in_world = (farthest_point_sample(xyz, 32)[0] < 128).sum().item()
    layout = cloud_layout(framed.spec, space)
    geometry = plan_geometry(cloud_xyz(obs, layout), framed.backbone, geometry_parts(layout))
    first, second = geometry.centres[0][0], geometry.centres[1][0]
    assert layout.cloud_sizes == (128, 64)
    assert (first < 128).sum().item() == 18 > 3 * in_world
    assert (first[second] < 128).sum().item() == 4


def test_the_frame_is_centred_scaled_and_cropped_and_moves_with_the_object(scene):
    space, obs = scene
    layout = cloud_layout(get_preset("cpu-object").spec, space)
    xyz = cloud_xyz(obs, layout)
    assert torch.allclose(xyz[0, :128].mean(0), torch.zeros(3), atol=1e-5)
    world = obs["object_points"][0].float()
    np.testing.assert_allclose(xyz[0, :128], (world - world.mean(0)) / 0.1, atol=1e-4)
    # The kept env points are the nearest to the object.
    env = obs["env_points"][0].float()
    distance = (env - world.mean(0)).norm(dim=-1)
    kept = (xyz[0, 128:] * 0.1).norm(dim=-1)
    assert kept.max() <= distance.sort().values[63] + 1e-5
    # Moving the whole scene changes nothing the networks see.
    moved = dict(obs)
    shift = torch.tensor([0.05, -0.03, 0.0])
    moved["object_points"] = obs["object_points"] + shift
    moved["env_points"] = obs["env_points"] + shift
    geometry = plan_geometry(cloud_xyz(obs, layout), get_preset("cpu-object").backbone)
    a = build_batch(obs, layout, geometry)
    b = build_batch(moved, layout, geometry)
    assert torch.allclose(a.xyz, b.xyz, atol=1e-4) and torch.equal(a.feats, b.feats)
    # The goal flow is a displacement: scaled, not shifted.
    lo, hi = layout.feature_columns["goal_flow"]
    np.testing.assert_allclose(a.feats[0, :128, lo:hi], obs["goal_flow"][0] / 0.1, atol=1e-4)


@pytest.fixture(scope="module")
def decision_scene():
    from sadem.envs.decide import NormalizedDecisions

    env = NormalizedDecisions(
        gym.make("sadem/Decide-v0", objects="single", n_env_points=64, n_grasp_points=96)
    )
    obs, _ = env.reset(seed=3)
    yield env, {k: torch.as_tensor(np.asarray(v))[None] for k, v in obs.items()}
    env.close()


def test_the_high_level_object_frame_puts_the_plane_points_relative_to_the_object(
    decision_scene,
):
    env, obs = decision_scene
    layout = cloud_layout(get_preset("high-cpu-object").spec, env.observation_space)
    assert layout.cloud_sizes == (64, 64)  # all of P^env (selectable), 64 of the 96 of P^gsp
    grasp = obs["grasp_points"][0].float()
    centre = grasp.mean(0)
    xyz = cloud_xyz(obs, layout)
    np.testing.assert_allclose(xyz[0, :64], obs["env_points"][0].float() - centre, atol=1e-5)
    kept = xyz[0, 64:].norm(dim=-1)
    assert kept.max() <= (grasp - centre).norm(dim=-1).sort().values[63] + 1e-5
    geometry = plan_geometry(xyz, get_preset("high-cpu-object").backbone)
    batch = build_batch(obs, layout, geometry)
    # Segments: plane 0 / wall 1 of P^env, then non-graspable 2 / graspable 3 of P^gsp.
    segments = batch.feats[0].argmax(-1)
    np.testing.assert_array_equal(segments[:64], obs["env_labels"][0].round().long())
    assert set(segments[64:].tolist()) <= {2, 3} and batch.feats.shape[-1] == 4
    assert torch.equal(batch.mask[0], obs["env_labels"][0] < 0.5)
    # Moving the object moves every plane point the other way in the networks' frame.
    moved = dict(obs, grasp_points=obs["grasp_points"] + torch.tensor([0.04, -0.02, 0.0]))
    shifted = cloud_xyz(moved, layout)
    np.testing.assert_allclose(shifted[0, :64] - xyz[0, :64], [[-0.04, 0.02, 0.0]] * 64, atol=1e-5)


def test_a_high_level_object_frame_agent_decides_a_plane_point(decision_scene):
    from sadem.agents.config import make_model

    env, obs = decision_scene
    model = make_model(get_preset("high-cpu-object"), env, seed=0)
    for deterministic in (True, False):
        action, _ = model.predict({k: v.numpy() for k, v in obs.items()}, deterministic)
        index = int(round(float(action[0, 0])))
        assert obs["env_labels"][0, index] == 0.0  # a plane point
        env.reset(seed=3)
        _, reward, terminated, _, info = env.step(action[0])
        np.testing.assert_allclose(
            info["planned_pos"][:2], obs["env_points"][0, index, :2], atol=1e-6
        )
        assert terminated and -2.0 <= reward <= 0.0
