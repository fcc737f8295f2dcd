"""Hostile and mistaken URDF files: each gets a FileFormatError naming the file, the element or
field, and what was expected."""

from __future__ import annotations

import re

import pytest

from tests.model.urdf_samples import PARTS, TABLE, urdf_text, write
from wmm_gym.fields import MAX_FILE_BYTES, FileFormatError
from wmm_gym.model.urdf import load_urdf


def fails(tmp_path, text, *patterns, **table):
    path = write(tmp_path, text)
    with pytest.raises(FileFormatError) as info:
        load_urdf(path, **{**TABLE, **table})
    msg = str(info.value)
    assert "\n" not in msg
    for p in patterns:
        assert re.search(p, msg), (p, msg)
    return msg


def test_the_sample_loads(tmp_path):
    robot = load_urdf(write(tmp_path, urdf_text()), **TABLE)
    assert robot.joint_names == ("shoulder", "slide")
    assert [lk.kind for lk in robot.links] == ["revolute", "prismatic"]


def test_malformed_xml(tmp_path):
    fails(tmp_path, urdf_text()[:-20], r"tiny\.urdf", "not well-formed XML")


def test_entity_expansion_is_refused(tmp_path):
    bomb = (
        '<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY a "aaaaaaaaaa">'
        '<!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">]>\n<robot name="&b;"></robot>'
    )
    fails(tmp_path, bomb, r"tiny\.urdf", "entity 'a'", "refused")


def test_external_entity_is_refused(tmp_path):
    text = (
        '<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY x SYSTEM "file:///etc/passwd">]>\n'
        '<robot name="x">&x;</robot>'
    )
    fails(tmp_path, text, r"tiny\.urdf", "refused|external")


def test_file_over_the_size_limit(tmp_path):
    text = urdf_text(extra="<!--" + "x" * MAX_FILE_BYTES + "-->")
    fails(tmp_path, text, "larger than 1048576 bytes")


def test_a_link_with_two_parents(tmp_path):
    extra = """<joint name="again" type="fixed"><parent link="base_link"/><child link="upper"/>
    </joint>"""
    fails(tmp_path, urdf_text(extra=extra), "<joint name='again'>", "already has the parent",
          "no kinematic loops")


def test_a_kinematic_loop(tmp_path):
    extra = """<link name="a"/><link name="b"/>
    <joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>
    <joint name="ba" type="fixed"><parent link="b"/><child link="a"/></joint>"""
    fails(tmp_path, urdf_text(extra=extra), "kinematic loop through links", "'a'", "'b'")


def test_a_moving_link_without_inertial(tmp_path):
    arm = PARTS["arm"].replace(
        '<link name="slider"><inertial><mass value="1"/><inertia ixx="0.002" ixy="0" ixz="0" '
        'iyy="0.002" iyz="0" izz="0.001"/></inertial>', '<link name="slider">'
    )
    fails(tmp_path, urdf_text(arm=arm), "<link name='slider'>", "moved by joint 'slide'",
          "without <inertial>")


@pytest.mark.parametrize(
    "inertial, pattern",
    [
        ('<mass value="-1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/>',
         "expected a mass >= 0"),
        ('<mass value="1e9"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/>',
         "expected at most"),
        ('<mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="3"/>',
         "triangle inequality"),
        ('<mass value="1"/><inertia ixx="1" ixy="2" ixz="0" iyy="1" iyz="0" izz="1"/>',
         "positive semi-definite"),
        ('<mass value="1"/><inertia ixx="nan" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/>',
         "expected 1 finite number"),
        ('<mass value="1"/><inertia ixx="1" iyy="1" izz="1"/>', "attribute 'ixy' is missing"),
    ],
)
def test_non_physical_mass_or_inertia(tmp_path, inertial, pattern):
    arm = PARTS["arm"].replace(
        '<mass value="1"/><inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.001"/>',
        inertial,
    )
    fails(tmp_path, urdf_text(arm=arm), "slider", pattern)


@pytest.mark.parametrize(
    "table, pattern",
    [
        ({"base": "chassis"}, r"field 'base' is 'chassis'; expected a link of .*base_link"),
        ({"end_effector": "hand"}, r"'end_effector' is 'hand'.*tool"),
        ({"wheels": ["right_wheel_joint", "front"]}, r"'front' is not one.*left_wheel_joint"),
        ({"locked": {"elbow": 10}}, r"'elbow' is not one.*shoulder, slide"),
        ({"tau_max": {"nope": 1}}, r"'tau_max'.*'nope' is not one"),
        ({"bodies": {"nope": []}}, r"'bodies'.*'nope' is not one"),
        ({"disabled_pairs": [["upper", "nope"]]}, r"'nope' is not one.*slider"),
    ],
)
def test_unknown_names_list_those_that_exist(tmp_path, table, pattern):
    fails(tmp_path, urdf_text(), pattern, **table)


@pytest.mark.parametrize("kind", ["floating", "planar"])
def test_floating_or_planar_joint_in_the_arm(tmp_path, kind):
    arm = PARTS["arm"].replace('name="slide" type="prismatic"', f'name="slide" type="{kind}"')
    fails(tmp_path, urdf_text(arm=arm), "<joint name='slide'>", f"a {kind} joint on the arm",
          "expected revolute, continuous or prismatic")


