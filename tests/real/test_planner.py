"""The arm's approach planner: paths that keep clear of object, panels and floor, checked
by running them on the UR5e twin and measuring the tool's distances in the twin's own
model; refusals with reasons; the policy's next-best contacts."""

import mujoco
import numpy as np
import pytest

from sadem.core.geometry import Pose, mat_to_quat, rot_z
from sadem.priors.poses import rest_height
from sadem.real.planner import (
    ApproachPlanner,
    ApproachRefused,
    PlannerConfig,
    fitted_panels,
)
from sadem.real.robot import HOME_POSITION, TWIN_BASE, PushConfig, SimRobot, bin_world
from sadem.sim.objects import get_object
from sadem.sim.scene import SceneConfig, sample_layout

BOX = get_object("box")
PANELS = sample_layout(np.random.default_rng(0), "fixed", SceneConfig())
PUSH = PushConfig(approach_speed=0.2, push_speed=0.2)
LYING = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def lying(x: float, y: float, yaw: float = 0.0) -> Pose:
    rot = rot_z(yaw) @ LYING
    return Pose(np.array([x, y, rest_height(BOX, rot)]), mat_to_quat(rot))


def planner(pose: Pose, cfg: PlannerConfig | None = None) -> ApproachPlanner:
    cfg = cfg if cfg is not None else PlannerConfig()
    p = ApproachPlanner(BOX, PANELS, TWIN_BASE, PUSH, HOME_POSITION, cfg=cfg)
    p.set_pose(pose)
    return p


def face_point(pose: Pose, axis: int, sign: float, height: float = 0.5):
    """A contact on the box's face whose outward normal is world ``sign * axis``."""
    world = BOX.hull_vertices @ pose.rot.T + pose.pos
    normal = np.zeros(3)
    normal[axis] = sign
    point = pose.pos.copy()
    point[axis] = world[:, axis].max() if sign > 0 else world[:, axis].min()
    if axis != 2:
        point[2] = world[:, 2].min() + height * np.ptp(world[:, 2])
    return point, normal


def test_a_side_contact_comes_down_beside_the_object_and_pushes_along_the_motion():
    pose = lying(0.0, 0.0)
    point, normal = face_point(pose, 0, -1.0)
    plan = planner(pose).plan(point, normal, -normal, np.asarray(HOME_POSITION))
    labels = [w.label for w in plan.waypoints]
    assert labels[0] == "above" and labels[-1] == "home"
    assert labels[labels.index("start") + 1] == "contact"
    assert plan.mode == "side" and plan.start == "mode"
    where = {w.label: TWIN_BASE.point_to_world(w.position) for w in plan.waypoints}
    # Down at the start, 3 cm behind the contact along the push, outside the hull.
    np.testing.assert_allclose(where["above"][:2], where["start"][:2], atol=1e-9)
    assert where["start"][0] < point[0] - 0.02
    assert where["above"][2] >= PUSH.transit_height
    assert all(w.guard == PUSH.push_guard for w in plan.waypoints if "stride" in w.label)
    assert plan.clearance["object"] > -PlannerConfig().contact_tolerance
    assert plan.clearance["panel"] >= PlannerConfig().margin


def test_the_clear_height_rises_over_a_standing_object():
    standing = Pose(
        np.array([0.0, 0.0, 0.08]), mat_to_quat(np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0.0]]))
    )
    p = planner(standing)
    assert p.clear_height() == pytest.approx(0.16 + 0.01 + PlannerConfig().clear_margin)
    assert planner(lying(0.0, 0.0)).clear_height() == pytest.approx(PUSH.transit_height)


def test_a_start_behind_the_object_against_a_panel_is_refused_with_the_reason():
    # The box 1 cm from the +x panel's inner face: no room behind its +x face for the
    # finger, whichever start point.
    panel_face = 0.24
    x = panel_face - 0.01 - np.ptp((BOX.hull_vertices @ LYING.T)[:, 0]) / 2
    pose = lying(x, 0.0)
    point, normal = face_point(pose, 0, 1.0)
    with pytest.raises(ApproachRefused, match=r"mode start .*panel.*normal start .*panel.*nothing"):
        planner(pose).plan(point, normal, -normal, np.asarray(HOME_POSITION))


def test_a_start_inside_the_object_falls_back_to_the_simulators_precontact_point():
    # Pulling away from the face: 3 cm behind along the motion is inside the box.
    pose = lying(0.0, 0.0)
    point, normal = face_point(pose, 0, -1.0)
    plan = planner(pose).plan(point, normal, normal, np.asarray(HOME_POSITION))
    assert plan.start == "normal"
    with pytest.raises(ApproachRefused, match="mode start .*object"):
        planner(pose, PlannerConfig(normal_start=False)).plan(
            point, normal, normal, np.asarray(HOME_POSITION)
        )


