"""Data-driven success-rate maps (Sec. IV-B, Sec. V-A, Fig. 8).

A map holds, for one object x strategy x stiffness, the measured success rate of the
low-level policy at every cell of the paper's target-pose grid: x, y in [-0.2, 0.2] m
every 0.04 m (11 values each) and theta_z in [0, 2 pi) every pi/3 (6 values), 10 trials
per cell. :func:`build_success_map` measures it (in parallel, resumable),
:class:`SuccessFunction` interpolates it to a continuous ``S(x, y, theta_z)`` periodic
in theta_z, and :func:`plot` draws Fig. 8 (a, b).

The trial function is the interface to the simulator
(:func:`sadem.evaluation.trials.make_trial_fn` makes one)::

    run_trial(object_name: str, strategy: str, k_s: float,
              target: tuple[float, float, float], seed: int) -> bool

It resets the world with ``seed`` to a random non-graspable initial pose of the object
(stiffness coefficient ``k_s``, inf for rigid), runs the policy with ``strategy`` toward
the graspable target pose ``(x, y, theta_z)`` and returns whether it succeeded. It must be
picklable (a module-level function or a ``functools.partial`` of one) to run in worker
processes.
"""

from __future__ import annotations

import json
import math
import os
import pickle
import re
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field, fields
from multiprocessing import get_context
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import RegularGridInterpolator
from tqdm.auto import tqdm

from sadem.core.io import atomic_path, open_npz, written_files
from sadem.core.types import ACTION_TYPES

__all__ = [
    "Decisions",
    "FORMAT",
    "PAPER_GRID",
    "SHIPPED_MAPS",
    "Grid",
    "SuccessFunction",
    "SuccessMap",
    "SuccessMapMeta",
    "TrialFn",
    "build_success_map",
    "load_map_directory",
    "map_filename",
    "plot",
    "synthetic_trial",
    "trial_seed",
]

TrialFn = Callable[[str, str, float, tuple[float, float, float], int], bool]

FORMAT = "sadem.success_map/1"
SHIPPED_MAPS = Path(__file__).resolve().parent / "maps"
"""Success maps shipped with the package (Decide-v0 reads them when given no others)."""
# Fig. 8 (b, f) slice.
PAPER_THETA_SLICE = math.radians(166.9)
_NOT_RUN = -1


def _strictly_increasing(name: str, values: tuple[float, ...]) -> None:
    if len(values) >= 2 and not all(b > a for a, b in zip(values, values[1:], strict=False)):
        raise ValueError(f"Grid.{name} must be strictly increasing, got {values}")


@dataclass(frozen=True)
class Grid:
    """Sampled target poses: the Cartesian product ``x x y x theta`` (metres, radians).

    ``theta`` values must lie in ``[0, 2 pi)``: the map is periodic in theta_z.
    """

    x: tuple[float, ...]
    y: tuple[float, ...]
    theta: tuple[float, ...]

    def __post_init__(self) -> None:
        for name in ("x", "y", "theta"):
            values = tuple(float(v) for v in getattr(self, name))
            if not values or not all(math.isfinite(v) for v in values):
                raise ValueError(f"Grid.{name} must be a non-empty finite sequence, got {values}")
            _strictly_increasing(name, values)
            object.__setattr__(self, name, values)
        if len(self.x) < 2 or len(self.y) < 2:
            raise ValueError(f"Grid needs >= 2 x and y values to interpolate, got {self.shape}")
        if self.theta[0] < 0.0 or self.theta[-1] >= 2.0 * math.pi:
            raise ValueError(f"Grid.theta must lie in [0, 2 pi), got {self.theta}")

    @classmethod
    def regular(cls, half_extent: float, step: float, n_theta: int) -> Grid:
        """x, y from ``-half_extent`` to ``half_extent`` every ``step``; ``n_theta`` yaws."""
        count = round(2.0 * half_extent / step) + 1
        # Rounding keeps grid values exact-looking (0.04 * 5 = 0.2000000000000000111).
        xs = tuple(round(-half_extent + i * step, 12) for i in range(count))
        thetas = tuple(i * 2.0 * math.pi / n_theta for i in range(n_theta))
        return cls(xs, xs, thetas)

    @property
    def shape(self) -> tuple[int, int, int]:
        return (len(self.x), len(self.y), len(self.theta))

    def target(self, index: tuple[int, int, int]) -> tuple[float, float, float]:
        """The target pose ``(x, y, theta_z)`` of cell ``index = (ix, iy, itheta)``."""
        ix, iy, it = index
        return (self.x[ix], self.y[iy], self.theta[it])


