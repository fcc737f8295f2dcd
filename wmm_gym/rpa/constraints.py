"""The constraint registry: every bound of the RPA fitness declared once.

Each kind of constraint is one small object of :data:`REGISTRY` with

- ``name`` (the key of ``Evaluation.margins`` / ``violations``, of the environments' info and of
  ``solution.json``), ``units`` of its margin and violation, and ``label`` for reports;
- ``grading``: how its violation enters the graded cost of an infeasible candidate
  (:func:`graded_cost`): ``"geometric"`` (summed, times :data:`GEOMETRIC_WEIGHT`),
  ``"time"`` (the time-scaling kinds: graded together by the clipper's joint violation, the least
  over T of their largest excess) or ``"duration"`` (summed as it is);
- how it is measured: a :class:`Check` (geometry, rest, duration) measures its margin and
  violation from the evaluator's stages (:class:`Stages`); a :class:`TimeScaling` kind
  (velocity, acceleration, torque, stability, E/T) bounds the travel time T: with u = 1 / T^2 it
  gives its admissible u per row (:meth:`TimeScaling.interval`, or windows for stability), its
  excess at any u, and the parts the grading search needs.

The time-scaling API (also for code that checks bounds elsewhere, e.g. between grid samples, or
builds collocation constraints): a batch's coefficient arrays are one :class:`Coefficients`
(``Clipper.coefficients(nu_xi, nu_xixi, D_tau, Q_tau, H, H_scale=...)`` builds it from arrays of
any number of samples S), and for every kind of :data:`TIME_SCALING`

- ``kind.enabled(coefs) -> bool``: whether the kind bounds anything (E/T needs ``et_max``,
  stability needs H);
- ``kind.excess(coefs, u) -> (B, S)``: the normalised excess of every sample at u (B,) (the
  largest over the joints; 0 at an active bound, negative when met; (B, 1) for E/T, an integral),
  so that ``-kind.excess(coefs, u).max(axis=1)`` is the kind's margin at u;
- ``kind.margin(coefs, u) -> (B,)``: that margin, computed the fast way (per-joint extremes);
- ``kind.interval(coefs) -> (lo, hi)`` (B,): the raw u interval the kind admits (crossed or <= 0
  when empty; stability: :meth:`Stability.windows`).

Adding a constraint is one new object appended to :data:`REGISTRY` (a :class:`Check` for a
condition on the geometry, a :class:`TimeScaling` kind for a bound on T) and its tests.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from wmm_gym.model import dynamics
from wmm_gym.model.stability_region import polygon_edges
from wmm_gym.rpa import excess as ex
from wmm_gym.rpa.excess import ExcessFn, Terms
from wmm_gym.rpa.windows import (
    extremes,
    quadratic_sets,
    ratio_interval,
    rest_interval,
    stability_windows,
)

if TYPE_CHECKING:  # for annotations only: these modules import this one or sit above it
    from wmm_gym.geometry.collision import CollisionReport
    from wmm_gym.model.robot import RobotModel
    from wmm_gym.rpa.profiles import Profiles
    from wmm_gym.tasks.problem import Problem

#: Base cost of an infeasible candidate: larger than the cost of any feasible one (seconds).
INFEASIBLE_COST = 1000.0

#: Factor of the geometric violations (metres or normalised) in the graded cost.
GEOMETRIC_WEIGHT = 10.0


# ---------------------------------------------------------------------------------------------
# Inputs of the kinds


@dataclass(frozen=True, eq=False)
class Bounds:
    """Checked bounds of the time-scaling kinds, per actuated joint (n,) (tau order).

    ``*_ref = max(|lo|, |hi|)`` over finite ends (1 when none) normalises each joint's excess;
    ``v_rest`` / ``a_rest``: lo <= 0 <= hi for every joint (the bound then only caps u);
    ``t_*_f`` (S n,): the torque bounds tiled over the S samples of a flattened (B, S n) array.
    """

    v_lo: np.ndarray
    v_hi: np.ndarray
    v_ref: np.ndarray
    a_lo: np.ndarray
    a_hi: np.ndarray
    a_ref: np.ndarray
    t_lo: np.ndarray
    t_hi: np.ndarray
    t_ref: np.ndarray
    et_max: float | None
    S: int
    # derived in __post_init__
    v_rest: bool = field(init=False, repr=False)
    a_rest: bool = field(init=False, repr=False)
    t_lo_f: np.ndarray = field(init=False, repr=False)
    t_hi_f: np.ndarray = field(init=False, repr=False)
    t_iref_f: np.ndarray = field(init=False, repr=False)

    def resampled(self, S: int) -> Bounds:
        """The same bounds for arrays of S samples."""
        return self if S == self.S else replace(self, S=S)

    def __post_init__(self) -> None:
        S, put = self.S, object.__setattr__
        put(self, "v_rest", bool(np.all(self.v_lo <= 0.0) and np.all(self.v_hi >= 0.0)))
        put(self, "a_rest", bool(np.all(self.a_lo <= 0.0) and np.all(self.a_hi >= 0.0)))
        put(self, "t_lo_f", np.tile(self.t_lo, S))
        put(self, "t_hi_f", np.tile(self.t_hi, S))
        put(self, "t_iref_f", np.tile(1.0 / self.t_ref, S))


Rows = slice | np.ndarray
QuadraticSets = tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]
"""(floor, cap, band_lo, band_hi) of :func:`~wmm_gym.rpa.windows.quadratic_sets`."""
"""Rows of a batch: an index array, or ``slice(None)`` for all."""


class Coefficients:
    """The coefficient arrays of one batch of B candidates on S samples (trusted inputs).

    ``nu_xi``, ``nu_xixi`` (B, S, n) xi-derivatives of the actuated joints; ``D2``, ``Q2``
    (B, S n) the torque coefficients tau = D u + Q flattened; ``vmax``/``vmin``,
    ``amax``/``amin`` (B, n) per-joint extremes of nu_xi, nu_xixi over the samples; ``E`` (B, 3)
    [e0, e2, e4] of E/T (or None); ``H`` (H0, H2, H4) (B, S) of eq. (20) (or None) and
    ``H_scale`` (B, S) > 0 its normaliser; ``bounds`` the :class:`Bounds`.
    """

    def __init__(
        self,
        bounds: Bounds,
        nu_xi: np.ndarray,
        nu_xixi: np.ndarray,
        D2: np.ndarray,
        Q2: np.ndarray,
        E: np.ndarray | None = None,
        H: Terms | None = None,
        H_scale: np.ndarray | None = None,
    ):
        self.bounds = bounds
        self.nu_xi, self.nu_xixi = nu_xi, nu_xixi
        self.vmax, self.vmin = extremes(nu_xi)
        self.amax, self.amin = extremes(nu_xixi)
        self.D2, self.Q2 = D2, Q2
        self.E, self.H, self.H_scale = E, H, H_scale

    def torque_lines(self, rows: Rows) -> Terms:
        """(Dn, Qh, Ql) (R, M): the torque excess of column k is max(Dn u + Qh, Ql - Dn u)."""
        b = self.bounds
        Q = self.Q2[rows]
        return self.D2[rows] * b.t_iref_f, (Q - b.t_hi_f) * b.t_iref_f, (b.t_lo_f - Q) * b.t_iref_f

    def stability_terms(self, rows: Rows) -> Terms:
        """(H0, H2, H4) / H_scale (R, S'): term s's stability excess is -(H0 + H2 u + H4 u^2);
        S' = S for the ellipse, S k for a polygon of k edges (one linear term per sample and
        edge, H4 = 0; :func:`stability_terms`)."""
        if self.H is None or self.H_scale is None:
            raise ValueError("stability terms asked of coefficients without H (stability off)")
        hs = self.H_scale
        H0, H2, H4 = (h[rows] / hs[rows] for h in self.H)
        if H0.ndim == 2:
            return H0, H2, H4
        return H0.reshape(H0.shape[0], -1), H2.reshape(H2.shape[0], -1), H4.reshape(H4.shape[0], -1)


@dataclass
class Stages:
    """What the evaluator computed for a batch, for the :class:`Check` kinds to measure.

    ``problem`` (as evaluated), ``profiles`` (q (B, S, 3 + na), curvature, residual, xi),
    ``collision`` (the collision report of the checked samples), ``dynamics`` (coefficients
    on the grid and knot samples: Q_tau (B, S', n)), ``clip`` (the
    :class:`~wmm_gym.rpa.clipping.ClipResult`).
    """

    problem: Problem
    profiles: Profiles
    collision: CollisionReport
    dynamics: dynamics.DynamicsCoefficients
    clip: Any  # the clipping.ClipResult (clipping builds on this module: not imported here)


# ---------------------------------------------------------------------------------------------
# The kinds


@dataclass(frozen=True)
class Constraint:
    """One kind of constraint: its name, units, label and grading (see the module docstring)."""

    name: str
    units: str
    label: str
    grading: str


class Check(Constraint):
    """A constraint measured from the evaluator's stages (not a bound on T)."""

    def measure(self, st: Stages) -> tuple[np.ndarray, np.ndarray]:
        """(margin, violation) (B,): margin >= 0 when met, violation >= 0, 0 when met."""
        raise NotImplementedError


def _from_margin(m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(margin, violation = max(-margin, 0))."""
    return m, np.maximum(-m, 0.0)


class Joint(Check):
    def measure(self, st: Stages) -> tuple[np.ndarray, np.ndarray]:
        """Least slack of the arm joints to their bounds (6d), over the samples, / the range."""
        lim, qa = st.problem.limits, st.profiles.q[..., 3:]
        span = np.maximum(lim.qa_max - lim.qa_min, 1e-9)
        slack = np.minimum(qa - lim.qa_min, lim.qa_max - qa) / span
        jm = np.min(slack, axis=(1, 2), initial=np.inf)  # inf without arm joints
        return _from_margin(np.where(jm > -1e-12, np.maximum(jm, 0.0), jm))  # rounding at the edge


class Curvature(Check):
    def measure(self, st: Stages) -> tuple[np.ndarray, np.ndarray]:
        """(kappa_max - max |kappa|) / kappa_max of the platform path (inf when unbounded)."""
        kmax, kappa = st.problem.limits.curvature_max, st.profiles.curvature
        if np.isfinite(kmax):
            return _from_margin((kmax - np.max(np.abs(kappa), axis=1)) / kmax)
        return _from_margin(np.full(kappa.shape[0], np.inf))


class Collision(Check):
    def measure(self, st: Stages) -> tuple[np.ndarray, np.ndarray]:
        """Least clearance to the obstacles and between the robot's own bodies (6c), m."""
        return _from_margin(np.minimum(st.collision.obstacle_margin, st.collision.self_margin))


class Floor(Check):
    def measure(self, st: Stages) -> tuple[np.ndarray, np.ndarray]:
        """Least distance of the footprint inside the floor, m."""
        return _from_margin(st.collision.floor_margin)


class Reach(Check):
    def measure(self, st: Stages) -> tuple[np.ndarray, np.ndarray]:
        """What eq. (13) cannot reach of an MPP target, m (zero for GPP tasks)."""
        r = np.max(np.abs(st.profiles.residual), axis=-1)
        return -r, np.where(r > 1e-9, r, 0.0)


class Rest(Check):
    def measure(self, st: Stages) -> tuple[np.ndarray, np.ndarray]:
        """Gravity's torques at the start and the goal within the bounds, normalised: else the
        robot stays at rest there only for an instant (like p7's goal posture)."""
        lim, S = st.problem.limits, st.profiles.xi.size
        Q_ends = st.dynamics.Q_tau[:, [0, S - 1]]
        ref = np.maximum(np.abs(lim.tau_min), np.abs(lim.tau_max))
        rest = np.max(np.maximum(Q_ends - lim.tau_max, lim.tau_min - Q_ends) / ref, axis=(1, 2))
        return -rest, np.maximum(rest, 0.0)


class Duration(Check):
    def measure(self, st: Stages) -> tuple[np.ndarray, np.ndarray]:
        """A travel time whose cost reaches INFEASIBLE_COST is no trajectory (and would cost more
        than the infeasible candidates): margin 1 - J / INFEASIBLE_COST, violation
        1 - INFEASIBLE_COST / J in (0, 1), so that such candidates grade towards shorter T."""
        clip = st.clip
        slow = clip.feasible & ~(clip.J < INFEASIBLE_COST)
        margin = np.where(clip.feasible, 1.0 - clip.J / INFEASIBLE_COST, np.inf)
        with np.errstate(divide="ignore", invalid="ignore"):
            v = np.maximum(1.0 - INFEASIBLE_COST / clip.J, np.finfo(float).tiny)
        return margin, np.where(slow, v, 0.0)


class TimeScaling(Constraint):
    """A bound that becomes a condition on u = 1 / T^2 (section 5.5); see the module docstring.

    ``search`` says how the grading finds the least of its excess over u: ``"grid"`` (quasi-convex
    in u: one start of a log grid refined by zooming), ``"lines"`` (convex, piecewise linear:
    bisection) or ``"quadratics"`` (a maximum of quadratics, not quasi-convex: two starts).
    """

    search: ClassVar[str] = "grid"
    #: True: one interval of u per row (:meth:`interval`); False: windows (:meth:`windows`).
    single: ClassVar[bool] = True

    def enabled(self, c: Coefficients) -> bool:
        return True

    def interval(self, c: Coefficients) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def excess(self, c: Coefficients, u: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def windows(self, c: Coefficients) -> tuple[np.ndarray, QuadraticSets]:
        """(u windows (B, K, 2), the per-term sets): the kinds with ``single = False``."""
        raise NotImplementedError

    def excess_fn(self, c: Coefficients, rows: np.ndarray | None) -> ExcessFn:
        """f(u (R, m)) -> (R, m): the largest excess of the rows (R,) (None: all) at u."""
        raise NotImplementedError

    def margin(self, c: Coefficients, u: np.ndarray) -> np.ndarray:
        """(B,) minus the largest excess at u (B,) (inf when the kind is off)."""
        if not self.enabled(c):
            return np.full(u.shape[0], np.inf)
        with np.errstate(invalid="ignore", over="ignore"):
            return np.asarray(-self.excess_fn(c, None)(u[:, None])[:, 0])

    def level_range(
        self, c: Coefficients, rows: np.ndarray, v0: np.ndarray, u0: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """(a, b) (R,): an interval of u holding every u where the excess of the rows (R,) is
        <= v0 (R,), widened to hold u0 (R,) (where v0 is attained); None: no useful one."""
        return None


def _per_joint(
    coef: np.ndarray, x: np.ndarray, lo: np.ndarray, hi: np.ndarray, ref: np.ndarray
) -> np.ndarray:
    """(B, S) largest over the joints of max(c x - hi, lo - c x) / ref, c (B, S, n), x (B,)."""
    t = coef * x[:, None, None]
    return np.asarray((np.maximum(t - hi, lo - t) / ref).max(axis=2))


class Velocity(TimeScaling):
    """Eq. (18a): v_min <= nu_xi s <= v_max, s = 1 / T = sqrt(u): one interval."""

    def interval(self, c: Coefficients) -> tuple[np.ndarray, np.ndarray]:
        b = c.bounds
        if b.v_rest:
            sh = rest_interval(c.vmax, c.vmin, b.v_lo, b.v_hi)[1]
            return np.zeros(sh.shape[0]), sh * np.abs(sh)
        B = c.nu_xi.shape[0]
        sl, sh = ratio_interval(
            np.tile(b.v_lo, b.S), np.tile(b.v_hi, b.S), None, c.nu_xi.reshape(B, -1)
        )
        return np.maximum(sl, 0.0) ** 2, sh * np.abs(sh)

    def excess(self, c: Coefficients, u: np.ndarray) -> np.ndarray:
        b = c.bounds
        return _per_joint(c.nu_xi, np.sqrt(u), b.v_lo, b.v_hi, b.v_ref)

    def excess_fn(self, c: Coefficients, rows: np.ndarray | None) -> ExcessFn:
        b, r = c.bounds, slice(None) if rows is None else rows
        vmax, vmin = c.vmax[r], c.vmin[r]
        return lambda u: ex.joint_excess(np.sqrt(u), vmax, vmin, b.v_lo, b.v_hi, b.v_ref)

    def level_range(
        self, c: Coefficients, rows: np.ndarray, v0: np.ndarray, u0: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray] | None:
        b = c.bounds
        if not b.v_rest:
            return None
        lv = v0[:, None]
        lo, hi = b.v_lo - lv * b.v_ref, b.v_hi + lv * b.v_ref
        sh = rest_interval(c.vmax[rows], c.vmin[rows], lo, hi)[1]
        return np.full(v0.shape, -np.inf), np.maximum(sh * sh, u0)


class Acceleration(TimeScaling):
    """Eq. (18b): a_min <= nu_xixi u <= a_max: one interval."""

    def interval(self, c: Coefficients) -> tuple[np.ndarray, np.ndarray]:
        b = c.bounds
        if b.a_rest:
            return rest_interval(c.amax, c.amin, b.a_lo, b.a_hi)
        B = c.nu_xixi.shape[0]
        lo, hi = np.tile(b.a_lo, b.S), np.tile(b.a_hi, b.S)
        return ratio_interval(lo, hi, None, c.nu_xixi.reshape(B, -1))

    def excess(self, c: Coefficients, u: np.ndarray) -> np.ndarray:
        b = c.bounds
        return _per_joint(c.nu_xixi, u, b.a_lo, b.a_hi, b.a_ref)

    def excess_fn(self, c: Coefficients, rows: np.ndarray | None) -> ExcessFn:
        b, r = c.bounds, slice(None) if rows is None else rows
        amax, amin = c.amax[r], c.amin[r]
        return lambda u: ex.joint_excess(u, amax, amin, b.a_lo, b.a_hi, b.a_ref)

    def level_range(
        self, c: Coefficients, rows: np.ndarray, v0: np.ndarray, u0: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray] | None:
        b = c.bounds
        if not b.a_rest:
            return None
        lv = v0[:, None]
        lo, hi = b.a_lo - lv * b.a_ref, b.a_hi + lv * b.a_ref
        ah = rest_interval(c.amax[rows], c.amin[rows], lo, hi)[1]
        return np.full(v0.shape, -np.inf), np.maximum(ah, u0)


class Torque(TimeScaling):
    """Eqs. (14), (18c): tau_min <= D_tau u + Q_tau <= tau_max: one interval, possibly empty or
    bounded above in T when gravity and inertia interact."""

    search: ClassVar[str] = "lines"

    def interval(self, c: Coefficients) -> tuple[np.ndarray, np.ndarray]:
        b = c.bounds
        return ratio_interval(b.t_lo_f, b.t_hi_f, c.Q2, c.D2)

    def excess(self, c: Coefficients, u: np.ndarray) -> np.ndarray:
        b = c.bounds
        B = c.D2.shape[0]
        t = c.D2 * u[:, None] + c.Q2
        e = np.maximum(t - b.t_hi_f, b.t_lo_f - t) * b.t_iref_f
        return np.asarray(e.reshape(B, -1, b.t_lo.size).max(axis=2))

    def excess_fn(self, c: Coefficients, rows: np.ndarray | None) -> ExcessFn:
        r = slice(None) if rows is None else rows
        return ex.torque_fn(*c.torque_lines(r))

    def margin(self, c: Coefficients, u: np.ndarray) -> np.ndarray:
        b = c.bounds
        with np.errstate(invalid="ignore", over="ignore"):
            t = np.multiply(c.D2, u[:, None])  # (B, M) passes, in place
            t += c.Q2
            e = np.subtract(t, b.t_hi_f)
            np.subtract(b.t_lo_f, t, out=t)
            np.fmax(e, t, out=e)
            e *= b.t_iref_f
            return np.asarray(-e.max(axis=1))


class Stability(TimeScaling):
    """Eqs. (20), (21): H0 + H2 u + H4 u^2 >= 0 per sample, normalised by H_scale: a union of at
    most two intervals per sample, of k windows over the samples. For a convex polygon region
    (``robot.stability_polygon``) the terms are per sample and edge, G0 + G2 u >= 0 (H4 = 0,
    arrays (B, S, k); :func:`wmm_gym.model.stability_region.polygon_edges`): half-lines in u, whose
    intersection is one window."""

    search: ClassVar[str] = "quadratics"
    single: ClassVar[bool] = False

    def enabled(self, c: Coefficients) -> bool:
        return c.H is not None

    def windows(self, c: Coefficients) -> tuple[np.ndarray, QuadraticSets]:
        """(u windows (B, K, 2), the per-term sets of :func:`quadratic_sets`): for a polygon
        region each sample's edges give half-lines in u, so one window."""
        if c.H is None:
            raise ValueError("stability windows asked of coefficients without H (stability off)")
        H0, H2, H4 = (h.reshape(h.shape[0], -1) for h in c.H)
        sets = quadratic_sets(H4, H2, H0)
        return stability_windows(*sets)[0], sets

    def excess(self, c: Coefficients, u: np.ndarray) -> np.ndarray:
        """(B, S) the largest excess of each sample (over the edges of a polygon region)."""
        if c.H is None or c.H_scale is None:
            raise ValueError("stability excess asked of coefficients without H (stability off)")
        H0, H2, H4 = c.H
        uu = u.reshape((-1,) + (1,) * (H0.ndim - 1))
        e = -(H0 + uu * (H2 + uu * H4)) / c.H_scale
        return e if e.ndim == 2 else np.asarray(e.max(axis=2))

    def collocation_rows(
        self, robot: RobotModel, F: Any, N: Any
    ) -> tuple[list[Any], list[float], list[float]]:
        """The condition at one point of the collocation as rows (expressions, lo, hi), on the
        total force F and moment N about the MSP (3-vectors of numbers or CasADi symbols, P's
        axes, at the point's own speeds): the ellipse's H form of eq. (20) scaled by
        (a b M g)^2 and F_z / (M g) >= 0; for a polygon region each edge's G_i scaled by
        M g times the region's size (F_z >= 0 follows)."""
        mg = robot.total_mass * dynamics.G
        edges = polygon_edges(robot)
        if edges is None:
            a2, b2 = robot.zmp_a**2, robot.zmp_b**2
            H = (a2 * b2 * F[2] ** 2 - a2 * N[1] ** 2 - b2 * N[0] ** 2) / stability_scale(robot)
            return [H, F[2] / mg], [0.0, 0.0], [np.inf, np.inf]
        scale = stability_scale(robot)
        rows = [(float(h) * F[2] + float(nx) * N[1] - float(ny) * N[0]) / scale
                for nx, ny, h in zip(edges.nx, edges.ny, edges.h, strict=True)]  # fmt: skip
        return rows, [0.0] * len(rows), [np.inf] * len(rows)

    def excess_fn(self, c: Coefficients, rows: np.ndarray | None) -> ExcessFn:
        r = slice(None) if rows is None else rows
        return ex.stability_fn(*c.stability_terms(r))


class EnergyPerTime(TimeScaling):
    """Problem 3's variant: E/T = e0 + e2 u + e4 u^2 <= et_max with e4 >= 0: one interval."""

    def enabled(self, c: Coefficients) -> bool:
        return c.bounds.et_max is not None

    def interval(self, c: Coefficients) -> tuple[np.ndarray, np.ndarray]:
        et_max, E = c.bounds.et_max, c.E
        if et_max is None:
            B = c.D2.shape[0]
            return np.zeros(B), np.full(B, np.inf)
        if E is None:
            raise ValueError("E/T bounded (et_max) but no E coefficients given")
        fl, cp, _, _ = quadratic_sets(-E[:, 2], -E[:, 1], et_max - E[:, 0])
        return fl, cp

    def excess(self, c: Coefficients, u: np.ndarray) -> np.ndarray:
        return self.excess_fn(c, None)(u[:, None])

    def excess_fn(self, c: Coefficients, rows: np.ndarray | None) -> ExcessFn:
        et_max, E = c.bounds.et_max, c.E
        if et_max is None or E is None:
            raise ValueError("E/T excess asked without et_max or E coefficients (kind off)")
        r = slice(None) if rows is None else rows
        e0, e2, e4 = (E[r][:, k, None] for k in range(3))
        return lambda u: (e0 + u * (e2 + u * e4) - et_max) / et_max

    def level_range(
        self, c: Coefficients, rows: np.ndarray, v0: np.ndarray, u0: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray] | None:
        if c.bounds.et_max is None:
            return None
        if c.E is None:
            raise ValueError("E/T bounded (et_max) but no E coefficients given")
        e0, e2, e4 = c.E[rows].T
        fl, cp, _, _ = quadratic_sets(-e4, -e2, c.bounds.et_max * (1.0 + v0) - e0)
        return np.minimum(fl, u0), np.maximum(cp, u0)


def stability_terms(coef: Any) -> Terms:
    """The stability terms of dynamics coefficients (a
    :class:`~wmm_gym.model.dynamics.DynamicsCoefficients` or anything with its fields): the
    ellipse's (H0, H2, H4) (B, S), or a polygon region's (G0, G2, 0) (B, S, k)."""
    G0 = getattr(coef, "G0", None)
    if G0 is None:
        return coef.H0, coef.H2, coef.H4
    return G0, coef.G2, np.broadcast_to(0.0, G0.shape)


def stands_still(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """(...) bool: the robot at rest in configurations q (..., 3 + na) keeps its ZMP (then its
    centre of mass's floor projection) in the stability region: eq. (20) at u = 0, every edge
    of a polygon region. A motion that ends at rest where this fails has no travel time at all
    under the stability constraint."""
    q = np.asarray(q, dtype=float)
    flat = q.reshape(1, -1, q.shape[-1])
    zero = np.zeros_like(flat)
    H0 = stability_terms(dynamics.coefficients(robot, flat, zero, zero))[0]
    ok = H0 >= 0.0 if H0.ndim == 2 else np.all(H0 >= 0.0, axis=-1)
    return np.asarray(ok.reshape(q.shape[:-1]))


def stability_scale(robot: RobotModel) -> float:
    """The normaliser of the stability terms, so that their excess reads as -Phi: the ellipse's
    (a b M g)^2, a polygon region's M g times its size
    (:class:`~wmm_gym.model.stability_region.PolygonEdges`: the excess is then how far the ZMP
    is out over that size)."""
    mg = robot.total_mass * dynamics.G
    edges = polygon_edges(robot)
    if edges is None:
        return float((robot.zmp_a * robot.zmp_b * mg) ** 2)
    return float(mg * edges.scale)


_NORM = "normalised"

#: Every constraint, in the order of the evaluation's dicts (the pipeline's order).
REGISTRY: tuple[Constraint, ...] = (
    Joint("joint", _NORM, "arm joint bounds, eq. 6d", "geometric"),
    Curvature("curvature", _NORM, "platform path curvature", "geometric"),
    Collision("collision", "m", "collision with obstacles or itself, eq. 6c", "geometric"),
    Floor("floor", "m", "footprint outside the floor", "geometric"),
    Reach("reach", "m", "unreachable end-effector target, eq. 13", "geometric"),
    Velocity("velocity", _NORM, "joint velocity bounds, eq. 18a", "time"),
    Acceleration("acceleration", _NORM, "joint acceleration bounds, eq. 18b", "time"),
    Torque("torque", _NORM, "torque bounds, eq. 18c", "time"),
    Stability("stability", _NORM, "dynamic stability of the ZMP, eqs. 20-21", "time"),
    EnergyPerTime("et", _NORM, "effort per time E/T", "time"),
    Rest("rest", _NORM, "gravity's torques at rest at the start or the goal", "geometric"),
    Duration("duration", _NORM, f"travel time cost over {INFEASIBLE_COST:g} s", "duration"),
)

#: Names of all constraints (keys of ``Evaluation.margins`` / ``violations``), in order.
NAMES: tuple[str, ...] = tuple(k.name for k in REGISTRY)
#: The kinds that bound T (clipping iterates over them), in order.
TIME_SCALING: tuple[TimeScaling, ...] = tuple(k for k in REGISTRY if isinstance(k, TimeScaling))
#: The kinds measured from the evaluator's stages, in order.
CHECKS: tuple[Check, ...] = tuple(k for k in REGISTRY if isinstance(k, Check))
#: Names of the time-scaling kinds.
KINDS: tuple[str, ...] = tuple(k.name for k in TIME_SCALING)
#: {name: units} and {name: label} of every constraint.
UNITS: dict[str, str] = {k.name: k.units for k in REGISTRY}
LABELS: dict[str, str] = {k.name: k.label for k in REGISTRY}

_BY_NAME = {k.name: k for k in REGISTRY}


def get(name: str) -> Constraint:
    """The constraint called ``name`` (ValueError naming the known ones otherwise)."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise ValueError(f"unknown constraint {name!r}; expected one of {NAMES}") from None


def graded_cost(violations: dict[str, np.ndarray], time_violation: np.ndarray) -> np.ndarray:
    """(B,) cost of infeasible candidates: INFEASIBLE_COST + GEOMETRIC_WEIGHT x the geometric
    violations + the time-scaling kinds' joint violation + the duration violations."""
    geometric = sum(violations[k.name] for k in REGISTRY if k.grading == "geometric")
    duration = sum(violations[k.name] for k in REGISTRY if k.grading == "duration")
    return np.asarray(INFEASIBLE_COST + GEOMETRIC_WEIGHT * geometric + time_violation + duration)
