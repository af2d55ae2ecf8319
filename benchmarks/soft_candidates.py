"""Where the scripted poke fails on a soft box on a slippery floor, which first actions
would have succeeded? A probe of what a rule could learn there.

    python benchmarks/soft_candidates.py [--scenes 400] [--seed 1000000]
        [--max-friction 0.85] [--candidates 64] [--json]

Among ``scenes`` seeded single-set scenes (the env of ``sadem eval low --baseline
scripted --objects single --layout fixed``) it keeps the soft ones whose floor friction
(``info["floor_friction"]``, hidden from the observation) is below ``max_friction`` and
where the scripted strategies fail. In each it tries ``candidates`` first actions (a
uniformly drawn object point and direction each), every one followed by the scripted
strategies to the episode's end, and describes each first action in the lying object's
frame: the point's height over the object's top, its position along the tip axis and
across it (over the half-extents), the face it lies on (its normal along the tip axis,
and up), and the push's elevation and azimuth (degrees from straight against the tip
axis). It reports the share of candidates that succeed (overall and by the face they
press), the scenes where one does, and the quartiles of each description among the
succeeding and the failing candidates.
"""

import argparse
import json

import numpy as np
from tqdm import tqdm

import sadem  # noqa: F401  (registers the envs)
from sadem.agents.config import get_preset
from sadem.evaluation.rollout import run_episode
from sadem.policies.lookahead import LookaheadPolicy
from sadem.policies.scripted import ScriptedPolicy, _pose_error, _tip_axis
from sadem.training.run import RunConfig, env_factory

FEATURES = ("height", "along", "across", "normal_along", "normal_up", "elevation", "azimuth")


def face(row: dict[str, float]) -> str:
    """The face a described point lies on: the one the poke presses (``+u``), the far one
    (``-u``), the top, or a side."""
    if row["normal_along"] > 0.8:
        return "+u"
    if row["normal_along"] < -0.8:
        return "-u"
    return "top" if row["normal_up"] > 0.8 else "side"


def describe(obs: dict, action: np.ndarray) -> dict[str, float]:
    """The first action in the lying object's frame (see the module docstring)."""
    z_axis, centre, shift, _ = _pose_error(obs)
    points = obs["object_points"].astype(np.float64)
    normals = obs["object_normals"].astype(np.float64)
    u = _tip_axis(z_axis, points, shift)
    v = np.array([-u[1], u[0], 0.0])
    i, d = int(action[0]), np.asarray(action[1:], np.float64) / np.linalg.norm(action[1:])
    rel = points - centre
    return {
        "height": float(points[i, 2] / points[:, 2].max()),
        "along": float(rel[i] @ u / np.abs(rel @ u).max()),
        "across": float(rel[i] @ v / np.abs(rel @ v).max()),
        "normal_along": float(normals[i] @ u),
        "normal_up": float(normals[i, 2]),
        "elevation": float(np.degrees(np.arcsin(np.clip(d[2], -1.0, 1.0)))),
        "azimuth": float(np.degrees(np.arctan2(d @ v, d @ -u))),
    }


def quartiles(values: list[float]) -> list[float] | None:
    return np.percentile(values, [25, 50, 75]).round(3).tolist() if values else None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=400)
    parser.add_argument("--seed", type=int, default=1_000_000)
    parser.add_argument("--max-friction", type=float, default=0.85)
    parser.add_argument("--candidates", type=int, default=64)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    env = env_factory(RunConfig(objects="single", layout="fixed"), get_preset("cpu"))()
    base = env.unwrapped
    searcher = LookaheadPolicy(base)  # its rollouts: an action, then the scripted strategies
    rng = np.random.default_rng(args.seed)
    rows, scenes = [], 0
    try:
        for seed in tqdm(range(args.seed, args.seed + args.scenes), desc="scenes"):
            info = run_episode(env, ScriptedPolicy(), seed).info
            if info["stiffness"] != "soft" or info["is_success"]:
                continue
            if info["floor_friction"] >= args.max_friction:
                continue
            scenes += 1
            obs, _ = env.reset(seed=seed)
            snapshot = base.snapshot()
            n = len(obs["object_points"])
            for _ in range(args.candidates):
                direction = rng.normal(size=3)
                action = np.r_[rng.integers(n), direction / np.linalg.norm(direction)]
                action = action.astype(np.float32)
                success = searcher.rollout(snapshot, obs, action)[0].success
                rows.append({"scene": seed, "success": success})
                rows[-1].update(describe(obs, action))
    finally:
        env.close()
    success = np.array([r["success"] for r in rows], bool)
    won = {r["scene"] for r in rows if r["success"]}
    summary = {
        "scenes": scenes,
        "candidates": len(rows),
        "success_share": float(success.mean()) if rows else float("nan"),
        "scenes_with_a_success": len(won),
        "success_share_by_face": {
            name: float(np.mean([r["success"] for r in rows if face(r) == name]))
            for name in ("+u", "-u", "top", "side")
            if any(face(r) == name for r in rows)
        },
        "quartiles": {
            name: {
                "succeeding": quartiles([r[name] for r in rows if r["success"]]),
                "failing": quartiles([r[name] for r in rows if not r["success"]]),
            }
            for name in FEATURES
        },
    }
    if args.json:
        print(json.dumps(summary))
        return
    print(
        f"{scenes} scenes, {len(rows)} candidates: {summary['success_share']:.3f} succeed; "
        f"{len(won)} scenes with a success"
    )
    print("  success share by face:", summary["success_share_by_face"])
    for name, q in summary["quartiles"].items():
        print(f"  {name}: succeeding {q['succeeding']}, failing {q['failing']}")


if __name__ == "__main__":
    main()
