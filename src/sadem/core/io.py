"""Files: atomic writes and the on-disk cache directory.

Every file the package writes (checkpoints, replay buffers, run configs, success maps,
caches, figures) goes through :func:`atomic_path`, so a reader, or a run resumed after a
crash, sees the old file or the new one and never a half-written one.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import zipfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

__all__ = [
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_text",
    "cache_dir",
    "open_npz",
    "written_files",
]


def cache_dir() -> Path:
    """Where computed data is cached: ``$SADEM_CACHE``, else ``~/.cache/sadem``."""
    return Path(os.environ.get("SADEM_CACHE", Path.home() / ".cache" / "sadem"))


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A temporary path beside ``path`` that is renamed over it when the block ends.

    The temporary name keeps ``path``'s suffix (NumPy, matplotlib and Stable-Baselines3
    choose the format by it, and SB3 appends one to names without it). If the block
    raises, the temporary file is removed and ``path`` is left as it was. Parent folders
    are created.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
    os.close(fd)
    tmp = Path(name)
    # mkstemp makes the file private (0600); the result gets the usual permissions.
    os.chmod(tmp, 0o666 & ~_umask())
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def written_files(directory: str | os.PathLike[str], pattern: str) -> list[Path]:
    """The files of ``directory`` matching ``pattern``, sorted, without the temporaries of
    :func:`atomic_path` (hidden names; a process killed mid-write leaves one behind)."""
    return sorted(p for p in Path(directory).glob(pattern) if not p.name.startswith("."))


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (flushed to disk before the rename)."""
    with atomic_path(path) as tmp, open(tmp, "wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


def open_npz(
    path: str | os.PathLike[str], what: str, keys: tuple[str, ...] = ()
) -> np.lib.npyio.NpzFile:
    """Open the NumPy archive ``path`` that should be a ``what`` (e.g. "success map"),
    without unpickling; a missing file, another kind of file or missing ``keys`` raise
    FileNotFoundError / ValueError naming the file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no {what} at {path}")
    not_it = f"{path} is not a {what}"
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:  # EOF: empty file
        raise ValueError(not_it) from exc
    if not isinstance(data, np.lib.npyio.NpzFile):
        raise ValueError(not_it)
    missing = set(keys) - set(data.files)
    if missing:
        data.close()
        raise ValueError(f"{not_it}: it has no {', '.join(sorted(missing))}")
    return data
