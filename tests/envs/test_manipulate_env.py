import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from scipy.spatial.transform import Rotation

import sadem  # noqa: F401  (registers the envs)
from sadem.envs.manipulate import ManipulateEnv
from sadem.envs.registration import ENV_IDS
from sadem.policies.scripted import poke_action
from sadem.sim.objects import OBJECT_SETS


def small_env(**kwargs) -> ManipulateEnv:
    kwargs.setdefault("n_object_points", 64)
    kwargs.setdefault("n_env_points", 64)
    return gym.make("sadem/Manipulate-v0", **kwargs).unwrapped


SMALL_KWARGS = {"sadem/Manipulate-v0": {"n_object_points": 64, "n_env_points": 64}}


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_registered_ids_pass_the_env_checker(env_id):
    env = gym.make(env_id, **SMALL_KWARGS.get(env_id, {})).unwrapped
    check_env(env, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("objects", ["single", "cuboid", "cylinder", "train", "unseen"])
def test_every_object_set_resets_and_steps(objects):
    env = small_env(objects=objects, layout="random")
    for seed in range(3):
        obs, info = env.reset(seed=seed)
        assert env.observation_space.contains(obs)
        assert info["object"] in OBJECT_SETS[objects]
        assert not info["is_success"]
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
        lost = 1 + env.task.max_steps - 1 if info["out_of_bounds"] else 1
        assert reward == pytest.approx(-info["distance"] * lost)
        assert np.isfinite(reward)
    env.close()


def test_an_object_out_of_the_bin_ends_the_episode_at_the_cost_of_the_steps_left():
    env = small_env()
    env.reset(seed=0)
    env.step(np.r_[0, 0.0, 0.0, -1.0])
    pos, quat = env._scene.object_pose()
    env._scene.set_object_pose(np.array([0.45, pos[1], 0.1]), quat)
    _, reward, terminated, truncated, info = env.step(np.r_[0, 0.0, 0.0, -1.0])
    assert info["out_of_bounds"] and terminated and not truncated and not info["is_success"]
    assert info["steps"] == 2
    assert reward == pytest.approx(-info["distance"] * (1 + env.task.max_steps - 2))
    env.close()


def test_initial_pose_is_non_graspable_and_target_is_upright():
    env = small_env(objects="train")
    for seed in range(10):
        env.reset(seed=seed)
        assert abs(env.initial.rot[2, 2]) < np.cos(np.deg2rad(20))
        assert env.target.rot[2, 2] > 0.999
        assert np.abs(env.target.pos[:2]).max() <= 0.2 + 1e-9
    env.close()


def test_same_seed_and_actions_give_the_same_observations():
    def rollout():
        env = small_env(stiffness="mixed", action_type="mixed", layout="random")
        obs, _ = env.reset(seed=123)
        out = [obs]
        rng = np.random.default_rng(0)
        for _ in range(3):
            action = np.r_[rng.integers(64), rng.normal(size=3)]
            obs, *_ = env.step(action)
            out.append(obs)
        env.close()
        return out

    for a, b in zip(rollout(), rollout(), strict=True):
        for key in a:
            np.testing.assert_array_equal(a[key], b[key])


def test_info_carries_the_task_description():
    env = small_env(stiffness="soft", action_type="flip")
    _, info = env.reset(seed=0)
    assert info["stiffness"] == "soft" and info["action_type"] == "flip"
    assert 100.0 <= info["k_s"] <= 1000.0
    _, info = env.reset(seed=0, options={"stiffness": "rigid", "action_type": "poke"})
    assert info["k_s"] == np.inf and info["action_type"] == "poke"
    drawn = []
    for seed in range(3):
        _, info = env.reset(seed=seed)
        assert 0.75 <= info["floor_friction"] <= 1.0
        nominal = env.unwrapped._scene.nominal_mass
        assert 0.8 * nominal - 1e-9 <= info["mass"] <= 1.2 * nominal + 1e-9
        _, _, _, _, after = env.step(np.r_[0.0, 0.0, 0.0, -1.0])
        assert (after["mass"], after["floor_friction"]) == (info["mass"], info["floor_friction"])
        drawn.append(info["floor_friction"])
    assert len(set(drawn)) == 3  # drawn per episode
    env.close()


def test_episodes_end_within_ten_steps():
    env = small_env()
    env.reset(seed=5)
    steps = 0
    terminated = truncated = False
    while not (terminated or truncated):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        steps += 1
    assert steps <= 10
    env.close()


@pytest.mark.parametrize(
    "action, match",
    [
        (np.array([64.0, 1.0, 0.0, 0.0]), "out of range"),
        (np.array([-3.0, 1.0, 0.0, 0.0]), "out of range"),
        (np.array([0.0, np.nan, 0.0, 0.0]), "finite"),
        (np.array([0.0, np.inf, 0.0, 0.0]), "finite"),
        (np.array([0.0, 0.0, 0.0, 0.0]), "non-zero"),
        (np.array([0.0, 1.0, 0.0]), "4 entries"),
    ],
)
def test_bad_actions_get_clear_errors(action, match):
    env = small_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(action)
    env.close()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"objects": "teapot"}, "teapot"),
        ({"stiffness": "squishy"}, "squishy"),
        ({"action_type": "throw"}, "throw"),
        ({"layout": "circle"}, "circle"),
    ],
)
def test_bad_arguments_get_clear_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        small_env(**kwargs)


