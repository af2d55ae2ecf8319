"""A policy that acts by searching a simulated twin of the scene it observes.

:class:`TwinPolicy` knows what a robot with a simulator of its bin would know, and no
more: the object set, the bin's fixed panels, the object's nominal mass, and one
observation of ``sadem/Manipulate-v0`` per step (with the ``softness`` key: on a robot,
the tactile probe's estimate). At every step it

1. **locates** the object: ICP of the observed object cloud against the object's
   model. At the first step of an episode a global start
   (:func:`~sadem.real.localization.locate`) for every object of the set at its middle
   size, refined at every size scale of the randomization; the fit that the cloud lies
   on best (the smallest mean distance to the model's surface) names the object, its
   size and its pose. Later steps track that model from the last pose
   (:func:`~sadem.real.localization.follow`);
2. **stages the twin**, its own :class:`~sadem.envs.manipulate.ManipulateEnv`: that
   object and size at the estimated pose (settled), rigid or soft with the ``k_s`` the
   softness gives, the nominal mass, the target that the goal flow names (the rigid
   motion taking the observed points to their goals, applied to the estimated pose),
   and the episode's step count, pushing at the observed points
   (:meth:`~sadem.envs.manipulate.ManipulateEnv.set_observation`);
3. **searches** the twin with :class:`~sadem.policies.lookahead.SpreadSearch`: the
   scripted action and ``candidates`` others, each followed by the scripted strategies
   to the episode's end on ``floors`` floors standing for the friction's draw (it is
   not observed), each floor's rollouts from the estimated pose moved once more by a
   draw of ``pose_error`` (the estimate's own error: an action is scored across the
   poses the object may be in). The action that succeeds on the most floors (then ends
   nearest) is played.

After ``search_steps`` steps it plays the scripted action. Nothing it reads comes from
the env it acts in: the floor friction, the mass draw and the exact pose stay hidden,
and it acts the same behind ``sadem eval low`` as in the real pipeline. Episodes are
told apart by :meth:`TwinPolicy.reset`, which :func:`sadem.evaluation.rollout.run_episode`
and :func:`sadem.real.run.run_episode` call at each reset.

On the single set's first 100 held-out scenes (``sadem eval low --baseline twin
--objects single --episodes 100 --seed 2000000``) it scores 0.87 (rigid 1.00, soft
0.71) against the scripted strategies' 0.68, for about 23 s a scene on one core.
Needs the ``twin`` extra (Open3D's ICP).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from sadem.core.geometry import Pose, kabsch, mat_to_quat
from sadem.core.types import ACTION_TYPES
from sadem.envs.manipulate import SOFTNESS, ManipulateEnv
from sadem.policies.lookahead import POSE_ERROR, SpreadSearch
from sadem.real.localization import follow, locate
from sadem.real.perception import FusedCloud, IcpDivergedError, IcpTracker, Plane
from sadem.sim.objects import ObjectSpec
from sadem.sim.perception import CAMERAS, SurfaceSamples, sample_surface
from sadem.sim.stiffness import SOFTNESS_K_REF

__all__ = [
    "Located",
    "TwinPolicy",
    "k_s_from_softness",
    "plane_residual",
    "target_from_flow",
]

MIN_FITNESS = 0.25
RELOCATE_FITNESS = 0.4
"""ICP's fitness (the share of the visible model points within 8 mm of the cloud) below
which a fit is refused, and below which tracking also relocates. An observation's 128 or
256 points are sparser than a fused capture's thousands: at 8 mm a correct fit of 128
reaches about half the model points (0.46-0.54 on 10 single-set scenes, pose error 0.16
mm and 0.25 degrees at the median), of 256 about 0.8."""


class Located(NamedTuple):
    """What the first step's global ICP found: the object, its size factor and pose."""

    obj: ObjectSpec
    scale: float
    pose: Pose
    fitness: float
    """ICP's fitness: the share of the visible model points within 8 mm of the cloud."""
    residual: float
    """The cloud's mean distance to the model's surface (m, :func:`plane_residual`)."""


def k_s_from_softness(value: float) -> float:
    """The stiffness coefficient (N/m, ``inf`` for rigid) that the ``softness``
    observation stands for: the inverse of :func:`~sadem.sim.stiffness.softness`.

    Raises:
        ValueError: ``value`` is not in [0, 1).
    """
    value = float(value)
    if not 0.0 <= value < 1.0:
        raise ValueError(f"softness is in [0, 1) (0: rigid), got {value!r}")
    return np.inf if value == 0.0 else SOFTNESS_K_REF * (1.0 - value) / value


