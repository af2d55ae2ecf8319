"""The low-level task: initial and target poses, reward (Eq. 7) and success.

Initial pose: a stable, non-graspable pose (z axis not vertical, and no top grasp
fits, see :func:`sadem.priors.poses.initial_candidates`), drawn with the stable-pose
probabilities, at a random yaw and a random x, y that keeps the object
clear of the panels; the env then lets it settle.

Target pose: graspable (z up), yaw in [0, 2 pi), x, y in [-0.2, 0.2], chosen by the
action type as the paper's suggested-pose rule (under Eq. 6) would:

* ``poke``: the shortest movement. The object is tipped up in place: the smallest
  rotation that turns its z axis up (the tip over the edge that a poke rolls it over),
  its centre moved by the tip's natural roll (half the old plus half the new footprint
  along the tip direction), then perturbed by ``poke_jitter_xy`` and
  ``poke_jitter_yaw`` so that the agent must also place it.
* ``flip``: against the nearest *supporting* panel. The object is tipped over
  toward the panel, which catches it standing; the face that ends on top is the one
  facing away from the panel, so a panel supports the flip when the object's z axis
  points away from it (within ``flip_facing``). The target stands ``flip_gap`` off
  the panel, turned in the plane so that its z axis faced the panel's normal squarely,
  at the initial position's projection along the panel. When no panel supports it
  (z nearly vertical), the nearest panel is used.

Reward (Eq. 7): minus the mean distance between corresponding points of the object
at its current and its target pose, over a fixed set of surface points, taken to the
nearest of the target's equivalent poses under the shape's turn symmetries about its
z axis (a box half-turned on its target is on it; a cylinder at any yaw). Success: the
grasp condition holds (z up within ``upright_tol``) and that distance is below
``success_distance`` (3 cm). The envs, the success maps and the real pipeline share
this one definition.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sadem.core.geometry import Pose, mat_to_quat, rot_z, upright_rotation, wrap_angle, yaw_of
from sadem.core.types import ACTION_TYPES
from sadem.priors.grasp import GripperSpec, is_upright
from sadem.priors.poses import StablePoses, initial_candidates, rest_height
from sadem.sim.objects import ObjectSpec
from sadem.sim.scene import Panel


@dataclass(frozen=True)
class TaskConfig:
    """Task constants. Distances in metres, angles in radians."""

    max_steps: int = 10
    success_distance: float = 0.03
    upright_tol: float = np.deg2rad(20.0)
    target_limit: float = 0.2
    spawn_margin: float = 0.02
    poke_jitter_xy: float = 0.02
    poke_jitter_yaw: float = np.deg2rad(10.0)
    flip_facing: float = np.deg2rad(60.0)
    flip_gap: float = 0.002
    gripper: GripperSpec = GripperSpec()


def horizontal_radius(obj: ObjectSpec, rot: np.ndarray) -> float:
    """Largest horizontal distance of the hull from the centre of mass, rotated."""
    verts = obj.hull_vertices @ rot.T
    return float(np.linalg.norm(verts[:, :2], axis=1).max())


def sample_initial(
    obj: ObjectSpec,
    poses: StablePoses,
    panels: tuple[Panel, ...],
    rng: np.random.Generator,
    cfg: TaskConfig,
) -> Pose:
    """A random stable non-graspable pose inside the bin, clear of the panels."""
    candidates = initial_candidates(obj, cfg.gripper, cfg.upright_tol)
    p = poses.probabilities[candidates] / poses.probabilities[candidates].sum()
    k = candidates[rng.choice(len(candidates), p=p)]
    rot = rot_z(rng.uniform(0, 2 * np.pi)) @ poses.rotations[k]
    radius = horizontal_radius(obj, rot) + cfg.spawn_margin
    for _ in range(1000):
        xy = rng.uniform(-cfg.target_limit, cfg.target_limit, size=2)
        if all(panel.distance(xy) > radius for panel in panels):
            break
    else:
        xy = np.zeros(2)
    return Pose(np.r_[xy, poses.heights[k]], mat_to_quat(rot))


def poke_target(obj: ObjectSpec, init: Pose, rng: np.random.Generator, cfg: TaskConfig) -> Pose:
    """Tip up in place (smallest rotation to z up) plus a small random placement."""
    rot0 = init.rot
    up = upright_rotation(rot0)
    z0 = rot0[:, 2].copy()
    z0[2] = 0.0
    roll = np.zeros(2)
    if np.linalg.norm(z0) > 1e-6:
        # Poking the face that z points out of rolls the object the other way.
        u = z0[:2] / np.linalg.norm(z0[:2])
        verts = obj.hull_vertices
        before = (verts @ rot0.T)[:, :2] @ u
        after = (verts @ up.T)[:, :2] @ u
        # It pivots on its far bottom edge (the most -u point) and comes to rest with its
        # most +u point there.
        roll = u * (before.min() - after.max())
    yaw = yaw_of(up) + rng.uniform(-cfg.poke_jitter_yaw, cfg.poke_jitter_yaw)
    rot = rot_z(yaw) @ _yaw_free(up)
    r = cfg.poke_jitter_xy * np.sqrt(rng.uniform())
    phi = rng.uniform(0, 2 * np.pi)
    xy = init.pos[:2] + roll + r * np.array([np.cos(phi), np.sin(phi)])
    return _upright_pose(obj, rot, xy, cfg)


def flip_target(obj: ObjectSpec, init: Pose, panels: tuple[Panel, ...], cfg: TaskConfig) -> Pose:
    """Standing against the nearest panel that the object's z axis points away from."""
    z0 = init.rot[:, 2][:2]
    xy0 = init.pos[:2]
    facing = [
        p
        for p in panels
        if np.linalg.norm(z0) > 1e-6
        and (z0 / np.linalg.norm(z0)) @ np.asarray(p.normal) >= np.cos(cfg.flip_facing)
    ]
    panel = min(facing or panels, key=lambda p: float(p.distance(xy0)))
    normal = np.asarray(panel.normal)
    tangent = np.array([-normal[1], normal[0]])
    # Turn in the plane until the z axis points along the panel's normal, then tip.
    turn = 0.0
    if np.linalg.norm(z0) > 1e-6:
        turn = float(wrap_angle(np.arctan2(normal[1], normal[0]) - np.arctan2(z0[1], z0[0])))
    rot = upright_rotation(rot_z(turn) @ init.rot)
    verts = obj.hull_vertices @ rot.T
    depth = float(-(verts[:, :2] @ normal).min())
    along = float((xy0 - np.asarray(panel.centre)) @ tangent)
    half_along = float(np.abs(verts[:, :2] @ tangent).max())
    limit = max(0.0, panel.half_length - half_along)
    along = float(np.clip(along, -limit, limit))
    xy = np.asarray(panel.centre) + along * tangent + (depth + cfg.flip_gap) * normal
    return _upright_pose(obj, rot, xy, cfg)


