"""HybridTD3 save/load, seeding, and the train/eval command line (synthetic env)."""

import json
import zipfile

import numpy as np
import pytest
import torch
from stable_baselines3.common.env_util import make_vec_env

from sadem.agents.checkpoint import average_low_level, save_checkpoint, shipped_low_level
from sadem.agents.checkpoint import load_low_level as load_checkpoint
from sadem.agents.config import get_preset, make_model
from sadem.agents.td3 import HybridTD3
from sadem.cli import build_parser
from sadem.core.provenance import versions
from sadem.envs.synthetic import PerPointPushEnv
from sadem.training.run import WORLD


def short_run(seed):
    env = make_vec_env(lambda: PerPointPushEnv(32, 32), n_envs=2, seed=seed)
    model = make_model(get_preset("cpu", learning_starts=64, buffer_size=1_000), env, seed=seed)
    model.learn(96)
    return model, env


def test_save_load_round_trip_gives_identical_actions(tmp_path):
    model, env = short_run(0)
    obs = env.reset()
    before, _ = model.predict(obs, deterministic=True)
    scene = {"objects": "single", "stiffness": "soft", "action_type": "flip", "layout": "fixed"}
    save_checkpoint(model, tmp_path / "m.zip", "cpu", scene)
    loaded = load_checkpoint(tmp_path / "m.zip", "cpu")
    after, _ = loaded.model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(before, after)
    assert loaded.meta.preset == "cpu" and loaded.meta.trained_on == scene
    assert loaded.meta.versions["mujoco"] == versions()["mujoco"]
    assert loaded.model.critic_updates_per_step == 2.0
    # The metadata lives in the zip, not on the model.
    assert not hasattr(loaded.model, "preset")
    with pytest.raises(ValueError, match="trained with preset 'cpu', not 'paper'"):
        load_checkpoint(tmp_path / "m.zip", "paper")


def test_shipped_checkpoints_load_with_their_presets():
    loaded = load_checkpoint(shipped_low_level("single"), "cpu-object-stiffness-hint")
    assert loaded.meta.trained_on["objects"] == "single"
    assert isinstance(loaded.model, HybridTD3)
    # The cuboid set has no agent of its own: it takes the single-object one.
    assert shipped_low_level("cuboid") == shipped_low_level("single")


def test_averaged_checkpoints_hold_the_mean_weights_and_name_their_sources(tmp_path):
    (first, env), (second, _) = short_run(0), short_run(1)
    for name, model in (("a", first), ("b", second)):
        save_checkpoint(model, tmp_path / f"{name}.zip", "cpu", {"objects": "single"})
    averaged = average_low_level([tmp_path / "a.zip", tmp_path / "b.zip"])
    weights = averaged.model.policy.state_dict()
    for name, value in first.policy.state_dict().items():
        expected = (value.double() + second.policy.state_dict()[name].double()) / 2
        torch.testing.assert_close(weights[name].double(), expected)
    assert not torch.equal(weights[name], value)  # not one of the two
    out = save_checkpoint(
        averaged.model, tmp_path / "mean.zip", "cpu", {}, averaged.meta.averaged_from
    )
    loaded = load_checkpoint(out, "cpu")
    assert loaded.meta.averaged_from == ["a.zip", "b.zip"]
    obs = env.reset()
    np.testing.assert_array_equal(
        loaded.model.predict(obs, deterministic=True)[0],
        averaged.model.predict(obs, deterministic=True)[0],
    )
    # The mean of one policy with itself is that policy.
    same = average_low_level([tmp_path / "a.zip", tmp_path / "a.zip"])
    np.testing.assert_array_equal(
        same.model.predict(obs, deterministic=True)[0], first.predict(obs, deterministic=True)[0]
    )


def test_averaging_refuses_one_checkpoint_and_other_presets(tmp_path):
    model, _ = short_run(0)
    save_checkpoint(model, tmp_path / "a.zip", "cpu", {})
    save_checkpoint(model, tmp_path / "b.zip", "cpu-object", {})
    with pytest.raises(ValueError, match="two checkpoints or more"):
        average_low_level([tmp_path / "a.zip"])
    with pytest.raises(ValueError, match=r"a\.zip was trained with preset 'cpu'"):
        average_low_level([tmp_path / "a.zip", tmp_path / "b.zip"])


