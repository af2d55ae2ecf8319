"""The ``flex`` soft model: a deformable box that settles, whose fit pose follows the
vertices, whose fingertip stiffness is the episode's k_s, and that leaves rigid objects
and every other object alone."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import sadem  # noqa: F401  (registers the envs)
from sadem.core.geometry import mat_to_quat, quat_to_mat, quaternion_distance
from sadem.envs.episode import Randomization
from sadem.evaluation.physics_check import check_physics
from sadem.sim.flex import FLEX_OBJECTS, FlexScene, fit_pose, lying_rotation
from sadem.sim.objects import get_object
from sadem.sim.scene import Scene, SceneConfig, sample_layout

FLEX = SceneConfig(soft_model="flex")


@pytest.fixture(scope="module")
def scene() -> FlexScene:
    return FlexScene(get_object("box"), FLEX)


def lay_down(scene: FlexScene, k_s: float, drop: float = 0.0) -> np.ndarray:
    """The box on its largest face at the centre, ``drop`` m above the floor, with
    stiffness ``k_s``; returns the lying rotation."""
    m, d = scene.model, scene.data
    scene.set_layout(sample_layout(np.random.default_rng(0), "fixed", scene.cfg))
    scene.set_physics(scene.nominal_mass, 0.85)
    scene.set_compliance(k_s)
    mujoco.mj_resetData(m, d)
    rot = lying_rotation(np.asarray(scene.grid.extents))
    scene.set_object_pose(np.array([0.0, 0.0, 0.035 + drop]), mat_to_quat(rot))
    scene.park_gripper()
    mujoco.mj_forward(m, d)
    return rot


def test_the_soft_box_falls_and_settles_on_the_floor_without_exploding(scene):
    m, d = scene.model, scene.data
    rot = lay_down(scene, 100.0, drop=0.02)  # the softest box, dropped from 2 cm
    mujoco.mj_step(m, d, int(1.0 / m.opt.timestep))
    assert sum(w.number for w in d.warning) == 0
    vertices = scene.vertices()
    assert np.isfinite(vertices).all()
    # At rest: still as a body (the settle criterion), no node faster than contact jitter.
    assert scene.object_speed() < 0.01
    assert np.abs(d.qvel[scene._node_qvel]).max() < 0.05
    # On the floor (collision radius 1 mm, a little contact penetration), not in it.
    assert -0.002 < vertices[:, 2].min() < 0.003
    pos, quat = scene.object_pose()
    # Gravity sags the softest box by a few millimetres, no more; it stays flat.
    assert 0.025 < pos[2] < 0.036
    assert np.abs(pos[:2]).max() < 0.005
    assert quaternion_distance(quat, mat_to_quat(rot)) < np.deg2rad(3.0)
    assert scene.fit_residual() < 0.004


def test_the_fit_pose_is_the_rigid_motion_under_a_symmetric_squash(scene):
    rng = np.random.default_rng(3)
    rot = quat_to_mat(rng.normal(size=4))
    pos = np.array([0.05, -0.08, 0.1])
    # Squash the rest shape by 20 % along its z and bulge it in x, y: the fit ignores it.
    squash = np.array([1.1, 1.1, 0.8])
    vertices = (scene.rest_vertices * squash) @ rot.T + pos
    fit_pos, fit_quat = fit_pose(vertices, scene.rest_vertices)
    np.testing.assert_allclose(fit_pos, pos, atol=1e-12)
    assert quaternion_distance(fit_quat, mat_to_quat(rot)) < 1e-9
    # Through the scene: a pose set on the nodes comes back, and so does a velocity.
    scene.set_object_pose(pos, mat_to_quat(rot))
    mujoco.mj_kinematics(scene.model, scene.data)
    mujoco.mj_flex(scene.model, scene.data)
    got_pos, got_quat = scene.object_pose()
    np.testing.assert_allclose(got_pos, pos, atol=1e-9)
    assert quaternion_distance(got_quat, mat_to_quat(rot)) < 1e-7
    assert scene.fit_residual() < 1e-9
    v, omega = np.array([0.03, 0.0, -0.04]), np.array([0.0, 2.0, 0.0])
    r = scene.data.xpos[scene.node_bodies] - pos
    scene.data.qvel[scene._node_qvel] = v + np.cross(omega, r)
    assert scene.object_speed() == pytest.approx(0.05 + 0.1 * 2.0, rel=1e-6)


@pytest.mark.parametrize("k_s", [150.0, 400.0])
def test_a_finger_pressing_the_top_face_indents_it_by_force_over_k_s(scene, k_s):
    """The gripper on its controller (not the calibration's free finger) presses the top
    face's centre; the contact force over the indentation is k_s within 10 % (the
    calibration presses with a free finger at E = 3 and 50 kPa; these k_s lie between)."""
    m, d = scene.model, scene.data
    rot = lay_down(scene, k_s)
    mujoco.mj_step(m, d, int(0.3 / m.opt.timestep))
    lying = scene.rest_vertices @ rot.T
    top = int(np.argmax(lying[:, 2] - np.linalg.norm(lying[:, :2], axis=1) / 10.0))
    surface = scene.vertices()[top] + np.array([0.0, 0.0, 0.001])
    radius = scene.cfg.finger_radius
    scene.teleport_gripper(surface + np.array([0.0, 0.0, radius + 0.002]))
    # Lower the controller's target for about 1 N through the weld (~500 N/m) in series.
    depth = 1.0 / k_s + 1.0 / 500.0
    start = d.mocap_pos[scene.mocap_id].copy()
    for i in range(1, 101):
        d.mocap_pos[scene.mocap_id] = start - np.array([0.0, 0.0, (depth + 0.002) * i / 100])
        mujoco.mj_step(m, d, 20)
    mujoco.mj_step(m, d, int(0.6 / m.opt.timestep))
    forces, heights = [], []
    for _ in range(20):
        mujoco.mj_step(m, d, 10)
        forces.append(-scene.gripper_contacts()[1].sum(axis=0)[2])
        heights.append(d.qpos[scene.gripper_qpos][2] - radius)
    force, indentation = float(np.mean(forces)), surface[2] - float(np.mean(heights))
    assert 0.5 < force < 2.0
    assert force / indentation == pytest.approx(k_s, rel=0.10)
    scene.park_gripper()


def test_a_stiffer_box_gets_a_larger_young_modulus_and_rigid_is_refused(scene):
    assert scene.young_for(100.0) < scene.young_for(300.0) < scene.young_for(1000.0)
    with pytest.raises(ValueError, match="k_s must be finite and > 0 N/m, got inf"):
        scene.set_compliance(np.inf)


def make(**kwargs):
    return gym.make(
        "sadem/Manipulate-v0",
        n_object_points=64,
        n_env_points=64,
        randomization=Randomization(size_scales=(1.0,)),
        **kwargs,
    ).unwrapped


def test_a_rigid_object_under_flex_is_the_rigid_scene_step_for_step():
    flex, torque = make(soft_model="flex"), make()
    action = np.r_[5.0, 0.0, 0.6, 0.8]
    for env in (flex, torque):
        env.reset(seed=4, options={"stiffness": "rigid", "action_type": "poke"})
    assert type(flex._scene) is Scene
    assert flex._scene.model.opt.timestep == torque._scene.model.opt.timestep == 0.002
    a, b = flex.step(action), torque.step(action)
    for key in ("object_points", "object_normals", "goal_flow"):
        np.testing.assert_array_equal(a[0][key], b[0][key])
    assert a[1] == b[1]


def test_a_soft_episode_under_flex_steps_a_deformable_box():
    env = make(soft_model="flex")
    obs, info = env.reset(seed=0, options={"stiffness": "soft", "k_s": 80.0})
    scene = env._scene
    assert isinstance(scene, FlexScene) and info["k_s"] == 80.0
    assert scene.young == pytest.approx(scene.young_for(80.0))
    assert env.observation_space.contains(obs)
    obs, reward, *_, info = env.step(np.r_[0.0, 0.0, 0.0, -1.0])
    assert env.observation_space.contains(obs) and np.isfinite(reward)
    assert info["mujoco_warnings"] == 0
    assert info["mass"] == pytest.approx(scene.nominal_node_mass.sum(), rel=0.21)
    assert 0.75 <= info["floor_friction"] <= 1.0


@pytest.mark.parametrize("name", ["can", "chamfered_box", "spool"])
def test_objects_without_a_flex_version_are_refused_by_name(name):
    with pytest.raises(ValueError, match=f"'{name}' is made of .* parts"):
        make(objects=name, soft_model="flex")
    with pytest.raises(ValueError, match=f"'{name}'"):
        FlexScene(get_object(name), FLEX)


def test_the_check_refuses_a_set_with_a_non_box_before_any_episode():
    with pytest.raises(ValueError, match="'chamfered_box'"):
        check_physics(seeds=1, objects="cuboid", soft_model="flex")


def test_the_flex_objects_are_the_single_box_ones_and_a_flex_scene_needs_the_model():
    assert FLEX_OBJECTS == ("box", "book", "cereal_box", "tissue_box")
    with pytest.raises(ValueError, match="needs SceneConfig\\(soft_model='flex'\\)"):
        FlexScene(get_object("box"), SceneConfig())
