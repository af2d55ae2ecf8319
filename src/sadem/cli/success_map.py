"""``sadem success-map build`` and ``sadem success-map plot``."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from sadem.cli.args import non_negative_int, positive_int, stiffness_coefficient

SYNTHETIC_POLICY = "synthetic"
"""A policy id that needs no simulator: exercises the build pipeline end to end."""


def _trial_fn(policy: str):
    """The trial function for ``policy``: ``"synthetic"``, ``"scripted"`` or a checkpoint."""
    from sadem.evaluation.trials import make_trial_fn
    from sadem.reward.success_map import synthetic_trial

    if policy == SYNTHETIC_POLICY:
        return synthetic_trial
    if policy != "scripted" and not Path(policy).exists():
        raise FileNotFoundError(
            f"--policy {policy!r} is neither 'scripted', '{SYNTHETIC_POLICY}' nor an "
            "existing checkpoint file"
        )
    return make_trial_fn(policy)


def _build(args: argparse.Namespace) -> int:
    from sadem.reward.success_map import (
        PAPER_GRID,
        SuccessMapMeta,
        build_success_map,
        map_filename,
    )

    run_trial = _trial_fn(args.policy)
    out_dir = Path(args.out_dir)
    for object_name in args.objects:
        for strategy in args.strategy:
            for k_s in args.stiffness:
                meta = SuccessMapMeta(
                    object_name=object_name,
                    strategy=strategy,
                    k_s=k_s,
                    policy=args.policy,
                    seed=args.seed,
                    trials=args.trials,
                    grid=PAPER_GRID,
                )
                path = out_dir / map_filename(meta)
                build_success_map(
                    run_trial,
                    meta,
                    path,
                    n_workers=args.workers,
                    progress=not args.no_progress,
                )
                print(path)
    return 0


def _plot(args: argparse.Namespace) -> int:
    from sadem.reward.success_map import PAPER_THETA_SLICE, SuccessMap, plot

    smap = SuccessMap.load(args.map)
    out = Path(args.out) if args.out else Path(args.map).with_suffix(".png")
    theta = PAPER_THETA_SLICE if args.theta is None else math.radians(args.theta)
    decisions = None
    if args.decisions is not None:
        meta = smap.meta
        kind = "rigid" if math.isinf(meta.k_s) else "soft"
        decisions = _decisions(Path(args.decisions), meta.object_name, meta.strategy, kind)
        print(f"{len(decisions.xy)} decisions of {meta.strategy} on {kind} {meta.object_name}")
    print(plot(smap, theta, out, decisions=decisions))
    return 0


def _decisions(path: Path, object_name: str, strategy: str, kind: str):
    """The decisions of ``sadem eval high --out FILE`` on ``object_name`` of stiffness
    ``kind`` (rigid | soft) with ``strategy``."""
    import json

    import numpy as np

    from sadem.reward.success_map import Decisions

    try:
        records = json.loads(path.read_text())["records"]
        wanted = (object_name, strategy, kind)
        chosen = [r for r in records if (r["object"], r["action_type"], r["stiffness"]) == wanted]
        xy = np.array([r["planned_pos"][:2] for r in chosen], dtype=float).reshape(-1, 2)
        yaw = np.array([r["planned_yaw"] for r in chosen], dtype=float)
        success = np.array([r["success"] for r in chosen], dtype=bool)
    except FileNotFoundError:
        raise FileNotFoundError(f"decisions file {path} does not exist") from None
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as err:
        raise ValueError(
            f"{path} is not the output of sadem eval high --out ({type(err).__name__}: {err})"
        ) from None
    return Decisions(xy, yaw, success)


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    """Add ``success-map build`` and ``success-map plot`` to the ``sadem`` command."""
    parser = subparsers.add_parser(
        "success-map", help="build and plot the success-rate maps of the high-level reward"
    )
    sub = parser.add_subparsers(dest="success_map_command", required=True)

    build = sub.add_parser(
        "build",
        help="measure success rates on the paper's target grid",
        description=(
            "Run the policy from random non-graspable initial poses to every target of the "
            "grid (x, y in [-0.2, 0.2] every 0.04 m, theta_z every pi/3) and record the "
            "success rates: one file per object x strategy x stiffness. Resumes an existing "
            "file with the same metadata."
        ),
    )
    build.add_argument(
        "--policy",
        required=True,
        help=f"checkpoint file, 'scripted', or '{SYNTHETIC_POLICY}' (no simulator)",
    )
    build.add_argument("--objects", nargs="+", required=True, help="object names")
    build.add_argument(
        "--strategy", nargs="+", choices=("poke", "flip"), required=True, help="action types"
    )
    build.add_argument(
        "--stiffness",
        nargs="+",
        type=stiffness_coefficient,
        required=True,
        help="k_s in N/m, inf for rigid",
    )
    build.add_argument("--trials", type=positive_int, default=10, help="trials per cell")
    build.add_argument("--workers", type=positive_int, default=1, help="worker processes")
    build.add_argument("--seed", type=non_negative_int, default=0, help="base seed of the trials")
    build.add_argument("--out-dir", default="success_maps", help="directory of the map files")
    build.add_argument("--no-progress", action="store_true", help="no progress bar")
    build.set_defaults(func=_build)

    plot_parser = sub.add_parser(
        "plot", help="draw Fig. 8 (a, b) for one map file, and (c, g) with --decisions"
    )
    plot_parser.add_argument("map", help="a map file written by 'success-map build'")
    plot_parser.add_argument(
        "--theta",
        type=float,
        default=None,
        help="theta_z of the slice, degrees (default: the paper's 166.9)",
    )
    plot_parser.add_argument("--out", help="PNG path (default: the map's path with .png)")
    plot_parser.add_argument(
        "--decisions",
        default=None,
        metavar="FILE",
        help="draw the decisions of this 'sadem eval high --out FILE' on the map (those of "
        "the map's object, strategy and stiffness, rigid or soft; Fig. 8 (c, g))",
    )
    plot_parser.set_defaults(func=_plot)
