"""Robots from URDF files: the arm chain, the platform, the wheels (docs/robots.md).

A URDF robot is described by a table (a problem file's ``[robot]`` or a robot TOML file)::

    urdf = "my_robot.urdf"                               # relative to the table's file
    base = "base_link"
    wheels = ["right_wheel_joint", "left_wheel_joint"]   # right first
    end_effector = "tool_link"

with optional overrides (units as in problem files: revolute joints in degrees, prismatic in
metres): ``name``, ``description``; ``locked = {joint = value}`` (a movable joint held fixed:
required for every movable joint off the arm's chain); ``joint_limits = {joint = [lo, hi]}``;
``tau_max = {joint = value}`` (N m, or N for a prismatic joint; wheel joints too);
``velocity_max = {joint = value}`` (deg/s or m/s); ``wheel_radius``, ``half_track`` (m);
``stability = {polygon = [[x, y], ...]}`` or ``{a = .., b = .., msp = [x, y]}`` (in P);
``footprint = [[x, y], ...]`` and ``platform_height = [z_min, z_max]`` (in P);
``bodies = {link = [{start, end, radius}, ...]}`` (a link's collision capsules in its frame,
replacing those computed from its shapes); ``disabled_pairs = [[link, link], ...]`` and
``srdf = "my_robot.srdf"`` (its ``<disable_collisions>`` pairs); with neither, the robot's
``disabled_pairs_stated`` is False and the problem loader finds the pairs always in contact
(wmm_gym.tasks.self_collision).

Reading (the tree, :mod:`.urdf_xml`; the shapes, :mod:`.urdf_shapes`):

- the arm is the chain of movable joints (revolute, continuous, prismatic) from ``base`` to
  ``end_effector``, in that order; fixed joints (and locked ones) are merged: each link's mass,
  centre of mass and inertia are lumped on the body it is fixed to (parallel-axis theorem), its
  collision shapes become that body's capsules;
- the platform is every link fixed to the base (casters, sensors, the base's own parents);
- the two wheel joints (continuous or revolute, children of the platform) give the platform
  frame P: y along the axle from the right wheel's centre to the left's, z the base's z
  (up), origin on the floor below the axle's midpoint; wheel radius from the wheels' collision
  cylinders, half track from the wheel centres; wheel mass and inertia from their links;
- joint bounds from ``<limit>``: ``lower``/``upper`` (continuous joints: +-180 deg),
  ``effort`` (torque bound), ``velocity``;
- the footprint prism is the convex hull of the floor projections of the base link's and the
  wheels' collision shapes, from the floor to their top; shapes of the other links fixed to
  the base become platform bodies (but those inside the prism, which covers them); the
  stability region defaults to the support polygon, the
  convex hull of the floor contacts of the wheels and of the shapes touching the floor
  (casters).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial import ConvexHull

from wmm_gym.fields import Fields, FileFormatError, shown_path
from wmm_gym.model import robot as rb
from wmm_gym.model.robot import Body, Link, RobotModel
from wmm_gym.model.urdf_shapes import capsules, lowest_points, mesh_vertices, prism_points
from wmm_gym.model.urdf_table import Options, read_options
from wmm_gym.model.urdf_xml import MOVABLE, Urdf, UrdfJoint, listing, read_urdf, transform

CONTACT_HEIGHT = 5e-3
"""m: a platform shape whose lowest point is this close to the floor touches it (a caster)."""
WHEEL_TOLERANCE = 1e-3
"""m: a wheel's centre of mass this far off its centre (or its cylinder off the joint axis)
is an error; below, the model puts it at the centre."""
WHEEL_SYMMETRY = 1e-2
"""Relative difference of a wheel's two diameter inertias accepted (their mean is used)."""


def _inv(T: np.ndarray) -> np.ndarray:
    R, p = T[:3, :3], T[:3, 3]
    return transform(R.T, -R.T @ p)


def motion(j: UrdfJoint, q: float) -> np.ndarray:
    """The joint's motion by q (rad or m) in its frame."""
    if j.type == "prismatic":
        return transform(np.eye(3), j.axis * q)
    a = j.axis
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return transform(np.eye(3) + math.sin(q) * K + (1 - math.cos(q)) * K @ K, np.zeros(3))


