"""Demonstrations: recorded, resumed, loaded into a buffer, mixed into batches, cloned."""

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3.common.env_util import make_vec_env

import sadem  # noqa: F401  (registers the envs)
from sadem.agents.checkpoint import save_checkpoint
from sadem.agents.config import get_preset, make_model
from sadem.cli import main
from sadem.policies.checkpoint import CheckpointPolicy
from sadem.training.demonstrations import (
    DemonstrationConfig,
    Demonstrations,
    build_demonstrations,
)
from sadem.training.loop import demonstration_buffer, train
from sadem.training.run import RunConfig

CONFIG = DemonstrationConfig(n_object_points=32, n_env_points=32, episodes=3, keep="all")
LOOKAHEAD = DemonstrationConfig(
    n_object_points=32, n_env_points=32, episodes=2, keep="all", policy="lookahead", search_steps=1
)


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    path = tmp_path_factory.mktemp("demos") / "d.npz"
    build_demonstrations(path, CONFIG, progress=False)
    return path


def test_a_build_resumes_and_extends_and_refuses_other_settings(demos, tmp_path):
    first = Demonstrations.load(demos)
    assert first.episodes_played == first.episodes_kept == 3
    assert (
        len(first)
        == len(first.demonstrated.rewards)
        == first.demonstrated.obs["object_points"].shape[0]
        >= 3
    )
    assert (
        first.demonstrated.dones.sum() + first.demonstrated.timeouts.sum() == 3
    )  # one end per episode
    copy = tmp_path / "d.npz"
    copy.write_bytes(demos.read_bytes())
    more = build_demonstrations(
        copy, DemonstrationConfig(**{**vars(CONFIG), "episodes": 4}), progress=False
    )
    assert more.episodes_played == 4 and len(more) > len(first)
    np.testing.assert_array_equal(
        more.demonstrated.actions[: len(first)], first.demonstrated.actions
    )
    other = DemonstrationConfig(**{**vars(CONFIG), "layout": "random"})
    with pytest.raises(ValueError, match="layout: 'fixed' in the file, 'random' asked"):
        build_demonstrations(copy, other, progress=False)
    (tmp_path / "junk.npz").write_bytes(b"junk")
    with pytest.raises(ValueError, match="junk.npz is not a sadem demonstration file"):
        Demonstrations.load(tmp_path / "junk.npz")


def model_with(demos, **agent):
    env = make_vec_env(
        lambda: gym.make("sadem/Manipulate-v0", n_object_points=32, n_env_points=32), seed=0
    )
    model = make_model(get_preset("cpu", buffer_size=500, learning_starts=8, **agent), env, seed=0)
    model.set_demonstrations(demonstration_buffer(model, [demos], RunConfig(), get_preset("cpu")))
    return model


def test_batches_mix_demonstrations_and_online_data(demos):
    model = model_with(demos, demo_ratio=0.5)
    model.learn(10)  # some online data
    batch, n_demo = model._sample(16)
    assert n_demo == 8 and batch.actions.shape == (16, 4)
    recorded = {tuple(np.round(a, 5)) for a in Demonstrations.load(demos).demonstrated.actions}
    assert all(tuple(np.round(a, 5)) in recorded for a in batch.actions[:8].numpy())


def test_demonstrations_keep_their_goals_when_online_data_is_relabelled(demos):
    model = model_with(demos, demo_ratio=0.5, goal_relabel=1.0)
    assert model.replay_buffer.relabeling.ratio == 1.0
    assert model.demo_buffer.relabeling is None
    model.learn(20)
    batch, n_demo = model._sample(16)
    assert n_demo == 8 and torch.isfinite(batch.rewards).all()


def test_the_bc_term_pulls_the_actor_toward_the_demonstrated_directions(demos):
    model = model_with(demos, demo_ratio=0.5)
    buffer = model.demo_buffer
    samples = buffer.sample(16)
    obs = model.policy.batch(samples.observations, samples.geometry)
    before = model.bc_loss(obs, samples.actions, 16).item()
    optimizer = torch.optim.Adam(model.actor.parameters(), lr=1e-2)
    for _ in range(60):
        loss = model.bc_loss(obs, samples.actions, 16)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    assert model.bc_loss(obs, samples.actions, 16).item() < 0.5 * before


