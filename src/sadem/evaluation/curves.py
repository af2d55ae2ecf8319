"""Learning curves (paper Fig. 7): success rate against env steps, from training logs.

A training run (``sadem train low``) appends one JSON line per periodic evaluation to
``RUN_DIR/evals.jsonl``: ``{"steps": ..., "success_rate": ..., "success_rate_rigid":
..., "success_rate_soft": ..., "mean_final_distance": ..., ...}``. Below the success
rates a second panel shows the mean final distance to the target, which shows progress
before the first successes do.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sadem.core.io import atomic_path

EVALS_FILE = "evals.jsonl"


@dataclass(frozen=True)
class Curve:
    """One run's evaluations: ``steps`` ``(K,)``, success rates ``(K,)`` (NaN where a
    stiffness had no episode) and mean final distances in metres (NaN where not logged)."""

    name: str
    steps: np.ndarray
    success: np.ndarray
    success_rigid: np.ndarray
    success_soft: np.ndarray
    final_distance: np.ndarray


def load_curve(run_dir: str | Path) -> Curve:
    """Read ``run_dir/evals.jsonl``; a clear error when it is missing, empty or malformed."""
    run_dir = Path(run_dir)
    path = run_dir / EVALS_FILE
    if not path.is_file():
        raise FileNotFoundError(f"no {EVALS_FILE} in {run_dir} (is it a training run directory?)")
    rows = []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
            rows.append(
                (
                    int(row["steps"]),
                    row.get("success_rate"),
                    row.get("success_rate_rigid"),
                    row.get("success_rate_soft"),
                    row.get("mean_final_distance"),
                )
            )
        except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{path}:{number} is not an evaluation record: {exc}") from exc
    if not rows:
        raise ValueError(f"{path} has no evaluations yet")
    rows.sort(key=lambda r: r[0])

    def column(k: int) -> np.ndarray:
        return np.array([np.nan if r[k] is None else float(r[k]) for r in rows])

    return Curve(run_dir.name, *(column(k) for k in range(5)))


def plot_curves(
    run_dirs: list[str | Path],
    path: str | Path,
    by_stiffness: bool = True,
    levels: dict[str, float] | None = None,
) -> Path:
    """Draw success rate against env steps for each run (Fig. 7 style) into a PNG.

    ``levels``: horizontal reference lines, e.g. ``{"scripted": 0.53}``.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    curves = [load_curve(d) for d in run_dirs]
    fig = Figure(figsize=(9.0, 5.6), dpi=120)
    FigureCanvasAgg(fig)
    ax, ax_dist = fig.subplots(2, 1, sharex=True, height_ratios=(2, 1))
    for curve in curves:
        (line,) = ax.plot(curve.steps, curve.success, marker="o", ms=3, label=f"{curve.name}")
        if by_stiffness:
            for values, style, tag in (
                (curve.success_rigid, "--", "rigid"),
                (curve.success_soft, ":", "soft"),
            ):
                if np.isfinite(values).any():
                    ax.plot(
                        curve.steps,
                        values,
                        style,
                        color=line.get_color(),
                        label=f"{curve.name} ({tag})",
                    )
        ax_dist.plot(curve.steps, 100 * curve.final_distance, color=line.get_color())
    for name, rate in (levels or {}).items():
        if not 0.0 <= rate <= 1.0:
            raise ValueError(f"reference level {name}={rate} is not a success rate in [0, 1]")
        ax.axhline(rate, color="0.4", linewidth=1.0, linestyle="-.", label=f"{name} ({rate:.2f})")
    ax.set_ylabel("success rate")
    # Margins keep lines at 0 and 1 visibly inside the panel.
    ax.set_ylim(-0.05, 1.05)
    ax.grid(alpha=0.3)
    # Beside the panel, so that no curve is hidden behind it.
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax_dist.set_xlabel("env steps")
    ax_dist.set_ylabel("mean final\ndistance [cm]")
    distances = [100 * c.final_distance[np.isfinite(c.final_distance)] for c in curves]
    top = max((float(d.max()) for d in distances if d.size), default=1.0)
    ax_dist.set_ylim(0.0, max(top, 1e-3) * 1.15)
    ax_dist.grid(alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, bbox_inches="tight")
    return path
