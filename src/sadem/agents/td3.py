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
"""

from __future__ import annotations

import copy
import io
from dataclasses import asdict
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import DictReplayBuffer
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule
from stable_baselines3.common.utils import polyak_update
from stable_baselines3.td3.td3 import TD3
from torch.nn import functional as F

from sadem.agents.hybrid import (
    LAMBDA_INVERSE_TEMPERATURE,
    LOW_LEVEL_SPEC,
    ActorMap,
    CloudBatch,
    CloudLayout,
    CriticMap,
    ObservationSpec,
    build_batch,
    cloud_layout,
    cloud_xyz,
    expected_q,
    geometry_parts,
    select_points,
    selection_probs,
)
from sadem.agents.relabel import (
    FLOW,
    POINTS,
    GoalRelabeling,
    relabel_flow,
    upright_cosine,
)
from sadem.core.geometry import kabsch_batch
from sadem.envs.manipulate import HINT
from sadem.nets.heads import clip_params
from sadem.nets.pointnet2 import (
    BACKBONES,
    Geometry,
    PointNet2Config,
    geometry_from_indices,
    geometry_index_shapes,
    geometry_indices,
    plan_geometry,
)


def resolve_backbone(backbone: str | dict | PointNet2Config) -> PointNet2Config:
    """A backbone by preset name (``"paper"``, ``"cpu"``), as a dict, or as a config."""
    if isinstance(backbone, PointNet2Config):
        return backbone
    if isinstance(backbone, dict):
        return PointNet2Config.from_dict(backbone)
    if backbone not in BACKBONES:
        raise ValueError(f"unknown backbone {backbone!r}; expected one of {sorted(BACKBONES)}")
    return BACKBONES[backbone]


def resolve_spec(spec: dict | ObservationSpec | None) -> ObservationSpec:
    if spec is None:
        return LOW_LEVEL_SPEC
    return spec if isinstance(spec, ObservationSpec) else ObservationSpec.from_dict(spec)


def _greedy_value(q: th.Tensor, lam: float, mask: th.Tensor | None) -> th.Tensor:
    """The best selectable point's value ``(B,)`` of ``q (B, M)``."""
    del lam
    return (q if mask is None else q.masked_fill(~mask, float("-inf"))).amax(dim=-1)


BOOTSTRAPS = {"softmax": expected_q, "greedy": _greedy_value}
"""The next state's value in Eq. 4's target, by name (``HybridTD3(bootstrap=...)``)."""

SELECTIONS = {
    "q1": lambda q: q[0],
    "min": lambda q: q.min(dim=0).values,
    "mean": lambda q: q.mean(dim=0),
}
"""The greedy policy's point scores from the twin critics' ``(n_critics, B, M)``, by name
(:attr:`HybridPolicy.selection`)."""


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


def record_updates(logger: Any, n_updates: int, **values: list[float]) -> None:
    """Log the update count and the mean of each non-empty list as ``train/<name>``."""
    logger.record("train/n_updates", n_updates, exclude="tensorboard")
    for name, seen in values.items():
        if seen:
            logger.record(f"train/{name}", float(np.mean(seen)))


class HybridSamples(NamedTuple):
    """A replay batch: observations as tensors ``(B, ...)`` plus their geometry indices."""

    observations: dict[str, th.Tensor]
    geometry: dict[str, th.Tensor]
    actions: th.Tensor  # (B, 1 + P): point index, parameters
    next_observations: dict[str, th.Tensor]
    next_geometry: dict[str, th.Tensor]
    dones: th.Tensor  # (B, 1), 0 where the episode was only truncated
    rewards: th.Tensor  # (B, 1): the discounted sum of the window's rewards
    discounts: th.Tensor  # (B, 1): gamma ** (the window's length), the bootstrap's weight


