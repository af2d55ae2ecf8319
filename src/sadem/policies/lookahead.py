"""A lookahead demonstrator: the scripted strategy improved by simulated rollouts.

:class:`LookaheadPolicy` is a *privileged* policy: besides the observation it reads the
simulator it acts in. At each of the first ``search_steps`` steps of an episode it
snapshots the env, tries the base policy's action and ``candidates`` others, follows
each with the base policy to the end of the episode, and returns the first action
whose rollout succeeds, else the one whose rollout ends nearest the target. With
``exhaustive`` it tries every candidate and returns the best: a success in the fewest
steps, else the nearest end (the first-success rule labels nine states in ten with the
base action, since that is tried first). This is
the rollout algorithm of approximate dynamic programming (Bertsekas, *Rollout,
Policy Iteration, and Distributed Reinforcement Learning*, 2020, ch. 2): because the
base action is always a candidate and the simulator is deterministic from a snapshot,
it succeeds in every scene where the base policy does, and in some where it does not.

Once a rollout has succeeded, the rest of the episode follows the base policy without
searching (the simulator replays that rollout). Its use is demonstrations for the
replay buffer (``sadem demos build --policy lookahead``) and a reference level
(``sadem eval low --baseline lookahead``); a robot has no such simulator.

With ``record``, every rollout's first step is kept in :attr:`LookaheadPolicy.transitions`
as ``(obs, action, reward, next_obs, terminated, truncated)``: a searched state's
one-step outcomes of up to ``candidates + 1`` different actions, the contrast between
points that an agent's critic cannot get from the demonstrated actions alone.

With ``robust`` above 1 every action is rolled out ``robust`` times: once exactly, and
``robust - 1`` times with every push (its own and the base policy's after it) turned by
up to ``robust_angle``, a fresh draw each step. An action is then scored first by how
many of its rollouts succeed, and the first-success rule asks all of them to: in this
simulator about a third of the scenes change outcome under half-degree turns
(``benchmarks/outcome_chaos.py``), so one bit-exact rollout's success is often luck that
no policy, and no student of these labels, can reproduce.

With ``floors`` K > 0 the search does not read the episode's floor friction, which the
observation does not show: every action is rolled out on K floors standing for the
friction's draw (:meth:`~sadem.envs.episode.Randomization.floor_quantiles`) instead of
its own, scored by how many of them it succeeds on (then by the mean end distance), and
the first-success rule asks all K to; the chosen action is then rolled out on the
episode's floor for the result. A label so chosen is a function of what the observation
shows: the searched first action alone gains 0.09 over the scripted one on the single
set where one that knows the friction gains 0.26 (``benchmarks/friction_blind.py``).

:class:`SpreadSearch` is the floor-blind search that also allows for an error in the
object's pose: each floor's rollouts start from the state with the object moved by a
draw of that error (the search of :class:`~sadem.real.twin_policy.TwinPolicy`).

Candidates are half local (the base action's direction turned by up to
``local_angle`` at one of the 8 object points nearest the base action's point) and
half global (a uniformly drawn point and a uniformly drawn direction), all from a
generator seeded with ``seed``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from sadem.envs.manipulate import EnvSnapshot, ManipulateEnv
from sadem.policies.base import Policy
from sadem.policies.scripted import ScriptedPolicy

__all__ = [
    "POSE_ERROR",
    "LookaheadPolicy",
    "RolloutOutcome",
    "SearchResult",
    "SpreadSearch",
    "Transition",
]

Transition = tuple[dict[str, np.ndarray], np.ndarray, float, dict[str, np.ndarray], bool, bool]
"""``(obs, action, reward, next_obs, terminated, truncated)``."""


class RolloutOutcome(NamedTuple):
    """How a rollout from the snapshot ended."""

    success: bool
    distance: float
    """Mean point distance to the target at the end (m); 1.0 when the object was lost."""
    steps: int
    """Steps from the snapshot to the episode's end."""

    def better_than(self, other: RolloutOutcome | None) -> bool:
        """A success beats a failure, a success in fewer steps a slower one, and between
        failures (or equally fast successes) the nearer end wins."""
        return other is None or self.rank() > other.rank()

    def rank(self) -> tuple[bool, int, float]:
        """The order of :meth:`better_than`, as a key (larger is better)."""
        return self.success, -self.steps if self.success else 0, -self.distance


