"""The low-level checkpoint format: one writer, one loader, metadata inside the zip.

A checkpoint is a Stable-Baselines3 zip of a :class:`~sadem.agents.td3.HybridTD3` with
one more member, ``sadem.json``, that says what the networks are and what they were
trained on (:class:`CheckpointMeta`). A run directory points at its newest checkpoint
through ``latest.json``; every path that takes a checkpoint also takes a run directory.

Checkpoints written before ``sadem.json`` existed held the same two facts as attributes
of the saved model (``preset``, ``trained_on``); they load unchanged.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from stable_baselines3.common.save_util import load_from_zip_file

from sadem.core.io import atomic_path, atomic_write_text
from sadem.core.provenance import versions
from sadem.sim.objects import OBJECT_SETS

__all__ = [
    "FORMAT",
    "SHIPPED_CHECKPOINTS",
    "CheckpointMeta",
    "LowLevelCheckpoint",
    "average_low_level",
    "latest_checkpoint",
    "load_low_level",
    "read_meta",
    "resolve_checkpoint",
    "save_checkpoint",
    "agent_level",
    "require_level",
    "shipped",
    "shipped_ablation",
    "shipped_high_level",
    "shipped_low_level",
    "write_latest",
]

FORMAT = "sadem.low_level/1"
META_FILE = "sadem.json"
LATEST = "latest.json"
SHIPPED_CHECKPOINTS = Path(__file__).resolve().parent.parent / "checkpoints"


@dataclass(frozen=True)
class CheckpointMeta:
    """What a checkpoint holds.

    ``preset``: the agent preset the networks were built with; ``trained_on``: the scene
    settings of its run (``objects``, ``stiffness``, ``action_type``, ``layout``), the
    defaults of ``sadem eval low``; ``versions``: the packages that trained it;
    ``averaged_from``: for weights averaged over checkpoints of one run
    (:func:`average_low_level`), those checkpoints' file names, else empty.
    """

    preset: str
    trained_on: dict[str, str] = field(default_factory=dict)
    versions: dict[str, str] = field(default_factory=dict)
    format: str = FORMAT
    averaged_from: list[str] = field(default_factory=list)


class LowLevelCheckpoint(NamedTuple):
    """A loaded checkpoint: the model and its metadata."""

    model: Any
    meta: CheckpointMeta
    path: Path

    def env_kwargs(self) -> dict[str, Any]:
        """The Manipulate-v0 arguments the agent's observation and action need: its
        cloud sizes, whether it observes the stiffness, and its preset's action mode."""
        from sadem.agents.config import get_preset
        from sadem.envs.manipulate import SOFTNESS

        spaces = self.model.observation_space.spaces
        return {
            "n_object_points": int(spaces["object_points"].shape[0]),
            "n_env_points": int(spaces["env_points"].shape[0]),
            "observe_stiffness": SOFTNESS in spaces,
            "action_mode": get_preset(self.meta.preset).action_mode,
        }


def save_checkpoint(
    model: Any,
    path: str | Path,
    preset: str,
    trained_on: dict[str, str],
    averaged_from: list[str] | None = None,
) -> Path:
    """Write ``model`` and its :class:`CheckpointMeta` to ``path`` (``.zip``) atomically."""
    path = Path(path)
    meta = CheckpointMeta(
        preset, dict(trained_on), versions(), averaged_from=list(averaged_from or [])
    )
    with atomic_path(path) as tmp:
        model.save(tmp)
        with zipfile.ZipFile(tmp, "a") as archive:
            archive.writestr(META_FILE, json.dumps(asdict(meta), indent=2))
    return path


def read_meta(path: str | Path) -> CheckpointMeta:
    """The metadata of the checkpoint file ``path``; a foreign file raises ValueError."""
    path = Path(path)
    if not zipfile.is_zipfile(path):
        raise ValueError(f"{path} is not a sadem low-level checkpoint (not a zip file)")
    try:
        with zipfile.ZipFile(path) as archive:
            names = archive.namelist()
            if META_FILE in names:
                return CheckpointMeta(**json.loads(archive.read(META_FILE)))
    except (zipfile.BadZipFile, ValueError, TypeError) as err:
        raise ValueError(f"{path} is not a sadem low-level checkpoint: {err}") from err
    if "data" not in names:
        raise ValueError(f"{path} is not a sadem low-level checkpoint (no {META_FILE}, no data)")
    try:
        data, _, _ = load_from_zip_file(path, load_data=True, device="cpu")
    except (ValueError, KeyError, zipfile.BadZipFile) as err:
        raise ValueError(f"{path} is not a sadem low-level checkpoint: {err}") from err
    if "preset" not in (data or {}) or "policy_class" not in data:
        raise ValueError(f"{path} is not a sadem low-level checkpoint (no HybridTD3 preset)")
    return CheckpointMeta(data["preset"], dict(data.get("trained_on") or {}))


def latest_checkpoint(run_dir: str | Path) -> tuple[Path, int]:
    """The newest checkpoint of a run directory and its env step count."""
    run_dir = Path(run_dir)
    pointer = run_dir / LATEST
    if not pointer.is_file():
        raise FileNotFoundError(f"{run_dir} has no checkpoint yet (no {LATEST})")
    data = json.loads(pointer.read_text())
    return run_dir / data["model"], int(data["steps"])


def write_latest(run_dir: Path, checkpoint: Path, steps: int) -> None:
    """Point ``run_dir``'s ``latest.json`` at ``checkpoint``."""
    pointer = {"steps": int(steps), "model": str(checkpoint.relative_to(run_dir))}
    atomic_write_text(run_dir / LATEST, json.dumps(pointer))


