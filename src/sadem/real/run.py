"""The paper's real pipeline (Sec. V-C) over the real parts: probe, decide, manipulate.

One episode on a :class:`Cell` (the twin, :class:`TwinCell`, or hardware,
:class:`HardwareCell`: a camera rig, an arm and the bin's known panels):

1. **Stage.** The twin puts the object in a random stable pose that is not graspable,
   inside the bin's panels, rigid or soft (``k_s`` drawn as in training); on hardware
   the operator places it.
2. **Perceive.** The rig's frames are fused and segmented
   (:func:`~sadem.real.perception.perceive`); the arm waits at its home position, out
   of the cameras' crop.
3. **Locate.** A global start for ICP, with no knowledge of the true pose: every
   stable pose of the object at 12 yaws, centred on the object cloud, each refined by
   :class:`~sadem.real.perception.IcpTracker`; the fittest is the initial pose.
4. **Probe.** ``T`` presses from above at points of the cloud's top face
   (:func:`~sadem.sim.probing.choose_press_points`): a guarded move down in
   ``press_step`` increments until the TCP force reaches the press's target; the
   fingertip's travel past first contact is the compression. The twin's objects are
   rigid geometry, as in the simulator, so the twin adds the stiffness model's
   compression ``|F| / k_s`` to the arm's travel, and a soft object's pushes get the
   torque correction of :mod:`sadem.sim.stiffness` at every control tick. ``k_s`` is
   the least-squares fit of force against compression
   (:func:`~sadem.sim.probing.stiffness_from_compressions`), and the contact clouds
   (:func:`~sadem.sim.probing.contact_cloud`) are built as the simulator's probe
   builds them, for a high-level agent's tactile input.
5. **Decide.** Rigid -> poke, soft -> flip (the split that the paper's high-level agent
   learns, Table 2), and that strategy's suggested target pose
   (:func:`~sadem.tasks.decide.suggested_pose`) from the located pose and the bin's
   panels; or, with a high-level agent, its decision from Decide-v0's observation of
   the presses, the panels and the grasp prior (:mod:`sadem.real.high`).
6. **Manipulate.** At most ``max_steps`` pushes: the observation of ``Manipulate-v0``'s
   contract (object cloud and normals, goal flow from the ICP pose to the target, the
   labelled env cloud), the low-level policy's action, its path planned and checked
   against object, panels and floor (:class:`~sadem.real.planner.ApproachPlanner`:
   the paper's top and side contact modes from a clear height; a contact that cannot
   be approached gives way to the policy's next-best point), :meth:`Robot.follow
   <sadem.real.robot.Robot.follow>` through it and home (guarded strides), perceive,
   track. The run stops when the *estimated* pose meets the success
   condition (the robot knows no other); the twin also scores the true pose, which is
   what its success rate reports.

``clouds="mesh"`` (twin only) replaces steps 2-3 by the simulator's mesh-sampled clouds
at the true pose: the same scenes, arm and pushes, so the difference in success is the
perception gap alone.

Every episode writes ``episode_NNNN/`` in the run folder: ``steps.jsonl`` (one record
per step: ICP pose, fitness and error, the action, the contacts refused before it and
why, the planned waypoints, the TCP's peak force, seconds; a stopped step's entry with
the error), ``clouds_NN.npz`` (the fused capture and the observation), ``replay.npz`` (what the
episode read from the cell and the run's settings, :mod:`sadem.real.tape`: what
:mod:`sadem.real.replay` runs the episode again from) and, with ``film=True``,
``film.gif`` of the twin.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import mujoco
import numpy as np

from sadem.core.geometry import Pose, mat_to_quat
from sadem.core.io import atomic_path, atomic_write_text
from sadem.core.provenance import versions
from sadem.core.types import ACTION_TYPES, check_choice
from sadem.envs.base import WORLD_BOUND
from sadem.envs.manipulate import SOFTNESS
from sadem.policies.base import EpisodicPolicy, Policy
from sadem.priors.poses import stable_poses
from sadem.real.cameras import KINECT_NOISE, Calibration, CameraRig, SimRig
from sadem.real.high import HighLevel, decide, decide_observation
from sadem.real.localization import follow, locate, symmetric_angle, symmetric_pose, symmetries
from sadem.real.perception import (
    FusedCloud,
    IcpDivergedError,
    IcpTracker,
    PerceptionConfig,
    PerceptionError,
    fuse,
    fusion_from_views,
    segment,
)
from sadem.real.planner import (
    ApproachPlan,
    ApproachPlanner,
    ApproachRefused,
    PlannerConfig,
    fitted_panels,
)
from sadem.real.robot import (
    TWIN_BASE,
    BaseFrame,
    ForceLimitError,
    Limits,
    ProtectiveStopError,
    PushConfig,
    Robot,
    SimRobot,
    UnreachableError,
    Waypoint,
    bin_world,
)
from sadem.real.source import OBSERVE, draw_env_cloud, draw_object_cloud
from sadem.real.tape import TAPE_FILE, Tape
from sadem.real.ur5e import ToolConfig
from sadem.sim.objects import ObjectSpec
from sadem.sim.perception import CAMERAS, MeshSurfaceSource, SurfaceSamples, sample_surface
from sadem.sim.primitive import PrimitiveConfig
from sadem.sim.probing import (
    ProbeConfig,
    choose_press_points,
    contact_cloud,
    stiffness_from_compressions,
)
from sadem.sim.rendering import close_renderer, open_renderer
from sadem.sim.scene import Panel, SceneConfig, sample_layout, write_compliance
from sadem.sim.stiffness import (
    MAX_STRAIN,
    StiffnessRange,
    compression,
    softness,
    torque_correction,
)
from sadem.tasks.decide import suggested_pose
from sadem.tasks.manipulate import (
    TaskConfig,
    is_success,
    mean_distance,
    nearest_equivalent,
    sample_initial,
    turn_matrices,
)

__all__ = [
    "CLOUDS",
    "Cell",
    "EpisodeRecord",
    "HardwareCell",
    "PushHook",
    "RunConfig",
    "Streams",
    "TwinCell",
    "episode_settings",
    "run_episode",
    "summarize",
]

CLOUDS = ("twin", "mesh")
"""Where the twin's observations come from: its cameras (fused, ICP) or the meshes."""

