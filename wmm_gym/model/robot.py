"""Immutable robot models, loaded from TOML descriptions (MODEL.md).

A robot is a differential-drive platform (two driven wheels on one axle, massless casters)
carrying a serial arm of revolute joints in modified Denavit-Hartenberg parameters
(Khalil-Kleinfinger): frame j = frame j-1 * Rot(x, alpha_j) Trans(x, d_j)
Rot(z, theta_offset_j + qa_j) Trans(z, r_j), frame 0 = the platform frame P.

Orders used everywhere:
- generalized coordinates q = (x, y, theta, qa_1 .. qa_na)  (3 + na columns);
- torques tau = (tau_p1 right wheel, tau_p2 left wheel, tau_a1 .. tau_a_na)  (2 + na columns).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from wmm_gym.fields import Fields, FileFormatError, read_toml, resolve_named_file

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


def _inertia(t: Fields, key: str) -> np.ndarray:
    tab = t.table(key)
    vals = {k: tab.number(k, 0.0, lo=0.0) for k in ("ixx", "iyy", "izz")}
    prods = {k: tab.number(k, 0.0) for k in ("ixy", "ixz", "iyz")}
    tab.done()
    return np.array(
        [
            [vals["ixx"], prods["ixy"], prods["ixz"]],
            [prods["ixy"], vals["iyy"], prods["iyz"]],
            [prods["ixz"], prods["iyz"], vals["izz"]],
        ]
    )


def _convex_ccw(poly: np.ndarray, t: Fields, key: str) -> np.ndarray:
    """Check that a polygon is convex and return it counter-clockwise."""
    if len(poly) < 3:
        raise t.error(key, poly.tolist(), "at least 3 vertices of a convex polygon")
    area2 = np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])
    if abs(area2) < 1e-12:
        raise t.error(key, poly.tolist(), "a polygon with non-zero area")
    if area2 < 0:
        poly = poly[::-1].copy()
    e = np.roll(poly, -1, axis=0) - poly
    cross = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
    if np.any(cross < -1e-12):
        raise t.error(key, poly.tolist(), "a convex polygon")
    return poly


def _link(t: Fields) -> Link:
    q_lim = t.vector("q_limit_deg", 2, default=[-180.0, 180.0], lo=-360.0, hi=360.0)
    if q_lim[0] >= q_lim[1]:
        raise t.error("q_limit_deg", q_lim.tolist(), "[min, max] with min < max")
    cap = t.table("capsule")
    start = cap.vector("start", 3)
    end = cap.vector("end", 3)
    radius = cap.number("radius", lo=0.0)
    cap.done()
    link = Link(
        alpha=np.deg2rad(t.number("alpha_deg", 0.0, lo=-180.0, hi=180.0)),
        d=t.number("d", 0.0),
        r=t.number("r", 0.0),
        theta_offset=np.deg2rad(t.number("theta_offset_deg", 0.0, lo=-180.0, hi=180.0)),
        mass=t.number("mass", lo=0.0),
        com=_frozen(t.vector("com", 3)),
        inertia=_frozen(_inertia(t, "inertia")),
        q_min=float(np.deg2rad(q_lim[0])),
        q_max=float(np.deg2rad(q_lim[1])),
        tau_max=t.number("tau_max", lo=0.0, lo_open=True),
        capsule_start=_frozen(start),
        capsule_end=_frozen(end),
        capsule_radius=radius,
    )
    t.done()
    return link


def parse_robot(data: dict, source: str | Path) -> RobotModel:
    """Build a :class:`RobotModel` from a parsed TOML table; errors name ``source``."""
    top = Fields(data, source)
    name = top.string("name")
    description = top.string("description", "")

    plat = top.table("platform")
    footprint = _convex_ccw(plat.matrix("footprint", 2, min_rows=3), plat, "footprint")
    height = plat.vector("height", 2, lo=0.0)
    if height[0] >= height[1]:
        raise plat.error("height", height.tolist(), "[z_min, z_max] with z_min < z_max")
    p_mass = plat.number("mass", lo=0.0, lo_open=True)
    p_com = plat.vector("com", 3)
    p_inertia = _inertia(plat, "inertia")
    plat.done()

    wh = top.table("wheels")
    wheels = dict(
        wheel_radius=wh.number("radius", lo=0.0, lo_open=True),
        half_track=wh.number("half_track", lo=0.0, lo_open=True),
        wheel_mass=wh.number("mass", 0.0, lo=0.0),
        wheel_spin_inertia=wh.number("spin_inertia", 0.0, lo=0.0),
        wheel_diameter_inertia=wh.number("diameter_inertia", 0.0, lo=0.0),
        wheel_tau_max=wh.number("tau_max", lo=0.0, lo_open=True),
    )
    wh.done()

    st = top.table("stability")
    zmp_a = st.number("a", lo=0.0, lo_open=True)
    zmp_b = st.number("b", lo=0.0, lo_open=True)
    msp = st.vector("msp", 2, default=[0.0, 0.0])
    st.done()

    arm = top.table("arm")
    links = tuple(_link(t) for t in arm.tables("links"))
    if not links:
        raise FileFormatError(
            f"{source}: field 'arm.links' is empty; expected at least one [[arm.links]]"
        )
    ee = arm.vector("ee", 3)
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
