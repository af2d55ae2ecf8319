"""The ``sadem`` command: argument parsing only.

One module per verb (``objects``, ``physics``, ``train``, ``eval``, ``demo``, ``demos``,
``success_map``, ``plot``, ``report``, ``real``, ``bench``), each with
``add_commands(subparsers)``; a command's handler imports what it runs, so ``sadem
--help`` loads no simulator or network code. Nothing in the package imports
``sadem.cli``.
"""

from __future__ import annotations

import argparse
import importlib
import sys

import sadem

COMMAND_MODULES = (
    "sadem.cli.objects",
    "sadem.cli.physics",
    "sadem.cli.train",
    "sadem.cli.eval",
    "sadem.cli.demo",
    "sadem.cli.demos",
    "sadem.cli.success_map",
    "sadem.cli.plot",
    "sadem.cli.report",
    "sadem.cli.real",
    "sadem.cli.bench",
)


class _Help(argparse.ArgumentDefaultsHelpFormatter):
    """Shows an option's default unless there is none to show (``None``, a flag)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default is None or action.default is False or action.help is None:
            return action.help
        return super()._get_help_string(action)


class _Parser(argparse.ArgumentParser):
    """Every ``sadem`` parser shows the defaults of its options in its help."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", _Help)
        super().__init__(*args, **kwargs)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="sadem",
        description="SA-DEM: stiffness-aware dual-stage RL for extrinsic dexterity.",
    )
    parser.add_argument("--version", action="version", version=f"sadem {sadem.__version__}")
    subparsers = parser.add_subparsers(dest="command", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).add_commands(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, OSError) as exc:  # bad input, missing files, no OpenGL
        print(f"sadem: error: {exc}", file=sys.stderr)
        return 2
