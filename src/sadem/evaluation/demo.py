"""``sadem demo``: a low-level policy on a few random scenes, with a table, videos and
critic score maps (paper Fig. 9).

By default episodes alternate rigid and soft objects, and give rigid ones the poke
decision and soft ones the flip decision, the split that the paper's high-level agent
learns (Sec. V-A). Each episode is filmed (:mod:`sadem.evaluation.video`: a captioned
GIF or MP4 from a camera that follows the object) into ``OUT/episode_<i>.gif``. A
policy that scores points (a critic) also gets ``OUT/episode_<i>_critic.png``: the
first observation's object cloud coloured by Q, the chosen point and its push direction
marked (Fig. 9(b)). Without OpenGL the table
is still printed, and the reason there is no video is said once.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

from sadem.core.io import atomic_path
from sadem.core.types import ACTION_TYPES, STIFFNESS_KINDS, check_choice
from sadem.evaluation.rerun_log import RerunLog
from sadem.evaluation.rollout import EpisodeResult, run_episode
from sadem.evaluation.video import EpisodeRecorder, VideoConfig
from sadem.pipeline.episode import run_pipeline_episode
from sadem.policies.base import Policy
from sadem.sim.rendering import RenderingUnavailable


@dataclass(frozen=True)
class EpisodeRow:
    """One demo episode, as printed."""

    episode: int
    object: str
    stiffness: str
    action_type: str
    steps: int
    final_distance: float
    success: bool
    video: str | None
    critic_map: str | None
    decision: str | None = None
    """The high-level decision of a whole-system episode (strategy, target, map S)."""


@dataclass(frozen=True)
class DemoConfig:
    """What the demo runs: ``episodes`` scenes from ``seed`` of the ``objects`` set, with
    the observation the policy was trained on (cloud sizes, action mode, stiffness).

    ``stiffness``: ``alternate`` (rigid, soft, rigid, ...), ``rigid`` or ``soft``;
    ``action_type``: ``by-stiffness`` (rigid objects poked, soft ones flipped: the split
    the paper's high-level agent learns), ``poke`` or ``flip``; ``layout``: the panels.
    """

    episodes: int = 4
    seed: int = 2026
    objects: str = "single"
    n_object_points: int = 256
    n_env_points: int = 256
    stiffness: str = "alternate"
    action_type: str = "by-stiffness"
    layout: str = "fixed"
    action_mode: str = "point"
    observe_stiffness: bool = False
    video: VideoConfig = VideoConfig()

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {self.episodes}")
        check_choice("demo stiffness", self.stiffness, ("alternate", *STIFFNESS_KINDS))
        check_choice("demo action type", self.action_type, ("by-stiffness", *ACTION_TYPES))

    def options(self, i: int) -> dict[str, str]:
        """The reset options of episode ``i``."""
        stiffness = self.stiffness
        if stiffness == "alternate":
            stiffness = STIFFNESS_KINDS[i % 2]
        action_type = self.action_type
        if action_type == "by-stiffness":
            action_type = "poke" if stiffness == "rigid" else "flip"
        return {"stiffness": stiffness, "action_type": action_type}


def run_demo(
    policy: Policy,
    out_dir: str | Path,
    cfg: DemoConfig = DemoConfig(),
    high: Policy | None = None,
    decide: gym.Env | None = None,
    rerun: RerunLog | None = None,
) -> tuple[list[EpisodeRow], str | None]:
    """Run the demo; returns the rows and, when no video could be made, why.

    With ``rerun`` every low-level step is also logged to that Rerun recording.

    With a high-level policy ``high`` (acting on ``decide``, Decide-v0 in its action
    units) each episode is the whole system: the presses, the decision, then ``policy``
    toward the decided target (:mod:`sadem.pipeline.episode`); the episode's stiffness
    is still ``cfg``'s, the strategy and the target are the decision's.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    env = gym.make(
        "sadem/Manipulate-v0",
        objects=cfg.objects,
        layout=cfg.layout,
        action_mode=cfg.action_mode,
        n_object_points=cfg.n_object_points,
        n_env_points=cfg.n_env_points,
        observe_stiffness=cfg.observe_stiffness,
    ).unwrapped
    recorder, no_video = None, None
    rows = []
    try:
        env.reset(seed=cfg.seed)  # a scene to make the renderer for; episodes reset again
        try:
            recorder = EpisodeRecorder(env, cfg.video)
        except RenderingUnavailable as exc:
            no_video = str(exc)
        for i in range(cfg.episodes):
            maps: list[str] = []
            if rerun is not None:
                rerun.episode(i)
                rerun.policy = policy

            def critic(step, obs, action, info, i: int = i, maps: list[str] = maps) -> None:
                if step == 0 and hasattr(policy, "point_scores"):
                    maps.append(str(out_dir / f"episode_{i}_critic.png"))
                    critic_map_png(obs, policy.point_scores(obs), action, maps[-1], info)

            options, seed = cfg.options(i), cfg.seed + i
            videos: list[str] = []
            results: list[EpisodeResult] = []

            def execute(low, seed, reset, on_action=None, i=i, videos=videos, results=results):
                def both(*args, critic=critic) -> None:
                    critic(*args)
                    if rerun is not None:
                        rerun.on_action(*args)
                    if on_action is not None:
                        on_action(*args)

                if recorder is None:
                    result = run_episode(env, low, seed, reset, on_action=both)
                else:
                    result, path = recorder.record(low, seed, reset, out_dir / f"episode_{i}", both)
                    videos.append(str(path))
                results.append(result)
                if rerun is not None:
                    rerun.end(result)
                return result

            decision = None
            if high is None:
                result = execute(policy, seed, options)
            else:
                piped = run_pipeline_episode(
                    decide, env, high, policy, seed, {"stiffness": options["stiffness"]}, execute
                )
                x, y, _ = piped.planned_pos
                decision = (
                    f"{piped.action_type} to ({x:+.2f}, {y:+.2f}), S = {piped.map_success:.2f}"
                )
                result = results[0]
            info = result.info
            video = videos[0] if videos else None
            rows.append(
                EpisodeRow(
                    episode=i,
                    object=info["object"],
                    stiffness=info["stiffness"],
                    action_type=info["action_type"],
                    steps=result.steps,
                    final_distance=float(info["distance"]),
                    success=bool(info["is_success"]),
                    video=video,
                    critic_map=maps[0] if maps else None,
                    decision=decision,
                )
            )
    finally:
        if recorder is not None:
            recorder.close()
        env.close()
        if decide is not None:
            decide.close()
    return rows, no_video


def critic_map_png(
    obs: dict,
    scores: np.ndarray,
    action: np.ndarray,
    path: str | Path,
    info: dict | None = None,
) -> Path:
    """Fig. 9(b): the object cloud coloured by ``scores`` ``(N_o,)``, the chosen point
    (``action[0]``) and its push direction (``action[1:4]``) marked, the target cloud in
    blue, the floor and panel points near the object in grey, equal axis scales; the
    title names the scene when ``info`` (the env's) is given."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    points = np.asarray(obs["object_points"], dtype=np.float64)
    target = points + np.asarray(obs["goal_flow"], dtype=np.float64)
    scores = np.asarray(scores, dtype=np.float64).reshape(-1)
    if scores.shape != (len(points),):
        raise ValueError(
            f"scores must have one value per object point ({len(points)}), got {scores.shape}"
        )
    index = int(round(float(action[0])))
    direction = np.asarray(action[1:4], dtype=np.float64)
    direction = direction / max(np.linalg.norm(direction), 1e-9)
    both = np.concatenate([points, target])
    centre = both.mean(axis=0)
    half = float(np.ptp(both, axis=0).max()) / 2 + 0.03

    fig = Figure(figsize=(6.0, 5.0), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    if "env_points" in obs:
        env = np.asarray(obs["env_points"], dtype=np.float64)
        near = np.abs(env - centre).max(axis=1) <= half
        ax.scatter(*env[near].T, s=2, c="0.6", alpha=0.3, label="floor / panels")
    ax.scatter(*target.T, s=3, c="tab:blue", alpha=0.25, label="target pose")
    sc = ax.scatter(*points.T, s=7, c=scores, cmap="viridis")
    p = points[index]
    ax.scatter(*p, s=70, c="red", marker="o")
    ax.quiver(*p, *(0.06 * direction), color="red", linewidth=2)
    fig.colorbar(sc, ax=ax, shrink=0.7, pad=0.12, label="critic score Q")
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre, strict=True):
        setter(c - half, c + half)
    ax.set_box_aspect((1.0, 1.0, 1.0))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    handles, labels = ax.get_legend_handles_labels()
    handles.append(Line2D([], [], color="red", marker="o", linewidth=2))
    labels.append("chosen point and push")
    ax.legend(handles, labels, fontsize=7, loc="upper left")
    title = "critic scores of the object points"
    if info is not None:
        title = f"{info['object']}, {info['stiffness']}, {info['action_type']}: {title}"
    ax.set_title(title, fontsize=9)
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp)
    return path


def format_rows(rows: list[EpisodeRow]) -> str:
    header = f"{'ep':>3} {'object':<14}{'stiffness':<10}{'action':<7}{'steps':>6}"
    lines = [header + f"{'final dist':>12}  success"]
    for r in rows:
        lines.append(
            f"{r.episode:>3} {r.object:<14}{r.stiffness:<10}{r.action_type:<7}{r.steps:>6}"
            f"{r.final_distance * 100:>10.1f}cm  {'yes' if r.success else 'no'}"
            + (f"   decided: {r.decision}" if r.decision else "")
        )
    rate = np.mean([r.success for r in rows])
    lines.append(f"success {rate:.2f} over {len(rows)} episodes")
    return "\n".join(lines)
