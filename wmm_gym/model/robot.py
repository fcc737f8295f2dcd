"""Immutable robot models, loaded from TOML descriptions (docs/model.md).

A robot is a differential-drive platform (two driven wheels on one axle, massless casters)
carrying a serial arm of revolute joints in modified Denavit-Hartenberg parameters
(Khalil-Kleinfinger): frame j = frame j-1 * Rot(x, alpha_j) Trans(x, d_j)
Rot(z, theta_offset_j + qa_j) Trans(z, r_j), frame 0 = the platform frame P.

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

import pickle
import re
import weakref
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


@dataclass(frozen=True)
class Link:
    """One revolute joint and the link it moves, in modified DH parameters.

    Attributes: ``alpha, d, r, theta_offset`` (rad, m); ``mass`` (kg); ``com`` (3,) centre of
    mass in frame j; ``inertia`` (3, 3) about the centre of mass in frame j's axes;
    ``q_min, q_max`` joint bounds (rad); ``tau_max`` (N m); collision capsule
    ``capsule_start, capsule_end`` (3,) in frame j and ``capsule_radius`` (m).
    """

    alpha: float
    d: float
    r: float
    theta_offset: float
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    q_min: float
    q_max: float
    tau_max: float
    capsule_start: np.ndarray
    capsule_end: np.ndarray
    capsule_radius: float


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
    Arm: ``links`` (na Link), end-effector ``ee_offset`` (3,) in the last link's frame.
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

    @property
    def is_planar(self) -> bool:
        """True when every joint axis is vertical (alpha = 0 mod pi): gravity does no work."""
        return all(abs(np.sin(lk.alpha)) < 1e-12 for lk in self.links)

    @property
    def total_mass(self) -> float:
        return self.platform_mass + 2 * self.wheel_mass + sum(lk.mass for lk in self.links)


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


def _link(t: Fields, planar_ok: bool) -> Link:
    q_lim = t.vector("q_limit_deg", 2, default=[-180.0, 180.0], lo=-360.0, hi=360.0)
    if q_lim[0] >= q_lim[1]:
        raise t.error("q_limit_deg", q_lim.tolist(), "[min, max] with min < max")
    cap = t.table("capsule")
    start = cap.vector("start", 3, lo=-LENGTH_MAX, hi=LENGTH_MAX)
    end = cap.vector("end", 3, lo=-LENGTH_MAX, hi=LENGTH_MAX)
    radius = cap.number("radius", lo=0.0, hi=CAPSULE_RADIUS_MAX)
    cap.done()
    length = {"lo": -LENGTH_MAX, "hi": LENGTH_MAX}
    link = Link(
        alpha=np.deg2rad(t.number("alpha_deg", 0.0, lo=-180.0, hi=180.0)),
        d=t.number("d", 0.0, **length),
        r=t.number("r", 0.0, **length),
        theta_offset=np.deg2rad(t.number("theta_offset_deg", 0.0, lo=-180.0, hi=180.0)),
        mass=t.number("mass", **_range(*MASS)),
        com=_frozen(t.vector("com", 3, **length)),
        inertia=_frozen(_inertia(t, "inertia", planar_ok)),
        q_min=float(np.deg2rad(q_lim[0])),
        q_max=float(np.deg2rad(q_lim[1])),
        tau_max=t.number("tau_max", **_range(*TAU_MAX)),
        capsule_start=_frozen(start),
        capsule_end=_frozen(end),
        capsule_radius=radius,
    )
    t.done()
    return link


def _links(arm: Fields, source) -> tuple[Link, ...]:
    """The arm's links; a link's izz-only inertia is accepted while every joint so far is
    vertical (alpha = 0 mod 180 deg), i.e. while the link can only yaw."""
    tables = arm.tables("links", max_len=MAX_LINKS)
    if not tables:
        raise FileFormatError(
            f"{shown_path(source)}: field 'arm.links' is empty; expected at least one "
            "[[arm.links]]"
        )
    links: list[Link] = []
    yaw_only = True
    for tab in tables:
        alpha = tab.data.get("alpha_deg", 0.0)
        if isinstance(alpha, (int, float)) and not isinstance(alpha, bool):
            yaw_only = yaw_only and float(alpha) % 180.0 == 0.0
        else:
            yaw_only = False  # the link's own check reports the bad alpha_deg
        links.append(_link(tab, yaw_only))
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
    zmp_a = st.number("a", **_range(*ZMP_AXIS))
    zmp_b = st.number("b", **_range(*ZMP_AXIS))
    msp = st.vector("msp", 2, default=[0.0, 0.0], lo=-LENGTH_MAX, hi=LENGTH_MAX)
    st.done()

    arm = top.table("arm")
    links = _links(arm, source)
    ee = arm.vector("ee", 3, lo=-LENGTH_MAX, hi=LENGTH_MAX)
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
        links=links,
        ee_offset=_frozen(ee),
        source=str(source),
        **wheels,
    )


def available_robots() -> list[str]:
    return sorted(p.stem for p in ROBOTS_DIR.glob("*.toml"))


def load_robot(name_or_path: str | Path | RobotModel) -> RobotModel:
    """Load a shipped robot by name (``"wmm1"``, ``"wmm2"``, ``"wmm3"``) or a TOML file by path.

    Raises ``ValueError`` (a :class:`FileFormatError` for a bad file) naming the file, field,
    value and what was expected; an unknown name lists the available robots.
    """
    if isinstance(name_or_path, RobotModel):
        return name_or_path
    path = resolve_named_file(name_or_path, ROBOTS_DIR, "robot")
    return parse_robot(read_toml(path), path)
