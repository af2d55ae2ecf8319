"""Scripted reference strategies: hand-written policies that use only observations and
the public action (contact point index + direction).

:class:`ScriptedPolicy` is their :class:`~sadem.policies.base.Policy`. They are the
physics check's yardstick (``sadem check-physics``) and a baseline: if
they cannot poke a rigid box up, or flip it against a panel, the simulation is wrong,
not the learner.

* :func:`poke_action`: tip the object up where it lies by pushing high on the face
  that must end on top (the pushed face rolls up), then place it with planar pushes.
* :func:`flip_action`: turn the lying object square to the panel next to the target,
  slide it to one object height off the panel, then tip it over toward the panel, which
  catches it standing (the face away from the panel ends on top), then place it with
  planar pushes.

The object's pose relative to its target comes from the goal flow (Kabsch fit of the
current points onto current + flow), its z axis from that rotation (the target has z
up).

:class:`ScriptedPolicy` plays :func:`poke_action` at either action type's target: at a
flip's target (standing against a panel) tipping the object up where it lies and
sliding it there succeeds more often in this simulator than tipping it against the
panel (400 validation scenes of the box: flip episodes 0.84 against 0.49 rigid, 0.46
against 0.25 soft). :func:`flip_action` stays the physics check's flip.

:func:`scripted_hint` writes :class:`ScriptedPolicy`'s action as a per-point feature,
and :class:`ScriptedHint` adds it to Manipulate-v0's observation (key
:data:`~sadem.envs.manipulate.HINT`), for the agents that read it (the
``cpu-object-stiffness-hint`` preset).
"""

from __future__ import annotations

from typing import NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sadem.core.geometry import kabsch
from sadem.core.types import WALL, check_choice
from sadem.envs.manipulate import HINT

STROKE = 0.06  # three 2 cm strides


class PoseError(NamedTuple):
    """The object relative to its target, from the observation alone.

    ``z_axis`` (3,): the object's z axis in the world (the target has it up);
    ``centre`` (3,): the centre of the visible points' bounding box;
    ``shift`` (3,): where that centre must go; ``yaw``: the turn about world z left.
    """

    z_axis: np.ndarray
    centre: np.ndarray
    shift: np.ndarray
    yaw: float


def _pose_error(obs: dict) -> PoseError:
    points = obs["object_points"].astype(np.float64)
    goal = points + obs["goal_flow"].astype(np.float64)
    rot, trans = kabsch(points, goal)
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre = (lo + hi) / 2
    return PoseError(
        z_axis=rot.T @ np.array([0.0, 0.0, 1.0]),
        centre=centre,
        shift=(rot @ centre + trans) - centre,
        yaw=float(np.arctan2(rot[1, 0], rot[0, 0])),
    )


def _action(index: int, direction: np.ndarray) -> np.ndarray:
    direction = np.asarray(direction, dtype=np.float64)
    return np.r_[float(index), direction / np.linalg.norm(direction)].astype(np.float32)


def _push_for(distance: float, towards: np.ndarray) -> np.ndarray:
    """A direction that moves the contact ``distance`` horizontally along ``towards``
    during the fixed stroke, by tilting the rest of the stroke upward."""
    c = float(np.clip(distance / STROKE, 0.2, 1.0))
    return np.r_[c * towards[:2], np.sqrt(1.0 - c * c)]


def _reachable(obs: dict) -> np.ndarray:
    """Points whose pre-contact pose is clear of the panels (the primitive refuses the
    others): the finger 4 cm out along the normal, and the 9 x 3 cm palm above it, which
    does not turn with the push, while it is lower than the panels."""
    points = obs["object_points"].astype(np.float64)
    normals = obs["object_normals"].astype(np.float64)
    walls = obs["env_points"][obs["env_labels"] == WALL].astype(np.float64)
    pre = points + 0.04 * normals
    delta = pre[:, None, :2] - walls[None, :, :2]
    finger_clear = np.linalg.norm(delta, axis=2).min(axis=1) > 0.02
    palm_low = pre[:, 2] + PALM_HEIGHT < walls[:, 2].max()
    in_palm = (np.abs(delta[..., 0]) < PALM_HALF[0]) & (np.abs(delta[..., 1]) < PALM_HALF[1])
    palm_clear = ~palm_low | ~in_palm.any(axis=1)
    return finger_clear & palm_clear


PALM_HEIGHT = 0.08
PALM_HALF = (0.06, 0.05)  # wider than the palm: the wall points are a sparse sample


def _pick(points: np.ndarray, mask: np.ndarray, score: np.ndarray) -> int | None:
    idx = np.flatnonzero(mask)
    if len(idx) == 0:
        return None
    return int(idx[np.argmin(score[idx])])


def _horizontal(v: np.ndarray) -> np.ndarray:
    h = np.array([v[0], v[1], 0.0])
    n = np.linalg.norm(h)
    return h / n if n > 1e-9 else h


