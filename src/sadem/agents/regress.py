"""The "regress contact motion" baseline (Sec. V-A): plain TD3 that regresses a contact
position and a push direction from the whole scene, with no point selection.

The scene cloud is encoded by a PointNet++ of the same family and size as SA-DEM's low
level (:class:`CloudEncoder`: the per-point backbone, max-pooled, with the action type
appended), separately for the actor and the critic, and TD3's MLP heads regress the six
numbers of ``sadem/Manipulate-v0``'s ``action_mode="contact"`` (a position in the
bin) or ``"object-contact"`` (a position relative to the object).

:class:`ContactTD3` is SB3's TD3 with the demonstration recipe of the per-point agent:
``demo_ratio`` of every batch drawn from a demonstration buffer and a behaviour-cloning
term on the actor for those samples.
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import DictReplayBuffer
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.utils import polyak_update
from stable_baselines3.td3.td3 import TD3
from torch.nn import functional as F

from sadem.agents.demos import DemonstrationBatches
from sadem.agents.hybrid import (
    ObservationSpec,
    build_batch,
    cloud_layout,
    cloud_xyz,
    geometry_parts,
)
from sadem.agents.td3 import record_updates
from sadem.nets.pointnet2 import PointNet2, PointNet2Config, plan_geometry


class CloudEncoder(BaseFeaturesExtractor):
    """The scene's PointNet++ features, max-pooled over all points, plus the conditions
    (the action type): ``(B, out_dim + cond_dim)``."""

    def __init__(self, observation_space: spaces.Dict, spec: dict, backbone: dict) -> None:
        spec_ = ObservationSpec.from_dict(spec)
        config = PointNet2Config.from_dict(backbone)
        layout = cloud_layout(spec_, observation_space)
        super().__init__(observation_space, config.out_dim + layout.cond_dim)
        self.layout, self.config = layout, config
        self.backbone = PointNet2(layout.in_dim, config)

    def forward(self, obs: dict[str, th.Tensor]) -> th.Tensor:
        xyz = cloud_xyz(obs, self.layout)
        geometry = plan_geometry(xyz, self.config, geometry_parts(self.layout))
        batch = build_batch(obs, self.layout, geometry)
        features = self.backbone(batch.xyz, batch.feats, batch.geometry).amax(dim=1)
        return th.cat([features, batch.cond], dim=-1)


class ContactTD3(DemonstrationBatches, TD3):
    """SB3's TD3 (the same update, target smoothing and delayed actor), plus
    demonstrations: while :meth:`set_demonstrations` holds a buffer, ``demo_ratio`` of
    every batch comes from it, and the actor's loss adds ``bc_weight`` times the mean
    squared error between its action and the demonstrated one on those samples (TD3+BC's
    term, Fujimoto and Gu 2021, without its Q normalisation, as the per-point agent's
    term has none).

    Args:
        demo_ratio: share of every batch drawn from the demonstrations, in [0, 1).
        bc_weight: weight of the behaviour-cloning term, >= 0.
    """

    def __init__(
        self, *args: Any, demo_ratio: float = 0.0, bc_weight: float = 0.0, **kwargs: Any
    ) -> None:
        if not 0.0 <= demo_ratio < 1.0 or bc_weight < 0.0:
            raise ValueError(
                f"need 0 <= demo_ratio < 1 and bc_weight >= 0, got {demo_ratio}, {bc_weight}"
            )
        self.demo_ratio = demo_ratio
        self.bc_weight = bc_weight
        self.demo_buffer: DictReplayBuffer | None = None
        super().__init__(*args, **kwargs)

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        self.policy.set_training_mode(True)
        self._update_learning_rate([self.actor.optimizer, self.critic.optimizer])
        actor_losses, critic_losses, bc_losses = [], [], []
        for _ in range(gradient_steps):
            self._n_updates += 1
            batch, n_demo = self._sample(batch_size)
            with th.no_grad():
                noise = batch.actions.clone().normal_(0, self.target_policy_noise)
                noise = noise.clamp(-self.target_noise_clip, self.target_noise_clip)
                next_actions = (self.actor_target(batch.next_observations) + noise).clamp(-1, 1)
                next_q = th.cat(self.critic_target(batch.next_observations, next_actions), dim=1)
                next_q = next_q.min(dim=1, keepdim=True).values
                target = batch.rewards + (1 - batch.dones) * self.gamma * next_q
            q = self.critic(batch.observations, batch.actions)
            critic_loss = sum(F.mse_loss(q_k, target) for q_k in q)
            self.critic.optimizer.zero_grad()
            critic_loss.backward()  # type: ignore[union-attr]
            self.critic.optimizer.step()
            critic_losses.append(critic_loss.item())  # type: ignore[union-attr]

            if self._n_updates % self.policy_delay == 0:
                actions = self.actor(batch.observations)
                actor_loss = -self.critic.q1_forward(batch.observations, actions).mean()
                if n_demo > 0 and self.bc_weight > 0.0:
                    bc = F.mse_loss(actions[:n_demo], batch.actions[:n_demo])
                    bc_losses.append(bc.item())
                    actor_loss = actor_loss + self.bc_weight * bc
                self.actor.optimizer.zero_grad()
                actor_loss.backward()
                self.actor.optimizer.step()
                actor_losses.append(actor_loss.item())
                polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
                polyak_update(self.actor.parameters(), self.actor_target.parameters(), self.tau)

        record_updates(
            self.logger,
            self._n_updates,
            critic_loss=critic_losses,
            actor_loss=actor_losses,
            bc_loss=bc_losses,
        )


def make_regress_model(config: Any, env: Any, **kwargs: Any) -> ContactTD3:
    """:class:`ContactTD3` for an :class:`~sadem.agents.config.AgentConfig` whose
    ``algorithm`` is ``"td3"``: the same backbone, learning rate, batch, warm-up, update
    ratio and demonstration recipe as the hybrid agent (critic updates per step as
    gradient steps, the actor at its ratio)."""
    if config.n_step != 1:
        raise ValueError(f"n_step {config.n_step} applies to the per-point agent's buffer")
    if config.goal_relabel != 0.0:
        raise ValueError(
            f"goal_relabel {config.goal_relabel} applies to the per-point agent's buffer"
        )
    if config.margin_weight > 0.0:
        raise ValueError(
            f"margin_weight {config.margin_weight} applies to the per-point agent; the "
            "regress-contact agent has no points to rank"
        )
    policy_kwargs = {
        "features_extractor_class": CloudEncoder,
        "features_extractor_kwargs": {
            "spec": asdict(config.spec),
            "backbone": asdict(config.backbone),
        },
        "share_features_extractor": False,
        "net_arch": list(config.critic_hidden),
    }
    n_actions = env.action_space.shape[0]
    noise = NormalActionNoise(
        th.zeros(n_actions).numpy(), config.exploration_noise * th.ones(n_actions).numpy()
    )
    return ContactTD3(
        "MultiInputPolicy",
        env,
        learning_rate=config.learning_rate,
        buffer_size=config.buffer_size,
        learning_starts=config.learning_starts,
        batch_size=config.batch_size,
        tau=config.tau,
        gamma=config.gamma,
        # Fractional ratios as SB3 allows them: one update every few steps below one.
        train_freq=max(1, round(1.0 / config.critic_updates_per_step)),
        gradient_steps=max(1, round(config.critic_updates_per_step)),
        policy_delay=max(1, round(config.critic_updates_per_step / config.actor_updates_per_step)),
        action_noise=noise,
        target_policy_noise=config.target_policy_noise,
        target_noise_clip=config.target_noise_clip,
        policy_kwargs=policy_kwargs,
        demo_ratio=config.demo_ratio,
        bc_weight=config.bc_weight,
        **kwargs,
    )
