"""Object catalog: 20 procedural objects (paper Fig. 6(c)) and user meshes.

Every object is a set of convex parts in its *canonical frame*: origin at the centre
of mass (uniform density), z axis vertical in its graspable pose ("graspable pose with
its z-axis oriented vertically", Sec. IV-B). Parts are MuJoCo primitives where the
shape is one (exact, fast collisions) and convex meshes otherwise.

Groups and named sets (Fig. 6(c)):

* ``cuboid`` (6): approximate cuboids; the first, ``box``, is the rectangular box and
  the ``single`` set.
* ``cylinder`` (6): approximate cylinders and prisms.
* ``unseen`` (8): held-out shapes, among them non-convex ones made of several convex
  parts (``bottle``, ``l_bracket``, ``spool``).
* ``train`` = ``cuboid`` + ``cylinder``.

User meshes: :func:`from_mesh` loads an OBJ or STL file (materials and textures are
ignored), scales it so that its largest bounding-box side is ``size`` metres (or by
``unit_scale`` if given), moves its centre of mass to the origin, and splits it into
convex parts (:mod:`sadem.sim.decompose`: its convex hull when that is within
tolerance of it, else CoACD within a time budget). The result is an
:class:`ObjectSpec` usable wherever a catalog name is.
"""

from __future__ import annotations

import hashlib
import json
import sys
from dataclasses import dataclass, field
from functools import cached_property
from importlib import metadata
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from sadem.core.io import atomic_path, cache_dir
from sadem.sim.decompose import Decomposition, DecompositionResult, decompose

GROUPS = ("cuboid", "cylinder", "unseen", "user")


@dataclass(frozen=True)
class Part:
    """One convex part of an object, in the object's canonical frame.

    ``kind`` is ``"box"`` (``size``: half extents), ``"cylinder"`` (``size``: radius,
    half height; axis z), ``"capsule"`` (radius, half height of the cylinder part) or
    ``"mesh"`` (``vertices`` ``(V, 3)``, the convex hull is used).
    """

    kind: str
    size: tuple[float, ...] = ()
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    vertices: np.ndarray | None = field(default=None, compare=False, repr=False)

    def trimesh(self) -> trimesh.Trimesh:
        """A triangle mesh of the part (canonical frame)."""
        if self.kind == "box":
            mesh = trimesh.creation.box(extents=2 * np.asarray(self.size))
        elif self.kind == "cylinder":
            mesh = trimesh.creation.cylinder(
                radius=self.size[0], height=2 * self.size[1], sections=32
            )
        elif self.kind == "capsule":
            mesh = trimesh.creation.capsule(
                radius=self.size[0], height=2 * self.size[1], count=[16, 16]
            )
        elif self.kind == "mesh":
            mesh = trimesh.Trimesh(vertices=self.vertices).convex_hull
        else:
            raise ValueError(f"unknown part kind {self.kind!r}")
        mesh.apply_translation(self.pos)
        return mesh

    def scaled(self, scale: float) -> Part:
        return Part(
            kind=self.kind,
            size=tuple(s * scale for s in self.size),
            pos=tuple(p * scale for p in self.pos),
            vertices=None if self.vertices is None else self.vertices * scale,
        )


MAX_SYMMETRY_ORDER = 72
"""The largest order of a turn symmetry about z that is tested."""
ROUND_ORDER = 24
"""A shape with a turn symmetry of this order or more is round (a lathe has 24
sections, a cylinder part 32 facets)."""
ROUND_SYMMETRY_STEPS = 72
"""Turns (5 degrees apart) that stand for a round shape's continuous symmetry: the
distance to the nearest of them overstates the true one by at most
``r (1 - cos 2.5 deg)``, under 0.1 mm at these sizes."""
SYMMETRY_TOLERANCE = 0.01
"""A turned vertex within this share of the shape's horizontal radius of a vertex
counts as landing on it."""


