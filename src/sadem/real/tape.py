"""What a real episode read from its cell, in order: recorded by a run, played back by a replay.

The pipeline's computation (perception, ICP, the planner, the policies, the probe's
fit) runs the same in a run and in its replay; only what comes from the world is on
the tape:

* ``views``: each capture's per-camera clouds, cropped to the bin and down-sampled
  (:attr:`~sadem.real.perception.Fusion.views`), on a grid of :data:`VIEW_STEP`
  (20 um, seventy times finer than the Kinect's noise at the rig's range) as int16,
  half the size of float32 (float32 where a cloud reaches beyond the int16 range,
  +-0.65 m); the run itself goes on from the stored points, so a replay fuses and
  segments exactly what the run did;
* ``truth``: the twin's true pose and ``k_s`` (``None`` on hardware), where the
  episode asked for it (the ``mesh`` clouds, the scores);
* ``tcp``: the TCP position where a path was planned from;
* ``press``: a press's measured force and compression;
* ``motion``: a motion's report (reached positions, peak force, the guarded stop).

A read that raised (a force-limit stop, an unreachable waypoint, the operator's
Ctrl-C) is recorded as its exception and raised again on playback. In a run, a read
returns what the tape keeps of it (the views on their grid), so the run and its replay
see the same numbers.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from sadem.core.geometry import Pose
from sadem.core.io import atomic_path, open_npz
from sadem.real.perception import IcpDivergedError, PerceptionError
from sadem.real.planner import ApproachRefused
from sadem.real.robot import (
    ForceLimitError,
    LimitError,
    MotionReport,
    ProtectiveStopError,
    RobotConnectionError,
    RobotError,
    UnreachableError,
    Waypoint,
)

__all__ = ["FORMAT", "TAPE_FILE", "VIEW_STEP", "ReplayDiverged", "Tape"]

FORMAT = "sadem.real.tape/1"
TAPE_FILE = "replay.npz"
"""The file of an episode folder that holds its tape and the run's settings."""
VIEW_STEP = 2e-5
"""The grid (m) a capture's points are stored on."""

T = TypeVar("T")

_RAISED: dict[str, type[BaseException]] = {
    cls.__name__: cls
    for cls in (
        ApproachRefused,
        ForceLimitError,
        ProtectiveStopError,
        UnreachableError,
        LimitError,
        RobotConnectionError,
        RobotError,
        IcpDivergedError,
        PerceptionError,
        KeyboardInterrupt,
        ValueError,
        RuntimeError,
        OSError,
    )
}


class ReplayDiverged(RuntimeError):
    """A replay asked the world for something other than what the run read at that point
    (another kind of read, or more reads than the run made): the code or the settings
    differ from the run's."""


