"""The arm that runs the motion primitive (paper Sec. V-C): a plan, its limits, a UR over
RTDE and a MuJoCo twin, all behind one :class:`Robot` interface.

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

* :class:`URRobot`: a UR5/UR5e through ``ur-rtde`` (``moveL`` per waypoint, force
  read-back with ``getActualTCPForce``, ``stopL`` over the limit); ``dry_run=True``
  prints the checked plan and opens no connection.
* :class:`SimRobot`: the twin, a UR5e (:mod:`sadem.real.ur5e`) with the closed-finger
  tool, driven by its joint position servos along joint targets from ``mink``'s inverse
  kinematics, in an empty world or a given one (e.g. the bin of
  :func:`sadem.sim.scene.build_spec`).

Units: metres, seconds, newtons; positions and forces in the robot's base frame
(:class:`BaseFrame` maps world-frame perception output into it).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, TextIO, runtime_checkable

import mujoco
import numpy as np

from sadem.real.ur5e import HOME_JOINTS, JOINT_NAMES, ToolConfig, arm_spec
from sadem.sim.objects import ObjectSpec
from sadem.sim.primitive import PrimitiveConfig
from sadem.sim.scene import Panel, SceneConfig, add_object_pairs, build_spec, sample_layout

AXES = "xyz"


class RobotError(RuntimeError):
    """A motion could not be made, or was stopped; the arm is left still."""


class LimitError(RobotError, ValueError):
    """A planned waypoint breaks a :class:`Limits` bound; nothing was moved."""


class UnreachableError(LimitError):
    """The arm cannot reach a waypoint (inverse kinematics failed); nothing was moved."""


class ForceLimitError(RobotError):
    """The TCP force passed ``Limits.max_force`` during a motion; the arm was stopped."""


class ProtectiveStopError(RobotError):
    """The controller went into a protective stop during a motion; the arm is stopped
    and stays so until the operator clears it on the pendant."""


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
    ``speed`` (m/s) from the previous waypoint; ``label`` names it in errors and logs.

    ``guard`` (N): a guarded move, for a push into an object that may not give way. The
    arm stops short of the waypoint, without an error, once the TCP force passes the
    guard (or the TCP cannot reach it), and the motion ends there
    (:attr:`MotionReport.guarded`); ``Limits.max_force`` still stops any move with a
    :class:`ForceLimitError`.
    """

    position: np.ndarray
    speed: float
    label: str
    guard: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", np.asarray(self.position, dtype=float))

    def __repr__(self) -> str:
        p = self.position
        where = f"({p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f})" if p.shape == (3,) else str(p)
        guard = "" if self.guard is None else f", guard {self.guard:.1f} N"
        return f"Waypoint({self.label!r}, {where} m, {self.speed:.3f} m/s{guard})"


