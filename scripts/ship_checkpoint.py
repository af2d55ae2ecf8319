"""Copy a run's checkpoint into the package as a shipped agent.

    python scripts/ship_checkpoint.py RUN_DIR NAME [--steps N [N ...]]

Takes the run's latest checkpoint (or ``model_<N>.zip``; with several step counts, the
mean of their weights, ``scripts/average_checkpoints.py``), records the scene settings it
was trained on (from the run's config.json) in the checkpoint's metadata, and saves it as
``src/sadem/checkpoints/<NAME>.zip``. With NAME ``low_<set>`` (``low_single``,
``low_cuboid``), `sadem eval low --objects <set>` and `sadem demo --objects <set>` use it
by default; sets without their own checkpoint use ``low_single``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sadem.agents.checkpoint import (
    average_low_level,
    latest_checkpoint,
    load_low_level,
    save_checkpoint,
)
from sadem.training.run import load_run_config

PACKAGE_CHECKPOINTS = Path(__file__).resolve().parent.parent / "src" / "sadem" / "checkpoints"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("name", help="e.g. low_single or low_cuboid")
    parser.add_argument(
        "--steps",
        type=int,
        nargs="+",
        default=None,
        help="default: the latest; several: their mean",
    )
    args = parser.parse_args()
    run, _ = load_run_config(args.run_dir)
    if args.steps is None:
        checkpoint = load_low_level(latest_checkpoint(args.run_dir)[0])
    elif len(args.steps) == 1:
        checkpoint = load_low_level(args.run_dir / "checkpoints" / f"model_{args.steps[0]}.zip")
    else:
        paths = [args.run_dir / "checkpoints" / f"model_{steps}.zip" for steps in args.steps]
        checkpoint = average_low_level(paths)
    out = save_checkpoint(
        checkpoint.model,
        PACKAGE_CHECKPOINTS / f"{args.name}.zip",
        run.preset,
        run.trained_on(),
        checkpoint.meta.averaged_from,
    )
    source = ", ".join(checkpoint.meta.averaged_from) or str(checkpoint.path)
    steps = checkpoint.model.num_timesteps
    print(f"{source} ({steps} env steps) -> {out} ({out.stat().st_size / 1e6:.2f} MB)")


if __name__ == "__main__":
    main()
