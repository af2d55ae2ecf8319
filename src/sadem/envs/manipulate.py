"""Gymnasium environment of the SA-DEM low-level task (``sadem/Manipulate-v0``)."""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import NamedTuple

import mujoco
import numpy as np
from gymnasium import spaces
from scipy.spatial.transform import Rotation

from sadem.core.types import ACTION_TYPES, check_choice, draw
from sadem.envs.base import WORLD_BOUND, BinEnv, check_action
from sadem.envs.episode import Episode, Randomization
from sadem.priors.grasp import is_upright
from sadem.sim.objects import ObjectSpec
from sadem.sim.perception import MeshSurfaceSource, PointCloudSource, SurfaceSamples
from sadem.sim.primitive import PrimitiveConfig, PrimitiveResult, execute
from sadem.sim.rendering import close_renderer, open_renderer
from sadem.sim.scene import Scene, SceneConfig
from sadem.sim.stiffness import softness
from sadem.tasks.manipulate import (
    Pose,
    TaskConfig,
    is_success,
    nearest_equivalent,
    sample_target,
    target_from_grid,
    turn_matrices,
)

N_DISTANCE_POINTS = 256
ACTION_MODES = ("point", "contact", "object-contact")
SOFTNESS = "softness"
"""The observation key of the object's stiffness (``observe_stiffness=True``)."""
HINT = "scripted_hint"
"""The observation key of the scripted strategies' proposal, which the env does not give:
:class:`sadem.policies.scripted.ScriptedHint` adds it for the agents that read it."""
CONTACT_MODES = ("contact", "object-contact")
# A contact action's position in [-1, 1]^3 spans the bin: x, y in +-0.3 m, z in [0, 0.3] m.
CONTACT_SCALE = np.array([0.3, 0.3, 0.15])
CONTACT_OFFSET = np.array([0.0, 0.0, 1.0])
# An object-contact action's position in [-1, 1]^3: +-0.15 m around the observed object
# cloud's centroid on every axis (the largest object's half-diagonal is below 0.15 m).
OBJECT_CONTACT_SCALE = 0.15


class EnvSnapshot(NamedTuple):
    """The state of one :class:`ManipulateEnv` episode, from :meth:`ManipulateEnv.snapshot`."""

    episode: int
    """Which reset it belongs to: only that episode can restore it."""
    physics: np.ndarray
    """``mj_getState(..., mjSTATE_INTEGRATION)``: bodies, gripper, mocap, applied forces."""
    steps: int
    obs_points: np.ndarray
    obs_normals: np.ndarray
    rng_state: dict
    """The env's ``np_random`` state (it draws the next observation's visible points)."""


STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


