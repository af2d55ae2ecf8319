"""Demonstrations for the replay buffer: whole episodes of a demonstrator.

The demonstrator is the scripted strategies (``policy="scripted"``) or the scripted
strategies improved by simulated rollouts (``policy="lookahead"``,
:class:`~sadem.policies.lookahead.LookaheadPolicy`: it succeeds wherever the scripted
strategies do, and in some scenes where they do not).

A demonstration file (``.npz``) holds raw transitions of ``sadem/Manipulate-v0``
(observations, actions, rewards, terminations) of the episodes that reached their target,
in the order they were played, plus what they were recorded with. It does not depend on
the agent preset: a run plans the backbone's geometry of each transition when it loads
the file (:func:`fill_buffer`), so one file serves every preset with the same cloud
sizes. Keeping only successful episodes scores a flip demonstration by its whole
episode, setup pushes included, not by its single greedy steps.

``build_demonstrations`` is resumable: it rewrites the file (atomically) every ``save_every``
episodes, and a rerun with the same settings continues after the last episode written.
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

from sadem.core.io import atomic_path, open_npz
from sadem.policies.base import Policy
from sadem.policies.lookahead import LookaheadPolicy
from sadem.policies.scripted import ScriptedPolicy

FORMAT = "sadem.demos/1"
DEMONSTRATORS = ("scripted", "lookahead")
SEED_BASE = 5_000_000
"""Demonstration scenes use seeds from here: far from training, validation (1e6) and
held-out (2e6) scenes."""


@dataclass(frozen=True)
class DemonstrationConfig:
    """What a demonstration file was recorded with; a resumed build must match it
    (``episodes`` may grow)."""

    objects: str = "single"
    stiffness: str = "mixed"
    action_type: str = "mixed"
    layout: str = "fixed"
    n_object_points: int = 128
    n_env_points: int = 128
    episodes: int = 1000
    seed: int = SEED_BASE
    policy: str = "scripted"
    keep: str = "success"
    candidates: int = 16
    """Lookahead only: actions tried besides the scripted one at each searched step."""
    search_steps: int = 3
    """Lookahead only: the steps of an episode at which it searches."""

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {self.episodes}")
        if self.keep not in ("success", "all"):
            raise ValueError(f"keep must be 'success' or 'all', got {self.keep!r}")
        if self.policy not in DEMONSTRATORS:
            raise ValueError(
                f"unknown demonstrator {self.policy!r}; use one of {list(DEMONSTRATORS)}"
            )


@dataclass
class Demonstrations:
    """Transitions: ``obs`` / ``next_obs`` ``{key: (T, ...)}``, ``actions (T, 4)``,
    ``rewards (T,)``, ``dones (T,)`` (terminated), ``timeouts (T,)`` (truncated);
    ``episodes_played`` episodes were played to get them."""

    config: DemonstrationConfig
    obs: dict[str, np.ndarray]
    next_obs: dict[str, np.ndarray]
    actions: np.ndarray
    rewards: np.ndarray
    dones: np.ndarray
    timeouts: np.ndarray
    episodes_played: int
    episodes_kept: int

    def __len__(self) -> int:
        return len(self.actions)

    def save(self, path: str | Path) -> None:
        arrays = {f"obs/{k}": v for k, v in self.obs.items()}
        arrays |= {f"next_obs/{k}": v for k, v in self.next_obs.items()}
        meta = {
            "format": FORMAT,
            "config": asdict(self.config),
            "episodes_played": self.episodes_played,
            "episodes_kept": self.episodes_kept,
        }
        with atomic_path(path) as tmp:
            np.savez_compressed(
                tmp,
                meta=np.array(json.dumps(meta)),
                actions=self.actions,
                rewards=self.rewards,
                dones=self.dones,
                timeouts=self.timeouts,
                **arrays,
            )

    @classmethod
    def load(cls, path: str | Path) -> Demonstrations:
        path = Path(path)
        what = "sadem demonstration file (sadem demos build writes one)"
        with open_npz(path, what, ("meta", "actions")) as data:
            meta = json.loads(str(data["meta"]))
            if meta.get("format") != FORMAT:
                raise ValueError(f"{path} has format {meta.get('format')!r}, expected {FORMAT!r}")

            def group(prefix: str) -> dict[str, np.ndarray]:
                return {k.split("/", 1)[1]: data[k] for k in data.files if k.startswith(prefix)}

            return cls(
                DemonstrationConfig(**meta["config"]),
                group("obs/"),
                group("next_obs/"),
                data["actions"],
                data["rewards"],
                data["dones"],
                data["timeouts"],
                int(meta["episodes_played"]),
                int(meta["episodes_kept"]),
            )


def _empty(config: DemonstrationConfig) -> Demonstrations:
    return Demonstrations(
        config, {}, {}, np.zeros((0, 4), np.float32), *(np.zeros(0) for _ in range(3)), 0, 0
    )


def _append(
    demos: Demonstrations, episodes: list[list[tuple[dict, np.ndarray, float, dict, bool, bool]]]
) -> None:
    """Add the transitions ``(obs, action, reward, next_obs, done, timeout)`` of
    ``episodes`` (one concatenation per array, whatever their number)."""
    steps = [t for episode in episodes for t in episode]
    if not steps:
        return
    for key in steps[0][0]:
        for store, column in ((demos.obs, 0), (demos.next_obs, 3)):
            rows = np.stack([np.asarray(t[column][key]) for t in steps])
            store[key] = rows if key not in store else np.concatenate([store[key], rows])
    demos.actions = np.concatenate([demos.actions, np.stack([t[1] for t in steps])])
    demos.rewards = np.concatenate([demos.rewards, [t[2] for t in steps]])
    demos.dones = np.concatenate([demos.dones, [float(t[4]) for t in steps]])
    demos.timeouts = np.concatenate([demos.timeouts, [float(t[5]) for t in steps]])


def _demonstrator(env: gym.Env, config: DemonstrationConfig, seed: int) -> Policy:
    """The demonstrator of one scene; the lookahead's candidates are drawn from the
    scene's ``seed``, so a scene gets the same ones however the build was resumed."""
    if config.policy == "lookahead":
        return LookaheadPolicy(
            env.unwrapped,
            candidates=config.candidates,
            search_steps=config.search_steps,
            seed=seed,
        )
    return ScriptedPolicy()


