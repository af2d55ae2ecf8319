"""The scripts behind the shipped checkpoints, on a tiny run of the synthetic env."""

import json
import subprocess
import sys
from pathlib import Path

from sadem.training.loop import train
from sadem.training.run import RunConfig

SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"


def test_select_checkpoint_evaluates_the_last_checkpoints_and_names_the_best(tmp_path):
    run = tmp_path / "run"
    config = RunConfig(
        env="synthetic", total_steps=30, checkpoint_every=10, eval_every=0, layout="fixed"
    )
    train(config, run, progress=False)
    out = subprocess.run(
        [sys.executable, SCRIPTS / "select_checkpoint.py", run, "--last", "2", "--episodes", "3"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    selection = json.loads((run / "selection.json").read_text())
    assert [row["steps"] for row in selection["sweep"]] == [20, 30]
    assert all(row["episodes"] == 3 for row in selection["sweep"])
    best = max(selection["sweep"], key=lambda r: (r["success_rate"], r["steps"]))
    assert selection["best"] == best["steps"]
    assert f"best: {best['steps']} steps" in out

    failed = subprocess.run(
        [sys.executable, SCRIPTS / "select_checkpoint.py", tmp_path, "--last", "2"],
        capture_output=True,
        text=True,
    )
    assert failed.returncode == 1
    assert (
        failed.stderr.strip() == f"error: {tmp_path} is not a sadem run directory (no config.json)"
    )


def test_average_checkpoints_writes_the_mean_and_names_a_missing_checkpoint(tmp_path):
    from sadem.agents.checkpoint import load_low_level

    run = tmp_path / "run"
    config = RunConfig(
        env="synthetic", total_steps=30, checkpoint_every=10, eval_every=0, layout="fixed"
    )
    train(config, run, progress=False)
    out = tmp_path / "mean.zip"
    command = [sys.executable, SCRIPTS / "average_checkpoints.py", run, "--out", out, "--steps"]
    subprocess.run([*command, "10", "20", "30"], capture_output=True, text=True, check=True)
    averaged = load_low_level(out)
    assert averaged.meta.averaged_from == ["model_10.zip", "model_20.zip", "model_30.zip"]
    assert averaged.meta.trained_on == config.trained_on()
    failed = subprocess.run([*command, "10", "40"], capture_output=True, text=True)
    assert failed.returncode == 1
    assert (
        failed.stderr.strip().startswith("error: checkpoint ") and "model_40.zip" in failed.stderr
    )
