import mujoco
import numpy as np
import pytest

try:
    import open3d  # noqa: F401
except ImportError as exc:  # the wheel, or the libusb-1.0 it links, is missing
    pytest.skip(f"open3d is not importable here: {exc}", allow_module_level=True)

from scipy.spatial import cKDTree

from sadem.core.geometry import Pose, mat_to_quat, rot_z
from sadem.priors.poses import rest_height
from sadem.real.localization import follow, locate, symmetric_angle, symmetries
from sadem.real.perception import IcpDivergedError, IcpTracker, perceive
from sadem.sim.objects import get_object
from sadem.sim.perception import CAMERAS, sample_surface


def test_a_box_has_its_three_half_turns_and_a_cylinder_more():
    box = get_object("box")
    rotations = symmetries(box)
    assert len(rotations) == 4
    assert any(np.allclose(r, np.eye(3)) for r in rotations)
    tree = cKDTree(box.hull_vertices)
    for r in rotations:
        assert tree.query(box.hull_vertices @ r.T)[0].max() < 1e-3
    # A polygonal can: half turns about its axis and across it, and quarter turns.
    assert len(symmetries(get_object("can"))) > 4


def test_symmetric_angle_ignores_a_half_turn_of_a_box():
    rotations = symmetries(get_object("box"))
    pose = Pose(np.zeros(3), mat_to_quat(rot_z(0.3)))
    turned = Pose(np.zeros(3), mat_to_quat(rot_z(0.3 + np.pi)))
    assert symmetric_angle(turned, pose, rotations) < 1e-6
    tilted = Pose(np.zeros(3), mat_to_quat(rot_z(0.3 + 0.1)))
    assert symmetric_angle(tilted, pose, rotations) == pytest.approx(0.1, abs=1e-6)


@pytest.fixture(scope="module")
def box_tracker():
    return IcpTracker(sample_surface(get_object("box")), cameras=np.asarray(CAMERAS))


def test_locate_finds_the_box_without_a_prior_pose(box_scene, rig, place, box_tracker):
    truth = place(box_scene, (0.05, -0.06), 2.2, "fixed", seed=1)
    cloud = perceive(rig.capture(), rig.calibration)
    fit, value = locate(box_tracker, cloud, box_scene.obj)
    assert np.linalg.norm(fit.pos - truth.pos) < 0.003
    assert (
        np.rad2deg(symmetric_angle(Pose(fit.pos, fit.quat), truth, symmetries(box_scene.obj))) < 2
    )
    assert 0.5 < value <= 1.0
    assert np.allclose(box_tracker.pose[0], fit.pos)


def test_follow_relocates_after_a_quarter_turn(box_scene, rig, place, box_tracker):
    lying = place(box_scene, (0.0, 0.0), 0.0, "fixed", seed=1)
    box_tracker.reset(lying.pos, lying.quat)
    # Stand the box up in place: 90 degrees from the last pose, beyond ICP's basin.
    obj = box_scene.obj
    standing = Pose(np.array([0.0, 0.0, rest_height(obj, np.eye(3))]), np.array([1.0, 0, 0, 0]))
    box_scene.set_object_pose(standing.pos, standing.quat)
    mujoco.mj_forward(box_scene.model, box_scene.data)
    pose, relocated = follow(box_tracker, perceive(rig.capture(), rig.calibration), obj)
    assert relocated
    assert np.linalg.norm(pose.pos - standing.pos) < 0.003
    assert np.rad2deg(symmetric_angle(pose, standing, symmetries(obj))) < 2


def test_locate_on_a_foreign_cloud_is_a_clear_error(box_scene, rig, place):
    place(box_scene, (0.0, 0.0), 0.0, "fixed", seed=1)
    cloud = perceive(rig.capture(), rig.calibration)
    # A model of another, much larger shape cannot fit the box's cloud.
    tissue = get_object("tissue_box").scaled(3.0)
    tracker = IcpTracker(sample_surface(tissue), min_fitness=0.9)
    with pytest.raises(IcpDivergedError, match="no start of .* stable poses"):
        locate(tracker, cloud, tissue, yaws=4)