def test_the_margin_term_ranks_the_demonstrated_points_first(demos):
    model = model_with(demos, demo_ratio=0.5, margin_weight=1.0, margin=0.05)
    samples = model.demo_buffer.sample(16)
    obs = model.policy.batch(samples.observations, samples.geometry)

    def demonstrated_rank() -> float:
        """Mean number of points farther than 1 cm that the critic scores above the
        demonstrated one."""
        with torch.no_grad():
            q = model.critic(obs, model.actor(obs))[0]  # (16, M)
            index = samples.actions[:, :1].round().long()
            chosen = model.critic(obs, samples.actions[:, None, 1:], index=index)[0]
            points = samples.observations["object_points"].float()
            centre = points.gather(1, index[..., None].expand(-1, -1, 3))
            far = (points - centre).norm(dim=-1) > 0.01
            return float(((q > chosen) & far).sum(-1).float().mean())

    before = model.margin_loss(obs, samples, 16).item()
    rank_before = demonstrated_rank()
    optimizer = torch.optim.Adam(model.critic.parameters(), lr=1e-2)
    for _ in range(60):
        loss = model.margin_loss(obs, samples, 16)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    assert model.margin_loss(obs, samples, 16).item() < 0.5 * before
    assert demonstrated_rank() < 0.5 * rank_before
    with pytest.raises(ValueError, match="need margin_weight, margin and margin_radius >= 0"):
        model_with(demos, margin=-1.0)


def test_demonstrations_of_other_cloud_sizes_are_refused(demos):
    env = make_vec_env(lambda: gym.make("sadem/Manipulate-v0", n_object_points=64, n_env_points=64))
    model = make_model(get_preset("cpu"), env, seed=0)
    with pytest.raises(
        ValueError, match="'env_labels' of shape \\(32,\\), the agent expects \\(64,\\)"
    ):
        demonstration_buffer(model, [demos], RunConfig(), get_preset("cpu"))


def test_a_lookahead_build_records_its_demonstrator_and_refuses_another(tmp_path):
    path = tmp_path / "lookahead.npz"
    config = replace(LOOKAHEAD, candidates=2)
    demos = build_demonstrations(path, config, progress=False)
    assert demos.episodes_played == 2 and Demonstrations.load(path).config == config
    scripted = DemonstrationConfig(**{**vars(config), "policy": "scripted"})
    with pytest.raises(ValueError, match="policy: 'lookahead' in the file, 'scripted' asked"):
        build_demonstrations(path, scripted, progress=False)
    with pytest.raises(ValueError, match="unknown demonstrator 'oracle'"):
        DemonstrationConfig(policy="oracle")


def test_search_transitions_are_the_one_step_outcomes_at_each_searched_state(tmp_path):
    path = tmp_path / "search.npz"
    config = replace(LOOKAHEAD, candidates=3, keep_search=True)
    build_demonstrations(path, config, progress=False)
    demos = Demonstrations.load(path)
    shown, search = demos.demonstrated, demos.search
    # One searched state per episode (the first), up to 4 rollouts from it.
    starts = np.flatnonzero(np.r_[1.0, (shown.dones + shown.timeouts)[:-1]])
    assert len(starts) == 2 and 2 <= len(search) <= 8
    for key in ("object_points", "env_points"):
        states = {shown.obs[key][i].tobytes() for i in starts}
        assert {row.tobytes() for row in search.obs[key]} == states
    assert len({tuple(a) for a in search.actions}) > 2  # different actions at the same state
    # The demonstrated first step is one of them, with the same outcome (a snapshot replays).
    for i in starts:
        same = np.flatnonzero(
            (search.actions == shown.actions[i]).all(axis=1)
            & (search.obs["object_points"] == shown.obs["object_points"][i]).all(axis=(1, 2))
        )
        assert len(same) >= 1
        j = same[0]
        assert search.rewards[j] == pytest.approx(shown.rewards[i])
        np.testing.assert_allclose(
            search.next_obs["object_points"][j], shown.next_obs["object_points"][i], atol=1e-6
        )
    with pytest.raises(ValueError, match="keep_search needs the lookahead demonstrator"):
        DemonstrationConfig(keep_search=True)


def test_search_data_starts_the_replay_buffer_and_is_refused_without_it(tmp_path, demos):
    path = tmp_path / "search.npz"
    config = replace(LOOKAHEAD, episodes=1, candidates=3, keep_search=True)
    n_search = len(build_demonstrations(path, config, progress=False).search)
    agent = get_preset("cpu", learning_starts=100, n_object_points=32, n_env_points=32)
    run = RunConfig(
        objects="single",
        layout="fixed",
        total_steps=3,
        checkpoint_every=3,
        eval_every=0,
        demos=str(path),
        search_data=True,
    )
    model = train(run, tmp_path / "run", agent=agent, progress=False)
    assert model.replay_buffer.size() == n_search + 3
    actions = model.replay_buffer.actions[:n_search, 0]
    np.testing.assert_allclose(actions, Demonstrations.load(path).search.actions, atol=1e-6)
    with pytest.raises(ValueError, match="d.npz holds no search transitions"):
        train(
            RunConfig(**{**vars(run), "demos": str(demos)}),
            tmp_path / "other",
            agent=agent,
            progress=False,
        )
    with pytest.raises(ValueError, match="search_data needs one demonstration file"):
        RunConfig(search_data=True)


