"""What the envs build once and reuse: compiled scenes and surface samples per object."""

from __future__ import annotations

import numpy as np

from sadem.sim.flex import FlexScene, flex_extents, flex_grid
from sadem.sim.objects import ObjectSpec
from sadem.sim.perception import SurfaceSamples, sample_surface
from sadem.sim.scene import Scene, SceneConfig


class SceneCache:
    """Scenes keyed by (object geometry, size scale) and surface samples keyed by object.

    A scene is compiled the first time an object is drawn at a scale; after that a reset
    only writes into the compiled model. Under the ``flex`` soft model a soft episode's
    scene is a :class:`~sadem.sim.flex.FlexScene`, cached beside the rigid one.

    Raises:
        ValueError: the ``flex`` soft model with an object that has no flex version
            (named in the message).
    """

    def __init__(self, objects: tuple[ObjectSpec, ...], scene_cfg: SceneConfig):
        if scene_cfg.soft_flex:
            for obj in objects:
                flex_extents(obj)
        self.objects = objects
        self.scene_cfg = scene_cfg
        self._scenes: dict[tuple[str, float], Scene] = {}
        self._samples: dict[str, SurfaceSamples] = {}

    def pick(self, name: str | None, rng: np.random.Generator) -> ObjectSpec:
        """The object called ``name``, or a random one of the set when ``name`` is None."""
        if name is None:
            return self.objects[int(rng.integers(len(self.objects)))]
        for obj in self.objects:
            if obj.name == name:
                return obj
        raise ValueError(
            f"object {name!r} is not in this env's set {[o.name for o in self.objects]}"
        )

    def scene(self, obj: ObjectSpec, scale: float, soft: bool = False) -> Scene:
        """The scene of ``obj`` at ``scale``; ``soft``: for a soft episode (a flex scene
        under the ``flex`` soft model, the same rigid scene under the others)."""
        if soft and self.scene_cfg.soft_flex:
            key = (obj.fingerprint(), scale, "flex")
            if key not in self._scenes:
                grid = flex_grid(flex_extents(obj)).scaled(scale)  # one mesh at every scale
                self._scenes[key] = FlexScene(obj.scaled(scale), self.scene_cfg, grid)
            return self._scenes[key]
        key = (obj.fingerprint(), scale)
        if key not in self._scenes:
            self._scenes[key] = Scene(obj.scaled(scale), self.scene_cfg)
        return self._scenes[key]

    def surface(self, obj: ObjectSpec) -> SurfaceSamples:
        """Surface samples of ``obj`` at its nominal size (scale the points yourself)."""
        key = obj.fingerprint()
        if key not in self._samples:
            self._samples[key] = sample_surface(obj)
        return self._samples[key]
