"""The high-level decision on the real path: Decide-v0's observation from what the robot
measured, and the target pose and strategy a trained high-level agent gives for it.

The observation has Decide-v0's keys and shapes (:class:`~sadem.envs.decide.DecideEnv`):
the env cloud ``P^env`` (floor points first: the candidate target positions, then panel
points) from the capture, or the mesh samples of the twin's panels; the contact clouds
and forces of the real presses (:func:`~sadem.sim.probing.contact_cloud`, as the
simulator's probe builds them); the grasp-region prior ``P^gsp`` of the object at its
located pose. The agent's action is read as ``sadem demo`` reads it
(:class:`~sadem.envs.decide.NormalizedDecisions`, :func:`~sadem.envs.decide.decode_action`):
a plane point's (x, y), the orientation, the object's rest height in it, poke or flip.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sadem.agents.checkpoint import load_low_level, require_level
from sadem.core.geometry import Pose, mat_to_quat
from sadem.core.types import PLANE
from sadem.envs.base import WORLD_BOUND
from sadem.envs.decide import MAX_FORCE, NormalizedDecisions, decode_action
from sadem.policies.base import Policy
from sadem.policies.checkpoint import checkpoint_policy
from sadem.priors.grasp import GripperSpec
from sadem.priors.grasp_region import GraspPriorConfig, grasp_database
from sadem.priors.poses import rest_height
from sadem.sim.objects import ObjectSpec
from sadem.sim.probing import ProbeConfig

__all__ = ["Decision", "HighLevel", "decide", "decide_observation", "load_high_level"]


@dataclass(frozen=True)
class HighLevel:
    """A high-level agent and the sizes of the observation it reads: ``n_env_points``
    (of which ``n_plane_points`` floor points), ``n_grasp_points``, ``n_presses`` contact
    clouds of ``n_contact_points`` points; ``path``: where it was loaded from."""

    policy: Policy
    path: str
    n_env_points: int
    n_plane_points: int
    n_grasp_points: int
    n_presses: int
    n_contact_points: int

    def check_probe(self, probe: ProbeConfig) -> None:
        """Refuse a probe whose presses do not give this agent's contact clouds."""
        if (probe.n_presses, probe.n_points) != (self.n_presses, self.n_contact_points):
            raise ValueError(
                f"high-level checkpoint {self.path} reads {self.n_presses} contact clouds of "
                f"{self.n_contact_points} points; the run's probe makes {probe.n_presses} of "
                f"{probe.n_points}"
            )


def load_high_level(path: str | Path) -> HighLevel:
    """The high-level agent of the checkpoint at ``path``.

    Raises:
        FileNotFoundError / ValueError: no checkpoint there, or one of another kind (a
            low-level agent): the message names the path and the kind.
    """
    checkpoint = load_low_level(path)
    require_level(checkpoint, "high")
    spaces = checkpoint.model.observation_space.spaces
    n_plane = int(checkpoint.model.action_space.high[0]) + 1
    t, n_t, _ = spaces["contact_clouds"].shape
    return HighLevel(
        policy=checkpoint_policy(checkpoint.model),
        path=str(checkpoint.path),
        n_env_points=int(spaces["env_points"].shape[0]),
        n_plane_points=n_plane,
        n_grasp_points=int(spaces["grasp_points"].shape[0]),
        n_presses=int(t),
        n_contact_points=int(n_t),
    )


def decide_observation(
    obj: ObjectSpec,
    pose: Pose,
    env_points: np.ndarray,
    env_labels: np.ndarray,
    contact_clouds: np.ndarray,
    contact_forces: np.ndarray,
    n_grasp_points: int,
    rng: np.random.Generator,
) -> dict[str, np.ndarray]:
    """Decide-v0's observation: ``env_points`` ``(N_e, 3)`` / ``env_labels`` ``(N_e,)``
    (reordered floor first), the presses' ``contact_clouds`` ``(T, N_t, 3)`` and
    ``contact_forces`` ``(T,)``, and ``n_grasp_points`` of the object's grasp-region
    prior at ``pose``, drawn with ``rng`` as Decide-v0 draws them."""
    order = np.argsort(np.asarray(env_labels) != PLANE, kind="stable")
    env_points, env_labels = np.asarray(env_points)[order], np.asarray(env_labels)[order]
    database = grasp_database(obj, GripperSpec(), GraspPriorConfig())
    pick = rng.choice(
        len(database.labels),
        size=n_grasp_points,
        replace=len(database.labels) < n_grasp_points,
    )
    grasp_points, grasp_labels = database.in_pose(pose.pos, pose.rot)
    b = WORLD_BOUND
    return {
        "env_points": np.clip(env_points, -b, b).astype(np.float32),
        "env_labels": env_labels.astype(np.float32),
        "contact_clouds": np.clip(contact_clouds, -b, b).astype(np.float32),
        "contact_forces": np.clip(contact_forces, 0.0, MAX_FORCE).astype(np.float32),
        "grasp_points": np.clip(grasp_points[pick], -b, b).astype(np.float32),
        "grasp_labels": grasp_labels[pick].astype(np.float32),
    }


@dataclass(frozen=True)
class Decision:
    """The agent's decision: the ``target`` pose, the strategy (``action_type``), the
    plane point of the target (``plane_index``) and the agent's ``action`` ``(5,)`` in
    its own units."""

    target: Pose
    action_type: str
    plane_index: int
    action: np.ndarray

    def record(self) -> dict[str, Any]:
        return {
            "by": "high level",
            "plane_index": self.plane_index,
            "action": np.round(self.action.astype(np.float64), 5).tolist(),
        }


def decide(high: HighLevel, obj: ObjectSpec, obs: dict[str, np.ndarray]) -> Decision:
    """The target pose and strategy that ``high`` decides from ``obs``
    (:func:`decide_observation`): the object's centre at the chosen floor point's (x, y),
    the chosen orientation, resting on the floor.

    Raises:
        ValueError: the agent chose a point outside the floor points of ``obs``.
    """
    raw = np.asarray(high.policy.act(obs), dtype=np.float64).reshape(-1)
    index, rot, action_type = decode_action(NormalizedDecisions.denormalize(raw))
    n_floor = int((obs["env_labels"] == PLANE).sum())
    if not 0 <= index < min(n_floor, high.n_plane_points):
        raise ValueError(
            f"the high-level agent chose plane point {index}; the observation has "
            f"{n_floor} floor points"
        )
    xy = obs["env_points"][index, :2].astype(np.float64)
    target = Pose(np.r_[xy, rest_height(obj, rot)], mat_to_quat(rot))
    return Decision(target, action_type, index, raw)
