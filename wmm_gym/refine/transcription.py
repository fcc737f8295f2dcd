"""The transcription of a whole motion for direct collocation (Hermite-Simpson): the NLP that
:mod:`wmm_gym.refine.collocation` solves with IPOPT.

The motion is transcribed on a mesh of N intervals of the free travel time T, interval k of
length h = T w_k (the fractions w_k fixed per mesh: uniform, w_k = 1 / N, or refined
locally). State z = (x, y, theta, qa, v, w, qa_dot) and control a = (v_dot, w_dot, qa_ddot)
(2 + na), with ``x_dot = v cos(theta)``, ``y_dot = v sin(theta)``, ``theta_dot = w``: the
platform cannot slip sideways by construction (the nonholonomic constraint of eq. (1) is not a
constraint of the NLP but a property of the state). The controls are quadratic on every
interval, through their values at its two nodes (shared with the neighbours: continuous) and
at its midpoint (free per interval), so the rates are cubic and the angles quartic in t, and
the defects integrate them exactly (``r_k+1 = r_k + h (a_k + 4 a_m + a_k+1) / 6``, ``q_k+1 =
q_k + h qdot_k + h^2 (a_k + 2 a_m) / 6``); x and y are advanced by 5-point Gauss-Legendre
quadrature of ``v cos(theta)``, ``v sin(theta)`` on those polynomials (accurate to round-off on
the meshes used). :func:`_dense_motion` reproduces that motion, integrating x and y by
quadrature. (Linear controls, the Hermite-Simpson midpoint's, left the torques of a bang arc
below their bound inside every interval: p4 needed 256 intervals for what 64 reach now.)

Path constraints hold at s = 0, 1/4, 1/2, 3/4, 1 of every interval (states exact, but x and
y by cubic Hermite interpolation): joint bounds, actuated rates and accelerations (wheel
rates ``(v +- Lw w) / rw`` and arm rates, tau order), torques from the project's own dynamics
run on CasADi symbols (:mod:`wmm_gym.refine.symbolic`) with the bounds tightened by 1e-4
(relative), and the ZMP inside the stable ellipse when ``problem.stability`` (``a^2 b^2 Fz^2 -
a^2 Ny^2 - b^2 Nx^2 >= 0``, the H form of eq. (20) at u = 1, and Fz > 0). For these, the three
inner Bernstein coefficients of the quartic through the five values of an interval are bounded
too: a quartic whose Bernstein coefficients lie within the bounds does (convex hull property),
so the bounds hold between the points up to the part of the motion that is not quartic (checking
values alone let the optimiser hide torque peaks between the points).

Geometry at the same points: the floor (every footprint corner and capsule end point, grown by
its radius; the spatial arm's capsules above the ground) and every obstacle against the
footprint and each capsule, by one separating line (angle phi, offset beta) per (body,
obstacle, point) as extra decision variables, ``n . p >= beta + r_body + clearance`` for the
body's points and ``n . o <= beta - r_obstacle`` for the obstacle's, exact for convex shapes.
A capsule whose height the joints change is held off an obstacle of finite height by a plane
in 3-D instead (phi, psi, beta; the obstacle a prism between its heights) where a fixed
boundary configuration brings the two near in the floor's plane: an arm reaching over a table
(:func:`_pairs`); elsewhere the planar line, the body treated as tall, is conservative.
Pairs whose height ranges never meet are left out (capsules whose heights no joint changes;
the others are treated as tall, which is conservative). The bodies are the collision module's:
the footprint and every capsule (several per link, and the platform's own). Self-collision (the
pairs the collision module checks: the bodies of rigid parts neither adjacent nor disabled) by
separating planes (phi, psi, beta) in 3-D (a capsule against the platform as the collision
module takes it: its stadium times its height range). With ``sweep`` (refined meshes), each
point's lines and planes also hold the bodies at the next point in time: each body point's
chord between the two points is then on the right side, so the motion between the points is
clear up to how far it bends away from its chords (second order in the step), which the
clearance covers. The rows of a group (a body's floor rows, an obstacle pair's rows) are
evaluated only at the points that keep them.

Boundary conditions: the start configuration at rest; at the goal, rest and either the goal
configuration (GPP, heading shifted by 2 pi k to the warm start's) or the end-effector's
non-free components (MPP: position, and yaw by ``sin(yaw - yaw*) = 0, cos(yaw - yaw*) >= 0``;
pitch and roll for a spatial arm; final platform pose and arm configuration free). Cost: eq.
(7), ``J = (1 - alpha) T + alpha ((1 - beta) E + beta P)`` with ``E = int sum_i w_i (tau_i /
tau_ref_i)^2 dt`` and ``P = int sum_i w_i (nu_i tau_i / (tau_ref_i nu_ref_i))^2 dt`` (the
clipping's normalisation) by Boole's rule on the same points, and ``E / T <= et_max`` when set
(accumulated interval by interval in extra variables: local rows, not one dense row).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from wmm_gym.geometry import collision
from wmm_gym.geometry.chain import capsule_layout, constant_z_ranges
from wmm_gym.geometry.collision import capsule_endpoints
from wmm_gym.refine import symbolic
from wmm_gym.refine.intervals import (  # noqa: F401 - the mesh's names, used with the NLP's
    _BERN,
    _GL5,
    _INNER,
    _POINTS,
    _dense_motion,
    _hermite,
    _lagrange,
    _quadratic_states,
    _states_of_motion,
    next_points,
    uniform_mesh,
)
from wmm_gym.rpa import constraints
from wmm_gym.tasks.problem import Problem

__all__: list[str] = []  # the transcription is internal to the collocation

_TAU_MARGIN = 1e-4  # relative tightening of the torque bounds: room for the motion between points
_Q_MARGIN = 1e-6  # rad, tightening of the joint bounds: the dense motion may pass them by ~2e-8
_BIG = 1e6  # stands in for an infinite bound in scaled rows
_ET_MARGIN = 1e-3  # relative tightening of E/T <= et_max: Boole's rule on the points is not
# the verification's trapezoid on the dense motion (they differed by 2e-4 on p3-et, N = 45)
_SMOOTH = 1e-5  # weight (s^5 / rad^2) of the control-jump penalty
#: weight (s^5 / rad^2) of the penalty on the midpoint controls' departure from the line
#: through the nodes' (without it the optimum wiggles between the points, and the ZMP leaves
#: its region inside intervals where the bound holds at all five points; a weight ten times
#: larger holds it closer but leads some first meshes to worse optima)
_BEND = 1e-4
_ALWAYS = -1  # row group of the path rows never dropped



@dataclass(frozen=True)
class _Rows:
    """Bounds of a list of rows, per component: lo and hi (an infinite one as -+ _BIG), the
    group, and 1 where lo (hi) holds the clearance."""

    lo: np.ndarray
    hi: np.ndarray
    group: np.ndarray
    clear_lo: np.ndarray
    clear_hi: np.ndarray

    def bounds(self, n: int, clearance=None, base: float = 0.0):
        """The bounds tiled over ``n`` points, moved by ``clearance`` (n,) - ``base`` where
        they hold the clearance (None: not moved)."""
        lo, hi = np.tile(self.lo, n), np.tile(self.hi, n)
        if clearance is not None:
            more = np.repeat(np.asarray(clearance, float) - base, self.lo.size)
            lo += np.tile(self.clear_lo, n) * more
            hi -= np.tile(self.clear_hi, n) * more
        return lo, hi


def _row_arrays(rows: list) -> _Rows:
    if not rows:
        e = np.zeros(0)
        return _Rows(e, e, e.astype(int), e, e)
    lo = np.concatenate([r[1] for r in rows]).astype(float)
    hi = np.concatenate([r[2] for r in rows]).astype(float)
    return _Rows(
        np.where(np.isfinite(lo), lo, -_BIG),
        np.where(np.isfinite(hi), hi, _BIG),
        np.concatenate([np.full(r[0].numel(), r[3]) for r in rows]).astype(int),
        *(np.concatenate([np.full(r[0].numel(), float(side in r[4])) for r in rows])
          for side in ("lo", "hi")),
    )


def _function(name: str, inputs: list, rows: list):
    """(CasADi function of ``inputs`` giving the rows' expressions, their :class:`_Rows`), or
    None without rows."""
    if not rows:
        return None
    return ca.Function(name, inputs, [ca.vertcat(*(r[0] for r in rows))]), _row_arrays(rows)


def _group_functions(name: str, inputs: list, rows: list) -> dict:
    """{group: :func:`_function` of its rows} for every group of ``rows`` but ``_ALWAYS``."""
    groups = sorted({int(r[3]) for r in rows} - {_ALWAYS})
    return {g: _function(f"{name}{g}", inputs, [r for r in rows if r[3] == g]) for g in groups}


def _bounded(rows: list) -> list:
    """The rows (expression, lo, hi) with their bounds broadcast to arrays, keeping only the
    components with a finite bound (an unbounded rate or acceleration is no constraint: as a
    row it would only add slacks to every interior-point iteration)."""
    out = []
    for e, lo, hi, *tag in rows:
        lo = np.broadcast_to(np.asarray(lo, float), (e.numel(),))
        hi = np.broadcast_to(np.asarray(hi, float), (e.numel(),))
        keep = np.flatnonzero(np.isfinite(lo) | np.isfinite(hi))
        if keep.size == e.numel():
            out.append((e, lo, hi, *tag))
        elif keep.size:
            out.append((e[keep.tolist()], lo[keep], hi[keep], *tag))
    return out


# ---------------------------------------------------------------------------------------------
# Geometry: bodies and obstacles as point sets with a radius


@dataclass(frozen=True)
class _Pair:
    """A body (-1: the platform footprint, k >= 0: capsule k of the collision model's
    ``capsules``, the links' then the platform's) against an obstacle."""

    body: int
    points: np.ndarray  # obstacle's points (k, 2)
    radius: float  # obstacle's radius (circle) or 0
    #: the obstacle's heights (z_min, z_max) when the pair is separated by a plane in 3-D
    #: (:func:`_pairs`), else None: a line in the floor's plane
    heights: tuple[float, float] | None = None

    @property
    def size(self) -> int:
        """The separating line's (2: phi, beta) or plane's (3: phi, psi, beta) variables."""
        return 2 if self.heights is None else 3


def _z_range(problem: Problem, body: int) -> tuple[float, float]:
    robot = problem.robot
    if body < 0:
        return float(robot.platform_height[0]), float(robot.platform_height[1])
    rng = constant_z_ranges(robot)[body]  # None: heights that joints change
    return (-math.inf, math.inf) if rng is None else rng


def _self_pairs(problem: Problem) -> list[tuple[int, int]]:
    """Bodies that may collide with each other (-1 the platform prism, k capsule k): as the
    collision module pairs them (the bodies of parts neither adjacent nor disabled)."""
    geom = collision.CollisionModel(problem)
    return [(-1, j) for j in geom.self_platform] + [tuple(p) for p in geom.self_pairs]


#: a pair is separated in 3-D when a boundary configuration brings its body within this (m,
#: plus the clearance) of its obstacle in the floor's plane
_SPATIAL_NEAR = 0.1


def _pairs(problem: Problem, ends: np.ndarray | None = None) -> list[_Pair]:
    """Every (body, obstacle) pair whose heights may meet. A pair of a capsule whose height the
    joints change and an obstacle of finite height is separated by a plane in 3-D (the body
    may pass above the obstacle: an arm reaching over a table) where one of the configurations
    ``ends`` (k, nq) (those the NLP fixes: the start, the goal) brings the body within
    ``_SPATIAL_NEAR`` plus the clearance of it in the floor's plane; every other pair by a
    line in that plane, the body treated as tall (conservative; fewer variables)."""
    near = _near_in_plane(problem, ends)
    out = []
    for j, ob in enumerate(problem.obstacles):
        if ob.kind == "circle":
            pts, rad = np.asarray(ob.center, dtype=float).reshape(1, 2), float(ob.radius)
        else:
            pts, rad = np.asarray(ob.vertices, dtype=float), 0.0
        for body in range(-1, len(capsule_layout(problem.robot))):
            lo, hi = _z_range(problem, body)
            if hi < ob.z_min or lo > ob.z_max:
                continue  # never at the obstacle's heights
            spatial = math.isinf(lo) and math.isfinite(ob.z_max) and near[body + 1, j]
            heights = (float(ob.z_min), float(ob.z_max)) if spatial else None
            out.append(_Pair(body, pts, rad, heights))
    return out


def _near_in_plane(problem: Problem, ends: np.ndarray | None) -> np.ndarray:
    """(1 + capsules, obstacles) bool: whether a configuration of ``ends`` brings the body
    (0: the footprint, k + 1: capsule k) within ``_SPATIAL_NEAR`` plus the clearance of the
    obstacle in the floor's plane (its support along 72 directions: a lower bound of the
    distance)."""
    robot = problem.robot
    n_caps = len(capsule_layout(robot))
    near = np.zeros((1 + n_caps, len(problem.obstacles)), bool)
    q = np.atleast_2d(np.asarray([] if ends is None else ends, dtype=float))
    if q.size == 0 or not problem.obstacles or robot.is_planar:
        return near
    a, b = capsule_endpoints(robot, q)
    radii = np.array([float(bd.radius) for _, bd in capsule_layout(robot)])
    ang = np.linspace(-np.pi, np.pi, 72, endpoint=False)
    n = np.stack([np.cos(ang), np.sin(ang)], -1)
    reach = _SPATIAL_NEAR + float(problem.collision_tolerance)
    for j, ob in enumerate(problem.obstacles):
        if ob.kind == "circle":
            pts, rad = np.asarray(ob.center, float).reshape(1, 2), float(ob.radius)
        else:
            pts, rad = np.asarray(ob.vertices, float), 0.0
        hi_obs = np.max(pts @ n.T, axis=0) + rad  # (D,)
        for k in range(n_caps):
            seg = np.stack([a[:, k, :2], b[:, k, :2]], 1)  # (C, 2, 2)
            lo_body = np.min(seg @ n.T, axis=1) - radii[k]  # (C, D)
            near[k + 1, j] = bool(np.min(np.max(lo_body - hi_obs, axis=1)) < reach)
    return near


def _joint_bounds(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """The arm joints' bounds of the path rows: tightened by ``_Q_MARGIN``, but never beyond
    the start's (or a configuration goal's) own joint values: a boundary configuration at a
    joint bound (a lift down at the start) would make the rows at its fixed node infeasible."""
    lim = problem.limits
    ends = [np.asarray(problem.start, float)[3:]]
    if problem.goal.kind == "config":
        ends.append(np.asarray(problem.goal.q, float)[3:])
    lo_end, hi_end = np.min(ends, axis=0), np.max(ends, axis=0)
    lo = lim.qa_min + np.clip(lo_end - lim.qa_min, 0.0, _Q_MARGIN)
    hi = lim.qa_max - np.clip(lim.qa_max - hi_end, 0.0, _Q_MARGIN)
    return lo, hi


# ---------------------------------------------------------------------------------------------
# The model on symbols


class _Model:
    """CasADi functions of one problem: state derivative, path constraints, cost integrands."""

    def __init__(self, problem: Problem, clearance: float, ends: np.ndarray | None = None):
        """``ends`` (k, nq): the configurations the NLP fixes (default: the start and a
        configuration goal), which choose the pairs separated in 3-D (:func:`_pairs`)."""
        self.problem = p = problem
        if ends is None:
            ends = [p.start] + ([p.goal.q] if p.goal.kind == "config" else [])
        self.robot = r = problem.robot
        self.na, self.nq = r.na, r.nq
        self.radii = tuple(float(b.radius) for _, b in capsule_layout(r))
        self.n_arm = sum(len(lk.bodies) for lk in r.links)  # the capsules that joints move
        self.nz, self.nu = 5 + 2 * r.na, 2 + r.na
        self.pairs = _pairs(problem, ends)
        self.self_pairs = _self_pairs(problem)
        # every pair's first line variable: the obstacle pairs' lines (planes), then the self
        # pairs' planes
        sizes = [pr.size for pr in self.pairs]
        self.pair_at = np.r_[0, np.cumsum(sizes)].astype(int)
        self.nl = int(self.pair_at[-1]) + 3 * len(self.self_pairs)
        self.clearance = float(clearance)
        lim = p.limits
        self.t_ref = np.maximum(np.abs(lim.tau_min), np.abs(lim.tau_max))
        v_ref = np.maximum(np.abs(lim.v_min), np.abs(lim.v_max))
        self.v_ref = np.where(np.isfinite(v_ref) & (v_ref > 0), v_ref, 1.0)
        self.dyn = symbolic.dynamics_function(r)
        self.kin = symbolic.kinematics_function(r)
        z, a = ca.SX.sym("z", self.nz), ca.SX.sym("a", self.nu)
        self.f = ca.Function("f", [z, a], [self._rhs(z, a)])
        lines = ca.SX.sym("l", self.nl)
        rows, integrand = self._path(z, a, lines)
        # every row in order, with its bounds, group (-1 always kept, else the group it may be
        # dropped with: the floor rows of a body, an obstacle pair's rows) and clearance sides
        self.all_rows = _row_arrays(rows)
        always = [r for r in rows if r[3] == _ALWAYS]
        # every row at every point (a mesh that keeps all: one function is the cheapest), or the
        # rows always kept, and each group's rows by a function of their own, evaluated only at
        # the points that keep them (so the derivatives of the rows left out cost nothing)
        self.path_all = ca.Function("path_all", [z, a, lines],
                                    [ca.vertcat(*(r[0] for r in rows)), integrand])
        self.path = ca.Function("path", [z, a, lines],
                                [ca.vertcat(*(r[0] for r in always)), integrand])
        self.always = _row_arrays(always)
        self.groups = _group_functions("group", [z, lines], rows)
        # the lines (planes) of one point with the bodies at the next point (sweep rows): all
        # of them, those always kept, and each group's
        zn = ca.SX.sym("zn", self.nz)
        srows = _bounded(self._separation_rows(zn[: self.nq], lines, obstacle_side=False))
        self.sweep_all = _function("sweep_all", [zn, lines], srows)
        self.sweep_always = _function("sweep", [zn, lines],
                                      [r for r in srows if r[3] == _ALWAYS])
        self.sweep_groups = _group_functions("sweep", [zn, lines], srows)

    def split(self, z):
        n, na = self.nq, self.na
        return z[:n], z[n], z[n + 1], z[n + 2 : n + 2 + na]

    def _rhs(self, z, a):
        q, v, w, qad = self.split(z)
        return ca.vertcat(v * ca.cos(q[2]), v * ca.sin(q[2]), w, qad, a)

    def _qd_qdd(self, z, a):
        q, v, w, qad = self.split(z)
        c, s = ca.cos(q[2]), ca.sin(q[2])
        qd = ca.vertcat(v * c, v * s, w, qad)
        qdd = ca.vertcat(a[0] * c - v * w * s, a[0] * s + v * w * c, a[1], a[2:])
        return qd, qdd

    def _path(self, z, a, lines):
        """Scaled path constraints at one point as rows (expression, lo, hi, group, clear):
        the Bernstein-bounded ones first (:attr:`bernstein_rows`), then the geometry's
        (:meth:`_geometry_rows`); and the cost integrand."""
        p, r = self.problem, self.robot
        lim = p.limits
        q, v, w, qad = self.split(z)
        qd, qdd = self._qd_qdd(z, a)
        rw, lw = r.wheel_radius, r.half_track
        rows = []  # (expression, lo, hi); the first ones also get Bernstein rows
        rows.append((q[3:], *_joint_bounds(p)))
        nu = ca.vertcat((v + lw * w) / rw, (v - lw * w) / rw, qad)
        nud = ca.vertcat((a[0] + lw * a[1]) / rw, (a[0] - lw * a[1]) / rw, a[2:])
        rows.append((nu, lim.v_min, lim.v_max))
        rows.append((nud, lim.a_min, lim.a_max))
        tau, F, N = self.dyn(q, qd, qdd)
        shrink = 1.0 - _TAU_MARGIN
        rows.append(
            (tau / self.t_ref, shrink * lim.tau_min / self.t_ref, shrink * lim.tau_max / self.t_ref)
        )
        if p.stability:  # the ellipse's H form and Fz >= 0, or a polygon's edges
            st, lo, hi = constraints.get("stability").collocation_rows(r, F, N)
            rows.append((ca.vertcat(*st), lo, hi))
        rows = [(*r, _ALWAYS, "") for r in _bounded(rows)]
        n_bern = sum(r[0].numel() for r in rows)
        self.bernstein_rows = list(range(n_bern))
        rows += _bounded(self._geometry_rows(q, lines))
        wt = np.asarray(p.cost.w, float)
        wt = np.zeros(r.ntau) if wt.size == 0 else wt
        e_int = ca.sum1(wt * (tau / self.t_ref) ** 2)
        p_int = ca.sum1(wt * (nu * tau / (self.t_ref * self.v_ref)) ** 2)
        return rows, ca.vertcat(e_int, p_int)

    def body_points(self, q):
        """Per body (-1 platform, k capsule k): (2, k) world points and their radius; and
        every capsule's world end points (3, 2 nc)."""
        caps, corners, _, _ = self.kin(q)
        plat = [p for _, b in capsule_layout(self.robot)[self.n_arm :] for p in (b.start, b.end)]
        if plat:  # the platform's own capsules, fixed in P
            c, s = ca.cos(q[2]), ca.sin(q[2])
            caps = ca.horzcat(caps, *(ca.vertcat(q[0] + c * float(p[0]) - s * float(p[1]),
                                                 q[1] + s * float(p[0]) + c * float(p[1]),
                                                 float(p[2])) for p in plat))  # fmt: skip
        out = {-1: (corners, 0.0)}
        for k, rad in enumerate(self.radii):
            out[k] = (caps[:2, 2 * k : 2 * k + 2], rad)
        return out, caps

    def _geometry_rows(self, q, lines):
        """Rows (expression, lo, hi, group, clear): group b + 1 the floor rows of body b (b = -1
        the platform, k capsule k), 2 + nc + i those of obstacle pair i, -1 the others; ``clear``
        names the bounds that hold the clearance ("lo", "hi", "lohi" or "")."""
        W, H = self.problem.floor
        bodies, caps = self.body_points(q)
        rows = []
        for body, (pts, rad) in bodies.items():
            r = rad + self.clearance
            rows.append((ca.vec(pts[0, :]), r, W - r, body + 1, "lohi"))
            rows.append((ca.vec(pts[1, :]), r, H - r, body + 1, "lohi"))
        if not self.robot.is_planar and self.n_arm:  # the links' capsules above the ground
            rad = np.repeat(self.radii[: self.n_arm], 2)
            rows.append((ca.vec(caps[2, : 2 * self.n_arm]), rad, np.inf, _ALWAYS, ""))
        return rows + self._separation_rows(q, lines, bodies, caps, obstacle_side=True)

    def _separation_rows(self, q, lines, bodies=None, caps=None, *, obstacle_side: bool):
        """Rows of the separating lines (planes) ``lines`` with the bodies at ``q``: every
        obstacle pair's body side (and with ``obstacle_side`` its obstacle's), both sides of
        every self pair; (expression, lo, hi, group, clear) as :meth:`_geometry_rows`."""
        if bodies is None:
            bodies, caps = self.body_points(q)
        rows = []
        g0 = 1 + len(self.radii)
        for i, pair in enumerate(self.pairs):
            if pair.heights is not None:
                rows += self._plane_rows(i, lines, caps, g0 + i, obstacle_side)
                continue
            o = int(self.pair_at[i])
            phi, beta = lines[o], lines[o + 1]
            n = ca.vertcat(ca.cos(phi), ca.sin(phi))
            pts, rad = bodies[pair.body]
            body_side = ca.mtimes(n.T, pts).T - beta
            rows.append((body_side, rad + self.clearance, np.inf, g0 + i, "lo"))
            if obstacle_side:
                obs_side = pair.points @ n - beta
                rows.append((ca.vec(obs_side), -np.inf, -pair.radius, g0 + i, ""))
        o = int(self.pair_at[-1])
        for i, (ba, bb) in enumerate(self.self_pairs):
            phi, psi, beta = lines[o + 3 * i], lines[o + 3 * i + 1], lines[o + 3 * i + 2]
            n = ca.vertcat(ca.cos(phi) * ca.cos(psi), ca.sin(phi) * ca.cos(psi), ca.sin(psi))
            (pa, ra), (pb, rb) = self.points_3d(q, ba, caps), self.points_3d(q, bb, caps)
            rows.append((ca.mtimes(n.T, pa).T - beta, ra + self.clearance, np.inf, _ALWAYS, "lo"))
            if ba < 0:  # against the platform prism: the capsule's prism, as the collision
                # module takes it (its stadium times its height range), not the capsule
                pb = self.prism_points(caps, bb)
                rows.append((ca.mtimes(n.T, pb).T - beta + rb * ca.cos(psi), -np.inf, 0.0,
                             _ALWAYS, ""))
            else:
                rows.append((ca.mtimes(n.T, pb).T - beta, -np.inf, -rb, _ALWAYS, ""))
        return rows

    def prism_points(self, caps, k: int):
        """(3, 8) the corners of capsule ``k``'s prism but for its horizontal disc (radius
        ``radii[k]``): both ends' floor points at both ends' heights, each +- the radius. The
        collision module takes a capsule against a prism (the platform, an obstacle) as its
        stadium times its height range (conservative for a tilted link): a separating plane
        of normal n holds it when it holds these points grown by the radius times n's
        horizontal part."""
        a, b, r = caps[:, 2 * k], caps[:, 2 * k + 1], self.radii[k]
        return ca.horzcat(*(ca.vertcat(p[:2], z + d) for p in (a, b) for z in (a[2], b[2])
                            for d in (-r, r)))

    def _plane_rows(self, i: int, lines, caps, group: int, obstacle_side: bool) -> list:
        """Pair ``i``: a capsule against an obstacle prism (polygon or circle times its
        heights) by a plane of normal (cos phi cos psi, sin phi cos psi, sin psi), psi in
        [-pi/2, pi/2]: the capsule's prism as the collision module takes it (its stadium
        times its height range, :meth:`prism_points`) at ``clearance`` on its side; on the
        other the obstacle's support (its vertices, or its circle's centre plus radius times
        cos psi, at both end heights): exact for these convex shapes."""
        pair, o = self.pairs[i], int(self.pair_at[i])
        phi, psi, beta = lines[o], lines[o + 1], lines[o + 2]
        cp, sp = ca.cos(psi), ca.sin(psi)
        n = ca.vertcat(ca.cos(phi) * cp, ca.sin(phi) * cp, sp)
        k = pair.body
        rows = [(ca.mtimes(n.T, self.prism_points(caps, k)).T - beta - self.radii[k] * cp,
                 self.clearance, np.inf, group, "lo")]
        if obstacle_side:
            flat = cp * (pair.points @ ca.vertcat(ca.cos(phi), ca.sin(phi)) + pair.radius)
            side = ca.vertcat(*(flat + sp * z - beta for z in pair.heights))
            rows.append((side, -np.inf, 0.0, group, ""))
        return rows

    def points_3d(self, q, body: int, caps):
        """(3, k) world points of a body (the platform prism's corners, a capsule's segment)
        and its radius."""
        if body >= 0:
            return caps[:, 2 * body : 2 * body + 2], self.radii[body]
        _, corners, _, _ = self.kin(q)
        z0, z1 = (float(z) for z in self.robot.platform_height)
        k = corners.shape[1]
        zs = ca.horzcat(ca.DM.ones(1, k) * z0, ca.DM.ones(1, k) * z1)
        return ca.vertcat(ca.horzcat(corners, corners), zs), 0.0


