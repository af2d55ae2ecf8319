"""What the scripted proposal costs per observation, against what an env step costs.

    python benchmarks/scripted_hint.py [--states 300] [--seed 0] [--json]

Plays the scripted strategies on single-object scenes until ``states`` observations are
collected (timing each env step on the way), then times on those same observations: the
scripted action alone (:class:`~sadem.policies.scripted.ScriptedPolicy`), the proposal as
a per-point feature (:func:`~sadem.policies.scripted.scripted_hint`, the scripted action
plus the bump and the broadcast direction), and the shipped ``low_single`` acting on them
(:class:`~sadem.policies.checkpoint.CheckpointPolicy`, in the env its checkpoint names;
it adds the proposal itself when its model reads it), once without the proposal and once
given it. Figures are medians of per-observation times in milliseconds, one torch thread.
"""

import argparse
import json
import time

import gymnasium as gym
import numpy as np
import torch
from tqdm import tqdm

import sadem  # noqa: F401  (registers the envs)
from sadem.agents.checkpoint import load_low_level, shipped_low_level
from sadem.envs.manipulate import HINT
from sadem.policies.checkpoint import checkpoint_policy
from sadem.policies.scripted import ScriptedPolicy, scripted_hint


def _collect(n_states: int, seed: int, env_kwargs: dict) -> tuple[list[dict], list[float]]:
    env = gym.make("sadem/Manipulate-v0", objects="single", **env_kwargs)
    policy = ScriptedPolicy()
    states, step_ms = [], []
    episode = 0
    with tqdm(total=n_states, desc="collecting states") as bar:
        while len(states) < n_states:
            obs, _ = env.reset(seed=seed + episode)
            episode += 1
            done = False
            while not done and len(states) < n_states:
                states.append(obs)
                bar.update(1)
                start = time.perf_counter()
                obs, _, terminated, truncated, _ = env.step(policy.act(obs))
                step_ms.append(1e3 * (time.perf_counter() - start))
                done = terminated or truncated
    env.close()
    return states, step_ms


def _median_ms(fn, states: list[dict]) -> float:
    times = []
    for obs in states:
        start = time.perf_counter()
        fn(obs)
        times.append(1e3 * (time.perf_counter() - start))
    return float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(1)

    checkpoint = load_low_level(shipped_low_level("single"))
    student = checkpoint_policy(checkpoint.model)
    states, step_ms = _collect(args.states, args.seed, checkpoint.env_kwargs())
    with_hint = [{**obs, HINT: scripted_hint(obs)} for obs in states]
    figures = {
        "states": len(states),
        "env_step_ms": float(np.median(step_ms)),
        "scripted_action_ms": _median_ms(ScriptedPolicy().act, states),
        "scripted_hint_ms": _median_ms(scripted_hint, states),
        "student_act_ms": _median_ms(student.act, states),
        "student_act_given_hint_ms": _median_ms(student.act, with_hint),
    }
    figures["hint_over_env_step"] = figures["scripted_hint_ms"] / figures["env_step_ms"]
    if args.json:
        print(json.dumps(figures, indent=2))
    else:
        for name, value in figures.items():
            shown = f"{value:.3f}" if isinstance(value, float) else str(value)
            print(f"{name:>28}: {shown}")


if __name__ == "__main__":
    main()
