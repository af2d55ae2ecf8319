"""Gymnasium environment of the SA-DEM high-level decision (``sadem/Decide-v0``)."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from typing import NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from scipy.spatial.transform import Rotation

from sadem.core.geometry import Pose, mat_to_quat, quaternion_distance, upright_rotation, yaw_of
from sadem.core.io import written_files
from sadem.core.types import ACTION_TYPES, PLANE
from sadem.envs.base import WORLD_BOUND, BinEnv, check_action
from sadem.envs.episode import Randomization
from sadem.priors.grasp import GripperSpec
from sadem.priors.grasp_region import GraspPriorConfig, grasp_database
from sadem.priors.poses import rest_height
from sadem.reward.continuous import success_rate, success_rate_discrete
from sadem.reward.success_map import (
    SHIPPED_MAPS,
    SuccessFunction,
    SuccessMap,
    load_map_directory,
    synthetic_success_probability,
)
from sadem.sim.objects import ObjectSpec
from sadem.sim.perception import MeshSurfaceSource, visible_mask
from sadem.sim.primitive import PrimitiveConfig
from sadem.sim.probing import ProbeConfig, probe
from sadem.sim.scene import SceneConfig
from sadem.tasks.decide import (
    HighLevelRewardConfig,
    high_level_reward,
    plan_collides,
    position_distance,
    suggested_pose,
)
from sadem.tasks.manipulate import TaskConfig

__all__ = [
    "DecideEnv",
    "HighLevelRewardConfig",
    "NormalizedDecisions",
    "UprightDecisions",
    "decode_action",
    "plane_subset",
]


MAX_FORCE = 10.0
"""Upper bound (N) of the observed press forces; the presses ask for at most 1.5 N."""


def plane_subset(env_points: np.ndarray, env_labels: np.ndarray) -> np.ndarray:
    """The plane (floor) points ``(N_p, 3)`` of P^env: the candidate target positions.

    In Decide-v0's observations they are exactly ``env_points[:N_p]``, in this order.
    """
    return np.asarray(env_points)[np.asarray(env_labels) == PLANE]


def decode_action(action: np.ndarray) -> tuple[int, np.ndarray, str]:
    """Split a Decide-v0 action ``(5,)``: plane-point index, rotation matrix ``(3, 3)``
    (extrinsic x-y-z Euler angles) and action type (``"poke"`` / ``"flip"``).

    No range check (the env checks against its own plane subset).
    """
    a = np.asarray(action, dtype=np.float64).reshape(-1)
    rot = Rotation.from_euler("xyz", a[1:4]).as_matrix()
    return int(round(a[0])), rot, "flip" if a[4] > 0.0 else "poke"


MapSet = Mapping[tuple[str, str, float], SuccessMap]


class UprightDecisions(NamedTuple):
    """Eq. 5-6 over a grid of z-up decisions of one scene
    (:meth:`DecideEnv.upright_decisions`)."""

    yaws: np.ndarray
    """``(Y,)`` the yaws (rad) of the grid."""
    success: np.ndarray
    """``(N_p, Y)`` S of Eq. 5 at each plane point and yaw (the same for both types)."""
    reward: np.ndarray
    """``(2, N_p, Y)`` Eq. 6 without the collision term, for poke (0) and flip (1)."""


class DecideEnv(BinEnv):
    """The high-level decision of SA-DEM: where and how to put the object, one step.

    ## Description
    The paper's high-level agent (SA-DEM Sec. IV-B, Fig. 4). A non-graspable object
    lies in a bin with four side panels. The robot first explores the object's
    stiffness by pressing it (:mod:`sadem.sim.probing`), then the agent chooses a
    target pose on the floor (a point of the plane subset of the environment cloud
    and an orientation) and the manipulation strategy (poke or flip) that the
    low-level agent (``sadem/Manipulate-v0``) would use to get there. The reward is
    the data-driven continuous reward of Eq. 5-6, read from success-rate maps: no
    low-level motion is simulated. One decision per episode.

    ## Observation
    ``Dict`` (world frame, metres):

    * ``env_points`` ``(N_e, 3)`` float32: P^env, floor then panel points. The first
      ``N_p`` rows (``env.n_plane_points``) are the plane subset, the candidate target
      positions; the rest are wall points.
    * ``env_labels`` ``(N_e,)`` float32: 0.0 plane, 1.0 wall.
    * ``contact_clouds`` ``(T, N_t, 3)`` float32: P_t^con for the T presses, in press
      order: row 0 of each is the fingertip offset position, the others the nearest
      points of the pressed face, dented by the compression ``|F_t| / k_s`` (0 for rigid
      objects), with 0.5 mm noise (:mod:`sadem.sim.probing`).
    * ``contact_forces`` ``(T,)`` float32: the measured press forces (N), ramping over
      0.5-1.5 N; with the clouds they determine k_s
      (:func:`sadem.sim.probing.estimate_stiffness`).
    * ``grasp_points`` ``(N_g, 3)`` float32: P^gsp, the grasp-region prior of the object
      (:mod:`sadem.priors.grasp_region`) in its current pose.
    * ``grasp_labels`` ``(N_g,)`` float32: 1.0 graspable, 0.0 non-graspable.

    ## Action
    ``Box((5,), float32)``:

    * ``a[0]``: index of the target position in the plane subset, i.e. in
      ``env_points[:N_p]``, rounded to the nearest integer, in ``[0, N_p - 1]``. The
      object's centre goes to that point's (x, y).
    * ``a[1:4]``: target orientation as Euler angles (alpha, beta, theta) in
      ``[0, 2 pi]`` about the world x, y and z axes, extrinsic (``R = Rz Ry Rx``), so
      ``(0, 0, theta)`` is the graspable z-up pose with yaw theta, the map's theta_z.
    * ``a[4]``: action type in ``[-1, 1]``: ``<= 0`` poke, ``> 0`` flip.

    The planned position's z is the rest height of the object in the planned
    orientation (the lowest hull vertex on the floor). :func:`decode_action` splits
    an action; ``info["planned_pos"]``, ``info["planned_quat"]`` and
    ``info["action_type"]`` give the target that the low level would receive.

    ## Reward
    Eq. 6: ``S * exp(-(phi1 D_ori + phi2 D_pos)) + R_col - 1`` in ``[-2, 0]``.

    * ``S``: Eq. 5 at the episode's k_s (rigid: inf) from ``S_flip`` and ``S_poke``,
      the success maps of the object interpolated at the planned (x, y, theta_z),
      theta_z the yaw of the nearest z-up orientation (the map's domain is graspable
      poses; a tilted plan is penalized through D_ori). For each strategy the map whose
      stiffness is nearest the episode's (in log k_s; rigid takes a rigid map when
      there is one) is used. Without a map for the object, an analytic stand-in
      (:func:`sadem.reward.success_map.synthetic_success_probability`, shaped like
      Fig. 8) is used and ``info["map_source"]`` says ``"analytic"``.
    * ``D_ori`` (rad), ``D_pos`` (m, in x-y): distances to the suggested pose of the
      chosen strategy, the rule of Sec. IV-B as :mod:`sadem.tasks.manipulate` implements it
      for the low-level targets: poke tips the object up in place (no placement
      jitter), flip stands it against the nearest supporting panel.
    * ``R_col``: ``r_col`` when the object's convex parts in the planned pose
      penetrate the environment cloud (panels, floor) by more than the tolerance.

    Constants: :class:`HighLevelRewardConfig`. ``info`` carries every component:
    ``S``, ``S_flip``, ``S_poke``, ``D_ori``, ``D_pos``, ``collides``, ``R_col``,
    ``suggested_pos``, ``suggested_quat``, ``map_source``, ``k_s``, ``stiffness``.

    ## Starting State
    Object: a stable non-graspable pose, random yaw and x, y in the bin, settled, then
    pressed T times and settled again. Panel layout ``fixed`` or ``random``. Stiffness
    rigid (inf) or soft (k_s log-uniform in [100, 1000] N/m); mass, floor friction and
    size scale randomized as in Manipulate-v0 (:class:`sadem.envs.episode.Randomization`).

    ## Episode End
    Terminated after the one step (the decision); never truncated.

    ## Arguments
    * ``objects``: a set name, an object name, or a list of names / ``ObjectSpec``.
    * ``stiffness``: ``rigid``, ``soft`` or ``mixed`` (half each).
    * ``layout``: ``fixed`` or ``random``.
    * ``maps``: success maps: a directory of map files
      (:func:`sadem.reward.success_map.load_map_directory`), a dict keyed by
      ``(object_name, strategy, stiffness)``, or ``None`` for the maps shipped in
      ``sadem/reward/maps`` (the rectangular box, rigid and k_s 50 and 120 N/m, measured
      with the shipped low-level agent ``low_single``, 10 trials a cell) when present,
      else the analytic stand-in; objects without a map take the analytic stand-in.
    * ``n_env_points`` (256), ``n_grasp_points`` (256): cloud sizes; ``probe`` (a
      :class:`~sadem.sim.probing.ProbeConfig`: T = 4 presses, N_t = 32 points).
    * ``reward``: :class:`HighLevelRewardConfig`; ``gripper``, ``grasp_prior``,
      ``source``, ``task``, ``scene``, ``randomization``: config objects.

    ``reset(options=...)`` accepts ``object``, ``stiffness`` (``rigid``/``soft``) and
    ``k_s``.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        objects: str | list | tuple | ObjectSpec = "single",
        stiffness: str = "mixed",
        layout: str = "fixed",
        maps: str | os.PathLike[str] | MapSet | None = None,
        n_env_points: int = 256,
        n_grasp_points: int = 256,
        probe: ProbeConfig | None = None,
        reward: HighLevelRewardConfig | None = None,
        gripper: GripperSpec | None = None,
        grasp_prior: GraspPriorConfig | None = None,
        source: MeshSurfaceSource | None = None,
        task: TaskConfig | None = None,
        scene: SceneConfig | None = None,
        randomization: Randomization | None = None,
    ):
        super().__init__(objects, stiffness, layout, task or TaskConfig(), scene, randomization)
        if n_env_points < 2 or n_grasp_points < 1:
            raise ValueError(
                f"n_env_points must be >= 2 and n_grasp_points >= 1, got {n_env_points}, "
                f"{n_grasp_points}"
            )
        self.probe_cfg = probe or ProbeConfig()
        self.reward_cfg = reward or HighLevelRewardConfig()
        self.gripper = gripper or GripperSpec()
        self.grasp_cfg = grasp_prior or GraspPriorConfig()
        self.source = source or MeshSurfaceSource(n_env_points=n_env_points)
        self.n_env_points = self.source.n_env_points
        self.n_wall_points = int(round(self.n_env_points * self.source.wall_fraction))
        self.n_plane_points = self.n_env_points - self.n_wall_points
        if self.n_plane_points < 1:
            raise ValueError(
                f"the env cloud has no plane points (n_env_points={self.n_env_points}, "
                f"wall_fraction={self.source.wall_fraction})"
            )
        self.n_grasp_points = n_grasp_points
        self._collision_source = MeshSurfaceSource(
            n_env_points=self.reward_cfg.n_collision_points,
            wall_fraction=self.reward_cfg.collision_wall_fraction,
            floor_half=self.source.floor_half,
        )
        self._maps, self.map_origin = _load_maps(maps)
        self._functions: dict[tuple[str, str, float], SuccessFunction] = {}
        self._suggested: dict[str, Pose] = {}

        t, n_t = self.probe_cfg.n_presses, self.probe_cfg.n_points
        b = WORLD_BOUND
        self.observation_space = spaces.Dict(
            {
                "env_points": spaces.Box(-b, b, (self.n_env_points, 3), np.float32),
                "env_labels": spaces.Box(0.0, 1.0, (self.n_env_points,), np.float32),
                "contact_clouds": spaces.Box(-b, b, (t, n_t, 3), np.float32),
                "contact_forces": spaces.Box(0.0, MAX_FORCE, (t,), np.float32),
                "grasp_points": spaces.Box(-b, b, (n_grasp_points, 3), np.float32),
                "grasp_labels": spaces.Box(0.0, 1.0, (n_grasp_points,), np.float32),
            }
        )
        two_pi = 2.0 * math.pi
        self.action_space = spaces.Box(
            low=np.array([0.0, 0.0, 0.0, 0.0, -1.0], dtype=np.float32),
            high=np.array([self.n_plane_points - 1, two_pi, two_pi, two_pi, 1.0], dtype=np.float32),
            dtype=np.float32,
        )
        self._done = True

    # -- episode ---------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        options = self._check_options(options)

        episode = self.sampler.stage(self._cache, rng, options, self.task, PrimitiveConfig())
        obj, scale, scene = episode.obj, episode.scale, episode.scene
        self._scene, self._obj = scene, scene.obj
        self.stiffness, self.k_s = episode.stiffness, episode.k_s
        self.panels = panels = episode.panels
        # The staged scene, pressed: Manipulate-v0 continues it (reset option "episode").
        self.episode = episode

        # Stiffness exploration on the cloud observed from the reset pose.
        samples = self._cache.surface(obj)
        pose = self._current_pose()
        points = samples.points * scale @ pose.rot.T + pose.pos
        normals = samples.normals @ pose.rot.T
        visible = visible_mask(points, normals, np.asarray(self.source.cameras))
        result = probe(scene, points[visible], normals[visible], self.k_s, rng, self.probe_cfg)
        self.probe_result = result
        self.initial = self._current_pose()

        env_points, env_labels = self.source.env_cloud(panels, rng)
        order = np.argsort(env_labels != PLANE, kind="stable")
        env_points, env_labels = env_points[order], env_labels[order]
        if int((env_labels == PLANE).sum()) != self.n_plane_points:
            raise RuntimeError(
                f"the point-cloud source gave {int((env_labels == PLANE).sum())} plane points, "
                f"expected {self.n_plane_points}"
            )
        self._collision_points, self._collision_labels = self._collision_source.env_cloud(
            panels, rng
        )
        database = grasp_database(self._obj, self.gripper, self.grasp_cfg)
        pick = rng.choice(
            len(database.labels),
            size=self.n_grasp_points,
            replace=len(database.labels) < self.n_grasp_points,
        )
        grasp_points, grasp_labels = database.in_pose(self.initial.pos, self.initial.rot)
        b = WORLD_BOUND
        self._obs = {
            "env_points": np.clip(env_points, -b, b).astype(np.float32),
            "env_labels": env_labels.astype(np.float32),
            "contact_clouds": np.clip(result.clouds, -b, b).astype(np.float32),
            "contact_forces": np.clip(result.forces, 0.0, MAX_FORCE).astype(np.float32),
            "grasp_points": np.clip(grasp_points[pick], -b, b).astype(np.float32),
            "grasp_labels": grasp_labels[pick].astype(np.float32),
        }
        self._suggested = {}
        self._done = False
        return self._observation(), self._base_info()

    def step(self, action):
        self._require_reset("step")
        if self._done:
            raise RuntimeError("the episode has ended (one decision per episode); call reset()")
        reward, info = self.evaluate(action)
        self._done = True
        return self._observation(), reward, True, False, info

    def evaluate(self, action) -> tuple[float, dict]:
        """The reward and ``info`` that ``step(action)`` would give in this scene, without
        taking the decision: the episode goes on. For searches over decisions
        (:class:`sadem.policies.decision_search.DecisionSearchPolicy`)."""
        self._require_reset("evaluate")
        index, rot, action_type = self._parse_action(action)
        cfg = self.reward_cfg
        xy = self._obs["env_points"][index, :2].astype(np.float64)
        planned = Pose(np.r_[xy, rest_height(self._obj, rot)], mat_to_quat(rot))
        theta = yaw_of(upright_rotation(rot))

        s_flip, src_flip = self._map_values("flip", xy[0], xy[1], theta)
        s_poke, src_poke = self._map_values("poke", xy[0], xy[1], theta)
        s = float(self._success(s_flip, s_poke))
        suggested = self.suggested(action_type)
        d_ori = float(quaternion_distance(planned.quat, suggested.quat))
        d_pos = float(position_distance(xy, suggested.pos[:2]))
        collides = plan_collides(
            self._obj,
            planned,
            self._collision_points,
            self._collision_labels,
            self.reward_cfg.collision_tolerance,
        )
        reward = float(
            high_level_reward(s, d_ori, d_pos, np.bool_(collides), cfg.phi1, cfg.phi2, cfg.r_col)
        )
        info = self._base_info()
        info.update(
            {
                "action_type": action_type,
                "plane_index": index,
                "planned_pos": planned.pos.copy(),
                "planned_quat": planned.quat.copy(),
                "planned_yaw": float(np.mod(theta, 2.0 * math.pi)),
                "S": s,
                "S_flip": float(s_flip),
                "S_poke": float(s_poke),
                "D_ori": d_ori,
                "D_pos": d_pos,
                "collides": bool(collides),
                "R_col": cfg.r_col if collides else 0.0,
                "suggested_pos": suggested.pos.copy(),
                "suggested_quat": suggested.quat.copy(),
                "map_source": {"flip": src_flip, "poke": src_poke},
            }
        )
        return reward, info

    def suggested(self, action_type: str) -> Pose:
        """The suggested pose of ``action_type`` (``"poke"`` / ``"flip"``) in this scene,
        the pose D_ori and D_pos are measured to."""
        self._require_reset("suggested")
        if action_type not in self._suggested:
            self._suggested[action_type] = suggested_pose(
                self._obj, self.initial, self.panels, action_type, self.task
            )
        return self._suggested[action_type]

    def upright_decisions(self, yaws: np.ndarray) -> UprightDecisions:
        """Eq. 5-6 for every z-up decision of this scene at once: each plane point (the
        rows of ``env_points[:N_p]``) x each yaw of ``yaws`` ``(Y,)`` (rad) x each type.

        The collision term is left out (it needs the object's hulls per decision;
        :meth:`evaluate` adds it), so ``reward`` is an upper bound of ``step``'s reward
        and equal to it for every plan that does not collide.
        """
        self._require_reset("upright_decisions")
        cfg = self.reward_cfg
        yaws = np.asarray(yaws, dtype=np.float64).reshape(-1)
        if yaws.size == 0 or not np.isfinite(yaws).all():
            raise ValueError(f"yaws must be a non-empty finite array, got {yaws!r}")
        xy = self._obs["env_points"][: self.n_plane_points, :2].astype(np.float64)
        x, y, theta = xy[:, :1], xy[:, 1:], yaws[None, :]
        s_flip = self._map_values("flip", x, y, theta)[0]
        s_poke = self._map_values("poke", x, y, theta)[0]
        success = np.broadcast_to(self._success(s_flip, s_poke), (len(xy), len(yaws)))
        quats = np.stack(
            [np.cos(yaws / 2.0), np.zeros_like(yaws), np.zeros_like(yaws), np.sin(yaws / 2.0)], -1
        )
        rewards = []
        for action_type in ACTION_TYPES:
            suggested = self.suggested(action_type)
            d_ori = np.asarray(quaternion_distance(quats, suggested.quat)).reshape(1, -1)
            d_pos = np.linalg.norm(xy - suggested.pos[:2], axis=1).reshape(-1, 1)
            rewards.append(success * np.exp(-(cfg.phi1 * d_ori + cfg.phi2 * d_pos)) - 1.0)
        return UprightDecisions(yaws, np.array(success), np.stack(rewards))

    # -- internals -------------------------------------------------------------------

    def _observation(self) -> dict:
        return {key: value.copy() for key, value in self._obs.items()}

    def _base_info(self) -> dict:
        return {
            "object": self._obj.name,
            "stiffness": self.stiffness,
            "k_s": float(self.k_s),
            "initial_pos": self.initial.pos.copy(),
            "initial_quat": self.initial.quat.copy(),
            "map_origin": self.map_origin,
        }

    def _parse_action(self, action) -> tuple[int, np.ndarray, str]:
        n = self.n_plane_points
        a = check_action(
            action,
            "plane-point index, Euler x, y, z, type",
            n,
            f"plane-point index (the plane subset is env_points[:{n}])",
        )
        tol = 1e-4
        if ((a[1:4] < -tol) | (a[1:4] > 2.0 * math.pi + tol)).any():
            raise ValueError(f"Euler angles must lie in [0, 2 pi], got {a[1:4].tolist()}")
        if not -1.0 - tol <= a[4] <= 1.0 + tol:
            raise ValueError(f"action type must lie in [-1, 1], got {a[4]}")
        return decode_action(a)

    def _success(self, s_flip, s_poke):
        """Eq. 5 at this episode's k_s (continuous, or the discrete ablation)."""
        cfg = self.reward_cfg
        if cfg.continuous:
            return success_rate(
                self.k_s, s_flip, s_poke, cfg.k_low, cfg.k_high, kappa_distance=cfg.kappa_distance
            )
        return success_rate_discrete(self.k_s, s_flip, s_poke, cfg.k_low, cfg.k_high)

    def _map_values(self, strategy: str, x, y, theta) -> tuple[np.ndarray, str]:
        """The object's ``strategy`` map at broadcast targets, and its source:
        ``"measured"``, or ``"analytic"`` for the stand-in of an object without one."""
        key = _nearest_map(self._maps, self._obj.name, strategy, self.k_s)
        if key is None:
            return np.asarray(synthetic_success_probability(strategy, x, y, theta)), "analytic"
        if key not in self._functions:
            self._functions[key] = SuccessFunction(self._maps[key])
        return np.asarray(self._functions[key](x, y, theta)), "measured"


