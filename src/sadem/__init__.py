"""SA-DEM: stiffness-aware dual-stage reinforcement learning for extrinsic dexterity.

Importing ``sadem`` registers the Gymnasium environments (``sadem/Manipulate-v0``).
"""

from sadem.sim.registration import register_envs

__version__ = "0.1.0"

register_envs()

__all__ = ["__version__"]
