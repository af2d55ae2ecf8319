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