@dataclass(frozen=True)
class ObjectSpec:
    """An object: convex parts in the canonical frame plus nominal physical properties.

    Attributes:
        name: unique name (catalog name or the user's).
        group: one of ``GROUPS``.
        parts: convex parts, canonical frame, centre of mass at the origin.
        mass: nominal mass in kg (randomized per episode around it).
    """

    name: str
    group: str
    parts: tuple[Part, ...]
    mass: float

    def mesh(self) -> trimesh.Trimesh:
        """All parts concatenated (not a boolean union: internal faces may remain)."""
        return trimesh.util.concatenate([p.trimesh() for p in self.parts])

    def hull(self) -> trimesh.Trimesh:
        """Convex hull: what rests on a plane, so it decides the stable poses."""
        return self.mesh().convex_hull

    @cached_property
    def hull_vertices(self) -> np.ndarray:
        """``(V, 3)`` vertices of the convex hull (computed once per spec)."""
        return np.asarray(self.hull().vertices, dtype=np.float64)

    @cached_property
    def yaw_symmetries(self) -> np.ndarray:
        """Turns ``(S,)`` (rad, ``[0, 2 pi)``, starting with 0) about the object's z axis
        that map its shape onto itself: ``2 pi k / n`` for the largest ``n`` up to
        :data:`MAX_SYMMETRY_ORDER` under which every vertex of its parts lands within
        :data:`SYMMETRY_TOLERANCE` of a vertex; a shape of order
        :data:`ROUND_ORDER` or more (a faceted cylinder or lathe) counts as round and
        gets :data:`ROUND_SYMMETRY_STEPS` turns. A box has 0 and pi: standing
        half-turned, it is in the same pose."""
        vertices = np.concatenate([np.asarray(p.trimesh().vertices) for p in self.parts])
        radius = float(np.linalg.norm(vertices[:, :2], axis=1).max())
        tolerance = SYMMETRY_TOLERANCE * max(radius, 1e-3)
        tree = cKDTree(vertices)

        def maps(angle: float) -> bool:
            c, s = np.cos(angle), np.sin(angle)
            turned = vertices @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]).T
            return bool(tree.query(turned)[0].max() < tolerance)

        order = next((n for n in range(MAX_SYMMETRY_ORDER, 1, -1) if maps(2 * np.pi / n)), 1)
        if order >= ROUND_ORDER:
            order = ROUND_SYMMETRY_STEPS
        return 2 * np.pi * np.arange(order) / order

    def scaled(self, scale: float) -> ObjectSpec:
        return ObjectSpec(
            name=self.name,
            group=self.group,
            parts=tuple(p.scaled(scale) for p in self.parts),
            mass=self.mass * scale**3,
        )

    def fingerprint(self) -> str:
        """Stable hash of the geometry, the key of on-disk caches."""
        h = hashlib.sha1(self.name.encode())
        for p in self.parts:
            h.update(p.kind.encode())
            h.update(np.asarray(p.size + p.pos, dtype=np.float64).tobytes())
            if p.vertices is not None:
                h.update(np.ascontiguousarray(p.vertices, dtype=np.float64).tobytes())
        return h.hexdigest()[:16]


def _centered(name: str, group: str, parts: list[Part], mass: float) -> ObjectSpec:
    """Shift parts so that the uniform-density centre of mass is the origin."""
    meshes = [p.trimesh() for p in parts]
    volumes = np.array([m.volume for m in meshes])
    com = (np.array([m.center_mass for m in meshes]) * volumes[:, None]).sum(0) / volumes.sum()
    shifted = [
        Part(kind="mesh", vertices=p.vertices - com)
        if p.kind == "mesh"
        else Part(kind=p.kind, size=p.size, pos=tuple(np.asarray(p.pos) - com))
        for p in parts
    ]
    return ObjectSpec(name=name, group=group, parts=tuple(shifted), mass=mass)


def _box(x: float, y: float, z: float) -> Part:
    return Part("box", (x / 2, y / 2, z / 2))


def _prism(n_sides: int, radius: float, height: float, phase: float = 0.0) -> Part:
    angles = phase + np.arange(n_sides) * 2 * np.pi / n_sides
    ring = np.stack([radius * np.cos(angles), radius * np.sin(angles)], axis=1)
    verts = np.concatenate(
        [np.c_[ring, np.full(n_sides, -height / 2)], np.c_[ring, np.full(n_sides, height / 2)]]
    )
    return Part("mesh", vertices=verts)


def _chamfered_box(x: float, y: float, z: float, c: float) -> Part:
    """A box with its vertical edges and top/bottom rims cut by ``c``."""
    verts = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            for sz in (-1, 1):
                corner = np.array([sx * x / 2, sy * y / 2, sz * z / 2])
                for axis in range(3):
                    v = corner.copy()
                    v[axis] -= np.sign(v[axis]) * c
                    verts.append(v)
    return Part("mesh", vertices=np.array(verts))


