"""The lookahead demonstrator: it leaves the env as it found it, never does worse than the
scripted strategies on a scene, and does better on some."""

import json

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import sadem  # noqa: F401  (registers the envs)
from sadem.envs.manipulate import STATE_SPEC
from sadem.evaluation.rollout import run_episode
from sadem.policies.lookahead import LookaheadPolicy
from sadem.policies.scripted import ScriptedPolicy

SEEDS = range(1_000_000, 1_000_008)


@pytest.fixture(scope="module")
def env():
    env = gym.make("sadem/Manipulate-v0", objects="single", n_object_points=64, n_env_points=64)
    yield env
    env.close()


def _state(env) -> np.ndarray:
    m, d = env.unwrapped._scene.model, env.unwrapped._scene.data
    state = np.empty(mujoco.mj_stateSize(m, STATE_SPEC))
    mujoco.mj_getState(m, d, state, STATE_SPEC)
    return state


def test_act_leaves_the_env_in_the_state_it_found(env):
    policy = LookaheadPolicy(env.unwrapped, candidates=3, search_steps=1)
    obs, _ = env.reset(seed=SEEDS[0])
    before, steps = _state(env), env.unwrapped._steps
    action = policy.act(obs)
    assert policy.rollouts >= 1
    np.testing.assert_array_equal(_state(env), before)
    assert env.unwrapped._steps == steps and action.shape == (4,)


def test_it_succeeds_wherever_the_scripted_strategies_do_and_in_a_scene_they_fail(env):
    policy = LookaheadPolicy(env.unwrapped, candidates=8, search_steps=2)
    scripted = [run_episode(env, ScriptedPolicy(), seed).info["is_success"] for seed in SEEDS]
    lookahead = [run_episode(env, policy, seed).info["is_success"] for seed in SEEDS]
    assert not all(scripted), "the scenes must include one the scripted strategies fail"
    assert all(la for s, la in zip(scripted, lookahead, strict=True) if s)
    assert sum(lookahead) > sum(scripted)


def test_a_wrapped_env_is_refused(env):
    with pytest.raises(TypeError, match="unwrapped ManipulateEnv"):
        LookaheadPolicy(env)
    with pytest.raises(ValueError, match="candidates and search_steps must be >= 0"):
        LookaheadPolicy(env.unwrapped, candidates=-1)


def test_search_tries_the_given_actions_and_returns_the_whole_rollout(env):
    policy = LookaheadPolicy(env.unwrapped, candidates=0)
    obs, _ = env.reset(seed=SEEDS[1])
    for _ in range(2):  # search at a later step too, where act would not
        obs, *_ = env.step(ScriptedPolicy().act(obs))
    before = _state(env)
    student = np.r_[0.0, 0.0, 0.0, -1.0].astype(np.float32)  # the first point, pushed down
    result = policy.search(obs, also=[student])
    np.testing.assert_array_equal(_state(env), before)
    if policy.rollouts == 1:
        assert result.outcome.success  # the base action's rollout succeeded: no more tried
    else:
        assert policy.rollouts == 2  # the base action, then the given one; none drawn
    first = result.rollout[0]
    assert first[0] is obs and np.array_equal(first[1], result.action)
    assert result.rollout[-1][4] or result.rollout[-1][5]  # it runs to the episode's end
    ends = [t[4] or t[5] for t in result.rollout[:-1]]
    assert not any(ends)
    for earlier, later in zip(result.rollout, result.rollout[1:], strict=False):
        assert earlier[3] is later[0]  # one step's next observation is the next one's


def test_outcomes_rank_successes_by_speed_and_failures_by_distance():
    from sadem.policies.lookahead import RolloutOutcome

    fast, slow = RolloutOutcome(True, 0.02, 2), RolloutOutcome(True, 0.01, 5)
    near, far = RolloutOutcome(False, 0.03, 2), RolloutOutcome(False, 0.2, 9)
    assert fast.better_than(slow) and not slow.better_than(fast)
    assert slow.better_than(near) and near.better_than(far) and far.better_than(None)
    assert RolloutOutcome(False, 0.03, 9).better_than(RolloutOutcome(False, 0.04, 1))


