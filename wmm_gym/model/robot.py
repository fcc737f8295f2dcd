"""Immutable robot models, loaded from TOML descriptions (docs/model.md).

A robot is a differential-drive platform (two driven wheels on one axle, massless casters)
carrying a serial arm of revolute and prismatic joints. Each :class:`Link` places its joint
frame in the previous link's frame (the platform frame P for the first) and turns or moves the
link about or along a fixed axis. A robot file gives each placement either in modified
Denavit-Hartenberg parameters (Khalil-Kleinfinger: frame j = frame j-1 * Rot(x, alpha_j)
Trans(x, d_j) Rot(z, theta_offset_j + qa_j) Trans(z, r_j)) or as ``origin_xyz``,
``origin_rpy_deg`` and ``axis`` as in URDF (docs/model.md).

Orders used everywhere:
- generalized coordinates q = (x, y, theta, qa_1 .. qa_na)  (3 + na columns);
- torques tau = (tau_p1 right wheel, tau_p2 left wheel, tau_a1 .. tau_a_na)  (2 + na columns).

A robot file is checked at load against physically sensible ranges (a value outside is a typo
or a unit mistake that would otherwise surface as NaN dynamics or unreadable figures much
later): wheel radius [0.01, 2] m, half track [0.01, 5] m, platform and link masses
[0.001, 1e5] kg (wheels [0, 1e5]), torque bounds [0.001, 1e6] N m, ZMP half-axes [0.001, 10] m,
lengths and coordinates within +-100 m, moments of inertia at most 1e5 kg m^2, at most 12 links.
Inertia tensors must be positive semi-definite with principal moments obeying the triangle
inequality I1 + I2 >= I3; giving ``izz`` alone (``ixx = iyy = 0``) is accepted for a body that
only yaws (the platform, and links behind vertical joints only); a wheel needs
``spin_inertia <= 2 diameter_inertia``. The footprint must be a simple convex polygon of at most
64 vertices (:func:`wmm_gym.polygons.check_polygon`).
"""

from __future__ import annotations

import functools
import pickle
import re
import weakref
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from wmm_gym.fields import Fields, FileFormatError, read_toml, resolve_named_file, shown_path
from wmm_gym.polygons import PolygonError, check_polygon

ROBOTS_DIR = Path(__file__).resolve().parent / "robots"


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _freeze_fields(obj, names: tuple[str, ...]) -> None:
    """Store the named fields of a frozen dataclass as read-only float arrays."""
    for name in names:
        object.__setattr__(obj, name, _frozen(getattr(obj, name)))


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rpy_matrix(rpy) -> np.ndarray:
    """URDF's roll-pitch-yaw (rad): R = Rz(yaw) Ry(pitch) Rx(roll), fixed axes x, y, z."""
    roll, pitch, yaw = (float(v) for v in rpy)
    return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)


JOINT_KINDS = ("revolute", "prismatic")


@dataclass(frozen=True)
class Body:
    """A collision capsule fixed in a link's frame: the segment ``start`` - ``end`` (3,) (m)
    swept by a sphere of ``radius`` (m); a sphere when start == end."""

    start: np.ndarray
    end: np.ndarray
    radius: float

    def __post_init__(self):
        _freeze_fields(self, ("start", "end"))
        object.__setattr__(self, "radius", float(self.radius))