def _side_points(obs: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points, normals and a mask of reachable points low on the object's sides."""
    points = obs["object_points"].astype(np.float64)
    normals = obs["object_normals"].astype(np.float64)
    side = (
        (np.abs(normals[:, 2]) < 0.3) & _reachable(obs) & (points[:, 2] < 0.45 * points[:, 2].max())
    )
    return points, normals, side


def turn_push(obs: dict, yaw: float, centre: np.ndarray) -> np.ndarray | None:
    """Turn the object by about ``yaw`` in the plane: push low on a side, far from the
    centre, with the torque's sign; None when no reachable side point turns it so."""
    points, normals, side = _side_points(obs)
    rel = points[:, :2] - centre[:2]
    push = -normals[:, :2]
    torque = rel[:, 0] * push[:, 1] - rel[:, 1] * push[:, 0]
    radius = float(np.linalg.norm(rel, axis=1).max())
    ok = side & (np.sign(torque) == np.sign(yaw)) & (np.abs(torque) > 0.4 * radius)
    i = _pick(points, ok, -np.abs(torque) + 0.5 * points[:, 2])
    if i is None:
        return None
    return _action(i, _push_for(abs(yaw) * abs(torque[i]) * 0.8, _horizontal(-normals[i])))


def slide_push(obs: dict, shift: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Slide the object by ``shift`` (x, y): push low on its side through its centre."""
    points, normals, side = _side_points(obs)
    direction = _horizontal(shift)
    rel = points[:, :2] - centre[:2]
    push = -normals[:, :2]
    offset = np.abs(rel[:, 0] * direction[1] - rel[:, 1] * direction[0])
    i = _pick(points, side & (push @ direction[:2] > 0.85), offset + 0.3 * points[:, 2])
    if i is None:
        # Nothing reachable faces the way to go: push from the best-aligned reachable side.
        i = _pick(points, side, -(push @ direction[:2]))
        if i is None:
            i = int(np.argmax(push @ direction[:2]))
        direction = _horizontal(-normals[i])
    return _action(i, _push_for(float(np.linalg.norm(shift[:2])), direction))


def planar_push(obs: dict, yaw_tol: float = np.deg2rad(8.0)) -> np.ndarray:
    """Slide an upright object toward its target: turn it when the yaw error dominates,
    otherwise push through its centre, low on its side."""
    _, centre, shift, yaw = _pose_error(obs)
    radius = float(np.linalg.norm(obs["object_points"][:, :2] - centre[:2], axis=1).max())
    if abs(yaw) > yaw_tol and abs(yaw) * radius > np.linalg.norm(shift[:2]):
        action = turn_push(obs, yaw, centre)
        if action is not None:
            return action
    return slide_push(obs, shift, centre)


POKE_ELEVATION = np.deg2rad(20.0)
POKE_BAND = 0.006
"""Metres below the top of the pushed face within which the poke picks its point (the
most central one there)."""


def poke_action(obs: dict, band: float = POKE_BAND) -> np.ndarray:
    """Tip the object up (push high on the face its z axis points out of, forward and
    upward so that the finger follows the face as it rises), then place it. The point is
    the most central one within ``band`` metres of the face's top."""
    z_axis, centre, shift, _ = _pose_error(obs)
    if z_axis[2] > np.cos(np.deg2rad(25.0)):
        return planar_push(obs)
    points = obs["object_points"].astype(np.float64)
    normals = obs["object_normals"].astype(np.float64)
    u = _tip_axis(z_axis, points, shift)
    on_face = normals @ u > 0.8
    if not on_face.any():
        on_face = normals @ u > 0.3
    top = points[on_face, 2].max() if on_face.any() else points[:, 2].max()
    lateral = np.abs((points[:, :2] - centre[:2]) @ np.array([-u[1], u[0]]))
    i = _pick(points, on_face & (points[:, 2] > top - band), lateral)
    if i is None:
        i = int(np.argmax(points[:, 2]))
    return _action(i, -np.cos(POKE_ELEVATION) * u + np.r_[0.0, 0.0, np.sin(POKE_ELEVATION)])


def _tip_axis(z_axis: np.ndarray, points: np.ndarray, shift: np.ndarray) -> np.ndarray:
    """The horizontal direction the poke pushes against (it tips the object toward minus
    it): the z axis's, unless the object lies upside down, where that is noise; then the
    footprint's short axis (the object falls onto its long side) turned so that the tip
    moves it toward its target."""
    if np.linalg.norm(z_axis[:2]) > UPSIDE_DOWN_TOL:
        return _horizontal(z_axis)
    xy = points[:, :2] - points[:, :2].mean(axis=0)
    short = np.linalg.svd(xy, full_matrices=False)[2][1]
    u = np.r_[short, 0.0]
    return u if u[:2] @ shift[:2] < 0 else -u


UPSIDE_DOWN_TOL = 0.1  # the z axis within about 6 degrees of straight down


def _panel_normal(obs: dict, near_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inward normal (3,) and a point of the panel nearest to ``near_xy``."""
    walls = obs["env_points"][obs["env_labels"] == WALL].astype(np.float64)
    w = walls[np.argmin(np.linalg.norm(walls[:, :2] - near_xy, axis=1))]
    close = walls[np.linalg.norm(walls[:, :2] - w[:2], axis=1) < 0.08]
    # The panel's face direction is the principal axis of its nearby points.
    xy = close[:, :2] - close[:, :2].mean(axis=0)
    tangent = (
        np.linalg.svd(xy, full_matrices=False)[2][0] if len(close) > 2 else np.array([1.0, 0.0])
    )
    normal = np.array([-tangent[1], tangent[0]])
    if normal @ (near_xy - w[:2]) < 0:
        normal = -normal
    return np.r_[normal, 0.0], w


def flip_action(obs: dict, band: float = POKE_BAND) -> np.ndarray:
    """Turn the lying object until the face that must end on top faces away from the
    panel by its target, bring it one height off the panel, then tip it over toward the
    panel (:func:`poke_action` with ``band``), which catches it standing; then place it."""
    z_axis, centre, shift, _ = _pose_error(obs)
    if z_axis[2] > np.cos(np.deg2rad(25.0)):
        return planar_push(obs)
    points = obs["object_points"].astype(np.float64)
    n, wall_point = _panel_normal(obs, centre[:2] + shift[:2])
    u = _horizontal(z_axis)
    misalignment = float(np.arctan2(u[0] * n[1] - u[1] * n[0], u @ n))
    if abs(misalignment) > FLIP_YAW_TOL:
        action = turn_push(obs, misalignment, centre)
        if action is not None:
            return action
    gap = float(((points - wall_point) @ n).min())
    height = float(points[:, 2].max())
    excess = gap - (height - FLIP_LANDING_SLACK)
    if excess > FLIP_GAP_TOL:
        return slide_push(obs, -excess * n[:2], centre)
    return poke_action(obs, band)


FLIP_YAW_TOL = np.deg2rad(12.0)
FLIP_LANDING_SLACK = 0.005
FLIP_GAP_TOL = 0.015


STRATEGIES = {"poke": poke_action, "flip": flip_action}
"""Each strategy by name (``ScriptedPolicy(strategy)``)."""


class ScriptedPolicy:
    """One scripted strategy at every step (:data:`STRATEGIES`): ``"poke"`` by default,
    toward either action type's target (a flip's too, see the module's note), or
    ``"flip"``, the panel flip.

    ``poke_band`` (metres, default :data:`POKE_BAND` when the policy is made): how far
    below the top of the pushed face the poke may press.

    Deterministic: the same observation gives the same action.
    """

    def __init__(self, strategy: str = "poke", poke_band: float | None = None) -> None:
        check_choice("strategy", strategy, tuple(STRATEGIES))
        self.strategy = strategy
        self.poke_band = POKE_BAND if poke_band is None else float(poke_band)
        if not 0.0 < self.poke_band < 0.1:
            raise ValueError(f"poke_band must be in (0, 0.1) m, got {poke_band}")

    def act(self, obs: dict) -> np.ndarray:
        return STRATEGIES[self.strategy](obs, self.poke_band)


HINT_RADIUS = 0.01  # metres: the bump's width, the 1 cm that counts as the same point


def scripted_hint(obs: dict) -> np.ndarray:
    """``(N_o, 4)`` float32: :class:`ScriptedPolicy`'s action at ``obs`` as a per-point
    feature: column 0 is ``exp(-(d / 1 cm)^2)`` of each point's distance ``d`` to the
    proposed point, columns 1-3 the proposed direction at every point.

    A function of the observation alone, so an agent that reads it sees the reference
    strategy's choice without having to rediscover it."""
    action = ScriptedPolicy().act(obs)
    points = np.asarray(obs["object_points"], dtype=np.float64)
    d = np.linalg.norm(points - points[int(action[0])], axis=1)
    bump = np.exp(-((d / HINT_RADIUS) ** 2))
    return np.column_stack([bump, np.broadcast_to(action[1:], (len(points), 3))]).astype(np.float32)


def hint_space(n_object_points: int) -> spaces.Box:
    """The observation space of :data:`HINT` for ``n_object_points`` points."""
    low = np.tile(np.array([0.0, -1.0, -1.0, -1.0], np.float32), (n_object_points, 1))
    return spaces.Box(low, np.ones_like(low), dtype=np.float32)


class ScriptedHint(gym.ObservationWrapper):
    """Manipulate-v0 with the :data:`HINT` key added to every observation."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        observed = dict(env.observation_space.spaces)
        observed[HINT] = hint_space(observed["object_points"].shape[0])
        self.observation_space = spaces.Dict(observed)

    def observation(self, observation: dict) -> dict:
        return {**observation, HINT: scripted_hint(observation)}
