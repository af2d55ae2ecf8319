"""Per-point heads that sit on a backbone's per-point features.

Both are plain MLPs applied to the last dimension, so one matrix product covers every
point of every cloud in the batch; there is no loop over points.
"""

from __future__ import annotations

import torch
from torch import nn

PARAM_KINDS = ("unit", "tanh")


def mlp(widths: list[int]) -> nn.Sequential:
    """Linear layers with ReLU between them and a linear (plain) last layer."""
    layers: list[nn.Module] = []
    for i, (w_in, w_out) in enumerate(zip(widths[:-1], widths[1:], strict=True)):
        layers.append(nn.Linear(w_in, w_out))
        if i < len(widths) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


def project_params(raw: torch.Tensor, kind: str) -> torch.Tensor:
    """Map unconstrained ``(..., P)`` outputs into the parameter set.

    ``unit``: the unit sphere (a push direction, any ``P``); ``tanh``: the box ``[-1, 1]^P``
    (e.g. Euler angles and a type scalar, rescaled by whoever executes them).
    """
    if kind == "unit":
        return raw / raw.norm(dim=-1, keepdim=True).clamp_min(1e-6)
    if kind == "tanh":
        return torch.tanh(raw)
    raise ValueError(f"unknown parameter kind {kind!r}; expected one of {PARAM_KINDS}")


def clip_params(params: torch.Tensor, kind: str) -> torch.Tensor:
    """Bring perturbed parameters back into the set (renormalise or clamp)."""
    if kind == "unit":
        return project_params(params, "unit")
    if kind == "tanh":
        return params.clamp(-1.0, 1.0)
    raise ValueError(f"unknown parameter kind {kind!r}; expected one of {PARAM_KINDS}")


class ActorHead(nn.Module):
    """Per-point continuous parameters: ``(B, M, F)`` -> ``(B, M, P)``."""

    def __init__(self, in_dim: int, param_dim: int, hidden: tuple[int, ...], kind: str) -> None:
        super().__init__()
        if kind not in PARAM_KINDS:
            raise ValueError(f"unknown parameter kind {kind!r}; expected one of {PARAM_KINDS}")
        self.kind = kind
        self.net = mlp([in_dim, *hidden, param_dim])

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return project_params(self.net(features), self.kind)


class QHead(nn.Module):
    """Per-point Q-values of ``n_critics`` twin critics.

    ``features (B, M, F)``, ``params (B, M, P)``, ``condition (B, D)`` (broadcast to every
    point) -> ``(n_critics, B, M)``.
    """

    def __init__(
        self, in_dim: int, param_dim: int, cond_dim: int, hidden: tuple[int, ...], n_critics: int
    ) -> None:
        super().__init__()
        self.q_networks = nn.ModuleList(
            mlp([in_dim + param_dim + cond_dim, *hidden, 1]) for _ in range(n_critics)
        )

    def forward(
        self,
        features: torch.Tensor,
        params: torch.Tensor,
        condition: torch.Tensor,
        n: int | None = None,
    ) -> torch.Tensor:
        """``n``: evaluate only the first ``n`` critics (TD3's actor loss uses one)."""
        b, m, _ = features.shape
        x = torch.cat([features, params, condition[:, None, :].expand(b, m, -1)], dim=-1)
        nets = self.q_networks if n is None else self.q_networks[:n]
        return torch.stack([q(x).squeeze(-1) for q in nets])