# ---------------------------------------------------------------------------------------------
# Transcription


class _Constraints:
    """The NLP's rows in order, with their bounds; every part checked to match its bounds."""

    def __init__(self):
        self.g: list = []
        self.lo: list = []
        self.hi: list = []

    def add(self, expr, lo, hi) -> None:
        lo, hi = np.asarray(lo, float).ravel(), np.asarray(hi, float).ravel()
        if not expr.numel() == lo.size == hi.size:
            raise ValueError(f"{expr.numel()} rows against {lo.size} lower and {hi.size} upper "
                             "bounds")
        self.g.append(expr)
        self.lo.append(lo)
        self.hi.append(hi)


def _boole_weights(frac: np.ndarray) -> np.ndarray:
    """(K, N) Boole's rule on the quarter points of every interval (fractions ``frac`` of T):
    each point's weight in each interval, times T / 90."""
    N = len(frac)
    per_interval = np.zeros((_POINTS * N + 1, N))
    k = np.arange(N)
    per_interval[k, k] = per_interval[k + 1, k] = 7.0 * frac
    for i, c in enumerate((32.0, 12.0, 32.0)):
        per_interval[(1 + i) * N + 1 + k, k] = c * frac
    return per_interval


def _smoothing(m: _Model, frac: np.ndarray, A, Am):
    """A small penalty on the controls' jumps between nodes, which damps the chattering of
    singular arcs that slows IPOPT on fine meshes, and on the midpoint controls' departure
    from the line through the nodes' (per interval, weighed by its fraction of T). J is
    reported without it."""
    Ak, Ak1 = A[:, :-1], A[:, 1:]
    wt = ca.DM(np.tile(np.sqrt(2.0 * frac), (m.nu, 1)))
    smooth = _SMOOTH * (ca.sumsqr((Am - Ak) * wt) + ca.sumsqr((Ak1 - Am) * wt))
    return smooth + _BEND * ca.sumsqr((Am - 0.5 * (Ak + Ak1)) * wt)


