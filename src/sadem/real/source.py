"""A :class:`~sadem.sim.perception.PointCloudSource` from calibrated depth cameras.

:class:`FusedCloudSource` captures a :class:`~sadem.real.cameras.CameraRig`, runs
:func:`~sadem.real.perception.perceive` and returns what
:class:`~sadem.sim.perception.MeshSurfaceSource` returns, shapes and dtypes alike, so a
consumer such as ``ManipulateEnv(source=...)`` sees one observation contract:

* ``object_cloud(samples, pos, rot, rng)``: indices ``(N_o,)`` int64 into ``samples``,
  points and normals ``(N_o, 3)`` float64. The fused object cloud is drawn down to
  ``N_o`` points at random without replacement, or up to it with replacement when it
  has fewer (the mesh source's rule). The seam wants each point's index into the
  object's surface samples (the env computes the goal flow from them), which a camera
  cannot give: each point's index is that of the nearest sample once the point is
  moved into the object's frame by the pose ``(pos, rot)`` the caller passes. In the
  simulator that is the true pose; on the robot, pass the
  :class:`~sadem.real.perception.IcpTracker`'s estimate.
* ``env_cloud(panels, rng)``: points ``(N_e, 3)`` and labels ``(N_e,)``, both float32,
  ``wall_fraction`` of them panel points (``WALL``) and the rest floor (``PLANE``),
  drawn from the capture's labelled points (with replacement where a class has too
  few; all from the other class if one is missing). ``panels`` is ignored: the
  cameras see where the panels are.

Every call captures anew (the world may have moved). :attr:`FusedCloudSource.last`
keeps the latest segmented capture, e.g. for the tracker.

The seam's methods get no scene, and an env draws a new scene per object and size
scale, so in simulation the rig must find the env's current scene itself:
:func:`attach_twin` is that thin wrapper. It builds a :class:`~sadem.real.cameras.SimRig`
that renders whatever scene the env holds (its ``_scene``) and installs the source
as the env's ``source``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.spatial import cKDTree

from sadem.core.geometry import Pose, axis_angle, mat_to_quat
from sadem.core.types import PLANE, WALL, check_choice
from sadem.envs.manipulate import ManipulateEnv
from sadem.real.cameras import KINECT_NOISE, CameraRig, KinectNoise, SimRig
from sadem.real.localization import follow, symmetric_angle, symmetries
from sadem.real.perception import (
    FusedCloud,
    IcpTracker,
    PerceptionConfig,
    PerceptionError,
    perceive,
)
from sadem.sim.objects import ObjectSpec
from sadem.sim.perception import CAMERAS, MeshSurfaceSource, SurfaceSamples
from sadem.sim.scene import Panel, Scene

__all__ = [
    "OBSERVE",
    "FusedCloudSource",
    "TrackedCloudSource",
    "attach_twin",
    "draw_env_cloud",
    "draw_object_cloud",
]

OBSERVE = ("fused", "model")
"""What a :class:`TrackedCloudSource` returns as the object's points (see there)."""


