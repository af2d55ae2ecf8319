"""The stiffness model in the simulator: a poke tips a rigid box and not a soft one, under
the torque correction and under compliant contacts; and the check's per-object report."""

import mujoco
import numpy as np
import pytest

from sadem.core.geometry import mat_to_quat, quat_to_mat
from sadem.evaluation.physics_check import check_physics
from sadem.sim.objects import get_object
from sadem.sim.primitive import execute, settle
from sadem.sim.scene import Scene, SceneConfig, sample_layout

LYING_Z_TOWARD_Y = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], dtype=float)


def poke_box(k_s: float, floor_friction: float = 0.85, soft_model: str = "torque") -> float:
    """Poke the flat box near its top edge; return the world z of its z axis after."""
    scene = Scene(get_object("box"), SceneConfig(soft_model=soft_model))
    scene.set_layout(sample_layout(np.random.default_rng(0), "fixed", scene.cfg))
    scene.set_physics(scene.nominal_mass, floor_friction)
    scene.set_compliance(k_s)
    scene.set_object_pose(np.array([0.0, 0.0, 0.035]), mat_to_quat(LYING_Z_TOWARD_Y))
    scene.park_gripper()
    mujoco.mj_forward(scene.model, scene.data)
    settle(scene)
    up = np.deg2rad(20.0)
    execute(
        scene,
        point=np.array([0.0, 0.045, 0.066]),
        normal=np.array([0.0, 1.0, 0.0]),
        direction=np.array([0.0, -np.cos(up), np.sin(up)]),
        k_s=k_s,
    )
    return float(quat_to_mat(scene.object_pose()[1])[2, 2])


def test_a_poke_stands_the_rigid_box_up():
    assert poke_box(np.inf) > 0.95


def test_the_same_poke_does_not_tip_a_soft_box():
    assert abs(poke_box(40.0)) < 0.2


@pytest.mark.parametrize("friction", [0.3])
def test_a_slippery_floor_makes_the_rigid_box_slide(friction):
    assert abs(poke_box(np.inf, floor_friction=friction)) < 0.2


def test_contact_forces_point_from_the_gripper_into_the_object():
    scene = Scene(get_object("box"))
    scene.set_layout(sample_layout(np.random.default_rng(0), "fixed", scene.cfg))
    scene.set_object_pose(np.array([0.0, 0.0, 0.045]), np.array([1.0, 0, 0, 0]))
    # Finger pressed 5 mm into the box's -x face: the box must be pushed toward +x.
    scene.teleport_gripper(np.array([-0.08 - 0.01 + 0.005, 0.0, 0.03]))
    mujoco.mj_forward(scene.model, scene.data)
    points, forces = scene.gripper_contacts()
    assert len(points) > 0
    assert forces.sum(axis=0)[0] > 0.0


def pressed_into_panel(k_s: float, force: float) -> float:
    """Press the flat box's 16 x 7 face onto the -y panel (frictionless floor, compliant
    contacts); return how deep it sinks into the panel, in metres."""
    scene = Scene(get_object("box"), SceneConfig(soft_model="contact"))
    scene.set_layout(sample_layout(np.random.default_rng(0), "fixed", scene.cfg))
    scene.set_physics(scene.nominal_mass, 0.0)
    scene.set_compliance(k_s)
    face = -0.24
    scene.set_object_pose(np.array([0.0, face + 0.045, 0.035]), mat_to_quat(LYING_Z_TOWARD_Y))
    scene.park_gripper()
    mujoco.mj_forward(scene.model, scene.data)
    scene.data.xfrc_applied[scene.object_body, 1] = -force
    mujoco.mj_step(scene.model, scene.data, 2000)
    return face - (scene.object_pose()[0][1] - 0.045)


@pytest.mark.parametrize("k_s", [40.0, 160.0])
def test_each_compliant_contact_is_a_spring_of_k_s(k_s):
    # A face on a face touches at its four corners: four springs of k_s in parallel.
    assert pressed_into_panel(k_s, 2.0) == pytest.approx(2.0 / (4 * k_s), rel=0.05)


def test_a_rigid_object_does_not_sink_into_the_panel():
    assert pressed_into_panel(np.inf, 2.0) < 0.002


def test_compliant_contacts_leave_the_rigid_poke_alone_and_stop_the_soft_one():
    assert poke_box(np.inf, soft_model="contact") > 0.95
    assert abs(poke_box(40.0, soft_model="contact")) < 0.2


def test_with_two_objects_the_check_adds_a_table_per_object():
    rates = check_physics(seeds=1, objects=["box", "can"])
    assert set(rates) == {"rigid", "soft", "objects"}
    assert set(rates["objects"]) == {"box", "can"}
    for stiffness in ("rigid", "soft"):
        for strategy in ("poke", "flip"):
            cells = [rates["objects"][name][stiffness][strategy] for name in ("box", "can")]
            assert all(c in (0.0, 1.0) for c in cells)
            # Every object runs the same number of episodes: the total is their mean.
            assert rates[stiffness][strategy] == pytest.approx(np.mean(cells))


def test_one_object_keeps_the_two_key_shape():
    assert set(check_physics(seeds=1, objects="box", soft_model="both")) == {"rigid", "soft"}


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"seeds": 0}, "seeds must be >= 1, got 0"),
        ({"objects": "rocks"}, "unknown object set or object 'rocks'"),
        ({"layout": "tilted"}, "unknown layout 'tilted'"),
        ({"soft_model": "foam"}, "unknown soft model 'foam'"),
    ],
)
def test_bad_arguments_are_refused_before_any_episode(kwargs, match):
    with pytest.raises(ValueError, match=match):
        check_physics(**kwargs)


def test_the_check_reports_forces_bands_and_chaos_on_request():
    rates = check_physics(seeds=2, objects="box", forces=True, bands=2, chaos=True)
    assert set(rates) == {"rigid", "soft", "peak_force", "bands", "chaos"}
    for stiffness in ("rigid", "soft"):
        assert all(f > 0.0 for f in rates["peak_force"][stiffness].values())
    low, high = rates["bands"]
    assert low["k_low"] == pytest.approx(100.0) and high["k_high"] == pytest.approx(1000.0)
    assert low["k_high"] == pytest.approx(high["k_low"]) == pytest.approx(np.sqrt(1e5))
    # Every soft episode falls in one band.
    assert sum(b["episodes"]["poke"] for b in rates["bands"]) == 2
    assert 0.0 <= rates["chaos"] <= 1.0


def test_the_check_takes_a_candidate_world():
    from sadem.sim.primitive import PrimitiveConfig

    scene = SceneConfig(controller="servo", gripper_mass=3.0, force_limit=30.0)
    rates = check_physics(
        seeds=1,
        objects="box",
        soft_model="contact",
        scene=scene,
        primitive=PrimitiveConfig(stride_hold=0.2),
        k_range=(100.0, 1000.0),
        bands=1,
    )
    assert rates["bands"][0]["k_low"] == pytest.approx(100.0)


def test_a_turned_policy_turns_the_push_about_the_vertical():
    from sadem.evaluation.physics_check import TurnedPolicy

    class Fixed:
        def act(self, obs):
            return np.array([3.0, 1.0, 0.0, 0.5], dtype=np.float32)

    action = TurnedPolicy(Fixed(), 90.0).act({})
    np.testing.assert_allclose(action, [3.0, 0.0, 1.0, 0.5], atol=1e-6)
