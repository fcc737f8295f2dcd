# ruff: noqa: E501  (URDF text, one element a line)
"""A small valid URDF robot for the URDF tests, built from parts that tests change one by one."""

from __future__ import annotations

from pathlib import Path

HALF_PI = "1.5707963267948966"

PARTS = {
    "head": '<?xml version="1.0"?>\n<robot name="tiny">\n',
    "base": """  <link name="base_link">
    <inertial><origin xyz="0 0 0.05"/><mass value="20"/>
      <inertia ixx="0.5" ixy="0" ixz="0" iyy="0.6" iyz="0" izz="0.8"/></inertial>
    <collision><origin xyz="0 0 0.05"/><geometry><box size="0.5 0.4 0.2"/></geometry></collision>
  </link>
""",
    "wheels": "".join(
        f"""  <link name="{s}_wheel">
    <inertial><mass value="1"/><inertia ixx="0.002" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.002"/></inertial>
    <collision><origin rpy="{HALF_PI} 0 0"/><geometry><cylinder radius="0.08" length="0.04"/></geometry></collision>
  </link>
  <joint name="{s}_wheel_joint" type="continuous"><parent link="base_link"/><child link="{s}_wheel"/>
    <origin xyz="0 {y} 0"/><axis xyz="0 1 0"/><limit effort="10" velocity="20"/></joint>
"""
        for s, y in (("right", -0.18), ("left", 0.18))
    ),
    "casters": "".join(
        f"""  <link name="caster_{n}"><collision><geometry><sphere radius="0.03"/></geometry></collision></link>
  <joint name="caster_{n}_joint" type="fixed"><parent link="base_link"/><child link="caster_{n}"/>
    <origin xyz="{x} 0 -0.05"/></joint>
"""
        for n, x in (("front", 0.2), ("rear", -0.2))
    ),
    "arm": """  <link name="upper"><inertial><origin xyz="0 0 0.1"/><mass value="2"/>
      <inertia ixx="0.01" ixy="0.001" ixz="0" iyy="0.01" iyz="0" izz="0.004"/></inertial>
    <collision><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.03" length="0.2"/></geometry></collision></link>
  <joint name="shoulder" type="revolute"><parent link="base_link"/><child link="upper"/>
    <origin xyz="0.1 0 0.15"/><axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="30" velocity="2"/></joint>
  <link name="slider"><inertial><mass value="1"/><inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.001"/></inertial>
    <collision><geometry><capsule radius="0.02" length="0.1"/></geometry></collision></link>
  <joint name="slide" type="prismatic"><parent link="upper"/><child link="slider"/>
    <origin xyz="0 0 0.2" rpy="0 0.3 0"/><axis xyz="1 0 0"/><limit lower="0" upper="0.2" effort="100" velocity="0.5"/></joint>
  <link name="tool"/>
  <joint name="tool_joint" type="fixed"><parent link="slider"/><child link="tool"/><origin xyz="0.05 0 0"/></joint>
""",
    "tail": "</robot>\n",
}

TABLE = {
    "base": "base_link",
    "wheels": ["right_wheel_joint", "left_wheel_joint"],
    "end_effector": "tool",
}


def urdf_text(**changes: str) -> str:
    """The URDF with some parts replaced (``part=text``) or extra text (``extra=...``)."""
    parts = {**PARTS, **{k: v for k, v in changes.items() if k != "extra"}}
    body = "".join(parts[k] for k in ("head", "base", "wheels", "casters", "arm"))
    return body + changes.get("extra", "") + parts["tail"]


def write(tmp_path: Path, text: str, name: str = "tiny.urdf") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path
