"""The paper's evaluation protocol (Sec. V-A): datasets x stiffness x method, 100 seeded
episodes a cell, resumable and parallel.

A *method* says which low-level policy acts and where its decision (the target and the
strategy) comes from:

* ``sadem``: the whole system (:mod:`sadem.pipeline.episode`): the high-level agent
  decides after pressing the object, the low-level agent executes;
* ``sadem-low``: SA-DEM's low-level agent given the decision the paper's high level
  learns (rigid objects poked, soft ones flipped), as Manipulate-v0 draws its target;
* ``hacman``: the HACman baseline, which only pokes (no high level, no stiffness);
* ``regress-contact`` and ``successive-adhesive``: the other low-level baselines, given
  the same decision as ``sadem-low``;
* ``scripted``: the scripted strategies with that decision.

Each cell writes one JSON line per episode to ``OUT/<dataset>__<stiffness>__<method>.jsonl``
as it finishes, so a rerun of the same command continues every cell where it stopped.
Cells run in worker processes (``workers``), or as Ray tasks (``ray_address``: a
cluster's address, or ``"local"`` for ``ray.init()`` on this machine; the folder must be
shared by the nodes); episode ``i`` of a cell is reset with seed ``seed + i`` wherever it
runs, so results do not depend on how the grid was split.
"""

from __future__ import annotations

import json
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

from sadem.agents.checkpoint import (
    load_low_level,
    require_level,
    shipped,
    shipped_high_level,
    shipped_low_level,
)
from sadem.core.types import STIFFNESS_KINDS, check_choice
from sadem.envs.decide import NormalizedDecisions
from sadem.evaluation.rollout import run_episode
from sadem.pipeline.episode import run_pipeline_episode
from sadem.policies.checkpoint import CheckpointPolicy
from sadem.policies.scripted import ScriptedPolicy

DATASETS = ("single", "cuboid", "train", "unseen")
STIFFNESS = ("rigid", "soft", "mixed")
METHODS = ("sadem", "sadem-low", "hacman", "regress-contact", "successive-adhesive", "scripted")


@dataclass(frozen=True)
class Cell:
    """One cell of the grid."""

    dataset: str
    stiffness: str
    method: str

    def __post_init__(self) -> None:
        check_choice("dataset", self.dataset, DATASETS)
        check_choice("stiffness", self.stiffness, STIFFNESS)
        check_choice("method", self.method, METHODS)

    @property
    def name(self) -> str:
        return f"{self.dataset}__{self.stiffness}__{self.method}"


@dataclass(frozen=True)
class Checkpoints:
    """Where each method's agents are (``None``: not available, the cell is refused)."""

    high: str | None = None
    low: dict[str, str] | None = None
    """Low-level checkpoint by method name."""

    def low_for(self, method: str, dataset: str) -> str:
        """The low-level checkpoint of ``method``: given by its name (``sadem`` and
        ``sadem-low`` share theirs), else, for those two, the one shipped for
        ``dataset``, and for a baseline the one shipped for it (trained on the single
        object: ``successive-adhesive`` is SA-DEM's agent trained without returns)."""
        given = self.low or {}
        shared = ("sadem", "sadem-low")
        for key in (method, *(shared if method in shared else ())):
            if key in given:
                return given[key]
        if method in shared:
            return str(shipped_low_level(dataset))
        own = shipped(method.replace("-", "_"))
        if own is None:
            raise ValueError(
                f"method {method!r} needs its checkpoint (none is shipped): "
                f"--low-checkpoint {method}=PATH"
            )
        return str(own)

    def high_level(self) -> str:
        """The high-level checkpoint: the one given, else the shipped one."""
        if self.high is not None:
            return self.high
        if not shipped_high_level().is_file():
            raise ValueError(
                "method 'sadem' needs a high-level checkpoint (--high-checkpoint); none is shipped"
            )
        return str(shipped_high_level())


def episode_kind(cell: Cell, i: int) -> str:
    """The stiffness of episode ``i``: the cell's, or alternating in a mixed cell."""
    return STIFFNESS_KINDS[i % 2] if cell.stiffness == "mixed" else cell.stiffness


def decision(kind: str, method: str) -> str:
    """The strategy a method is given for an object of stiffness ``kind``."""
    if method == "hacman":
        return "poke"
    return "poke" if kind == "rigid" else "flip"


class _Runner:
    """The envs and policies of one cell, built once in the worker process."""

    def __init__(self, cell: Cell, checkpoints: Checkpoints, layout: str) -> None:
        self.cell = cell
        low_env: dict[str, Any] = {"n_object_points": 128, "n_env_points": 128}
        if cell.method == "scripted":
            self.low: Any = ScriptedPolicy()
        else:
            low = load_low_level(checkpoints.low_for(cell.method, cell.dataset))
            require_level(low, "low")
            low_env = low.env_kwargs()
            self.low = CheckpointPolicy(low.model)
        self.env = gym.make(
            "sadem/Manipulate-v0",
            objects=cell.dataset,
            layout=layout,
            adhesive=cell.method == "successive-adhesive",
            **low_env,
        ).unwrapped
        self.decide = self.high = None
        if cell.method == "sadem":
            high = load_low_level(checkpoints.high_level())
            require_level(high, "high")
            spaces = high.model.observation_space.spaces
            self.decide = NormalizedDecisions(
                gym.make(
                    "sadem/Decide-v0",
                    objects=cell.dataset,
                    layout=layout,
                    n_env_points=spaces["env_points"].shape[0],
                    n_grasp_points=spaces["grasp_points"].shape[0],
                )
            )
            self.high = CheckpointPolicy(high.model)

    def episode(self, i: int, seed: int) -> dict[str, Any]:
        kind = episode_kind(self.cell, i)
        if self.decide is not None:
            result = run_pipeline_episode(
                self.decide, self.env, self.high, self.low, seed, {"stiffness": kind}
            )
            return {
                "episode": i,
                "success": result.success,
                "stiffness": result.stiffness,
                "action_type": result.action_type,
                "steps": result.steps,
                "final_distance": result.final_distance,
                "out_of_bounds": result.out_of_bounds,
                "upright": result.upright,
                "map_success": result.map_success,
            }
        options = {"stiffness": kind, "action_type": decision(kind, self.cell.method)}
        record = run_episode(self.env, self.low, seed, options).record()
        return {"episode": i, **record}

    def close(self) -> None:
        self.env.close()
        if self.decide is not None:
            self.decide.close()