#: The grid of Sec. V-A: dx = dy = 0.04 m over [-0.2, 0.2], dtheta_z = pi/3 over [0, 2 pi).
PAPER_GRID = Grid.regular(0.2, 0.04, 6)


@dataclass(frozen=True)
class SuccessMapMeta:
    """What a map was measured for; a resumed build must match it exactly.

    Attributes:
        object_name: catalog name of the object.
        strategy: ``"poke"`` or ``"flip"``.
        k_s: stiffness coefficient of the object, N/m (``inf`` for rigid).
        policy: identifier of the policy that ran the trials (checkpoint path, "scripted").
        seed: base seed; trial seeds derive from it (:func:`trial_seed`).
        trials: trials per cell (the paper: 10).
        grid: the sampled target poses.
    """

    object_name: str
    strategy: str
    k_s: float
    policy: str
    seed: int
    trials: int = 10
    grid: Grid = field(default=PAPER_GRID)

    def __post_init__(self) -> None:
        if not self.object_name:
            raise ValueError("object_name must be a non-empty string")
        if self.strategy not in ACTION_TYPES:
            raise ValueError(f"strategy must be one of {ACTION_TYPES}, got {self.strategy!r}")
        k_s = float(self.k_s)
        if math.isnan(k_s) or k_s <= 0.0:
            raise ValueError(f"k_s must be > 0 (inf for rigid), got {self.k_s!r}")
        object.__setattr__(self, "k_s", k_s)
        if int(self.seed) != self.seed or self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {self.seed!r}")
        object.__setattr__(self, "seed", int(self.seed))
        if int(self.trials) != self.trials or self.trials < 1:
            raise ValueError(f"trials must be a positive integer, got {self.trials!r}")
        object.__setattr__(self, "trials", int(self.trials))

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SuccessMapMeta:
        known = {f.name for f in fields(cls)} | {"stiffness"}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown success-map metadata fields: {sorted(unknown)}")
        values = dict(data)
        if "stiffness" in values and "k_s" not in values:
            values["k_s"] = values.pop("stiffness")  # the field's name in format 1 files
        grid = values.pop("grid")
        return cls(**values, grid=Grid(**grid))

    def differences(self, other: SuccessMapMeta) -> list[str]:
        """``"name: mine != theirs"`` for every field that differs."""
        return [
            f"{f.name}: {getattr(self, f.name)!r} != {getattr(other, f.name)!r}"
            for f in fields(self)
            if getattr(self, f.name) != getattr(other, f.name)
        ]


