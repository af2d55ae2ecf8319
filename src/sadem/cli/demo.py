"""``sadem demo``."""

from __future__ import annotations

import argparse
from pathlib import Path

from sadem.cli.args import non_negative_int, open_rerun, positive_int


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    demo = subparsers.add_parser(
        "demo",
        help="run SA-DEM on a few random scenes: table, videos, critic maps",
        description="Run the whole system on a few random scenes (press the object, decide "
        "the target pose and strategy with the high-level agent, manipulate toward it with "
        "the low-level policy), or with --low-level-only the low-level policy alone (rigid "
        "objects poked, soft ones flipped, toward Manipulate-v0's targets); print one row "
        "per episode and write a GIF per episode to the output folder.",
    )
    demo.add_argument(
        "--checkpoint",
        type=Path,
        help="a low-level checkpoint (default: the one shipped for --objects)",
    )
    demo.add_argument(
        "--scripted", action="store_true", help="use the scripted reference strategies"
    )
    demo.add_argument("--episodes", type=positive_int, default=4, help="scenes to run")
    demo.add_argument("--seed", type=non_negative_int, default=2026, help="seed of the first scene")
    demo.add_argument("--objects", default="single", help="object set or object name")
    demo.add_argument(
        "--stiffness",
        default="alternate",
        help="alternate (rigid, soft, ...) | rigid | soft",
    )
    demo.add_argument(
        "--action-type",
        default="by-stiffness",
        help="by-stiffness (rigid poked, soft flipped) | poke | flip",
    )
    demo.add_argument("--layout", default="fixed", help="fixed | random panels")
    demo.add_argument("--video-format", default="gif", help="gif | mp4 (mp4: imageio-ffmpeg)")
    demo.add_argument(
        "--high-checkpoint",
        type=Path,
        default=None,
        help="the high-level agent of the whole system (default: the shipped one)",
    )
    demo.add_argument(
        "--low-level-only",
        action="store_true",
        help="no presses and no decision: the low-level policy toward Manipulate-v0's targets "
        "(--stiffness and --action-type as given)",
    )
    demo.add_argument("--out", type=Path, default=Path("demo_out"), help="folder of the outputs")
    demo.add_argument(
        "--rerun",
        type=Path,
        default=None,
        metavar="FILE",
        help="also log every step to a Rerun recording FILE.rrd (the viz extra)",
    )
    demo.set_defaults(func=_demo)


def _demo(args: argparse.Namespace) -> int:
    from sadem.agents.checkpoint import (
        load_low_level,
        require_level,
        shipped_high_level,
        shipped_low_level,
    )
    from sadem.evaluation.demo import DemoConfig, format_rows, run_demo
    from sadem.evaluation.video import VideoConfig
    from sadem.policies.checkpoint import checkpoint_policy
    from sadem.policies.scripted import ScriptedPolicy

    sizes: dict[str, int | str] = {}
    path = args.checkpoint or shipped_low_level(args.objects)
    if args.scripted:
        policy, source = ScriptedPolicy(), "scripted reference strategies"
    elif args.checkpoint is None and not path.is_file():
        policy = ScriptedPolicy()
        source = "no trained checkpoint ships yet: showing the scripted reference strategies"
    else:
        checkpoint = load_low_level(path)
        require_level(checkpoint, "low")
        policy = checkpoint_policy(checkpoint.model)
        sizes = checkpoint.env_kwargs()
        source = f"checkpoint {path}"
    print(f"policy: {source}")
    cfg = DemoConfig(
        episodes=args.episodes,
        seed=args.seed,
        objects=args.objects,
        stiffness=args.stiffness,
        action_type=args.action_type,
        layout=args.layout,
        video=VideoConfig(format=args.video_format),
        **sizes,
    )
    high = decide = None
    if args.low_level_only and args.high_checkpoint is not None:
        raise ValueError("--low-level-only runs no high-level agent: drop --high-checkpoint")
    high_path = args.high_checkpoint
    if high_path is None and not args.low_level_only:
        high_path = shipped_high_level()
        if not high_path.is_file():
            high_path = None
            print("high level: none is shipped in this install; the low level alone")
    if high_path is not None:
        import gymnasium as gym

        from sadem.envs.decide import NormalizedDecisions

        decider = load_low_level(high_path)
        require_level(decider, "high")
        spaces = decider.model.observation_space.spaces
        decide = NormalizedDecisions(
            gym.make(
                "sadem/Decide-v0",
                objects=args.objects,
                layout=args.layout,
                n_env_points=spaces["env_points"].shape[0],
                n_grasp_points=spaces["grasp_points"].shape[0],
            )
        )
        high = checkpoint_policy(decider.model)
        print(f"high level: checkpoint {high_path}")
    recording = open_rerun(args.rerun)
    try:
        rows, no_video = run_demo(policy, args.out, cfg, high, decide, recording)
    finally:
        if recording is not None:
            recording.close()
    print(format_rows(rows))
    print(f"no video: {no_video}" if no_video else f"videos in {args.out}/")
    if recording is not None:
        print(f"recording: {recording.path}")
    return 0
