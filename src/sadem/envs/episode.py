"""The physical draw of an episode, shared by both envs: object, size, stiffness, panel
layout, mass, friction and a settled, non-graspable initial pose.

The stiffness reaches the physics here under a compliant-contact soft model and under
the flex model, whose soft episodes get a deformable scene
(:meth:`~sadem.sim.scene.Scene.set_compliance`); the torque model applies ``k_s`` in the
push primitive instead."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from sadem.core.geometry import Pose
from sadem.core.types import LAYOUTS, STIFFNESS_KINDS, STIFFNESS_MODES, check_choice, draw
from sadem.priors.poses import stable_poses
from sadem.sim.cache import SceneCache
from sadem.sim.objects import ObjectSpec
from sadem.sim.primitive import PrimitiveConfig, settle
from sadem.sim.scene import LayoutConfig, Panel, Scene, sample_layout
from sadem.sim.stiffness import RIGID_K, StiffnessRange
from sadem.tasks.manipulate import TaskConfig, sample_initial


@dataclass(frozen=True)
class Randomization:
    """Per-episode physical randomization (uniform unless noted).

    ``mass_scale`` multiplies the object's nominal mass; ``floor_friction`` is the
    object-floor Coulomb coefficient (household materials on a bin floor);
    ``size_scales`` are the size factors drawn from (each is a cached model).
    """

    mass_scale: tuple[float, float] = (0.8, 1.2)
    floor_friction: tuple[float, float] = (0.75, 1.0)
    size_scales: tuple[float, ...] = (0.95, 1.0, 1.05)
    stiffness: StiffnessRange = StiffnessRange()

    def floor_quantiles(self, n: int) -> np.ndarray:
        """The ``n`` quantile midpoints of the floor friction's range: ``n`` floors that
        stand for its draw (e.g. to ask what an action does on a floor not observed)."""
        if n < 1:
            raise ValueError(f"n counts floors and must be >= 1, got {n}")
        low, high = self.floor_friction
        return low + (high - low) * (np.arange(n) + 0.5) / n


@dataclass(frozen=True)
class Episode:
    """What was drawn: ``obj`` (nominal size) at ``scale`` in ``scene`` (whose object is
    the scaled one), its stiffness and ``k_s`` (inf: rigid), and the panels."""

    obj: ObjectSpec
    scale: float
    scene: Scene
    stiffness: str
    k_s: float
    panels: tuple[Panel, ...]


@dataclass(frozen=True)
class EpisodeSampler:
    """Draws and stages episodes: ``stiffness_mode`` rigid / soft / mixed (half each),
    panel ``layout`` fixed / random."""

    stiffness_mode: str = "mixed"
    layout: str = "fixed"
    layout_cfg: LayoutConfig = LayoutConfig()
    randomization: Randomization = Randomization()

    def __post_init__(self) -> None:
        check_choice("stiffness", self.stiffness_mode, STIFFNESS_MODES)
        check_choice("layout", self.layout, LAYOUTS)

    def stage(
        self,
        cache: SceneCache,
        rng: np.random.Generator,
        options: dict,
        task: TaskConfig,
        primitive: PrimitiveConfig,
    ) -> Episode:
        """Draw an episode (``options`` may pin ``object``, ``stiffness``, ``k_s``, the size
        ``scale`` and the initial ``pose``), write it into the scene and let the object
        settle in its initial pose."""
        obj = cache.pick(options.get("object"), rng)
        scale = float(rng.choice(self.randomization.size_scales))
        if options.get("scale") is not None:
            scale = float(options["scale"])
            if not 0.0 < scale < np.inf:
                raise ValueError(f"scale must be finite and > 0, got {options['scale']!r}")
        stiffness = options.get("stiffness") or draw(self.stiffness_mode, STIFFNESS_KINDS, rng)
        check_choice("stiffness", stiffness, STIFFNESS_KINDS)
        if stiffness == "rigid":
            k_s = RIGID_K
        elif options.get("k_s") is not None:
            k_s = float(options["k_s"])
            if not 0.0 < k_s < np.inf:
                raise ValueError(
                    f"k_s of a soft object must be finite and > 0, got {options['k_s']!r}"
                )
        else:
            k_s = self.randomization.stiffness.sample(rng)
        # Drawing the scene takes nothing from rng: the draws above keep their order.
        scene = cache.scene(obj, scale, soft=stiffness == "soft")

        panels = sample_layout(rng, self.layout, scene.cfg, self.layout_cfg)
        scene.set_layout(panels)
        r = self.randomization
        scene.set_physics(
            mass=scene.nominal_mass * rng.uniform(*r.mass_scale),
            floor_friction=rng.uniform(*r.floor_friction),
        )
        # After set_physics: the contact springs are normalized by the episode's mass.
        scene.set_compliance(k_s)
        mujoco.mj_resetData(scene.model, scene.data)
        init = options.get("pose")
        if init is None:
            init = sample_initial(scene.obj, stable_poses(scene.obj), panels, rng, task)
        elif not isinstance(init, Pose):
            raise ValueError(f"reset option 'pose' must be a Pose, got {init!r}")
        scene.set_object_pose(init.pos, init.quat)
        scene.park_gripper()
        mujoco.mj_forward(scene.model, scene.data)
        settle(scene, primitive)
        return Episode(
            obj=obj, scale=scale, scene=scene, stiffness=stiffness, k_s=k_s, panels=panels
        )