@dataclass(frozen=True)
class Link:
    """One movable joint and the rigid body (link) it moves.

    The joint frame is ``origin_R, origin_p`` in the previous link's frame (P for the first
    link) at q = 0; the link frame is the joint frame turned by q about ``axis`` (revolute,
    rad) or moved by q along it (prismatic, m); ``axis`` is a unit vector in the joint frame
    (equal in the link frame). ``mass`` (kg), ``com`` (3,) and ``inertia`` (3, 3) about the
    centre of mass, both in the link frame. Bounds ``q_min, q_max`` (rad or m), ``tau_max``
    (N m or N: a prismatic joint's generalized force is the axial force), ``qd_max`` (rad/s or
    m/s, inf when not given). ``bodies``: the link's collision capsules. ``name`` the joint's
    name, ``link_name`` the moved link's.

    A modified Denavit-Hartenberg link (:meth:`from_mdh`) is the revolute joint about z with
    ``origin_R = Rx(alpha) Rz(theta_offset)`` and ``origin_p = d e_x + r Rx(alpha) e_z``.
    """

    name: str
    kind: str
    origin_R: np.ndarray
    origin_p: np.ndarray
    axis: np.ndarray
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    q_min: float
    q_max: float
    tau_max: float
    qd_max: float
    bodies: tuple[Body, ...]
    link_name: str = ""

    def __post_init__(self):
        if self.kind not in JOINT_KINDS:
            raise ValueError(f"joint {self.name!r}: kind {self.kind!r}; expected {JOINT_KINDS}")
        _freeze_fields(self, ("origin_R", "origin_p", "axis", "com", "inertia"))
        norm = float(np.linalg.norm(self.axis))
        if not abs(norm - 1.0) < 1e-9:
            raise ValueError(
                f"joint {self.name!r}: axis {self.axis.tolist()}; expected a unit vector"
            )
        R = self.origin_R
        if not (np.allclose(R.T @ R, np.eye(3), rtol=0, atol=1e-9) and np.linalg.det(R) > 0):
            raise ValueError(
                f"joint {self.name!r}: origin_R {R.tolist()}; expected a rotation matrix"
            )
        object.__setattr__(self, "bodies", tuple(self.bodies))
        for k in ("mass", "q_min", "q_max", "tau_max", "qd_max"):
            object.__setattr__(self, k, float(getattr(self, k)))

    @classmethod
    def from_mdh(
        cls,
        alpha: float,
        d: float,
        r: float,
        theta_offset: float = 0.0,
        *,
        kind: str = "revolute",
        **rest,
    ) -> Link:
        """The link of modified DH parameters (Khalil-Kleinfinger; rad, m): frame j = frame
        j-1 Rot(x, alpha) Trans(x, d) Rot(z, theta_offset + q) Trans(z, r) (revolute; a
        prismatic joint moves along z instead). ``rest``: the other fields of :class:`Link`."""
        Rx = rot_x(alpha)
        origin_p = np.array([d, 0.0, 0.0]) + r * Rx[:, 2]
        return cls(
            kind=kind,
            origin_R=Rx @ rot_z(theta_offset),
            origin_p=origin_p,
            axis=np.array([0.0, 0.0, 1.0]),
            **rest,
        )

    @property
    def is_revolute(self) -> bool:
        return self.kind == "revolute"

    @property
    def capsule_start(self) -> np.ndarray:
        """The first body's start (for code that knows one capsule per link)."""
        return self._first_body().start

    @property
    def capsule_end(self) -> np.ndarray:
        return self._first_body().end

    @property
    def capsule_radius(self) -> float:
        return self._first_body().radius

    def _first_body(self) -> Body:
        if not self.bodies:
            raise ValueError(f"joint {self.name!r} moves a link without collision bodies")
        return self.bodies[0]


def snap(x) -> float:
    """A model constant as a float, round-off about 0 and +-1 snapped (cos(pi/2) -> 0), so
    that the chains written per component drop it."""
    x = float(x)
    for ref in (0.0, 1.0, -1.0):
        if abs(x - ref) < 1e-14:
            return ref
    return x


