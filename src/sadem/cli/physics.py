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
    p.add_argument("--soft-model", default="contact", help=SOFT_MODEL_HELP)
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="scene.NAME=VALUE",
        help="override a constant of the scene (scene.finger_friction=1.0) or of the push "
        "primitive (primitive.relative_strides=true); repeatable",
    )
    p.add_argument(
        "--k-range",
        nargs=2,
        type=float,
        metavar=("LOW", "HIGH"),
        help="soft objects' k_s range in N/m (log-uniform; default: the nominal)",
    )
    p.add_argument("--forces", action="store_true", help="also the median peak force per cell")
    p.add_argument(
        "--bands", type=int, default=0, help="also the soft rates in this many k_s bands"
    )
    p.add_argument(
        "--chaos",
        action="store_true",
        help="also the share of episodes whose outcome changes when every push turns by "
        "+-0.5 degrees (three times the episodes)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_check_physics)


def parse_overrides(items: list[str]) -> dict[str, dict[str, str]]:
    """``["scene.a=1", "primitive.b=x"]`` as ``{"scene": {"a": "1"}, "primitive": {...}}``.

    Raises:
        ValueError: an item not of the form ``scene.NAME=VALUE`` / ``primitive.NAME=VALUE``.
    """
    out: dict[str, dict[str, str]] = {"scene": {}, "primitive": {}}
    for item in items:
        key, sep, value = item.partition("=")
        group, dot, name = key.partition(".")
        if not sep or not dot or group not in out or not name:
            raise ValueError(f"--set takes scene.NAME=VALUE or primitive.NAME=VALUE, got {item!r}")
        out[group][name] = value
    return out


def _check_physics(args: argparse.Namespace) -> int:
    from sadem.core.provenance import version_warnings
    from sadem.evaluation.physics_check import check_physics

    for warning in version_warnings():
        print(f"sadem: note: {warning}", file=sys.stderr)
    from sadem.core.types import replace_fields
    from sadem.sim.primitive import PrimitiveConfig
    from sadem.sim.scene import SceneConfig

    extra: dict = {}
    overrides = parse_overrides(args.overrides)
    if overrides["scene"]:
        scene = SceneConfig(soft_model=args.soft_model)
        extra["scene"] = replace_fields(scene, overrides["scene"])
    if overrides["primitive"]:
        extra["primitive"] = replace_fields(PrimitiveConfig(), overrides["primitive"])
    if args.k_range is not None:
        extra["k_range"] = tuple(args.k_range)
    for flag in ("forces", "bands", "chaos"):
        if getattr(args, flag):
            extra[flag] = getattr(args, flag)
    rates = check_physics(
        args.seeds,
        progress=not args.json,
        objects=args.objects,
        layout=args.layout,
        soft_model=args.soft_model,
        **extra,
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
    if "peak_force" in rates:
        print()
        print(f"{'peak force (N)':<16}{'poke':>8}{'flip':>8}")
        for stiffness in ("rigid", "soft"):
            row = rates["peak_force"][stiffness]
            print(f"{stiffness:<16}{row['poke']:>8.1f}{row['flip']:>8.1f}")
    if "bands" in rates:
        print()
        print(f"{'soft k_s (N/m)':<16}{'poke':>8}{'flip':>8}{'episodes':>10}")
        for band in rates["bands"]:
            cells = "".join(
                f"{'-' if band[a] is None else format(band[a], '.2f'):>8}" for a in ("poke", "flip")
            )
            label = f"{band['k_low']:.0f}-{band['k_high']:.0f}"
            print(f"{label:<16}{cells}{band['episodes']['poke']:>10}")
    if "chaos" in rates:
        print(f"\nchaos (outcome changes at +-0.5 deg): {rates['chaos']:.2f}")
    per_object = rates.get("objects")
    if per_object:
        width = max(len("object"), *(len(name) for name in per_object)) + 2
        columns = [(s, a) for s in ("rigid", "soft") for a in ("poke", "flip")]
        print()
        print(f"{'object':<{width}}" + "".join(f"{s + ' ' + a:>12}" for s, a in columns))
        for name, row in per_object.items():
            print(f"{name:<{width}}" + "".join(f"{row[s][a]:>12.2f}" for s, a in columns))
    return 0