def _frustum_box(x_bot: float, y_bot: float, x_top: float, y_top: float, z: float) -> Part:
    bot = [(sx * x_bot / 2, sy * y_bot / 2, -z / 2) for sx in (-1, 1) for sy in (-1, 1)]
    top = [(sx * x_top / 2, sy * y_top / 2, z / 2) for sx in (-1, 1) for sy in (-1, 1)]
    return Part("mesh", vertices=np.array(bot + top))


def _lathe(profile: list[tuple[float, float]], sections: int = 24) -> Part:
    """Convex solid of revolution about z from (radius, z) samples."""
    angles = np.arange(sections) * 2 * np.pi / sections
    verts = [(r * np.cos(a), r * np.sin(a), z) for r, z in profile for a in angles]
    return Part("mesh", vertices=np.array(verts))


def _superquadric(a: float, b: float, c: float, eps: float = 0.3, n: int = 16) -> Part:
    u = np.linspace(-np.pi / 2, np.pi / 2, n)
    v = np.linspace(-np.pi, np.pi, 2 * n, endpoint=False)
    uu, vv = np.meshgrid(u, v)

    def spow(t: np.ndarray, e: float) -> np.ndarray:
        return np.sign(t) * np.abs(t) ** e

    verts = np.stack(
        [
            a * spow(np.cos(uu), eps) * spow(np.cos(vv), eps),
            b * spow(np.cos(uu), eps) * spow(np.sin(vv), eps),
            c * spow(np.sin(uu), eps),
        ],
        axis=-1,
    ).reshape(-1, 3)
    return Part("mesh", vertices=verts)


def _catalog() -> dict[str, ObjectSpec]:
    """The 20 procedural objects. Sizes in metres, masses in kg (household items).

    Canonical z up is the graspable pose: its narrow horizontal side fits a parallel
    gripper of 8 cm opening. Lying flat, the cuboids are wider than that.
    """
    specs = [
        # Approximate cuboids. The rectangular box: 16 x 7 x 9 cm, 0.3 kg. Lying flat it
        # is 7 cm high on a 16 x 9 cm face (9 cm > 8 cm opening: not graspable);
        # standing on its 16 x 7 face it is 9 cm high, 7 cm wide (graspable). Its
        # thickness 7 cm against its 9 cm width lets a poke near the top edge tip it
        # with floor friction >= 4.5 / 6.5 ~ 0.7 (Eq. 2 with d = h).
        _centered("box", "cuboid", [_box(0.16, 0.07, 0.09)], 0.30),
        _centered("book", "cuboid", [_box(0.20, 0.04, 0.14)], 0.45),
        _centered("cereal_box", "cuboid", [_box(0.19, 0.065, 0.12)], 0.35),
        _centered("tissue_box", "cuboid", [_box(0.22, 0.075, 0.11)], 0.25),
        _centered("chamfered_box", "cuboid", [_chamfered_box(0.14, 0.065, 0.10, 0.01)], 0.28),
        _centered("tapered_box", "cuboid", [_frustum_box(0.16, 0.075, 0.14, 0.065, 0.10)], 0.30),
        # Approximate cylinders (axis = canonical z).
        _centered("can", "cylinder", [Part("cylinder", (0.033, 0.06))], 0.35),
        _centered("tall_can", "cylinder", [Part("cylinder", (0.03, 0.09))], 0.40),
        _centered("jar", "cylinder", [Part("cylinder", (0.038, 0.05))], 0.30),
        _centered("tube", "cylinder", [Part("cylinder", (0.022, 0.08))], 0.15),
        _centered("hex_prism", "cylinder", [_prism(6, 0.036, 0.12)], 0.30),
        _centered("oct_prism", "cylinder", [_prism(8, 0.035, 0.14)], 0.32),
        # Unseen shapes.
        _centered("tri_prism", "unseen", [_prism(3, 0.045, 0.12, phase=np.pi / 2)], 0.25),
        _centered(
            "bottle",
            "unseen",
            [
                Part("cylinder", (0.032, 0.055), (0.0, 0.0, 0.0)),
                Part("cylinder", (0.014, 0.03), (0.0, 0.0, 0.085)),
            ],
            0.35,
        ),
        _centered(
            "dome_can",
            "unseen",
            [_lathe([(0.032, -0.05), (0.032, 0.03), (0.022, 0.05), (0.004, 0.058)])],
            0.25,
        ),
        _centered("cup", "unseen", [_lathe([(0.028, -0.05), (0.038, 0.05)])], 0.20),
        _centered("soap_bar", "unseen", [_superquadric(0.075, 0.035, 0.045)], 0.30),
        _centered(
            "l_bracket",
            "unseen",
            [
                Part("box", (0.08, 0.035, 0.015), (0.0, 0.0, -0.035)),
                Part("box", (0.015, 0.035, 0.05), (0.065, 0.0, 0.0)),
            ],
            0.30,
        ),
        _centered("pent_prism", "unseen", [_prism(5, 0.038, 0.13, phase=np.pi / 2)], 0.30),
        _centered(
            "spool",
            "unseen",
            [
                Part("cylinder", (0.018, 0.045)),
                Part("cylinder", (0.036, 0.008), (0.0, 0.0, -0.045)),
                Part("cylinder", (0.036, 0.008), (0.0, 0.0, 0.045)),
            ],
            0.25,
        ),
    ]
    return {s.name: s for s in specs}