@dataclass
class _Segment:
    """One rigid body of the model (the platform, a wheel, an arm link) and the URDF links
    fixed to it, with their poses (4, 4) in the segment's frame."""

    links: list[tuple[str, np.ndarray]] = field(default_factory=list)




class _Builder:
    def __init__(self, urdf: Urdf, opt: Options, t: Fields):
        self.u, self.opt, self.t = urdf, opt, t
        self.file = shown_path(urdf.path)
        self._meshes: dict[tuple, np.ndarray] = {}

    def error(self, where: str, what: str) -> FileFormatError:
        return FileFormatError(f"{self.file}: {where}: {what}")

    # -- the tree ---------------------------------------------------------------------------
    def chain(self) -> list[UrdfJoint]:
        """The joints from the base down to the end-effector, in order."""
        parent = {j.child: j for j in self.u.joints.values()}
        path, node = [], self.opt.end_effector
        while node != self.opt.base:
            if node not in parent:
                raise self.t.error(
                    "end_effector",
                    self.opt.end_effector,
                    f"a link below the base {self.opt.base!r} in {self.file} (it is not)",
                )
            path.append(parent[node])
            node = parent[node].parent
        return path[::-1]

    def segments(self) -> None:
        """Assign every link to a segment: walk from the base through fixed and locked joints
        (both ways), the chain's joints and the wheel joints (downwards only)."""
        self.arm = self._arm(self.chain())
        self._walk()
        self._check_connected()

    def _arm(self, chain: list[UrdfJoint]) -> list[UrdfJoint]:
        """The chain's joints that move (not fixed, not locked), checked: movable, independent,
        no wheel, at least one and at most :data:`rb.MAX_LINKS`."""
        arm = [j for j in chain if j.type != "fixed" and j.name not in self.opt.locked]
        for j in arm:
            where = f"<joint name={j.name!r}>"
            if j.type not in MOVABLE:
                raise self.error(
                    where,
                    f"a {j.type} joint on the arm's chain from {self.opt.base!r} to "
                    f"{self.opt.end_effector!r}; expected revolute, continuous or prismatic",
                )
            if j.mimic:
                raise self.error(where, "a mimic joint on the arm's chain; expected independent "
                                 "joints (lock it: locked = {name = value})")
            if j.name in self.opt.wheels:
                raise self.error(where, "a wheel joint on the arm's chain")
        if not arm:
            raise self.t.error("end_effector", self.opt.end_effector,
                               "a link moved by at least one joint from the base")
        if len(arm) > rb.MAX_LINKS:
            raise self.error(
                "<robot>",
                f"{len(arm)} movable joints from {self.opt.base!r} to "
                f"{self.opt.end_effector!r}; expected at most {rb.MAX_LINKS} (lock some)",
            )
        return arm

    def _walk(self) -> None:
        """Depth-first from the base: every reached link gets its segment and pose in it
        (``where``), every segment its links (``seg``), every arm or wheel joint its frame in
        the segment before it (``origins``)."""
        arm = {j.name for j in self.arm}
        children: dict[str, list[UrdfJoint]] = {}
        for j in self.u.joints.values():
            children.setdefault(j.parent, []).append(j)
        parent = {j.child: j for j in self.u.joints.values()}
        self.seg: dict[str, _Segment] = {}
        self.where: dict[str, tuple[str, np.ndarray]] = {}  # link -> (segment, pose)
        self.origins: dict[str, np.ndarray] = {}  # segment -> its joint frame in the previous
        stack = [(self.opt.base, "platform", np.eye(4))]
        while stack:
            name, seg, T = stack.pop()
            if name in self.where:
                continue
            self.where[name] = (seg, T)
            self.seg.setdefault(seg, _Segment()).links.append((name, T))
            up = parent.get(name)
            if up is not None and up.parent not in self.where:
                stack.append(self._up(up, seg, T))
            for j in children.get(name, []):
                if j.child not in self.where:
                    stack.append(self._down(j, seg, T, arm))

    def _up(self, up: UrdfJoint, seg: str, T: np.ndarray) -> tuple[str, str, np.ndarray]:
        """The parent link of a link at pose ``T`` in ``seg`` through its joint ``up``: only
        the base's segment may go up, through a fixed or locked joint."""
        locked = self.opt.locked
        if seg != "platform" or not (up.type == "fixed" or up.name in locked):
            raise self.error(
                f"<joint name={up.name!r}>",
                f"a {up.type} joint above the base {self.opt.base!r}; expected the "
                "base to be the root or fixed to it",
            )
        step = up.T @ motion(up, locked.get(up.name, 0.0)) if up.type != "fixed" else up.T
        return up.parent, seg, T @ _inv(step)

    def _down(
        self, j: UrdfJoint, seg: str, T: np.ndarray, arm: set[str]
    ) -> tuple[str, str, np.ndarray]:
        """The child link of a link at pose ``T`` in ``seg`` through its joint ``j``: in the
        same segment through a fixed or locked joint, else the first of the joint's own
        segment (an arm or wheel joint; any other is an error)."""
        locked = self.opt.locked
        if j.type == "fixed" or j.name in locked:
            if j.type in ("floating", "planar"):
                raise self.error(f"<joint name={j.name!r}>",
                                 f"a {j.type} joint cannot be locked; expected fixed")
            step = j.T if j.type == "fixed" else j.T @ motion(j, locked[j.name])
            return j.child, seg, T @ step
        if j.name in arm:
            self.origins[j.name] = T @ j.T
            return j.child, j.name, np.eye(4)
        if j.name in self.opt.wheels:
            if seg != "platform" or j.type not in ("continuous", "revolute"):
                raise self.error(
                    f"<joint name={j.name!r}>",
                    "a wheel joint must be a continuous or revolute joint whose "
                    f"parent link is fixed to the base (its parent moves with {seg!r})"
                    if seg != "platform" else f"a wheel joint of type {j.type}; "
                    "expected continuous or revolute",
                )
            self.origins[j.name] = T @ j.T
            return j.child, j.name, np.eye(4)
        raise self.error(
            f"<joint name={j.name!r}>",
            f"a {j.type} joint off the arm's chain from {self.opt.base!r} to "
            f"{self.opt.end_effector!r}; expected it locked at a value: "
            f"locked = {{ {j.name} = ... }} (deg, or m for a prismatic joint)",
        )

    def _check_connected(self) -> None:
        """Every link reached from the base, and every wheel joint below it."""
        missing = sorted(set(self.u.links) - set(self.where))
        if missing:
            raise self.error(
                "<robot>", f"links {', '.join(map(repr, missing[:10]))} are not connected to "
                f"the base {self.opt.base!r}; expected one tree",
            )
        for w in self.opt.wheels:
            if w not in self.origins:
                raise self.t.error("wheels", list(self.opt.wheels), f"wheel joints below the "
                                   f"base; {w!r} is not")

    # -- mass ---------------------------------------------------------------------------------
    def lumped(self, seg: str, planar_ok: bool, R_P=None):
        """Mass, centre of mass (3,) and inertia (3, 3) about it of a segment, in its frame;
        each link's tensor is checked as robot files' are (``R_P``: the segment's rotation
        in P, for the izz-only exemption of bodies that only yaw)."""
        R_P = np.eye(3) if R_P is None else R_P
        m_tot, first, second, moved = 0.0, np.zeros(3), np.zeros((3, 3)), []
        for name, T in self.seg[seg].links:
            ine = self.u.links[name].inertial
            if ine is None:
                continue
            R = T[:3, :3]
            c = T[:3, :3] @ ine.com + T[:3, 3]
            I = R @ ine.inertia @ R.T
            self._check_inertia(name, ine, (R_P @ I @ R_P.T) if planar_ok else ine.inertia,
                                planar_ok)
            if ine.mass > rb.MASS[1]:
                raise self.error(f"<link name={name!r}> <inertial> <mass>",
                                 f"{ine.mass:g} kg; expected at most {rb.MASS[1]:g} kg")
            moved.append((ine.mass, c, I))
            m_tot += ine.mass
            first += ine.mass * c
        if not moved:
            return 0.0, np.zeros(3), np.zeros((3, 3)), False
        com = first / m_tot if m_tot > 0 else np.zeros(3)
        for m, c, I in moved:
            d = c - com
            second += I + m * (d @ d * np.eye(3) - np.outer(d, d))
        return m_tot, com, second, True

    def _check_inertia(self, name, ine, I, planar_ok):
        g = dict(zip(("ixx", "iyy", "izz", "ixy", "ixz", "iyz"),
                     (I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]), strict=True))
        only_z = abs(g["ixx"]) + abs(g["iyy"]) + abs(g["ixy"]) + abs(g["ixz"]) + abs(g["iyz"])
        if planar_ok and only_z <= 1e-12 * max(abs(g["izz"]), 1e-300):
            g = {k: (v if k == "izz" else 0.0) for k, v in g.items()}
        elif planar_ok:
            I = ine.inertia  # checked as written
            g = dict(ine.given)
        for k in ("ixx", "iyy", "izz"):
            if g[k] < 0 or g[k] > rb.INERTIA_MAX:
                raise self.error(f"<link name={name!r}> <inertial> <inertia>",
                                 f"{k}={g[k]:g}; expected a moment in [0, {rb.INERTIA_MAX:g}] "
                                 "kg m^2")
        where = Fields({"inertia": {k: float(v) for k, v in g.items()}}, self.u.path,
                       f"<link name={name!r}> <inertial>")
        rb._inertia(where, "inertia", planar_ok)

    def arm_links(self) -> list[Link]:
        links, R_P, yaw_only = [], np.eye(3), True
        T_prev = self.P_inv  # P from the base: origins of the first joint are in the base frame
        for j in self.arm:
            origin = T_prev @ self.origins[j.name]
            R_P = R_P @ origin[:3, :3]
            if j.type != "prismatic":
                yaw_only = yaw_only and abs(abs((R_P @ j.axis)[2]) - 1.0) < 1e-12
            seg_yaw = yaw_only and abs(abs(R_P[2, 2]) - 1.0) < 1e-12
            mass, com, inertia, has = self.lumped(j.name, seg_yaw, R_P)
            if not has or mass < rb.MASS[0]:
                raise self.error(
                    f"<link name={j.child!r}>",
                    f"moved by joint {j.name!r} but without <inertial> (mass "
                    f"{mass:g} kg); expected a mass of at least {rb.MASS[0]:g} kg",
                )
            links.append(
                Link(
                    name=j.name,
                    kind="prismatic" if j.type == "prismatic" else "revolute",
                    origin_R=origin[:3, :3],
                    origin_p=origin[:3, 3],
                    axis=j.axis,
                    mass=mass,
                    com=com,
                    inertia=inertia,
                    bodies=self.bodies_of(j.name),
                    link_name=j.child,
                    **self.limits(j),
                )
            )
            T_prev = np.eye(4)
        return links

    def limits(self, j: UrdfJoint) -> dict:
        where = f"<joint name={j.name!r}> <limit>"
        lim = j.limit
        lo, hi = (lim.lower, lim.upper) if lim is not None else (None, None)
        if j.type == "continuous" and (lo is None or hi is None or lo >= hi):
            lo, hi = -math.pi, math.pi
        lo, hi = self.opt.joint_limits.get(j.name, (lo, hi))
        if lo is None or hi is None or lo >= hi:
            raise self.error(where, f"lower={lo}, upper={hi}; expected lower < upper (or "
                             f"joint_limits = {{ {j.name} = [lo, hi] }})")
        top = 2 * math.pi if j.type != "prismatic" else rb.LENGTH_MAX
        if lo < -top or hi > top:
            raise self.error(where, f"lower={lo:g}, upper={hi:g}; expected bounds within +-{top:g}")
        return dict(q_min=lo, q_max=hi, tau_max=self.effort(j), qd_max=self.velocity(j))

    def effort(self, j: UrdfJoint) -> float:
        tau = self.opt.tau_max.get(j.name, j.limit.effort if j.limit else None)
        lo, hi = rb.TAU_MAX
        if tau is None or not lo <= tau <= hi:
            raise self.error(f"<joint name={j.name!r}> <limit>", f"effort={tau}; expected an "
                             f"effort in [{lo:g}, {hi:g}] (N m, or N) or tau_max = "
                             f"{{ {j.name} = ... }}")
        return float(tau)

    def velocity(self, j: UrdfJoint) -> float:
        v = self.opt.velocity_max.get(j.name, j.limit.velocity if j.limit else None)
        return math.inf if v is None or v <= 0 or v > rb.QD_MAX else float(v)

    # -- shapes -------------------------------------------------------------------------------
    def mesh(self, shape, where):
        key = (shape.filename, shape.size)
        if key not in self._meshes:
            self._meshes[key] = mesh_vertices(shape.filename, shape.size, self.u.path, where)
        return self._meshes[key]

    def shapes(self, seg: str, only=None):
        """(shape, pose in the segment frame, mesh vertices or None) of a segment's links
        (``only``: those links) whose bodies are not stated."""
        out = []
        for name, T in self.seg[seg].links:
            if (only is not None and name not in only) or name in self.opt.bodies:
                continue
            for s in self.u.links[name].shapes:
                where = f"<link name={name!r}> <collision>"
                out.append((s, T, self.mesh(s, where) if s.kind == "mesh" else None))
        return out

    def bodies_of(self, seg: str, skip=()) -> tuple[Body, ...]:
        out = []
        for name, T in self.seg[seg].links:
            if name in skip:
                continue
            for b in self.opt.bodies.get(name, ()):
                out.append(Body(T[:3, :3] @ b.start + T[:3, 3], T[:3, :3] @ b.end + T[:3, 3],
                                b.radius))
        keep = {n for n, _ in self.seg[seg].links} - set(skip)
        for s, T, mesh in self.shapes(seg, keep):
            out += [Body(a, b, r) for a, b, r in capsules(s, T, mesh)]
        if len(out) > rb.MAX_BODIES:
            raise self.error(f"segment {seg!r}", f"{len(out)} collision bodies; expected at "
                             f"most {rb.MAX_BODIES} (state fewer: bodies = {{...}})")
        return tuple(out)

    # -- the platform frame and the wheels ----------------------------------------------------
    def wheel(self, side: int) -> dict:
        """A wheel's centre (3,) and axis (3,) in the base frame, its radius, width, mass and
        inertias."""
        jname = self.opt.wheels[side]
        j = self.u.joints[jname]
        T = self.origins[jname]
        centre, axis = T[:3, 3], T[:3, :3] @ j.axis
        cyl = None
        for s, Ts, _ in self.shapes(jname):
            P = Ts @ s.T
            off = P[:3, 3] - (P[:3, 3] @ j.axis) * j.axis
            if s.kind == "cylinder" and abs(abs(P[:3, 2] @ j.axis) - 1) < 1e-9 and \
                    np.linalg.norm(off) < WHEEL_TOLERANCE:
                cyl = s
                break
        mass, com, inertia, _ = self.lumped(jname, planar_ok=False)
        where = f"<joint name={jname!r}>'s wheel link {j.child!r}"
        if np.linalg.norm(com) > WHEEL_TOLERANCE:
            raise self.error(where, f"centre of mass {com.tolist()} off the wheel's centre; "
                             f"expected it within {WHEEL_TOLERANCE:g} m of the joint origin")
        spin = float(j.axis @ inertia @ j.axis)
        across = np.linalg.eigvalsh(inertia - spin * np.outer(j.axis, j.axis))[1:]
        if across[1] - across[0] > WHEEL_SYMMETRY * max(across[1], 1e-300):
            raise self.error(where, f"diameter inertias {across.tolist()}; expected a wheel "
                             "symmetric about its axis")
        return dict(centre=centre, axis=axis, cyl=cyl, mass=mass, spin=spin,
                    diameter=float(across.mean()), where=where)

    def platform_frame(self) -> None:
        """P in the base frame: origin on the floor below the axle's midpoint, y to the left
        wheel, z the base's z."""
        right, left = self.wheel(0), self.wheel(1)
        self.wheel_data = (right, left)
        span = left["centre"] - right["centre"]
        y = span / np.linalg.norm(span)
        z = np.array([0.0, 0.0, 1.0])
        if abs(y @ z) > 1e-6:
            raise self.t.error("wheels", list(self.opt.wheels), "wheel centres at one height "
                               f"in the base frame (z up); they differ by {span[2]:.3g} m")
        for w in (right, left):
            if np.linalg.norm(np.cross(w["axis"], y)) > 1e-6:
                raise self.error(w["where"], f"axis {w['axis'].tolist()} in the base frame; "
                                 "expected it along the axle (the line through both wheels)")
        radii = []
        for w in (right, left):
            if w["cyl"] is not None:
                radii.append(w["cyl"].size[0])
        rw = self.opt.wheel_radius
        if rw is None:
            if len(radii) < 2:
                raise self.t.error("wheels", list(self.opt.wheels), "wheel links with a "
                                   "collision cylinder about the joint axis (or wheel_radius)")
            if abs(radii[0] - radii[1]) > 1e-9 * radii[0]:
                raise self.t.error("wheels", list(self.opt.wheels), f"wheels of one radius "
                                   f"(their cylinders': {radii}), or wheel_radius")
            rw = radii[0]
        x = np.cross(y, z)
        origin = (left["centre"] + right["centre"]) / 2 - rw * z
        self.P = transform(np.column_stack([x, y, z]), origin)  # P in the base frame
        self.P_inv = _inv(self.P)
        self.rw = float(rw)
        self.lw = float(self.opt.half_track or np.linalg.norm(span) / 2)

    # -- the platform -------------------------------------------------------------------------
    def to_P(self, T: np.ndarray) -> np.ndarray:
        return self.P_inv @ T

    def footprint(self):
        """Footprint (k, 2) and height (z0, z1) in P of the base link's and wheels' shapes."""
        pts = [prism_points(s, self.to_P(T), m)
               for s, T, m in self.shapes("platform", {self.opt.base})]
        for jname in self.opt.wheels:
            for s, T, m in self.shapes(jname):
                pts.append(prism_points(s, self.to_P(self.origins[jname] @ T), m))
        pts = np.vstack(pts) if pts else np.zeros((0, 3))
        if self.opt.footprint is not None:
            foot = self.opt.footprint
        else:
            if len(pts) < 3:
                raise self.t.error("footprint", None, "a footprint polygon: the base and "
                                   "wheels have no collision shapes")
            foot = pts[ConvexHull(pts[:, :2]).vertices, :2]
        height = self.opt.platform_height or (max(float(pts[:, 2].min()), 0.0),
                                              float(pts[:, 2].max()))
        return foot, height

    def support_polygon(self) -> np.ndarray:
        pts = []
        for side in (0, 1):
            w = self.wheel_data[side]
            width = w["cyl"].size[1] if w["cyl"] is not None else 0.0
            a = self.P_inv[:3, :3] @ w["axis"]
            c = self.P_inv[:3, :3] @ w["centre"] + self.P_inv[:3, 3]
            for s in (-1, 1):
                pts.append((c + s * a * width / 2)[:2])
        for s, T, m in self.shapes("platform"):
            low = lowest_points(s, self.to_P(T), m)
            if low[:, 2].min() <= CONTACT_HEIGHT:
                pts += list(low[:, :2])
        pts = np.array(pts)
        try:
            hull = ConvexHull(pts)
        except Exception:  # noqa: BLE001  (qhull: fewer than 3 points or all on a line)
            raise self.t.error(
                "stability", None, "a stated stability region (stability = {polygon = ...}): "
                "no support polygon from the wheels and casters (no caster shape touches the "
                f"floor within {CONTACT_HEIGHT:g} m)"
            ) from None
        return pts[hull.vertices]

    # -- the model ----------------------------------------------------------------------------
    def model(self) -> RobotModel:
        self.segments()
        self.platform_frame()
        links = self.arm_links()
        mass, com, inertia, _ = self.lumped("platform", planar_ok=True)
        if mass < rb.MASS[0]:
            raise self.error(f"<link name={self.opt.base!r}>", f"platform mass {mass:g} kg "
                             f"(base and links fixed to it); expected at least {rb.MASS[0]:g}")
        R, p = self.P_inv[:3, :3], self.P_inv[:3, 3]
        foot, height = self.footprint()
        foot = rb.convex_polygon(np.asarray(foot, dtype=float), self.t, "footprint")
        plat_bodies = tuple(
            b
            for b in (
                Body(R @ b.start + p, R @ b.end + p, b.radius)
                for b in self.bodies_of("platform", skip={self.opt.base})
            )
            if not _inside_prism(b, foot, height)
        )
        ee = dict(self.where)[self.opt.end_effector][1]
        stab = self.opt.stability or {"polygon": self.support_polygon()}
        right, left = self.wheel_data
        w_tau = min(self.effort(self.u.joints[w]) for w in self.opt.wheels)
        wheel_mass = (right["mass"] + left["mass"]) / 2
        if abs(right["mass"] - left["mass"]) > 1e-9 * max(wheel_mass, 1e-300):
            raise self.t.error("wheels", list(self.opt.wheels), "two wheels of one mass "
                               f"({right['mass']:g} and {left['mass']:g} kg)")
        polygon = stab.get("polygon")
        if polygon is not None:
            polygon = rb.convex_polygon(np.asarray(polygon, dtype=float), self.t, "stability")
            half = np.maximum((polygon.max(axis=0) - polygon.min(axis=0)) / 2, rb.ZMP_AXIS[0])
            a, b, msp = float(half[0]), float(half[1]), np.zeros(2)
        else:
            a, b, msp = stab["a"], stab["b"], np.asarray(stab["msp"], dtype=float)
        return RobotModel(
            name=self.opt.name or _safe_name(self.u.name),
            description=self.opt.description or f"from {Path(self.u.path).name}",
            platform_mass=mass,
            platform_com=R @ com + p,
            platform_inertia=R @ inertia @ R.T,
            footprint=foot,
            platform_height=(float(height[0]), float(height[1])),
            wheel_radius=self.rw,
            half_track=self.lw,
            wheel_mass=wheel_mass,
            wheel_spin_inertia=(right["spin"] + left["spin"]) / 2,
            wheel_diameter_inertia=(right["diameter"] + left["diameter"]) / 2,
            wheel_tau_max=w_tau,
            zmp_a=a,
            zmp_b=b,
            msp=msp,
            links=tuple(links),
            ee_offset=ee[:3, 3].copy(),
            ee_rotation=ee[:3, :3].copy(),
            platform_bodies=plat_bodies,
            stability_polygon=polygon,
            disabled_pairs=self.disabled(links),
            disabled_pairs_stated=self.opt.disabled_pairs is not None,
            source=str(self.u.path),
        )

    def disabled(self, links) -> frozenset:
        names = {}
        for name, (seg, _) in self.where.items():
            platform = seg in ("platform", *self.opt.wheels)
            names[name] = PLATFORM_BODY if platform else self.u.joints[seg].child
        out = set()
        for a, b in self.opt.disabled_pairs or ():
            for n in (a, b):
                if n not in names:
                    raise self.t.error("disabled_pairs", [a, b],
                                       f"pairs of links of {self.file}; {n!r} is not one"
                                       f"{listing(names)}")
            if names[a] != names[b]:
                out.add(frozenset((names[a], names[b])))
        return frozenset(out)


