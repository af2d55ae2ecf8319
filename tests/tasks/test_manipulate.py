"""The low-level task: initial poses, targets of both strategies, Eq. 7 and success."""

import numpy as np
import pytest

from sadem.core.geometry import Pose, quat_to_mat
from sadem.priors.grasp import is_upright
from sadem.priors.poses import stable_poses
from sadem.sim.objects import get_object
from sadem.sim.scene import SceneConfig, sample_layout
from sadem.tasks.manipulate import (
    TaskConfig,
    flip_target,
    is_success,
    mean_distance,
    poke_target,
    sample_initial,
    sample_target,
    target_from_grid,
)

BOX = get_object("box")
PANELS = sample_layout(np.random.default_rng(0), "fixed", SceneConfig())
CFG = TaskConfig()


def initial(seed: int) -> Pose:
    return sample_initial(BOX, stable_poses(BOX), PANELS, np.random.default_rng(seed), CFG)


def test_initial_poses_are_not_upright_and_lie_inside_the_feasible_space():
    for seed in range(10):
        pose = initial(seed)
        assert not is_upright(pose.quat, CFG.upright_tol)
        assert np.abs(pose.pos[:2]).max() <= CFG.target_limit


def test_both_strategies_give_upright_targets_poke_near_and_flip_at_a_panel():
    for seed in range(10):
        init = initial(seed)
        poke = poke_target(BOX, init, np.random.default_rng(seed), CFG)
        flip = flip_target(BOX, init, PANELS, CFG)
        for target in (poke, flip):
            assert is_upright(target.quat, np.deg2rad(1.0))
        # A poke tips the object up where it lies; a flip stands it against a panel.
        assert np.linalg.norm(poke.pos[:2] - init.pos[:2]) < 0.12
        gaps = [panel.distance(flip.pos[:2]) for panel in PANELS]
        assert min(gaps) < 0.1
    with pytest.raises(ValueError, match="unknown action type 'push'"):
        sample_target(BOX, init, "push", PANELS, np.random.default_rng(0), CFG)


def test_mean_distance_is_eq_7s_point_distance_and_success_needs_both_conditions():
    points = np.random.default_rng(0).normal(size=(50, 3)) * 0.05
    target = target_from_grid(BOX, 0.1, -0.05, 0.7)
    assert mean_distance(points, target, target) == pytest.approx(0.0, abs=1e-12)
    shifted = Pose(target.pos + np.array([0.02, 0.0, 0.0]), target.quat)
    assert mean_distance(points, shifted, target) == pytest.approx(0.02)
    assert is_success(0.02, shifted, CFG)
    assert not is_success(0.04, shifted, CFG)  # farther than 3 cm
    lying = Pose(target.pos, np.array([np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0]))
    assert quat_to_mat(lying.quat)[2, 2] == pytest.approx(0.0, abs=1e-9)
    assert not is_success(0.0, lying, CFG)  # on target but not upright


def test_the_distance_counts_a_box_standing_half_turned_as_on_target():
    from sadem.core.geometry import Pose, mat_to_quat, rot_z
    from sadem.sim.objects import get_object
    from sadem.tasks.manipulate import mean_distance

    box = get_object("box")
    points = box.hull_vertices
    target = Pose(np.array([0.0, 0.0, 0.045]), mat_to_quat(rot_z(0.3)))
    turned = Pose(target.pos, mat_to_quat(rot_z(0.3 + np.pi)))
    assert mean_distance(points, turned, target) > 0.05
    assert mean_distance(points, turned, target, box.yaw_symmetries) == pytest.approx(0.0, abs=1e-9)
    # A quarter turn is no symmetry of the box.
    quarter = Pose(target.pos, mat_to_quat(rot_z(0.3 + np.pi / 2)))
    assert mean_distance(points, quarter, target, box.yaw_symmetries) > 0.03
    # The nearest equivalent target is taken, never a farther one.
    near = Pose(target.pos + [0.01, 0.0, 0.0], target.quat)
    assert mean_distance(points, near, target, box.yaw_symmetries) == pytest.approx(
        mean_distance(points, near, target)
    )


def test_the_nearest_equivalent_target_is_the_half_turn_for_a_box_turned_past_a_quarter():
    from sadem.core.geometry import Pose, mat_to_quat, rot_z, yaw_of
    from sadem.sim.objects import get_object
    from sadem.tasks.manipulate import mean_distance, nearest_target

    box = get_object("box")
    points = box.hull_vertices
    target = Pose(np.array([0.05, 0.0, 0.045]), mat_to_quat(rot_z(0.3)))
    # 0.3 + 2.8 rad is 0.04 rad short of the half turn: the half-turned target is nearer.
    current = Pose(np.array([0.0, 0.0, 0.045]), mat_to_quat(rot_z(3.1)))
    aim = nearest_target(points, current, target, box.yaw_symmetries)
    np.testing.assert_allclose(aim.pos, target.pos)
    assert np.cos(yaw_of(aim.rot) - (0.3 + np.pi)) == pytest.approx(1.0)
    assert mean_distance(points, current, aim) == pytest.approx(
        mean_distance(points, current, target, box.yaw_symmetries)
    )
    # Without symmetries (or for a shape with none) the target itself.
    assert nearest_target(points, current, target, None) is target


def test_the_goal_flow_points_at_the_target_equivalent_the_reward_measures():
    import gymnasium as gym

    env = gym.make("sadem/Manipulate-v0", objects="box")
    obs, info = env.reset(seed=3)
    inner = env.unwrapped
    flow_target = obs["object_points"] + obs["goal_flow"]
    mean_flow = float(np.linalg.norm(obs["goal_flow"], axis=1).mean())
    # The flow's mean length is at most the distance to the literal target, and equals
    # the distance the reward measures up to the cloud's sampling (visible points only).
    from sadem.tasks.manipulate import mean_distance

    literal = mean_distance(inner._distance_points, inner.initial, inner.target)
    assert mean_flow <= literal + 0.01
    assert np.isfinite(flow_target).all()
    env.close()