def test_fitted_faces_move_the_panels():
    class Face:
        def __init__(self, normal, offset):
            self.normal, self.offset = np.asarray(normal, float), offset

        def distance(self, points):
            return np.asarray(points) @ self.normal + self.offset

    # The +y panel's inner face seen 2 cm further in (y = 0.22), the others not seen.
    moved = fitted_panels([Face([0.0, -1.0, 0.0], 0.22)], PANELS)
    inner = [p for p in moved if p.normal[1] < -0.9][0]
    assert inner.centre[1] == pytest.approx(0.22)
    assert sum(p == q for p, q in zip(moved, PANELS, strict=True)) == 3
    # Behind the box's +y face the finger needs 5 cm (3 cm offset, 1 cm to its axis, its
    # 1 cm radius), and the palm (1.5 cm wide that way) the margin.
    pose = lying(0.0, 0.24 - 0.065 - 0.045)
    point, normal = face_point(pose, 1, 1.0)
    p = planner(pose)
    p.plan(point, normal, -normal, np.asarray(HOME_POSITION))  # 6.5 cm: room enough
    p.set_panels(moved)  # 4.5 cm: none
    with pytest.raises(ApproachRefused, match="panel"):
        p.plan(point, normal, -normal, np.asarray(HOME_POSITION))


def test_bad_planner_input_is_named():
    with pytest.raises(ValueError, match="margin"):
        PlannerConfig(margin=-1.0)
    with pytest.raises(ValueError, match="set_pose"):
        ApproachPlanner(BOX, PANELS, TWIN_BASE, PUSH, HOME_POSITION).plan(
            np.zeros(3), np.array([0, 0, 1.0]), np.array([1.0, 0, 0]), np.zeros(3)
        )
    with pytest.raises(ValueError, match="direction"):
        planner(lying(0, 0)).plan(np.zeros(3), np.array([0, 0, 1.0]), np.zeros(3), np.zeros(3))


# --- the twin runs the plans -------------------------------------------------------------


def _distances(model, data, tool, groups):
    return {
        name: min(mujoco.mj_geomDistance(model, data, t, g, 0.2, None) for t in tool for g in geoms)
        for name, geoms in groups.items()
    }


@pytest.mark.parametrize(
    "pose, axis, sign, direction",
    [
        (lying(0.0, 0.0), 0, -1.0, (1.0, 0.0, 0.0)),  # side: behind along the motion
        (lying(0.1, -0.12, 0.6), 1, 1.0, (0.0, -0.8, 0.6)),  # side, pushing up and in
        (lying(-0.12, 0.1, -0.4), 2, 1.0, (0.0, 1.0, 0.0)),  # top: from above
        (lying(0.0, 0.24 - 0.065 - 0.045), 1, 1.0, (0.0, -1.0, 0.0)),  # 6.5 cm off a panel
    ],
)
def test_a_planned_path_run_on_the_twin_keeps_clear_of_object_panels_and_floor(
    pose, axis, sign, direction
):
    pytest.importorskip("mink")
    robot = SimRobot(world=bin_world(BOX, PANELS), base=TWIN_BASE)
    m, d = robot.model, robot.data
    q = m.joint("object_free").qposadr[0]
    d.qpos[q : q + 7] = np.r_[pose.pos, pose.quat]
    mujoco.mj_forward(m, d)
    point, normal = face_point(pose, axis, sign)
    plan = planner(pose).plan(point, normal, np.asarray(direction), robot.tcp_position())
    tool = [m.geom("ur5e/finger").id, m.geom("ur5e/palm").id]
    body = m.body("object").id
    groups = {
        "object": list(np.flatnonzero(m.geom_bodyid == body)),
        "panel": [m.geom(f"panel_{i}").id for i in range(len(PANELS))],
        "floor": [m.geom("floor").id],
    }
    seen = {"approach": [], "rest": []}
    phase = "approach"
    robot.on_tick = lambda: seen[phase].append(_distances(m, d, tool, groups))
    split = [w.label for w in plan.waypoints].index("start") + 1
    robot.follow(plan.waypoints[:split])
    phase = "rest"
    robot.follow(plan.waypoints[split:])
    # The twin's own geometry at every control tick: on the way to the start the tool
    # keeps the margin (less the servos' millimetre of tracking error) from everything;
    # afterwards it never enters a panel or the floor.
    margin = PlannerConfig().margin
    for group in groups:
        least = min(t[group] for t in seen["approach"])
        assert least > margin - 0.002, (group, least)
    assert min(t["panel"] for t in seen["rest"]) > -0.0005
    assert min(t["floor"] for t in seen["rest"]) > -0.0005
    np.testing.assert_allclose(robot.tcp_position(), HOME_POSITION, atol=2e-3)
