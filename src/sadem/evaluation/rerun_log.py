"""Episodes as Rerun recordings (``sadem eval low --rerun FILE``, ``sadem demo --rerun FILE``,
``sadem real run --rerun FILE``).

Needs the ``viz`` extra (``rerun-sdk``). One recording holds the episodes, each under its
own entity root ``episode_<i>``, on the timeline ``step``. Every step logs, before the
action is executed:

* ``object``: the object cloud, coloured by the policy's critic scores where it has them
  (:class:`~sadem.policies.base.ScoredPolicy`: dark is low, yellow high), grey otherwise;
* ``env``: the environment cloud, floor points grey, wall points blue;
* ``target``: the object cloud moved by its goal flow, i.e. at the target pose;
* ``chosen`` and ``push``: the chosen point and the push direction from it;
* ``gripper``: the gripper's commanded path for the step (the pre-contact point, the
  contact, the strides of :class:`~sadem.sim.primitive.PrimitiveConfig`);
* ``caption``: the frame caption of the films (object, stiffness, strategy, step,
  distance).

The last step of an episode also logs its outcome in ``caption``. The real pipeline
(:func:`sadem.real.run.run_episode`, ``on_push``) logs the same entities through
:meth:`RerunLog.on_push`, with ``gripper`` the arm's planned TCP path for the push (the
approach planner's waypoints, converted from the robot's base frame to the world frame of
the clouds), and its outcome, with what stopped it, through :meth:`RerunLog.end_record`.
A recording opens in the Rerun viewer (``rerun FILE``) and reads back with
``rerun.chunk.RrdReader``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from sadem.evaluation.rollout import EpisodeResult, run_episode
from sadem.evaluation.video import caption
from sadem.policies.base import Policy
from sadem.sim.primitive import PrimitiveConfig

INSTALL_HINT = 'Rerun recordings need the viz extra: pip install "sadem[viz]" (rerun-sdk)'
ENTITIES = ("object", "env", "target", "chosen", "push", "gripper", "caption")
"""The entities logged under each ``episode_<i>`` root."""


def import_rerun() -> Any:
    """The ``rerun`` module; ImportError saying how to install it when it is missing."""
    try:
        import rerun
    except ModuleNotFoundError as exc:
        raise ImportError(INSTALL_HINT) from exc
    return rerun


def score_colors(scores: np.ndarray | None, n: int) -> np.ndarray:
    """``(n, 3)`` uint8 colours of ``scores (n,)`` on viridis, min to max; grey for None."""
    if scores is None:
        return np.full((n, 3), 160, np.uint8)
    from matplotlib import colormaps

    scores = np.asarray(scores, np.float64)
    if scores.shape != (n,) or not np.isfinite(scores).all():
        raise ValueError(f"critic scores must be {n} finite values, got shape {scores.shape}")
    span = scores.max() - scores.min()
    unit = (scores - scores.min()) / span if span > 0 else np.zeros(n)
    return (colormaps["viridis"](unit)[:, :3] * 255).astype(np.uint8)


def push_path(point: np.ndarray, normal: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """The primitive's commanded fingertip path ``(2 + n_strides, 3)`` for one push."""
    cfg = PrimitiveConfig()
    direction = direction / max(float(np.linalg.norm(direction)), 1e-9)
    strides = point + np.outer(np.arange(1, cfg.n_strides + 1) * cfg.stride, direction)
    return np.vstack([point + cfg.precontact * normal, point, strides])


