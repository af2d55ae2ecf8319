"""``sadem report``: a Markdown report of ``sadem eval full`` results.

The results table (dataset x stiffness x method: success rate with its 95 % Wilson
interval), Fig. 7(e)-style grouped bars (PNG), the strategy chosen by stiffness and the
failure modes (object lost, target not reached, ends upright off its target).
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from sadem.core.io import atomic_path, atomic_write_text
from sadem.evaluation.grid import DATASETS, METHODS, STIFFNESS, Cell, read_cell

PAPER = {
    ("unseen", "sadem"): {"rigid": 0.80, "soft": 0.62, "overall": 0.71},
    ("unseen", "hacman"): {"rigid": 0.82, "soft": 0.02},
}
"""The paper's figures (Sec. V-A, the unseen set, its Fig. 7(e) quoted in the text):
SA-DEM 71 % overall, about 80 % rigid and 62 % soft; HACman about 82 % and 2 %."""


def wilson(successes: float, n: int, z: float = 1.96) -> tuple[float, float]:
    """The 95 % Wilson score interval of a rate of ``successes`` out of ``n``."""
    if n == 0:
        return (math.nan, math.nan)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def load_cells(directories: list[str | Path]) -> dict[Cell, list[dict[str, Any]]]:
    """Every cell file in ``directories`` (the names ``sadem eval full`` writes)."""
    cells: dict[Cell, list[dict[str, Any]]] = {}
    for directory in map(Path, directories):
        if not directory.is_dir():
            raise FileNotFoundError(f"no eval full results at {directory}")
        for path in sorted(directory.glob("*__*__*.jsonl")):
            dataset, stiffness, method = path.stem.split("__")
            cells[Cell(dataset, stiffness, method)] = read_cell(path)
    if not cells:
        raise ValueError(f"no cell files (DATASET__STIFFNESS__METHOD.jsonl) in {directories}")
    return cells


def _order(cell: Cell) -> tuple[int, int, int]:
    return (
        DATASETS.index(cell.dataset),
        STIFFNESS.index(cell.stiffness),
        METHODS.index(cell.method),
    )


def write_report(directories: list[str | Path], out: str | Path) -> Path:
    """Write ``out`` (Markdown) and ``out`` with ``.png`` (the bars); returns the path."""
    cells = load_cells(directories)
    out = Path(out)
    lines = [
        "# SA-DEM evaluation",
        "",
        f"Results of `sadem eval full` in {', '.join(map(str, directories))}.",
        "",
    ]
    lines += [
        "| dataset | stiffness | method | episodes | success | 95 % interval |",
        "|---|---|---|---|---|---|",
    ]
    failures: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    chosen: dict[str, dict[str, dict[str, int]]] = defaultdict(
        lambda: defaultdict(lambda: defaultdict(int))
    )
    for cell in sorted(cells, key=_order):
        rows = cells[cell]
        wins = sum(bool(r["success"]) for r in rows)
        low, high = wilson(wins, len(rows))
        rate = wins / len(rows) if rows else math.nan
        lines.append(
            f"| {cell.dataset} | {cell.stiffness} | {cell.method} | {len(rows)} | "
            f"{rate:.2f} | {low:.2f}-{high:.2f} |"
        )
        for r in rows:
            chosen[cell.method][r["stiffness"]][r["action_type"]] += 1
            if r["success"]:
                continue
            mode = (
                "object lost"
                if r["out_of_bounds"]
                else "ends upright off its target"
                if r["upright"]
                else "target not reached"
            )
            failures[cell.method][mode] += 1
    lines += _beside_the_paper(cells)
    lines += [
        "",
        f"![success rates]({out.with_suffix('.png').name})",
        "",
        "## Strategy chosen by stiffness",
        "",
    ]
    lines += ["| method | rigid: poke / flip | soft: poke / flip |", "|---|---|---|"]
    for method in sorted(chosen, key=METHODS.index):
        by = chosen[method]
        cols = [f"{by[k]['poke']} / {by[k]['flip']}" for k in ("rigid", "soft")]
        lines.append(f"| {method} | {cols[0]} | {cols[1]} |")
    lines += [
        "",
        "## Failure modes (episodes)",
        "",
        "| method | object lost | target not reached | ends upright off its target |",
        "|---|---|---|---|",
    ]
    for method in sorted(failures, key=METHODS.index):
        f = failures[method]
        counts = [f["object lost"], f["target not reached"], f["ends upright off its target"]]
        lines.append(f"| {method} | " + " | ".join(map(str, counts)) + " |")
    _bars(cells, out.with_suffix(".png"))
    atomic_write_text(out, "\n".join(lines) + "\n")
    return out


def _beside_the_paper(cells: dict[Cell, list[dict[str, Any]]]) -> list[str]:
    """A table of the cells that the paper reports a figure for: ours beside theirs."""
    rows = []
    for (dataset, method), paper in PAPER.items():
        for kind in ("rigid", "soft", "overall"):
            if kind not in paper:
                continue
            stiffness = "mixed" if kind == "overall" else kind
            found = cells.get(Cell(dataset, stiffness, method))
            if not found:
                continue
            rate = sum(bool(r["success"]) for r in found) / len(found)
            rows.append(
                f"| {dataset} | {stiffness} | {method} | {len(found)} | {rate:.2f} | "
                f"{paper[kind]:.2f} |"
            )
    if not rows:
        return []
    return [
        "",
        "## Beside the paper",
        "",
        "The paper gives figures for the unseen set only (Sec. V-A).",
        "",
        "| dataset | stiffness | method | episodes | ours | paper |",
        "|---|---|---|---|---|---|",
        *rows,
    ]


def _bars(cells: dict[Cell, list[dict[str, Any]]], path: Path) -> None:
    """Fig. 7(e): one group per dataset x stiffness, one bar per method, with intervals."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    groups = sorted(
        {(c.dataset, c.stiffness) for c in cells},
        key=lambda g: (DATASETS.index(g[0]), STIFFNESS.index(g[1])),
    )
    methods = sorted({c.method for c in cells}, key=METHODS.index)
    fig = Figure(figsize=(max(6.0, 1.2 * len(groups) * max(1, len(methods)) / 2), 4.0), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    width = 0.8 / len(methods)
    for k, method in enumerate(methods):
        rates, errors = [], [[], []]
        for dataset, stiffness in groups:
            rows = cells.get(Cell(dataset, stiffness, method), [])
            wins = sum(bool(r["success"]) for r in rows)
            rate = wins / len(rows) if rows else np.nan
            low, high = wilson(wins, len(rows))
            rates.append(rate)
            errors[0].append(rate - low if rows else 0.0)
            errors[1].append(high - rate if rows else 0.0)
        x = np.arange(len(groups)) + (k - (len(methods) - 1) / 2) * width
        ax.bar(x, rates, width, yerr=errors, capsize=2, label=method)
    ax.set_xticks(np.arange(len(groups)), [f"{d}\n{s}" for d, s in groups], fontsize=8)
    ax.set_ylim(0.0, 1.05)
    ax.set_ylabel("success rate")
    ax.legend(fontsize=7)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp)