@dataclass(frozen=True)
class JointStep:
    """One joint of the chain in z-aligned frames, the form every chain in the project uses.

    The aligned frame F_j = R_j C_j of link j (R_j its link frame) has the joint axis as its z
    axis: F_j = F_{j-1} R Rz(q_j), o_j = o_{j-1} + F_{j-1} p (revolute), F_j = F_{j-1} R,
    o_j = o_{j-1} + F_{j-1} p + q_j F_j e_z (prismatic), with F_0 = P. ``com`` and ``inertia``
    are the link's in F_j. For a joint about e_z (every modified-DH joint) C_j = I, so that
    R = origin_R and nothing is added: the constants of the description stay as they are.
    """

    revolute: bool
    R: np.ndarray  # (3, 3) C_{j-1}^T origin_R C_j
    p: np.ndarray  # (3,) C_{j-1}^T origin_p
    C: np.ndarray  # (3, 3) the link frame's axes in F_j's: R_j = F_j C^T
    mass: float
    com: np.ndarray  # (3,) C^T com
    inertia: np.ndarray  # (3, 3) C^T inertia C
    identity: bool  # C = I: the link frame is F_j

    @property
    def R_cols(self) -> tuple[tuple[float, ...], ...]:
        """R's columns as constants (:func:`snap` ped), for the chains written per component."""
        return tuple(tuple(snap(x) for x in col) for col in self.R.T)

    def to_aligned(self, v) -> np.ndarray:
        """A vector given in the link frame, in F_j's axes (C^T v)."""
        v = np.asarray(v, dtype=float)
        return v if self.identity else self.C.T @ v


def _z_to(axis: np.ndarray) -> np.ndarray:
    """A rotation C with C e_z = axis (unit): the smallest one; exactly I for e_z and a signed
    permutation for the other coordinate axes."""
    a = np.asarray(axis, dtype=float)
    if a[2] < 0:  # turn by pi about x first, then the small rotation to a from -e_z's side
        return _z_to(-a) @ np.diag([1.0, -1.0, -1.0])
    v = np.array([-a[1], a[0], 0.0])  # e_z x a
    vx = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + a[2])


def _joint_steps(links) -> tuple[JointStep, ...]:
    steps, C_prev = [], np.eye(3)
    for lk in links:
        C = _z_to(lk.axis)
        steps.append(
            JointStep(
                revolute=lk.is_revolute,
                R=C_prev.T @ lk.origin_R @ C,
                p=C_prev.T @ lk.origin_p,
                C=C,
                mass=lk.mass,
                com=C.T @ lk.com,
                inertia=C.T @ lk.inertia @ C,
                identity=bool(np.array_equal(C, np.eye(3))),
            )
        )
        C_prev = C
    return tuple(steps)


_INTERNED: weakref.WeakValueDictionary = weakref.WeakValueDictionary()


def _interned(values: tuple) -> RobotModel:
    """The robot of these field values: the one already in this process if an equal one is."""
    robot = RobotModel(*values)
    key = pickle.dumps(values[:-1], protocol=5)  # the values but ``source``
    return _INTERNED.setdefault(key, robot)


