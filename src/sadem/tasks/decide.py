"""The high-level task (Sec. IV-B): the suggested pose and the named terms of Eq. 6.

Eq. 6 rewards a planned target pose by ``S * exp(-(phi1 D_ori + phi2 D_pos)) + R_col - 1``:
``S`` is Eq. 5 read from the success maps (:mod:`sadem.reward`); the distances are to
the *suggested pose* of the chosen strategy, the rule of Sec. IV-B that the low-level
targets follow too (:mod:`sadem.tasks.manipulate`); ``R_col`` penalizes a plan that
intersects the environment cloud. Each term is a pure function here.

Units SI; quaternions ``(w, x, y, z)``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.spatial
from numpy.typing import ArrayLike, NDArray

from sadem.core.geometry import Pose
from sadem.core.types import (
    PLANE,
    check_choice,
    check_unit_interval,
    finite_scalar,
    float_array,
    scalar_or_array,
)
from sadem.sim.objects import ObjectSpec
from sadem.sim.scene import Panel
from sadem.tasks.manipulate import TaskConfig, flip_target, poke_target

__all__ = [
    "HighLevelRewardConfig",
    "high_level_reward",
    "intersects_environment",
    "plan_collides",
    "position_distance",
    "suggested_pose",
]


@dataclass(frozen=True)
class HighLevelRewardConfig:
    """Constants of the reward (Eq. 5-6) that the paper leaves open.

    * ``phi1`` (1 / rad): ``exp(-phi1 D_ori)`` is 0.59 at 30 degrees off the suggested
      orientation and 0.04 upside down, so orientation dominates the shaping.
    * ``phi2`` (1 / m): ``exp(-phi2 D_pos)`` is 0.37 at 10 cm from the suggested position
      (a map cell is 4 cm); D_pos is measured in the plane (x, y), since the planned z
      follows from the orientation (the rest height).
    * ``r_col``: -1, so a colliding plan always scores below every non-colliding one
      (those lie in [-1, 0]).
    * ``k_low``, ``k_high`` (N/m): Eq. 5's transition thresholds. Soft objects have k_s
      log-uniform in [100, 1000] N/m (:class:`~sadem.sim.stiffness.StiffnessRange`):
      below ``k_low = 200`` (pure S_flip) about a third of them, the rest inside the
      transition 200-1000 N/m; rigid objects (inf) take S_poke.
    * ``kappa_distance``: Eq. 5's kappa measured in normalized stiffness (see
      :func:`sadem.reward.continuous.success_rate`), so Table 1's kappa constants are
      unit-free; Table 1's kappa and sigma constants are the defaults of
      ``success_rate``.
    * ``collision_tolerance`` (m): the planned object may touch the floor and the
      panels; deeper than 5 mm into the environment cloud counts as a collision.
    * ``continuous``: Eq. 5's blend of the two maps; ``False`` switches between them at
      the midpoint of the thresholds with no transition (the "discrete rewards"
      ablation, :func:`sadem.reward.continuous.success_rate_discrete`).
    * ``n_collision_points``, ``collision_wall_fraction``: the collision test uses a
      denser environment cloud of the same layout (2048 points, half on the panels:
      about one per cm^2 of panel), since the observed 256 points are ~5 cm apart.
    """

    phi1: float = 1.0
    phi2: float = 10.0
    r_col: float = -1.0
    k_low: float = 200.0
    k_high: float = 1000.0
    kappa_distance: str = "normalized"
    collision_tolerance: float = 0.005
    n_collision_points: int = 2048
    collision_wall_fraction: float = 0.5
    continuous: bool = True


def high_level_reward(
    s: ArrayLike,
    d_ori: ArrayLike,
    d_pos: ArrayLike,
    collides: ArrayLike,
    phi1: float,
    phi2: float,
    r_col: float,
) -> float | NDArray[np.float64]:
    """Reward of the high-level agent, Eq. 6: ``S * exp(-(phi1 D_ori + phi2 D_pos)) + R_col - 1``.

    ``R_col`` is ``r_col`` where ``collides`` is true and 0 elsewhere. ``r_col`` is the
    value *added* (Eq. 6 writes ``+ R_col`` and calls it a penalty), so it must be
    ``<= 0``, e.g. ``-1.0``. Without collision the reward lies in ``[-1, 0]``: 0 for a
    certain success exactly at the suggested pose.

    Args:
        s: success rate S of Eq. 5 at the planned pose, in ``[0, 1]``.
        d_ori: orientation distance to the suggested orientation (radians, ``>= 0``),
            e.g. :func:`quaternion_distance`.
        d_pos: position distance to the suggested position (metres, ``>= 0``), e.g.
            :func:`position_distance`.
        collides: whether the planned object intersects P^env, e.g.
            :func:`intersects_environment`; bool.
        phi1: weight of the orientation distance (``>= 0``; the paper gives no values).
        phi2: weight of the position distance (``>= 0``; the paper gives no values).
        r_col: collision penalty, ``<= 0``.

    All array arguments broadcast; a ``float`` comes back when all are scalars.

    Raises:
        ValueError: NaN, ``s`` outside ``[0, 1]``, negative distances or weights,
            ``r_col > 0``, or a non-boolean ``collides``.
    """
    s_arr = float_array("s", s)
    check_unit_interval("s", s_arr)
    d_ori_arr = float_array("d_ori", d_ori)
    d_pos_arr = float_array("d_pos", d_pos)
    for name, array in (("d_ori", d_ori_arr), ("d_pos", d_pos_arr)):
        if (array < 0.0).any():
            raise ValueError(f"{name} must be >= 0, got {array[array < 0.0].ravel()[:5]}")
    collides_arr = np.asarray(collides)
    if collides_arr.dtype != np.bool_:
        raise ValueError(f"collides must be boolean, got dtype {collides_arr.dtype}")
    phi1 = finite_scalar("phi1", phi1)
    phi2 = finite_scalar("phi2", phi2)
    r_col = finite_scalar("r_col", r_col)
    if phi1 < 0.0 or phi2 < 0.0:
        raise ValueError(f"phi1 and phi2 must be >= 0, got phi1={phi1}, phi2={phi2}")
    if r_col > 0.0:
        raise ValueError(f"r_col is a penalty added to the reward and must be <= 0, got {r_col}")
    s_arr, d_ori_arr, d_pos_arr, collides_arr = np.broadcast_arrays(
        s_arr, d_ori_arr, d_pos_arr, collides_arr
    )
    reward = (
        s_arr * np.exp(-(phi1 * d_ori_arr + phi2 * d_pos_arr))
        + np.where(collides_arr, r_col, 0.0)
        - 1.0
    )
    return scalar_or_array(reward)


def position_distance(p1: ArrayLike, p2: ArrayLike) -> float | NDArray[np.float64]:
    """Euclidean distance D^pos (metres) between positions ``(..., D)``, D = 2 or 3."""
    a = float_array("p1", p1)
    b = float_array("p2", p2)
    if a.shape[-1:] != b.shape[-1:] or a.ndim == 0:
        raise ValueError(f"p1 and p2 must share a last axis of size D, got {a.shape}, {b.shape}")
    return scalar_or_array(np.linalg.norm(a - b, axis=-1))


def intersects_environment(
    object_points: ArrayLike,
    env_points: ArrayLike,
    env_labels: ArrayLike,
    *,
    plane_label: float = PLANE,
    floor_z: float | None = None,
    tolerance: float = 0.005,
) -> bool:
    """Whether the planned object intersects P^env (the trigger of R^col in Eq. 6).

    Two cheap tests, either of which reports an intersection:

    1. Floor: an object point lies more than ``tolerance`` below the floor plane.
       The floor height is ``floor_z`` if given, else the median z of the points
       labelled ``plane_label`` (the median is robust to a few mislabelled points).
    2. Penetration: an environment point (any label: panels, bin walls, the floor) lies
       inside the convex hull of the object points by more than ``tolerance``. For a
       point inside a convex polytope the distance to its boundary is
       ``-max_f(n_f . p + d_f)`` over the hull facets, so the test is exact for the hull.

    The tolerance is what lets the object *touch* the floor and a panel: the flip
    strategy's suggested pose is flush against a panel, and that must not be penalized.
    The hull over-approximates non-convex objects; for those call this once per convex
    part and combine with ``any``. Fewer than four or coplanar object points have no
    volume, so only the floor test applies to them.

    Args:
        object_points: the planned object's points in the world frame, ``(M, 3)``.
        env_points: the environment cloud P^env, ``(N, 3)``.
        env_labels: integer segment labels ``(N,)``; ``plane_label`` marks the floor.
        plane_label: label of the floor (plane) subset.
        floor_z: floor height; derived from the plane points when ``None``.
        tolerance: penetration depth (metres, ``>= 0``) below which contact is allowed.

    Raises:
        ValueError: bad shapes, NaN/inf points, a negative tolerance, or no plane
            points when ``floor_z`` is ``None``.
    """
    obj = float_array("object_points", object_points)
    env = float_array("env_points", env_points)
    labels = np.asarray(env_labels)
    if obj.ndim != 2 or obj.shape[1] != 3 or obj.shape[0] == 0:
        raise ValueError(f"object_points must have shape (M, 3) with M >= 1, got {obj.shape}")
    if env.ndim != 2 or env.shape[1] != 3:
        raise ValueError(f"env_points must have shape (N, 3), got {env.shape}")
    if labels.shape != (env.shape[0],):
        raise ValueError(f"env_labels must have shape ({env.shape[0]},), got {labels.shape}")
    if not (np.isfinite(obj).all() and np.isfinite(env).all()):
        raise ValueError("object_points and env_points must be finite")
    tolerance = finite_scalar("tolerance", tolerance)
    if tolerance < 0.0:
        raise ValueError(f"tolerance must be >= 0, got {tolerance}")
    if floor_z is None:
        plane = env[labels == plane_label]
        if plane.shape[0] == 0:
            raise ValueError(
                f"no environment point has plane_label={plane_label}; pass floor_z explicitly"
            )
        floor = float(np.median(plane[:, 2]))
    else:
        floor = finite_scalar("floor_z", floor_z)

    if (obj[:, 2] < floor - tolerance).any():
        return True

    # Only points inside the object's bounding box can be inside its hull; this keeps
    # the (N, F) facet test small for a large environment cloud.
    low, high = obj.min(axis=0), obj.max(axis=0)
    candidates = env[((env >= low) & (env <= high)).all(axis=1)]
    if candidates.shape[0] == 0:
        return False
    try:
        hull = scipy.spatial.ConvexHull(obj)
    except scipy.spatial.QhullError:
        return False  # degenerate (flat or too few points): no volume to penetrate
    normals, offsets = hull.equations[:, :3], hull.equations[:, 3]
    depth = -(candidates @ normals.T + offsets).max(axis=1)
    return bool((depth > tolerance).any())


def suggested_pose(
    obj: ObjectSpec, initial: Pose, panels: tuple[Panel, ...], action_type: str, task: TaskConfig
) -> Pose:
    """The suggested target pose of ``action_type`` from ``initial`` (Sec. IV-B).

    The rule the low-level targets follow, without their placement jitter: poke tips the
    object up in place, flip stands it against the nearest supporting panel.
    """
    check_choice("action_type", action_type, ("poke", "flip"))
    if action_type == "flip":
        return flip_target(obj, initial, panels, task)
    exact = replace(task, poke_jitter_xy=0.0, poke_jitter_yaw=0.0)
    # Without jitter the generator is only consumed, so a fixed one keeps the caller's.
    return poke_target(obj, initial, np.random.default_rng(0), exact)


def plan_collides(
    obj: ObjectSpec,
    planned: Pose,
    env_points: np.ndarray,
    env_labels: np.ndarray,
    tolerance: float,
) -> bool:
    """R^col's trigger: whether any convex part of ``obj`` at ``planned`` penetrates the
    environment cloud ``(N, 3)`` (labels ``(N,)``) by more than ``tolerance`` (m)."""
    for part in obj.parts:
        hull = np.asarray(part.trimesh().convex_hull.vertices)
        world = hull @ planned.rot.T + planned.pos
        if intersects_environment(world, env_points, env_labels, floor_z=0.0, tolerance=tolerance):
            return True
    return False
