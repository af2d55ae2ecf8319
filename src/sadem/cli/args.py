"""Argument types shared by the ``sadem`` sub-commands (argparse only, no heavy imports)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path


def _int_at_least(text: str, low: int, what: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = low - 1
    if value < low:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """An integer >= 1."""
    return _int_at_least(text, 1, "a positive integer")


def non_negative_int(text: str) -> int:
    """An integer >= 0."""
    return _int_at_least(text, 0, "an integer >= 0")


def positive_float(text: str) -> float:
    """A number > 0 (``inf`` allowed)."""
    try:
        value = float(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}") from exc
    if math.isnan(value) or value <= 0.0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return value


def stiffness_coefficient(text: str) -> float:
    """A stiffness coefficient k_s in N/m: > 0, ``inf`` for rigid."""
    try:
        return positive_float(text)
    except argparse.ArgumentTypeError as exc:
        raise argparse.ArgumentTypeError(
            f"stiffness k_s must be > 0 N/m (inf for rigid), got {text!r}"
        ) from exc


def open_rerun(path: Path | None, policy: object = None) -> object:
    """The Rerun recording of ``--rerun PATH`` (None without the flag); a ValueError that
    says how to install the ``viz`` extra when ``rerun-sdk`` is missing."""
    if path is None:
        return None
    from sadem.evaluation.rerun_log import RerunLog

    try:
        return RerunLog(path, policy)
    except ImportError as exc:
        raise ValueError(str(exc)) from None