PushHook = Callable[[int, dict[str, Any], int, np.ndarray, np.ndarray, dict[str, Any]], None]
"""What :func:`run_episode` calls at each step before the push moves:
``(step, obs, index, direction, path, info)``: the policy's observation, the object point
pushed at (an index into ``obs["object_points"]``) and the push direction, the planned
TCP waypoints ``(n, 3)`` (empty when every contact was refused), and ``info`` (``object``,
``stiffness``, ``k_s``, ``action_type`` and the estimated ``distance`` to the target).
Everything is in the world frame of the clouds: the planner's waypoints, planned in the
robot's base frame, are converted with :meth:`BaseFrame.point_to_world
<sadem.real.robot.BaseFrame.point_to_world>`."""


TWIN_PUSH = PushConfig.from_primitive(PrimitiveConfig(), approach_speed=0.2)
"""The arm's push: the simulated primitive's distances and its 0.2 m/s push (the
policies were trained on it; at :class:`~sadem.real.robot.PushConfig`'s 0.03 m/s no
episode of a short check in the twin succeeded, scripted or agent, against 5 of 10
scripted rigid ones at 0.2 m/s), with the approach at 0.2 m/s instead of 0.4 (under
:class:`~sadem.real.robot.Limits`' 0.25 m/s)."""


@dataclass(frozen=True)
class RunConfig:
    """Constants of a real run (SI units).

    ``max_steps``: pushes per episode (the paper's 10); ``n_object_points`` /
    ``n_env_points``: the low-level policy's cloud sizes; ``wall_fraction``: the share of
    panel points in the env cloud (the simulator's); ``press_step``: the guarded press's
    increment; ``contact_force``: the force that counts as first contact;
    ``locate_yaws``: yaws tried per stable pose by
    :func:`~sadem.real.localization.locate`, which also runs when tracking from the last
    pose fits less than ``relocate_fitness``; ``film``: write a GIF of the twin (a frame
    every ``film_every`` control ticks); ``push``: the arm's primitive
    (:data:`TWIN_PUSH`); ``observe``: the object points the policy gets, ``model`` (the
    object model's visible samples at the ICP pose: the agents were trained on mesh
    samples, and the fused points cost the shipped agent most of its success, see
    ``docs/results.md``) or ``fused`` (the capture's own points); ``observe_stiffness``: the
    policy also observes the object's ``softness``, from the presses' estimate of ``k_s``
    (an agent trained with Manipulate-v0's ``observe_stiffness``); ``planner``: the
    approach planner's clearances (:class:`~sadem.real.planner.PlannerConfig`).
    """

    max_steps: int = 10
    n_object_points: int = 128
    n_env_points: int = 128
    wall_fraction: float = 0.3
    press_step: float = 0.0005
    press_speed: float = 0.01
    contact_force: float = 0.1
    locate_yaws: int = 12
    relocate_fitness: float = 0.9
    observe: str = "model"
    observe_stiffness: bool = False
    film: bool = False
    film_every: int = 10
    task: TaskConfig = TaskConfig()
    probe: ProbeConfig = ProbeConfig()
    push: PushConfig = TWIN_PUSH
    perception: PerceptionConfig = PerceptionConfig()
    planner: PlannerConfig = PlannerConfig()

    def __post_init__(self) -> None:
        if min(self.max_steps, self.n_object_points, self.n_env_points, self.locate_yaws) < 1:
            raise ValueError(f"step and point counts must be >= 1, got {self}")
        check_choice("observe", self.observe, OBSERVE)
        if not (self.press_step > 0 and self.press_speed > 0 and self.contact_force > 0):
            raise ValueError("press_step, press_speed and contact_force must be > 0")


class Cell(Protocol):
    """Where a real run acts: cameras, an arm, and the bin's panels (world frame)."""

    rig: CameraRig
    robot: Robot
    base: BaseFrame
    panels: tuple[Panel, ...]
    tool: ToolConfig
    """The arm's tool: the geometry the approach planner keeps clear of the bin."""

    def stage(self, rng: np.random.Generator, stiffness: str) -> None:
        """Put a new object in the bin (``stiffness``: rigid, soft or mixed)."""
        ...

    def truth(self) -> tuple[Pose, float] | None:
        """The object's true pose and ``k_s``, where known (the twin); else ``None``."""
        ...

    def press_compression(self, force: float) -> float:
        """Compression (m) to add to the arm's travel under a press of ``force`` N: the
        twin's stiffness model; 0 on hardware (the object itself gives)."""
        ...

    def close(self) -> None: ...