class ManipulateEnv(BinEnv):
    """Non-prehensile reorientation of one object in a bin, one primitive per step.

    ## Description
    The paper's low-level task (SA-DEM Sec. IV-C, V-A). A non-graspable object lies in a
    bin with four side panels. Each step the agent picks a contact point on the object's
    point cloud and a push direction; a floating parallel-jaw gripper (fingers closed)
    pokes the object there (see :mod:`sadem.sim.primitive`). The goal is a graspable
    target pose (z axis up) chosen by the action type: ``poke`` tips it up near where it
    lies; ``flip`` stands it up against the nearest supporting panel.
    Soft objects weaken the torque that the gripper applies, yield under it as
    compliant contacts, or deform as a flex body, as ``soft_model`` says
    (:mod:`sadem.sim.stiffness`, :mod:`sadem.sim.flex`).

    ## Observation
    ``Dict``:

    * ``object_points`` ``(N_o, 3)`` float32: visible object surface points, world frame (m).
    * ``object_normals`` ``(N_o, 3)`` float32: their outward unit normals.
    * ``goal_flow`` ``(N_o, 3)`` float32: each point's target position minus its position,
      the target taken as its equivalent under the shape's turns about z nearest the
      object (the one the reward measures to).
    * ``env_points`` ``(N_e, 3)`` float32: floor and panel points.
    * ``env_labels`` ``(N_e,)`` float32: 0.0 plane (floor), 1.0 wall (panel).
    * ``action_type`` ``Discrete(2)``: 0 poke, 1 flip (the high-level decision).
    * ``softness`` ``(1,)`` float32, only with ``observe_stiffness``: the object's
      stiffness as :func:`~sadem.sim.stiffness.softness` maps it, 0 for rigid objects,
      0.2-0.5 for the soft range (k_s 160-40 N/m), from the scene's k_s (on the robot,
      :mod:`sadem.real.run` gives the presses' estimate instead).

    ## Action
    ``action_mode="point"`` (SA-DEM's): ``Box((4,), float32)``: ``a[0]`` the index of the
    contact point in ``object_points`` (rounded to the nearest integer, in
    ``[0, N_o - 1]``); ``a[1:4]`` the push direction, normalized by the env (finite,
    non-zero).

    ``action_mode="contact"`` (the "regress contact motion" baseline): ``Box((6,),
    float32)`` in ``[-1, 1]``: ``a[0:3]`` a contact position, ``(0.3 a0, 0.3 a1,
    0.15 (a2 + 1))`` m (the bin's floor and the space above it), ``a[3:6]`` the push
    direction. The gripper goes to the observed object point nearest that position, as a
    robot given a contact off the surface would: the primitive needs a surface point and
    its normal. ``action_mode="object-contact"``: the same, with the position relative
    to the observed object cloud's centroid, ``centroid + 0.15 a[0:3]`` m.

    ## Reward
    Eq. 7: minus the mean distance (m) between corresponding object points at the
    current and the target pose (over a fixed set of 256 surface points), to the nearest
    of the target's equivalents under the turns about the object's z axis that map its
    shape onto itself (:attr:`~sadem.sim.objects.ObjectSpec.yaw_symmetries`: a box
    standing half-turned is on target). An object that
    leaves the bin ends the episode, and that last reward counts its distance once for
    every step left (``1 + max_steps - steps`` times): with negative rewards an episode
    that ends for free would teach the agent to throw the object out.

    ## Starting State
    Object: a stable non-graspable pose, random yaw and x, y in the bin, settled. Panel
    layout ``fixed`` or ``random`` (offset, length and yaw per panel). Stiffness rigid
    (``k_s = inf``) or soft (``k_s`` log-uniform in [100, 1000] N/m); mass, floor friction
    and size scale randomized (:class:`Randomization`).

    ## Episode End
    Terminated on success (z up within 20 degrees and mean distance < 3 cm) or when the
    object leaves the bin; truncated after ``max_steps`` (10) steps. ``info`` says which:
    ``is_success``, ``out_of_bounds``, and ``upright`` (z up within 20 degrees, wherever
    the object stands), with ``distance`` (m), ``stiffness``, ``k_s``, ``action_type``,
    ``object``, ``steps``, ``blocked`` (the pre-contact pose was inside an obstacle:
    no push), ``mujoco_warnings`` (MuJoCo's warnings since the episode was staged:
    instabilities, contact buffer overflows), and the episode's drawn ``mass`` (kg) and
    ``floor_friction``, which the observation does not show.

    ## Arguments
    * ``objects``: a set name (``single``, ``cuboid``, ``cylinder``, ``train``,
      ``unseen``, ``all``), an object name, or a list of names / :class:`ObjectSpec`
      (e.g. from :func:`sadem.sim.objects.from_mesh`).
    * ``stiffness``: ``rigid``, ``soft`` or ``mixed`` (half each).
    * ``soft_model``: how a soft object is soft, ``contact`` (default: its finger and
      panel contacts become springs of ``k_s`` N/m), ``torque`` (the torque correction
      of Eq. 1 on rigid geometry, the first world's model), ``both``, or ``flex`` (a
      soft episode's box is a deformable MuJoCo flex whose fingertip stiffness is
      ``k_s``: the slow reference, single-box objects only, others refused by name; the
      pose is the vertices' rigid fit, see :mod:`sadem.sim.flex`); see
      :mod:`sadem.sim.stiffness`. It sets ``scene.soft_model``: a ``scene`` config
      that says otherwise is refused.
    * ``action_type``: ``poke``, ``flip`` or ``mixed`` (half each).
    * ``layout``: ``fixed`` or ``random``.
    * ``n_object_points``, ``n_env_points``: cloud sizes (256, 256).
    * ``action_mode``: ``point`` (choose a point of the object cloud), ``contact``
      (regress a contact position in the bin; the "regress contact motion" baseline) or
      ``object-contact`` (the same, relative to the object).
    * ``adhesive``: the successive-adhesive baseline (no return between steps).
    * ``observe_stiffness``: add the ``softness`` key to the observation (False: the
      paper's low-level observation).
    * ``max_steps``: episode length (10).
    * ``render_mode``: ``None``, ``"rgb_array"`` (frames from the overview camera) or
      ``"human"`` (MuJoCo's interactive viewer, updated during every motion; needs a
      display).
    * ``source``, ``primitive``, ``task``, ``scene``, ``randomization``: config objects.

    ``reset(options=...)`` accepts ``object``, ``stiffness`` (``rigid``/``soft``), ``k_s``,
    ``scale`` (the size factor), ``pose`` (the initial :class:`~sadem.core.geometry.Pose`,
    settled from there), ``episode`` (an :class:`~sadem.envs.episode.Episode` staged by
    another env, e.g. ``DecideEnv.episode`` after its presses: the same scene,
    continued), ``action_type`` and ``target`` (a :class:`~sadem.core.geometry.Pose`, or
    ``(x, y, yaw)`` for the upright pose there) to pin a scene down. ``snapshot()`` and
    ``restore(snapshot)`` save and return to a state within an episode (e.g. to try
    several actions from it); ``set_observation`` makes an episode observed elsewhere
    continue here (a simulated twin of it, e.g. :class:`~sadem.real.twin_policy.TwinPolicy`).
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 10}
    RESET_OPTIONS = (
        "object",
        "stiffness",
        "k_s",
        "scale",
        "pose",
        "action_type",
        "target",
        "episode",
    )

    def __init__(
        self,
        objects: str | list | tuple | ObjectSpec = "single",
        stiffness: str = "mixed",
        action_type: str = "mixed",
        layout: str = "fixed",
        soft_model: str = "contact",
        action_mode: str = "point",
        n_object_points: int = 256,
        n_env_points: int = 256,
        adhesive: bool = False,
        observe_stiffness: bool = False,
        max_steps: int = 10,
        render_mode: str | None = None,
        source: PointCloudSource | None = None,
        primitive: PrimitiveConfig | None = None,
        task: TaskConfig | None = None,
        scene: SceneConfig | None = None,
        randomization: Randomization | None = None,
    ):
        super().__init__(
            objects,
            stiffness,
            layout,
            task or TaskConfig(max_steps=max_steps),
            _with_soft_model(scene, soft_model),
            randomization,
        )
        check_choice("action_type", action_type, (*ACTION_TYPES, "mixed"))
        check_choice("render_mode", render_mode, (None, *self.metadata["render_modes"]))
        if n_object_points < 1 or n_env_points < 1 or max_steps < 1:
            raise ValueError(
                f"n_object_points, n_env_points and max_steps must be >= 1, got "
                f"{n_object_points}, {n_env_points}, {max_steps}"
            )
        self.action_type_mode = action_type
        self.render_mode = render_mode
        self.source = source or MeshSurfaceSource(n_object_points, n_env_points)
        self.primitive = primitive or PrimitiveConfig(adhesive=adhesive)
        self.n_object_points = self.source.n_object_points
        self.n_env_points = self.source.n_env_points

        n_o, n_e = self.n_object_points, self.n_env_points
        observed = {
            "object_points": spaces.Box(-WORLD_BOUND, WORLD_BOUND, (n_o, 3), np.float32),
            "object_normals": spaces.Box(-1.0, 1.0, (n_o, 3), np.float32),
            "goal_flow": spaces.Box(-2 * WORLD_BOUND, 2 * WORLD_BOUND, (n_o, 3), np.float32),
            "env_points": spaces.Box(-WORLD_BOUND, WORLD_BOUND, (n_e, 3), np.float32),
            "env_labels": spaces.Box(0.0, 1.0, (n_e,), np.float32),
            "action_type": spaces.Discrete(2),
        }
        self.observe_stiffness = bool(observe_stiffness)
        if self.observe_stiffness:
            observed[SOFTNESS] = spaces.Box(0.0, 1.0, (1,), np.float32)
        self.observation_space = spaces.Dict(observed)
        check_choice("action_mode", action_mode, ACTION_MODES)
        self.action_mode = action_mode
        self.action_space = spaces.Box(
            low=np.array([0.0, -1.0, -1.0, -1.0], dtype=np.float32),
            high=np.array([n_o - 1, 1.0, 1.0, 1.0], dtype=np.float32),
            dtype=np.float32,
        )
        if action_mode in CONTACT_MODES:
            self.action_space = spaces.Box(-1.0, 1.0, (6,), np.float32)

        self.on_tick: Callable[[], None] | None = None
        """Called after every control tick of a step's motion (e.g. to film it)."""
        self._renderer: mujoco.Renderer | None = None
        self._viewer = None
        self._renderer_scene: Scene | None = None
        self._episode = 0

    # -- episode ---------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        options = self._check_options(options)

        episode = options.get("episode")
        if episode is None:
            episode = self.sampler.stage(self._cache, rng, options, self.task, self.primitive)
        else:
            self._check_shared(episode, options)
        scene, scale = episode.scene, episode.scale
        self._scene, self._obj_scaled = scene, scene.obj
        self.stiffness, self.k_s = episode.stiffness, episode.k_s
        self._points_local = self._cache.surface(episode.obj).points * scale
        self._normals_local = self._cache.surface(episode.obj).normals
        self._distance_points = self._points_local[:N_DISTANCE_POINTS]
        self._turns = turn_matrices(self._obj_scaled.yaw_symmetries)
        self.action_type = options.get("action_type") or draw(
            self.action_type_mode, ACTION_TYPES, rng
        )
        check_choice("action_type", self.action_type, ACTION_TYPES)
        panels = episode.panels

        target = options.get("target")
        if target is None:
            target = sample_target(
                self._obj_scaled, self._current_pose(), self.action_type, panels, rng, self.task
            )
        elif not isinstance(target, Pose):
            target = target_from_grid(self._obj_scaled, *_xy_yaw(target))
        self.target = target
        scene.show_target(target.pos, target.quat)
        self.initial = self._current_pose()
        self._env_points, self._env_labels = self.source.env_cloud(panels, rng)
        self._steps = 0
        self._episode += 1
        distance, aim = nearest_equivalent(
            self._distance_points, self.initial, self.target, self._turns
        )
        obs = self._observe(self.initial, aim)
        if self.render_mode == "human":
            self.render()
        return obs, self._info(
            distance,
            blocked=False,
            upright=is_upright(self.initial.quat, self.task.upright_tol),
        )

    def step(self, action):
        self._require_reset("step")
        index, direction = self._parse_action(action)
        point = self._obs_points[index].astype(np.float64)
        normal = self._obs_normals[index].astype(np.float64)
        result: PrimitiveResult = execute(
            self._scene,
            point,
            normal,
            direction,
            self.k_s,
            self.primitive,
            first_step=self._steps == 0,
            on_tick=self._tick,
        )
        self._steps += 1
        current = self._current_pose()
        distance, aim = nearest_equivalent(self._distance_points, current, self.target, self._turns)
        out_of_bounds = bool(
            np.abs(current.pos[:2]).max() > self.scene_cfg.floor_half or current.pos[2] < -0.05
        )
        success = is_success(distance, current, self.task)
        terminated = success or out_of_bounds
        truncated = not terminated and self._steps >= self.task.max_steps
        obs = self._observe(current, aim)
        info = self._info(
            distance,
            blocked=result.blocked,
            success=success,
            out_of_bounds=out_of_bounds,
            upright=is_upright(current.quat, self.task.upright_tol),
        )
        reward = -distance
        if out_of_bounds:
            # Lost: the distance counts for every step left, so that ending the episode
            # this way never pays (with negative rewards, a free termination would).
            reward *= 1 + self.task.max_steps - self._steps
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, truncated, info

    def snapshot(self) -> EnvSnapshot:
        """The current state of this episode, for :meth:`restore`."""
        self._require_reset("snapshot")
        m, d = self._scene.model, self._scene.data
        physics = np.empty(mujoco.mj_stateSize(m, STATE_SPEC))
        mujoco.mj_getState(m, d, physics, STATE_SPEC)
        return EnvSnapshot(
            self._episode,
            physics,
            self._steps,
            self._obs_points.copy(),
            self._obs_normals.copy(),
            self.np_random.bit_generator.state,
        )

    def restore(self, snapshot: EnvSnapshot) -> None:
        """Return to ``snapshot``: the same step then gives the same outcome.

        Raises:
            ValueError: the snapshot is from another episode (a reset redraws the
                object, the panels and the physics, which the snapshot does not hold).
        """
        if snapshot.episode != self._episode:
            raise ValueError(
                f"snapshot is from episode {snapshot.episode}, this env is in episode "
                f"{self._episode}: a snapshot restores only within its own episode"
            )
        m, d = self._scene.model, self._scene.data
        mujoco.mj_setState(m, d, snapshot.physics, STATE_SPEC)
        mujoco.mj_forward(m, d)
        self._steps = snapshot.steps
        self._obs_points = snapshot.obs_points.copy()
        self._obs_normals = snapshot.obs_normals.copy()
        self.np_random.bit_generator.state = snapshot.rng_state

    def set_observation(self, points: np.ndarray, normals: np.ndarray, steps: int) -> None:
        """Continue an episode observed elsewhere: the next step pushes at ``points``
        ``(N_o, 3)`` with ``normals`` (its action's index is into them), and ``steps``
        steps of the episode have been taken (the rest of its ``max_steps`` are left).
        A twin of a scene, reset to its estimated state, so acts as that scene would
        on the action chosen from its observation.

        Raises:
            ValueError: other shapes than this env's clouds, values that are not finite,
                or ``steps`` outside ``[0, max_steps)``.
        """
        self._require_reset("set_observation")
        points = np.asarray(points, dtype=np.float64)
        normals = np.asarray(normals, dtype=np.float64)
        shape = (self.n_object_points, 3)
        if points.shape != shape or normals.shape != shape:
            raise ValueError(
                f"set_observation takes points and normals of shape {shape}, got "
                f"{points.shape} and {normals.shape}"
            )
        if not (np.all(np.isfinite(points)) and np.all(np.isfinite(normals))):
            raise ValueError("set_observation takes finite points and normals, got NaN or inf")
        if not 0 <= int(steps) < self.task.max_steps:
            raise ValueError(
                f"steps taken must be in [0, {self.task.max_steps - 1}] (max_steps "
                f"{self.task.max_steps}), got {steps}"
            )
        self._obs_points, self._obs_normals = points.copy(), normals.copy()
        self._steps = int(steps)

    @property
    def floor_friction(self) -> float:
        """This episode's floor friction (drawn at reset, hidden from the observation)."""
        self._require_reset("floor_friction")
        return self._scene.physics[1]

    def set_floor_friction(self, floor_friction: float) -> None:
        """Change this episode's floor friction (hidden from the observation) from the
        next step on, e.g. to ask what an action does from a snapshot on another floor;
        :meth:`restore` keeps it and the next reset draws it again.

        Raises:
            ValueError: ``floor_friction`` is not a finite positive number.
        """
        self._require_reset("set_floor_friction")
        if not np.isfinite(floor_friction) or floor_friction <= 0:
            raise ValueError(f"floor_friction must be finite and > 0, got {floor_friction!r}")
        self._scene.set_floor_friction(float(floor_friction))

    @property
    def mass(self) -> float:
        """This episode's object mass (kg; drawn at reset, hidden from the observation)."""
        self._require_reset("mass")
        return self._scene.physics[0]

    @property
    def nominal_mass(self) -> float:
        """The mass (kg) of this episode's object at its material's density, before the
        randomization's ``mass_scale``: what a model of the object without a scale
        would assume."""
        self._require_reset("nominal_mass")
        return self._scene.nominal_mass

    def set_mass(self, mass: float) -> None:
        """Change the object's mass (inertia scaled along) from the next step on, keeping
        the state, as :meth:`set_floor_friction` does the floor's friction; :meth:`restore`
        keeps it and the next reset draws it again.

        Raises:
            ValueError: ``mass`` is not a finite positive number.
        """
        self._require_reset("set_mass")
        if not np.isfinite(mass) or mass <= 0:
            raise ValueError(f"mass must be finite and > 0, got {mass!r}")
        state = self.snapshot()
        # set_physics ends with mj_setConst, which leaves the data at qpos0.
        self._scene.set_physics(float(mass), self._scene.physics[1])
        # The contact springs (a no-op under the torque model) follow the new mass.
        self._scene.set_compliance(self.k_s)
        self.restore(state)

    def shift_object(self, offset: np.ndarray, yaw: float) -> None:
        """Move the object by ``offset`` (m, ``(2,)`` horizontal) and turn it by ``yaw``
        (rad) about the vertical through its body origin, at rest, keeping the last
        observation: the next step still pushes where that observation said. So a
        rollout from here asks what an action does to an object whose pose was estimated
        with that error, as a robot's simulated twin would. A zero offset and yaw leave
        the state as it is.

        Raises:
            ValueError: ``offset`` is not two finite numbers or ``yaw`` is not finite.
        """
        self._require_reset("shift_object")
        offset = np.asarray(offset, dtype=np.float64)
        if offset.shape != (2,) or not np.all(np.isfinite(offset)) or not np.isfinite(yaw):
            raise ValueError(
                f"shift_object takes a horizontal offset (2 finite numbers) and a finite "
                f"yaw, got {np.asarray(offset).tolist()} and {yaw!r}"
            )
        if not offset.any() and yaw == 0.0:
            return
        pos, quat = self._scene.object_pose()
        turn = Rotation.from_rotvec([0.0, 0.0, float(yaw)])
        rot = turn * Rotation.from_quat(quat, scalar_first=True)
        self._scene.set_object_pose(np.r_[pos[:2] + offset, pos[2]], rot.as_quat(scalar_first=True))
        mujoco.mj_forward(self._scene.model, self._scene.data)

    # -- rendering -------------------------------------------------------------------

    @property
    def scene(self) -> Scene:
        """The current episode's scene (read it, e.g. its contact forces from ``on_tick``;
        write to it only through the env)."""
        return self._require_reset("scene")

    def _tick(self) -> None:
        if self.render_mode == "human":
            self.render()
        if self.on_tick is not None:
            self.on_tick()

    def render(self):
        if self._scene is None:
            return None
        if self.render_mode == "human":
            self._show()
            return None
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None or self._renderer_scene is not self._scene:
            self._close_renderer()
            self._renderer = open_renderer(self._scene.model, height=480, width=640)
            self._renderer_scene = self._scene
        self._renderer.update_scene(self._scene.data, camera="overview")
        return self._renderer.render().copy()

    def _show(self) -> None:
        """Update the passive viewer, opening it for the current scene when needed."""
        if self._viewer is not None and (
            not self._viewer.is_running() or self._renderer_scene is not self._scene
        ):
            self._viewer.close()
            self._viewer = None
        if self._viewer is None:
            if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
                raise RuntimeError(
                    "render_mode='human' needs a display (DISPLAY is not set); on a "
                    "headless machine use render_mode='rgb_array' or sadem demo's videos"
                )
            import mujoco.viewer

            try:
                self._viewer = mujoco.viewer.launch_passive(self._scene.model, self._scene.data)
            except Exception as exc:  # GL and windowing back ends raise many types
                raise RuntimeError(f"cannot open MuJoCo's viewer: {exc}") from exc
            self._renderer_scene = self._scene
        self._viewer.sync()

    def close(self):
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
        self._close_renderer()

    def _close_renderer(self):
        if self._renderer is not None:
            close_renderer(self._renderer)
            self._renderer = None
            self._renderer_scene = None

    # -- internals -------------------------------------------------------------------

    def _observe(self, current: Pose | None = None, aim: np.ndarray | None = None) -> dict:
        """The observation of the object at ``current`` (default: where it is); the goal
        flow points at the target turned to ``aim``: the rotation of its equivalent under
        the shape's turns nearest the object (computed when not given), which the reward
        and the success check measure against."""
        if current is None:
            current = self._current_pose()
        if aim is None:
            aim = nearest_equivalent(self._distance_points, current, self.target, self._turns)[1]
        samples = SurfaceSamples(self._points_local, self._normals_local)
        idx, points, normals = self.source.object_cloud(
            samples, current.pos, current.rot, self.np_random
        )
        goal = self._points_local[idx] @ aim.T + self.target.pos
        self._obs_points, self._obs_normals = points, normals
        b = WORLD_BOUND
        obs = {
            "object_points": np.clip(points, -b, b).astype(np.float32),
            "object_normals": normals.astype(np.float32),
            "goal_flow": np.clip(goal - points, -2 * b, 2 * b).astype(np.float32),
            "env_points": self._env_points.copy(),
            "env_labels": self._env_labels.copy(),
            "action_type": ACTION_TYPES.index(self.action_type),
        }
        if self.observe_stiffness:
            obs[SOFTNESS] = np.array([softness(self.k_s)], np.float32)
        return obs

    def _info(
        self,
        distance: float,
        blocked: bool,
        upright: bool,
        success: bool = False,
        out_of_bounds: bool = False,
    ) -> dict:
        mass, floor_friction = self._scene.physics
        return {
            "is_success": bool(success),
            "distance": float(distance),
            "stiffness": self.stiffness,
            "k_s": float(self.k_s),
            "action_type": self.action_type,
            "object": self._obj_scaled.name,
            "steps": self._steps,
            "blocked": bool(blocked),
            "out_of_bounds": bool(out_of_bounds),
            "upright": bool(upright),
            "mujoco_warnings": int(self._scene.data.warning.number.sum()),
            "mass": mass,
            "floor_friction": floor_friction,
        }

    def _check_shared(self, episode: Episode, options: dict) -> None:
        """An episode staged elsewhere (e.g. by Decide-v0, which pressed the object) must
        be of this env's objects and scene settings, and cannot be re-drawn in part."""
        if not isinstance(episode, Episode):
            raise ValueError(f"reset option 'episode' must be an Episode, got {episode!r}")
        names = [o.name for o in self.objects]
        if episode.obj.name not in names:
            raise ValueError(
                f"episode's object {episode.obj.name!r} is not in this env's set {names}"
            )
        if episode.scene.cfg != self.scene_cfg:
            raise ValueError("the episode's scene has other scene settings than this env")
        drawn = {"object", "stiffness", "k_s", "scale", "pose"} & set(options)
        if drawn:
            raise ValueError(f"reset options {sorted(drawn)} cannot change a given episode")

    def _parse_action(self, action) -> tuple[int, np.ndarray]:
        if self.action_mode in CONTACT_MODES:
            index, direction = self._parse_contact(action)
        else:
            a = check_action(
                action, "point index, direction x, y, z", self.n_object_points, "point index"
            )
            index, direction = int(round(a[0])), a[1:]
        norm = float(np.linalg.norm(direction))
        if norm < 1e-6:
            raise ValueError(f"push direction must be non-zero, got {direction.tolist()}")
        return index, direction / norm

    def _parse_contact(self, action) -> tuple[int, np.ndarray]:
        """A regressed contact: the observed object point nearest the position."""
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (6,) or not np.all(np.isfinite(a)):
            raise ValueError(
                "a contact action has 6 finite entries (position x, y, z, direction x, y, z) "
                f"in [-1, 1], got {np.asarray(action).tolist()}"
            )
        a = np.clip(a, -1.0, 1.0)
        position = contact_position(a, self._obs_points, self.action_mode)
        index = int(np.argmin(np.linalg.norm(self._obs_points - position, axis=1)))
        return index, a[3:]


