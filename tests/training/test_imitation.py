"""Imitation: the selection term, a run directory, and its command line."""

import json
from dataclasses import replace

import numpy as np
import pytest
import torch

import sadem  # noqa: F401  (registers the envs)
from sadem.agents.checkpoint import load_low_level
from sadem.agents.config import get_preset, make_model
from sadem.cli import main
from sadem.envs.manipulate import HINT
from sadem.policies.scripted import scripted_hint
from sadem.training.demonstrations import (
    DemonstrationConfig,
    Demonstrations,
    Transitions,
    build_demonstrations,
    with_hints,
)
from sadem.training.imitation import ImitationConfig, agreement, differs_from_scripted, imitate
from sadem.training.loop import demonstration_buffer
from sadem.training.run import RunConfig, make_vec

CPU = get_preset("cpu")
SCRIPTED = DemonstrationConfig(
    n_object_points=CPU.n_object_points, n_env_points=CPU.n_env_points, episodes=4, keep="all"
)


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    path = tmp_path_factory.mktemp("demos") / "scripted.npz"
    build_demonstrations(path, SCRIPTED, progress=False)
    return path


def test_the_selection_term_makes_the_demonstrated_points_greedy(demos):
    env = make_vec(RunConfig(preset="cpu"), CPU, seed=0)
    model = make_model(CPU, env, seed=0)
    buffer = demonstration_buffer(model, [demos], RunConfig(), CPU)
    samples = buffer._get_samples(np.arange(16))
    obs = model.policy.batch(samples.observations, samples.geometry)
    before = agreement(model, samples)
    loss_before = model.selection_loss(obs, samples, 16).item()
    critic = torch.optim.Adam(model.critic.parameters(), lr=3e-3)
    actor = torch.optim.Adam(model.actor.parameters(), lr=3e-3)
    for _ in range(600):  # the fixture: 4 scripted episodes, 16 of their states
        for optimizer, loss in (
            (critic, model.selection_loss(obs, samples, 16)),
            (actor, model.bc_loss(obs, samples.actions, 16)),
        ):
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
    after = agreement(model, samples)
    assert model.selection_loss(obs, samples, 16).item() < 0.25 * loss_before
    assert before["point_within_1cm"] + 0.5 < 0.75 <= after["point_within_1cm"]
    assert after["direction_cos"] > max(0.9, before["direction_cos"])
    env.close()


def test_an_imitation_run_writes_a_checkpoint_the_evaluation_takes(demos, tmp_path, capsys):
    run_dir = tmp_path / "imitate"
    main(
        [
            "train", "imitate", "--out", str(run_dir), "--demos", str(demos), str(demos),
            "--preset", "cpu", "--updates", "6", "--eval-every", "4", "--batch-size", "8",
            "--no-progress",
        ]
    )  # fmt: skip
    assert "greedy point lies within 1 cm" in capsys.readouterr().out
    rows = [json.loads(line) for line in (run_dir / "imitation.jsonl").read_text().splitlines()]
    assert [r["updates"] for r in rows] == [0, 4, 6]
    config = json.loads((run_dir / "config.json").read_text())
    assert config["imitation"]["updates"] == 6 and config["run"]["demos"] == [str(demos)] * 2
    assert config["transitions"]["updates"] + config["transitions"]["held_out"] > 8
    checkpoint = load_low_level(run_dir)
    assert checkpoint.meta.preset == "cpu" and checkpoint.model.num_timesteps == 0
    main(["eval", "low", "--checkpoint", str(run_dir), "--episodes", "1", "--json"])
    assert json.loads(capsys.readouterr().out)["episodes"] == 1

    with pytest.raises(ValueError, match="already holds a run"):
        imitate(RunConfig(preset="cpu", demos=str(demos)), run_dir, progress=False)


def test_imitation_refuses_what_it_cannot_train(demos, tmp_path):
    with pytest.raises(ValueError, match="needs demonstrations"):
        imitate(RunConfig(preset="cpu"), tmp_path / "a", progress=False)
    with pytest.raises(ValueError, match="fewer than a batch"):
        imitate(
            RunConfig(preset="cpu", demos=str(demos)),
            tmp_path / "b",
            ImitationConfig(batch_size=10_000),
            progress=False,
        )
    with pytest.raises(ValueError, match="updates must be positive, got 0"):
        ImitationConfig(updates=0)
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_the_corrections_are_the_actions_the_scripted_strategies_would_not_take(demos, tmp_path):
    env = make_vec(RunConfig(preset="cpu"), CPU, seed=0)
    model = make_model(CPU, env, seed=0)
    env.close()
    buffer = demonstration_buffer(model, [demos], RunConfig(), CPU)
    assert not differs_from_scripted(buffer).any()  # scripted demonstrations, float16 clouds
    buffer.actions[0, 0, 1:] = -buffer.actions[0, 0, 1:]  # the opposite push
    buffer.actions[1, 0, 0] = (buffer.actions[1, 0, 0] + 64) % 128  # another point
    assert differs_from_scripted(buffer).tolist()[:3] == [True, True, False]
    with pytest.raises(ValueError, match="no demonstrated action differs"):
        imitate(
            RunConfig(preset="cpu", demos=str(demos)),
            tmp_path / "c",
            ImitationConfig(correction_share=0.5, batch_size=8),
            progress=False,
        )
    with pytest.raises(ValueError, match="need 0 <= correction_share <= 1, got 2"):
        ImitationConfig(correction_share=2.0)


def test_with_the_scripted_hint_a_student_copies_the_strategies_in_a_few_updates(tmp_path):
    """The hint preset's student reaches the scripted labels in 120 updates, where the
    same networks without the hint are still far from them."""
    path = tmp_path / "stiffness.npz"
    build_demonstrations(
        path, replace(SCRIPTED, observe_stiffness=True, episodes=8), progress=False
    )
    demos = Transitions.concatenate([Demonstrations.load(path).demonstrated])
    hinted = with_hints(demos)
    assert HINT not in demos.obs and hinted.obs[HINT].shape == (len(demos), 128, 4)
    first = {k: v[0] for k, v in demos.obs.items()}
    np.testing.assert_array_equal(hinted.obs[HINT][0], scripted_hint(first))

    within = {}
    for preset in ("cpu-object-stiffness-hint", "cpu-object-stiffness"):
        imitate(
            RunConfig(preset=preset, demos=str(path)),
            tmp_path / preset,
            ImitationConfig(updates=120, batch_size=16, eval_every=120, held_out=0.3),
            progress=False,
        )
        config = json.loads((tmp_path / preset / "config.json").read_text())
        within[preset] = config["agreement"]["point_within_1cm"]
    assert within["cpu-object-stiffness-hint"] >= 0.9
    assert within["cpu-object-stiffness"] < within["cpu-object-stiffness-hint"] - 0.4
