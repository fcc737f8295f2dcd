"""Decoding and profile sampling as numba kernels, fused per row.

The same numbers as :meth:`wmm_gym.rpa.profiles.Parametrisation.decode`, ``.sample`` (on the
problem's grid) and ``.at_knots`` (to rounding): each row of X is decoded, its splines are
evaluated on the grid and at the knot crossings in one compiled loop, so a small batch costs
little more than its rows (the numpy path's many small array calls cost the same whatever B).

The kernels read what a built :class:`~wmm_gym.rpa.profiles.Parametrisation` holds (its layout,
boxes, joint ranges, the splines' piecewise-polynomial matrices, the motion basis on the grid);
the motion profile at points off the grid (the knot crossings) comes from the piecewise
polynomials of its basis (:func:`motion_pieces`), as scipy's B-splines give it to rounding. The
final configuration of an MPP task is decoded by the parametrisation itself
(:class:`~wmm_gym.rpa.goal.GoalMap`, eq. (13) through the robot's kinematics).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numba import njit
from scipy.interpolate import BSpline, PPoly

from wmm_gym.rpa.profiles import (
    MOTION_LOG_RANGE,
    ControlPoints,
    MotionBasis,
    Parametrisation,
    Profiles,
)
from wmm_gym.rpa.splines import UniformBSpline

#: the per-row and per-sample kernels: compiled without reference counting (they allocate
#: nothing), whose increments and decrements of the arrays they touch cost more than their sums
Uncounted = njit(cache=True, _nrt=False)

__all__ = ["CompiledProfiles", "Tasks", "motion_pieces", "task_constants"]


def motion_pieces(motion: MotionBasis) -> tuple[np.ndarray, np.ndarray]:
    """(breaks (P + 1,), coefficients (P, deg + 2, 3, Nm)) of the motion basis: on piece k,
    ``sum_p C[k, p, r, j] (xi - breaks[k])^p`` is S (r = 0), s (r = 1) or s' (r = 2) of the
    interior basis j (ascending powers, zero padded)."""
    deg = motion.degree
    breaks = np.unique(motion.knots)
    P = breaks.size - 1
    C = np.zeros((P, deg + 2, 3, motion.nm))
    for j in range(motion.nm):
        e = np.zeros(motion.nm + 2)
        e[j + 1] = 1.0
        pp = PPoly.from_spline(BSpline(motion.knots, e, deg))
        for r, piece in enumerate((pp.antiderivative(), pp, pp.derivative())):
            keep = np.diff(piece.x) > 0.0  # the clamped ends' empty intervals
            c = piece.c[::-1, keep]  # (order, P) ascending powers
            C[:, : c.shape[0], r, j] = c.T
    return breaks, C


def _spline_matrix(spline: UniformBSpline) -> np.ndarray:
    """(n_spans, order, n_der + 1, n_ctrl): the basis's piecewise-polynomial map."""
    return np.ascontiguousarray(
        spline._M.reshape(spline.n_spans, spline.order, spline.n_der + 1, spline.n_ctrl)
    )


# ---------------------------------------------------------------------------------------------
# Kernels (one row each; the batch loops call them)