@pytest.mark.parametrize("mode", ["contact", "object-contact"])
def test_a_contact_agent_sees_each_demonstration_as_the_contact_naming_its_point(demos, mode):
    shown = Demonstrations.load(demos).demonstrated
    poke = shown.for_agent("poke", "point")
    assert len(poke) < len(shown) and (poke.obs["action_type"] == 0).all()
    as_contact = shown.for_agent("mixed", mode)
    assert as_contact.actions.shape == (len(shown), 6)
    assert (np.abs(as_contact.actions) <= 1.0).all()
    env = gym.make("sadem/Manipulate-v0", action_mode=mode).unwrapped
    for t in range(len(shown)):
        env._obs_points = shown.obs["object_points"][t].astype(np.float64)
        index, direction = env._parse_contact(as_contact.actions[t])
        a = shown.actions[t]
        assert index == round(a[0])
        np.testing.assert_allclose(direction, a[1:] / np.linalg.norm(a[1:]), atol=1e-6)
    env.close()


def test_a_regress_contact_run_learns_from_demonstrations_by_cloning_them(demos, tmp_path):
    agent = get_preset(
        "regress-object",
        learning_starts=4,
        n_object_points=32,
        n_env_points=32,
        demo_ratio=0.5,
        bc_weight=1.0,
    )
    run = RunConfig(total_steps=6, checkpoint_every=6, eval_every=0, demos=str(demos))
    model = train(run, tmp_path / "run", agent=agent, progress=False)
    batch, n_demo = model._sample(16)
    assert n_demo == 8 and batch.actions.shape == (16, 6)
    shown = Demonstrations.load(demos).demonstrated.for_agent("mixed", "object-contact")
    recorded = {tuple(np.round(a, 5)) for a in shown.actions}
    assert all(tuple(np.round(a, 5)) in recorded for a in batch.actions[:8].numpy())
    # Cloning alone (the critic's term off) brings the actor to the demonstrated actions.
    samples = model.demo_buffer.sample(16)

    def bc() -> torch.Tensor:
        return torch.nn.functional.mse_loss(model.actor(samples.observations), samples.actions)

    before = bc().item()
    optimizer = torch.optim.Adam(model.actor.parameters(), lr=1e-2)
    for _ in range(60):
        loss = bc()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    assert bc().item() < 0.5 * before
    with pytest.raises(ValueError, match="margin_weight 1.0 applies to the per-point agent"):
        train(run, tmp_path / "margin", agent=replace(agent, margin_weight=1.0), progress=False)


def test_demonstrations_serve_only_runs_with_the_same_returns_and_action_type(demos, tmp_path):
    agent = get_preset("cpu", learning_starts=100, n_object_points=32, n_env_points=32)
    run = RunConfig(total_steps=2, checkpoint_every=2, eval_every=0, demos=str(demos))
    with pytest.raises(
        ValueError, match="recorded with adhesive=False, this run has adhesive=True"
    ):
        train(replace(run, adhesive=True), tmp_path / "adhesive", agent=agent, progress=False)
    assert not (tmp_path / "adhesive").exists()
    adhesive = tmp_path / "adhesive.npz"
    argv = [
        "demos",
        "build",
        "--out",
        str(adhesive),
        "--adhesive",
        "--episodes",
        "1",
        "--keep",
        "all",
    ]
    assert main([*argv, "--n-object-points", "32", "--n-env-points", "32", "--no-progress"]) == 0
    assert Demonstrations.load(adhesive).config.adhesive
    adhesive_run = replace(run, adhesive=True, demos=str(adhesive))
    assert train(adhesive_run, tmp_path / "adhesive", agent=agent, progress=False).demo_buffer
    model = train(replace(run, action_type="poke"), tmp_path / "poke", agent=agent, progress=False)
    n_poke = int((Demonstrations.load(demos).demonstrated.obs["action_type"] == 0).sum())
    assert model.demo_buffer.size() == n_poke
    flips_only = tmp_path / "flips.npz"
    build_demonstrations(
        flips_only, replace(CONFIG, action_type="flip", episodes=1), progress=False
    )
    with pytest.raises(ValueError, match="flips.npz holds no demonstrations of action type 'poke'"):
        train(
            replace(run, action_type="poke", demos=str(flips_only)),
            tmp_path / "none",
            agent=agent,
            progress=False,
        )


