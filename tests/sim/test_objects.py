import numpy as np
import pytest
import trimesh

from sadem.priors.grasp import GripperSpec, top_graspable
from sadem.priors.poses import stable_poses, upright_height
from sadem.sim.objects import CATALOG, OBJECT_SETS, from_mesh, get_object, resolve_objects


def test_catalog_groups_match_the_paper():
    assert len(CATALOG) == 20
    assert len(OBJECT_SETS["cuboid"]) == 6 and OBJECT_SETS["cuboid"][0] == "box"
    assert len(OBJECT_SETS["cylinder"]) == 6 and len(OBJECT_SETS["unseen"]) == 8
    assert OBJECT_SETS["single"] == ("box",)
    assert OBJECT_SETS["train"] == OBJECT_SETS["cuboid"] + OBJECT_SETS["cylinder"]
    assert any(len(CATALOG[n].parts) > 1 for n in OBJECT_SETS["unseen"])


@pytest.mark.parametrize("name", list(CATALOG))
def test_every_object_is_centred_and_graspable_upright(name):
    obj = CATALOG[name]
    meshes = [p.trimesh() for p in obj.parts]
    vol = np.array([m.volume for m in meshes])
    com = (np.array([m.center_mass for m in meshes]) * vol[:, None]).sum(0) / vol.sum()
    np.testing.assert_allclose(com, 0.0, atol=1e-6)
    assert 0.05 <= obj.mass <= 1.0
    assert top_graspable(obj.hull_vertices, GripperSpec())
    poses = stable_poses(obj)
    upright = np.flatnonzero(poses.rotations[:, 2, 2] > 0.99)
    assert len(upright) >= 1, "z-up must be a stable pose"
    assert poses.heights[upright[0]] == pytest.approx(upright_height(obj), abs=1e-3)
    assert len(poses.non_graspable()) >= 1


def test_unknown_names_give_clear_errors():
    with pytest.raises(ValueError, match="'teapot'"):
        get_object("teapot")
    with pytest.raises(ValueError, match="'teapot'"):
        resolve_objects(["box", "teapot"])
    with pytest.raises(ValueError, match="empty"):
        resolve_objects([])


def test_from_mesh_convex_stl(tmp_path):
    path = tmp_path / "brick.stl"
    trimesh.creation.box(extents=[200.0, 60.0, 100.0]).export(path)  # millimetres
    obj = from_mesh(path, name="brick", unit_scale=0.001, mass=0.4)
    assert obj.name == "brick" and obj.group == "user" and len(obj.parts) == 1
    np.testing.assert_allclose(np.ptp(obj.hull_vertices, axis=0), [0.2, 0.06, 0.1], atol=1e-9)


def test_from_mesh_non_convex_obj_is_decomposed(tmp_path):
    a = trimesh.creation.box(extents=[0.16, 0.04, 0.03])
    b = trimesh.creation.box(extents=[0.03, 0.04, 0.1])
    b.apply_translation([0.065, 0.0, 0.035])
    path = tmp_path / "ell.obj"
    trimesh.util.concatenate([a, b]).export(path)  # an L: two overlapping closed boxes
    obj = from_mesh(path, size=0.16)
    assert len(obj.parts) >= 2
    assert np.ptp(obj.hull_vertices, axis=0).max() == pytest.approx(0.16, rel=0.02)


def test_a_decomposition_is_cached_by_content_and_settings(tmp_path, monkeypatch, capsys):
    import sadem.sim.objects as objects

    monkeypatch.setenv("SADEM_CACHE", str(tmp_path / "cache"))
    a = trimesh.creation.box(extents=[0.16, 0.04, 0.03])
    b = trimesh.creation.box(extents=[0.03, 0.04, 0.1])
    b.apply_translation([0.065, 0.0, 0.035])
    path = tmp_path / "ell.obj"
    trimesh.util.concatenate([a, b]).export(path)
    first = from_mesh(path, size=0.16)
    assert "decomposing ell.obj" in capsys.readouterr().err
    runs = []
    real = objects._convex_decomposition
    monkeypatch.setattr(objects, "_convex_decomposition", lambda *a: runs.append(1) or real(*a))
    again = from_mesh(path, size=0.16)
    assert runs == [] and capsys.readouterr().err == ""
    pairs = zip(first.parts, again.parts, strict=True)
    assert all(np.array_equal(p.vertices, q.vertices) for p, q in pairs)
    # Other settings, another scale or other content: decomposed again.
    from_mesh(path, size=0.16, decomposition=objects.Decomposition(max_convex_hulls=3))
    from_mesh(path, size=0.2)
    assert len(runs) == 2
    with pytest.raises(ValueError, match="threshold must be in"):
        objects.Decomposition(threshold=0.0)


