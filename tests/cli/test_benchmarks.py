"""Diagnostic benchmark scripts, on a tiny run of the low-level env."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sadem.training.loop import train
from sadem.training.run import RunConfig

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("runs") / "low"
    config = RunConfig(total_steps=60, checkpoint_every=60, eval_every=0, layout="fixed")
    train(config, run, progress=False)
    return run


def load_script(name: str):
    spec = importlib.util.spec_from_file_location(name, BENCHMARKS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_start_distance_is_the_previous_steps_distance(tiny_run):
    # The probe's "gain" subtracts the distance a step starts from, read off the goal flow
    # of the observation; the previous step's reward (Eq. 7) is minus that same distance.
    from sadem.agents.checkpoint import latest_checkpoint, load_low_level

    probe = load_script("critic_capacity")
    model = load_low_level(latest_checkpoint(tiny_run)[0]).model
    buffer = probe.load_buffer(model, tiny_run)
    n = buffer.pos
    start = probe.start_distances(buffer, np.arange(n))
    rewards, dones = buffer.rewards[:n, 0], buffer.dones[:n, 0]
    same_episode = dones[:-1] == 0
    assert same_episode.sum() >= 30
    previous = -rewards[:-1][same_episode]
    relative = np.abs(start[1:][same_episode] - previous) / previous
    assert np.median(relative) < 0.15


@pytest.mark.parametrize("target", ["reward", "td"])
def test_critic_capacity_reports_every_backbone_and_head(tiny_run, target):
    out = subprocess.run(
        [
            sys.executable,
            BENCHMARKS / "critic_capacity.py",
            tiny_run,
            "--target",
            target,
            "--heads",
            "8",
            "16,16",
            "--backbones",
            "cpu",
            "cpu-x2",
            "--updates",
            "3",
            "--json",
        ],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    result = json.loads(out)
    assert result["target"] == target
    with np.load(tiny_run / "replay_buffer.npz") as saved:
        assert result["transitions"] == int(saved["__meta__"][0]) > 50
    rows = [(r["backbone"], r["heads"]) for r in result["rows"]]
    assert rows == [("cpu", [8]), ("cpu", [16, 16]), ("cpu-x2", [8]), ("cpu-x2", [16, 16])]
    assert all(np.isfinite(r["val_mse"]) for r in result["rows"])
    assert all(("val_r2_gain" in r) == (target == "reward") for r in result["rows"])
    wide = result["rows"][2]["parameters"]
    assert wide > result["rows"][0]["parameters"]


def test_replay_sampling_windows_hold_whole_episodes_at_most():
    bench = load_script("replay_sampling")
    buffer = bench.filled(n_step=5, points=8, transitions=40)
    samples = buffer._get_samples(np.arange(40))
    # Episodes of 10 steps: a window never crosses an episode's end.
    lengths = np.round(np.log(samples.discounts[:, 0].numpy()) / np.log(buffer.gamma))
    np.testing.assert_array_equal(lengths, [min(5, 10 - t % 10) for t in range(40)])


def test_an_ensemble_of_one_student_acts_as_that_student(tiny_run):
    # The probe's figures are paired against `sadem eval low` of each member: with one
    # member it must take exactly the member's greedy actions, with a copy of it the same.
    from sadem.agents.checkpoint import latest_checkpoint, load_low_level
    from sadem.agents.config import get_preset
    from sadem.policies.checkpoint import CheckpointPolicy
    from sadem.training.run import env_factory

    probe = load_script("student_ensemble")
    checkpoint = load_low_level(latest_checkpoint(tiny_run)[0])
    alone, twice = (
        probe.StudentEnsemble([checkpoint.model]),
        probe.StudentEnsemble([checkpoint.model, checkpoint.model]),
    )
    member = CheckpointPolicy(checkpoint.model)
    env = env_factory(RunConfig(layout="fixed"), get_preset(checkpoint.meta.preset))()
    try:
        for seed in range(4):
            obs, _ = env.reset(seed=seed)
            expected = member.act(obs)
            np.testing.assert_array_equal(alone.act(obs), expected)
            np.testing.assert_allclose(twice.act(obs), expected, atol=1e-6)
        obs["object_points"][3, 1] = np.nan
        with pytest.raises(ValueError, match="object_points"):
            alone.act(obs)
    finally:
        env.close()


def test_outcome_chaos_turns_pushes_within_the_angle_and_replays_at_zero():
    from sadem.agents.config import get_preset
    from sadem.training.run import env_factory

    probe = load_script("outcome_chaos")
    env = env_factory(RunConfig(layout="fixed"), get_preset("cpu"))()
    try:
        obs, _ = env.reset(seed=7)
        base = probe.ScriptedPolicy()
        turned = probe.TurnedPolicy(base, np.deg2rad(2.0), np.random.default_rng(0))
        plain, moved = base.act(obs), turned.act(obs)
        assert moved[0] == plain[0]
        cos = np.dot(moved[1:4], plain[1:4]) / np.linalg.norm(plain[1:4])
        assert np.linalg.norm(moved[1:4]) == pytest.approx(np.linalg.norm(plain[1:4]), rel=1e-5)
        assert np.cos(np.deg2rad(2.0)) - 1e-6 <= cos / np.linalg.norm(moved[1:4]) < 1.0
        row = probe.probe(env, range(1_000_000, 1_000_003), 0.0, repeats=2)
    finally:
        env.close()
    assert row["mixed"] == 0.0
    assert row["always"] + row["never"] == 1.0


def test_scripted_hint_bench_times_every_stage_on_the_states_it_collects():
    out = subprocess.run(
        [sys.executable, str(BENCHMARKS / "scripted_hint.py"), "--states", "6", "--json"],
        capture_output=True,
        text=True,
        check=True,
    )
    figures = json.loads(out.stdout)
    assert figures["states"] == 6
    for key in ("env_step_ms", "scripted_action_ms", "scripted_hint_ms", "student_act_ms"):
        assert figures[key] > 0, key
    ratio = figures["scripted_hint_ms"] / figures["env_step_ms"]
    assert figures["hint_over_env_step"] == pytest.approx(ratio)


def test_poke_band_pairs_every_band_with_the_first_on_the_same_scenes():
    from sadem.agents.config import get_preset
    from sadem.training.run import env_factory

    bench = load_script("poke_band")
    env = env_factory(RunConfig(layout="fixed"), get_preset("cpu"))()
    try:
        seeds = [1_000_000, 1_000_001, 1_000_002]
        first, again = bench.play(env, 0.006, seeds), bench.play(env, 0.006, seeds)
    finally:
        env.close()
    assert [r["success"] for r in first] == [r["success"] for r in again]
    row = bench.summary(again, first)
    assert row["vs_first"] == 0.0 and row["vs_first_se"] == 0.0
    flipped = [{**r, "success": not r["success"]} for r in first]
    assert bench.summary(flipped, first)["success_rate"] == 1.0 - row["success_rate"]


def test_poke_friction_bound_reads_the_lying_box_and_separates_thin_from_thick():
    bench = load_script("poke_friction")
    assert bench.needed_friction(0.09, 0.06, 0.0) == pytest.approx(0.09 / 0.12)
    assert bench.needed_friction(0.09, 0.06, 0.1) < bench.needed_friction(0.09, 0.06, 0.0)
    corners = np.array([[x, y, z] for x in (0, 0.09) for y in (0, 0.16) for z in (0, 0.07)])
    length, height = bench.pose_bound(corners, np.array([1.0, 0.0, 0.0]), band=0.006)
    assert length == pytest.approx(0.09) and height == pytest.approx(0.064)
    from sadem.sim.objects import get_object

    box = bench.object_bound(get_object("box"), (0.75, 1.0), 0.1)
    book = bench.object_bound(get_object("book"), (0.75, 1.0), 0.1)
    assert box["mu_min"] < 0.75 and box["tippable_share"] == 1.0
    assert book["mu_min"] > 1.0 and book["tippable_share"] == 0.0


def test_friction_bins_count_each_episode_once_per_stiffness():
    bench = load_script("friction_bins")
    records = [
        {"success": True, "stiffness": "soft", "floor_friction": 1.0},  # the top edge: last bin
        {"success": False, "stiffness": "soft", "floor_friction": 0.75},
        {"success": True, "stiffness": "soft", "floor_friction": 0.76},
        {"success": True, "stiffness": "rigid", "floor_friction": 0.9},
    ]
    table = bench.binned(records, np.linspace(0.75, 1.0, 3))
    assert [r["episodes"] for r in table["soft"]] == [2, 1]
    assert [r["success_rate"] for r in table["soft"]] == [0.5, 1.0]
    assert table["rigid"][1]["success_rate"] == 1.0 and table["rigid"][0]["episodes"] == 0
    with pytest.raises(ValueError, match="record 0 has no floor_friction"):
        bench.binned([{"success": True, "stiffness": "soft"}], np.linspace(0.75, 1.0, 3))


def test_soft_candidates_describe_the_first_action_in_the_object_frame():
    from sadem.agents.config import get_preset
    from sadem.policies.scripted import ScriptedPolicy
    from sadem.training.run import env_factory

    bench = load_script("soft_candidates")
    env = env_factory(RunConfig(layout="fixed"), get_preset("cpu"))()
    try:
        obs, _ = env.reset(seed=1_000_000)
        first = ScriptedPolicy().act(obs)
        row = bench.describe(obs, first)
    finally:
        env.close()
    assert set(row) == set(bench.FEATURES)
    assert row["normal_along"] > 0.8 and row["height"] > 0.8  # the poke: high on the +u face
    assert abs(row["azimuth"]) < 1.0 and row["elevation"] == pytest.approx(20.0, abs=0.5)
    assert bench.quartiles([]) is None and bench.quartiles([1.0, 2.0, 3.0]) == [1.5, 2.0, 2.5]
    assert bench.face(row) == "+u"
    assert bench.face({**row, "normal_along": -0.9}) == "-u"
    assert bench.face({**row, "normal_along": 0.0, "normal_up": 1.0}) == "top"


def test_friction_blind_chooses_on_one_half_of_the_floors_and_scores_on_the_other():
    bench = load_script("friction_blind")
    scripted_wins_ties = np.array([[1, 0, 0, 1], [0, 1, 1, 0]], bool)
    assert bench.cross_fit(scripted_wins_ties) == 0.5  # each half picks the scripted action
    better = np.array([[1, 0, 0, 0], [1, 1, 1, 1]], bool)
    assert bench.cross_fit(better) == 1.0
    lucky = np.array([[0, 0, 0, 0], [1, 0, 0, 0], [0, 1, 0, 0]], bool)
    assert bench.cross_fit(lucky) == 0.0  # a success on the choosing floors only pays nothing
    rows = [
        {
            "stiffness": "soft",
            "action_type": "poke",
            "scripted": 0.5,
            "blind": 0.75,
            "knowing": 1.0,
        },
        {
            "stiffness": "soft",
            "action_type": "poke",
            "scripted": 0.25,
            "blind": 0.25,
            "knowing": 0.5,
        },
        {
            "stiffness": "rigid",
            "action_type": "flip",
            "scripted": 1.0,
            "blind": 1.0,
            "knowing": 1.0,
        },
    ]
    summary = bench.summarize(rows)
    assert set(summary) == {"all", "soft_poke", "rigid_flip"}
    assert summary["soft_poke"]["gain"] == 0.125 and summary["rigid_flip"]["gain_se"] is None
    assert summary["all"]["knowing"] == pytest.approx(2.5 / 3)


def test_friction_blind_replays_the_scripted_episode_on_its_own_floor():
    from sadem.agents.config import get_preset
    from sadem.evaluation.rollout import run_episode
    from sadem.policies.lookahead import LookaheadPolicy
    from sadem.policies.scripted import ScriptedPolicy
    from sadem.training.run import env_factory

    bench = load_script("friction_blind")
    env = env_factory(RunConfig(layout="fixed"), get_preset("cpu"))()
    try:
        for seed in (1_000_003, 1_000_005):
            played = run_episode(env, ScriptedPolicy(), seed).info
            own = np.full(2, played["floor_friction"])
            proposer = LookaheadPolicy(env.unwrapped, candidates=1)
            row = bench.scene_row(env.unwrapped, seed, proposer, own)
            assert row["scripted"] == float(played["is_success"])
            assert row["knowing"] >= row["scripted"] and 0.0 <= row["blind"] <= 1.0
            assert (row["stiffness"], row["action_type"]) == (
                played["stiffness"],
                played["action_type"],
            )
    finally:
        env.close()


def test_candidate_values_plays_the_scripted_action_unless_a_value_beats_it_by_the_margin():
    bench = load_script("candidate_values")
    values = np.array([[0.5, 0.5, 0.2], [0.1, 0.4, 0.3]])
    share = np.array([[1.0, 0.0, 0.0], [0.0, 0.5, 1.0]])
    assert bench.play_by_values(values, share, 0.0) == (0.75, 0.5)  # a tie keeps the scripted
    assert bench.play_by_values(values, share, 0.35) == (0.5, 0.0)


def test_candidate_values_builds_resumes_and_fits(tmp_path):
    script = str(BENCHMARKS / "candidate_values.py")
    out = tmp_path / "values.npz"
    small = ["--seed", "1000003", "--candidates", "1", "--floors", "2", "--steps", "1"]
    for scenes in ("1", "2"):
        subprocess.run(
            [sys.executable, script, "build", "--out", str(out), "--scenes", scenes, *small],
            check=True,
            capture_output=True,
        )
    data = np.load(out)
    assert int(data["scenes"]) == 2 and int(data["floors"]) == 2
    assert data["seed"].tolist() == [1000003, 1000004]  # one state a scene, none played twice
    assert data["actions"].shape == (2, 2, 4) and set(data["wins"].ravel()) <= {0, 1, 2}
    assert data["obs/object_points"].shape == (2, 128, 3) and data["obs/softness"].shape == (2, 1)
    refused = subprocess.run(
        [
            sys.executable,
            script,
            "build",
            "--out",
            str(out),
            "--scenes",
            "3",
            *small[:-4],
            "--floors",
            "4",
        ],
        capture_output=True,
        text=True,
    )
    assert refused.returncode != 0 and "other floors" in refused.stderr
    fitted = subprocess.run(
        [
            sys.executable,
            script,
            "fit",
            str(out),
            "--updates",
            "2",
            "--batch",
            "1",
            "--val-share",
            "0.5",
            "--json",
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    summary = json.loads(fitted.stdout)
    assert summary["states"] == {"train": 1, "held_out": 1}
    assert [row["updates"] for row in summary["history"]] == [0, 2]
    assert 0.0 <= summary["history"][-1]["chosen_0.0"] <= 1.0


@pytest.fixture
def fixed_layout_env():
    """The twin search's env: the single set, the panels in their fixed places."""
    from sadem.agents.config import get_preset
    from sadem.training.run import env_factory

    env = env_factory(RunConfig(layout="fixed"), get_preset("cpu"))()
    yield env
    env.close()


