"""Convex decomposition of user meshes within a time budget.

A mesh becomes convex parts by the cheapest route that stays within tolerance of it:

1. its convex hull, when :func:`hull_gap` is within ``convex_tolerance``: no point of
   the hull's surface farther from the mesh's, and no point of the mesh's surface deeper
   inside the hull (a soap bar, a can, a scan of either with a few holes): well under a
   second, one part;
2. CoACD with :class:`Decomposition`'s settings, run in a child process so that the
   time budget can stop it;
3. when that runs past its share of the budget, CoACD with :data:`COARSE` search
   settings in the time left;
4. when even that runs out, the convex hull, with a warning.

CoACD's native code cannot be interrupted from Python, hence the child process: it
imports only NumPy and CoACD, and being a fresh interpreter (not a
fork, not :mod:`multiprocessing`'s spawn) it neither inherits the parent's threads nor
re-runs the caller's script.
"""

from __future__ import annotations

import json
import math
import numbers
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import cKDTree
from tqdm.auto import tqdm

__all__ = [
    "COARSE",
    "Decomposition",
    "DecompositionResult",
    "decompose",
    "signed_hull_distance",
    "hull_gap",
    "surface_distance",
]


@dataclass(frozen=True)
class Decomposition:
    """How a non-convex mesh is split into convex parts: quality against time.

    Attributes:
        max_convex_hulls: the most parts CoACD may return.
        threshold: CoACD's concavity allowed per part (smaller: more, tighter parts,
            slower).
        mcts_iterations: CoACD's search iterations per cut (its default 150).
        mcts_max_depth: CoACD's search depth per cut (its default 3).
        mcts_nodes: CoACD's children per search node (its default 20).
        resolution: CoACD's surface samples for the concavity (its default 2000).
        preprocess_resolution: CoACD's voxel resolution when it remeshes the input into
            a closed manifold (its default 50).
        preprocess: when CoACD remeshes: ``"auto"`` (when the mesh is not a closed
            manifold, CoACD's default), ``"on"`` or ``"off"``.
        convex_tolerance: the convex hull is taken as the object, with no
            decomposition, when no point of the hull's surface is farther than this
            from the mesh's surface; a fraction of the largest bounding-box side
            (0: only exactly convex meshes).
        time_budget_s: wall-clock seconds the decomposition may take; past its share
            CoACD is stopped and cheaper settings, then the convex hull, are used.
    """

    # Chosen by measurement on 2-4 k-face scans and CAD meshes (docs/benchmarks.md):
    # CoACD's own search settings (150 iterations, depth 3, 20 nodes, 2000 samples, 50
    # voxels) took 92 s and 137 s of one core on a mug and an open scan; these took 17-21 s
    # and 34-36 s, with a fingertip meeting the parts as early as with those (within 2 mm).
    max_convex_hulls: int = 8  # as before: the simulation's cost per object unchanged
    threshold: float = 0.05  # CoACD's default; 0.1 was no faster on the slow meshes
    mcts_iterations: int = 30
    mcts_max_depth: int = 2
    mcts_nodes: int = 10
    resolution: int = 1000
    preprocess_resolution: int = 40
    preprocess: str = "auto"
    convex_tolerance: float = 0.02  # 3 mm on a 15 cm object: under a fingertip's pad
    time_budget_s: float = 55.0  # with loading and the hull check (~1 s), under a minute

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type == "int":
                if not isinstance(value, numbers.Integral) or isinstance(value, bool) or value < 1:
                    raise ValueError(
                        f"Decomposition.{f.name} must be an integer >= 1, got {value!r}"
                    )
                object.__setattr__(self, f.name, int(value))  # NumPy integers: JSON keys
            elif f.type == "float":
                if not isinstance(value, numbers.Real) or isinstance(value, bool):
                    raise ValueError(f"Decomposition.{f.name} must be a number, got {value!r}")
                object.__setattr__(self, f.name, float(value))
        if self.preprocess not in ("auto", "on", "off"):
            raise ValueError(
                f"Decomposition.preprocess must be 'auto', 'on' or 'off', got {self.preprocess!r}"
            )
        if not 0.0 < self.threshold <= 1.0:
            raise ValueError(f"Decomposition.threshold must be in (0, 1], got {self.threshold!r}")
        # Half the largest side would let any shape pass as its own hull.
        if not 0.0 <= self.convex_tolerance < 0.5:
            raise ValueError(
                f"Decomposition.convex_tolerance must be in [0, 0.5), got {self.convex_tolerance!r}"
            )
        if not self.time_budget_s > 0:  # also refuses NaN
            raise ValueError(
                f"Decomposition.time_budget_s must be > 0 seconds, got {self.time_budget_s!r}"
            )

    def coacd_kwargs(self) -> dict[str, int | float | str]:
        """The keyword arguments of ``coacd.run_coacd`` these settings stand for."""
        return {
            "threshold": self.threshold,
            "max_convex_hull": self.max_convex_hulls,
            "mcts_iterations": self.mcts_iterations,
            "mcts_max_depth": self.mcts_max_depth,
            "mcts_nodes": self.mcts_nodes,
            "resolution": self.resolution,
            "preprocess_resolution": self.preprocess_resolution,
            "preprocess_mode": self.preprocess,
            "seed": 0,
        }

    def cache_key(self) -> dict[str, int | float]:
        """Every setting that can change the parts (the budget can: it picks the route)."""
        return asdict(self)


