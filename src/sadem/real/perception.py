"""Fused point clouds of the bin and ICP tracking of the object, on Open3D (paper Sec. V-C).

One capture of a :class:`~sadem.real.cameras.CameraRig` goes through :func:`perceive`:

1. each depth frame loses the pixels at depth jumps (mixed returns, "flying pixels",
   that a time-of-flight camera reports between an edge's two sides), is back-projected
   with its intrinsics (or the device's own lens model, ``DepthFrame.points``) and moved
   to the world with its extrinsic (:func:`backproject`);
2. each camera's cloud is cropped to the bin (:class:`PerceptionConfig`'s box) and
   voxel down-sampled; the clouds are fused and down-sampled again, overlapping voxels
   averaging their points (:func:`fuse`);
3. planes by RANSAC with normals (:func:`segment`): the largest near-horizontal plane
   is the floor (normal +z); then vertical planes, of which those long, dense and far
   enough from the centre are panel faces; of two parallel faces of one panel (inner
   and outer, seen by cameras on both sides) the one nearer the bin centre is the inner
   face. Other planes (an object's faces) go back to the object's pool;
4. the environment cloud: floor inliers inside every inner face (``PLANE``) and the
   inner faces' inliers (``WALL``), as :class:`sadem.sim.perception.MeshSurfaceSource`
   draws them;
5. the object: the points left above the floor and inside every inner face by the
   margins, clustered by DBSCAN; the largest cluster, with PCA normals turned toward a
   camera that saw each point (a camera sees only surfaces that face it).

:class:`IcpTracker` then fits the object's model points (surface samples, as
:func:`sadem.sim.perception.sample_surface` draws them) to the object cloud by
point-to-plane ICP from the last pose.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree

from sadem.core.geometry import mat_to_quat, quat_to_mat
from sadem.core.types import PLANE, WALL
from sadem.real.cameras import Calibration, CameraCalibration, DepthFrame, depth_jump
from sadem.sim.perception import SurfaceSamples, visible_mask

__all__ = [
    "FusedCloud",
    "Fusion",
    "IcpDivergedError",
    "IcpResult",
    "IcpTracker",
    "PerceptionConfig",
    "PerceptionError",
    "Plane",
    "backproject",
    "fuse",
    "fusion_from_views",
    "perceive",
    "segment",
]


class PerceptionError(RuntimeError):
    """A capture that the pipeline cannot turn into an observation."""


class IcpDivergedError(PerceptionError):
    """ICP ended with too few model points matched: the pose is not trustworthy."""


@dataclass(frozen=True)
class PerceptionConfig:
    """Constants of :func:`perceive` (metres, degrees).

    The crop box is the bin of :class:`sadem.sim.scene.SceneConfig` (``floor_half``
    0.3 m) up to ``z_max``, above any object lying or standing in it and below the
    gripper's parking pose. ``voxel`` (5 mm) is about the pixel footprint of the NFOV
    binned mode at the rig's 0.9 m. ``plane_threshold`` covers the sensor noise at that
    range (about 1.4 mm std) with a margin for the voxel averaging. Panel faces are at
    least ``min_wall_extent`` long: shorter than the shortest random panel (0.30 m),
    longer than any catalog object's side (the tissue box's 0.22 m, 0.231 m at the
    largest size scale), so an object's face is never taken for a panel; at least
    ``min_wall_offset`` from the bin's centre line; and their inliers fill at least
    ``min_wall_fill`` of their bounding rectangle (one point per voxel is 1). Two faces
    within ``same_panel`` are one panel's inner and outer faces (it is 2 cm thick). The
    object keeps ``floor_margin`` above the floor and ``wall_margin`` off the inner
    faces, where the planes' inliers and noise end; DBSCAN links points within
    ``cluster_eps``, three voxels. Pixels beside a depth step over ``edge_jump`` are
    dropped (mixed returns); the object's normals use neighbours within
    ``normal_radius`` (2.5 voxels: wider rounds the box's edges); each plane is the best
    of ``ransac_hypotheses`` seeds, and a plane of fewer than ``min_plane_points``
    inliers ends the search (a panel face has over a thousand).
    """

    floor_half: float = 0.3
    z_min: float = -0.03
    z_max: float = 0.35
    voxel: float = 0.005
    edge_jump: float = 0.01
    normal_radius: float = 0.0125
    normal_max_nn: int = 30
    plane_threshold: float = 0.006
    ransac_hypotheses: int = 200
    max_planes: int = 14
    min_plane_points: int = 400
    axis_tol: float = 10.0
    min_wall_extent: float = 0.25
    min_wall_offset: float = 0.1
    min_wall_fill: float = 0.3
    same_panel: float = 0.05
    floor_margin: float = 0.008
    wall_margin: float = 0.008
    cluster_eps: float = 0.015
    cluster_min_points: int = 10
    min_object_points: int = 30
    seed: int = 0


@dataclass(frozen=True)
class Plane:
    """``normal . p + offset = 0``; ``normal`` ``(3,)`` unit, turned to the bin's inside
    (up for the floor, toward the bin centre for a panel face)."""

    normal: np.ndarray
    offset: float

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distances ``(N,)`` of ``points`` ``(N, 3)``, > 0 on the inside."""
        return np.asarray(points) @ self.normal + self.offset


@dataclass(frozen=True)
class FusedCloud:
    """One capture, segmented (world frame, metres).

    ``points`` ``(N, 3)``: the fused, cropped, down-sampled cloud; ``object_points`` and
    ``object_normals`` ``(M, 3)``: the object's cluster with unit outward normals;
    ``env_points`` ``(K, 3)`` and ``env_labels`` ``(K,)`` float32 (``PLANE`` floor,
    ``WALL`` inner panel faces); ``floor`` and the inner panel faces ``walls``.
    """

    points: np.ndarray
    object_points: np.ndarray
    object_normals: np.ndarray
    env_points: np.ndarray
    env_labels: np.ndarray
    floor: Plane
    walls: tuple[Plane, ...]


# -- fusion ----------------------------------------------------------------------------


def backproject(frame: DepthFrame, camera: CameraCalibration, edge_jump: float) -> np.ndarray:
    """World points ``(N, 3)`` of the valid pixels of ``frame``, without those within
    ``edge_jump`` metres of a depth discontinuity (0 keeps them)."""
    depth = np.asarray(frame.depth, dtype=np.float32)
    if depth.shape != (camera.height, camera.width):
        raise ValueError(
            f"camera {camera.name!r}: frame {frame.name!r} is {depth.shape[1]} x {depth.shape[0]}"
            f", its calibration says {camera.width} x {camera.height}"
        )
    valid = depth > 0.0
    if edge_jump > 0.0:
        valid &= depth_jump(depth)[1] <= edge_jump
    if frame.points is not None:
        local = np.asarray(frame.points, dtype=np.float64)[valid]
        rot, pos = camera.world_from_camera[:3, :3], camera.world_from_camera[:3, 3]
        return local @ rot.T + pos
    intrinsic = o3d.camera.PinholeCameraIntrinsic(
        camera.width, camera.height, camera.fx, camera.fy, camera.cx, camera.cy
    )
    cloud = o3d.geometry.PointCloud.create_from_depth_image(
        o3d.geometry.Image(np.where(valid, depth, 0.0).astype(np.float32)),
        intrinsic,
        camera.camera_from_world,
        depth_scale=1.0,
        depth_trunc=1e6,
        project_valid_depth_only=True,
    )
    return np.asarray(cloud.points)


@dataclass(frozen=True)
class Fusion:
    """One capture's clouds, world frame: ``cloud``, the fused and down-sampled one, and
    ``views``, each camera's own (cropped, down-sampled) points ``(N_i, 3)`` with the
    camera's position ``(3,)``: which camera saw a point orients its normal."""

    cloud: o3d.geometry.PointCloud
    views: tuple[tuple[np.ndarray, np.ndarray], ...]


def fuse(frames: Sequence[DepthFrame], calibration: Calibration, cfg: PerceptionConfig) -> Fusion:
    """The frames' clouds, cropped to the bin and voxel down-sampled, fused and
    down-sampled again (overlapping voxels average their points)."""
    calibration.require([f.name for f in frames])
    box = o3d.geometry.AxisAlignedBoundingBox(
        np.array([-cfg.floor_half, -cfg.floor_half, cfg.z_min]),
        np.array([cfg.floor_half, cfg.floor_half, cfg.z_max]),
    )
    fused = o3d.geometry.PointCloud()
    views = []
    for frame in frames:
        camera = calibration[frame.name]
        cloud = o3d.geometry.PointCloud(
            o3d.utility.Vector3dVector(backproject(frame, camera, cfg.edge_jump))
        )
        cloud = cloud.crop(box).voxel_down_sample(cfg.voxel)
        views.append((camera.position, np.asarray(cloud.points)))
        fused += cloud
    return Fusion(fused.voxel_down_sample(cfg.voxel), tuple(views))


def fusion_from_views(
    views: Sequence[tuple[np.ndarray, np.ndarray]], cfg: PerceptionConfig
) -> Fusion:
    """The :class:`Fusion` of per-camera clouds already cropped and down-sampled
    (``views``: camera position ``(3,)``, points ``(N_i, 3)``, as :func:`fuse` makes
    them): fused and down-sampled again. A recorded capture's views give back the
    capture (:mod:`sadem.real.tape`)."""
    views = tuple(
        (np.asarray(c, dtype=np.float64), np.asarray(p, dtype=np.float64).reshape(-1, 3))
        for c, p in views
    )
    points = np.concatenate([p for _, p in views]) if views else np.zeros((0, 3))
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    return Fusion(cloud.voxel_down_sample(cfg.voxel), views)


# -- segmentation ----------------------------------------------------------------------


def segment(fusion: Fusion, cfg: PerceptionConfig) -> FusedCloud:
    """Floor, panels and object of a fused capture, and the object's normals (see the
    module docstring).

    Raises:
        PerceptionError: no floor plane, or no object left in the bin.
    """
    cloud = fusion.cloud
    points = np.asarray(cloud.points)
    if len(points) < cfg.min_plane_points:
        raise PerceptionError(
            f"only {len(points)} points left after cropping to the bin "
            f"(|x|, |y| <= {cfg.floor_half} m, z in [{cfg.z_min}, {cfg.z_max}] m): "
            "is the rig looking at the bin?"
        )
    floor, floor_idx, faces = _find_planes(cloud, points, cfg)
    walls, outer_idx = _inner_faces(faces, cfg)

    inside = np.ones(len(points), dtype=bool)
    for wall, _ in walls:
        inside &= wall.distance(points) > 0.0
    env_floor = np.intersect1d(floor_idx, np.flatnonzero(inside))
    env_wall = np.concatenate([idx for _, idx in walls]) if walls else np.zeros(0, dtype=int)

    # Object candidates: not on a plane of the bin, above the floor, off the panels.
    free = np.ones(len(points), dtype=bool)
    free[floor_idx] = False
    free[env_wall] = False
    free[outer_idx] = False
    free &= floor.distance(points) > cfg.floor_margin
    for wall, _ in walls:
        free &= wall.distance(points) > cfg.wall_margin
    candidates = np.flatnonzero(free)
    obj = _largest_cluster(points[candidates], cfg)
    if len(obj) < cfg.min_object_points:
        raise PerceptionError(
            f"no object in the bin: {len(candidates)} points lie above the floor and inside "
            f"the panels, and their largest cluster has {len(obj)} (need "
            f">= {cfg.min_object_points})"
        )
    obj = points[candidates[obj]]
    env = np.concatenate([env_floor, env_wall])
    labels = np.concatenate([np.full(len(env_floor), PLANE), np.full(len(env_wall), WALL)])
    return FusedCloud(
        points=points,
        object_points=obj,
        object_normals=_object_normals(obj, fusion.views, floor, cfg),
        env_points=points[env],
        env_labels=labels.astype(np.float32),
        floor=floor,
        walls=tuple(w for w, _ in walls),
    )


def _find_planes(
    cloud: o3d.geometry.PointCloud, points: np.ndarray, cfg: PerceptionConfig
) -> tuple[Plane, np.ndarray, list[tuple[Plane, np.ndarray]]]:
    """The floor with its inlier indices into ``points`` ``(N, 3)``, and the panel faces
    ``(plane, inliers)``.

    RANSAC with normals (:func:`_ransac_plane`) on a copy down-sampled to twice the
    voxel: the floor first, from the points whose normals are near vertical, then
    vertical planes one by one. Plain three-point RANSAC would prefer a horizontal
    slice through all the panels (their bands around the bin hold more points than one
    panel face). Each plane's inliers are then taken from the full cloud.
    """
    rng = np.random.default_rng(cfg.seed)
    sample = cloud.voxel_down_sample(2 * cfg.voxel)
    sample.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(4 * cfg.voxel, 20))
    coarse, coarse_normals = np.asarray(sample.points), np.asarray(sample.normals)
    cos_tol = np.cos(np.deg2rad(cfg.axis_tol))
    sin_tol = np.sin(np.deg2rad(cfg.axis_tol))
    # Hypotheses come from points whose own normals are within twice the tolerance.
    upward = np.abs(coarse_normals[:, 2]) > np.cos(np.deg2rad(2 * cfg.axis_tol))
    sideways = np.abs(coarse_normals[:, 2]) < np.sin(np.deg2rad(2 * cfg.axis_tol))
    pool = np.ones(len(points), dtype=bool)
    coarse_pool = np.ones(len(coarse), dtype=bool)
    floor: tuple[Plane, np.ndarray] | None = None
    faces: list[tuple[Plane, np.ndarray]] = []
    for _ in range(cfg.max_planes):
        seeds = np.flatnonzero(coarse_pool & (sideways if floor is not None else upward))
        if len(seeds) < 3:
            break
        plane, coarse_inliers = _ransac_plane(
            coarse,
            coarse_normals,
            coarse_pool,
            seeds,
            rng,
            cfg.plane_threshold,
            cfg.ransac_hypotheses,
        )
        inliers = np.flatnonzero(pool & (np.abs(plane.distance(points)) < cfg.plane_threshold))
        if len(inliers) < cfg.min_plane_points:
            # The best hypothesis is about the largest plane left: none is large enough.
            break
        # Refined by least squares on the inliers, then on the closer half of the band
        # (edges of the surfaces that meet the plane, a panel's top, tilt the first fit).
        plane = _fit_plane(points[inliers])
        near = np.abs(plane.distance(points[inliers])) < cfg.plane_threshold / 2
        if near.sum() >= 3:
            plane = _fit_plane(points[inliers[near]])
        inliers = np.flatnonzero(pool & (np.abs(plane.distance(points)) < cfg.plane_threshold))
        # Whatever the plane is, it leaves the pool; an object's faces rejoin the object's
        # candidates in segment().
        pool[inliers] = False
        coarse_pool[coarse_inliers] = False
        n = plane.normal
        if floor is None:
            if abs(n[2]) <= cos_tol:
                continue
            sign = np.sign(n[2])
            floor = (Plane(n * sign, plane.offset * sign), inliers)
        elif abs(n[2]) < sin_tol and _is_panel(points[inliers], plane, cfg):
            # Inward: the bin's centre line (x = y = 0) is on the positive side.
            sign = 1.0 if plane.offset > 0.0 else -1.0
            faces.append((Plane(n * sign, plane.offset * sign), inliers))
    if floor is None:
        raise PerceptionError(
            f"no floor: no plane within {cfg.axis_tol} deg of horizontal with >= "
            f"{cfg.min_plane_points} of the {len(points)} cropped points"
        )
    return floor[0], floor[1], faces


