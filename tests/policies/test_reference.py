"""The reference policies of ``sadem eval low --baseline`` on the MuJoCo env."""

import json

import numpy as np
import pytest

from sadem.cli import main
from sadem.policies import Policy, RandomPolicy, ScriptedPolicy, reference_policy


def test_reference_policies_return_valid_actions():
    import gymnasium as gym

    env = gym.make("sadem/Manipulate-v0", n_object_points=64, n_env_points=64)
    obs, _ = env.reset(seed=0)
    for policy in (RandomPolicy(0), ScriptedPolicy(), ScriptedPolicy("flip")):
        assert isinstance(policy, Policy)
        action = policy.act(obs)
        assert action.shape == (4,)
        assert 0 <= action[0] <= 63
        assert np.linalg.norm(action[1:]) == pytest.approx(1.0, abs=1e-5)
    np.testing.assert_array_equal(RandomPolicy(3).act(obs), RandomPolicy(3).act(obs))
    np.testing.assert_array_equal(ScriptedPolicy().act(obs), ScriptedPolicy().act(obs))
    env.close()


def test_reference_policy_names_are_checked():
    assert isinstance(reference_policy("scripted"), ScriptedPolicy)
    with pytest.raises(ValueError, match="unknown reference policy 'greedy'"):
        reference_policy("greedy")
    with pytest.raises(ValueError, match="unknown strategy 'push'"):
        ScriptedPolicy("push")


def test_eval_low_baseline_cli(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["eval", "low", "--baseline", "scripted", "--episodes", "2", "--json"]) == 0
    assert list(tmp_path.iterdir()) == []  # nothing written unasked
    out = tmp_path / "out" / "eval.json"
    argv = ["eval", "low", "--baseline", "scripted", "--episodes", "2", "--json", "--out", str(out)]
    assert main(argv) == 0
    printed = json.loads(capsys.readouterr().out.splitlines()[-1])
    assert printed["episodes"] == 2 and printed["policy"] == "scripted"
    records = json.loads(out.read_text())["records"]
    assert len(records) == 2
    # The split rates are those of the records they name.
    for key, field in (("poke", "action_type"), ("flip", "action_type"), ("rigid", "stiffness")):
        rows = [r["success"] for r in records if r[field] == key]
        expected = sum(rows) / len(rows) if rows else None
        assert printed[f"success_rate_{key}"] == expected
    assert printed["out_of_bounds"] == sum(r["out_of_bounds"] for r in records)
    assert printed["upright_rate"] == sum(r["upright"] for r in records) / 2
    # A success is upright by definition.
    assert all(r["upright"] for r in records if r["success"])


def test_shipped_checkpoint_is_chosen_by_object_set(tmp_path, monkeypatch):
    from sadem.agents import checkpoint as commands

    monkeypatch.setattr(commands, "SHIPPED_CHECKPOINTS", tmp_path)
    (tmp_path / "low_single.zip").touch()
    assert commands.shipped_low_level() == tmp_path / "low_single.zip"
    assert commands.shipped_low_level("cuboid") == tmp_path / "low_single.zip"
    (tmp_path / "low_cuboid.zip").touch()
    assert commands.shipped_low_level("cuboid") == tmp_path / "low_cuboid.zip"
    # Only set names pick a file; an object's name or a path falls back to the single agent.
    (tmp_path / "low_box.zip").touch()
    assert commands.shipped_low_level("box") == tmp_path / "low_single.zip"
    assert commands.shipped_low_level("../low_cuboid") == tmp_path / "low_single.zip"


def test_a_trained_policy_refuses_an_observation_with_nan():
    import gymnasium as gym

    from sadem.agents.config import get_preset, make_model
    from sadem.envs.decide import NormalizedDecisions
    from sadem.policies.checkpoint import CheckpointPolicy

    env = NormalizedDecisions(gym.make("sadem/Decide-v0", n_env_points=32, n_grasp_points=16))
    model = make_model(get_preset("high-cpu", buffer_size=100), env, seed=0)
    obs, _ = env.reset(seed=0)
    policy = CheckpointPolicy(model)
    assert policy.act(obs).shape == (5,)
    obs["contact_clouds"][1, 3, 2] = np.nan
    with pytest.raises(
        ValueError, match=r"'contact_clouds' has a non-finite value at index \[1, 3, 2\]"
    ):
        policy.act(obs)
    env.close()


