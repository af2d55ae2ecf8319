"""Rerun recordings of episodes (the ``viz`` extra), read back from the file."""

import sys

import gymnasium as gym
import numpy as np
import pytest

import sadem  # noqa: F401  (registers the envs)
from sadem.cli import main
from sadem.evaluation.rerun_log import ENTITIES, INSTALL_HINT, push_path, score_colors
from sadem.policies import ScriptedPolicy


def rows_by_entity(path):
    rerun_chunk = pytest.importorskip("rerun.chunk")
    rows = {}
    for chunk in rerun_chunk.RrdReader(path).stream():
        name = str(chunk.entity_path)
        rows[name] = rows.get(name, 0) + chunk.num_rows
    return rows


def test_a_recording_holds_every_entity_of_every_step(tmp_path):
    pytest.importorskip("rerun")
    from sadem.evaluation.rerun_log import RerunLog

    env = gym.make("sadem/Manipulate-v0", objects="single", layout="fixed")
    log = RerunLog(tmp_path / "episodes")
    try:
        results = [log.record(env, ScriptedPolicy(), 2_000_000 + i, i) for i in range(2)]
    finally:
        log.close()
        env.close()
    assert log.path == tmp_path / "episodes.rrd"
    rows = rows_by_entity(log.path)
    for i, result in enumerate(results):
        for entity in ENTITIES:
            expected = result.steps + 1 if entity == "caption" else result.steps
            assert rows[f"/episode_{i}/{entity}"] == expected, (i, entity)


def test_eval_low_writes_the_recording_it_names(tmp_path, capsys):
    pytest.importorskip("rerun")
    path = tmp_path / "low.rrd"
    code = main(
        [
            "eval",
            "low",
            "--baseline",
            "scripted",
            "--episodes",
            "2",
            "--video-episodes",
            "1",
            "--seed",
            "2000000",
            "--rerun",
            str(path),
        ]
    )
    assert code == 0 and f"recording: {path}" in capsys.readouterr().out
    assert {"/episode_0/object", "/episode_0/push"} <= set(rows_by_entity(path))
    assert not any(name.startswith("/episode_1") for name in rows_by_entity(path))


def test_without_the_extra_the_flag_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "rerun", None)
    code = main(
        [
            "eval",
            "low",
            "--baseline",
            "scripted",
            "--episodes",
            "1",
            "--rerun",
            str(tmp_path / "x.rrd"),
        ]
    )
    assert code != 0
    assert INSTALL_HINT in capsys.readouterr().err


def test_scores_become_colours_and_the_path_follows_the_primitive():
    colors = score_colors(np.array([0.0, 1.0, 0.5]), 3)
    assert colors.dtype == np.uint8 and colors.shape == (3, 3)
    assert not np.array_equal(colors[0], colors[1])
    assert (score_colors(None, 4) == 160).all()
    with pytest.raises(ValueError, match="3 finite values"):
        score_colors(np.array([0.0, np.nan, 1.0]), 3)
    path = push_path(np.zeros(3), np.array([1.0, 0, 0]), np.array([-2.0, 0, 0]))
    np.testing.assert_allclose(path[0], [0.03, 0, 0])
    np.testing.assert_allclose(path[-1], [-0.06, 0, 0])
