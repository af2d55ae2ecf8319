"""``ManipulateEnv(soft_model=...)``: the argument reaches the scene, and the episode draw
writes a soft object's compliance into it."""

import gymnasium as gym
import numpy as np
import pytest

import sadem  # noqa: F401  (registers the envs)
from sadem.envs.episode import Randomization
from sadem.sim.scene import RIGID_SOLREF, SceneConfig


def make(**kwargs):
    return gym.make("sadem/Manipulate-v0", n_object_points=64, n_env_points=64, **kwargs).unwrapped


def test_the_default_is_the_contact_model_and_the_torque_model_has_no_contact_pairs():
    assert make().scene_cfg.soft_model == "contact"
    env = make(soft_model="torque")
    assert env.scene_cfg.soft_model == "torque"
    env.reset(seed=0, options={"stiffness": "soft"})
    assert env._scene.model.npair == 0


def test_gym_make_passes_the_soft_model_and_resets_write_the_compliance():
    env = make(soft_model="contact", randomization=Randomization(size_scales=(1.0,)))
    assert env.scene_cfg.soft_model == "contact"
    _, info = env.reset(seed=0, options={"stiffness": "soft", "k_s": 80.0})
    model = env._scene.model
    assert info["k_s"] == 80.0 and model.npair > 0
    assert (model.pair_solref[:, 0] < 0).all()  # direct (spring) solref
    env.reset(seed=1, options={"stiffness": "rigid"})
    assert env._scene.model is model  # one size: the soft episode's scene, made rigid
    np.testing.assert_allclose(model.pair_solref, np.tile(RIGID_SOLREF, (model.npair, 1)))
    obs, *_ = env.step(np.r_[0.0, 0.0, 0.0, -1.0])
    assert env.observation_space.contains(obs)


def test_a_scene_config_with_the_same_model_is_accepted():
    env = make(soft_model="both", scene=SceneConfig(soft_model="both"))
    assert env.scene_cfg.soft_model == "both"


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"soft_model": "foam"}, "unknown soft model 'foam'"),
        (
            {"scene": SceneConfig(soft_model="torque")},
            "soft_model='contact' but scene.soft_model='torque'",
        ),
    ],
)
def test_bad_soft_models_are_refused_by_value(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make(**kwargs)
