"""A run killed outright (SIGKILL: no handler, no final checkpoint) and started again with
the same command loses at most one checkpoint period."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from sadem.cli import main
from sadem.core.io import written_files


def _kill_when(proc: subprocess.Popen, ready, what: str, timeout: float = 180.0) -> None:
    try:
        deadline = time.monotonic() + timeout
        while not ready():
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, f"no {what} within {timeout:.0f} s"
            time.sleep(0.2)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        proc.kill()


def _latest_steps(run: Path) -> int:
    path = run / "latest.json"
    return json.loads(path.read_text())["steps"] if path.is_file() else 0


def test_sigkill_of_train_high_then_the_same_command_loses_one_period_at_most(tmp_path):
    run = tmp_path / "high"
    every = 10
    argv = [sys.executable, "-m", "sadem.cli", "train", "high", "--objects", "single"]
    argv += ["--out", str(run), "--total-steps", "100000", "--checkpoint-every", str(every)]
    argv += ["--eval-every", "0", "--no-progress"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    _kill_when(proc, lambda: _latest_steps(run) >= 2 * every, "second checkpoint")
    kept = _latest_steps(run)
    assert kept % every == 0 and (run / "checkpoints" / f"model_{kept}.zip").is_file()
    # The rerun starts from the last checkpoint whole (model, buffer, pointer) and goes on.
    assert (
        main(
            [
                "train",
                "high",
                "--resume",
                str(run),
                "--total-steps",
                str(kept + every),
                "--no-progress",
            ]
        )
        == 0
    )
    assert _latest_steps(run) == kept + every
    config = json.loads((run / "config.json").read_text())
    assert config["run"]["env"] == "sadem/Decide-v0"


def test_sigkill_of_a_success_map_build_loses_the_cell_in_flight_at_most(tmp_path):
    from sadem.reward.success_map import SuccessMap

    out = tmp_path / "maps"
    argv = [sys.executable, "-m", "sadem.cli", "success-map", "build", "--policy", "scripted"]
    argv += ["--objects", "box", "--strategy", "poke", "--stiffness", "inf", "--trials", "1"]
    argv += ["--out-dir", str(out), "--no-progress"]

    def done() -> int:
        files = written_files(out, "*.npz")  # not a save in flight
        return int(SuccessMap.load(files[0]).done.sum()) if files else 0

    runs = []
    for target in (3, 6):
        proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        _kill_when(proc, lambda t=target: done() >= t, f"{target} finished cells")
        (path,) = written_files(out, "*.npz")
        runs.append(SuccessMap.load(path))  # whole after the kill
    first, second = runs
    # The rerun kept every cell finished before the kill and added to them.
    assert (second.done >= first.done).all() and second.done.sum() > first.done.sum()
    assert (second.successes[first.done] == first.successes[first.done]).all()
