"""Demonstrations for the replay buffer: whole episodes of a demonstrator.

The demonstrator is the scripted strategies (``policy="scripted"``) or the scripted
strategies improved by simulated rollouts (``policy="lookahead"``,
:class:`~sadem.policies.lookahead.LookaheadPolicy`: it succeeds wherever the scripted
strategies do, and in some scenes where they do not). For the high level,
``policy="search"`` records ``sadem/Decide-v0`` decisions of
:class:`~sadem.policies.decision_search.DecisionSearchPolicy` (the best decision by the
env's own reward), every one of them kept, in the actions' units of the trained agents
(:class:`~sadem.envs.decide.NormalizedDecisions`).

A demonstration file (``.npz``) holds raw transitions of ``sadem/Manipulate-v0`` (or
Decide-v0): observations, actions, rewards, terminations of the episodes that reached
their target,
in the order they were played, plus what they were recorded with. It does not depend on
the agent preset: a run plans the backbone's geometry of each transition when it loads
the file (:func:`fill_buffer`), so one file serves every preset with the same cloud
sizes. Keeping only successful episodes scores a flip demonstration by its whole
episode, setup pushes included, not by its single greedy steps.

``policy="corrections"`` is DAgger's labelling (Ross et al. 2011) with the lookahead as
the expert: a trained agent (``student``, a checkpoint) plays the episode, and at each of
its first ``search_steps`` steps the lookahead searches from the state the student
reached, its candidates the scripted action, the student's own and ``candidates``
others. Where a rollout succeeds, that rollout (the corrected action, then the scripted
strategies to the end of the episode) is kept as a demonstrated segment; the student
then takes its own action. The demonstrations so sit where the student goes, not where
the teacher would, and each one is scored by its whole rollout. ``episodes_kept``
counts the kept segments.

With ``keep_search`` a lookahead build also keeps its *search transitions*: the first
step of every rollout it ran, in every episode, successful or not. Each searched state
then comes with the one-step outcomes of up to ``candidates + 1`` different actions.
They are off-policy data for the online half of the replay buffer
(``sadem train low --search-data``), not demonstrations: no behaviour-cloning or margin
term sees them.

``build_demonstrations`` is resumable: it rewrites the file (atomically) every ``save_every``
episodes, and a rerun with the same settings continues after the last episode written.
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

from sadem.core.io import atomic_path, open_npz
from sadem.core.types import ACTION_TYPES
from sadem.envs.decide import NormalizedDecisions
from sadem.envs.manipulate import CONTACT_MODES, SOFTNESS, contact_action
from sadem.policies.base import Policy
from sadem.policies.decision_search import DecisionSearchPolicy
from sadem.policies.lookahead import LookaheadPolicy, Transition
from sadem.policies.scripted import HINT, ScriptedPolicy, scripted_hint
from sadem.training.run import DECIDE, MANIPULATE

FORMAT = "sadem.demos/1"
SEARCH = "search/"
"""The search transitions' arrays are named ``search/actions``, ``search/obs/...``."""
DEMONSTRATORS = ("scripted", "lookahead", "search", "corrections")
DECISIONS = "search"
"""The demonstrator of Decide-v0; the others act in Manipulate-v0."""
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
    """Lookahead and corrections: actions drawn besides the scripted one (and the
    student's) at each searched step."""
    search_steps: int = 3
    """Lookahead and corrections: the first steps of an episode at which it searches."""
    keep_search: bool = False
    """Lookahead only: also keep the first step of every rollout of its search."""
    exhaustive: bool = False
    """Lookahead and corrections: try every candidate and keep the best rollout (a
    success in the fewest steps) instead of the first that succeeds."""
    robust: int = 1
    """Lookahead and corrections: rollouts per action, all of which must succeed for the
    first-success rule (``LookaheadPolicy(robust=...)``; 1: the exact rollout only)."""
    floors: int = 0
    """Lookahead and corrections: floors each action is rolled out on, blind to the
    episode's own friction (``LookaheadPolicy(floors=...)``; 0: the episode's floor)."""
    adhesive: bool = False
    """Recorded in the successive-adhesive env (no return between steps)."""
    observe_stiffness: bool = False
    """Manipulate-v0 only: the observations hold the object's ``softness`` too (for agents
    that observe it, e.g. the ``cpu-object-stiffness`` preset)."""
    student: str | None = None
    """Corrections only: the checkpoint of the agent that plays the episodes."""

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {self.episodes}")
        if self.keep not in ("success", "all"):
            raise ValueError(f"keep must be 'success' or 'all', got {self.keep!r}")
        if self.policy not in DEMONSTRATORS:
            raise ValueError(
                f"unknown demonstrator {self.policy!r}; use one of {list(DEMONSTRATORS)}"
            )
        if self.robust < 1:
            raise ValueError(
                f"robust counts rollouts per action and must be >= 1, got {self.robust}"
            )
        if self.robust > 1 and self.policy not in ("lookahead", "corrections"):
            raise ValueError(
                f"robust applies to the lookahead and corrections, not {self.policy!r}"
            )
        if self.floors < 0 or (self.floors and self.robust > 1):
            raise ValueError(
                f"floors must be >= 0 and excludes robust > 1, got floors={self.floors}, "
                f"robust={self.robust}"
            )
        if self.floors and self.policy not in ("lookahead", "corrections"):
            raise ValueError(
                f"floors applies to the lookahead and corrections, not {self.policy!r}"
            )
        if self.keep_search and self.policy != "lookahead":
            raise ValueError(f"keep_search needs the lookahead demonstrator, not {self.policy!r}")
        if self.exhaustive and self.policy not in ("lookahead", "corrections"):
            raise ValueError(
                f"exhaustive applies to the lookahead and corrections, not {self.policy!r}"
            )
        if (self.student is None) == (self.policy == "corrections"):
            raise ValueError(
                "the corrections demonstrator, and only it, needs a student checkpoint; got "
                f"policy={self.policy!r}, student={self.student!r}"
            )
        if self.policy == DECISIONS and (
            self.adhesive or self.observe_stiffness or self.action_type != "mixed"
        ):
            raise ValueError(
                "the decision search records Decide-v0, which has no adhesive or "
                "observe_stiffness setting and chooses the action type itself; got "
                f"adhesive={self.adhesive}, observe_stiffness={self.observe_stiffness}, "
                f"action_type={self.action_type!r}"
            )

    @property
    def env_id(self) -> str:
        """The environment the demonstrations were recorded in."""
        return DECIDE if self.policy == DECISIONS else MANIPULATE


