"""Hybrid discrete-continuous agents (paper Sec. IV-A..C) on Stable-Baselines3.

The observation contract is documented in :mod:`sadem.agents.hybrid`.
"""

from sadem.agents.config import PRESETS, AgentConfig, get_preset, make_model
from sadem.agents.hybrid import LOW_LEVEL_SPEC, CloudSpec, ObservationSpec
from sadem.agents.td3 import HybridPolicy, HybridReplayBuffer, HybridTD3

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