@dataclass
class SuccessMap:
    """Measured success counts on a grid, with what they were measured for.

    Attributes:
        meta: the metadata (object, strategy, k_s, policy, seed, trials, grid).
        successes: ``(nx, ny, ntheta)`` int, successful trials per cell; ``-1`` marks a
            cell not measured yet (a partial map during a build).
    """

    meta: SuccessMapMeta
    successes: NDArray[np.int64]

    def __post_init__(self) -> None:
        counts = np.asarray(self.successes)
        if counts.shape != self.meta.grid.shape:
            raise ValueError(
                f"successes must have the grid's shape {self.meta.grid.shape}, got {counts.shape}"
            )
        if not np.issubdtype(counts.dtype, np.integer):
            raise ValueError(f"successes must be integers, got dtype {counts.dtype}")
        if ((counts < _NOT_RUN) | (counts > self.meta.trials)).any():
            raise ValueError(
                f"successes must lie in [0, trials={self.meta.trials}] (or -1 for not run)"
            )
        self.successes = counts.astype(np.int64)

    @classmethod
    def empty(cls, meta: SuccessMapMeta) -> SuccessMap:
        return cls(meta, np.full(meta.grid.shape, _NOT_RUN, dtype=np.int64))

    @property
    def trials(self) -> int:
        return self.meta.trials

    @property
    def done(self) -> NDArray[np.bool_]:
        """``(nx, ny, ntheta)`` bool, the cells already measured."""
        return self.successes >= 0

    @property
    def is_complete(self) -> bool:
        return bool(self.done.all())

    @property
    def rates(self) -> NDArray[np.float64]:
        """``(nx, ny, ntheta)`` success rates in ``[0, 1]``; NaN for cells not measured."""
        return np.where(self.done, self.successes / self.meta.trials, np.nan)

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write to ``path`` (``.npz``, metadata as JSON inside) atomically."""
        path = Path(path)
        payload = {
            "format": np.array(FORMAT),
            "meta": np.array(json.dumps(self.meta.to_dict(), sort_keys=True)),
            "successes": self.successes,
        }
        with atomic_path(path) as tmp:
            np.savez(tmp, **payload)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> SuccessMap:
        path = Path(path)
        what = "success map (a .npz written by 'sadem success-map build')"
        with open_npz(path, what, ("format", "meta", "successes")) as data:
            file_format = str(data["format"])
            meta_json = str(data["meta"])
            successes = data["successes"]
        if file_format != FORMAT:
            raise ValueError(f"{path} has format {file_format!r}, expected {FORMAT!r}")
        return cls(SuccessMapMeta.from_dict(json.loads(meta_json)), successes)


def map_filename(meta: SuccessMapMeta) -> str:
    """File name of the map for ``meta``: one file per object x strategy x stiffness."""
    safe_name = re.sub(r"[^A-Za-z0-9._-]+", "-", meta.object_name)
    return f"{safe_name}__{meta.strategy}__k{meta.k_s:g}.npz"


def load_map_directory(
    directory: str | os.PathLike[str],
) -> dict[tuple[str, str, float], SuccessMap]:
    """Every map in ``directory``, keyed by ``(object_name, strategy, k_s)``."""
    directory = Path(directory)
    if not directory.is_dir():
        raise FileNotFoundError(f"no success-map directory at {directory}")
    maps = {}
    for path in written_files(directory, "*.npz"):
        smap = SuccessMap.load(path)
        key = (smap.meta.object_name, smap.meta.strategy, smap.meta.k_s)
        if key in maps:
            raise ValueError(f"two maps in {directory} are for {key}, one is {path.name}")
        maps[key] = smap
    return maps


# --------------------------------------------------------------------------- building


def trial_seed(seed: int, index: tuple[int, int, int], trial: int) -> int:
    """Seed of trial ``trial`` of cell ``index``: fixed by the cell, not by the run order.

    So a resumed, a parallel and an uninterrupted build produce the same map.
    """
    state = np.random.SeedSequence([seed, *index, trial]).generate_state(1, dtype=np.uint32)
    return int(state[0])


def _run_cell(
    run_trial: TrialFn,
    meta: SuccessMapMeta,
    index: tuple[int, int, int],
) -> int:
    """Number of successes over ``meta.trials`` trials at cell ``index``."""
    target = meta.grid.target(index)
    successes = 0
    for trial in range(meta.trials):
        outcome = run_trial(
            meta.object_name,
            meta.strategy,
            meta.k_s,
            target,
            trial_seed(meta.seed, index, trial),
        )
        if not isinstance(outcome, bool | np.bool_):
            raise TypeError(
                f"run_trial must return a bool, got {type(outcome).__name__} ({outcome!r}) "
                f"at target {target}"
            )
        successes += bool(outcome)
    return successes


def _open_or_create(meta: SuccessMapMeta, path: Path) -> SuccessMap:
    if not path.exists():
        smap = SuccessMap.empty(meta)
        smap.save(path)  # the metadata is on disk before the first (long) trial
        return smap
    smap = SuccessMap.load(path)
    differences = meta.differences(smap.meta)
    if differences:
        raise ValueError(
            f"cannot resume {path}: it was built with different metadata "
            f"({'; '.join(f'requested {d}' for d in differences)}); "
            "use another output path or delete the file to rebuild"
        )
    return smap


def build_success_map(
    run_trial: TrialFn,
    meta: SuccessMapMeta,
    path: str | os.PathLike[str],
    *,
    n_workers: int = 1,
    progress: bool = True,
    start_method: str = "spawn",
) -> SuccessMap:
    """Measure (or finish measuring) the map for ``meta`` into the file ``path``.

    Each cell's ``meta.trials`` trials run as one task; a finished cell is written to
    ``path`` at once (atomically), so an interruption loses no finished cell. If ``path``
    exists, its finished cells are kept and only the others run; its metadata must equal
    ``meta``.

    Args:
        run_trial: the trial function (module docstring); picklable if ``n_workers > 1``.
        meta: what to measure.
        path: the map file (``.npz``).
        n_workers: worker processes; 1 runs in this process.
        progress: show a tqdm progress bar.
        start_method: multiprocessing start method of the workers. ``"spawn"`` by default
            because forking a process that already holds MuJoCo / PyTorch / tqdm threads
            is unsafe.

    Returns:
        The complete map.

    Raises:
        ValueError: metadata differing from an existing file, or ``n_workers < 1``.
        TypeError: an unpicklable ``run_trial`` with workers, or a non-bool outcome.
        Exception: whatever ``run_trial`` raises, after the cells finished so far are
            saved.
    """
    if int(n_workers) != n_workers or n_workers < 1:
        raise ValueError(f"n_workers must be a positive integer, got {n_workers!r}")
    path = Path(path)
    smap = _open_or_create(meta, path)
    pending = [index for index in np.ndindex(meta.grid.shape) if not smap.done[index]]
    description = f"{meta.object_name} {meta.strategy} k={meta.k_s:g}"
    with tqdm(
        total=smap.done.size,
        initial=int(smap.done.sum()),
        desc=description,
        unit="cell",
        disable=not progress,
    ) as bar:

        def record(index: tuple[int, int, int], successes: int) -> None:
            smap.successes[index] = successes
            smap.save(path)
            bar.update(1)

        if n_workers == 1:
            for index in pending:
                record(index, _run_cell(run_trial, meta, index))
        elif pending:
            _run_parallel(run_trial, meta, pending, n_workers, start_method, record)
    return smap


def _run_parallel(
    run_trial: TrialFn,
    meta: SuccessMapMeta,
    pending: list[tuple[int, int, int]],
    n_workers: int,
    start_method: str,
    record: Callable[[tuple[int, int, int], int], None],
) -> None:
    try:
        pickle.dumps(run_trial)
    except (pickle.PicklingError, TypeError, AttributeError) as exc:
        raise TypeError(
            f"run_trial {run_trial!r} cannot be sent to worker processes ({exc}); use a "
            "module-level function or a functools.partial of one, or n_workers=1"
        ) from exc
    pool = ProcessPoolExecutor(max_workers=n_workers, mp_context=get_context(start_method))
    futures: dict[Future[int], tuple[int, int, int]] = {
        pool.submit(_run_cell, run_trial, meta, index): index for index in pending
    }
    recorded: set[tuple[int, int, int]] = set()
    try:
        for future in as_completed(futures):
            index = futures[future]
            record(index, future.result())
            recorded.add(index)
    except BaseException:
        # A cell failed or we were interrupted: drop the queued cells, let the running
        # ones finish, and keep every cell that did finish.
        for future in futures:
            future.cancel()
        pool.shutdown(wait=True)
        for future, index in futures.items():
            finished = future.done() and not future.cancelled()
            if finished and index not in recorded and future.exception() is None:
                record(index, future.result())
        raise
    finally:
        pool.shutdown(wait=True)


# --------------------------------------------------------------------------- interpolation


class SuccessFunction:
    """Continuous success rate ``S(x, y, theta_z)`` interpolated from a complete map.

    Periodic in theta_z: the theta axis is padded with two wrapped cells on each side
    and every query angle is wrapped into ``[theta_0, theta_0 + 2 pi)`` before lookup,
    so ``S(x, y, t) == S(x, y, t + 2 pi)`` exactly. x and y are clamped to the grid (the
    feasible space): a target beyond it gets the rate of the nearest edge. At grid
    points the value is the measured rate. Results are clipped to ``[0, 1]`` because
    the cubic methods can overshoot between cells; linear never does.

    Args:
        smap: a complete map.
        method: any ``scipy.interpolate.RegularGridInterpolator`` method ("linear",
            "cubic", "pchip", ...).
    """

    def __init__(self, smap: SuccessMap, method: str = "linear") -> None:
        if not smap.is_complete:
            missing = int((~smap.done).sum())
            raise ValueError(
                f"cannot interpolate an incomplete map: {missing} of {smap.done.size} cells "
                "not measured; finish the build first"
            )
        grid = smap.meta.grid
        theta = np.asarray(grid.theta)
        n = len(theta)
        pad = 2
        ext = np.arange(-pad, n + pad)
        theta_ext = theta[ext % n] + 2.0 * math.pi * np.floor_divide(ext, n)
        values = smap.rates[:, :, ext % n]
        self.grid = grid
        self.method = method
        self._theta0 = float(theta[0])
        self._bounds = ((grid.x[0], grid.x[-1]), (grid.y[0], grid.y[-1]))
        self._interpolator = RegularGridInterpolator(
            (np.asarray(grid.x), np.asarray(grid.y), theta_ext), values, method=method
        )

    def __call__(
        self, x: ArrayLike, y: ArrayLike, theta_z: ArrayLike
    ) -> float | NDArray[np.float64]:
        """Success rate at targets; arguments broadcast, result has their shape."""
        arrays = []
        for name, value in (("x", x), ("y", y), ("theta_z", theta_z)):
            array = np.asarray(value, dtype=np.float64)
            if not np.isfinite(array).all():
                raise ValueError(f"{name} must be finite, got {value!r}")
            arrays.append(array)
        xs, ys, ts = np.broadcast_arrays(*arrays)
        (x_lo, x_hi), (y_lo, y_hi) = self._bounds
        points = np.stack(
            [
                np.clip(xs, x_lo, x_hi),
                np.clip(ys, y_lo, y_hi),
                self._theta0 + np.mod(ts - self._theta0, 2.0 * math.pi),
            ],
            axis=-1,
        )
        result = np.clip(self._interpolator(points.reshape(-1, 3)), 0.0, 1.0).reshape(xs.shape)
        return float(result) if result.ndim == 0 else result


# --------------------------------------------------------------------------- plotting


def plot(
    smap: SuccessMap,
    theta_slice: float = PAPER_THETA_SLICE,
    path: str | os.PathLike[str] = "success_map.png",
    *,
    resolution: int = 161,
    method: str = "linear",
    decisions: Decisions | None = None,
) -> Path:
    """Draw Fig. 8 (a, b) to a PNG: the sampled rates and a theta_z slice of S.

    With ``decisions`` (Fig. 8 (c, g)): the decided poses drawn on both panels, at their
    (x, y, theta_z) on (a) and their (x, y) on (b), circles where the low level then
    succeeded and crosses where it did not.

    (a) a 3D scatter of the measured cells at ``(x, y, theta_z)`` coloured by success
    rate; (b) the interpolated ``S(x, y, theta_slice)`` over the grid's x-y extent
    (``resolution`` x ``resolution`` samples), with the measured cells of the nearest
    sampled theta overlaid. Panel (b) needs a complete map; a partial one gets (a) only,
    with a note. Written atomically. Uses matplotlib's Agg canvas directly, so the
    process-wide pyplot backend is left alone.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if resolution < 2:
        raise ValueError(f"resolution must be >= 2, got {resolution}")
    if decisions is not None:
        decisions.check()
    theta_slice = float(theta_slice)
    if not math.isfinite(theta_slice):
        raise ValueError(f"theta_slice must be finite, got {theta_slice!r}")
    meta, grid = smap.meta, smap.meta.grid
    figure = Figure(figsize=(12.0, 5.0), layout="constrained")
    FigureCanvasAgg(figure)
    title = f"{meta.object_name}, {meta.strategy}, k_s = {meta.k_s:g}"
    figure.suptitle(f"Success-rate map: {title} ({meta.trials} trials per cell)")

    ax_a = figure.add_subplot(1, 2, 1, projection="3d")
    gx, gy, gt = np.meshgrid(grid.x, grid.y, grid.theta, indexing="ij")
    done = smap.done
    scatter = ax_a.scatter(
        gx[done],
        gy[done],
        np.degrees(gt[done]),
        c=smap.rates[done],
        cmap="viridis",
        vmin=0.0,
        vmax=1.0,
        s=18,
        depthshade=False,
    )
    ax_a.set_xlabel("x [m]")
    ax_a.set_ylabel("y [m]")
    ax_a.set_zlabel("theta_z [deg]")
    ax_a.set_title(f"(a) sampled success rate ({int(done.sum())}/{done.size} cells)")
    figure.colorbar(scatter, ax=ax_a, shrink=0.7, label="success rate")

    ax_b = figure.add_subplot(1, 2, 2)
    degrees = math.degrees(math.remainder(theta_slice, 2.0 * math.pi)) % 360.0
    if smap.is_complete:
        function = SuccessFunction(smap, method=method)
        xs = np.linspace(grid.x[0], grid.x[-1], resolution)
        ys = np.linspace(grid.y[0], grid.y[-1], resolution)
        mx, my = np.meshgrid(xs, ys, indexing="xy")
        image = ax_b.imshow(
            function(mx, my, theta_slice),
            origin="lower",
            extent=(xs[0], xs[-1], ys[0], ys[-1]),
            cmap="viridis",
            vmin=0.0,
            vmax=1.0,
            aspect="equal",
        )
        figure.colorbar(image, ax=ax_b, shrink=0.8, label="success rate")
        gaps = [abs(math.remainder(theta_slice - t, 2.0 * math.pi)) for t in grid.theta]
        nearest = int(np.argmin(gaps))
        ax_b.scatter(
            gx[:, :, nearest].ravel(),
            gy[:, :, nearest].ravel(),
            c=smap.rates[:, :, nearest].ravel(),
            cmap="viridis",
            vmin=0.0,
            vmax=1.0,
            s=14,
            edgecolors="white",
            linewidths=0.5,
            label=f"measured at theta_z = {math.degrees(grid.theta[nearest]):.0f} deg",
        )
        ax_b.legend(loc="upper right", fontsize="small")
        ax_b.set_title(f"(b) interpolated slice, theta_z = {degrees:.1f} deg")
    else:
        ax_b.text(0.5, 0.5, "map incomplete:\nno interpolated slice", ha="center", va="center")
        ax_b.set_title("(b) interpolated slice unavailable")
    ax_b.set_xlabel("x [m]")
    ax_b.set_ylabel("y [m]")
    if decisions is not None and len(decisions.xy):
        _draw_decisions(ax_a, ax_b, decisions)

    out = Path(path)
    with atomic_path(out) as tmp:
        figure.savefig(tmp, format="png", dpi=120)
    return out


