"""Calibrated depth cameras: the calibration file, the rig protocol, a simulated rig in
the MuJoCo bin and the real Azure Kinect DK rig (paper Sec. V-C).

Frames and units. Every camera uses the OpenCV convention that the Azure Kinect SDK
and Open3D share: x right, y down, z forward (the optical axis), metres. Pixel
``(u, v)`` is column ``u``, row ``v`` from the top-left corner, and its centre
back-projects through ``((u - cx) / fx, (v - cy) / fy, 1)``. A camera's extrinsic is the
rigid ``world_from_camera`` transform ``(4, 4)``; the world frame is the bin's
(:mod:`sadem.sim.scene`: origin at the centre of the bin floor, z up).

Depth images are z-depth (the coordinate along the optical axis, as the Azure Kinect
reports it), float32 metres, 0 where a pixel has no valid measurement.

The simulated rig renders depth with MuJoCo's OpenGL renderer (``MUJOCO_GL=osmesa`` on
a headless machine) and corrupts it with :func:`kinect_depth_noise`, a pure function
of the depth image and a random generator; see :class:`KinectNoise` for the sensor
model and its sources.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import mujoco
import numpy as np

from sadem.sim.perception import CAMERAS
from sadem.sim.rendering import RenderingUnavailable, close_renderer, open_renderer
from sadem.sim.scene import Scene

__all__ = [
    "KINECT_NOISE",
    "NFOV_BINNED",
    "AzureKinectRig",
    "Calibration",
    "CameraCalibration",
    "CameraRig",
    "DepthFrame",
    "KinectNoise",
    "SimRig",
    "kinect_depth_noise",
    "depth_jump",
    "look_at",
    "sim_calibration",
]

CALIBRATION_FORMAT = "sadem-calibration"
CALIBRATION_VERSION = 1
RIGID_TOL = 1e-4
"""Largest ``|R^T R - I|`` entry and ``|det R - 1|`` accepted in an extrinsic: calibration
files store rounded decimals, a real reflection or shear is far larger."""

NFOV_BINNED = (320, 288, 75.0, 65.0)
"""Azure Kinect DK depth mode NFOV 2x2 binned: width, height (pixels) and the
horizontal and vertical field of view (degrees) of Microsoft's hardware specification."""


# -- calibration -----------------------------------------------------------------------


