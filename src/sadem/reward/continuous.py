"""The high-level agent's reward: Eq. 5 (continuous success rate) and Eq. 6 (reward).

Everything here is a pure NumPy function of its arguments (no simulator, no state), so it
can be unit-tested by hand and evaluated on whole batches at once.

Conventions
-----------
- Units SI: metres, radians, the stiffness coefficient ``k_s`` in whatever unit the
  thresholds ``k_low`` / ``k_high`` use (the simulator's N/m).
- Quaternions are ``(w, x, y, z)``, MuJoCo's order, shape ``(..., 4)``; they need not be
  normalized (they are normalized here) but must not be zero.
- Yaw ``theta_z`` is the rotation about the world z axis of an object whose canonical z
  axis is vertical (the "graspable pose" of Sec. IV-B).
- Success rates are in ``[0, 1]``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.spatial
from numpy.typing import ArrayLike, NDArray
from scipy.special import expit

__all__ = [
    "ENV_LABEL_PLANE",
    "ENV_LABEL_WALL",
    "Panel",
    "SuggestedPose",
    "high_level_reward",
    "intersects_environment",
    "position_distance",
    "quaternion_distance",
    "quaternion_from_yaw",
    "success_rate",
    "success_rate_discrete",
    "suggest_flip_pose",
    "suggest_poke_pose",
    "suggested_pose",
]

# Labels of the segmented environment cloud P^env (Sec. IV-B: "plane" and "walls").
ENV_LABEL_PLANE = 0
ENV_LABEL_WALL = 1

KappaDistance = Literal["raw", "normalized"]


def _float_array(name: str, value: ArrayLike) -> NDArray[np.float64]:
    """``value`` as a float array, refusing NaN (which would silently poison a reward)."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be numeric, got {value!r}") from exc
    if np.isnan(array).any():
        raise ValueError(f"{name} contains NaN: {value!r}")
    return array


def _finite_scalar(name: str, value: float) -> float:
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return number


def _check_unit_interval(name: str, array: NDArray[np.float64]) -> None:
    if ((array < 0.0) | (array > 1.0)).any():
        bad = array[(array < 0.0) | (array > 1.0)]
        raise ValueError(f"{name} must lie in [0, 1], got {bad.ravel()[:5].tolist()}")


def _scalar_or_array(array: NDArray) -> float | NDArray:
    """Plain ``float`` for all-scalar inputs, so scalar callers get a scalar back."""
    return float(array) if array.ndim == 0 else array


def _stiffness_inputs(
    k_s: ArrayLike, s_flip: ArrayLike, s_poke: ArrayLike, k_low: ArrayLike, k_high: ArrayLike
) -> list[NDArray[np.float64]]:
    """Validated, broadcast ``(k_s, s_flip, s_poke, k_low, k_high)`` of Eq. 5."""
    k, sf, sp, kl, kh = np.broadcast_arrays(
        _float_array("k_s", k_s),
        _float_array("s_flip", s_flip),
        _float_array("s_poke", s_poke),
        _float_array("k_low", k_low),
        _float_array("k_high", k_high),
    )
    if (k < 0.0).any():
        raise ValueError(f"k_s must be >= 0, got {k[k < 0.0].ravel()[:5].tolist()}")
    if not (np.isfinite(kl).all() and np.isfinite(kh).all()):
        raise ValueError(f"k_low and k_high must be finite, got {k_low!r}, {k_high!r}")
    if (kl >= kh).any():
        bad = np.flatnonzero((kl >= kh).ravel())[0]
        raise ValueError(
            f"k_low must be < k_high, got k_low={kl.ravel()[bad]} >= k_high={kh.ravel()[bad]}"
        )
    _check_unit_interval("s_flip", sf)
    _check_unit_interval("s_poke", sp)
    return [k, sf, sp, kl, kh]


# --------------------------------------------------------------------------- Eq. 5


