"""Hybrid discrete-continuous agents (paper Sec. IV-A..C) on Stable-Baselines3.

- :mod:`~sadem.agents.hybrid`: the observation contract, the per-point actor and critic
  maps and the point selection.
- :mod:`~sadem.agents.td3`: ``HybridTD3``, the algorithm (Eq. 3-4).
- :mod:`~sadem.agents.policy`: its per-point policy (actor, twin critics, selection).
- :mod:`~sadem.agents.buffers`: its replay buffer (geometry indices, n-step windows,
  goal relabelling at sample time).
- :mod:`~sadem.agents.demos`: demonstrations in every batch, shared with
  :mod:`~sadem.agents.regress` (the regress-contact baseline).
- :mod:`~sadem.agents.relabel`: hindsight goals from the stored observations.
- :mod:`~sadem.agents.config`: presets and the model factory.
- :mod:`~sadem.agents.checkpoint`: the checkpoint format (one writer, one loader).
"""

from sadem.agents.buffers import HybridReplayBuffer
from sadem.agents.config import PRESETS, AgentConfig, get_preset, make_model
from sadem.agents.hybrid import LOW_LEVEL_SPEC, CloudSpec, ObservationSpec
from sadem.agents.policy import HybridPolicy
from sadem.agents.td3 import HybridTD3

__all__ = [
    "LOW_LEVEL_SPEC",
    "PRESETS",
    "AgentConfig",
    "CloudSpec",
    "HybridPolicy",
    "HybridReplayBuffer",
    "HybridTD3",
    "ObservationSpec",
    "get_preset",
    "make_model",
]