class TwinCell:
    """The digital twin: the simulator's bin (fixed panels) with ``obj`` on a free
    joint, the UR5e twin (:class:`~sadem.real.robot.SimRobot`) beside it at
    :data:`~sadem.real.robot.TWIN_BASE`, and three simulated Kinects
    (:class:`~sadem.real.cameras.SimRig`, noise ``noise``; ``None``: exact depth;
    ``calibration``: the twin's own poses by default) rendering the same MuJoCo world,
    arm included."""

    def __init__(
        self,
        obj: ObjectSpec,
        seed: int = 0,
        noise: Any = KINECT_NOISE,
        limits: Limits | None = None,
        scene: SceneConfig | None = None,
        calibration: Calibration | None = None,
    ) -> None:
        limits = limits if limits is not None else Limits()
        scene = scene if scene is not None else SceneConfig()
        self.obj = obj
        self.scene_cfg = scene
        self.panels = sample_layout(np.random.default_rng(0), "fixed", scene)
        self.base = TWIN_BASE
        # The arm's finger is the simulated gripper's, whatever the scene's constants.
        self.tool = ToolConfig.from_scene(scene)
        self.arm = SimRobot(
            limits,
            world=bin_world(obj, self.panels, scene),
            base=self.base,
            tool=self.tool,
            tool_pairs=scene,
        )
        self.robot: Robot = self.arm
        self.model, self.data = self.arm.model, self.arm.data
        joint = self.model.joint("object_free")
        self._qpos = int(joint.qposadr[0])
        self._qvel = int(joint.dofadr[0])
        self._body = int(self.model.body("object").id)
        self._object_geom = self.model.geom_bodyid == self._body
        self.k_s = np.inf
        self.arm.on_tick = self._soften
        self.rig = SimRig(lambda: self, calibration, noise=noise, seed=seed)

    def stage(self, rng: np.random.Generator, stiffness: str) -> None:
        check_choice("stiffness", stiffness, ("rigid", "soft", "mixed"))
        if stiffness == "mixed":
            stiffness = "soft" if rng.random() < 0.5 else "rigid"
        self.k_s = StiffnessRange().sample(rng) if stiffness == "soft" else np.inf
        # Compliant contacts: the tool's and the panels' pairs with the object become
        # springs of k_s, as in the simulator's episode draw.
        write_compliance(self.model, self.k_s)
        pose = sample_initial(self.obj, stable_poses(self.obj), self.panels, rng, TaskConfig())
        # A twin can do what a lab cannot: start every episode from rest at home, even
        # after a stop that left the arm jammed against the object.
        self.arm.reset()
        if self.robot is not self.arm:
            self.robot.home()
        self.data.qpos[self._qpos : self._qpos + 7] = np.r_[pose.pos, pose.quat]
        self.data.qvel[self._qvel : self._qvel + 6] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def truth(self) -> tuple[Pose, float]:
        q = self.data.qpos[self._qpos : self._qpos + 7]
        return Pose(q[:3].copy(), q[3:] / np.linalg.norm(q[3:])), float(self.k_s)

    def press_compression(self, force: float) -> float:
        """``|F| / k_s``, capped at ``MAX_STRAIN`` of the object's least extent (foam
        densifies; the simulator's probe caps along the press normal); 0 under
        compliant contacts, where the tool's contact itself yields by that much."""
        if self.scene_cfg.soft_contacts:
            return 0.0
        extent = np.ptp(self.obj.hull_vertices, axis=0).min()
        return float(min(compression(force, self.k_s), MAX_STRAIN * extent))

    def _soften(self) -> None:
        """The stiffness model's torque correction on the object (soft objects only),
        from the tool's contacts with it, as the simulator applies it every tick."""
        d = self.data
        d.xfrc_applied[self._body] = 0.0
        if np.isinf(self.k_s) or not self.scene_cfg.soft_torque:
            return
        points, on_tool = self.arm.tool_contacts(self._object_geom)
        if len(points):
            d.xfrc_applied[self._body, 3:] = torque_correction(
                points, -on_tool, d.xipos[self._body], self.k_s
            )

    def close(self) -> None:
        self.rig.close()


class HardwareCell:
    """A lab's cell: its calibrated ``rig`` (e.g.
    :class:`~sadem.real.cameras.AzureKinectRig`), its ``robot`` (e.g.
    :class:`~sadem.real.robot.URRobot`), the robot's ``base`` in the world frame of the
    calibration, the bin's ``panels`` and the arm's ``tool`` (measure it: the
    approach planner keeps this geometry clear of object and panels). Staging asks the
    operator to place the object (``ask``: a prompt function, :func:`input` by
    default)."""

    def __init__(
        self,
        rig: CameraRig,
        robot: Robot,
        base: BaseFrame,
        panels: tuple[Panel, ...],
        ask: Callable[[str], str] = input,
        tool: ToolConfig | None = None,
    ) -> None:
        self.rig, self.robot, self.base, self.panels = rig, robot, base, panels
        self.tool = tool if tool is not None else ToolConfig()
        self._ask = ask

    def stage(self, rng: np.random.Generator, stiffness: str) -> None:
        self.robot.home()
        self._ask(f"place a {stiffness} object in the bin, lying flat, then press Enter: ")

    def truth(self) -> None:
        return None

    def press_compression(self, force: float) -> float:
        return 0.0

    def close(self) -> None:
        self.rig.close()
        close = getattr(self.robot, "close", None)
        if close is not None:
            close()


@dataclass
class EpisodeRecord:
    """What one real episode did (see the module docstring)."""

    episode: int
    object: str
    stiffness: str
    k_s: float
    k_s_estimate: float
    action_type: str
    target_pos: list[float]
    target_quat: list[float]
    success: bool
    """The true pose meets the success condition (twin); the estimate's on hardware."""
    estimated_success: bool
    steps: int
    final_distance: float
    icp_error_mm: list[float] = field(default_factory=list)
    icp_error_deg: list[float] = field(default_factory=list)
    seconds_per_step: float = 0.0
    error: str | None = None
    stop: str | None = None
    """What ended the episode early (:data:`STOPS`, or ``operator``); ``None``: nothing."""
    refused: int = 0
    """Contacts refused before motion (no collision-free approach), over all steps."""
    decision: dict[str, Any] = field(default_factory=lambda: {"by": "stiffness rule"})
    """Who decided target and strategy: the stiffness rule, or the high level (with its
    plane point and action, :meth:`~sadem.real.high.Decision.record`)."""
    seconds: dict[str, float] = field(default_factory=dict)


def press(
    cell: Cell,
    point: np.ndarray,
    normal: np.ndarray,
    target: float,
    cfg: RunConfig,
    planner: ApproachPlanner | None = None,
    tape: Tape | None = None,
) -> tuple[float, float]:
    """One guarded press into ``point`` ``(3,)`` (world) along ``-normal`` up to
    ``target`` N: the measured force (N) and the compression (m), the fingertip's
    travel past first contact plus :meth:`Cell.press_compression`.

    The approach moves ``press_step`` at a time, then, once the tool feels
    ``contact_force``, a tenth of that, so that the force does not overshoot its target
    by much on a stiff object. With a ``planner`` (the object's model at its located
    pose), the way down to the press start is checked against object, panels and floor
    first (:class:`~sadem.real.planner.ApproachRefused` before anything moves). What
    the arm measured goes on ``tape`` (:mod:`sadem.real.tape`)."""
    tape = tape if tape is not None else Tape()
    robot, base, push = cell.robot, cell.base, cfg.push
    radius = planner.tool.radius if planner is not None else push.finger_radius
    tcp = base.point_to_base(point + radius * normal)
    down = -base.vector_to_base(normal)
    start = tcp - down * cfg.probe.standoff
    clear = planner.clear_height() if planner is not None else 0.0
    transit = max(start[2], push.floor_z + push.transit_height, clear)
    approach = [
        Waypoint(np.r_[start[:2], transit], push.travel_speed, "above press"),
        Waypoint(start, push.approach_speed, "press start"),
    ]
    if planner is not None:
        planner.check(tape.tcp(robot.tcp_position), approach)

    def measure() -> tuple[float, float]:
        robot.follow(approach)
        zero = getattr(robot, "zero_force_sensor", None)
        if zero is not None:
            zero()
        travel, touched, force = 0.0, None, 0.0
        limit = cfg.probe.standoff + cfg.probe.max_depth
        while travel < limit:
            travel += cfg.press_step if touched is None else cfg.press_step / 10
            robot.move_to(start + travel * down, speed=cfg.press_speed)
            force = float(-robot.tcp_force() @ down)
            if touched is None and force > cfg.contact_force:
                touched = robot.tcp_position()
            if force >= target:
                break
        # The travel past first contact as the arm measured it, not as it was commanded.
        arm = 0.0 if touched is None else max(0.0, float((robot.tcp_position() - touched) @ down))
        robot.move_to(start, speed=push.approach_speed)
        robot.move_to(np.r_[start[:2], transit], speed=push.approach_speed)
        return force, arm + cell.press_compression(force)

    return tape.press(measure)


