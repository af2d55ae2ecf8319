"""``sadem real run``, ``sadem real replay`` and ``sadem real calibrate``: the real
pipeline, on hardware or its twin, and recorded episodes run again offline."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from sadem.cli.args import open_rerun, positive_int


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
        "waypoints, peak force; clouds_NN.npz; replay.npz, what sadem real replay needs; "
        "film.gif with --film on the twin). Ends with a summary (one JSON object with "
        "--json).",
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
        "--high-checkpoint",
        type=Path,
        help="a high-level agent (e.g. src/sadem/checkpoints/high.zip) decides the target "
        "pose and strategy from the presses, the panels and the grasp prior, instead of "
        "the stiffness rule (rigid poked, soft flipped, the suggested pose)",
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
        "--rerun",
        type=Path,
        default=None,
        metavar="FILE",
        help="record the episodes in a Rerun recording FILE.rrd (the viz extra): clouds, "
        "critic scores, the target, the chosen point and push, the arm's planned path, "
        "the outcome",
    )
    run.add_argument(
        "--out", type=Path, default=Path("runs/real"), help="run folder (episodes are added)"
    )
    run.add_argument("--json", action="store_true", help="print only the summary, as JSON")
    run.set_defaults(func=_run)

    replay = verbs.add_parser(
        "replay",
        help="run recorded episodes again offline: no robot, no cameras",
        description="Perception, ICP, the planner and the policies run again on the "
        "clouds and measurements a sadem real run recorded (each episode folder's "
        "replay.npz), with the run's settings; the records are written to OUT (never "
        "over the recording) and compared with the recorded ones, the timings aside. "
        "Ends with a summary (one JSON object with --json): same, and the first "
        "difference of each episode that differs.",
    )
    replay.add_argument("run_dir", type=Path, help="a run folder or one episode folder")
    replay.add_argument(
        "--out", type=Path, help="folder of the replayed records (default: RUN_DIR-replay)"
    )
    replay.add_argument(
        "--checkpoint",
        type=Path,
        help="low-level checkpoint to replay with (default: the one the run recorded)",
    )
    replay.add_argument(
        "--high-checkpoint",
        type=Path,
        help="high-level checkpoint to replay with (default: the one the run recorded)",
    )
    replay.add_argument(
        "--rerun",
        type=Path,
        default=None,
        metavar="FILE",
        help="record the replayed episodes in a Rerun recording FILE.rrd (the viz extra)",
    )
    replay.add_argument("--json", action="store_true", help="print only the summary, as JSON")
    replay.set_defaults(func=_replay)

    calibrate = verbs.add_parser(
        "calibrate",
        help="write a camera calibration file",
        description="--rig sim: the twin's three cameras at their known poses. --rig "
        "kinect: each device's factory intrinsics (pyk4a) with extrinsics measured from a "
        "marker board (--extrinsics: JSON of NAME -> 4x4 world_from_camera, in metres; "
        "docs/real-robot.md, 'Hardware and calibration', says how to measure them).",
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


SCRIPTED, TWIN_SEARCH = "scripted strategies", "twin search"
"""The recorded sources of the policies that are not checkpoints."""


def _policy(args: argparse.Namespace):
    from sadem.agents.checkpoint import load_low_level, require_level, shipped_low_level
    from sadem.agents.config import get_preset
    from sadem.policies.checkpoint import checkpoint_policy
    from sadem.policies.scripted import ScriptedPolicy

    if args.scripted + args.twin_search + (args.checkpoint is not None) > 1:
        raise ValueError("give one of --checkpoint, --scripted and --twin-search")
    if args.scripted:
        return ScriptedPolicy(), None, SCRIPTED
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
        return policy, {"observe_stiffness": True}, TWIN_SEARCH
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

    from sadem.real.high import load_high_level
    from sadem.real.run import CLOUDS, OperatorStop, RunConfig, run_episode, summarize
    from sadem.real.twin_policy import TwinPolicy
    from sadem.sim.objects import get_object

    if args.clouds not in CLOUDS:
        raise ValueError(f"--clouds must be one of {list(CLOUDS)}, got {args.clouds!r}")
    obj = get_object(args.object)
    policy, observed, source = _policy(args)
    high = load_high_level(args.high_checkpoint) if args.high_checkpoint is not None else None
    cfg = RunConfig(
        max_steps=1 if args.dry_run else args.max_steps, film=args.film, observe=args.observe
    )
    if observed is not None:
        cfg = dataclasses.replace(cfg, **observed)
    # Before the cell: without the viz extra the run stops here, before anything moves.
    recording = open_rerun(args.rerun, policy)
    try:
        cell = _cell(args, obj)
    except BaseException:
        if recording is not None:
            recording.close()
        raise
    log = (lambda line: None) if args.json else (lambda line: tqdm.write(line, file=sys.stderr))
    if high is not None:
        high.check_probe(cfg.probe)
    if not args.json:
        decider = f"high level {high.path}" if high is not None else "the stiffness rule"
        print(
            f"sadem real run: {args.rig} cameras, {args.robot} arm, {source}, {decider}",
            file=sys.stderr,
        )
    records = []
    interrupted = False
    try:
        bar = tqdm(range(args.episodes), desc="episodes", disable=args.json, file=sys.stderr)
        for k in bar:
            seed = args.seed + k
            if recording is not None:
                recording.episode(k)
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
                    high=high,
                    settings={"policy": source},
                    on_push=recording.on_push if recording is not None else None,
                )
            except OperatorStop as stop:
                # The arm is stopped and the episode written: summarise what ran.
                records.append(stop.record)
                if recording is not None:
                    recording.end_record(stop.record)
                interrupted = True
                print(f"sadem real run: {stop.record.error}", file=sys.stderr)
                break
            records.append(record)
            if recording is not None:
                recording.end_record(record)
            if record.error is not None and args.rig == "kinect":
                print(f"sadem real run: stopped: {record.error}", file=sys.stderr)
                break
    finally:
        cell.close()
        if isinstance(policy, TwinPolicy):
            policy.close()
        if recording is not None:
            recording.close()
    summary = summarize(records) | {
        "clouds": args.clouds,
        "policy": source,
        "high_checkpoint": high.path if high is not None else None,
    }
    if interrupted:
        summary["interrupted"] = True
    if recording is not None:
        summary["recording"] = str(recording.path)
    print(json.dumps(summary) if args.json else json.dumps(summary, indent=2))
    # 130: the shell's code for a run ended by Ctrl-C.
    return 130 if interrupted else 0


def _replay(args: argparse.Namespace) -> int:
    require_twin()
    from tqdm import tqdm

    from sadem.real.replay import compare, episode_folders, load_episode, replay_episode
    from sadem.real.run import summarize

    folders = episode_folders(args.run_dir)
    out = args.out if args.out is not None else Path(f"{args.run_dir}-replay")
    for folder in folders:
        if out.resolve() in (folder.resolve(), folder.parent.resolve()):
            raise ValueError(
                f"--out {out} would write over the recording in {folder.parent}: give "
                "another folder"
            )
    # Refuse a folder without replay data before anything runs or is written.
    settings = {folder: load_episode(folder)[1] for folder in folders}
    log = (lambda line: None) if args.json else (lambda line: tqdm.write(line, file=sys.stderr))
    lows: dict[str, object] = {}
    highs: dict[str, object] = {}
    records, differences = [], {}
    recording = open_rerun(args.rerun)
    try:
        for k, folder in enumerate(
            tqdm(folders, desc="episodes", disable=args.json, file=sys.stderr)
        ):
            recorded = settings[folder]
            key = str(args.checkpoint) if args.checkpoint is not None else str(recorded["policy"])
            if key not in lows:
                lows[key] = _replay_policy(args.checkpoint, recorded["policy"], folder)
            high = None
            high_path = args.high_checkpoint or recorded.get("high_checkpoint")
            if high_path is not None:
                if str(high_path) not in highs:
                    from sadem.real.high import load_high_level

                    highs[str(high_path)] = load_high_level(high_path)
                high = highs[str(high_path)]
            source = str(args.checkpoint) if args.checkpoint is not None else None
            on_push = None
            if recording is not None:
                recording.episode(k)
                recording.policy, on_push = lows[key], recording.on_push
            record = replay_episode(
                folder, out, lows[key], high, log=log, source=source, on_push=on_push
            )
            if recording is not None:
                recording.end_record(record)
            records.append(record)
            result = compare(folder, out / folder.name)
            if not result.same:
                differences[result.episode] = result.difference
            if not args.json:
                same = "same records" if result.same else f"differs: {result.difference}"
                print(f"{folder.name}: {same}", file=sys.stderr)
    finally:
        if recording is not None:
            recording.close()
    summary = summarize(records) | {
        "replay_of": str(args.run_dir),
        "out": str(out),
        "same": len(records) - len(differences),
        "differences": differences,
    }
    if recording is not None:
        summary["recording"] = str(recording.path)
    print(json.dumps(summary) if args.json else json.dumps(summary, indent=2))
    return 0


def _replay_policy(checkpoint: Path | None, recorded: str, folder: Path):
    """The low-level policy to replay an episode with: ``checkpoint``, else the run's
    (a checkpoint path, or the scripted strategies)."""
    from sadem.agents.checkpoint import load_low_level, require_level
    from sadem.policies.checkpoint import checkpoint_policy
    from sadem.policies.scripted import ScriptedPolicy

    if checkpoint is None and recorded == SCRIPTED:
        return ScriptedPolicy()
    if checkpoint is None and recorded == TWIN_SEARCH:
        raise ValueError(
            f"{folder} was run with --twin-search, whose searches a replay does not "
            "repeat; replay it with --checkpoint PATH"
        )
    path = checkpoint if checkpoint is not None else Path(recorded)
    if not path.exists():
        raise FileNotFoundError(
            f"{folder} was run with the low-level checkpoint {path}, which is not here: "
            "give it with --checkpoint PATH"
        )
    loaded = load_low_level(path)
    require_level(loaded, "low")
    return checkpoint_policy(loaded.model)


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
