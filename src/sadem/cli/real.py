"""``sadem real run`` and ``sadem real calibrate``: the real pipeline, on hardware or its twin."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from sadem.cli.args import positive_int


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    real = subparsers.add_parser(
        "real",
        help="the real-robot pipeline (cameras, ICP, arm) on hardware or its simulated twin",
        description="The paper's real pipeline: three depth cameras fused and segmented, "
        "the object located and tracked by ICP, stiffness probed by presses, the strategy "
        "decided, the low-level agent's pushes run by a UR arm. --rig sim --robot sim runs "
        "it all on the digital twin.",
    )
    verbs = real.add_subparsers(dest="verb", required=True)

    run = verbs.add_parser(
        "run",
        help="run episodes of the pipeline",
        description="Episodes of probe -> decide -> manipulate over the real parts. Each "
        "episode writes OUT/episode_NNNN/ (steps.jsonl: ICP pose and error, action, "
        "waypoints, peak force; clouds_NN.npz; film.gif with --film on the twin). Ends "
        "with a summary (one JSON object with --json).",
    )
    run.add_argument("--rig", default="sim", choices=("sim", "kinect"), help="cameras")
    run.add_argument("--robot", default="sim", choices=("sim", "ur"), help="arm")
    run.add_argument("--host", help="the UR controller's address (--robot ur)")
    run.add_argument(
        "--calibration",
        type=Path,
        help="camera calibration file (sadem real calibrate); the twin's by default",
    )
    run.add_argument(
        "--serials",
        help="Kinect serial numbers, NAME=SERIAL,... in calibration order (--rig kinect)",
    )
    run.add_argument(
        "--dry-run",
        action="store_true",
        help="print every planned motion and send nothing to the robot (one push per episode)",
    )
    run.add_argument("--object", default="box", help="the object in the bin (sadem objects)")
    run.add_argument("--stiffness", default="mixed", help="the twin's object: rigid | soft | mixed")
    run.add_argument("--episodes", type=positive_int, default=1, help="episodes to run")
    run.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    run.add_argument(
        "--checkpoint",
        type=Path,
        help="low-level checkpoint (file or run directory); the shipped one by default",
    )
    run.add_argument(
        "--scripted", action="store_true", help="the scripted strategies instead of an agent"
    )
    run.add_argument(
        "--twin-search",
        action="store_true",
        help="act by searching a simulated twin staged from each observation (the object "
        "located by ICP, the probed stiffness, the fixed panels, 8 floors for the unseen "
        "friction) instead of an agent: sadem eval low --baseline twin",
    )
    run.add_argument(
        "--clouds",
        default="twin",
        help="the twin's observations: twin (fused noisy clouds + ICP) | mesh (mesh "
        "samples at the true pose: the perception gap's reference)",
    )
    run.add_argument(
        "--observe",
        default="model",
        help="the object points the agent gets: model (the object's samples at the ICP "
        "pose) | fused (the cameras' points)",
    )
    run.add_argument("--max-steps", type=positive_int, default=10, help="pushes per episode")
    run.add_argument("--film", action="store_true", help="a GIF of the twin per episode")
    run.add_argument(
        "--out", type=Path, default=Path("runs/real"), help="run folder (episodes are added)"
    )
    run.add_argument("--json", action="store_true", help="print only the summary, as JSON")
    run.set_defaults(func=_run)

    calibrate = verbs.add_parser(
        "calibrate",
        help="write a camera calibration file",
        description="--rig sim: the twin's three cameras at their known poses. --rig "
        "kinect: each device's factory intrinsics (pyk4a) with extrinsics measured from a "
        "marker board (--extrinsics: JSON of NAME -> 4x4 world_from_camera, in metres; "
        "README 'The real robot and its twin' says how to measure them).",
    )
    calibrate.add_argument("--rig", default="sim", choices=("sim", "kinect"), help="cameras")
    calibrate.add_argument("--extrinsics", type=Path, help="board-measured poses (--rig kinect)")
    calibrate.add_argument("--serials", help="NAME=SERIAL,... (--rig kinect)")
    calibrate.add_argument("--out", type=Path, required=True, help="calibration file to write")
    calibrate.set_defaults(func=_calibrate)


def require_twin() -> None:
    """Import the real pipeline's parts, or say which extra installs them."""
    try:
        import sadem.real.run  # noqa: F401
    except ImportError as exc:
        raise OSError(
            f"the real pipeline needs the twin extra (pip install 'sadem[twin]': Open3D, "
            f"mink): {exc}"
        ) from exc


def _serials(text: str | None) -> dict[str, str]:
    if not text:
        raise ValueError("--rig kinect needs --serials NAME=SERIAL,... (one per camera)")
    pairs = [item.split("=", 1) for item in text.split(",") if item]
    bad = [item for item in pairs if len(item) != 2 or not all(item)]
    if bad:
        raise ValueError(f"--serials wants NAME=SERIAL,..., got {text!r}")
    return dict(pairs)