CATALOG: dict[str, ObjectSpec] = _catalog()

OBJECT_SETS: dict[str, tuple[str, ...]] = {
    "single": ("box",),
    "cuboid": tuple(n for n, s in CATALOG.items() if s.group == "cuboid"),
    "cylinder": tuple(n for n, s in CATALOG.items() if s.group == "cylinder"),
    "unseen": tuple(n for n, s in CATALOG.items() if s.group == "unseen"),
}
OBJECT_SETS["train"] = OBJECT_SETS["cuboid"] + OBJECT_SETS["cylinder"]
OBJECT_SETS["all"] = tuple(CATALOG)


def get_object(name: str) -> ObjectSpec:
    """A catalog object by name, with a clear error naming the bad value."""
    try:
        return CATALOG[name]
    except KeyError:
        raise ValueError(
            f"unknown object {name!r}; catalog objects: {', '.join(CATALOG)}"
        ) from None


MESH_SUFFIXES = (".obj", ".stl")
"""File suffixes that :func:`resolve_objects` imports with :func:`from_mesh`."""


def resolve_objects(objects: str | ObjectSpec | list | tuple) -> tuple[ObjectSpec, ...]:
    """Turn a set name, an object name, a path to an OBJ or STL mesh (imported with
    :func:`from_mesh`'s defaults, named after the file), a spec, or a list of them into
    specs. A mesh path is what lets the command line (``--objects mug.obj``) and a
    run's saved settings take a user's mesh; the import is cached on disk."""
    if isinstance(objects, ObjectSpec):
        return (objects,)
    if isinstance(objects, str):
        if objects in OBJECT_SETS:
            return tuple(CATALOG[n] for n in OBJECT_SETS[objects])
        if objects in CATALOG:
            return (CATALOG[objects],)
        if objects.lower().endswith(MESH_SUFFIXES):
            if not Path(objects).is_file():
                raise ValueError(f"no mesh file at {objects!r}")
            return (from_mesh(objects),)
        raise ValueError(
            f"unknown object set or object {objects!r}; sets: {', '.join(OBJECT_SETS)}; "
            f"objects: {', '.join(CATALOG)}; or a path to an .obj or .stl mesh"
        )
    if isinstance(objects, (list, tuple)):
        if not objects:
            raise ValueError("the object list is empty")
        specs: list[ObjectSpec] = []
        for item in objects:
            specs.extend(resolve_objects(item))
        names = [s.name for s in specs]
        if len(set(names)) != len(names):
            raise ValueError(f"object names must be unique, got {names}")
        return tuple(specs)
    raise ValueError(f"objects must be a set name, a list of names or ObjectSpecs, got {objects!r}")


