"""The arm interface: the push plan, the limits, a UR over a fake RTDE link (which records
every call, so a dry run is shown to send nothing) and the MuJoCo twin."""

import io
import sys

import mujoco
import numpy as np
import pytest

from sadem.priors.poses import rest_height
from sadem.real.robot import (
    HOME_POSITION,
    TWIN_BASE,
    ForceLimitError,
    LimitError,
    Limits,
    ProtectiveStopError,
    PushConfig,
    Robot,
    RobotConnectionError,
    RobotError,
    SimRobot,
    UnreachableError,
    URRobot,
    Waypoint,
    bin_world,
    check_waypoints,
    contact_mode,
    plan_push,
)
from sadem.real.ur5e import HOME_JOINTS, arm_spec, dh_flange
from sadem.sim.objects import get_object
from sadem.sim.primitive import PrimitiveConfig

CFG = PushConfig()
TOP = (np.array([0.0, 0.42, 0.09]), np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]))
SIDE = (np.array([0.08, 0.42, 0.045]), np.array([1.0, 0.0, 0.0]), np.array([-1.0, 0.0, 0.0]))


def positions(plan):
    return {wp.label: wp.position for wp in plan}


# --- the plan ---------------------------------------------------------------------------


def test_contact_mode_splits_at_thirty_degrees():
    for angle, mode in ((0.0, "top"), (29.0, "top"), (31.0, "side"), (90.0, "side")):
        a = np.deg2rad(angle)
        assert contact_mode(np.array([np.sin(a), 0.0, np.cos(a)])) == mode, angle
    assert contact_mode(np.array([0.0, 0.0, -1.0])) == "side"


