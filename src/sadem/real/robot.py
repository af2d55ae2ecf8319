"""The arm that runs the motion primitive (paper Sec. V-C): a plan, its limits, a UR over
RTDE (:mod:`~sadem.real.ur_robot`) and a MuJoCo twin (:mod:`~sadem.real.sim_robot`),
all behind one :class:`Robot` interface.

The simulated primitive (:mod:`sadem.sim.primitive`) teleports a floating gripper to the
pre-contact point; an arm has to get there. :func:`plan_push` turns one action (contact
point, outward normal, push direction) into TCP waypoints with speeds, in the robot's
base frame, after the paper's two contact modes:

* **top** contact (the normal within ``top_angle`` of +z): from the transit height
  straight down to the pre-contact point ``precontact`` m out along the normal, then in
  to the contact;
* **side** contact: down to a start point ``side_offset`` m *behind* the contact along
  the motion (opposite the push direction), then along the motion into the contact;

then ``n_strides`` strides of ``stride`` m along the push direction and a retreat back
up to the transit height (a side push first backs off along the motion). The TCP is the
centre of the fingertip's bottom hemisphere, as in the simulated primitive, so the plan
drives it to ``contact + radius * normal`` for the finger's surface to meet the contact.
The tool always points straight down (fingers closed); only its position moves.

Every motion, on either implementation, goes through :meth:`Robot.follow`, which first
checks the whole path (:func:`check_waypoints` against :class:`Limits`, then the
implementation's reachability: the controller's or the twin's inverse kinematics) and
raises before anything moves; during the motion the TCP force is watched and the arm is
stopped, and :class:`ForceLimitError` raised, as soon as it passes ``Limits.max_force``.

* :class:`~sadem.real.ur_robot.URRobot`: a UR5/UR5e through ``ur-rtde`` (``moveL`` per
  waypoint, force read-back with ``getActualTCPForce``, ``stopL`` over the limit); ``dry_run=True``
  prints the checked plan and opens no connection.
* :class:`~sadem.real.sim_robot.SimRobot`: the twin, a UR5e (:mod:`sadem.real.ur5e`) with
  the closed-finger tool, driven by its joint position servos along joint targets from
  ``mink``'s inverse kinematics, in an empty world or a given one (e.g. the bin of
  :func:`sadem.sim.scene.build_spec`).

Units: metres, seconds, newtons; positions and forces in the robot's base frame
(:class:`BaseFrame` maps world-frame perception output into it).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from sadem.real.ur5e import ToolConfig
from sadem.sim.primitive import PrimitiveConfig

AXES = "xyz"


class RobotError(RuntimeError):
    """A motion could not be made, or was stopped; the arm is left still."""


class LimitError(RobotError, ValueError):
    """A planned waypoint breaks a :class:`Limits` bound; nothing was moved."""


class UnreachableError(LimitError):
    """The arm cannot reach a waypoint (inverse kinematics failed); nothing was moved."""


class ForceLimitError(RobotError):
    """The TCP force passed ``Limits.max_force`` during a motion; the arm was stopped."""


class RobotConnectionError(RobotError, ConnectionError):
    """The robot controller did not answer."""


@dataclass(frozen=True)
class Limits:
    """Safety bounds, checked before and during every motion.

    ``lower`` / ``upper``: the TCP's workspace box ``(3,)`` in the base frame (m);
    ``max_speed``: the fastest linear TCP speed a waypoint may ask for (m/s);
    ``max_force``: the largest TCP force magnitude (N) before the arm is stopped.
    The default box is the bin of :mod:`sadem.sim.scene` seen from :data:`TWIN_BASE`
    (the bin floor at z = 0); a real rig sets its own.
    """

    lower: tuple[float, float, float] = (-0.32, 0.10, 0.01)
    upper: tuple[float, float, float] = (0.32, 0.74, 0.60)
    max_speed: float = 0.25
    max_force: float = 40.0

    def __post_init__(self) -> None:
        lo, hi = np.asarray(self.lower, float), np.asarray(self.upper, float)
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(lo < hi):
            raise ValueError(f"workspace box needs lower < upper, (3,) each: {lo} / {hi}")
        if not self.max_speed > 0 or not self.max_force > 0:
            raise ValueError(
                f"max_speed and max_force must be > 0: {self.max_speed} m/s, {self.max_force} N"
            )


@dataclass(frozen=True)
class Waypoint:
    """One linear TCP move's end: ``position`` ``(3,)`` (m, base frame) reached at
    ``speed`` (m/s) from the previous waypoint; ``label`` names it in errors and logs."""

    position: np.ndarray
    speed: float
    label: str

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", np.asarray(self.position, dtype=float))

    def __repr__(self) -> str:
        p = self.position
        where = f"({p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f})" if p.shape == (3,) else str(p)
        return f"Waypoint({self.label!r}, {where} m, {self.speed:.3f} m/s)"


@dataclass(frozen=True)
class PushConfig:
    """The arm's primitive (SI units): the simulated primitive's distances and speeds
    (:class:`~sadem.sim.primitive.PrimitiveConfig`) plus what an arm needs besides.

    ``top_angle``: a contact is "top" when its normal is within this of +z (rad);
    ``side_offset``: how far behind a side contact, along the motion, the approach
    starts; ``transit_height``: TCP height above the floor for moves over the bin
    (above its 12 cm walls); ``floor_z``: the bin floor's height in the base frame;
    ``finger_radius``: the tool's (the TCP is its fingertip hemisphere's centre);
    ``min_finger_height``: the fingertip's least clearance above the floor.
    The speeds are slower than the simulation's: they are for a real arm.
    """

    precontact: float = 0.03
    stride: float = 0.02
    n_strides: int = 3
    approach_speed: float = 0.05
    push_speed: float = 0.03
    travel_speed: float = 0.15
    top_angle: float = np.deg2rad(30.0)
    side_offset: float = 0.03
    transit_height: float = 0.18
    floor_z: float = 0.0
    finger_radius: float = ToolConfig().radius
    min_finger_height: float = 0.002

    @classmethod
    def from_primitive(cls, cfg: PrimitiveConfig, **overrides: Any) -> PushConfig:
        """The simulated primitive's distances and speeds, other fields from ``overrides``
        or the defaults (the simulation's speeds may exceed a real arm's limits)."""
        shared = {
            "precontact": cfg.precontact,
            "stride": cfg.stride,
            "n_strides": cfg.n_strides,
            "approach_speed": cfg.approach_speed,
            "push_speed": cfg.push_speed,
            "min_finger_height": cfg.min_finger_height,
        }
        return cls(**(shared | overrides))

    @property
    def min_tcp_z(self) -> float:
        """Lowest TCP height (m, base frame) that keeps the fingertip off the floor."""
        return self.floor_z + self.finger_radius + self.min_finger_height


@dataclass(frozen=True)
class BaseFrame:
    """Where the robot's base sits in the world: ``position`` ``(3,)`` (m) and ``yaw``
    (rad, about world z; the base's z is the world's)."""

    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = 0.0

    @property
    def rot(self) -> np.ndarray:
        """Base-to-world rotation ``(3, 3)``."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def point_to_base(self, points: np.ndarray) -> np.ndarray:
        """World points ``(..., 3)`` in the base frame."""
        return (np.asarray(points) - np.asarray(self.position)) @ self.rot

    def vector_to_base(self, vectors: np.ndarray) -> np.ndarray:
        """World directions or forces ``(..., 3)`` in the base frame."""
        return np.asarray(vectors) @ self.rot

    def point_to_world(self, points: np.ndarray) -> np.ndarray:
        """Base-frame points ``(..., 3)`` in the world frame."""
        return np.asarray(points) @ self.rot.T + np.asarray(self.position)

    @property
    def quat(self) -> list[float]:
        """Base-to-world rotation as a quaternion (w, x, y, z)."""
        return [float(np.cos(self.yaw / 2)), 0.0, 0.0, float(np.sin(self.yaw / 2))]