def _inside_prism(body: Body, foot: np.ndarray, height) -> bool:
    """Whether a capsule lies inside the footprint prism (so the prism already covers it):
    both end spheres within the height range and their discs within the (convex,
    counter-clockwise) footprint."""
    edges = np.roll(foot, -1, axis=0) - foot
    for e in (body.start, body.end):
        if e[2] - body.radius < height[0] or e[2] + body.radius > height[1]:
            return False
        inward = (edges[:, 0] * (e[1] - foot[:, 1]) - edges[:, 1] * (e[0] - foot[:, 0]))
        if np.any(inward / np.linalg.norm(edges, axis=1) < body.radius):
            return False
    return True


PLATFORM_BODY = "platform"
"""The platform's name in ``RobotModel.disabled_pairs`` (an arm link goes by its
``link_name``, the URDF link its joint moves; wmm_gym.geometry.self_pairs.link_names)."""


def _safe_name(text: str) -> str:
    name = "".join(c if c.isalnum() or c in "._-" else "_" for c in text)[:64].strip("._-")
    return name.replace("..", "_") or "urdf_robot"


def robot_from_table(t: Fields, folder: Path | None = None) -> RobotModel:
    """The robot of a URDF table (see the module docstring); ``urdf`` is relative to ``folder``
    (the table's file's folder). Errors name the table's file and field, or the URDF's file
    and element."""
    rel = t.string("urdf")
    path = Path(rel).expanduser()
    if not path.is_absolute() and folder is not None:
        path = Path(folder) / path
    try:
        urdf = read_urdf(path)
    except FileNotFoundError:
        raise t.error("urdf", rel, f"the path of a URDF file ({shown_path(path)} does not "
                      "exist)") from None
    opt = read_options(t, urdf, folder)
    t.done()
    return _Builder(urdf, opt, t).model()


def load_urdf(path: Path | str, base: str, wheels, end_effector: str, **overrides) -> RobotModel:
    """The robot of a URDF file; ``overrides`` as the table's (units of problem files)."""
    data = {"urdf": str(path), "base": base, "wheels": list(wheels),
            "end_effector": end_effector, **overrides}
    return robot_from_table(Fields(data, f"load_urdf({shown_path(path)})"))


rb.TABLE_READERS["urdf"] = robot_from_table  # load_robot reads robot files naming a URDF