class _Transcription:
    """The NLP of one mesh of N intervals; decision vector [T, Z (nz, N+1), A (nu, N+1), L]."""

    def __init__(self, model: _Model, N: int, goal_theta: float, drop: np.ndarray | None = None,
                 mesh: np.ndarray | None = None, clearance: np.ndarray | None = None,
                 sweep: bool = False):
        """``drop`` (groups, K) bool: the row groups (:meth:`_Model._geometry_rows`: floor rows
        of a body, an obstacle pair's rows) left out at each point (None: none). ``mesh``
        (N + 1,) the nodes as fractions of T, 0 to 1 increasing (None: uniform), so interval k
        lasts ``h_k = T (mesh[k+1] - mesh[k])``. ``clearance`` (K,) the clearance (m) of the
        geometry rows at each point (None: the model's). ``sweep``: every point's separating
        lines (planes) also hold the bodies at the next point in time (:func:`next_points`),
        so that each body point's chord between the two points is on its side: the motion
        between them is then clear up to its bend away from the chord (which ``clearance``
        must cover), and a group is left out at a point only where ``drop`` leaves it out at
        the next point too."""
        self.m, self.N = m, N = model, N
        self.mesh = uniform_mesh(N) if mesh is None else np.asarray(mesh, dtype=float)
        frac = np.diff(self.mesh)
        if self.mesh.shape != (N + 1,) or not np.all(frac > 0):
            raise ValueError(f"mesh must be N + 1 = {N + 1} increasing fractions of T")
        K = _POINTS * N + 1
        # the last block: E / T accumulated over the intervals when E / T is bounded (a chain
        # of local rows: one row summing every point would be a dense row of the constraint
        # Jacobian, whose colouring then needs a direction per variable)
        self.chain = m.problem.cost.et_max is not None
        self.sizes = (1, m.nz * (N + 1), m.nu * (N + 1), m.nu * N, m.nl * K,
                      (N + 1) if self.chain else 0)
        w = ca.MX.sym("w", sum(self.sizes))
        T, Z, A, Am, L, acc = self.unpack(w)  # acc: E / T accumulated (chain)
        rows = _Constraints()
        Zall, Aall = self._defects(rows, T, Z, A, Am, frac)
        grouped = drop is not None  # else every row everywhere, by one function
        G, integ = (m.path if grouped else m.path_all).map(K)(Zall, Aall, L)
        sweep = sweep and m.sweep_all is not None
        if sweep and drop is not None:
            cur, nxt = next_points(N)
            drop = drop.copy()
            drop[:, cur] &= drop[:, nxt]
        self.drop = drop
        lo, hi = (m.always if grouped else m.all_rows).bounds(K, clearance, m.clearance)
        rows.add(ca.vec(G), lo, hi)
        self._bernstein(rows, G)
        self._geometry(rows, Zall, L, clearance, sweep)
        per_interval = _boole_weights(frac)
        quad = ca.mtimes(integ, per_interval.sum(axis=1)) * (T / 90)
        E, P = quad[0], quad[1]
        if self.chain:  # E / T = (1 / 90) sum of Boole's weights times the points' integrands
            per = ca.mtimes(integ[0, :], ca.sparsify(ca.DM(per_interval))) / 90.0  # (1, N)
            rows.add(acc[1 : N + 1] - acc[0:N] - per.T, np.zeros(N), np.zeros(N))
            rows.add(acc[N], [-_BIG], [float(m.problem.cost.et_max) * (1.0 - _ET_MARGIN)])
            self._per = ca.Function("per", [w], [per])
        for e, l_, h_ in self._goal_rows(Z[:, N]):
            rows.add(e, l_, h_)
        al, be = float(m.problem.cost.alpha), float(m.problem.cost.beta)
        J = (1 - al) * T + al * ((1 - be) * E + be * P)
        self.nlp = {"x": w, "f": J + _smoothing(m, frac, A, Am), "g": ca.vertcat(*rows.g)}
        self.lbg, self.ubg = np.concatenate(rows.lo), np.concatenate(rows.hi)
        self.goal_theta = goal_theta
        self.J_fun = ca.Function("J", [w], [J])

    def _defects(self, rows: _Constraints, T, Z, A, Am, frac):
        """The defect rows (zero) of every interval, added to ``rows``; the states and controls
        at every point (K columns: the nodes, then the points at 1/4, 1/2, 3/4 of every
        interval)."""
        m = self.m
        h = T * ca.DM(np.tile(frac, (m.nz, 1)))  # (nz, N): every interval's length, per row
        F = m.f.map(self.N + 1)(Z, A)
        Zk, Zk1, Fk, Fk1 = Z[:, :-1], Z[:, 1:], F[:, :-1], F[:, 1:]
        Ak, Ak1 = A[:, :-1], A[:, 1:]
        hu = h[: m.nu, :]
        Zs, As = [], []  # states and controls at s = 1/4, 1/2, 3/4 of every interval
        for sg in _INNER:
            c = _hermite(sg)
            xy = c[0] * Zk[:2, :] + (c[1] * h[:2, :]) * Fk[:2, :] + c[2] * Zk1[:2, :] + (
                c[3] * h[:2, :]) * Fk1[:2, :]
            rates, angles = _quadratic_states(Zk, Ak, Am, Ak1, hu, sg, m.nq)
            Zs.append(ca.vertcat(xy, angles, rates))
            As.append(sum(b * a for b, a in zip(_lagrange(sg)[0], (Ak, Am, Ak1), strict=True)))
        rates, angles = _quadratic_states(Zk, Ak, Am, Ak1, hu, 1.0, m.nq)
        # x and y: the exact rates v cos(theta), v sin(theta) (v cubic, theta quartic on the
        # interval) by 5-point Gauss-Legendre, so that the nodes agree with the motion
        # :func:`_dense_motion` integrates (Simpson's rule leaves ~1e-6 m at the goal); the
        # angles and rates exactly
        xy = self._xy_increment(Zk, Ak, Am, Ak1, h[:1, :])
        defect = Zk1 - ca.vertcat(Zk[:2, :] + xy, angles, rates)
        rows.add(ca.vec(defect), np.zeros(defect.numel()), np.zeros(defect.numel()))
        return ca.horzcat(Z, *Zs), ca.horzcat(A, *As)

    def _bernstein(self, rows: _Constraints, G) -> None:
        """Rows of the inner Bernstein coefficients of the quartic through each interval's five
        values of the bounded path rows: with them and the end values within the bounds, the
        quartic is (convex hull property)."""
        N, sel = self.N, self.m.bernstein_rows
        Gb = G[sel, :]
        vals = [
            Gb[:, :N],
            *(Gb[:, (1 + i) * N + 1 : (2 + i) * N + 1] for i in range(3)),
            Gb[:, 1 : N + 1],
        ]
        for j in (1, 2, 3):
            coef = sum(_BERN[j, i] * vals[i] for i in range(5))
            rows.add(ca.vec(coef), np.tile(self.m.all_rows.lo[sel], N),
                     np.tile(self.m.all_rows.hi[sel], N))

    def _geometry(self, rows: _Constraints, Zall, L, clearance, sweep: bool) -> None:
        """The row groups at the points that keep them (``self.drop`` leaves them out
        elsewhere), and with ``sweep`` the lines of every point with the bodies at the next."""
        m, drop = self.m, self.drop
        grouped = drop is not None
        cur, nxt = next_points(self.N)

        def add(fun, arrays, points, at, lines_at):
            """Rows of ``fun`` at the points ``at`` (of Zall) with the lines of ``lines_at``;
            ``points`` (their indices) give the clearances."""
            if len(at) == 0:
                return
            out = fun.map(len(at))(Zall[:, list(map(int, at))], L[:, list(map(int, lines_at))])
            c = None if clearance is None else np.asarray(clearance, float)[points]
            rows.add(ca.vec(out), *arrays.bounds(len(at), c, m.clearance))

        for grp, (fun, arrays) in (m.groups.items() if grouped else ()):
            pts = np.flatnonzero(~drop[grp])
            add(fun, arrays, pts, pts, pts)
        if sweep and not grouped:
            add(*m.sweep_all, cur, nxt, cur)
        elif sweep:
            if m.sweep_always is not None:
                add(*m.sweep_always, cur, nxt, cur)
            for grp, (fun, arrays) in m.sweep_groups.items():
                keep = ~drop[grp][cur]
                add(fun, arrays, cur[keep], nxt[keep], cur[keep])

    def _xy_increment(self, Zk, Ak, Am, Ak1, h):
        """(2, N) increments of x and y over each interval (lengths ``h`` (1, N)): 5-point
        Gauss-Legendre quadrature of the rates on the interval's polynomial v and theta
        (controls quadratic)."""
        nq = self.m.nq
        h2 = ca.repmat(h, 2, 1)
        dx = dy = 0
        for sg, wt in zip(*_GL5, strict=True):
            rates, angles = _quadratic_states(Zk, Ak, Am, Ak1, h2, sg, nq, rows=2)
            v, th = rates[0, :], angles[0, :]
            dx = dx + wt * v * ca.cos(th)
            dy = dy + wt * v * ca.sin(th)
        return ca.vertcat(dx * h, dy * h)

    def unpack(self, w):
        m, N = self.m, self.N
        o = np.cumsum((0,) + self.sizes)
        T = w[0]
        Z = ca.reshape(w[o[1] : o[2]], m.nz, N + 1)
        A = ca.reshape(w[o[2] : o[3]], m.nu, N + 1)
        K = _POINTS * N + 1
        Am = ca.reshape(w[o[3] : o[4]], m.nu, N)
        L = ca.reshape(w[o[4] : o[5]], m.nl, K) if m.nl else ca.MX(0, K)
        return T, Z, A, Am, L, w[o[5] : o[6]]

    def _goal_rows(self, zN):
        m = self.m
        goal = m.problem.goal
        if goal.kind == "config":
            return []  # as bounds on the variables
        _, _, ee, R = m.kin(zN[: m.nq])
        rows = []
        target, free = np.asarray(goal.ee, float), np.asarray(goal.free, bool)
        for i in range(2 if m.robot.is_planar else 3):
            if not free[i]:
                rows.append((ee[i] - target[i], [0.0], [0.0]))
        if not free[3]:
            c, s = math.cos(target[3]), math.sin(target[3])
            rows.append((R[1, 0] * c - R[0, 0] * s, [0.0], [0.0]))
            rows.append((R[0, 0] * c + R[1, 0] * s, [0.0], [np.inf]))
        if not m.robot.is_planar:
            if not free[4]:
                cp, sp = math.cos(target[4]), math.sin(target[4])
                rows.append((-R[2, 0] * cp - ca.hypot(R[2, 1], R[2, 2]) * sp, [0.0], [0.0]))
            if not free[5]:
                cr, sr = math.cos(target[5]), math.sin(target[5])
                rows.append((R[2, 1] * cr - R[2, 2] * sr, [0.0], [0.0]))
        return rows

    def bounds(self, T_guess: float, L_guess: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Variable bounds: T, start at rest, goal (GPP) at rest; the separating lines' angles
        within pi of their guess and offsets within the floor's reach (boxes that keep IPOPT's
        steps in the flat directions of far-apart pairs finite)."""
        m, N = self.m, self.N
        n = sum(self.sizes)
        lbx, ubx = np.full(n, -_BIG), np.full(n, _BIG)
        lbx[0], ubx[0] = 0.05 * T_guess, 20.0 * T_guess
        reach = 2.0 * (sum(m.problem.floor) + 5.0)
        kind = np.r_[np.concatenate([[0, 1] if pr.heights is None else [0, 2, 1]
                                     for pr in m.pairs] or [np.zeros(0, int)]),
                     np.tile([0, 2, 1], len(m.self_pairs))].astype(int)
        width = np.where(kind == 0, np.pi, np.where(kind == 2, 0.5 * np.pi, reach))
        centre = np.where(kind[:, None] == 1, 0.0, L_guess)
        o3 = sum(self.sizes[:4])
        o4 = o3 + self.sizes[4]
        if m.nl:
            lbx[o3:o4] = (centre - width[:, None]).ravel(order="F")
            ubx[o3:o4] = (centre + width[:, None]).ravel(order="F")
            psi = kind == 2
            if psi.any():  # the plane normal's elevation stays in [-pi/2, pi/2]
                lo = lbx[o3:o4].reshape(m.nl, -1, order="F")
                hi = ubx[o3:o4].reshape(m.nl, -1, order="F")
                lo[psi], hi[psi] = -0.5 * np.pi, 0.5 * np.pi
                lbx[o3:o4], ubx[o3:o4] = lo.ravel(order="F"), hi.ravel(order="F")
            if self.drop is not None and m.pairs:  # lines of left-out pairs: fixed
                g0 = 1 + len(m.radii)
                fixed = np.zeros(L_guess.shape, bool)
                for i, pr in enumerate(m.pairs):
                    o = int(m.pair_at[i])
                    fixed[o : o + pr.size] = self.drop[g0 + i]
                flat = fixed.ravel(order="F")
                lbx[o3:o4][flat] = ubx[o3:o4][flat] = L_guess.ravel(order="F")[flat]
        if self.chain:  # E / T accumulated from 0
            lbx[o4] = ubx[o4] = 0.0
        o = 1
        nz = m.nz
        start = np.r_[np.asarray(m.problem.start, float), np.zeros(nz - m.nq)]
        lbx[o : o + nz] = ubx[o : o + nz] = start
        last = o + nz * N
        lbx[last + m.nq : last + nz] = ubx[last + m.nq : last + nz] = 0.0
        goal = m.problem.goal
        if goal.kind == "config":
            gq = np.asarray(goal.q, float).copy()
            gq[2] = self.goal_theta
            lbx[last : last + m.nq] = ubx[last : last + m.nq] = gq
        return lbx, ubx

    def pack(self, T, Z, A, Am, L) -> np.ndarray:
        x = np.concatenate([[T], *(x.ravel(order="F") for x in (Z, A, Am, L)),
                            np.zeros(self.sizes[5])])
        if self.chain:  # the accumulated E / T of the guess: its chain rows hold
            per = np.array(self._per(x)).ravel()
            x[-self.sizes[5]:] = np.r_[0.0, np.cumsum(per)]
        return x

    def values(self, x):
        m, N = self.m, self.N
        o = np.cumsum((0,) + self.sizes)
        T = float(x[0])
        Z = np.reshape(x[o[1] : o[2]], (m.nz, N + 1), order="F")
        A = np.reshape(x[o[2] : o[3]], (m.nu, N + 1), order="F")
        Am = np.reshape(x[o[3] : o[4]], (m.nu, N), order="F")
        return T, Z, A, Am
