"""Which objects can a poke tip up at all? The floor friction it needs, per object.

    python benchmarks/poke_friction.py [--objects train] [--episodes 0] [--seed 1000000]
        [--json]

A poke (:func:`~sadem.policies.scripted.poke_action`) pushes the face that must end on
top, near its top edge, toward the object's far bottom edge, about which the object must
tip before it slides. Quasi-statically, with the push at height ``z`` on a face ``l``
from the far edge and the force within ``e = atan(mu_f)`` of the face's normal (``mu_f``
the finger friction), the floor friction must be at least

    mu_min = l cos(e) / (l sin(e) + 2 z cos(e))

(Eq. 2 with ``d = z``; ``e = 0`` gives ``l / 2z``). Per object this computes ``mu_min``
in each initial pose (the pushed face's top less the poke's band; soft objects need
more) and the share of the floor friction draws of the training randomization above it,
weighted by the poses' probabilities: a rigid poke's chance if nothing else went wrong.
With ``--episodes N`` it also plays the scripted reference on N scenes of each object
(rigid and soft, poke and flip targets, the env of ``sadem eval low --baseline scripted
--objects NAME --layout fixed``), to set the measured rates beside the bound.
"""

import argparse
import json

import numpy as np

import sadem  # noqa: F401  (registers the envs)
from sadem.agents.config import get_preset
from sadem.envs.episode import Randomization
from sadem.evaluation.rollout import evaluate
from sadem.policies.scripted import POKE_BAND, ScriptedPolicy, _tip_axis
from sadem.priors.grasp import GripperSpec
from sadem.priors.poses import initial_candidates, stable_poses
from sadem.sim.objects import ObjectSpec, resolve_objects
from sadem.sim.scene import SceneConfig
from sadem.tasks.manipulate import TaskConfig
from sadem.training.run import RunConfig, env_factory


def needed_friction(length: float, height: float, finger_friction: float) -> float:
    """``mu_min`` of a push at ``height`` on a face ``length`` from the far edge."""
    e = np.arctan(finger_friction)
    return float(length * np.cos(e) / (length * np.sin(e) + 2.0 * height * np.cos(e)))


def pose_bound(vertices: np.ndarray, z_axis: np.ndarray, band: float) -> tuple[float, float]:
    """``(l, z)`` of the poke in one pose: the hull's extent along the tip axis, and the
    top of the pushed face (its vertices within 1 cm of the extreme) less ``band``, above
    the floor."""
    u = _tip_axis(z_axis, vertices, np.zeros(3))  # the poke presses the face out along u
    along = vertices @ u
    face = along > along.max() - 0.01
    floor = vertices[:, 2].min()
    return float(np.ptp(along)), float(vertices[face, 2].max() - floor - band)


def object_bound(obj: ObjectSpec, mu_range: tuple[float, float], finger: float) -> dict:
    """The probability-weighted ``mu_min`` and share of friction draws above it."""
    poses = stable_poses(obj)
    task = TaskConfig()
    ks = initial_candidates(obj, GripperSpec(), task.upright_tol)
    weights = poses.probabilities[ks] / poses.probabilities[ks].sum()
    lo, hi = mu_range
    mus, shares = [], []
    for k in ks:
        rot = poses.rotations[k]
        length, height = pose_bound(obj.hull_vertices @ rot.T, rot[:, 2], POKE_BAND)
        mu = needed_friction(length, max(height, 1e-3), finger)
        mus.append(mu)
        shares.append(float(np.clip((hi - mu) / (hi - lo), 0.0, 1.0)))
    return {
        "object": obj.name,
        "mu_min": float(weights @ np.array(mus)),
        "tippable_share": float(weights @ np.array(shares)),
    }


def measured(name: str, episodes: int, seed: int) -> dict:
    """The scripted reference's success and upright rates on ``episodes`` scenes."""
    env = env_factory(RunConfig(objects=name, layout="fixed"), get_preset("cpu"))()
    try:
        result = evaluate(ScriptedPolicy(), env, episodes, seed, progress=True)
    finally:
        env.close()
    rigid = result["success_rate_rigid"]
    return {
        "success_rate": result["success_rate"],
        "success_rate_rigid": float("nan") if rigid is None else rigid,
        "upright_rate": result["upright_rate"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="train")
    parser.add_argument("--episodes", type=int, default=0)
    parser.add_argument("--seed", type=int, default=1_000_000)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    mu_range = Randomization().floor_friction
    finger = SceneConfig().finger_friction
    rows = []
    for obj in resolve_objects(args.objects):
        row = object_bound(obj, mu_range, finger)
        if args.episodes > 0:
            row.update(measured(obj.name, args.episodes, args.seed))
        rows.append(row)
    if args.json:
        print(json.dumps({"floor_friction": mu_range, "finger_friction": finger, "rows": rows}))
    else:
        print(f"floor friction U{mu_range}, finger friction {finger}")
        for row in rows:
            cells = (f"{k} {v:.3g}" if isinstance(v, float) else str(v) for k, v in row.items())
            print(", ".join(cells))


if __name__ == "__main__":
    main()
