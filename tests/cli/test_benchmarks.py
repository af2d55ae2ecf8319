"""The benchmark scripts that back a current figure, on small inputs."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sadem.training.run import RunConfig

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"


def load_script(name: str):
    spec = importlib.util.spec_from_file_location(name, BENCHMARKS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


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
    # A soft box that the scripted push does not finish: each floor tries more candidates.
    obs, _ = env.reset(seed=1_000_003, options={"stiffness": "soft", "k_s": 150.0})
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