TWIN_BASE = BaseFrame(position=(0.0, 0.42, 0.0), yaw=np.pi)
"""The twin's base beside the bin of :mod:`sadem.sim.scene`, behind its +y panel and
facing it: the bin's centre is at (0, 0.42, 0) in the base frame, and the floor's four
corners are in reach with the tool pointing down."""

HOME_POSITION = (0.0, 0.20, 0.45)
"""The TCP's rest position (m, base frame, :data:`TWIN_BASE`): high over the bin's +y
edge, out of the way of the cameras' view of the floor."""


def _unit(vector: np.ndarray, name: str) -> np.ndarray:
    v = np.asarray(vector, dtype=float)
    norm = float(np.linalg.norm(v)) if v.shape == (3,) else 0.0
    if not np.isfinite(norm) or norm < 1e-9:
        raise ValueError(f"{name} must be a finite non-zero 3-vector, got {vector!r}")
    return v / norm


def contact_mode(normal: np.ndarray, cfg: PushConfig = PushConfig()) -> str:
    """``"top"`` when the outward ``normal`` ``(3,)`` is within ``cfg.top_angle`` of +z
    (its unit z component above ``cos(top_angle)``), else ``"side"``."""
    return "top" if _unit(normal, "normal")[2] > np.cos(cfg.top_angle) else "side"