#: The search settings of the fallback when the budget stops a decomposition: a
#: one-level search on fewer samples, 2-3x faster than the defaults on the slow meshes
#: (11 s and 9 s where those took 34-36 s and 17-21 s), with the parts a little farther off.
COARSE: dict[str, int] = {
    "mcts_iterations": 20,
    "mcts_max_depth": 1,
    "mcts_nodes": 10,
    "resolution": 500,
    "preprocess_resolution": 30,
}

# Share of the budget the requested settings get; the rest is the fallback's: 38.5 s of
# the default 55 s fit the slowest mesh measured (34-36 s), 16.5 s its coarse run (11 s).
_FIRST_SHARE = 0.7

# The worker leaves when its parent does (killed, or its terminal closed): CoACD runs in
# native code with the GIL released, so a watcher thread can still act.
_WORKER = """
import json, os, sys, threading, time
import numpy as np
import coacd
parent = os.getppid()
def watch():
    while os.getppid() == parent:
        time.sleep(0.5)
    os._exit(1)
threading.Thread(target=watch, daemon=True).start()
with np.load(sys.argv[1]) as data:
    mesh = coacd.Mesh(data["vertices"], data["faces"])
coacd.set_log_level("error")
parts = coacd.run_coacd(mesh, **json.loads(sys.argv[2]))
np.savez(sys.argv[3], **{f"part_{i}": v for i, (v, _) in enumerate(parts)})
"""


@dataclass(frozen=True)
class DecompositionResult:
    """The parts and how they were made.

    Attributes:
        hulls: each part's vertices ``(V_i, 3)``; their convex hulls are the parts.
        route: ``"hull"``, ``"coacd"``, ``"coacd-coarse"`` or ``"hull-over-budget"``.
        hull_gap: the farthest point of the convex hull's surface from the mesh's,
            in the mesh's units.
        seconds: wall-clock time taken.
    """

    hulls: list[np.ndarray]
    route: str
    hull_gap: float
    seconds: float


def surface_distance(points: np.ndarray, mesh: trimesh.Trimesh, k: int = 16) -> np.ndarray:
    """``(N,)`` distances from ``points`` ``(N, 3)`` to the surface of ``mesh``.

    Exact point-to-triangle distances to the ``k`` triangles with the nearest
    centroids (no spatial index package needed); exact whenever the nearest triangle is
    among them, which holds for meshes without slivers far larger than their
    neighbours.
    """
    points = np.asarray(points, dtype=np.float64)
    triangles = np.asarray(mesh.triangles)
    k = min(k, len(triangles))
    _, idx = cKDTree(triangles.mean(axis=1)).query(points, k=k)
    idx = idx.reshape(len(points), k)
    best = np.full(len(points), np.inf)
    for j in range(k):
        closest = trimesh.triangles.closest_point(triangles[idx[:, j]], points)
        best = np.minimum(best, np.linalg.norm(closest - points, axis=1))
    return best


def hull_gap(mesh: trimesh.Trimesh, samples: int = 4000) -> float:
    """How far the convex hull strays from ``mesh``: the larger of two distances.

    * the farthest point of the hull's surface from the mesh's surface: material the
      hull adds over an opening or a dent (a hole in a scan adds about its radius);
    * the deepest point of the mesh's surface below the hull's surface: a cavity, a
      slot or a handle's hole, however narrow its opening (exact: the hull is convex).

    Zero for a convex mesh. Samples are seeded: the same mesh gives the same figure.
    """
    hull = mesh.convex_hull
    points, _ = trimesh.sample.sample_surface(hull, samples, seed=0)
    points = np.concatenate([points, hull.vertices])
    outward = float(surface_distance(points, mesh).max())
    points, _ = trimesh.sample.sample_surface(mesh, samples, seed=0)
    points = np.concatenate([points, mesh.vertices])
    return max(outward, float(np.maximum(-signed_hull_distance(points, hull), 0.0).max()))


