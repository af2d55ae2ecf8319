"""Eq. 5-6 and the reward's geometry, against values computed by hand."""

import math

import numpy as np
import pytest

from sadem.reward.continuous import (
    ENV_LABEL_PLANE,
    ENV_LABEL_WALL,
    Panel,
    high_level_reward,
    intersects_environment,
    position_distance,
    quaternion_distance,
    quaternion_from_yaw,
    success_rate,
    success_rate_discrete,
    suggest_flip_pose,
    suggest_poke_pose,
    suggested_pose,
)

# Thresholds and rates used throughout: k_l = 400, k_h = 600, midpoint 500.
KL, KH, SF, SP = 400.0, 600.0, 0.2, 0.8
# sigmoid(-5) and sigmoid(-2.5), by hand: 1 / (1 + e^5), 1 / (1 + e^2.5).
SIG_M5 = 1.0 / (1.0 + math.exp(5.0))
SIG_M25 = 1.0 / (1.0 + math.exp(2.5))


# --------------------------------------------------------------------------- Eq. 5


def test_success_rate_soft_branch_is_flip_rate():
    assert success_rate(100.0, SF, SP, KL, KH) == pytest.approx(SF)
    assert success_rate(399.999, SF, SP, KL, KH) == pytest.approx(SF)


def test_success_rate_rigid_branch_is_poke_rate():
    assert success_rate(600.0, SF, SP, KL, KH) == pytest.approx(SP)
    assert success_rate(1e6, SF, SP, KL, KH) == pytest.approx(SP)
    assert success_rate(math.inf, SF, SP, KL, KH) == pytest.approx(SP)


def test_success_rate_transition_midpoint():
    # |k - mid| = 0 -> kappa = 0.9; f = sigmoid(0) = 0.5; 0.9 * (0.2 + 0.5 * 0.6) = 0.45
    assert success_rate(500.0, SF, SP, KL, KH) == pytest.approx(0.45)


def test_success_rate_transition_quarter_raw_units():
    # raw |450 - 500| = 50 is capped at 0.5 -> kappa = 0.9 + 0.2 * 0.5 = 1.0
    # f = sigmoid(10 * (0.25 - 0.5)) = sigmoid(-2.5)
    expected = 1.0 * (SF + SIG_M25 * (SP - SF))
    assert expected == pytest.approx(0.2455149080)
    assert success_rate(450.0, SF, SP, KL, KH) == pytest.approx(expected)


def test_success_rate_lower_threshold_belongs_to_transition():
    # k = k_l: transition branch, f = sigmoid(-5), kappa = 1.0 (distance 100 capped)
    assert success_rate(KL, SF, SP, KL, KH) == pytest.approx(SF + SIG_M5 * (SP - SF))


def test_success_rate_raw_kappa_below_cap():
    # thresholds 0 and 1: |0.25 - 0.5| = 0.25 < 0.5 -> kappa = 0.9 + 0.2 * 0.25 = 0.95
    expected = 0.95 * (SF + SIG_M25 * (SP - SF))
    assert expected == pytest.approx(0.2332391626)
    assert success_rate(0.25, SF, SP, 0.0, 1.0) == pytest.approx(expected)


def test_success_rate_normalized_kappa_is_unit_free():
    # normalized |u - 0.5| = 0.25 -> kappa = 0.95, the same as the raw form on [0, 1]
    value = success_rate(450.0, SF, SP, KL, KH, kappa_distance="normalized")
    assert value == pytest.approx(0.95 * (SF + SIG_M25 * (SP - SF)))
    # at the thresholds kappa = 1 exactly, so only the sigmoid tail separates the branches
    edge = success_rate(KL, SF, SP, KL, KH, kappa_distance="normalized")
    assert edge == pytest.approx(SF + SIG_M5 * (SP - SF))


def test_success_rate_custom_constants():
    # kappa_base 0.5, kappa_adj 1, cap 0.1: kappa = 0.5 + min(50, 0.1) = 0.6
    # sigma_mod 2, sigma_norm 0.25: f = sigmoid(2 * (0.25 - 0.25)) = 0.5
    value = success_rate(
        450.0,
        SF,
        SP,
        KL,
        KH,
        kappa_base=0.5,
        kappa_adj=1.0,
        kappa_max=0.1,
        sigma_mod=2.0,
        sigma_norm=0.25,
    )
    assert value == pytest.approx(0.6 * (SF + 0.5 * (SP - SF)))