def draw_object_cloud(
    cloud: FusedCloud,
    samples: SurfaceSamples,
    pos: np.ndarray,
    rot: np.ndarray,
    n: int,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` of the capture's object points (without replacement where it has as many):
    indices ``(n,)`` of the nearest surface samples once the points are moved into the
    object's frame by ``(pos, rot)``, and the points and normals ``(n, 3)``, float64."""
    m = len(cloud.object_points)
    pick = rng.choice(m, size=n, replace=m < n)
    points = cloud.object_points[pick].astype(np.float64)
    normals = cloud.object_normals[pick].astype(np.float64)
    local = (points - np.asarray(pos)) @ np.asarray(rot)
    _, idx = cKDTree(samples.points).query(local)
    return idx.astype(np.int64), points, normals


def draw_env_cloud(
    cloud: FusedCloud, n: int, wall_fraction: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """``n`` of the capture's env points, ``wall_fraction`` of them panel points (all
    from the other class where one is missing): points ``(n, 3)`` and labels ``(n,)``,
    float32."""
    floor = np.flatnonzero(cloud.env_labels == PLANE)
    walls = np.flatnonzero(cloud.env_labels == WALL)
    n_wall = int(round(n * wall_fraction))
    if len(walls) == 0:
        n_wall = 0
    elif len(floor) == 0:
        n_wall = n
    n_floor = n - n_wall
    pick = np.concatenate(
        [
            rng.choice(floor, size=n_floor, replace=len(floor) < n_floor),
            rng.choice(walls, size=n_wall, replace=len(walls) < n_wall),
        ]
    ).astype(np.int64)
    return cloud.env_points[pick].astype(np.float32), cloud.env_labels[pick].astype(np.float32)


class FusedCloudSource:
    """Observations from a camera rig, in the shapes of the mesh-sampling source.

    Closing the source closes its rig.
    """

    def __init__(
        self,
        rig: CameraRig,
        n_object_points: int = 256,
        n_env_points: int = 256,
        wall_fraction: float = 0.3,
        config: PerceptionConfig | None = None,
    ):
        if n_object_points < 1 or n_env_points < 1:
            raise ValueError(
                f"n_object_points and n_env_points must be >= 1, got {n_object_points}, "
                f"{n_env_points}"
            )
        if not 0.0 <= wall_fraction <= 1.0:
            raise ValueError(f"wall_fraction must lie in [0, 1], got {wall_fraction!r}")
        self.rig = rig
        self.n_object_points = n_object_points
        self.n_env_points = n_env_points
        self.wall_fraction = wall_fraction
        self.config = config or PerceptionConfig()
        self.last: FusedCloud | None = None

    def perceive(self) -> FusedCloud:
        """Capture the rig and segment the capture (kept as :attr:`last`)."""
        self.last = perceive(self.rig.capture(), self.rig.calibration, self.config)
        return self.last

    def object_cloud(
        self, samples: SurfaceSamples, pos: np.ndarray, rot: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Indices ``(N_o,)`` into ``samples`` and the observed points and normals
        ``(N_o, 3)``; ``pos`` ``(3,)``, ``rot`` ``(3, 3)``: the object's pose, for the
        indices only.

        Raises:
            PerceptionError: the capture shows no floor or no object in the bin.
        """
        return draw_object_cloud(self.perceive(), samples, pos, rot, self.n_object_points, rng)

    def env_cloud(
        self, panels: tuple[Panel, ...], rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """Points ``(N_e, 3)`` and labels ``(N_e,)`` (``PLANE`` or ``WALL``), float32.

        Raises:
            PerceptionError: as :meth:`object_cloud` (the object is segmented too).
        """
        return draw_env_cloud(self.perceive(), self.n_env_points, self.wall_fraction, rng)

    def close(self) -> None:
        self.rig.close()


class TrackedCloudSource(FusedCloudSource):
    """A :class:`FusedCloudSource` whose points are indexed through the ICP pose, not the
    true one: what a robot observes. The tracker starts each episode (the env asks for
    its env cloud once, at reset) ``start_shift`` m and ``start_angle`` degrees off the
    true pose, in a random direction and about a random axis, and then follows the
    object by ICP from the last pose alone; where that fits less than
    ``relocate_fitness`` (a push can turn the object by 90 degrees), it relocates
    globally (:func:`~sadem.real.localization.locate` over the stable poses of
    ``current_object()``, the object in the bin, with the labelling nearest the last
    pose). ``errors`` collects, per observation, the position error (mm) and the
    orientation error up to the object's symmetries (degrees) against the truth that
    the env passes. A capture with no object in view (it left the bin, or lies flat
    against a panel) within an episode reuses the last one, counted in ``lost_views``.

    ``observe``: the object points the env gets, ``fused`` (the capture's own points and
    normals) or ``model`` (the object model's visible surface samples at the ICP pose,
    as the simulator samples them at the true pose: the camera then only locates the
    object, and the agent sees what it was trained on).
    """

    def __init__(
        self,
        rig: CameraRig,
        current_object: Callable[[], ObjectSpec],
        *,
        start_shift: float = 0.02,
        start_angle: float = 10.0,
        relocate_fitness: float = 0.9,
        observe: str = "fused",
        seed: int = 0,
        **kwargs: object,
    ):
        super().__init__(rig, **kwargs)
        check_choice("observe", observe, OBSERVE)
        self.observe = observe
        self.current_object = current_object
        self.start_shift = start_shift
        self.start_angle = start_angle
        self.relocate_fitness = relocate_fitness
        self.rng = np.random.default_rng(seed)
        self.errors: list[tuple[float, float]] = []
        self.relocations = 0
        self.lost_views = 0
        self._tracker: IcpTracker | None = None
        self._fresh = True

    def env_cloud(
        self, panels: tuple[Panel, ...], rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        self._fresh = True
        return super().env_cloud(panels, rng)

    def object_cloud(
        self, samples: SurfaceSamples, pos: np.ndarray, rot: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """As :meth:`FusedCloudSource.object_cloud`, indexed through the ICP pose;
        ``(pos, rot)`` (the truth) only starts the tracker and scores it.

        Raises:
            PerceptionError: no object in the capture.
            IcpDivergedError: neither tracking nor relocating fits the cloud.
        """
        try:
            cloud = self.perceive()
        except PerceptionError:
            if self._fresh or self.last is None:
                raise
            # The object left the cameras' view (pushed out of the bin, or flat against
            # a panel): the robot keeps what it saw last.
            self.lost_views += 1
            cloud = self.last
        truth = Pose(np.asarray(pos, dtype=np.float64), mat_to_quat(np.asarray(rot)))
        if self._fresh:
            self._object = self.current_object()
            self._symmetries = symmetries(self._object)
            self._tracker = IcpTracker(samples, cameras=np.asarray(CAMERAS))
            direction = self.rng.normal(size=3)
            shift = direction * self.start_shift / np.linalg.norm(direction)
            turn = axis_angle(self.rng.normal(size=3), np.deg2rad(self.start_angle))
            self._tracker.reset(truth.pos + shift, mat_to_quat(turn @ truth.rot))
            self._fresh = False
        pose = self._track(cloud)
        self.errors.append(
            (
                float(1e3 * np.linalg.norm(pose.pos - truth.pos)),
                float(np.rad2deg(symmetric_angle(pose, truth, self._symmetries))),
            )
        )
        if self.observe == "model":
            model = MeshSurfaceSource(self.n_object_points, self.n_env_points)
            return model.object_cloud(samples, pose.pos, pose.rot, rng)
        return draw_object_cloud(cloud, samples, pose.pos, pose.rot, self.n_object_points, rng)

    def _track(self, cloud: FusedCloud) -> Pose:
        pose, relocated = follow(self._tracker, cloud, self._object, self.relocate_fitness)
        self.relocations += int(relocated)
        return pose


def attach_twin(
    env: ManipulateEnv,
    noise: KinectNoise | None = KINECT_NOISE,
    seed: int = 0,
    config: PerceptionConfig | None = None,
    tracked: bool = False,
    observe: str = "fused",
) -> FusedCloudSource:
    """Make ``env`` observe through the simulated camera rig: a :class:`SimRig` that
    renders the env's current scene (whichever object and scale its episode drew),
    wrapped in a :class:`FusedCloudSource` of the env's cloud sizes (with ``tracked``, a
    :class:`TrackedCloudSource`: indexed through ICP, returning ``observe`` points),
    installed as ``env.source`` and
    returned. Close it when done (``source.close()``: the rig holds OpenGL contexts).
    """
    base = env.unwrapped

    def current_scene() -> Scene:
        if base._scene is None:
            raise RuntimeError("the twin renders the env's scene: reset the env first")
        return base._scene

    rig = SimRig(current_scene, noise=noise, seed=seed)
    sizes = {
        "n_object_points": base.n_object_points,
        "n_env_points": base.n_env_points,
        "wall_fraction": getattr(base.source, "wall_fraction", 0.3),
        "config": config,
    }
    if tracked:
        source: FusedCloudSource = TrackedCloudSource(
            rig, lambda: base._obj_scaled, observe=observe, seed=seed, **sizes
        )
    else:
        source = FusedCloudSource(rig, **sizes)
    base.source = source
    return source
