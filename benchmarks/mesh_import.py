"""First import of a user mesh: time, parts, and how faithful the parts are.

    python benchmarks/mesh_import.py [--settings default] [--meshes all] [--out DIR]
        [--timeout 600] [--json]

Six meshes of 2-4 k faces made here (seeded, no downloads), like the ones users bring:
scans (bumpy, noisy, one missing its turntable side, one with scattered holes) and CAD
exports (a bracket and a mug made of overlapping closed bodies, a finely tessellated
bottle). Each is imported by :func:`sadem.sim.objects.from_mesh` in a fresh process
on an empty cache (a first import), capped at ``--timeout`` seconds; ``--settings``
names a row of ``SETTINGS`` (``before``: CoACD's own search settings with no hull
route and no budget, what the import did before the budget existed).

Faithfulness of the parts, against the mesh:

* ``out p95/max``: distances (mm) from the surface of the parts' union (points of each
  part's surface more than 0.2 mm outside every other part) to the mesh's surface: material the
  simulation has where the object has none (a filled cavity, a bridged handle);
* ``in p95/max``: distances (mm) from the mesh's surface to the union (zero where a
  part covers it): material the object has and the simulation lacks;
* ``contact``: a MuJoCo fingertip (an 8 mm sphere) put against the mesh at 1500 points,
  and MuJoCo's distance from it to the parts (:func:`contact`): p95 of its size, and at
  worst how much earlier (parts where the object has none) and later (parts missing)
  it would meet them.

The parts (as cached, in the mesh's frame) are written to ``DIR/<settings>/<mesh>.npz``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import trimesh

from sadem.sim.decompose import Decomposition, signed_hull_distance, surface_distance

SETTINGS: dict[str, Decomposition] = {
    "default": Decomposition(),
    "before": Decomposition(
        threshold=0.05,
        mcts_iterations=150,
        mcts_max_depth=3,
        mcts_nodes=20,
        resolution=2000,
        preprocess_resolution=50,
        convex_tolerance=0.0,
        time_budget_s=math.inf,
    ),
    # The defaults but twice the parts: a mug's cavity and an open scan need more.
    "parts16": Decomposition(max_convex_hulls=16),
}

SIZE = 0.15  # metres, the largest side after import


def _bumpy_sphere(
    count: list[int], radii: tuple[float, float, float], bumps: list, noise: float, rng
) -> trimesh.Trimesh:
    """A UV sphere with Gaussian bumps (amplitude, direction, width) and radial noise."""
    mesh = trimesh.creation.uv_sphere(radius=1.0, count=count)
    u = mesh.vertices / np.linalg.norm(mesh.vertices, axis=1, keepdims=True)
    r = np.ones(len(u))
    for amp, centre, width in bumps:
        c = np.asarray(centre, float) / np.linalg.norm(centre)
        r += amp * np.exp(-(1 - u @ c) / width)
    r *= 1 + noise * rng.standard_normal(len(u))
    mesh.vertices = u * r[:, None] * np.asarray(radii)
    return mesh


def make_meshes() -> dict[str, trimesh.Trimesh]:
    """The benchmark's meshes (seeded: the same every run)."""
    rng = np.random.default_rng(0)
    out = {}
    out["bunny_scan"] = _bumpy_sphere(
        [27, 30],
        (0.06, 0.045, 0.045),
        [
            (1.0, (0.3, 0.4, 1), 0.02),
            (1.0, (-0.2, 0.4, 1), 0.02),
            (0.5, (1, 0, 0.2), 0.05),
            (-0.2, (0.1, -1, 0.2), 0.1),
        ],
        0.004,
        rng,
    )
    scan = _bumpy_sphere(
        [34, 28],
        (0.05, 0.04, 0.06),
        [(0.5, (1, 0, 0.3), 0.04), (0.45, (-1, 0.2, 0.3), 0.04), (-0.2, (0, 1, 0), 0.08)],
        0.004,
        rng,
    )
    z = scan.triangles_center[:, 2]
    scan.update_faces(z > z.min() + 0.008)  # the turntable side is missing
    scan.remove_unreferenced_vertices()
    out["open_scan"] = scan
    soap = trimesh.creation.uv_sphere(radius=1.0, count=[40, 26])
    u = soap.vertices
    soap.vertices = np.sign(u) * np.abs(u) ** 0.4 * np.array([0.075, 0.04, 0.03])
    soap.vertices *= 1 + 0.002 * rng.standard_normal((len(u), 1))
    keep = np.ones(len(soap.faces), bool)
    keep[rng.choice(len(keep), 12, replace=False)] = False  # scattered holes
    soap.update_faces(keep)
    soap.remove_unreferenced_vertices()
    out["soap_scan"] = soap
    plate = trimesh.creation.box(extents=[0.12, 0.05, 0.012])
    wall = trimesh.creation.box(extents=[0.012, 0.05, 0.08])
    wall.apply_translation([0.054, 0, 0.034])
    gusset = trimesh.creation.box(extents=[0.03, 0.012, 0.03])
    gusset.apply_translation([0.035, 0, 0.02])
    bracket = trimesh.util.concatenate([plate, wall, gusset])
    out["bracket_cad"] = trimesh.Trimesh(
        *trimesh.remesh.subdivide_to_size(bracket.vertices, bracket.faces, max_edge=0.009)
    )
    profile = [[0, 0], [0.04, 0], [0.042, 0.004], [0.042, 0.1], [0.037, 0.1], [0.037, 0.008]]
    cup = trimesh.creation.revolve(np.array(profile + [[0, 0.008]]), sections=72)
    handle = trimesh.creation.torus(
        major_radius=0.028, minor_radius=0.007, major_sections=48, minor_sections=16
    )
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    handle.apply_translation([0.058, 0, 0.05])
    out["mug_cad"] = trimesh.util.concatenate([cup, handle])
    bottle_profile = [[0, 0], [0.035, 0], [0.036, 0.003], [0.036, 0.12], [0.03, 0.15]]
    bottle_profile += [[0.014, 0.165], [0.013, 0.19], [0.015, 0.192], [0.015, 0.2], [0, 0.2]]
    bottle = trimesh.creation.revolve(np.array(bottle_profile), sections=96)
    out["bottle_cad"] = trimesh.Trimesh(
        *trimesh.remesh.subdivide_to_size(bottle.vertices, bottle.faces, max_edge=0.03)
    )
    return out