def test_from_mesh_bad_files_name_the_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.obj"):
        from_mesh(tmp_path / "nope.obj")
    empty = tmp_path / "empty.obj"
    empty.write_text("# nothing here\n")
    with pytest.raises(ValueError, match="empty.obj"):
        from_mesh(empty)
    garbage = tmp_path / "garbage.stl"
    garbage.write_bytes(b"\x00\x01not a mesh at all" * 3)
    with pytest.raises(ValueError, match="garbage.stl"):
        from_mesh(garbage)
    flat = tmp_path / "flat.obj"
    flat.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n")
    with pytest.raises(ValueError, match="flat.obj"):
        from_mesh(flat)
    with pytest.raises(ValueError, match="txt"):
        wrong = tmp_path / "mesh.txt"
        wrong.write_text("v 0 0 0\n")
        from_mesh(wrong)


@pytest.mark.parametrize(
    "name, order",
    [("box", 2), ("book", 2), ("hex_prism", 6), ("oct_prism", 8), ("tri_prism", 3)]
    + [("pent_prism", 5), ("l_bracket", 1), ("can", 72), ("bottle", 72)],
)
def test_turn_symmetries_about_z_are_found_from_the_shape(name, order):
    turns = get_object(name).yaw_symmetries
    assert len(turns) == order
    np.testing.assert_allclose(turns, 2 * np.pi * np.arange(order) / order)


def test_a_mesh_of_the_user_has_its_symmetries_too(tmp_path):
    path = tmp_path / "square.stl"
    trimesh.creation.box(extents=(0.1, 0.1, 0.05)).export(path)
    assert len(from_mesh(path, progress=False).yaw_symmetries) == 4


def _ell(tmp_path):
    """An L of two overlapping closed boxes, written as one OBJ: clearly not convex."""
    a = trimesh.creation.box(extents=[0.16, 0.04, 0.03])
    b = trimesh.creation.box(extents=[0.03, 0.04, 0.1])
    b.apply_translation([0.065, 0.0, 0.035])
    path = tmp_path / "ell.obj"
    trimesh.util.concatenate([a, b]).export(path)
    return path


def _holey_pebble(tmp_path):
    """A scan-like near-convex mesh: a noisy ellipsoid with a few faces missing."""
    mesh = trimesh.creation.icosphere(subdivisions=4)
    rng = np.random.default_rng(0)
    mesh.vertices = mesh.vertices * [0.07, 0.04, 0.03] * (1 + 0.002 * rng.random((1, 1)))
    mesh.vertices += 2e-4 * rng.standard_normal(mesh.vertices.shape)
    keep = np.ones(len(mesh.faces), dtype=bool)
    keep[rng.choice(len(keep), 8, replace=False)] = False
    mesh.update_faces(keep)
    path = tmp_path / "pebble.stl"
    mesh.export(path)
    return path


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("max_convex_hulls", 0),
        ("mcts_iterations", 2.5),
        ("mcts_max_depth", -1),
        ("mcts_nodes", True),
        ("resolution", 0),
        ("preprocess_resolution", 0),
        ("threshold", 1.5),
        ("convex_tolerance", -0.1),
        ("convex_tolerance", 0.5),
        ("time_budget_s", 0.0),
        ("time_budget_s", float("nan")),
    ],
)
def test_decomposition_settings_name_the_bad_value(field, value):
    from sadem.sim.decompose import Decomposition

    with pytest.raises(ValueError, match=rf"Decomposition\.{field} must .* got {value!r}"):
        Decomposition(**{field: value})