def _yaw_free(up: np.ndarray) -> np.ndarray:
    """An upright orientation with its yaw removed (x axis heading along world x)."""
    return rot_z(-yaw_of(up)) @ up


def _upright_pose(obj: ObjectSpec, rot: np.ndarray, xy: np.ndarray, cfg: TaskConfig) -> Pose:
    xy = np.clip(xy, -cfg.target_limit, cfg.target_limit)
    return Pose(np.r_[xy, rest_height(obj, rot)], mat_to_quat(rot))


def sample_target(
    obj: ObjectSpec,
    init: Pose,
    action_type: str,
    panels: tuple[Panel, ...],
    rng: np.random.Generator,
    cfg: TaskConfig,
) -> Pose:
    if action_type == "poke":
        return poke_target(obj, init, rng, cfg)
    if action_type == "flip":
        return flip_target(obj, init, panels, cfg)
    raise ValueError(f"unknown action type {action_type!r}; use one of {ACTION_TYPES}")


def target_from_grid(obj: ObjectSpec, x: float, y: float, theta: float) -> Pose:
    """The z-up target at ``(x, y)`` with yaw ``theta`` (the success-map grid)."""
    return Pose(np.array([x, y, rest_height(obj, rot_z(theta))]), mat_to_quat(rot_z(theta)))


def turn_matrices(symmetries: np.ndarray | None) -> np.ndarray | None:
    """``(S, 3, 3)`` rotations about z by each angle of ``symmetries`` (rad), or None
    for a shape without turn symmetries (``None`` or a single angle)."""
    if symmetries is None or len(symmetries) <= 1:
        return None
    c, s = np.cos(symmetries), np.sin(symmetries)
    turns = np.zeros((len(symmetries), 3, 3))
    turns[:, 0, 0], turns[:, 0, 1], turns[:, 1, 0], turns[:, 1, 1] = c, -s, s, c
    turns[:, 2, 2] = 1.0
    return turns


def nearest_equivalent(
    points: np.ndarray, current: Pose, target: Pose, turns: np.ndarray | None
) -> tuple[float, np.ndarray]:
    """The mean distance of :func:`mean_distance` and the rotation ``(3, 3)`` of the
    equivalent target it is measured to (the target's rotation after the nearest of
    ``turns``, :func:`turn_matrices`, in the object frame; the target's own without
    turns), in one pass."""
    a = points @ current.rot.T + current.pos
    rot = target.rot
    if turns is None:
        b = points @ rot.T + target.pos
        return float(np.linalg.norm(a - b, axis=1).mean()), rot
    rots = rot @ turns
    b = points @ rots.transpose(0, 2, 1) + target.pos
    distances = np.linalg.norm(a - b, axis=2).mean(axis=1)
    best = int(np.argmin(distances))
    return float(distances[best]), rots[best]


def mean_distance(
    points: np.ndarray, current: Pose, target: Pose, symmetries: np.ndarray | None = None
) -> float:
    """Mean distance between object points ``(M, 3)`` (object frame) at two poses.

    With ``symmetries`` (turns about the object's z axis that map its shape onto itself,
    :attr:`~sadem.sim.objects.ObjectSpec.yaw_symmetries`), the distance to the nearest
    of the target's equivalent poses: a box that stands half-turned on its target is
    on it."""
    return nearest_equivalent(points, current, target, turn_matrices(symmetries))[0]


def nearest_target(
    points: np.ndarray, current: Pose, target: Pose, symmetries: np.ndarray | None
) -> Pose:
    """The equivalent of ``target`` (under ``symmetries``, as :func:`mean_distance`
    takes them) nearest ``current``: the pose whose points the goal flow points at, so
    that the observation aims where the reward and the success check measure."""
    turns = turn_matrices(symmetries)
    if turns is None:
        return target
    return Pose(
        target.pos.copy(), mat_to_quat(nearest_equivalent(points, current, target, turns)[1])
    )


def is_success(distance: float, current: Pose, cfg: TaskConfig) -> bool:
    return distance < cfg.success_distance and is_upright(current.quat, cfg.upright_tol)