_IMPORT = """
import json, sys, time
import numpy as np
from sadem.sim.decompose import Decomposition
from sadem.sim.objects import from_mesh
settings = Decomposition(**json.loads(sys.argv[2]))
start = time.perf_counter()
obj = from_mesh(sys.argv[1], size={size}, decomposition=settings, progress=False)
print(json.dumps({{"seconds": time.perf_counter() - start}}))
"""


def import_once(
    path: Path, settings: Decomposition, cache: Path, timeout: float
) -> tuple[float | None, list[np.ndarray] | None]:
    """Seconds of a first import in a fresh process and the parts it cached (in the
    mesh's frame, before centring; None for a mesh convex as it is), or ``(None,
    None)`` past ``timeout``."""
    env = {**os.environ, "SADEM_CACHE": str(cache), "OMP_NUM_THREADS": "1"}
    command = [sys.executable, "-c", _IMPORT.format(size=SIZE), str(path)]
    try:
        done = subprocess.run(
            [*command, json.dumps(settings.cache_key())],
            env=env,
            check=True,
            timeout=timeout,
            capture_output=True,
            text=True,
        )
    except subprocess.TimeoutExpired:
        return None, None
    seconds = float(json.loads(done.stdout.strip().splitlines()[-1])["seconds"])
    cached = sorted((cache / "meshes").glob("*.npz"))
    return seconds, load_parts(cached[0]) if cached else None


def load_parts(path: Path) -> list[np.ndarray]:
    with np.load(path) as data:
        keys = sorted((k for k in data.files if k.startswith("part_")), key=lambda k: int(k[5:]))
        return [data[k] for k in keys]


def faithfulness(mesh: trimesh.Trimesh, parts: list[np.ndarray], n: int = 20000) -> dict:
    """Surface distances (mm) between the mesh and the union of the parts' hulls."""
    hulls = [trimesh.Trimesh(vertices=p).convex_hull for p in parts]
    union = []
    for i, h in enumerate(hulls):
        count = max(200, int(n * h.area / sum(x.area for x in hulls)))
        pts, _ = trimesh.sample.sample_surface(h, count, seed=i)
        others = [signed_hull_distance(pts, o) for j, o in enumerate(hulls) if j != i]
        if others:
            # On or inside another part (a cut face two parts share): not the union's
            # surface. The margin, 0.2 mm, absorbs the rounding of the shared cut plane.
            pts = pts[np.min(others, axis=0) > 2e-4]
        union.append(pts)
    out = surface_distance(np.concatenate(union), mesh) * 1e3
    pts, _ = trimesh.sample.sample_surface(mesh, n, seed=0)
    depth = np.min([signed_hull_distance(pts, h) for h in hulls], axis=0)
    inner = np.maximum(depth, 0.0) * 1e3
    return {
        "out_p95_mm": float(np.percentile(out, 95)),
        "out_max_mm": float(out.max()),
        "in_p95_mm": float(np.percentile(inner, 95)),
        "in_max_mm": float(inner.max()),
    }


