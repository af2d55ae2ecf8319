"""Demonstrations in every batch: what both TD3 agents (:class:`~sadem.agents.td3.HybridTD3`,
:class:`~sadem.agents.regress.RegressTD3`) share of them."""

from __future__ import annotations

from typing import Any

import torch as th
from stable_baselines3.common.buffers import DictReplayBuffer


def concat_samples(first: Any, second: Any) -> Any:
    """Two replay samples of the same NamedTuple type as one batch, ``first``'s rows
    first (tensors and dicts of tensors concatenated, ``None`` fields kept)."""
    fields = [
        None
        if a is None
        else {k: th.cat([a[k], b[k]]) for k in a}
        if isinstance(a, dict)
        else th.cat([a, b])
        for a, b in zip(first, second, strict=True)
    ]
    return type(first)(*fields)


class DemonstrationBatches:
    """What both TD3 agents share of demonstrations: while :meth:`set_demonstrations`
    holds a buffer, ``demo_ratio`` of every batch comes from it (first in the batch).
    Mixed in before SB3's TD3; the buffer is not saved with the model (a resumed run
    loads its demonstration file again)."""

    demo_ratio: float
    demo_buffer: DictReplayBuffer | None
    replay_buffer: Any

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "demo_buffer"]  # type: ignore[misc]

    def set_demonstrations(self, buffer: DictReplayBuffer) -> None:
        """Draw ``demo_ratio`` of every batch from ``buffer`` (filled, one env)."""
        if buffer.size() == 0:
            raise ValueError("the demonstration buffer is empty")
        self.demo_buffer = buffer

    def _sample(self, batch_size: int) -> tuple[Any, int]:
        """A batch of demonstration and online samples (the demonstrations first) and
        the demonstrations' count."""
        n_demo = 0
        if self.demo_buffer is not None and self.demo_ratio > 0.0:
            n_demo = round(batch_size * self.demo_ratio)
        online = self.replay_buffer.sample(batch_size - n_demo)
        if n_demo == 0:
            return online, 0
        return concat_samples(self.demo_buffer.sample(n_demo), online), n_demo  # type: ignore[union-attr]