def test_a_near_convex_scan_takes_the_hull_without_coacd(tmp_path, monkeypatch, capsys):
    import sadem.sim.decompose as decompose

    monkeypatch.setenv("SADEM_CACHE", str(tmp_path / "cache"))
    path = _holey_pebble(tmp_path)
    assert not trimesh.load(path).is_watertight  # the old rule sent it to CoACD

    def no_coacd(*args):
        raise AssertionError("CoACD ran on a near-convex mesh")

    monkeypatch.setattr(decompose, "_run_coacd", no_coacd)
    obj = from_mesh(path, size=0.14, progress=False)
    assert len(obj.parts) == 1
    assert capsys.readouterr().err == ""  # progress=False: no bar, no messages
    np.testing.assert_allclose(np.ptp(obj.hull_vertices, axis=0), [0.14, 0.08, 0.06], rtol=0.02)


def test_a_clearly_non_convex_mesh_is_still_split(tmp_path):
    from sadem.sim.decompose import decompose

    mesh = trimesh.load(_ell(tmp_path), force="mesh")
    result = decompose(mesh, progress=False)
    assert result.route == "coacd" and len(result.hulls) >= 2
    assert result.hull_gap > 0.02  # the L's corner lies 6.5 cm inside its hull's face


def test_the_time_budget_stops_coacd_and_falls_back_to_the_hull(tmp_path, capsys):
    from sadem.sim.decompose import Decomposition, decompose

    mesh = trimesh.load(_ell(tmp_path), force="mesh")
    result = decompose(mesh, Decomposition(time_budget_s=0.05), progress=False)
    assert result.route == "hull-over-budget" and len(result.hulls) == 1
    assert "0.05 s budget" in capsys.readouterr().err


def _slotted_block(tmp_path):
    """A block with a 4 mm slot 5 cm deep: the hull's surface stays within 2 mm of the
    mesh's, but the slot's walls lie deep inside the hull."""
    left = trimesh.creation.box(extents=[0.048, 0.04, 0.06])
    left.apply_translation([-0.026, 0.0, 0.0])
    right = left.copy()
    right.apply_translation([0.052, 0.0, 0.0])
    base = trimesh.creation.box(extents=[0.1, 0.04, 0.01])
    base.apply_translation([0.0, 0.0, -0.025])
    path = tmp_path / "slotted.stl"
    trimesh.util.concatenate([left, right, base]).export(path)
    return path


def test_a_narrow_slot_is_not_filled_by_the_hull(tmp_path, monkeypatch):
    import sadem.sim.decompose as decompose

    mesh = trimesh.load(_slotted_block(tmp_path), force="mesh")
    hull = mesh.convex_hull
    over_slot = decompose.surface_distance(hull.sample(2000, seed=0), mesh).max()
    assert over_slot <= 0.0021  # the hull's surface: within half the slot's width
    assert decompose.hull_gap(mesh) > 0.019  # the slot's floor, 2 cm from the nearest face
    calls = []

    def two_parts(mesh, kwargs, deadline, bar, start):
        calls.append(kwargs)
        return [np.asarray(mesh.vertices)[:8], np.asarray(mesh.vertices)[8:16]]

    monkeypatch.setattr(decompose, "_run_coacd", two_parts)
    result = decompose.decompose(mesh, progress=False)
    assert result.route == "coacd" and len(result.hulls) == 2 and len(calls) == 1


def test_a_decomposition_past_its_share_of_the_budget_retries_coarse(tmp_path, monkeypatch):
    import sadem.sim.decompose as decompose

    mesh = trimesh.load(_ell(tmp_path), force="mesh")
    calls = []

    def first_too_slow(mesh, kwargs, deadline, bar, start):
        calls.append((kwargs, deadline - start))
        return None if len(calls) == 1 else [np.asarray(mesh.vertices)]

    monkeypatch.setattr(decompose, "_run_coacd", first_too_slow)
    settings = decompose.Decomposition(time_budget_s=40.0)
    result = decompose.decompose(mesh, settings, progress=False)
    assert result.route == "coacd-coarse"
    (first, first_s), (coarse, coarse_s) = calls
    assert first == settings.coacd_kwargs()
    assert {k: coarse[k] for k in decompose.COARSE} == decompose.COARSE
    assert first_s < coarse_s == pytest.approx(40.0)


