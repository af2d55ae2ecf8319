"""HybridTD3: the per-point hybrid discrete-continuous TD3 of SA-DEM, on Stable-Baselines3.

Users get SB3's ``learn / save / load / predict``, callbacks, VecEnvs and TensorBoard
logging. What differs from SB3's TD3:

* the policy (:class:`HybridPolicy`) holds per-point actor and critic maps; an action is
  ``[point index, continuous parameters...]`` (see :mod:`sadem.agents.hybrid` for the
  observation contract);
* a point is drawn from softmax(lambda q) while training (optionally mixed with epsilon
  uniform) and taken by argmax in evaluation (``predict(deterministic=True)``); Gaussian
  exploration noise perturbs the chosen point's parameters;
* the critic target is Eq. 4 (expectation under the target softmax of the min of the twin
  target critics, with target policy smoothing) and the actor loss Eq. 3 (softmax-weighted
  per-point DPG);
* update ratios are per environment transition, as in Table 1: ``critic_updates_per_step``
  (2) and ``actor_updates_per_step`` (0.5);
* the replay buffer (:class:`HybridReplayBuffer`) stores, with every observation, the
  PointNet++ sampling and grouping indices, computed once when the transition is stored,
  so training never runs farthest point sampling.

The policy lives in :mod:`~sadem.agents.policy`, the replay buffer in
:mod:`~sadem.agents.buffers` and the demonstration batches in :mod:`~sadem.agents.demos`;
their names are importable from here too (checkpoints name
``sadem.agents.td3.HybridPolicy`` and ``sadem.agents.td3.HybridReplayBuffer``).
"""

from __future__ import annotations

import io
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.type_aliases import GymEnv, Schedule
from stable_baselines3.common.utils import polyak_update
from stable_baselines3.td3.td3 import TD3
from torch.nn import functional as F

from sadem.agents.buffers import HybridReplayBuffer, HybridSamples
from sadem.agents.demos import DemonstrationBatches, concat_samples
from sadem.agents.hybrid import (
    CloudBatch,
    expected_q,
    resolve_backbone,
    resolve_spec,
    selection_probs,
)
from sadem.agents.policy import SELECTIONS, HybridPolicy
from sadem.nets.heads import clip_params

__all__ = [
    "BOOTSTRAPS",
    "SELECTIONS",
    "DemonstrationBatches",
    "HybridPolicy",
    "HybridReplayBuffer",
    "HybridSamples",
    "HybridTD3",
    "concat_samples",
    "record_updates",
    "resolve_backbone",
    "resolve_spec",
]


def _greedy_value(q: th.Tensor, lam: float, mask: th.Tensor | None) -> th.Tensor:
    """The best selectable point's value ``(B,)`` of ``q (B, M)``."""
    del lam
    return (q if mask is None else q.masked_fill(~mask, float("-inf"))).amax(dim=-1)


BOOTSTRAPS = {"softmax": expected_q, "greedy": _greedy_value}
"""The next state's value in Eq. 4's target, by name (``HybridTD3(bootstrap=...)``)."""


def record_updates(logger: Any, n_updates: int, **values: list[float]) -> None:
    """Log the update count and the mean of each non-empty list as ``train/<name>``."""
    logger.record("train/n_updates", n_updates, exclude="tensorboard")
    for name, seen in values.items():
        if seen:
            logger.record(f"train/{name}", float(np.mean(seen)))


