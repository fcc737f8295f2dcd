# ruff: noqa: E501  (URDF text, one element a line)
"""Disabled self-collision pairs found when a URDF robot's file states none: the parts in
contact over the whole joint range, against brute-force capsule distances."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from tests.model.urdf_samples import urdf_text, write
from wmm_gym.fields import FileFormatError
from wmm_gym.geometry.self_pairs import find_disabled_pairs, link_names, sample_joints
from wmm_gym.model import load_robot
from wmm_gym.model.kinematics import arm_frames
from wmm_gym.tasks import load_problem
from wmm_gym.tasks.self_collision import with_found_pairs

INERTIAL = '<inertial><mass value="1"/><inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.002"/></inertial>'
LIMIT = '<limit lower="-2" upper="2" effort="30" velocity="2"/>'
# Three joints about one vertical axis: "fore" holds a sphere inside the platform's box and
# "hand" one inside "upper"'s cylinder whatever the joints (always in contact); "hand" also
# holds a big sphere 0.4 m off the axis, inside the platform's outline only when it points
# backwards (sometimes in contact).
ARM = f"""  <link name="upper">{INERTIAL}
    <collision><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.03" length="0.2"/></geometry></collision></link>
  <joint name="shoulder" type="revolute"><parent link="base_link"/><child link="upper"/>
    <origin xyz="0.1 0 0.15"/><axis xyz="0 0 1"/>{LIMIT}</joint>
  <link name="fore">{INERTIAL}
    <collision><origin xyz="0 0 -0.3"/><geometry><sphere radius="0.03"/></geometry></collision></link>
  <joint name="elbow" type="revolute"><parent link="upper"/><child link="fore"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 0 1"/>{LIMIT}</joint>
  <link name="hand">{INERTIAL}
    <collision><origin xyz="0 0 -0.1"/><geometry><sphere radius="0.02"/></geometry></collision>
    <collision><origin xyz="0.4 0 -0.2"/><geometry><sphere radius="0.2"/></geometry></collision></link>
  <joint name="wrist" type="revolute"><parent link="fore"/><child link="hand"/>
    <origin xyz="0 0 0"/><axis xyz="0 0 1"/>{LIMIT}</joint>
  <link name="tool"/>
  <joint name="tool_joint" type="fixed"><parent link="hand"/><child link="tool"/><origin xyz="0.05 0 0"/></joint>
"""

PROBLEM = """
id = "overlap"
floor = [5.0, 5.0]
stability = false
start = [1.0, 1.0, 0.0, 0.0, 0.0, 0.0]

[robot]
urdf = "overlap.urdf"
base = "base_link"
wheels = ["right_wheel_joint", "left_wheel_joint"]
end_effector = "tool"
{extra}