def build_demonstrations(
    path: str | Path, config: DemonstrationConfig, save_every: int = 50, progress: bool = True
) -> Demonstrations:
    """Play ``config.episodes`` episodes of the demonstrator (seeds ``config.seed + i``)
    and write the kept ones to ``path``; continues an existing file of the same config."""
    path = Path(path)
    if path.is_file():
        demos = Demonstrations.load(path)
        mine, theirs = asdict(config), asdict(demos.config)
        # More episodes extend a file; any other setting makes another file.
        diff = [
            f"{k}: {theirs[k]!r} in the file, {mine[k]!r} asked"
            for k in mine
            if k != "episodes" and mine[k] != theirs[k]
        ]
        if diff:
            raise ValueError(f"{path} was built with other settings ({'; '.join(diff)})")
        demos.config = config
    else:
        demos = _empty(config)
    env = gym.make(
        "sadem/Manipulate-v0",
        objects=config.objects,
        stiffness=config.stiffness,
        action_type=config.action_type,
        layout=config.layout,
        n_object_points=config.n_object_points,
        n_env_points=config.n_env_points,
    )
    pending: list = []
    todo = range(demos.episodes_played, config.episodes)
    # Redrawn once a minute into a log file (a line per episode otherwise).
    bar = tqdm(
        todo,
        desc="demos",
        disable=not progress,
        initial=demos.episodes_played,
        total=config.episodes,
        mininterval=0.5 if sys.stderr.isatty() else 60.0,
    )
    try:
        for i in bar:
            episode = []
            obs, _ = env.reset(seed=config.seed + i)
            policy = _demonstrator(env, config, config.seed + i)
            done = False
            while not done:
                action = np.asarray(policy.act(obs), dtype=np.float32)
                next_obs, reward, terminated, truncated, info = env.step(action)
                episode.append((obs, action, float(reward), next_obs, terminated, truncated))
                obs, done = next_obs, terminated or truncated
            demos.episodes_played += 1
            if config.keep == "all" or info["is_success"]:
                pending.append(episode)
                demos.episodes_kept += 1
            bar.set_postfix(
                kept=demos.episodes_kept, transitions=len(demos) + sum(map(len, pending))
            )
            if demos.episodes_played % save_every == 0:
                _append(demos, pending)
                pending = []
                demos.save(path)
    finally:
        env.close()
    _append(demos, pending)
    demos.save(path)
    return demos


def fill_buffer(buffer: Any, demos: Demonstrations) -> None:
    """Add every transition of ``demos`` to a :class:`~sadem.agents.td3.HybridReplayBuffer`
    (one env), planning its geometry with the buffer's backbone and frame."""
    if buffer.n_envs != 1:
        raise ValueError(f"a demonstration buffer holds one env, got n_envs={buffer.n_envs}")
    spaces = buffer.observation_space.spaces
    for key, space in spaces.items():
        shape = demos.obs[key].shape[1:] if key in demos.obs else None
        if shape != space.shape:
            raise ValueError(
                f"demonstrations have {key!r} of shape {shape}, the agent expects {space.shape} "
                f"(record them with the preset's cloud sizes)"
            )
    for t in range(len(demos)):
        obs = {k: v[t : t + 1] for k, v in demos.obs.items()}
        nxt = {k: v[t : t + 1] for k, v in demos.next_obs.items()}
        info = [{"TimeLimit.truncated": bool(demos.timeouts[t])}]
        done = np.array([demos.dones[t] or demos.timeouts[t]])
        buffer.add(obs, nxt, demos.actions[t : t + 1], demos.rewards[t : t + 1], done, info)