def from_mesh(
    path: str | Path,
    name: str | None = None,
    *,
    size: float = 0.15,
    unit_scale: float | None = None,
    mass: float = 0.3,
    decomposition: Decomposition | None = None,
    progress: bool = True,
) -> ObjectSpec:
    """Load a real-world OBJ or STL mesh as an object.

    The mesh's own +z is taken as its graspable (canonical) z axis. Materials and
    textures are ignored. A mesh within ``decomposition.convex_tolerance`` of its convex
    hull is that hull (well under a second); any other is split into convex parts by
    CoACD within ``decomposition.time_budget_s`` (:func:`sadem.sim.decompose.decompose`).
    The parts are cached on disk (``$SADEM_CACHE/meshes``), keyed by the file's
    content, the scale and every decomposition setting, so a second import of the same
    file, in any process, takes milliseconds.

    Args:
        path: an ``.obj`` or ``.stl`` file.
        name: object name (default: the file stem).
        size: the largest side of the bounding box after normalization, in metres
            (ignored when ``unit_scale`` is given).
        unit_scale: multiply coordinates by this instead (e.g. 0.001 for millimetres).
        mass: mass in kg.
        decomposition: how a non-convex mesh is split into convex parts (default
            ``Decomposition()``).
        progress: a progress bar on stderr, and a line when a decomposition starts
            and when it ends (its parts, route and time).

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: the file cannot be read as a mesh, is empty or degenerate, or
            ``size``, ``unit_scale`` or ``mass`` is not a positive number.
        TypeError: ``decomposition`` is not a :class:`Decomposition`.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"mesh file not found: {path}")
    if path.suffix.lower() not in (".obj", ".stl"):
        raise ValueError(f"mesh file {path} must be .obj or .stl")
    if not mass > 0:
        raise ValueError(f"mass must be > 0, got {mass}")
    if unit_scale is not None and not (unit_scale > 0 and np.isfinite(unit_scale)):
        raise ValueError(f"unit_scale must be a finite number > 0, got {unit_scale!r}")
    if unit_scale is None and not (size > 0 and np.isfinite(size)):
        raise ValueError(f"size must be a finite number of metres > 0, got {size!r}")
    if decomposition is not None and not isinstance(decomposition, Decomposition):
        raise TypeError(
            f"decomposition must be a sadem.sim.decompose.Decomposition, got {decomposition!r}"
        )
    try:
        loaded = trimesh.load(path, force="mesh", skip_materials=True, process=True)
    except Exception as exc:  # trimesh raises many exception types for corrupt files
        raise ValueError(f"cannot read mesh file {path}: {exc}") from exc
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise ValueError(f"mesh file {path} contains no triangles")
    verts = np.asarray(loaded.vertices, dtype=np.float64)
    if not np.all(np.isfinite(verts)):
        raise ValueError(f"mesh file {path} has non-finite vertex coordinates")
    extent = float(np.ptp(verts, axis=0).max())
    if extent <= 0 or np.linalg.matrix_rank(verts - verts.mean(axis=0), tol=1e-9 * extent) < 3:
        raise ValueError(f"mesh file {path} is degenerate (zero volume)")
    scale = unit_scale if unit_scale is not None else size / extent
    mesh = trimesh.Trimesh(vertices=verts * scale, faces=loaded.faces, process=True)

    if _is_convex(mesh):
        parts = [Part("mesh", vertices=np.asarray(mesh.convex_hull.vertices))]
    else:
        settings = decomposition if decomposition is not None else Decomposition()
        hulls = _cached_decomposition(path, scale, mesh, settings, progress)
        parts = [Part("mesh", vertices=v) for v in hulls]
    return _centered(name or path.stem, "user", parts, mass)


def _is_convex(mesh: trimesh.Trimesh) -> bool:
    """Closed and as large as its hull: no decomposition, nothing to cache."""
    return bool(mesh.is_watertight and mesh.volume >= (1.0 - 1e-6) * mesh.convex_hull.volume)


def _cached_decomposition(
    path: Path, scale: float, mesh: trimesh.Trimesh, settings: Decomposition, progress: bool
) -> list[np.ndarray]:
    key = hashlib.sha256(path.read_bytes())
    key.update(json.dumps([scale, settings.cache_key(), metadata.version("coacd")]).encode())
    cached = cache_dir() / "meshes" / f"{path.stem}_{key.hexdigest()[:16]}.npz"
    if cached.is_file():
        try:
            with np.load(cached) as data:
                return [data[k] for k in sorted(data.files, key=lambda k: int(k[5:]))]
        except (OSError, ValueError, KeyError):
            cached.unlink(missing_ok=True)
    if progress:
        print(f"sadem: decomposing {path.name} into convex parts...", file=sys.stderr)
    result = _convex_decomposition(mesh, settings, progress, path.name)
    if progress:
        print(
            f"sadem: {len(result.hulls)} parts ({result.route}) in {result.seconds:.1f} s, "
            f"cached in {cached}",
            file=sys.stderr,
        )
    with atomic_path(cached) as tmp:
        np.savez(tmp, **{f"part_{i}": h for i, h in enumerate(result.hulls)})
    return result.hulls


def _convex_decomposition(
    mesh: trimesh.Trimesh, settings: Decomposition, progress: bool = False, label: str = "mesh"
) -> DecompositionResult:
    return decompose(mesh, settings, progress=progress, label=label)