@dataclass
class Transitions:
    """``obs`` / ``next_obs`` ``{key: (T, ...)}``, ``actions (T, 4)``, ``rewards (T,)``,
    ``dones (T,)`` (terminated), ``timeouts (T,)`` (truncated)."""

    obs: dict[str, np.ndarray]
    next_obs: dict[str, np.ndarray]
    actions: np.ndarray
    rewards: np.ndarray
    dones: np.ndarray
    timeouts: np.ndarray

    @classmethod
    def empty(cls) -> Transitions:
        return cls({}, {}, np.zeros((0, 4), np.float32), *(np.zeros(0) for _ in range(3)))

    def __len__(self) -> int:
        return len(self.actions)

    @classmethod
    def concatenate(cls, parts: list[Transitions]) -> Transitions:
        """``parts`` one after the other (each must hold the same observation keys)."""
        if len(parts) == 1:
            return parts[0]
        keys = [sorted(p.obs) for p in parts]
        if any(k != keys[0] for k in keys):
            raise ValueError(f"transitions to pool have other observations: {keys}")
        return cls(
            {k: np.concatenate([p.obs[k] for p in parts]) for k in keys[0]},
            {k: np.concatenate([p.next_obs[k] for p in parts]) for k in keys[0]},
            *(
                np.concatenate([getattr(p, n) for p in parts])
                for n in ("actions", "rewards", "dones", "timeouts")
            ),
        )

    def extend(self, steps: list[Transition]) -> None:
        """Add ``steps`` (one concatenation per array, whatever their number)."""
        if not steps:
            return
        for key in steps[0][0]:
            for store, column in ((self.obs, 0), (self.next_obs, 3)):
                rows = np.stack([np.asarray(t[column][key]) for t in steps])
                store[key] = rows if key not in store else np.concatenate([store[key], rows])
        actions = np.stack([t[1] for t in steps])
        # An empty set takes the width of the first actions (4 or 6 in Manipulate-v0, 5
        # in Decide-v0).
        self.actions = np.concatenate([self.actions, actions]) if len(self) else actions
        self.rewards = np.concatenate([self.rewards, [t[2] for t in steps]])
        self.dones = np.concatenate([self.dones, [float(t[4]) for t in steps]])
        self.timeouts = np.concatenate([self.timeouts, [float(t[5]) for t in steps]])

    def select(self, keep: np.ndarray) -> Transitions:
        """The transitions where the boolean mask ``keep`` is true, in order."""
        return Transitions(
            {k: v[keep] for k, v in self.obs.items()},
            {k: v[keep] for k, v in self.next_obs.items()},
            self.actions[keep],
            self.rewards[keep],
            self.dones[keep],
            self.timeouts[keep],
        )

    def for_agent(self, action_type: str, action_mode: str) -> Transitions:
        """These transitions as an agent trained on ``action_type`` (``poke``, ``flip``
        or ``mixed``) with Manipulate-v0's ``action_mode`` sees them: only the episodes
        of its action type, and, for a contact mode, each point action (index,
        direction) as the contact action that names the same point and direction."""
        out = self
        if action_type != "mixed":
            out = self.select(self.obs["action_type"] == ACTION_TYPES.index(action_type))
        if action_mode in CONTACT_MODES:
            points = out.obs["object_points"]
            actions = [
                contact_action(
                    points[t], int(round(a[0])), a[1:] / np.linalg.norm(a[1:]), action_mode
                )
                for t, a in enumerate(out.actions)
            ]
            out = replace(out, actions=np.array(actions, np.float32).reshape(-1, 6))
        return out

    def arrays(self, prefix: str) -> dict[str, np.ndarray]:
        """The arrays to save, their names starting with ``prefix``."""
        out = {f"{prefix}obs/{k}": v for k, v in self.obs.items()}
        out |= {f"{prefix}next_obs/{k}": v for k, v in self.next_obs.items()}
        for name in ("actions", "rewards", "dones", "timeouts"):
            out[prefix + name] = getattr(self, name)
        return out

    @classmethod
    def from_arrays(cls, data: Any, prefix: str) -> Transitions:
        """What :meth:`arrays` saved under ``prefix`` (empty where nothing was)."""
        if prefix + "actions" not in data.files:
            return cls.empty()

        def group(name: str) -> dict[str, np.ndarray]:
            start = f"{prefix}{name}/"
            return {k[len(start) :]: data[k] for k in data.files if k.startswith(start)}

        names = ("actions", "rewards", "dones", "timeouts")
        return cls(group("obs"), group("next_obs"), *(data[prefix + n] for n in names))


