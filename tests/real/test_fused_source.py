import mujoco
import numpy as np
import pytest

try:
    import open3d  # noqa: F401
except ImportError as exc:  # the wheel, or the libusb-1.0 it links, is missing
    pytest.skip(f"open3d is not importable here: {exc}", allow_module_level=True)

from scipy.spatial import cKDTree

from sadem.core.types import PLANE, WALL
from sadem.envs.manipulate import ManipulateEnv
from sadem.real.source import FusedCloudSource, attach_twin
from sadem.sim.objects import get_object
from sadem.sim.perception import MeshSurfaceSource, sample_surface


@pytest.fixture(scope="module")
def source(rig, box_scene, place):
    place(box_scene, (-0.05, 0.04), 1.0, "random", seed=5)
    # The rig belongs to the package fixture, which closes it: don't close it here.
    return FusedCloudSource(rig)


def test_the_same_shapes_and_dtypes_as_the_mesh_source(source, box_scene):
    samples = sample_surface(get_object("box"))
    pos, quat = box_scene.object_pose()
    rot = box_scene.data.xmat[box_scene.object_body].reshape(3, 3)
    mesh = MeshSurfaceSource()
    for ours, theirs in zip(
        source.object_cloud(samples, pos, rot, np.random.default_rng(0)),
        mesh.object_cloud(samples, pos, rot, np.random.default_rng(0)),
        strict=True,
    ):
        assert ours.shape == theirs.shape and ours.dtype == theirs.dtype
    for ours, theirs in zip(
        source.env_cloud(box_scene.panels, np.random.default_rng(0)),
        mesh.env_cloud(box_scene.panels, np.random.default_rng(0)),
        strict=True,
    ):
        assert ours.shape == theirs.shape and ours.dtype == theirs.dtype


def test_indices_name_the_surface_samples_under_each_point(source, box_scene):
    samples = sample_surface(get_object("box"))
    pos, _ = box_scene.object_pose()
    rot = box_scene.data.xmat[box_scene.object_body].reshape(3, 3)
    idx, points, normals = source.object_cloud(samples, pos, rot, np.random.default_rng(1))
    assert idx.min() >= 0 and idx.max() < len(samples.points)
    matched = samples.points[idx] @ rot.T + pos
    # 1024 samples on the box are about 8 mm apart.
    assert np.percentile(np.linalg.norm(matched - points, axis=1), 90) < 0.012
    # The observed normals agree with the samples' exact ones, away from the edges.
    agree = (normals * (samples.normals[idx] @ rot.T)).sum(axis=1)
    assert np.median(agree) > 0.95


def test_env_cloud_keeps_the_mesh_sources_wall_fraction(source, box_scene):
    points, labels = source.env_cloud(box_scene.panels, np.random.default_rng(2))
    assert (labels == WALL).sum() == round(256 * 0.3)
    assert (labels == PLANE).sum() == 256 - round(256 * 0.3)
    assert np.abs(points[labels == PLANE, 2]).max() < 0.006


def test_small_clouds_are_resampled_with_replacement(rig, box_scene):
    big = FusedCloudSource(rig, n_object_points=5000, n_env_points=40000)
    samples = sample_surface(get_object("box"))
    pos, _ = box_scene.object_pose()
    rot = box_scene.data.xmat[box_scene.object_body].reshape(3, 3)
    idx, points, normals = big.object_cloud(samples, pos, rot, np.random.default_rng(3))
    assert points.shape == normals.shape == (5000, 3) and idx.shape == (5000,)
    observed = big.last.object_points
    assert len(observed) < 5000
    # Drawn with replacement from the observed points only.
    assert cKDTree(observed).query(points)[0].max() == 0.0
    env_points, labels = big.env_cloud(box_scene.panels, np.random.default_rng(3))
    assert env_points.shape == (40000, 3) and labels.shape == (40000,)


def test_bad_sizes_are_refused(rig):
    with pytest.raises(ValueError, match="must be >= 1, got 0, 256"):
        FusedCloudSource(rig, n_object_points=0)
    with pytest.raises(ValueError, match=r"wall_fraction must lie in \[0, 1\], got 1\.5"):
        FusedCloudSource(rig, wall_fraction=1.5)


