import json
import sys

import mujoco
import numpy as np
import pytest

try:
    import open3d  # noqa: F401
except ImportError as exc:  # the wheel, or the libusb-1.0 it links, is missing
    pytest.skip(f"open3d is not importable here: {exc}", allow_module_level=True)
pytest.importorskip("mink")

from sadem.cli import main
from sadem.envs.manipulate import SOFTNESS
from sadem.policies import ScriptedPolicy
from sadem.priors.grasp import is_upright
from sadem.real.cameras import Calibration, kinect_calibration, sim_calibration
from sadem.real.perception import perceive
from sadem.real.planner import PlannerConfig
from sadem.real.run import (
    OperatorStop,
    RunConfig,
    TwinCell,
    candidates,
    press,
    run_episode,
    summarize,
)
from sadem.sim.objects import get_object
from sadem.sim.rendering import RenderingUnavailable
from sadem.sim.scene import write_compliance
from sadem.sim.stiffness import softness
from sadem.tasks.manipulate import TaskConfig


@pytest.fixture(scope="module")
def cell():
    cell = TwinCell(get_object("box"), seed=0)
    try:
        cell.rig.capture()
    except RenderingUnavailable as exc:
        cell.close()
        pytest.skip(f"no OpenGL rendering here (headless: MUJOCO_GL=osmesa): {exc}")
    yield cell
    cell.close()


def _top_point(cell):
    capture = perceive(cell.rig.capture(), cell.rig.calibration)
    i = int(np.argmax(capture.object_points[:, 2]))
    return capture.object_points[i], np.array([0.0, 0.0, 1.0])


def test_staging_draws_a_resting_non_graspable_pose_inside_the_bin(cell):
    for seed in range(3):
        cell.stage(np.random.default_rng(seed), "mixed")
        pose, k_s = cell.truth()
        assert all(panel.distance(pose.pos[:2]) > 0.03 for panel in cell.panels)
        assert np.isinf(k_s) or 100.0 <= k_s <= 1000.0
        assert not is_upright(pose.quat, TaskConfig().upright_tol)


def test_a_press_measures_the_force_and_the_compression(cell):
    cell.stage(np.random.default_rng(0), "rigid")
    point, up = _top_point(cell)
    force, delta = press(cell, point, up, 1.0, RunConfig())
    # A guarded move stops within a few tenths of a newton over its target.
    assert 1.0 <= force < 2.0
    assert delta < 0.0005  # a rigid box: the arm's own travel past contact only
    # A soft box: the tool's compliant contact yields, and the arm's travel past first
    # contact is the compression, as on hardware.
    cell.k_s = 300.0
    write_compliance(cell.model, cell.k_s)
    force, delta = press(cell, point, up, 1.0, RunConfig())
    assert 1.0 <= force < 2.0
    assert delta == pytest.approx(force / 300.0, rel=0.3)
    write_compliance(cell.model, np.inf)


def test_an_episode_probes_decides_and_logs_every_step(cell, tmp_path):
    cfg = RunConfig(max_steps=2)
    record = run_episode(
        cell, cell.obj, ScriptedPolicy(), 3, np.random.default_rng(3), tmp_path, "soft", cfg=cfg
    )
    assert record.error is None
    # The probe tells the soft box from a rigid one and picks the flip.
    assert record.stiffness == "soft" and np.isfinite(record.k_s_estimate)
    assert record.k_s_estimate == pytest.approx(record.k_s, rel=0.3)
    assert record.action_type == "flip"
    folder = tmp_path / "episode_0003"
    lines = (folder / "steps.jsonl").read_text().splitlines()
    assert len(lines) == record.steps
    if lines:
        step = json.loads(lines[0])
        assert {"contact", "direction", "waypoints", "peak_force", "icp_error_mm"} <= set(step)
        assert step["icp_error_mm"] < 2.0
        assert (folder / "clouds_00.npz").is_file()
    saved = json.loads((folder / "episode.json").read_text())
    assert saved["action_type"] == "flip"
    summary = summarize([record])
    assert {"success_rate", "icp_error_mm", "icp_error_deg", "seconds_per_step"} <= set(summary)


def test_a_policy_that_observes_the_stiffness_gets_the_presses_estimate(cell, tmp_path):
    class Recording(ScriptedPolicy):
        seen: list = []

        def act(self, obs):
            self.seen.append(obs)
            return super().act(obs)

    policy = Recording()
    cfg = RunConfig(max_steps=1, observe_stiffness=True)
    record = run_episode(
        cell, cell.obj, policy, 5, np.random.default_rng(5), tmp_path, "soft", cfg=cfg
    )
    assert record.error is None and policy.seen
    assert policy.seen[0][SOFTNESS][0] == pytest.approx(softness(record.k_s_estimate))
    assert 0.0 < policy.seen[0][SOFTNESS][0] < 1.0  # a soft box
    policy.seen.clear()
    run_episode(
        cell,
        cell.obj,
        policy,
        6,
        np.random.default_rng(6),
        tmp_path,
        "soft",
        cfg=RunConfig(max_steps=1),
    )
    assert policy.seen and SOFTNESS not in policy.seen[0]