def contact_position(action: np.ndarray, object_points: np.ndarray, mode: str) -> np.ndarray:
    """The world position (m) a contact action's ``action[:3]`` names in ``mode``."""
    if mode == "object-contact":
        return object_points.mean(axis=0) + OBJECT_CONTACT_SCALE * action[:3]
    return CONTACT_SCALE * (action[:3] + CONTACT_OFFSET)


def contact_action(
    object_points: np.ndarray, index: int, direction: np.ndarray, mode: str
) -> np.ndarray:
    """The contact action of ``mode`` that names object point ``index`` and a push along
    ``direction`` (unit): the inverse of :func:`contact_position`, clipped to [-1, 1]."""
    point = object_points[index]
    if mode == "object-contact":
        position = (point - object_points.mean(axis=0)) / OBJECT_CONTACT_SCALE
    else:
        position = point / CONTACT_SCALE - CONTACT_OFFSET
    return np.clip(np.concatenate([position, direction]), -1.0, 1.0).astype(np.float32)


def _with_soft_model(scene: SceneConfig | None, soft_model: str) -> SceneConfig:
    """``scene`` (default: the nominal one) with ``soft_model``, which SceneConfig checks.

    Two sources for one setting would let one silently win over the other, so a
    ``scene`` whose own ``soft_model`` differs is refused.
    """
    if scene is None:
        return SceneConfig(soft_model=soft_model)
    if scene.soft_model != soft_model:
        raise ValueError(
            f"soft_model={soft_model!r} but scene.soft_model={scene.soft_model!r}; "
            "give the soft model once, as the env's soft_model argument"
        )
    return scene


def _xy_yaw(target) -> tuple[float, float, float]:
    values = np.asarray(target, dtype=np.float64).reshape(-1)
    if values.shape != (3,) or not np.all(np.isfinite(values)):
        raise ValueError(f"target must be a Pose or a finite (x, y, yaw), got {target!r}")
    return float(values[0]), float(values[1]), float(values[2])