def _probe(
    cell: Cell,
    points: np.ndarray,
    normals: np.ndarray,
    rng: np.random.Generator,
    cfg: RunConfig,
    planner: ApproachPlanner | None = None,
    tape: Tape | None = None,
) -> tuple[float, np.ndarray, np.ndarray]:
    """Press the object ``T`` times: ``(k_s, clouds (T, N_t, 3), forces (T,))``. ``k_s``
    comes from the measured forces and compressions
    (:func:`~sadem.sim.probing.stiffness_from_compressions`); the contact clouds, the
    observed cloud dented by each compression as the simulator's probe builds them,
    are the high-level agent's tactile input. A press point whose approach the
    ``planner`` refuses gives way to the next of a longer list of press points.

    Raises:
        ApproachRefused: fewer than ``T`` press points can be approached.
    """
    n = cfg.probe.n_presses
    queue = [int(i) for i in choose_press_points(points, normals, n, cfg.probe, rng)]
    tried = set(queue)
    targets = np.linspace(*cfg.probe.force_range, n)
    clouds, forces, deltas = [], [], []
    refusals: list[str] = []
    for target in targets:
        while queue:
            i = queue.pop(0)
            try:
                force, delta = press(cell, points[i], normals[i], float(target), cfg, planner, tape)
            except ApproachRefused as exc:
                if not refusals:
                    # Drawn only when needed: a probe that is never refused keeps its draws.
                    more = choose_press_points(
                        points, normals, min(4 * n, len(points)), cfg.probe, rng
                    )
                    queue += [int(k) for k in more if int(k) not in tried]
                    tried.update(queue)
                refusals.append(str(exc))
                continue
            break
        else:
            raise ApproachRefused(
                f"only {len(forces)} of {n} press points can be approached: "
                + "; ".join(refusals[:2])
            )
        clouds.append(contact_cloud(points, normals, i, delta, cfg.probe, rng))
        forces.append(force)
        deltas.append(delta)
    cell.robot.home()
    forces_array = np.asarray(forces)
    k_s = stiffness_from_compressions(forces_array, np.asarray(deltas))
    return k_s, np.stack(clouds), forces_array


def _observation(
    samples: SurfaceSamples,
    idx: np.ndarray,
    points: np.ndarray,
    normals: np.ndarray,
    target: Pose,
    env_points: np.ndarray,
    env_labels: np.ndarray,
    action_type: str,
    k_s: float | None = None,
) -> dict[str, np.ndarray | int]:
    """``Manipulate-v0``'s observation: the goal flow of each point is that of its
    surface sample ``samples.points[idx]`` moved to ``target``; with ``k_s``, also the
    ``softness`` key of ``observe_stiffness``."""
    goal = samples.points[idx] @ target.rot.T + target.pos
    b = WORLD_BOUND
    obs: dict[str, np.ndarray | int] = {
        "object_points": np.clip(points, -b, b).astype(np.float32),
        "object_normals": normals.astype(np.float32),
        "goal_flow": np.clip(goal - points, -2 * b, 2 * b).astype(np.float32),
        "env_points": env_points.astype(np.float32),
        "env_labels": env_labels.astype(np.float32),
        "action_type": ACTION_TYPES.index(action_type),
    }
    if k_s is not None:
        obs[SOFTNESS] = np.array([softness(k_s)], np.float32)
    return obs


def _decide(
    obj: ObjectSpec,
    pose: Pose,
    rotations: np.ndarray,
    panels: tuple[Panel, ...],
    action_type: str,
    task: TaskConfig,
) -> tuple[Pose, Pose]:
    """The labelling of ``pose`` (one per symmetry of the object) and the suggested
    target of ``action_type`` from it that keeps the target's centre farthest inside the
    panels. A box located up to a half turn has two ways to tip up in place, over
    opposite edges; the one toward a nearby panel would push it into the panel."""
    best = None
    for r in rotations:
        labelled = Pose(pose.pos, mat_to_quat(pose.rot @ r))
        target = suggested_pose(obj, labelled, panels, action_type, task)
        clearance = min(float(panel.distance(target.pos[:2])) for panel in panels)
        if best is None or clearance > best[0] + 1e-6:
            best = (clearance, labelled, target)
    return best[1], best[2]