@dataclass(frozen=True)
class CameraCalibration:
    """One depth camera: pinhole intrinsics (pixels) and its pose in the world.

    ``world_from_camera`` ``(4, 4)`` maps camera-frame points (OpenCV axes) to the world.

    Raises:
        ValueError: bad intrinsics or a non-rigid extrinsic; the message names the
            camera and the value.
    """

    name: str
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    world_from_camera: np.ndarray = field(repr=False)

    def __post_init__(self) -> None:
        where = f"camera {self.name!r}"
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"a camera's name must be a non-empty string, got {self.name!r}")
        for key in ("width", "height"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
                raise ValueError(f"{where}: {key} must be an integer >= 1, got {value!r}")
        for key in ("fx", "fy"):
            value = getattr(self, key)
            if not _finite(value) or value <= 0.0:
                raise ValueError(
                    f"{where}: focal length {key} must be finite and > 0, got {value!r}"
                )
        for key, size in (("cx", self.width), ("cy", self.height)):
            value = getattr(self, key)
            if not _finite(value) or not 0.0 <= value < size:
                raise ValueError(
                    f"{where}: principal point {key} must lie in [0, {size}) pixels, got {value!r}"
                )
        object.__setattr__(self, "world_from_camera", _rigid(where, self.world_from_camera))

    @property
    def intrinsic_matrix(self) -> np.ndarray:
        """``K`` ``(3, 3)``."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def position(self) -> np.ndarray:
        """Optical centre ``(3,)``, world frame."""
        return self.world_from_camera[:3, 3].copy()

    @property
    def camera_from_world(self) -> np.ndarray:
        """The inverse extrinsic ``(4, 4)`` (Open3D's ``extrinsic``)."""
        rot, pos = self.world_from_camera[:3, :3], self.world_from_camera[:3, 3]
        out = np.eye(4)
        out[:3, :3] = rot.T
        out[:3, 3] = -rot.T @ pos
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "width": int(self.width),
            "height": int(self.height),
            "fx": float(self.fx),
            "fy": float(self.fy),
            "cx": float(self.cx),
            "cy": float(self.cy),
            "world_from_camera": self.world_from_camera.tolist(),
        }

    @classmethod
    def from_dict(cls, entry: Mapping[str, Any]) -> CameraCalibration:
        """A camera from its JSON entry (the keys of :meth:`to_dict`)."""
        if not isinstance(entry, Mapping):
            raise ValueError(f"a camera entry must be a JSON object, got {entry!r}")
        name = entry.get("name")
        keys = ("name", "width", "height", "fx", "fy", "cx", "cy", "world_from_camera")
        missing = [k for k in keys if k not in entry]
        if missing:
            raise ValueError(f"camera {name!r}: missing {missing} in its calibration entry")
        return cls(
            name=name,
            width=entry["width"],
            height=entry["height"],
            fx=entry["fx"],
            fy=entry["fy"],
            cx=entry["cx"],
            cy=entry["cy"],
            world_from_camera=entry["world_from_camera"],
        )


@dataclass(frozen=True)
class Calibration:
    """A rig's cameras, in capture order, with unique names.

    Saved as JSON: ``{"format": "sadem-calibration", "version": 1, "cameras": [...]}``,
    one entry per camera with the fields of :class:`CameraCalibration`.
    """

    cameras: tuple[CameraCalibration, ...]

    def __post_init__(self) -> None:
        cameras = tuple(self.cameras)
        if not cameras:
            raise ValueError("a calibration needs at least one camera, got none")
        names = [c.name for c in cameras]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"camera names must be unique, {duplicates} repeat")
        object.__setattr__(self, "cameras", cameras)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.cameras)

    def __getitem__(self, name: str) -> CameraCalibration:
        for camera in self.cameras:
            if camera.name == name:
                return camera
        raise KeyError(f"no camera {name!r} in the calibration (it has {list(self.names)})")

    def require(self, names: Iterable[str]) -> None:
        """Raise ``ValueError`` naming every camera of ``names`` that this one lacks."""
        missing = [n for n in names if n not in self.names]
        if missing:
            raise ValueError(
                f"calibration has no camera {missing[0]!r}"
                + (f" (nor {missing[1:]})" if len(missing) > 1 else "")
                + f"; it has {list(self.names)}"
            )

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": CALIBRATION_FORMAT,
            "version": CALIBRATION_VERSION,
            "cameras": [c.to_dict() for c in self.cameras],
        }

    @classmethod
    def from_dict(
        cls, data: Mapping[str, Any], expected: Iterable[str] | None = None
    ) -> Calibration:
        """A calibration from its JSON form; ``expected`` camera names must all be there."""
        if not isinstance(data, Mapping) or data.get("format") != CALIBRATION_FORMAT:
            found = data.get("format") if isinstance(data, Mapping) else type(data).__name__
            raise ValueError(f"not a {CALIBRATION_FORMAT!r} file (format {found!r})")
        if data.get("version") != CALIBRATION_VERSION:
            raise ValueError(
                f"calibration version {data.get('version')!r} is not {CALIBRATION_VERSION}"
            )
        entries = data.get("cameras")
        if not isinstance(entries, list):
            raise ValueError(f"'cameras' must be a list of camera entries, got {entries!r}")
        calibration = cls(tuple(CameraCalibration.from_dict(e) for e in entries))
        if expected is not None:
            calibration.require(expected)
        return calibration

    def save(self, path: str | os.PathLike) -> None:
        """Write the JSON file (atomically: a crash leaves the old file whole)."""
        path = Path(path)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(self.to_dict(), indent=2) + "\n")
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: str | os.PathLike, expected: Iterable[str] | None = None) -> Calibration:
        """Read a JSON file written by :meth:`save`; see :meth:`from_dict`."""
        try:
            data = json.loads(Path(path).read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"calibration file {str(path)!r} is not valid JSON: {exc}") from exc
        return cls.from_dict(data, expected)