def test_top_contact_comes_straight_down_to_the_precontact_point():
    plan = plan_push(*TOP)
    assert [wp.label for wp in plan] == [
        "above",
        "start",
        "contact",
        "stride 1",
        "stride 2",
        "stride 3",
        "retreat",
    ]
    p = positions(plan)
    touch = TOP[0] + CFG.finger_radius * TOP[1]
    np.testing.assert_allclose(p["contact"], touch)
    np.testing.assert_allclose(p["start"], touch + CFG.precontact * TOP[1])
    # Straight down: "above" is over "start", at the transit height.
    np.testing.assert_allclose(p["above"][:2], p["start"][:2])
    assert p["above"][2] == pytest.approx(CFG.transit_height)
    for k in (1, 2, 3):
        before = p["contact"] if k == 1 else p[f"stride {k - 1}"]
        np.testing.assert_allclose(p[f"stride {k}"] - before, [0.02, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(p["retreat"], [*p["stride 3"][:2], CFG.transit_height])
    speeds = {wp.label: wp.speed for wp in plan}
    assert speeds["above"] == CFG.travel_speed
    assert speeds["stride 2"] == CFG.push_speed


def test_side_contact_starts_behind_the_contact_along_the_motion():
    contact, normal = SIDE[0], SIDE[1]
    # A push along the face (not into it) shows the offset follows the motion.
    direction = np.array([0.0, 1.0, 0.0])
    plan = plan_push(contact, normal, direction)
    p = positions(plan)
    touch = contact + CFG.finger_radius * normal
    np.testing.assert_allclose(p["start"], touch - CFG.side_offset * direction)
    np.testing.assert_allclose(p["above"][:2], p["start"][:2])
    np.testing.assert_allclose(p["stride 3"] - touch, 3 * CFG.stride * direction, atol=1e-12)
    np.testing.assert_allclose(p["back off"], p["stride 3"] - CFG.side_offset * direction)
    np.testing.assert_allclose(p["retreat"], [*p["back off"][:2], CFG.transit_height])


def test_plan_never_goes_below_the_floor_and_rejects_bad_vectors():
    plan = plan_push(np.array([0.0, 0.4, 0.0]), np.array([1.0, 0, 0.2]), np.array([-1.0, 0, -1]))
    assert min(wp.position[2] for wp in plan) >= CFG.min_tcp_z - 1e-12
    with pytest.raises(ValueError, match="normal"):
        plan_push(TOP[0], np.zeros(3), TOP[2])
    with pytest.raises(ValueError, match="direction"):
        plan_push(TOP[0], TOP[1], np.array([np.nan, 0.0, 0.0]))


# --- the limits -------------------------------------------------------------------------


def test_limit_errors_name_the_waypoint_and_the_bound():
    limits = Limits()
    plan = plan_push(*TOP)
    check_waypoints(plan, limits)
    low = plan[:2] + [Waypoint(np.array([0.0, 0.4, 0.005]), 0.05, "contact")]
    with pytest.raises(LimitError, match=r"waypoint 2 .*'contact'.*z = 0.0050 m < z min 0.0100 m"):
        check_waypoints(low, limits)
    wide = [Waypoint(np.array([0.5, 0.4, 0.2]), 0.1, "far")]
    with pytest.raises(LimitError, match=r"waypoint 0 .*'far'.*x = 0.5000 m > x max 0.3200 m"):
        check_waypoints(wide, limits)
    # The simulation's 0.4 m/s approach is too fast for the real arm's limit.
    fast = plan_push(*TOP, PushConfig.from_primitive(PrimitiveConfig()))
    with pytest.raises(LimitError, match=r"waypoint 1 .*'start'.*0.4 m/s.*max_speed"):
        check_waypoints(fast, limits)


# --- the UR over a fake RTDE link -------------------------------------------------------


class FakeUR:
    """Both RTDE interfaces of a UR controller: records every call in ``log``; each moveL
    arrives at once unless ``frozen``; ``force(n)`` is the TCP force (N, along x) after
    the n-th moveL; ``reachable(pose)`` answers the controller's IK check."""

    def __init__(self, force=lambda n: 0.0, reachable=lambda pose: True, frozen=False):
        self.log = []
        self.pose = [*HOME_POSITION, np.pi, 0.0, 0.0]
        self.moves = 0
        self.force = force
        self.reachable = reachable
        self.frozen = frozen

    def control(self, host):
        self.log.append(("RTDEControlInterface", host))
        return self

    def receive(self, host):
        self.log.append(("RTDEReceiveInterface", host))
        return self

    def moveL(self, pose, speed, acceleration, asynchronous):
        self.log.append(("moveL", list(pose), speed))
        self.moves += 1
        if not self.frozen:
            self.pose = list(pose)
        return True

    def __getattr__(self, name):
        # Any other control call (stopL, zeroFtSensor, ...) is recorded and answers None.
        if name.startswith("_"):
            raise AttributeError(name)
        return lambda *args: self.log.append((name, *args))

    def getAsyncOperationProgress(self):
        return -1

    def getInverseKinematicsHasSolution(self, pose):
        return self.reachable(pose)

    def getActualTCPPose(self):
        return list(self.pose)

    def getActualTCPForce(self):
        return [self.force(self.moves), 0.0, 0.0, 0.0, 0.0, 0.0]

    def calls(self, name):
        return [c for c in self.log if c[0] == name]


def ur(fake, **kwargs):
    return URRobot(
        "192.0.2.10",
        control_interface=fake.control,
        receive_interface=fake.receive,
        sleep=lambda s: None,
        **kwargs,
    )


def test_dry_run_prints_the_plan_and_sends_nothing():
    fake, out = FakeUR(), io.StringIO()
    robot = ur(fake, dry_run=True, out=out)
    report = robot.push(*TOP)
    robot.home()
    robot.stop()
    assert fake.log == []
    lines = out.getvalue().splitlines()
    assert len(lines) == len(plan_push(*TOP)) + 1
    assert "stride 1" in lines[3] and "at 0.030 m/s" in lines[3]
    np.testing.assert_allclose(report.positions, [wp.position for wp in plan_push(*TOP)])
    np.testing.assert_allclose(robot.tcp_position(), HOME_POSITION)
    # A dry run still checks the limits.
    with pytest.raises(LimitError, match="x max"):
        robot.move_to(np.array([1.0, 0.4, 0.2]))
    assert fake.log == []


def test_push_issues_moveL_through_the_plan_in_order():
    fake = FakeUR()
    robot = ur(fake)
    report = robot.push(*SIDE)
    plan = plan_push(*SIDE)
    moves = fake.calls("moveL")
    assert [m[1][:3] for m in moves] == [list(wp.position) for wp in plan]
    assert [m[2] for m in moves] == [wp.speed for wp in plan]
    assert all(m[1][3:] == [np.pi, 0.0, 0.0] for m in moves)
    names = [c[0] for c in fake.log]
    assert names.index("zeroFtSensor") < names.index("moveL")
    assert not fake.calls("stopL")
    np.testing.assert_allclose(report.positions, [wp.position for wp in plan])
    assert isinstance(robot, Robot)


def test_force_over_the_limit_stops_the_arm():
    # 55 N once the fifth moveL (to the second stride) is out.
    fake = FakeUR(force=lambda n: 55.0 if n >= 5 else 3.0)
    robot = ur(fake, limits=Limits(max_force=40.0))
    with pytest.raises(
        ForceLimitError, match=r"55.0 N > max_force 40.0 N .*waypoint 4 .*'stride 2'"
    ):
        robot.push(*TOP)
    names = [c[0] for c in fake.log]
    assert len(fake.calls("moveL")) == 5
    assert names[-1] == "stopL" and names.index("stopL") > max(
        i for i, n in enumerate(names) if n == "moveL"
    )


def test_nothing_moves_when_a_check_fails():
    fake = FakeUR()
    robot = ur(fake)
    with pytest.raises(LimitError, match="waypoint 0"):
        robot.move_to(np.array([0.0, 0.4, 0.8]))
    far = plan_push(*TOP)[3].position
    fake.reachable = lambda pose: not np.allclose(pose[:3], far)
    with pytest.raises(UnreachableError, match=r"waypoint 3 .*'stride 1'.*192.0.2.10"):
        robot.push(*TOP)
    assert not fake.calls("moveL")


def test_a_move_that_never_arrives_times_out_and_stops():
    fake = FakeUR(frozen=True)
    ticks = iter(np.arange(0.0, 100.0, 0.5))
    robot = ur(fake, clock=lambda: float(next(ticks)))
    with pytest.raises(RobotError, match="did not arrive in time"):
        robot.move_to(np.array([0.0, 0.3, 0.3]))
    assert fake.calls("stopL")


def test_an_unreachable_host_is_a_clear_error():
    fake = FakeUR()

    def refuse(host):
        raise RuntimeError("Connection timed out")

    with pytest.raises(RobotConnectionError, match=r"'192.0.2.10'.*control.*timed out"):
        URRobot("192.0.2.10", control_interface=refuse, receive_interface=fake.receive)
    assert fake.calls("disconnect")


def test_missing_ur_rtde_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "rtde_control", None)
    with pytest.raises(ImportError, match="pip install ur-rtde"):
        URRobot("192.0.2.10")


# --- the twin ---------------------------------------------------------------------------


def test_arm_model_has_the_ur5e_kinematics():
    model = arm_spec().compile()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    for q in [np.array(HOME_JOINTS), *rng.uniform(-3.0, 3.0, (3, 6))]:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        flange = dh_flange(q)
        np.testing.assert_allclose(data.body("flange").xpos, flange[:3, 3], atol=1e-9)
        np.testing.assert_allclose(
            data.body("flange").xmat.reshape(3, 3), flange[:3, :3], atol=1e-9
        )
    np.testing.assert_allclose(model.jnt_range[2], [-np.pi, np.pi])


@pytest.fixture(scope="module")
def twin():
    pytest.importorskip("mink")
    return SimRobot()


def test_twin_reaches_waypoints(twin):
    np.testing.assert_allclose(twin.tcp_position(), HOME_POSITION, atol=1e-3)
    targets = [(0.0, 0.42, 0.20), (0.2, 0.60, 0.03), (-0.25, 0.15, 0.10)]
    report = twin.follow([Waypoint(np.array(t), 0.15, f"t{i}") for i, t in enumerate(targets)])
    errors = np.linalg.norm(report.positions - np.array(targets), axis=1)
    assert errors.max() < 0.005, errors
    assert isinstance(twin, Robot)
    twin.home()


def test_twin_refuses_unreachable_waypoints_before_moving(twin):
    q, t = twin.joints(), twin.data.time
    # Inside the workspace box but beyond the arm's reach with the tool down.
    with pytest.raises(UnreachableError, match=r"waypoint 1 .*'too far'.*nothing was moved"):
        twin.follow(
            [
                Waypoint(np.array([0.0, 0.3, 0.3]), 0.1, "fine"),
                Waypoint(np.array([0.3, 0.74, 0.6]), 0.1, "too far"),
            ]
        )
    with pytest.raises(LimitError, match="y max"):
        twin.move_to(np.array([0.0, 0.9, 0.2]))
    np.testing.assert_array_equal(twin.joints(), q)
    assert twin.data.time == t


def test_twin_stops_on_a_force_over_the_limit():
    pytest.importorskip("mink")
    robot = SimRobot(Limits(lower=(-0.32, 0.10, -0.05), max_force=30.0))
    robot.move_to(np.array([0.0, 0.4, 0.05]))
    with pytest.raises(ForceLimitError, match="max_force 30.0 N"):
        # The fingertip pressed 2 cm into the ground plane.
        robot.move_to(np.array([0.0, 0.4, -0.01]), speed=0.05)
    assert robot.tcp_position()[2] > -0.005


def test_twin_push_moves_the_box_in_the_bin():
    pytest.importorskip("mink")
    box = get_object("box")
    robot = SimRobot(world=bin_world(box), base=TWIN_BASE)
    height = rest_height(box, np.eye(3))
    obj = robot.model.joint("object_free").qposadr[0]
    robot.data.qpos[obj : obj + 7] = [0.0, 0.0, height, 1.0, 0.0, 0.0, 0.0]
    mujoco.mj_forward(robot.model, robot.data)
    # Touch the box's -x face at mid-height and push it along world +x.
    face = np.array([box.hull_vertices[:, 0].min(), 0.0, height])
    contact = TWIN_BASE.point_to_base(face)
    normal = TWIN_BASE.vector_to_base(np.array([-1.0, 0.0, 0.0]))
    report = robot.push(contact, normal, -normal)
    moved = robot.data.qpos[obj : obj + 3] - [0.0, 0.0, height]
    # Three 2 cm strides from the touch: about 6 cm along +x, a little slip allowed.
    assert 0.045 < moved[0] < 0.065, moved
    assert abs(moved[1]) < 0.005
    assert 0.0 < report.peak_force < robot.limits.max_force


def test_missing_mink_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "mink", None)
    with pytest.raises(ImportError, match="pip install mink"):
        SimRobot()