def test_reset_options_are_checked():
    env = small_env()
    with pytest.raises(ValueError, match="mug"):
        env.reset(seed=0, options={"object": "mug"})
    with pytest.raises(ValueError, match="colour"):
        env.reset(seed=0, options={"colour": "red"})
    with pytest.raises(ValueError, match="-5"):
        env.reset(seed=0, options={"stiffness": "soft", "k_s": -5.0})
    with pytest.raises(ValueError, match="target"):
        env.reset(seed=0, options={"target": (0.0, np.nan, 0.0)})
    env.close()


def test_user_mesh_works_like_a_catalog_object(tmp_path):
    import trimesh

    from sadem.sim.objects import from_mesh

    path = tmp_path / "slab.stl"
    trimesh.creation.box(extents=[0.15, 0.06, 0.09]).export(path)
    env = small_env(objects=[from_mesh(path, name="slab", size=0.15)])
    obs, info = env.reset(seed=0)
    assert info["object"] == "slab"
    env.step(env.action_space.sample())
    env.close()


def test_rgb_array_rendering():
    env = small_env(render_mode="rgb_array")
    env.reset(seed=0)
    try:
        frame = env.render()
    except RuntimeError as exc:
        pytest.skip(f"no OpenGL here: {exc}")
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8
    assert frame.std() > 5  # not a blank image
    env.close()


@pytest.mark.parametrize("adhesive", [False, True])
def test_the_gripper_returns_to_its_reset_pose_unless_adhesive(adhesive):
    env = small_env(adhesive=adhesive)
    obs, _ = env.reset(seed=0)
    _, _, _, _, info = env.step(poke_action(obs))
    assert not info["blocked"]
    scene = env._scene
    at_reset = np.allclose(scene.data.qpos[scene.gripper_qpos], scene.cfg.reset_position, atol=1e-3)
    assert at_reset != adhesive
    env.close()


def test_info_says_whether_the_object_stands_upright():
    env = small_env(stiffness="rigid", action_type="poke")
    seen = []
    for seed in range(2):
        obs, info = env.reset(seed=seed)
        assert not info["upright"]  # initial poses are non-graspable
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(poke_action(obs))
            done = terminated or truncated
            z_up = env._current_pose().rot[2, 2] >= np.cos(np.deg2rad(20))
            assert info["upright"] == z_up
            assert info["upright"] or not info["is_success"]
            seen.append(info["upright"])
    assert any(seen)  # the scripted poke stands the rigid box up
    env.close()


