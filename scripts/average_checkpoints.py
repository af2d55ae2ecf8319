"""Average the network weights of several checkpoints of one run into one checkpoint.

    python scripts/average_checkpoints.py RUN_DIR --steps 110000 120000 130000 --out FILE

Stochastic weight averaging over a run's checkpoints (``sadem.agents.checkpoint.
average_low_level``): the greedy policy of one checkpoint swings by +-0.1 from one to
the next; the mean of several nearby ones is one policy. The file is a checkpoint like
any other (``sadem eval low --checkpoint FILE``); its metadata names the averaged files.
``scripts/ship_checkpoint.py RUN_DIR NAME --steps A B C`` ships such an average.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sadem.agents.checkpoint import average_low_level, save_checkpoint
from sadem.training.run import load_run_config


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--steps", type=int, nargs="+", required=True)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    try:
        run, _ = load_run_config(args.run_dir)
        paths = [args.run_dir / "checkpoints" / f"model_{steps}.zip" for steps in args.steps]
        averaged = average_low_level(paths)
    except (FileNotFoundError, ValueError) as exc:
        raise SystemExit(f"error: {exc}") from None
    out = save_checkpoint(
        averaged.model, args.out, run.preset, run.trained_on(), averaged.meta.averaged_from
    )
    print(f"mean of {', '.join(averaged.meta.averaged_from)} -> {out}")


if __name__ == "__main__":
    main()