[goal]
config = [3.5, 3.5, 90.0, 0.0, 0.0, 0.0]
"""


def problem_file(tmp_path, extra=""):
    write(tmp_path, urdf_text(arm=ARM), "overlap.urdf")
    path = tmp_path / "overlap.toml"
    path.write_text(PROBLEM.format(extra=extra))
    return path


def non_adjacent(robot, pairs) -> set[tuple[str, ...]]:
    names = link_names(robot)
    adjacent = {frozenset(names[j:j + 2]) for j in range(robot.na)}
    return {tuple(sorted(p)) for p in pairs if p not in adjacent}


def test_a_urdf_robot_without_a_list_gets_its_always_touching_pairs_disabled(tmp_path):
    robot = load_problem(problem_file(tmp_path)).robot
    assert not robot.disabled_pairs_stated
    assert non_adjacent(robot, robot.disabled_pairs) == {("fore", "platform"), ("hand", "upper")}
    # the hand's big sphere meets the platform only when it points backwards: kept
    assert ("hand", "platform") not in non_adjacent(robot, robot.disabled_pairs)
    # deterministic, and the same for a second problem of that robot
    assert load_problem(problem_file(tmp_path)).robot.disabled_pairs == robot.disabled_pairs


def test_a_stated_list_is_taken_as_it_is(tmp_path):
    """``disabled_pairs = []`` states that every pair is checked: the start then collides."""
    with pytest.raises(FileFormatError, match="'start'.*self-collision|'start'.*collid"):
        load_problem(problem_file(tmp_path, "disabled_pairs = []"))
    stated = 'disabled_pairs = [["fore", "base_link"], ["hand", "upper"]]'
    robot = load_problem(problem_file(tmp_path, stated)).robot
    assert robot.disabled_pairs_stated
    assert non_adjacent(robot, robot.disabled_pairs) == {("fore", "platform"), ("hand", "upper")}
    assert with_found_pairs(robot) is robot


def _points(a, b, n):
    s = np.linspace(0.0, 1.0, n)[:, None]
    return a[..., None, :] * (1 - s) + b[..., None, :] * s  # (..., n, 3)


def brute_clearances(robot, qa, n=31) -> dict[tuple[int, int], np.ndarray]:
    """Per pair of parts, the least clearance at each configuration: capsules sampled at n
    points each, the platform prism by shapely in the plane and its height interval."""
    R, p = arm_frames(robot, qa)  # (S, na, 3, 3), (S, na, 3)
    parts: dict[int, list] = {0: []}
    for b in robot.platform_bodies:
        pts = _points(np.asarray(b.start), np.asarray(b.end), n)
        parts[0].append((np.broadcast_to(pts, (len(qa), n, 3)), b.radius))
    for j, lk in enumerate(robot.links):
        for b in lk.bodies:
            a = p[:, j] + np.einsum("sij,j->si", R[:, j], b.start)
            e = p[:, j] + np.einsum("sij,j->si", R[:, j], b.end)
            parts.setdefault(j + 1, []).append((_points(a, e, n), b.radius))
    foot = shapely.Polygon(robot.footprint)
    h0, h1 = robot.platform_height
    out = {}
    for j, bodies in parts.items():
        if j == 0:
            continue
        d = np.full(len(qa), np.inf)
        for pts, r in bodies:  # against the prism
            flat = shapely.points(pts[..., 0], pts[..., 1])
            dxy = shapely.distance(foot, flat)
            dz = np.maximum(0.0, np.maximum(h0 - pts[..., 2], pts[..., 2] - h1))
            d = np.minimum(d, np.hypot(dxy, dz).min(axis=-1) - r)
        out[(0, j)] = d
    for i in parts:
        for j in parts:
            if j <= i:
                continue
            d = np.full(len(qa), np.inf)
            for pa, ra in parts[i]:
                for pb, rb_ in parts[j]:
                    gap = np.linalg.norm(pa[:, :, None] - pb[:, None], axis=-1)
                    d = np.minimum(d, gap.min(axis=(1, 2)) - ra - rb_)
            out[(i, j)] = np.minimum(out.get((i, j), np.inf), d)
    return out


@pytest.mark.parametrize("which", ["overlap", "mm7"])
def test_found_pairs_against_brute_force_distances(tmp_path, which):
    """A non-adjacent pair is disabled exactly when the brute-force clearance is negative at
    every sampled configuration (within the sampling's resolution)."""
    if which == "mm7":
        robot = load_robot("mm7")
    else:
        robot = load_problem(problem_file(tmp_path)).robot
    samples = 80
    found = find_disabled_pairs(robot, samples=samples, seed=3)
    qa = sample_joints(robot, samples, 3)
    names = link_names(robot)
    tol = 8e-3  # m: 31 points on a capsule of up to 0.4 m find its distance this well
    decided = 0
    for (i, j), d in brute_clearances(robot, qa).items():
        if j - i < 2 or not np.isfinite(d).all():
            continue
        pair = frozenset((names[i], names[j]))
        if pair in found:
            assert d.max() < tol, (pair, d.max())
        else:
            assert d.max() > -tol, (pair, d.max())
        decided += abs(d.max()) > tol
    assert decided >= (3 if which == "overlap" else 20)
