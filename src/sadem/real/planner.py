"""Collision-free approaches for the arm: from home, over the bin at a clear height, down
beside the object and into the push (paper Sec. V-C's two contact modes).

The simulated primitive teleports its gripper to the pre-contact point; an arm has to
travel there through the bin, past the object and the panels. :class:`ApproachPlanner`
plans that travel for one push and checks it before anything moves:

1. **start points**, in order of preference: the paper's mode start (a top contact's
   pre-contact point ``precontact`` out along the normal; a side contact's point
   ``side_offset`` behind the contact along the motion), then, for a side contact, the
   simulator's own pre-contact point out along the normal (what the policies were
   trained on);
2. **descent points**: straight above the start, then ``descent_step`` at a time
   further out, away from the contact (horizontally), up to ``descent_tries`` times;
   the tool comes down there and slides in to the start at its height;
3. **the path**: the robot's TCP now -> ``above`` (the descent point at the clear
   height: :attr:`PushConfig.transit_height`, raised above the tallest of the object's
   hull and the panels by ``clear_margin``) -> ``down`` -> ``start`` -> ``contact`` ->
   the strides -> (side contacts) ``back off`` -> ``retreat`` (up to the clear height)
   -> ``home``;
4. **the check**: the tool (the arm's own palm and finger geoms,
   :func:`~sadem.real.ur5e.add_tool`, pointing down as the arm holds it) is swept along
   every segment at ``resolution`` steps in a MuJoCo model of the cell (the bin world
   of :func:`~sadem.real.robot.bin_world`: floor, the panels where they were fitted,
   the object's model at its located pose), and ``mujoco.mj_geomDistance`` gives its
   distance to each obstacle. Travel to the start keeps ``margin`` from object and
   panels; the move in to the contact may touch the object (up to
   ``contact_tolerance`` deep, the simulator's ``max_penetration``: the finger meets it
   at the contact) but keeps the margin from the panels; the strides and the way back
   must not touch a panel or the floor (the object has moved by then: it is not
   checked there). The fingertip never touches the floor.

The first (start, descent) pair whose path passes is the plan; if none does,
:class:`ApproachRefused` says why for each start point and nothing has moved. The run
then tries the policy's next-best contact (:mod:`sadem.real.run`).

The tool keeps one orientation and moves on straight lines, so its swept volume is
fixed by the TCP path alone; an inverse-kinematics collision limit (``mink``'s) would
bend the arm's joints, not the tool's path, and the arm's links stay high above the bin.
Both robots then run the plan through :meth:`Robot.follow
<sadem.real.robot.Robot.follow>`, which still checks workspace, speeds, reachability and
force.

Frames: contact, normal and direction come in the world frame (perception's); the
waypoints go out in the robot's base frame (:class:`~sadem.real.robot.BaseFrame`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from sadem.core.geometry import Pose
from sadem.real.robot import (
    BaseFrame,
    LimitError,
    PushConfig,
    Waypoint,
    bin_world,
    contact_mode,
    panel_box,
)
from sadem.real.ur5e import ToolConfig, add_tool
from sadem.sim.objects import ObjectSpec
from sadem.sim.scene import Panel, SceneConfig

if TYPE_CHECKING:  # perception needs Open3D; the planner itself does not
    from sadem.real.perception import Plane

__all__ = [
    "GROUPS",
    "ApproachPlan",
    "ApproachPlanner",
    "ApproachRefused",
    "PlannerConfig",
    "fitted_panels",
]

GROUPS = ("object", "panel", "floor")
"""The obstacles the tool is checked against."""

# What each kind of segment must keep from each obstacle (m; None: not checked).
TRANSIT, APPROACH, PUSH, LEAVE = "transit", "approach", "push", "leave"

# Where the tool body's frame (the flange) sits: the tool points straight down.
_TOOL_DOWN = np.diag([1.0, -1.0, -1.0])


class ApproachRefused(LimitError):
    """No start point of a push can be reached without a collision; nothing was moved."""


@dataclass(frozen=True)
class PlannerConfig:
    """The approach planner's clearances and search (SI units, module docstring).

    ``margin``: the least distance from the tool to the object and the panels on the way
    to the start point; ``contact_tolerance``: how deep the finger may meet the object
    on the move in to the contact (the located model is a few tenths of a millimetre
    off); ``resolution``: the path's sampling step; ``clear_margin``: how far the
    fingertip passes above the tallest obstacle at the clear height;
    ``descent_step`` / ``descent_tries``: the descent points tried further out;
    ``normal_start``: a side contact may also start at the simulator's pre-contact
    point, out along the normal; ``max_candidates``: how many of the policy's points, best
    first, a step tries before it gives up.
    """

    margin: float = 0.005
    contact_tolerance: float = 0.003
    resolution: float = 0.005
    clear_margin: float = 0.02
    descent_step: float = 0.01
    descent_tries: int = 3
    normal_start: bool = True
    max_candidates: int = 16

    def __post_init__(self) -> None:
        for name in ("margin", "contact_tolerance", "clear_margin", "descent_step"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"PlannerConfig.{name} must be finite and >= 0, got {value!r}")
        if not (np.isfinite(self.resolution) and self.resolution > 0.0):
            raise ValueError(f"PlannerConfig.resolution must be > 0, got {self.resolution!r}")
        if self.descent_tries < 0 or self.max_candidates < 1:
            raise ValueError(
                f"descent_tries must be >= 0 and max_candidates >= 1, got "
                f"{self.descent_tries} and {self.max_candidates}"
            )

    def required(self, kind: str) -> dict[str, float | None]:
        """The least distance (m) a segment of ``kind`` keeps from each obstacle group."""
        return {
            TRANSIT: {"object": self.margin, "panel": self.margin, "floor": 0.0},
            APPROACH: {"object": -self.contact_tolerance, "panel": self.margin, "floor": 0.0},
            PUSH: {"object": None, "panel": 0.0, "floor": 0.0},
            LEAVE: {"object": None, "panel": 0.0, "floor": 0.0},
        }[kind]


@dataclass(frozen=True)
class ApproachPlan:
    """A checked path: ``waypoints`` (base frame) from the TCP's position when planned to
    home, the ``start`` point used (``"mode"``: the paper's; ``"normal"``: the
    simulator's pre-contact point), the contact ``mode`` (top or side), the
    ``clear_height`` (m, base frame) and the least distance the path keeps from each
    obstacle group where it is checked (m)."""

    waypoints: list[Waypoint]
    start: str
    mode: str
    clear_height: float
    clearance: dict[str, float]


def fitted_panels(
    walls: Sequence[Plane], panels: Sequence[Panel], max_angle: float = np.deg2rad(10.0)
) -> tuple[Panel, ...]:
    """``panels`` moved onto the fitted inner faces ``walls``: each panel whose inward
    normal is within ``max_angle`` of a fitted face's takes that face's line and
    direction (its length, height and thickness kept); a panel no face matches stays
    where it is. What the cameras see of the panels then decides where the tool may go.
    """
    out = []
    for panel in panels:
        normal = np.r_[panel.normal, 0.0]
        best = None
        for wall in walls:
            n = np.asarray(wall.normal, dtype=float)
            flat = np.r_[n[:2], 0.0]
            if np.linalg.norm(flat) < 1e-9:
                continue
            flat /= np.linalg.norm(flat)
            cos = float(flat @ normal)
            if cos > np.cos(max_angle) and (best is None or cos > best[0]):
                best = (cos, wall, flat)
        if best is None:
            out.append(panel)
            continue
        _, wall, flat = best
        # The fitted face's point nearest the panel's old face centre, at mid height.
        centre = np.r_[panel.centre, panel.height / 2]
        centre = centre - wall.distance(centre[None])[0] * np.asarray(wall.normal)
        out.append(
            Panel(
                centre=(float(centre[0]), float(centre[1])),
                normal=(float(flat[0]), float(flat[1])),
                half_length=panel.half_length,
                height=panel.height,
                thickness=panel.thickness,
            )
        )
    return tuple(out)


class ApproachPlanner:
    """Plans and checks one push's path for the arm (module docstring).

    ``obj``: the object's model; ``panels``: the bin's panels (world frame; move them
    with :meth:`set_panels`, e.g. onto :func:`fitted_panels`); ``base``: the robot's
    base in the world; ``push``: the arm's primitive; ``tool``: the arm's tool (its
    finger radius places the TCP off the contact); ``home``: the TCP's rest position
    (base frame), where each plan ends; ``scene``: the bin's constants (floor, panel
    and object geometry); ``cfg``: clearances and search.
    """

    def __init__(
        self,
        obj: ObjectSpec,
        panels: Sequence[Panel],
        base: BaseFrame,
        push: PushConfig,
        home: Sequence[float],
        tool: ToolConfig | None = None,
        scene: SceneConfig | None = None,
        cfg: PlannerConfig = PlannerConfig(),
    ) -> None:
        self.obj = obj
        self.base = base
        self.push = push
        self.home = np.asarray(home, dtype=float)
        if self.home.shape != (3,) or not np.all(np.isfinite(self.home)):
            raise ValueError(f"home must be a finite 3-vector (base frame), got {home!r}")
        self.tool = tool if tool is not None else ToolConfig()
        self.cfg = cfg
        spec = bin_world(obj, tuple(panels), scene)
        flange = spec.worldbody.add_body(
            name="planned_tool", mocap=True, quat=_quat(base.rot @ _TOOL_DOWN)
        )
        add_tool(flange, self.tool)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._mocap = int(m.body("planned_tool").mocapid[0])
        self._tool_geoms = [int(m.geom(n).id) for n in ("finger", "palm")]
        # The flange sits tcp_offset above the TCP along the tool axis, which points down.
        self._flange_offset = np.array([0.0, 0.0, self.tool.tcp_offset])
        joint = m.joint("object_free")
        self._qpos = int(joint.qposadr[0])
        object_body = int(m.body("object").id)
        self._groups = {
            "object": [int(g) for g in np.flatnonzero(m.geom_bodyid == object_body)],
            "panel": [int(m.geom(f"panel_{i}").id) for i in range(len(panels))],
            "floor": [int(m.geom("floor").id)],
        }
        self._panels = tuple(panels)
        self._pose: Pose | None = None

    @property
    def panels(self) -> tuple[Panel, ...]:
        return self._panels

    def set_pose(self, pose: Pose) -> None:
        """Put the object's model at ``pose`` (world frame): its located pose now."""
        self._pose = pose
        self.data.qpos[self._qpos : self._qpos + 3] = pose.pos
        self.data.qpos[self._qpos + 3 : self._qpos + 7] = pose.quat

    def set_panels(self, panels: Sequence[Panel]) -> None:
        """Move the panels (as many as the model was built with) to ``panels``."""
        panels = tuple(panels)
        if len(panels) != len(self._groups["panel"]):
            raise ValueError(
                f"the planner was built with {len(self._groups['panel'])} panels, got {len(panels)}"
            )
        for geom, panel in zip(self._groups["panel"], panels, strict=True):
            pos, quat, size = panel_box(panel)
            self.model.geom_pos[geom] = pos
            self.model.geom_quat[geom] = quat
            self.model.geom_size[geom] = size
            # The broad phase's bounding sphere must cover a panel made longer.
            self.model.geom_rbound[geom] = float(np.linalg.norm(size))
        self._panels = panels

    def clear_height(self) -> float:
        """The TCP height (base frame) of moves over the bin: the primitive's transit
        height, raised until the fingertip passes ``clear_margin`` above the object's
        hull and every panel."""
        tops = [p.height for p in self._panels]
        if self._pose is not None:
            hull = self.obj.hull_vertices @ self._pose.rot.T + self._pose.pos
            tops.append(float(hull[:, 2].max()))
        top = max(tops, default=0.0) - self.base.position[2]
        return max(
            self.push.floor_z + self.push.transit_height,
            top + self.tool.radius + self.cfg.clear_margin,
        )

    def clearance(self, tcp: np.ndarray) -> dict[str, float]:
        """The tool's least distance (m) to each obstacle group with the TCP at ``tcp``
        ``(3,)`` (base frame), capped at 0.1 m."""
        self._place(tcp)
        return {group: self._distance(group, 0.1) for group in GROUPS}

    def plan(
        self,
        contact: np.ndarray,
        normal: np.ndarray,
        direction: np.ndarray,
        origin: np.ndarray,
    ) -> ApproachPlan:
        """The checked path of one push (module docstring) from the TCP at ``origin``
        ``(3,)`` (base frame) for the ``contact`` ``(3,)``, outward ``normal`` and push
        ``direction`` (world frame).

        Raises:
            ValueError: a vector is not finite, or a direction is zero.
            ApproachRefused: no start point passes (the message gives each one's reason).
        """
        if self._pose is None:
            raise ValueError("ApproachPlanner.plan needs the object's pose: call set_pose")
        c = np.asarray(contact, dtype=float)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise ValueError(f"contact must be a finite 3-vector, got {contact!r}")
        origin = np.asarray(origin, dtype=float)
        if origin.shape != (3,) or not np.all(np.isfinite(origin)):
            raise ValueError(f"origin must be a finite 3-vector (base frame), got {origin!r}")
        base, push = self.base, self.push
        n = _unit(base.vector_to_base(np.asarray(normal, dtype=float)), "normal")
        a = _unit(base.vector_to_base(np.asarray(direction, dtype=float)), "direction")
        floor = push.floor_z + self.tool.radius + push.min_finger_height
        touch = base.point_to_base(c) + self.tool.radius * n
        touch[2] = max(touch[2], floor)
        mode = contact_mode(n, push)
        starts = {
            "mode": touch + push.precontact * n if mode == "top" else touch - push.side_offset * a
        }
        if mode == "side" and self.cfg.normal_start:
            starts["normal"] = touch + push.precontact * n
        clear = self.clear_height()
        reasons = []
        for name, start in starts.items():
            start = np.array([start[0], start[1], max(start[2], floor)])
            outward = start[:2] - touch[:2]
            if np.linalg.norm(outward) < 1e-6:
                outward = -a[:2]
            norm = float(np.linalg.norm(outward))
            descents = [start]
            if norm > 1e-6:
                step = self.cfg.descent_step * np.r_[outward / norm, 0.0]
                descents += [start + k * step for k in range(1, self.cfg.descent_tries + 1)]
            first = None
            for descent in descents:
                path = self._path(descent, start, touch, a, mode, clear, floor)
                failure, clearance = self._check(origin, path)
                if failure is None:
                    return ApproachPlan([wp for wp, _ in path], name, mode, float(clear), clearance)
                first = first or failure
            reasons.append(f"{name} start {np.round(start, 4).tolist()} m: {first}")
        raise ApproachRefused(
            f"no collision-free approach to the {mode} contact at "
            f"{np.round(c, 4).tolist()} m (world) pushing along "
            f"{np.round(np.asarray(direction, dtype=float), 3).tolist()}: "
            + "; ".join(reasons)
            + "; nothing was moved"
        )

    def leave(self, here: np.ndarray, direction: np.ndarray, mode: str) -> list[Waypoint]:
        """The way out of a push that stopped short at ``here`` ``(3,)`` (base frame; a
        guarded stride): for a side contact ``side_offset`` back against the push
        ``direction`` (world frame), then up to the clear height and home, checked as
        the end of a planned push is.

        Raises:
            ApproachRefused: that way touches a panel or the floor.
        """
        push = self.push
        floor = push.floor_z + self.tool.radius + push.min_finger_height
        here = np.asarray(here, dtype=float)
        a = _unit(self.base.vector_to_base(np.asarray(direction, dtype=float)), "direction")
        path = []
        if mode == "side":
            back = here - push.side_offset * a
            back = np.r_[back[:2], max(back[2], floor)]
            path.append(Waypoint(back, push.leave_speed, "back off", guard=push.push_guard))
        last = path[-1].position if path else here
        clear = self.clear_height()
        path.append(Waypoint(np.r_[last[:2], max(clear, last[2])], push.approach_speed, "retreat"))
        path.append(Waypoint(self.home.copy(), push.travel_speed, "home"))
        self.check(here, path, LEAVE)
        return path

    def check(self, origin: np.ndarray, waypoints: Sequence[Waypoint], kind: str = TRANSIT) -> None:
        """Sweep the tool from ``origin`` ``(3,)`` through ``waypoints`` (base frame), every
        segment held to the clearances of ``kind`` (``transit``: the margin from object
        and panels), e.g. a probe's press approach before it moves.

        Raises:
            ApproachRefused: a segment breaches them (the message says where).
        """
        if self._pose is None:
            raise ValueError("ApproachPlanner.check needs the object's pose: call set_pose")
        if kind not in (TRANSIT, APPROACH, PUSH, LEAVE):
            raise ValueError(
                f"kind must be one of {[TRANSIT, APPROACH, PUSH, LEAVE]}, got {kind!r}"
            )
        failure, _ = self._check(np.asarray(origin, dtype=float), [(w, kind) for w in waypoints])
        if failure is not None:
            raise ApproachRefused(f"{failure}; nothing was moved")

    def _path(
        self,
        descent: np.ndarray,
        start: np.ndarray,
        touch: np.ndarray,
        a: np.ndarray,
        mode: str,
        clear: float,
        floor: float,
    ) -> list[tuple[Waypoint, str]]:
        """The waypoints of one (start, descent) choice with each segment's kind."""
        push = self.push

        def low(p: np.ndarray) -> np.ndarray:
            return np.array([p[0], p[1], max(p[2], floor)])

        path = [
            (
                Waypoint(np.r_[descent[:2], max(clear, descent[2])], push.travel_speed, "above"),
                TRANSIT,
            )
        ]
        if np.linalg.norm(descent - start) > 1e-9:
            path.append((Waypoint(descent, push.approach_speed, "down"), TRANSIT))
        path.append((Waypoint(start, push.approach_speed, "start"), TRANSIT))
        path.append((Waypoint(touch, push.approach_speed, "contact"), APPROACH))
        for k in range(push.n_strides):
            end = low(path[-1][0].position + push.stride * a)
            stride = Waypoint(end, push.push_speed, f"stride {k + 1}", guard=push.push_guard)
            path.append((stride, PUSH))
        if mode == "side":
            # Guarded: an object that fell back across the way out stops the back off,
            # and the arm leaves straight up from there (sadem.real.run).
            back = low(path[-1][0].position - push.side_offset * a)
            guard = push.push_guard
            path.append((Waypoint(back, push.leave_speed, "back off", guard=guard), LEAVE))
        last = path[-1][0].position
        path.append(
            (Waypoint(np.r_[last[:2], max(clear, last[2])], push.approach_speed, "retreat"), LEAVE)
        )
        path.append((Waypoint(self.home.copy(), push.travel_speed, "home"), LEAVE))
        return path

    def _check(
        self, origin: np.ndarray, path: list[tuple[Waypoint, str]]
    ) -> tuple[str | None, dict[str, float]]:
        """Sweep the tool along ``path`` from ``origin``: the first breach (a sentence)
        or ``None``, and the least distance kept from each group where checked."""
        least = {group: np.inf for group in GROUPS}
        here = origin
        for i, (wp, kind) in enumerate(path):
            required = self.cfg.required(kind)
            length = float(np.linalg.norm(wp.position - here))
            steps = max(1, int(np.ceil(length / self.cfg.resolution)))
            for s in np.arange(1, steps + 1) / steps:
                point = here + s * (wp.position - here)
                self._place(point)
                for group, need in required.items():
                    if need is None:
                        continue
                    distance = self._distance(group, need + 0.05)
                    least[group] = min(least[group], distance)
                    if distance < need or (need == 0.0 and distance <= 0.0):
                        where = np.round(self.base.point_to_world(point), 4).tolist()
                        return (
                            f"the tool would come within {1e3 * distance:.1f} mm of the "
                            f"{group} (needs {1e3 * need:.1f} mm) at {where} m (world) on "
                            f"the way to waypoint {i} ({wp.label!r})",
                            least,
                        )
            here = wp.position
        return None, {g: float(v) for g, v in least.items() if np.isfinite(v)}

    def _place(self, tcp: np.ndarray) -> None:
        """Put the tool with its TCP at ``tcp`` (base frame) and compute the geometry."""
        world = self.base.point_to_world(np.asarray(tcp, dtype=float))
        self.data.mocap_pos[self._mocap] = world + self._flange_offset
        mujoco.mj_kinematics(self.model, self.data)

    def _distance(self, group: str, distmax: float) -> float:
        """The tool's least signed distance (m) to ``group``, at most ``distmax``."""
        m, d = self.model, self.data
        best = distmax
        for obstacle in self._groups[group]:
            for tool in self._tool_geoms:
                best = min(best, mujoco.mj_geomDistance(m, d, tool, obstacle, distmax, None))
        return float(best)


def _unit(vector: np.ndarray, name: str) -> np.ndarray:
    v = np.asarray(vector, dtype=float)
    norm = float(np.linalg.norm(v)) if v.shape == (3,) else 0.0
    if not np.isfinite(norm) or norm < 1e-9:
        raise ValueError(f"{name} must be a finite non-zero 3-vector, got {vector!r}")
    return v / norm


def _quat(rot: np.ndarray) -> list[float]:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rot).ravel())
    return quat.tolist()
