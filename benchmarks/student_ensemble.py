"""Do several imitation students choose better together than alone? A decision-time probe.

    python benchmarks/student_ensemble.py CHECKPOINT [CHECKPOINT ...] --objects single
        [--episodes 400] [--seed 1000000] [--out FILE.json]

Each checkpoint is a per-point low-level agent of the same observation (e.g. the students
of ``sadem train imitate``, whose selection term fits softmax(lambda Q1) to the
demonstrated points). At every step the ensemble adds the students' log-selection
probabilities, log softmax(lambda Q1), over the selectable points (a product of experts:
a point wins where the students agree, not where one of them is sure), takes the argmax
point and the students' mean parameters there (renormalised for a unit direction).
Students trained from the same initial weights on other batches do not average in
weight space, so this combines their decisions instead.

The episodes are those of ``sadem eval low --objects SET --layout fixed --episodes N
--seed S`` (same scenes, same env); ``--out`` writes the same JSON with per-episode
records, for a paired comparison with any other evaluation of those scenes.
"""

import argparse
import json
from pathlib import Path

import numpy as np
import torch as th

import sadem  # noqa: F401  (registers the envs)
from sadem.agents.checkpoint import load_low_level
from sadem.agents.config import get_preset
from sadem.agents.hybrid import selection_logits
from sadem.core.io import atomic_write_text
from sadem.evaluation.rollout import evaluate
from sadem.policies.checkpoint import check_observation
from sadem.training.run import MANIPULATE, RunConfig, env_factory


class StudentEnsemble:
    """The product of several per-point agents' selection distributions."""

    def __init__(self, models: list) -> None:
        if not models:
            raise ValueError("an ensemble needs at least one checkpoint")
        kinds = {m.policy.param_kind for m in models}
        if len(kinds) != 1:
            raise ValueError(f"the students' parameters differ in kind: {sorted(kinds)}")
        self.models = models

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        check_observation(obs)
        batch = {k: np.asarray(v)[None] for k, v in obs.items()}
        log_probs, params = [], []
        with th.no_grad():
            for model in self.models:
                policy = model.policy
                tensors, _ = policy.obs_to_tensor(batch)
                cloud = policy.batch(tensors)
                p, q = policy.point_scores(cloud)
                logits = selection_logits(q, policy.softmax_lambda, cloud.mask)
                log_probs.append(th.log_softmax(logits, dim=-1)[0])
                params.append(p[0])
        index = int(th.stack(log_probs).sum(0).argmax())
        chosen = th.stack(params)[:, index].mean(0)
        if len(self.models) > 1 and self.models[0].policy.param_kind == "unit":
            chosen = chosen / chosen.norm().clamp_min(1e-8)
        return np.concatenate([[float(index)], chosen.numpy()]).astype(np.float32)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+", type=Path)
    parser.add_argument("--objects", default="single")
    parser.add_argument("--episodes", type=int, default=400)
    parser.add_argument("--seed", type=int, default=1_000_000)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    checkpoints = [load_low_level(path) for path in args.checkpoints]
    presets = {c.meta.preset for c in checkpoints}
    observed = {c.model.observation_space["object_points"].shape for c in checkpoints}
    if len(observed) != 1:
        raise SystemExit(f"the checkpoints observe different clouds: {sorted(observed)}")
    first = checkpoints[0]
    space = first.model.observation_space
    agent = get_preset(
        first.meta.preset,
        n_object_points=space["object_points"].shape[0],
        n_env_points=space["env_points"].shape[0],
    )
    if any(get_preset(p).spec != agent.spec for p in presets):
        raise SystemExit(f"the checkpoints' presets observe differently: {sorted(presets)}")
    run = RunConfig(preset=agent.name, env=MANIPULATE, objects=args.objects, layout="fixed")
    env = env_factory(run, agent)()
    try:
        result = evaluate(
            StudentEnsemble([c.model for c in checkpoints]), env, args.episodes, args.seed
        )
    finally:
        env.close()
    result.update(policy=[str(p) for p in args.checkpoints], seed=args.seed, objects=args.objects)
    if args.out is not None:
        atomic_write_text(args.out, json.dumps(result, indent=2))
    print(json.dumps({k: v for k, v in result.items() if k != "records"}))


if __name__ == "__main__":
    main()