class Tape:
    """The reads of one episode: recording (``Tape()``) or playing back
    (:meth:`load`)."""

    def __init__(self) -> None:
        self.entries: list[dict[str, Any]] = []
        self.arrays: dict[str, np.ndarray] = {}
        self.playing = False
        self.source: Path | None = None
        self._next = 0

    # -- the reads -------------------------------------------------------------------

    def views(
        self, read: Callable[[], Sequence[tuple[np.ndarray, np.ndarray]]]
    ) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
        """A capture's per-camera clouds: ``(camera position (3,), points (N_i, 3))``."""

        def encode(views: Sequence[tuple[np.ndarray, np.ndarray]]) -> dict[str, Any]:
            names = []
            for camera, points in views:
                points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
                grid = np.round(points / VIEW_STEP)
                small = len(grid) == 0 or np.abs(grid).max() <= np.iinfo(np.int16).max
                stored = grid.astype(np.int16) if small else points.astype(np.float32)
                camera = np.asarray(camera, dtype=np.float64)
                names.append([self._array(camera), self._array(stored)])
            return {"views": names}

        def points(name: str) -> np.ndarray:
            stored = self.arrays[name]
            if stored.dtype == np.int16:
                return stored.astype(np.float64) * VIEW_STEP
            return stored.astype(np.float64)

        def decode(value: dict[str, Any]) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
            return tuple((self.arrays[c].copy(), points(p)) for c, p in value["views"])

        return self._read("views", read, encode, decode)

    def truth(self, read: Callable[[], tuple[Pose, float] | None]) -> tuple[Pose, float] | None:
        """The twin's true pose and ``k_s``; ``None`` on hardware."""

        def encode(truth: tuple[Pose, float] | None) -> dict[str, Any]:
            if truth is None:
                return {"truth": None}
            pose, k_s = truth
            return {"pos": pose.pos.tolist(), "quat": pose.quat.tolist(), "k_s": float(k_s)}

        def decode(value: dict[str, Any]) -> tuple[Pose, float] | None:
            if "pos" not in value:
                return None
            return Pose(np.asarray(value["pos"]), np.asarray(value["quat"])), value["k_s"]

        return self._read("truth", read, encode, decode)

    def tcp(self, read: Callable[[], np.ndarray]) -> np.ndarray:
        """The TCP position ``(3,)`` (base frame)."""
        return self._read(
            "tcp",
            read,
            lambda p: {"position": np.asarray(p, dtype=np.float64).tolist()},
            lambda v: np.asarray(v["position"], dtype=np.float64),
        )

    def press(self, read: Callable[[], tuple[float, float]]) -> tuple[float, float]:
        """A press's measured force (N) and compression (m)."""
        return self._read(
            "press",
            read,
            lambda fd: {"force": float(fd[0]), "compression": float(fd[1])},
            lambda v: (v["force"], v["compression"]),
        )

    def motion(
        self, follow: Callable[[list[Waypoint]], MotionReport], waypoints: list[Waypoint]
    ) -> MotionReport:
        """The report of ``follow(waypoints)``, a motion through ``waypoints``."""

        def encode(report: MotionReport) -> dict[str, Any]:
            positions = np.asarray(report.positions, dtype=np.float64).reshape(-1, 3)
            return {
                "positions": positions.tolist(),
                "peak_force": float(report.peak_force),
                "guarded": report.guarded,
            }

        def decode(value: dict[str, Any]) -> MotionReport:
            positions = np.asarray(value["positions"], dtype=np.float64).reshape(-1, 3)
            return MotionReport(positions, value["peak_force"], list(waypoints), value["guarded"])

        return self._read("motion", lambda: follow(waypoints), encode, decode)

    def _read(
        self,
        kind: str,
        read: Callable[[], T],
        encode: Callable[[T], dict[str, Any]],
        decode: Callable[[dict[str, Any]], T],
    ) -> T:
        if self.playing:
            entry = self._play(kind)
            if "raised" in entry:
                raise _exception(entry["raised"], entry["message"])
            return decode(entry["value"])
        try:
            value = read()
        except BaseException as exc:
            self.entries.append({"kind": kind, "raised": type(exc).__name__, "message": str(exc)})
            raise
        encoded = encode(value)
        self.entries.append({"kind": kind, "value": encoded})
        return decode(encoded)

    def _play(self, kind: str) -> dict[str, Any]:
        where = self.source if self.source is not None else "the tape"
        if self._next >= len(self.entries):
            raise ReplayDiverged(
                f"the replay asks for a {kind!r} read after the last of the run's "
                f"{len(self.entries)} reads ({where})"
            )
        entry = self.entries[self._next]
        if entry["kind"] != kind:
            raise ReplayDiverged(
                f"read {self._next} of {where}: the run read {entry['kind']!r} here, "
                f"the replay asks for {kind!r}"
            )
        self._next += 1
        return entry

    def _array(self, value: np.ndarray) -> str:
        name = f"a{len(self.arrays)}"
        self.arrays[name] = value
        return name

    # -- files -----------------------------------------------------------------------

    @property
    def left(self) -> int:
        """Reads of the run that the replay has not asked for (yet)."""
        return len(self.entries) - self._next if self.playing else 0

    def save(self, path: str | os.PathLike[str], settings: Mapping[str, Any]) -> None:
        """Write the tape and the run's ``settings`` (JSON-able) to ``path``, compressed,
        atomically."""
        header = {"format": FORMAT, "settings": dict(settings), "entries": self.entries}
        with atomic_path(path) as tmp, open(tmp, "wb") as handle:
            np.savez_compressed(handle, header=np.array(json.dumps(header)), **self.arrays)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> tuple[Tape, dict[str, Any]]:
        """The tape at ``path``, ready to play, and the run's settings.

        Raises:
            FileNotFoundError: no file at ``path``.
            ValueError: not a tape of this format (the message names the file).
        """
        path = Path(path)
        with open_npz(path, "sadem real run's replay record", ("header",)) as data:
            try:
                header = json.loads(str(data["header"]))
            except json.JSONDecodeError as exc:
                raise ValueError(f"{path}: its header is not JSON: {exc}") from exc
            if not isinstance(header, dict) or header.get("format") != FORMAT:
                found = header.get("format") if isinstance(header, dict) else None
                raise ValueError(f"{path} is a replay record of format {found!r}, not {FORMAT}")
            tape = cls()
            tape.arrays = {k: data[k] for k in data.files if k != "header"}
        tape.entries = list(header["entries"])
        tape.playing, tape.source = True, path
        return tape, dict(header["settings"])


def _exception(name: str, message: str) -> BaseException:
    """The recorded exception, again (an unknown class as a RuntimeError naming it)."""
    cls = _RAISED.get(name)
    return cls(message) if cls is not None else RuntimeError(f"{name}: {message}")
