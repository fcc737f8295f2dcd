"""The table of a URDF robot (:mod:`wmm_gym.model.urdf`): its fields read into SI units, the
names checked against the URDF's (a wrong one lists those there are), and an SRDF's disabled
pairs."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wmm_gym.fields import MAX_FILE_BYTES, Fields, FileFormatError, read_regular, shown_path
from wmm_gym.model import robot as rb
from wmm_gym.model.robot import Body
from wmm_gym.model.urdf_xml import MOVABLE, Urdf, listing, parse_xml


@dataclass
class Options:
    """The table's fields, in SI units."""

    base: str
    wheels: tuple[str, str]
    end_effector: str
    locked: dict[str, float]
    joint_limits: dict[str, tuple[float, float]]
    tau_max: dict[str, float]
    velocity_max: dict[str, float]
    wheel_radius: float | None
    half_track: float | None
    stability: dict | None
    footprint: np.ndarray | None
    platform_height: tuple[float, float] | None
    bodies: dict[str, tuple[Body, ...]]
    disabled_pairs: list[tuple[str, str]] | None  # None: neither listed nor an SRDF's
    name: str | None
    description: str


# -------------------------------------------------------------------------------------------
# The table
# -------------------------------------------------------------------------------------------
URDF_KEYS = ("urdf", "base", "wheels", "end_effector")


def _names(t: Fields, key: str, known, what: str) -> None:
    for name in t.data.get(key, {}) if isinstance(t.data.get(key), dict) else ():
        if name not in known:
            raise t.error(key, t.data[key], f"a table keyed by {what} of the URDF; {name!r} is "
                          f"not one{listing(known)}")


def _per_joint(t: Fields, key: str, urdf: Urdf, angular=True) -> dict[str, float]:
    """``key = {joint = value}`` of movable joints -> SI (``angular``: a revolute joint's
    value in degrees, turned into radians)."""
    tab = t.table(key, {})
    joints = {n: j for n, j in urdf.joints.items() if j.type in MOVABLE}
    _names(t, key, joints, "the movable joints")
    out = {}
    for name, j in joints.items():
        if tab.has(name):
            v = tab.number(name)
            out[name] = v if j.type == "prismatic" or not angular else math.radians(v)
    tab.done()
    return out


def _srdf_pairs(t: Fields, folder: Path | None) -> list[list[str]]:
    """The ``<disable_collisions link1=.. link2=..>`` pairs of the SRDF file ``t["srdf"]``
    (MoveIt's semantic description, read as safely as a URDF)."""
    rel = t.string("srdf")
    path = Path(rel).expanduser()
    if not path.is_absolute() and folder is not None:
        path = Path(folder) / path
    try:
        root = parse_xml(read_regular(path, MAX_FILE_BYTES, "SRDF file"), path, "robot")
    except FileNotFoundError:
        raise t.error("srdf", rel, f"the path of an SRDF file ({shown_path(path)} does not "
                      "exist)") from None
    out = []
    for el in root.iter("disable_collisions"):
        a, b = el.get("link1"), el.get("link2")
        if not a or not b:
            raise FileFormatError(f"{shown_path(path)}: <disable_collisions>: expected "
                                  "attributes link1 and link2")
        out.append([a, b])
    return out


def _wheels(t: Fields, urdf: Urdf) -> list[str]:
    """``wheels``: the names of two different wheel joints of the URDF [right, left]."""
    joints = urdf.joints
    wheels = t.raw("wheels")
    if not (isinstance(wheels, list) and len(wheels) == 2 and all(isinstance(w, str) for w in
                                                                  wheels)):
        raise t.error("wheels", wheels, "the names of the two wheel joints [right, left]")
    for w in wheels:
        if w not in joints:
            raise t.error("wheels", wheels, f"joints of {shown_path(urdf.path)}; {w!r} is not "
                          f"one{listing(joints)}")
    if wheels[0] == wheels[1]:
        raise t.error("wheels", wheels, "two different joints [right, left]")
    return wheels


def _joint_limits(t: Fields, urdf: Urdf) -> dict[str, tuple[float, ...]]:
    """``joint_limits``: [lo, hi] per movable joint (deg, or m for a prismatic one), in SI."""
    joints = urdf.joints
    limits = {}
    tab = t.table("joint_limits", {})
    _names(t, "joint_limits", {n for n, j in joints.items() if j.type in MOVABLE},
           "the movable joints")
    for name, j in joints.items():
        if tab.has(name):
            v = tab.vector(name, 2)
            if v[0] >= v[1]:
                raise tab.error(name, v.tolist(), "[lo, hi] with lo < hi")
            limits[name] = tuple(v if j.type == "prismatic" else np.deg2rad(v))
    tab.done()
    return limits