@Uncounted
def _decode_row(x, m0, m1, p0, pl1, a0, a1, box_lo, box_hi, qa_lo, qa_hi, start, p1, d1,
                goal_q, motion, platform, arm):  # fmt: skip
    """Control points of one row x (d,) into motion (Nm + 2,), platform (Np + 4, 2), arm."""
    nm = m1 - m0
    motion[0] = 0.0
    motion[nm + 1] = 0.0
    for j in range(nm):
        motion[j + 1] = math.exp(MOTION_LOG_RANGE * x[m0 + j])
    n_nodes = (pl1 - p0) // 2
    platform[0, 0], platform[0, 1] = start[0], start[1]
    platform[1, 0], platform[1, 1] = p1[0], p1[1]
    for i in range(n_nodes):
        for k in range(2):
            t = 0.5 * (x[p0 + 2 * i + k] + 1.0)
            platform[2 + i, k] = box_lo[i, k] + t * (box_hi[i, k] - box_lo[i, k])
    th = goal_q[2]
    platform[n_nodes + 2, 0] = goal_q[0] - d1 * math.cos(th)
    platform[n_nodes + 2, 1] = goal_q[1] - d1 * math.sin(th)
    platform[n_nodes + 3, 0], platform[n_nodes + 3, 1] = goal_q[0], goal_q[1]
    na = qa_lo.size
    n_arm = (a1 - a0) // na if na else 0
    for k in range(na):
        arm[0, k] = start[3 + k]
        arm[n_arm + 1, k] = goal_q[3 + k]
    for i in range(n_arm):
        for k in range(na):
            t = 0.5 * (x[a0 + na * i + k] + 1.0)
            arm[1 + i, k] = qa_lo[k] + t * (qa_hi[k] - qa_lo[k])


@Uncounted
def _span_coefficients(M, ctrl, out):
    """out[j, p, m D + d] = sum_i M[j, p, m, i] ctrl[i, d]: the spans' polynomials of one row
    (coordinates innermost, so that Horner's steps run over contiguous values). Span j of a
    clamped uniform B-spline of order P depends on the control points j .. j + P - 1 only."""
    J, P, D1, n = M.shape
    D = ctrl.shape[1]
    for j in range(J):
        for p in range(P):
            for m in range(D1):
                for d in range(D):
                    acc = 0.0
                    for i in range(j, min(j + P, n)):
                        acc += M[j, p, m, i] * ctrl[i, d]
                    out[j, p, m * D + d] = acc


@Uncounted
def _spline_at(coef, u, out):
    """out[m D + d]: m-th derivative of coordinate d at u (clipped to [0, 1]), as
    ``UniformBSpline.derivatives`` computes it (span, local r, Horner's scheme)."""
    J, P, F = coef.shape
    scaled = min(max(u, 0.0), 1.0) * J
    span = min(int(scaled), J - 1)
    r = (scaled - span) / J
    c = coef[span]
    for f in range(F):
        out[f] = c[P - 1, f]
    for p in range(P - 2, -1, -1):
        for f in range(F):
            out[f] = out[f] * r + c[p, f]


@Uncounted
def _motion_at(c, total, breaks, C, x, out):
    """lambda, lambda', lambda'' (out (3,)) of interior coefficients c (Nm,) at xi = x, from
    the motion basis's pieces (the sums in the numpy path's order)."""
    tot = c[0] * total[0]
    for j in range(1, c.size):
        tot = tot + c[j] * total[j]
    inv = 1.0 / tot
    P = breaks.size - 1
    k = min(max(int(x * P), 0), P - 1)
    while k > 0 and x < breaks[k]:
        k -= 1
    while k < P - 1 and x >= breaks[k + 1]:
        k += 1
    r = x - breaks[k]
    npow = C.shape[1]
    for q in range(3):
        acc = 0.0
        for j in range(c.size):
            v = C[k, npow - 1, q, j]
            for p in range(npow - 2, -1, -1):
                v = v * r + C[k, p, q, j]
            acc = c[0] * v if j == 0 else acc + c[j] * v
        out[q] = acc * inv


