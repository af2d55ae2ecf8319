"""The bin world (paper Sec. V-A, Fig. 6(a, b)), built once per object with ``MjSpec``.

World frame: SI units, origin at the centre of the bin floor, z up. The scene holds

* a table and a bin floor of ``2 * floor_half`` metres square (top face at z = 0);
* four side panels, static box geoms that :meth:`Scene.set_layout` moves, resizes and
  turns between episodes by writing ``geom_pos / geom_quat / geom_size`` (no recompile);
* a floating parallel-jaw gripper, fingers closed and pointing down, on three slide
  joints (translation only), gravity-compensated, and driven by a mocap body through a
  soft weld: the paper's low-gain end-effector translation controller;
* one object on a free joint.

Physical properties that change per episode (floor friction, object mass, a soft
object's contact stiffness under the ``contact`` soft model) are written into the
compiled model; the object's size scale picks one of a few cached models.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from sadem.core.types import check_choice
from sadem.sim.objects import ObjectSpec
from sadem.sim.stiffness import SOFT_MODELS, contact_solimp, contact_solref

_NO_CONTACTS = (np.zeros((0, 3)), np.zeros((0, 3)))

CONTROLLERS = ("weld", "servo")
"""How the gripper follows its target: a soft weld to a mocap body, or a force-limited
position servo per axis (see :class:`SceneConfig`)."""

PANEL_NORMALS = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])
"""Inward normals of the panels at +x, -x, +y, -y."""

RIGID_SOLREF = (0.02, 1.0)
RIGID_SOLIMP = (0.9, 0.95, 0.001, 0.5, 2.0)
"""MuJoCo's default contact ``solref`` and ``solimp``, which every rigid contact has: the
object's explicit contact pairs carry them while the object is rigid."""


