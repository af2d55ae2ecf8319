"""Which part of the twin's observation costs the low-level agent its success.

``sadem eval low --clouds twin`` observes everything through the simulated rig (the
fused, segmented clouds, indexed through ICP); ``--clouds mesh`` (the default) samples
the meshes at the true pose. This script mixes the two, on the same seeded episodes:

* ``mesh``: object and env clouds from the meshes;
* ``twin``: both from the rig (ICP-indexed object cloud);
* ``twin-object``: the rig's object cloud (ICP-indexed), the meshes' env cloud;
* ``twin-env``: the meshes' object cloud, the rig's env cloud;
* ``twin-model``: the rig's env cloud and ICP pose, the object model's samples at that
  pose (``sadem eval low --clouds twin-model``).

    MUJOCO_GL=osmesa OMP_NUM_THREADS=1 python benchmarks/twin_gap.py \\
        --variants twin-object twin-env --episodes 30 --seed 2000000

Prints one JSON object per variant (success overall, rigid / soft). Uses the agent
shipped for the single box unless ``--checkpoint`` says otherwise.
"""

from __future__ import annotations

import argparse
import json

from sadem.agents.checkpoint import load_low_level, shipped_low_level
from sadem.agents.config import get_preset
from sadem.evaluation.rollout import evaluate
from sadem.policies.checkpoint import CheckpointPolicy
from sadem.real.source import attach_twin
from sadem.sim.perception import MeshSurfaceSource
from sadem.training.run import MANIPULATE, RunConfig, env_factory

VARIANTS = ("mesh", "twin", "twin-object", "twin-env", "twin-model")


class Mixed:
    """Object cloud from ``objects``, env cloud from ``env`` (two point-cloud sources)."""

    def __init__(self, objects, env):
        self.objects, self.env = objects, env
        self.n_object_points = objects.n_object_points
        self.n_env_points = objects.n_env_points

    def object_cloud(self, samples, pos, rot, rng):
        return self.objects.object_cloud(samples, pos, rot, rng)

    def env_cloud(self, panels, rng):
        # The tracked source starts a new track when it is asked for an env cloud.
        if hasattr(self.objects, "_fresh"):
            self.objects._fresh = True
        return self.env.env_cloud(panels, rng)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=VARIANTS)
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--seed", type=int, default=2_000_000)
    parser.add_argument("--checkpoint", default=None)
    args = parser.parse_args()

    checkpoint = load_low_level(args.checkpoint or shipped_low_level("single"))
    policy = CheckpointPolicy(checkpoint.model)
    space = checkpoint.model.observation_space
    agent = get_preset(
        checkpoint.meta.preset,
        n_object_points=space["object_points"].shape[0],
        n_env_points=space["env_points"].shape[0],
    )
    run = RunConfig(preset=agent.name, env=MANIPULATE, objects="single", layout="fixed")
    for variant in args.variants:
        env = env_factory(run, agent)()
        base = env.unwrapped
        mesh = base.source
        twin = None
        if variant != "mesh":
            observe = "model" if variant == "twin-model" else "fused"
            twin = attach_twin(env, seed=args.seed, tracked=True, observe=observe)
            if variant == "twin-object":
                base.source = Mixed(twin, mesh)
            elif variant == "twin-env":
                base.source = Mixed(mesh, twin)
        assert isinstance(mesh, MeshSurfaceSource)
        try:
            result = evaluate(policy, env, args.episodes, args.seed, progress=False)
        finally:
            if twin is not None:
                twin.close()
            env.close()
        keys = ("success_rate", "success_rate_rigid", "success_rate_soft", "upright_rate")
        print(
            json.dumps(
                {"variant": variant, "episodes": args.episodes} | {k: result[k] for k in keys}
            ),
            flush=True,
        )


if __name__ == "__main__":
    main()
