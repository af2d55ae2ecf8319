"""The per-point policy of :class:`~sadem.agents.td3.HybridTD3`: actor and twin-critic
maps with their targets, the point selection, and acting on observations."""

from __future__ import annotations

import copy
from dataclasses import asdict
from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import Schedule

from sadem.agents.hybrid import (
    LAMBDA_INVERSE_TEMPERATURE,
    ActorMap,
    CloudBatch,
    CloudLayout,
    CriticMap,
    build_batch,
    cloud_layout,
    cloud_xyz,
    geometry_parts,
    resolve_backbone,
    resolve_spec,
    select_points,
)
from sadem.nets.heads import clip_params
from sadem.nets.pointnet2 import (
    Geometry,
    geometry_from_indices,
    plan_geometry,
)

SELECTIONS = {
    "q1": lambda q: q[0],
    "min": lambda q: q.min(dim=0).values,
    "mean": lambda q: q.mean(dim=0),
}
"""The greedy policy's point scores from the twin critics' ``(n_critics, B, M)``, by name
(:attr:`HybridPolicy.selection`)."""


class HybridPolicy(BasePolicy):
    """Per-point actor and twin-critic maps with their target copies.

    Args:
        backbone: PointNet++ size, by name (``"paper"``, ``"cpu"``) or as a dict.
        spec: the observation contract (:class:`~sadem.agents.hybrid.ObservationSpec`
            or its dict); default: the low-level agent's.
        actor_hidden: widths of the per-point actor MLP.
        critic_hidden: widths of each per-point Q MLP.
        param_kind: ``"unit"`` (a unit vector, e.g. a push direction) or ``"tanh"``
            (each parameter in [-1, 1]).
        softmax_lambda: lambda of the point-selection softmax(lambda q) (see
            :class:`~sadem.agents.config.AgentConfig` for the choice of default).
        condition_actor: also feed the condition keys to the actor head (the paper feeds
            them to the critic only).
    """

    actor: ActorMap
    critic: CriticMap
    selection: str = "q1"
    """How the greedy policy (``deterministic=True``) scores the points: ``q1`` (the first
    critic, the paper's), ``min`` (the min of the twin critics, Eq. 4's pessimism) or
    ``mean``. An evaluation setting (``sadem eval low --selection``), not saved; training
    draws from softmax(lambda Q1) whatever it is."""

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        backbone: str | dict = "cpu",
        spec: dict | None = None,
        actor_hidden: tuple[int, ...] = (64, 64),
        critic_hidden: tuple[int, ...] = (64, 64),
        param_kind: str = "unit",
        n_critics: int = 2,
        softmax_lambda: float = LAMBDA_INVERSE_TEMPERATURE,
        condition_actor: bool = False,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            squash_output=False,
        )
        self.backbone_config = resolve_backbone(backbone)
        self.spec = resolve_spec(spec)
        self.layout: CloudLayout = cloud_layout(self.spec, observation_space)
        if not isinstance(action_space, spaces.Box) or len(action_space.shape) != 1:
            raise ValueError(f"the action space must be a 1-d Box, got {action_space}")
        self.param_dim = action_space.shape[0] - 1
        if self.param_dim < 1:
            raise ValueError(f"the action needs a point index and >= 1 parameter: {action_space}")
        n_sel = self.layout.n_selectable
        masked = self.spec.select_mask is not None or self.spec.select_label is not None
        # With a mask only some points may be chosen, and the action space covers those.
        top = action_space.high[0]
        if action_space.low[0] != 0 or top > n_sel - 1 or (not masked and top < n_sel - 1):
            raise ValueError(
                f"action[0] is a point index and must range over [0, {n_sel - 1}], "
                f"got [{action_space.low[0]}, {action_space.high[0]}]"
            )
        self.actor_hidden = tuple(actor_hidden)
        self.critic_hidden = tuple(critic_hidden)
        self.param_kind = param_kind
        self.n_critics = n_critics
        self.softmax_lambda = softmax_lambda
        self.condition_actor = condition_actor
        self._build(lr_schedule)

    def _build(self, lr_schedule: Schedule) -> None:
        self.actor = ActorMap(
            self.layout,
            self.backbone_config,
            self.param_dim,
            self.actor_hidden,
            self.param_kind,
            self.condition_actor,
        )
        self.critic = CriticMap(
            self.layout, self.backbone_config, self.param_dim, self.critic_hidden, self.n_critics
        )
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor.optimizer = self.optimizer_class(
            self.actor.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
        )
        self.critic.optimizer = self.optimizer_class(
            self.critic.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
        )
        self.actor_target.train(False)
        self.critic_target.train(False)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            backbone=asdict(self.backbone_config),
            spec=asdict(self.spec),
            actor_hidden=self.actor_hidden,
            critic_hidden=self.critic_hidden,
            param_kind=self.param_kind,
            n_critics=self.n_critics,
            softmax_lambda=self.softmax_lambda,
            condition_actor=self.condition_actor,
            optimizer_class=self.optimizer_class,
            optimizer_kwargs=self.optimizer_kwargs,
            lr_schedule=self._dummy_schedule,
        )
        return data

    def set_training_mode(self, mode: bool) -> None:
        self.actor.train(mode)
        self.critic.train(mode)
        self.training = mode

    def batch(
        self, obs: dict[str, th.Tensor], indices: dict[str, th.Tensor] | None = None
    ) -> CloudBatch:
        """The :class:`CloudBatch` of observations (geometry planned if not given)."""
        xyz = cloud_xyz(obs, self.layout)
        geometry: Geometry = (
            plan_geometry(xyz, self.backbone_config, geometry_parts(self.layout))
            if indices is None
            else geometry_from_indices(xyz, indices)
        )
        return build_batch(obs, self.layout, geometry)

    def point_scores(self, batch: CloudBatch) -> tuple[th.Tensor, th.Tensor]:
        """Actor and critic maps: parameters ``(B, M, P)`` and Q1 ``(B, M)`` of every
        selectable point (the critic score map of Fig. 9)."""
        params = self.actor(batch)
        return params, self.critic(batch, params, n=1)[0]

    def act(
        self,
        batch: CloudBatch,
        deterministic: bool,
        epsilon: float = 0.0,
        noise_std: float = 0.0,
    ) -> th.Tensor:
        """Actions ``(B, 1 + P)``: chosen point index (as a float) and its parameters."""
        if deterministic and self.selection != "q1":
            params = self.actor(batch)
            q = SELECTIONS[self.selection](self.critic(batch, params))
        else:
            params, q = self.point_scores(batch)
        idx = select_points(q, self.softmax_lambda, batch.mask, deterministic, epsilon)
        chosen = params[th.arange(params.shape[0], device=params.device), idx]
        if noise_std > 0:
            chosen = clip_params(chosen + noise_std * th.randn_like(chosen), self.param_kind)
        return th.cat([idx.to(chosen.dtype).unsqueeze(-1), chosen], dim=-1)

    def random_action(self, batch: CloudBatch) -> th.Tensor:
        """Uniform actions ``(B, 1 + P)`` for the warm-up steps: a uniform selectable point,
        parameters uniform on the sphere (``unit``) or in the box (``tanh``)."""
        b, m = batch.xyz.shape[0], self.layout.n_selectable
        weights = th.ones(b, m) if batch.mask is None else batch.mask.float().cpu()
        idx = th.multinomial(weights, 1).to(batch.xyz.device)
        if self.param_kind == "unit":
            params = clip_params(th.randn(b, self.param_dim), "unit")
        else:
            params = 2 * th.rand(b, self.param_dim) - 1
        return th.cat([idx.to(params.dtype).cpu(), params], dim=-1).to(batch.xyz.device)

    def forward(self, obs: dict[str, th.Tensor], deterministic: bool = False) -> th.Tensor:
        return self._predict(obs, deterministic)

    def _predict(  # type: ignore[override]
        self, observation: dict[str, th.Tensor], deterministic: bool = False
    ) -> th.Tensor:
        return self.act(self.batch(observation), deterministic)