class SearchResult(NamedTuple):
    """The best action of one search, how its rollout ended, and that rollout's steps."""

    action: np.ndarray
    outcome: RolloutOutcome
    rollout: list[Transition]
    """Every step of the action's rollout, the action's own first, to the episode's end."""


class LookaheadPolicy:
    """The base policy (default: the scripted strategies) improved by rollouts in ``env``.

    Args:
        env: the :class:`~sadem.envs.manipulate.ManipulateEnv` this policy acts in (the
            unwrapped env; ``act`` restores it to the state it found before returning).
        base: the policy that is followed in every rollout and whose action is always
            the first candidate.
        candidates: other actions tried at each searched step.
        search_steps: the steps of an episode at which to search (later ones follow the
            base policy).
        local_angle: the largest turn (rad) of a local candidate's direction.
        seed: the candidates' generator.
        record: keep every rollout's first step in :attr:`transitions`.
        exhaustive: try every candidate and take the best rollout, instead of the first
            that succeeds.
        robust: rollouts per action (1: the exact one only).
        robust_angle: the largest turn (rad) of a push in the extra rollouts.
        floors: floors each action is rolled out on, blind to the episode's own
            friction (0: the episode's floor only); excludes ``robust``.
    """

    def __init__(
        self,
        env: ManipulateEnv,
        base: Policy | None = None,
        candidates: int = 16,
        search_steps: int = 3,
        local_angle: float = 0.5,
        seed: int = 0,
        record: bool = False,
        exhaustive: bool = False,
        robust: int = 1,
        robust_angle: float = np.deg2rad(0.5),
        floors: int = 0,
    ) -> None:
        if not isinstance(env, ManipulateEnv):
            raise TypeError(
                f"LookaheadPolicy needs the unwrapped ManipulateEnv (env.unwrapped), "
                f"got {type(env).__name__}"
            )
        if candidates < 0 or search_steps < 0:
            raise ValueError(
                f"candidates and search_steps must be >= 0, got {candidates}, {search_steps}"
            )
        if robust < 1:
            raise ValueError(f"robust counts rollouts per action and must be >= 1, got {robust}")
        if floors < 0 or (floors and robust > 1):
            raise ValueError(
                f"floors must be >= 0 and excludes robust > 1, got floors={floors}, robust={robust}"
            )
        self.env = env
        self.base = base if base is not None else ScriptedPolicy()
        self.candidates = candidates
        self.search_steps = search_steps
        self.local_angle = local_angle
        self.rng = np.random.default_rng(seed)
        self.robust = robust
        self.robust_angle = robust_angle
        self._turns = np.random.default_rng([seed, 1])
        self.floors = floors
        self._floor_grid = env.sampler.randomization.floor_quantiles(floors) if floors else ()
        self._solved_episode: int | None = None
        self.rollouts = 0
        """Rollouts run so far (a measure of the search's cost)."""
        self.record = record
        self.exhaustive = exhaustive
        self.transitions: list[Transition] = []
        """With ``record``: the first step of every rollout run so far."""

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        snapshot = self.env.snapshot()
        if self._solved_episode == snapshot.episode or snapshot.steps >= self.search_steps:
            return np.asarray(self.base.act(obs), dtype=np.float32)
        result = self.search(obs)
        if result.outcome.success:
            self._solved_episode = snapshot.episode
        return result.action

    def search(self, obs: dict[str, np.ndarray], also: Sequence[np.ndarray] = ()) -> SearchResult:
        """Search from the env's current state, whatever its step: the base action, then
        the actions ``also`` (e.g. a student's), then the drawn candidates; stops at the
        first action whose rollouts all succeed (unless ``exhaustive``). The env is
        restored to the state it was found in."""
        snapshot = self.env.snapshot()
        base_action = np.asarray(self.base.act(obs), dtype=np.float32)
        tried = [base_action, *(np.asarray(a, np.float32) for a in also)]
        needed = self.floors or self.robust
        best_action, best, best_key = base_action, None, None
        for action in [*tried, *self.propose(obs, base_action)]:
            key, result = self._score(snapshot, obs, action)
            if best_key is None or key > best_key:
                best_action, best, best_key = action, result, key
            if key[0] == needed and not self.exhaustive:
                break
        if best is None:  # scored blind to the friction: now on the episode's own floor
            best = SearchResult(best_action, *self.rollout(snapshot, obs, best_action))
        self.env.restore(snapshot)
        return best

    def _score(
        self, snapshot: EnvSnapshot, obs: dict[str, np.ndarray], action: np.ndarray
    ) -> tuple[tuple, SearchResult | None]:
        """``action``'s sort key (larger is better; first, how many of its rollouts
        succeed) and its exact rollout's result (None when scored on the ``floors``)."""
        if self.floors:
            outcomes = [self.rollout(snapshot, obs, action, floor=mu)[0] for mu in self._floor_grid]
            wins = sum(o.success for o in outcomes)
            return (wins, -float(np.mean([o.distance for o in outcomes]))), None
        outcome, rollout = self.rollout(snapshot, obs, action)
        wins = int(outcome.success) + sum(
            self.rollout(snapshot, obs, action, turned=True)[0].success
            for _ in range(self.robust - 1)
        )
        return (wins, outcome.rank()), SearchResult(action, outcome, rollout)

    def rollout(
        self,
        snapshot: EnvSnapshot,
        obs: dict[str, np.ndarray],
        action: np.ndarray,
        turned: bool = False,
        floor: float | None = None,
    ) -> tuple[RolloutOutcome, list[Transition]]:
        """``action`` from ``snapshot``, then the base policy to the episode's end; with
        ``turned`` every push is turned by up to ``robust_angle``, with ``floor`` the
        floor has that friction, and either way nothing is recorded."""
        self.rollouts += 1
        env = self.env
        env.restore(snapshot)
        own_floor = env.floor_friction
        if floor is not None:
            env.set_floor_friction(floor)
        steps: list[Transition] = []
        try:
            while True:
                if turned:
                    direction = _turn(action[1:], self.robust_angle, self._turns)
                    action = np.r_[action[0], direction].astype(np.float32)
                next_obs, reward, terminated, truncated, info = env.step(action)
                steps.append(
                    (obs, action, float(reward), next_obs, bool(terminated), bool(truncated))
                )
                if terminated or truncated:
                    break
                obs = next_obs
                action = np.asarray(self.base.act(obs), dtype=np.float32)
        finally:
            env.set_floor_friction(own_floor)
        if self.record and not turned and floor is None:
            self.transitions.append(steps[0])
        distance = 1.0 if info["out_of_bounds"] else float(info["distance"])
        return RolloutOutcome(bool(info["is_success"]), distance, len(steps)), steps

    def propose(self, obs: dict[str, np.ndarray], base_action: np.ndarray) -> list[np.ndarray]:
        """``candidates`` actions to try besides ``base_action`` (see the module
        docstring: half local to it, half global), drawn from the policy's generator."""
        points = np.asarray(obs["object_points"], dtype=np.float64)
        n_local = self.candidates // 2
        base_point = points[int(base_action[0])]
        near = np.argsort(np.linalg.norm(points - base_point, axis=1))[:8]
        out = []
        for i in range(self.candidates):
            if i < n_local:
                index = int(self.rng.choice(near))
                direction = _turn(base_action[1:], self.local_angle, self.rng)
            else:
                index = int(self.rng.integers(len(points)))
                direction = self.rng.normal(size=3)
                direction /= np.linalg.norm(direction)
            out.append(np.r_[float(index), direction].astype(np.float32))
        return out