@Uncounted
def _chain(b, s, l1, l2, P, Qa, q, q_xi, q_xixi, curvature):
    """Sample s of row b from the platform path P (4 x 2) and arm path Qa (3 x na), flat, at its
    lambda,
    with lambda' = l1, lambda'' = l2: eq. (9)'s chain rule and the curvature (the heading
    q[b, s, 2] is the caller's)."""
    x, y, xl, yl, xll, yll, xlll, ylll = P[0], P[1], P[2], P[3], P[4], P[5], P[6], P[7]
    n2 = max(xl * xl + yl * yl, 1e-300)
    th_l = (xl * yll - yl * xll) / n2
    th_ll = ((xl * ylll - yl * xlll) - 2.0 * th_l * (xl * xll + yl * yll)) / n2
    curvature[b, s] = th_l / math.sqrt(n2)
    l1sq = l1 * l1
    q[b, s, 0], q[b, s, 1] = x, y
    q_xi[b, s, 0], q_xi[b, s, 1], q_xi[b, s, 2] = xl * l1, yl * l1, th_l * l1
    q_xixi[b, s, 0] = xll * l1sq + xl * l2
    q_xixi[b, s, 1] = yll * l1sq + yl * l2
    q_xixi[b, s, 2] = th_ll * l1sq + th_l * l2
    na = q.shape[2] - 3
    for k in range(na):
        q[b, s, 3 + k] = Qa[k]
        q_xi[b, s, 3 + k] = Qa[na + k] * l1
        q_xixi[b, s, 3 + k] = Qa[2 * na + k] * l1sq + Qa[na + k] * l2


@Uncounted
def _grid_row(b, c, A, total, at0, at1, cp_plat, cp_arm, theta0, lam, lam_xi, lam_xixi,
              q, q_xi, q_xixi, curvature, P, Qa, vals):  # fmt: skip
    """Row b's profiles on the grid (motion basis rows A (3, Nm, S)): Parametrisation.sample;
    scratch P, Qa the paths' values, vals (3,)."""
    S = A.shape[2]
    tot = c[0] * total[0]
    for j in range(1, c.size):
        tot = tot + c[j] * total[j]
    inv = 1.0 / tot
    prev, corr = 0.0, 0.0
    for s in range(S):
        for r in range(3):
            acc = c[0] * A[r, 0, s]
            for j in range(1, c.size):
                acc = acc + c[j] * A[r, j, s]
            vals[r] = acc * inv
        lm = 0.0 if at0[s] else (1.0 if at1[s] else vals[0])
        lm = min(max(lm, 0.0), 1.0)
        lam[b, s], lam_xi[b, s], lam_xixi[b, s] = lm, vals[1], vals[2]
        _spline_at(cp_plat, lm, P)
        _spline_at(cp_arm, lm, Qa)
        _chain(b, s, vals[1], vals[2], P, Qa, q, q_xi, q_xixi, curvature)
        th = math.atan2(P[3], P[2])
        if s > 0:  # np.unwrap: the correction of each step, accumulated
            dd = th - prev
            if abs(dd) >= math.pi:
                ddmod = np.remainder(dd + math.pi, 2.0 * math.pi) - math.pi
                if ddmod == -math.pi and dd > 0.0:
                    ddmod = math.pi
                corr += ddmod - dd
        prev = th
        q[b, s, 2] = th + corr
    shift = theta0 - q[b, 0, 2]
    for s in range(S):
        q[b, s, 2] += shift


@Uncounted
def _knot_row(b, c, total, breaks, C, kappa, km, lam_g, xi_g, cp_plat, cp_arm, xs, lam,
              lam_xi, lam_xixi, q, q_xi, q_xixi, curvature, m, P, Qa):  # fmt: skip
    """Row b's profiles where lambda crosses each kappa (Newton's method bracketed on the grid
    lambda lam_g), then at the motion knots km: Parametrisation.at_knots; scratch m (3,),
    P, Qa."""
    S = xi_g.size
    for k in range(kappa.size + km.size):
        if k < kappa.size:
            kap = kappa[k]
            idx = 0
            for s in range(S):
                if lam_g[b, s] < kap:
                    idx += 1
            idx = min(max(idx, 1), S - 1)
            l0, l1 = lam_g[b, idx - 1], lam_g[b, idx]
            x0, x1 = xi_g[idx - 1], xi_g[idx]
            x = x0 + (kap - l0) / max(l1 - l0, 1e-300) * (x1 - x0)
            for _ in range(4):
                _motion_at(c, total, breaks, C, x, m)
                x = min(max(x - (m[0] - kap) / max(m[1], 1e-300), x0), x1)
            _motion_at(c, total, breaks, C, x, m)
            lm = kap
        else:
            x = km[k - kappa.size]
            _motion_at(c, total, breaks, C, x, m)
            lm = min(max(m[0], 0.0), 1.0)
        xs[b, k], lam[b, k], lam_xi[b, k], lam_xixi[b, k] = x, lm, m[1], m[2]
        _spline_at(cp_plat, lm, P)
        _spline_at(cp_arm, lm, Qa)
        _chain(b, k, m[1], m[2], P, Qa, q, q_xi, q_xixi, curvature)
        q[b, k, 2] = math.atan2(P[3], P[2])


