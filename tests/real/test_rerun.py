"""``sadem real run --rerun FILE``: the real pipeline's episodes as a Rerun recording, read
back from the file."""

import json
import sys

import numpy as np
import pytest

try:
    import open3d  # noqa: F401
except ImportError as exc:  # the wheel, or the libusb-1.0 it links, is missing
    pytest.skip(f"open3d is not importable here: {exc}", allow_module_level=True)
pytest.importorskip("mink")

from sadem.cli import main
from sadem.evaluation.rerun_log import ENTITIES, INSTALL_HINT
from sadem.real.robot import TWIN_BASE


def _columns(path, column):
    """``{entity: [(step, value), ...]}`` of every chunk of the recording with ``column``."""
    rerun_chunk = pytest.importorskip("rerun.chunk")
    found: dict[str, list] = {}
    for chunk in rerun_chunk.RrdReader(path).stream():
        batch = chunk.to_record_batch()
        if column in batch.schema.names and "step" in batch.schema.names:
            steps, values = batch.column("step").to_pylist(), batch.column(column).to_pylist()
            rows = zip(steps, values, strict=True)
            found.setdefault(str(chunk.entity_path), []).extend(rows)
    return found


def test_a_real_run_records_every_step_with_the_planned_path(tmp_path, capsys):
    pytest.importorskip("rerun")
    out, path = tmp_path / "run", tmp_path / "real.rrd"
    argv = ["real", "run", "--episodes", "1", "--clouds", "mesh", "--max-steps", "2"]
    code = main([*argv, "--seed", "2000000", "--out", str(out), "--rerun", str(path), "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["recording"] == str(path)
    steps = [
        json.loads(line)
        for line in (out / "episode_2000000" / "steps.jsonl").read_text().splitlines()
    ]
    assert steps, "the episode pushed at least once"

    from rerun.chunk import RrdReader

    names = {str(chunk.entity_path) for chunk in RrdReader(path).stream()}
    assert {f"/episode_0/{entity}" for entity in ENTITIES} <= names

    strips = dict(_columns(path, "LineStrips3D:strips")["/episode_0/gripper"])
    assert sorted(strips) == [s["step"] for s in steps]
    for step in steps:
        (logged,) = strips[step["step"]]
        logged = np.asarray(logged)
        # The planner's waypoints (base frame) in the clouds' world frame; a guarded
        # push's way out is planned after the step is logged.
        planned = [w["position"] for w in step["waypoints"]][: len(logged)]
        assert len(logged) >= 3 and len(planned) == len(logged)
        np.testing.assert_allclose(logged, TWIN_BASE.point_to_world(planned), atol=2e-4)

    captions = sorted(_columns(path, "TextDocument:text")["/episode_0/caption"])
    assert len(captions) == len(steps) + 1
    last = captions[-1][1][0]
    assert last.startswith("box (") and last.endswith(("success", "failed"))


def test_without_the_extra_real_run_says_how_to_install_it_before_anything_runs(
    tmp_path, capsys, monkeypatch
):
    monkeypatch.setitem(sys.modules, "rerun", None)
    out = tmp_path / "run"
    argv = ["real", "run", "--scripted", "--clouds", "mesh", "--out", str(out)]
    code = main([*argv, "--rerun", str(tmp_path / "x.rrd")])
    assert code != 0
    assert INSTALL_HINT in capsys.readouterr().err
    assert not out.exists()


def test_a_stopped_episode_ends_with_what_stopped_it(tmp_path):
    pytest.importorskip("rerun")
    from sadem.evaluation.rerun_log import RerunLog
    from sadem.real.run import EpisodeRecord

    record = EpisodeRecord(
        episode=0,
        object="box",
        stiffness="rigid",
        k_s=float("inf"),
        k_s_estimate=float("inf"),
        action_type="poke",
        target_pos=[],
        target_quat=[],
        success=False,
        estimated_success=False,
        steps=1,
        final_distance=0.05,
        error="ForceLimitError: 31.0 N over the 30.0 N limit",
        stop="force limit",
    )
    log = RerunLog(tmp_path / "stopped.rrd")
    log.episode(3)
    log.end_record(record)
    log.close()
    ((step, (text,)),) = _columns(log.path, "TextDocument:text")["/episode_3/caption"]
    assert step == 1
    assert text == (
        "box (rigid) | poke | step 1 | 5.0 cm to target | stopped (force limit): "
        "ForceLimitError: 31.0 N over the 30.0 N limit"
    )