def test_success_rate_vectorized_and_broadcast():
    k = np.array([[100.0], [500.0], [700.0]])  # (3, 1)
    s_flip = np.array([0.2, 0.4])  # (2,)
    s_poke = 0.8
    result = success_rate(k, s_flip, s_poke, KL, KH)
    assert isinstance(result, np.ndarray)
    assert result.shape == (3, 2)
    expected = np.array(
        [[0.2, 0.4], [0.9 * (0.2 + 0.5 * 0.6), 0.9 * (0.4 + 0.5 * 0.4)], [0.8, 0.8]]
    )
    np.testing.assert_allclose(result, expected)
    # element-wise thresholds too
    per_item = success_rate([450.0, 450.0], SF, SP, [400.0, 0.0], [600.0, 1.0])
    np.testing.assert_allclose(per_item, [0.2455149080, SP])


def test_success_rate_scalar_inputs_give_float():
    assert isinstance(success_rate(500.0, SF, SP, KL, KH), float)


def test_success_rate_stays_in_unit_interval_with_table1_constants():
    k = np.linspace(0.0, 1000.0, 2001)[:, None, None]
    rates = np.linspace(0.0, 1.0, 11)
    s = success_rate(k, rates[None, :, None], rates[None, None, :], KL, KH)
    assert s.min() >= 0.0 and s.max() <= 1.0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"k_low": 600.0, "k_high": 600.0}, "k_low must be < k_high"),
        ({"k_low": 700.0, "k_high": 600.0}, "k_low must be < k_high"),
        ({"k_s": math.nan}, "k_s contains NaN"),
        ({"s_flip": math.nan}, "s_flip contains NaN"),
        ({"s_poke": 1.5}, "s_poke must lie in"),
        ({"k_s": -1.0}, "k_s must be >= 0"),
        ({"k_high": math.inf}, "must be finite"),
        ({"sigma_mod": 0.0}, "sigma_mod"),
        ({"kappa_distance": "meters"}, "kappa_distance"),
    ],
)
def test_success_rate_rejects_bad_input(kwargs, message):
    arguments = {"k_s": 500.0, "s_flip": SF, "s_poke": SP, "k_low": KL, "k_high": KH}
    arguments.update(kwargs)
    with pytest.raises(ValueError, match=message):
        success_rate(**arguments)


def test_success_rate_rejects_bad_threshold_in_array():
    with pytest.raises(ValueError, match="k_low=5.0 >= k_high=1.0"):
        success_rate(1.0, SF, SP, [0.0, 5.0], [1.0, 1.0])


# --------------------------------------------------------------------------- discrete variant


def test_discrete_switches_at_midpoint_without_transition():
    result = success_rate_discrete([100.0, 450.0, 499.9, 500.0, 550.0, 700.0], SF, SP, KL, KH)
    np.testing.assert_allclose(result, [SF, SF, SF, SP, SP, SP])
    assert success_rate_discrete(450.0, SF, SP, KL, KH) == SF


def test_discrete_differs_from_continuous_inside_transition():
    assert success_rate_discrete(500.0, SF, SP, KL, KH) != pytest.approx(
        success_rate(500.0, SF, SP, KL, KH)
    )


def test_discrete_validates_like_continuous():
    with pytest.raises(ValueError, match="k_low must be < k_high"):
        success_rate_discrete(500.0, SF, SP, 600.0, 400.0)


# --------------------------------------------------------------------------- Eq. 6


def test_reward_by_hand():
    # 0.5 * exp(-(1 * 0.1 + 2 * 0.2)) - 1 = 0.5 * exp(-0.5) - 1
    expected = 0.5 * math.exp(-0.5) - 1.0
    assert expected == pytest.approx(-0.6967346701)
    assert high_level_reward(0.5, 0.1, 0.2, False, 1.0, 2.0, -1.0) == pytest.approx(expected)
    assert high_level_reward(0.5, 0.1, 0.2, True, 1.0, 2.0, -1.0) == pytest.approx(expected - 1)


def test_reward_extremes():
    assert high_level_reward(1.0, 0.0, 0.0, False, 3.0, 3.0, -1.0) == pytest.approx(0.0)
    assert high_level_reward(0.0, 0.3, 0.3, False, 3.0, 3.0, -1.0) == pytest.approx(-1.0)


def test_reward_vectorized():
    result = high_level_reward(
        np.array([1.0, 1.0, 0.5]),
        np.array([0.0, math.log(2.0), 0.0]),
        0.0,
        np.array([False, False, True]),
        1.0,
        5.0,
        -0.5,
    )
    np.testing.assert_allclose(result, [0.0, -0.5, -1.0])


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((1.2, 0.0, 0.0, False, 1.0, 1.0, -1.0), "s must lie in"),
        ((0.5, -0.1, 0.0, False, 1.0, 1.0, -1.0), "d_ori must be >= 0"),
        ((0.5, 0.0, math.nan, False, 1.0, 1.0, -1.0), "d_pos contains NaN"),
        ((0.5, 0.0, 0.0, 1, 1.0, 1.0, -1.0), "collides must be boolean"),
        ((0.5, 0.0, 0.0, False, -1.0, 1.0, -1.0), "phi1 and phi2"),
        ((0.5, 0.0, 0.0, False, 1.0, 1.0, 1.0), "r_col"),
    ],
)
def test_reward_rejects_bad_input(args, message):
    with pytest.raises(ValueError, match=message):
        high_level_reward(*args)