@dataclass
class Demonstrations:
    """The ``demonstrated`` transitions of the kept episodes, in the order they were
    played, and (``keep_search``) the ``search`` transitions: the first step of every
    rollout of the lookahead's search, in every episode played. ``episodes_played``
    episodes were played to get them."""

    config: DemonstrationConfig
    demonstrated: Transitions
    search: Transitions
    episodes_played: int
    episodes_kept: int

    def __len__(self) -> int:
        return len(self.demonstrated)

    def save(self, path: str | Path) -> None:
        meta = {
            "format": FORMAT,
            "config": asdict(self.config),
            "episodes_played": self.episodes_played,
            "episodes_kept": self.episodes_kept,
        }
        arrays = self.demonstrated.arrays("")
        if len(self.search):
            arrays |= self.search.arrays(SEARCH)
        with atomic_path(path) as tmp:
            np.savez_compressed(tmp, meta=np.array(json.dumps(meta)), **arrays)

    @classmethod
    def load(cls, path: str | Path) -> Demonstrations:
        path = Path(path)
        what = "sadem demonstration file (sadem demos build writes one)"
        with open_npz(path, what, ("meta", "actions")) as data:
            meta = json.loads(str(data["meta"]))
            if meta.get("format") != FORMAT:
                raise ValueError(f"{path} has format {meta.get('format')!r}, expected {FORMAT!r}")
            return cls(
                DemonstrationConfig(**meta["config"]),
                Transitions.from_arrays(data, ""),
                Transitions.from_arrays(data, SEARCH),
                int(meta["episodes_played"]),
                int(meta["episodes_kept"]),
            )


