"""The training loop of the low-level agent: a new run, a resumed one, or one started
from another run's networks. Read top to bottom: settings, model, callbacks, learn."""

from __future__ import annotations

import json
import signal
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback, CallbackList

from sadem.agents.checkpoint import latest_checkpoint, load_low_level
from sadem.agents.config import AgentConfig, algorithm_class, get_preset, make_model
from sadem.core.io import atomic_write_text
from sadem.core.provenance import versions
from sadem.evaluation.rollout import EpisodeResult
from sadem.training.callbacks import Checkpoint, PeriodicEval, ProgressBar, StopOnSignal
from sadem.training.demonstrations import Demonstrations, Transitions, fill_buffer
from sadem.training.run import (
    CONFIG,
    DECIDE,
    MANIPULATE,
    RECORDS,
    REPLAY_BUFFER,
    WORLD,
    RunConfig,
    ablated,
    env_factory,
    load_run_config,
    make_vec,
    read_config,
)

EVAL_SEED_OFFSET = 10**6
"""Periodic evaluations use seeds from ``run.seed + EVAL_SEED_OFFSET``: validation scenes."""


def load_networks(model: Any, checkpoint: Path, preset: str) -> dict[str, Any]:
    """Copy the networks of ``checkpoint`` into ``model`` (same preset and spaces).

    Returns ``{"checkpoint": path, "steps": its step count}``. A missing file, another
    preset, other observation or action spaces, or other network sizes raise ValueError
    naming the checkpoint, and ``model`` is left as it was.
    """
    checkpoint = Path(checkpoint)
    if not checkpoint.is_file():
        raise ValueError(f"checkpoint {checkpoint} to start from does not exist")
    source = load_low_level(checkpoint, preset).model
    for name in ("observation_space", "action_space"):
        if getattr(source, name) != getattr(model, name):
            raise ValueError(
                f"checkpoint {checkpoint} has {name} {getattr(source, name)}, this run "
                f"{getattr(model, name)}"
            )
    state = source.policy.state_dict()
    shapes = {k: tuple(v.shape) for k, v in state.items()}
    if shapes != {k: tuple(v.shape) for k, v in model.policy.state_dict().items()}:
        raise ValueError(f"checkpoint {checkpoint} has other network sizes than this run")
    model.policy.load_state_dict(state)
    return {"checkpoint": str(checkpoint), "steps": int(source.num_timesteps)}


def _transitions(path: Path, run: RunConfig, agent: AgentConfig, search: bool) -> Transitions:
    """The demonstrated (or ``search``) transitions of ``path`` as ``run``'s agent sees
    them (:meth:`~sadem.training.demonstrations.Transitions.for_agent`). A file recorded
    with or without returns between steps serves only runs of the same kind."""
    demos = Demonstrations.load(path)
    if run.env in (DECIDE, MANIPULATE) and demos.config.env_id != run.env:
        raise ValueError(
            f"{path} holds {demos.config.env_id} transitions (demonstrator "
            f"{demos.config.policy!r}), this run trains on {run.env}"
        )
    if demos.config.adhesive != run.adhesive:
        raise ValueError(
            f"{path} was recorded with adhesive={demos.config.adhesive}, this run has "
            f"adhesive={run.adhesive} (build it with the run's setting: sadem demos build "
            f"{'--adhesive' if run.adhesive else 'without --adhesive'})"
        )
    if search and not len(demos.search):
        raise ValueError(
            f"{path} holds no search transitions (build it with --policy lookahead --keep-search)"
        )
    kept = (demos.search if search else demos.demonstrated).for_agent(
        run.action_type, agent.action_mode
    )
    if not len(kept):
        what = "search transitions" if search else "demonstrations"
        raise ValueError(f"{path} holds no {what} of action type {run.action_type!r}")
    return kept


def demonstration_buffer(model: Any, paths: list[Path], run: RunConfig, agent: AgentConfig) -> Any:
    """A replay buffer of ``model``'s kind holding the demonstrations of ``paths``."""
    demos = Transitions.concatenate([_transitions(p, run, agent, search=False) for p in paths])
    if agent.algorithm == "td3":
        from stable_baselines3.common.buffers import DictReplayBuffer

        kind, kwargs = DictReplayBuffer, {}
    else:
        from sadem.agents.buffers import HybridReplayBuffer

        # Demonstrations keep their goals: the BC and margin terms rank their actions.
        kind, kwargs = HybridReplayBuffer, {**model.replay_buffer_kwargs, "relabel_ratio": 0.0}
    buffer = kind(
        len(demos),
        model.observation_space,
        model.action_space,
        device=model.device,
        n_envs=1,
        **kwargs,
    )
    fill_buffer(buffer, demos)
    return buffer


def add_search_transitions(model: Any, path: Path, run: RunConfig, agent: AgentConfig) -> int:
    """Add the search transitions of demonstration file ``path`` to ``model``'s replay
    buffer; returns their number. A file without them raises ValueError naming it."""
    search = _transitions(path, run, agent, search=True)
    fill_buffer(model.replay_buffer, search)
    return len(search)


