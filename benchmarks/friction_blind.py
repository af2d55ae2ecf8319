"""Without the floor friction, is there a better first action than the scripted one?

    python benchmarks/friction_blind.py [--objects single] [--scenes 200] [--seed 1000000]
        [--candidates 23] [--frictions 8] [--json]

In each seeded scene (the env of ``sadem eval low --baseline scripted --objects SET
--layout fixed``) the scripted action and ``candidates`` others (the lookahead's
proposals: half local to the scripted action, half global) are each followed by the
scripted strategies to the episode's end, on each of ``frictions`` floors at the
quantile midpoints of the training randomization's floor friction, which replace the
scene's own draw (the observation does not show it). The floors are split into two
halves (alternate quantiles); an action is chosen on one half by how many of its
rollouts succeed (the scripted one where tied) and scored on the other, and the other
way round, so that the luck of the choice does not count. Per stiffness and action
type it reports:

* ``scripted``: the scripted first action's success over the floors (the reference);
* ``blind``: the chosen first action's success on the floors it was not chosen on: what
  a rule that sees everything the observation shows, but not the friction, gains over
  the reference with its first action alone, among these candidates;
* ``knowing``: the share of floors on which some candidate succeeds: what a search that
  knows the friction (the lookahead) buys with its first action.

``blind`` is an upper bound for a memoryless student of the first step (it picks among
the candidates with the simulator's help) and a lower bound for the rule that searches
more candidates; ``knowing - blind`` is what the hidden friction costs.
"""

import argparse
import json

import numpy as np
from tqdm import tqdm

import sadem  # noqa: F401  (registers the envs)
from sadem.agents.config import get_preset
from sadem.envs.episode import Randomization
from sadem.policies.lookahead import LookaheadPolicy
from sadem.policies.scripted import ScriptedPolicy
from sadem.training.run import RunConfig, env_factory


def cross_fit(success: np.ndarray) -> float:
    """``success[action, floor]`` (action 0 the scripted one): the success, on the other
    half of the floors, of the action that succeeds most often on one half, both ways."""
    halves = (np.arange(success.shape[1]) % 2 == 0, np.arange(success.shape[1]) % 2 == 1)
    scores = []
    for chosen_on, scored_on in (halves, halves[::-1]):
        best = int(np.argmax(success[:, chosen_on].sum(1)))  # first maximum: scripted wins ties
        scores.append(success[best, scored_on].mean())
    return float(np.mean(scores))


def scene_row(env, seed: int, proposer: LookaheadPolicy, mus: np.ndarray) -> dict:
    obs, info = env.reset(seed=seed)
    snapshot = env.snapshot()
    scripted = np.asarray(ScriptedPolicy().act(obs), np.float32)
    actions = [scripted, *proposer.propose(obs, scripted)]
    success = np.array(
        [[proposer.rollout(snapshot, obs, a, floor=mu)[0].success for mu in mus] for a in actions]
    )
    return {
        "seed": seed,
        "stiffness": info["stiffness"],
        "action_type": info["action_type"],
        "scripted": float(success[0].mean()),
        "blind": cross_fit(success),
        "knowing": float(success.any(0).mean()),
    }


def summarize(rows: list[dict]) -> dict:
    """Means of the three rates (and ``blind - scripted`` with one standard error) over
    all scenes and per stiffness x action type."""
    groups = {"all": rows}
    for stiffness in ("rigid", "soft"):
        for kind in ("poke", "flip"):
            key = f"{stiffness}_{kind}"
            groups[key] = [
                r for r in rows if (r["stiffness"], r["action_type"]) == (stiffness, kind)
            ]
    out = {}
    for name, group in groups.items():
        if not group:
            continue
        gain = np.array([r["blind"] - r["scripted"] for r in group])
        out[name] = {
            "scenes": len(group),
            **{k: float(np.mean([r[k] for r in group])) for k in ("scripted", "blind", "knowing")},
            "gain": float(gain.mean()),
            "gain_se": float(gain.std(ddof=1) / np.sqrt(len(gain))) if len(gain) > 1 else None,
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="single")
    parser.add_argument("--scenes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=1_000_000)
    parser.add_argument("--candidates", type=int, default=23)
    parser.add_argument("--frictions", type=int, default=8)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    if args.frictions < 2 or args.frictions % 2:
        parser.error(f"--frictions must be even and >= 2, got {args.frictions}")
    env = env_factory(RunConfig(objects=args.objects, layout="fixed"), get_preset("cpu"))()
    base = env.unwrapped
    proposer = LookaheadPolicy(base, candidates=args.candidates, seed=args.seed)
    mus = Randomization().floor_quantiles(args.frictions)
    try:
        seeds = range(args.seed, args.seed + args.scenes)
        rows = [scene_row(base, s, proposer, mus) for s in tqdm(seeds, desc="scenes")]
    finally:
        env.close()
    summary = summarize(rows)
    if args.json:
        print(json.dumps({"summary": summary, "scenes": rows}))
        return
    print(f"{args.scenes} scenes, {args.candidates + 1} first actions x {args.frictions} floors")
    for name, s in summary.items():
        print(
            f"  {name:10s} ({s['scenes']:3d}): scripted {s['scripted']:.3f}, blind "
            f"{s['blind']:.3f} ({s['gain']:+.3f} +- {s['gain_se'] or 0:.3f}), "
            f"knowing {s['knowing']:.3f}"
        )


if __name__ == "__main__":
    main()
