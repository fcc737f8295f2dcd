"""Problem files with URDF robots: the [robot] table, configurations and limits per joint kind
(revolute in degrees, prismatic in metres), the shipped mm7 problems and family."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.model.urdf_samples import urdf_text, write
from wmm_gym.fields import FileFormatError
from wmm_gym.tasks import load_problem

PROBLEM = """
id = "tiny-go"
floor = [5.0, 5.0]
stability = true
start = [1.0, 1.0, 0.0, 10.0, 0.1]

[robot]
urdf = "robots/tiny.urdf"
base = "base_link"
wheels = ["right_wheel_joint", "left_wheel_joint"]
end_effector = "tool"
{robot_extra}

[goal]
config = [3.5, 3.5, 90.0, -30.0, 0.05]
{extra}
"""


def problem_file(tmp_path, robot_extra="", extra=""):
    (tmp_path / "robots").mkdir(exist_ok=True)
    write(tmp_path / "robots", urdf_text())
    path = tmp_path / "tiny-go.toml"
    path.write_text(PROBLEM.format(robot_extra=robot_extra, extra=extra))
    return path


def test_a_urdf_robot_table_with_configurations_in_degrees_and_metres(tmp_path):
    p = load_problem(problem_file(tmp_path))
    assert p.robot.joint_names == ("shoulder", "slide")
    np.testing.assert_allclose(p.start, [1.0, 1.0, 0.0, math.radians(10.0), 0.1])
    np.testing.assert_allclose(p.goal.q, [3.5, 3.5, math.pi / 2, math.radians(-30.0), 0.05])
    # the joint speed bounds of the URDF's <limit velocity> bound the problem's by default
    np.testing.assert_allclose(p.limits.v_max, [np.inf, np.inf, 2.0, 0.5])
    np.testing.assert_allclose(p.limits.qa_max, [2.0, 0.2])


def test_limits_per_joint_kind(tmp_path):
    limits = """[limits]
qa = [[-90.0, 90.0], [0.0, 0.15]]
velocity = [[-360.0, 360.0], [-360.0, 360.0], [-45.0, 45.0], [-0.1, 0.1]]
torque = [[-5.0, 5.0], [-5.0, 5.0], [-20.0, 20.0], [-50.0, 50.0]]
"""
    p = load_problem(problem_file(tmp_path, extra=limits))
    np.testing.assert_allclose(p.limits.qa_min, [-math.pi / 2, 0.0])
    np.testing.assert_allclose(p.limits.qa_max, [math.pi / 2, 0.15])
    np.testing.assert_allclose(p.limits.v_max, [2 * math.pi, 2 * math.pi, math.pi / 4, 0.1])
    np.testing.assert_allclose(p.limits.tau_max, [5.0, 5.0, 20.0, 50.0])
    both = limits.replace("qa = ", "qa_deg = [[-90.0, 90.0], [0.0, 0.15]]\nqa = ")
    with pytest.raises(FileFormatError, match="either 'qa' or 'qa_deg', not both"):
        load_problem(problem_file(tmp_path, extra=both))


def test_a_prismatic_value_out_of_its_bounds_is_named_in_metres(tmp_path):
    path = problem_file(tmp_path)
    path.write_text(path.read_text().replace("start = [1.0, 1.0, 0.0, 10.0, 0.1]",
                                             "start = [1.0, 1.0, 0.0, 10.0, 0.5]"))
    with pytest.raises(FileFormatError) as info:
        load_problem(path)
    msg = str(info.value)
    assert "field 'start'" in msg and "qa_2 (slide) = 0.5 m within the joint bounds [0, 0.2] m" in (
        msg
    )


def test_overrides_and_urdf_mistakes_name_the_table(tmp_path):
    p = load_problem(problem_file(tmp_path, robot_extra='tau_max = { shoulder = 7.5 }'))
    assert p.robot.links[0].tau_max == 7.5
    with pytest.raises(FileFormatError, match=r"field 'robot.base' is 'chassis'.*base_link"):
        load_problem(_with(tmp_path, 'base = "base_link"', 'base = "chassis"'))
    with pytest.raises(FileFormatError, match=r"unknown field\(s\) 'robot.colour'"):
        load_problem(problem_file(tmp_path, robot_extra='colour = "red"'))
    with pytest.raises(FileFormatError, match=r"'robot.urdf'.*does not exist"):
        load_problem(_with(tmp_path, 'urdf = "robots/tiny.urdf"', 'urdf = "robots/no.urdf"'))


def _with(tmp_path, old, new):
    path = problem_file(tmp_path)
    path.write_text(path.read_text().replace(old, new))
    return path


def test_the_shipped_obstacle_problem_loads():
    p = load_problem("mm7-shelf")
    assert p.robot.name == "mm7" and p.robot.na == 8 and p.stability
    assert p.robot.links[0].kind == "prismatic"
    assert p.start[3] == 0.0 and p.goal.q[3] == 0.25  # the lift, in metres
    assert p.robot.stability_polygon is not None and len(p.obstacles) == 2


@pytest.mark.slow
def test_the_shipped_end_effector_problem_is_reachable():
    from wmm_gym.model.kinematics import ee_state
    from wmm_gym.tasks.loader import goal_configurations

    p = load_problem("mm7-reach")
    assert not p.goal.free.any()  # the end-effector's whole final state, as p5a's
    q = goal_configurations(p)
    assert len(q) > 0
    target = np.r_[4.6, 5.3, 0.85, math.pi / 2, 0.0, math.pi]
    err = ee_state(p.robot, q) - target
    err[:, 3:] = np.angle(np.exp(1j * err[:, 3:]))
    np.testing.assert_allclose(err, 0.0, atol=1e-6)


def test_the_family_samples_within_its_regions():
    from wmm_gym.tasks.families import load_family, task_rng

    fam = load_family("mm7-shelf")
    s = fam.sampler
    for i in range(3):
        p = s.sample(task_rng(5, i))
        assert s.start_region[0] <= p.start[0] <= s.start_region[2]
        assert s.goal_region[1] <= p.goal.q[1] <= s.goal_region[3]
        lift = p.goal.q[3]
        assert 0.0 <= lift <= 0.4  # metres within the lift's range
