"""Every class of bad URDF input at the command line: exit code 2 and one line naming the file,
the element or field, and what was expected (``wmm-rpa robot FILE.urdf`` and ``wmm-rpa solve``
of a problem whose ``[robot]`` table names the URDF)."""

from __future__ import annotations

import re

import pytest

from experiments import cli
from tests.model.urdf_samples import PARTS, urdf_text, write
from wmm_gym.fields import MAX_FILE_BYTES

INERTIA = ('<mass value="1"/><inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" '
           'izz="0.001"/>')


def _chain(n: int) -> str:
    out, parent = [], "slider"
    for k in range(n):
        out.append(f'<link name="l{k}"><inertial>{INERTIA}</inertial></link><joint name="j{k}" '
                   f'type="continuous"><parent link="{parent}"/><child link="l{k}"/>'
                   '<axis xyz="0 0 1"/><limit effort="1" velocity="1"/></joint>')
        parent = f"l{k}"
    return "".join(out)


CASES = {
    "malformed XML": (urdf_text()[:-20], {}, r"not well-formed XML \(.*line \d+"),
    "entity expansion": (
        '<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY a "aaaa"><!ENTITY b "&a;&a;">]>\n'
        '<robot name="&b;"/>', {}, "declares the entity 'a'.*refused"),
    "external entity": (
        '<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY x SYSTEM "file:///etc/passwd">]>\n'
        '<robot name="x">&x;</robot>', {}, "entity 'x'.*refused"),
    "two parents": (urdf_text(extra='<joint name="again" type="fixed"><parent link="base_link"/>'
                                    '<child link="upper"/></joint>'), {},
                    "<joint name='again'>.*already has the parent"),
    "kinematic loop": (urdf_text(extra='<link name="a"/><link name="b"/><joint name="ab" '
                                       'type="fixed"><parent link="a"/><child link="b"/></joint>'
                                       '<joint name="ba" type="fixed"><parent link="b"/><child '
                                       'link="a"/></joint>'), {}, "kinematic loop through links"),
    "no inertial": (urdf_text(arm=PARTS["arm"].replace(f"<inertial>{INERTIA}</inertial>", "")),
                    {}, "<link name='slider'>.*without <inertial>"),
    "negative mass": (urdf_text(arm=PARTS["arm"].replace('<mass value="1"/>',
                                                         '<mass value="-1"/>')),
                      {}, "slider.*expected a mass >= 0"),
    "non-physical inertia": (urdf_text(arm=PARTS["arm"].replace('izz="0.001"', 'izz="0.01"')),
                             {}, "slider.*triangle inequality"),
    "unknown link": (urdf_text(), {"--end-effector": "hand"},
                     "end_effector' is 'hand'; expected a link of .*tiny.urdf.*tool"),
    "unknown joint": (urdf_text(), {"--wheels": ["right_wheel_joint", "front"]},
                      "'front' is not one.*left_wheel_joint"),
    "floating joint": (urdf_text(arm=PARTS["arm"].replace('type="prismatic"', 'type="floating"')),
                       {}, "<joint name='slide'>.*a floating joint on the arm.*expected revolute"),
    "planar joint": (urdf_text(arm=PARTS["arm"].replace('type="prismatic"', 'type="planar"')),
                     {}, "<joint name='slide'>.*a planar joint on the arm"),
    "mimic joint": (urdf_text(arm=PARTS["arm"].replace(
        '<axis xyz="1 0 0"/>', '<axis xyz="1 0 0"/><mimic joint="shoulder"/>')), {},
        "<joint name='slide'>.*mimic joint"),
    "over the size limit": (urdf_text(extra="<!--" + "x" * MAX_FILE_BYTES + "-->"), {},
                            "larger than 1048576 bytes"),
    "too many joints": (urdf_text(extra=_chain(12)), {"--end-effector": "l11"},
                        "14 movable joints.*at most 12"),
}

PARTS_ARGS = {"--base": "base_link", "--wheels": ["right_wheel_joint", "left_wheel_joint"],
              "--end-effector": "tool"}


@pytest.mark.parametrize("case", list(CASES))
def test_robot_command_exits_2_naming_file_element_and_expectation(tmp_path, capsys, case):
    text, args, pattern = CASES[case]
    path = write(tmp_path, text)
    argv = ["robot", str(path)]
    for k, v in {**PARTS_ARGS, **args}.items():
        argv += [k, *([v] if isinstance(v, str) else v)]
    code = cli.main(argv)
    _, err = capsys.readouterr()
    assert code == 2 and err.count("\n") == 1, err
    assert "tiny.urdf" in err and "Traceback" not in err, err
    assert re.search(pattern, err), (pattern, err)


PROBLEM = """start = [1.0, 1.0, 0.0, 10.0, 0.1]
floor = [5.0, 5.0]
stability = false
[robot]
urdf = "tiny.urdf"
base = "base_link"
wheels = ["right_wheel_joint", "left_wheel_joint"]
end_effector = "{ee}"
[goal]
config = [3.5, 3.5, 90.0, -30.0, 0.05]
"""


@pytest.mark.parametrize("case", ["no inertial", "external entity", "unknown link"])
def test_solve_of_a_problem_with_a_bad_urdf_exits_2(tmp_path, capsys, case):
    text, args, pattern = CASES[case]
    write(tmp_path, text)
    problem = tmp_path / "bad.toml"
    problem.write_text(PROBLEM.format(ee=args.get("--end-effector", "tool")))
    code = cli.main(["solve", str(problem), "--budget", "64", "--out", str(tmp_path / "out")])
    _, err = capsys.readouterr()
    assert code == 2 and err.count("\n") == 1, err
    assert re.search(pattern, err), (pattern, err)
    where = "bad.toml" if case == "unknown link" else "tiny.urdf"  # the table's field, the file
    assert where in err
    assert not (tmp_path / "out").exists()
