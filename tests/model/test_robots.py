"""Robot descriptions: the shipped robots carry docs/model.md's values; bad files fail precisely."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from wmm_gym.model import available_robots, load_robot
from wmm_gym.model.robot import ROBOTS_DIR

WMM2_TEXT = (ROBOTS_DIR / "wmm2.toml").read_text()


def test_available_robots():
    assert available_robots() == ["mm7", "wmm1", "wmm2", "wmm3"]  # mm7: a URDF robot


def test_wmm1_values():
    r = load_robot("wmm1")
    assert (r.platform_mass, r.platform_inertia[2, 2]) == (51.0, 3.475)
    np.testing.assert_array_equal(r.platform_com, [0.0, 0.0, 0.20])
    assert (r.wheel_radius, r.half_track, r.wheel_mass) == (0.15, 0.25, 0.0)
    assert r.na == 1
    lk = r.links[0]
    assert (lk.kind, lk.mass, lk.inertia[2, 2]) == ("revolute", 15.0, 0.30)
    np.testing.assert_array_equal(lk.origin_p, [0.0, 0.0, 0.65])  # d = 0, r = 0.65
    np.testing.assert_array_equal(lk.origin_R, np.eye(3))
    np.testing.assert_array_equal(lk.axis, [0.0, 0.0, 1.0])
    np.testing.assert_array_equal(lk.com, [0.5, 0.0, 0.0])
    np.testing.assert_array_equal(r.tau_max, [12.0, 12.0, 8.0])
    assert (r.zmp_a, r.zmp_b) == (0.25, 0.25)
    np.testing.assert_array_equal(r.ee_offset, [1.0, 0.0, 0.0])
    assert r.total_mass == 66.0 and r.is_planar


def test_wmm2_values():
    r = load_robot("wmm2")
    assert (r.platform_mass, r.platform_inertia[2, 2]) == (45.0, 3.0)
    np.testing.assert_array_equal(r.platform_com, [0.10, 0.0, 0.20])
    assert (r.wheel_radius, r.half_track, r.wheel_mass) == (0.15, 0.25, 3.0)
    assert (r.wheel_spin_inertia, r.wheel_diameter_inertia) == (0.10, 0.05)
    np.testing.assert_array_equal([lk.origin_p for lk in r.links], [[0.1, 0, 0.65], [0.5, 0, 0]])
    assert all(lk.mass == 15.0 and lk.inertia[2, 2] == 0.30 for lk in r.links)
    np.testing.assert_allclose(np.rad2deg(r.qa_max), [135.0, 135.0])
    np.testing.assert_allclose(np.rad2deg(r.qa_min), [-135.0, -135.0])
    np.testing.assert_array_equal(r.tau_max, [12.0, 12.0, 8.0, 5.0])
    np.testing.assert_array_equal(r.msp, [0.0, 0.0])
    np.testing.assert_array_equal(r.footprint, [[-0.3, -0.3], [0.3, -0.3], [0.3, 0.3], [-0.3, 0.3]])
    assert r.platform_height == (0.0, 0.45) and r.is_planar


def test_wmm3_values():
    r = load_robot("wmm3")
    assert r.wheel_tau_max == 20.0 and r.platform_mass == 45.0 and not r.is_planar
    table = [  # alpha deg, d, r, m, com, (Ix, Iy, Iz) (Ix, Iy of link 1 unused), |q| max, tau max
        (0.0, 0.1, 1.0, 20.0, [0, 0, -0.30], (None, None, 0.120), 135.0, 20.0),
        (-90.0, 0.0, 0.0, 7.0, [0.25, 0, 0], (0.003, 0.020, 0.020), 80.0, 45.0),
        (0.0, 0.5, 0.0, 5.0, [0.25, 0, 0], (0.002, 0.010, 0.010), 120.0, 20.0),
    ]
    for lk, (al, d, rr, m, com, inertia, qmax, tmax) in zip(r.links, table, strict=True):
        a = np.deg2rad(al)  # origin_p = d e_x + r Rx(alpha) e_z, origin_R = Rx(alpha)
        np.testing.assert_array_equal(lk.origin_p, [d, -rr * np.sin(a), rr * np.cos(a)])
        ca, sa = np.cos(a), np.sin(a)
        np.testing.assert_array_equal(lk.origin_R, [[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
        assert (lk.mass, lk.tau_max) == (m, tmax)
        np.testing.assert_array_equal(lk.com, com)
        for k, val in enumerate(inertia):
            if val is not None:
                assert lk.inertia[k, k] == val
        assert np.rad2deg(lk.q_max) == pytest.approx(qmax)
        assert np.rad2deg(lk.q_min) == pytest.approx(-qmax)
    np.testing.assert_array_equal(r.ee_offset, [0.5, 0.0, 0.0])


def test_robots_are_immutable():
    r = load_robot("wmm2")
    with pytest.raises(AttributeError):
        r.platform_mass = 1.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        r.platform_com[0] = 1.0


def test_unknown_robot_lists_available():
    with pytest.raises(ValueError, match=r"unknown robot 'nope'; available: mm7, wmm1, wmm2, wmm3"):
        load_robot("nope")


BAD_FILES = {
    "missing field": (
        WMM2_TEXT.replace("mass = 45.0\n", ""),
        r"field 'platform\.mass' is missing",
    ),
    "wrong type": (
        WMM2_TEXT.replace("mass = 45.0", 'mass = "heavy"'),
        r"field 'platform\.mass' is 'heavy'; expected a finite number",
    ),
    "negative mass": (
        WMM2_TEXT.replace("mass = 15.0", "mass = -15.0", 1),
        r"field 'arm\.links\[0\]\.mass' is -15\.0; expected a number in \[0\.001, 100000\.0\]",
    ),
    "unknown key": (
        WMM2_TEXT.replace("[wheels]\n", '[wheels]\ncolour = "red"\n'),
        r"unknown field\(s\) 'wheels\.colour' in table 'wheels'",
    ),
    "non-convex footprint": (
        WMM2_TEXT.replace(
            "footprint = [[-0.3, -0.3], [0.3, -0.3], [0.3, 0.3], [-0.3, 0.3]]",
            "footprint = [[-0.3, -0.3], [0.3, -0.3], [0.0, 0.0], [0.3, 0.3], [-0.3, 0.3]]",
        ),
        r"field 'platform\.footprint' is \[\[-0\.3, -0\.3\], \[0\.3, -0\.3\], \[0\.0, 0\.0\].*"
        r"expected a convex polygon",
    ),
    "bad joint limits": (
        WMM2_TEXT.replace("q_limit_deg = [-135.0, 135.0]", "q_limit_deg = [135.0, -135.0]", 1),
        r"field 'arm\.links\[0\]\.q_limit_deg' is \[135\.0, -135\.0\]; expected \[min, max\]",
    ),
}


@pytest.mark.parametrize("case", list(BAD_FILES))
def test_bad_files_name_file_field_and_value(case, tmp_path: Path):
    text, message = BAD_FILES[case]
    assert text != WMM2_TEXT  # the edit took place
    path = tmp_path / "robot.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=message) as info:
        load_robot(path)
    assert str(info.value).startswith(f"{path}: ")


def test_modified_copy_of_a_shipped_file_loads(tmp_path: Path):
    path = tmp_path / "heavy.toml"
    path.write_text(WMM2_TEXT.replace("mass = 45.0", "mass = 60.0"))
    r = load_robot(path)
    assert r.platform_mass == 60.0 and r.source == str(path)


WMM3_TEXT = (ROBOTS_DIR / "wmm3.toml").read_text()
WMM3_LINK2_MDH = "alpha_deg = -90.0\nd = 0.0\nr = 0.0\n"
GENERAL_LINK2 = (
    "origin_xyz = [0.0, 0.0, 0.0]\norigin_rpy_deg = [-90.0, 0.0, 0.0]\naxis = [0, 0, 2]\n"
)


def test_general_joint_placement_equals_modified_dh(tmp_path: Path):
    """wmm3's second joint written as URDF's origin and axis loads to the same link."""
    assert WMM3_LINK2_MDH in WMM3_TEXT
    path = tmp_path / "general.toml"
    path.write_text(WMM3_TEXT.replace(WMM3_LINK2_MDH, GENERAL_LINK2 + 'name = "shoulder"\n'))
    mdh, general = load_robot("wmm3"), load_robot(path)
    a, b = mdh.links[1], general.links[1]
    np.testing.assert_allclose(b.origin_R, a.origin_R, rtol=0, atol=1e-16)
    np.testing.assert_array_equal(b.origin_p, a.origin_p)
    np.testing.assert_array_equal(b.axis, [0.0, 0.0, 1.0])  # normalised
    assert general.joint_names == ("joint_1", "shoulder", "joint_3")
    np.testing.assert_allclose(a.origin_R, [[1, 0, 0], [0, 0, 1], [0, -1, 0]], atol=1e-16)


def test_prismatic_link_and_several_bodies_load(tmp_path: Path):
    lift = """
