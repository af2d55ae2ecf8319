"""The low-level motion primitive: "Regress per-point motion" (paper Sec. V-A).

Given a contact point ``c`` on the object cloud, its outward normal ``n`` and a unit
direction ``a``:

1. teleport the gripper to a pre-contact point ``precontact`` metres out along ``n``
   (skipped by the successive-adhesive variant after its first step, which moves there
   from wherever the last step ended);
2. move in to ``c`` with the low-gain controller (the mocap target moves at
   ``approach_speed``; the soft weld drags the fingers after it);
3. push ``n_strides`` strides of ``stride`` metres along ``a`` at ``push_speed``;
   by default along one path fixed in the world from the contact on. Two options
   change how the stroke is driven (both need the ``servo`` controller's honest force
   limit to mean anything; ``free_across`` needs the servo itself):

   * ``relative_strides``: each stride starts from where the gripper is when the last
     one ended (delta control, as HACMan's operational-space controller runs it), so a
     blocked stride does not wind the controller up and an object that carries the
     finger moves the next stride's start;
   * ``free_across``: the controller pushes along ``a`` only; across it the finger is
     free (its target follows it), so an object that turns under a sticky finger
     carries it along its arc instead of jamming against a straight path;

   ``stride_hold`` seconds at most are held at the end of the approach and of each
   stride, until the gripper comes to rest (a servo lags its ramp);
4. return to the reset pose (teleport; the successive-adhesive variant stays) and let
   the object settle (until it is still, at most ``settle_time``).

The finger is a capsule whose bottom hemisphere is centred on the gripper origin, so
the origin is driven to ``c + r n`` (``r``: finger radius) for the finger's surface to
meet ``c``. Physics runs in chunks of ``control_substeps`` between control ticks
(``mj_step(..., nstep)``): at each tick (``control_substeps``, 20 ms) the mocap target
advances; for soft objects under the torque model (``SceneConfig.soft_model`` ``torque``
or ``both``) the stiffness torque correction is refreshed from the contact forces every
``stiffness_substeps`` (20 ms). Compliant contacts (``contact``) need nothing here: the
scene's contact pairs carry them (:meth:`~sadem.sim.scene.Scene.set_compliance`), nor
does a deformable flex box (``flex``, :mod:`sadem.sim.flex`). A flex scene steps at a
shorter timestep; the substep counts are then scaled (:func:`substep_scale`) so that
ticks, settle checks and durations stay the same in seconds.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from sadem.sim.scene import Scene
from sadem.sim.stiffness import torque_correction


@dataclass(frozen=True)
class PrimitiveConfig:
    """Durations and distances of the primitive (SI units)."""

    precontact: float = 0.03
    stride: float = 0.02
    n_strides: int = 3
    approach_speed: float = 0.4
    push_speed: float = 0.2
    control_substeps: int = 10
    stiffness_substeps: int = 10
    settle_time: float = 0.6
    settle_speed: float = 0.01
    settle_substeps: int = 20
    min_finger_height: float = 0.002
    max_penetration: float = 0.003
    adhesive: bool = False
    relative_strides: bool = False
    free_across: bool = False
    stride_hold: float = 0.0
    hold_speed: float = 0.01


@dataclass(frozen=True)
class PrimitiveResult:
    """What happened: ``blocked`` when the pre-contact pose was inside an obstacle (no
    motion was made), and the number of physics substeps used."""

    blocked: bool
    substeps: int


def _path(points: list[np.ndarray], speeds: list[float], tick: float) -> np.ndarray:
    """Mocap waypoints ``(T, 3)``, one per control tick, along a polyline."""
    out = []
    for start, end, speed in zip(points[:-1], points[1:], speeds, strict=True):
        length = float(np.linalg.norm(end - start))
        n = max(1, int(np.ceil(length / (speed * tick))))
        out.append(start + (end - start) * (np.arange(1, n + 1)[:, None] / n))
    return np.concatenate(out)


def execute(
    scene: Scene,
    point: np.ndarray,
    normal: np.ndarray,
    direction: np.ndarray,
    k_s: float,
    cfg: PrimitiveConfig = PrimitiveConfig(),
    first_step: bool = True,
    on_tick: Callable[[], None] | None = None,
) -> PrimitiveResult:
    """Run the primitive in ``scene`` (see module docstring). ``direction`` is unit.
    ``on_tick`` is called after every control tick of the motion (e.g. to film it).

    ``k_s`` drives the torque correction only, and only where ``scene.cfg.soft_torque``;
    a scene with compliant contacts takes its stiffness from
    :meth:`~sadem.sim.scene.Scene.set_compliance`, which the episode draw calls."""
    m, d = scene.model, scene.data
    radius = scene.cfg.finger_radius
    floor = radius + cfg.min_finger_height
    contact = point + radius * normal
    contact[2] = max(contact[2], floor)
    pre = contact + cfg.precontact * normal
    pre[2] = max(pre[2], floor)
    per = substep_scale(scene)
    tick = cfg.control_substeps * per * m.opt.timestep
    substeps = 0

    if cfg.adhesive and not first_step:
        start = scene.gripper_target()
        waypoints = [start, pre, contact]
        speeds = [cfg.approach_speed, cfg.approach_speed]
    else:
        scene.teleport_gripper(pre)
        mujoco.mj_forward(m, d)
        if scene.gripper_penetration() > cfg.max_penetration:
            scene.park_gripper()
            mujoco.mj_forward(m, d)
            return PrimitiveResult(blocked=True, substeps=0)
        waypoints = [pre, contact]
        speeds = [cfg.approach_speed]
    if cfg.free_across and scene.cfg.controller != "servo":
        raise ValueError("free_across needs the servo controller (SceneConfig.controller)")
    stroke = [waypoints[-1]]
    for _ in range(0 if cfg.relative_strides else cfg.n_strides):
        nxt = stroke[-1] + cfg.stride * direction
        nxt[2] = max(nxt[2], floor)
        stroke.append(nxt)
    if not cfg.free_across:
        waypoints, speeds = waypoints + stroke[1:], speeds + [cfg.push_speed] * (len(stroke) - 1)
        stroke = stroke[:1]

    # Soft objects refresh the stiffness torque more often than the target moves
    # (under the torque model; compliant contacts need nothing here).
    soft = bool(np.isfinite(k_s)) and scene.cfg.soft_torque
    chunk = (cfg.stiffness_substeps if soft else cfg.control_substeps) * per
    chunks_per_tick = max(1, cfg.control_substeps * per // chunk)

    lead = scene.cfg.servo_damping / scene.cfg.servo_stiffness

    def follow(path: np.ndarray, across: np.ndarray | None = None) -> None:
        nonlocal substeps
        for target in path:
            if across is not None:
                # No servo force across the stroke: the target's cross component is the
                # gripper's own (its damping cancelled by leading it by the velocity),
                # so an object that turns under the finger carries it along.
                error = scene.gripper_position() + lead * d.qvel[scene.gripper_qvel] - target
                target = target + error - (error @ across) * across
            scene.set_gripper_target(target)
            for _ in range(chunks_per_tick):
                if soft:
                    _apply_stiffness(scene, k_s)
                mujoco.mj_step(m, d, chunk)
            substeps += chunk * chunks_per_tick
            if on_tick is not None:
                on_tick()

    def hold(across: np.ndarray | None = None) -> None:
        # The servo lags its ramp; hold the target until the gripper comes to rest
        # (reached, or blocked by the object) before the next stride starts from it.
        end = scene.gripper_target()
        for _ in range(int(round(cfg.stride_hold / tick))):
            if np.linalg.norm(d.qvel[scene.gripper_qvel]) < cfg.hold_speed:
                break
            follow(np.array([end]), across)

    follow(_path(waypoints, speeds, tick))
    hold()
    if len(stroke) > 1:
        follow(_path(stroke, [cfg.push_speed] * (len(stroke) - 1), tick), across=direction)
        hold(across=direction)
    if cfg.relative_strides:
        # Each stride starts where the gripper is, not where the last one aimed: an
        # object that carries the finger along moves the next stride's start with it,
        # and a blocked stride does not wind the servo up (delta control, as HACMan's
        # operational-space controller runs it).
        for _ in range(cfg.n_strides):
            start = scene.gripper_position()
            end = start + cfg.stride * direction
            end[2] = max(end[2], floor)
            follow(_path([start, end], [cfg.push_speed], tick))
            hold()
    if soft:
        d.xfrc_applied[scene.object_body] = 0.0

    if not cfg.adhesive:
        scene.park_gripper()
    substeps += settle(scene, cfg)
    return PrimitiveResult(blocked=False, substeps=substeps)


def _apply_stiffness(scene: Scene, k_s: float) -> None:
    """Refresh the soft-object torque correction from the current contact forces."""
    d = scene.data
    points, forces = scene.gripper_contacts()
    if len(points):
        com = d.xipos[scene.object_body]
        d.xfrc_applied[scene.object_body, 3:] = torque_correction(points, forces, com, k_s)
    else:
        d.xfrc_applied[scene.object_body, 3:] = 0.0


def substep_scale(scene: Scene) -> int:
    """Substeps of the scene per substep of the nominal timestep (``SceneConfig.timestep``):
    1 for the rigid scene, 4 for a flex scene at 0.5 ms. The substep counts of
    :class:`PrimitiveConfig` are multiplied by it, so ticks and checks keep their
    durations in seconds."""
    return max(1, int(round(scene.cfg.timestep / scene.model.opt.timestep)))


def settle(scene: Scene, cfg: PrimitiveConfig = PrimitiveConfig()) -> int:
    """Step until the object is still at two checks ``settle_substeps`` apart, at most
    ``settle_time``; returns the substeps used."""
    m, d = scene.model, scene.data
    chunk = cfg.settle_substeps * substep_scale(scene)
    max_checks = int(np.ceil(cfg.settle_time / (chunk * m.opt.timestep)))
    still = 0
    for check in range(max_checks):
        mujoco.mj_step(m, d, chunk)
        still = still + 1 if scene.object_speed() < cfg.settle_speed else 0
        if still >= 2:
            return (check + 1) * chunk
    return max_checks * chunk