# --------------------------------------------------------------------------- distances


def test_quaternion_distance_identity_and_quarter_turn():
    identity = np.array([1.0, 0.0, 0.0, 0.0])
    assert quaternion_distance(identity, identity) == pytest.approx(0.0)
    quarter = np.array([math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)])
    assert quaternion_distance(identity, quarter) == pytest.approx(math.pi / 2)
    # half turn about x, (w, x, y, z) order
    assert quaternion_distance(identity, [0.0, 1.0, 0.0, 0.0]) == pytest.approx(math.pi)


def test_quaternion_distance_sign_invariant_and_normalizes():
    q = quaternion_from_yaw(1.0)
    assert quaternion_distance(q, -q) == pytest.approx(0.0, abs=1e-12)
    assert quaternion_distance([2.0, 0.0, 0.0, 0.0], -q) == pytest.approx(1.0)


def test_quaternion_distance_accurate_for_tiny_angles():
    # arccos(|<q1, q2>|) would return 0 here: cos(5e-8) rounds to 1
    assert quaternion_distance([1.0, 0.0, 0.0, 0.0], quaternion_from_yaw(1e-7)) == pytest.approx(
        1e-7, rel=1e-6
    )


def test_quaternion_distance_batched():
    yaws = np.array([0.0, 0.5, math.pi, 1.5 * math.pi])
    d = quaternion_distance(quaternion_from_yaw(yaws), [1.0, 0.0, 0.0, 0.0])
    assert d.shape == (4,)
    np.testing.assert_allclose(d, [0.0, 0.5, math.pi, 0.5 * math.pi])