@dataclass(frozen=True)
class PushConfig:
    """The arm's primitive (SI units): the simulated primitive's distances and speeds
    (:class:`~sadem.sim.primitive.PrimitiveConfig`) plus what an arm needs besides.

    ``top_angle``: a contact is "top" when its normal is within this of +z (rad);
    ``side_offset``: how far behind a side contact, along the motion, the approach
    starts; ``transit_height``: TCP height above the floor for moves over the bin
    (above its 12 cm walls); ``floor_z``: the bin floor's height in the base frame;
    ``finger_radius``: the tool's (the TCP is its fingertip hemisphere's centre);
    ``min_finger_height``: the fingertip's least clearance above the floor;
    ``push_guard``: the TCP force (N) at which a stride stops short and the push ends
    (:attr:`Waypoint.guard`): an object pinned against the floor or a panel is not
    pushed harder, as the simulator's gripper, on its soft weld, cannot push it harder
    either; the back off of a side push is guarded too; ``leave_speed``: the back off's
    speed, slow because the object may have fallen back across the way out (on the twin
    at 0.2 m/s, 4 of 100 episodes met 43-69 N within one 20 ms tick, past the guard and
    the 40 N stop). The speeds are slower than the simulation's: they are for a real arm.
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
    push_guard: float = 20.0
    leave_speed: float = 0.05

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
        plan.append(Waypoint(back, cfg.leave_speed, "back off", guard=cfg.push_guard))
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
        if wp.guard is not None and not (0.0 < wp.guard < limits.max_force):
            raise LimitError(
                f"{where}: guard {wp.guard} N is not in (0, {limits.max_force}) N "
                "(below Limits.max_force)"
            )


@dataclass
class MotionReport:
    """What a motion did: ``positions`` ``(K, 3)``, the TCP where each of its K waypoints
    ended (m, base frame; the planned points for a dry run), and ``peak_force``, the
    largest TCP force magnitude read during it (N). ``guarded``: the index of the
    guarded waypoint (:attr:`Waypoint.guard`) where the arm stopped short and the motion
    ended (``positions`` then ends with the TCP there), ``None`` when it ran through."""

    positions: np.ndarray
    peak_force: float = 0.0
    waypoints: list[Waypoint] = field(default_factory=list)
    guarded: int | None = None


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
    _force: float = 0.0

    def follow(self, waypoints: Sequence[Waypoint]) -> MotionReport:
        waypoints = list(waypoints)
        check_waypoints(waypoints, self.limits)
        self._check_reachable(waypoints)
        try:
            return self._execute(waypoints)
        except KeyboardInterrupt:
            # An operator's Ctrl-C mid-motion: the arm must not run on to its target.
            self.stop()
            raise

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
        """Read the TCP force (kept in ``_force``); over the limit, stop and raise.
        Returns the new peak."""
        force = float(np.linalg.norm(self.tcp_force()))
        self._force = force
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


def _rtde_classes() -> tuple[Callable[[str], Any], Callable[[str], Any]]:
    """``ur-rtde``'s control and receive interface classes, imported on first use."""
    try:
        import rtde_control
        import rtde_receive
    except ImportError as exc:
        raise ImportError(
            f"URRobot needs the ur-rtde package (pip install ur-rtde); importing it failed: {exc}"
        ) from exc
    return rtde_control.RTDEControlInterface, rtde_receive.RTDEReceiveInterface


