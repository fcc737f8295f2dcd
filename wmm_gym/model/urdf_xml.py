"""Reading a URDF file into plain records, safely and with messages that name the element.

A URDF may come from anywhere, so the XML goes through ``defusedxml``: a DTD's entity
declarations (the "billion laughs" expansion) and external entities or DTDs are refused before
anything is expanded or fetched. The elements are then read here rather than by a URDF library:
the format is small, and reading it ourselves gives every mistake a message naming the file,
the element and what was expected, reads nothing but the file (no mesh or package resolution
happens behind our back) and keeps the tree's bookkeeping (two parents, loops) explicit.
Pinocchio's own URDF parser is the independent check of the result (tests/model/test_urdf*).

Elements used: ``<link>`` with ``<inertial>`` (``<origin>``, ``<mass>``, ``<inertia>``) and
``<collision>`` (``<origin>``, ``<geometry>``: ``box``, ``cylinder``, ``sphere``, ``mesh``,
``capsule``); ``<joint>`` with ``<parent>``, ``<child>``, ``<origin>``, ``<axis>``,
``<limit>``, ``<mimic>``. Everything else (visuals, materials, transmissions, gazebo tags) is
ignored.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import defusedxml
import defusedxml.ElementTree as DET
import numpy as np

from wmm_gym.fields import MAX_FILE_BYTES, FileFormatError, read_regular, shown, shown_path
from wmm_gym.model.robot import rpy_matrix

MAX_ELEMENTS = 2000
"""Most ``<link>`` plus ``<joint>`` elements accepted in one URDF."""
JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
MOVABLE = ("revolute", "continuous", "prismatic")
_REQUIRED = object()


def matrix_rpy(R: np.ndarray) -> np.ndarray:
    """The inverse of :func:`rpy_matrix` (roll, pitch, yaw), pitch in [-pi/2, pi/2]."""
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    if math.hypot(R[0, 0], R[1, 0]) < 1e-12:  # gimbal lock: put everything into yaw
        return np.array([0.0, pitch, math.atan2(-R[0, 1], R[1, 1])])
    return np.array([math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])])


def transform(R: np.ndarray, p) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


@dataclass
class Shape:
    """One ``<collision>``: ``kind`` box/cylinder/sphere/capsule/mesh, ``T`` (4, 4) its pose
    in the link frame, ``size`` (box: 3 sides; cylinder, capsule: radius, length; sphere:
    radius; mesh: the scale), ``filename`` (mesh)."""

    kind: str
    T: np.ndarray
    size: tuple[float, ...]
    filename: str = ""


@dataclass
class Inertial:
    mass: float
    com: np.ndarray  # (3,) in the link frame
    inertia: np.ndarray  # (3, 3) about com, in the link frame's axes
    given: dict  # the six attributes as written, for messages


@dataclass
class UrdfLink:
    name: str
    inertial: Inertial | None
    shapes: list[Shape] = field(default_factory=list)


@dataclass
class Limit:
    effort: float | None
    velocity: float | None
    lower: float | None
    upper: float | None


@dataclass
class UrdfJoint:
    name: str
    type: str
    parent: str
    child: str
    T: np.ndarray  # (4, 4) child frame at q = 0 in the parent link's frame
    axis: np.ndarray  # (3,) unit, in the joint (child) frame
    limit: Limit | None
    mimic: bool


@dataclass
class Urdf:
    name: str
    links: dict[str, UrdfLink]
    joints: dict[str, UrdfJoint]
    path: Path


class UrdfReader:
    """Turns elements into records; :meth:`error` names the file and the element."""

    def __init__(self, path: Path | str):
        self.path = Path(path)
        self.name = shown_path(path)

    def error(self, where: str, what: str) -> FileFormatError:
        return FileFormatError(f"{self.name}: {where}: {what}")

    def numbers(self, el, attr: str, n: int, where: str, default=None) -> np.ndarray:
        text = el.get(attr) if el is not None else None
        if text is None:
            if default is None:
                raise self.error(where, f"attribute {attr!r} is missing; expected {n} numbers")
            return np.array(default, dtype=float)
        try:
            vals = np.array([float(v) for v in text.split()], dtype=float)
        except ValueError:
            vals = None
        if vals is None or len(vals) != n or not np.all(np.isfinite(vals)):
            raise self.error(
                where, f"{attr}={shown(text)}; expected {n} finite number{'s' * (n > 1)}"
            )
        return vals

    def number(self, el, attr: str, where: str, default=_REQUIRED) -> float | None:
        if el is None or el.get(attr) is None:
            if default is _REQUIRED:
                raise self.error(where, f"attribute {attr!r} is missing; expected a number")
            return default
        return float(self.numbers(el, attr, 1, where)[0])

    def origin(self, el, where: str) -> np.ndarray:
        o = el.find("origin")
        xyz = self.numbers(o, "xyz", 3, f"{where} <origin>", default=[0.0, 0.0, 0.0])
        rpy = self.numbers(o, "rpy", 3, f"{where} <origin>", default=[0.0, 0.0, 0.0])
        return transform(rpy_matrix(rpy), xyz)

    def inertial(self, el, where: str) -> Inertial | None:
        ine = el.find("inertial")
        if ine is None:
            return None
        where = f"{where} <inertial>"
        m = ine.find("mass")
        if m is None:
            raise self.error(where, "no <mass>; expected <mass value=...>")
        mass = self.number(m, "value", f"{where} <mass>")
        if mass < 0:
            raise self.error(f"{where} <mass>", f"value={mass:g}; expected a mass >= 0 (kg)")
        i = ine.find("inertia")
        keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
        if i is None:
            raise self.error(where, "no <inertia>; expected <inertia ixx=... izz=...>")
        g = {k: self.number(i, k, f"{where} <inertia>") for k in keys}  # all six, as urdfdom
        local = np.array(
            [
                [g["ixx"], g["ixy"], g["ixz"]],
                [g["ixy"], g["iyy"], g["iyz"]],
                [g["ixz"], g["iyz"], g["izz"]],
            ]
        )
        T = self.origin(ine, where)
        R = T[:3, :3]
        return Inertial(mass, T[:3, 3].copy(), R @ local @ R.T, g)

    def shape(self, col, where: str) -> Shape:
        geo = col.find("geometry")
        if geo is None or len(geo) != 1:
            raise self.error(where, "expected one <geometry> holding one shape")
        g = geo[0]
        at = f"{where} <{g.tag}>"
        T = self.origin(col, where)
        if g.tag == "box":
            size = tuple(self.numbers(g, "size", 3, at))
        elif g.tag in ("cylinder", "capsule"):
            size = (self.number(g, "radius", at), self.number(g, "length", at))
        elif g.tag == "sphere":
            size = (self.number(g, "radius", at),)
        elif g.tag == "mesh":
            fname = g.get("filename")
            if not fname:
                raise self.error(at, "attribute 'filename' is missing")
            scale = tuple(self.numbers(g, "scale", 3, at, default=[1.0, 1.0, 1.0]))
            if min(abs(s) for s in scale) == 0:
                raise self.error(at, f"scale={shown(g.get('scale'))}; expected non-zero scales")
            return Shape("mesh", T, scale, fname)
        else:
            raise self.error(at, "unknown shape; expected box, cylinder, sphere, capsule or mesh")
        if min(size) < 0 or (g.tag != "box" and size[0] <= 0):
            raise self.error(at, f"sizes {list(size)}; expected positive sizes (m)")
        return Shape(g.tag, T, size)

    def link(self, el) -> UrdfLink:
        name = self.element_name(el, "link")
        where = f"<link name={name!r}>"
        shapes = [self.shape(c, f"{where} <collision>") for c in el.findall("collision")]
        return UrdfLink(name, self.inertial(el, where), shapes)

    def element_name(self, el, tag: str) -> str:
        name = el.get("name")
        if not name or not name.isprintable() or len(name) > 200:
            raise self.error(f"<{tag} name={shown(name)}>", "expected a printable name")
        return name

    def joint(self, el) -> UrdfJoint:
        name = self.element_name(el, "joint")
        where = f"<joint name={name!r}>"
        jtype = el.get("type")
        if jtype not in JOINT_TYPES:
            raise self.error(
                where, f"type={shown(jtype)}; expected one of {', '.join(JOINT_TYPES)}"
            )
        ends = []
        for tag in ("parent", "child"):
            e = el.find(tag)
            if e is None or not e.get("link"):
                raise self.error(where, f"no <{tag} link=...>")
            ends.append(e.get("link"))
        axis = self.numbers(el.find("axis"), "xyz", 3, f"{where} <axis>", default=[1.0, 0.0, 0.0])
        norm = float(np.linalg.norm(axis))
        if jtype in MOVABLE and norm < 1e-9:
            raise self.error(f"{where} <axis>", "xyz is zero; expected a direction")
        lim = el.find("limit")
        limit = None
        if lim is not None:
            at = f"{where} <limit>"
            limit = Limit(
                *(
                    self.number(lim, k, at, default=None)
                    for k in ("effort", "velocity", "lower", "upper")
                )
            )
        return UrdfJoint(
            name,
            jtype,
            ends[0],
            ends[1],
            self.origin(el, where),
            axis / (norm if norm > 0 else 1.0),
            limit,
            el.find("mimic") is not None,
        )


def parse_xml(raw: bytes, path: Path | str, root_tag: str = "robot") -> ET.Element:
    """The root element (``<robot>``) of a URDF or SRDF text; entities and external references
    refused."""
    name = shown_path(path)
    if len(raw) > MAX_FILE_BYTES:
        raise FileFormatError(
            f"{name}: larger than {MAX_FILE_BYTES} bytes (1 MiB); expected a smaller file"
        )
    try:
        root = DET.fromstring(raw)
    except defusedxml.EntitiesForbidden as exc:
        raise FileFormatError(
            f"{name}: declares the entity {exc.name!r}; entities are refused (a URDF from "
            "elsewhere could expand them without bound); expected plain XML"
        ) from None
    except (defusedxml.ExternalReferenceForbidden, defusedxml.DTDForbidden) as exc:
        raise FileFormatError(
            f"{name}: refers to an external resource ({type(exc).__name__}); expected a "
            "self-contained XML file"
        ) from None
    except ET.ParseError as exc:
        raise FileFormatError(f"{name}: not well-formed XML ({exc})") from None
    if root.tag != root_tag:
        raise FileFormatError(f"{name}: the root element is <{root.tag}>; expected <{root_tag}>")
    return root


def read_urdf(path: Path | str) -> Urdf:
    """Parse a URDF file into :class:`Urdf` records; duplicate names and joints naming links
    that do not exist are errors. Raises :class:`FileFormatError` or ``FileNotFoundError``."""
    path = Path(path)
    raw = read_regular(path, MAX_FILE_BYTES, "URDF file")  # only a regular file, at most 1 MiB
    root = parse_xml(raw, path)
    rd = UrdfReader(path)
    els = root.findall("link") + root.findall("joint")
    if len(els) > MAX_ELEMENTS:
        raise rd.error("<robot>", f"{len(els)} links and joints; expected at most {MAX_ELEMENTS}")
    links: dict[str, UrdfLink] = {}
    for el in root.findall("link"):
        lk = rd.link(el)
        if lk.name in links:
            raise rd.error(f"<link name={lk.name!r}>", "a second link of this name")
        links[lk.name] = lk
    joints: dict[str, UrdfJoint] = {}
    parent_of: dict[str, str] = {}
    for el in root.findall("joint"):
        j = rd.joint(el)
        where = f"<joint name={j.name!r}>"
        if j.name in joints:
            raise rd.error(where, "a second joint of this name")
        for end in (j.parent, j.child):
            if end not in links:
                raise rd.error(where, f"link {end!r} does not exist{listing(links)}")
        if j.child in parent_of:
            raise rd.error(
                where,
                f"link {j.child!r} already has the parent joint {parent_of[j.child]!r}; a URDF is "
                "a tree (each link has at most one parent: no kinematic loops)",
            )
        parent_of[j.child] = j.name
        joints[j.name] = j
    _check_tree(rd, links, joints)
    return Urdf(root.get("name") or path.stem, links, joints, path)


def listing(names) -> str:
    """" (those there are: a, b, ...)": the names a wrong one could have meant, for messages."""
    names = sorted(names)
    more = f" and {len(names) - 30} more" if len(names) > 30 else ""
    return f" (those there are: {', '.join(names[:30])}{more})" if names else " (there are none)"


def _check_tree(rd: UrdfReader, links: dict, joints: dict) -> None:
    """Refuse kinematic loops: following parents from any link must end at a root."""
    parent = {j.child: j.parent for j in joints.values()}
    done: set[str] = set()
    for start in links:
        path, seen, node = [], set(), start
        while node in parent and node not in done:
            if node in seen:
                loop = path[path.index(node) :]
                raise rd.error(
                    "<robot>",
                    f"kinematic loop through links {', '.join(map(repr, loop))}; expected a tree",
                )
            seen.add(node)
            path.append(node)
            node = parent[node]
        done.update(path)
