"""Can a critic learn which of the lookahead's candidates pays, blind to the floor friction?

    python benchmarks/candidate_values.py build --out FILE [--scenes 250] [--seed 5000000]
        [--floors 4] [--candidates 23] [--steps 3]
    python benchmarks/candidate_values.py fit FILE [FILE ...] [--checkpoint CKPT]
        [--updates 3000] [--val-share 0.2] [--seed 0] [--json]

``build`` plays seeded single-set scenes (stiffness observed, as the hint students are
trained). At each of the first ``steps`` steps it rolls the scripted action and
``candidates`` of the lookahead's proposals out on ``floors`` quantile floors
(:meth:`~sadem.policies.lookahead.LookaheadPolicy.rollout`, each followed by the scripted
strategies), records the state with every candidate's share of floors on which it
succeeds, and plays the best (ties: the scripted one); a scene ends when an action
succeeds on every floor. The file is rewritten every 10 scenes and a rerun continues it.

``fit`` regresses a checkpoint's twin critics (default: the shipped ``low_single``, whose
features already read the scripted strategies' proposal) onto those shares at the
candidates (squared error, Adam, batch 32 states), holding out a share of the scenes.
Every 500 updates it reports, on the held-out states: the squared error, the mean
within-state Spearman correlation of the critics' mean with the shares, and the share of
floors won by the candidate the critic would play (its argmax where that beats the
scripted action's value by more than a margin, else the scripted one) against the
scripted action's and the best candidate's. This is the supervision a student of the
lookahead's *labels* does not get: every candidate's outcome, failures included.
"""

import argparse
import json
import time

import gymnasium as gym
import numpy as np
import torch as th
from scipy.stats import spearmanr
from tqdm import tqdm

import sadem  # noqa: F401  (registers the envs)
from sadem.agents.checkpoint import load_low_level, shipped_low_level
from sadem.core.io import atomic_path
from sadem.policies.lookahead import LookaheadPolicy
from sadem.policies.scripted import HINT, ScriptedPolicy, scripted_hint

MARGINS = (0.0, 0.05, 0.1, 0.2)
FIELDS = ("actions", "wins", "seed", "step")


def make_env() -> gym.Env:
    return gym.make(
        "sadem/Manipulate-v0",
        objects="single",
        stiffness="mixed",
        action_type="mixed",
        layout="fixed",
        n_object_points=128,
        n_env_points=128,
        observe_stiffness=True,
    )


def load(paths: list[str]) -> dict[str, np.ndarray]:
    parts = [dict(np.load(p)) for p in paths]
    floors = {int(p["floors"]) for p in parts}
    if len(floors) > 1:
        raise ValueError(f"the files were built on different numbers of floors: {sorted(floors)}")
    data = {
        k: np.concatenate([p[k] for p in parts]) for k in parts[0] if k not in ("scenes", "floors")
    }
    return {**data, "floors": floors.pop()}


def play_by_values(values: np.ndarray, share: np.ndarray, margin: float) -> tuple[float, float]:
    """``values`` and ``share`` ``(states, candidates)``, candidate 0 the scripted action:
    the mean share of the candidate played by the rule "the highest value where it beats
    the scripted one's by more than ``margin``, else the scripted one", and how often
    that is not the scripted one."""
    choice = np.where(values.max(1) - values[:, 0] > margin, values.argmax(1), 0)
    return float(share[np.arange(len(share)), choice].mean()), float((choice != 0).mean())


def build(args: argparse.Namespace) -> None:
    rows: dict[str, list] = {k: [] for k in FIELDS}
    obs_rows: dict[str, list] = {}
    done = 0
    try:
        data = dict(np.load(args.out))
        done = int(data.pop("scenes"))
        if int(data.pop("floors")) != args.floors:
            raise ValueError(f"{args.out} was built on other floors than --floors {args.floors}")
        for k, v in data.items():
            (obs_rows.setdefault(k[4:], []) if k.startswith("obs/") else rows[k]).extend(v)
    except FileNotFoundError:
        pass

    def save() -> None:
        arrays = {k: np.asarray(v) for k, v in rows.items()}
        arrays.update({f"obs/{k}": np.asarray(v) for k, v in obs_rows.items()})
        with atomic_path(args.out) as tmp, open(tmp, "wb") as f:
            np.savez(f, scenes=done, floors=args.floors, **arrays)

    env = make_env()
    base = env.unwrapped
    try:
        for seed in tqdm(range(args.seed + done, args.seed + args.scenes), desc="scenes"):
            obs, _ = env.reset(seed=seed)
            search = LookaheadPolicy(base, candidates=args.candidates, seed=seed)
            floors = base.sampler.randomization.floor_quantiles(args.floors)
            for step in range(args.steps):
                snapshot = base.snapshot()
                scripted = np.asarray(ScriptedPolicy().act(obs), np.float32)
                actions = [scripted, *search.propose(obs, scripted)]
                outcomes = [
                    [search.rollout(snapshot, obs, a, floor=mu)[0] for mu in floors]
                    for a in actions
                ]
                base.restore(snapshot)
                wins = [sum(o.success for o in row) for row in outcomes]
                distance = [np.mean([o.distance for o in row]) for row in outcomes]
                for k, v in obs.items():
                    obs_rows.setdefault(k, []).append(np.asarray(v))
                rows["actions"].append(np.stack(actions))
                rows["wins"].append(wins)
                rows["seed"].append(seed)
                rows["step"].append(step)
                best = max(range(len(actions)), key=lambda i: (wins[i], -distance[i], -i))
                if wins[best] == args.floors:
                    break
                obs, _, terminated, truncated, _ = env.step(actions[best])
                if terminated or truncated:
                    break
            done += 1
            if done % 10 == 0:
                save()
    finally:
        env.close()
        save()