class URRobot(_CheckedRobot):
    """A UR arm over RTDE: each waypoint is one asynchronous ``moveL`` at its planned
    speed, the TCP force is polled until the TCP arrives, and ``stopL`` ends the motion
    the moment the force passes ``limits.max_force`` (or the move overruns its time).

    ``host``: the controller's address. ``tool_rotvec`` ``(3,)``: the TCP orientation
    sent with every pose (axis-angle, base frame; the default points the tool straight
    down, as the twin's). ``tcp_offset`` ``(6,)``: sent once with ``setTcp`` when given
    (else the pendant's TCP is used: set it to the fingertip hemisphere's centre).
    ``control_interface`` / ``receive_interface``: the RTDE classes, called with the
    host; ``ur-rtde``'s by default, a fake in tests. With ``dry_run`` the checked plan
    of each motion is printed to ``out`` and nothing is opened or sent.
    """

    def __init__(
        self,
        host: str,
        limits: Limits = Limits(),
        *,
        home_position: Sequence[float] = HOME_POSITION,
        tool_rotvec: Sequence[float] = (np.pi, 0.0, 0.0),
        tcp_offset: Sequence[float] | None = None,
        acceleration: float = 0.5,
        stop_deceleration: float = 5.0,
        travel_speed: float = 0.15,
        arrive_tol: float = 0.001,
        poll_period: float = 0.004,
        dry_run: bool = False,
        out: TextIO | None = None,
        control_interface: Callable[[str], Any] | None = None,
        receive_interface: Callable[[str], Any] | None = None,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ):
        self.host = host
        self.limits = limits
        self.home_position = np.asarray(home_position, dtype=float)
        self.tool_rotvec = [float(v) for v in tool_rotvec]
        self.acceleration = acceleration
        self.stop_deceleration = stop_deceleration
        self.travel_speed = travel_speed
        self.arrive_tol = arrive_tol
        self.poll_period = poll_period
        self.dry_run = dry_run
        self.out = out if out is not None else sys.stdout
        self._clock, self._sleep = clock, sleep
        self._control: Any = None
        self._receive: Any = None
        # A dry run keeps the TCP where its plans end, starting at home.
        self._planned_position = self.home_position.copy()
        if dry_run:
            return
        if control_interface is None or receive_interface is None:
            default_control, default_receive = _rtde_classes()
            control_interface = control_interface or default_control
            receive_interface = receive_interface or default_receive
        self._receive = self._connect(receive_interface, "receive")
        try:
            self._control = self._connect(control_interface, "control")
        except RobotConnectionError:
            self._receive.disconnect()
            raise
        if tcp_offset is not None:
            self._control.setTcp([float(v) for v in tcp_offset])

    def _connect(self, interface: Callable[[str], Any], kind: str) -> Any:
        try:
            return interface(self.host)
        except Exception as exc:  # ur-rtde raises RuntimeError, sockets OSError
            raise RobotConnectionError(
                f"the UR controller at {self.host!r} did not answer (RTDE {kind} interface): {exc}"
            ) from exc

    def _pose(self, position: np.ndarray) -> list[float]:
        return [float(v) for v in position] + self.tool_rotvec

    def _check_reachable(self, waypoints: list[Waypoint]) -> None:
        """Ask the controller's inverse kinematics (``ur-rtde`` >= 1.5) about every
        waypoint; older versions, and a dry run, leave reachability to ``moveL``."""
        has_solution = getattr(self._control, "getInverseKinematicsHasSolution", None)
        if has_solution is None:
            return
        for i, wp in enumerate(waypoints):
            if not has_solution(self._pose(wp.position)):
                raise UnreachableError(
                    f"waypoint {i} ({wp!r}) has no inverse kinematics solution on the "
                    f"controller at {self.host!r}; nothing was moved"
                )

    def _execute(self, waypoints: list[Waypoint]) -> MotionReport:
        if self.dry_run:
            for i, wp in enumerate(waypoints):
                x, y, z = wp.position
                print(
                    f"dry run {i:2d} {wp.label:<10} moveL to ({x:+.4f}, {y:+.4f}, {z:+.4f}) m "
                    f"at {wp.speed:.3f} m/s, stop over {self.limits.max_force:.1f} N"
                    + ("" if wp.guard is None else f", push guard {wp.guard:.1f} N"),
                    file=self.out,
                )
            self._planned_position = waypoints[-1].position.copy()
            return MotionReport(np.array([wp.position for wp in waypoints]), 0.0, waypoints)
        peak = 0.0
        reached = []
        for i, wp in enumerate(waypoints):
            start = self.tcp_position()
            if not self._control.moveL(self._pose(wp.position), wp.speed, self.acceleration, True):
                self.stop()
                raise RobotError(f"the controller refused moveL to waypoint {i} ({wp!r})")
            # Twice the nominal duration, the ramps and a second: slack for the
            # controller's speed scaling.
            length = float(np.linalg.norm(wp.position - start))
            deadline = self._clock() + 2 * length / wp.speed + 2 * wp.speed / self.acceleration
            deadline += 1.0
            while True:
                self._check_safety(i, wp)
                peak = self._check_force(i, wp, peak)
                here = self.tcp_position()
                if wp.guard is not None and self._force > wp.guard:
                    self.stop()
                    reached.append(here)
                    return MotionReport(np.array(reached), peak, waypoints, guarded=i)
                running = self._control.getAsyncOperationProgress() >= 0
                if not running and np.linalg.norm(here - wp.position) <= self.arrive_tol:
                    break
                if self._clock() > deadline:
                    self.stop()
                    raise RobotError(
                        f"moveL to waypoint {i} ({wp!r}) did not arrive in time: the TCP "
                        f"is at {np.round(here, 4)} m; the arm was stopped"
                    )
                self._sleep(self.poll_period)
            reached.append(here)
        return MotionReport(np.array(reached), peak, waypoints)

    def _check_safety(self, index: int, wp: Waypoint) -> None:
        """Raise :class:`ProtectiveStopError` when the controller reports a protective or
        emergency stop (``isProtectiveStopped`` / ``isEmergencyStopped`` of ur-rtde's
        receive interface; a controller without them is not asked)."""
        for query, what in (
            ("isProtectiveStopped", "a protective stop"),
            ("isEmergencyStopped", "an emergency stop"),
        ):
            stopped = getattr(self._receive, query, None)
            if stopped is not None and stopped():
                self.stop()
                raise ProtectiveStopError(
                    f"the controller at {self.host!r} reports {what} on the way to waypoint "
                    f"{index} ({wp!r}); the arm is stopped: find the cause, clear it on the "
                    "pendant, then start a new run"
                )

    def push(
        self,
        contact: np.ndarray,
        normal: np.ndarray,
        direction: np.ndarray,
        cfg: PushConfig = PushConfig(),
    ) -> MotionReport:
        plan = plan_push(contact, normal, direction, cfg)
        check_waypoints(plan, self.limits)
        self.zero_force_sensor()
        return self.follow(plan)

    def zero_force_sensor(self) -> None:
        """Zero the force-torque sensor, which drifts; call it while the tool touches
        nothing (a no-op for a dry run and for controllers without ``zeroFtSensor``)."""
        if not self.dry_run and hasattr(self._control, "zeroFtSensor"):
            self._control.zeroFtSensor()

    def stop(self) -> None:
        if not self.dry_run:
            self._control.stopL(self.stop_deceleration)

    def tcp_position(self) -> np.ndarray:
        if self.dry_run:
            return self._planned_position.copy()
        return np.asarray(self._receive.getActualTCPPose()[:3], dtype=float)

    def tcp_force(self) -> np.ndarray:
        if self.dry_run:
            return np.zeros(3)
        return np.asarray(self._receive.getActualTCPForce()[:3], dtype=float)

    def close(self) -> None:
        """Stop the control script and disconnect (a no-op for a dry run)."""
        if self._control is not None:
            self._control.stopScript()
            self._control.disconnect()
            self._control = None
        if self._receive is not None:
            self._receive.disconnect()
            self._receive = None

    def __enter__(self) -> URRobot:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def panel_box(panel: Panel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The box geom of ``panel`` as :meth:`~sadem.sim.scene.Scene.set_layout` places it:
    centre ``(3,)``, quaternion ``(4,)`` and half sizes ``(3,)`` (world frame, m), its
    inner face on the panel's face line and its bottom on the floor."""
    normal = np.asarray(panel.normal)
    centre = np.asarray(panel.centre) - normal * panel.thickness / 2
    return (
        np.array([centre[0], centre[1], panel.height / 2]),
        np.array([np.cos(panel.yaw / 2), 0.0, 0.0, np.sin(panel.yaw / 2)]),
        np.array([panel.half_length, panel.thickness / 2, panel.height / 2]),
    )


def bin_world(
    obj: ObjectSpec, panels: Sequence[Panel] | None = None, cfg: SceneConfig | None = None
) -> mujoco.MjSpec:
    """The bin of :func:`~sadem.sim.scene.build_spec` for :class:`SimRobot`: ``obj`` on
    its free joint (at the spec's start pose: pose it through ``SimRobot.data``), the
    panels placed at ``panels`` (the fixed layout by default) and the floating gripper,
    its mocap target, weld and servos removed (the arm's tool replaces it). ``cfg``:
    the default scene's when ``None``. The object's explicit pairs with the finger and
    palm go with the gripper; :class:`SimRobot`'s ``tool_pairs`` makes them for the
    arm's tool."""
    cfg = cfg if cfg is not None else SceneConfig()
    spec = build_spec(obj, cfg)
    if panels is None:
        panels = sample_layout(np.random.default_rng(0), "fixed", cfg)
    for i, panel in enumerate(panels):
        geom = spec.geom(f"panel_{i}")
        geom.pos, geom.quat, geom.size = (list(v) for v in panel_box(panel))
    for pair in list(spec.pairs):
        if pair.geomname1 in ("finger", "palm"):
            spec.delete(pair)
    weld = spec.equality("gripper_weld")
    if weld is not None:
        spec.delete(weld)
    for actuator in list(spec.actuators):
        if actuator.name.startswith("servo_"):
            spec.delete(actuator)
    spec.delete(spec.body("gripper"))
    spec.delete(spec.body("gripper_target"))
    return spec


def _mink() -> Any:
    try:
        import mink
    except ImportError as exc:
        raise ImportError(
            f"SimRobot needs the mink package for inverse kinematics (pip install mink): {exc}"
        ) from exc
    return mink


class SimRobot(_CheckedRobot):
    """The twin: a UR5e with the closed-finger tool in MuJoCo, headless.

    Each motion is planned in full before anything moves: the TCP path is cut into
    control ticks (``control_substeps`` physics steps each) at the waypoints' speeds,
    and ``mink`` solves the arm's inverse kinematics at every tick, warm-started from
    the last; a tick whose solution misses its point by more than ``ik_tol`` or whose
    joints jump more than ``max_joint_step`` (a singularity on the way) raises
    :class:`UnreachableError` with the arm untouched. Then the joint position servos
    follow the joint path; at each waypoint the arm settles (at most ``settle_time``)
    until the TCP is within ``reach_tol`` of it and every joint is slower than
    ``still_speed`` (rad/s); the tool's contact force is read at
    every tick, and ``on_tick`` (if set) is called, e.g. to film.

    ``world``: the scenery (e.g. :func:`sadem.sim.scene.build_spec`'s bin) or ``None``
    for a ground plane at z = 0; the arm is attached at ``base`` with names prefixed
    ``ur5e/``; ``tool``: the default :class:`~sadem.real.ur5e.ToolConfig` when ``None``;
    ``home_position`` ``(3,)``: the rest TCP position (base frame), where the arm
    starts; ``tool_pairs``: a scene config whose compliant contacts
    (``soft_contacts``) the tool's finger and palm get with the world's object (geoms
    ``object_<k>``), as the floating gripper's (:func:`~sadem.sim.scene.add_object_pairs`;
    :func:`~sadem.sim.scene.write_compliance` then sets their stiffness).
    """

    def __init__(
        self,
        limits: Limits = Limits(),
        *,
        world: mujoco.MjSpec | None = None,
        base: BaseFrame = BaseFrame(),
        tool: ToolConfig | None = None,
        home_position: Sequence[float] = HOME_POSITION,
        travel_speed: float = 0.15,
        control_substeps: int = 10,
        reach_tol: float = 0.001,
        ik_tol: float = 0.0005,
        max_joint_step: float = 0.2,
        settle_time: float = 1.0,
        still_speed: float = 0.005,
        tool_pairs: SceneConfig | None = None,
    ):
        mink = _mink()
        self.limits = limits
        self.base = base
        self.tool = tool = tool if tool is not None else ToolConfig()
        self.home_position = np.asarray(home_position, dtype=float)
        self.travel_speed = travel_speed
        self.control_substeps = control_substeps
        self.reach_tol = reach_tol
        self.ik_tol = ik_tol
        self.max_joint_step = max_joint_step
        self.settle_time = settle_time
        self.still_speed = still_speed
        self.on_tick: Callable[[], None] | None = None

        if world is None:
            world = mujoco.MjSpec()
            # Implicit damping: the servos' joint damping is stiff at 2 ms steps.
            world.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
            world.worldbody.add_geom(
                name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2.0, 2.0, 0.1]
            )
        else:
            world = world.copy()
        frame = world.worldbody.add_frame(pos=list(base.position), quat=base.quat)
        world.attach(arm_spec(tool), prefix="ur5e/", frame=frame)
        if tool_pairs is not None and tool_pairs.soft_contacts:
            n_parts = sum(1 for g in world.geoms if g.name.startswith("object_"))
            add_object_pairs(
                world, tool_pairs, n_parts, tool=("ur5e/finger", "ur5e/palm"), panels=False
            )
        self.model = world.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._qpos = np.array([m.joint(f"ur5e/{j}").qposadr[0] for j in JOINT_NAMES])
        self._qvel = np.array([m.joint(f"ur5e/{j}").dofadr[0] for j in JOINT_NAMES])
        self._act = np.array(
            [m.actuator(f"ur5e/{j.removesuffix('_joint')}").id for j in JOINT_NAMES]
        )
        self._tcp = m.site("ur5e/tcp").id
        flange = m.body("ur5e/flange").id
        self._tool_geom = np.zeros(m.ngeom, dtype=bool)
        self._tool_geom[(m.geom_bodyid == flange) & (m.geom_contype > 0)] = True

        # Inverse kinematics on the arm alone, in the base frame: tool straight down.
        self._ik_model = arm_spec(tool).compile()
        self._ik = mink.Configuration(self._ik_model)
        down = np.zeros(4)
        mujoco.mju_mat2Quat(down, np.diag([1.0, -1.0, -1.0]).ravel())
        self._down = mink.SO3(down)
        self._frame_task = mink.FrameTask("tcp", "site", position_cost=1.0, orientation_cost=0.5)
        # A faint pull to the home joints picks one of the arm's IK branches.
        self._posture = mink.PostureTask(self._ik_model, cost=1e-3)
        self._posture.set_target(np.array(HOME_JOINTS))
        self._ik_limits = [mink.ConfigurationLimit(self._ik_model)]
        self._mink = mink

        check_waypoints([Waypoint(self.home_position, travel_speed, "home")], limits)
        self._home = self._solve(np.array(HOME_JOINTS), self.home_position, iterations=200)
        if self._home is None:
            raise UnreachableError(f"home position {self.home_position} m is out of reach")
        self.reset()

    def reset(self) -> None:
        """Put the arm at rest at its home joints at once (a simulator's privilege), the
        rest of the world untouched; kinematics computed."""
        d = self.data
        d.qpos[self._qpos] = self._home
        d.qvel[self._qvel] = 0.0
        d.ctrl[self._act] = self._home
        mujoco.mj_forward(self.model, d)

    @property
    def tick(self) -> float:
        """Control period (s)."""
        return self.control_substeps * self.model.opt.timestep

    def joints(self) -> np.ndarray:
        """The arm's joint angles ``(6,)`` (rad), UR order."""
        return self.data.qpos[self._qpos].copy()

    def _solve(self, seed: np.ndarray, target: np.ndarray, iterations: int) -> np.ndarray | None:
        """Joint angles ``(6,)`` putting the TCP at ``target`` ``(3,)`` (base frame), tool
        down, iterating from ``seed``; ``None`` if still more than ``ik_tol`` off."""
        mink = self._mink
        self._ik.update(seed)
        self._frame_task.set_target(
            mink.SE3.from_rotation_and_translation(self._down, np.asarray(target, float))
        )
        tasks = [self._frame_task, self._posture]
        for _ in range(iterations):
            velocity = mink.solve_ik(
                self._ik, tasks, self.tick, "daqp", damping=1e-3, limits=self._ik_limits
            )
            self._ik.integrate_inplace(velocity, self.tick)
            error = self._frame_task.compute_error(self._ik)
            if np.linalg.norm(error[:3]) < 0.1 * self.ik_tol and np.linalg.norm(error[3:]) < 1e-3:
                break
        error = self._frame_task.compute_error(self._ik)
        if np.linalg.norm(error[:3]) > self.ik_tol or np.linalg.norm(error[3:]) > 1e-2:
            return None
        return self._ik.q.copy()

    def _plan_joints(self, waypoints: list[Waypoint]) -> list[np.ndarray]:
        """Joint targets ``(T_k, 6)`` per waypoint, one row per control tick, or
        :class:`UnreachableError` naming the first waypoint that cannot be reached."""
        q = self.joints()
        point = self.tcp_position()
        segments = []
        for i, wp in enumerate(waypoints):
            length = float(np.linalg.norm(wp.position - point))
            n = max(1, int(np.ceil(length / (wp.speed * self.tick))))
            rows = []
            for s in np.arange(1, n + 1) / n:
                target = point + s * (wp.position - point)
                nxt = self._solve(q, target, iterations=20)
                if nxt is None:
                    raise UnreachableError(
                        f"waypoint {i} ({wp!r}) is out of the arm's reach: inverse "
                        f"kinematics fails at {np.round(target, 4)} m on the way; "
                        "nothing was moved"
                    )
                if np.abs(nxt - q).max() > self.max_joint_step:
                    raise UnreachableError(
                        f"waypoint {i} ({wp!r}): the joints would jump "
                        f"{np.abs(nxt - q).max():.2f} rad near {np.round(target, 4)} m "
                        "(a singularity on the way); nothing was moved"
                    )
                rows.append(nxt)
                q = nxt
            segments.append(np.array(rows))
            point = wp.position
        return segments

    def _check_reachable(self, waypoints: list[Waypoint]) -> None:
        # Reachability is the joint path itself: keep it for the _execute that follows.
        self._segments = self._plan_joints(waypoints)

    def _execute(self, waypoints: list[Waypoint]) -> MotionReport:
        d = self.data
        peak = 0.0
        reached = []
        settle_ticks = int(np.ceil(self.settle_time / self.tick))
        for i, (wp, rows) in enumerate(zip(waypoints, self._segments, strict=True)):
            for q in rows:
                d.ctrl[self._act] = q
                peak, guarded = self._step_watched(i, wp, peak)
                if self.on_tick is not None:
                    self.on_tick()
                if guarded:
                    return self._stop_short(i, reached, peak, waypoints)
            for _ in range(settle_ticks):
                close = np.linalg.norm(self.tcp_position() - wp.position) <= self.reach_tol
                if close and np.abs(d.qvel[self._qvel]).max() < self.still_speed:
                    break
                peak, guarded = self._step_watched(i, wp, peak)
                if guarded:
                    return self._stop_short(i, reached, peak, waypoints)
            here = self.tcp_position()
            if wp.guard is not None and np.linalg.norm(here - wp.position) > self.reach_tol:
                return self._stop_short(i, reached, peak, waypoints)
            if np.linalg.norm(here - wp.position) > self.reach_tol:
                self.stop()
                raise RobotError(
                    f"waypoint {i} ({wp!r}) not reached within {self.settle_time} s: the "
                    f"TCP is {1e3 * np.linalg.norm(here - wp.position):.1f} mm off "
                    "(blocked?); the arm holds where it is"
                )
            reached.append(here)
        return MotionReport(np.array(reached), peak, waypoints)

    def _step_watched(self, index: int, wp: Waypoint, peak: float) -> tuple[float, bool]:
        """One control tick of physics, the force read at every physics step as a UR
        controller's 500 Hz loop does (at the tick alone a stiff contact went from under
        a 20 N guard to over the 40 N stop between two reads); stops at the guard.
        Returns the new peak and whether the guard was passed."""
        for _ in range(self.control_substeps):
            mujoco.mj_step(self.model, self.data)
            peak = self._check_force(index, wp, peak)
            if wp.guard is not None and self._force > wp.guard:
                return peak, True
        return peak, False

    def _stop_short(
        self, index: int, reached: list[np.ndarray], peak: float, waypoints: list[Waypoint]
    ) -> MotionReport:
        """End a motion at guarded waypoint ``index``: hold the joints, let the arm come
        to rest, and report where the TCP stopped."""
        self.stop()
        for _ in range(int(np.ceil(0.1 / self.tick))):
            mujoco.mj_step(self.model, self.data, self.control_substeps)
            peak = self._check_force(index, waypoints[index], peak)
            if self.on_tick is not None:
                self.on_tick()
        return MotionReport(np.array([*reached, self.tcp_position()]), peak, waypoints, index)

    def stop(self) -> None:
        """Hold the joints where they are now."""
        self.data.ctrl[self._act] = self.joints()

    def tcp_position(self) -> np.ndarray:
        return self.base.point_to_base(self.data.site_xpos[self._tcp])

    def tcp_force(self) -> np.ndarray:
        """Sum of the contact forces on the tool's finger and palm ``(3,)`` (N, base)."""
        _, forces = self.tool_contacts()
        return self.base.vector_to_base(forces.sum(axis=0))

    def tool_contacts(self, other: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The tool's contacts now (with the geoms flagged in the boolean mask ``other``
        ``(ngeom,)`` only, if given): world points ``(K, 3)`` and the forces ``(K, 3)``
        (N, world frame) that they apply to the tool."""
        m, d = self.model, self.data
        n = d.ncon
        if n == 0:
            return np.zeros((0, 3)), np.zeros((0, 3))
        # The contacts are filtered as arrays: the force is read at every physics step.
        tool = self._tool_geom
        geom = d.contact.geom[:n]
        on1, on2 = tool[geom[:, 0]], tool[geom[:, 1]]
        hit = on1 | on2
        if other is not None:
            hit &= np.where(on1, other[geom[:, 1]], other[geom[:, 0]])
        idx = np.flatnonzero(hit)
        local = np.zeros((len(idx), 6))
        for row, i in enumerate(idx):
            mujoco.mj_contactForce(m, d, int(i), local[row])
        # The contact force acts on geom2 along +normal (frame row 0) from geom1.
        world = np.einsum("kji,kj->ki", d.contact.frame[idx].reshape(-1, 3, 3), local[:, :3])
        sign = np.where(on2[idx], 1.0, -1.0)
        return d.contact.pos[idx].copy(), world * sign[:, None]