def resolve_checkpoint(path: str | Path) -> Path:
    """A checkpoint file itself, or a run directory's newest checkpoint."""
    path = Path(path)
    if path.is_dir():
        return latest_checkpoint(path)[0]
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    return path


def load_low_level(path: str | Path, preset: str | None = None) -> LowLevelCheckpoint:
    """Load a low-level checkpoint (a file or a run directory's newest) on the CPU.

    With ``preset`` it must have been trained with that preset. A foreign or damaged
    file, or another preset, raises ValueError naming the file.
    """
    from sadem.agents.config import algorithm_class

    checkpoint = resolve_checkpoint(path)
    meta = read_meta(checkpoint)
    if preset is not None and meta.preset != preset:
        raise ValueError(
            f"checkpoint {checkpoint} was trained with preset {meta.preset!r}, not {preset!r}"
        )
    try:
        cls = algorithm_class(meta.preset)
    except ValueError as err:
        raise ValueError(f"{checkpoint} names an unknown preset: {err}") from err
    try:
        model = cls.load(checkpoint, device="cpu")
    except (KeyError, OSError, RuntimeError, zipfile.BadZipFile) as err:
        raise ValueError(f"{checkpoint} is a damaged sadem low-level checkpoint: {err}") from err
    return LowLevelCheckpoint(model, meta, checkpoint)


def average_low_level(paths: list[str | Path]) -> LowLevelCheckpoint:
    """The mean of several low-level checkpoints' network weights (all of the policy's
    parameters: actor, critics and their targets), as one checkpoint.

    Stochastic weight averaging (Izmailov et al. 2018) over checkpoints of one run: the
    greedy policy of a single checkpoint swings from one to the next, and the mean of
    nearby ones in weight space is one policy that averages out part of that noise. All
    must share the preset and every parameter's shape (ValueError naming the file that
    does not). The result carries the last checkpoint's env step count and metadata, with
    ``averaged_from`` naming the files; its optimizer state is the last one's.
    """
    import torch

    if len(paths) < 2:
        raise ValueError(f"averaging needs two checkpoints or more, got {len(paths)}")
    loaded = [load_low_level(path) for path in paths]
    base = loaded[-1]
    reference = base.model.policy.state_dict()
    total = {
        name: torch.zeros_like(value, dtype=torch.float64) for name, value in reference.items()
    }
    for checkpoint in loaded:
        if checkpoint.meta.preset != base.meta.preset:
            raise ValueError(
                f"{checkpoint.path} was trained with preset {checkpoint.meta.preset!r}, "
                f"{base.path} with {base.meta.preset!r}: their weights cannot be averaged"
            )
        weights = checkpoint.model.policy.state_dict()
        if {k: v.shape for k, v in weights.items()} != {k: v.shape for k, v in reference.items()}:
            raise ValueError(f"{checkpoint.path}'s networks differ in shape from {base.path}'s")
        for name, value in weights.items():
            total[name] += value.double()
    mean = {name: (value / len(loaded)).to(reference[name].dtype) for name, value in total.items()}
    base.model.policy.load_state_dict(mean)
    meta = CheckpointMeta(
        base.meta.preset,
        dict(base.meta.trained_on),
        dict(base.meta.versions),
        averaged_from=[checkpoint.path.name for checkpoint in loaded],
    )
    return LowLevelCheckpoint(base.model, meta, base.path)


def agent_level(model: Any) -> str:
    """``"high"`` for a Decide-v0 agent (it observes contact clouds), else ``"low"``."""
    return "high" if "contact_clouds" in model.observation_space.spaces else "low"


def require_level(checkpoint: LowLevelCheckpoint, level: str) -> None:
    """Refuse a checkpoint of the other level, naming it."""
    found = agent_level(checkpoint.model)
    if found != level:
        raise ValueError(
            f"checkpoint {checkpoint.path} is a {found}-level agent (preset "
            f"{checkpoint.meta.preset!r}), not a {level}-level one"
        )


def shipped_low_level(objects: str | None = None) -> Path:
    """The low-level checkpoint shipped for an object set (``low_<set>.zip``).

    Sets without their own checkpoint (and objects named one by one) get the
    single-object agent's, ``low_single.zip``. The path may not exist in a bare install.
    """
    if objects is not None:
        own = SHIPPED_CHECKPOINTS / f"low_{objects}.zip"
        if objects in OBJECT_SETS and own.is_file():
            return own
    return SHIPPED_CHECKPOINTS / "low_single.zip"


def shipped_high_level() -> Path:
    """The shipped high-level checkpoint (``high.zip``); it may not exist in a bare install."""
    return SHIPPED_CHECKPOINTS / "high.zip"


def shipped_ablation(ablation: str) -> Path:
    """The shipped agent of a high-level ablation (``high_no_stiffness.zip``,
    ``high_no_memory.zip``); it may not exist in a bare install.

    The discrete-reward ablation has none: Eq. 5's two variants differ only for k_s
    between the thresholds (200-1000 N/m), and no scene of this world has such a
    stiffness, so it trains exactly as the full method.
    """
    if ablation == "discrete-reward":
        raise ValueError(
            "no discrete-reward agent ships: its reward equals the full method's on every "
            "scene of this world (no k_s between k_low and k_high), so high.zip is it; "
            "train one with sadem train high --ablation discrete-reward"
        )
    if ablation not in ("no-stiffness", "no-memory"):
        raise ValueError(
            f"unknown ablation {ablation!r}; use no-stiffness, no-memory or discrete-reward"
        )
    return SHIPPED_CHECKPOINTS / f"high_{ablation.replace('-', '_')}.zip"


def shipped(name: str) -> Path | None:
    """The shipped checkpoint ``<name>.zip`` (e.g. a baseline's), or ``None``."""
    path = SHIPPED_CHECKPOINTS / f"{name}.zip"
    return path if path.is_file() else None