def _stability(t: Fields) -> dict[str, Any] | None:
    """``stability``: a support polygon, or the ZMP ellipse's axes ``a``, ``b`` and centre."""
    if not t.has("stability"):
        return None
    length = dict(lo=-rb.LENGTH_MAX, hi=rb.LENGTH_MAX)
    st = t.table("stability")
    if st.has("polygon"):
        stability = {"polygon": st.matrix("polygon", 2, min_rows=3,
                                          max_rows=rb.MAX_FOOTPRINT_VERTICES)}
    else:
        stability = {"a": st.number("a", lo=rb.ZMP_AXIS[0], hi=rb.ZMP_AXIS[1]),
                     "b": st.number("b", lo=rb.ZMP_AXIS[0], hi=rb.ZMP_AXIS[1]),
                     "msp": st.vector("msp", 2, default=[0.0, 0.0], **length)}
    st.done()
    return stability


def _bodies(t: Fields, urdf: Urdf) -> dict[str, tuple[Body, ...]]:
    """``bodies``: collision bodies per link."""
    bodies = {}
    btab = t.table("bodies", {})
    _names(t, "bodies", urdf.links, "the links")
    for name in urdf.links:
        if btab.has(name):
            bodies[name] = tuple(rb._body(b) for b in btab.tables(name, max_len=rb.MAX_BODIES))
    btab.done()
    return bodies


def _disabled_pairs(t: Fields, folder: Path | None) -> list[Any] | None:
    """``disabled_pairs`` [[a, b], ...], then those of the ``srdf`` file if given; None when
    the table has neither (the pairs are then found from the geometry)."""
    if not (t.has("disabled_pairs") or t.has("srdf")):
        return None
    pairs = t.raw("disabled_pairs", [])
    if not (isinstance(pairs, list) and all(isinstance(p, list) and len(p) == 2 and
                                            all(isinstance(n, str) for n in p) for p in pairs)):
        raise t.error("disabled_pairs", pairs, "a list of pairs of link names [[a, b], ...]")
    if t.has("srdf"):
        pairs = pairs + _srdf_pairs(t, folder)
    return pairs


def _robot_name(t: Fields) -> str | None:
    """``name``: the robot's name (used in file names), None when not given."""
    name = t.string("name", "") or None
    if name is not None and (not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}", name)
                             or ".." in name):
        raise t.error("name", name, "1 to 64 letters, digits, '.', '_' or '-', starting with a "
                      "letter or digit, without '..'")
    return name


def read_options(t: Fields, urdf: Urdf, folder: Path | None = None) -> Options:
    links = urdf.links
    base = t.string("base")
    if base not in links:
        raise t.error("base", base, f"a link of {shown_path(urdf.path)}{listing(links)}")
    wheels = _wheels(t, urdf)
    ee = t.string("end_effector")
    if ee not in links:
        raise t.error("end_effector", ee, f"a link of {shown_path(urdf.path)}{listing(links)}")
    limits = _joint_limits(t, urdf)
    stability = _stability(t)
    height = t.vector("platform_height", 2, default=None, lo=0.0, hi=rb.LENGTH_MAX)
    if height is not None and height[0] >= height[1]:
        raise t.error("platform_height", height.tolist(), "[z_min, z_max] with z_min < z_max")
    bodies = _bodies(t, urdf)
    pairs = _disabled_pairs(t, folder)
    name = _robot_name(t)
    return Options(
        base=base,
        wheels=(wheels[0], wheels[1]),
        end_effector=ee,
        locked=_per_joint(t, "locked", urdf),
        joint_limits=limits,
        tau_max=_per_joint(t, "tau_max", urdf, angular=False),
        velocity_max=_per_joint(t, "velocity_max", urdf),
        wheel_radius=t.number("wheel_radius", None, lo=rb.WHEEL_RADIUS[0], hi=rb.WHEEL_RADIUS[1])
        if t.has("wheel_radius") else t.raw("wheel_radius", None),
        half_track=t.number("half_track", None, lo=rb.HALF_TRACK[0], hi=rb.HALF_TRACK[1])
        if t.has("half_track") else t.raw("half_track", None),
        stability=stability,
        footprint=t.matrix("footprint", 2, min_rows=3, max_rows=rb.MAX_FOOTPRINT_VERTICES)
        if t.has("footprint") else t.raw("footprint", None),
        platform_height=tuple(height) if height is not None else None,
        bodies=bodies,
        disabled_pairs=None if pairs is None else [tuple(p) for p in pairs],
        name=name,
        description=t.string("description", ""),
    )


