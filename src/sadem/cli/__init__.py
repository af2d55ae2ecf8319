"""The ``sadem`` command: argument parsing only.

One module per verb (``objects``, ``physics``, ``train``, ``eval``, ``demo``, ``demos``,
``success_map``, ``plot``, ``report``, ``real``, ``bench``), each with
``add_commands(subparsers)``; a command's handler imports what it runs, so ``sadem
--help`` loads no simulator or network code. Nothing in the package imports
``sadem.cli``.

Every command runs torch on ``--torch-threads`` intra-op threads (default: the
environment's ``OMP_NUM_THREADS``, else 1, not torch's one per core): a network's float
sums depend on the thread count and an episode amplifies such differences, so a figure
measured on one machine reproduces on another only at the same count.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys
from collections.abc import Iterator

import sadem
from sadem.cli.args import positive_int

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
    parser.add_argument(
        "--torch-threads",
        type=positive_int,
        help="torch's intra-op threads, in worker processes too (default: "
        "$OMP_NUM_THREADS, else 1); the documented figures were measured with 1",
    )
    subparsers = parser.add_subparsers(dest="command", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).add_commands(subparsers)
    return parser


def default_torch_threads() -> int:
    """``$OMP_NUM_THREADS`` where it is a positive integer, else 1."""
    text = os.environ.get("OMP_NUM_THREADS", "")
    return int(text) if text.isdigit() and int(text) > 0 else 1


@contextlib.contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Run torch on ``n`` intra-op threads inside the block. Before torch is imported
    (a ``sadem`` process) the environment sets it, for worker processes too, at no import
    cost; once it is (``main`` called from Python) the thread count is set and restored."""
    if "torch" not in sys.modules:
        os.environ["OMP_NUM_THREADS"] = str(n)
        yield
        return
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with torch_threads(args.torch_threads or default_torch_threads()):
            return int(args.func(args) or 0)
    except (ValueError, OSError) as exc:  # bad input, missing files, no OpenGL
        print(f"sadem: error: {exc}", file=sys.stderr)
        return 2
