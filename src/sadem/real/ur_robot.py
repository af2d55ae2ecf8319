"""The arm on hardware: a UR5 / UR5e over ``ur-rtde`` behind :class:`~sadem.real.robot.Robot`
(``moveL`` per waypoint, the TCP force read back, ``stopL`` over the limit;
``dry_run=True`` prints the checked plan and opens no connection)."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from typing import Any, TextIO

import numpy as np

from sadem.real.robot import (
    HOME_POSITION,
    Limits,
    MotionReport,
    PushConfig,
    RobotConnectionError,
    RobotError,
    UnreachableError,
    Waypoint,
    _CheckedRobot,
    check_waypoints,
    plan_push,
)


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
                    f"at {wp.speed:.3f} m/s",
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
                peak = self._check_force(i, wp, peak)
                here = self.tcp_position()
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