def _load_maps(maps) -> tuple[dict[tuple[str, str, float], SuccessMap], str]:
    """The map set and a description of where it came from."""
    if maps is None:
        if SHIPPED_MAPS.is_dir() and written_files(SHIPPED_MAPS, "*.npz"):
            return load_map_directory(SHIPPED_MAPS), f"shipped ({SHIPPED_MAPS})"
        return {}, "analytic"
    if isinstance(maps, str | os.PathLike):
        return load_map_directory(maps), f"directory ({maps})"
    if isinstance(maps, Mapping):
        out = {}
        for key, smap in maps.items():
            if not isinstance(smap, SuccessMap):
                raise ValueError(f"maps[{key!r}] must be a SuccessMap, got {type(smap).__name__}")
            out[(smap.meta.object_name, smap.meta.strategy, smap.meta.k_s)] = smap
        return out, "dict"
    raise ValueError(
        f"maps must be a directory, a dict of SuccessMap or None, got {type(maps).__name__}"
    )


def _nearest_map(
    maps: Mapping[tuple[str, str, float], SuccessMap], name: str, strategy: str, k_s: float
) -> tuple[str, str, float] | None:
    """Key of the map for ``name`` and ``strategy`` with the stiffness nearest ``k_s``
    (log scale; a rigid object prefers a rigid map, a soft one a soft map)."""
    if strategy not in ACTION_TYPES:
        raise ValueError(f"unknown strategy {strategy!r}; use one of {list(ACTION_TYPES)}")
    keys = [k for k in maps if k[0] == name and k[1] == strategy and maps[k].is_complete]
    if not keys:
        return None
    same_kind = [k for k in keys if math.isinf(k[2]) == math.isinf(k_s)]
    keys = same_kind or keys

    def gap(key: tuple[str, str, float]) -> float:
        if math.isinf(key[2]) or math.isinf(k_s):
            return 0.0 if key[2] == k_s else math.inf
        return abs(math.log(key[2]) - math.log(k_s))

    return min(keys, key=lambda k: (gap(k), -k[2]))