@pytest.fixture(scope="module")
def student(tmp_path_factory):
    """An untrained agent of the 32-point clouds, as a checkpoint."""
    env = make_vec_env(
        lambda: gym.make("sadem/Manipulate-v0", n_object_points=32, n_env_points=32), seed=0
    )
    model = make_model(get_preset("cpu", buffer_size=100), env, seed=0)
    return save_checkpoint(model, tmp_path_factory.mktemp("student") / "s.zip", "cpu", {})


def test_corrections_sit_on_the_states_the_student_reaches(student, tmp_path):
    config = replace(
        CONFIG,
        episodes=2,
        policy="corrections",
        student=str(student),
        candidates=2,
        search_steps=3,
    )
    demos = build_demonstrations(tmp_path / "c.npz", config, progress=False)
    shown = demos.demonstrated
    ends = shown.dones + shown.timeouts
    # Every kept segment is a whole rollout: one end each, one per searched step.
    assert ends.sum() == demos.episodes_kept
    starts = np.flatnonzero(np.r_[1.0, ends[:-1]])
    # The student's own episodes, replayed: the segments start where it stood.
    policy = CheckpointPolicy.load(student)
    scene = {"objects": "single", "stiffness": "mixed", "layout": "fixed"}
    env = gym.make("sadem/Manipulate-v0", **scene, n_object_points=32, n_env_points=32)
    visited = []
    for i in range(2):
        obs, _ = env.reset(seed=config.seed + i)
        for _ in range(config.search_steps):
            visited.append(obs["object_points"].tobytes())
            obs, _, terminated, truncated, _ = env.step(policy.act(obs))
            if terminated or truncated:
                break
    env.close()
    assert [shown.obs["object_points"][i].tobytes() for i in starts] == visited


def test_corrections_refuse_a_student_of_other_settings(student, tmp_path):
    config = replace(
        CONFIG, episodes=1, policy="corrections", student=str(student), n_env_points=64
    )
    with pytest.raises(ValueError, match="needs n_env_points=32 \\(the build has 64\\)"):
        build_demonstrations(tmp_path / "c.npz", config, progress=False)
    assert not (tmp_path / "c.npz").exists()
    with pytest.raises(ValueError, match="corrections demonstrator, and only it, needs a student"):
        DemonstrationConfig(policy="corrections")


def test_demonstration_files_are_pooled(demos):
    one = Demonstrations.load(demos)
    model = model_with(demos)
    pooled = demonstration_buffer(model, [demos, demos], RunConfig(), get_preset("cpu"))
    assert pooled.size() == 2 * len(one)
    np.testing.assert_array_equal(
        pooled.actions[len(one) : 2 * len(one), 0], one.demonstrated.actions
    )
    assert RunConfig(demos=[str(demos), str(demos)]).demo_files() == [str(demos)] * 2
    with pytest.raises(ValueError, match="search_data needs one demonstration file"):
        RunConfig(demos=[str(demos), str(demos)], search_data=True)


def test_only_the_searching_demonstrators_search_exhaustively():
    with pytest.raises(ValueError, match="exhaustive applies to the lookahead and corrections"):
        DemonstrationConfig(exhaustive=True)
    assert DemonstrationConfig(policy="lookahead", exhaustive=True).exhaustive


def test_only_the_searching_demonstrators_ask_for_robust_successes():
    with pytest.raises(ValueError, match="robust applies to the lookahead and corrections"):
        DemonstrationConfig(robust=3)
    with pytest.raises(ValueError, match="must be >= 1, got 0"):
        DemonstrationConfig(policy="lookahead", robust=0)
    assert DemonstrationConfig(policy="lookahead", robust=3).robust == 3


def test_only_the_searching_demonstrators_search_blind_to_the_friction():
    with pytest.raises(ValueError, match="floors applies to the lookahead and corrections"):
        DemonstrationConfig(floors=4)
    with pytest.raises(ValueError, match="excludes robust > 1, got floors=4, robust=3"):
        DemonstrationConfig(policy="lookahead", floors=4, robust=3)
    assert DemonstrationConfig(policy="corrections", student="s.zip", floors=4).floors == 4
