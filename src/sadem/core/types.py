"""Names shared by every stage: action types, stiffness kinds, panel layouts, cloud labels.

One tuple per idea, so that the envs, the tasks, the success maps, the policies and the
command line all accept and print the same words.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from typing import TypeVar

import numpy as np

__all__ = [
    "ACTION_TYPES",
    "LAYOUTS",
    "PLANE",
    "STIFFNESS_KINDS",
    "STIFFNESS_MODES",
    "WALL",
    "check_choice",
    "check_unit_interval",
    "draw",
    "finite_scalar",
    "float_array",
    "replace_fields",
    "scalar_or_array",
]

ACTION_TYPES = ("poke", "flip")
"""The two manipulation strategies (Sec. III), in the order of ``obs["action_type"]``."""

STIFFNESS_KINDS = ("rigid", "soft")
"""What an object is; its stiffness coefficient ``k_s`` (N/m, ``inf`` for rigid) says how soft."""

STIFFNESS_MODES = (*STIFFNESS_KINDS, "mixed")
"""What an env draws: always rigid, always soft, or half each."""

LAYOUTS = ("fixed", "random")
"""Side-panel layouts: the nominal bin, or panels moved, shortened and turned per episode."""

PLANE, WALL = 0.0, 1.0
"""Labels of the environment cloud P^env (Sec. IV-B): floor points and panel points."""


T = TypeVar("T")


def check_choice(name: str, value: object, choices: Iterable[object]) -> None:
    """Raise ``ValueError`` naming ``value`` and the accepted ones if it is not a choice."""
    choices = tuple(choices)
    if value not in choices:
        raise ValueError(f"unknown {name} {value!r}; use one of {list(choices)}")


def draw(mode: str, choices: tuple[str, ...], rng: np.random.Generator) -> str:
    """``mode`` itself, or a uniform pick of ``choices`` when it is ``"mixed"``."""
    return choices[int(rng.integers(len(choices)))] if mode == "mixed" else mode


def float_array(name: str, value: object) -> np.ndarray:
    """``value`` as a float64 array, refusing NaN (which would silently poison a result)."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be numeric, got {value!r}") from exc
    if np.isnan(array).any():
        raise ValueError(f"{name} contains NaN: {value!r}")
    return array


def finite_scalar(name: str, value: float) -> float:
    """``value`` as a float, refusing NaN and infinities."""
    number = float(value)
    if not np.isfinite(number):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return number


def check_unit_interval(name: str, array: np.ndarray) -> None:
    if ((array < 0.0) | (array > 1.0)).any():
        bad = array[(array < 0.0) | (array > 1.0)]
        raise ValueError(f"{name} must lie in [0, 1], got {bad.ravel()[:5].tolist()}")


def scalar_or_array(array: np.ndarray) -> float | np.ndarray:
    """Plain ``float`` for all-scalar inputs, so scalar callers get a scalar back."""
    return float(array) if array.ndim == 0 else array


def replace_fields(config: T, overrides: dict[str, str]) -> T:
    """A frozen dataclass ``config`` with fields replaced from text (``{"name": "1.0"}``),
    each parsed as the type of the field's current value (bool: ``true`` / ``false``;
    tuple: comma-separated numbers).

    Raises:
        ValueError: an unknown field or a value that does not parse (both named).
    """
    fields = {f.name for f in dataclasses.fields(config)}
    values = {}
    for name, text in overrides.items():
        if name not in fields:
            raise ValueError(
                f"{type(config).__name__} has no field {name!r}; fields: {sorted(fields)}"
            )
        current = getattr(config, name)
        try:
            if isinstance(current, bool):
                if text.lower() not in ("true", "false"):
                    raise ValueError("not true or false")
                values[name] = text.lower() == "true"
            elif isinstance(current, tuple):
                values[name] = tuple(float(v) for v in text.split(","))
            else:
                values[name] = type(current)(text)
        except ValueError as exc:
            raise ValueError(
                f"{type(config).__name__}.{name}: cannot read {text!r} as "
                f"{type(current).__name__} ({exc})"
            ) from exc
    return dataclasses.replace(config, **values)