@pytest.mark.usefixtures("rig")  # It skips the test where OpenGL is missing.
def test_the_env_observes_through_its_twin():
    kwargs = dict(objects="single", stiffness="rigid", action_type="poke")
    env, reference = ManipulateEnv(**kwargs), ManipulateEnv(**kwargs)
    source = attach_twin(env)
    try:
        obs, _ = env.reset(seed=0)
        expected, _ = reference.reset(seed=0)
        assert env.observation_space.contains(obs)
        for key, value in expected.items():
            if isinstance(value, np.ndarray):
                assert obs[key].shape == value.shape and obs[key].dtype == value.dtype, key
        # The twin sees the object where the simulator put it.
        pos = env.unwrapped._current_pose().pos
        assert np.linalg.norm(obs["object_points"].mean(axis=0)[:2] - pos[:2]) < 0.02
        obs, *_ = env.step(np.array([0.0, 1.0, 0.0, 0.0], dtype=np.float32))
        assert env.observation_space.contains(obs)
    finally:
        source.close()
        env.close()
        reference.close()


def test_the_tracked_twin_indexes_points_through_icp_and_scores_it():
    env = ManipulateEnv(objects="single", stiffness="rigid", action_type="poke")
    source = attach_twin(env, tracked=True)
    try:
        obs, _ = env.reset(seed=1)
        obs, *_ = env.step(np.array([0.0, 1.0, 0.0, 0.0], dtype=np.float32))
        assert len(source.errors) == 2
        mm, deg = np.array(source.errors).T
        # Started 2 cm and 10 degrees off, ICP converges onto the box.
        assert mm.max() < 2.0 and deg.max() < 3.0
        # The goal flow of each observed point is that of its surface sample at the
        # ICP pose: the same sample as at the true pose for nearly every point (a point
        # about midway between two samples, or on an edge, may snap to the other one).
        base = env.unwrapped
        current, target = base._current_pose(), base.target
        samples = base._points_local
        local = (obs["object_points"] - current.pos) @ current.rot
        idx = cKDTree(samples).query(local)[1]
        expected = samples[idx] @ target.rot.T + target.pos - obs["object_points"]
        gaps = np.linalg.norm(obs["goal_flow"] - expected, axis=1)
        assert np.mean(gaps < 1e-4) > 0.85 and gaps.max() < 0.03
    finally:
        source.close()
        env.close()


def test_the_tracked_twin_keeps_the_last_view_when_the_object_leaves_it():
    env = ManipulateEnv(objects="single", stiffness="rigid", action_type="poke")
    source = attach_twin(env, tracked=True)
    try:
        env.reset(seed=2)
        scene = env.unwrapped._scene
        pos, quat = scene.object_pose()
        scene.set_object_pose(np.array([2.0, 2.0, 0.1]), quat)
        mujoco.mj_forward(scene.model, scene.data)
        before = source.lost_views
        env.unwrapped._observe()
        assert source.lost_views == before + 1
    finally:
        source.close()
        env.close()


def test_the_model_view_puts_the_objects_samples_at_the_icp_pose():
    env = ManipulateEnv(objects="single", stiffness="rigid", action_type="poke")
    source = attach_twin(env, tracked=True, observe="model")
    try:
        obs, _ = env.reset(seed=1)
        base = env.unwrapped
        current = base._current_pose()
        local = (obs["object_points"] - current.pos) @ current.rot
        # Every point is a surface sample placed by the ICP pose, a fraction of a
        # millimetre from where the true pose puts that sample.
        gaps = cKDTree(base._points_local).query(local)[0]
        assert gaps.max() < 0.002
        assert len(source.errors) == 1 and source.errors[0][0] < 2.0
    finally:
        source.close()
        env.close()
    with pytest.raises(ValueError, match="observe"):
        attach_twin(ManipulateEnv(), tracked=True, observe="depth")
