"""The MuJoCo world only: the bin scene and gripper (:mod:`~sadem.sim.scene`), the object
catalog and user meshes (:mod:`~sadem.sim.objects`) with their convex parts
(:mod:`~sadem.sim.decompose`), the soft-object model
(:mod:`~sadem.sim.stiffness`), the two skills, the push primitive
(:mod:`~sadem.sim.primitive`) and press probing (:mod:`~sadem.sim.probing`), point-cloud
perception (:mod:`~sadem.sim.perception`) and the per-object scene cache
(:mod:`~sadem.sim.cache`). No task, reward or learning here."""