@dataclass(frozen=True)
class SceneConfig:
    """Geometry and contact constants of the bin world.

    Friction combination in MuJoCo takes the larger coefficient unless ``priority`` is
    set, so floor, panels and fingers carry explicit priorities and keep their own.

    The gripper follows its target by ``controller``:

    * ``"weld"`` (default): a mocap body welded softly to the gripper (``weld_solref``:
      time constant 0.02 s at 0.2 kg, about 500 N/m), with no force limit.
    * ``"servo"``: a position servo per axis, ``F = k (target - x) - b v`` clamped to
      ``+-force_limit`` N, with ``k = servo_gain * gripper_mass`` and ``b = 2
      servo_damping_ratio sqrt(servo_gain) gripper_mass``: the closed loop of an
      operational-space controller with acceleration gain ``servo_gain`` (1/s^2) on an
      arm whose apparent mass at the tool is ``gripper_mass``. Candidate constants of a
      real cell: ``servo_gain`` 300 and damping ratio 1 (HACMan-2023/HACMan,
      ``bin_env/controller_config/osc_no_ori.json``), ``gripper_mass`` 3.0 kg (the mean
      eigenvalue, 1.6 / 1.7 / 5.8 kg, of the UR5e twin's translational operational-space
      inertia at the tool at its home pose, measured on :func:`sadem.real.ur5e.arm_spec`),
      ``force_limit`` 30 N (below the 40 N at which :class:`sadem.real.robot.Limits`
      stops the arm).

    The fingers' contact is ``finger_friction`` (sliding), ``finger_torsion`` and
    ``finger_rolling`` with ``finger_condim`` (3: no torsional friction; 4 or 6: a pad
    that resists spinning on a face). HACMan and Ungraspable give every gripper geom
    (3, 0.015, 0.0003); HACMan++ randomizes the sliding friction in [0.4, 0.9]; the
    default 0.1 is a closed metal finger's slippery side.

    ``soft_model`` says how a soft object is soft (:data:`~sadem.sim.stiffness.SOFT_MODELS`,
    see :mod:`sadem.sim.stiffness`): ``"contact"`` (default: compliant finger and panel
    contacts, compiled in as explicit contact pairs; the model the deformable reference
    supports), ``"torque"`` (the torque correction of the push primitive, the first
    world's model), ``"both"``, or ``"flex"`` (a soft object is a deformable
    MuJoCo flex, :class:`sadem.sim.flex.FlexScene`, with its own timestep and
    integrator; rigid objects are this scene's rigid bodies as under every model).
    """

    timestep: float = 0.002
    floor_half: float = 0.3
    panel_height: float = 0.12
    panel_thickness: float = 0.02
    panel_friction: float = 0.35
    finger_friction: float = 0.1
    finger_torsion: float = 0.003
    finger_rolling: float = 0.0005
    finger_condim: int = 3
    finger_radius: float = 0.01
    finger_length: float = 0.08
    gripper_mass: float = 0.2
    # Soft weld: time constant 0.02 s at 0.2 kg is about 500 N/m of servo stiffness.
    weld_solref: tuple[float, float] = (0.02, 1.0)
    controller: str = "weld"
    servo_gain: float = 300.0
    servo_damping_ratio: float = 1.0
    force_limit: float = float("inf")
    # Behind the far panel and above the overview camera's view: it obstructs nothing.
    reset_position: tuple[float, float, float] = (0.0, 0.5, 0.5)
    soft_model: str = "contact"

    def __post_init__(self) -> None:
        check_choice("soft model", self.soft_model, SOFT_MODELS)
        check_choice("controller", self.controller, CONTROLLERS)
        if not (self.servo_gain > 0 and self.servo_damping_ratio > 0 and self.force_limit > 0):
            raise ValueError(
                f"servo_gain, servo_damping_ratio and force_limit must be > 0, got "
                f"{self.servo_gain}, {self.servo_damping_ratio}, {self.force_limit}"
            )

    @property
    def servo_stiffness(self) -> float:
        """The servo's stiffness (N/m): its gain (1/s^2) times the gripper's mass."""
        return self.servo_gain * self.gripper_mass

    @property
    def servo_damping(self) -> float:
        """The servo's damping (N s/m)."""
        return 2.0 * self.servo_damping_ratio * np.sqrt(self.servo_gain) * self.gripper_mass

    @property
    def soft_torque(self) -> bool:
        """Whether soft objects get the torque correction."""
        return self.soft_model in ("torque", "both")

    @property
    def soft_contacts(self) -> bool:
        """Whether soft objects get compliant finger and panel contacts."""
        return self.soft_model in ("contact", "both")

    @property
    def soft_flex(self) -> bool:
        """Whether soft objects are deformable flex bodies (:mod:`sadem.sim.flex`)."""
        return self.soft_model == "flex"


@dataclass(frozen=True)
class Panel:
    """One side panel: inner-face centre ``(x, y)``, inward unit normal, half length."""

    centre: tuple[float, float]
    normal: tuple[float, float]
    half_length: float
    height: float
    thickness: float

    @property
    def yaw(self) -> float:
        """Yaw of the panel's length axis (the normal turned by +90 degrees)."""
        return float(np.arctan2(self.normal[1], self.normal[0]) + np.pi / 2)

    def distance(self, xy: np.ndarray) -> np.ndarray:
        """Signed distance of points ``(..., 2)`` in front of the inner face (> 0 inside)."""
        return (np.asarray(xy) - np.asarray(self.centre)) @ np.asarray(self.normal)


@dataclass(frozen=True)
class LayoutConfig:
    """Panel placement. ``fixed``: all panels at ``offset``, full length. ``random``:
    each panel's inner face at a distance in ``offset_range`` from the centre, its
    length in ``length_range`` slid along its side, and a yaw in ``+-max_yaw`` (the
    paper's environmental generalization, Fig. 6(b)).
    """

    offset: float = 0.24
    length: float = 0.56
    offset_range: tuple[float, float] = (0.225, 0.26)
    length_range: tuple[float, float] = (0.30, 0.56)
    max_yaw: float = np.deg2rad(10.0)


