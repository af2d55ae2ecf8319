"""The episode draw shared by both envs: stiffness, layout, physics and a settled pose."""

import numpy as np
import pytest

from sadem.core.geometry import Pose, quaternion_distance
from sadem.envs.episode import EpisodeSampler, Randomization
from sadem.sim.cache import SceneCache
from sadem.sim.objects import resolve_objects
from sadem.sim.primitive import PrimitiveConfig
from sadem.sim.scene import SceneConfig
from sadem.tasks.manipulate import TaskConfig

CACHE = SceneCache(resolve_objects("single"), SceneConfig())


def stage(sampler: EpisodeSampler, seed: int, **options):
    return sampler.stage(
        CACHE, np.random.default_rng(seed), options, TaskConfig(), PrimitiveConfig()
    )


def test_mixed_stiffness_draws_both_kinds_with_soft_k_s_in_range():
    sampler = EpisodeSampler("mixed", "fixed")
    episodes = [stage(sampler, seed) for seed in range(12)]
    kinds = {e.stiffness for e in episodes}
    assert kinds == {"rigid", "soft"}
    r = Randomization().stiffness
    for e in episodes:
        if e.stiffness == "rigid":
            assert np.isinf(e.k_s)
        else:
            assert r.k_low <= e.k_s <= r.k_high
        assert e.scale in Randomization().size_scales
        assert e.scene.object_speed() < 0.05  # settled


def test_options_pin_the_draw_and_are_checked():
    sampler = EpisodeSampler("rigid", "random")
    episode = stage(sampler, 0, stiffness="soft", k_s=90.0)
    assert (episode.stiffness, episode.k_s) == ("soft", 90.0)
    with pytest.raises(ValueError, match="k_s of a soft object must be finite and > 0"):
        stage(sampler, 0, stiffness="soft", k_s=-1.0)
    with pytest.raises(ValueError, match="unknown stiffness 'squishy'"):
        stage(sampler, 0, stiffness="squishy")
    with pytest.raises(ValueError, match="unknown layout 'tilted'"):
        EpisodeSampler("mixed", "tilted")


def test_the_same_seed_draws_the_same_episode():
    sampler = EpisodeSampler("mixed", "random")
    a, b = stage(sampler, 7), stage(sampler, 7)
    assert (a.stiffness, a.k_s, a.scale, a.panels) == (b.stiffness, b.k_s, b.scale, b.panels)


def test_floor_quantiles_stand_for_the_friction_draw():
    r = Randomization(floor_friction=(0.75, 1.0))
    np.testing.assert_allclose(r.floor_quantiles(4), [0.78125, 0.84375, 0.90625, 0.96875])
    assert r.floor_quantiles(1).tolist() == [0.875]
    with pytest.raises(ValueError, match="n counts floors and must be >= 1, got 0"):
        r.floor_quantiles(0)


def test_scale_and_pose_options_pin_the_size_and_the_initial_pose():
    sampler = EpisodeSampler("mixed", "fixed")
    drawn = stage(sampler, 4)
    big = stage(sampler, 4, scale=1.05)
    assert big.scale == 1.05 and big.k_s == drawn.k_s  # the other draws keep their order
    nominal = np.ptp(big.obj.hull_vertices, axis=0)
    np.testing.assert_allclose(np.ptp(big.scene.obj.hull_vertices, axis=0), 1.05 * nominal)
    pose = Pose(*drawn.scene.object_pose())
    placed = stage(sampler, 9, scale=drawn.scale, pose=pose)
    pos, quat = placed.scene.object_pose()
    assert np.linalg.norm(pos - pose.pos) < 1e-3  # settled where it was put
    assert quaternion_distance(quat / np.linalg.norm(quat), pose.quat) < np.radians(1.0)
    with pytest.raises(ValueError, match="scale must be finite and > 0, got -1"):
        stage(sampler, 0, scale=-1.0)
    with pytest.raises(ValueError, match="reset option 'pose' must be a Pose, got"):
        stage(sampler, 0, pose=(0.0, 0.0, 0.1))