def test_twin_search_restores_the_episode_and_without_errors_is_the_blind_search(
    fixed_layout_env,
):
    from sadem.policies.lookahead import LookaheadPolicy
    from sadem.policies.scripted import ScriptedPolicy

    bench = load_script("twin_search")
    env = fixed_layout_env
    base = env.unwrapped
    obs, info = env.reset(seed=1_000_003)
    before = base.snapshot()
    exact = bench.TwinSearch(base, seed=5, floors=2).act(obs)
    blind = LookaheadPolicy(base, seed=5, floors=2).search(obs).action
    np.testing.assert_array_equal(exact, blind)
    twin = bench.TwinSearch(base, (0.002, 0.05), nominal_mass=True, seed=5, floors=2)
    twin.act(obs)
    after = base.snapshot()
    np.testing.assert_array_equal(after.physics, before.physics)
    assert (base.mass, base.floor_friction) == (info["mass"], info["floor_friction"])
    unsearched = bench.TwinSearch(base, seed=5, floors=2, search_steps=0).act(obs)
    np.testing.assert_array_equal(unsearched, ScriptedPolicy().act(obs))
    with pytest.raises(ValueError, match="floors must be >= 1"):
        bench.TwinSearch(base, floors=0)
    a = [{"success": s} for s in (True, True, False, True)]
    b = [{"success": s} for s in (False, True, False, False)]
    assert bench.paired(a, b) == (0.5, pytest.approx(np.std([1, 0, 0, 1], ddof=1) / 2))


