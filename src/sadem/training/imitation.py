"""Imitation: the low-level agent trained on demonstrations alone, without env steps.

DAgger's supervised step (Ross, Gordon and Bagnell 2011). With the lookahead's
corrections at the states a student reaches (``sadem demos build --policy corrections
--student CHECKPOINT``) it closes DAgger's loop: imitate, let the result play and be
corrected (``--student RUN_DIR/checkpoints/model_0.zip``), pool the files, imitate again.

Each update draws a batch of demonstrated transitions (the pooled files, less a held-out
tenth) and takes two terms:

* the actor's behaviour-cloning term (:meth:`~sadem.agents.td3.HybridTD3.bc_loss`,
  ``1 - cos`` of the actor's direction at the demonstrated point with the demonstrated
  one);
* each critic's selection term (:meth:`~sadem.agents.td3.HybridTD3.selection_loss`: the
  log-likelihood, under Eq. 3's selection softmax, of the points within 1 cm of the
  demonstrated one).

There is no Bellman error, so the critics' outputs become selection scores, not returns;
a run that goes on with reinforcement learning (``sadem train low --init-from``) relearns
their scale. Every ``eval_every`` updates the held-out transitions measure how often the
greedy point lies within 1 cm of the demonstrated one and the actor's direction cosine
there (``imitation.jsonl``). The run directory holds an ordinary checkpoint
(``checkpoints/model_0.zip``: no env steps), which ``sadem eval low``, ``sadem demos
build --student`` and ``sadem train low --init-from`` take.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
import torch.nn.functional as F
from tqdm.auto import tqdm

from sadem.agents.checkpoint import save_checkpoint, write_latest
from sadem.agents.config import AgentConfig, get_preset, make_model
from sadem.core.io import atomic_write_text
from sadem.core.provenance import versions
from sadem.policies.scripted import ScriptedPolicy
from sadem.training.loop import demonstration_buffer, load_networks
from sadem.training.run import CONFIG, MANIPULATE, RunConfig, make_vec

RECORDS = "imitation.jsonl"


@dataclass(frozen=True)
class ImitationConfig:
    """Settings of one imitation run (the scene and the files are in its RunConfig)."""

    updates: int = 30_000
    batch_size: int = 64
    learning_rate: float = 3e-4
    selection_weight: float = 1.0
    """Weight of the critics' selection term against the actor's behaviour cloning."""
    held_out: float = 0.1
    """Share of the transitions kept out of the updates to measure agreement on."""
    eval_every: int = 5_000
    seed: int = 0
    correction_share: float = 0.0
    """Share of every batch drawn from the transitions whose demonstrated action is not
    the scripted strategies' at the same state (:func:`differs_from_scripted`); 0: every
    row alike."""

    def __post_init__(self) -> None:
        for name in ("updates", "batch_size", "eval_every"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if not 0.0 < self.held_out < 1.0 or self.selection_weight < 0.0:
            raise ValueError(
                f"need 0 < held_out < 1 and selection_weight >= 0, got {self.held_out}, "
                f"{self.selection_weight}"
            )
        if not 0.0 <= self.correction_share <= 1.0:
            raise ValueError(f"need 0 <= correction_share <= 1, got {self.correction_share}")


def differs_from_scripted(buffer: Any) -> np.ndarray:
    """``(n,)``: the buffer's transitions whose action is not the scripted strategies' at
    the same state: another point (farther than 1 cm) or a direction turned by more than
    8 degrees (the stored clouds are float16, so equal actions are compared loosely)."""
    policy = ScriptedPolicy()
    spaces = buffer.observation_space.spaces
    n = buffer.size()
    differs = np.zeros(n, dtype=bool)
    for row in range(n):
        obs = {
            k: np.asarray(v[row, 0], dtype=spaces[k].dtype).reshape(spaces[k].shape)
            for k, v in buffer.observations.items()
        }
        scripted = np.asarray(policy.act(obs), dtype=np.float64)
        label = np.asarray(buffer.actions[row, 0], dtype=np.float64)
        points = obs["object_points"]
        apart = np.linalg.norm(points[int(round(scripted[0]))] - points[int(round(label[0]))])
        cos = scripted[1:] @ label[1:] / (np.linalg.norm(scripted[1:]) * np.linalg.norm(label[1:]))
        differs[row] = apart > 0.01 or cos < np.cos(np.radians(8.0))
    return differs


@th.no_grad()
def agreement(model: Any, batch: Any) -> dict[str, float]:
    """How the greedy policy agrees with ``batch``'s demonstrated actions: the share of
    greedy points within 1 cm of the demonstrated point, and the mean cosine of the
    actor's direction at the demonstrated point with the demonstrated one."""
    obs = model.policy.batch(batch.observations, batch.geometry)
    params, q = model.policy.point_scores(obs)
    if obs.mask is not None:
        q = q.masked_fill(~obs.mask, float("-inf"))
    near = model.near_demonstrated(batch, len(batch.actions))[:, : q.shape[-1]]
    within = near.gather(1, q.argmax(dim=-1, keepdim=True)).float().mean()
    index = batch.actions[:, :1].round().long()
    chosen = params.gather(1, index[..., None].expand(-1, -1, params.shape[-1]))[:, 0]
    cos = F.cosine_similarity(chosen, batch.actions[:, 1:], dim=-1).mean()
    return {"point_within_1cm": float(within), "direction_cos": float(cos)}