class NormalizedDecisions(gym.ActionWrapper):
    """Decide-v0 with its decision parameters in ``[-1, 1]``, the range of a ``tanh``
    actor: ``a[1:4]`` map linearly onto the Euler angles' ``[0, 2 pi]``, ``a[4]`` is the
    type as it is. ``a[0]`` (the plane-point index) is unchanged."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        high = np.ones(5, dtype=np.float32)
        high[0] = env.action_space.high[0]
        low = -np.ones(5, dtype=np.float32)
        low[0] = 0.0
        self.action_space = spaces.Box(low, high, dtype=np.float32)

    def action(self, action: np.ndarray) -> np.ndarray:
        return self.denormalize(action)

    @staticmethod
    def denormalize(action: np.ndarray) -> np.ndarray:
        """An action in these units as a Decide-v0 action ``(5,)`` (what :meth:`action`
        gives the env)."""
        a = np.asarray(action, dtype=np.float64).reshape(-1).copy()
        if a.shape == (5,):
            a[1:4] = math.pi * (np.clip(a[1:4], -1.0, 1.0) + 1.0)
        return a.astype(np.float32)

    @staticmethod
    def normalize(action: np.ndarray) -> np.ndarray:
        """The inverse of :meth:`action`: a Decide-v0 action ``(5,)`` in these units."""
        a = np.asarray(action, dtype=np.float64).reshape(-1).copy()
        a[1:4] = a[1:4] / math.pi - 1.0
        return a.astype(np.float32)