def read_cell(path: Path) -> list[dict[str, Any]]:
    """The episodes a cell file holds (a line cut short by a kill is dropped)."""
    if not path.is_file():
        return []
    rows = []
    for line in path.read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            break
    return rows


def run_cell(
    cell: Cell,
    episodes: int,
    seed: int,
    out_dir: Path,
    checkpoints: Checkpoints,
    layout: str = "fixed",
) -> dict[str, Any]:
    """Run (or continue) one cell with the panels ``layout``; returns its summary."""
    path = out_dir / f"{cell.name}.jsonl"
    done = read_cell(path)
    # Keep the file to whole lines: a kill mid-write leaves at most a partial last line.
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(json.dumps(r) + "\n" for r in done))
    if len(done) < episodes:
        runner = _Runner(cell, checkpoints, layout)
        try:
            with open(path, "a") as f:
                for i in range(len(done), episodes):
                    row = runner.episode(i, seed + i)
                    f.write(json.dumps(row) + "\n")
                    f.flush()
                    done.append(row)
        finally:
            runner.close()
    return summarize_cell(cell, done[:episodes])


def summarize_cell(cell: Cell, rows: list[dict[str, Any]]) -> dict[str, Any]:
    def rate(kind: str | None) -> float | None:
        picked = [r["success"] for r in rows if kind is None or r["stiffness"] == kind]
        return float(np.mean(picked)) if picked else None

    return {
        "dataset": cell.dataset,
        "stiffness": cell.stiffness,
        "method": cell.method,
        "episodes": len(rows),
        "success_rate": rate(None),
        "success_rate_rigid": rate("rigid"),
        "success_rate_soft": rate("soft"),
        "mean_steps": float(np.mean([r["steps"] for r in rows])) if rows else None,
    }


def run_grid(
    cells: list[Cell],
    episodes: int,
    seed: int,
    out_dir: str | Path,
    checkpoints: Checkpoints = Checkpoints(),
    workers: int = 1,
    progress: bool = True,
    layout: str = "fixed",
    ray_address: str | None = None,
) -> dict[str, Any]:
    """Every cell (in ``workers`` processes, or as Ray tasks) and the overall rates over
    all episodes: ``success_rate``, ``success_rate_rigid``, ``success_rate_soft``,
    ``episodes`` and ``cells``."""
    out_dir = Path(out_dir)
    bar = tqdm(total=len(cells), desc="cells", disable=not progress)
    summaries: dict[str, dict[str, Any]] = {}
    if ray_address is not None:
        for cell, summary in _run_on_ray(
            cells, episodes, seed, out_dir, checkpoints, layout, ray_address
        ):
            summaries[cell.name] = summary
            bar.update()
    elif workers == 1:
        for cell in cells:
            summaries[cell.name] = run_cell(cell, episodes, seed, out_dir, checkpoints, layout)
            bar.update()
    else:
        with ProcessPoolExecutor(workers) as pool:
            futures = {
                pool.submit(run_cell, c, episodes, seed, out_dir, checkpoints, layout): c
                for c in cells
            }
            for future in as_completed(futures):
                summaries[futures[future].name] = future.result()
                bar.update()
    bar.close()
    rows = [r for c in cells for r in read_cell(out_dir / f"{c.name}.jsonl")[:episodes]]

    def rate(kind: str | None) -> float | None:
        picked = [r["success"] for r in rows if kind is None or r["stiffness"] == kind]
        return float(np.mean(picked)) if picked else None

    return {
        "success_rate": rate(None),
        "success_rate_rigid": rate("rigid"),
        "success_rate_soft": rate("soft"),
        "episodes": len(rows),
        "cells": [summaries[c.name] for c in cells],
    }


def _run_on_ray(
    cells: list[Cell],
    episodes: int,
    seed: int,
    out_dir: Path,
    checkpoints: Checkpoints,
    layout: str,
    address: str,
):
    """Yield ``(cell, summary)`` as Ray tasks finish (``pip install ray``)."""
    try:
        import ray
    except ModuleNotFoundError as exc:
        raise ValueError("--ray needs Ray: pip install 'ray>=2.9'") from exc
    started = not ray.is_initialized()
    if started:
        ray.init(address=None if address == "local" else address, include_dashboard=False)
    try:
        task = ray.remote(run_cell)
        pending = {task.remote(c, episodes, seed, out_dir, checkpoints, layout): c for c in cells}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            cell = pending.pop(done[0])
            yield cell, ray.get(done[0])
    finally:
        if started:
            ray.shutdown()
