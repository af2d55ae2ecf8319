"""A UR5e arm with a closed parallel-jaw finger at its flange, built with ``MjSpec``.

The kinematics are Universal Robots' published Denavit-Hartenberg parameters of the
UR5e (:data:`UR5E_DH`), so the model's base frame, joint angles and flange frame are
those of the real controller: a TCP pose sent to :class:`~sadem.real.robot.URRobot` and
the same pose reached by the twin's inverse kinematics mean the same joint angles.
MuJoCo Menagerie's ``universal_robots_ur5e`` (PyPI ``mujoco-menagerie``) has the same
chain, rounded to the millimetre and with the manufacturer's meshes; that package ships
only an index and downloads the model from GitHub at first load, which an offline
machine cannot do, so the links here are capsules. Their masses, the joint damping and
armature and the position servos' gains are Menagerie's.

The arm's link geoms are visual only (no contacts): the twin's arm works high above the
bin and only the tool touches anything. Every arm body is gravity-compensated, as the
real controller compensates its own links, so the servos hold a pose without sagging.

Frames: base at the model's origin, z up (the controller's base frame); flange z out
of the flange. The tool points along the flange z; the site ``tcp`` is the centre of the
fingertip's bottom hemisphere, the point :mod:`sadem.sim.primitive` drives (the finger
surface is ``radius`` further along the tool axis).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from sadem.sim.scene import SceneConfig

UR5E_DH = {
    "d": (0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996),
    "a": (0.0, -0.425, -0.3922, 0.0, 0.0, 0.0),
    "alpha": (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0),
}
"""UR5e DH parameters (m, rad): frame i from frame i-1 is Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)."""

JOINT_NAMES = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
HOME_JOINTS = (-np.pi / 2, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0)
"""Menagerie's ``home`` keyframe (rad): the forearm up, the flange pointing down."""

# Menagerie's link masses (kg) and servo classes: big joints (size 3) and wrists (size 1).
_LINK_MASS = (3.7, 8.393, 2.275, 1.219, 1.219, 0.1889)
_LINK_RADIUS = (0.06, 0.05, 0.038, 0.04, 0.04, 0.04)
_SIZE3 = {"armature": 0.1, "damping": 200.0, "kp": 3500.0, "force": 150.0}
_SIZE1 = {"armature": 0.1, "damping": 15.0, "kp": 3000.0, "force": 28.0}
_RANGE = (2 * np.pi, 2 * np.pi, np.pi, 2 * np.pi, 2 * np.pi, 2 * np.pi)


@dataclass(frozen=True)
class ToolConfig:
    """The closed-finger tool at the flange (SI units).

    ``length``: flange to the fingertip's surface along the tool axis; ``radius``: the
    finger capsule's radius (the floating gripper's by default); ``finger_length``: the
    capsule's straight part; ``mass``: the whole tool (a Robotiq 2F-85 is about 0.9 kg).
    """

    length: float = 0.16
    radius: float = SceneConfig().finger_radius
    finger_length: float = SceneConfig().finger_length
    friction: float = SceneConfig().finger_friction
    mass: float = 0.9

    @classmethod
    def from_scene(cls, scene: SceneConfig, **overrides: float) -> ToolConfig:
        """The tool whose finger is the scene's floating gripper's (radius, length,
        friction): the twin's arm then touches the object as the simulator's gripper
        does, whatever the scene's constants."""
        finger = {
            "radius": scene.finger_radius,
            "finger_length": scene.finger_length,
            "friction": scene.finger_friction,
        }
        return cls(**(finger | overrides))

    @property
    def tcp_offset(self) -> float:
        """Flange to the TCP (the hemisphere's centre) along the tool axis (m)."""
        return self.length - self.radius


def _rx(angle: float) -> list[float]:
    """Quaternion (w, x, y, z) of a rotation by ``angle`` about x."""
    return [float(np.cos(angle / 2)), float(np.sin(angle / 2)), 0.0, 0.0]