def test_mimic_joint_in_the_arm(tmp_path):
    arm = PARTS["arm"].replace(
        '<axis xyz="1 0 0"/>', '<axis xyz="1 0 0"/><mimic joint="shoulder"/>'
    )
    fails(tmp_path, urdf_text(arm=arm), "<joint name='slide'>", "mimic joint")


def test_unknown_joint_type(tmp_path):
    arm = PARTS["arm"].replace('type="prismatic"', 'type="screw"')
    fails(tmp_path, urdf_text(arm=arm), "type='screw'", "expected one of revolute")


def test_movable_joint_off_the_chain_must_be_locked(tmp_path):
    head = """<link name="head"><inertial><origin xyz="0.02 0 0"/><mass value="0.5"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
    <joint name="pan" type="revolute"><parent link="base_link"/><child link="head"/>
      <origin xyz="-0.1 0 0.3"/><axis xyz="0 0 1"/>
      <limit lower="-1" upper="1" effort="1" velocity="1"/>
    </joint>"""
    msg = fails(tmp_path, urdf_text(extra=head), "<joint name='pan'>", "off the arm's chain",
                r"locked = \{ pan = ... \}")
    assert "deg" in msg
    free = load_urdf(write(tmp_path, urdf_text()), **TABLE)
    locked = load_urdf(write(tmp_path, urdf_text(extra=head)), **TABLE, locked={"pan": 90.0})
    assert locked.platform_mass == pytest.approx(free.platform_mass + 0.5, rel=1e-12)
    # the head's centre of mass turned by 90 deg: (-0.1, 0.02, 0.3) above the base frame
    m0, m1 = free.platform_mass, 0.5
    expected = (m0 * free.platform_com + m1 * (free.platform_com * 0 + [-0.1, 0.02, 0.38])) / (
        m0 + m1
    )
    assert locked.platform_com == pytest.approx(expected, abs=1e-12)


def test_more_joints_than_supported(tmp_path):
    links = []
    parent = "slider"
    for k in range(12):
        links.append(
            f"""<link name="l{k}"><inertial><mass value="0.1"/><inertia ixx="1e-4" ixy="0"
            ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link>
            <joint name="j{k}" type="continuous"><parent
            link="{parent}"/><child link="l{k}"/><axis xyz="0 0 1"/><limit effort="1"
            velocity="1"/></joint>"""
        )
        parent = f"l{k}"
    fails(tmp_path, urdf_text(extra="".join(links)), "14 movable joints", "at most 12",
          end_effector="l11")


def test_joint_without_effort(tmp_path):
    arm = PARTS["arm"].replace('effort="30" ', "")
    fails(tmp_path, urdf_text(arm=arm), "<joint name='shoulder'> <limit>", "effort=None",
          r"tau_max = \{ shoulder")


def test_end_effector_not_below_the_base(tmp_path):
    fails(tmp_path, urdf_text(), "'end_effector' is 'base_link'", "moved by at least one",
          end_effector="base_link")
    extra = """<link name="world"/><joint name="fix" type="fixed"><parent link="world"/>
    <child link="base_link"/></joint>"""
    fails(tmp_path, urdf_text(extra=extra), "'end_effector' is 'world'", "below the base",
          end_effector="world")
    fails(tmp_path, urdf_text(), "'end_effector' is 'caster_front'", "moved by at least one",
          end_effector="caster_front")


def test_wheels_not_on_one_axle(tmp_path):
    wheels = PARTS["wheels"].replace('<origin xyz="0 0.18 0"/>', '<origin xyz="0 0.18 0.05"/>')
    fails(tmp_path, urdf_text(wheels=wheels), "wheel centres at one height")
    wheels = (
        PARTS["wheels"]
        .replace('<axis xyz="0 1 0"/>', '<axis xyz="1 0 0"/>', 1)
        .replace('ixx="0.002" ixy="0" ixz="0" iyy="0.004"',
                 'ixx="0.004" ixy="0" ixz="0" iyy="0.002"', 1)
    )
    fails(tmp_path, urdf_text(wheels=wheels), "right_wheel_joint", "along the axle")


def test_no_support_polygon_without_casters(tmp_path):
    fails(tmp_path, urdf_text(casters=""), "field 'stability'", "no support polygon")
    robot = load_urdf(write(tmp_path, urdf_text(casters="")), **TABLE,
                      stability={"a": 0.1, "b": 0.15})
    assert robot.stability_polygon is None and robot.zmp_b == 0.15


def test_missing_file_and_mesh_outside_the_folder(tmp_path):
    with pytest.raises(FileFormatError, match="does not exist"):
        load_urdf(tmp_path / "none.urdf", **TABLE)
    arm = PARTS["arm"].replace(
        '<capsule radius="0.02" length="0.1"/>', '<mesh filename="../../etc/passwd"/>'
    )
    fails(tmp_path, urdf_text(arm=arm), "mesh '../../etc/passwd' is not a file inside")