def _ransac_plane(
    points: np.ndarray,
    normals: np.ndarray,
    pool: np.ndarray,
    seeds: np.ndarray,
    rng: np.random.Generator,
    threshold: float,
    hypotheses: int,
) -> tuple[Plane, np.ndarray]:
    """The plane through one of ``seeds`` (indices into ``points`` ``(N, 3)``) along its
    normal (``normals`` ``(N, 3)``) that most points of ``pool`` ``(N,)`` bool agree
    with: within ``threshold`` of it, normals within 25 degrees; and their indices."""
    picks = rng.choice(seeds, size=min(hypotheses, len(seeds)), replace=False)
    candidates = np.flatnonzero(pool)
    p, q = points[candidates], normals[candidates]
    n = normals[picks]
    offsets = -(n * points[picks]).sum(axis=1)
    agree = (np.abs(p @ n.T + offsets) < threshold) & (np.abs(q @ n.T) > np.cos(np.deg2rad(25.0)))
    best = int(agree.sum(axis=0).argmax())
    return Plane(n[best], float(offsets[best])), candidates[agree[:, best]]


def _fit_plane(points: np.ndarray) -> Plane:
    """Least-squares plane through ``points`` ``(N, 3)``, N >= 3."""
    centre = points.mean(axis=0)
    normal = np.linalg.svd(points - centre, full_matrices=False)[2][2]
    return Plane(normal, float(-normal @ centre))