class Decisions(NamedTuple):
    """Decided target poses to draw on a map: ``xy (N, 2)`` metres, ``yaw (N,)`` rad,
    ``success (N,)`` whether the low level then reached them."""

    xy: np.ndarray
    yaw: np.ndarray
    success: np.ndarray

    def check(self) -> None:
        n = len(self.xy)
        if np.shape(self.xy) != (n, 2) or np.shape(self.yaw) != (n,) or len(self.success) != n:
            raise ValueError(
                f"decisions need xy (N, 2), yaw (N,), success (N,), got {np.shape(self.xy)}, "
                f"{np.shape(self.yaw)}, {np.shape(self.success)}"
            )
        if not (np.isfinite(self.xy).all() and np.isfinite(self.yaw).all()):
            raise ValueError("decisions hold a non-finite position or yaw")


def _draw_decisions(ax_a: Any, ax_b: Any, decisions: Decisions) -> None:
    done = np.asarray(decisions.success, dtype=bool)
    degrees = np.degrees(np.mod(decisions.yaw, 2.0 * math.pi))
    for mask, marker, label in ((done, "o", "decided, reached"), (~done, "x", "decided, missed")):
        if not mask.any():
            continue
        style = {"marker": marker, "s": 22, "label": f"{label} ({int(mask.sum())})"}
        if marker == "o":
            style |= {"facecolors": "none", "edgecolors": "red"}
        else:
            style |= {"c": "red"}
        x, y = decisions.xy[mask, 0], decisions.xy[mask, 1]
        ax_a.scatter(x, y, degrees[mask], depthshade=False, **style)
        ax_b.scatter(x, y, **style)
    ax_b.legend(loc="upper right", fontsize="small")


