"""The best decision the reward allows: a privileged reference for the high level.

:class:`DecisionSearchPolicy` decides on ``sadem/Decide-v0`` by searching the env's own
Eq. 6 reward over every z-up decision (each plane point x a grid of yaws x poke / flip):
it reads the success maps and the episode's true stiffness, which the agent only sees
through its presses. Its decisions are what the maps justify: their map-predicted
success S is the ceiling of a trained agent's on the same scenes, and the types it picks
by stiffness are the proportions the maps support.

Tilted plans are not searched: the maps are indexed by the yaw of the nearest z-up pose
and both strategies' suggested poses are z-up, so tilting only adds to D_ori. The grid
is refined with the two suggested yaws themselves, where D_ori is 0.
"""

from __future__ import annotations

import math

import numpy as np

from sadem.core.geometry import yaw_of
from sadem.core.types import ACTION_TYPES
from sadem.envs.decide import DecideEnv, NormalizedDecisions

__all__ = ["DecisionSearchPolicy"]


class DecisionSearchPolicy:
    """Decide by maximizing Eq. 6 in the simulator (the env's maps, true k_s, collisions).

    Args:
        env: the Decide-v0 env the decisions are taken in (the unwrapped
            :class:`~sadem.envs.decide.DecideEnv`, already reset to the scene of each
            ``act`` call).
        n_yaws: yaws of the search grid over ``[0, 2 pi)`` (plus the suggested ones).
        normalized: return actions in :class:`~sadem.envs.decide.NormalizedDecisions`'
            units (what the trained agents emit and ``sadem eval high`` steps), else in
            Decide-v0's own.
    """

    def __init__(self, env: DecideEnv, n_yaws: int = 36, normalized: bool = True) -> None:
        if not isinstance(env, DecideEnv):
            raise ValueError(f"env must be an unwrapped DecideEnv, got {type(env).__name__}")
        if n_yaws < 1:
            raise ValueError(f"n_yaws must be >= 1, got {n_yaws}")
        self.env = env
        self.n_yaws = int(n_yaws)
        self.normalized = normalized
        self.last_checks = 0
        """Collision tests the last decision needed (the search's cost)."""

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """The best decision of the scene ``env`` is in (``obs``, its observation, is not
        read: the search reads the env)."""
        env = self.env
        suggested = [yaw_of(env.suggested(t).rot) for t in ACTION_TYPES]
        grid = np.linspace(0.0, 2.0 * math.pi, self.n_yaws, endpoint=False)
        yaws = np.mod(np.r_[grid, suggested], 2.0 * math.pi)
        table = env.upright_decisions(yaws)
        order = np.argsort(-table.reward, axis=None, kind="stable")
        colliding: set[tuple[int, int]] = set()
        self.last_checks = 0
        # Sorted by the bound without R_col, the first plan that does not collide is the
        # best of all: a colliding plan scores r_col (<= -1) lower, below every free one.
        # Whether a plan collides does not depend on its type.
        for flat in order:
            t, i, j = (int(v) for v in np.unravel_index(flat, table.reward.shape))
            if (i, j) in colliding:
                continue
            action = self._action(i, float(yaws[j]), ACTION_TYPES[t])
            self.last_checks += 1
            if not env.evaluate(action)[1]["collides"]:
                break
            colliding.add((i, j))
        else:  # every plan collides: the best of them
            t, i, j = (int(v) for v in np.unravel_index(order[0], table.reward.shape))
            action = self._action(i, float(yaws[j]), ACTION_TYPES[t])
        return NormalizedDecisions.normalize(action) if self.normalized else action

    @staticmethod
    def _action(index: int, yaw: float, action_type: str) -> np.ndarray:
        return np.array([index, 0.0, 0.0, yaw, 1.0 if action_type == "flip" else -1.0], np.float32)