@pytest.mark.parametrize("adhesive", [False, True])
def test_restoring_a_snapshot_replays_the_same_steps(adhesive):
    env = small_env(stiffness="soft", action_type="poke", adhesive=adhesive)
    obs, _ = env.reset(seed=3)
    start, *_ = env.step(poke_action(obs))  # mid-episode: the gripper matters when adhesive
    snapshot = env.snapshot()

    def two_steps():
        obs, *_ = env.step(poke_action(start))
        return env.step(poke_action(obs))

    first = two_steps()
    env.restore(snapshot)
    again = two_steps()
    for key in first[0]:
        np.testing.assert_array_equal(first[0][key], again[0][key])
    assert first[1:] == again[1:]

    env.restore(snapshot)
    other = env.step(np.r_[0, 0.0, 0.0, 1.0])
    assert other[4]["steps"] == snapshot.steps + 1
    assert not np.array_equal(other[0]["object_points"], first[0]["object_points"])

    env.reset(seed=4)
    with pytest.raises(ValueError, match="snapshot is from episode 1"):
        env.restore(snapshot)
    env.close()


def test_a_snapshot_replays_on_another_floor_and_its_own_floor_replays_exactly():
    env = small_env(stiffness="rigid", action_type="poke")
    obs, info = env.reset(seed=3)
    snapshot = env.snapshot()
    first = env.step(poke_action(obs))

    env.restore(snapshot)
    env.set_floor_friction(info["floor_friction"])  # the same floor: the same step
    again = env.step(poke_action(obs))
    np.testing.assert_array_equal(first[0]["object_points"], again[0]["object_points"])

    env.restore(snapshot)
    env.set_floor_friction(0.2)  # a slippery floor: the poke slides the box instead
    slid = env.step(poke_action(obs))
    assert slid[4]["floor_friction"] == 0.2
    assert not np.array_equal(slid[0]["object_points"], first[0]["object_points"])
    env.restore(snapshot)
    assert env.step(poke_action(obs))[4]["floor_friction"] == 0.2  # restore keeps it
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="floor_friction must be finite and > 0"):
            env.set_floor_friction(bad)
    _, redrawn = env.reset(seed=3)
    assert redrawn["floor_friction"] == info["floor_friction"]
    env.close()


def test_a_snapshot_replays_with_another_mass_and_its_own_mass_replays_exactly():
    env = small_env(stiffness="rigid", action_type="poke")
    obs, info = env.reset(seed=3)
    assert env.mass == info["mass"] and 0.8 <= env.mass / env.nominal_mass <= 1.2
    snapshot = env.snapshot()
    first = env.step(poke_action(obs))

    env.restore(snapshot)
    env.set_mass(info["mass"])  # the same mass: the same step
    again = env.step(poke_action(obs))
    np.testing.assert_array_equal(first[0]["object_points"], again[0]["object_points"])

    env.restore(snapshot)
    env.set_mass(5.0 * info["mass"])
    assert env.snapshot().steps == snapshot.steps  # the state is kept
    heavy = env.step(poke_action(obs))
    assert heavy[4]["mass"] == pytest.approx(5.0 * info["mass"])
    assert heavy[4]["floor_friction"] == info["floor_friction"]
    assert not np.array_equal(heavy[0]["object_points"], first[0]["object_points"])
    for bad in (0.0, -1.0, float("inf")):
        with pytest.raises(ValueError, match="mass must be finite and > 0"):
            env.set_mass(bad)
    _, redrawn = env.reset(seed=3)
    assert redrawn["mass"] == info["mass"]
    env.close()


def test_set_mass_renormalizes_compliant_contacts_to_the_new_mass():
    env = small_env(stiffness="soft", action_type="poke", soft_model="contact")
    env.reset(seed=3)
    springs = env._scene.model.pair_solref.copy()
    env.set_mass(2.0 * env.mass)
    assert not np.array_equal(env._scene.model.pair_solref, springs)
    env.set_mass(env.mass / 2.0)
    np.testing.assert_allclose(env._scene.model.pair_solref, springs, rtol=1e-12)
    env.close()