def test_the_default_scripted_reference_reaches_flip_targets_more_often_than_the_panel_flip():
    """The reason ``ScriptedPolicy()`` pokes toward a flip's target too."""
    import gymnasium as gym

    from sadem.evaluation.rollout import run_episode

    env = gym.make("sadem/Manipulate-v0", n_object_points=64, n_env_points=64)
    options = {"stiffness": "rigid", "action_type": "flip"}
    seeds = range(1_000_000, 1_000_024)
    wins = {
        strategy: sum(
            bool(run_episode(env, ScriptedPolicy(strategy), s, options).info["is_success"])
            for s in seeds
        )
        for strategy in ("poke", "flip")
    }
    env.close()
    assert wins["flip"] > 0, "the panel flip must stand some boxes up"
    assert wins["poke"] > wins["flip"]


def test_an_upside_down_object_tips_over_its_long_side_toward_its_target():
    from sadem.policies.scripted import _tip_axis

    x, y = np.meshgrid(np.linspace(-0.08, 0.08, 9), np.linspace(-0.045, 0.045, 5))
    points = np.c_[x.ravel(), y.ravel(), np.full(x.size, 0.07)]
    shift = np.array([0.03, 0.01, 0.0])
    for noise in ([1e-6, -1e-6], [-2e-4, 3e-4], [3e-4, 2e-4]):
        z_axis = np.r_[noise, -1.0] / np.linalg.norm(np.r_[noise, -1.0])
        np.testing.assert_allclose(_tip_axis(z_axis, points, shift), [0.0, -1.0, 0.0], atol=1e-9)
    tilted = np.array([0.6, 0.0, -0.8])  # not upside down: the z axis's own direction
    np.testing.assert_allclose(_tip_axis(tilted, points, shift), [1.0, 0.0, 0.0])


def test_the_poke_presses_within_its_band_of_the_face_top():
    import gymnasium as gym

    from sadem.policies.scripted import _pose_error, _tip_axis

    env = gym.make("sadem/Manipulate-v0", n_object_points=128, n_env_points=64)
    chosen = {}
    try:
        for seed in range(4):
            obs, _ = env.reset(seed=seed)
            z_axis, _, shift, _ = _pose_error(obs)
            points = obs["object_points"]
            u = _tip_axis(z_axis, points.astype(np.float64), shift)
            face = obs["object_normals"] @ u > 0.8
            top = points[face, 2].max()
            for band in (0.002, 0.03):
                i = int(ScriptedPolicy(poke_band=band).act(obs)[0])
                assert face[i] and points[i, 2] > top - band - 1e-6, (seed, band)
                chosen[seed, band] = i
    finally:
        env.close()
    assert any(chosen[s, 0.002] != chosen[s, 0.03] for s in range(4))
    assert ScriptedPolicy().poke_band == pytest.approx(0.006)
    with pytest.raises(ValueError, match="poke_band must be in .* got 0.0"):
        ScriptedPolicy(poke_band=0.0)


def test_eval_low_baseline_meets_the_shipped_agents_scenes(tmp_path, capsys, monkeypatch):
    from sadem.agents import checkpoint as commands

    shipped = commands.shipped_low_level("single")
    trained_on = commands.read_meta(shipped).trained_on
    argv = ["eval", "low", "--baseline", "random", "--episodes", "1", "--json"]
    assert main(argv) == 0
    printed = json.loads(capsys.readouterr().out.splitlines()[-1])
    assert {k: printed[k] for k in trained_on} == trained_on
    assert main([*argv, "--layout", "random"]) == 0
    assert json.loads(capsys.readouterr().out.splitlines()[-1])["layout"] == "random"
    # Where no agent ships, the baseline takes the training defaults.
    monkeypatch.setattr(commands, "SHIPPED_CHECKPOINTS", tmp_path)
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out.splitlines()[-1])["layout"] == "random"