[[arm.links]]
name = "lift"
type = "prismatic"
origin_xyz = [0.1, 0.0, 0.3]
q_limit = [0.0, 0.5]
qd_max = 0.2
mass = 10.0
com = [0.0, 0.0, 0.1]
inertia = { ixx = 0.1, iyy = 0.1, izz = 0.05 }
tau_max = 300.0
[[arm.links.bodies]]
start = [0.0, 0.0, 0.0]
end = [0.0, 0.0, 0.2]
radius = 0.05
[[arm.links.bodies]]
start = [0.1, 0.0, 0.0]
end = [0.1, 0.0, 0.0]
radius = 0.03
"""
    head = WMM3_TEXT[: WMM3_TEXT.index("[[arm.links]]")]
    path = tmp_path / "lift.toml"
    path.write_text(head + lift + WMM3_TEXT[WMM3_TEXT.index("[[arm.links]]"):])
    r = load_robot(path)
    lk = r.links[0]
    assert (lk.kind, lk.q_min, lk.q_max, lk.qd_max) == ("prismatic", 0.0, 0.5, 0.2)
    assert lk.tau_max == 300.0
    assert len(lk.bodies) == 2 and lk.bodies[1].radius == 0.03
    np.testing.assert_array_equal(lk.origin_p, [0.1, 0.0, 0.3])
    assert r.na == 4 and not r.is_planar and r.links[1].qd_max == np.inf
    with pytest.raises(ValueError, match=r"q_limit_deg.*bounds of a prismatic joint in metres"):
        path.write_text(path.read_text().replace("q_limit = [0.0, 0.5]", "q_limit_deg = [0, 5]"))
        load_robot(path)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        (WMM3_LINK2_MDH, GENERAL_LINK2 + "d = 0.1\n", r"either modified DH keys .* not both"),
        (WMM3_LINK2_MDH, "axis = [0.0, 0.0, 0.0]\n", r"'arm\.links\[1\]\.axis' .* non-zero"),
        (WMM3_LINK2_MDH, 'type = "spherical"\n', r"'arm\.links\[1\]\.type' .* 'prismatic'"),
        (WMM3_LINK2_MDH, 'name = "joint_1"\n', r"'arm\.links\[1\]\.name' .* not used by another"),
        (WMM3_LINK2_MDH, "q_limit = [0, 1]\n", r"bounds of a revolute joint in degrees"),
        (WMM3_LINK2_MDH, "type = \"prismatic\"\n", r"'arm\.links\[1\]\.q_limit' is missing"),
    ],
)
def test_bad_general_links_are_refused(old, new, message, tmp_path: Path):
    path = tmp_path / "bad.toml"
    text = WMM3_TEXT.replace(old, new, 1)
    if "q_limit = [0, 1]" in new or "prismatic" in new:
        text = text.replace("q_limit_deg = [-80.0, 80.0]\n", "", 1)
    path.write_text(text)
    with pytest.raises(ValueError, match=message):
        load_robot(path)