def test_dry_run_lines_give_the_speed_and_the_force_limit():
    out = io.StringIO()
    robot = ur(FakeUR(), dry_run=True, out=out, limits=Limits(max_force=35.0))
    robot.follow(
        [
            Waypoint(np.array([0.0, 0.4, 0.2]), 0.1, "above"),
            Waypoint(np.array([0.0, 0.42, 0.2]), 0.05, "stride 1", guard=20.0),
        ]
    )
    lines = out.getvalue().splitlines()
    assert "at 0.100 m/s, stop over 35.0 N" in lines[0] and "guard" not in lines[0]
    assert lines[1].endswith("stop over 35.0 N, push guard 20.0 N")


def test_a_protective_stop_stops_the_arm_with_the_reason():
    class Stopped(FakeUR):
        def isProtectiveStopped(self):
            return self.moves >= 2

    fake = Stopped()
    robot = ur(fake)
    with pytest.raises(ProtectiveStopError, match=r"protective stop .*waypoint 1 .*pendant"):
        robot.follow(
            [
                Waypoint(np.array([0.0, 0.3, 0.3]), 0.1, "a"),
                Waypoint(np.array([0.0, 0.35, 0.3]), 0.1, "b"),
                Waypoint(np.array([0.0, 0.4, 0.3]), 0.1, "c"),
            ]
        )
    assert len(fake.calls("moveL")) == 2 and fake.calls("stopL")