def plan_push(
    contact: np.ndarray,
    normal: np.ndarray,
    direction: np.ndarray,
    cfg: PushConfig = PushConfig(),
) -> list[Waypoint]:
    """TCP waypoints of one push (module docstring), all in the base frame.

    ``contact`` ``(3,)``: the point on the object's surface (m); ``normal`` ``(3,)``: its
    outward normal; ``direction`` ``(3,)``: the push direction (both normalised here).
    Returns, in order: ``above`` (at ``transit_height``, reached at ``travel_speed``),
    ``start`` (the pre-contact point, top contacts, or the offset point behind a side
    contact), ``contact``, ``stride 1..n`` (at ``push_speed``), for side contacts a
    ``back off`` of ``side_offset`` against the motion, and ``retreat`` (straight up to
    ``transit_height``). No TCP point is planned below :attr:`PushConfig.min_tcp_z`.
    """
    c = np.asarray(contact, dtype=float)
    if c.shape != (3,) or not np.all(np.isfinite(c)):
        raise ValueError(f"contact must be a finite 3-vector, got {contact!r}")
    n = _unit(normal, "normal")
    a = _unit(direction, "direction")
    floor = cfg.min_tcp_z
    transit = cfg.floor_z + cfg.transit_height

    def clamp(p: np.ndarray) -> np.ndarray:
        return np.array([p[0], p[1], max(p[2], floor)])

    touch = clamp(c + cfg.finger_radius * n)
    if contact_mode(n, cfg) == "top":
        start = clamp(touch + cfg.precontact * n)
    else:
        start = clamp(touch - cfg.side_offset * a)
    above = np.array([start[0], start[1], max(transit, start[2])])
    plan = [
        Waypoint(above, cfg.travel_speed, "above"),
        Waypoint(start, cfg.approach_speed, "start"),
        Waypoint(touch, cfg.approach_speed, "contact"),
    ]
    for k in range(cfg.n_strides):
        end = clamp(plan[-1].position + cfg.stride * a)
        plan.append(Waypoint(end, cfg.push_speed, f"stride {k + 1}"))
    if contact_mode(n, cfg) == "side":
        back = clamp(plan[-1].position - cfg.side_offset * a)
        plan.append(Waypoint(back, cfg.approach_speed, "back off"))
    last = plan[-1].position
    plan.append(
        Waypoint(np.array([last[0], last[1], max(transit, last[2])]), cfg.approach_speed, "retreat")
    )
    return plan


def check_waypoints(waypoints: Sequence[Waypoint], limits: Limits) -> None:
    """Raise :class:`LimitError` naming the first waypoint (index, label, position) and
    the bound it breaks: outside the workspace box, non-finite, or a speed not in
    ``(0, max_speed]``. Returns quietly when every waypoint is inside the limits."""
    lo, hi = np.asarray(limits.lower), np.asarray(limits.upper)
    for i, wp in enumerate(waypoints):
        p = np.asarray(wp.position, dtype=float)
        where = f"waypoint {i} ({wp!r})"
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise LimitError(f"{where}: position must be a finite 3-vector")
        for k in range(3):
            if p[k] < lo[k]:
                raise LimitError(
                    f"{where} is outside the workspace: {AXES[k]} = {p[k]:.4f} m "
                    f"< {AXES[k]} min {lo[k]:.4f} m"
                )
            if p[k] > hi[k]:
                raise LimitError(
                    f"{where} is outside the workspace: {AXES[k]} = {p[k]:.4f} m "
                    f"> {AXES[k]} max {hi[k]:.4f} m"
                )
        if not (np.isfinite(wp.speed) and 0.0 < wp.speed <= limits.max_speed):
            raise LimitError(
                f"{where}: speed {wp.speed} m/s is not in (0, {limits.max_speed}] m/s "
                "(Limits.max_speed)"
            )