def _is_panel(points: np.ndarray, plane: Plane, cfg: PerceptionConfig) -> bool:
    """Whether a vertical plane's inliers ``(N, 3)`` are a panel face: long enough, far
    enough from the bin's centre, and covering their bounding rectangle densely (RANSAC
    also finds planes that string together the edges of several surfaces: long, but
    sparse)."""
    tangent = np.array([-plane.normal[1], plane.normal[0], 0.0])
    tangent /= np.linalg.norm(tangent)
    # Percentiles: a few stray inliers must not stretch the rectangle.
    lo, hi = np.percentile(points @ tangent, [1.0, 99.0])
    bottom, top = np.percentile(points[:, 2], [1.0, 99.0])
    length, height = float(hi - lo), float(max(top - bottom, cfg.voxel))
    fill = len(points) * cfg.voxel**2 / (length * height) if length > 0.0 else 0.0
    return (
        length >= cfg.min_wall_extent
        and abs(plane.offset) >= cfg.min_wall_offset
        and fill >= cfg.min_wall_fill
    )


def _inner_faces(
    faces: list[tuple[Plane, np.ndarray]], cfg: PerceptionConfig
) -> tuple[list[tuple[Plane, np.ndarray]], np.ndarray]:
    """Of the parallel faces of one panel (normals within ``axis_tol``, offsets within
    ``same_panel``), the inner one (nearest the centre); and the indices of the other
    faces' inliers."""
    order = sorted(range(len(faces)), key=lambda k: faces[k][0].offset)
    inner: list[tuple[Plane, np.ndarray]] = []
    outer = [np.zeros(0, dtype=int)]
    for k in order:
        plane, idx = faces[k]
        same = [
            w
            for w, _ in inner
            if w.normal @ plane.normal > np.cos(np.deg2rad(cfg.axis_tol))
            and abs(w.offset - plane.offset) < cfg.same_panel
        ]
        if same:
            outer.append(idx)
        else:
            inner.append((plane, idx))
    return inner, np.concatenate(outer)