def test_ctrl_c_during_a_motion_stops_the_arm_and_goes_on_up():
    class Interrupted(FakeUR):
        def getAsyncOperationProgress(self):
            raise KeyboardInterrupt

    fake = Interrupted()
    with pytest.raises(KeyboardInterrupt):
        ur(fake).move_to(np.array([0.0, 0.3, 0.3]))
    assert fake.calls("stopL")


def test_a_guarded_stride_stops_short_without_an_error():
    # 25 N from the third moveL on: the guard (20 N) ends the motion there, under the
    # 40 N limit, and the arm is stopped.
    fake = FakeUR(force=lambda n: 25.0 if n >= 3 else 0.0)
    robot = ur(fake)
    report = robot.follow(
        [
            Waypoint(np.array([0.0, 0.4, 0.2]), 0.1, "start"),
            Waypoint(np.array([0.0, 0.42, 0.2]), 0.1, "stride 1", guard=20.0),
            Waypoint(np.array([0.0, 0.44, 0.2]), 0.1, "stride 2", guard=20.0),
            Waypoint(np.array([0.0, 0.46, 0.2]), 0.1, "stride 3", guard=20.0),
        ]
    )
    assert report.guarded == 2 and len(fake.calls("moveL")) == 3 and fake.calls("stopL")
    with pytest.raises(LimitError, match="guard 50.0 N"):
        robot.follow([Waypoint(np.array([0.0, 0.4, 0.2]), 0.1, "x", guard=50.0)])


def test_the_twin_stops_a_guarded_push_into_the_ground_short():
    pytest.importorskip("mink")
    robot = SimRobot(Limits(lower=(-0.32, 0.10, -0.05)))
    robot.move_to(np.array([0.0, 0.4, 0.05]))
    report = robot.follow(
        [Waypoint(np.array([0.0, 0.4, -0.01]), 0.01, "into the ground", guard=15.0)]
    )
    assert report.guarded == 0
    assert 15.0 < report.peak_force < robot.limits.max_force
    assert report.positions[-1][2] > -0.002