class RerunLog:
    """A Rerun recording written to ``path`` (the ``.rrd`` suffix is added when missing).

    Use :meth:`episode` to start an episode and :meth:`on_action` as the ``on_action``
    hook of :func:`~sadem.evaluation.rollout.run_episode`, or :meth:`record` for both;
    :meth:`close` flushes the file.
    """

    def __init__(self, path: str | Path, policy: Policy | None = None) -> None:
        rr = import_rerun()
        self.path = Path(path)
        if self.path.suffix != ".rrd":
            self.path = self.path.with_name(f"{self.path.name}.rrd")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._rr = rr
        self._stream = rr.RecordingStream("sadem")
        self._stream.save(str(self.path))
        self.policy = policy
        self._root = "episode_0"

    def episode(self, index: int) -> None:
        """Log what follows under ``episode_<index>``."""
        self._root = f"episode_{int(index)}"

    def on_action(self, step: int, obs: dict, action: np.ndarray, info: dict) -> None:
        """Log the state ``obs`` at ``step`` and the ``action`` about to be taken."""
        points = np.asarray(obs["object_points"], np.float32)
        index = int(np.clip(round(float(action[0])), 0, len(points) - 1))
        direction = np.asarray(action[1:4], np.float64)
        normal = np.asarray(obs["object_normals"][index], np.float64)
        path = push_path(points[index], normal, direction)
        self.on_push(step, obs, index, direction, path, info)

    def on_push(
        self,
        step: int,
        obs: dict,
        index: int,
        direction: np.ndarray,
        path: np.ndarray,
        info: dict,
    ) -> None:
        """Log the state ``obs`` at ``step`` and the push about to be made at object point
        ``index`` along ``direction`` ``(3,)``, with ``path`` ``(n, 3)`` (world frame) as
        the gripper's path; ``info`` names the episode for the caption (``object``,
        ``stiffness``, ``k_s``, ``action_type``, ``distance``)."""
        rr, log = self._rr, self._stream.log
        self._stream.set_time("step", sequence=int(step))
        points = np.asarray(obs["object_points"], np.float32)
        scores = None
        if self.policy is not None and hasattr(self.policy, "point_scores"):
            scores = np.asarray(self.policy.point_scores(obs))
        log(f"{self._root}/object", rr.Points3D(points, colors=score_colors(scores, len(points))))
        walls = np.asarray(obs["env_labels"]).astype(bool)
        env_colors = np.where(walls[:, None], [[70, 110, 220]], [[150, 150, 150]]).astype(np.uint8)
        log(f"{self._root}/env", rr.Points3D(obs["env_points"], colors=env_colors))
        target = points + np.asarray(obs["goal_flow"], np.float32)
        log(f"{self._root}/target", rr.Points3D(target, colors=[[240, 80, 60]]))
        point, direction = points[index], np.asarray(direction, np.float64)
        log(f"{self._root}/chosen", rr.Points3D([point], radii=0.006, colors=[[255, 0, 0]]))
        log(f"{self._root}/push", rr.Arrows3D(origins=[point], vectors=[0.06 * direction]))
        log(f"{self._root}/gripper", rr.LineStrips3D([np.asarray(path, np.float32)]))
        log(f"{self._root}/caption", rr.TextDocument(caption(info, step + 1, info["distance"])))

    def end(self, result: EpisodeResult) -> None:
        """Log how the episode ended, at the step after its last."""
        final = result.info
        outcome = "success" if final["is_success"] else "failed"
        if final.get("out_of_bounds"):
            outcome = "object lost"
        self._stream.set_time("step", sequence=result.steps)
        text = caption(final, result.steps, final["distance"], outcome)
        self._stream.log(f"{self._root}/caption", self._rr.TextDocument(text))

    def end_record(self, record: Any) -> None:
        """Log how a real episode ended (:class:`~sadem.real.run.EpisodeRecord`), at the
        step after its last: success or failure, or what stopped it and why."""
        outcome = "success" if record.success else "failed"
        if record.stop is not None:
            outcome = f"stopped ({record.stop}): {record.error}"
        info = {
            "object": record.object,
            "stiffness": record.stiffness or "not probed",
            "k_s": record.k_s if np.isfinite(record.k_s) else record.k_s_estimate,
            "action_type": record.action_type or "undecided",
        }
        self._stream.set_time("step", sequence=record.steps)
        text = caption(info, record.steps, record.final_distance, outcome)
        self._stream.log(f"{self._root}/caption", self._rr.TextDocument(text))

    def record(
        self, env: Any, policy: Policy, seed: int, index: int, options: dict | None = None
    ) -> EpisodeResult:
        """Run one episode of ``env`` with ``policy`` and log it as ``episode_<index>``."""
        self.episode(index)
        self.policy = policy
        result = run_episode(env, policy, seed, options, on_action=self.on_action)
        self.end(result)
        return result

    def close(self) -> None:
        """Flush the recording to its file."""
        self._stream.flush()
        self._stream.disconnect()