def success_rate(
    k_s: ArrayLike,
    s_flip: ArrayLike,
    s_poke: ArrayLike,
    k_low: ArrayLike,
    k_high: ArrayLike,
    kappa_base: float = 0.9,
    kappa_adj: float = 0.2,
    kappa_max: float = 0.5,
    sigma_mod: float = 10.0,
    sigma_norm: float = 0.5,
    *,
    kappa_distance: KappaDistance = "raw",
) -> float | NDArray[np.float64]:
    """Continuous success rate S of Eq. 5, blending the flip and poke maps by stiffness.

    ::

        S = S_flip                                    if k_s <  k_l
            kappa * (S_flip + f * (S_poke - S_flip))  if k_l <= k_s < k_h
            S_poke                                    if k_s >= k_h
        kappa = kappa_base + kappa_adj * min(|k_s - (k_l + k_h) / 2|, kappa_max)
        f     = sigmoid(sigma_mod * ((k_s - k_l) / (k_h - k_l) - sigma_norm))

    Defaults are Table 1's constants. All array arguments broadcast together (any shapes
    NumPy can broadcast, e.g. ``k_s`` of shape ``(B,)`` with maps of shape ``(B,)`` or
    scalar thresholds); the result has the broadcast shape, or is a ``float`` when every
    argument is a scalar.

    Args:
        k_s: stiffness coefficient, ``>= 0``; ``inf`` is allowed and means rigid.
        s_flip, s_poke: success rates of the flip and poke strategies, in ``[0, 1]``.
        k_low, k_high: transition thresholds k_l < k_h (finite).
        kappa_distance: how ``|k_s - mid|`` inside kappa is measured (see below).

    Ambiguity in the printed formula, and the choice made:
        kappa uses ``|k_s - (k_l + k_h)/2|`` in raw stiffness units, capped at
        ``kappa_max = 0.5``. In raw units the cap is unit-dependent: with thresholds
        hundreds of N/m apart, ``|k_s - mid|`` exceeds 0.5 everywhere except within
        0.5 N/m of the midpoint, so kappa is 1.0 almost everywhere and the "polarizing" dip
        is invisible. Measured in normalized units ``u = (k_s - k_l)/(k_h - k_l)`` (the
        same normalization that f uses), ``|u - 1/2|`` spans exactly ``[0, 0.5]`` over the
        transition region, so Table 1's ``kappa_max = 0.5`` is precisely its half-width:
        kappa falls from 1.0 at both thresholds to ``kappa_base = 0.9`` at the midpoint,
        and S is continuous at k_l and k_h up to the sigmoid tail
        ``sigmoid(-5) ~ 0.0067``. That reading matches the text ("kappa adjusts the
        extrema ... to bias the reward transition towards a single strategy") and makes
        the constants unit-free, so it is offered as ``kappa_distance="normalized"``.
        The default, ``"raw"``, is the formula exactly as printed.

    Range:
        The result is not clipped. For inputs in ``[0, 1]`` it stays in ``[0, 1]``
        whenever ``kappa_base + kappa_adj * kappa_max <= 1`` (true for Table 1: 1.0),
        since the transition value is kappa times a convex combination of the two rates.

    Raises:
        ValueError: NaN anywhere, ``k_s < 0``, ``k_low >= k_high``, non-finite
            thresholds or constants, rates outside ``[0, 1]``, ``sigma_mod <= 0``,
            negative kappa constants, or an unknown ``kappa_distance``.
    """
    k, sf, sp, kl, kh = _stiffness_inputs(k_s, s_flip, s_poke, k_low, k_high)
    kappa_base = _finite_scalar("kappa_base", kappa_base)
    kappa_adj = _finite_scalar("kappa_adj", kappa_adj)
    kappa_max = _finite_scalar("kappa_max", kappa_max)
    sigma_mod = _finite_scalar("sigma_mod", sigma_mod)
    sigma_norm = _finite_scalar("sigma_norm", sigma_norm)
    for name, value in (
        ("kappa_base", kappa_base),
        ("kappa_adj", kappa_adj),
        ("kappa_max", kappa_max),
    ):
        if value < 0.0:
            raise ValueError(f"{name} must be >= 0, got {value}")
    if sigma_mod <= 0.0:
        raise ValueError(f"sigma_mod must be > 0, got {sigma_mod}")

    u = (k - kl) / (kh - kl)
    distances: dict[str, Callable[[], NDArray[np.float64]]] = {
        "raw": lambda: np.abs(k - 0.5 * (kl + kh)),
        "normalized": lambda: np.abs(u - 0.5),
    }
    if kappa_distance not in distances:
        raise ValueError(
            f"kappa_distance must be one of {sorted(distances)}, got {kappa_distance!r}"
        )
    kappa = kappa_base + kappa_adj * np.minimum(distances[kappa_distance](), kappa_max)
    # k_s = inf (rigid) gives u = inf and expit(inf) = 1: finite, no warning; the poke
    # branch is selected for it below anyway.
    f = expit(sigma_mod * (u - sigma_norm))
    transition = kappa * (sf + f * (sp - sf))
    result = np.where(k < kl, sf, np.where(k < kh, transition, sp))
    return _scalar_or_array(result)