def contact(
    mesh: trimesh.Trimesh, parts: list[np.ndarray], radius: float = 0.008, n: int = 1500
) -> dict:
    """What a fingertip meets in MuJoCo where it would just touch the real object.

    A sphere of ``radius`` (a fingertip's pad, 8 mm) is put against the mesh at ``n``
    seeded surface points, along the outward normal, keeping the placements where it
    touches the mesh there and nowhere else (inside a narrow cavity it cannot). MuJoCo's
    own distance between the sphere and the parts (``mj_geomDistance``: the convex
    collision the simulation runs) is then 0 for a faithful object, < 0 where the parts
    have material the object lacks (the sphere would be pushed off early), > 0 where they
    lack material (it would go deeper). Distances in mm.
    """
    import mujoco

    pts, faces = trimesh.sample.sample_surface(mesh, n, seed=1)
    centres = pts + radius * mesh.face_normals[faces]
    # 1 % of the radius: the sample's own face is at exactly ``radius``, others not nearer.
    centres = centres[surface_distance(centres, mesh) > 0.99 * radius]
    spec = mujoco.MjSpec()
    for i, p in enumerate(parts):
        spec.add_mesh(name=f"part_{i}", uservert=np.asarray(p, dtype=np.float64).ravel().tolist())
        spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"part_{i}")
    probe = spec.worldbody.add_body(name="probe", mocap=True)
    probe.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[radius, 0, 0])
    model = spec.compile()
    data = mujoco.MjData(model)
    sphere = model.ngeom - 1
    reach = 0.05  # m: farther gaps are reported as 50 mm
    fromto = np.zeros(6)
    gaps = np.empty(len(centres))
    for k, c in enumerate(centres):
        data.mocap_pos[0] = c
        mujoco.mj_kinematics(model, data)
        gaps[k] = min(
            mujoco.mj_geomDistance(model, data, g, sphere, reach, fromto) for g in range(sphere)
        )
    gaps *= 1e3
    return {
        "contact_p95_mm": float(np.percentile(np.abs(gaps), 95)),
        "contact_early_mm": float(max(-gaps.min(), 0.0)),
        "contact_late_mm": float(max(gaps.max(), 0.0)),
        "contact_probes": len(gaps),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--settings", default="default", choices=sorted(SETTINGS))
    parser.add_argument("--meshes", default="all", help="comma-separated names, or all")
    parser.add_argument("--out", type=Path, default=Path("/tmp/sadem-mesh-import"))
    parser.add_argument("--timeout", type=float, default=600.0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()

    meshes = make_meshes()
    names = list(meshes) if args.meshes == "all" else args.meshes.split(",")
    unknown = [n for n in names if n not in meshes]
    if unknown:
        parser.error(f"unknown meshes {unknown}; known: {', '.join(meshes)}")
    settings = SETTINGS[args.settings]
    out_dir = args.out / args.settings
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = []
    for name in names:
        path = args.out / "meshes" / f"{name}.stl"
        path.parent.mkdir(parents=True, exist_ok=True)
        meshes[name].export(path)
        cache = args.out / "cache" / f"{args.settings}-{name}-{time.time_ns()}"
        seconds, parts = import_once(path, settings, cache, args.timeout)
        loaded = trimesh.load(path, force="mesh")
        mesh = loaded.apply_scale(SIZE / float(np.ptp(loaded.vertices, axis=0).max()))
        row: dict = {
            "mesh": name,
            "faces": len(mesh.faces),
            "watertight": bool(mesh.is_watertight),
            "seconds": seconds,
        }
        if seconds is not None:
            parts = parts if parts is not None else [np.asarray(mesh.convex_hull.vertices)]
            np.savez(out_dir / f"{name}.npz", **{f"part_{i}": p for i, p in enumerate(parts)})
            row["parts"] = len(parts)
            row.update(faithfulness(mesh, parts))
            row.update(contact(mesh, parts))
        rows.append(row)
        if not args.json:
            print(_format(row), flush=True)
    if args.json:
        print(json.dumps(rows, indent=1))


def _format(row: dict) -> str:
    took = "> timeout" if row["seconds"] is None else f"{row['seconds']:.1f} s"
    text = f"{row['mesh']:12s} {row['faces']:5d} faces  {took:>9s}"
    if "parts" in row:
        text += (
            f"  {row['parts']} parts  out p95/max {row['out_p95_mm']:.1f}/{row['out_max_mm']:.1f}"
            f" mm  in p95/max {row['in_p95_mm']:.1f}/{row['in_max_mm']:.1f} mm"
        )
        text += (
            f"  contact p95 {row['contact_p95_mm']:.1f} mm, early <= {row['contact_early_mm']:.1f}"
            f" mm, late <= {row['contact_late_mm']:.1f} mm"
        )
    return text


if __name__ == "__main__":
    main()