@njit(cache=True, nogil=True)
def _profile_rows(motion, platform, arm, Mp, Ma, A, total, at0, at1, theta0, task, breaks, C,
                  kappa, km, xi_g, grid, knots):  # fmt: skip
    """Every row's profiles on the grid (``grid``) and at the knots (``knots``): the output
    tuples (lam, lam_xi, lam_xixi, q, q_xi, q_xixi, curvature), plus xs first for the knots;
    row b's start heading ``theta0[task[b]]``."""
    lam, lam_xi, lam_xixi, q, q_xi, q_xixi, curv = grid
    xs, klam, klam_xi, klam_xixi, kq, kq_xi, kq_xixi, kcurv = knots
    cp_plat = np.empty((Mp.shape[0], Mp.shape[1], Mp.shape[2] * 2))
    cp_arm = np.empty((Ma.shape[0], Ma.shape[1], Ma.shape[2] * arm.shape[2]))
    P, Qa, m = np.empty(cp_plat.shape[2]), np.empty(cp_arm.shape[2]), np.empty(3)
    for b in range(motion.shape[0]):
        c = motion[b, 1:-1]
        _span_coefficients(Mp, platform[b], cp_plat)
        _span_coefficients(Ma, arm[b], cp_arm)
        _grid_row(b, c, A, total, at0, at1, cp_plat, cp_arm, theta0[task[b]], lam, lam_xi,
                  lam_xixi, q, q_xi, q_xixi, curv, P, Qa, m)  # fmt: skip
        _knot_row(b, c, total, breaks, C, kappa, km, lam, xi_g, cp_plat, cp_arm, xs, klam,
                  klam_xi, klam_xixi, kq, kq_xi, kq_xixi, kcurv, m, P, Qa)  # fmt: skip


@njit(cache=True, nogil=True)
def _point_rows(motion, platform, arm, Mp, Ma, total, breaks, C, xs, lam_in, out):
    """Every row's profiles at its own points xs (B, K), lambda from ``lam_in`` (B, K) where
    not nan: Parametrisation.at_xi; ``out`` the output tuple (lam, ..., curvature)."""
    lam, lam_xi, lam_xixi, q, q_xi, q_xixi, curv = out
    cp_plat = np.empty((Mp.shape[0], Mp.shape[1], Mp.shape[2] * 2))
    cp_arm = np.empty((Ma.shape[0], Ma.shape[1], Ma.shape[2] * arm.shape[2]))
    m = np.empty(3)
    P = np.empty(cp_plat.shape[2])
    Qa = np.empty(cp_arm.shape[2])
    for b in range(motion.shape[0]):
        c = motion[b, 1:-1]
        _span_coefficients(Mp, platform[b], cp_plat)
        _span_coefficients(Ma, arm[b], cp_arm)
        _points_row(b, c, total, breaks, C, xs, lam_in, cp_plat, cp_arm, lam, lam_xi, lam_xixi,
                    q, q_xi, q_xixi, curv, m, P, Qa)  # fmt: skip


@njit(cache=True, nogil=True)
def _spans(platform, arm, Mp, Ma, span_p, span_a):
    """Every row's spans' polynomials of its platform and arm paths (:func:`_span_coefficients`)
    into span_p, span_a (B, J, P, F)."""
    for b in range(platform.shape[0]):
        _span_coefficients(Mp, platform[b], span_p[b])
        _span_coefficients(Ma, arm[b], span_a[b])


