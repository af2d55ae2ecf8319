"""``sadem bench env`` and ``sadem bench train``."""

from __future__ import annotations

import argparse
import json

from sadem.cli.args import positive_int
from sadem.cli.physics import SOFT_MODEL_HELP


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    bench = subparsers.add_parser("bench", help="print speed figures")
    sub = bench.add_subparsers(dest="bench_target", required=True)

    env = sub.add_parser("env", help="env steps/s, overhead over bare physics, resets/s")
    env.add_argument("--steps", type=positive_int, default=300, help="env steps per block")
    env.add_argument("--resets", type=positive_int, default=300, help="resets per block")
    env.add_argument("--repeats", type=positive_int, default=3, help="blocks; figures are medians")
    env.add_argument("--soft-model", default="contact", help=SOFT_MODEL_HELP)
    env.add_argument("--json", action="store_true", help="print one JSON object")
    env.set_defaults(func=_bench_env)

    train = sub.add_parser("train", help="training speed of the hybrid TD3 agent")
    train.add_argument("--preset", action="append", default=None, help="cpu | paper (repeatable)")
    train.add_argument("--env", default="auto", help="auto | sadem/Manipulate-v0 | synthetic")
    train.add_argument("--n-envs", type=positive_int, default=1, help="parallel envs")
    train.add_argument("--steps", type=positive_int, default=100, help="env steps timed per preset")
    train.add_argument("--json", action="store_true", help="print one JSON object")
    train.set_defaults(func=_bench_train)


def _bench_env(args: argparse.Namespace) -> int:
    from sadem.evaluation.bench import bench_env

    result = bench_env(
        n_steps=args.steps,
        n_resets=args.resets,
        repeats=args.repeats,
        soft_model=args.soft_model,
    )
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"env steps/s (primitive + observation, one core): {result['env_steps_per_s']:.0f}")
    print(
        f"step time / bare mj_step time for the same substeps: {result['overhead_vs_physics']:.2f}"
    )
    print(f"resets/s: {result['resets_per_s']:.0f}")
    return 0


def _bench_train(args: argparse.Namespace) -> int:
    from sadem.training.bench import bench_train, format_bench

    result = bench_train(
        presets=args.preset or ["cpu", "paper"],
        env=args.env,
        n_envs=args.n_envs,
        steps=args.steps,
        progress=not args.json,
    )
    print(json.dumps(result) if args.json else format_bench(result))
    return 0