def test_quaternion_distance_rejects_bad_input():
    with pytest.raises(ValueError, match="zero"):
        quaternion_distance([0.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 4\)"):
        quaternion_distance([1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0])


def test_position_distance():
    assert position_distance([0.0, 0.0, 0.0], [0.3, 0.4, 0.0]) == pytest.approx(0.5)
    np.testing.assert_allclose(position_distance([[0.0, 0.0], [1.0, 1.0]], [0.0, 1.0]), [1, 1])
    with pytest.raises(ValueError, match="last axis"):
        position_distance([0.0, 0.0], [0.0, 0.0, 0.0])


# --------------------------------------------------------------------------- collision


def _box_points(low, high, n=6):
    axes = [np.linspace(lo, hi, n) for lo, hi in zip(low, high, strict=True)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def _environment(wall_x):
    """Floor z = 0 over the bin and a wall (plane x = wall_x, facing -x)."""
    g = np.linspace(-0.2, 0.2, 41)
    fx, fy = np.meshgrid(g, g)
    floor = np.stack([fx.ravel(), fy.ravel(), np.zeros(fx.size)], axis=1)
    wy, wz = np.meshgrid(g, np.linspace(0.0, 0.12, 13))
    wall = np.stack([np.full(wy.size, wall_x), wy.ravel(), wz.ravel()], axis=1)
    points = np.concatenate([floor, wall])
    labels = np.concatenate(
        [np.full(len(floor), ENV_LABEL_PLANE), np.full(len(wall), ENV_LABEL_WALL)]
    )
    return points, labels


BOX = _box_points((0.0, 0.0, 0.0), (0.1, 0.1, 0.05))


def test_object_resting_on_floor_and_touching_wall_does_not_collide():
    env, labels = _environment(wall_x=0.1)
    assert not intersects_environment(BOX, env, labels)


def test_object_through_wall_collides():
    env, labels = _environment(wall_x=0.08)  # 2 cm inside the box
    assert intersects_environment(BOX, env, labels)


def test_object_below_floor_collides():
    env, labels = _environment(wall_x=0.19)
    assert intersects_environment(BOX - [0.0, 0.0, 0.01], env, labels)
    # within the tolerance it is contact, not intersection
    assert not intersects_environment(BOX - [0.0, 0.0, 0.003], env, labels)


def test_floor_height_given_explicitly():
    env, labels = _environment(wall_x=0.19)
    wall_only = labels == ENV_LABEL_WALL
    assert intersects_environment(BOX, env[wall_only], labels[wall_only], floor_z=0.02)
    with pytest.raises(ValueError, match="plane_label"):
        intersects_environment(BOX, env[wall_only], labels[wall_only])


def test_flat_object_gets_floor_test_only():
    env, labels = _environment(wall_x=0.05)
    flat = BOX[BOX[:, 2] == 0.0]  # coplanar: no volume
    assert not intersects_environment(flat, env, labels)
    assert intersects_environment(flat - [0.0, 0.0, 0.02], env, labels)


def test_collision_rejects_bad_shapes():
    env, labels = _environment(wall_x=0.1)
    with pytest.raises(ValueError, match=r"object_points must have shape \(M, 3\)"):
        intersects_environment(BOX[:, :2], env, labels)
    with pytest.raises(ValueError, match="env_labels"):
        intersects_environment(BOX, env, labels[:-1])


# --------------------------------------------------------------------------- suggested pose

# A square bin: panels 0.25 m from the centre, facing inward.
PANELS = [
    Panel(centre=(0.25, 0.0), normal=(-1.0, 0.0), half_length=0.25),
    Panel(centre=(0.0, 0.25), normal=(0.0, -1.0), half_length=0.25),
    Panel(centre=(-0.25, 0.0), normal=(1.0, 0.0), half_length=0.25),
    Panel(centre=(0.0, -0.25), normal=(0.0, 1.0), half_length=0.25),
]


def test_flip_pose_against_nearest_panel():
    pose = suggest_flip_pose((0.1, 0.05), PANELS, half_depth=0.03)
    assert pose.panel_index == 0  # 0.15 m from +x, 0.2 m from +y
    assert (pose.x, pose.y) == pytest.approx((0.22, 0.05))
    # tangent of normal (-1, 0) is (0, -1): yaw -pi/2, wrapped
    assert pose.yaw == pytest.approx(1.5 * math.pi)


def test_flip_pose_yaw_closest_to_initial():
    assert suggest_flip_pose((0.1, 0.05), PANELS, 0.03, initial_yaw=1.5).yaw == pytest.approx(
        0.5 * math.pi
    )
    pose = suggest_flip_pose((-0.05, -0.15), PANELS, 0.03, initial_yaw=3.0)
    assert pose.panel_index == 3
    assert (pose.x, pose.y) == pytest.approx((-0.05, -0.22))
    assert pose.yaw == pytest.approx(math.pi)  # tangent (-1, 0); pi is closer to 3.0 than 0


def test_flip_pose_clamped_to_panel_extent():
    short = [Panel(centre=(0.25, 0.0), normal=(-1.0, 0.0), half_length=0.1)]
    pose = suggest_flip_pose((0.1, 0.3), short, half_depth=0.03, half_width=0.02)
    assert (pose.x, pose.y) == pytest.approx((0.22, 0.08))


def test_flip_pose_rotated_panel():
    s = math.sqrt(0.5)
    corner = [Panel(centre=(0.2, 0.2), normal=(-s, -s), half_length=0.1)]
    pose = suggest_flip_pose((0.1, 0.1), corner, half_depth=0.03)
    assert (pose.x, pose.y) == pytest.approx((0.2 - 0.03 * s, 0.2 - 0.03 * s))
    assert pose.yaw == pytest.approx(1.75 * math.pi)


def test_flip_pose_tie_takes_first_panel():
    assert suggest_flip_pose((0.0, 0.0), PANELS, 0.03).panel_index == 0


def test_poke_pose_is_initial_position():
    pose = suggest_poke_pose((0.07, -0.12), initial_yaw=-0.5 * math.pi)
    assert (pose.x, pose.y, pose.panel_index) == pytest.approx((0.07, -0.12, None))
    assert pose.yaw == pytest.approx(1.5 * math.pi)
    np.testing.assert_allclose(pose.quaternion, quaternion_from_yaw(1.5 * math.pi))


def test_suggested_pose_dispatch():
    assert suggested_pose("poke", (0.1, 0.05), 0.3, PANELS, 0.03).panel_index is None
    assert suggested_pose("flip", (0.1, 0.05), 0.3, PANELS, 0.03).panel_index == 0
    with pytest.raises(ValueError, match="'push'"):
        suggested_pose("push", (0.1, 0.05), 0.3, PANELS, 0.03)


def test_panel_and_flip_validation():
    with pytest.raises(ValueError, match="unit"):
        Panel(centre=(0.0, 0.0), normal=(2.0, 0.0), half_length=0.1)
    with pytest.raises(ValueError, match="half_length"):
        Panel(centre=(0.0, 0.0), normal=(1.0, 0.0), half_length=0.0)
    with pytest.raises(ValueError, match="panels is empty"):
        suggest_flip_pose((0.0, 0.0), [], 0.03)
    with pytest.raises(ValueError, match="initial_xy"):
        suggest_flip_pose((0.0, math.nan), PANELS, 0.03)
