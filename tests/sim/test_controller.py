"""The gripper's controllers: the soft weld and the force-limited servo, and strides
driven from where the tool is."""

import mujoco
import numpy as np
import pytest

from sadem.sim.objects import get_object
from sadem.sim.primitive import PrimitiveConfig, execute
from sadem.sim.scene import Scene, SceneConfig, sample_layout

SERVO = SceneConfig(controller="servo", gripper_mass=3.0, force_limit=10.0)


def _scene(cfg: SceneConfig) -> Scene:
    scene = Scene(get_object("box"), cfg)
    scene.set_layout(sample_layout(np.random.default_rng(0), "fixed", cfg))
    scene.set_object_pose(np.array([0.0, -0.2, 0.2]), np.array([1.0, 0.0, 0.0, 0.0]))
    return scene


def _press_floor(scene: Scene, depth: float, seconds: float = 0.5) -> float:
    """Drive the fingertip ``depth`` m below the floor; the floor's force on it (N)."""
    m, d = scene.model, scene.data
    r = scene.cfg.finger_radius
    scene.teleport_gripper(np.array([0.1, 0.1, r + 0.01]))
    scene.set_gripper_target(np.array([0.1, 0.1, r - depth]))
    mujoco.mj_step(m, d, int(seconds / m.opt.timestep))
    total = np.zeros(6)
    for i in range(d.ncon):
        geoms = d.contact.geom[i]
        if scene.floor_geom in geoms and (scene.gripper_geoms[:, None] == geoms).any():
            f = np.zeros(6)
            mujoco.mj_contactForce(m, d, i, f)
            total += f
    return float(total[0])


def test_the_servo_stops_pushing_at_its_force_limit():
    scene = _scene(SERVO)
    # 5 cm into the floor at 900 N/m would be 45 N; the servo caps it at 10 N.
    assert _press_floor(scene, 0.05) == pytest.approx(10.0, rel=0.05)
    # Below the limit it is a spring of servo_gain * mass N/m.
    assert _press_floor(scene, 0.005) == pytest.approx(SERVO.servo_stiffness * 0.005, rel=0.1)


def test_the_servo_follows_its_target_in_free_space():
    scene = _scene(SERVO)
    start = np.array([0.0, 0.1, 0.2])
    scene.teleport_gripper(start)
    scene.set_gripper_target(start + [0.02, 0.0, 0.0])
    mujoco.mj_step(scene.model, scene.data, 250)
    np.testing.assert_allclose(scene.gripper_position(), start + [0.02, 0.0, 0.0], atol=5e-4)
    np.testing.assert_allclose(scene.gripper_target(), start + [0.02, 0.0, 0.0])


def test_a_servo_switched_off_lets_the_gripper_float():
    scene = _scene(SERVO)
    start = np.array([0.0, 0.1, 0.2])
    scene.teleport_gripper(start)
    scene.set_gripper_target(start + [0.05, 0.0, 0.0])
    scene.set_controller_active(False)
    mujoco.mj_step(scene.model, scene.data, 100)
    np.testing.assert_allclose(scene.gripper_position(), start, atol=1e-6)
    scene.set_controller_active(True)
    mujoco.mj_step(scene.model, scene.data, 250)
    assert scene.gripper_position()[0] > start[0] + 0.04


@pytest.mark.parametrize("relative", [False, True])
def test_a_blocked_push_into_a_panel_stays_below_the_force_limit(relative):
    cfg = SceneConfig(controller="servo", gripper_mass=3.0, force_limit=30.0)
    scene = _scene(cfg)
    panel = scene.panels[0]  # the +x panel, inner face at x = 0.24
    point = np.array([panel.centre[0] - 0.001, 0.0, 0.05])
    prim = PrimitiveConfig(relative_strides=relative, stride_hold=0.2)
    forces = []

    def tick():
        forces.append(np.abs(scene.data.actuator_force).max())

    execute(
        scene,
        point,
        np.array([-1.0, 0.0, 0.0]),
        np.array([1.0, 0.0, 0.0]),
        np.inf,
        prim,
        on_tick=tick,
    )
    assert max(forces) <= 30.0 + 1e-6
    if relative:
        # Each stride starts where the blocked tool is: at most one stride of lag.
        assert max(forces) < cfg.servo_stiffness * prim.stride * 1.2
    else:
        # An absolute path winds the servo up to its limit.
        assert max(forces) == pytest.approx(30.0)


@pytest.mark.parametrize("free", [False, True])
def test_a_stroke_free_across_lets_a_side_force_carry_the_finger(free):
    cfg = SceneConfig(controller="servo", gripper_mass=3.0, force_limit=30.0)
    scene = _scene(cfg)
    ys = []

    def tick():
        # A steady 3 N side force on the tool, as an object turning under it would give.
        scene.data.xfrc_applied[scene.gripper_body, 1] = 3.0
        ys.append(scene.gripper_position()[1])

    prim = PrimitiveConfig(free_across=free, stride_hold=0.1)
    point, normal = np.array([0.0, 0.1, 0.15]), np.array([-1.0, 0.0, 0.0])
    execute(scene, point, normal, np.array([1.0, 0.0, 0.0]), np.inf, prim, on_tick=tick)
    drift = max(ys) - 0.1
    if free:
        assert drift > 0.02
    else:
        assert drift < 3.0 / cfg.servo_stiffness + 1e-3


def test_free_across_needs_the_servo():
    scene = _scene(SceneConfig())
    with pytest.raises(ValueError, match="free_across needs the servo controller"):
        execute(
            scene,
            np.array([0.0, 0.1, 0.15]),
            np.array([-1.0, 0.0, 0.0]),
            np.array([1.0, 0.0, 0.0]),
            np.inf,
            PrimitiveConfig(free_across=True),
        )


def test_the_normal_force_read_from_the_solver_matches_the_contact_forces():
    scene = _scene(SERVO)
    m, d = scene.model, scene.data
    scene.set_object_pose(np.array([0.0, 0.0, 0.035]), np.array([0.7071068, 0.7071068, 0, 0]))
    mujoco.mj_forward(m, d)
    scene.teleport_gripper(np.array([0.0, 0.0, 0.1]))
    scene.set_gripper_target(np.array([0.0, 0.0, 0.06]))  # 2 cm into the box's top
    mujoco.mj_step(m, d, 300)
    points, forces = scene.gripper_contacts()
    assert len(points) > 0
    # The finger presses straight down: the normal force is the whole force.
    assert scene.gripper_normal_force() == pytest.approx(np.linalg.norm(forces.sum(0)), rel=0.05)
    assert scene.gripper_normal_force() == pytest.approx(SERVO.force_limit, rel=0.1)