def arm_spec(tool: ToolConfig = ToolConfig(), name: str = "ur5e") -> mujoco.MjSpec:
    """The arm and tool as an ``MjSpec``: joints :data:`JOINT_NAMES`, one position
    actuator per joint (same order), the site ``tcp`` and the tool geoms ``finger`` and
    ``palm``. Attach it to a world with ``MjSpec.attach`` (names then get a prefix)."""
    spec = mujoco.MjSpec()
    spec.modelname = name
    # Joint ranges here are radians; MjSpec reads angles as degrees unless told.
    spec.compiler.degree = False
    d, a, alpha = UR5E_DH["d"], UR5E_DH["a"], UR5E_DH["alpha"]
    parent = spec.worldbody.add_body(name="base")
    parent.add_geom(
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[0.075, 0.04, 0],
        pos=[0, 0, 0.04],
        mass=0.0,
        contype=0,
        conaffinity=0,
        rgba=[0.1, 0.1, 0.1, 1],
    )
    pos, quat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]
    for i, joint in enumerate(JOINT_NAMES):
        # Body link_{i+1} is DH frame i; its joint turns about its z; the next frame sits
        # at (a, 0, d) in the turned frame, tilted by alpha about x.
        body = parent.add_body(name=f"link_{i + 1}", pos=pos, quat=quat, gravcomp=1.0)
        servo = _SIZE3 if i < 3 else _SIZE1
        body.add_joint(
            name=joint,
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=[0, 0, 1],
            range=[-_RANGE[i], _RANGE[i]],
            armature=servo["armature"],
            damping=servo["damping"],
        )
        end = np.array([a[i], 0.0, d[i]])
        length = float(np.linalg.norm(end))
        body.explicitinertial = True
        body.mass = _LINK_MASS[i]
        body.ipos = list(end / 2)
        # A rod's inertia about its middle, at least that of a 5 cm one: the wrists' DH
        # offsets are short but their housings are not.
        body.inertia = [_LINK_MASS[i] * max(length, 0.05) ** 2 / 12] * 3
        if length > 0:
            body.add_geom(
                type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                fromto=[0, 0, 0, *end],
                size=[_LINK_RADIUS[i], 0, 0],
                contype=0,
                conaffinity=0,
                mass=0.0,
                rgba=[0.49, 0.68, 0.8, 1] if i % 2 else [0.8, 0.8, 0.8, 1],
            )
        spec.add_actuator(
            name=joint.removesuffix("_joint"),
            target=joint,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            forcerange=[-servo["force"], servo["force"]],
            forcelimited=True,
        ).set_to_position(kp=servo["kp"])
        pos, quat, parent = list(end), _rx(alpha[i]), body
    add_tool(parent.add_body(name="flange", pos=pos, quat=quat, gravcomp=1.0), tool)
    return spec


def add_tool(flange: mujoco.MjsBody, tool: ToolConfig) -> None:
    """A palm box and one capsule for the two closed fingers, along the flange z, on
    ``flange`` (the arm's last body, or a free-standing body that stands for the tool
    where a motion is checked for collisions)."""
    r, half = tool.radius, tool.finger_length / 2
    tcp = tool.tcp_offset
    flange.add_geom(
        name="palm",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.045, 0.015, (tcp - 2 * half) / 2],
        pos=[0, 0, (tcp - 2 * half) / 2],
        mass=tool.mass * 0.8,
        friction=[tool.friction, 0.003, 0.0005],
        priority=3,
        rgba=[0.2, 0.2, 0.22, 1],
    )
    flange.add_geom(
        name="finger",
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        fromto=[0, 0, tcp - 2 * half, 0, 0, tcp],
        size=[r, 0, 0],
        mass=tool.mass * 0.2,
        friction=[tool.friction, 0.003, 0.0005],
        priority=3,
        rgba=[0.25, 0.25, 0.28, 1],
    )
    flange.add_site(name="tcp", pos=[0, 0, tcp], size=[0.004, 0, 0])


def dh_flange(q: np.ndarray) -> np.ndarray:
    """Flange pose ``(4, 4)`` in the base frame at joint angles ``q`` ``(6,)`` (rad),
    straight from :data:`UR5E_DH` (the reference the model is tested against)."""
    pose = np.eye(4)
    for qi, di, ai, al in zip(q, UR5E_DH["d"], UR5E_DH["a"], UR5E_DH["alpha"], strict=True):
        c, s, ca, sa = np.cos(qi), np.sin(qi), np.cos(al), np.sin(al)
        step = np.array(
            [
                [c, -s * ca, s * sa, ai * c],
                [s, c * ca, -c * sa, ai * s],
                [0.0, sa, ca, di],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
        pose = pose @ step
    return pose
