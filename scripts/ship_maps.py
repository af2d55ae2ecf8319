"""Ship a directory of measured success maps as Decide-v0's default maps.

    python scripts/ship_maps.py MAP_DIR --checkpoint src/sadem/checkpoints/low_single.zip

Every map of ``MAP_DIR`` (written by ``sadem success-map build --policy CHECKPOINT``) must
be complete and measured with a file identical to ``--checkpoint``, the low-level agent
that will execute the decisions (Sec. IV-B). Each map's ``policy`` is rewritten from the
build machine's path to ``<checkpoint name> sha256:<digest>``, and the set replaces every
map in ``src/sadem/reward/maps/``; nothing is replaced unless every map passes.
"""

from __future__ import annotations

import argparse
import hashlib
import shutil
import tempfile
from dataclasses import replace
from pathlib import Path

from sadem.core.io import written_files
from sadem.reward.success_map import SHIPPED_MAPS, SuccessMap, map_filename


def digest(path: Path) -> str:
    """The first 16 hex digits of the file's sha256."""
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("map_dir", type=Path)
    parser.add_argument("--checkpoint", type=Path, required=True)
    args = parser.parse_args()
    expected = digest(args.checkpoint)
    identity = f"{args.checkpoint.name} sha256:{expected}"  # the policy field of a shipped map
    paths = written_files(args.map_dir, "*.npz")
    if not paths:
        raise SystemExit(f"{args.map_dir} holds no map (.npz)")
    maps = []
    for path in paths:
        smap = SuccessMap.load(path)
        if not smap.is_complete:
            raise SystemExit(f"{path} is not complete ({int(smap.done.sum())} cells measured)")
        source = Path(smap.meta.policy)
        if not source.is_file() or digest(source) != expected:
            raise SystemExit(
                f"{path} was measured with policy {smap.meta.policy!r}, not with "
                f"{args.checkpoint} ({identity})"
            )
        maps.append(SuccessMap(replace(smap.meta, policy=identity), smap.successes))
    with tempfile.TemporaryDirectory(dir=SHIPPED_MAPS.parent) as staging:
        for smap in maps:
            smap.save(Path(staging) / map_filename(smap.meta))
        for old in SHIPPED_MAPS.glob("*.npz"):
            old.unlink()
        for new in sorted(Path(staging).glob("*.npz")):
            shutil.move(new, SHIPPED_MAPS / new.name)
    for smap in maps:
        rates = smap.rates
        print(
            f"{map_filename(smap.meta)}: mean {rates.mean():.3f}, best cell {rates.max():.1f} "
            f"({smap.meta.trials} trials a cell) <- {identity}"
        )


if __name__ == "__main__":
    main()