def test_an_exhaustive_search_tries_every_candidate_and_keeps_the_fastest_success(env):
    for seed in SEEDS:
        obs, _ = env.reset(seed=seed)
        first = LookaheadPolicy(env.unwrapped, candidates=6, seed=1)
        found = first.search(obs)
        if found.outcome.success:
            break
    exhaustive = LookaheadPolicy(env.unwrapped, candidates=6, seed=1, exhaustive=True)
    before = _state(env)
    best = exhaustive.search(obs)
    np.testing.assert_array_equal(_state(env), before)
    assert exhaustive.rollouts == 7 >= first.rollouts
    assert best.outcome.success and best.outcome.steps <= found.outcome.steps
    assert len(best.rollout) == best.outcome.steps


def test_a_robust_search_asks_every_rollout_of_an_action_to_succeed(env):
    # At each scene's first step: the plain search tries the base action first; the robust
    # one rolls every action out K times and keeps the base action only if all K succeed.
    K = 3
    for seed in SEEDS[:4]:
        obs, _ = env.reset(seed=seed)
        before = _state(env)
        plain = LookaheadPolicy(env.unwrapped, candidates=4, seed=seed)
        robust = LookaheadPolicy(env.unwrapped, candidates=4, seed=seed, robust=K)
        exact, chosen = plain.search(obs), robust.search(obs)
        np.testing.assert_array_equal(_state(env), before)
        assert robust.rollouts % K == 0 and robust.rollouts >= K
        base = ScriptedPolicy().act(obs)
        if robust.rollouts == K:
            # Stopped at the base action: its exact rollout succeeded, so the plain one too.
            np.testing.assert_array_equal(chosen.action, base)
            assert chosen.outcome.success and plain.rollouts == 1
        if not exact.outcome.success:
            assert robust.rollouts == K * 5  # nothing succeeds exactly: every action tried
    with pytest.raises(ValueError, match="robust counts rollouts per action"):
        LookaheadPolicy(env.unwrapped, robust=0)


def test_a_turned_rollout_is_the_exact_one_at_a_zero_angle(env):
    obs, _ = env.reset(seed=SEEDS[2])
    policy = LookaheadPolicy(env.unwrapped, robust=2, robust_angle=0.0)
    snapshot = env.unwrapped.snapshot()
    action = ScriptedPolicy().act(obs)
    exact, _ = policy.rollout(snapshot, obs, action)
    assert policy.rollout(snapshot, obs, action, turned=True)[0].success == exact.success


def test_a_search_blind_to_the_friction_scores_on_its_floors_and_reports_the_own_one(env):
    K = 2
    for seed in SEEDS[:4]:
        obs, info = env.reset(seed=seed)
        before = _state(env)
        blind = LookaheadPolicy(env.unwrapped, candidates=3, seed=seed, floors=K)
        result = blind.search(obs)
        np.testing.assert_array_equal(_state(env), before)
        assert env.unwrapped.floor_friction == info["floor_friction"]
        # K rollouts per action scored, then the chosen one once on the episode's floor.
        assert (blind.rollouts - 1) % K == 0 and blind.rollouts > K
        exact, _ = blind.rollout(env.unwrapped.snapshot(), obs, result.action)
        assert exact == result.outcome and len(result.rollout) == exact.steps
        if blind.rollouts == K + 1:  # the scripted action succeeded on every floor
            np.testing.assert_array_equal(result.action, ScriptedPolicy().act(obs))
    with pytest.raises(ValueError, match="excludes robust"):
        LookaheadPolicy(env.unwrapped, floors=2, robust=3)


def test_a_rollout_on_another_floor_leaves_the_episode_its_own(env):
    changed = []
    for seed in SEEDS[:4]:
        obs, info = env.reset(seed=seed)
        policy = LookaheadPolicy(env.unwrapped)
        snapshot = env.unwrapped.snapshot()
        action = ScriptedPolicy().act(obs)
        exact, _ = policy.rollout(snapshot, obs, action)
        same, _ = policy.rollout(snapshot, obs, action, floor=info["floor_friction"])
        slippery, _ = policy.rollout(snapshot, obs, action, floor=0.2)
        assert same == exact and env.unwrapped.floor_friction == info["floor_friction"]
        changed.append(slippery != exact)
    assert any(changed)


def test_eval_low_runs_the_blind_lookahead_and_refuses_floors_for_another_policy(capsys):
    from sadem.cli import main

    argv = ["eval", "low", "--objects", "single", "--episodes", "1", "--json", "--floors", "2"]
    assert main([*argv, "--baseline", "lookahead", "--seed", str(SEEDS[0])]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["episodes"] == 1
    assert main([*argv, "--baseline", "scripted"]) != 0
    err = capsys.readouterr().err
    assert "--floors applies to --baseline lookahead or twin, got --floors 2" in err