def test_an_object_out_of_view_stops_the_episode_with_the_reason(cell, tmp_path):
    class Gone(TwinCell):
        def stage(self, rng, stiffness):
            super().stage(rng, stiffness)
            q = self._qpos
            self.data.qpos[q : q + 3] = (2.0, 2.0, 0.1)  # outside the bin, out of the crop
            mujoco.mj_forward(self.model, self.data)

    cell.__class__ = Gone
    try:
        record = run_episode(
            cell, cell.obj, ScriptedPolicy(), 0, np.random.default_rng(0), tmp_path
        )
    finally:
        cell.__class__ = TwinCell
    assert record.error.startswith("PerceptionError: no object in the bin")
    assert record.success is False and record.steps == 0
    assert (tmp_path / "episode_0000" / "episode.json").is_file()


def test_dry_run_on_the_ur_prints_the_plan_and_connects_to_nothing(tmp_path, capsys, monkeypatch):
    # Without ur-rtde importable, any attempt to connect would raise ImportError.
    monkeypatch.setitem(sys.modules, "rtde_control", None)
    monkeypatch.setitem(sys.modules, "rtde_receive", None)
    code = main(
        [
            "real",
            "run",
            "--robot",
            "ur",
            "--host",
            "192.0.2.1",
            "--dry-run",
            "--scripted",
            "--out",
            str(tmp_path),
            "--json",
        ]
    )
    out = capsys.readouterr().out
    assert code == 0
    assert "dry run" in out and "moveL to" in out
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["episodes"] == 1


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--robot", "ur"], "--robot ur needs --host"),
        (["--robot", "ur", "--host", "192.0.2.1"], "use --dry-run, or --rig kinect"),
        (["--rig", "kinect"], "--rig kinect needs --calibration"),
        (["--object", "teapot"], "teapot"),
        (["--clouds", "lidar"], "lidar"),
        (["--observe", "depth"], "depth"),
    ],
)
def test_bad_real_run_arguments_are_named(argv, message, tmp_path, capsys):
    code = main(["real", "run", "--scripted", "--out", str(tmp_path), *argv])
    assert code == 2
    assert message in capsys.readouterr().err


def test_calibrate_writes_the_twins_cameras(tmp_path, capsys):
    path = tmp_path / "calibration.json"
    assert main(["real", "calibrate", "--out", str(path)]) == 0
    loaded = Calibration.load(path)
    assert loaded.names == sim_calibration().names
    np.testing.assert_allclose(
        loaded.cameras[0].world_from_camera, sim_calibration().cameras[0].world_from_camera
    )


class _FakeK4A:
    """pyk4a's surface that kinect_calibration uses, with two devices."""

    class DepthMode:
        NFOV_2X2BINNED = "nfov-binned"

    class CalibrationType:
        DEPTH = "depth"

    SERIALS = ("000111", "000222")

    @staticmethod
    def connected_device_count():
        return 2

    class Config:
        def __init__(self, **kwargs):
            self.kwargs = kwargs

    class PyK4A:
        def __init__(self, config=None, device_id=0):
            self.device_id = device_id
            self.serial = _FakeK4A.SERIALS[device_id]

        def open(self):
            pass

        def close(self):
            pass

        @property
        def calibration(self):
            device_id = self.device_id

            class _Calibration:
                def get_camera_matrix(self, kind):
                    assert kind == "depth"
                    return np.array([[252.0 + device_id, 0, 163.5], [0, 252.5, 167.0], [0, 0, 1]])

            return _Calibration()


def test_kinect_calibration_reads_factory_intrinsics_and_board_poses(tmp_path):
    poses = {c.name: c.world_from_camera.tolist() for c in sim_calibration().cameras[:2]}
    extrinsics = tmp_path / "board.json"
    extrinsics.write_text(json.dumps(poses))
    serials = {"kinect_0": "000222", "kinect_1": "000111"}
    calibration = kinect_calibration(serials, extrinsics, pyk4a=_FakeK4A)
    assert calibration.names == ("kinect_0", "kinect_1")
    assert calibration.cameras[0].fx == 253.0  # device 1 has serial 000222
    assert calibration.cameras[1].cx == 163.5
    with pytest.raises(ValueError, match=r"no pose for \['kinect_2'\]"):
        kinect_calibration(serials | {"kinect_2": "000111"}, extrinsics, pyk4a=_FakeK4A)
    with pytest.raises(ValueError, match="no connected Azure Kinect has serial '999'"):
        kinect_calibration({"kinect_0": "999"}, extrinsics, pyk4a=_FakeK4A)
    poses["kinect_0"][0][0] = 2.0  # not a rotation
    extrinsics.write_text(json.dumps(poses))
    with pytest.raises(ValueError, match="kinect_0"):
        kinect_calibration(serials, extrinsics, pyk4a=_FakeK4A)


