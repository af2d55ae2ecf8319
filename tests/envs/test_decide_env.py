"""sadem/Decide-v0: the high-level decision env contract and its Eq. 5-6 reward."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sadem  # noqa: F401  (registers the ids)
from sadem.core.geometry import quat_to_mat, yaw_of
from sadem.envs.decide import DecideEnv, decode_action, plane_subset
from sadem.reward.success_map import SuccessMap, SuccessMapMeta
from sadem.sim.probing import dent_depths
from sadem.tasks.decide import high_level_reward


def small_env(**kwargs) -> DecideEnv:
    kwargs.setdefault("n_env_points", 64)
    kwargs.setdefault("n_grasp_points", 32)
    kwargs.setdefault("maps", {})
    return gym.make("sadem/Decide-v0", **kwargs).unwrapped


@pytest.fixture(scope="module")
def env():
    return small_env()


def oracle_action(env: DecideEnv, obs: dict, action_type: str) -> np.ndarray:
    """The plane point nearest the suggested pose of ``action_type``, upright, its yaw."""
    suggested = env.suggested(action_type)
    plane = plane_subset(obs["env_points"], obs["env_labels"])
    index = int(np.argmin(np.linalg.norm(plane[:, :2] - suggested.pos[:2], axis=1)))
    yaw = float(np.mod(yaw_of(quat_to_mat(suggested.quat)), 2 * math.pi))
    return np.array([index, 0.0, 0.0, yaw, -1.0 if action_type == "poke" else 1.0])


def test_check_env_is_clean():
    check_env(small_env(), skip_render_check=True)


def test_observation_contract(env):
    obs, info = env.reset(seed=0)
    n_p, n_e = env.n_plane_points, env.n_env_points
    assert obs["env_points"].shape == (n_e, 3)
    np.testing.assert_array_equal(obs["env_labels"][:n_p], 0.0)
    np.testing.assert_array_equal(obs["env_labels"][n_p:], 1.0)
    np.testing.assert_array_equal(
        plane_subset(obs["env_points"], obs["env_labels"]), obs["env_points"][:n_p]
    )
    assert np.all(obs["env_points"][:n_p, 2] == 0.0)
    assert obs["contact_clouds"].shape == (env.probe_cfg.n_presses, env.probe_cfg.n_points, 3)
    assert obs["contact_forces"].shape == (env.probe_cfg.n_presses,)
    assert obs["grasp_points"].shape == (32, 3) and obs["grasp_labels"].shape == (32,)
    assert set(np.unique(obs["grasp_labels"])) <= {0.0, 1.0}
    assert env.action_space.shape == (5,)
    assert env.action_space.high[0] == n_p - 1
    assert info["map_origin"] == "dict"


def test_contact_clouds_show_stiffness(env):
    obs_rigid, _ = env.reset(seed=1, options={"stiffness": "rigid"})
    # The softest k_s drawn dents it by millimetres, a rigid one by sensor noise only.
    obs_soft, _ = env.reset(seed=1, options={"stiffness": "soft", "k_s": 100.0})
    rigid = dent_depths(obs_rigid["contact_clouds"])
    assert np.all(np.abs(rigid) < 0.003)
    assert np.all(dent_depths(obs_soft["contact_clouds"]) > rigid.max() + 0.002)


def test_one_decision_per_episode(env):
    env.reset(seed=2)
    _, _, terminated, truncated, _ = env.step(env.action_space.sample())
    assert terminated and not truncated
    with pytest.raises(RuntimeError, match="one decision per episode"):
        env.step(env.action_space.sample())


def test_reward_is_eq6_of_the_reported_components(env):
    env.reset(seed=3)
    _, reward, _, _, info = env.step(env.action_space.sample())
    cfg = env.reward_cfg
    expected = high_level_reward(
        info["S"],
        info["D_ori"],
        info["D_pos"],
        np.bool_(info["collides"]),
        cfg.phi1,
        cfg.phi2,
        cfg.r_col,
    )
    assert reward == pytest.approx(expected)
    assert info["map_source"] == {"flip": "analytic", "poke": "analytic"}
    assert -2.0 <= reward <= 0.0


def test_stiffness_decides_the_better_strategy(env):
    # Rigid: Eq. 5 takes the poke map; soft (k_s < k_low): the flip map. With the
    # analytic maps, poke works away from the edge and flip near it, so for an object
    # starting near the centre the oracle of the right strategy must score higher.
    compared = 0
    for stiffness, better in (("rigid", "poke"), ("soft", "flip")):
        for seed in range(8):
            rewards, suggested, collided = {}, {}, False
            for action_type in ("poke", "flip"):
                # A soft k_s below Eq. 5's k_low (200 N/m): the flip map alone.
                options = {"stiffness": stiffness} | ({"k_s": 150.0} if stiffness == "soft" else {})
                obs, info = env.reset(seed=seed, options=options)
                _, rewards[action_type], _, _, info = env.step(oracle_action(env, obs, action_type))
                assert info["D_ori"] == pytest.approx(0.0, abs=1e-6)
                assert info["S"] == pytest.approx(info["S_" + better])
                suggested[action_type] = info["suggested_pos"]
                collided |= info["collides"]
            # The nearest of the sparse plane points can put a flip plan into the panel.
            if np.abs(suggested["poke"][:2]).max() < 0.1 and not collided:
                worse = "flip" if better == "poke" else "poke"
                assert rewards[better] > rewards[worse], (stiffness, seed, rewards)
                compared += 1
    assert compared >= 3


def test_planned_pose_rests_on_the_floor_and_tilts_are_penalized(env):
    obs, _ = env.reset(seed=4)
    action = oracle_action(env, obs, "poke")
    _, upright_reward, _, _, upright = env.step(action)
    env.reset(seed=4)
    tilted = action.copy()
    tilted[1] = math.pi / 2
    _, tilted_reward, _, _, info = env.step(tilted)
    assert info["D_ori"] == pytest.approx(math.pi / 2, abs=1e-6)
    assert tilted_reward < upright_reward
    # Each plan's z is its rest height: 9 cm box standing, 7 cm lying on its side.
    assert upright["planned_pos"][2] > info["planned_pos"][2]


def test_a_plan_through_a_panel_collides(env):
    obs, _ = env.reset(seed=5)
    plane = obs["env_points"][: env.n_plane_points]
    index = int(np.argmax(plane[:, 0]))  # the plane point nearest the +x panel
    _, reward, _, _, info = env.step(np.array([index, 0.0, 0.0, 0.0, 1.0]))
    assert info["collides"] and info["R_col"] == env.reward_cfg.r_col
    assert reward < -1.0


def test_measured_maps_are_used_and_picked_by_stiffness():
    grid_shape = SuccessMapMeta("box", "poke", math.inf, "test", 0, trials=2).grid.shape

    def make(strategy: str, stiffness: float, successes: int) -> SuccessMap:
        meta = SuccessMapMeta("box", strategy, stiffness, "test", 0, trials=2)
        return SuccessMap(meta, np.full(grid_shape, successes, dtype=np.int64))

    maps = {
        "a": make("poke", math.inf, 2),
        "b": make("poke", 80.0, 0),
        "c": make("flip", math.inf, 1),
        "d": make("flip", 80.0, 2),
    }
    env = small_env(maps=maps)
    env.reset(seed=0, options={"stiffness": "rigid"})
    _, _, _, _, info = env.step(env.action_space.sample())
    assert (info["S_poke"], info["S_flip"], info["S"]) == pytest.approx((1.0, 0.5, 1.0))
    assert info["map_source"] == {"flip": "measured", "poke": "measured"}
    env.reset(seed=0, options={"stiffness": "soft", "k_s": 100.0})
    _, _, _, _, info = env.step(env.action_space.sample())
    assert (info["S_poke"], info["S_flip"], info["S"]) == pytest.approx((0.0, 1.0, 1.0))


def test_decode_action():
    index, rot, action_type = decode_action(np.array([3.4, 0.0, 0.0, math.pi / 2, 0.0]))
    assert index == 3 and action_type == "poke"
    np.testing.assert_allclose(rot, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    assert decode_action(np.array([0, 0, 0, 0, 0.1]))[2] == "flip"


@pytest.mark.parametrize(
    "action, match",
    [
        (np.zeros(4), "5 entries"),
        (np.array([np.nan, 0, 0, 0, 0]), "finite"),
        (np.array([1e6, 0, 0, 0, 0]), "plane-point index"),
        (np.array([0, -1.0, 0, 0, 0]), "Euler angles"),
        (np.array([0, 0, 0, 7.0, 0]), "Euler angles"),
        (np.array([0, 0, 0, 0, 2.0]), "action type"),
    ],
)
def test_bad_actions_get_clear_errors(env, action, match):
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(action)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"stiffness": "squishy"}, "stiffness"),
        ({"layout": "maze"}, "layout"),
        ({"maps": 3}, "maps must be"),
        ({"n_env_points": 1}, "n_env_points"),
    ],
)
def test_bad_arguments_get_clear_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        small_env(**kwargs)


def test_bad_reset_options_get_clear_errors(env):
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(seed=0, options={"target": (0, 0, 0)})
    with pytest.raises(ValueError, match="k_s"):
        env.reset(seed=0, options={"stiffness": "soft", "k_s": -5.0})
