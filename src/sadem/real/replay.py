"""Recorded real episodes run again offline: no robot, no cameras.

A run's episode folder keeps its tape (:mod:`sadem.real.tape`: each capture's
per-camera clouds, the presses' measurements, the motions' reports, the TCP positions
planned from, the twin's true poses) and the run's settings in ``replay.npz``.
:func:`replay_episode` runs :func:`~sadem.real.run.run_episode` again on a
:class:`ReplayCell` that plays the tape back: perception, ICP, the planner, the probe's
fit and the policies run on the recorded data and write the same records to another
folder, and :func:`compare` says whether they match the run's (on the same code and
checkpoints they do, the timings aside) or where they first differ.
"""

from __future__ import annotations

import json
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sadem.core.io import written_files
from sadem.policies.base import Policy
from sadem.real.high import HighLevel
from sadem.real.robot import BaseFrame
from sadem.real.run import EpisodeRecord, OperatorStop, PushHook, RunConfig, run_episode
from sadem.real.tape import TAPE_FILE, Tape
from sadem.real.ur5e import ToolConfig
from sadem.sim.objects import get_object
from sadem.sim.scene import Panel, SceneConfig

__all__ = [
    "TIMINGS",
    "Comparison",
    "ReplayCell",
    "compare",
    "config_from_dict",
    "episode_folders",
    "load_episode",
    "replay_episode",
]

TIMINGS = ("seconds", "seconds_per_step")
"""Record fields that a replay measures anew (its own wall-clock time)."""


def config_from_dict(cls: type, data: Mapping[str, Any]) -> Any:
    """The frozen dataclass ``cls`` of ``data`` (``dataclasses.asdict`` of one, read back
    from JSON): nested configs rebuilt, lists as tuples.

    Raises:
        ValueError: ``data`` has a field ``cls`` does not (named).
    """
    hints = typing.get_type_hints(cls)
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"{cls.__name__} has no field {', '.join(unknown)}")
    kwargs = {}
    for name, value in data.items():
        hint = hints.get(name)
        if isinstance(hint, type) and is_dataclass(hint) and isinstance(value, Mapping):
            value = config_from_dict(hint, value)
        elif isinstance(value, list):
            value = tuple(value)
        kwargs[name] = value
    return cls(**kwargs)


class _NoRig:
    """A replay's cameras: there are none, the tape has the captures."""

    calibration = None

    def capture(self) -> list:
        raise RuntimeError("a replay has no cameras: every capture comes from the tape")

    def close(self) -> None:
        pass


class _NoRobot:
    """A replay's arm: it stands at ``home_position``; its motions and measurements come
    from the tape, its commands go nowhere."""

    def __init__(self, home_position: np.ndarray) -> None:
        self.home_position = home_position

    def _none(self, *args: Any, **kwargs: Any) -> Any:
        raise RuntimeError("a replay has no robot: every measurement comes from the tape")

    tcp_position = tcp_force = follow = move_to = _none

    def home(self) -> None:
        pass

    def stop(self) -> None:
        pass


class ReplayCell:
    """The cell of a recorded episode (:class:`~sadem.real.run.Cell`): the recorded
    geometry (``settings["cell"]``), no cameras and no arm; staging does nothing (the
    object lies where the recorded captures show it)."""

    def __init__(self, settings: Mapping[str, Any]) -> None:
        cell = settings["cell"]
        self.panels = tuple(config_from_dict(Panel, p) for p in cell["panels"])
        self.base = config_from_dict(BaseFrame, cell["base"])
        self.tool = config_from_dict(ToolConfig, cell["tool"])
        self.scene_cfg = (
            config_from_dict(SceneConfig, cell["scene"]) if cell["scene"] is not None else None
        )
        self.rig = _NoRig()
        self.robot = _NoRobot(np.asarray(cell["home"], dtype=float))
        self.kind = str(cell["kind"])

    def stage(self, rng: np.random.Generator, stiffness: str) -> None:
        pass

    def truth(self) -> None:
        raise RuntimeError("a replay knows the true pose only from the tape")

    def press_compression(self, force: float) -> float:
        return 0.0

    def close(self) -> None:
        pass