class _PullAway:
    """Pushes at the object point lowest on a side face along its outward normal: the
    paper's start point, 3 cm behind the contact along that motion, is inside the box."""

    def act(self, obs):
        normals = np.asarray(obs["object_normals"])
        side = np.flatnonzero(np.abs(normals[:, 2]) < 0.3)
        i = int(side[np.argmin(np.asarray(obs["object_points"])[side, 2])])
        return np.r_[i, normals[i]].astype(np.float32)


class _Scored(_PullAway):
    """The same first choice, and a score map whose next-best point is a top one pushed
    level: what the run falls back on."""

    def __init__(self):
        self.maps = 0

    def point_scores(self, obs):
        self.maps += 1
        return np.asarray(obs["object_normals"])[:, 2].astype(np.float32)

    def point_params(self, obs):
        n = len(obs["object_points"])
        return np.tile(np.array([1.0, 0.0, 0.0], np.float32), (n, 1))


def test_a_contact_that_cannot_be_approached_is_refused_before_motion(cell, tmp_path):
    cfg = RunConfig(max_steps=1, planner=PlannerConfig(normal_start=False))
    record = run_episode(
        cell, cell.obj, _PullAway(), 5, np.random.default_rng(5), tmp_path, "rigid", "mesh", cfg
    )
    assert record.stop == "refused" and record.refused == 1 and record.steps == 0
    assert record.error.startswith("ApproachRefused: step 0: none of the policy's 1 best")
    (line,) = (tmp_path / "episode_0005" / "steps.jsonl").read_text().splitlines()
    step = json.loads(line)
    assert step["waypoints"] == [] and step["peak_force"] == 0.0
    assert "object" in step["refused"][0]["reason"] and "error" in step
    assert summarize([record])["stops"] == {"refused": 1}


def test_a_refused_contact_gives_way_to_the_policys_next_best_point(cell, tmp_path):
    policy = _Scored()
    cfg = RunConfig(max_steps=1, planner=PlannerConfig(normal_start=False))
    record = run_episode(
        cell, cell.obj, policy, 5, np.random.default_rng(5), tmp_path, "rigid", "mesh", cfg
    )
    assert record.error is None and record.steps == 1 and record.refused == 1
    step = json.loads((tmp_path / "episode_0005" / "steps.jsonl").read_text())
    assert step["candidate"] == 1 and step["mode"] == "top" and policy.maps == 1
    assert step["direction"] == [1.0, 0.0, 0.0]
    assert [w["label"] for w in step["waypoints"]][-1] == "home"


def test_candidates_are_the_action_then_the_score_map_and_computed_only_when_asked():
    policy = _Scored()
    obs = {
        "object_points": np.zeros((4, 3), np.float32),
        "object_normals": np.array([[0, 0, 0.1], [0, 0, 0.9], [0, 0, 0.5], [0, 0, 0.7]]),
    }
    options = candidates(policy, obs, np.array([2.0, 0.0, 1.0, 0.0]), limit=3)
    assert next(options)[0] == 2 and policy.maps == 0
    assert [i for i, _ in options] == [1, 3] and policy.maps == 1
    assert [i for i, _ in candidates(ScriptedPolicy(), obs, np.zeros(4), 5)] == [0]


def test_ctrl_c_stops_the_arm_and_records_the_episode(cell, tmp_path):
    stops = []
    real_stop, real_follow = cell.arm.stop, cell.arm.follow

    def interrupted(waypoints):
        if any(w.label == "contact" for w in waypoints):
            raise KeyboardInterrupt
        return real_follow(waypoints)

    cell.arm.follow = interrupted
    cell.arm.stop = lambda: (stops.append(True), real_stop())
    try:
        with pytest.raises(OperatorStop) as info:
            run_episode(
                cell,
                cell.obj,
                ScriptedPolicy(),
                6,
                np.random.default_rng(6),
                tmp_path,
                "rigid",
                "mesh",
                RunConfig(max_steps=2),
            )
    finally:
        del cell.arm.follow, cell.arm.stop
    assert stops and info.value.record.stop == "operator"
    saved = json.loads((tmp_path / "episode_0006" / "episode.json").read_text())
    assert saved["stop"] == "operator" and "operator" in saved["error"]
    step = json.loads((tmp_path / "episode_0006" / "steps.jsonl").read_text())
    assert step["waypoints"] and "KeyboardInterrupt" in step["error"]
