"""Where the object is: a global ICP start, and pose comparisons up to its symmetries.

:func:`locate` needs no prior pose: it tries every stable pose of the object at a ring
of yaws on the observed cloud and keeps the fittest ICP result (the start of a real
episode, and the recovery when tracking from the last pose fails). A box looks the
same after a half turn about a face axis, so its pose is known up to those turns:
:func:`symmetries` finds them, :func:`symmetric_pose` and :func:`symmetric_angle`
compare poses up to them.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from sadem.core.geometry import Pose, mat_to_quat, quat_to_mat, quaternion_distance, rot_z
from sadem.priors.poses import stable_poses
from sadem.real.perception import FusedCloud, IcpDivergedError, IcpResult, IcpTracker
from sadem.sim.objects import ObjectSpec
from sadem.tasks.manipulate import mean_distance

__all__ = [
    "coverage",
    "follow",
    "locate",
    "score",
    "symmetric_angle",
    "symmetric_pose",
    "symmetries",
]


def symmetries(obj: ObjectSpec, tol: float = 0.001) -> np.ndarray:
    """The rotations ``(S, 3, 3)`` among the 24 of the cube group that map the object's
    convex hull vertices onto themselves (each within ``tol`` m of one): the identity
    and, for a box, its three half turns. Continuous symmetries (a cylinder's axis) are
    not in this group: a pose error about such an axis stays in the figures."""
    vertices = np.asarray(obj.hull_vertices, dtype=np.float64)
    tree = cKDTree(vertices)
    found = []
    for rot in Rotation.create_group("O").as_matrix():
        gaps, _ = tree.query(vertices @ rot.T)
        if gaps.max() < tol:
            found.append(rot)
    return np.array(found)


def symmetric_pose(points: np.ndarray, current: Pose, target: Pose, rotations: np.ndarray) -> Pose:
    """``current`` turned by the one of the object's ``rotations`` (:func:`symmetries`,
    in its frame) that brings it nearest ``target`` by
    :func:`~sadem.tasks.manipulate.mean_distance`: two poses of a box that differ by a
    half turn about a face axis put it in the same place."""
    poses = [Pose(current.pos, mat_to_quat(current.rot @ r)) for r in rotations]
    return min(poses, key=lambda pose: mean_distance(points, pose, target))


def symmetric_angle(current: Pose, truth: Pose, rotations: np.ndarray) -> float:
    """Angle (rad) between two orientations, minimised over the object's symmetries."""
    return min(
        float(quaternion_distance(mat_to_quat(current.rot @ r), truth.quat)) for r in rotations
    )


def locate(
    tracker: IcpTracker,
    cloud: FusedCloud,
    obj: ObjectSpec,
    yaws: int = 12,
    near: Pose | None = None,
    tie: float = 0.02,
) -> tuple[IcpResult, float]:
    """A global ICP start: each stable pose of ``obj`` at ``yaws`` yaws, centred on the
    object cloud's horizontal median at its rest height, refined by ``tracker``. Returns
    the best result and its :func:`score` (ICP's fitness times the share of the cloud
    that the model explains), and makes it the tracker's pose; with ``near`` (e.g. the
    last known pose), of the results within ``tie`` of the best score the one whose
    orientation is nearest it, so that a symmetric object keeps its labelling from step
    to step.

    Raises:
        IcpDivergedError: no start reached the tracker's ``min_fitness``.
    """
    poses = stable_poses(obj)
    centre = np.median(cloud.object_points, axis=0)
    fits = []
    last_error: IcpDivergedError | None = None
    for k in range(len(poses.probabilities)):
        for yaw in np.arange(yaws) * (2 * np.pi / yaws):
            rot = rot_z(yaw) @ poses.rotations[k]
            pos = np.array([centre[0], centre[1], poses.heights[k]])
            try:
                fits.append(tracker.track(cloud, init=(pos, mat_to_quat(rot))))
            except IcpDivergedError as exc:
                last_error = exc
    if not fits:
        raise IcpDivergedError(
            f"no start of {len(poses.probabilities)} stable poses x {yaws} yaws fitted the "
            f"object cloud ({len(cloud.object_points)} points): {last_error}"
        )
    scores = [score(tracker, cloud, fit) for fit in fits]
    k = int(np.argmax(scores))
    if near is not None:
        close = [i for i, value in enumerate(scores) if value >= scores[k] - tie]
        k = min(close, key=lambda i: float(quaternion_distance(fits[i].quat, near.quat)))
    tracker.reset(fits[k].pos, fits[k].quat)
    return fits[k], scores[k]


def score(tracker: IcpTracker, cloud: FusedCloud, fit: IcpResult) -> float:
    """How well ``fit`` explains ``cloud`` both ways: ICP's fitness times
    :func:`coverage`."""
    return fit.fitness * coverage(tracker, cloud, fit)


def coverage(tracker: IcpTracker, cloud: FusedCloud, fit: IcpResult) -> float:
    """The fraction of the object cloud's points within the tracker's finest radius of
    the model at ``fit``'s pose: ICP's fitness counts the model points that found the
    cloud, this counts the cloud points that the model explains. A pose that fits a
    part of the cloud well (an object cut off by a panel) leaves the rest unexplained."""
    model = tracker.model.points @ quat_to_mat(fit.quat).T + fit.pos
    gaps, _ = cKDTree(model).query(cloud.object_points)
    return float(np.mean(gaps < tracker.max_distances[-1]))


def follow(
    tracker: IcpTracker,
    cloud: FusedCloud,
    obj: ObjectSpec,
    relocate_fitness: float = 0.9,
    yaws: int = 12,
) -> tuple[Pose, bool]:
    """The object's pose in ``cloud``: ICP from the tracker's last pose; where that
    diverges or fits less than ``relocate_fitness`` (a push can turn the object by 90
    degrees, beyond ICP's basin), :func:`locate` near the last pose too, and the better
    of the two by :func:`score`. Returns the pose (also the tracker's) and whether it
    relocated.

    Raises:
        IcpDivergedError: neither tracking nor relocating fits the cloud.
    """
    last = Pose(*tracker.pose)
    try:
        fit = tracker.track(cloud)
    except IcpDivergedError:
        fit = None
    if fit is not None and fit.fitness >= relocate_fitness:
        return Pose(fit.pos, fit.quat), False
    candidates = [] if fit is None else [(score(tracker, cloud, fit), fit)]
    try:
        found, value = locate(tracker, cloud, obj, yaws, near=last)
        candidates.append((value, found))
    except IcpDivergedError:
        if not candidates:
            raise
    best = max(candidates, key=lambda pair: pair[0])[1]
    tracker.reset(best.pos, best.quat)
    return Pose(best.pos, best.quat), True