POSE_ERROR = (0.25e-3, np.radians(0.6))
"""The standard deviations of a pose estimate's horizontal offset (m, per axis) and yaw
(rad) that the search allows for: about ICP's error on the twin rig's fused clouds of the
box (median 0.27 mm and 0.39 degrees, 90th percentile 0.52 mm and 1.24 degrees)."""


class SpreadSearch(LookaheadPolicy):
    """The lookahead blind to the floor friction, scored across poses of the object.

    :meth:`search_spread` draws, for each of the ``floors`` floors, a start: the env's
    current state with the object moved by N(0, ``pose_error[0]``) per horizontal axis
    and turned by N(0, ``pose_error[1]``) in yaw
    (:meth:`~sadem.envs.manipulate.ManipulateEnv.shift_object`). Every candidate's
    rollout on that floor starts there (common random numbers: all candidates meet the
    same starts), so an action is scored by how it does where the object may be, not at
    the one estimate. :meth:`search` without the spread is the plain floor-blind
    lookahead.

    Args:
        env: the unwrapped env searched (restored to the state it was found in).
        pose_error: the standard deviations (m, rad) of the starts' offsets and yaws.
        floors: quantile floors each action is rolled out on (> 0).
        candidates: actions tried besides the scripted one at each searched step.
        search_steps: the steps of an episode at which to search.
        seed: the candidates' generator (the starts draw from ``[seed, 3]``).
    """

    def __init__(
        self,
        env: ManipulateEnv,
        pose_error: tuple[float, float] = POSE_ERROR,
        floors: int = 8,
        candidates: int = 16,
        search_steps: int = 10,
        seed: int = 0,
    ) -> None:
        if floors < 1:
            raise ValueError(
                f"a search blind to the floor friction: floors must be >= 1, got {floors}"
            )
        if not (np.all(np.isfinite(pose_error)) and min(pose_error) >= 0.0):
            raise ValueError(
                f"pose_error holds standard deviations (m, rad) >= 0, got {tuple(pose_error)}"
            )
        super().__init__(
            env, candidates=candidates, search_steps=search_steps, seed=seed, floors=floors
        )
        self.pose_error = (float(pose_error[0]), float(pose_error[1]))
        self._spread = np.random.default_rng([seed, 3])
        self._starts: dict[float, EnvSnapshot] = {}

    def search_spread(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """The best action from the env's current state, each floor's rollouts from its
        own start (class docstring); the env is restored to the state it was found in."""
        env = self.env
        estimate = env.snapshot()
        sigma_xy, sigma_yaw = self.pose_error
        for floor in self._floor_grid:
            env.restore(estimate)
            env.shift_object(
                self._spread.normal(0.0, sigma_xy, 2), self._spread.normal(0.0, sigma_yaw)
            )
            self._starts[floor] = env.snapshot()
        env.restore(estimate)
        try:
            return self.search(obs).action
        finally:
            self._starts.clear()
            env.restore(estimate)

    def rollout(
        self,
        snapshot: EnvSnapshot,
        obs: dict[str, np.ndarray],
        action: np.ndarray,
        turned: bool = False,
        floor: float | None = None,
    ) -> tuple[RolloutOutcome, list[Transition]]:
        """The lookahead's rollout, from that floor's own start during a spread search."""
        start = snapshot if floor is None else self._starts.get(floor, snapshot)
        return super().rollout(start, obs, action, turned, floor)


def _turn(direction: np.ndarray, max_angle: float, rng: np.random.Generator) -> np.ndarray:
    """``direction`` turned by an angle uniform in [0, max_angle] about a random axis
    perpendicular to it."""
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    axis = np.cross(d, rng.normal(size=3))
    axis /= np.linalg.norm(axis)
    angle = rng.uniform(0.0, max_angle)
    # Rodrigues' formula for a turn about an axis perpendicular to d.
    return np.cos(angle) * d + np.sin(angle) * np.cross(axis, d)
