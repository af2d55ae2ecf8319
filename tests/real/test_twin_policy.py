"""The policy that searches a twin staged from the observation alone."""

import json

import numpy as np
import pytest

try:
    import open3d  # noqa: F401
except ImportError as exc:  # the wheel, or the libusb-1.0 it links, is missing
    pytest.skip(f"open3d is not importable here: {exc}", allow_module_level=True)

from sadem.core.geometry import mat_to_quat, quaternion_distance
from sadem.envs.manipulate import ManipulateEnv
from sadem.evaluation.rollout import run_episode
from sadem.policies import EpisodicPolicy
from sadem.policies.scripted import ScriptedPolicy
from sadem.real.localization import symmetries
from sadem.real.twin_policy import TwinPolicy, k_s_from_softness, target_from_flow
from sadem.sim.stiffness import softness

POINTS = 128  # the shipped agents' clouds: the sparser case for ICP


@pytest.fixture(scope="module")
def env():
    env = ManipulateEnv(
        "single",
        layout="fixed",
        observe_stiffness=True,
        n_object_points=POINTS,
        n_env_points=POINTS,
    )
    yield env
    env.close()


def small_twin(**kwargs) -> TwinPolicy:
    return TwinPolicy("single", n_object_points=POINTS, n_env_points=POINTS, **kwargs)


def test_softness_and_goal_flow_give_back_the_stiffness_and_the_target(env):
    for k_s in (40.0, 93.0, 160.0, np.inf):
        assert k_s_from_softness(np.float32(softness(k_s))) == pytest.approx(k_s, rel=1e-5)
    for bad in (1.0, -0.1):
        with pytest.raises(
            ValueError, match=f"softness is in \\[0, 1\\) \\(0: rigid\\), got {bad}"
        ):
            k_s_from_softness(bad)
    obs, _ = env.reset(seed=2_000_001)
    target = target_from_flow(obs["object_points"], obs["goal_flow"], env._current_pose())
    np.testing.assert_allclose(target.pos, env.target.pos, atol=1e-5)
    assert quaternion_distance(target.quat, env.target.quat) < 1e-4


def test_it_finds_the_size_and_the_pose_from_the_cloud(env):
    policy = small_twin(search_steps=0)
    rotations = symmetries(env.objects[0])
    for seed, scale in ((2_000_000, 0.95), (2_000_001, 1.0), (2_000_002, 1.05)):
        obs, _ = env.reset(seed=seed, options={"scale": scale})
        policy.reset()
        policy.stage(obs, 0)
        found, truth = policy.located, env._current_pose()
        assert (found.obj.name, found.scale) == ("box", scale)
        assert np.linalg.norm(found.pose.pos - truth.pos) < 0.5e-3
        turn = min(
            quaternion_distance(mat_to_quat(found.pose.rot @ r), truth.quat) for r in rotations
        )
        assert turn < np.radians(1.0)
    policy.close()


def test_it_never_touches_the_env_and_searches_only_its_first_steps(env):
    policy = small_twin(floors=1, candidates=1, search_steps=1)
    assert isinstance(policy, EpisodicPolicy)
    obs, info = env.reset(seed=2_000_003)
    before = env.snapshot()
    policy.reset()
    action = policy.act(obs)
    np.testing.assert_array_equal(env.snapshot().physics, before.physics)
    assert (env.mass, env.floor_friction) == (info["mass"], info["floor_friction"])
    assert env.action_space.contains(action)
    searched = policy._search.rollouts
    assert searched >= 2  # the scripted action and one candidate, on one floor
    obs, *_ = env.step(action)
    np.testing.assert_array_equal(policy.act(obs), ScriptedPolicy().act(obs))
    assert policy._search.rollouts == searched  # past search_steps: no search
    first = policy.located
    run_episode(env, policy, 2_000_004)  # resets the policy: located and searched anew
    assert policy.located is not first and policy._search.rollouts >= 2
    policy.close()


def test_bad_observations_and_settings_are_refused(env):
    policy = small_twin()
    obs, _ = env.reset(seed=2_000_000)
    no_softness = {k: v for k, v in obs.items() if k != "softness"}
    with pytest.raises(ValueError, match="'softness' key"):
        policy.act(no_softness)
    broken = dict(obs, object_points=np.where(np.arange(POINTS)[:, None] == 3, np.nan, 0.0))
    with pytest.raises(ValueError, match="object points or normals hold NaN"):
        policy.stage(broken, 0)
    policy.close()
    with pytest.raises(ValueError, match="floors must be >= 1, got 0"):
        small_twin(floors=0)
    with pytest.raises(ValueError, match=r"pose_error holds standard deviations"):
        small_twin(pose_error=(-1.0, 0.0))


def test_eval_low_runs_the_twin_and_checks_its_flags(capsys):
    from sadem.cli import main

    argv = ["eval", "low", "--baseline", "twin", "--objects", "single", "--episodes", "1"]
    assert main([*argv, "--json", "--floors", "1", "--seed", "2000002"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert (result["policy"], result["layout"], result["floors"]) == ("twin", "fixed", 1)
    assert main([*argv, "--layout", "random"]) != 0
    assert "it takes --layout fixed, got --layout random" in capsys.readouterr().err
    assert main([*argv, "--floors", "0"]) != 0
    assert "give --floors >= 1" in capsys.readouterr().err


def test_real_run_takes_one_low_level_policy(capsys):
    from sadem.cli import main

    assert main(["real", "run", "--scripted", "--twin-search", "--episodes", "1"]) != 0
    assert "give one of --checkpoint, --scripted and --twin-search" in capsys.readouterr().err


@pytest.mark.slow
def test_the_twin_search_saves_scenes_the_scripted_strategies_lose(env):
    """Held-out scenes (two soft pokes, a rigid flip) where the scripted strategies fail
    and the search, seeing only the observation, found a way in an evaluation; with this
    seed's candidates it saves one of the three (the scripted strategies none)."""
    policy = small_twin(seed=2_000_000)
    saved = 0
    for seed in (2_000_030, 2_000_054, 2_000_089):
        assert not run_episode(env, ScriptedPolicy(), seed).info["is_success"]
        saved += run_episode(env, policy, seed).info["is_success"]
    policy.close()
    assert saved >= 1
