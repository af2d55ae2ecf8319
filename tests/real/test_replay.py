import json
from dataclasses import asdict

import numpy as np
import pytest

try:
    import open3d  # noqa: F401
except ImportError as exc:  # the wheel, or the libusb-1.0 it links, is missing
    pytest.skip(f"open3d is not importable here: {exc}", allow_module_level=True)
pytest.importorskip("mink")

from sadem.agents.checkpoint import shipped_high_level, shipped_low_level
from sadem.cli import main
from sadem.core.geometry import Pose
from sadem.policies import ScriptedPolicy
from sadem.real.high import decide, decide_observation, load_high_level
from sadem.real.replay import compare, config_from_dict, replay_episode
from sadem.real.robot import ForceLimitError, MotionReport, Waypoint
from sadem.real.run import OperatorStop, RunConfig, TwinCell, run_episode
from sadem.real.tape import VIEW_STEP, ReplayDiverged, Tape
from sadem.sim.objects import get_object
from sadem.sim.rendering import RenderingUnavailable

TIMINGS = ("seconds", "seconds_per_step")


def _records(folder):
    steps = [json.loads(line) for line in (folder / "steps.jsonl").read_text().splitlines()]
    episode = json.loads((folder / "episode.json").read_text())
    for row in (*steps, episode):
        for key in TIMINGS:
            row.pop(key, None)
    return steps, episode


def _run(tmp_path, *extra):
    out = tmp_path / "run"
    argv = ["real", "run", "--episodes", "1", "--clouds", "mesh", "--max-steps", "3"]
    assert main([*argv, "--seed", "2000000", "--out", str(out), "--json", *extra]) == 0
    return out