@dataclass
class MotionReport:
    """What a motion did: ``positions`` ``(K, 3)``, the TCP where each of its K waypoints
    ended (m, base frame; the planned points for a dry run), and ``peak_force``, the
    largest TCP force magnitude read during it (N)."""

    positions: np.ndarray
    peak_force: float = 0.0
    waypoints: list[Waypoint] = field(default_factory=list)


@runtime_checkable
class Robot(Protocol):
    """A tool-down arm that runs the primitive. Positions, forces: base frame, SI."""

    limits: Limits

    def follow(self, waypoints: Sequence[Waypoint]) -> MotionReport:
        """Check all of ``waypoints``, then move through them linearly, in order."""
        ...

    def move_to(self, position: np.ndarray, speed: float | None = None) -> MotionReport:
        """One checked linear move of the TCP to ``position`` ``(3,)``."""
        ...

    def push(
        self,
        contact: np.ndarray,
        normal: np.ndarray,
        direction: np.ndarray,
        cfg: PushConfig = PushConfig(),
    ) -> MotionReport:
        """Plan (:func:`plan_push`), check and run one push; ends at the retreat."""
        ...

    def home(self) -> MotionReport:
        """Move the TCP to its rest position."""
        ...

    def stop(self) -> None:
        """Stop moving now and hold."""
        ...

    def tcp_position(self) -> np.ndarray:
        """The TCP's position ``(3,)`` now."""
        ...

    def tcp_force(self) -> np.ndarray:
        """The force ``(3,)`` the environment exerts on the tool now (N)."""
        ...


class _CheckedRobot:
    """The :class:`Robot` calls on top of two hooks: ``_check_reachable`` (raise
    :class:`UnreachableError` for a waypoint the arm cannot reach) and ``_execute``
    (run waypoints that passed every check)."""

    limits: Limits
    home_position: np.ndarray
    travel_speed: float

    def follow(self, waypoints: Sequence[Waypoint]) -> MotionReport:
        waypoints = list(waypoints)
        check_waypoints(waypoints, self.limits)
        self._check_reachable(waypoints)
        return self._execute(waypoints)

    def move_to(self, position: np.ndarray, speed: float | None = None) -> MotionReport:
        target = np.asarray(position, dtype=float)
        speed = self.travel_speed if speed is None else speed
        return self.follow([Waypoint(target, speed, "move_to")])

    def push(
        self,
        contact: np.ndarray,
        normal: np.ndarray,
        direction: np.ndarray,
        cfg: PushConfig = PushConfig(),
    ) -> MotionReport:
        return self.follow(plan_push(contact, normal, direction, cfg))

    def home(self) -> MotionReport:
        return self.follow([Waypoint(self.home_position.copy(), self.travel_speed, "home")])

    def _check_force(self, index: int, wp: Waypoint, peak: float) -> float:
        """Read the TCP force; over the limit, stop and raise. Returns the new peak."""
        force = float(np.linalg.norm(self.tcp_force()))
        if force > self.limits.max_force:
            self.stop()
            raise ForceLimitError(
                f"TCP force {force:.1f} N > max_force {self.limits.max_force} N on the way "
                f"to waypoint {index} ({wp!r}); the arm was stopped"
            )
        return max(peak, force)

    def _check_reachable(self, waypoints: list[Waypoint]) -> None:
        raise NotImplementedError

    def _execute(self, waypoints: list[Waypoint]) -> MotionReport:
        raise NotImplementedError

    def stop(self) -> None:
        raise NotImplementedError

    def tcp_force(self) -> np.ndarray:
        raise NotImplementedError