def sample_layout(
    rng: np.random.Generator, mode: str, scene: SceneConfig, cfg: LayoutConfig = LayoutConfig()
) -> tuple[Panel, ...]:
    """Four panels, ``mode`` ``"fixed"`` or ``"random"``."""
    panels = []
    for normal in PANEL_NORMALS:
        if mode == "fixed":
            offset, length, slide, yaw = cfg.offset, cfg.length, 0.0, 0.0
        elif mode == "random":
            offset = rng.uniform(*cfg.offset_range)
            length = rng.uniform(*cfg.length_range)
            slide = rng.uniform(-1.0, 1.0) * max(0.0, (cfg.length_range[1] - length) / 2)
            yaw = rng.uniform(-cfg.max_yaw, cfg.max_yaw)
        else:
            raise ValueError(f"unknown panel layout {mode!r}; use 'fixed' or 'random'")
        tangent = np.array([-normal[1], normal[0]])
        centre = -offset * normal + slide * tangent
        c, s = np.cos(yaw), np.sin(yaw)
        turned = np.array([c * normal[0] - s * normal[1], s * normal[0] + c * normal[1]])
        panels.append(
            Panel(
                centre=(float(centre[0]), float(centre[1])),
                normal=(float(turned[0]), float(turned[1])),
                half_length=float(length / 2),
                height=scene.panel_height,
                thickness=scene.panel_thickness,
            )
        )
    return tuple(panels)


def principal_inertia(obj: ObjectSpec) -> tuple[np.ndarray, np.ndarray]:
    """Principal moments ``(3,)`` per unit mass about the centre of mass and the
    quaternion ``(4,)`` of the principal axes in the object frame (uniform density)."""
    meshes = [p.trimesh() for p in obj.parts]
    volume = sum(m.volume for m in meshes)
    # trimesh's tensor is for unit density about the mesh's own centre of mass; move
    # each part's to the object's origin (the joint centre of mass) by parallel axes.
    tensor = np.zeros((3, 3))
    for m in meshes:
        c = np.asarray(m.center_mass)
        tensor += m.moment_inertia + m.volume * (c @ c * np.eye(3) - np.outer(c, c))
    moments, axes = np.linalg.eigh(tensor / volume)
    if np.linalg.det(axes) < 0:
        axes[:, 2] *= -1
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, axes.ravel())
    return moments, quat


