"""One-step oracle of a low-level checkpoint (see :mod:`sadem.evaluation.oracle`).

    python benchmarks/one_step_oracle.py CHECKPOINT [--objects single] [--scenes 16]
        [--seed 3000000] [--json]

Each scene costs about 3500 env steps (128 points x 27 directions), 10-20 s on one core.
"""

import argparse
import json

import torch

import sadem  # noqa: F401  (registers the envs)
from sadem.agents.checkpoint import load_low_level
from sadem.agents.config import get_preset
from sadem.evaluation.oracle import one_step_oracle, summarize
from sadem.policies.checkpoint import checkpoint_policy
from sadem.training.run import RunConfig, env_factory

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint")
    parser.add_argument("--objects", default="single")
    parser.add_argument("--scenes", type=int, default=16)
    parser.add_argument("--seed", type=int, default=3_000_000)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(1)
    checkpoint = load_low_level(args.checkpoint)
    agent = checkpoint_policy(checkpoint.model)
    space = checkpoint.model.observation_space
    # The env the checkpoint observes (e.g. its stiffness), unwrapped for snapshots; a
    # hint the model reads is added by the policy itself.
    preset = get_preset(
        checkpoint.meta.preset,
        n_object_points=space["object_points"].shape[0],
        n_env_points=space["env_points"].shape[0],
    )
    run = RunConfig(preset=preset.name, objects=args.objects, layout="fixed")
    env = env_factory(run, preset)().unwrapped
    seeds = range(args.seed, args.seed + args.scenes)
    summary = summarize(one_step_oracle(env, agent, agent.point_params, seeds, progress=True))
    env.close()
    if args.json:
        print(json.dumps(summary))
    else:
        for name, block in summary.items():
            cells = ", ".join(f"{k} {v:.3g}" for k, v in block.items())
            print(f"{name}: {cells}")