def episode_folders(path: str | Path) -> list[Path]:
    """The episode folders under ``path``: ``path`` itself when it is one (it has
    ``replay.npz`` or ``episode.json``), else its ``episode_NNNN/`` folders.

    Raises:
        FileNotFoundError: no folder at ``path``.
        ValueError: ``path`` is neither (the message names it).
    """
    path = Path(path)
    if not path.is_dir():
        raise FileNotFoundError(f"no run folder at {path}")
    if (path / TAPE_FILE).is_file() or (path / "episode.json").is_file():
        return [path]
    found = [p for p in written_files(path, "episode_*") if p.is_dir()]
    if not found:
        raise ValueError(
            f"{path} is not a sadem real run: it has no episode_NNNN/ folders and is not "
            f"one (no {TAPE_FILE}, no episode.json)"
        )
    return found


def load_episode(folder: Path) -> tuple[Tape, dict[str, Any]]:
    """The tape and settings of a recorded episode folder.

    Raises:
        ValueError: the folder has no replay data (written before runs recorded it), or
            a damaged one; the message names the file.
    """
    path = folder / TAPE_FILE
    if not path.is_file():
        raise ValueError(
            f"{folder} has no {TAPE_FILE}: a sadem real run that recorded no replay data "
            "wrote it (run the episode again with this version to replay it)"
        )
    return Tape.load(path)


def replay_episode(
    folder: Path,
    out: Path,
    low: Policy,
    high: HighLevel | None = None,
    log: Callable[[str], None] = lambda line: None,
    source: str | None = None,
    on_push: PushHook | None = None,
) -> EpisodeRecord:
    """Run the episode recorded in ``folder`` again on its tape and write its records
    under ``out`` (``out/episode_NNNN/``, the recorded episode's number); ``source``:
    where ``low`` came from (default: the policy the run recorded); ``on_push``: as
    :func:`~sadem.real.run.run_episode`'s. A recording that the operator stopped replays
    to the same stop."""
    tape, settings = load_episode(folder)
    cfg = config_from_dict(RunConfig, settings["config"])
    extra = {"policy": source if source is not None else settings.get("policy")}
    extra["replay_of"] = str(folder)
    try:
        return run_episode(
            ReplayCell(settings),
            get_object(settings["object"]),
            low,
            int(settings["episode"]),
            np.random.default_rng(0),
            out,
            stiffness=settings["stiffness"],
            clouds=settings["clouds"],
            cfg=cfg,
            log=log,
            high=high,
            tape=tape,
            settings=extra,
            on_push=on_push,
        )
    except OperatorStop as stop:
        if tape.left:
            # Not the recorded stop: the user stopped the replay.
            raise
        return stop.record


@dataclass(frozen=True)
class Comparison:
    """A replayed episode against its recording: ``same``, else the first ``difference``
    (file, step, field and both values)."""

    episode: str
    same: bool
    difference: str | None = None


def compare(recorded: Path, replayed: Path) -> Comparison:
    """Whether the records of ``replayed`` (``steps.jsonl``, ``episode.json``) equal
    those of ``recorded``, apart from the :data:`TIMINGS`."""
    name = recorded.name
    for file in ("steps.jsonl", "episode.json"):
        if not (recorded / file).is_file():
            return Comparison(name, False, f"{recorded / file} is missing")
    old = _lines(recorded / "steps.jsonl")
    new = _lines(replayed / "steps.jsonl")
    for k, (a, b) in enumerate(zip(old, new, strict=False)):
        found = _difference(a, b)
        if found is not None:
            return Comparison(name, False, f"steps.jsonl line {k + 1}: {found}")
    if len(old) != len(new):
        return Comparison(
            name, False, f"steps.jsonl: {len(old)} steps recorded, {len(new)} replayed"
        )
    found = _difference(
        json.loads((recorded / "episode.json").read_text()),
        json.loads((replayed / "episode.json").read_text()),
    )
    if found is not None:
        return Comparison(name, False, f"episode.json: {found}")
    return Comparison(name, True)


def _lines(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _difference(a: Any, b: Any, where: str = "") -> str | None:
    """The first place where ``a`` and ``b`` (JSON values) differ, outside
    :data:`TIMINGS`; ``None`` if nowhere."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            if key in TIMINGS:
                continue
            if key not in a or key not in b:
                return f"{where}{key}: only in the {'replay' if key in b else 'recording'}"
            found = _difference(a[key], b[key], f"{where}{key}.")
            if found is not None:
                return found
        return None
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            found = _difference(x, y, f"{where}{i}.")
            if found is not None:
                return found
        return None
    if json.dumps(a) == json.dumps(b):
        return None
    return f"{where.rstrip('.') or 'value'}: recorded {a!r}, replayed {b!r}"