def _finite(value: object) -> bool:
    return (
        isinstance(value, int | float | np.integer | np.floating)
        and not isinstance(value, bool)
        and math.isfinite(float(value))
    )


def _rigid(where: str, value: object) -> np.ndarray:
    """``value`` as a rigid ``(4, 4)`` float64 transform, or ``ValueError`` saying why not."""
    try:
        matrix = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: world_from_camera must be a 4x4 matrix, got {value!r}") from exc
    if matrix.shape != (4, 4):
        raise ValueError(f"{where}: world_from_camera must be 4x4, got shape {matrix.shape}")
    if not np.isfinite(matrix).all():
        raise ValueError(f"{where}: world_from_camera has non-finite entries: {matrix.tolist()}")
    if not np.allclose(matrix[3], [0.0, 0.0, 0.0, 1.0], atol=RIGID_TOL):
        raise ValueError(
            f"{where}: world_from_camera's last row must be [0, 0, 0, 1], got {matrix[3].tolist()}"
        )
    rot = matrix[:3, :3]
    error = float(np.abs(rot.T @ rot - np.eye(3)).max())
    if error > RIGID_TOL:
        raise ValueError(
            f"{where}: world_from_camera's rotation is not orthonormal "
            f"(max |R^T R - I| = {error:.3g} > {RIGID_TOL})"
        )
    det = float(np.linalg.det(rot))
    if abs(det - 1.0) > RIGID_TOL:
        raise ValueError(f"{where}: world_from_camera's rotation has det {det:.6g}, not +1")
    matrix[3] = [0.0, 0.0, 0.0, 1.0]
    return matrix