# --------------------------------------------------------------------------- synthetic trials


def synthetic_success_probability(
    strategy: str, x: ArrayLike, y: ArrayLike, theta_z: ArrayLike
) -> float | NDArray[np.float64]:
    """An analytic stand-in for a policy, shaped like Fig. 8, for tests and demos only.

    Poke succeeds away from the bin edge; flip only near the edge, best when the yaw puts
    the object's long (x) axis along the nearest wall. Arguments broadcast; a ``float``
    comes back for scalars.
    """
    xs, ys, ts = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (x, y, theta_z)))
    edge_gap = 0.2 - np.maximum(np.abs(xs), np.abs(ys))  # distance to the feasible edge
    if strategy == "poke":
        result = 0.9 / (1.0 + np.exp(-(edge_gap - 0.04) / 0.01))
    else:
        wall_along_x = np.abs(ys) > np.abs(xs)  # nearest wall runs along x
        alignment = np.where(wall_along_x, np.abs(np.cos(ts)), np.abs(np.sin(ts)))
        result = 0.95 * np.exp(-((edge_gap / 0.04) ** 2)) * alignment
    return float(result) if result.ndim == 0 else result


def synthetic_trial(
    object_name: str,
    strategy: str,
    k_s: float,
    target: tuple[float, float, float],
    seed: int,
) -> bool:
    """A picklable trial function drawing success from :func:`synthetic_success_probability`.

    It needs no simulator, so the whole build / resume / plot pipeline can be exercised
    anywhere (``sadem success-map build --policy synthetic``).
    """
    if strategy not in ACTION_TYPES:
        raise ValueError(f"strategy must be one of {ACTION_TYPES}, got {strategy!r}")
    probability = synthetic_success_probability(strategy, *target)
    return bool(np.random.default_rng(seed).random() < probability)