def _largest_cluster(points: np.ndarray, cfg: PerceptionConfig) -> np.ndarray:
    """Indices into ``points`` ``(N, 3)`` of its largest DBSCAN cluster (may be empty)."""
    if len(points) < cfg.cluster_min_points:
        return np.zeros(0, dtype=int)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    labels = np.asarray(cloud.cluster_dbscan(cfg.cluster_eps, cfg.cluster_min_points))
    if (labels < 0).all():
        return np.zeros(0, dtype=int)
    largest = np.bincount(labels[labels >= 0]).argmax()
    return np.flatnonzero(labels == largest)


def _object_normals(
    points: np.ndarray,
    views: tuple[tuple[np.ndarray, np.ndarray], ...],
    floor: Plane,
    cfg: PerceptionConfig,
) -> np.ndarray:
    """Unit outward normals ``(M, 3)`` of the object's points ``(M, 3)``.

    PCA over the object's own neighbours (the floor's would tilt those of its lowest
    strip), each turned toward a camera that saw the point: one with a point of its own
    within two voxels. A camera sees only surfaces that face it, so the orientation is
    exact wherever a camera saw the point; a point no view explains (none in practice:
    a fused point is an average of views' points in its voxel) faces away from the
    object's centroid.
    """
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    cloud.estimate_normals(
        o3d.geometry.KDTreeSearchParamHybrid(cfg.normal_radius, cfg.normal_max_nn)
    )
    normals = np.asarray(cloud.normals).copy()
    lo, hi = points.min(axis=0) - 2 * cfg.voxel, points.max(axis=0) + 2 * cfg.voxel
    best = np.zeros(len(points))
    toward = points - points.mean(axis=0)
    for position, view in views:
        near = view[((view >= lo) & (view <= hi)).all(axis=1)]
        near = near[floor.distance(near) > cfg.floor_margin]
        if len(near) == 0:
            continue
        gap, _ = cKDTree(near).query(points, distance_upper_bound=2 * cfg.voxel)
        ray = position - points
        ray /= np.linalg.norm(ray, axis=1, keepdims=True)
        facing = np.abs((normals * ray).sum(axis=1))
        # Among the cameras that saw a point, the one that faces it most squarely.
        use = np.isfinite(gap) & (facing > best)
        toward[use] = ray[use]
        best[use] = facing[use]
    flip = (normals * toward).sum(axis=1) < 0.0
    normals[flip] *= -1.0
    return normals / np.linalg.norm(normals, axis=1, keepdims=True)