class HybridTD3(DemonstrationBatches, TD3):
    """TD3 with per-point hybrid actions (see the module docstring).

    Defaults are the low-level column of Table 1. ``gradient_steps`` is not a parameter:
    the update count follows the number of collected transitions times
    ``critic_updates_per_step``, and the actor (with the target networks) is updated every
    ``critic_updates_per_step / actor_updates_per_step`` critic updates.

    Args:
        epsilon: probability of a uniform point instead of the softmax draw.
        exploration_noise: std of the Gaussian noise on the chosen point's parameters.
        demo_ratio: share of every batch drawn from the demonstration buffer
            (:meth:`set_demonstrations`; 0.5 is RLPD's symmetric sampling), while it holds any.
        bootstrap: the next state's value in Eq. 4's target: ``"softmax"`` (the
            expectation under the selection softmax, the paper's) or ``"greedy"`` (the best
            point's, as the greedy evaluation policy acts).
        bc_weight: weight of a behaviour-cloning term on the actor for the
            demonstration samples: ``1 - cos`` between the actor's parameters at the
            demonstrated point and the demonstrated parameters (unit push directions), or
            their mean squared error (bounded ``tanh`` parameters: the high level's pose
            and type).
        margin_weight: weight of a large-margin term on the critics for the
            demonstration samples (DQfD, Hester et al. 2018, Eq. 2, per point): the
            demonstrated point must score ``margin`` above every point farther than
            ``margin_radius`` from it (each at the actor's parameters). It teaches the critic
            to rank, which the Bellman error at the taken point alone does not.
        margin: that margin, in the units of Q (the reward's: metres of distance).
        margin_radius: points this close to the demonstrated one (m, in the
            observation's frame) are not pushed below it.
        n_step: length of the return windows of Eq. 4's target (1: the paper's
            one-step target; see :class:`HybridReplayBuffer`).
        goal_relabel: fraction of the online transitions drawn for an update that
            get a later upright state of their episode as the goal (0: none, the paper's;
            see :mod:`sadem.agents.relabel`). Demonstrations keep their goals.
    """

    policy_aliases = {"HybridPolicy": HybridPolicy}  # noqa: RUF012 (SB3's class attribute)
    policy: HybridPolicy
    replay_buffer: HybridReplayBuffer

    def __init__(
        self,
        policy: str | type[HybridPolicy] = "HybridPolicy",
        env: GymEnv | str | None = None,
        learning_rate: float | Schedule = 1e-4,
        buffer_size: int = 100_000,
        learning_starts: int = 10_000,
        batch_size: int = 64,
        tau: float = 0.005,
        gamma: float = 0.99,
        critic_updates_per_step: float = 2.0,
        actor_updates_per_step: float = 0.5,
        epsilon: float = 0.0,
        exploration_noise: float = 0.1,
        target_policy_noise: float = 0.2,
        target_noise_clip: float = 0.5,
        demo_ratio: float = 0.0,
        bc_weight: float = 0.0,
        margin_weight: float = 0.0,
        margin: float = 0.05,
        margin_radius: float = 0.01,
        bootstrap: str = "softmax",
        n_step: int = 1,
        goal_relabel: float = 0.0,
        train_freq: int | tuple[int, str] = 1,
        policy_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        if not 0 < actor_updates_per_step <= critic_updates_per_step:
            raise ValueError(
                "need 0 < actor_updates_per_step <= critic_updates_per_step, got "
                f"{actor_updates_per_step} and {critic_updates_per_step}"
            )
        super().__init__(
            policy,
            env,  # type: ignore[arg-type]
            learning_rate=learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=-1,
            replay_buffer_class=HybridReplayBuffer,
            policy_delay=max(1, round(critic_updates_per_step / actor_updates_per_step)),
            target_policy_noise=target_policy_noise,
            target_noise_clip=target_noise_clip,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=False,
        )
        self.critic_updates_per_step = critic_updates_per_step
        self.actor_updates_per_step = actor_updates_per_step
        self.epsilon = epsilon
        self.exploration_noise = exploration_noise
        if not 0.0 <= demo_ratio < 1.0 or bc_weight < 0.0:
            raise ValueError(
                f"need 0 <= demo_ratio < 1 and bc_weight >= 0, got {demo_ratio}, {bc_weight}"
            )
        if margin_weight < 0.0 or margin < 0.0 or margin_radius < 0.0:
            raise ValueError(
                f"need margin_weight, margin and margin_radius >= 0, got {margin_weight}, "
                f"{margin}, {margin_radius}"
            )
        if bootstrap not in BOOTSTRAPS:
            raise ValueError(f"unknown bootstrap {bootstrap!r}; use one of {list(BOOTSTRAPS)}")
        self.bootstrap = bootstrap
        self.n_step = n_step
        self.goal_relabel = goal_relabel
        self.demo_ratio = demo_ratio
        self.bc_weight = bc_weight
        self.margin_weight = margin_weight
        self.margin = margin
        self.margin_radius = margin_radius
        self.demo_buffer: HybridReplayBuffer | None = None
        # Fractional update ratios carry over between calls to train().
        self._update_credit = 0.0
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        kwargs = self.policy_kwargs
        self.replay_buffer_kwargs = {
            "spec": asdict(resolve_spec(kwargs.get("spec"))),
            "backbone": asdict(resolve_backbone(kwargs.get("backbone", "cpu"))),
            "n_step": self.n_step,
            "gamma": self.gamma,
            "relabel_ratio": self.goal_relabel,
        }
        super()._setup_model()

    def save_replay_buffer(self, path: str | Path | io.BufferedIOBase) -> None:
        """SB3's pickle, or, for a path ending in ``.npz``, only the filled transitions."""
        if isinstance(path, str | Path) and str(path).endswith(".npz"):
            self.replay_buffer.save_npz(path)
        else:
            super().save_replay_buffer(path)

    def load_replay_buffer(
        self,
        path: str | Path | io.BufferedIOBase,
        truncate_last_traj: bool = True,
    ) -> None:
        """Load either format of :meth:`save_replay_buffer`."""
        if isinstance(path, str | Path) and str(path).endswith(".npz"):
            self.replay_buffer.load_npz(path)
        else:
            super().load_replay_buffer(path, truncate_last_traj)

    def _sample_action(
        self, learning_starts: int, action_noise: Any = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        """Warm-up: uniform actions; then softmax point draws plus parameter noise.

        Actions are stored unscaled (the point index must survive exactly).
        """
        obs, _ = self.policy.obs_to_tensor(self._last_obs)  # type: ignore[arg-type]
        with th.no_grad():
            # Planned through the buffer, which then reuses the plan when it stores obs.
            indices = self.replay_buffer.planned(self._last_obs)  # type: ignore[arg-type]
            batch = self.policy.batch(obs, indices)  # type: ignore[arg-type]
            if self.num_timesteps < learning_starts:
                action = self.policy.random_action(batch)
            else:
                action = self.policy.act(
                    batch, False, epsilon=self.epsilon, noise_std=self.exploration_noise
                )
        action_np = action.cpu().numpy().astype(np.float32)
        return action_np, action_np

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        self.policy.set_training_mode(True)
        self._update_learning_rate([self.actor.optimizer, self.critic.optimizer])
        self._update_credit += gradient_steps * self.critic_updates_per_step
        n_updates = int(self._update_credit)
        self._update_credit -= n_updates

        critic_losses, actor_losses, q_means, bc_losses, margin_losses = [], [], [], [], []
        for _ in range(n_updates):
            self._n_updates += 1
            batch, n_demo = self._sample(batch_size)
            obs = self.policy.batch(batch.observations, batch.geometry)
            next_obs = self.policy.batch(batch.next_observations, batch.next_geometry)

            critic_loss, q = self.critic_loss(batch, obs, next_obs)
            if n_demo > 0 and self.margin_weight > 0.0:
                margin = self.margin_loss(obs, batch, n_demo)
                margin_losses.append(margin.item())
                critic_loss = critic_loss + self.margin_weight * margin
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.critic.optimizer.step()
            critic_losses.append(critic_loss.item())
            q_means.append(q)

            if self._n_updates % self.policy_delay == 0:
                actor_loss = self.actor_loss(obs)
                if n_demo > 0 and self.bc_weight > 0.0:
                    bc = self.bc_loss(obs, batch.actions, n_demo)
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
            q_taken=q_means,
            actor_loss=actor_losses,
            bc_loss=bc_losses,
            margin_loss=margin_losses,
        )

    def critic_loss(
        self, batch: HybridSamples, obs: CloudBatch, next_obs: CloudBatch
    ) -> tuple[th.Tensor, float]:
        """Eq. 4: squared Bellman error of both critics at the taken point.

        y = r + gamma * E_{p_i ~ softmax(lambda q')}[q'_i], with q'_i the min of the twin
        target critics at the target actor's (smoothed) parameters of every point; with
        ``n_step`` > 1, r is the window's discounted reward sum and gamma its
        ``gamma ** length`` (:class:`HybridReplayBuffer`).
        """
        lam = self.policy.softmax_lambda
        with th.no_grad():
            next_params = self.actor_target(next_obs)  # (B, M, P)
            noise = (th.randn_like(next_params) * self.target_policy_noise).clamp(
                -self.target_noise_clip, self.target_noise_clip
            )
            next_params = clip_params(next_params + noise, self.policy.param_kind)
            next_q = self.critic_target(next_obs, next_params).min(dim=0).values  # (B, M)
            next_value = BOOTSTRAPS[self.bootstrap](next_q, lam, next_obs.mask)
            bootstrap = (1 - batch.dones) * batch.discounts * next_value.unsqueeze(-1)
            target = batch.rewards + bootstrap
        index = batch.actions[:, :1].round().long()  # (B, 1)
        params = batch.actions[:, None, 1:]  # (B, 1, P)
        q = self.critic(obs, params, index=index)[:, :, 0]  # (n_critics, B)
        loss = sum(F.mse_loss(q_k.unsqueeze(-1), target) for q_k in q)
        return loss, float(q[0].mean().item())  # type: ignore[return-value]

    def actor_loss(self, obs: CloudBatch) -> th.Tensor:
        """Eq. 3: -sum_i mu(p_i|s) Q1(f_i, pi_i(s)), averaged over the batch.

        The critic features do not depend on the actor, so they are computed without a
        graph; the gradient reaches the actor through the parameters only. The weights mu
        are the selection distribution and are not differentiated.
        """
        params = self.actor(obs)  # (B, M, P)
        with th.no_grad():
            features = self.critic.features(obs)
        q = self.critic(obs, params, features=features, n=1)[0]  # (B, M)
        weights = selection_probs(q.detach(), self.policy.softmax_lambda, obs.mask)
        return -(weights * q.masked_fill(weights == 0, 0.0)).sum(-1).mean()

    def bc_loss(self, obs: CloudBatch, actions: th.Tensor, n_demo: int) -> th.Tensor:
        """How far the actor's parameters at the first ``n_demo`` samples' chosen points
        are from the parameters they took (the demonstrations): ``1 - cos`` for unit
        directions, the mean squared error for bounded (``tanh``) parameters."""
        index = actions[:n_demo, :1].round().long()  # (n, 1)
        demo = CloudBatch(*(_head(field, n_demo) for field in obs))
        params = self.actor(demo, index=index)[:, 0]  # (n, P)
        if self.policy.param_kind == "tanh":
            return F.mse_loss(params, actions[:n_demo, 1:])
        return (1.0 - F.cosine_similarity(params, actions[:n_demo, 1:], dim=-1)).mean()

    def margin_loss(self, obs: CloudBatch, batch: HybridSamples, n_demo: int) -> th.Tensor:
        """DQfD's large-margin loss on the first ``n_demo`` samples (the demonstrations),
        summed over the twin critics: ``max_i [Q(s, i, pi_i(s)) + l_i] - Q(s, i_E, a_E)``
        with ``l_i = margin`` for points farther than ``margin_radius`` from the
        demonstrated point ``i_E`` and 0 for the others (itself included)."""
        demo = CloudBatch(*(_head(field, n_demo) for field in obs))
        actions = batch.actions[:n_demo]
        index = actions[:, :1].round().long()  # (n, 1)
        with th.no_grad():
            proposed = self.actor(demo)  # (n, M, P)
        features = self.critic.features(demo)  # (n, M, F)
        q_all = self.critic(demo, proposed, features=features)  # (n_critics, n, M)
        chosen = features.gather(1, index[..., None].expand(-1, -1, features.shape[-1]))
        q_demo = self.critic(demo, actions[:, None, 1:], features=chosen)[:, :, 0]
        far = ~self.near_demonstrated(batch, n_demo)[:, : q_all.shape[-1]]
        bonus = self.margin * far.to(q_all.dtype)
        scores = q_all + bonus
        if demo.mask is not None:
            scores = scores.masked_fill(~demo.mask, float("-inf"))
        return (scores.max(dim=-1).values - q_demo).mean(dim=-1).sum()

    def selection_loss(self, obs: CloudBatch, batch: HybridSamples, n_demo: int) -> th.Tensor:
        """Minus the log-probability that each twin critic's selection softmax (Eq. 3,
        ``softmax(lambda q_i)``, every point at the actor's parameters and the demonstrated
        point at its demonstrated action) puts on the points within ``margin_radius`` of
        the demonstrated point, for the first ``n_demo`` samples; summed over the critics.
        The supervised step of imitation (:mod:`sadem.training.imitation`): it teaches the
        critic to select where the demonstrator acted, whatever the values' scale."""
        demo = CloudBatch(*(_head(field, n_demo) for field in obs))
        actions = batch.actions[:n_demo]
        index = actions[:, :1].round().long()  # (n, 1)
        with th.no_grad():
            proposed = self.actor(demo)  # (n, M, P)
        params = proposed.scatter(
            1, index[..., None].expand(-1, -1, proposed.shape[-1]), actions[:, None, 1:]
        )
        logits = self.policy.softmax_lambda * self.critic(demo, params)  # (n_critics, n, M)
        if demo.mask is not None:
            logits = logits.masked_fill(~demo.mask, float("-inf"))
        near = self.near_demonstrated(batch, n_demo)[:, : logits.shape[-1]]
        log_p = th.log_softmax(logits, dim=-1)
        return -th.logsumexp(log_p.masked_fill(~near, float("-inf")), dim=-1).mean(-1).sum()

    def near_demonstrated(self, batch: HybridSamples, n: int) -> th.Tensor:
        """``(n, N_sel)``: the selectable points within ``margin_radius`` of the chosen
        point of each of the first ``n`` samples (itself included)."""
        selectable = self.policy.spec.clouds[self.policy.spec.selectable].points
        points = batch.observations[selectable][:n].float()  # (n, N_sel, 3)
        index = batch.actions[:n, :1].round().long()
        centre = points.gather(1, index[..., None].expand(-1, -1, 3))  # (n, 1, 3)
        return (points - centre).norm(dim=-1) <= self.margin_radius


def _head(value: Any, n: int) -> Any:
    """The first ``n`` batch rows of a tensor, of each tensor of a (nested) list, or None."""
    if value is None:
        return None
    if isinstance(value, th.Tensor):
        return value[:n]
    if isinstance(value, dict):
        return {k: _head(v, n) for k, v in value.items()}
    rows = [_head(v, n) for v in value]
    return type(value)(*rows) if hasattr(value, "_fields") else type(value)(rows)
