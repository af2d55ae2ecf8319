"""The soft models in the scene: which contacts turn compliant, and that the default
(torque) model compiles the same world as before."""

import mujoco
import numpy as np
import pytest

from sadem.sim.objects import get_object
from sadem.sim.scene import RIGID_SOLIMP, RIGID_SOLREF, Scene, SceneConfig, sample_layout
from sadem.sim.stiffness import SOFT_MODELS, contact_solimp, contact_solref


def test_an_unknown_soft_model_is_refused_by_name():
    with pytest.raises(ValueError, match="unknown soft model 'foam'"):
        SceneConfig(soft_model="foam")


@pytest.mark.parametrize("model", SOFT_MODELS)
def test_each_soft_model_says_which_mechanisms_it_uses(model):
    cfg = SceneConfig(soft_model=model)
    assert cfg.soft_torque == (model in ("torque", "both"))
    assert cfg.soft_contacts == (model in ("contact", "both"))


def test_the_torque_model_has_no_explicit_pairs_and_ignores_compliance():
    scene = Scene(get_object("box"), SceneConfig(soft_model="torque"))
    assert scene.model.npair == 0
    scene.set_compliance(40.0)  # a no-op: the torque model's physics stays as it was
    assert scene.model.npair == 0


def test_compliant_contacts_pair_every_part_with_fingers_and_panels_only():
    obj = get_object("spool")  # three parts
    scene = Scene(obj, SceneConfig(soft_model="contact"))
    m = scene.model
    assert m.npair == 6 * len(obj.parts)
    others = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in m.pair_geom1}
    assert others == {"finger", "palm", *(f"panel_{i}" for i in range(4))}
    assert set(m.geom_bodyid[m.pair_geom2]) == {scene.object_body}
    # Built rigid; the panels keep their friction and condim 4, the fingers theirs.
    np.testing.assert_allclose(m.pair_solref, np.tile(RIGID_SOLREF, (m.npair, 1)))
    panel = m.pair_geom1 == scene.panel_geoms[0]
    assert (m.pair_dim[panel] == 4).all()
    assert m.pair_friction[panel][0, 0] == pytest.approx(scene.cfg.panel_friction)


def test_set_compliance_writes_mass_normalized_springs_and_resets_to_rigid():
    scene = Scene(get_object("box"), SceneConfig(soft_model="both"))
    m = scene.model
    scene.set_physics(mass=0.4, floor_friction=0.8)
    scene.set_compliance(100.0)
    panel = m.pair_geom1 == scene.panel_geoms[0]
    # A panel is static: the inverse weight is the object's alone, 1 / mass.
    expected = contact_solref(100.0, float(m.body_invweight0[scene.object_body, 0]))
    np.testing.assert_allclose(m.pair_solref[panel][0], expected)
    assert m.body_invweight0[scene.object_body, 0] == pytest.approx(1 / 0.4, rel=1e-6)
    np.testing.assert_allclose(m.pair_solimp, np.tile(contact_solimp(), (m.npair, 1)))
    # The finger's pairs also count the gripper's inverse weight: softer in solref terms.
    finger = m.pair_geom1 == mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "finger")
    assert m.pair_solref[finger][0, 0] < m.pair_solref[panel][0, 0]
    scene.set_compliance(np.inf)
    np.testing.assert_allclose(m.pair_solref, np.tile(RIGID_SOLREF, (m.npair, 1)))
    np.testing.assert_allclose(m.pair_solimp, np.tile(RIGID_SOLIMP, (m.npair, 1)))


@pytest.mark.parametrize("k_s", [0.0, -5.0, float("nan")])
def test_set_compliance_refuses_a_bad_stiffness_by_value(k_s):
    scene = Scene(get_object("box"), SceneConfig(soft_model="contact"))
    with pytest.raises(ValueError, match=f"got {k_s}"):
        scene.set_compliance(k_s)


def _panel_contacts(soft_model: str, pos: list[float]) -> list[int]:
    """Contacts of each panel with the upright box (16 x 7 x 9 cm) placed at ``pos``."""
    scene = Scene(get_object("box"), SceneConfig(soft_model=soft_model))
    scene.set_layout(sample_layout(np.random.default_rng(0), "fixed", scene.cfg))
    scene.set_object_pose(np.array(pos), np.array([1.0, 0.0, 0.0, 0.0]))
    scene.park_gripper()
    mujoco.mj_forward(scene.model, scene.data)
    geoms = scene.data.contact.geom[: scene.data.ncon]
    return [int((geoms == g).any(axis=1).sum()) for g in scene.panel_geoms]


TOUCHING = {
    "+x": [0.24 - 0.078, 0.0, 0.046],
    "-x": [-0.24 + 0.078, 0.1, 0.046],
    "+y": [0.0, 0.24 - 0.033, 0.046],
    "-y": [0.1, -0.24 + 0.033, 0.046],
}
"""Poses of the box pressed 2 mm into each panel, away from the bin's centre lines."""


def test_an_explicit_pair_replaces_the_dynamic_contact_of_its_geoms():
    # Each panel's contacts appear once, from its pair, not twice.
    for side, pos in TOUCHING.items():
        compliant = _panel_contacts("contact", pos)
        assert compliant == _panel_contacts("torque", pos), side
        assert sum(compliant) > 0, side


def test_dynamic_contacts_see_every_panel_after_set_layout_alone():
    # set_layout must rebuild the world body's midphase tree itself (mj_setConst): with
    # the compiled one, only the +x panel stopped anything until set_physics ran.
    for side, pos in TOUCHING.items():
        assert sum(_panel_contacts("torque", pos)) > 0, side
