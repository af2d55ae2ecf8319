"""Where on the pushed face should the scripted poke press? A sweep of its band.

    python benchmarks/poke_band.py [--objects single] [--scenes 400]
        [--seeds 1000000 2000000 3000000] [--bands 0.006 0.008 0.01 0.012] [--json]

The scripted strategies (:class:`~sadem.policies.scripted.ScriptedPolicy`) poke the
most central point within ``poke_band`` metres of the top of the face that must end on
top. This plays them with each band on the same scenes (``scenes`` from each first seed
of ``seeds``, in the env of ``sadem eval low --baseline scripted --objects SET --layout
fixed``) and reports each band's success rate, its rigid / soft x poke / flip cells, and
its paired difference from the first band with one standard error over all the scenes.
"""

import argparse
import json

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import sadem  # noqa: F401  (registers the envs)
from sadem.agents.config import get_preset
from sadem.evaluation.rollout import run_episode
from sadem.policies.scripted import ScriptedPolicy
from sadem.training.run import RunConfig, env_factory

CELLS = [(s, t) for s in ("rigid", "soft") for t in ("poke", "flip")]


def play(env: gym.Env, band: float, seeds: list[int]) -> list[dict]:
    """One episode record per seed, with the poke band ``band``."""
    policy = ScriptedPolicy(poke_band=band)
    seeds = tqdm(seeds, desc=f"{band} m", leave=False)
    return [run_episode(env, policy, seed).record() for seed in seeds]


def summary(records: list[dict], reference: list[dict]) -> dict:
    """Success rate, cells, and the paired difference from ``reference`` (same seeds)."""
    success = np.array([r["success"] for r in records], float)
    diff = success - np.array([r["success"] for r in reference], float)
    row = {"success_rate": float(success.mean())}
    for stiffness, action_type in CELLS:
        cell = [
            r["success"]
            for r in records
            if r["stiffness"] == stiffness and r["action_type"] == action_type
        ]
        row[f"{stiffness}_{action_type}"] = float(np.mean(cell)) if cell else float("nan")
    row["vs_first"] = float(diff.mean())
    se = diff.std(ddof=1) / np.sqrt(len(diff)) if len(diff) > 1 else float("nan")
    row["vs_first_se"] = float(se)
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="single")
    parser.add_argument("--scenes", type=int, default=400)
    parser.add_argument("--seeds", type=int, nargs="+", default=[1_000_000, 2_000_000, 3_000_000])
    parser.add_argument("--bands", type=float, nargs="+", default=[0.006, 0.008, 0.01, 0.012])
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    seeds = [first + i for first in args.seeds for i in range(args.scenes)]
    env = env_factory(RunConfig(objects=args.objects, layout="fixed"), get_preset("cpu"))()
    try:
        played = {band: play(env, band, seeds) for band in args.bands}
    finally:
        env.close()
    first = played[args.bands[0]]
    rows = [{"band": band, **summary(records, first)} for band, records in played.items()]
    if args.json:
        print(json.dumps({"objects": args.objects, "scenes": len(seeds), "rows": rows}))
    else:
        for row in rows:
            print(", ".join(f"{k} {v:.4g}" for k, v in row.items()))


if __name__ == "__main__":
    main()