def look_at(position: Sequence[float], target: Sequence[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """``world_from_camera`` ``(4, 4)`` of a camera at ``position`` whose optical axis
    passes through ``target``, image "up" (-y) as close to world +z as possible."""
    pos = np.asarray(position, dtype=np.float64)
    forward = np.asarray(target, dtype=np.float64) - pos
    norm = np.linalg.norm(forward)
    if norm < 1e-9:
        raise ValueError(f"camera at {pos.tolist()} cannot look at its own position")
    forward /= norm
    up = np.array([0.0, 0.0, 1.0]) if abs(forward[2]) < 0.999 else np.array([0.0, 1.0, 0.0])
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    out = np.eye(4)
    out[:3, :3] = np.c_[right, down, forward]
    out[:3, 3] = pos
    return out


def sim_calibration(
    positions: np.ndarray = CAMERAS,
    target: Sequence[float] = (0.0, 0.0, 0.0),
    mode: tuple[int, int, float, float] = NFOV_BINNED,
) -> Calibration:
    """The twin's three cameras: at :data:`sadem.sim.perception.CAMERAS` (where the
    real rig's three Kinects stand, around and above the bin), aimed at the bin centre,
    with pinhole intrinsics of ``mode`` (default NFOV 2x2 binned, 320 x 288): focal
    lengths from the field of view, principal point at the image centre."""
    width, height, hfov, vfov = mode
    fx = (width / 2) / math.tan(math.radians(hfov) / 2)
    fy = (height / 2) / math.tan(math.radians(vfov) / 2)
    return Calibration(
        tuple(
            CameraCalibration(
                name=f"kinect_{k}",
                width=width,
                height=height,
                fx=fx,
                fy=fy,
                cx=(width - 1) / 2,
                cy=(height - 1) / 2,
                world_from_camera=look_at(p, target),
            )
            for k, p in enumerate(np.asarray(positions))
        )
    )


# -- frames and rigs -------------------------------------------------------------------


@dataclass(frozen=True)
class DepthFrame:
    """One camera's depth image: ``depth`` ``(H, W)`` float32 z-depth in metres, 0 where
    invalid, and the capture time ``timestamp`` (s).

    ``points`` ``(H, W, 3)`` float32, camera frame, is set by devices whose lens is not
    a pinhole (the Azure Kinect's SDK undistorts through its own lens model); then the
    back-projection uses it instead of the pinhole intrinsics. NaN-free; invalid pixels
    have ``depth == 0``.
    """

    name: str
    depth: np.ndarray
    timestamp: float
    points: np.ndarray | None = None


class CameraRig(Protocol):
    """Calibrated depth cameras captured together."""

    @property
    def calibration(self) -> Calibration:
        """Intrinsics and extrinsics of every camera, in capture order."""
        ...

    def capture(self) -> list[DepthFrame]:
        """One synchronized frame per camera, in the order of ``calibration.cameras``."""
        ...

    def close(self) -> None:
        """Release the devices or renderers (idempotent)."""
        ...


# -- the sensor model ------------------------------------------------------------------


@dataclass(frozen=True)
class KinectNoise:
    """Depth-noise model of the Azure Kinect DK (AMCW time of flight).

    Sources: Microsoft, *Azure Kinect DK hardware specifications*, depth camera
    (systematic error < 11 mm + 0.1 % of distance, random error std <= 17 mm, NFOV
    operating range 0.5-3.86 m unbinned and 0.5-5.46 m 2x2 binned, depth reported in
    whole millimetres); M. Tölgyessy, M. Dekan, L. Chovanec, P. Hubinský, "Evaluation of
    the Azure Kinect and Its Comparison to Kinect V1 and Kinect V2", *Sensors* 21(2):413,
    2021, doi:10.3390/s21020413 (measurements that confirm those bounds up to 3.5 m in
    all four modes, after 40-50 min of warm-up, and that show flying pixels at depth
    edges).

    Choices, all per pixel and independent:

    * random error: Gaussian, std ``sigma(z) = sigma_base + sigma_quad * z^2`` (z in m).
      ToF noise grows with range; 1 mm + 0.5 mm/m^2 gives about 1.4 mm at the rig's
      0.9 m and stays under the specification's 17 mm bound up to 5.46 m, the end of
      the binned mode's range (15.9 mm there).
    * systematic error: a constant ``bias`` (m). Default 0: the specification's 11 mm
      is a bound before a rig's own calibration, whose extrinsics absorb each camera's
      offset; set it to study an uncalibrated camera.
    * flying pixels: a pixel whose depth differs from a 4-neighbour by more than
      ``edge_jump`` straddles an edge, and with probability ``flying`` it reports a
      depth uniformly between its own and that neighbour's (a mixed ToF return).
    * dropouts: a fraction ``dropout`` of pixels reads 0 (low IR return, multipath
      invalidation), as do depths outside ``[min_range, max_range]``.
    * quantization to ``quantum`` (1 mm), as the sensor's uint16 millimetre output.
    """

    sigma_base: float = 0.001
    sigma_quad: float = 0.0005
    bias: float = 0.0
    edge_jump: float = 0.02
    flying: float = 0.5
    dropout: float = 0.01
    min_range: float = 0.5
    max_range: float = 5.46
    quantum: float = 0.001

    def __post_init__(self) -> None:
        for key in ("sigma_base", "sigma_quad", "edge_jump", "quantum", "min_range"):
            value = getattr(self, key)
            if not _finite(value) or value < 0.0:
                raise ValueError(f"KinectNoise.{key} must be finite and >= 0, got {value!r}")
        for key in ("flying", "dropout"):
            value = getattr(self, key)
            if not _finite(value) or not 0.0 <= value <= 1.0:
                raise ValueError(f"KinectNoise.{key} must lie in [0, 1], got {value!r}")
        if not _finite(self.bias):
            raise ValueError(f"KinectNoise.bias must be finite, got {self.bias!r}")
        if not self.max_range > self.min_range:
            raise ValueError(
                f"KinectNoise.max_range ({self.max_range!r}) must exceed min_range "
                f"({self.min_range!r})"
            )

    def sigma(self, z: np.ndarray | float) -> np.ndarray:
        """Random-error std (m) at z-depth ``z`` (m), same shape."""
        z = np.asarray(z, dtype=np.float64)
        return self.sigma_base + self.sigma_quad * z * z


KINECT_NOISE = KinectNoise()
"""The default sensor model."""


def kinect_depth_noise(
    depth: np.ndarray, rng: np.random.Generator, noise: KinectNoise = KINECT_NOISE
) -> np.ndarray:
    """``depth`` ``(H, W)`` (m, 0 = invalid) as the Azure Kinect would report it:
    float32 ``(H, W)``, 0 where invalid. Pure: the input is not modified and the result
    depends only on it, ``noise`` and ``rng``'s state."""
    clean = np.asarray(depth, dtype=np.float64)
    if clean.ndim != 2:
        raise ValueError(f"depth must be an (H, W) image, got shape {clean.shape}")
    valid = clean > 0.0
    out = clean.copy()

    # Flying pixels first: they mix the true depths on both sides of an edge.
    if noise.flying > 0.0 and clean.shape[0] > 1 and clean.shape[1] > 1:
        neighbour, jump = depth_jump(clean)
        edge = valid & (jump > noise.edge_jump)
        fly = edge & (rng.random(clean.shape) < noise.flying)
        t = rng.random(int(fly.sum()))
        out[fly] = clean[fly] + t * (neighbour[fly] - clean[fly])

    out = out + noise.bias + rng.standard_normal(clean.shape) * noise.sigma(out)
    if noise.quantum > 0.0:
        out = np.round(out / noise.quantum) * noise.quantum
    keep = valid & (out >= noise.min_range) & (out <= noise.max_range)
    keep &= rng.random(clean.shape) >= noise.dropout
    return np.where(keep, out, 0.0).astype(np.float32)


def depth_jump(depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each pixel of ``depth`` ``(H, W)`` (m, 0 = invalid), the depth of the valid
    4-neighbour that differs most from it and that difference (m), both ``(H, W)``; a
    pixel without a valid neighbour that differs gets its own depth and 0."""
    depth = np.where(np.asarray(depth) > 0.0, np.asarray(depth, dtype=np.float64), np.inf)
    padded = np.pad(depth, 1, mode="edge")
    h, w = depth.shape
    best = np.zeros_like(depth)
    neighbour = depth.copy()
    for dv, du in ((-1, 0), (1, 0), (0, -1), (0, 1)):
        other = padded[1 + dv : 1 + dv + h, 1 + du : 1 + du + w]
        with np.errstate(invalid="ignore"):
            gap = np.abs(other - depth)
        gap = np.where(np.isfinite(gap), gap, 0.0)
        better = gap > best
        best = np.where(better, gap, best)
        neighbour = np.where(better, other, neighbour)
    return np.where(np.isfinite(neighbour), neighbour, 0.0), best


# -- the simulated rig -----------------------------------------------------------------


class SimRig:
    """Depth cameras rendered in a MuJoCo :class:`~sadem.sim.scene.Scene`: the real rig's
    digital twin.

    ``scene`` is a scene or a callable that returns the current one (an env draws a new
    scene per object and size scale; see :mod:`sadem.real.source`). The caller keeps
    the scene's kinematics current (``mj_forward`` or ``mj_kinematics`` after writing
    ``qpos``), as MuJoCo's own renderer expects.

    Render-only geometry drawn see-through (alpha < 1: the target ghost and the mocap
    marker) is left out of depth images: a depth camera would not see it. The frames
    of one capture share the simulation time, so they are synchronized exactly.

    Images must fit the model's offscreen buffer (640 x 480 for the bin scene). Each
    call to :meth:`capture` draws new noise from the rig's generator (``seed``); give
    ``noise=None`` for exact depth. Close the rig (or use it as a context manager): it
    holds OpenGL contexts.
    """

    def __init__(
        self,
        scene: Scene | Callable[[], Scene],
        calibration: Calibration | None = None,
        noise: KinectNoise | None = KINECT_NOISE,
        seed: int = 0,
    ):
        self._scene_fn = scene if callable(scene) else (lambda: scene)
        self._calibration = calibration or sim_calibration()
        self.noise = noise
        self.rng = np.random.default_rng(seed)
        self._model: mujoco.MjModel | None = None
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        self._camera = mujoco.MjvCamera()
        self._closed = False

    @property
    def calibration(self) -> Calibration:
        return self._calibration

    def capture(self) -> list[DepthFrame]:
        """One depth frame per camera of the current scene, with the sensor noise."""
        if self._closed:
            raise RuntimeError("this SimRig is closed; make a new one")
        scene = self._scene_fn()
        self._bind(scene.model)
        frames = []
        for cam in self._calibration.cameras:
            renderer = self._renderers[(cam.width, cam.height)]
            renderer.update_scene(scene.data, camera=self._camera)
            _hide_see_through(renderer.scene)
            _set_gl_camera(renderer.scene, cam)
            depth = renderer.render()
            # Beyond the far plane MuJoCo returns the far distance: no return there.
            far = scene.model.vis.map.zfar * scene.model.stat.extent
            depth = np.where(depth < 0.99 * far, depth, 0.0).astype(np.float32)
            if self.noise is not None:
                depth = kinect_depth_noise(depth, self.rng, self.noise)
            frames.append(DepthFrame(cam.name, depth, float(scene.data.time)))
        return frames

    def _bind(self, model: mujoco.MjModel) -> None:
        """(Re)create the renderers when the scene's model changes."""
        if model is self._model:
            return
        self._close_renderers()
        limit = (model.vis.global_.offwidth, model.vis.global_.offheight)
        for cam in self._calibration.cameras:
            if cam.width > limit[0] or cam.height > limit[1]:
                raise ValueError(
                    f"camera {cam.name!r}: {cam.width} x {cam.height} exceeds the model's "
                    f"offscreen buffer of {limit[0]} x {limit[1]}"
                )
            key = (cam.width, cam.height)
            if key not in self._renderers:
                try:
                    renderer = open_renderer(model, cam.height, cam.width)
                except RenderingUnavailable:
                    self._close_renderers()
                    raise
                renderer.enable_depth_rendering()
                self._renderers[key] = renderer
        self._model = model

    def _close_renderers(self) -> None:
        for renderer in self._renderers.values():
            close_renderer(renderer)
        self._renderers.clear()
        self._model = None

    def close(self) -> None:
        self._close_renderers()
        self._closed = True

    def __enter__(self) -> SimRig:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _hide_see_through(scn: mujoco.MjvScene) -> None:
    """Move the scene's translucent geoms out of every view (beyond any far plane)."""
    for i in range(scn.ngeom):
        geom = scn.geoms[i]
        if geom.rgba[3] < 1.0:
            geom.pos[:] = (0.0, 0.0, -1e6)


def _set_gl_camera(scn: mujoco.MjvScene, cam: CameraCalibration) -> None:
    """Point both of the scene's GL cameras (left and right eye) along ``cam`` and make
    their frustum the pinhole of its intrinsics.

    The near and far planes stay those that ``update_scene`` set: the renderer's
    depth linearization reads them from the model.
    """
    rot = cam.world_from_camera[:3, :3]
    pos, forward, up = cam.world_from_camera[:3, 3], rot[:, 2], -rot[:, 1]
    for k in range(2):
        gl = scn.camera[k]
        near = gl.frustum_near
        # Pixel v's centre is at v + 0.5 from the top edge; OpenGL's y points up.
        left = -near * (cam.cx + 0.5) / cam.fx
        right = near * (cam.width - cam.cx - 0.5) / cam.fx
        top = near * (cam.cy + 0.5) / cam.fy
        bottom = -near * (cam.height - cam.cy - 0.5) / cam.fy
        gl.pos[:] = pos
        gl.forward[:] = forward
        gl.up[:] = up
        gl.frustum_center = (left + right) / 2
        gl.frustum_width = (right - left) / 2
        gl.frustum_bottom = bottom
        gl.frustum_top = top


# -- the real rig ----------------------------------------------------------------------


class AzureKinectRig:
    """Azure Kinect DK cameras on ``pyk4a`` (the Azure Kinect Sensor SDK's Python
    wrapper), daisy-chained with sync cables: the first camera of ``calibration`` is the
    master, the others its subordinates.

    Every device runs its colour camera (720p, never read): the SDK requires it on the
    master for the sync signal, and each device's depth exposure is placed relative to
    its colour one, ``k * stagger_us`` later for the k-th camera, so that the lasers do
    not interfere (Microsoft asks for at least 160 us between depth cameras).
    Subordinates start before the master, as the SDK's documentation says.

    ``serials`` maps each calibration camera name to its device serial number. Frames
    come in NFOV 2x2 binned mode with the SDK's own undistorted camera-frame points
    (``DepthFrame.points``); a capture retries until the frames' timestamps agree within
    ``sync_tolerance`` seconds. Not exercised against hardware in this repository.

    Raises:
        ImportError: ``pyk4a`` is not installed (the message says how to install it).
        ValueError: a serial number is missing or no connected device has it.
    """

    def __init__(
        self,
        calibration: Calibration,
        serials: Mapping[str, str],
        stagger_us: int = 160,
        sync_tolerance: float = 0.005,
        timeout_ms: int = 1000,
        max_tries: int = 5,
    ):
        pyk4a = _import_pyk4a()
        missing = [n for n in calibration.names if n not in serials]
        if missing:
            raise ValueError(
                f"no serial number for camera(s) {missing}; serials has {dict(serials)}"
            )
        self._calibration = calibration
        self.sync_tolerance = sync_tolerance
        self.timeout_ms = timeout_ms
        self.max_tries = max_tries
        by_serial = _device_ids(pyk4a)
        self._devices = []
        for k, name in enumerate(calibration.names):
            device_id = _device_id(by_serial, name, serials[name])
            mode = pyk4a.WiredSyncMode.MASTER if k == 0 else pyk4a.WiredSyncMode.SUBORDINATE
            config = pyk4a.Config(
                color_resolution=pyk4a.ColorResolution.RES_720P,
                depth_mode=pyk4a.DepthMode.NFOV_2X2BINNED,
                synchronized_images_only=False,
                wired_sync_mode=mode,
                depth_delay_off_color_usec=k * stagger_us,
                subordinate_delay_off_master_usec=0,
            )
            self._devices.append(pyk4a.PyK4A(config=config, device_id=device_id))
        for device in self._devices[1:] + self._devices[:1]:
            device.start()

    @property
    def calibration(self) -> Calibration:
        return self._calibration

    def capture(self) -> list[DepthFrame]:
        """One frame per camera (depth in metres, device timestamps in seconds).

        Raises:
            RuntimeError: no synchronized set within ``max_tries`` captures.
        """
        for _ in range(self.max_tries):
            captures = [d.get_capture(timeout=self.timeout_ms) for d in self._devices]
            stamps = np.array([c.depth_timestamp_usec for c in captures]) * 1e-6
            if np.ptp(stamps) <= self.sync_tolerance:
                break
        else:
            raise RuntimeError(
                f"Azure Kinect frames not synchronized within {self.sync_tolerance} s after "
                f"{self.max_tries} tries (last timestamps {stamps.tolist()} s): check the "
                "sync cables"
            )
        return [
            DepthFrame(
                name,
                capture.depth.astype(np.float32) * 1e-3,
                float(stamp),
                capture.depth_point_cloud.astype(np.float32) * 1e-3,
            )
            for name, capture, stamp in zip(self._calibration.names, captures, stamps, strict=True)
        ]

    def close(self) -> None:
        for device in self._devices:
            if device.is_running:
                device.stop()
        self._devices = []

    def __enter__(self) -> AzureKinectRig:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def kinect_calibration(
    serials: Mapping[str, str],
    extrinsics: str | os.PathLike,
    pyk4a: Any = None,
) -> Calibration:
    """A calibration of connected Azure Kinects: each device's factory depth intrinsics
    (NFOV 2x2 binned, read through ``pyk4a``) with the camera poses of ``extrinsics``.

    ``serials`` maps each camera name to its device serial number, in capture order (the
    first is the sync master). ``extrinsics``: a JSON file mapping the same names to a
    4 x 4 ``world_from_camera`` (metres), measured with a marker board: a ChArUco board
    flat on the bin floor, its origin at the floor's centre and its x axis along the
    bin's +x, seen by every camera; each camera's board pose from its infrared image
    (e.g. OpenCV's ``estimatePoseCharucoBoard`` on the factory intrinsics), inverted.
    ``pyk4a``: the module (a fake in tests); imported when ``None``.

    Raises:
        ValueError: a camera without a pose or a device, or a pose that is not rigid.
    """
    pyk4a = pyk4a if pyk4a is not None else _import_pyk4a()
    try:
        poses = json.loads(Path(extrinsics).read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"extrinsics file {str(extrinsics)!r} is not valid JSON: {exc}") from exc
    if not isinstance(poses, Mapping):
        raise ValueError(f"extrinsics file {str(extrinsics)!r} must map camera names to 4x4 poses")
    missing = [name for name in serials if name not in poses]
    if missing:
        raise ValueError(f"extrinsics file {str(extrinsics)!r} has no pose for {missing}")
    by_serial = _device_ids(pyk4a)
    width, height = NFOV_BINNED[:2]
    cameras = []
    for name, serial in serials.items():
        config = pyk4a.Config(depth_mode=pyk4a.DepthMode.NFOV_2X2BINNED)
        device = pyk4a.PyK4A(config=config, device_id=_device_id(by_serial, name, serial))
        device.open()
        try:
            k = np.asarray(device.calibration.get_camera_matrix(pyk4a.CalibrationType.DEPTH))
        finally:
            device.close()
        cameras.append(
            CameraCalibration(
                name=name,
                width=width,
                height=height,
                fx=float(k[0, 0]),
                fy=float(k[1, 1]),
                cx=float(k[0, 2]),
                cy=float(k[1, 2]),
                world_from_camera=poses[name],
            )
        )
    return Calibration(tuple(cameras))


def _device_ids(pyk4a: Any) -> dict[str, int]:
    """Serial number -> device index of every connected Azure Kinect."""
    by_serial = {}
    for device_id in range(pyk4a.connected_device_count()):
        device = pyk4a.PyK4A(device_id=device_id)
        device.open()
        by_serial[device.serial] = device_id
        device.close()
    return by_serial


def _device_id(by_serial: Mapping[str, int], name: str, serial: str) -> int:
    """The device index of camera ``name``'s ``serial``, or a ValueError naming both."""
    if serial not in by_serial:
        raise ValueError(
            f"camera {name!r}: no connected Azure Kinect has serial {serial!r} "
            f"(connected: {sorted(by_serial)})"
        )
    return by_serial[serial]


def _import_pyk4a():
    try:
        import pyk4a
    except ImportError as exc:
        raise ImportError(
            "AzureKinectRig needs pyk4a, the Python wrapper of the Azure Kinect Sensor SDK: "
            "install the SDK (libk4a) and then `pip install pyk4a`; for simulation use SimRig"
        ) from exc
    return pyk4a
