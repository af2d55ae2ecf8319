"""The evaluation protocol: cells resume where they stopped, workers change nothing,
the report reads what eval full wrote."""

import json

import pytest

from sadem.cli import main
from sadem.evaluation.grid import Cell, read_cell, run_grid
from sadem.evaluation.report import wilson, write_report

CELLS = [Cell("single", "mixed", "scripted"), Cell("single", "soft", "scripted")]


def test_a_killed_grid_continues_and_workers_give_the_same_results(tmp_path):
    straight = run_grid(CELLS, 4, 7, tmp_path / "straight", progress=False)
    # A first run of 2 episodes, then a kill mid-line: the rerun keeps what was whole.
    run_grid(CELLS, 2, 7, tmp_path / "resumed", progress=False)
    path = tmp_path / "resumed" / f"{CELLS[0].name}.jsonl"
    path.write_text(path.read_text() + '{"episode": 2, "succ')
    resumed = run_grid(CELLS, 4, 7, tmp_path / "resumed", workers=2, progress=False)
    assert [len(read_cell(tmp_path / "resumed" / f"{c.name}.jsonl")) for c in CELLS] == [4, 4]
    assert resumed == straight
    rows = read_cell(tmp_path / "straight" / f"{CELLS[0].name}.jsonl")
    assert [r["stiffness"] for r in rows] == ["rigid", "soft", "rigid", "soft"]
    assert [r["action_type"] for r in rows] == ["poke", "flip", "poke", "flip"]
    assert set(straight) == {
        "success_rate",
        "success_rate_rigid",
        "success_rate_soft",
        "episodes",
        "cells",
    }


def test_eval_full_prints_one_json_object_and_report_reads_it(tmp_path, capsys, monkeypatch):
    argv = ["eval", "full", "--dataset", "single", "--stiffness", "rigid", "--method", "scripted"]
    argv += ["--episodes", "2", "--out", str(tmp_path / "grid"), "--json"]
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["episodes"] == 2 and result["cells"][0]["method"] == "scripted"
    out = write_report([tmp_path / "grid"], tmp_path / "report" / "report.md")
    text = out.read_text()
    assert "| single | rigid | scripted | 2 |" in text
    assert out.with_suffix(".png").read_bytes()[:4] == b"\x89PNG"
    assert main(["eval", "full", "--method", "greedy", "--out", str(tmp_path / "x")]) == 2
    from sadem.agents.checkpoint import shipped_low_level
    from sadem.evaluation.grid import Checkpoints

    low = Checkpoints(low={"sadem": str(shipped_low_level())})
    monkeypatch.setattr("sadem.agents.checkpoint.SHIPPED_CHECKPOINTS", tmp_path / "none")
    with pytest.raises(ValueError, match="method 'sadem' needs a high-level checkpoint"):
        run_grid([Cell("single", "rigid", "sadem")], 1, 0, tmp_path / "y", low, progress=False)


def test_wilson_intervals():
    low, high = wilson(8, 10)
    assert 0.49 < low < 0.5 and 0.94 < high < 0.95
    assert wilson(0, 10)[0] == 0.0 and wilson(10, 10)[1] == 1.0


def test_sigkill_loses_at_most_the_episode_in_flight(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "grid"
    argv = [sys.executable, "-m", "sadem.cli", "eval", "full", "--dataset", "single"]
    argv += ["--stiffness", "mixed", "--method", "scripted", "--episodes", "40", "--out", str(out)]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    cell = out / "single__mixed__scripted.jsonl"
    try:
        deadline = time.monotonic() + 120
        while len(read_cell(cell)) < 2:
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.2)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        proc.kill()
    kept = read_cell(cell)
    assert 2 <= len(kept) < 40
    resumed = run_grid(
        [Cell("single", "mixed", "scripted")], len(kept) + 2, 3_000_000, out, progress=False
    )
    rows = read_cell(cell)
    assert [r["episode"] for r in rows] == list(range(len(kept) + 2))
    assert rows[: len(kept)] == kept and resumed["episodes"] == len(kept) + 2


def test_ray_tasks_give_the_same_results_as_local_processes(tmp_path):
    pytest.importorskip("ray")
    local = run_grid(CELLS, 2, 11, tmp_path / "local", progress=False)
    on_ray = run_grid(CELLS, 2, 11, tmp_path / "ray", progress=False, ray_address="local")
    assert on_ray == local


def test_each_method_finds_its_checkpoint(tmp_path, monkeypatch):
    from sadem.evaluation.grid import Checkpoints

    given = Checkpoints(high="hi.zip", low={"sadem": "a.zip", "hacman": "h.zip"})
    assert given.low_for("sadem-low", "single") == "a.zip"
    assert given.low_for("hacman", "single") == "h.zip"
    assert given.high_level() == "hi.zip"
    assert Checkpoints().low_for("sadem", "single").endswith("low_single.zip")
    # What ships is found by name; what does not is asked for.
    monkeypatch.setattr("sadem.agents.checkpoint.SHIPPED_CHECKPOINTS", tmp_path)
    (tmp_path / "regress_contact.zip").write_bytes(b"")
    (tmp_path / "high.zip").write_bytes(b"")
    assert Checkpoints().low_for("regress-contact", "cuboid") == str(
        tmp_path / "regress_contact.zip"
    )
    assert Checkpoints().high_level() == str(tmp_path / "high.zip")
    with pytest.raises(
        ValueError, match="none is shipped.*--low-checkpoint successive-adhesive=PATH"
    ):
        given.low_for("successive-adhesive", "single")
    (tmp_path / "high.zip").unlink()
    with pytest.raises(ValueError, match="needs a high-level checkpoint .*none is shipped"):
        Checkpoints().high_level()


def test_the_report_puts_the_papers_figures_beside_ours(tmp_path):
    grid = tmp_path / "grid"
    grid.mkdir()
    episode = {"stiffness": "soft", "action_type": "poke", "out_of_bounds": False, "upright": False}
    rows = [{**episode, "success": i < 1} for i in range(4)]
    (grid / "unseen__soft__hacman.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    (grid / "single__soft__hacman.jsonl").write_text(json.dumps(rows[0]) + "\n")
    text = write_report([grid], tmp_path / "report.md").read_text()
    assert "## Beside the paper" in text
    assert "| unseen | soft | hacman | 4 | 0.25 | 0.02 |" in text
    assert "| single | soft | hacman | 1 |" not in text.split("## Beside the paper")[1]
