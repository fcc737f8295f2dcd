"""The paper robots written as URDF (with the robot file beside it) load back to the same
numbers as their TOML files."""

from __future__ import annotations

import numpy as np
import pytest

from experiments.robot_cmd import write_urdf
from wmm_gym.model import load_robot

NUMERIC = (
    "platform_mass", "platform_com", "platform_inertia", "footprint", "platform_height",
    "wheel_radius", "half_track", "wheel_mass", "wheel_spin_inertia", "wheel_diameter_inertia",
    "wheel_tau_max", "zmp_a", "zmp_b", "msp", "ee_offset", "ee_rotation",
)
LINK = ("origin_R", "origin_p", "axis", "mass", "com", "inertia", "q_min", "q_max", "tau_max",
        "qd_max")


def same(a, b):
    np.testing.assert_allclose(np.asarray(a, float), np.asarray(b, float), rtol=1e-12,
                               atol=1e-12)


@pytest.mark.parametrize("name", ["wmm1", "wmm2", "wmm3"])
def test_paper_robots_round_trip(tmp_path, name):
    robot = load_robot(name)
    urdf, sidecar = write_urdf(robot, tmp_path / f"{name}.urdf")
    back = load_robot(sidecar)
    assert back.name == robot.name and back.source == str(urdf)
    for f in NUMERIC:
        same(getattr(back, f), getattr(robot, f))
    assert back.stability_polygon is None and back.platform_bodies == robot.platform_bodies
    assert back.joint_names == robot.joint_names
    assert [lk.kind for lk in back.links] == [lk.kind for lk in robot.links]
    for a, b in zip(back.links, robot.links, strict=True):
        for f in LINK:
            same(getattr(a, f), getattr(b, f))
        assert len(a.bodies) == len(b.bodies)
        for ba, bb in zip(a.bodies, b.bodies, strict=True):
            same([*ba.start, *ba.end, ba.radius], [*bb.start, *bb.end, bb.radius])


def test_a_urdf_robot_round_trips_too(tmp_path):
    """mm7 (polygon stability, platform bodies, prismatic joint, products of inertia) written
    and read back."""
    robot = load_robot("mm7")
    _, sidecar = write_urdf(robot, tmp_path / "mm7-again.urdf")
    back = load_robot(sidecar)
    for f in NUMERIC:
        if f != "footprint":
            same(getattr(back, f), getattr(robot, f))
    same(back.footprint, robot.footprint)
    same(back.stability_polygon, robot.stability_polygon)
    assert len(back.platform_bodies) == len(robot.platform_bodies)
    for a, b in zip(back.links, robot.links, strict=True):
        for f in LINK:
            same(getattr(a, f), getattr(b, f))
