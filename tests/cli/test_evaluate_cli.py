"""``sadem demo`` and ``sadem plot curves`` end to end."""

import json

import numpy as np
import pytest

from sadem.cli import main
from sadem.evaluation.curves import load_curve
from sadem.evaluation.demo import critic_map_png


def write_run(run_dir, rows):
    run_dir.mkdir()
    (run_dir / "evals.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))


def test_plot_curves_from_evaluation_logs(tmp_path, capsys):
    write_run(
        tmp_path / "run_a",
        [
            {
                "steps": 2000,
                "success_rate": 0.2,
                "success_rate_rigid": 0.3,
                "success_rate_soft": 0,
                "mean_final_distance": 0.05,
            },
            {"steps": 1000, "success_rate": 0, "success_rate_rigid": None, "success_rate_soft": 0},
        ],
    )
    curve = load_curve(tmp_path / "run_a")
    np.testing.assert_array_equal(curve.steps, [1000, 2000])  # sorted by steps
    assert np.isnan(curve.success_rigid[0])
    assert np.isnan(curve.final_distance[0]) and curve.final_distance[1] == 0.05
    out = tmp_path / "curves.png"
    argv = ["plot", "curves", str(tmp_path / "run_a"), "--out", str(out), "--level", "scripted=0.5"]
    assert main(argv) == 0
    assert out.stat().st_size > 1000 and out.read_bytes()[:4] == b"\x89PNG"
    assert main([*argv[:-1], "scripted=1.5"]) == 2
    assert main([*argv[:-1], "scripted"]) == 2


def test_plot_curves_bad_runs_are_clean_errors(tmp_path, capsys):
    assert main(["plot", "curves", str(tmp_path / "nothing")]) == 2
    assert "evals.jsonl" in capsys.readouterr().err
    write_run(tmp_path / "broken", [])
    (tmp_path / "broken" / "evals.jsonl").write_text("{not json\n")
    assert main(["plot", "curves", str(tmp_path / "broken")]) == 2
    assert "evals.jsonl:1" in capsys.readouterr().err


def test_demo_with_the_scripted_strategies(tmp_path, capsys):
    argv = ["demo", "--scripted", "--low-level-only", "--episodes", "2"]
    assert main([*argv, "--out", str(tmp_path / "demo")]) == 0
    out = capsys.readouterr().out
    assert "rigid" in out and "soft" in out and "success" in out
    gifs = sorted((tmp_path / "demo").glob("episode_*.gif"))
    if "no video" not in out:
        from PIL import Image

        assert len(gifs) == 2 and all(g.stat().st_size > 1000 for g in gifs)
        with Image.open(gifs[0]) as gif:
            # 10 frames/s (GIF delays are in centiseconds), not the 0 ms players race through.
            assert gif.info["duration"] == 100


def test_demo_without_arguments_runs_the_whole_system(tmp_path, capsys, monkeypatch):
    from sadem.agents.checkpoint import shipped_high_level

    monkeypatch.chdir(tmp_path)
    assert main(["demo", "--episodes", "1"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("policy: ") and "success" in out
    if shipped_high_level().is_file():
        assert "high level: checkpoint" in out and "decided: " in out
    assert main(["demo", "--low-level-only", "--high-checkpoint", "x.zip"]) == 2


def test_critic_map_marks_the_chosen_point(tmp_path):
    rng = np.random.default_rng(0)
    obs = {"object_points": rng.normal(size=(64, 3)) * 0.03, "goal_flow": np.full((64, 3), 0.01)}
    action = np.array([3.0, 1.0, 0.0, 0.0])
    path = critic_map_png(obs, rng.normal(size=64), action, tmp_path / "q.png")
    assert path.read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(ValueError, match="one value per object point"):
        critic_map_png(obs, np.zeros(10), np.array([3.0, 1.0, 0.0, 0.0]), tmp_path / "bad.png")


def test_agent_policy_scores_the_object_points_and_picks_the_best(tmp_path):
    import gymnasium as gym

    from sadem.agents.config import get_preset, make_model
    from sadem.policies.checkpoint import PointScoringPolicy

    env = gym.make("sadem/Manipulate-v0", n_object_points=64, n_env_points=64)
    model = make_model(get_preset("cpu"), env, seed=0)
    policy = PointScoringPolicy(model)
    obs, _ = env.reset(seed=3)
    scores = policy.point_scores(obs)
    action = policy.act(obs)
    assert scores.shape == (64,) and np.isfinite(scores).all()
    assert int(action[0]) == int(np.argmax(scores))
    assert np.linalg.norm(action[1:4]) == pytest.approx(1.0, abs=1e-4)
    critic_map_png(obs, scores, action, tmp_path / "q.png")
    env.close()


def test_demo_runs_the_whole_system_with_a_high_level_agent(tmp_path, capsys):
    from sadem.agents.checkpoint import shipped_low_level
    from sadem.agents.config import get_preset
    from sadem.training.loop import train
    from sadem.training.run import RunConfig

    run = RunConfig(
        preset="high-cpu", env="sadem/Decide-v0", total_steps=6, checkpoint_every=6, eval_every=0
    )
    train(run, tmp_path / "high", agent=get_preset("high-cpu", learning_starts=10), progress=False)
    argv = ["demo", "--scripted", "--high-checkpoint", str(tmp_path / "high"), "--episodes", "1"]
    assert main([*argv, "--out", str(tmp_path / "demo")]) == 0
    out = capsys.readouterr().out
    assert "high level: checkpoint" in out and "decided: " in out
    # A low-level agent is not a high-level one.
    assert main(["demo", "--high-checkpoint", str(shipped_low_level())]) == 2


def test_eval_high_scores_the_shipped_agent_with_any_executor(tmp_path, capsys, monkeypatch):
    from sadem.agents.checkpoint import shipped_high_level, shipped_low_level

    if not shipped_high_level().is_file():
        pytest.skip("no high-level agent ships in this checkout")
    argv = ["eval", "high", "--objects", "single", "--episodes", "2", "--seed", "7", "--json"]
    assert main([*argv, "--low-baseline", "scripted"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["low_level"] == "scripted" and result["episodes"] == 2
    assert result["checkpoint"] == str(shipped_high_level())
    assert 0.0 <= result["map_success"] <= 1.0 and 0.0 <= result["executed_success"] <= 1.0
    assert sum(sum(t.values()) for t in result["type_by_stiffness"].values()) == 2
    # A high-level agent is no executor, a low-level one no decider.
    assert main([*argv, "--low-checkpoint", str(shipped_high_level())]) == 2
    assert "not a low-level one" in capsys.readouterr().err
    assert main([*argv, "--checkpoint", str(shipped_low_level())]) == 2
    monkeypatch.setattr("sadem.agents.checkpoint.SHIPPED_CHECKPOINTS", tmp_path)
    assert main(argv) == 2
    assert "no high-level agent is shipped" in capsys.readouterr().err


def test_eval_low_scores_a_successive_adhesive_agent_without_returns(capsys):
    from sadem.agents.checkpoint import shipped, shipped_low_level

    adhesive = shipped("successive_adhesive")
    if adhesive is None:
        pytest.skip("no successive-adhesive agent ships in this checkout")
    argv = ["eval", "low", "--objects", "single", "--episodes", "1", "--json", "--checkpoint"]
    for path, expected in ((adhesive, True), (shipped_low_level(), False)):
        assert main([*argv, str(path)]) == 0
        assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["adhesive"] is expected


def test_eval_high_search_decides_without_an_agent(tmp_path, capsys):
    argv = ["eval", "high", "--search", "--objects", "single", "--episodes", "2", "--json"]
    assert main([*argv, "--low-baseline", "scripted"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["checkpoint"] == "search" and result["episodes"] == 2
    assert 0.0 <= result["map_success"] <= 1.0
    with pytest.raises(SystemExit):  # a search is no agent: not both
        main([*argv, "--checkpoint", str(tmp_path / "high.zip")])
    assert "not allowed with argument" in capsys.readouterr().err


def test_eval_high_ablation_takes_its_shipped_agent(capsys):
    from sadem.agents.checkpoint import shipped_ablation

    argv = ["eval", "high", "--objects", "single", "--episodes", "1", "--json"]
    assert main([*argv, "--ablation", "discrete-reward", "--low-baseline", "scripted"]) == 2
    assert "its reward equals the full method's" in capsys.readouterr().err
    path = shipped_ablation("no-memory")
    if not path.is_file():
        pytest.skip("no ablation agent ships in this checkout")
    assert main([*argv, "--ablation", "no-memory", "--low-baseline", "scripted"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["checkpoint"] == str(path)
