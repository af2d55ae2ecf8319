"""Stable-Baselines3 callbacks of a training run: checkpoints, periodic evaluation,
stop on a signal, progress bar."""

from __future__ import annotations

import json
import signal
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
from stable_baselines3.common.callbacks import BaseCallback
from tqdm.auto import tqdm

from sadem.agents.checkpoint import save_checkpoint, write_latest
from sadem.core.io import atomic_path
from sadem.evaluation.rollout import EpisodeResult, Record, evaluate
from sadem.policies.checkpoint import CheckpointPolicy
from sadem.training.run import REPLAY_BUFFER, RunConfig


def write_checkpoint(model: Any, run_dir: Path, run: RunConfig) -> Path:
    """Save model, replay buffer and the ``latest.json`` pointer; returns the model path."""
    steps = int(model.num_timesteps)
    ckpt = save_checkpoint(
        model, run_dir / "checkpoints" / f"model_{steps}.zip", run.preset, run.trained_on()
    )
    with atomic_path(run_dir / REPLAY_BUFFER) as tmp:
        model.save_replay_buffer(tmp)
    write_latest(run_dir, ckpt, steps)
    return ckpt


class ProgressBar(BaseCallback):
    """A tqdm bar over environment steps.

    Redrawn at most every 0.5 s on a terminal and once a minute into a file (a run's log
    under ``nohup`` would otherwise grow by a line per step).
    """

    def __init__(self, total: int, initial: int = 0) -> None:
        super().__init__()
        interval = 0.5 if sys.stderr.isatty() else 60.0
        self.bar = tqdm(
            total=total, initial=initial, desc="train", unit="step", mininterval=interval
        )

    def _on_step(self) -> bool:
        self.bar.update(self.num_timesteps - self.bar.n)
        return True

    def _on_training_end(self) -> None:
        self.bar.close()


class StopOnSignal(BaseCallback):
    """Ends ``learn()`` after the current env step on SIGINT / SIGTERM, so that the run's
    final checkpoint is written (an interrupted run resumes where it stopped)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        super().__init__()
        self.requested: int | None = None
        self._previous: dict[int, Any] = {}

    def _request(self, signum: int, frame: Any) -> None:
        self.requested = signum

    def _on_training_start(self) -> None:
        self._previous = {sig: signal.signal(sig, self._request) for sig in self.SIGNALS}

    def _on_step(self) -> bool:
        return self.requested is None

    def _on_training_end(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


class _Periodic(BaseCallback):
    """Runs :meth:`fire` every ``every`` env steps, aligned to multiples of ``every``
    (also after a resume at an odd step count)."""

    def __init__(self, every: int) -> None:
        super().__init__()
        self.every = every
        self.last = 0

    def _on_training_start(self) -> None:
        self.last = self.num_timesteps - self.num_timesteps % self.every

    def _on_step(self) -> bool:
        if self.num_timesteps - self.last >= self.every:
            self.last = self.num_timesteps
            self.fire()
        return True

    def fire(self) -> None:
        raise NotImplementedError


class Checkpoint(_Periodic):
    """Checkpoint (model, replay buffer, pointer) every ``every`` steps and at the end."""

    def __init__(self, run_dir: Path, run: RunConfig) -> None:
        super().__init__(run.checkpoint_every)
        self.run_dir, self.run = run_dir, run

    def fire(self) -> None:
        write_checkpoint(self.model, self.run_dir, self.run)

    def _on_training_end(self) -> None:
        if self.num_timesteps != self.last:
            self.fire()


class PeriodicEval(_Periodic):
    """Greedy evaluation every ``every`` steps, logged and appended to evals.jsonl;
    ``record`` makes an episode's record (see :func:`~sadem.evaluation.rollout.evaluate`)."""

    def __init__(
        self,
        make_env: Callable[[], gym.Env],
        run_dir: Path,
        every: int,
        episodes: int,
        seed: int,
        record: Record = EpisodeResult.record,
    ) -> None:
        super().__init__(every)
        self.make_env, self.run_dir = make_env, run_dir
        self.episodes, self.seed, self.record = episodes, seed, record
        self.env: gym.Env | None = None

    def fire(self) -> None:
        if self.env is None:
            self.env = self.make_env()
        policy = CheckpointPolicy(self.model)
        result = evaluate(policy, self.env, self.episodes, self.seed, record=self.record)
        for key in ("success_rate", "success_rate_rigid", "success_rate_soft"):
            if result[key] is not None:
                self.logger.record(f"eval/{key}", result[key])
        self.logger.record("eval/mean_final_distance", result["mean_final_distance"])
        row = {"steps": self.num_timesteps, **{k: v for k, v in result.items() if k != "records"}}
        with open(self.run_dir / "evals.jsonl", "a") as f:
            f.write(json.dumps(row) + "\n")

    def _on_training_end(self) -> None:
        if self.env is not None:
            self.env.close()
