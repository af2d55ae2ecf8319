"""Tactile stiffness exploration: the contact point clouds ``P_t^con`` (paper Sec. IV-B).

Before the high-level decision the robot presses the object at ``T`` points and
records, for each press ``t``, "the fingertip offset positions perceived after contacting
the object, locally mapped to the initial object point cloud". The simulator's objects
are rigid, so the deformation comes from the stiffness model of
:mod:`sadem.sim.stiffness` (compression ``delta = |F| / k_s``):

1. **Press points.** Points of the observed object cloud whose outward normal is
   within ``max_tilt`` of world up (a press from above: the floor takes the reaction,
   so the press does not shove the object away) and at least ``edge_margin`` from
   another face, spread by farthest-point sampling from a random start.
2. **Press (simulated).** The finger approaches along the inward normal with the
   low-gain controller (the soft weld) until it touches, then an integral force servo
   holds the contact force at the press's target for ``hold`` seconds; the targets
   ramp over ``force_range`` (0.5-1.5 N, below the 2-4 N at which a poke slides the
   object) so that the sequence shows compression growing with force. The measured
   force is the mean ``|F|`` over the last ``force_window`` seconds of the hold, read
   from :meth:`sadem.sim.scene.Scene.gripper_contacts`. Each press point is tracked
   in the object frame (a press can nudge a lying cylinder) and pressed where the
   object now is.
3. **Compression.** ``delta_t = min(|F_t| / k_s, max_strain * thickness)`` with
   ``thickness`` the object's extent along the press normal (foam densifies, as
   :data:`sadem.sim.stiffness.MAX_STRAIN`); ``0`` for rigid objects.
4. **Contact cloud.** ``P_t^con`` is the ``N_t`` observed object points of the same
   face nearest the press point ``c_t`` (on the cloud observed before the first
   press), sorted by distance, each moved along the inward normal ``-n_t``
   by the dent field ``delta_t * exp(-(d / dent_radius)^2)`` (``d``: distance to
   ``c_t``); row 0 is ``c_t`` itself, so it carries the full ``delta_t`` (the fingertip
   offset). Every coordinate gets Gaussian sensor noise of ``position_noise`` metres
   (0.5 mm: the repeatability of a depth camera fused with robot kinematics); the
   force reading gets ``force_noise`` newtons (0.02 N: a wrist F/T sensor).

The shapes are fixed, ``(T, N_t, 3)`` and ``(T,)``, and everything is deterministic
given the scene state and the random generator. :func:`estimate_stiffness` inverts
the model from the sequence alone (and the forces): it fits each patch with a quadric
minus the known dent profile, reads the dent depth, and solves ``delta = F / k_s`` by
least squares over the presses.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from sadem.core.geometry import farthest_point_indices, quat_to_mat
from sadem.sim.primitive import PrimitiveConfig, settle
from sadem.sim.scene import Scene
from sadem.sim.stiffness import MAX_STRAIN, compression

__all__ = [
    "ProbeConfig",
    "ProbeResult",
    "RIGID_COMPLIANCE",
    "choose_press_points",
    "contact_cloud",
    "dent_depths",
    "estimate_stiffness",
    "probe",
    "stiffness_from_compressions",
]

_FIT_ITERATIONS = 3

RIGID_COMPLIANCE = 1.0e-3
"""Compliance ``1 / k_s`` (m/N) below which :func:`estimate_stiffness` calls an object
rigid: 1000 N/m, the top of the drawn range (Eq. 5's ``k_high``), where a soft object
already pokes as a rigid one does, and about what the 0.5 mm position noise can fake at
a 1 N press (about 0.5 mm / N)."""


@dataclass(frozen=True)
class ProbeConfig:
    """Stiffness exploration constants (SI units).

    ``n_presses`` is T, ``n_points`` is N_t.
    """

    n_presses: int = 4
    n_points: int = 32
    force_range: tuple[float, float] = (0.5, 1.5)
    standoff: float = 0.01
    # Past the surface: 1.5 N into the softest compliant contact (100 N/m) is 1.5 cm.
    max_depth: float = 0.02
    speed: float = 0.05
    hold: float = 0.3
    # Measured here on the box: at 1e-4 m/N a press on a 100 N/m compliant contact
    # reached a third of its target force in the hold; at 1e-3 a rigid press rang off the
    # object; at 3e-4 rigid presses end within 0.02 N of their targets.
    force_gain: float = 3.0e-4
    force_window: float = 0.06
    max_tilt: float = np.deg2rad(10.0)
    face_tilt: float = np.deg2rad(30.0)
    edge_margin: float = 0.015
    dent_radius: float = 0.012
    max_strain: float = MAX_STRAIN
    position_noise: float = 0.0005
    force_noise: float = 0.02

    def __post_init__(self) -> None:
        if self.n_presses < 1 or self.n_points < 4:
            raise ValueError(
                f"n_presses must be >= 1 and n_points >= 4, got {self.n_presses}, {self.n_points}"
            )
        if not 0.0 < self.force_range[0] <= self.force_range[1]:
            raise ValueError(f"force_range must satisfy 0 < low <= high, got {self.force_range}")
        for name in ("standoff", "max_depth", "speed", "hold", "force_window", "dent_radius"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"ProbeConfig.{name} must be > 0, got {getattr(self, name)}")
        if self.position_noise < 0.0 or self.force_noise < 0.0:
            raise ValueError(
                f"noise levels must be >= 0, got {self.position_noise}, {self.force_noise}"
            )


@dataclass(frozen=True)
class ProbeResult:
    """One exploration: ``clouds`` ``(T, N_t, 3)`` (P_t^con, world frame), measured
    ``forces`` ``(T,)`` in N, the true ``compressions`` ``(T,)`` in m, the press points
    ``(T, 3)`` and their outward normals ``(T, 3)``."""

    clouds: np.ndarray
    forces: np.ndarray
    compressions: np.ndarray
    press_points: np.ndarray
    press_normals: np.ndarray


def choose_press_points(
    points: np.ndarray, normals: np.ndarray, n: int, cfg: ProbeConfig, rng: np.random.Generator
) -> np.ndarray:
    """Indices ``(n,)`` of press points in a cloud ``(M, 3)`` with normals ``(M, 3)``.

    Candidates face up (normal within ``max_tilt`` of +z) and lie at least
    ``edge_margin`` from any point of another face (normal more than ``face_tilt``
    away), so that a press is a poke into a face, not onto an edge; they are spread by
    farthest-point sampling from a random start. When fewer than ``n`` qualify, the
    margin is dropped, then the tilt limit (the most upward-facing points are used).
    """
    order = np.argsort(-normals[:, 2], kind="stable")
    upward = order[normals[order, 2] >= np.cos(max(cfg.max_tilt, 0.0))]
    interior = upward[
        [_edge_distance(points, normals, i, cfg.face_tilt) >= cfg.edge_margin for i in upward]
    ]
    for candidates in (interior, upward, order):
        if len(candidates) >= n:
            break
    start = int(rng.integers(len(candidates)))
    return candidates[farthest_point_indices(points[candidates], n, start)]


def _edge_distance(points: np.ndarray, normals: np.ndarray, i: int, face_tilt: float) -> float:
    """Distance (m) from point ``i`` to the nearest point whose normal differs from its
    own by more than ``face_tilt`` (``inf`` on a cloud with a single face)."""
    other = normals @ normals[i] < np.cos(face_tilt)
    if not other.any():
        return float("inf")
    return float(np.linalg.norm(points[other] - points[i], axis=1).min())


def contact_cloud(
    points: np.ndarray,
    normals: np.ndarray,
    index: int,
    delta: float,
    cfg: ProbeConfig,
    rng: np.random.Generator,
) -> np.ndarray:
    """P_t^con ``(N_t, 3)`` for one press at ``points[index]``: the patch of the cloud
    ``(M, 3)`` around it dented by ``delta`` along its inward normal, plus sensor noise.

    Row 0 is the fingertip offset (the press point moved by the full ``delta``); the
    other rows are the ``N_t - 1`` points of the same face (normal within
    ``face_tilt``) nearest the press point, nearest first. A face with too few points
    is topped up with the nearest points of any face.
    """
    press_point, press_normal = points[index], normals[index]
    dist = np.linalg.norm(points - press_point, axis=1)
    dist[index] = np.inf
    same_face = normals @ press_normal >= np.cos(cfg.face_tilt)
    # Same-face points first (by distance), then the others (by distance).
    order = np.lexsort((dist, ~same_face))
    near = order[np.isfinite(dist[order])][: cfg.n_points - 1]
    patch = np.concatenate([press_point[None, :], points[near]])
    d = np.r_[0.0, dist[near]]
    dent = delta * np.exp(-((d / cfg.dent_radius) ** 2))
    patch = patch - dent[:, None] * press_normal[None, :]
    if len(patch) < cfg.n_points:
        # A tiny cloud: repeat the farthest point so that the shape stays fixed.
        patch = np.concatenate([patch, np.repeat(patch[-1:], cfg.n_points - len(patch), axis=0)])
    return patch + rng.normal(0.0, cfg.position_noise, size=patch.shape)


def _thickness(points: np.ndarray, normal: np.ndarray) -> float:
    """Extent (m) of the cloud ``(M, 3)`` along ``normal``."""
    proj = points @ normal
    return float(proj.max() - proj.min())


def _press(
    scene: Scene, point: np.ndarray, normal: np.ndarray, target: float, cfg: ProbeConfig
) -> float:
    """Press the finger into ``point`` along ``-normal`` with a contact force of
    ``target`` (N); the mean measured force (N) over the end of the hold.

    The finger approaches at ``speed`` until it touches (or is ``max_depth`` past the
    surface), then an integral force servo moves the mocap target along the normal by
    ``force_gain`` metres per newton of error per control tick for ``hold`` seconds:
    a position step would overshoot, since the weld keeps pulling after the finger stops.
    """
    m, d = scene.model, scene.data
    contact = point + scene.cfg.finger_radius * normal
    start = contact + cfg.standoff * normal
    substeps = PrimitiveConfig().control_substeps
    tick = substeps * m.opt.timestep
    step = cfg.speed * tick
    n_max = int(np.ceil((cfg.standoff + cfg.max_depth) / step))
    n_hold = max(1, int(np.ceil(cfg.hold / tick)))
    n_read = max(1, min(n_hold, int(np.ceil(cfg.force_window / tick))))
    scene.teleport_gripper(start)
    mujoco.mj_forward(m, d)
    mocap = start.copy()
    for _ in range(n_max):
        if _force(scene) > 0.0:
            break
        mocap = mocap - step * normal
        scene.set_gripper_target(mocap)
        mujoco.mj_step(m, d, substeps)
    readings = []
    for i in range(n_hold):
        force = _force(scene)
        mocap = mocap - cfg.force_gain * (target - force) * normal
        # Never push the target past max_depth, nor pull it back beyond the standoff.
        depth = float(np.clip((contact - mocap) @ normal, -cfg.standoff, cfg.max_depth))
        mocap = contact - depth * normal
        scene.set_gripper_target(mocap)
        mujoco.mj_step(m, d, substeps)
        if i >= n_hold - n_read:
            readings.append(_force(scene))
    scene.park_gripper()
    mujoco.mj_forward(m, d)
    return float(np.mean(readings))


def _object_frame(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """The object's world position ``(3,)`` and rotation matrix ``(3, 3)``."""
    pos, quat = scene.object_pose()
    return pos, quat_to_mat(quat / np.linalg.norm(quat))


def _force(scene: Scene) -> float:
    """Magnitude (N) of the total force that the gripper applies to the object."""
    _, forces = scene.gripper_contacts()
    return float(np.linalg.norm(forces.sum(axis=0))) if len(forces) else 0.0


def press_forces(cfg: ProbeConfig) -> np.ndarray:
    """Target force (N) of each press, ``(T,)``: a ramp over ``cfg.force_range``."""
    return np.linspace(*cfg.force_range, cfg.n_presses)


def probe(
    scene: Scene,
    points: np.ndarray,
    normals: np.ndarray,
    k_s: float,
    rng: np.random.Generator,
    cfg: ProbeConfig = ProbeConfig(),
) -> ProbeResult:
    """Run the stiffness exploration on the object of ``scene`` (see module docstring).

    Args:
        scene: the scene, object at rest, gripper parked; the gripper ends parked and
            the object settled.
        points: the observed object cloud ``(M, 3)``, world frame, as observed before
            the presses.
        normals: the cloud's outward unit normals ``(M, 3)``, world frame.
        k_s: the object's stiffness coefficient (N/m, ``inf`` for rigid).
        rng: source of the press points and the sensor noise.
    """
    points = np.asarray(points, dtype=np.float64)
    normals = np.asarray(normals, dtype=np.float64)
    if (
        points.ndim != 2
        or points.shape[1] != 3
        or points.shape != normals.shape
        or len(points) == 0
    ):
        raise ValueError(
            "points and normals must both have shape (M, 3), M >= 1, got "
            f"{points.shape}, {normals.shape}"
        )
    if not k_s > 0.0:
        raise ValueError(f"stiffness coefficient must be > 0 (inf for rigid), got {k_s}")
    idx = choose_press_points(points, normals, cfg.n_presses, cfg, rng)
    # Presses can nudge the object (a lying cylinder rolls), so each press point is
    # tracked in the object frame and pressed where the object is now, as a robot
    # re-locating the object between presses would; the clouds stay on the cloud
    # observed before the first press.
    pos0, rot0 = _object_frame(scene)
    local_points = (points[idx] - pos0) @ rot0
    local_normals = normals[idx] @ rot0
    clouds, forces, deltas = [], [], []
    for k, (i, target) in enumerate(zip(idx, press_forces(cfg), strict=True)):
        pos, rot = _object_frame(scene)
        force = _press(
            scene, local_points[k] @ rot.T + pos, local_normals[k] @ rot.T, float(target), cfg
        )
        cap = cfg.max_strain * _thickness(points, normals[i])
        delta = min(float(compression(force, k_s)), cap)
        clouds.append(contact_cloud(points, normals, int(i), delta, cfg, rng))
        forces.append(max(0.0, force + rng.normal(0.0, cfg.force_noise)))
        deltas.append(delta)
    settle(scene)
    return ProbeResult(
        clouds=np.stack(clouds),
        forces=np.asarray(forces),
        compressions=np.asarray(deltas),
        press_points=points[idx].copy(),
        press_normals=normals[idx].copy(),
    )


def dent_depths(clouds: np.ndarray, dent_radius: float = ProbeConfig.dent_radius) -> np.ndarray:
    """Dent depth (m) of each contact cloud ``(T, N_t, 3)``, ``(T,)``.

    Per patch, in a local frame (origin at row 0, normal ``n`` from the patch's least
    principal axis, turned to point up because presses come from above; refitted
    ``_FIT_ITERATIONS`` times with the fitted dent removed), the heights
    ``h_i = (p_i - p_0) . n`` are fitted by least squares to a quadric surface (curved
    faces: cylinders, lathes) minus the dent model,
    ``h_i = q(u_i, v_i) - delta * exp(-(d_i / dent_radius)^2)`` (``q``: a quadratic
    polynomial; ``u, v``: tangent coordinates, ``d_i``: their norm), and ``delta`` is
    returned. A rigid patch gives values around 0 of either sign. The patch must reach
    well beyond the dent (about two dent radii) for the quadric and the dent to
    separate, as the 32 nearest points of the observed cloud (about one per cm^2) do.
    """
    clouds = np.asarray(clouds, dtype=np.float64)
    if clouds.ndim != 3 or clouds.shape[2] != 3 or clouds.shape[1] < 4:
        raise ValueError(f"clouds must have shape (T, N_t, 3) with N_t >= 4, got {clouds.shape}")
    if not dent_radius > 0.0:
        raise ValueError(f"dent_radius must be > 0, got {dent_radius}")
    depths = np.empty(len(clouds))
    for t, cloud in enumerate(clouds):
        local = cloud - cloud[0]
        # Start from the rim (the farther half), where the dent has mostly decayed.
        flat = local[len(local) // 2 :]
        for _ in range(_FIT_ITERATIONS):
            axes = np.linalg.svd(flat - flat.mean(axis=0))[2]
            normal = axes[2] if axes[2, 2] >= 0.0 else -axes[2]
            u, v, h = local @ axes[0], local @ axes[1], local @ normal
            w = np.exp(-(u**2 + v**2) / dent_radius**2)
            design = np.stack([np.ones_like(u), u, v, u * u, u * v, v * v, -w], axis=1)
            delta = float(np.linalg.lstsq(design, h, rcond=None)[0][-1])
            # A deep dent tilts the principal axes; undo the fitted dent and refit them.
            flat = local + (delta * w)[:, None] * normal[None, :]
        depths[t] = delta
    return depths


def estimate_stiffness(
    clouds: np.ndarray, forces: np.ndarray, dent_radius: float = ProbeConfig.dent_radius
) -> float:
    """Estimate ``k_s`` (N/m) from a contact-cloud sequence ``(T, N_t, 3)`` and the press
    forces ``(T,)``; ``inf`` when the fitted compliance is below :data:`RIGID_COMPLIANCE`.

    Least squares of ``delta_t = F_t / k_s`` through the origin over the presses, with
    ``delta_t`` from :func:`dent_depths` (``dent_radius``: the probe model's, known to
    the robot).
    """
    return stiffness_from_compressions(forces, dent_depths(clouds, dent_radius))


def stiffness_from_compressions(forces: np.ndarray, depths: np.ndarray) -> float:
    """``k_s`` (N/m) from press forces ``(T,)`` and compressions ``(T,)`` (m): least
    squares of ``delta_t = F_t / k_s`` through the origin; ``inf`` when the compliance
    is below :data:`RIGID_COMPLIANCE`. A robot that measures its fingertip's travel
    gives the compressions directly; :func:`estimate_stiffness` reads them off the
    contact clouds."""
    forces = np.asarray(forces, dtype=np.float64)
    depths = np.asarray(depths, dtype=np.float64)
    if forces.shape != depths.shape:
        raise ValueError(f"forces must have shape {depths.shape}, got {forces.shape}")
    denom = float(forces @ forces)
    if denom <= 0.0:
        return float("inf")
    compliance = float(forces @ depths) / denom
    return float("inf") if compliance < RIGID_COMPLIANCE else 1.0 / compliance