@dataclass(frozen=True)
class RobotModel:
    """A wheeled mobile manipulator (platform + wheels + serial arm). Immutable.

    Platform: ``platform_mass``, ``platform_com`` (3,) in P, ``platform_inertia`` (3, 3) about
    its centre of mass in P's axes, ``footprint`` (k, 2) convex polygon in P (counter-clockwise),
    ``platform_height`` (z_min, z_max).
    Wheels: ``wheel_radius`` rw, ``half_track`` Lw, ``wheel_mass`` (each),
    ``wheel_spin_inertia`` Iyw, ``wheel_diameter_inertia`` Ixw = Izw, ``wheel_tau_max``.
    Stability: ellipse half-axes ``zmp_a``, ``zmp_b`` about ``msp`` (2,) in P.
    Arm: ``links`` (na Link), the end-effector frame fixed in the last link's frame (in P when
    there is no arm): origin ``ee_offset`` (3,), rotation ``ee_rotation`` (3, 3).
    ``platform_bodies``: collision capsules fixed in P besides the footprint prism.
    ``stability_polygon``: (k, 2) convex counter-clockwise polygon in P the ZMP must stay in;
    None for the ellipse of half-axes ``zmp_a``, ``zmp_b`` about ``msp``.
    ``disabled_pairs``: pairs (frozensets) of body names whose self-collision is not checked.
    ``disabled_pairs_stated``: False when the robot's file lists none (a URDF without
    ``disabled_pairs`` or an SRDF): the problem loader then finds those always in contact
    (wmm_gym.tasks.self_collision), which this layer cannot, not knowing the geometry.
    """

    name: str
    description: str
    platform_mass: float
    platform_com: np.ndarray
    platform_inertia: np.ndarray
    footprint: np.ndarray
    platform_height: tuple[float, float]
    wheel_radius: float
    half_track: float
    wheel_mass: float
    wheel_spin_inertia: float
    wheel_diameter_inertia: float
    wheel_tau_max: float
    zmp_a: float
    zmp_b: float
    msp: np.ndarray
    links: tuple[Link, ...]
    ee_offset: np.ndarray
    ee_rotation: np.ndarray = field(default_factory=lambda: _frozen(np.eye(3)))
    platform_bodies: tuple[Body, ...] = ()
    stability_polygon: np.ndarray | None = None
    disabled_pairs: frozenset = frozenset()
    disabled_pairs_stated: bool = True
    source: str = field(default="", compare=False)

    def __reduce__(self):
        # unpickled (e.g. in a worker process), equal robots become one object, so that what
        # is cached per robot object (the dynamics' traced programs) and the checks that
        # tasks share a robot (``is``) hold across the evaluators sent one by one
        return _interned, (tuple(getattr(self, f.name) for f in fields(self)),)

    @property
    def na(self) -> int:
        """Number of arm joints."""
        return len(self.links)

    @property
    def nq(self) -> int:
        """Columns of q: (x, y, theta, qa...)."""
        return 3 + self.na

    @property
    def ntau(self) -> int:
        """Columns of tau: (right wheel, left wheel, arm joints...)."""
        return 2 + self.na

    @property
    def tau_max(self) -> np.ndarray:
        """(2 + na,) symmetric torque bounds in tau order."""
        return np.array(
            [self.wheel_tau_max, self.wheel_tau_max] + [lk.tau_max for lk in self.links]
        )

    @property
    def qa_min(self) -> np.ndarray:
        return np.array([lk.q_min for lk in self.links])

    @property
    def qa_max(self) -> np.ndarray:
        return np.array([lk.q_max for lk in self.links])

    @functools.cached_property
    def joint_steps(self) -> tuple[JointStep, ...]:
        """The arm's chain in z-aligned frames, one :class:`JointStep` per link."""
        return _joint_steps(self.links)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The arm joints' names, in q's order."""
        return tuple(lk.name for lk in self.links)

    @property
    def is_planar(self) -> bool:
        """True when no joint changes any height: every revolute axis vertical, every prismatic
        axis horizontal (so gravity does no work and the links' heights are constant)."""
        return all(_planar_steps(self.links))

    @property
    def total_mass(self) -> float:
        return self.platform_mass + 2 * self.wheel_mass + sum(lk.mass for lk in self.links)


def _planar_steps(links) -> list[bool]:
    """Per link: whether it and every link before it keep all heights constant (revolute axes
    vertical, prismatic axes horizontal in P). Evaluated at q = 0, which suffices: turns about
    vertical axes and translations keep vertical and horizontal directions so."""
    R = np.eye(3)
    ok, out = True, []
    for lk in links:
        R = R @ lk.origin_R
        z = (R @ lk.axis)[2]
        ok = ok and (abs(abs(z) - 1.0) < 1e-12 if lk.is_revolute else abs(z) < 1e-12)
        out.append(ok)
    return out


# Physically sensible ranges: a value outside is a typo or a unit mistake, and would make the
# dynamics overflow or the figures unreadable long after loading.
LENGTH_MAX = 100.0  # m: any offset, coordinate or capsule end
WHEEL_RADIUS = (0.01, 2.0)  # m
HALF_TRACK = (0.01, 5.0)  # m
MASS = (1e-3, 1e5)  # kg: platform and links (wheels may be massless)
INERTIA_MAX = 1e5  # kg m^2
TAU_MAX = (1e-3, 1e6)  # N m
ZMP_AXIS = (1e-3, 10.0)  # m
CAPSULE_RADIUS_MAX = 5.0  # m
QD_MAX = 1e4  # rad/s, deg/s or m/s: a joint speed bound
MAX_LINKS = 12
MAX_FOOTPRINT_VERTICES = 64


def _range(lo: float, hi: float) -> dict:
    return {"lo": lo, "hi": hi}


def _inertia(t: Fields, key: str, planar_ok: bool) -> np.ndarray:
    """An inertia tensor (3, 3) about the centre of mass: symmetric positive semi-definite with
    principal moments obeying the triangle inequality (I1 + I2 >= I3, a property of every rigid
    body). ``planar_ok``: the body only rotates about the vertical axis, so giving izz alone
    (ixx = iyy = 0, no products) is accepted, the shipped planar models' convention."""
    tab = t.table(key)
    vals = {k: tab.number(k, 0.0, lo=0.0, hi=INERTIA_MAX) for k in ("ixx", "iyy", "izz")}
    prods = {k: tab.number(k, 0.0, lo=-INERTIA_MAX, hi=INERTIA_MAX) for k in ("ixy", "ixz", "iyz")}
    tab.done()
    inertia = np.array(
        [
            [vals["ixx"], prods["ixy"], prods["ixz"]],
            [prods["ixy"], vals["iyy"], prods["iyz"]],
            [prods["ixz"], prods["iyz"], vals["izz"]],
        ]
    )
    only_z = vals["ixx"] == vals["iyy"] == 0.0 and not any(prods.values())
    if planar_ok and only_z:
        return inertia
    moments = np.linalg.eigvalsh(inertia)
    tol = 1e-9 * max(float(np.trace(inertia)), 1e-300)
    given = {**vals, **prods}
    if moments[0] < -tol:
        raise t.error(key, given, "a positive semi-definite inertia tensor (kg m^2)")
    if moments[0] + moments[1] < moments[2] - tol:
        why = " (izz alone is accepted only for a body that only yaws)" if only_z else ""
        raise t.error(
            key,
            given,
            "principal moments I1 <= I2 <= I3 with I1 + I2 >= I3 (the triangle inequality of "
            f"every rigid body; here {moments[0]:.4g} + {moments[1]:.4g} < {moments[2]:.4g})"
            + why,
        )
    return inertia


def convex_polygon(poly: np.ndarray, t: Fields, key: str) -> np.ndarray:
    """Check a polygon read from ``t[key]`` is simple and convex; return it counter-clockwise.

    :func:`wmm_gym.polygons.check_polygon` does the checks; its reason (naming the
    vertex or the edges at fault) becomes a :class:`FileFormatError` naming file and field.
    """
    try:
        return check_polygon(poly, convex=True)
    except PolygonError as exc:
        raise t.error(key, poly.tolist(), str(exc)) from None


def _check_lengths(t: Fields, keys: tuple[str, ...]) -> None:
    for key in keys:
        value = t.data.get(key)
        arr = np.abs(np.asarray(value, dtype=float)) if value is not None else np.zeros(1)
        if np.any(arr > LENGTH_MAX):
            raise t.error(key, value, f"coordinates within +-{LENGTH_MAX:g} m")


MDH_KEYS = ("alpha_deg", "d", "r", "theta_offset_deg")
GENERAL_KEYS = ("origin_xyz", "origin_rpy_deg", "axis")
MAX_BODIES = 16  # collision bodies per link


def _placement(t: Fields) -> dict:
    """The joint frame in the previous link's and the axis: from modified DH keys (the default,
    all zero) or from the general keys ``origin_xyz``, ``origin_rpy_deg`` (URDF's roll, pitch,
    yaw about fixed x, y, z) and ``axis`` (normalised; e_z by default)."""
    mdh = [k for k in MDH_KEYS if t.has(k)]
    general = [k for k in GENERAL_KEYS if t.has(k)]
    length = _range(-LENGTH_MAX, LENGTH_MAX)
    if mdh and general:
        raise t.error(
            general[0],
            t.data[general[0]],
            f"either modified DH keys ({', '.join(MDH_KEYS)}) or general ones "
            f"({', '.join(GENERAL_KEYS)}), not both; '{t.name(mdh[0])}' is given too",
        )
    if general:
        xyz = t.vector("origin_xyz", 3, default=[0.0, 0.0, 0.0], **length)
        rpy = t.vector("origin_rpy_deg", 3, default=[0.0, 0.0, 0.0], lo=-360.0, hi=360.0)
        axis = t.vector("axis", 3, default=[0.0, 0.0, 1.0], **length)
        norm = float(np.linalg.norm(axis))
        if norm < 1e-9:
            raise t.error("axis", axis.tolist(), "a non-zero direction vector")
        return dict(origin_R=rpy_matrix(np.deg2rad(rpy)), origin_p=xyz, axis=axis / norm)
    alpha = np.deg2rad(t.number("alpha_deg", 0.0, lo=-180.0, hi=180.0))
    d, r = t.number("d", 0.0, **length), t.number("r", 0.0, **length)
    theta = np.deg2rad(t.number("theta_offset_deg", 0.0, lo=-180.0, hi=180.0))
    Rx = rot_x(alpha)
    return dict(
        origin_R=Rx @ rot_z(theta),
        origin_p=np.array([d, 0.0, 0.0]) + r * Rx[:, 2],
        axis=np.array([0.0, 0.0, 1.0]),
    )


def _limits(t: Fields, kind: str) -> dict:
    """Joint bounds by kind: a revolute joint's in degrees (``q_limit_deg``, default +-180;
    ``qd_max_deg`` deg/s), a prismatic joint's in metres (``q_limit`` required; ``qd_max``
    m/s). Speed bounds are optional (inf)."""
    revolute = kind == "revolute"
    for key in ("q_limit", "qd_max") if revolute else ("q_limit_deg", "qd_max_deg"):
        if t.has(key):
            unit = "degrees (q_limit_deg, qd_max_deg)" if revolute else "metres (q_limit, qd_max)"
            raise t.error(key, t.data[key], f"the bounds of a {kind} joint in {unit}")
    if revolute:
        q_key, qd_key, to_si = "q_limit_deg", "qd_max_deg", np.deg2rad
        q_lim = t.vector(q_key, 2, default=[-180.0, 180.0], lo=-360.0, hi=360.0)
    else:
        q_key, qd_key, to_si = "q_limit", "qd_max", float
        q_lim = t.vector(q_key, 2, lo=-LENGTH_MAX, hi=LENGTH_MAX)
    qd = t.number(qd_key, lo=0.0, hi=QD_MAX, lo_open=True) if t.has(qd_key) else np.inf
    if q_lim[0] >= q_lim[1]:
        raise t.error(q_key, q_lim.tolist(), "[min, max] with min < max")
    return dict(
        q_min=float(to_si(q_lim[0])), q_max=float(to_si(q_lim[1])), qd_max=float(to_si(qd))
    )


def _body(t: Fields) -> Body:
    start = t.vector("start", 3, lo=-LENGTH_MAX, hi=LENGTH_MAX)
    end = t.vector("end", 3, lo=-LENGTH_MAX, hi=LENGTH_MAX)
    radius = t.number("radius", lo=0.0, hi=CAPSULE_RADIUS_MAX)
    t.done()
    return Body(start, end, radius)


def _bodies(t: Fields) -> tuple[Body, ...]:
    """One ``capsule = {...}`` or several ``[[arm.links.bodies]]`` (``bodies = []``: none)."""
    if t.has("capsule") and t.has("bodies"):
        raise t.error("bodies", t.data["bodies"], "either 'capsule' or 'bodies', not both")
    if t.has("bodies"):
        return tuple(_body(b) for b in t.tables("bodies", max_len=MAX_BODIES))
    return (_body(t.table("capsule")),)


def _link(t: Fields, index: int, R_before: np.ndarray, yaw_only: bool) -> Link:
    """Link ``index`` of the arm; ``R_before`` the previous link frame's rotation in P at
    q = 0 and ``yaw_only`` whether every joint before turns about a vertical axis (or slides):
    an izz-only inertia is accepted when this link too can only yaw."""
    kind = t.string("type", "revolute", choices=JOINT_KINDS)
    place = _placement(t)
    R = R_before @ place["origin_R"]
    if kind == "revolute":
        yaw_only = yaw_only and abs(abs((R @ place["axis"])[2]) - 1.0) < 1e-12
    yaw_only = yaw_only and abs(abs(R[2, 2]) - 1.0) < 1e-12
    length = _range(-LENGTH_MAX, LENGTH_MAX)
    link = Link(
        name=t.string("name", f"joint_{index + 1}", max_len=64),
        kind=kind,
        mass=t.number("mass", **_range(*MASS)),
        com=t.vector("com", 3, **length),
        inertia=_inertia(t, "inertia", yaw_only),
        tau_max=t.number("tau_max", **_range(*TAU_MAX)),
        bodies=_bodies(t),
        link_name=t.string("link_name", "", max_len=64),
        **place,
        **_limits(t, kind),
    )
    t.done()
    return link


def _links(arm: Fields, source) -> tuple[Link, ...]:
    """The arm's links, in order from the platform; joint names must be unique."""
    tables = arm.tables("links", max_len=MAX_LINKS)
    if not tables:
        raise FileFormatError(
            f"{shown_path(source)}: field 'arm.links' is empty; expected at least one "
            "[[arm.links]]"
        )
    links: list[Link] = []
    R, yaw_only = np.eye(3), True
    for i, tab in enumerate(tables):
        lk = _link(tab, i, R, yaw_only)
        R = R @ lk.origin_R
        yaw_only = yaw_only and (not lk.is_revolute or abs(abs((R @ lk.axis)[2]) - 1.0) < 1e-12)
        if lk.name in (other.name for other in links):
            raise tab.error("name", lk.name, "a joint name not used by another link")
        links.append(lk)
    return tuple(links)


def _wheels(wh: Fields) -> dict:
    wheels = dict(
        wheel_radius=wh.number("radius", **_range(*WHEEL_RADIUS)),
        half_track=wh.number("half_track", **_range(*HALF_TRACK)),
        wheel_mass=wh.number("mass", 0.0, lo=0.0, hi=MASS[1]),
        wheel_spin_inertia=wh.number("spin_inertia", 0.0, lo=0.0, hi=INERTIA_MAX),
        wheel_diameter_inertia=wh.number("diameter_inertia", 0.0, lo=0.0, hi=INERTIA_MAX),
        wheel_tau_max=wh.number("tau_max", **_range(*TAU_MAX)),
    )
    spin, diam = wheels["wheel_spin_inertia"], wheels["wheel_diameter_inertia"]
    if spin > 2 * diam * (1 + 1e-9):
        raise wh.error(
            "spin_inertia",
            spin,
            f"at most 2 diameter_inertia = {2 * diam:g} kg m^2 (triangle inequality: "
            "Ixw + Izw >= Iyw for a wheel with Ixw = Izw)",
        )
    wh.done()
    return wheels


def parse_robot(data: dict, source: str | Path) -> RobotModel:
    """Build a :class:`RobotModel` from a parsed TOML table; errors name ``source``."""
    top = Fields(data, source)
    name = top.string("name")
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}", name) or ".." in name:
        raise top.error(
            "name", name, "1 to 64 letters, digits, '.', '_' or '-', starting with a letter or "
            "digit, without '..'"
        )
    description = top.string("description", "")

    plat = top.table("platform")
    footprint = convex_polygon(
        plat.matrix("footprint", 2, min_rows=3, max_rows=MAX_FOOTPRINT_VERTICES), plat, "footprint"
    )
    _check_lengths(plat, ("footprint",))
    height = plat.vector("height", 2, lo=0.0, hi=LENGTH_MAX)
    if height[0] >= height[1]:
        raise plat.error("height", height.tolist(), "[z_min, z_max] with z_min < z_max")
    p_mass = plat.number("mass", **_range(*MASS))
    p_com = plat.vector("com", 3, lo=-LENGTH_MAX, hi=LENGTH_MAX)
    p_inertia = _inertia(plat, "inertia", planar_ok=True)
    plat.done()

    wheels = _wheels(top.table("wheels"))

    st = top.table("stability")
    polygon, size = None, {}
    if "polygon" in st.data:  # a convex stability region in P; a, b then optional
        polygon = convex_polygon(
            st.matrix("polygon", 2, min_rows=3, max_rows=MAX_FOOTPRINT_VERTICES), st, "polygon"
        )
        _check_lengths(st, ("polygon",))
        e = np.roll(polygon, -1, axis=0) - polygon
        area2 = float(np.sum(polygon[:, 0] * e[:, 1] - polygon[:, 1] * e[:, 0]))
        size = {"default": float(np.clip(area2 / np.sum(np.hypot(e[:, 0], e[:, 1])),
                                         *ZMP_AXIS))}  # fmt: skip
    zmp_a = st.number("a", **size, **_range(*ZMP_AXIS))
    zmp_b = st.number("b", **size, **_range(*ZMP_AXIS))
    msp = st.vector("msp", 2, default=[0.0, 0.0], lo=-LENGTH_MAX, hi=LENGTH_MAX)
    st.done()

    arm = top.table("arm")
    links = _links(arm, source)
    ee = arm.vector("ee", 3, lo=-LENGTH_MAX, hi=LENGTH_MAX)
    ee_rpy = arm.vector("ee_rpy_deg", 3, default=[0.0, 0.0, 0.0], lo=-360.0, hi=360.0)
    arm.done()
    top.done()

    return RobotModel(
        name=name,
        description=description,
        platform_mass=p_mass,
        platform_com=_frozen(p_com),
        platform_inertia=_frozen(p_inertia),
        footprint=_frozen(footprint),
        platform_height=(float(height[0]), float(height[1])),
        zmp_a=zmp_a,
        zmp_b=zmp_b,
        msp=_frozen(msp),
        stability_polygon=None if polygon is None else _frozen(polygon),
        links=links,
        ee_offset=_frozen(ee),
        ee_rotation=_frozen(rpy_matrix(np.deg2rad(ee_rpy))),
        source=str(source),
        **wheels,
    )


def available_robots() -> list[str]:
    return sorted(p.stem for p in ROBOTS_DIR.glob("*.toml"))


TABLE_READERS: dict[str, Callable[[Fields, Path], RobotModel]] = {}
"""Readers of robot files written in another form, by the key that marks it: ``"urdf"`` (a
file naming a URDF) is :func:`wmm_gym.model.urdf.robot_from_table`, which registers itself
(the package imports it), so that this module, which that reader builds on, need not import
it."""


def load_robot(name_or_path: str | Path | RobotModel) -> RobotModel:
    """Load a shipped robot by name (``"wmm1"``, ``"wmm2"``, ``"wmm3"``) or a TOML file by path.

    Raises ``ValueError`` (a :class:`FileFormatError` for a bad file) naming the file, field,
    value and what was expected; an unknown name lists the available robots.
    """
    if isinstance(name_or_path, RobotModel):
        return name_or_path
    path = resolve_named_file(name_or_path, ROBOTS_DIR, "robot")
    data = read_toml(path)
    for key, reader in TABLE_READERS.items():
        if key in data:  # a robot file naming a URDF, say
            return reader(Fields(data, path), path.parent)
    return parse_robot(data, path)