def signed_hull_distance(points: np.ndarray, hull: trimesh.Trimesh) -> np.ndarray:
    """``(N,)`` signed distances of ``points`` to a convex ``hull``: minus the depth
    inside (exact), or a lower bound of the distance outside (the farthest face plane)."""
    normals = np.asarray(hull.face_normals)
    offsets = np.einsum("ij,ij->i", normals, np.asarray(hull.triangles)[:, 0])
    points = np.asarray(points, dtype=np.float64)
    chunk = 2048  # points per product: a few tens of MB for hulls of a few thousand faces
    return np.concatenate(
        [
            (points[i : i + chunk] @ normals.T - offsets).max(axis=1)
            for i in range(0, len(points), chunk)
        ]
    )


def decompose(
    mesh: trimesh.Trimesh,
    settings: Decomposition = Decomposition(),
    *,
    progress: bool = True,
    label: str = "mesh",
) -> DecompositionResult:
    """Convex parts of ``mesh`` by the cheapest route within tolerance (module docstring).

    Args:
        mesh: the mesh, in its final units (metres).
        settings: tolerance, CoACD's settings and the time budget.
        progress: show a progress bar on stderr (the stage and the budget used).
        label: the name the bar shows.
    """
    start = time.perf_counter()
    extent = float(np.ptp(mesh.vertices, axis=0).max())
    finite = math.isfinite(settings.time_budget_s)
    bar = tqdm(
        total=settings.time_budget_s if finite else None,
        desc=f"sadem: {label}: convexity",
        unit="s",
        bar_format="{desc} {bar} {n:.0f}/{total:.0f} s budget" if finite else "{desc} {n:.0f} s",
        disable=not progress,
        leave=False,
        file=sys.stderr,
    )
    try:
        gap = hull_gap(mesh)
        hull = np.asarray(mesh.convex_hull.vertices)
        if gap <= settings.convex_tolerance * extent:
            return DecompositionResult([hull], "hull", gap, time.perf_counter() - start)
        attempts = [
            ("coacd", settings.coacd_kwargs(), _FIRST_SHARE * settings.time_budget_s),
            ("coacd-coarse", replace(settings, **COARSE).coacd_kwargs(), settings.time_budget_s),
        ]
        for route, kwargs, deadline in attempts:
            bar.set_description_str(f"sadem: {label}: {route}")
            hulls = _run_coacd(mesh, kwargs, start + deadline, bar, start)
            if hulls is not None:
                return DecompositionResult(hulls, route, gap, time.perf_counter() - start)
        print(
            f"sadem: decomposing {label} ran past its {settings.time_budget_s:g} s budget; "
            "its convex hull stands in (raise Decomposition.time_budget_s for parts)",
            file=sys.stderr,
        )
        return DecompositionResult([hull], "hull-over-budget", gap, time.perf_counter() - start)
    finally:
        bar.close()


def _run_coacd(
    mesh: trimesh.Trimesh, kwargs: dict, deadline: float, bar: tqdm, start: float
) -> list[np.ndarray] | None:
    """CoACD's parts, or None when it is still running at ``deadline`` (perf_counter)."""
    with tempfile.TemporaryDirectory(prefix="sadem-coacd-") as tmp:
        src, dst = Path(tmp) / "mesh.npz", Path(tmp) / "parts.npz"
        np.savez(src, vertices=np.asarray(mesh.vertices), faces=np.asarray(mesh.faces))
        log = Path(tmp) / "stderr.txt"
        # stderr to a file, not a pipe: a pipe nobody reads while waiting can fill and
        # block the worker.
        with log.open("wb") as err:
            proc = subprocess.Popen(
                [sys.executable, "-c", _WORKER, str(src), json.dumps(kwargs), str(dst)],
                stdout=subprocess.DEVNULL,
                stderr=err,
            )
            try:
                while proc.poll() is None:
                    now = time.perf_counter()
                    if now > deadline:
                        return None
                    bar.n = min(now - start, bar.total or math.inf)
                    bar.refresh()
                    time.sleep(0.1)  # s: the bar's refresh; CoACD runs for seconds
            finally:
                if proc.poll() is None:
                    proc.kill()
                proc.wait()
        if proc.returncode != 0:
            tail = log.read_bytes()[-500:].decode(errors="replace")  # the error, not the log
            raise RuntimeError(f"CoACD failed (exit {proc.returncode}): {tail}")
        with np.load(dst) as data:
            hulls = [data[f"part_{i}"] for i in range(len(data.files))]
    hulls = [h for h in hulls if len(h) >= 4]
    if not hulls:
        raise ValueError("convex decomposition produced no parts")
    return hulls