def _policy(args: argparse.Namespace):
    from sadem.agents.checkpoint import load_low_level, require_level, shipped_low_level
    from sadem.agents.config import get_preset
    from sadem.policies.checkpoint import checkpoint_policy
    from sadem.policies.scripted import ScriptedPolicy

    if args.scripted + args.twin_search + (args.checkpoint is not None) > 1:
        raise ValueError("give one of --checkpoint, --scripted and --twin-search")
    if args.scripted:
        return ScriptedPolicy(), None, "scripted strategies"
    if args.twin_search:
        from sadem.real.run import RunConfig
        from sadem.real.twin_policy import TwinPolicy

        cfg = RunConfig()
        policy = TwinPolicy(
            args.object,
            max_steps=args.max_steps,
            n_object_points=cfg.n_object_points,
            n_env_points=cfg.n_env_points,
            seed=args.seed,
        )
        return policy, {"observe_stiffness": True}, "twin search"
    path = args.checkpoint or shipped_low_level("single")
    checkpoint = load_low_level(path)
    require_level(checkpoint, "low")
    if get_preset(checkpoint.meta.preset).action_mode != "point":
        raise ValueError(
            f"checkpoint {checkpoint.path} (preset {checkpoint.meta.preset!r}) regresses "
            "contact positions; the real pipeline runs per-point agents"
        )
    kwargs = checkpoint.env_kwargs()
    observed = {k: kwargs[k] for k in ("n_object_points", "n_env_points", "observe_stiffness")}
    return checkpoint_policy(checkpoint.model), observed, str(checkpoint.path)


def _cell(args: argparse.Namespace, obj):
    import numpy as np

    from sadem.real.cameras import AzureKinectRig, Calibration
    from sadem.real.robot import TWIN_BASE, URRobot
    from sadem.real.run import HardwareCell, TwinCell
    from sadem.sim.scene import SceneConfig, sample_layout

    if args.robot == "ur" and not args.host:
        raise ValueError("--robot ur needs --host (the controller's address)")
    if args.rig == "sim":
        if args.robot == "ur" and not args.dry_run:
            raise ValueError(
                "--rig sim --robot ur would move a real arm around a simulated bin; "
                "use --dry-run, or --rig kinect"
            )
        calibration = None if args.calibration is None else Calibration.load(args.calibration)
        cell = TwinCell(obj, seed=args.seed, calibration=calibration)
        if args.robot == "ur":
            cell.robot = URRobot(args.host, dry_run=True)
        return cell
    if args.calibration is None:
        raise ValueError("--rig kinect needs --calibration FILE (sadem real calibrate)")
    if args.robot == "sim":
        raise ValueError("--rig kinect films a real bin: use --robot ur")
    calibration = Calibration.load(args.calibration)
    rig = AzureKinectRig(calibration, _serials(args.serials))
    robot = URRobot(args.host, dry_run=args.dry_run)
    panels = sample_layout(np.random.default_rng(0), "fixed", SceneConfig())
    return HardwareCell(rig, robot, TWIN_BASE, panels)


def _run(args: argparse.Namespace) -> int:
    import dataclasses

    require_twin()
    import numpy as np
    from tqdm import tqdm

    from sadem.real.run import CLOUDS, OperatorStop, RunConfig, run_episode, summarize
    from sadem.real.twin_policy import TwinPolicy
    from sadem.sim.objects import get_object

    if args.clouds not in CLOUDS:
        raise ValueError(f"--clouds must be one of {list(CLOUDS)}, got {args.clouds!r}")
    obj = get_object(args.object)
    policy, observed, source = _policy(args)
    cfg = RunConfig(
        max_steps=1 if args.dry_run else args.max_steps, film=args.film, observe=args.observe
    )
    if observed is not None:
        cfg = dataclasses.replace(cfg, **observed)
    cell = _cell(args, obj)
    log = (lambda line: None) if args.json else (lambda line: tqdm.write(line, file=sys.stderr))
    if not args.json:
        print(f"sadem real run: {args.rig} cameras, {args.robot} arm, {source}", file=sys.stderr)
    records = []
    interrupted = False
    try:
        bar = tqdm(range(args.episodes), desc="episodes", disable=args.json, file=sys.stderr)
        for k in bar:
            seed = args.seed + k
            try:
                record = run_episode(
                    cell,
                    obj,
                    policy,
                    seed,
                    np.random.default_rng(seed),
                    args.out,
                    stiffness=args.stiffness,
                    clouds=args.clouds,
                    cfg=cfg,
                    log=log,
                )
            except OperatorStop as stop:
                # The arm is stopped and the episode written: summarise what ran.
                records.append(stop.record)
                interrupted = True
                print(f"sadem real run: {stop.record.error}", file=sys.stderr)
                break
            records.append(record)
            if record.error is not None and args.rig == "kinect":
                print(f"sadem real run: stopped: {record.error}", file=sys.stderr)
                break
    finally:
        cell.close()
        if isinstance(policy, TwinPolicy):
            policy.close()
    summary = summarize(records) | {"clouds": args.clouds, "policy": source}
    if interrupted:
        summary["interrupted"] = True
    print(json.dumps(summary) if args.json else json.dumps(summary, indent=2))
    # 130: the shell's code for a run ended by Ctrl-C.
    return 130 if interrupted else 0


def _calibrate(args: argparse.Namespace) -> int:
    require_twin()
    from sadem.real.cameras import kinect_calibration, sim_calibration

    if args.rig == "sim":
        calibration = sim_calibration()
    else:
        if args.extrinsics is None:
            raise ValueError("--rig kinect needs --extrinsics FILE (board-measured poses)")
        calibration = kinect_calibration(_serials(args.serials), args.extrinsics)
    calibration.save(args.out)
    print(f"wrote {args.out}: cameras {', '.join(calibration.names)}")
    return 0