def test_checkpoints_of_the_earlier_format_load(tmp_path):
    # Before sadem.json, the preset and the scene were attributes of the saved model.
    model, env = short_run(0)
    model.preset, model.trained_on = "cpu", {"objects": "single", "layout": "fixed"}
    model.save(tmp_path / "old.zip")
    with zipfile.ZipFile(tmp_path / "old.zip") as archive:
        assert "sadem.json" not in archive.namelist()
    loaded = load_checkpoint(tmp_path / "old.zip", "cpu")
    assert loaded.meta.preset == "cpu"
    assert loaded.meta.trained_on == {"objects": "single", "layout": "fixed"}
    obs = env.reset()
    np.testing.assert_array_equal(
        model.predict(obs, deterministic=True)[0], loaded.model.predict(obs, deterministic=True)[0]
    )
    with pytest.raises(ValueError, match="trained with preset 'cpu', not 'paper'"):
        load_checkpoint(tmp_path / "old.zip", "paper")


def test_replay_buffer_npz_round_trip_keeps_only_filled_part(tmp_path):
    model, _ = short_run(0)
    buf = model.replay_buffer
    model.save_replay_buffer(tmp_path / "rb.npz")
    model.save_replay_buffer(tmp_path / "rb.pkl")
    assert (tmp_path / "rb.npz").stat().st_size < (tmp_path / "rb.pkl").stat().st_size / 5

    fresh, _ = short_run(1)
    fresh.load_replay_buffer(tmp_path / "rb.npz")
    got = fresh.replay_buffer
    assert (got.pos, got.full) == (buf.pos, buf.full)
    for store in ("observations", "next_observations", "geometry", "next_geometry"):
        for key, value in getattr(buf, store).items():
            np.testing.assert_array_equal(getattr(got, store)[key], value)
    for name in ("actions", "rewards", "dones", "timeouts"):
        np.testing.assert_array_equal(getattr(got, name), getattr(buf, name))

    other = make_model(get_preset("cpu", buffer_size=500), fresh.get_env(), seed=0)
    with pytest.raises(ValueError, match="500 slots x 2 envs, this one 250 x 2"):
        other.load_replay_buffer(tmp_path / "rb.npz")


def test_same_seed_same_result():
    a, _ = short_run(3)
    b, _ = short_run(3)
    c, _ = short_run(4)
    pa, pb, pc = (torch.cat([p.flatten() for p in m.policy.parameters()]) for m in (a, b, c))
    assert torch.equal(pa, pb)
    assert not torch.equal(pa, pc)


def run_cli(argv):
    args = build_parser().parse_args(argv)
    return args.func(args)


def load_low_level(path):
    return load_checkpoint(path).model


