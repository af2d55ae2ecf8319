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


def _script_commands(tmp_path: Path, script: str, variant: str) -> list[list[str]]:
    """The ``sadem`` command lines ``SCRIPT VARIANT RUNS`` runs, recorded by a stand-in
    ``sadem`` on PATH (one JSON list per call)."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir(parents=True)
    log = tmp_path / "calls.jsonl"
    stand_in = bin_dir / "sadem"
    stand_in.write_text(
        f"#!{sys.executable}\nimport json, sys\n"
        f"open({str(log)!r}, 'a').write(json.dumps(sys.argv[1:]) + '\\n')\n"
    )
    stand_in.chmod(0o755)
    python_dir = Path(sys.executable).parent
    env = {"PATH": f"{bin_dir}:{python_dir}:/usr/bin:/bin"}
    subprocess.run(
        ["bash", SCRIPTS / script, variant, tmp_path / "runs"],
        env=env,
        check=True,
        capture_output=True,
    )
    return [json.loads(line) for line in log.read_text().splitlines()]


def test_train_low_level_stiffness_from_single_starts_from_the_shipped_single_agent(tmp_path):
    from sadem.agents.checkpoint import shipped_low_level

    build, train_cmd = _script_commands(
        tmp_path, "train_low_level.sh", "cuboid-stiffness-from-single"
    )
    runs = tmp_path / "runs"
    assert build[:2] == ["demos", "build"]
    assert build[build.index("--out") + 1] == str(runs / "demos_cuboid_lookahead_stiffness.npz")
    assert "--observe-stiffness" in build
    assert train_cmd[:2] == ["train", "low"]
    assert train_cmd[train_cmd.index("--out") + 1] == str(runs / "low_cuboid_stiffness_from_single")
    assert train_cmd[train_cmd.index("--init-from") + 1] == str(shipped_low_level("single"))
    assert train_cmd[train_cmd.index("--preset") + 1] == "cpu-object-stiffness"
    assert train_cmd[train_cmd.index("--objects") + 1] == "cuboid"


def test_train_low_level_stiffness_trains_from_scratch(tmp_path):
    _, train_cmd = _script_commands(tmp_path, "train_low_level.sh", "cuboid-stiffness")
    assert train_cmd[train_cmd.index("--out") + 1] == str(
        tmp_path / "runs" / "low_cuboid_stiffness"
    )
    assert "--init-from" not in train_cmd
    assert train_cmd[train_cmd.index("--margin-weight") + 1] == "0.1"


def test_train_high_level_object_variants_take_the_object_frame_preset(tmp_path):
    runs = tmp_path / "runs"
    (train_cmd,) = _script_commands(tmp_path / "a", "train_high_level.sh", "full-object")
    assert train_cmd[:2] == ["train", "high"]
    assert train_cmd[train_cmd.index("--preset") + 1] == "high-cpu-object"
    assert train_cmd[train_cmd.index("--out") + 1] == str(
        tmp_path / "a" / "runs" / "high_full_object"
    )
    assert "--demos" not in train_cmd
    build, train_cmd = _script_commands(tmp_path, "train_high_level.sh", "full-object-search")
    demos = str(runs / "demos_high_train_search.npz")
    assert build[:2] == ["demos", "build"] and build[build.index("--out") + 1] == demos
    assert build[build.index("--policy") + 1] == "search"
    assert train_cmd[train_cmd.index("--out") + 1] == str(runs / "high_full_object_search")
    assert train_cmd[train_cmd.index("--demos") + 1] == demos
    assert train_cmd[train_cmd.index("--margin-weight") + 1] == "1.0"
    assert train_cmd[train_cmd.index("--preset") + 1] == "high-cpu-object"


def test_train_low_level_corrections_pool_the_shipped_agents_corrections(tmp_path):
    from sadem.agents.checkpoint import shipped_low_level

    lookahead, corrections, train_cmd = _script_commands(
        tmp_path, "train_low_level.sh", "single-corrections"
    )
    runs = tmp_path / "runs"
    single = str(shipped_low_level("single"))
    assert lookahead[lookahead.index("--policy") + 1] == "lookahead"
    assert corrections[corrections.index("--policy") + 1] == "corrections"
    assert corrections[corrections.index("--student") + 1] == single
    assert "--observe-stiffness" in corrections
    start = train_cmd.index("--demos") + 1
    assert train_cmd[start : start + 2] == [
        str(runs / "demos_single_lookahead_stiffness.npz"),
        str(runs / "demos_single_corrections.npz"),
    ]
    assert train_cmd[train_cmd.index("--init-from") + 1] == single
    assert train_cmd[train_cmd.index("--out") + 1] == str(runs / "low_single_corrections")


def test_train_low_level_imitation_chains_two_students_and_optionally_rl(tmp_path):
    runs = tmp_path / "runs"
    demos = str(runs / "demos_cuboid_lookahead_stiffness.npz")
    corrections = str(runs / "demos_cuboid_corrections_student0.npz")
    students = [str(runs / f"imitation_cuboid_{i}") for i in (0, 1)]
    chain = [["demos", "build"], ["train", "imitate"], ["demos", "build"], ["train", "imitate"]]
    calls = _script_commands(tmp_path, "train_low_level.sh", "cuboid-imitation")
    assert [call[:2] for call in calls] == chain
    lookahead, first, dagger, second = calls
    assert lookahead[lookahead.index("--out") + 1] == demos
    assert first[first.index("--out") + 1] == students[0]
    assert first[first.index("--demos") + 1 :][:2] == [demos, "--updates"]
    assert dagger[dagger.index("--policy") + 1] == "corrections"
    assert dagger[dagger.index("--student") + 1] == f"{students[0]}/checkpoints/model_0.zip"
    assert dagger[dagger.index("--out") + 1] == corrections
    assert second[second.index("--out") + 1] == students[1]
    assert second[second.index("--demos") + 1 :][:2] == [demos, corrections]
    assert first[first.index("--preset") + 1] == "cpu-object-stiffness"
    assert second[second.index("--preset") + 1] == "cpu-object-stiffness-hint"

    with_rl = tmp_path / "with_rl"
    calls = _script_commands(with_rl, "train_low_level.sh", "cuboid-imitation-rl")
    assert [call[:2] for call in calls] == [*chain, ["train", "low"]]
    runs = with_rl / "runs"
    train_cmd = calls[-1]
    assert train_cmd[train_cmd.index("--init-from") + 1] == (
        f"{runs}/imitation_cuboid_1/checkpoints/model_0.zip"
    )
    start = train_cmd.index("--demos") + 1
    assert train_cmd[start : start + 2] == [
        str(runs / "demos_cuboid_lookahead_stiffness.npz"),
        str(runs / "demos_cuboid_corrections_student0.npz"),
    ]
    assert train_cmd[train_cmd.index("--objects") + 1] == "cuboid"
    assert train_cmd[train_cmd.index("--out") + 1] == str(runs / "low_cuboid_imitation")
    assert train_cmd[train_cmd.index("--preset") + 1] == "cpu-object-stiffness-hint"

    # A student already on disk is not trained again; a started RL run only resumes.
    skipped = tmp_path / "skipped"
    (skipped / "runs" / "imitation_cuboid_0" / "checkpoints").mkdir(parents=True)
    (skipped / "runs" / "imitation_cuboid_0" / "checkpoints" / "model_0.zip").touch()
    calls = _script_commands(skipped, "train_low_level.sh", "cuboid-imitation")
    assert [call[:2] for call in calls].count(["train", "imitate"]) == 1
    started = tmp_path / "started"
    (started / "runs" / "low_cuboid_imitation").mkdir(parents=True)
    (started / "runs" / "low_cuboid_imitation" / "latest.json").write_text("{}")
    (resume,) = _script_commands(started, "train_low_level.sh", "cuboid-imitation-rl")
    assert resume[:3] == ["train", "low", "--resume"]
