"""The replay buffer of the per-point agents: SB3's dict buffer plus the PointNet++
indices of every observation, stored once, with n-step windows and goal relabelling
computed when a batch is drawn."""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import DictReplayBuffer

from sadem.agents.hybrid import (
    cloud_layout,
    cloud_xyz,
    geometry_parts,
    resolve_backbone,
    resolve_spec,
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
from sadem.nets.pointnet2 import (
    geometry_index_shapes,
    geometry_indices,
    plan_geometry,
)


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