@njit(cache=True, nogil=True)
def _point_rows_of(motion, span_p, span_a, idx, total, breaks, C, xs, lam_in, out):
    """:func:`_point_rows` of point rows b each of candidate idx[b] (its motion and spans'
    polynomials, :func:`_spans`), so that candidates of many point rows are prepared once."""
    lam, lam_xi, lam_xixi, q, q_xi, q_xixi, curv = out
    m = np.empty(3)
    P = np.empty(span_p.shape[3])
    Qa = np.empty(span_a.shape[3])
    for b in range(xs.shape[0]):
        r = idx[b]
        _points_row(b, motion[r, 1:-1], total, breaks, C, xs, lam_in, span_p[r], span_a[r], lam,
                    lam_xi, lam_xixi, q, q_xi, q_xixi, curv, m, P, Qa)  # fmt: skip


@Uncounted
def _points_row(b, c, total, breaks, C, xs, lam_in, cp_plat, cp_arm, lam, lam_xi, lam_xixi,
                q, q_xi, q_xixi, curv, m, P, Qa):  # fmt: skip
    """Row b of :func:`_point_rows`."""
    for k in range(xs.shape[1]):
        _motion_at(c, total, breaks, C, xs[b, k], m)
        lm = lam_in[b, k]
        if lm != lm:  # nan: not given
            lm = min(max(m[0], 0.0), 1.0)
        lam[b, k], lam_xi[b, k], lam_xixi[b, k] = lm, m[1], m[2]
        _spline_at(cp_plat, lm, P)
        _spline_at(cp_arm, lm, Qa)
        _chain(b, k, m[1], m[2], P, Qa, q, q_xi, q_xixi, curv)
        q[b, k, 2] = math.atan2(P[3], P[2])


@njit(cache=True, nogil=True)
def _decode_rows(X, m0, m1, p0, p1_, a0, a1, box_lo, box_hi, qa_lo, qa_hi, start, p1, d1,
                 task, goal_q, motion, platform, arm):  # fmt: skip
    """Every row's control points, row b by task ``task[b]``'s boxes, start, p1 and d1."""
    for b in range(X.shape[0]):
        t = task[b]
        _decode_row(X[b], m0, m1, p0, p1_, a0, a1, box_lo[t], box_hi[t], qa_lo, qa_hi,
                    start[t], p1[t], d1[t], goal_q[b], motion[b], platform[b],
                    arm[b])  # fmt: skip


def task_constants(pars: Sequence[Parametrisation]) -> tuple[np.ndarray, ...]:
    """What decoding and sampling read of each task of a family (parametrisations sharing
    their bases and joint ranges): (box_lo, box_hi (K, Np, 2), start (K, 3 + na), p1 (K, 2),
    d1 (K,), start heading (K,))."""
    f = np.ascontiguousarray
    box_lo = f(np.stack([np.reshape(p.box_lo, (-1, 2)) for p in pars]), dtype=float)
    box_hi = f(np.stack([np.reshape(p.box_hi, (-1, 2)) for p in pars]), dtype=float)
    start = f(np.stack([p.start for p in pars]), dtype=float)
    p1 = f(np.stack([np.reshape(p.p1, 2) for p in pars]), dtype=float)
    d1 = np.array([float(p.d1) for p in pars])
    return box_lo, box_hi, start, p1, d1, f(start[:, 2])


#: ``(task (B,), task_constants(...))``: row b of a batch is of task ``task[b]``
Tasks = tuple[np.ndarray, tuple[np.ndarray, ...]]


# ---------------------------------------------------------------------------------------------
# The stage