def test_train_resume_and_eval_cli(tmp_path, capsys, monkeypatch):
    import sadem.training.loop as training

    # A short warm-up so that a CI-sized run trains at all.
    real_get_preset = training.get_preset
    monkeypatch.setattr(
        training, "get_preset", lambda name: real_get_preset(name, learning_starts=40)
    )
    run = tmp_path / "run"
    common = ["--env", "synthetic", "--n-envs", "1", "--seed", "1", "--no-progress"]
    common += ["--action-type", "poke", "--layout", "fixed"]
    assert (
        run_cli(
            [
                "train",
                "low",
                "--out",
                str(run),
                "--total-steps",
                "60",
                "--checkpoint-every",
                "30",
                "--eval-every",
                "30",
                "--eval-episodes",
                "2",
                *common,
            ]
        )
        == 0
    )
    assert json.loads((run / "latest.json").read_text())["steps"] == 60
    assert (run / "checkpoints" / "model_30.zip").is_file()
    assert (run / "replay_buffer.npz").is_file()
    assert len((run / "evals.jsonl").read_text().splitlines()) == 2
    config = json.loads((run / "config.json").read_text())
    assert config["agent"]["name"] == "cpu" and config["run"]["total_steps"] == 60

    with pytest.raises(ValueError, match="already holds a run"):
        run_cli(["train", "low", "--out", str(run), *common])
    with pytest.raises(ValueError, match="preset 'cpu', not 'paper'"):
        run_cli(["train", "low", "--resume", str(run), "--preset", "paper", *common])
    assert run_cli(["train", "low", "--resume", str(run), "--total-steps", "90", *common]) == 0
    assert json.loads((run / "latest.json").read_text())["steps"] == 90
    assert load_low_level(run).num_timesteps == 90

    capsys.readouterr()
    out = tmp_path / "eval.json"
    assert (
        run_cli(
            [
                "eval",
                "low",
                "--checkpoint",
                str(run),
                "--episodes",
                "3",
                "--seed",
                "5",
                "--env",
                "synthetic",
                "--json",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    printed = json.loads(capsys.readouterr().out)
    assert {"success_rate", "success_rate_rigid", "success_rate_soft", "episodes"} <= set(printed)
    assert printed["episodes"] == 3
    # Scene settings not given are the ones the checkpoint was trained on.
    assert (printed["action_type"], printed["layout"], printed["objects"]) == (
        "poke",
        "fixed",
        "single",
    )
    assert json.loads(out.read_text())["episodes"] == 3

    with pytest.raises(ValueError, match="preset 'cpu', not 'paper'"):
        run_cli(
            ["eval", "low", "--checkpoint", str(run), "--preset", "paper", "--env", "synthetic"]
        )
    with pytest.raises(FileNotFoundError, match="does not exist"):
        run_cli(["eval", "low", "--checkpoint", str(tmp_path / "nope.zip")])
    bogus = tmp_path / "bogus.zip"
    bogus.write_text("not a model")
    with pytest.raises(ValueError, match="bogus.zip is not a sadem low-level checkpoint"):
        run_cli(["eval", "low", "--checkpoint", str(bogus)])
    damaged = tmp_path / "damaged.zip"
    with zipfile.ZipFile(run / "checkpoints" / "model_30.zip") as src:
        with zipfile.ZipFile(damaged, "w") as dst:
            for name in ("data", "sadem.json"):  # the weights are missing
                dst.writestr(name, src.read(name))
    with pytest.raises(ValueError, match="damaged.zip is a damaged sadem low-level checkpoint"):
        run_cli(["eval", "low", "--checkpoint", str(damaged)])


def test_sigterm_stops_training_with_a_final_checkpoint(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    run = tmp_path / "run"
    argv = [sys.executable, "-m", "sadem.cli", "train", "low", "--env", "synthetic"]
    argv += ["--out", str(run), "--total-steps", "1000000", "--checkpoint-every", "200"]
    argv += ["--eval-every", "0", "--no-progress"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    try:
        deadline = time.monotonic() + 120
        while not (run / "latest.json").is_file():
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, "no checkpoint within 120 s"
            time.sleep(0.2)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 0, err.decode()
    assert "stopped by SIGTERM" in out.decode()
    steps = json.loads((run / "latest.json").read_text())["steps"]
    assert steps >= 200 and (run / "checkpoints" / f"model_{steps}.zip").is_file()
    assert load_low_level(run).num_timesteps == steps


def test_checkpoints_and_evaluations_stay_on_multiples_after_an_odd_resume(tmp_path):
    from sadem.training.callbacks import Checkpoint, PeriodicEval
    from sadem.training.run import RunConfig

    every = RunConfig(checkpoint_every=100)
    for callback in (
        Checkpoint(tmp_path, every),
        PeriodicEval(PerPointPushEnv, tmp_path, 100, 1, 0),
    ):
        callback.num_timesteps = 250  # resumed after a stop at an odd step count
        callback._on_training_start()
        assert callback.last == 200


def test_new_runs_take_learning_rate_and_lambda_overrides(tmp_path):
    run = tmp_path / "run"
    common = ["--env", "synthetic", "--n-envs", "1", "--no-progress", "--eval-every", "0"]
    new = ["--out", str(run), "--total-steps", "20", "--checkpoint-every", "20"]
    with pytest.raises(SystemExit):
        run_cli(["train", "low", *new, "--softmax-lambda", "-1", *common])
    assert not run.exists()
    args = ["--learning-rate", "3e-4", "--softmax-lambda", "100"]
    assert run_cli(["train", "low", *new, *args, *common]) == 0
    agent = json.loads((run / "config.json").read_text())["agent"]
    assert (agent["learning_rate"], agent["softmax_lambda"]) == (3e-4, 100.0)
    assert load_low_level(run).policy.softmax_lambda == 100.0
    with pytest.raises(ValueError, match="--softmax-lambda applies to new runs"):
        run_cli(["train", "low", "--resume", str(run), "--softmax-lambda", "10", *common])


def test_the_update_ratio_is_set_for_new_runs_and_changed_on_resume(tmp_path, monkeypatch):
    import sadem.training.loop as training

    real_get_preset = training.get_preset
    monkeypatch.setattr(
        training, "get_preset", lambda name: real_get_preset(name, learning_starts=10)
    )
    run = tmp_path / "run"
    common = ["--env", "synthetic", "--n-envs", "1", "--no-progress", "--eval-every", "0"]
    # Only the checkpoint at the end of each run, after its last update.
    common += ["--checkpoint-every", "1000"]
    new = ["--out", str(run), "--total-steps", "30"]
    with pytest.raises(SystemExit):
        run_cli(["train", "low", *new, "--critic-updates-per-step", "0", *common])
    assert not run.exists()
    assert run_cli(["train", "low", *new, "--critic-updates-per-step", "1", *common]) == 0
    config = json.loads((run / "config.json").read_text())
    agent = config["agent"]
    assert (agent["critic_updates_per_step"], agent["actor_updates_per_step"]) == (1.0, 0.25)
    assert "changes" not in config
    first = load_low_level(run)
    assert first._n_updates == 30 - 10  # one critic update per step after the warm-up

    resume = ["--resume", str(run), "--total-steps", "50", "--critic-updates-per-step", "4"]
    assert run_cli(["train", "low", *resume, *common]) == 0
    config = json.loads((run / "config.json").read_text())
    assert config["agent"]["critic_updates_per_step"] == 4.0
    assert config["changes"] == [
        {
            "steps": 30,
            "total_steps": 50,
            "critic_updates_per_step": 4.0,
            "actor_updates_per_step": 1.0,
        }
    ]
    resumed = load_low_level(run)
    assert resumed._n_updates - first._n_updates == 4 * (50 - 30)
    assert resumed.policy_delay == 4  # the actor : critic ratio is kept

    # A later resume keeps the record and adds its own.
    assert run_cli(["train", "low", "--resume", str(run), "--total-steps", "55", *common]) == 0
    changes = json.loads((run / "config.json").read_text())["changes"]
    assert len(changes) == 2 and changes[1] == {"steps": 50, "total_steps": 55}


def test_a_new_run_can_start_from_another_runs_networks(tmp_path):
    from sadem.agents.checkpoint import latest_checkpoint

    common = ["--env", "synthetic", "--n-envs", "1", "--no-progress", "--eval-every", "0"]
    source = tmp_path / "source"
    new = ["--total-steps", "20", "--checkpoint-every", "20", "--learning-starts", "10"]
    assert run_cli(["train", "low", "--out", str(source), *new, *common]) == 0
    ckpt = latest_checkpoint(source)[0]

    # No update before step 1000: the new run's networks stay those of the checkpoint.
    run = tmp_path / "run"
    args = ["--total-steps", "5", "--checkpoint-every", "5", "--learning-starts", "1000"]
    init = ["--init-from", str(ckpt)]
    assert run_cli(["train", "low", "--out", str(run), *args, *init, *common]) == 0
    config = json.loads((run / "config.json").read_text())
    assert config["init_from"] == {"checkpoint": str(ckpt), "steps": 20}
    started, original = load_low_level(run), load_low_level(ckpt)
    assert started.num_timesteps == 5
    mine, theirs = started.policy.state_dict(), original.policy.state_dict()
    assert mine.keys() == theirs.keys()
    assert all(torch.equal(mine[k], theirs[k]) for k in mine)
    fresh = tmp_path / "fresh"
    assert run_cli(["train", "low", "--out", str(fresh), *args, *common]) == 0
    assert "init_from" not in json.loads((fresh / "config.json").read_text())
    other = load_low_level(fresh).policy.state_dict()
    assert not all(torch.equal(other[k], theirs[k]) for k in other)


def test_bad_init_from_is_a_clean_error_and_writes_nothing(tmp_path):
    common = ["--env", "synthetic", "--n-envs", "1", "--no-progress", "--eval-every", "0"]
    run = tmp_path / "run"
    new = ["--out", str(run), "--total-steps", "5", "--checkpoint-every", "5"]
    missing = tmp_path / "nope.zip"
    with pytest.raises(ValueError, match=f"checkpoint {missing} to start from does not exist"):
        run_cli(["train", "low", *new, "--init-from", str(missing), *common])
    small = make_model(get_preset("cpu"), make_vec_env(lambda: PerPointPushEnv(16, 16)))
    save_checkpoint(small, tmp_path / "small.zip", "cpu", {})
    with pytest.raises(ValueError, match="small.zip has observation_space"):
        run_cli(["train", "low", *new, "--init-from", str(tmp_path / "small.zip"), *common])
    (tmp_path / "junk.zip").write_text("not a checkpoint")
    with pytest.raises(ValueError, match="junk.zip is not a sadem low-level checkpoint"):
        run_cli(["train", "low", *new, "--init-from", str(tmp_path / "junk.zip"), *common])
    assert not run.exists()
    assert run_cli(["train", "low", *new, *common]) == 0
    with pytest.raises(ValueError, match="--init-from applies to new runs"):
        resume = ["--resume", str(run), "--init-from", str(tmp_path / "small.zip")]
        run_cli(["train", "low", *resume, *common])


def test_a_resume_keeps_the_saved_settings_unless_a_flag_is_given(tmp_path):
    run = tmp_path / "run"
    new = ["--out", str(run), "--env", "synthetic", "--total-steps", "30", "--no-progress"]
    new += ["--learning-starts", "10", "--checkpoint-every", "10", "--eval-every", "0"]
    assert run_cli(["train", "low", *new]) == 0
    saved = json.loads((run / "config.json").read_text())
    # No flags: the same budget (not the command line's default), nothing rewritten.
    assert run_cli(["train", "low", "--resume", str(run), "--no-progress"]) == 0
    again = json.loads((run / "config.json").read_text())
    assert again["run"] == saved["run"] and "changes" not in again
    assert json.loads((run / "latest.json").read_text())["steps"] == 30
    # A flag given explicitly changes that setting, and the change is recorded.
    assert (
        run_cli(["train", "low", "--resume", str(run), "--total-steps", "40", "--no-progress"]) == 0
    )
    changed = json.loads((run / "config.json").read_text())
    assert changed["run"]["total_steps"] == 40
    assert changed["changes"] == [{"steps": 30, "total_steps": 40}]
    assert json.loads((run / "latest.json").read_text())["steps"] == 40


def test_a_run_of_another_world_is_not_resumed(tmp_path):
    run = tmp_path / "run"
    new = ["--out", str(run), "--env", "synthetic", "--total-steps", "20", "--no-progress"]
    new += ["--learning-starts", "10", "--checkpoint-every", "10", "--eval-every", "0"]
    assert run_cli(["train", "low", *new]) == 0
    config = json.loads((run / "config.json").read_text())
    assert config["run"]["world"] == WORLD
    # A run saved before runs recorded their world was trained in world v1.
    del config["run"]["world"]
    (run / "config.json").write_text(json.dumps(config))
    steps = json.loads((run / "latest.json").read_text())["steps"]
    with pytest.raises(
        ValueError, match=f"trained in world v1, and this package simulates world {WORLD}"
    ):
        run_cli(["train", "low", "--resume", str(run), "--total-steps", "30"])
    assert json.loads((run / "latest.json").read_text())["steps"] == steps


def test_shipped_single_agent_is_an_imitation_student():
    # The second student of train_low_level.sh single-imitation: no env steps, one network.
    loaded = load_checkpoint(shipped_low_level("single"), "cpu-object-stiffness-hint")
    assert loaded.model.num_timesteps == 0 and loaded.meta.averaged_from == []
    assert loaded.meta.trained_on["objects"] == "single"