def imitate(
    run: RunConfig,
    run_dir: Path,
    config: ImitationConfig | None = None,
    agent: AgentConfig | None = None,
    init_from: Path | None = None,
    progress: bool = True,
) -> Any:
    """Train ``run.preset``'s agent (or ``agent``) on ``run``'s demonstration files alone,
    starting from fresh networks or from ``init_from``'s; write the run to ``run_dir``
    and return the model."""
    config = config or ImitationConfig()
    run_dir = Path(run_dir)
    if run.env != MANIPULATE:
        raise ValueError(f"imitation trains the low-level agent ({MANIPULATE}), not {run.env}")
    if not run.demo_files():
        raise ValueError("imitation needs demonstrations (--demos FILE [FILE ...])")
    if (run_dir / CONFIG).exists():
        raise ValueError(f"{run_dir} already holds a run")
    agent = agent or get_preset(run.preset)
    if agent.algorithm != "hybrid-td3":
        raise ValueError(f"imitation needs a per-point agent, preset {run.preset!r} is not one")
    th.manual_seed(config.seed)
    env = make_vec(run, agent, seed=run.seed)
    model = make_model(agent, env, seed=config.seed)
    env.close()
    record: dict[str, Any] = {
        "run": asdict(run),
        "agent": agent.to_dict(),
        "imitation": asdict(config),
        "versions": versions(),
    }
    if init_from is not None:
        record["init_from"] = load_networks(model, init_from, run.preset)
    buffer = demonstration_buffer(model, [Path(p) for p in run.demo_files()], run, agent)
    rng = np.random.default_rng(config.seed)
    rows = rng.permutation(buffer.size())
    n_held_out = max(1, round(config.held_out * len(rows)))
    if len(rows) - n_held_out < config.batch_size:
        raise ValueError(
            f"{len(rows)} demonstrated transitions leave fewer than a batch "
            f"({config.batch_size}) for the updates"
        )
    held_out, rows = buffer._get_samples(rows[:n_held_out]), rows[n_held_out:]  # noqa: SLF001
    record["transitions"] = {"updates": len(rows), "held_out": n_held_out}
    corrections = np.empty(0, dtype=np.int64)
    if config.correction_share > 0.0:
        corrections = rows[differs_from_scripted(buffer)[rows]]
        record["transitions"]["not_scripted"] = len(corrections)
        if not len(corrections):
            raise ValueError("no demonstrated action differs from the scripted strategies'")
    n_corrections = round(config.correction_share * config.batch_size)
    for optimizer in (model.actor.optimizer, model.critic.optimizer):
        for group in optimizer.param_groups:
            group["lr"] = config.learning_rate

    history = [{"updates": 0, **agreement(model, held_out)}]
    losses: list[float] = []
    model.policy.set_training_mode(True)
    for update in tqdm(
        range(1, config.updates + 1), desc="imitation", disable=not progress, mininterval=2
    ):
        drawn = rng.choice(rows, config.batch_size - n_corrections)
        if n_corrections:
            drawn = np.concatenate([rng.choice(corrections, n_corrections), drawn])
        batch = buffer._get_samples(drawn)  # noqa: SLF001
        obs = model.policy.batch(batch.observations, batch.geometry)

        critic_loss = config.selection_weight * model.selection_loss(obs, batch, config.batch_size)
        model.critic.optimizer.zero_grad()
        critic_loss.backward()
        model.critic.optimizer.step()

        actor_loss = model.bc_loss(obs, batch.actions, config.batch_size)
        model.actor.optimizer.zero_grad()
        actor_loss.backward()
        model.actor.optimizer.step()
        losses.append(critic_loss.item() + actor_loss.item())

        if update % config.eval_every == 0 or update == config.updates:
            model.policy.set_training_mode(False)
            history.append(
                {"updates": update, "loss": float(np.mean(losses)), **agreement(model, held_out)}
            )
            model.policy.set_training_mode(True)
            losses = []
    model.policy.set_training_mode(False)
    model.critic_target.load_state_dict(model.critic.state_dict())
    model.actor_target.load_state_dict(model.actor.state_dict())

    run_dir.mkdir(parents=True, exist_ok=True)
    checkpoint = save_checkpoint(
        model, run_dir / "checkpoints" / "model_0.zip", run.preset, run.trained_on()
    )
    atomic_write_text(run_dir / RECORDS, "".join(json.dumps(h) + "\n" for h in history))
    atomic_write_text(run_dir / CONFIG, json.dumps({**record, "agreement": history[-1]}, indent=2))
    write_latest(run_dir, checkpoint, 0)
    return model