class _Eyes:
    """What the robot sees, step by step: the rig's fused capture with the object's pose
    from ICP (``clouds="twin"``; on hardware always), or the simulator's mesh samples
    at the twin's true pose (``clouds="mesh"``); what comes from the cell goes through
    ``tape``. Each look draws its clouds from its own stream of ``streams``."""

    def __init__(
        self, cell: Cell, obj: ObjectSpec, clouds: str, cfg: RunConfig, streams: Streams, tape: Tape
    ):
        self.cell, self.obj, self.clouds, self.cfg = cell, obj, clouds, cfg
        self.streams, self.tape, self.looks = streams, tape, 0
        self.samples = sample_surface(obj)
        self.tracker = IcpTracker(self.samples, cameras=np.asarray(CAMERAS))
        self.mesh = MeshSurfaceSource(cfg.n_object_points, cfg.n_env_points, cfg.wall_fraction)
        self.capture: FusedCloud | None = None
        self.labelling = np.eye(3)

    def _perceive(self) -> FusedCloud:
        rig, cfg = self.cell.rig, self.cfg.perception
        views = self.tape.views(lambda: fuse(rig.capture(), rig.calibration, cfg).views)
        self.capture = segment(fusion_from_views(views, cfg), cfg)
        return self.capture

    def _truth(self) -> Pose:
        truth = self.tape.truth(self.cell.truth)
        if truth is None:
            raise ValueError("clouds='mesh' needs the twin's true pose; this cell has none")
        return truth[0]

    def locate(self) -> tuple[Pose, np.ndarray, np.ndarray]:
        """The object's pose with no prior and its whole observed cloud, points and
        normals ``(M, 3)`` (for the probe's press points)."""
        if self.clouds == "mesh":
            pose = self._truth()
            _, points, normals = MeshSurfaceSource(1024).object_cloud(
                self.samples, pose.pos, pose.rot, self.streams("locate")
            )
            return pose, points, normals
        cloud = self._perceive()
        found, _ = locate(self.tracker, cloud, self.obj, self.cfg.locate_yaws)
        points = cloud.object_points.astype(np.float64)
        return Pose(found.pos, found.quat), points, cloud.object_normals.astype(np.float64)

    def relabel(self, pose: Pose) -> None:
        """Go on from ``pose``, one of the object's symmetric labellings of the pose now."""
        self.labelling = pose.rot.T @ self._raw().rot
        if self.clouds == "twin":
            self.tracker.reset(pose.pos, pose.quat)

    def _raw(self) -> Pose:
        return self._truth() if self.clouds == "mesh" else Pose(*self.tracker.pose)

    def look(self) -> tuple[Pose, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Pose; the object points' sample indices ``(N_o,)``, points and normals
        ``(N_o, 3)``; env points ``(N_e, 3)`` and labels ``(N_e,)``: now, in the
        low-level policy's cloud sizes."""
        cfg, rng = self.cfg, self.streams("look", self.looks)
        self.looks += 1
        if self.clouds == "mesh":
            truth = self._truth()
            # The same labelling of the true pose as decided on (see relabel).
            pose = Pose(truth.pos, mat_to_quat(truth.rot @ self.labelling.T))
            idx, points, normals = self.mesh.object_cloud(self.samples, pose.pos, pose.rot, rng)
            env_points, env_labels = self.mesh.env_cloud(self.cell.panels, rng)
            return pose, idx, points, normals, env_points, env_labels
        cloud = self._perceive()
        pose = follow(self.tracker, cloud, self.obj, cfg.relocate_fitness, cfg.locate_yaws)[0]
        env_points, env_labels = draw_env_cloud(cloud, cfg.n_env_points, cfg.wall_fraction, rng)
        if cfg.observe == "model":
            idx, points, normals = self.mesh.object_cloud(self.samples, pose.pos, pose.rot, rng)
        else:
            idx, points, normals = draw_object_cloud(
                cloud, self.samples, pose.pos, pose.rot, cfg.n_object_points, rng
            )
        return pose, idx, points, normals, env_points, env_labels

    def env_cloud(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """``n`` env points ``(n, 3)`` and labels ``(n,)`` of the last look (a
        high-level agent's sizes): the capture's, or the twin's panels sampled."""
        if self.capture is None:
            source = MeshSurfaceSource(n_env_points=n, wall_fraction=self.cfg.wall_fraction)
            return source.env_cloud(self.cell.panels, rng)
        return draw_env_cloud(self.capture, n, self.cfg.wall_fraction, rng)


STREAMS = ("locate", "probe", "look", "decide")
"""The pipeline's random draws, each from its own stream (:class:`Streams`)."""


class Streams:
    """The random streams of episode ``seed``: ``streams(name, k)`` is a generator seeded
    by (``seed``, ``name``, ``k``) alone, so that a replay draws, at every step, what
    the run drew there, whatever else drew before."""

    def __init__(self, seed: int) -> None:
        if seed < 0:
            raise ValueError(f"an episode's seed must be >= 0, got {seed}")
        self.seed = int(seed)

    def __call__(self, name: str, k: int = 0) -> np.random.Generator:
        check_choice("stream", name, STREAMS)
        return np.random.default_rng([self.seed, STREAMS.index(name), int(k)])


class _Film:
    """Frames of the twin from a camera above the bin, written as a GIF."""

    def __init__(self, cell: TwinCell, every: int, size: tuple[int, int] = (360, 480)):
        self.cell, self.every, self.frames, self._ticks = cell, every, [], 0
        self.renderer = open_renderer(cell.model, *size)
        self.camera = mujoco.MjvCamera()
        self.camera.lookat[:] = (0.0, 0.0, 0.05)
        self.camera.distance, self.camera.azimuth, self.camera.elevation = 1.3, 0.0, -45.0

    def tick(self) -> None:
        self._ticks += 1
        if self._ticks % self.every == 0:
            self.snap()

    def snap(self) -> None:
        self.renderer.update_scene(self.cell.data, camera=self.camera)
        self.frames.append(self.renderer.render().copy())

    def write(self, path: Path, fps: int = 10) -> None:
        import imageio.v3 as iio

        if self.frames:
            with atomic_path(path) as tmp:
                iio.imwrite(
                    tmp, np.stack(self.frames), extension=".gif", duration=1000 / fps, loop=0
                )

    def close(self) -> None:
        close_renderer(self.renderer)


def run_episode(
    cell: Cell,
    obj: ObjectSpec,
    low: Policy,
    episode: int,
    rng: np.random.Generator,
    out: Path,
    stiffness: str = "mixed",
    clouds: str = "twin",
    cfg: RunConfig = RunConfig(),
    log: Callable[[str], None] = lambda line: None,
    high: HighLevel | None = None,
    tape: Tape | None = None,
    settings: Mapping[str, Any] | None = None,
    on_push: PushHook | None = None,
) -> EpisodeRecord:
    """Run one episode (module docstring) and write its folder under ``out``.

    ``rng`` stages the twin's scene; the pipeline's own draws (the mesh clouds, the
    press points, each look's cloud samples, the high level's grasp prior) come from
    streams seeded by ``episode`` and the step (:class:`Streams`), and what the episode
    read from the cell goes on a :class:`~sadem.real.tape.Tape`, written with the run's
    settings (``settings``: the policies' provenance, added to the configs) to the
    folder's ``replay.npz``; ``tape``, one loaded to play, replays a recorded episode
    instead (:mod:`sadem.real.replay`). ``high``: a high-level agent decides the
    target pose and strategy from the presses, the panels and the grasp prior
    (:mod:`sadem.real.high`) instead of the stiffness rule.

    Each push's path is planned and checked first (:mod:`sadem.real.planner`, the
    object's model at its located pose, the panels where the capture fitted them); a
    contact that cannot be approached without a collision is refused before anything
    moves, and the policy's next-best point is tried (:func:`candidates`), each refusal
    and its reason in the step's record. A perception failure (no object after the
    crop), a diverged ICP, no contact left to approach, an unreachable waypoint, a
    force over the limit or a protective stop ends the episode with the arm held where
    it is; the record's ``error`` says what happened (the interrupted step's entry is
    written too), and the episode counts as failed. An operator's Ctrl-C stops the arm,
    writes the episode the same way and raises :class:`OperatorStop` with its record.

    ``on_push`` (e.g. :meth:`sadem.evaluation.rerun_log.RerunLog.on_push`) sees every
    step before its push moves anything, a refused one too (:data:`PushHook`).
    """
    check_choice("clouds", clouds, CLOUDS)
    twin = isinstance(cell, TwinCell)
    tape = tape if tape is not None else Tape()
    if clouds == "mesh" and not (twin or tape.playing):
        raise ValueError("clouds='mesh' needs the twin: hardware has no meshes to sample")
    if high is not None:
        high.check_probe(cfg.probe)
    streams = Streams(episode)
    folder = out / f"episode_{episode:04d}"
    folder.mkdir(parents=True, exist_ok=True)
    saved = episode_settings(cell, obj, episode, stiffness, clouds, cfg, high, settings)
    eyes = _Eyes(cell, obj, clouds, cfg, streams, tape)
    samples, rotations = eyes.samples, symmetries(obj)
    film = _Film(cell, cfg.film_every) if cfg.film and twin else None
    if film is not None:
        cell.arm.on_tick = _chain(cell.arm.on_tick, film.tick)
    lines: list[str] = []
    step_seconds: list[float] = []
    current: dict[str, Any] | None = None
    interrupted = False
    started = time.perf_counter()
    record = EpisodeRecord(
        episode=episode,
        object=obj.name,
        stiffness="",
        k_s=float("nan"),
        k_s_estimate=float("nan"),
        action_type="",
        target_pos=[],
        target_quat=[],
        success=False,
        estimated_success=False,
        steps=0,
        final_distance=float("nan"),
    )
    try:
        cell.stage(rng, stiffness)
        planner = ApproachPlanner(
            obj,
            cell.panels,
            cell.base,
            cfg.push,
            cell.robot.home_position,
            tool=cell.tool,
            scene=getattr(cell, "scene_cfg", None),
            cfg=cfg.planner,
        )
        t0 = time.perf_counter()
        pose, cloud_points, cloud_normals = eyes.locate()
        _update(planner, pose, eyes, cell)
        t1 = time.perf_counter()
        k_est, contact_clouds, forces = _probe(
            cell, cloud_points, cloud_normals, streams("probe"), cfg, planner, tape
        )
        t2 = time.perf_counter()
        truth = tape.truth(cell.truth)
        record.k_s = truth[1] if truth is not None else float("nan")
        record.k_s_estimate = float(k_est)
        known = record.k_s if truth is not None else k_est
        record.stiffness = "rigid" if np.isinf(known) else "soft"
        # The presses may have nudged the object: decide from where it lies now.
        pose, idx, points, normals, env_points, env_labels = eyes.look()
        _update(planner, pose, eyes, cell)
        if high is None:
            action_type = "poke" if np.isinf(k_est) else "flip"
            pose, target = _decide(obj, pose, rotations, cell.panels, action_type, cfg.task)
        else:
            draw = streams("decide")
            decided = decide(
                high,
                obj,
                decide_observation(
                    obj,
                    pose,
                    *eyes.env_cloud(high.n_env_points, draw),
                    contact_clouds,
                    forces,
                    high.n_grasp_points,
                    draw,
                ),
            )
            action_type, target = decided.action_type, decided.target
            # The labelling of the located pose that the target is nearest.
            pose = symmetric_pose(samples.points, pose, target, rotations)
            record.decision = decided.record()
        eyes.relabel(pose)
        record.action_type = action_type
        record.target_pos = target.pos.round(4).tolist()
        record.target_quat = target.quat.round(4).tolist()
        record.seconds = {"locate": t1 - t0, "probe": t2 - t1}
        log(
            f"episode {episode}: {record.stiffness} {obj.name}, k_s estimate "
            f"{k_est:.0f} N/m from presses of {np.round(forces, 2).tolist()} N -> {action_type}"
        )
        if isinstance(low, EpisodicPolicy):
            low.reset()
        turns = turn_matrices(obj.yaw_symmetries)
        for step in range(cfg.max_steps):
            s0 = time.perf_counter()
            # One pass: the distance the success check reads and the equivalent target
            # the goal flow points at (as Manipulate-v0 does).
            distance, aim = nearest_equivalent(samples.points, pose, target, turns)
            obs = _observation(
                samples,
                idx,
                points,
                normals,
                Pose(target.pos, mat_to_quat(aim)),
                env_points,
                env_labels,
                action_type,
                k_est if cfg.observe_stiffness else None,
            )
            if is_success(distance, pose, cfg.task):
                record.estimated_success = True
                break
            action = np.asarray(low.act(obs), dtype=np.float64)
            options = candidates(low, obs, action, cfg.planner.max_candidates)
            origin = tape.tcp(cell.robot.tcp_position)
            choice = _choose(options, points, normals, planner, origin)
            record.refused += len(choice.refused)
            contact, normal = points[choice.index], normals[choice.index]
            current = entry = _step_entry(step, contact, normal, choice)
            if on_push is not None:
                plan = choice.plan.waypoints if choice.plan is not None else []
                path = cell.base.point_to_world(np.array([w.position for w in plan]).reshape(-1, 3))
                k_s = record.k_s if np.isfinite(record.k_s) else k_est
                info = {
                    "object": obj.name,
                    "stiffness": record.stiffness,
                    "k_s": k_s,
                    "action_type": action_type,
                    "distance": distance,
                }
                on_push(step, obs, choice.index, choice.direction, path, info)
            if choice.plan is None:
                raise ApproachRefused(
                    f"step {step}: none of the policy's {len(choice.refused)} best contacts "
                    f"can be approached without a collision; the best: "
                    f"{choice.refused[0]['reason']}"
                )
            zero = getattr(cell.robot, "zero_force_sensor", None)
            if zero is not None:
                zero()
            waypoints = choice.plan.waypoints
            motion = tape.motion(cell.robot.follow, waypoints)
            entry["peak_force"] = float(motion.peak_force)
            guarded = motion
            mode = choice.plan.mode
            while guarded.guarded is not None:
                # The object did not give way (a stride), or lies across the way back (the
                # back off): the arm leaves from where it stopped, straight up once the
                # back off was stopped.
                label = guarded.waypoints[guarded.guarded].label
                entry.setdefault("guarded", label)
                mode = "top" if label == "back off" else mode
                way_out = planner.leave(tape.tcp(cell.robot.tcp_position), choice.direction, mode)
                entry["waypoints"] += [_waypoint_entry(w) for w in way_out]
                guarded = tape.motion(cell.robot.follow, way_out)
                entry["peak_force"] = max(entry["peak_force"], float(guarded.peak_force))
            if film is not None:
                film.snap()
            pose, idx, points, normals, env_points, env_labels = eyes.look()
            _update(planner, pose, eyes, cell)
            record.steps = step + 1
            entry["pose_pos"] = np.round(pose.pos, 5).tolist()
            entry["pose_quat"] = np.round(pose.quat, 5).tolist()
            if clouds == "twin" and truth is not None:
                entry.update(_pose_error(pose, tape.truth(cell.truth)[0], rotations))
            step_seconds.append(time.perf_counter() - s0)
            entry["seconds"] = step_seconds[-1]
            lines.append(json.dumps(entry))
            current = None
            if "icp_error_mm" in entry:
                record.icp_error_mm.append(entry["icp_error_mm"])
                record.icp_error_deg.append(entry["icp_error_deg"])
            if eyes.capture is not None:
                _save_clouds(folder / f"clouds_{step:02d}.npz", eyes.capture, obs)
        else:
            distance = mean_distance(samples.points, pose, target, obj.yaw_symmetries)
            record.estimated_success = bool(is_success(distance, pose, cfg.task))
        truth = tape.truth(cell.truth)
        final = truth[0] if truth is not None else pose
        final = symmetric_pose(samples.points, final, target, rotations)
        record.final_distance = mean_distance(samples.points, final, target, obj.yaw_symmetries)
        record.success = bool(is_success(record.final_distance, final, cfg.task))
    except (PerceptionError, IcpDivergedError, ValueError, RuntimeError) as exc:
        cell.robot.stop()
        record.error = f"{type(exc).__name__}: {exc}"
        record.stop = _stop_kind(exc)
        log(f"episode {episode}: stopped: {record.error}")
    except KeyboardInterrupt:
        cell.robot.stop()
        interrupted = True
        record.error = "KeyboardInterrupt: the operator stopped the run; the arm was stopped"
        record.stop = "operator"
        log(f"episode {episode}: {record.error}")
    finally:
        if film is not None:
            film.write(folder / "film.gif")
            film.close()
            cell.arm.on_tick = cell.arm.on_tick.first
    if current is not None and record.error is not None:
        # The step that was stopped: what it planned, refused and what stopped it.
        current["error"] = record.error
        lines.append(json.dumps(current))
    if tape.left and record.error is None:
        # The run read more than this replay asked for: they went different ways.
        record.error = (
            f"ReplayDiverged: the replay ended with {tape.left} of the run's reads left "
            f"({tape.source})"
        )
        record.stop = "other"
    record.seconds_per_step = float(np.mean(step_seconds)) if step_seconds else 0.0
    record.seconds["total"] = time.perf_counter() - started
    tape.save(folder / TAPE_FILE, saved)
    atomic_write_text(folder / "steps.jsonl", "".join(line + "\n" for line in lines))
    atomic_write_text(folder / "episode.json", json.dumps(asdict(record), indent=2))
    if interrupted:
        raise OperatorStop(record)
    return record


def episode_settings(
    cell: Cell,
    obj: ObjectSpec,
    episode: int,
    stiffness: str,
    clouds: str,
    cfg: RunConfig,
    high: HighLevel | None,
    extra: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """What a replay needs to run an episode again, JSON-able: the episode's seed, the
    object, the resolved :class:`RunConfig`, the cell's fixed geometry (panels, the
    robot's base and home, the tool, the scene's constants), the high-level checkpoint,
    the package versions, and ``extra`` (the low-level policy's provenance)."""
    scene = getattr(cell, "scene_cfg", None)
    return {
        "episode": int(episode),
        "object": obj.name,
        "stiffness": stiffness,
        "clouds": clouds,
        "config": asdict(cfg),
        "cell": {
            "kind": type(cell).__name__,
            "panels": [asdict(panel) for panel in cell.panels],
            "base": asdict(cell.base),
            "home": np.asarray(cell.robot.home_position, dtype=float).tolist(),
            "tool": asdict(cell.tool),
            "scene": asdict(scene) if scene is not None else None,
        },
        "high_checkpoint": high.path if high is not None else None,
        "versions": versions(),
    } | dict(extra or {})


class OperatorStop(KeyboardInterrupt):
    """The operator interrupted an episode (Ctrl-C): the arm was stopped and the
    episode written; ``record`` is its :class:`EpisodeRecord`."""

    def __init__(self, record: EpisodeRecord) -> None:
        super().__init__(record.error)
        self.record = record


STOPS = ("force limit", "protective stop", "refused", "unreachable", "perception", "other")
"""What ended an episode early (:attr:`EpisodeRecord.stop`), besides ``operator``."""


def _stop_kind(exc: BaseException) -> str:
    """The :data:`STOPS` entry of the exception that ended an episode."""
    kinds = (
        (ForceLimitError, "force limit"),
        (ProtectiveStopError, "protective stop"),
        (ApproachRefused, "refused"),
        (UnreachableError, "unreachable"),
        (PerceptionError, "perception"),
    )
    return next((kind for cls, kind in kinds if isinstance(exc, cls)), "other")


def _update(planner: ApproachPlanner, pose: Pose, eyes: _Eyes, cell: Cell) -> None:
    """The planner's obstacles as the robot knows them now: the object's model at
    ``pose``; the panels where the last capture fitted their inner faces (else the
    cell's known ones)."""
    planner.set_pose(pose)
    if eyes.capture is not None and eyes.capture.walls:
        planner.set_panels(fitted_panels(eyes.capture.walls, cell.panels))


def candidates(
    policy: Policy, obs: dict[str, Any], action: np.ndarray, limit: int
) -> Iterator[tuple[int, np.ndarray]]:
    """The contacts a step may push at, best first, as ``(point index, direction (3,))``:
    the policy's ``action``, then, for a policy with a score map (``point_scores`` and
    ``point_params``: a per-point agent's critic and actor maps), its other points in
    the order of their scores with the directions its actor gives them; at most
    ``limit`` in all. The maps are computed only when the first choice is refused."""
    first = int(round(float(action[0])))
    yield first, np.asarray(action[1:4], dtype=np.float64)
    scores = getattr(policy, "point_scores", None)
    params = getattr(policy, "point_params", None)
    if limit <= 1 or scores is None or params is None:
        return
    q = np.asarray(scores(obs), dtype=np.float64)
    directions = np.asarray(params(obs), dtype=np.float64)
    given = 1
    for i in np.argsort(-q, kind="stable"):
        if int(i) == first:
            continue
        yield int(i), directions[i, :3]
        given += 1
        if given >= limit:
            return


@dataclass
class _Choice:
    """The contact a step pushes at: the point's ``index``, the push ``direction``, the
    checked ``plan`` (``None``: every candidate was refused), its ``rank`` among the
    candidates and the ``refused`` ones before it (index, direction, reason)."""

    index: int
    direction: np.ndarray
    plan: ApproachPlan | None
    rank: int
    refused: list[dict[str, Any]]


def _choose(
    options: Iterator[tuple[int, np.ndarray]],
    points: np.ndarray,
    normals: np.ndarray,
    planner: ApproachPlanner,
    origin: np.ndarray,
) -> _Choice:
    """The first of ``options`` whose approach the planner passes."""
    refused: list[dict[str, Any]] = []
    first: tuple[int, np.ndarray] | None = None
    for rank, (i, direction) in enumerate(options):
        if not 0 <= i < len(points):
            raise ValueError(f"the policy chose point {i} of an object cloud of {len(points)}")
        first = first or (i, direction)
        try:
            plan = planner.plan(points[i], normals[i], direction, origin)
        except ApproachRefused as exc:
            refused.append(
                {"index": i, "direction": np.round(direction, 4).tolist(), "reason": str(exc)}
            )
            continue
        return _Choice(i, direction, plan, rank, refused)
    if first is None:
        raise ValueError("the policy offered no contact to push at")
    return _Choice(first[0], first[1], None, len(refused), refused)


class _chain:
    """Call ``first`` (if any) then ``second``: a film's tick after the twin's own."""

    def __init__(self, first: Callable[[], None] | None, second: Callable[[], None]):
        self.first, self.second = first, second

    def __call__(self) -> None:
        if self.first is not None:
            self.first()
        self.second()


def _pose_error(pose: Pose, truth: Pose, rotations: np.ndarray) -> dict[str, float]:
    """ICP's position error (mm) and orientation error up to the symmetries (degrees)."""
    return {
        "icp_error_mm": float(1e3 * np.linalg.norm(pose.pos - truth.pos)),
        "icp_error_deg": float(np.rad2deg(symmetric_angle(pose, truth, rotations))),
    }


def _step_entry(step: int, contact: np.ndarray, normal: np.ndarray, choice: _Choice) -> dict:
    """A step's record before it moves: the contact pushed at (world frame), its rank
    among the candidates and the ones refused, the plan (base-frame waypoints)."""
    plan = choice.plan
    return {
        "step": step,
        "index": choice.index,
        "contact": np.round(contact, 4).tolist(),
        "normal": np.round(normal, 4).tolist(),
        "direction": np.round(choice.direction, 4).tolist(),
        "candidate": choice.rank,
        "refused": choice.refused,
        "start": plan.start if plan is not None else None,
        "mode": plan.mode if plan is not None else None,
        "clearance_mm": (
            {k: round(1e3 * v, 2) for k, v in plan.clearance.items()} if plan is not None else {}
        ),
        "waypoints": [_waypoint_entry(w) for w in (plan.waypoints if plan is not None else [])],
        "peak_force": 0.0,
    }


def _waypoint_entry(w: Waypoint) -> dict[str, Any]:
    entry = {"label": w.label, "position": np.round(w.position, 4).tolist(), "speed": w.speed}
    return entry if w.guard is None else entry | {"guard": w.guard}


def _save_clouds(path: Path, capture: FusedCloud, obs: dict[str, Any]) -> None:
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez_compressed(
                f,
                fused=capture.points.astype(np.float32),
                fused_object=capture.object_points.astype(np.float32),
                **{k: np.asarray(v) for k, v in obs.items()},
            )


def summarize(records: list[EpisodeRecord]) -> dict[str, Any]:
    """``success_rate`` (and by stiffness), ``icp_error_mm`` / ``icp_error_deg`` (median
    and 90th percentile over every tracked step), ``seconds_per_step`` (median), the
    strategies chosen by stiffness, the episodes stopped by an error (``stops`` by
    kind, ``force_limit_stops``) and the contacts refused before motion."""

    def rate(rows: list[EpisodeRecord]) -> float | None:
        return float(np.mean([r.success for r in rows])) if rows else None

    def quantile(values: list[float], q: float) -> float | None:
        return float(np.quantile(values, q)) if values else None

    mm = [e for r in records for e in r.icp_error_mm]
    deg = [e for r in records for e in r.icp_error_deg]
    by = {k: [r for r in records if r.stiffness == k] for k in ("rigid", "soft")}
    steps = [r.seconds_per_step for r in records if r.steps]
    # Episodes whose true k_s is known (the twin) and whose probe ran.
    probed = [r for r in records if not np.isnan(r.k_s) and not np.isnan(r.k_s_estimate)]
    return {
        "episodes": len(records),
        "success_rate": rate(records),
        "success_rate_rigid": rate(by["rigid"]),
        "success_rate_soft": rate(by["soft"]),
        "icp_error_mm": quantile(mm, 0.5),
        "icp_error_deg": quantile(deg, 0.5),
        "icp_error_mm_p90": quantile(mm, 0.9),
        "icp_error_deg_p90": quantile(deg, 0.9),
        "seconds_per_step": quantile(steps, 0.5),
        "type_by_stiffness": {
            k: {t: sum(r.action_type == t for r in rows) for t in ACTION_TYPES}
            for k, rows in by.items()
        },
        "stiffness_correct": (
            float(np.mean([np.isinf(r.k_s) == np.isinf(r.k_s_estimate) for r in probed]))
            if probed
            else None
        ),
        "errors": sum(r.error is not None for r in records),
        "stops": {k: n for k in (*STOPS, "operator") if (n := sum(r.stop == k for r in records))},
        "force_limit_stops": sum(r.stop == "force limit" for r in records),
        "refused_contacts": sum(r.refused for r in records),
    }