def test_shift_object_moves_the_object_and_keeps_the_observation():
    env = small_env(stiffness="rigid", action_type="poke")
    obs, _ = env.reset(seed=3)
    snapshot = env.snapshot()
    first = env.step(poke_action(obs))
    env.restore(snapshot)
    env.shift_object(np.zeros(2), 0.0)  # no error: the state as it was
    np.testing.assert_array_equal(env.snapshot().physics, snapshot.physics)
    pos, quat = env._scene.object_pose()
    env.shift_object(np.array([0.01, -0.02]), np.pi / 2)
    moved, turned = env._scene.object_pose()
    np.testing.assert_allclose(moved, pos + [0.01, -0.02, 0.0], atol=1e-12)
    yaw = (
        Rotation.from_quat(turned, scalar_first=True)
        * Rotation.from_quat(quat, scalar_first=True).inv()
    )
    np.testing.assert_allclose(yaw.as_rotvec(), [0.0, 0.0, np.pi / 2], atol=1e-9)
    np.testing.assert_array_equal(env.snapshot().obs_points, snapshot.obs_points)
    shifted = env.step(poke_action(obs))  # pushes where the observation said
    assert not np.array_equal(shifted[0]["object_points"], first[0]["object_points"])
    for offset, angle in (([0.0, 0.0, 0.0], 0.0), ([np.nan, 0.0], 0.0), ([0.0, 0.0], np.inf)):
        with pytest.raises(ValueError, match="shift_object takes a horizontal offset"):
            env.shift_object(np.array(offset), angle)
    env.close()


def test_the_human_viewer_says_clearly_when_there_is_no_display(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    env = small_env(render_mode="human")
    with pytest.raises(RuntimeError, match="render_mode='human' needs a display"):
        env.reset(seed=0)
    env.close()


def test_a_renderer_left_open_exits_quietly(tmp_path):
    import subprocess
    import sys

    script = tmp_path / "leave_open.py"
    script.write_text(
        "import gymnasium as gym, sadem\n"
        "env = gym.make('sadem/Manipulate-v0', render_mode='rgb_array', n_object_points=32,"
        " n_env_points=32)\n"
        "env.reset(seed=0)\n"
        "env.render()\n"  # no env.close(): the interpreter's exit closes it
    )
    done = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=120
    )
    if "rendering needs OpenGL" in done.stderr:
        pytest.skip("no OpenGL on this machine")
    assert done.returncode == 0 and "Error" not in done.stderr, done.stderr


def test_a_twin_reset_to_an_episode_s_state_continues_it():
    """``scale``, ``pose``, ``target`` and ``set_observation`` stage another env's scene:
    with its mass and floor, the same push then does the same thing there."""
    real = small_env(stiffness="rigid", action_type="poke", layout="fixed")
    twin = small_env(stiffness="rigid", action_type="poke", layout="fixed")
    obs, info = real.reset(seed=5, options={"scale": 1.05})
    pose = real._current_pose()
    twin.reset(
        seed=0,
        options={"stiffness": "rigid", "scale": 1.05, "pose": pose, "target": real.target},
    )
    twin.set_mass(info["mass"])
    twin.set_floor_friction(info["floor_friction"])
    twin.set_observation(obs["object_points"], obs["object_normals"], steps=0)
    action = poke_action(obs)
    *_, real_info = real.step(action)
    *_, twin_info = twin.step(action)
    assert abs(twin_info["distance"] - real_info["distance"]) < 0.005
    np.testing.assert_allclose(twin._current_pose().pos, real._current_pose().pos, atol=0.005)

    twin.set_observation(obs["object_points"], obs["object_normals"], steps=twin.task.max_steps - 1)
    *_, terminated, truncated, _ = twin.step(action)
    assert truncated or terminated  # the last step of the episode
    points = obs["object_points"]
    with pytest.raises(ValueError, match=r"shape \(64, 3\), got \(63, 3\)"):
        twin.set_observation(points[:63], obs["object_normals"][:63], steps=0)
    with pytest.raises(ValueError, match="NaN or inf"):
        twin.set_observation(np.full_like(points, np.nan), obs["object_normals"], steps=0)
    with pytest.raises(ValueError, match=r"steps taken must be in \[0, 9\]"):
        twin.set_observation(points, obs["object_normals"], steps=10)
    episode = twin.sampler.stage(
        twin._cache, np.random.default_rng(0), {}, twin.task, twin.primitive
    )
    with pytest.raises(ValueError, match=r"\['pose', 'scale'\] cannot change a given episode"):
        twin.reset(seed=0, options={"episode": episode, "pose": pose, "scale": 1.0})
    real.close()
    twin.close()
