"""Low-level policies behind one interface (:class:`~sadem.policies.base.Policy`).

- :mod:`~sadem.policies.scripted`: the hand-written poke and flip strategies.
- :mod:`~sadem.policies.random`: the uniform random policy.
- :mod:`~sadem.policies.checkpoint`: a trained agent loaded from a checkpoint.
- :mod:`~sadem.policies.lookahead`: the scripted strategies improved by rollouts in the
  simulator they act in (a privileged demonstrator).

:mod:`~sadem.real.twin_policy` runs the same search in a simulated twin staged from the
observation alone (it locates the object by ICP, so it lives with the real pipeline).

One high-level reference shares the interface on ``sadem/Decide-v0``:
:mod:`~sadem.policies.decision_search`, the decision that maximizes the env's own reward.
"""

from sadem.policies.base import EpisodicPolicy, Policy, ScoredPolicy
from sadem.policies.random import RandomPolicy
from sadem.policies.scripted import ScriptedPolicy

REFERENCE_POLICIES = ("random", "scripted")
"""The reference policies of ``sadem eval low --baseline NAME``."""


def reference_policy(name: str, seed: int = 0) -> Policy:
    """A reference policy by name (``random`` draws from ``seed``; ``scripted`` is
    deterministic)."""
    if name == "random":
        return RandomPolicy(seed)
    if name == "scripted":
        return ScriptedPolicy()
    raise ValueError(f"unknown reference policy {name!r}; use one of {list(REFERENCE_POLICIES)}")


__all__ = [
    "REFERENCE_POLICIES",
    "EpisodicPolicy",
    "Policy",
    "RandomPolicy",
    "ScoredPolicy",
    "ScriptedPolicy",
    "reference_policy",
]