def plane_residual(model: SurfaceSamples, points: np.ndarray, pose: Pose) -> float:
    """The mean distance (m) of ``points`` ``(N, 3)`` to the surface of ``model`` at
    ``pose``: each point's distance to the tangent plane of its nearest surface sample.

    It tells sizes apart where ICP's fitness does not: a box 5 % off in size leaves a
    face 2-4 mm from the points on it, the right size 0.1 mm (128 observed points, 20
    single-set scenes: the smallest residual named the size in all 20, the fitness times
    coverage in 18)."""
    local = (np.asarray(points, dtype=np.float64) - pose.pos) @ pose.rot
    _, nearest = cKDTree(model.points).query(local)
    gaps = np.sum((local - model.points[nearest]) * model.normals[nearest], axis=1)
    return float(np.mean(np.abs(gaps)))


def target_from_flow(points: np.ndarray, goal_flow: np.ndarray, pose: Pose) -> Pose:
    """The target pose that an observation's goal flow names, given the object's pose:
    the rigid motion taking ``points`` to ``points + goal_flow`` (both ``(N, 3)``),
    applied to ``pose``."""
    points = np.asarray(points, dtype=np.float64)
    rot, trans = kabsch(points, points + np.asarray(goal_flow, dtype=np.float64))
    return Pose(rot @ pose.pos + trans, mat_to_quat(rot @ pose.rot))


