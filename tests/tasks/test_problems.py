"""The shipped benchmark problems (docs/problems.md) and the validating loader."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import LineString, Point, Polygon, box

from wmm_gym import FileFormatError
from wmm_gym.geometry.collision import capsule_endpoints
from wmm_gym.model.kinematics import ee_state
from wmm_gym.tasks import available_problems, goal_configurations, load_problem
from wmm_gym.tasks.loader import PROBLEMS_DIR

IDS = ["p1", "p2", "p3", "p3-et", "p4", "p4-zmp", "p5a", "p5b", "p6", "p7"]
DEG = np.pi / 180

# docs/problems.md, row by row: robot, floor, start, goal (config or ee), stability, obstacles
# (count)
TABLE = {
    "p1": ("wmm1", (6, 6), (1.0, 1.0, 45, -20), (5.0, 5.0, 45, 20), False, 0),
    "p2": ("wmm2", (8, 7), (1.0, 0.7, 0, 0, -90), (7.2, 4.5, 0, 0, -90), False, 2),
    "p3": ("wmm2", (8, 7), (1.0, 0.7, 0, 0, -90), (7.2, 4.5, 0, 0, -90), False, 2),
    "p3-et": ("wmm2", (8, 7), (1.0, 0.7, 0, 0, -90), (7.2, 4.5, 0, 0, -90), False, 2),
    "p4": ("wmm2", (8, 8), (1.3, 2.3, 0, 0, 90), (2.0, 7.0, 135, 90, -90), False, 2),
    "p4-zmp": ("wmm2", (8, 8), (1.3, 2.3, 0, 0, 90), (2.0, 7.0, 135, 90, -90), True, 2),
    "p5a": ("wmm2", (8, 8), (1.3, 2.3, 0, 0, 90), (1.222, 7.071, 0.65, 135, 0, 0), True, 2),
    "p5b": ("wmm2", (8, 8), (1.3, 2.3, 0, 0, 90), (1.222, 7.071, 0.65, 0, 0, 0), True, 2),
    "p6": ("wmm2", (11, 10), (0.8, 4.5, 90, -90, 90), (0.8, 7.2, -90, 90, -90), True, 5),
    "p7": ("wmm3", (6, 6), (1.0, 0.5, 90, 90, -45, 45), (3.5, 5.5, 90, 90, 0, 0), True, 1),
}
REFERENCE_T = {
    "p1": 3.16,
    "p2": 5.72,
    "p3": 7.01,
    "p4": 5.99,
    "p4-zmp": 6.47,
    "p5a": 6.45,
    "p5b": 6.24,
    "p7": 3.53,
}


def to_rad(cfg):
    q = np.array(cfg, dtype=float)
    q[2:] *= DEG
    return q


def test_available_problems():
    assert set(IDS) <= set(available_problems())  # docs/problems.md's, and possibly variants
    assert available_problems() == sorted(available_problems())


@pytest.mark.parametrize("pid", IDS)
def test_values_match_problems_md(pid):
    p = load_problem(pid)
    robot, floor, start, goal, stability, n_obs = TABLE[pid]
    assert p.id == pid and p.robot.name == robot and p.floor == floor
    assert p.stability is stability and len(p.obstacles) == n_obs
    np.testing.assert_allclose(p.start, to_rad(start), atol=1e-15)
    if p.is_mpp:
        ee = np.array(goal, dtype=float)
        ee[3:] *= DEG
        np.testing.assert_allclose(p.goal.ee, ee, atol=1e-15)
    else:
        np.testing.assert_allclose(p.goal.q, to_rad(goal), atol=1e-15)
    assert p.reference.T == REFERENCE_T.get(pid)
    np.testing.assert_allclose(p.limits.tau_max, p.robot.tau_max)
    np.testing.assert_allclose(p.limits.tau_min, -p.robot.tau_max)
    np.testing.assert_allclose(p.limits.qa_max, p.robot.qa_max)
    d = p.discretisation
    assert (d.nm, d.order) == (3, 4)
    nodes = {"p6": (32, 32), "p5a": (7, 6), "p5b": (7, 6)}.get(pid, (7, 5))
    assert (d.platform_nodes, d.arm_nodes) == nodes
    expected_cost = {
        "p3": (0.7, 0.0, [0, 0, 0.5, 0.5], None),
        "p3-et": (0.0, 0.0, [0, 0, 0.5, 0.5], 0.2),
    }.get(pid, (0.0, 0.0, [1.0] * p.robot.ntau, None))
    assert (p.cost.alpha, p.cost.beta, p.cost.et_max) == (
        expected_cost[0],
        expected_cost[1],
        expected_cost[3],
    )
    np.testing.assert_array_equal(p.cost.w, expected_cost[2])


def test_obstacle_layouts():
    p2 = load_problem("p2")
    sq, circle = p2.obstacles
    assert Polygon(sq.vertices).equals(box(4.5, 0.0, 8.0, 3.5)) and sq.z_max == np.inf
    assert circle.kind == "circle" and circle.radius == 0.5
    np.testing.assert_array_equal(circle.center, [4.0, 4.0])
    t1, t2 = load_problem("p4").obstacles
    assert Polygon(t1.vertices).equals(Polygon([(0, 3.5), (3.5, 3.5), (0, 5.5)]))
    assert Polygon(t2.vertices).equals(Polygon([(8, 5.5), (4.5, 5.5), (8, 3.5)]))
    p6 = [Polygon(o.vertices) for o in load_problem("p6").obstacles]
    for want in (
        box(0, 0, 8.5, 3.2),
        box(0, 5.6, 8.5, 6.1),
        box(0, 8.8, 8.5, 10),
        box(4.0, 3.2, 4.6, 3.8),
        box(5.0, 8.2, 5.6, 8.8),
    ):
        assert any(g.equals(want) for g in p6)
    (b7,) = load_problem("p7").obstacles
    assert Polygon(b7.vertices).equals(box(1.6, 2.3, 2.9, 3.7)) and (b7.z_min, b7.z_max) == (0, 2)
    assert load_problem("p5b").goal.free.tolist() == [False, False, False, True, False, False]


def shapely_free(p, q) -> bool:
    """Independent check: every body inside the floor and clear of every obstacle it can meet."""
    c, s = np.cos(q[2]), np.sin(q[2])
    fp = Polygon(p.robot.footprint @ np.array([[c, s], [-s, c]]) + q[:2])
    a, b = capsule_endpoints(p.robot, q)
    bodies = [(fp, 0.0, p.robot.platform_height)]
    for j, lk in enumerate(p.robot.links):
        r = lk.capsule_radius
        seg = (
            LineString([a[j, :2], b[j, :2]])
            if np.hypot(*(b[j, :2] - a[j, :2])) > 1e-9
            else Point(a[j, :2])
        )
        bodies.append((seg, r, (min(a[j, 2], b[j, 2]) - r, max(a[j, 2], b[j, 2]) + r)))
    floor = box(0, 0, *p.floor)
    for g, r, (z0, z1) in bodies:
        if not floor.contains(g.buffer(r, 64) if r else g) or z0 < 0:
            return False
        for ob in p.obstacles:
            og = (
                Point(ob.center).buffer(ob.radius, 256)
                if ob.kind == "circle"
                else Polygon(ob.vertices)
            )
            if z1 > ob.z_min and z0 < ob.z_max and og.distance(g) <= r and (r or og.intersects(g)):
                return False
    return True


@pytest.mark.parametrize("pid", available_problems())
def test_start_and_goal_are_free(pid):  # every shipped problem
    p = load_problem(pid)
    assert shapely_free(p, p.start)
    goals = goal_configurations(p)
    assert len(goals) >= 1
    for q in goals[:: max(1, len(goals) // 20)]:
        assert shapely_free(p, q)
        assert np.all(q[3:] >= p.limits.qa_min) and np.all(q[3:] <= p.limits.qa_max)
    if p.is_mpp:
        fixed = ~p.goal.free
        err = np.abs(np.angle(np.exp(1j * (ee_state(p.robot, goals) - p.goal.ee))))
        err[:, :3] = np.abs(ee_state(p.robot, goals) - p.goal.ee)[:, :3]
        assert np.all(err[:, fixed] < 1e-9)
    else:
        np.testing.assert_array_equal(goals[0], p.goal.q)


def test_p5_goal_is_the_end_effector_of_p4_goal():
    """docs/model.md: (1.222, 7.071, 0.65, 135 deg) is the end-effector of p4's goal
    configuration."""
    ee = ee_state(load_problem("p4").robot, load_problem("p4").goal.q)
    np.testing.assert_allclose(ee, load_problem("p5a").goal.ee, atol=5e-4)
    assert ee[2] == pytest.approx(0.65) and ee[3] == pytest.approx(135 * DEG)


def test_p5b_yaw_is_really_free():
    goals = goal_configurations(load_problem("p5b"))
    yaw = ee_state(load_problem("p5b").robot, goals)[:, 3]
    assert np.ptp(yaw) > np.pi  # reaching poses exist over a wide range of final yaws


def test_load_problem_accepts_a_problem_and_rejects_unknown_ids():
    p = load_problem("p2")
    assert load_problem(p) is p
    with pytest.raises(ValueError, match="unknown problem 'p9'; available: mm7-reach, mm7-shelf, "
                       "p1, p2"):
        load_problem("p9")


# -------------------------------------------------------------------------------------------
# Negative tests: a bad file names the file, the field, the value and what was expected
# -------------------------------------------------------------------------------------------
P2_TEXT = (PROBLEMS_DIR / "p2.toml").read_text()
P5_TEXT = (PROBLEMS_DIR / "p5a.toml").read_text()
P7_TEXT = (PROBLEMS_DIR / "p7.toml").read_text()
P7_GOAL = "config = [3.5, 5.5, 90.0, 90.0, 0.0, 0.0]"


def write(tmp_path: Path, text: str, name: str = "bad.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def edit(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


BAD = {
    "unknown top-level key": (
        P2_TEXT,
        "stability = false",
        "stability = false\nstabilty = true",
        r"unknown field\(s\) 'stabilty'",
    ),
    "unknown nested key": (P2_TEXT, "alpha = 0.0", "alhpa = 0.0", r"'cost\.alhpa'"),
    "missing field": (P2_TEXT, "floor = [8.0, 7.0]\n", "", r"field 'floor' is missing"),
    "wrong length": (
        P2_TEXT,
        "start = [1.0, 0.7, 0.0, 0.0, -90.0]",
        "start = [1.0, 0.7, 0.0, 0.0]",
        r"field 'start' .*expected 5 numbers \[x m, y m, theta deg, qa_1 deg, qa_2 deg\]",
    ),
    "start in collision": (
        P2_TEXT,
        "start = [1.0, 0.7, 0.0, 0.0, -90.0]",
        "start = [6.0, 1.5, 0.0, 0.0, -90.0]",
        r"field 'start' .*platform penetrates obstacles\[0\]",
    ),
    "start outside floor": (
        P2_TEXT,
        "start = [1.0, 0.7, 0.0, 0.0, -90.0]",
        "start = [0.1, 0.7, 0.0, 0.0, -90.0]",
        r"field 'start' .*platform is 0\.2 m outside the floor",
    ),
    "arm outside floor": (
        P2_TEXT,
        "start = [1.0, 0.7, 0.0, 0.0, -90.0]",
        "start = [1.0, 0.5, 0.0, 0.0, -90.0]",
        r"field 'start' .*link 2 is 0\.05 m outside the floor",
    ),
    "platform outside floor": (
        P2_TEXT,
        "start = [1.0, 0.7, 0.0, 0.0, -90.0]",
        "start = [9.0, 0.7, 0.0, 0.0, -90.0]",
        r"field 'start' .*position \(x, y\) inside the floor \[0, 8\] x \[0, 7\]",
    ),
    "joint bound": (
        P2_TEXT,
        "config = [7.2, 4.5, 0.0, 0.0, -90.0]",
        "config = [7.2, 4.5, 0.0, 0.0, -150.0]",
        r"field 'goal\.config' .*qa_2 = -150 deg within the joint bounds \[-135, 135\]",
    ),
    "heading range": (
        P2_TEXT,
        "config = [7.2, 4.5, 0.0, 0.0, -90.0]",
        "config = [7.2, 4.5, 400.0, 0.0, -90.0]",
        r"field 'goal\.config' .*theta in \[-360, 360\] deg",
    ),
    "non-convex polygon": (
        P2_TEXT,
        "polygon = [[4.5, 0.0], [8.0, 0.0], [8.0, 3.5], [4.5, 3.5]]",
        "polygon = [[4.5, 0.0], [8.0, 0.0], [6.0, 1.0], [8.0, 3.5], [4.5, 3.5]]",
        r"field 'obstacles\[0\]\.polygon' .*expected a convex polygon",
    ),
    "obstacle outside floor": (
        P2_TEXT,
        "center = [4.0, 4.0]",
        "center = [7.8, 4.0]",
        r"field 'obstacles\[1\]\.circle' .*a circle inside the floor",
    ),
    "both shapes": (
        P2_TEXT,
        "circle = { center",
        "polygon = [[1, 1], [2, 1], [2, 2]]\ncircle = { center",
        r"table 'obstacles\[1\]' has both 'polygon' and 'circle'",
    ),
    "negative height": (
        P2_TEXT,
        "circle = { center = [4.0, 4.0], radius = 0.5 }",
        "circle = { center = [4.0, 4.0], radius = 0.5 }\nheight = -1.0",
        r"field 'obstacles\[1\]\.height' is -1\.0",
    ),
    "alpha one": (
        P2_TEXT,
        "alpha = 0.0",
        "alpha = 1.0",
        r"field 'cost\.alpha' .*alpha = 1 needs a fixed",
    ),
    "beta without velocity bounds": (
        P2_TEXT,
        "alpha = 0.0",
        "alpha = 0.5\nbeta = 0.5",
        r"field 'cost\.beta' .*velocity_deg_s bounds every weighted joint",
    ),
    "weights length": (
        P2_TEXT,
        "alpha = 0.0",
        "alpha = 0.5\nw = [1, 1, 1]",
        r"field 'cost\.w' .*expected an array of 4 numbers",
    ),
    "torque beyond robot": (
        P2_TEXT,
        "[cost]",
        "[limits]\ntorque = [[-12, 12], [-12, 12], [-8, 8], [-9, 9]]\n\n[cost]",
        r"field 'limits\.torque' .*within the robot's \+-tau_max",
    ),
    "velocity not through zero": (
        P2_TEXT,
        "[cost]",
        "[limits]\nvelocity_deg_s = [[1, 2], [-1, 1], [-1, 1], [-1, 1]]\n\n[cost]",
        r"field 'limits\.velocity_deg_s' .*min <= 0 <= max",
    ),
    "order too high": (
        P2_TEXT,
        "order = 4",
        "order = 8",
        r"field 'discretisation\.na' is 5; expected at least order - 2 = 6",
    ),
    "goal both kinds": (
        P2_TEXT,
        "config = [7.2",
        "ee = [7, 4, 0.65, 0, 0, 0]\nconfig = [7.2",
        r"table 'goal' has both 'config' and 'ee'",
    ),
    "unknown robot": (P2_TEXT, 'robot = "wmm2"', 'robot = "wmm9"', r"field 'robot' is 'wmm9'"),
    "milestone in an obstacle": (
        P2_TEXT,
        "stability = false",
        "stability = false\nmilestones = [[3.0, 3.0], [6.0, 2.0]]",
        r"field 'milestones' .*point 1 \(6, 2\) is inside obstacles\[0\]",
    ),
    "MPP z unreachable": (
        P5_TEXT,
        "ee = [1.222, 7.071, 0.65, 135.0, 0.0, 0.0]",
        "ee = [1.222, 7.071, 0.9, 135.0, 0.0, 0.0]",
        r"field 'goal\.ee' .*some arm configuration within the joint bounds reaches "
        r".*misses z by 0\.25 m",
    ),
    "MPP pitch unreachable": (
        P5_TEXT,
        "ee = [1.222, 7.071, 0.65, 135.0, 0.0, 0.0]",
        "ee = [1.222, 7.071, 0.65, 135.0, 10.0, 0.0]",
        r"field 'goal\.ee' .*misses pitch by 0\.175 rad\)$",
    ),
    "MPP only in collision": (
        P5_TEXT,
        "ee = [1.222, 7.071, 0.65, 135.0, 0.0, 0.0]",
        "ee = [0.5, 4.0, 0.65, 135.0, 0.0, 0.0]",
        r"field 'goal\.ee' .*inside the floor and free of collisions: "
        r"all \d+ reaching configurations",
    ),
    "self-collision": (
        P7_TEXT,
        "start = [1.0, 0.5, 90.0, 90.0, -45.0, 45.0]",
        "start = [1.0, 0.5, 90.0, 90.0, 80.0, 100.0]",
        r"field 'start' .*the arm collides with the robot itself",
    ),
    "MPP spatial z unreachable": (
        P7_TEXT,
        P7_GOAL,
        "ee = [2.5, 5.6, 3.0, 180.0, 0.0, -90.0]",
        r"field 'goal\.ee' .*sampled and refined ones misses z by",
    ),
    "MPP free name": (
        P5_TEXT,
        "[goal]\n",
        '[goal]\nfree = ["heading"]\n',
        r"field 'goal\.free' is \['heading'\]; expected a list of distinct names",
    ),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_files_are_rejected_with_precise_messages(tmp_path, case):
    text, old, new, pattern = BAD[case]
    path = write(tmp_path, edit(text, old, new))
    with pytest.raises(FileFormatError) as info:
        load_problem(path)
    msg = str(info.value)
    assert msg.startswith(str(path) + ":"), msg
    assert re.search(pattern, msg), msg


def test_spatial_mpp_goal_is_found_by_refinement(tmp_path):
    """wmm3: no random arm sample meets z = 0.8 m and pitch = 30 deg exactly; Gauss-Newton does."""
    text = edit(P7_TEXT, P7_GOAL, "ee = [2.5, 5.6, 0.8, 180.0, 30.0, -90.0]")
    p = load_problem(write(tmp_path, text))
    goals = goal_configurations(p)
    assert len(goals) > 5
    err = ee_state(p.robot, goals) - p.goal.ee
    err[:, 3:] = np.angle(np.exp(1j * err[:, 3:]))
    assert np.abs(err).max() < 1e-9
    assert all(shapely_free(p, q) for q in goals)


def test_radians_in_a_degrees_file_warn(tmp_path):
    text = edit(
        P2_TEXT, "start = [1.0, 0.7, 0.0, 0.0, -90.0]", "start = [1.0, 0.7, 0.0, 0.0, -1.5708]"
    )
    text = edit(
        text, "config = [7.2, 4.5, 0.0, 0.0, -90.0]", "config = [6.5, 4.5, 0.0, 0.0, -1.5708]"
    )
    text = edit(text, "start = [1.0, 0.7", "start = [1.0, 1.0")  # keep the arm inside the floor
    with pytest.warns(UserWarning, match="are they radians"):
        load_problem(write(tmp_path, text))


def test_user_file_with_its_own_robot_and_limits(tmp_path):
    shutil.copy(Path(load_problem("p2").robot.source), tmp_path / "my_robot.toml")
    text = edit(P2_TEXT, 'robot = "wmm2"', 'robot = "my_robot.toml"')
    text = edit(
        text,
        "[cost]",
        "[limits]\nqa_deg = [[-90, 90], [-100, 100]]\n"
        "velocity_deg_s = [[-inf, inf], [-inf, inf], [-90, 90], [-120, 60]]\n"
        "curvature_max = 2.0\n\n[cost]",
    )
    text = edit(text, 'id = "p2"\n', "")
    p = load_problem(write(tmp_path, text, "mine.toml"))
    assert p.id == "mine" and p.robot.name == "wmm2"
    np.testing.assert_allclose(p.limits.qa_min, [-90 * DEG, -100 * DEG])
    np.testing.assert_allclose(p.limits.v_max, [np.inf, np.inf, 90 * DEG, 60 * DEG])
    np.testing.assert_allclose(p.limits.v_min, [-np.inf, -np.inf, -90 * DEG, -120 * DEG])
    assert p.limits.curvature_max == 2.0
    # the tightened joint bounds now reject p2's start (qa_2 = -90 is fine, but not -95)
    bad = edit(text, "start = [1.0, 0.7, 0.0, 0.0, -90.0]", "start = [1.0, 0.7, 0.0, 0.0, -95.0]")
    bad = edit(bad, "qa_deg = [[-90, 90], [-100, 100]]", "qa_deg = [[-90, 90], [-90, 90]]")
    with pytest.raises(
        FileFormatError, match=r"qa_2 = -95 deg within the joint bounds \[-90, 90\]"
    ):
        load_problem(write(tmp_path, bad, "mine2.toml"))