def perceive(
    frames: Sequence[DepthFrame],
    calibration: Calibration,
    cfg: PerceptionConfig = PerceptionConfig(),
) -> FusedCloud:
    """Fuse and segment one capture (:func:`fuse`, then :func:`segment`)."""
    return segment(fuse(frames, calibration, cfg), cfg)


# -- tracking --------------------------------------------------------------------------


@dataclass(frozen=True)
class IcpResult:
    """The object's pose, ``pos`` ``(3,)`` and ``quat`` ``(4,)`` (w, x, y, z), with the
    fraction of visible model points matched (``fitness``) and their RMSE (m)."""

    pos: np.ndarray
    quat: np.ndarray
    fitness: float
    rmse: float


class IcpTracker:
    """Point-to-plane ICP of the object's model points onto its observed cloud.

    ``model``: surface samples in the object's frame (scaled to its size). Each stage
    of ``max_distances`` (coarse to fine correspondence radii, m) matches the model
    points that face one of the ``cameras`` ``(C, 3)`` at the current estimate and
    stand higher than ``floor_clearance`` above the floor (the lowest strip of the
    object merges with the floor plane and is never in the object cloud); the last
    stage's radius defines ``fitness``. A fit below ``min_fitness`` raises
    :class:`IcpDivergedError`; otherwise its pose initialises the next call.

    ``threads``: Open3D's threads during a fit. Its parallel sums change the pose's last
    bits from one call to the next on the same input; on one thread a fit is
    reproducible to the bit, which a replay of a recorded run needs
    (:mod:`sadem.real.tape`). ``None``: Open3D's own setting.
    """

    def __init__(
        self,
        model: SurfaceSamples,
        cameras: np.ndarray | None = None,
        max_distances: Sequence[float] = (0.03, 0.015, 0.008),
        max_iterations: int = 30,
        min_fitness: float = 0.5,
        floor_clearance: float = 0.01,
        threads: int | None = 1,
    ):
        self.model = model
        self.cameras = None if cameras is None else np.asarray(cameras, dtype=np.float64)
        self.max_distances = tuple(float(d) for d in max_distances)
        if not self.max_distances or min(self.max_distances) <= 0.0:
            raise ValueError(f"max_distances must be positive radii, got {max_distances!r}")
        self.max_iterations = max_iterations
        self.min_fitness = min_fitness
        self.floor_clearance = floor_clearance
        if threads is not None and threads < 1:
            raise ValueError(f"threads must be >= 1 or None, got {threads}")
        self.threads = threads
        self.pose: tuple[np.ndarray, np.ndarray] | None = None

    def reset(self, pos: np.ndarray, quat: np.ndarray) -> None:
        """Start the next :meth:`track` from this pose (e.g. the episode's initial one)."""
        self.pose = (np.asarray(pos, dtype=np.float64), np.asarray(quat, dtype=np.float64))

    def track(
        self,
        cloud: FusedCloud,
        init: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> IcpResult:
        """Fit the model to ``cloud.object_points`` from ``init`` (pos, quat) or the
        last pose.

        Raises:
            ValueError: no initial pose (neither ``init`` nor a previous track or reset).
            IcpDivergedError: fitness below ``min_fitness`` (the message gives it).
        """
        if init is not None:
            self.reset(*init)
        if self.pose is None:
            raise ValueError("IcpTracker needs an initial pose: call reset(pos, quat) first")
        target = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud.object_points))
        target.normals = o3d.utility.Vector3dVector(cloud.object_normals)
        transform = np.eye(4)
        transform[:3, :3] = quat_to_mat(self.pose[1])
        transform[:3, 3] = self.pose[0]
        estimation = o3d.pipelines.registration.TransformationEstimationPointToPlane()
        criteria = o3d.pipelines.registration.ICPConvergenceCriteria(
            max_iteration=self.max_iterations
        )
        result = None
        with _open3d_threads(self.threads):
            for radius in self.max_distances:
                source = self._expected(transform, cloud.floor)
                result = o3d.pipelines.registration.registration_icp(
                    source, target, radius, transform, estimation, criteria
                )
                transform = np.asarray(result.transformation)
        fitness, rmse = float(result.fitness), float(result.inlier_rmse)
        if fitness < self.min_fitness:
            raise IcpDivergedError(
                f"ICP diverged: fitness {fitness:.3f} < {self.min_fitness} (the fraction of "
                f"visible model points within {self.max_distances[-1]} m of the object cloud"
                f"), rmse {rmse * 1e3:.1f} mm; start from a closer pose"
            )
        pos, quat = transform[:3, 3].copy(), mat_to_quat(transform[:3, :3])
        self.pose = (pos, quat)
        return IcpResult(pos=pos, quat=quat, fitness=fitness, rmse=rmse)

    def _expected(self, transform: np.ndarray, floor: Plane) -> o3d.geometry.PointCloud:
        """The model points (object frame) that the cameras can see at ``transform``."""
        rot, pos = transform[:3, :3], transform[:3, 3]
        points = self.model.points @ rot.T + pos
        keep = floor.distance(points) > self.floor_clearance
        if self.cameras is not None:
            keep &= visible_mask(points, self.model.normals @ rot.T, self.cameras)
        if keep.sum() < 3:
            keep[:] = True
        return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(self.model.points[keep]))


@contextlib.contextmanager
def _open3d_threads(n: int | None) -> Iterator[None]:
    """Run Open3D on ``n`` threads inside the block (``None``: as it is)."""
    if n is None:
        yield
        return
    before = o3d.utility.get_max_threads()
    o3d.utility.set_max_threads(n)
    try:
        yield
    finally:
        o3d.utility.set_max_threads(before)