def fit(args: argparse.Namespace) -> None:
    th.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    model = load_low_level(args.checkpoint or shipped_low_level("single")).model
    policy = model.policy
    data = load(args.files)
    share = data["wins"] / data["floors"]
    obs = {k[4:]: v for k, v in data.items() if k.startswith("obs/")}
    if HINT in policy.observation_space.spaces:
        keys = list(obs)
        obs[HINT] = np.stack(
            [scripted_hint({k: obs[k][i] for k in keys}) for i in range(len(share))]
        )
    scenes = np.unique(data["seed"])
    rng.shuffle(scenes)
    held = np.isin(data["seed"], scenes[: max(1, round(args.val_share * len(scenes)))])
    train_rows, val_rows = np.flatnonzero(~held), np.flatnonzero(held)

    def values(rows: np.ndarray) -> th.Tensor:
        tensors, _ = policy.obs_to_tensor({k: v[rows] for k, v in obs.items()})
        actions = th.as_tensor(data["actions"][rows], dtype=th.float32)
        index = actions[..., 0].round().long()
        return model.critic(policy.batch(tensors), actions[..., 1:], index=index)

    @th.no_grad()
    def report(update: int, loss: float | None) -> dict:
        policy.set_training_mode(False)
        q = th.cat([values(val_rows[i : i + 64]) for i in range(0, len(val_rows), 64)], 1)
        q = q.mean(0).numpy()
        policy.set_training_mode(True)
        t = share[val_rows]
        varied = t.std(1) > 0
        row = {
            "updates": update,
            "train_loss": loss,
            "mse": float(((q - t) ** 2).mean()),
            "spearman": float(
                np.mean(
                    [spearmanr(a, b).statistic for a, b in zip(q[varied], t[varied], strict=True)]
                )
            ),
            "scripted": float(t[:, 0].mean()),
            "best": float(t.max(1).mean()),
        }
        for margin in MARGINS:
            row[f"chosen_{margin}"], row[f"departs_{margin}"] = play_by_values(q, t, margin)
        return row

    history = [report(0, None)]
    optimizer = th.optim.Adam(model.critic.parameters(), lr=args.lr)
    losses = []
    started = time.time()
    policy.set_training_mode(True)
    for update in tqdm(range(1, args.updates + 1), desc="fit", disable=args.json):
        rows = rng.choice(train_rows, args.batch)
        loss = ((values(rows) - th.as_tensor(share[rows], dtype=th.float32)) ** 2).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
        if update % 500 == 0 or update == args.updates:
            history.append(report(update, float(np.mean(losses))))
            losses = []
    summary = {
        "states": {"train": len(train_rows), "held_out": len(val_rows)},
        "scenes": len(scenes),
        "seconds": round(time.time() - started),
        "history": history,
    }
    if args.json:
        print(json.dumps(summary))
        return
    print(f"{len(train_rows)} training / {len(val_rows)} held-out states of {len(scenes)} scenes")
    for row in history:
        chosen = ", ".join(
            f"m{m}: {row[f'chosen_{m}']:.3f} ({row[f'departs_{m}']:.0%})" for m in MARGINS
        )
        print(
            f"  {row['updates']:5d} updates: mse {row['mse']:.3f}, spearman "
            f"{row['spearman']:.2f}, scripted {row['scripted']:.3f}, best {row['best']:.3f}, "
            f"chosen {chosen}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build")
    b.add_argument("--out", required=True)
    b.add_argument("--scenes", type=int, default=250)
    b.add_argument("--seed", type=int, default=5_000_000)
    b.add_argument("--floors", type=int, default=4)
    b.add_argument("--candidates", type=int, default=23)
    b.add_argument("--steps", type=int, default=3)
    f = sub.add_parser("fit")
    f.add_argument("files", nargs="+")
    f.add_argument("--checkpoint", default=None)
    f.add_argument("--updates", type=int, default=3000)
    f.add_argument("--batch", type=int, default=32)
    f.add_argument("--lr", type=float, default=3e-4)
    f.add_argument("--val-share", type=float, default=0.2)
    f.add_argument("--seed", type=int, default=0)
    f.add_argument("--json", action="store_true")
    args = parser.parse_args()
    build(args) if args.command == "build" else fit(args)


if __name__ == "__main__":
    main()