def test_a_replay_gives_the_recorded_actions_and_records(tmp_path, capsys):
    out = _run(tmp_path)
    capsys.readouterr()
    folder = out / "episode_2000000"
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    assert main(["real", "replay", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["same"] == 1 and summary["differences"] == {}
    replayed = tmp_path / "run-replay" / "episode_2000000"
    steps, episode = _records(folder)
    assert steps, "the episode pushed at least once"
    assert _records(replayed) == (steps, episode)
    # The pushes themselves: point, direction and the planned waypoints.
    assert [s["index"] for s in steps] == [s["index"] for s in _records(replayed)[0]]
    # The recording is left as it was.
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before


def test_compare_names_the_first_difference(tmp_path, capsys):
    out = _run(tmp_path)
    main(["real", "replay", str(out), "--out", str(tmp_path / "again"), "--json"])
    capsys.readouterr()
    replayed = tmp_path / "again" / "episode_2000000"
    lines = (replayed / "steps.jsonl").read_text().splitlines()
    step = json.loads(lines[0])
    step["direction"][1] += 0.5
    (replayed / "steps.jsonl").write_text("\n".join([json.dumps(step), *lines[1:]]) + "\n")
    result = compare(out / "episode_2000000", replayed)
    assert not result.same
    assert result.difference.startswith("steps.jsonl line 1: direction.1: recorded")


def test_replay_refuses_a_folder_that_is_not_a_run_and_one_without_replay_data(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["real", "replay", str(empty)]) == 2
    err = capsys.readouterr().err
    assert f"{empty} is not a sadem real run" in err
    assert main(["real", "replay", str(tmp_path / "nowhere")]) == 2
    assert f"no run folder at {tmp_path / 'nowhere'}" in capsys.readouterr().err
    out = _run(tmp_path)
    (out / "episode_2000000" / "replay.npz").unlink()
    capsys.readouterr()
    assert main(["real", "replay", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{out / 'episode_2000000'} has no replay.npz" in err
    assert not (tmp_path / "run-replay").exists()
    (out / "episode_2000000" / "replay.npz").write_bytes(b"not a zip")
    assert main(["real", "replay", str(out / "episode_2000000")]) == 2
    assert "replay.npz is not a sadem real run's replay record" in capsys.readouterr().err


def test_replay_refuses_to_write_over_the_recording(tmp_path, capsys):
    out = _run(tmp_path)
    capsys.readouterr()
    assert main(["real", "replay", str(out), "--out", str(out)]) == 2
    assert "would write over the recording" in capsys.readouterr().err


def test_a_tape_plays_back_what_it_recorded_and_stops_where_the_replay_departs(tmp_path):
    tape = Tape()
    cloud = np.random.default_rng(0).uniform(-0.3, 0.3, size=(5, 3))
    views = ((np.zeros(3), cloud), (np.ones(3), cloud + 1.0))
    got = tape.views(lambda: views)
    assert got[0][1].dtype == np.float64
    # The stored points, on their grid (the far cloud as float32), are what the run sees.
    np.testing.assert_allclose(got[0][1], cloud, atol=VIEW_STEP / 2 + 1e-12)
    np.testing.assert_array_equal(got[1][1], (cloud + 1.0).astype(np.float32))
    assert tape.arrays["a1"].dtype == np.int16 and tape.arrays["a3"].dtype == np.float32
    assert tape.truth(lambda: None) is None
    waypoints = [Waypoint(np.ones(3), 0.1, "push end", guard=5.0)]
    report = tape.motion(lambda w: MotionReport(np.ones((1, 3)), 3.5, w, 0), waypoints)
    assert report.guarded == 0

    def stopped(w):
        raise ForceLimitError("41.0 N at 'push end' exceeds the 40 N limit")

    with pytest.raises(ForceLimitError):
        tape.motion(stopped, waypoints)
    tape.save(tmp_path / "replay.npz", {"episode": 1})
    played, settings = Tape.load(tmp_path / "replay.npz")
    assert settings == {"episode": 1}
    for (c, p), (c0, p0) in zip(played.views(lambda: ()), got, strict=True):
        np.testing.assert_array_equal(c, c0)
        np.testing.assert_array_equal(p, p0)
    assert played.truth(lambda: (Pose(np.zeros(3), np.r_[1.0, 0, 0, 0]), 1.0)) is None
    again = played.motion(lambda w: MotionReport(np.zeros((1, 3))), waypoints)
    assert again.peak_force == 3.5 and again.waypoints[again.guarded].label == "push end"
    with pytest.raises(ForceLimitError, match="exceeds the 40 N limit"):
        played.motion(lambda w: MotionReport(np.zeros((1, 3))), waypoints)
    with pytest.raises(ReplayDiverged, match="after the last of the run's 4 reads"):
        played.tcp(lambda: np.zeros(3))
    played, _ = Tape.load(tmp_path / "replay.npz")
    departs = "the run read 'views' here, the replay asks for 'tcp'"
    with pytest.raises(ReplayDiverged, match=departs):
        played.tcp(lambda: np.zeros(3))


def test_the_run_config_comes_back_from_its_record():
    cfg = RunConfig(max_steps=3, observe_stiffness=True)
    assert config_from_dict(RunConfig, json.loads(json.dumps(asdict(cfg)))) == cfg
    with pytest.raises(ValueError, match="RunConfig has no field colour"):
        config_from_dict(RunConfig, {"colour": 1})


def test_a_replay_of_fused_clouds_runs_perception_and_icp_again(tmp_path):
    cell = TwinCell(get_object("box"), seed=0)
    try:
        try:
            cell.rig.capture()
        except RenderingUnavailable as exc:
            pytest.skip(f"no OpenGL rendering here (headless: MUJOCO_GL=osmesa): {exc}")
        cfg = RunConfig(max_steps=1)
        policy = ScriptedPolicy()
        rng = np.random.default_rng(7)
        record = run_episode(cell, cell.obj, policy, 7, rng, tmp_path / "run", "rigid", cfg=cfg)
    finally:
        cell.close()
    assert record.error is None and record.icp_error_mm
    folder = tmp_path / "run" / "episode_0007"
    again = replay_episode(folder, tmp_path / "replay", ScriptedPolicy())
    assert again.error is None
    assert compare(folder, tmp_path / "replay" / "episode_0007").same
    assert again.icp_error_mm == record.icp_error_mm


def test_the_high_level_decides_from_the_real_presses(tmp_path, capsys):
    high = shipped_high_level()
    out = _run(tmp_path, "--high-checkpoint", str(high))
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["high_checkpoint"] == str(high) and summary["errors"] == 0
    episode = json.loads((out / "episode_2000000" / "episode.json").read_text())
    assert episode["decision"]["by"] == "high level"
    # The target rests on the floor at the chosen floor point.
    assert episode["target_pos"][2] > 0.0 and len(episode["decision"]["action"]) == 5
    assert main(["real", "replay", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["same"] == 1


def test_the_high_levels_observation_is_decide_v0s():
    agent = load_high_level(shipped_high_level())
    obj = get_object("box")
    rng = np.random.default_rng(0)
    n = agent.n_env_points
    labels = np.r_[np.zeros(agent.n_plane_points), np.ones(n - agent.n_plane_points)]
    points = rng.uniform(-0.2, 0.2, (n, 3))
    obs = decide_observation(
        obj,
        Pose(np.r_[0.0, 0.0, 0.03], np.r_[1.0, 0.0, 0.0, 0.0]),
        points[::-1],
        labels[::-1],
        rng.uniform(-0.1, 0.1, (agent.n_presses, agent.n_contact_points, 3)),
        np.linspace(0.5, 1.5, agent.n_presses),
        agent.n_grasp_points,
        rng,
    )
    assert agent.policy.model.observation_space.contains(obs)
    assert (obs["env_labels"][: agent.n_plane_points] == 0.0).all()
    decision = decide(agent, obj, obs)
    assert decision.action_type in ("poke", "flip")
    np.testing.assert_array_equal(
        decision.target.pos[:2], obs["env_points"][decision.plane_index, :2].astype(np.float64)
    )


def test_a_checkpoint_of_the_wrong_kind_is_refused_as_the_high_level(tmp_path, capsys):
    low = shipped_low_level("single")
    argv = ["real", "run", "--clouds", "mesh", "--out", str(tmp_path), "--high-checkpoint"]
    assert main([*argv, str(low)]) == 2
    err = capsys.readouterr().err
    assert str(low) in err and "is a low-level agent" in err and "not a high-level one" in err
    assert not list(tmp_path.iterdir())
    assert main([*argv, str(tmp_path / "missing.zip")]) == 2
    assert str(tmp_path / "missing.zip") in capsys.readouterr().err


@pytest.mark.parametrize(
    "stop, kind",
    [
        (ForceLimitError("TCP force 45.0 N over the 40 N limit at 'contact'"), "force limit"),
        (KeyboardInterrupt(), "operator"),
    ],
)
def test_a_stopped_episode_replays_to_the_same_stop(stop, kind, tmp_path):
    cell = TwinCell(get_object("box"), seed=0)
    real_follow = cell.arm.follow

    def stopped(waypoints):
        if any(w.label == "contact" for w in waypoints):
            raise stop
        return real_follow(waypoints)

    cell.arm.follow = stopped
    cfg = RunConfig(max_steps=2)
    try:
        record = run_episode(
            cell,
            cell.obj,
            ScriptedPolicy(),
            6,
            np.random.default_rng(6),
            tmp_path / "run",
            "rigid",
            "mesh",
            cfg,
        )
    except OperatorStop as interrupted:
        record = interrupted.record
    finally:
        cell.close()
    assert record.stop == kind
    folder = tmp_path / "run" / "episode_0006"
    again = replay_episode(folder, tmp_path / "replay", ScriptedPolicy())
    assert (again.stop, again.error) == (record.stop, record.error)
    assert compare(folder, tmp_path / "replay" / "episode_0006").same
