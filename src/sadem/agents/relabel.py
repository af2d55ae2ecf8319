"""Goal relabelling for Manipulate-v0's transitions: an upright pose reached later in the
same episode as the goal (hindsight experience replay, Andrychowicz et al. 2017, the
``future`` strategy, restricted to goals that satisfy the grasp condition).

Manipulate-v0's goal enters the observation only through ``goal_flow``: each observed
point's target position minus its position, the rigid map ``G`` from the object's
current pose to the target pose applied to the point. The target is z-up, so the
rotation of ``G`` also says how far the object stands from upright. For a later state
``g`` of the episode with map ``G_g`` (fitted to its points and flows,
:func:`~sadem.core.geometry.kabsch_batch`), the
pose reached there is ``G_g^-1`` of the target; a point's target position under the
new goal is therefore ``G_g^-1(p + flow)``, exact for any observation of the episode
(the target and the object are rigid). The relabelled reward is Eq. 7's at the new goal
over the next observation's points (the env's is over a fixed set of 256 surface
points, so the two differ by the sampling: on 88 steps of the scripted strategies on the
box the visible points' mean distance to the target was 0.6 cm above Eq. 7's on average,
1.2 cm at the 90th percentile), and the transition terminates where the
next state meets the success test at the new goal (upright and nearer than 3 cm).

Goals are states that are upright (a goal must be graspable: the env's targets all
are) and not the last state of an episode that left the bin. Nothing here reads the
simulator: everything comes from the stored observations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sadem.tasks.manipulate import TaskConfig

__all__ = ["FLOW", "POINTS", "GoalRelabeling", "relabel_flow", "upright_cosine"]

POINTS = "object_points"
FLOW = "goal_flow"


@dataclass(frozen=True)
class GoalRelabeling:
    """``ratio``: the fraction of drawn transitions given a later upright state's goal
    (where their episode reaches one); ``success_distance`` and ``upright_tol``: the
    env's success test; ``horizon``: how many transitions ahead goals are looked for
    (an episode's length at most). Defaults: :class:`~sadem.tasks.manipulate.TaskConfig`'s.
    ``fit_points``: about how many points of a cloud each state's rigid fit uses (a
    rigid map is fixed by a few; the relabelled flows use every point).
    """

    ratio: float
    success_distance: float = TaskConfig.success_distance
    upright_tol: float = float(TaskConfig.upright_tol)
    horizon: int = TaskConfig.max_steps
    fit_points: int = 64

    def __post_init__(self) -> None:
        if not 0.0 <= self.ratio <= 1.0:
            raise ValueError(f"goal relabelling ratio must be in [0, 1], got {self.ratio}")


def upright_cosine(rot: np.ndarray) -> np.ndarray:
    """cos of the object's tilt from z-up, from the rotations of its maps to a z-up
    target ``(B, 3, 3)``: the object's z axis is ``R^T`` of world up, so ``R[2, 2]``."""
    return rot[:, 2, 2]


def relabel_flow(
    points: np.ndarray, flow: np.ndarray, goal_rot: np.ndarray, goal_shift: np.ndarray
) -> np.ndarray:
    """Each point's flow ``(B, N, 3)`` toward the pose at which the goal state's map
    ``(goal_rot, goal_shift)`` was fitted: ``G_g^-1(p + flow) - p``."""
    targets = points.astype(np.float64) + flow
    new = (targets - goal_shift[:, None]) @ goal_rot  # R^T (q - c), row vectors
    return (new - points).astype(np.float32)
