"""The arm's MuJoCo twin behind :class:`~sadem.real.robot.Robot`: a UR5e
(:mod:`sadem.real.ur5e`) with the closed-finger tool, driven along ``mink``'s inverse
kinematics, in an empty world or the bin (:func:`bin_world`)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import mujoco
import numpy as np

from sadem.real.robot import (
    HOME_POSITION,
    BaseFrame,
    Limits,
    MotionReport,
    RobotError,
    UnreachableError,
    Waypoint,
    _CheckedRobot,
    check_waypoints,
)
from sadem.real.ur5e import HOME_JOINTS, JOINT_NAMES, ToolConfig, arm_spec
from sadem.sim.objects import ObjectSpec
from sadem.sim.scene import Panel, SceneConfig, build_spec, sample_layout


def bin_world(
    obj: ObjectSpec, panels: Sequence[Panel] | None = None, cfg: SceneConfig | None = None
) -> mujoco.MjSpec:
    """The bin of :func:`~sadem.sim.scene.build_spec` for :class:`SimRobot`: ``obj`` on
    its free joint (at the spec's start pose: pose it through ``SimRobot.data``), the
    panels placed at ``panels`` (the fixed layout by default) and the floating gripper,
    its mocap target, weld and contact pairs removed (the arm's tool replaces it; its
    contacts are rigid, whatever ``cfg.soft_model``). ``cfg``: the default scene's
    when ``None``."""
    cfg = cfg if cfg is not None else SceneConfig()
    spec = build_spec(obj, cfg)
    if panels is None:
        panels = sample_layout(np.random.default_rng(0), "fixed", cfg)
    for i, panel in enumerate(panels):
        # The geometry of Scene.set_layout, written into the spec before compiling.
        geom = spec.geom(f"panel_{i}")
        normal = np.asarray(panel.normal)
        centre = np.asarray(panel.centre) - normal * panel.thickness / 2
        geom.pos = [centre[0], centre[1], panel.height / 2]
        geom.quat = [np.cos(panel.yaw / 2), 0.0, 0.0, np.sin(panel.yaw / 2)]
        geom.size = [panel.half_length, panel.thickness / 2, panel.height / 2]
    for pair in list(spec.pairs):
        if pair.geomname1 in ("finger", "palm"):
            spec.delete(pair)
    spec.delete(spec.equality("gripper_weld"))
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
    starts.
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
        m, d = self.model, self.data
        peak = 0.0
        reached = []
        settle_ticks = int(np.ceil(self.settle_time / self.tick))
        for i, (wp, rows) in enumerate(zip(waypoints, self._segments, strict=True)):
            for q in rows:
                d.ctrl[self._act] = q
                mujoco.mj_step(m, d, self.control_substeps)
                peak = self._check_force(i, wp, peak)
                if self.on_tick is not None:
                    self.on_tick()
            for _ in range(settle_ticks):
                close = np.linalg.norm(self.tcp_position() - wp.position) <= self.reach_tol
                if close and np.abs(d.qvel[self._qvel]).max() < self.still_speed:
                    break
                mujoco.mj_step(m, d, self.control_substeps)
                peak = self._check_force(i, wp, peak)
            here = self.tcp_position()
            if np.linalg.norm(here - wp.position) > self.reach_tol:
                self.stop()
                raise RobotError(
                    f"waypoint {i} ({wp!r}) not reached within {self.settle_time} s: the "
                    f"TCP is {1e3 * np.linalg.norm(here - wp.position):.1f} mm off "
                    "(blocked?); the arm holds where it is"
                )
            reached.append(here)
        return MotionReport(np.array(reached), peak, waypoints)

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
        tool = self._tool_geom
        points, forces = [], []
        local = np.zeros(6)
        for i in range(d.ncon):
            g1, g2 = d.contact.geom[i]
            if not (tool[g1] or tool[g2]):
                continue
            if other is not None and not (other[g2] if tool[g1] else other[g1]):
                continue
            mujoco.mj_contactForce(m, d, i, local)
            # The contact force acts on geom2 along +normal (frame row 0) from geom1.
            world = d.contact.frame[i].reshape(3, 3).T @ local[:3]
            points.append(d.contact.pos[i].copy())
            forces.append(world if tool[g2] else -world)
        return np.array(points).reshape(-1, 3), np.array(forces).reshape(-1, 3)
