"""Time a replay batch of HybridReplayBuffer with one-step and n-step windows, and with
goal relabelling.

python benchmarks/replay_sampling.py [--points 128] [--batch 32] [--n-steps 1 3 5]
    [--relabel 0.5]

Fills a buffer with 3000 transitions of the synthetic per-point env (episodes of 10
steps) and prints the median time of ``sample(batch)`` over 5 blocks of 200 draws. The
synthetic object only translates, so every later state is upright and a relabelling
buffer relabels all it may (the worst case).
"""

import argparse
import time

import numpy as np
import torch

from sadem.agents.td3 import HybridReplayBuffer
from sadem.envs.synthetic import PerPointPushEnv


def filled(
    n_step: int, points: int, transitions: int = 3000, relabel: float = 0.0
) -> HybridReplayBuffer:
    env = PerPointPushEnv(points, points)
    buffer = HybridReplayBuffer(
        transitions,
        env.observation_space,
        env.action_space,
        "cpu",
        n_step=n_step,
        relabel_ratio=relabel,
    )
    obs = {k: np.asarray(v)[None] for k, v in env.reset(seed=0)[0].items()}
    action = np.array([[0.0, 1.0, 0.0, 0.0]], np.float32)
    for t in range(transitions):
        nxt = {k: np.asarray(v)[None] for k, v in env.reset(seed=t + 1)[0].items()}
        end = t % 10 == 9
        info = [{"TimeLimit.truncated": end}]
        buffer.add(obs, nxt, action, np.array([-0.1]), np.array([end]), info)
        obs = nxt
    return buffer


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=128)
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--n-steps", type=int, nargs="+", default=[1, 3, 5])
    parser.add_argument("--relabel", type=float, nargs="*", default=[0.5])
    args = parser.parse_args()
    torch.set_num_threads(1)
    print("| n_step | relabel | sample(batch) median (ms) |\n| --- | --- | --- |")
    settings = [(n, 0.0) for n in args.n_steps] + [(1, r) for r in args.relabel]
    for n, relabel in settings:
        buffer = filled(n, args.points, relabel=relabel)
        np.random.seed(0)
        blocks = []
        for _ in range(5):
            start = time.perf_counter()
            for _ in range(200):
                buffer.sample(args.batch)
            blocks.append((time.perf_counter() - start) / 200)
        print(f"| {n} | {relabel} | {1e3 * float(np.median(blocks)):.3f} |")


if __name__ == "__main__":
    main()