def test_twin_search_spread_starts_each_floor_from_its_own_draw(fixed_layout_env, monkeypatch):
    from sadem.policies.lookahead import LookaheadPolicy

    bench = load_script("twin_search")
    env = fixed_layout_env
    base = env.unwrapped
    obs, _ = env.reset(seed=1_000_003)
    before = base.snapshot()
    exact = bench.TwinSearch(base, seed=5, floors=2, spread=True).act(obs)
    blind = LookaheadPolicy(base, seed=5, floors=2).search(obs).action
    np.testing.assert_array_equal(exact, blind)

    starts = []
    rollout = LookaheadPolicy.rollout

    def spy(self, snapshot, obs, action, turned=False, floor=None):
        starts.append((floor, snapshot.physics.copy()))
        return rollout(self, snapshot, obs, action, turned, floor)

    monkeypatch.setattr(LookaheadPolicy, "rollout", spy)
    twin = bench.TwinSearch(base, (0.002, 0.05), seed=5, floors=2, candidates=2, spread=True)
    twin.act(obs)
    by_floor = {}
    for floor, physics in starts:
        if floor is not None:
            by_floor.setdefault(floor, []).append(physics)
    assert len(by_floor) == 2
    first, second = by_floor.values()
    assert len(first) > 1 and all(np.array_equal(first[0], p) for p in first)
    assert not np.array_equal(first[0], second[0])
    assert not np.array_equal(first[0], before.physics)
    assert twin._starts == {}
    np.testing.assert_array_equal(base.snapshot().physics, before.physics)
