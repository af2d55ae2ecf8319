"""How much of the blind lookahead's lead survives searching only what a robot could know?

    python benchmarks/twin_search.py [--objects single] [--episodes 200] [--seed 2000000]
        [--floors 4] [--candidates 16] [--pose-error-mm 0.25] [--pose-error-deg 0.6]
        [--nominal-mass] [--spread] [--search-steps 3] [--json]

``sadem eval low --baseline lookahead --floors K`` searches blind to the floor friction,
but from the episode's exact state, with the drawn mass, and it stops searching once the
chosen action's rollout on the *true* floor succeeds (the rest of the episode then
replays that rollout). A simulated twin on a robot knows less. :class:`TwinSearch` is
that lookahead (by default 16 candidates at each of the first 3 steps, each scored by
its successes on the K quantile floors) with what it would not know taken away:

* it never stops on a true-floor success: it searches at each of the first 3 steps
  (``--search-steps``);
* each search starts from an estimate of the object's pose: the true pose moved by a
  horizontal offset drawn from N(0, ``pose_error_mm``) per axis and turned by a yaw drawn
  from N(0, ``pose_error_deg``), one draw per searched step
  (:meth:`~sadem.envs.manipulate.ManipulateEnv.shift_object`; the push still goes where
  the observation says). The defaults are about ICP's error on the twin's fused clouds
  of the box: median 0.27 mm and 0.39 degrees, 90th percentile 0.52 mm and 1.24 degrees;
* with ``--nominal-mass`` it searches with the object's nominal mass, not the episode's
  draw (0.8-1.2 of it), which no observation shows;
* with ``--spread`` the search allows for its own error: each of the K floors' rollouts
  starts from the estimate moved once more by a draw of the same error (fixed for the
  step's search, so every candidate meets the same K starts), so an action is scored by
  how it does across the poses the object may be in, not at the one estimate.

The chosen action is played in the episode itself. The scripted strategies play the
same scenes; the script reports both, per stiffness and action type, and the paired
difference with one standard error. Each scene's candidates and pose errors are drawn
from its own seed, so any subset of scenes reproduces.
"""

import argparse
import json

import numpy as np
from tqdm import tqdm

import sadem  # noqa: F401  (registers the envs)
from sadem.agents.config import get_preset
from sadem.envs.manipulate import ManipulateEnv
from sadem.evaluation.rollout import run_episode, summarize
from sadem.policies.lookahead import SpreadSearch
from sadem.policies.scripted import ScriptedPolicy
from sadem.training.run import RunConfig, env_factory


class TwinSearch(SpreadSearch):
    """The blind lookahead searching from an estimate of the state (module docstring).

    Args:
        env: the unwrapped env the policy acts in.
        pose_error: the standard deviations of the pose estimate's horizontal offset (m,
            per axis) and yaw (rad).
        nominal_mass: search with the object's nominal mass instead of its drawn one.
        seed: the candidates' and the pose errors' generator.
        floors: quantile floors each action is rolled out on (> 0).
        candidates: actions tried besides the scripted one at each searched step.
        spread: start each floor's rollout from the estimate moved by another draw of
            ``pose_error``.
        search_steps: the steps of an episode at which to search.
    """

    def __init__(
        self,
        env: ManipulateEnv,
        pose_error: tuple[float, float] = (0.0, 0.0),
        nominal_mass: bool = False,
        seed: int = 0,
        floors: int = 4,
        candidates: int = 16,
        spread: bool = False,
        search_steps: int = 3,
    ) -> None:
        super().__init__(
            env,
            pose_error=pose_error,
            floors=floors,
            candidates=candidates,
            search_steps=search_steps,
            seed=seed,
        )
        self.nominal_mass = nominal_mass
        self._errors = np.random.default_rng([seed, 2])
        self.spread = spread

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        env = self.env
        truth = env.snapshot()
        if truth.steps >= self.search_steps:
            return np.asarray(self.base.act(obs), dtype=np.float32)
        mass = env.mass
        if self.nominal_mass:
            env.set_mass(env.nominal_mass)
        sigma_xy, sigma_yaw = self.pose_error
        env.shift_object(self._errors.normal(0.0, sigma_xy, 2), self._errors.normal(0.0, sigma_yaw))
        action = self.search_spread(obs) if self.spread else self.search(obs).action
        if self.nominal_mass:
            env.set_mass(mass)
        env.restore(truth)
        return action


def paired(a: list[dict], b: list[dict]) -> tuple[float, float]:
    """Mean and one standard error of ``a``'s success less ``b``'s, scene by scene."""
    d = np.array([x["success"] for x in a], float) - np.array([x["success"] for x in b], float)
    return float(d.mean()), float(d.std(ddof=1) / np.sqrt(len(d))) if len(d) > 1 else 0.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="single")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=2_000_000)
    parser.add_argument("--floors", type=int, default=4)
    parser.add_argument("--candidates", type=int, default=16)
    parser.add_argument("--pose-error-mm", type=float, default=0.25)
    parser.add_argument("--pose-error-deg", type=float, default=0.6)
    parser.add_argument("--nominal-mass", action="store_true")
    parser.add_argument("--spread", action="store_true")
    parser.add_argument("--search-steps", type=int, default=3)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    if args.pose_error_mm < 0 or args.pose_error_deg < 0:
        parser.error(
            f"pose errors are standard deviations (>= 0), got {args.pose_error_mm} mm, "
            f"{args.pose_error_deg} deg"
        )
    env = env_factory(RunConfig(objects=args.objects, layout="fixed"), get_preset("cpu"))()
    error = (args.pose_error_mm / 1000.0, np.radians(args.pose_error_deg))
    twin, scripted = [], []
    try:
        for seed in tqdm(range(args.seed, args.seed + args.episodes), desc="scenes"):
            policy = TwinSearch(
                env.unwrapped,
                pose_error=error,
                nominal_mass=args.nominal_mass,
                seed=seed,
                floors=args.floors,
                candidates=args.candidates,
                spread=args.spread,
                search_steps=args.search_steps,
            )
            twin.append(run_episode(env, policy, seed).record())
            scripted.append(run_episode(env, ScriptedPolicy(), seed).record())
    finally:
        env.close()
    cells = [f"success_rate{c}" for c in ("", "_rigid", "_soft", "_poke", "_flip")]
    gain, se = paired(twin, scripted)
    result = {
        "settings": vars(args),
        "twin_search": {k: summarize(twin)[k] for k in cells},
        "scripted": {k: summarize(scripted)[k] for k in cells},
        "gain": gain,
        "gain_se": se,
        "records": [r["success"] for r in twin],
    }
    if args.json:
        print(json.dumps(result))
        return
    for name in ("twin_search", "scripted"):
        r = {k: "-" if v is None else f"{v:.3f}" for k, v in result[name].items()}
        print(
            f"{name:12s} {r['success_rate']} (rigid {r['success_rate_rigid']}, soft "
            f"{r['success_rate_soft']}; poke {r['success_rate_poke']}, flip "
            f"{r['success_rate_flip']})"
        )
    print(f"gain {gain:+.3f} (one standard error {se:.3f}) over {args.episodes} scenes")


if __name__ == "__main__":
    main()
