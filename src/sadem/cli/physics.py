"""``sadem check-physics``."""

from __future__ import annotations

import argparse
import json
import sys

from sadem.cli.args import positive_int

SOFT_MODEL_HELP = (
    "how a soft object is soft: torque (torque correction on rigid geometry) | contact "
    "(compliant finger and panel contacts) | both | flex (a deformable MuJoCo flex box, "
    "the slow reference; single-box objects only)"
)
"""Help of ``--soft-model``, shared with ``sadem bench env`` (the names are checked where
they are used, so that building the parser imports no simulator code)."""


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "check-physics",
        help="scripted poke / flip strategies on rigid and soft objects",
        description="Run the scripted reference strategies on each object of a set, rigid "
        "and soft, with the training randomization (mass, floor friction, size, k_s), and "
        "print their success rates; with several objects also a table per object.",
    )
    p.add_argument(
        "--seeds",
        type=positive_int,
        default=20,
        help="episodes per object, strategy and stiffness",
    )
    p.add_argument(
        "--objects",
        default="single",
        help="single | cuboid | cylinder | train | unseen | all, or an object name",
    )
    p.add_argument("--layout", default="fixed", help="panel layout: fixed | random")
    p.add_argument("--soft-model", default="torque", help=SOFT_MODEL_HELP)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_check_physics)


def _check_physics(args: argparse.Namespace) -> int:
    from sadem.core.provenance import version_warnings
    from sadem.evaluation.physics_check import check_physics

    for warning in version_warnings():
        print(f"sadem: note: {warning}", file=sys.stderr)
    rates = check_physics(
        args.seeds,
        progress=not args.json,
        objects=args.objects,
        layout=args.layout,
        soft_model=args.soft_model,
    )
    if args.json:
        print(json.dumps(rates))
        return 0
    print(
        f"Scripted strategies on {args.objects!r}, {args.seeds} seeds per object, strategy "
        f"and stiffness, {args.layout} layout, soft model {args.soft_model}"
    )
    print(f"{'stiffness':<10}{'poke':>8}{'flip':>8}")
    for stiffness in ("rigid", "soft"):
        row = rates[stiffness]
        print(f"{stiffness:<10}{row['poke']:>8.2f}{row['flip']:>8.2f}")
    per_object = rates.get("objects")
    if per_object:
        width = max(len("object"), *(len(name) for name in per_object)) + 2
        columns = [(s, a) for s in ("rigid", "soft") for a in ("poke", "flip")]
        print()
        print(f"{'object':<{width}}" + "".join(f"{s + ' ' + a:>12}" for s, a in columns))
        for name, row in per_object.items():
            print(f"{name:<{width}}" + "".join(f"{row[s][a]:>12.2f}" for s, a in columns))
    return 0