class TwinPolicy:
    """Acts by searching a simulated twin of the observed scene (module docstring).

    Args:
        objects: the object set (or names) the observed object is one of.
        floors: floors standing for the unobserved friction's draw.
        candidates: actions tried besides the scripted one at each searched step.
        search_steps: the steps of an episode at which to search (later: scripted).
        pose_error: the standard deviations (m, rad) of the pose estimate's error that
            the search allows for (0, 0: it trusts the estimate).
        max_steps: the episode length of the env acted in.
        n_object_points: the observation's object cloud size.
        n_env_points: the observation's environment cloud size.
        seed: the candidates' and the starts' generator (each episode reseeds it from
            ``seed`` and the episode's count).
        locate_yaws: yaws per stable pose of the first step's global ICP start.
    """

    def __init__(
        self,
        objects: str | list | tuple | ObjectSpec = "single",
        floors: int = 8,
        candidates: int = 16,
        search_steps: int = 10,
        pose_error: tuple[float, float] = POSE_ERROR,
        max_steps: int = 10,
        n_object_points: int = 256,
        n_env_points: int = 256,
        seed: int = 0,
        locate_yaws: int = 12,
    ) -> None:
        self.twin = ManipulateEnv(
            objects,
            layout="fixed",
            max_steps=max_steps,
            n_object_points=n_object_points,
            n_env_points=n_env_points,
        )
        self.scales = tuple(self.twin.sampler.randomization.size_scales)
        self.settings = dict(
            floors=floors, candidates=candidates, search_steps=search_steps, pose_error=pose_error
        )
        self.seed = seed
        self.locate_yaws = locate_yaws
        self._models: dict[tuple[str, float], tuple[ObjectSpec, IcpTracker]] = {}
        self._episodes = 0
        try:
            self.reset()  # also checks the search's settings
        except ValueError:
            self.twin.close()
            raise

    def reset(self) -> None:
        """Start a new episode: locate the object anew and count steps from 0."""
        self._episodes += 1
        self._steps = 0
        self._located: Located | None = None
        # One generator per (seed, episode): the episodes' candidates differ.
        self._search = SpreadSearch(
            self.twin, seed=self.seed * 100_003 + self._episodes, **self.settings
        )

    @property
    def located(self) -> Located | None:
        """The first step's identification of this episode (None before its first act)."""
        return self._located

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        step = self._steps
        self._steps += 1
        if step >= self._search.search_steps:
            return np.asarray(self._search.base.act(obs), dtype=np.float32)
        self.stage(obs, step)
        return self._search.search_spread(obs)

    def stage(self, obs: dict[str, np.ndarray], steps: int) -> None:
        """Reset the twin (:attr:`twin`) to the scene that ``obs`` shows, ``steps`` steps
        into its episode: steps 1 and 2 of the module docstring.

        Raises:
            ValueError: ``obs`` has no ``softness`` key, or NaN in its object cloud.
            IcpDivergedError: no object of the set fits the object cloud.
        """
        if SOFTNESS not in obs:
            raise ValueError(
                f"TwinPolicy stages the object's stiffness from the observation's "
                f"{SOFTNESS!r} key (an env with observe_stiffness=True); the observation "
                f"has {sorted(obs)}"
            )
        cloud = _cloud(obs)
        pose = self._pose(cloud)
        k_s = k_s_from_softness(float(np.asarray(obs[SOFTNESS]).reshape(-1)[0]))
        located = self._located
        self.twin.reset(
            seed=self.seed,
            options={
                "object": located.obj.name,
                "scale": located.scale,
                "stiffness": "rigid" if np.isinf(k_s) else "soft",
                **({} if np.isinf(k_s) else {"k_s": k_s}),
                "pose": pose,
                "action_type": ACTION_TYPES[int(obs["action_type"])],
                "target": target_from_flow(obs["object_points"], obs["goal_flow"], pose),
            },
        )
        self.twin.set_mass(self.twin.nominal_mass)
        self.twin.set_observation(obs["object_points"], obs["object_normals"], steps)

    def close(self) -> None:
        self.twin.close()

    def _pose(self, cloud: FusedCloud) -> Pose:
        """The object's pose: a global ICP start over the set's objects and sizes at the
        episode's first step, then tracking of the model found."""
        if self._located is None:
            self._located = self._identify(cloud)
            return self._located.pose
        obj, tracker = self._model(self._located.obj, self._located.scale)
        return follow(tracker, cloud, obj, RELOCATE_FITNESS, self.locate_yaws)[0]

    def _identify(self, cloud: FusedCloud) -> Located:
        """Each object of the set located at its middle size, the fit then refined at
        every size; the one that the cloud lies on best (:func:`plane_residual`)."""
        found = []
        middle = self.scales[len(self.scales) // 2]
        for nominal in self.twin.objects:
            obj, tracker = self._model(nominal, middle)
            try:
                start, _ = locate(tracker, cloud, obj, self.locate_yaws)
            except IcpDivergedError:
                continue
            for scale in self.scales:
                obj, tracker = self._model(nominal, scale)
                try:
                    fit = tracker.track(cloud, init=(start.pos, start.quat))
                except IcpDivergedError:
                    continue
                pose = Pose(fit.pos, fit.quat)
                residual = plane_residual(tracker.model, cloud.object_points, pose)
                found.append(Located(nominal, scale, pose, fit.fitness, residual))
        if not found:
            names = [o.name for o in self.twin.objects]
            raise IcpDivergedError(
                f"no object of {names} at sizes {list(self.scales)} fits the observed "
                f"object cloud ({len(cloud.object_points)} points)"
            )
        best = min(found, key=lambda f: f.residual)
        self._model(best.obj, best.scale)[1].reset(best.pose.pos, best.pose.quat)
        return best

    def _model(self, nominal: ObjectSpec, scale: float) -> tuple[ObjectSpec, IcpTracker]:
        """The scaled object and its ICP tracker (built once per object and size)."""
        key = (nominal.name, scale)
        if key not in self._models:
            obj = nominal.scaled(scale)
            tracker = IcpTracker(sample_surface(obj), cameras=CAMERAS, min_fitness=MIN_FITNESS)
            self._models[key] = (obj, tracker)
        return self._models[key]


def _cloud(obs: dict[str, np.ndarray]) -> FusedCloud:
    """An observation as the segmented capture that ICP fits (the floor at z = 0)."""
    points = np.asarray(obs["object_points"], dtype=np.float64)
    normals = np.asarray(obs["object_normals"], dtype=np.float64)
    if not (np.all(np.isfinite(points)) and np.all(np.isfinite(normals))):
        raise ValueError("the observation's object points or normals hold NaN or inf")
    floor = Plane(np.array([0.0, 0.0, 1.0]), 0.0)
    return FusedCloud(
        points=points,
        object_points=points,
        object_normals=normals,
        env_points=np.asarray(obs["env_points"], dtype=np.float64),
        env_labels=np.asarray(obs["env_labels"], dtype=np.float32),
        floor=floor,
        walls=(),
    )