def build_spec(
    obj: ObjectSpec, cfg: SceneConfig = SceneConfig(), rigid_object: bool = True
) -> mujoco.MjSpec:
    """The scene as an ``MjSpec`` with ``obj`` on a free joint (``rigid_object=False``:
    without it, for a deformable object added by :mod:`sadem.sim.flex`; the target's
    see-through copy is there either way)."""
    spec = mujoco.MjSpec()
    spec.modelname = f"sadem_bin_{obj.name}"
    spec.option.timestep = cfg.timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.visual.global_.offwidth = 640
    spec.visual.global_.offheight = 480
    world = spec.worldbody

    world.add_light(pos=[0, 0, 1.5], dir=[0, 0, -1], diffuse=[0.8, 0.8, 0.8])
    world.add_camera(name="overview", pos=[0.0, -0.75, 0.65], xyaxes=[1, 0, 0, 0, 0.65, 0.76])
    world.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.6, 0.6, 0.02],
        pos=[0, 0, -0.03],
        rgba=[0.55, 0.45, 0.35, 1],
        contype=0,
        conaffinity=0,
    )
    world.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[cfg.floor_half, cfg.floor_half, 0.01],
        pos=[0, 0, -0.01],
        rgba=[0.85, 0.85, 0.82, 1],
        condim=6,
        friction=[0.8, 0.003, 0.0005],
        priority=1,
    )
    for i in range(4):
        world.add_geom(
            name=f"panel_{i}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.28, cfg.panel_thickness / 2, cfg.panel_height / 2],
            pos=[0, 0, cfg.panel_height / 2],
            rgba=[0.4, 0.55, 0.75, 1],
            friction=[cfg.panel_friction, 0.003, 0.0005],
            condim=4,
            priority=2,
        )

    target = world.add_body(name="gripper_target", mocap=True, pos=list(cfg.reset_position))
    target.add_geom(
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[0.004, 0, 0],
        contype=0,
        conaffinity=0,
        rgba=[1, 0, 0, 0.3],
    )
    gripper = world.add_body(name="gripper", pos=[0, 0, 0], gravcomp=1.0)
    for axis, name in zip(np.eye(3), ("gripper_x", "gripper_y", "gripper_z"), strict=True):
        gripper.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=axis, damping=2.0)
    half = cfg.finger_length / 2
    gripper.add_geom(
        name="finger",
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        size=[cfg.finger_radius, half, 0],
        pos=[0, 0, half],
        mass=cfg.gripper_mass * 0.4,
        friction=[cfg.finger_friction, cfg.finger_torsion, cfg.finger_rolling],
        condim=cfg.finger_condim,
        priority=3,
        rgba=[0.25, 0.25, 0.28, 1],
    )
    for side in (-1, 1):
        gripper.add_geom(
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.006, 0.011, half],
            pos=[side * 0.0055, 0, half + 0.004],
            contype=0,
            conaffinity=0,
            mass=0.0,
            rgba=[0.3, 0.3, 0.33, 1],
        )
    gripper.add_geom(
        name="palm",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.045, 0.015, 0.012],
        pos=[0, 0, cfg.finger_length + 0.012],
        mass=cfg.gripper_mass * 0.6,
        friction=[cfg.finger_friction, cfg.finger_torsion, cfg.finger_rolling],
        condim=cfg.finger_condim,
        priority=3,
        rgba=[0.2, 0.2, 0.22, 1],
    )
    if cfg.controller == "weld":
        spec.add_equality(
            type=mujoco.mjtEq.mjEQ_WELD,
            name="gripper_weld",
            name1="gripper_target",
            name2="gripper",
            objtype=mujoco.mjtObj.mjOBJ_BODY,
            solref=list(cfg.weld_solref),
            # anchor, relative pose (identity: the fingertip sits on the target), torque
            # scale; a zero quaternion would make MuJoCo take the initial offset.
            data=[0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1, 0],
        )
    else:
        _add_servo(spec, cfg)

    if rigid_object:
        _add_rigid_object(spec, obj, cfg)
    else:
        # The ghost's meshes, which the rigid object would otherwise declare.
        for k, part in enumerate(obj.parts):
            if part.kind == "mesh":
                spec.add_mesh(
                    name=f"object_mesh_{k}",
                    uservert=np.asarray(part.vertices, dtype=np.float64).ravel().tolist(),
                )
    # A see-through copy of the object that shows the target pose in renders only.
    ghost = world.add_body(name="target_ghost", mocap=True, pos=[0, 0, -1])
    for k, part in enumerate(obj.parts):
        mesh = f"object_mesh_{k}" if part.kind == "mesh" else None
        _add_part(
            ghost,
            part,
            mesh,
            rgba=[0.2, 0.45, 0.95, 0.3],
            contype=0,
            conaffinity=0,
            mass=0.0,
            density=0.0,
        )
    return spec


SERVO_AXES = ("gripper_x", "gripper_y", "gripper_z")


def _add_servo(spec: mujoco.MjSpec, cfg: SceneConfig) -> None:
    """One position servo per gripper axis: ``F = k (target - x) - b v``, clamped to
    ``+-force_limit`` per axis (``k``, ``b``: :attr:`SceneConfig.servo_stiffness`,
    :attr:`SceneConfig.servo_damping`). The target is the actuator's control, which
    :meth:`Scene.set_gripper_target` writes."""
    k, b = cfg.servo_stiffness, cfg.servo_damping
    limited = bool(np.isfinite(cfg.force_limit))
    for joint in SERVO_AXES:
        spec.add_actuator(
            name=f"servo_{joint}",
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            target=joint,
            gaintype=mujoco.mjtGain.mjGAIN_FIXED,
            gainprm=[k] + [0.0] * 9,
            biastype=mujoco.mjtBias.mjBIAS_AFFINE,
            biasprm=[0.0, -k, -b] + [0.0] * 7,
            forcelimited=mujoco.mjtLimited.mjLIMITED_TRUE
            if limited
            else mujoco.mjtLimited.mjLIMITED_FALSE,
            forcerange=[-cfg.force_limit, cfg.force_limit] if limited else [0.0, 0.0],
        )


