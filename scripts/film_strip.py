"""The README's film strip: a scripted poke and a scripted flip on the rectangular box.

    MUJOCO_GL=osmesa python scripts/film_strip.py --out docs/film_strip.png

Each row is one episode of ``sadem/Manipulate-v0`` (rigid box, fixed panels) played by
the scripted strategies and filmed by :class:`~sadem.evaluation.video.EpisodeRecorder`;
the first seed from ``--seed`` whose episode succeeds is taken, and ``--frames`` frames
evenly spaced over it are tiled left to right at ``--scale`` of the film's size.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image

from sadem.envs.manipulate import ManipulateEnv
from sadem.evaluation.video import EpisodeRecorder, VideoConfig
from sadem.policies.scripted import ScriptedPolicy


def successful_frames(action_type: str, seed: int, tries: int) -> list[np.ndarray]:
    """The frames of the first successful scripted episode of ``action_type``."""
    env = ManipulateEnv(objects="box", stiffness="rigid", action_type=action_type)
    env.reset(seed=seed)  # the recorder renders the scene once on construction
    recorder = EpisodeRecorder(env, VideoConfig(frame_every=2))
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for s in range(seed, seed + tries):
                result, _ = recorder.record(ScriptedPolicy(), s, None, Path(tmp) / "film")
                if result.info["is_success"]:
                    return recorder.frames[: -recorder.cfg.fps]  # without the held end
    finally:
        recorder.close()
        env.close()
    raise SystemExit(f"no successful {action_type} in seeds {seed}..{seed + tries - 1}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/film_strip.png"))
    parser.add_argument("--seed", type=int, default=2_000_000)
    parser.add_argument("--tries", type=int, default=20)
    parser.add_argument("--frames", type=int, default=5)
    parser.add_argument("--scale", type=float, default=0.6)
    args = parser.parse_args()
    rows = []
    for action_type in ("poke", "flip"):
        frames = successful_frames(action_type, args.seed, args.tries)
        picks = np.linspace(0, len(frames) - 1, args.frames).round().astype(int)
        tiles = []
        for i in picks:
            image = Image.fromarray(frames[i])
            size = (int(image.width * args.scale), int(image.height * args.scale))
            tiles.append(np.asarray(image.resize(size, Image.LANCZOS)))
        rows.append(np.concatenate(tiles, axis=1))
    strip = Image.fromarray(np.concatenate(rows, axis=0))
    strip = strip.quantize(colors=128)
    strip.save(args.out, optimize=True)
    print(f"{args.out}: {strip.width} x {strip.height}, {args.out.stat().st_size // 1024} kB")


if __name__ == "__main__":
    main()
