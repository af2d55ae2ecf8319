"""``sadem train low``, ``sadem train high`` and ``sadem train imitate``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from sadem.cli.args import non_negative_int, positive_float, positive_int

# Flags that set a RunConfig field: left out, a new run takes RunConfig's default and a
# resumed run keeps its saved value.
RUN_FLAGS = {
    "objects": "single | cuboid | cylinder | train | unseen | all, or an object name",
    "stiffness": "rigid | soft | mixed",
    "action_type": "poke | flip | mixed",
    "layout": "fixed | random",
}
# Agent settings of a new run (a resumed run keeps its networks and their settings).
AGENT_FLAGS = (
    "learning_rate",
    "softmax_lambda",
    "learning_starts",
    "demo_ratio",
    "bc_weight",
    "margin_weight",
    "margin",
    "bootstrap",
    "condition_actor",
    "n_step",
    "goal_relabel",
)


# What a new run of each level takes where a flag is left out (RunConfig's defaults
# otherwise).
LEVEL_DEFAULTS = {
    "low": {},
    "high": {
        "preset": "high-cpu",
        "env": "sadem/Decide-v0",
        "objects": "train",
        "layout": "fixed",
        "eval_episodes": 100,
    },
}


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    train = subparsers.add_parser("train", help="train an agent")
    sub = train.add_subparsers(dest="target", required=True)
    low = sub.add_parser(
        "low",
        help="train the low-level agent (HybridTD3)",
        description="Train a new low-level agent (--out RUN_DIR) or resume one (--resume "
        "RUN_DIR). A resumed run keeps the settings in its config.json except the flags "
        "given explicitly; SIGINT / SIGTERM stop it with a checkpoint.",
    )
    low.add_argument(
        "--preset",
        default=None,
        help="cpu | cpu-object | cpu-object-stiffness | cpu-object-stiffness-hint | mid-object | "
        "mid-object-stiffness | paper (new runs; default cpu)",
    )
    _run_flags(low)
    low.set_defaults(func=_train, level="low")
    high = sub.add_parser(
        "high",
        help="train the high-level agent (MI-EF on HybridTD3, sadem/Decide-v0)",
        description="Train a new high-level agent or resume one, as train low does. "
        "Defaults: preset high-cpu, the training set, fixed panels; --ablation trains one of "
        "the paper's ablations. Evaluations score the map-predicted success of the "
        "decisions (Eq. 5).",
    )
    high.add_argument(
        "--preset", default=None, help="high-cpu | high-cpu-object (new runs; default high-cpu)"
    )
    high.add_argument(
        "--ablation",
        default=None,
        choices=("no-stiffness", "no-memory", "discrete-reward"),
        help="without the tactile branch, with a single press, or with Eq. 5's discrete "
        "variant (new runs only)",
    )
    _run_flags(high)
    high.set_defaults(func=_train, level="high")
    imitate = sub.add_parser(
        "imitate",
        help="train the low-level agent on demonstrations alone (no env steps)",
        description="Behaviour cloning of the actor and the selection softmax's likelihood "
        "of the demonstrated points on the critics (DAgger's supervised step), on pooled "
        "demonstration files; writes a run directory whose checkpoint sadem eval low, "
        "sadem demos build --student and sadem train low --init-from take.",
    )
    imitate.add_argument("--out", type=Path, required=True, help="run directory (new)")
    imitate.add_argument(
        "--demos", type=Path, nargs="+", required=True, metavar="FILE", help="pooled files"
    )
    imitate.add_argument(
        "--preset", default="cpu-object-stiffness", help="a per-point low-level preset"
    )
    for name, text in RUN_FLAGS.items():
        imitate.add_argument(f"--{name.replace('_', '-')}", default=None, help=text)
    imitate.add_argument(
        "--init-from", type=Path, default=None, metavar="CHECKPOINT", help="start networks"
    )
    imitate.add_argument("--updates", type=positive_int, default=30_000)
    imitate.add_argument("--batch-size", type=positive_int, default=64)
    imitate.add_argument("--learning-rate", type=positive_float, default=3e-4)
    imitate.add_argument(
        "--selection-weight",
        type=float,
        default=1.0,
        help="weight of the critics' selection term against behaviour cloning",
    )
    imitate.add_argument(
        "--eval-every", type=positive_int, default=5_000, help="updates between agreement checks"
    )
    imitate.add_argument(
        "--correction-share",
        type=float,
        default=0.0,
        help="share of every batch drawn from the transitions whose demonstrated action is "
        "not the scripted strategies' (default 0: every transition alike)",
    )
    imitate.add_argument("--seed", type=non_negative_int, default=0)
    imitate.add_argument("--no-progress", action="store_true", help="no progress bar")
    imitate.set_defaults(func=_imitate)


def _run_flags(low: argparse.ArgumentParser) -> None:
    for name, text in RUN_FLAGS.items():
        low.add_argument(f"--{name.replace('_', '-')}", default=None, help=text)
    low.add_argument("--total-steps", type=positive_int, default=None, help="env step budget")
    low.add_argument("--seed", type=non_negative_int, default=None, help="seed (new runs: 0)")
    low.add_argument("--n-envs", type=positive_int, default=None, help="parallel envs")
    low.add_argument("--checkpoint-every", type=positive_int, default=None, help="env steps")
    low.add_argument(
        "--eval-every", type=non_negative_int, default=None, help="env steps (0: no evaluation)"
    )
    low.add_argument(
        "--eval-episodes", type=non_negative_int, default=None, help="validation scenes"
    )
    low.add_argument("--out", type=Path, default=None, help="run directory (new run)")
    low.add_argument(
        "--resume", type=Path, default=None, metavar="RUN_DIR", help="continue this run"
    )
    low.add_argument(
        "--learning-rate",
        type=positive_float,
        default=None,
        help="override the preset's learning rate (new runs only; saved in config.json)",
    )
    low.add_argument(
        "--softmax-lambda",
        type=positive_float,
        default=None,
        help="override lambda of the point-selection softmax(lambda q) (new runs only)",
    )
    low.add_argument(
        "--critic-updates-per-step",
        type=positive_float,
        default=None,
        help="gradient updates of the critics per env step (Table 1: 2); the actor follows "
        "at a quarter of it, as in Table 1. New runs and resumed ones (from the next step "
        "on, recorded under 'changes' in config.json)",
    )
    low.add_argument(
        "--learning-starts",
        type=positive_int,
        default=None,
        help="override the preset's uniform-random warm-up steps before the first update "
        "(Table 1: 10000; new runs only)",
    )
    low.add_argument(
        "--init-from",
        type=Path,
        default=None,
        metavar="CHECKPOINT",
        help="start the networks from this checkpoint (same preset), e.g. the single-object "
        "agent for the cuboid set; new runs only, recorded in config.json",
    )
    low.add_argument(
        "--demos",
        default=None,
        nargs="+",
        metavar="FILE",
        help="demonstrations (sadem demos build) sampled with the online data; several "
        "files are pooled",
    )
    low.add_argument(
        "--search-data",
        action="store_const",
        const=True,
        default=None,
        help="start the replay buffer with the --demos file's search transitions (a "
        "lookahead build with --keep-search; new runs)",
    )
    low.add_argument(
        "--demo-ratio",
        type=float,
        default=None,
        help="share of each batch drawn from the demonstrations (RLPD: 0.5; new runs only)",
    )
    low.add_argument(
        "--bc-weight",
        type=float,
        default=None,
        help="weight of the actor's behaviour-cloning term on demonstrations (new runs only)",
    )
    low.add_argument(
        "--margin-weight",
        type=float,
        default=None,
        help="weight of DQfD's large-margin term on the critics for demonstrations: the "
        "demonstrated point must score --margin above the points farther than 1 cm "
        "(new runs only)",
    )
    low.add_argument(
        "--margin",
        type=float,
        default=None,
        help="that margin in Q's units (metres of distance; default 0.05; new runs only)",
    )
    low.add_argument(
        "--bootstrap",
        default=None,
        choices=("softmax", "greedy"),
        help="next-state value of Eq. 4's target: the softmax expectation (the paper's) or "
        "the best point's (new runs only)",
    )
    low.add_argument(
        "--n-step",
        type=positive_int,
        default=None,
        help="length of the return windows of the critic's target (default 1, the "
        "paper's; new runs only)",
    )
    low.add_argument(
        "--goal-relabel",
        type=float,
        default=None,
        metavar="RATIO",
        help="fraction of the online transitions of each batch relabelled with a later "
        "upright state of their episode as the goal (hindsight replay; default 0, the "
        "paper's; new runs only)",
    )
    low.add_argument(
        "--condition-actor",
        action="store_const",
        const=True,
        default=None,
        help="feed the conditions (action type, and the softness where the preset observes "
        "it) to the actor as well as the critic (new runs only)",
    )
    low.add_argument(
        "--adhesive",
        action="store_const",
        const=True,
        default=None,
        help="the successive-adhesive baseline: no return between steps (new runs)",
    )
    low.add_argument("--env", default=None, help=argparse.SUPPRESS)
    low.add_argument("--no-progress", action="store_true", help="no progress bar")


def _train(args: argparse.Namespace) -> int:
    from sadem.agents.config import get_preset
    from sadem.training.loop import train
    from sadem.training.run import RunConfig

    if args.demos is not None:
        args.demos = [str(p) for p in args.demos]
        if len(args.demos) == 1:
            args.demos = args.demos[0]
    given = {
        name: getattr(args, name)
        for name in RunConfig.field_names()
        if getattr(args, name, None) is not None
    }
    agent_given = {k: getattr(args, k) for k in AGENT_FLAGS if getattr(args, k) is not None}
    if args.resume is not None:
        if args.out is not None:
            raise ValueError("give --out RUN_DIR for a new run or --resume RUN_DIR, not both")
        if args.init_from is not None:
            raise ValueError("--init-from applies to new runs; a resumed run keeps its networks")
        if not args.resume.is_dir():
            raise FileNotFoundError(f"run directory {args.resume} does not exist")
        for flag in agent_given:
            raise ValueError(
                f"--{flag.replace('_', '-')} applies to new runs; a resumed run keeps its "
                "config.json"
            )
        run_dir, resume, agent, run = args.resume, True, None, None
    else:
        if args.out is None:
            raise ValueError("give --out RUN_DIR for a new run, or --resume RUN_DIR")
        run_dir, resume = args.out, False
        run = RunConfig(**{**LEVEL_DEFAULTS[args.level], **given})
        agent = get_preset(run.preset, **agent_given) if agent_given else None
        given = {}
    train(
        run,
        run_dir,
        agent=agent,
        resume=resume,
        progress=not args.no_progress,
        critic_updates_per_step=args.critic_updates_per_step,
        init_from=args.init_from,
        overrides=given,
    )
    print(f"run saved in {run_dir}")
    return 0


def _imitate(args: argparse.Namespace) -> int:
    from sadem.training.imitation import ImitationConfig, imitate
    from sadem.training.run import RunConfig

    scene = {k: getattr(args, k) for k in RUN_FLAGS if getattr(args, k) is not None}
    run = RunConfig(
        preset=args.preset,
        demos=[str(p) for p in args.demos],
        seed=args.seed,
        eval_every=0,
        **{"layout": "fixed", **scene},
    )
    config = ImitationConfig(
        updates=args.updates,
        batch_size=args.batch_size,
        learning_rate=args.learning_rate,
        selection_weight=args.selection_weight,
        eval_every=args.eval_every,
        seed=args.seed,
        correction_share=args.correction_share,
    )
    imitate(run, args.out, config, init_from=args.init_from, progress=not args.no_progress)
    record = json.loads((args.out / "imitation.jsonl").read_text().splitlines()[-1])
    print(
        f"imitation saved in {args.out}: on the held-out transitions the greedy point lies "
        f"within 1 cm of the demonstrated one in {record['point_within_1cm']:.0%}, the "
        f"direction's cosine {record['direction_cos']:.3f}"
    )
    return 0