def _demonstrator(env: gym.Env, config: DemonstrationConfig, seed: int) -> Policy:
    """The demonstrator of one scene; the lookahead's candidates are drawn from the
    scene's ``seed``, so a scene gets the same ones however the build was resumed."""
    if config.policy == DECISIONS:
        return DecisionSearchPolicy(env.unwrapped)
    if config.policy == "lookahead":
        return LookaheadPolicy(
            env.unwrapped,
            candidates=config.candidates,
            search_steps=config.search_steps,
            seed=seed,
            record=config.keep_search,
            exhaustive=config.exhaustive,
            robust=config.robust,
            floors=config.floors,
        )
    return ScriptedPolicy()


def _flush(demos: Demonstrations, pending: list, pending_search: list) -> None:
    demos.demonstrated.extend(pending)
    demos.search.extend(pending_search)
    pending.clear()
    pending_search.clear()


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
        demos = Demonstrations(config, Transitions.empty(), Transitions.empty(), 0, 0)
    student = _student(config)
    env = _make_env(config)
    pending: list[Transition] = []
    pending_search: list[Transition] = []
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
            kept, n_kept, search = _play(env, config, config.seed + i, student)
            pending.extend(kept)
            pending_search.extend(search)
            demos.episodes_played += 1
            demos.episodes_kept += n_kept
            bar.set_postfix(
                kept=demos.episodes_kept, transitions=len(demos) + len(pending), refresh=False
            )
            if demos.episodes_played % save_every == 0:
                _flush(demos, pending, pending_search)
                demos.save(path)
    finally:
        env.close()
    _flush(demos, pending, pending_search)
    demos.save(path)
    return demos


def _play(
    env: gym.Env, config: DemonstrationConfig, seed: int, student: Policy | None
) -> tuple[list[Transition], int, list[Transition]]:
    """One scene: the transitions to keep, how many episodes (or corrected segments) they
    are, and the lookahead's search transitions."""
    obs, _ = env.reset(seed=seed)
    if student is not None:
        kept, segments = _corrected_episode(env, obs, config, seed, student)
        return kept, segments, []
    policy = _demonstrator(env, config, seed)
    episode: list[Transition] = []
    done = False
    while not done:
        action = np.asarray(policy.act(obs), dtype=np.float32)
        next_obs, reward, terminated, truncated, info = env.step(action)
        episode.append((obs, action, float(reward), next_obs, terminated, truncated))
        obs, done = next_obs, terminated or truncated
    # A decision has no success flag: every searched decision is kept.
    keep = config.keep == "all" or config.policy == DECISIONS or bool(info["is_success"])
    search = policy.transitions if isinstance(policy, LookaheadPolicy) else []
    return (episode if keep else []), int(keep), search


def _corrected_episode(
    env: gym.Env,
    obs: dict[str, np.ndarray],
    config: DemonstrationConfig,
    seed: int,
    student: Policy,
) -> tuple[list[Transition], int]:
    """The student plays the scene; at each of its first ``search_steps`` steps the
    lookahead searches from where it stands and its best rollout is kept if it succeeds
    (every best rollout with ``keep="all"``)."""
    teacher = LookaheadPolicy(
        env.unwrapped,
        candidates=config.candidates,
        seed=seed,
        exhaustive=config.exhaustive,
        robust=config.robust,
        floors=config.floors,
    )
    kept: list[Transition] = []
    segments, step, done = 0, 0, False
    while not done:
        action = np.asarray(student.act(obs), dtype=np.float32)
        if step < config.search_steps:
            result = teacher.search(obs, also=[action])
            if result.outcome.success or config.keep == "all":
                kept.extend(result.rollout)
                segments += 1
        obs, _, terminated, truncated, _ = env.step(action)
        done, step = terminated or truncated, step + 1
    return kept, segments