def train(
    run: RunConfig | None,
    run_dir: Path,
    agent: AgentConfig | None = None,
    resume: bool = False,
    progress: bool = True,
    critic_updates_per_step: float | None = None,
    init_from: Path | None = None,
    overrides: dict[str, Any] | None = None,
) -> Any:
    """Train a new low-level agent in ``run_dir``, or, with ``resume``, continue one.

    A new run takes ``run`` and ``agent`` (default: ``run.preset``'s preset). A resumed
    run keeps the settings saved in its ``config.json``; ``overrides`` (RunConfig
    fields, e.g. ``{"total_steps": 500_000}``) change the ones given, and
    ``critic_updates_per_step`` the update ratio (the actor follows at the same actor :
    critic ratio), both from the next step on; config.json's ``changes`` list says what
    changed at which step.

    ``init_from`` (new runs only): a checkpoint whose networks (actors, critics and their
    targets) the run starts from, e.g. the single-object agent for the cuboid set. The
    optimizers, the replay buffer and the step count start afresh; config.json records
    the checkpoint and its step count under ``init_from``.
    """
    run_dir = Path(run_dir)
    overrides = dict(overrides or {})
    if resume:
        if init_from is not None:
            raise ValueError("init_from applies to new runs; a resumed run keeps its networks")
        saved = read_config(run_dir)
        saved_run, agent = load_run_config(run_dir)
        if saved_run.world != WORLD:
            raise ValueError(
                f"run {run_dir} was trained in world {saved_run.world}, and this package "
                f"simulates world {WORLD}: start a new run (--init-from one of its "
                "checkpoints keeps its networks)"
            )
        if overrides.get("preset", saved_run.preset) != saved_run.preset:
            raise ValueError(
                f"run {run_dir} was trained with preset {saved_run.preset!r}, not "
                f"{overrides['preset']!r}"
            )
        run = replace(saved_run, **overrides)
        config = {**saved, "run": asdict(run)}
        changes = list(saved.get("changes", []))
    else:
        run = replace(run or RunConfig(), **overrides)
        if run.world != WORLD:
            raise ValueError(f"a new run is trained in world {WORLD}, not {run.world!r}")
        agent = ablated(agent or get_preset(run.preset), run.ablation)
        if (run_dir / CONFIG).exists():
            raise ValueError(f"{run_dir} already holds a run; use --resume to continue it")
        if critic_updates_per_step is not None:
            agent = agent.with_critic_updates(critic_updates_per_step)
        config = {"run": asdict(run), "agent": agent.to_dict(), "versions": versions()}
        changes = []

    env = make_vec(run, agent, seed=run.seed)
    tb = str(run_dir / "tb")
    if resume:
        ckpt, done = latest_checkpoint(run_dir)
        model = algorithm_class(run.preset).load(ckpt, env=env, tensorboard_log=tb)
        model.load_replay_buffer(run_dir / REPLAY_BUFFER)
        change: dict[str, Any] = {
            k: v for k, v in asdict(run).items() if v != getattr(saved_run, k)
        }
        if (
            critic_updates_per_step is not None
            and critic_updates_per_step != model.critic_updates_per_step
        ):
            # The networks, optimizers and buffer are unaffected; the actor : critic ratio
            # (and so TD3's policy delay) stays.
            agent = agent.with_critic_updates(critic_updates_per_step)
            model.critic_updates_per_step = agent.critic_updates_per_step
            model.actor_updates_per_step = agent.actor_updates_per_step
            change["critic_updates_per_step"] = model.critic_updates_per_step
            change["actor_updates_per_step"] = model.actor_updates_per_step
            config["agent"] = agent.to_dict()
        if versions() != config.get("versions"):
            change["versions"] = versions()
        if change:
            changes.append({"steps": done, **change})
    else:
        model = make_model(agent, env, seed=run.seed, tensorboard_log=tb)
        if agent.demo_ratio > 0.0 and not run.demo_files():
            raise ValueError("demo_ratio > 0 needs demonstrations (--demos FILE)")
        if init_from is not None:
            config["init_from"] = load_networks(model, init_from, run.preset)
        if run.search_data:
            config["search_transitions"] = add_search_transitions(
                model, Path(run.demo_files()[0]), run, agent
            )
        done = 0
    demo_paths = [Path(p) for p in run.demo_files()]
    if demo_paths:
        model.set_demonstrations(demonstration_buffer(model, demo_paths, run, agent))
    run_dir.mkdir(parents=True, exist_ok=True)
    if changes:
        config["changes"] = changes
    atomic_write_text(run_dir / CONFIG, json.dumps(config, indent=2))

    stop = StopOnSignal()
    callbacks: list[BaseCallback] = [stop, Checkpoint(run_dir, run)]
    if run.eval_every > 0 and run.eval_episodes > 0:
        eval_seed = run.seed + EVAL_SEED_OFFSET
        callbacks.append(
            PeriodicEval(
                env_factory(run, agent),
                run_dir,
                run.eval_every,
                run.eval_episodes,
                eval_seed,
                RECORDS.get(run.env, EpisodeResult.record),
            )
        )
    if progress:
        callbacks.append(ProgressBar(run.total_steps, initial=done))
    remaining = run.total_steps - done
    if remaining > 0:
        model.learn(
            remaining,
            callback=CallbackList(callbacks),
            reset_num_timesteps=not resume,
            tb_log_name="high" if run.env == DECIDE else "low",
        )
    env.close()
    if stop.requested is not None:
        name = signal.Signals(stop.requested).name
        print(f"stopped by {name} at {model.num_timesteps} steps; checkpoint written")
    return model