OBJECT_RGBA = (0.9, 0.55, 0.2, 1.0)
OBJECT_FRICTION = (0.5, 0.003, 0.0005)
OBJECT_CONDIM = 4
"""The object's colour and contact properties (the floor, panels and fingers have
priority over them, so its friction and condim decide nothing against them)."""


def _add_rigid_object(spec: mujoco.MjSpec, obj: ObjectSpec, cfg: SceneConfig) -> None:
    """``obj`` as one rigid body on a free joint, with explicit pairs when compliant."""
    body = spec.worldbody.add_body(name="object", pos=[0, 0, 0.2])
    body.add_freejoint(name="object_free")
    moments, axes = principal_inertia(obj)
    body.explicitinertial = True
    body.mass = obj.mass
    body.ipos = [0.0, 0.0, 0.0]
    body.iquat = list(axes)
    body.inertia = list(moments * obj.mass)
    for k, part in enumerate(obj.parts):
        mesh = None
        if part.kind == "mesh":
            mesh = f"object_mesh_{k}"
            spec.add_mesh(
                name=mesh, uservert=np.asarray(part.vertices, dtype=np.float64).ravel().tolist()
            )
        _add_part(
            body,
            part,
            mesh,
            name=f"object_{k}",
            rgba=list(OBJECT_RGBA),
            friction=list(OBJECT_FRICTION),
            condim=OBJECT_CONDIM,
            mass=0.0,
            density=0.0,
        )
    if cfg.soft_contacts:
        add_object_pairs(spec, cfg, len(obj.parts))


def add_object_pairs(
    spec: mujoco.MjSpec,
    cfg: SceneConfig,
    n_parts: int,
    tool: tuple[str, str] = ("finger", "palm"),
    panels: bool = True,
) -> None:
    """Explicit contact pairs of the object's parts with the tool's geoms ``tool``
    (finger, palm: the floating gripper's, or an arm's) and, with ``panels``, the panels.

    A soft object's compliance lives in these pairs' ``solref / solimp``, which
    :meth:`Scene.set_compliance` rewrites per episode without a recompile; the floor
    contact is not among them and stays rigid. An explicit pair replaces the dynamic
    contact of its two geoms, so it carries the friction and ``condim`` that the
    priority rule gives the dynamic one: those of the finger and palm (priority 3,
    condim 3) and of the panels (priority 2, condim 4).
    """
    finger = (cfg.finger_friction, cfg.finger_torsion, cfg.finger_rolling)
    panel = (cfg.panel_friction, 0.003, 0.0005)
    others = [(name, finger, cfg.finger_condim) for name in tool]
    others += [(f"panel_{i}", panel, 4) for i in range(4)] if panels else []
    for name, (mu, torsion, rolling), condim in others:
        for k in range(n_parts):
            spec.add_pair(
                name=f"pair_{name.replace('/', '_')}_{k}",
                geomname1=name,
                geomname2=f"object_{k}",
                condim=condim,
                friction=[mu, mu, torsion, rolling, rolling],
                solref=list(RIGID_SOLREF),
                solimp=list(RIGID_SOLIMP),
            )


def write_compliance(model: mujoco.MjModel, k_s: float) -> None:
    """Make every explicit contact pair of ``model`` a spring of ``k_s`` N/m, or rigid
    again for ``k_s = inf`` (:func:`~sadem.sim.stiffness.contact_solref`, with each
    pair's inverse weight the sum of its two bodies' ``body_invweight0``). A model
    without pairs is left as it is.

    Raises:
        ValueError: ``k_s`` is not > 0 (the message names it).
    """
    if not k_s > 0.0:
        raise ValueError(f"stiffness coefficient must be > 0 (inf for rigid), got {k_s}")
    m = model
    if m.npair == 0:
        return
    if np.isinf(k_s):
        m.pair_solref[:] = RIGID_SOLREF
        m.pair_solimp[:] = RIGID_SOLIMP
        return
    bodies = np.stack([m.geom_bodyid[m.pair_geom1], m.geom_bodyid[m.pair_geom2]], axis=1)
    inv_weight = m.body_invweight0[bodies, 0].sum(axis=1)
    m.pair_solref[:] = [contact_solref(k_s, float(a)) for a in inv_weight]
    m.pair_solimp[:] = contact_solimp()


