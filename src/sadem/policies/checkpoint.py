"""A trained agent as a policy: greedy actions of any checkpoint, and the point scores of
a per-point agent (:class:`~sadem.agents.td3.HybridTD3`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch as th

from sadem.agents.checkpoint import load_low_level
from sadem.policies.scripted import HINT, scripted_hint


class CheckpointPolicy:
    """Greedy actions of a trained Stable-Baselines3 model (``model``; :meth:`load` reads
    one from a checkpoint file or a run directory, and gives a :class:`PointScoringPolicy`
    for a per-point agent)."""

    def __init__(self, model: Any) -> None:
        self.model = model

    @staticmethod
    def load(path: str | Path, preset: str | None = None) -> CheckpointPolicy:
        return checkpoint_policy(load_low_level(path, preset).model)

    def observe(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """``obs`` as the model reads it: checked, with the scripted strategies' proposal
        (:func:`~sadem.policies.scripted.scripted_hint`) added where the model reads it
        and the env does not give it."""
        check_observation(obs)
        if HINT in self.model.observation_space.spaces and HINT not in obs:
            obs = {**obs, HINT: scripted_hint(obs)}
        return obs

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        obs = self.observe(obs)
        batch = {k: np.asarray(v)[None] for k, v in obs.items()}
        action, _ = self.model.predict(batch, deterministic=True)
        return np.asarray(action[0])


def check_observation(obs: dict[str, np.ndarray]) -> None:
    """Refuse an observation with NaN or infinite values (e.g. a contact cloud from a
    failed perception step), naming the key and the first bad row."""
    for key, value in obs.items():
        array = np.asarray(value)
        if array.dtype.kind == "f" and not np.isfinite(array).all():
            row = np.argwhere(~np.isfinite(array))[0].tolist()
            raise ValueError(f"observation {key!r} has a non-finite value at index {row}")


def checkpoint_policy(model: Any) -> CheckpointPolicy:
    """The policy of ``model``: point-scoring for a per-point agent, plain otherwise."""
    return (
        PointScoringPolicy(model)
        if hasattr(model.policy, "point_scores")
        else CheckpointPolicy(model)
    )


class PointScoringPolicy(CheckpointPolicy):
    """A per-point agent: its first critic's Q map over the selectable points and its
    actor map, too."""

    def point_scores(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """``(N_o,)``: the first critic's Q at every point with the actor's parameters."""
        policy = self.model.policy
        tensors, _ = policy.obs_to_tensor(self.observe(obs))
        with th.no_grad():
            _, q = policy.point_scores(policy.batch(tensors))
        return q[0].cpu().numpy()

    def point_params(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """``(N_o, P)``: the actor map, the parameters the agent would use at every point."""
        policy = self.model.policy
        tensors, _ = policy.obs_to_tensor(self.observe(obs))
        with th.no_grad():
            params = policy.actor(policy.batch(tensors))
        return params[0].cpu().numpy()