class CompiledProfiles:
    """Decode and sample a :class:`Parametrisation`'s candidates with the kernels above.

    ``decode(X)`` gives its ``decode(X, trusted=True)``'s :class:`ControlPoints`, ``profiles(cp)``
    its ``sample(cp)`` and ``at_knots(cp, prof)`` (the grid's :class:`Profiles` and the knots'),
    within rounding, in the same memory layout. With ``tasks`` (:data:`Tasks`) the rows are of
    several tasks of a family (:mod:`wmm_gym.rpa.multitask`), each decoded and sampled as its
    own task's evaluator does (the same kernels: the same bits).
    """

    def __init__(self, par: Parametrisation) -> None:
        self.par = par
        L = par.layout
        self._slices = (L.motion.start, L.motion.stop, L.platform.start, L.platform.stop,
                        L.arm.start, L.arm.stop)  # fmt: skip
        f = np.ascontiguousarray
        self._joints = (f(par.qa_lo, dtype=float), f(par.qa_hi, dtype=float))
        self._own = task_constants([par])
        self.xi = np.asarray(par.xi, dtype=float)
        kappa = par.path_knots()
        self.kappa = f(kappa if kappa.size else np.array([0.5]), dtype=float)
        self.km = f(par.motion_knots(), dtype=float)
        breaks, C = motion_pieces(par.motion)
        self._sample_consts = (
            _spline_matrix(par.platform), _spline_matrix(par.arm),
            f(par.motion.matrices(self.xi)), f(par.motion.total, dtype=float),
            self.xi == 0.0, self.xi == 1.0, f(breaks), f(C), self.kappa, self.km, self.xi,
        )  # fmt: skip
        self.knot_count = self.kappa.size + self.km.size

    def _tasks(self, B: int, tasks: Tasks | None) -> Tasks:
        return (np.zeros(B, dtype=np.int64), self._own) if tasks is None else (
            np.ascontiguousarray(tasks[0], dtype=np.int64), tasks[1])  # fmt: skip

    def decode(self, X: np.ndarray, tasks: Tasks | None = None,
               goal: tuple[np.ndarray, ...] | None = None) -> ControlPoints:  # fmt: skip
        """Control points of the trusted candidates X (B, d) (finite, in [-1, 1]); with
        ``tasks``, ``goal`` (goal_q, ee_goal, residual of each row) is the rows' tasks'."""
        par, L = self.par, self.par.layout
        if goal is None:
            goal = par.goal.decode(X[:, L.goal_arm], X[:, L.goal_ee])
        goal_q, ee_goal, residual = goal
        B, na = X.shape[0], par.robot.na
        task, (box_lo, box_hi, start, p1, d1, _) = self._tasks(B, tasks)
        motion = np.empty((B, par.nm + 2))
        platform = np.empty((B, par.np_ + 4, 2))
        arm = np.empty((B, par.na_nodes + 2, na))
        goal_q = np.ascontiguousarray(goal_q, dtype=float)
        _decode_rows(np.ascontiguousarray(X, dtype=float), *self._slices, box_lo, box_hi,
                     *self._joints, start, p1, d1, task, goal_q, motion, platform,
                     arm)  # fmt: skip
        return ControlPoints(motion, platform, arm, goal_q, ee_goal, residual)

    def profiles(self, cp: ControlPoints, tasks: Tasks | None = None) -> tuple[Profiles, Profiles]:
        """(on the grid, at the knots): ``sample(cp)`` and ``at_knots(cp, sample(cp))``."""
        B, S, K = cp.motion.shape[0], self.xi.size, self.knot_count
        nq = 3 + cp.arm.shape[2]
        grid = _outputs(B, S, nq)
        knots = (np.empty((B, K)), *_outputs(B, K, nq))
        task, consts = self._tasks(B, tasks)
        Mp, Ma, A, total, at0, at1, *rest = self._sample_consts
        _profile_rows(cp.motion, cp.platform, cp.arm, Mp, Ma, A, total, at0, at1, consts[5],
                      task, *rest, grid, knots)  # fmt: skip
        return _profiles(self.xi, grid, cp), _profiles(knots[0], knots[1:], cp)

    def at_xi(self, cp: ControlPoints, xs: np.ndarray, lam: np.ndarray | None = None) -> Profiles:
        """``Parametrisation.at_xi(cp, xs, lam)``: the profiles at each row's points xs (B, K)."""
        f = np.ascontiguousarray
        xs = f(xs, dtype=float)
        B, K = xs.shape
        lam_in = np.full((B, K), np.nan) if lam is None else f(lam, dtype=float)
        out = _outputs(B, K, 3 + cp.arm.shape[2])
        Mp, Ma, _, total, _, _, breaks, C = self._sample_consts[:8]
        _point_rows(f(cp.motion), f(cp.platform), f(cp.arm), Mp, Ma, total, breaks, C, xs,
                    lam_in, out)  # fmt: skip
        return _profiles(xs, out, cp)

    def spans(self, platform: np.ndarray, arm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The spans' polynomials of each row's platform and arm paths (control points as in
        :class:`ControlPoints`), for :meth:`at_xi_into` (what :meth:`at_xi` computes per row
        and call)."""
        Mp, Ma = self._sample_consts[:2]
        B, na = platform.shape[0], arm.shape[2]
        span_p = np.empty((B, Mp.shape[0], Mp.shape[1], Mp.shape[2] * 2))
        span_a = np.empty((B, Ma.shape[0], Ma.shape[1], Ma.shape[2] * na))
        _spans(platform, arm, Mp, Ma, span_p, span_a)
        return span_p, span_a

    def at_xi_into(self, motion: np.ndarray, spans: tuple[np.ndarray, np.ndarray],
                   idx: np.ndarray, xs: np.ndarray, lam: np.ndarray,
                   out: tuple[np.ndarray, ...]) -> None:  # fmt: skip
        """:meth:`at_xi` of point rows of the candidates ``idx`` (M,) (rows of ``motion``,
        their motion control points, whose :meth:`spans` are ``spans``) into ``out`` (lam,
        lam_xi, lam_xixi, q, q_xi, q_xixi, curvature), arrays of any one layout: the profiles
        at the points xs (M, K) (C-contiguous, as ``lam`` (M, K), nan where lambda is the
        motion's). The same numbers as :meth:`at_xi` of those candidates."""
        _, _, _, total, _, _, breaks, C = self._sample_consts[:8]
        _point_rows_of(motion, *spans, idx, total, breaks, C, xs, lam, out)

    def __call__(self, X: np.ndarray, tasks: Tasks | None = None,
                 goal: tuple[np.ndarray, ...] | None = None,
                 ) -> tuple[ControlPoints, Profiles, Profiles]:  # fmt: skip
        """(control points, grid profiles, knot profiles) of the trusted candidates X (B, d)
        (of several tasks: ``tasks`` and ``goal`` as :meth:`decode`'s)."""
        cp = self.decode(X, tasks, goal)
        return (cp, *self.profiles(cp, tasks))


def _profiles(xi: np.ndarray, arrays: tuple[np.ndarray, ...], cp: ControlPoints) -> Profiles:
    """Profiles of the kernels' arrays (lam, lam_xi, lam_xixi, q, q_xi, q_xixi, curvature)."""
    lam, lam_xi, lam_xixi, q, q_xi, q_xixi, curvature = arrays
    return Profiles(xi=xi, lam=lam, lam_xi=lam_xi, lam_xixi=lam_xixi, q=q, q_xi=q_xi,
                    q_xixi=q_xixi, curvature=curvature, goal_q=cp.goal_q, residual=cp.residual)


def _outputs(B: int, S: int, nq: int) -> tuple[np.ndarray, ...]:
    """Empty (lam, lam_xi, lam_xixi (B, S), q, q_xi, q_xixi (B, S, nq), curvature (B, S)); the
    configurations coordinate-major in memory, as the numpy path lays them out (its consumers
    read one coordinate's (B, S) block at a time)."""
    q, q_xi, q_xixi = (np.empty((nq, B, S)).transpose(1, 2, 0) for _ in range(3))
    return np.empty((B, S)), np.empty((B, S)), np.empty((B, S)), q, q_xi, q_xixi, np.empty((B, S))
