"""Rigid-body geometry on :class:`scipy.spatial.transform.Rotation`.

Quaternions are ``(w, x, y, z)``, MuJoCo's order (``scalar_first=True`` for SciPy);
rotation matrices are ``(3, 3)`` and act on column vectors, so a point cloud ``(N, 3)``
is moved by ``points @ rot.T + pos``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from sadem.core.types import float_array

__all__ = [
    "UP",
    "Pose",
    "axis_angle",
    "farthest_point_indices",
    "kabsch",
    "kabsch_batch",
    "mat_to_quat",
    "quat_to_mat",
    "quaternion_distance",
    "rot_z",
    "transform",
    "upright_rotation",
    "wrap_angle",
    "yaw_of",
]

UP = np.array([0.0, 0.0, 1.0])


def quat_to_mat(quat: np.ndarray) -> np.ndarray:
    """Rotation matrix ``(3, 3)`` of a quaternion ``(4,)`` (w, x, y, z; normalized here)."""
    return Rotation.from_quat(np.asarray(quat, dtype=np.float64), scalar_first=True).as_matrix()


def mat_to_quat(mat: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(4,)`` (w, x, y, z, with w >= 0) of a rotation matrix."""
    rotation = Rotation.from_matrix(np.asarray(mat, dtype=np.float64))
    return rotation.as_quat(canonical=True, scalar_first=True)


def rot_z(angle: float) -> np.ndarray:
    """Rotation ``(3, 3)`` by ``angle`` about the world z axis."""
    return Rotation.from_rotvec([0.0, 0.0, angle]).as_matrix()


def axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation ``(3, 3)`` about ``axis`` (any non-zero length) by ``angle``."""
    a = np.asarray(axis, dtype=np.float64)
    return Rotation.from_rotvec(angle * a / np.linalg.norm(a)).as_matrix()


def upright_rotation(rot: np.ndarray) -> np.ndarray:
    """The smallest rotation that turns the object's z axis (column 2 of ``rot``) up.

    Returns the new orientation ``(3, 3)``: for an object lying on its side this is the
    tip over the edge it would be poked over; its yaw follows from ``rot``.
    """
    z = rot[:, 2]
    axis = np.cross(z, UP)
    norm = np.linalg.norm(axis)
    if norm < 1e-9:
        return rot.copy() if z[2] > 0 else axis_angle(rot[:, 0], np.pi) @ rot
    angle = np.arctan2(norm, float(z @ UP))
    return axis_angle(axis, angle) @ rot


def yaw_of(rot: np.ndarray) -> float:
    """Yaw of an upright orientation: heading of its x axis in the plane."""
    return float(np.arctan2(rot[1, 0], rot[0, 0]))


def transform(points: np.ndarray, pos: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """Apply the pose (``pos`` (3,), ``rot`` (3, 3)) to ``points`` ``(N, 3)``."""
    return points @ rot.T + pos


def kabsch(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rigid transform ``(rot, trans)`` minimizing ``|rot @ s + trans - t|`` over rows.

    ``source`` and ``target`` are corresponding points ``(N, 3)``, ``N >= 3`` and not
    collinear.
    """
    cs, ct = source.mean(axis=0), target.mean(axis=0)
    rotation, _ = Rotation.align_vectors(target - ct, source - cs)
    rot = rotation.as_matrix()
    return rot, ct - rot @ cs


def kabsch_batch(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`kabsch` for a batch of point sets ``(B, N, 3)``: rotations ``(B, 3, 3)`` and
    translations ``(B, 3)``, by one batched SVD (many small fits at numpy speed)."""
    source = source.astype(np.float64)
    target = target.astype(np.float64)
    cs, ct = source.mean(axis=1, keepdims=True), target.mean(axis=1, keepdims=True)
    cov = np.swapaxes(target - ct, 1, 2) @ (source - cs)  # (B, 3, 3), batched BLAS
    u, _, vt = np.linalg.svd(cov)
    u[:, :, 2] *= np.sign(np.linalg.det(u @ vt))[:, None]  # a rotation, not a reflection
    rot = u @ vt
    return rot, ct[:, 0] - (rot @ cs[:, 0, :, None])[..., 0]


def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    """Angle(s) wrapped to [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi


def quaternion_distance(q1: np.ndarray, q2: np.ndarray) -> float | np.ndarray:
    """Geodesic angle (radians, in ``[0, pi]``) of the rotation between two orientations.

    The bi-invariant metric on SO(3), independent of the quaternions' signs; D^ori of
    Eq. 6. ``q1``, ``q2``: ``(..., 4)`` (w, x, y, z), broadcastable, normalized here; a
    ``float`` comes back for single quaternions.

    Raises:
        ValueError: NaN, a last axis other than 4, or a zero quaternion.
    """
    a = float_array("q1", q1)
    b = float_array("q2", q2)
    for name, q in (("q1", a), ("q2", b)):
        if q.shape[-1:] != (4,):
            raise ValueError(
                f"{name} must have shape (..., 4) in (w, x, y, z) order, got {q.shape}"
            )
        norm = np.linalg.norm(q, axis=-1)
        if (norm < 1e-12).any() or not np.isfinite(norm).all():
            raise ValueError(f"{name} contains a zero or non-finite quaternion: {q.tolist()!r}")
    a, b = np.broadcast_arrays(a, b)
    shape = a.shape[:-1]
    ra = Rotation.from_quat(a.reshape(-1, 4), scalar_first=True)
    rb = Rotation.from_quat(b.reshape(-1, 4), scalar_first=True)
    angle = (ra.inv() * rb).magnitude().reshape(shape)
    return float(angle) if angle.ndim == 0 else angle


def farthest_point_indices(points: np.ndarray, n: int, start: int) -> np.ndarray:
    """Indices ``(n,)`` of farthest-point sampling over ``points (M, 3)`` from ``start``.

    Once every point is taken (``n > M``) points repeat. The NumPy form for single
    clouds in the simulator (press points); the networks use the batched PyTorch form
    :func:`sadem.nets.pointnet2.farthest_point_sample`.
    """
    if n < 1 or len(points) == 0:
        raise ValueError(f"need n >= 1 and a non-empty cloud, got n={n}, {len(points)} points")
    chosen = [int(start)]
    gap = np.linalg.norm(points - points[start], axis=1)
    while len(chosen) < n:
        k = int(np.argmax(gap))
        chosen.append(k)
        gap = np.minimum(gap, np.linalg.norm(points - points[k], axis=1))
    return np.asarray(chosen)


@dataclass(frozen=True)
class Pose:
    """A world pose: position ``(3,)`` and quaternion ``(4,)`` (w, x, y, z)."""

    pos: np.ndarray
    quat: np.ndarray

    @property
    def rot(self) -> np.ndarray:
        return quat_to_mat(self.quat)
