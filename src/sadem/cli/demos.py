"""``sadem demos build``."""

from __future__ import annotations

import argparse
from pathlib import Path

from sadem.cli.args import non_negative_int, positive_int


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    demos = subparsers.add_parser("demos", help="demonstrations for the replay buffer")
    sub = demos.add_subparsers(dest="demos_command", required=True)
    build = sub.add_parser(
        "build",
        help="record a demonstrator's episodes that reach their target",
        description="Play a demonstrator on seeded scenes and keep the episodes that reach "
        "their target (whole episodes: a flip's setup pushes included): the scripted "
        "strategies, or the scripted strategies improved by simulated rollouts "
        "(lookahead); or a trained agent's episodes with the lookahead's corrections at "
        "the states it reaches (corrections, DAgger's labelling; --student); or, for the "
        "high level, Decide-v0 decisions of the decision search "
        "(search; every one kept; --n-object-points sizes the grasp cloud). Resumable: "
        "rerunning the same command continues the file.",
    )
    build.add_argument("--out", type=Path, required=True, help="demonstration file (.npz)")
    build.add_argument("--objects", default="single", help="object set or object name")
    build.add_argument("--stiffness", default="mixed", help="rigid | soft | mixed")
    build.add_argument("--action-type", default="mixed", help="poke | flip | mixed")
    build.add_argument("--layout", default="fixed", help="fixed | random")
    build.add_argument("--episodes", type=positive_int, default=1000, help="episodes to play")
    build.add_argument("--n-object-points", type=positive_int, default=128, help="cloud size")
    build.add_argument("--n-env-points", type=positive_int, default=128, help="cloud size")
    build.add_argument("--seed", type=non_negative_int, default=None, help="first scene's seed")
    build.add_argument(
        "--policy",
        choices=("scripted", "lookahead", "corrections", "search"),
        default="scripted",
        help="the demonstrator",
    )
    build.add_argument(
        "--candidates",
        type=non_negative_int,
        default=16,
        help="lookahead, corrections: actions drawn besides the scripted one (and the "
        "student's) at each searched step",
    )
    build.add_argument(
        "--search-steps",
        type=non_negative_int,
        default=3,
        help="lookahead, corrections: the first steps of an episode at which it searches",
    )
    build.add_argument(
        "--student",
        type=Path,
        default=None,
        metavar="CHECKPOINT",
        help="corrections: the low-level checkpoint that plays the episodes",
    )
    build.add_argument(
        "--exhaustive",
        action="store_true",
        help="lookahead, corrections: try every candidate and keep the best rollout (a "
        "success in the fewest steps), not the first that succeeds",
    )
    build.add_argument(
        "--robust",
        type=int,
        default=1,
        metavar="K",
        help="lookahead, corrections: roll every action out K times, K - 1 of them with "
        "each push turned by up to half a degree, and ask all K to succeed (default 1: the "
        "exact rollout only)",
    )
    build.add_argument(
        "--floors",
        type=non_negative_int,
        default=0,
        metavar="K",
        help="lookahead, corrections: roll every action out on K floors standing for the "
        "friction's draw, blind to the episode's own (hidden from the observation), and "
        "ask all K to succeed (default 0: the episode's floor)",
    )
    build.add_argument(
        "--keep-search",
        action="store_true",
        help="lookahead: also keep the first step of every rollout of its search (the "
        "online data of sadem train low --search-data)",
    )
    build.add_argument(
        "--adhesive",
        action="store_true",
        help="record in the successive-adhesive env (no return between steps), for "
        "sadem train low --adhesive",
    )
    build.add_argument(
        "--observe-stiffness",
        action="store_true",
        help="record the object's softness in the observations, for agents that observe "
        "it (preset cpu-object-stiffness)",
    )
    build.add_argument(
        "--keep", choices=("success", "all"), default="success", help="which episodes to keep"
    )
    build.add_argument("--no-progress", action="store_true", help="no progress bar")
    build.set_defaults(func=_build)


def _build(args: argparse.Namespace) -> int:
    from sadem.training.demonstrations import SEED_BASE, DemonstrationConfig, build_demonstrations

    config = DemonstrationConfig(
        objects=args.objects,
        stiffness=args.stiffness,
        action_type=args.action_type,
        layout=args.layout,
        n_object_points=args.n_object_points,
        n_env_points=args.n_env_points,
        episodes=args.episodes,
        seed=SEED_BASE if args.seed is None else args.seed,
        policy=args.policy,
        candidates=args.candidates,
        search_steps=args.search_steps,
        keep=args.keep,
        keep_search=args.keep_search,
        exhaustive=args.exhaustive,
        robust=args.robust,
        floors=args.floors,
        adhesive=args.adhesive,
        observe_stiffness=args.observe_stiffness,
        student=None if args.student is None else str(args.student),
    )
    demos = build_demonstrations(args.out, config, progress=not args.no_progress)
    print(
        f"{args.out}: {demos.episodes_kept} "
        f"{'corrected segments' if args.policy == 'corrections' else 'episodes'} kept of "
        f"{demos.episodes_played} episodes, "
        f"{len(demos)} transitions"
        + (f", {len(demos.search)} search transitions" if args.keep_search else "")
    )
    return 0