class HybridReplayBuffer(DictReplayBuffer):
    """SB3's dict replay buffer plus the PointNet++ indices of every observation.

    ``spec`` and ``backbone`` (dicts, as saved with the model) say how the scene is built
    and sampled. Clouds are stored as float16, indices as uint8 (scenes of <= 256 points),
    int16 (<= 32768) or int32: about 9 kB a transition at 128 + 128 points, against
    18.5 kB with float32 clouds and int16 indices.

    With ``n_step`` > 1 a sample is an n-step window (as in DQfD and Rainbow): from the
    drawn transition on, up to ``n_step`` transitions of the same episode, ending early at
    the episode's end or at the newest transition stored; its reward is their
    ``gamma``-discounted sum, its next observation and termination the window's last,
    its discount ``gamma ** length``. Transitions are stored one by one, so the buffer's
    files do not depend on ``n_step``.

    With ``relabel_ratio`` > 0 (one-step targets only), that fraction of the drawn
    transitions whose episode later reaches an upright state gets such a state's pose as
    its goal, with the reward and termination recomputed (:mod:`sadem.agents.relabel`);
    again at sample time, so the files do not depend on it either.
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Dict,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        spec: dict | None = None,
        backbone: dict | str = "cpu",
        n_step: int = 1,
        gamma: float = 0.99,
        relabel_ratio: float = 0.0,
    ) -> None:
        if n_step < 1:
            raise ValueError(f"n_step must be >= 1, got {n_step}")
        relabeling = GoalRelabeling(relabel_ratio) if relabel_ratio != 0.0 else None
        if relabeling is not None:
            if n_step != 1:
                raise ValueError(f"goal relabelling needs one-step targets, not n_step {n_step}")
            missing = {POINTS, FLOW} - set(observation_space.spaces)
            if missing:
                raise ValueError(
                    f"goal relabelling needs the observation keys {sorted(missing)} "
                    "(Manipulate-v0's); this observation has none of them"
                )
            if HINT in observation_space.spaces:
                raise ValueError(
                    f"goal relabelling would leave the {HINT!r} observation at the old goal; "
                    "train a hint preset without it"
                )
        super().__init__(
            buffer_size,
            observation_space,
            action_space,
            device,
            n_envs=n_envs,
            optimize_memory_usage=optimize_memory_usage,
            handle_timeout_termination=handle_timeout_termination,
        )
        self.layout = cloud_layout(resolve_spec(spec), observation_space)
        self.backbone = resolve_backbone(backbone)
        self.n_step = int(n_step)
        self.gamma = float(gamma)
        self.relabeling = relabeling
        # Clouds (positions, per-point features, labels) in float16: about 0.25 mm at
        # 0.5 m and 5e-4 on a unit normal, far below what the agents resolve, for half
        # the memory of the largest arrays (the buffer is pickled at every checkpoint).
        # np.zeros does not touch the float32 arrays SB3 allocated, so they cost nothing.
        cloud_keys = {
            key
            for c in self.layout.spec.clouds
            for key in (c.points, *c.features, *([c.label] if c.label else []))
        }
        for store in (self.observations, self.next_observations):
            for key in cloud_keys:
                store[key] = np.zeros(store[key].shape, np.float16)
        n = self.layout.n_points
        dtype = np.uint8 if n <= 2**8 else np.int16 if n <= 2**15 else np.int32
        shapes = geometry_index_shapes(self.layout.n_points, self.backbone)
        self.geometry = {
            k: np.zeros((self.buffer_size, self.n_envs, *s), dtype) for k, s in shapes.items()
        }
        self.next_geometry = {k: np.zeros_like(v) for k, v in self.geometry.items()}

    def _indices(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Geometry indices of a batch of observations ``(n_envs, ...)``, memoised.

        A step's next observation is the following step's observation (unless an env
        reset), and the agent plans the observation it acts on before it is stored: with
        the two latest results kept, each observation is planned once instead of three
        times (act, store as ``obs``, store as ``next_obs``).
        """
        xyz = np.concatenate([obs[c.points] for c in self.layout.spec.clouds], axis=1)
        cache: list[tuple[np.ndarray, dict[str, np.ndarray]]] = getattr(self, "_plans", [])
        for key, value in cache:
            if key.shape == xyz.shape and np.array_equal(key, xyz):
                return value
        clouds = {c.points: th.as_tensor(obs[c.points]) for c in self.layout.spec.clouds}
        xyz_seen = cloud_xyz(clouds, self.layout)
        geometry = plan_geometry(xyz_seen, self.backbone, geometry_parts(self.layout))
        value = {k: v.numpy() for k, v in geometry_indices(geometry).items()}
        self._plans = [*cache[-1:], (xyz.copy(), value)]
        return value

    def planned(self, obs: dict[str, np.ndarray]) -> dict[str, th.Tensor]:
        """:meth:`_indices` as tensors on the buffer's device (for acting)."""
        return {k: th.as_tensor(v, device=self.device) for k, v in self._indices(obs).items()}

    def add(  # type: ignore[override]
        self,
        obs: dict[str, np.ndarray],
        next_obs: dict[str, np.ndarray],
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        for store, o in ((self.geometry, obs), (self.next_geometry, next_obs)):
            for key, value in self._indices(o).items():
                store[key][self.pos] = value
        super().add(obs, next_obs, action, reward, done, infos)

    # -- compact files ---------------------------------------------------------------

    def _stores(self) -> dict[str, dict[str, np.ndarray]]:
        return {
            "obs": self.observations,
            "next_obs": self.next_observations,
            "geometry": self.geometry,
            "next_geometry": self.next_geometry,
            "": {
                "actions": self.actions,
                "rewards": self.rewards,
                "dones": self.dones,
                "timeouts": self.timeouts,
            },
        }

    def save_npz(self, path: str | Path) -> None:
        """Write the filled part of the buffer (not the preallocated rest) to ``path``.

        A pickled SB3 buffer holds all ``buffer_size`` slots however few are filled
        (886 MB at 100 k slots); this file grows with the transitions stored.
        """
        filled = self.buffer_size if self.full else self.pos
        arrays = {
            f"{group}/{key}": value[:filled]
            for group, store in self._stores().items()
            for key, value in store.items()
        }
        meta = np.array([self.pos, int(self.full), self.buffer_size, self.n_envs], np.int64)
        with open(path, "wb") as f:
            np.savez(f, __meta__=meta, **arrays)

    def load_npz(self, path: str | Path) -> None:
        """Fill the buffer from :meth:`save_npz`'s file; a mismatch raises ValueError."""
        with np.load(path) as data:
            pos, full, size, n_envs = (int(v) for v in data["__meta__"])
            if (size, n_envs) != (self.buffer_size, self.n_envs):
                raise ValueError(
                    f"replay buffer {path} has {size} slots x {n_envs} envs, this one "
                    f"{self.buffer_size} x {self.n_envs}"
                )
            filled = size if full else pos
            for group, store in self._stores().items():
                for key, value in store.items():
                    name = f"{group}/{key}"
                    if name not in data.files:
                        raise ValueError(f"replay buffer {path} has no array {name!r}")
                    saved = data[name]
                    if saved.shape[1:] != value.shape[1:] or saved.shape[0] != filled:
                        raise ValueError(
                            f"replay buffer {path}: array {name!r} has shape {saved.shape}, "
                            f"expected ({filled}, *{value.shape[1:]})"
                        )
                    value[:filled] = saved
        self.pos, self.full = pos, bool(full)

    def _get_samples(  # type: ignore[override]
        self, batch_inds: np.ndarray, env: Any = None
    ) -> HybridSamples:
        env_inds = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        last, rewards, discounts = self._windows(batch_inds, env_inds)
        obs = {k: v[batch_inds, env_inds] for k, v in self.observations.items()}
        next_obs = {k: v[last, env_inds] for k, v in self.next_observations.items()}
        dones = self.dones[last, env_inds] * (1 - self.timeouts[last, env_inds])
        if self.relabeling is not None:
            self._relabel(batch_inds, env_inds, obs, next_obs, rewards, dones)

        def take_int(arrays: dict[str, np.ndarray], rows: np.ndarray) -> dict[str, th.Tensor]:
            return {
                k: th.as_tensor(v[rows, env_inds].astype(np.int64), device=self.device)
                for k, v in arrays.items()
            }

        return HybridSamples(
            observations={k: self.to_torch(v) for k, v in obs.items()},
            geometry=take_int(self.geometry, batch_inds),
            actions=self.to_torch(self.actions[batch_inds, env_inds]),
            next_observations={k: self.to_torch(v) for k, v in next_obs.items()},
            next_geometry=take_int(self.next_geometry, last),
            dones=self.to_torch(dones).reshape(-1, 1),
            rewards=self.to_torch(rewards.reshape(-1, 1)),
            discounts=self.to_torch(discounts.reshape(-1, 1)),
        )

    def _stored_after(self, batch_inds: np.ndarray) -> np.ndarray:
        """How many transitions from each drawn one up to the newest (consecutive in time)."""
        if self.full:
            stored = (self.pos - batch_inds) % self.buffer_size
            stored[stored == 0] = self.buffer_size
            return stored
        return self.pos - batch_inds

    def _episode_rows(
        self, batch_inds: np.ndarray, env_inds: np.ndarray, horizon: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """The rows of each drawn transition and of the ``horizon - 1`` after it, and
        whether each is still of its episode (stored, and no earlier one ended it)."""
        stored = self._stored_after(batch_inds)
        rows = (batch_inds[:, None] + np.arange(horizon)) % self.buffer_size
        reached = np.zeros(rows.shape, bool)
        live = np.ones(len(batch_inds), bool)
        for k in range(horizon):
            live &= k < stored
            reached[:, k] = live
            live &= self.dones[rows[:, k], env_inds] == 0  # the episode ended here
        return rows, reached

    def _windows(
        self, batch_inds: np.ndarray, env_inds: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each sample's n-step window (class docstring): the index of its last
        transition, its discounted reward sum and ``gamma ** length``."""
        rows, reached = self._episode_rows(batch_inds, env_inds, self.n_step)
        length = reached.sum(axis=1)  # >= 1: the drawn transition itself
        last = rows[np.arange(len(rows)), length - 1]
        gammas = (self.gamma ** np.arange(self.n_step)).astype(np.float32)
        rewards = np.where(reached, self.rewards[rows, env_inds[:, None]], 0.0) @ gammas
        discounts = (self.gamma**length).astype(np.float32)
        return last, rewards.astype(np.float32), discounts

    def _relabel(
        self,
        batch_inds: np.ndarray,
        env_inds: np.ndarray,
        obs: dict[str, np.ndarray],
        next_obs: dict[str, np.ndarray],
        rewards: np.ndarray,
        dones: np.ndarray,
    ) -> None:
        """Give ``relabeling.ratio`` of the drawn transitions, in place, the goal of an
        upright state later in their episode (:mod:`sadem.agents.relabel`)."""
        cfg = self.relabeling
        assert cfg is not None
        n = len(batch_inds)
        rows, reached = self._episode_rows(batch_inds, env_inds, cfg.horizon)
        envs = np.broadcast_to(env_inds[:, None], rows.shape)
        r, e = rows[reached], envs[reached]
        # A rigid map is fixed by a few points: fit it to every k-th of each cloud.
        stride = max(1, self.next_observations[POINTS].shape[2] // cfg.fit_points)
        points = self.next_observations[POINTS][r, e, ::stride].astype(np.float32)
        rot, shift = kabsch_batch(points, points + self.next_observations[FLOW][r, e, ::stride])
        left_bin = (
            (self.dones[r, e] == 1)
            & (self.timeouts[r, e] == 0)
            & (self.rewards[r, e] <= -cfg.success_distance)
        )
        goal = np.zeros(rows.shape, bool)
        goal[reached] = (upright_cosine(rot) >= np.cos(cfg.upright_tol)) & ~left_bin
        chosen = np.where(goal, np.random.random(rows.shape), -1.0).argmax(axis=1)
        picked = np.flatnonzero(goal.any(axis=1) & (np.random.random(n) < cfg.ratio))
        if not len(picked):
            return
        # Row-major order of the reached states: sample i's k-th is at offsets[i] + k.
        offsets = np.cumsum(reached.sum(axis=1)) - reached.sum(axis=1)
        at = offsets[picked] + chosen[picked]
        goal_rot, goal_shift = rot[at], shift[at]
        for store in (obs, next_obs):
            store[FLOW] = store[FLOW].astype(np.float32)
            store[FLOW][picked] = relabel_flow(
                store[POINTS][picked], store[FLOW][picked], goal_rot, goal_shift
            )
        distance = np.linalg.norm(next_obs[FLOW][picked], axis=-1).mean(axis=-1)
        upright = upright_cosine(rot[offsets[picked]]) >= np.cos(cfg.upright_tol)
        rewards[picked] = -distance
        dones[picked] = upright & (distance < cfg.success_distance)


class HybridPolicy(BasePolicy):
    """Per-point actor and twin-critic maps with their target copies.

    :param backbone: PointNet++ size, by name (``"paper"``, ``"cpu"``) or as a dict.
    :param spec: the observation contract (:class:`~sadem.agents.hybrid.ObservationSpec`
        or its dict); default: the low-level agent's.
    :param actor_hidden: widths of the per-point actor MLP.
    :param critic_hidden: widths of each per-point Q MLP.
    :param param_kind: ``"unit"`` (a unit vector, e.g. a push direction) or ``"tanh"``
        (each parameter in [-1, 1]).
    :param softmax_lambda: lambda of the point-selection softmax(lambda q) (see
        :class:`~sadem.agents.config.AgentConfig` for the choice of default).
    :param condition_actor: also feed the condition keys to the actor head (the paper feeds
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


class HybridTD3(DemonstrationBatches, TD3):
    """TD3 with per-point hybrid actions (see the module docstring).

    Defaults are the low-level column of Table 1. ``gradient_steps`` is not a parameter:
    the update count follows the number of collected transitions times
    ``critic_updates_per_step``, and the actor (with the target networks) is updated every
    ``critic_updates_per_step / actor_updates_per_step`` critic updates.

    :param epsilon: probability of a uniform point instead of the softmax draw.
    :param exploration_noise: std of the Gaussian noise on the chosen point's parameters.
    :param demo_ratio: share of every batch drawn from the demonstration buffer
        (:meth:`set_demonstrations`; 0.5 is RLPD's symmetric sampling), while it holds any.
    :param bootstrap: the next state's value in Eq. 4's target: ``"softmax"`` (the
        expectation under the selection softmax, the paper's) or ``"greedy"`` (the best
        point's, as the greedy evaluation policy acts).
    :param bc_weight: weight of a behaviour-cloning term on the actor for the
        demonstration samples: ``1 - cos`` between the actor's parameters at the
        demonstrated point and the demonstrated parameters (unit push directions), or
        their mean squared error (bounded ``tanh`` parameters: the high level's pose
        and type).
    :param margin_weight: weight of a large-margin term on the critics for the
        demonstration samples (DQfD, Hester et al. 2018, Eq. 2, per point): the
        demonstrated point must score ``margin`` above every point farther than
        ``margin_radius`` from it (each at the actor's parameters). It teaches the critic
        to rank, which the Bellman error at the taken point alone does not.
    :param margin: that margin, in the units of Q (the reward's: metres of distance).
    :param margin_radius: points this close to the demonstrated one (m, in the
        observation's frame) are not pushed below it.
    :param n_step: length of the return windows of Eq. 4's target (1: the paper's
        one-step target; see :class:`HybridReplayBuffer`).
    :param goal_relabel: fraction of the online transitions drawn for an update that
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