def _student(config: DemonstrationConfig) -> Policy | None:
    """The corrections' student, checked against the scenes it will play."""
    if config.student is None:
        return None
    from sadem.agents.checkpoint import load_low_level, require_level
    from sadem.policies.checkpoint import checkpoint_policy

    checkpoint = load_low_level(config.student)
    require_level(checkpoint, "low")
    needs = checkpoint.env_kwargs()
    recorded = {
        "n_object_points": config.n_object_points,
        "n_env_points": config.n_env_points,
        "observe_stiffness": config.observe_stiffness,
        "action_mode": "point",
    }
    diff = [
        f"{k}={needs[k]!r} (the build has {recorded[k]!r})"
        for k in recorded
        if needs[k] != recorded[k]
    ]
    if diff:
        raise ValueError(
            f"student {config.student} needs {', '.join(diff)}; build with its settings "
            "(--n-object-points, --n-env-points, --observe-stiffness; a point-action preset)"
        )
    return checkpoint_policy(checkpoint.model)


def _make_env(config: DemonstrationConfig) -> gym.Env:
    scene = {"objects": config.objects, "stiffness": config.stiffness, "layout": config.layout}
    if config.policy == DECISIONS:
        clouds = {"n_env_points": config.n_env_points, "n_grasp_points": config.n_object_points}
        return NormalizedDecisions(gym.make(config.env_id, **scene, **clouds))
    return gym.make(
        config.env_id,
        **scene,
        action_type=config.action_type,
        n_object_points=config.n_object_points,
        n_env_points=config.n_env_points,
        adhesive=config.adhesive,
        observe_stiffness=config.observe_stiffness,
    )


def with_hints(demos: Transitions) -> Transitions:
    """``demos`` with the scripted strategies' proposal (:data:`HINT`) derived for every
    observation and next observation (files are recorded without it)."""

    def derive(observations: dict[str, np.ndarray]) -> np.ndarray:
        rows = [
            scripted_hint({k: v[t] for k, v in observations.items()}) for t in range(len(demos))
        ]
        n_points = observations["object_points"].shape[1]
        return np.stack(rows) if rows else np.zeros((0, n_points, 4), np.float32)

    return replace(
        demos,
        obs={**demos.obs, HINT: derive(demos.obs)},
        next_obs={**demos.next_obs, HINT: derive(demos.next_obs)},
    )


def fill_buffer(buffer: Any, demos: Transitions) -> None:
    """Add every transition of ``demos`` to a replay buffer of one env (a
    :class:`~sadem.agents.td3.HybridReplayBuffer` plans each one's geometry with its
    backbone and frame)."""
    if buffer.n_envs != 1:
        raise ValueError(f"transitions fill a buffer of one env, got n_envs={buffer.n_envs}")
    spaces = buffer.observation_space.spaces
    if HINT in spaces and HINT not in demos.obs:
        demos = with_hints(demos)
    for key, space in spaces.items():
        if key not in demos.obs:
            hint = " (build them with --observe-stiffness)" if key == SOFTNESS else ""
            raise ValueError(
                f"demonstrations have no {key!r} observation, the agent observes it{hint}"
            )
        shape = demos.obs[key].shape[1:]
        if shape != space.shape:
            raise ValueError(
                f"demonstrations have {key!r} of shape {shape}, the agent expects {space.shape} "
                f"(record them with the preset's cloud sizes)"
            )
    if demos.actions.shape[1:] != buffer.action_space.shape:
        raise ValueError(
            f"transitions have actions of shape {demos.actions.shape[1:]}, the agent expects "
            f"{buffer.action_space.shape}"
        )
    for t in range(len(demos)):
        obs = {k: v[t : t + 1] for k, v in demos.obs.items()}
        nxt = {k: v[t : t + 1] for k, v in demos.next_obs.items()}
        info = [{"TimeLimit.truncated": bool(demos.timeouts[t])}]
        done = np.array([demos.dones[t] or demos.timeouts[t]])
        buffer.add(obs, nxt, demos.actions[t : t + 1], demos.rewards[t : t + 1], done, info)