def _add_part(body, part, mesh: str | None, **attrs) -> None:
    """Add one convex part as a geom of ``body`` (a primitive, or the mesh ``mesh``)."""
    if part.kind == "mesh":
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mesh, **attrs)
        return
    kinds = {
        "box": (mujoco.mjtGeom.mjGEOM_BOX, list(part.size)),
        "cylinder": (mujoco.mjtGeom.mjGEOM_CYLINDER, [*part.size, 0]),
        "capsule": (mujoco.mjtGeom.mjGEOM_CAPSULE, [*part.size, 0]),
    }
    geom_type, size = kinds[part.kind]
    body.add_geom(type=geom_type, size=size, pos=list(part.pos), **attrs)


class Scene:
    """A compiled bin world for one object at one size scale, with named handles.

    All writes to the model happen here, so the env and the primitive never index raw
    MuJoCo arrays by hand.
    """

    def __init__(self, obj: ObjectSpec, cfg: SceneConfig = SceneConfig()):
        self.obj = obj
        self.cfg = cfg
        self.model = self._compile()
        self.data = mujoco.MjData(self.model)
        self._bind_world()
        self._bind_object()

    def _compile(self) -> mujoco.MjModel:
        """The compiled world (a subclass may build the object otherwise)."""
        return build_spec(self.obj, self.cfg).compile()

    def _bind_world(self) -> None:
        """Handles of everything but the object: floor, panels, gripper, targets."""
        m = self.model
        self.floor_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self.panel_geoms = [
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"panel_{i}") for i in range(4)
        ]
        self.gripper_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "gripper")
        self.mocap_id = m.body_mocapid[
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "gripper_target")
        ]
        self.ghost_id = m.body_mocapid[
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "target_ghost")
        ]
        self._weld = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, "gripper_weld")
        self._servo = np.array(
            [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"servo_{j}") for j in SERVO_AXES]
        )
        gx = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "gripper_x")
        self.gripper_qpos = slice(m.jnt_qposadr[gx], m.jnt_qposadr[gx] + 3)
        self.gripper_qvel = slice(m.jnt_dofadr[gx], m.jnt_dofadr[gx] + 3)
        self.gripper_geoms = np.flatnonzero(
            (m.geom_bodyid == self.gripper_body) & (m.geom_contype > 0)
        )
        # Lookup table: geom id -> is gripper (np.isin is too slow per tick).
        self._is_gripper = np.zeros(m.ngeom, dtype=bool)
        self._is_gripper[self.gripper_geoms] = True
        self.panels: tuple[Panel, ...] = ()

    def _bind_object(self) -> None:
        """Handles of the rigid object: its body, free joint, geoms and nominal mass."""
        m = self.model
        self.object_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "object")
        joint = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "object_free")
        self.object_qpos = slice(m.jnt_qposadr[joint], m.jnt_qposadr[joint] + 7)
        self.object_qvel = slice(m.jnt_dofadr[joint], m.jnt_dofadr[joint] + 6)
        self.object_geoms = np.flatnonzero(m.geom_bodyid == self.object_body)
        # Lookup table: geom id -> is object.
        self._is_object = np.zeros(m.ngeom, dtype=bool)
        self._is_object[self.object_geoms] = True
        self.nominal_mass = float(m.body_mass[self.object_body])
        self.nominal_inertia = m.body_inertia[self.object_body].copy()
        # Beyond this fingertip-to-centre distance the gripper cannot touch the object.
        self.reach = (
            float(np.linalg.norm(self.obj.hull_vertices, axis=1).max())
            + self.cfg.finger_radius
            + 0.01
        )

    def set_layout(self, panels: tuple[Panel, ...]) -> None:
        """Move and resize the four panel geoms (static geoms: no recompile).

        Call it between episodes, before posing the object: it ends with
        ``mj_setConst``, which works at ``qpos0`` and leaves ``data.qpos`` there.
        """
        m = self.model
        for gid, panel in zip(self.panel_geoms, panels, strict=True):
            normal = np.asarray(panel.normal)
            centre = np.asarray(panel.centre) - normal * panel.thickness / 2
            half = np.array([panel.half_length, panel.thickness / 2, panel.height / 2])
            m.geom_pos[gid] = [centre[0], centre[1], panel.height / 2]
            yaw = panel.yaw
            m.geom_quat[gid] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
            m.geom_size[gid] = half
            # The broad phase reads these; they must follow the new size.
            m.geom_rbound[gid] = float(np.linalg.norm(half))
            m.geom_aabb[gid] = np.r_[0.0, 0.0, 0.0, half]
            # Compiled from an unrotated geom, the panel is flagged as sharing its
            # body's frame, and kinematics would then skip its new rotation.
            m.geom_sameframe[gid] = mujoco.mjtSameFrame.mjSAMEFRAME_NONE
        # The world body's midphase tree (model.bvh_aabb) still holds the compiled panel
        # boxes at the bin's centre, and dynamic contacts would miss panels away from
        # it; mj_setConst rebuilds the tree (a few microseconds). The episode draw's
        # set_physics recomputes the same constants after this.
        mujoco.mj_setConst(m, self.data)
        self.panels = panels

    @property
    def physics(self) -> tuple[float, float]:
        """The episode's ``(mass, floor_friction)`` as :meth:`set_physics` wrote them."""
        m = self.model
        return float(m.body_mass[self.object_body]), float(m.geom_friction[self.floor_geom, 0])

    def set_physics(self, mass: float, floor_friction: float) -> None:
        """Object mass (inertia scaled along) and floor-object friction for an episode."""
        m = self.model
        ratio = mass / self.nominal_mass
        m.body_mass[self.object_body] = mass
        m.body_inertia[self.object_body] = self.nominal_inertia * ratio
        self.set_floor_friction(floor_friction)
        mujoco.mj_setConst(m, self.data)

    def set_floor_friction(self, floor_friction: float) -> None:
        """The floor-object friction alone. Friction enters no derived constant, so unlike
        :meth:`set_physics` (whose ``mj_setConst`` leaves the data at ``qpos0``) this
        keeps the state and may be called mid-episode."""
        self.model.geom_friction[self.floor_geom, 0] = floor_friction

    def set_compliance(self, k_s: float) -> None:
        """Make the object's finger and panel contacts springs of ``k_s`` N/m each, or
        rigid again for ``k_s = inf`` (:func:`~sadem.sim.stiffness.contact_solref`).

        A no-op unless the scene was built with ``cfg.soft_contacts``, so the default
        (torque) model's physics is untouched. It reads ``body_invweight0``, which
        :meth:`set_physics` updates for the episode's mass: call it after that.

        Raises:
            ValueError: ``k_s`` is not > 0 (the message names it).
        """
        write_compliance(self.model, k_s)

    def set_gripper_target(self, pos: np.ndarray) -> None:
        """Where the controller drives the gripper's origin (the mocap target the weld
        follows, or the servos' set points; the marker shows it either way)."""
        d = self.data
        d.mocap_pos[self.mocap_id] = pos
        if self.model.nu:
            d.ctrl[self._servo] = pos

    def gripper_target(self) -> np.ndarray:
        """The controller's current target ``(3,)``."""
        return self.data.mocap_pos[self.mocap_id].copy()

    def gripper_position(self) -> np.ndarray:
        """Where the gripper's origin (the fingertip's centre) is ``(3,)``."""
        return self.data.qpos[self.gripper_qpos].copy()

    def set_controller_active(self, active: bool) -> None:
        """Switch the controller on or off (off: the gripper floats free, e.g. to press
        it with a known force)."""
        m, d = self.model, self.data
        if self._weld >= 0:
            d.eq_active[self._weld] = int(active)
        if m.nu:
            m.actuator_gainprm[self._servo, 0] = self.cfg.servo_stiffness if active else 0.0
            m.actuator_biasprm[self._servo, 1] = -self.cfg.servo_stiffness if active else 0.0
            m.actuator_biasprm[self._servo, 2] = -self.cfg.servo_damping if active else 0.0

    def park_gripper(self) -> None:
        """Teleport the gripper (and its mocap target) to the reset pose, at rest."""
        self.teleport_gripper(np.asarray(self.cfg.reset_position))

    def teleport_gripper(self, pos: np.ndarray) -> None:
        d = self.data
        d.qpos[self.gripper_qpos] = pos
        d.qvel[self.gripper_qvel] = 0.0
        self.set_gripper_target(pos)

    def set_object_pose(self, pos: np.ndarray, quat: np.ndarray) -> None:
        d = self.data
        d.qpos[self.object_qpos] = np.r_[pos, quat]
        d.qvel[self.object_qvel] = 0.0

    def show_target(self, pos: np.ndarray, quat: np.ndarray) -> None:
        """Put the see-through target copy (rendering only) at a pose."""
        self.data.mocap_pos[self.ghost_id] = pos
        self.data.mocap_quat[self.ghost_id] = quat
        mujoco.mj_kinematics(self.model, self.data)

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """World position ``(3,)`` and quaternion ``(4,)`` (w, x, y, z) of the object."""
        q = self.data.qpos[self.object_qpos]
        return q[:3].copy(), q[3:].copy()

    def object_speed(self) -> float:
        """Linear speed (m/s) plus angular speed times 0.1 m: one 'still' threshold."""
        v = self.data.qvel[self.object_qvel]
        lin, ang = v[:3], v[3:]
        return float(np.sqrt(lin @ lin) + 0.1 * np.sqrt(ang @ ang))

    def gripper_contacts(self) -> tuple[np.ndarray, np.ndarray]:
        """Contacts between gripper and object: points ``(K, 3)`` and the forces that
        the gripper applies to the object ``(K, 3)``, world frame."""
        m, d = self.model, self.data
        n = d.ncon
        gap = d.qpos[self.gripper_qpos] - d.xipos[self.object_body]
        if n == 0 or gap @ gap > self.reach * self.reach:
            return _NO_CONTACTS
        contacts = d.contact
        geom = contacts.geom[:n]
        g1, g2 = geom[:, 0], geom[:, 1]
        obj2 = self._is_object[g2]
        idx = np.flatnonzero(
            (self._is_object[g1] & self._is_gripper[g2]) | (obj2 & self._is_gripper[g1])
        )
        if len(idx) == 0:
            return _NO_CONTACTS
        local = np.zeros((len(idx), 6))
        for row, i in enumerate(idx):
            mujoco.mj_contactForce(m, d, int(i), local[row])
        frames = contacts.frame[idx].reshape(-1, 3, 3)
        # The contact force acts on geom2 along +normal (frame row 0) from geom1.
        world = np.einsum("kji,kj->ki", frames, local[:, :3])
        sign = np.where(obj2[idx], 1.0, -1.0)
        return contacts.pos[idx].copy(), world * sign[:, None]

    def gripper_normal_force(self) -> float:
        """Normal force (N, >= 0) of the gripper on the object, summed over their contacts:
        the constraint solver's normal rows, read without building contact frames."""
        d = self.data
        n = d.ncon
        if n == 0:
            return 0.0
        geom = d.contact.geom[:n]
        pairs = (self._is_object[geom[:, 0]] & self._is_gripper[geom[:, 1]]) | (
            self._is_gripper[geom[:, 0]] & self._is_object[geom[:, 1]]
        )
        if not pairs.any():
            return 0.0
        rows = d.contact.efc_address[:n][pairs]
        return float(d.efc_force[rows[rows >= 0]].sum())

    def gripper_penetration(self) -> float:
        """Deepest penetration (m, >= 0) of the gripper into anything, after mj_forward."""
        d = self.data
        n = d.ncon
        if n == 0:
            return 0.0
        geom = d.contact.geom[:n]
        mask = self._is_gripper[geom].any(axis=1)
        if not mask.any():
            return 0.0
        return float(max(0.0, -d.contact.dist[:n][mask].min()))
