"""How much does the hidden floor friction decide? Success per friction bin, from evals.

    sadem eval low --baseline scripted --objects single --layout fixed --episodes 800 \\
        --seed 1000000 --out scripted.json          # and --baseline lookahead, a checkpoint
    python benchmarks/friction_bins.py scripted.json lookahead.json [--bins 5] [--json]

Each episode's floor friction is drawn from the training randomization and is not in
the observation (``info["floor_friction"]``, kept in each record of ``sadem eval low
--out``). Per file this prints the success rate of rigid and soft episodes in equal bins
of that friction: a policy that reads only the observation cannot tell the bins apart,
so a rate that climbs across them is what the hidden physics decides, and the gap
between two policies in the low bins is what searching the simulator (which knows the
friction) buys there.
"""

import argparse
import json
from pathlib import Path

import numpy as np

from sadem.envs.episode import Randomization


def binned(records: list[dict], edges: np.ndarray) -> dict[str, list[dict]]:
    """Per stiffness, one ``{"low", "high", "episodes", "success_rate"}`` per bin."""
    missing = [i for i, r in enumerate(records) if r.get("floor_friction") is None]
    if missing:
        raise ValueError(
            f"record {missing[0]} has no floor_friction: evaluate again with this sadem"
        )
    mu = np.array([r["floor_friction"] for r in records])
    success = np.array([r["success"] for r in records], float)
    out = {}
    for stiffness in ("rigid", "soft"):
        kind = np.array([r["stiffness"] == stiffness for r in records])
        rows = []
        for k, (lo, hi) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
            last = k == len(edges) - 2
            inside = kind & (mu >= lo) & ((mu <= hi) if last else (mu < hi))
            rate = float(success[inside].mean()) if inside.any() else float("nan")
            rows.append(
                {
                    "low": float(lo),
                    "high": float(hi),
                    "episodes": int(inside.sum()),
                    "success_rate": rate,
                }
            )
        out[stiffness] = rows
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("evals", type=Path, nargs="+", help="sadem eval low --out files")
    parser.add_argument("--bins", type=int, default=5)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    edges = np.linspace(*Randomization().floor_friction, args.bins + 1)
    tables = {
        str(path): binned(json.loads(path.read_text())["records"], edges) for path in args.evals
    }
    if args.json:
        print(json.dumps(tables))
        return
    for path, table in tables.items():
        print(path)
        for stiffness, rows in table.items():
            cells = ", ".join(
                f"[{r['low']:.2f}, {r['high']:.2f}) {r['success_rate']:.2f} ({r['episodes']})"
                for r in rows
            )
            print(f"  {stiffness}: {cells}")


if __name__ == "__main__":
    main()
