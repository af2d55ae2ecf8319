"""The one interface every low-level policy has: scripted, random, trained, baselines.

A policy maps one observation of ``sadem/Manipulate-v0`` (a dict of arrays, unbatched)
to one action. Policies that score the object's points (a critic) also expose
``point_scores``; the demo and the critic maps use it when it is there. Policies that
keep state through an episode (e.g. a tracked pose) expose ``reset``, which the episode
loops call after every env reset.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Policy(Protocol):
    """``act(obs) -> action``: one Manipulate-v0 observation to one action ``(4,)``."""

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray: ...


@runtime_checkable
class ScoredPolicy(Policy, Protocol):
    """A :class:`Policy` that also scores every object point (e.g. a critic's Q map)."""

    def point_scores(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """``(N_o,)`` scores of the object points of ``obs``; the highest is chosen."""
        ...


@runtime_checkable
class EpisodicPolicy(Policy, Protocol):
    """A :class:`Policy` with state through an episode, cleared by :meth:`reset`."""

    def reset(self) -> None:
        """Forget the last episode: called after every env reset, before the first act."""
        ...