def test_a_failing_coacd_says_why(tmp_path):
    from tqdm import tqdm

    from sadem.sim.decompose import _run_coacd

    mesh = trimesh.load(_ell(tmp_path), force="mesh")
    with tqdm(disable=True) as bar, pytest.raises(RuntimeError, match="no_such_setting"):
        _run_coacd(mesh, {"no_such_setting": 1}, float("inf"), bar, 0.0)


def test_the_import_shows_a_progress_bar(tmp_path, monkeypatch, capsys):
    import sadem.sim.decompose as decompose

    monkeypatch.setenv("SADEM_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(decompose, "_run_coacd", lambda mesh, *a: [np.asarray(mesh.vertices)])
    from_mesh(_ell(tmp_path), size=0.16)
    err = capsys.readouterr().err
    assert "sadem: ell.obj: convexity" in err and "s budget" in err
    assert "1 parts (coacd)" in err


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"size": 0.0}, "size must be .* got 0.0"),
        ({"size": float("nan")}, "size must be .* got nan"),
        ({"unit_scale": -1.0}, "unit_scale must be .* got -1.0"),
        ({"mass": 0.0}, "mass must be > 0, got 0.0"),
    ],
)
def test_from_mesh_bad_numbers_name_the_value(tmp_path, kwargs, message):
    path = tmp_path / "brick.stl"
    trimesh.creation.box(extents=[0.1, 0.05, 0.04]).export(path)
    with pytest.raises(ValueError, match=message):
        from_mesh(path, **kwargs)
    with pytest.raises(TypeError, match="decomposition must be .* got 8"):
        from_mesh(path, decomposition=8)


def test_every_decomposition_setting_is_in_the_cache_key(tmp_path, monkeypatch):
    import sadem.sim.objects as objects
    from sadem.sim.decompose import DecompositionResult

    monkeypatch.setenv("SADEM_CACHE", str(tmp_path / "cache"))
    path = _ell(tmp_path)
    runs = []

    def fake(mesh, settings, *args):
        runs.append(settings)
        return DecompositionResult([np.asarray(mesh.vertices)], "coacd", 0.1, 0.0)

    monkeypatch.setattr(objects, "_convex_decomposition", fake)
    default = objects.Decomposition()
    from_mesh(path, size=0.16, progress=False)
    from_mesh(path, size=0.16, decomposition=default, progress=False)
    assert len(runs) == 1
    # Each setting changed once: each decomposes again.
    changes = {
        "max_convex_hulls": default.max_convex_hulls + 1,
        "threshold": default.threshold / 2,
        "mcts_iterations": default.mcts_iterations + 1,
        "mcts_max_depth": default.mcts_max_depth + 1,
        "mcts_nodes": default.mcts_nodes + 1,
        "resolution": default.resolution + 1,
        "preprocess_resolution": default.preprocess_resolution + 1,
        "preprocess": "on",
        "convex_tolerance": default.convex_tolerance / 2,
        "time_budget_s": default.time_budget_s + 1,
    }
    assert set(changes) == set(objects.Decomposition.__dataclass_fields__)
    for field, value in changes.items():
        settings = objects.Decomposition(**{field: value})
        from_mesh(path, size=0.16, decomposition=settings, progress=False)
        assert runs[-1] == settings
    assert len(runs) == 1 + len(changes)


def test_a_mesh_path_resolves_as_an_object_and_a_missing_one_is_named(tmp_path):
    path = tmp_path / "brick.stl"
    trimesh.creation.box(extents=(0.12, 0.05, 0.07)).export(path)
    (spec,) = resolve_objects(str(path))
    assert spec.name == "brick"
    assert np.ptp(spec.hull_vertices, axis=0).max() == pytest.approx(0.15, rel=1e-6)
    assert [s.name for s in resolve_objects(["box", str(path)])] == ["box", "brick"]
    with pytest.raises(ValueError, match="no mesh file at .*missing.obj"):
        resolve_objects(str(tmp_path / "missing.obj"))
