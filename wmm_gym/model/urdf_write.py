"""Writing a robot as URDF (``wmm-rpa robot wmm3 --urdf OUT``), and the robot file beside it.

The URDF's ``base_link`` is the platform frame P; the wheels are continuous joints at
(0, -+Lw, rw) about y; each arm link is a joint whose origin is the link's placement, with
the link's inertial and its collision bodies as ``<capsule>`` elements (the common extension;
a zero-length capsule is written as a sphere); the end-effector frame is a fixed ``ee_link``.
The base link's collision box gives the footprint when the footprint is a rectangle aligned
with P (else it is stated). What URDF cannot say (the stability region, a footprint that is no
box, disabled pairs, the name) goes into the robot file's table, so reading both gives the same
numbers (tests/model/test_urdf_roundtrip.py). Unbounded joint speeds are written as
``velocity="1e+09"`` (URDF requires a number; read back as unbounded).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np

from wmm_gym.model.robot import QD_MAX, RobotModel
from wmm_gym.model.urdf_xml import matrix_rpy

UNBOUNDED_SPEED = 1e9
"""Written for an unbounded joint speed (read back as unbounded: above robot.QD_MAX)."""
WHEEL_WIDTH = 0.04


def _f(v) -> str:
    return " ".join(repr(float(x)) for x in np.atleast_1d(v))


def _origin(parent, p, R=None) -> None:
    rpy = matrix_rpy(R) if R is not None else np.zeros(3)
    ET.SubElement(parent, "origin", xyz=_f(p), rpy=_f(rpy))


def _inertial(link, mass, com, inertia) -> None:
    if mass <= 0:
        return
    ine = ET.SubElement(link, "inertial")
    _origin(ine, com)
    ET.SubElement(ine, "mass", value=repr(float(mass)))
    names = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    idx = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
    ET.SubElement(ine, "inertia", {n: repr(float(inertia[i])) for n, i in zip(names, idx,
                                                                              strict=True)})


def _direction_rotation(d: np.ndarray) -> np.ndarray:
    """A rotation whose z axis is the unit vector d."""
    z = d / np.linalg.norm(d)
    x = np.cross([0.0, 1.0, 0.0] if abs(z[1]) < 0.9 else [1.0, 0.0, 0.0], z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _capsule(link, body) -> None:
    col = ET.SubElement(link, "collision")
    a, b = np.asarray(body.start), np.asarray(body.end)
    length = float(np.linalg.norm(b - a))
    geo = ET.Element("geometry")
    if length == 0.0:
        _origin(col, a)
        ET.SubElement(geo, "sphere", radius=repr(float(body.radius)))
    else:
        _origin(col, (a + b) / 2, _direction_rotation(b - a))
        ET.SubElement(geo, "capsule", radius=repr(float(body.radius)), length=repr(length))
    col.append(geo)


def _joint(root, name, kind, parent, child, p, R=None, axis=None, limit=None) -> None:
    j = ET.SubElement(root, "joint", name=name, type=kind)
    ET.SubElement(j, "parent", link=parent)
    ET.SubElement(j, "child", link=child)
    _origin(j, p, R)
    if axis is not None:
        ET.SubElement(j, "axis", xyz=_f(axis))
    if limit is not None:
        ET.SubElement(j, "limit", {k: repr(float(v)) for k, v in limit.items()})


def _speed(v: float) -> float:
    return v if math.isfinite(v) and v <= QD_MAX else UNBOUNDED_SPEED


def _box_footprint(robot: RobotModel) -> tuple[np.ndarray, np.ndarray] | None:
    """(centre, size) of a box whose hull with the written wheels is the footprint and
    platform height, or None when the footprint is no rectangle aligned with P or the wheels
    would stick out of it."""
    f = np.asarray(robot.footprint)
    lo, hi = f.min(axis=0), f.max(axis=0)
    corners = {(x, y) for x in (lo[0], hi[0]) for y in (lo[1], hi[1])}
    if len(f) != 4 or {tuple(v) for v in f} != corners:
        return None
    rw, lw = robot.wheel_radius, robot.half_track
    h0, h1 = robot.platform_height
    wheels_in = (lo[0] <= -rw and hi[0] >= rw and lo[1] <= -lw - WHEEL_WIDTH / 2
                 and hi[1] >= lw + WHEEL_WIDTH / 2 and 2 * rw <= h1)
    if not wheels_in or h0 > 0:
        return None
    return np.array([*(lo + hi) / 2, (h0 + h1) / 2]), np.array([*(hi - lo), h1 - h0])


def robot_urdf(robot: RobotModel, urdf_name: str) -> tuple[str, dict]:
    """The URDF text of ``robot`` and the robot file's table (``urdf = urdf_name`` and what
    URDF cannot say) that together load back to the same robot."""
    root = ET.Element("robot", name=robot.name)
    about = (robot.description or robot.name).replace("--", "- -")
    root.append(ET.Comment(f" {about}: written by wmm-gym; the "
                           "base_link frame is the platform frame P (docs/model.md) "))
    base = ET.SubElement(root, "link", name="base_link")
    _inertial(base, robot.platform_mass, robot.platform_com, robot.platform_inertia)
    table: dict = {"urdf": urdf_name, "base": "base_link",
                   "wheels": ["right_wheel_joint", "left_wheel_joint"],
                   "end_effector": "ee_link", "name": robot.name}
    if robot.description:
        table["description"] = robot.description
    box = _box_footprint(robot)
    if box is not None:
        col = ET.SubElement(base, "collision")
        _origin(col, box[0])
        geo = ET.SubElement(col, "geometry")
        ET.SubElement(geo, "box", size=_f(box[1]))
    else:
        table["footprint"] = np.asarray(robot.footprint).tolist()
        table["platform_height"] = list(map(float, robot.platform_height))
    if robot.platform_bodies:
        extra = ET.SubElement(root, "link", name="platform_bodies")
        for b in robot.platform_bodies:
            _capsule(extra, b)
        _joint(root, "platform_bodies_joint", "fixed", "base_link", "platform_bodies", np.zeros(3))
    rw, lw = robot.wheel_radius, robot.half_track
    wheel_I = np.diag([robot.wheel_diameter_inertia, robot.wheel_spin_inertia,
                       robot.wheel_diameter_inertia])
    for side, y in (("right", -lw), ("left", lw)):
        link = ET.SubElement(root, "link", name=f"{side}_wheel_link")
        _inertial(link, robot.wheel_mass, np.zeros(3), wheel_I)
        col = ET.SubElement(link, "collision")
        _origin(col, np.zeros(3), _direction_rotation(np.array([0.0, 1.0, 0.0])))
        geo = ET.SubElement(col, "geometry")
        ET.SubElement(geo, "cylinder", radius=repr(float(rw)), length=repr(WHEEL_WIDTH))
        _joint(root, f"{side}_wheel_joint", "continuous", "base_link", f"{side}_wheel_link",
               [0.0, y, rw], axis=[0.0, 1.0, 0.0],
               limit={"effort": robot.wheel_tau_max, "velocity": UNBOUNDED_SPEED})
    parent = "base_link"
    names = []
    for k, lk in enumerate(robot.links):
        child = lk.link_name or f"link_{k + 1}"
        names.append(child)
        link = ET.SubElement(root, "link", name=child)
        _inertial(link, lk.mass, lk.com, lk.inertia)
        for b in lk.bodies:
            _capsule(link, b)
        _joint(root, lk.name, lk.kind, parent, child, lk.origin_p, lk.origin_R, axis=lk.axis,
               limit={"lower": lk.q_min, "upper": lk.q_max, "effort": lk.tau_max,
                      "velocity": _speed(lk.qd_max)})
        parent = child
    ET.SubElement(root, "link", name="ee_link")
    _joint(root, "ee_joint", "fixed", parent, "ee_link", robot.ee_offset, robot.ee_rotation)
    if robot.stability_polygon is not None:
        table["stability"] = {"polygon": np.asarray(robot.stability_polygon).tolist()}
    else:
        table["stability"] = {"a": float(robot.zmp_a), "b": float(robot.zmp_b),
                              "msp": np.asarray(robot.msp, dtype=float).tolist()}
    part = {"platform": "base_link", **{lk.link_name or f"link {k + 1}": names[k]
                                        for k, lk in enumerate(robot.links)}}
    if robot.disabled_pairs_stated or robot.disabled_pairs:  # [] too: nothing to find on load
        table["disabled_pairs"] = sorted(sorted(part[n] for n in pair)
                                         for pair in robot.disabled_pairs)
    ET.indent(root)
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n", table