def success_rate_discrete(
    k_s: ArrayLike,
    s_flip: ArrayLike,
    s_poke: ArrayLike,
    k_low: ArrayLike,
    k_high: ArrayLike,
) -> float | NDArray[np.float64]:
    """The ablation "with discrete rewards": no transition region between the strategies.

    ``S = S_flip if k_s < (k_l + k_h)/2 else S_poke``. The paper only says the rates are
    "directly switched" with no transition region; the midpoint of the transition
    thresholds is used as the switch because it is where Eq. 5's sigmoid is centred
    (``sigma_norm = 0.5``), so both variants prefer the same strategy on each side of
    it. ``k_s`` equal to the midpoint takes the poke rate, as Eq. 5 does at ``k_h``
    (upper bound inclusive). Same broadcasting, validation and return type as
    :func:`success_rate`.
    """
    k, sf, sp, kl, kh = _stiffness_inputs(k_s, s_flip, s_poke, k_low, k_high)
    result = np.where(k < 0.5 * (kl + kh), sf, sp)
    return _scalar_or_array(result)


# --------------------------------------------------------------------------- Eq. 6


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
        phi1, phi2: weights of the two distances (``>= 0``; the paper gives no values).
        r_col: collision penalty, ``<= 0``.

    All array arguments broadcast; a ``float`` comes back when all are scalars.

    Raises:
        ValueError: NaN, ``s`` outside ``[0, 1]``, negative distances or weights,
            ``r_col > 0``, or a non-boolean ``collides``.
    """
    s_arr = _float_array("s", s)
    _check_unit_interval("s", s_arr)
    d_ori_arr = _float_array("d_ori", d_ori)
    d_pos_arr = _float_array("d_pos", d_pos)
    for name, array in (("d_ori", d_ori_arr), ("d_pos", d_pos_arr)):
        if (array < 0.0).any():
            raise ValueError(f"{name} must be >= 0, got {array[array < 0.0].ravel()[:5]}")
    collides_arr = np.asarray(collides)
    if collides_arr.dtype != np.bool_:
        raise ValueError(f"collides must be boolean, got dtype {collides_arr.dtype}")
    phi1 = _finite_scalar("phi1", phi1)
    phi2 = _finite_scalar("phi2", phi2)
    r_col = _finite_scalar("r_col", r_col)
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
    return _scalar_or_array(reward)


# --------------------------------------------------------------------------- distances


def _unit_quaternions(name: str, q: ArrayLike) -> NDArray[np.float64]:
    array = _float_array(name, q)
    if array.shape[-1:] != (4,):
        raise ValueError(
            f"{name} must have shape (..., 4) in (w, x, y, z) order, got {array.shape}"
        )
    norm = np.linalg.norm(array, axis=-1, keepdims=True)
    if (norm < 1e-12).any() or not np.isfinite(norm).all():
        raise ValueError(f"{name} contains a zero or non-finite quaternion: {q!r}")
    return array / norm


def quaternion_distance(q1: ArrayLike, q2: ArrayLike) -> float | NDArray[np.float64]:
    """Geodesic angle (radians, in ``[0, pi]``) of the rotation between two orientations.

    This is D^ori of Eq. 6, the standard bi-invariant metric on SO(3):
    ``2 * arccos(|<q1, q2>|)``. The absolute value makes it independent of the quaternion
    sign (``q`` and ``-q`` are the same rotation). It is evaluated in the algebraically
    equal form ``4 * atan2(|q1 - q2'|, |q1 + q2'|)`` (with ``q2'`` the sign of ``q2``
    closest to ``q1``) because arccos loses half the digits near identical orientations.

    Args:
        q1, q2: quaternions ``(..., 4)`` in (w, x, y, z) order, broadcastable; normalized
            here.

    Returns:
        The angle, shape ``broadcast(q1, q2).shape[:-1]``; a ``float`` for single
        quaternions.
    """
    a = _unit_quaternions("q1", q1)
    b = _unit_quaternions("q2", q2)
    a, b = np.broadcast_arrays(a, b)
    sign = np.where(np.sum(a * b, axis=-1, keepdims=True) < 0.0, -1.0, 1.0)
    b = b * sign
    angle = 4.0 * np.arctan2(np.linalg.norm(a - b, axis=-1), np.linalg.norm(a + b, axis=-1))
    return _scalar_or_array(angle)


def quaternion_from_yaw(theta_z: ArrayLike) -> NDArray[np.float64]:
    """Quaternion ``(..., 4)`` (w, x, y, z) of a rotation by ``theta_z`` about world z.

    The graspable target poses of Sec. IV-B have the object's z axis vertical, so their
    orientation is this quaternion.
    """
    half = 0.5 * _float_array("theta_z", theta_z)
    zeros = np.zeros_like(half)
    return np.stack([np.cos(half), zeros, zeros, np.sin(half)], axis=-1)


def position_distance(p1: ArrayLike, p2: ArrayLike) -> float | NDArray[np.float64]:
    """Euclidean distance D^pos (metres) between positions ``(..., D)``, D = 2 or 3."""
    a = _float_array("p1", p1)
    b = _float_array("p2", p2)
    if a.shape[-1:] != b.shape[-1:] or a.ndim == 0:
        raise ValueError(f"p1 and p2 must share a last axis of size D, got {a.shape}, {b.shape}")
    return _scalar_or_array(np.linalg.norm(a - b, axis=-1))


# --------------------------------------------------------------------------- collision


def intersects_environment(
    object_points: ArrayLike,
    env_points: ArrayLike,
    env_labels: ArrayLike,
    *,
    plane_label: int = ENV_LABEL_PLANE,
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
    obj = _float_array("object_points", object_points)
    env = _float_array("env_points", env_points)
    labels = np.asarray(env_labels)
    if obj.ndim != 2 or obj.shape[1] != 3 or obj.shape[0] == 0:
        raise ValueError(f"object_points must have shape (M, 3) with M >= 1, got {obj.shape}")
    if env.ndim != 2 or env.shape[1] != 3:
        raise ValueError(f"env_points must have shape (N, 3), got {env.shape}")
    if labels.shape != (env.shape[0],):
        raise ValueError(f"env_labels must have shape ({env.shape[0]},), got {labels.shape}")
    if not (np.isfinite(obj).all() and np.isfinite(env).all()):
        raise ValueError("object_points and env_points must be finite")
    tolerance = _finite_scalar("tolerance", tolerance)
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
        floor = _finite_scalar("floor_z", floor_z)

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


# --------------------------------------------------------------------------- suggested pose


@dataclass(frozen=True)
class Panel:
    """A vertical supporting panel (side wall) as seen from the bin, in the world x-y plane.

    Attributes:
        centre: ``(x, y)`` of the centre of the panel's inner face (the face toward the
            bin), metres.
        normal: inward unit normal ``(x, y)``, pointing from the face into the bin.
        half_length: half the panel's length along its face, metres (``> 0``).
    """

    centre: tuple[float, float]
    normal: tuple[float, float]
    half_length: float

    def __post_init__(self) -> None:
        centre = _float_array("Panel.centre", self.centre)
        normal = _float_array("Panel.normal", self.normal)
        if centre.shape != (2,) or not np.isfinite(centre).all():
            raise ValueError(f"Panel.centre must be a finite (x, y), got {self.centre!r}")
        if normal.shape != (2,) or abs(float(np.linalg.norm(normal)) - 1.0) > 1e-6:
            raise ValueError(f"Panel.normal must be a unit (x, y) vector, got {self.normal!r}")
        half_length = _finite_scalar("Panel.half_length", self.half_length)
        if half_length <= 0.0:
            raise ValueError(f"Panel.half_length must be > 0, got {self.half_length!r}")
        # Store plain floats so panels compare, hash and serialize predictably.
        object.__setattr__(self, "centre", (float(centre[0]), float(centre[1])))
        object.__setattr__(self, "normal", (float(normal[0]), float(normal[1])))
        object.__setattr__(self, "half_length", half_length)

    @property
    def tangent(self) -> tuple[float, float]:
        """Unit vector along the face: the normal turned +90 degrees about z."""
        return (-self.normal[1], self.normal[0])

    def distance_to(self, xy: ArrayLike) -> float:
        """Distance (metres) from ``(x, y)`` to the face, a segment of length 2 * half_length."""
        p = _float_array("xy", xy)
        c, t = np.array(self.centre), np.array(self.tangent)
        along = float(np.clip((p - c) @ t, -self.half_length, self.half_length))
        return float(np.linalg.norm(p - (c + along * t)))


@dataclass(frozen=True)
class SuggestedPose:
    """The suggested target pose of Eq. 6: a graspable (z-up) pose at ``(x, y)``, yaw ``yaw``.

    ``panel_index`` is the index of the chosen panel for flip, ``None`` for poke.
    """

    x: float
    y: float
    yaw: float
    panel_index: int | None = None

    @property
    def position(self) -> NDArray[np.float64]:
        """``(2,)`` position, metres."""
        return np.array([self.x, self.y])

    @property
    def quaternion(self) -> NDArray[np.float64]:
        """``(4,)`` (w, x, y, z) orientation."""
        return quaternion_from_yaw(self.yaw)


def _wrap_angle(angle: float) -> float:
    """Angle in ``[0, 2 pi)``."""
    return float(np.mod(angle, 2.0 * np.pi))


def _initial_xy(initial_xy: ArrayLike) -> NDArray[np.float64]:
    p = _float_array("initial_xy", initial_xy)
    if p.shape != (2,) or not np.isfinite(p).all():
        raise ValueError(f"initial_xy must be a finite (x, y), got {initial_xy!r}")
    return p


def suggest_flip_pose(
    initial_xy: ArrayLike,
    panels: Sequence[Panel],
    half_depth: float,
    *,
    initial_yaw: float | None = None,
    half_width: float = 0.0,
) -> SuggestedPose:
    """Suggested pose for flip: against the supporting panel nearest the initial position.

    The panel is the one whose face segment is closest to ``initial_xy`` (ties: the lower
    index). The object's centre is placed on the inward normal line through the
    projection of ``initial_xy`` onto the face, ``half_depth`` in front of the face, so
    the object touches the panel with the shortest planar move. The projection is kept
    ``half_width`` inside the panel's ends (at the panel centre if the panel is shorter
    than the object) so the object is supported over its whole width.

    Yaw is aligned with the panel: the object's canonical x axis along the face
    (``half_depth`` is then the object's half-extent along its canonical y axis). Both
    ``atan2(t_y, t_x)`` and that plus pi are aligned; the one closer to ``initial_yaw``
    is chosen when it is given (less rotation, "consistency in theta_z" of Sec. V-A),
    else the first. Yaw is returned in ``[0, 2 pi)``.

    Raises:
        ValueError: no panels, a non-Panel entry, or negative/non-finite half sizes.
    """
    p = _initial_xy(initial_xy)
    if len(panels) == 0:
        raise ValueError("panels is empty: flip needs at least one supporting panel")
    for index, panel in enumerate(panels):
        if not isinstance(panel, Panel):
            raise ValueError(f"panels[{index}] must be a Panel, got {type(panel).__name__}")
    half_depth = _finite_scalar("half_depth", half_depth)
    half_width = _finite_scalar("half_width", half_width)
    if half_depth < 0.0 or half_width < 0.0:
        raise ValueError(f"half_depth and half_width must be >= 0, got {half_depth}, {half_width}")

    distances = [panel.distance_to(p) for panel in panels]
    index = int(np.argmin(distances))
    panel = panels[index]
    c, n, t = np.array(panel.centre), np.array(panel.normal), np.array(panel.tangent)
    reach = max(panel.half_length - half_width, 0.0)
    along = float(np.clip((p - c) @ t, -reach, reach))
    centre = c + along * t + half_depth * n

    yaw = _wrap_angle(math.atan2(t[1], t[0]))
    if initial_yaw is not None:
        reference = _finite_scalar("initial_yaw", initial_yaw)
        flipped = _wrap_angle(yaw + math.pi)
        if _angle_gap(flipped, reference) < _angle_gap(yaw, reference):
            yaw = flipped
    return SuggestedPose(float(centre[0]), float(centre[1]), yaw, index)


def _angle_gap(a: float, b: float) -> float:
    """Absolute angular difference in ``[0, pi]``."""
    return abs(math.remainder(a - b, 2.0 * math.pi))


def suggest_poke_pose(initial_xy: ArrayLike, initial_yaw: float) -> SuggestedPose:
    """Suggested pose for poke: the shortest movement, i.e. flipped upright in place.

    Poking reorients the object "around the initial posture while minimizing the cost
    of planar movement" (Sec. III), so the suggested position is the initial position and
    the suggested yaw is ``initial_yaw`` (the caller's yaw of the object's heading, which
    a poke keeps), wrapped to ``[0, 2 pi)``.
    """
    p = _initial_xy(initial_xy)
    yaw = _wrap_angle(_finite_scalar("initial_yaw", initial_yaw))
    return SuggestedPose(float(p[0]), float(p[1]), yaw, None)


def suggested_pose(
    strategy: str,
    initial_xy: ArrayLike,
    initial_yaw: float,
    panels: Sequence[Panel],
    half_depth: float,
    *,
    half_width: float = 0.0,
) -> SuggestedPose:
    """The suggested pose for ``strategy`` (``"poke"`` or ``"flip"``); see the two rules."""
    rules: dict[str, Callable[[], SuggestedPose]] = {
        "flip": lambda: suggest_flip_pose(
            initial_xy, panels, half_depth, initial_yaw=initial_yaw, half_width=half_width
        ),
        "poke": lambda: suggest_poke_pose(initial_xy, initial_yaw),
    }
    if strategy not in rules:
        raise ValueError(f"strategy must be one of {sorted(rules)}, got {strategy!r}")
    return rules[strategy]()
