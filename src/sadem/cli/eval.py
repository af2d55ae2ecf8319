"""``sadem eval low``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from sadem.cli.args import non_negative_int, open_rerun, positive_int

SCENE_FLAGS = ("objects", "stiffness", "action_type", "layout")
SEARCHES = ("lookahead", "twin")
"""The baselines that search a simulator (``--floors`` applies to them)."""


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    ev = subparsers.add_parser("eval", help="evaluate an agent")
    sub = ev.add_subparsers(dest="target", required=True)
    low = sub.add_parser(
        "low",
        help="evaluate a low-level checkpoint (default: the shipped one) or a baseline",
        description="Evaluate a low-level policy on seeded episodes. Scene settings left out "
        "are those the checkpoint was trained on (or single / mixed / mixed / random).",
    )
    who = low.add_mutually_exclusive_group()
    who.add_argument(
        "--checkpoint",
        type=Path,
        default=None,
        help="model .zip or run directory (default: the one shipped for --objects)",
    )
    who.add_argument(
        "--baseline",
        choices=("random", "scripted", "lookahead", "twin"),
        help="a reference policy instead of an agent (lookahead: the scripted strategies "
        "improved by simulated rollouts, a privileged demonstrator; twin: the same search "
        "in a simulated twin staged from the observation alone, blind to the floor "
        "friction, the mass and the exact pose; needs the twin extra and --layout fixed)",
    )
    low.add_argument("--preset", default=None, help="expected preset of the checkpoint")
    low.add_argument("--objects", default=None, help="object set or object name")
    low.add_argument("--stiffness", default=None, help="rigid | soft | mixed")
    low.add_argument("--action-type", default=None, help="poke | flip | mixed")
    low.add_argument(
        "--layout",
        default=None,
        help="fixed | random (default: the agent's; a baseline's: the shipped agent's of the set)",
    )
    low.add_argument("--episodes", type=positive_int, default=100, help="episodes to run")
    low.add_argument("--seed", type=non_negative_int, default=0, help="seed of the first episode")
    low.add_argument(
        "--out", type=Path, default=None, help="write the result with per-episode records here"
    )
    low.add_argument(
        "--video", type=Path, default=None, metavar="DIR", help="film episodes into DIR"
    )
    low.add_argument(
        "--video-episodes",
        type=positive_int,
        default=4,
        help="how many episodes --video films and --rerun records",
    )
    low.add_argument(
        "--rerun",
        type=Path,
        default=None,
        metavar="FILE",
        help="record the first episodes in a Rerun recording FILE.rrd (the viz extra): "
        "clouds, critic scores, the chosen point and push, the target, the gripper's path",
    )
    low.add_argument(
        "--clouds",
        default="mesh",
        choices=("mesh", "twin", "twin-model"),
        help="observations: mesh (surface samples at the true pose) | twin (the real rig's "
        "simulated cameras, fused and segmented, indexed through ICP tracking) | twin-model "
        "(the twin's env cloud and ICP pose, the object model's samples at that pose)",
    )
    low.add_argument(
        "--selection",
        choices=("q1", "min", "mean"),
        default="q1",
        help="a per-point agent's greedy point scores: its first critic (the paper's), the "
        "min or the mean of its twin critics",
    )
    low.add_argument(
        "--floors",
        type=non_negative_int,
        default=None,
        metavar="K",
        help="--baseline lookahead: search blind to the episode's floor friction, rolling "
        "every action out on K floors standing for its draw (default 0: the episode's own); "
        "--baseline twin: the floors it searches on (default 8)",
    )
    low.add_argument("--json", action="store_true", help="print one JSON object")
    low.add_argument("--env", default=None, help=argparse.SUPPRESS)
    low.set_defaults(func=_eval_low)

    high = sub.add_parser(
        "high",
        help="evaluate a high-level checkpoint: map-predicted and executed success",
        description="Run SA-DEM's pipeline on seeded scenes: press, decide with the "
        "high-level agent, manipulate with the low-level agent toward the decided target. "
        "Prints the map-predicted success S of the decisions (Eq. 5), the executed success "
        "and the strategy chosen by stiffness.",
    )
    decider = high.add_mutually_exclusive_group()
    decider.add_argument(
        "--checkpoint",
        type=Path,
        default=None,
        help="high-level model .zip or run directory (default: the shipped agent)",
    )
    decider.add_argument(
        "--ablation",
        choices=("no-stiffness", "no-memory", "discrete-reward"),
        default=None,
        help="the shipped agent of one of the paper's ablations (high_no_stiffness.zip, "
        "high_no_memory.zip)",
    )
    decider.add_argument(
        "--search",
        action="store_true",
        help="decide by searching the env's own reward over every z-up decision (a "
        "privileged reference: it reads the maps and the true stiffness): the ceiling of "
        "map_success and the types the maps justify",
    )
    executor = high.add_mutually_exclusive_group()
    executor.add_argument(
        "--low-checkpoint",
        type=Path,
        default=None,
        help="low-level model (default: the one shipped for --objects)",
    )
    executor.add_argument(
        "--low-baseline",
        choices=("random", "scripted"),
        default=None,
        help="execute the decisions with a reference policy instead of a low-level agent",
    )
    high.add_argument("--objects", default=None, help="object set (default: the trained one)")
    high.add_argument("--stiffness", default="mixed", help="rigid | soft | mixed")
    high.add_argument("--layout", default=None, help="fixed | random (default: the trained one)")
    high.add_argument("--episodes", type=positive_int, default=100, help="episodes to run")
    high.add_argument("--seed", type=non_negative_int, default=0, help="seed of the first episode")
    high.add_argument("--out", type=Path, default=None, help="write the per-episode records here")
    high.add_argument("--json", action="store_true", help="print one JSON object")
    high.set_defaults(func=_eval_high)

    full = sub.add_parser(
        "full",
        help="the paper's protocol: datasets x stiffness x method, resumable and parallel",
        description="Run every cell of datasets x stiffness x methods for --episodes seeded "
        "episodes. Each cell appends one line per episode to OUT/<cell>.jsonl, so rerunning "
        "the same command continues where it stopped. With --json the last line is one "
        "JSON object: success_rate, success_rate_rigid, success_rate_soft, cells.",
    )
    full.add_argument("--dataset", default="all", help="single | cuboid | train | unseen | all")
    full.add_argument("--stiffness", default="all", help="rigid | soft | mixed | all")
    full.add_argument(
        "--method",
        action="append",
        default=None,
        help="sadem | sadem-low | hacman | regress-contact | successive-adhesive | scripted "
        "(repeatable; default sadem-low and scripted)",
    )
    full.add_argument("--episodes", type=positive_int, default=100, help="episodes per cell")
    full.add_argument("--seed", type=non_negative_int, default=3_000_000, help="first seed")
    full.add_argument("--workers", type=positive_int, default=1, help="worker processes")
    full.add_argument("--layout", default="fixed", help="fixed | random panels")
    full.add_argument(
        "--ray",
        default=None,
        metavar="ADDRESS",
        help="run the cells as Ray tasks on the cluster at ADDRESS ('local': ray.init() here)",
    )
    full.add_argument(
        "--high-checkpoint",
        default=None,
        help="high-level agent of method sadem (default: the shipped one)",
    )
    full.add_argument(
        "--low-checkpoint",
        action="append",
        default=None,
        metavar="METHOD=PATH",
        help="a low-level agent by method, e.g. hacman=runs/hacman (repeatable; sadem-low "
        "defaults to the shipped agent of each dataset, a baseline to its shipped agent)",
    )
    full.add_argument("--out", type=Path, default=Path("eval_full"), help="folder of the cells")
    full.add_argument("--json", action="store_true", help="print one JSON object last")
    full.set_defaults(func=_eval_full)


def _eval_low(args: argparse.Namespace) -> int:
    from sadem.agents.checkpoint import (
        load_low_level,
        read_meta,
        require_level,
        shipped_low_level,
    )
    from sadem.agents.config import get_preset
    from sadem.core.io import atomic_write_text
    from sadem.evaluation.rollout import evaluate, format_summary
    from sadem.policies import reference_policy
    from sadem.policies.checkpoint import CheckpointPolicy
    from sadem.training.run import MANIPULATE, RunConfig, env_factory

    if args.baseline == "lookahead" and args.clouds != "mesh":
        raise ValueError(
            f"--baseline lookahead searches in the simulator's own scene; it takes --clouds "
            f"mesh, got --clouds {args.clouds}"
        )
    if args.floors is not None and args.baseline not in SEARCHES:
        raise ValueError(
            f"--floors applies to --baseline {' or '.join(SEARCHES)}, got --floors {args.floors}"
        )
    if args.baseline == "twin" and args.floors == 0:
        raise ValueError("--baseline twin does not know the floor friction: give --floors >= 1")
    if args.baseline == "twin" and (args.layout or "fixed") != "fixed":
        raise ValueError(
            f"--baseline twin stages the bin's fixed panels; it takes --layout fixed, got "
            f"--layout {args.layout}"
        )
    if args.baseline is not None and args.selection != "q1":
        raise ValueError(f"--selection applies to a trained agent, not --baseline {args.baseline}")
    if args.baseline is not None:
        policy = None if args.baseline in SEARCHES else reference_policy(args.baseline, args.seed)
        # The twin stages the stiffness from the observation: the probe's estimate.
        agent = get_preset(
            args.preset or ("cpu-object-stiffness" if args.baseline == "twin" else "cpu")
        )
        # A baseline meets the scenes of the agent shipped for the set it is compared to.
        shipped = shipped_low_level(args.objects)
        trained_on = read_meta(shipped).trained_on if shipped.is_file() else {}
        if args.baseline == "twin":
            trained_on = {**trained_on, "layout": "fixed"}
        source = args.baseline
    else:
        path = args.checkpoint or shipped_low_level(args.objects)
        if args.checkpoint is None and not path.is_file():
            raise FileNotFoundError(
                f"no checkpoint ships in this install ({path}); give --checkpoint PATH"
            )
        checkpoint = load_low_level(path, args.preset)
        require_level(checkpoint, "low")
        if args.selection != "q1":
            if not hasattr(checkpoint.model.policy, "point_scores"):
                raise ValueError(
                    f"--selection {args.selection} scores points; checkpoint {path} "
                    f"(preset {checkpoint.meta.preset!r}) regresses contacts"
                )
            checkpoint.model.policy.selection = args.selection
        policy = CheckpointPolicy(checkpoint.model)
        space = checkpoint.model.observation_space
        agent = get_preset(
            checkpoint.meta.preset,
            n_object_points=space["object_points"].shape[0],
            n_env_points=space["env_points"].shape[0],
        )
        trained_on = checkpoint.meta.trained_on
        source = str(path)
    defaults = RunConfig().scene()
    scene = {k: getattr(args, k) or trained_on.get(k) or defaults[k] for k in SCENE_FLAGS}
    # A successive-adhesive agent is scored as it was trained: without returns.
    adhesive = trained_on.get("adhesive") == "true"
    run = RunConfig(preset=agent.name, env=args.env or MANIPULATE, adhesive=adhesive, **scene)
    env = env_factory(run, agent)()
    if args.baseline == "lookahead":
        from sadem.policies.lookahead import LookaheadPolicy

        policy = LookaheadPolicy(env.unwrapped, seed=args.seed, floors=args.floors or 0)
    if args.baseline == "twin":
        policy = _twin_policy(env, args)
    twin = None
    recording = open_rerun(args.rerun)
    try:
        if args.clouds != "mesh":
            from sadem.cli.real import require_twin

            require_twin()
            from sadem.real.source import attach_twin

            observe = "model" if args.clouds == "twin-model" else "fused"
            twin = attach_twin(env, seed=args.seed, tracked=True, observe=observe)
        result = evaluate(policy, env, args.episodes, args.seed, progress=not args.json)
        if args.video is not None:
            films = _film(env, policy, args, min(args.video_episodes, args.episodes))
        if recording is not None:
            for i in range(min(args.video_episodes, args.episodes)):
                recording.record(env, policy, args.seed + i, i)
    finally:
        if recording is not None:
            recording.close()
        if twin is not None:
            twin.close()
        if args.baseline == "twin":
            policy.close()
        env.close()
    result.update(policy=source, **scene, adhesive=adhesive, seed=args.seed, clouds=args.clouds)
    if args.baseline in SEARCHES:
        result["floors"] = policy.settings["floors"] if args.baseline == "twin" else policy.floors
    if args.baseline is None:
        result["selection"] = args.selection
    if twin is not None:
        result.update(_tracking(twin))
    if args.out is not None:
        atomic_write_text(args.out, json.dumps(result, indent=2))
    summary = {k: v for k, v in result.items() if k != "records"}
    if args.json:
        print(json.dumps(summary))
    else:
        print(format_summary(summary))
        if args.out is not None:
            print(f"written: {args.out}")
        if args.video is not None:
            print(f"videos: {', '.join(films)}")
        if recording is not None:
            print(f"recording: {recording.path}")
    return 0


def _twin_policy(env, args: argparse.Namespace):
    """``--baseline twin``: a :class:`~sadem.real.twin_policy.TwinPolicy` of the env's
    object set and cloud sizes (its own number of floors unless ``--floors`` says)."""
    from sadem.cli.real import require_twin

    require_twin()
    from sadem.real.twin_policy import TwinPolicy

    unwrapped = env.unwrapped
    return TwinPolicy(
        unwrapped.objects,
        **({} if args.floors is None else {"floors": args.floors}),
        max_steps=unwrapped.task.max_steps,
        n_object_points=unwrapped.n_object_points,
        n_env_points=unwrapped.n_env_points,
        seed=args.seed,
    )


def _tracking(source) -> dict[str, float | int]:
    """ICP pose errors over every observation of a tracked twin (median, 90th percentile)."""
    import numpy as np

    errors = np.array(source.errors)
    return {
        "icp_error_mm": float(np.median(errors[:, 0])),
        "icp_error_mm_p90": float(np.quantile(errors[:, 0], 0.9)),
        "icp_error_deg": float(np.median(errors[:, 1])),
        "icp_error_deg_p90": float(np.quantile(errors[:, 1], 0.9)),
        "icp_relocations": int(source.relocations),
        "lost_views": int(source.lost_views),
        "observations": len(errors),
    }


def _film(env, policy, args: argparse.Namespace, episodes: int) -> list[str]:
    """Film the first ``episodes`` of the evaluation again (same seeds, same episodes)."""
    from sadem.evaluation.video import EpisodeRecorder

    recorder = EpisodeRecorder(env.unwrapped)
    try:
        return [
            str(recorder.record(policy, args.seed + i, None, args.video / f"episode_{i}")[1])
            for i in range(episodes)
        ]
    finally:
        recorder.close()


def _eval_high(args: argparse.Namespace) -> int:
    import gymnasium as gym
    from tqdm.auto import tqdm

    from sadem.agents.checkpoint import (
        load_low_level,
        require_level,
        shipped_ablation,
        shipped_high_level,
        shipped_low_level,
    )
    from sadem.core.io import atomic_write_text
    from sadem.envs.decide import NormalizedDecisions
    from sadem.pipeline.episode import run_pipeline_episode, summarize
    from sadem.policies import Policy, reference_policy
    from sadem.policies.checkpoint import CheckpointPolicy
    from sadem.policies.decision_search import DecisionSearchPolicy

    if args.search:
        high = None
        objects, layout = args.objects or "train", args.layout or "fixed"
        clouds = {}
    else:
        checkpoint = args.checkpoint
        if checkpoint is None:  # a shipped agent
            ablation = args.ablation
            checkpoint = shipped_high_level() if ablation is None else shipped_ablation(ablation)
            if not checkpoint.is_file():
                raise ValueError(
                    f"no high-level agent is shipped in this install ({checkpoint.name}): "
                    "give --checkpoint"
                )
        high = load_low_level(checkpoint)
        require_level(high, "high")
        objects = args.objects or high.meta.trained_on.get("objects", "train")
        layout = args.layout or high.meta.trained_on.get("layout", "fixed")
        spaces = high.model.observation_space.spaces
        clouds = {
            "n_env_points": spaces["env_points"].shape[0],
            "n_grasp_points": spaces["grasp_points"].shape[0],
        }
    low_env: dict[str, object] = {"n_object_points": 128, "n_env_points": 128}
    if args.low_baseline is None:
        low = load_low_level(args.low_checkpoint or shipped_low_level(objects))
        require_level(low, "low")
        low_env = low.env_kwargs()
        low_policy: Policy = CheckpointPolicy(low.model)
        low_source = str(low.path)
    else:
        low_policy, low_source = reference_policy(args.low_baseline, args.seed), args.low_baseline
    decide = NormalizedDecisions(
        gym.make(
            "sadem/Decide-v0", objects=objects, stiffness=args.stiffness, layout=layout, **clouds
        )
    )
    manipulate = gym.make(
        "sadem/Manipulate-v0",
        objects=objects,
        layout=layout,
        **low_env,
    ).unwrapped
    high_policy: Policy = (
        DecisionSearchPolicy(decide.unwrapped) if high is None else CheckpointPolicy(high.model)
    )
    episodes = tqdm(range(args.episodes), desc="eval high", disable=args.json, leave=False)
    try:
        results = [
            run_pipeline_episode(decide, manipulate, high_policy, low_policy, args.seed + i)
            for i in episodes
        ]
    finally:
        decide.close()
        manipulate.close()
    summary = {
        **summarize(results),
        "checkpoint": "search" if high is None else str(high.path),
        "low_level": low_source,
        "objects": objects,
        "stiffness": args.stiffness,
        "layout": layout,
        "seed": args.seed,
    }
    if args.out is not None:
        records = [r.record() for r in results]
        atomic_write_text(args.out, json.dumps({**summary, "records": records}, indent=2))
    if args.json:
        print(json.dumps(summary))
        return 0
    for key in (
        "map_success",
        "executed_success",
        "executed_success_rigid",
        "executed_success_soft",
    ):
        value = summary[key]
        print(f"{key:<24}{'-' if value is None else f'{100 * value:.1f} %'}")
    for kind, counts in summary["type_by_stiffness"].items():
        print(f"{kind:<6} poke {counts['poke']:>4}  flip {counts['flip']:>4}")
    return 0


def _eval_full(args: argparse.Namespace) -> int:
    from sadem.evaluation.grid import DATASETS, METHODS, STIFFNESS, Cell, Checkpoints, run_grid

    def pick(value: str, choices: tuple[str, ...], name: str) -> tuple[str, ...]:
        if value == "all":
            return choices
        if value not in choices:
            raise ValueError(f"unknown {name} {value!r}; use one of {[*choices, 'all']}")
        return (value,)

    methods = tuple(args.method or ("sadem-low", "scripted"))
    for method in methods:
        pick(method, METHODS, "method")
    low = {}
    for item in args.low_checkpoint or []:
        method, _, path = item.partition("=")
        if not path:
            raise ValueError(f"--low-checkpoint takes METHOD=PATH, got {item!r}")
        low[method] = path
    cells = [
        Cell(d, s, m)
        for d in pick(args.dataset, DATASETS, "dataset")
        for s in pick(args.stiffness, STIFFNESS, "stiffness")
        for m in methods
    ]
    result = run_grid(
        cells,
        args.episodes,
        args.seed,
        args.out,
        Checkpoints(high=args.high_checkpoint, low=low),
        workers=args.workers,
        progress=not args.json,
        layout=args.layout,
        ray_address=args.ray,
    )
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"{'dataset':<8}{'stiffness':<10}{'method':<21}{'success':>8}{'rigid':>7}{'soft':>7}")
    for c in result["cells"]:
        rates = [c["success_rate"], c["success_rate_rigid"], c["success_rate_soft"]]
        text = "".join(f"{'-' if r is None else f'{r:.2f}':>7}" for r in rates)
        print(f"{c['dataset']:<8}{c['stiffness']:<10}{c['method']:<22}{text}")
    print(f"all cells: {result['success_rate']:.2f} over {result['episodes']} episodes")
    return 0
