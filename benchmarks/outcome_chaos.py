"""How much does an episode's outcome hang on the last degree of its pushes? A probe.

    python benchmarks/outcome_chaos.py [--objects single] [--scenes 200] [--seed 1000000]
        [--angles 0 0.5 2] [--repeats 4] [--json]

The scripted strategies (:class:`~sadem.policies.scripted.ScriptedPolicy`) play each
scene ``repeats`` times with every push direction turned by a random angle of at most
``angle`` degrees (a uniform axis, a fresh draw each step; repeat ``r`` of scene ``s``
draws from seed ``(s, r)``). Per angle it reports the success rate and the share of
scenes whose outcome is not the same in every repeat (``mixed``). At angle 0 the repeats
are the deterministic episode again, so ``mixed`` must be 0; a large ``mixed`` at a
fraction of a degree says that a scene's outcome is close to a coin flip for any policy
whose actions are not bit-exact, which bounds what imitation of one deterministic
teacher can agree with and how much one evaluation of a policy says.
"""

import argparse
import json

import gymnasium as gym
import numpy as np
from scipy.spatial.transform import Rotation
from tqdm import tqdm

import sadem  # noqa: F401  (registers the envs)
from sadem.agents.config import get_preset
from sadem.evaluation.rollout import run_episode
from sadem.policies.scripted import ScriptedPolicy
from sadem.training.run import RunConfig, env_factory


class TurnedPolicy:
    """``base``'s actions with the direction (``action[1:4]``) turned by at most
    ``max_angle`` radians about a uniformly drawn axis."""

    def __init__(self, base: ScriptedPolicy, max_angle: float, rng: np.random.Generator) -> None:
        self.base, self.max_angle, self.rng = base, max_angle, rng

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        action = np.asarray(self.base.act(obs), dtype=np.float64).copy()
        if self.max_angle > 0:
            axis = self.rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            turn = Rotation.from_rotvec(axis * self.rng.uniform(0, self.max_angle))
            action[1:4] = turn.apply(action[1:4])
        return action.astype(np.float32)


def probe(env: gym.Env, seeds: range, angle_deg: float, repeats: int) -> dict:
    outcomes = np.zeros((len(seeds), repeats), bool)
    for i, seed in enumerate(tqdm(seeds, desc=f"{angle_deg} deg", leave=False)):
        for r in range(repeats):
            rng = np.random.default_rng((seed, r))
            policy = TurnedPolicy(ScriptedPolicy(), np.deg2rad(angle_deg), rng)
            outcomes[i, r] = run_episode(env, policy, seed).record()["success"]
    per_scene = outcomes.mean(1)
    return {
        "angle_deg": angle_deg,
        "success_rate": float(outcomes.mean()),
        "mixed": float(((per_scene > 0) & (per_scene < 1)).mean()),
        "always": float((per_scene == 1).mean()),
        "never": float((per_scene == 0).mean()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="single")
    parser.add_argument("--scenes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=1_000_000)
    parser.add_argument("--angles", type=float, nargs="+", default=[0.0, 0.5, 2.0])
    parser.add_argument("--repeats", type=int, default=4)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    # The env of `sadem eval low --baseline scripted --objects SET --layout fixed`.
    env = env_factory(RunConfig(objects=args.objects, layout="fixed"), get_preset("cpu"))()
    seeds = range(args.seed, args.seed + args.scenes)
    try:
        rows = [probe(env, seeds, angle, args.repeats) for angle in args.angles]
    finally:
        env.close()
    if args.json:
        print(json.dumps({"objects": args.objects, "scenes": args.scenes, "rows": rows}))
    else:
        for row in rows:
            print(", ".join(f"{k} {v:.3g}" for k, v in row.items()))


if __name__ == "__main__":
    main()
