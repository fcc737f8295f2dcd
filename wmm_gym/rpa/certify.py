"""Certified travel times: every bound holds at every instant of [0, T], not only on the grid.

The evaluator checks the bounds of section 4.1 on its xi grid and at every kink of the time law
(the path knots' crossings and the motion knots). Between those samples a torque, velocity,
acceleration or the stability index may still peak above its bound, and a search finds such
candidates (their reported T is then a little too short). Between samples the per-sample
coefficients (``nu_xi``, ``nu_xixi``, ``D_tau``, ``Q_tau``, ``H0``, ``H2``, ``H4``) are smooth in
xi, so each peak is found by local search:

1. at the current travel time T (u = 1 / T^2) compute every bound's normalised excess on the
   samples (grid, knots and the points located so far), per channel (each joint's velocity,
   acceleration and torque, and the stability index);
2. bracket each near-active discrete local maximum (excess above ``-NEAR``) between its
   neighbouring samples and zoom into it: ``ZOOM_POINTS`` points across the bracket, keep the best
   and its neighbours, ``ZOOM_LEVELS`` times, on the continuous profile
   (:meth:`Parametrisation.at_xi` and :func:`wmm_gym.model.dynamics.coefficients`); the located
   point is within about 5e-6 of the peak in xi (two grid steps of 0.01 shrunk by 8^4);
3. stop when every located excess is at most ``CONVERGED``; else add the located points to the
   checked samples (no weight in the cost integrals) and clip again (section 5.5), which gives the
   smallest admissible T (for min-time; for alpha > 0 the cost's optimum within the new windows),
   and go back to 1 (the peaks move a little with T).

Every step is batched over candidates and brackets (numpy), so certifying a population costs a
few dynamics calls on (brackets, ``ZOOM_POINTS``) arrays per level and round.

A certified T meets every bound at each located peak exactly (up to ``CONVERGED``) and the dense
grid between them up to the located peak's error, far below ``TOLERANCE`` (1e-4 relative) and
``PHI_TOLERANCE`` (1e-5 of the stability index). Candidates whose windows vanish once the peaks
are checked are not certified (``feasible`` False). The E/T bound is an integral over the grid
and is left as the grid gives it.

Where it runs: the searches see the grid's values (certifying every feasible row inside
``Evaluator.evaluate`` would cost more than the evaluation itself, see
``experiments/bench_evaluator.py``); what is reported is certified: ``Evaluator.certify`` and
``Evaluator.trajectory``, the incumbent, ``Result`` and ``History`` of
:class:`optimisers.base.Recorder`, the environments' reward and ``info``, ``solution.json``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields, replace
from typing import TYPE_CHECKING, TypeVar

import numpy as np

from wmm_gym.model import dynamics
from wmm_gym.rpa import clipping
from wmm_gym.rpa.constraints import stability_terms
from wmm_gym.rpa.evaluation import Evaluation
from wmm_gym.rpa.profiles import ControlPoints, Parametrisation, Profiles
from wmm_gym.tasks.problem import Problem

if TYPE_CHECKING:  # the evaluator imports this module
    from _typeshed import DataclassInstance

    from wmm_gym.model.robot import RobotModel

_Batch = TypeVar("_Batch", bound="DataclassInstance")

#: largest normalised excess of a velocity, acceleration or torque bound a certified T allows
TOLERANCE = 1e-4
#: largest violation of the stability index (Phi >= -PHI_TOLERANCE) a certified T allows
PHI_TOLERANCE = 1e-5
#: discrete local maxima with an excess above -NEAR (2 % of the bound) are searched
NEAR = 0.02
#: the located excess at which the rounds stop (the peaks then move less than this with T)
CONVERGED = 1e-8
ZOOM_POINTS = 17  # points per bracket and zoom level
ZOOM_LEVELS = 4  # zoom levels: each keeps 2 / (ZOOM_POINTS - 1) of the bracket
# (17 x 4 locates a peak 4 times closer than 9 x 5 did, in 4 dynamics calls per round rather
# than 5: 8 % less time per step of a p2-family vector env, measured interleaved)
MAX_ROUNDS = 4  # clipping rounds at most

Dynamics = Callable[..., dynamics.DynamicsCoefficients]
"""``coefficients(robot, q, q_xi, q_xixi)``: :func:`wmm_gym.model.dynamics.coefficients` or a
compiled backend's equal (:mod:`wmm_gym.compiled.dynamics`)."""


@dataclass(frozen=True)
class Certificate:
    """Certified travel times of B candidates; every array has shape (B,).

    ``T`` (s) and ``J`` the certified travel time and the cost of eq. (7) there (nan where not
    certified); ``feasible`` certified (the grid said feasible and an admissible T remains with
    every located peak checked, all within tolerance); ``T_grid``, ``J_grid`` what the grid and
    knots alone give; ``excess`` the largest normalised excess at the located peaks at ``T``
    (velocity, acceleration and torque relative to the bound, stability as -Phi; <= 0 up to
    rounding when certified), ``worst`` the channel of that peak (see :meth:`Certifier.excess`);
    ``peaks`` the number of located peaks; ``rounds`` clipping rounds
    used (an int for the batch).
    """

    T: np.ndarray
    J: np.ndarray
    feasible: np.ndarray
    T_grid: np.ndarray
    J_grid: np.ndarray
    excess: np.ndarray
    worst: np.ndarray
    peaks: np.ndarray
    rounds: int


def concatenate(parts: list[Certificate]) -> Certificate:
    """One :class:`Certificate` of the rows of ``parts`` in their order (certificates of
    consecutive parts of one batch); ``rounds`` the most any part used."""
    if len(parts) == 1:
        return parts[0]
    arrays = {f.name: np.concatenate([getattr(p, f.name) for p in parts])
              for f in fields(Certificate) if f.name != "rounds"}  # fmt: skip
    return Certificate(**arrays, rounds=max(p.rounds for p in parts))


def take_rows(batch: _Batch, rows: np.ndarray, shared: tuple[str, ...] = ()) -> _Batch:
    """The candidates ``rows`` (M,) (repeats allowed) of a dataclass of per-candidate arrays
    (:class:`ControlPoints`, :class:`Profiles`); the fields named in ``shared`` (a grid every
    candidate shares, as ``Profiles.xi``) are kept whole."""
    return type(batch)(**{f.name: getattr(batch, f.name) if f.name in shared
                          else getattr(batch, f.name)[rows] for f in fields(batch)})  # fmt: skip


def _cat(*arrays: np.ndarray) -> np.ndarray:
    return np.concatenate(arrays, axis=1)


def _cat_rows(*arrays: np.ndarray) -> np.ndarray:
    """:func:`_cat` of (B, S_k, n) arrays into a C-contiguous (B, sum S_k, n) one."""
    a = arrays[0]
    out = np.empty((a.shape[0], sum(b.shape[1] for b in arrays), a.shape[2]))
    return np.concatenate(arrays, axis=1, out=out)


class Certifier:
    """Certifies candidates of one problem as evaluated (see the module docstring).

    Parameters
    ----------
    problem : the problem as the evaluator evaluates it (after decimation): its robot, limits,
        cost and stability flag.
    parametrisation : the evaluator's :class:`Parametrisation`.
    H_scale : normaliser of the stability excess (the evaluator's,
        :func:`~wmm_gym.rpa.constraints.stability_scale`, so that it reads as -Phi).
    coefficients : the dynamics coefficients it computes with (:data:`Dynamics`: the
        reference's by default, or the evaluator's backend's).
    clipper : the class of its clippers (:class:`~wmm_gym.rpa.clipping.Clipper` by default, or
        the evaluator's backend's).
    at_xi : ``at_xi(cp, xs)``, the profiles at each row's points (the parametrisation's
        :meth:`~wmm_gym.rpa.profiles.Parametrisation.at_xi` by default, or a backend's equal).
    """

    def __init__(
        self,
        problem: Problem,
        parametrisation: Parametrisation,
        H_scale: float,
        coefficients: Dynamics = dynamics.coefficients,
        clipper: type[clipping.Clipper] = clipping.Clipper,
        at_xi: Callable[[ControlPoints, np.ndarray], Profiles] | None = None,
    ):
        self.problem = problem
        self._clipper_class = clipper
        self._at_xi = parametrisation.at_xi if at_xi is None else at_xi
        self.dynamics = coefficients
        self.par = parametrisation
        self.robot = problem.robot
        self.H_scale = float(H_scale)
        self.stability = bool(problem.stability)
        lim = problem.limits
        n = int(np.size(lim.tau_max))
        lo = np.concatenate([np.broadcast_to(np.asarray(b, float), (n,)) for b in
                             (lim.v_min, lim.a_min, lim.tau_min)])  # fmt: skip
        hi = np.concatenate([np.broadcast_to(np.asarray(b, float), (n,)) for b in
                             (lim.v_max, lim.a_max, lim.tau_max)])  # fmt: skip
        ref = np.maximum(np.abs(lo), np.abs(hi))
        self.n = n
        self._lo, self._hi = lo, hi
        self._inv_ref = np.where(np.isfinite(ref) & (ref > 0), 1.0 / np.where(ref > 0, ref, 1), 0)
        tol = np.full(3 * n + self.stability, TOLERANCE)
        if self.stability:
            tol[-1] = PHI_TOLERANCE
        self.tolerance = tol
        self._clippers: dict[int, clipping.Clipper] = {}

    # -- pieces ---------------------------------------------------------------------------------
    def _clipper(self, checks: int) -> clipping.Clipper:
        if checks not in self._clippers:
            p = self.problem
            self._clippers[checks] = self._clipper_class(self.par.xi, p.limits, p.cost,
                                                         checks=checks)
        return self._clippers[checks]

    def _coefficients(self, prof: Profiles) -> dynamics.DynamicsCoefficients:
        return self.dynamics(self.robot, prof.q, prof.q_xi, prof.q_xixi)

    def excess(self, coef: Coefficients, u: np.ndarray) -> np.ndarray:
        """Normalised excess (B, S, C) of every channel at u (B,): velocity, acceleration and
        torque of each joint (over the bound), then stability (-H / H_scale) when it is on;
        <= 0 where met, -inf for a channel without finite bounds."""
        uu = u[:, None, None]
        vals = np.concatenate([coef.nu_xi * np.sqrt(uu), coef.nu_xixi * uu,
                               coef.D_tau * uu + coef.Q_tau], axis=2)  # fmt: skip
        e = self._over(vals, slice(None))
        if self.stability:
            H = self._stability(*stability_terms(coef), u[:, None])
            e = np.concatenate([e, H[..., None]], axis=2)
        return e

    def _over(self, vals: np.ndarray, c: slice | np.ndarray) -> np.ndarray:
        """Normalised excess of the values ``vals`` of the bounded channels ``c`` (an index
        broadcasting against ``vals``); -inf for a channel without finite bounds."""
        with np.errstate(invalid="ignore"):
            e = np.maximum(vals - self._hi[c], self._lo[c] - vals) * self._inv_ref[c]
        return np.where(self._inv_ref[c] > 0, e, -np.inf)

    def _stability(
        self, H0: np.ndarray, H2: np.ndarray, H4: np.ndarray, u: np.ndarray
    ) -> np.ndarray:
        """The stability channel's excess -H / H_scale at u (broadcasting against (M, P)); a
        polygon region's terms (M, P, k) give the largest over the edges."""
        if H0.ndim == 3:
            u = u[..., None]
            return np.asarray((-(H0 + (H2 + H4 * u) * u) / self.H_scale).max(axis=2))
        return np.asarray(-(H0 + (H2 + H4 * u) * u) / self.H_scale)

    def channel_excess(self, coef: Coefficients, u: np.ndarray, channels: np.ndarray) -> np.ndarray:
        """:meth:`excess` (M, P) of one channel per row (``channels`` (M,), ``u`` (M,)): the
        same numbers, only the channels asked for computed."""
        M, P = coef.nu_xi.shape[:2]
        out = np.full((M, P), -np.inf)
        block, j = np.divmod(channels, self.n)
        uu = u[:, None]
        for k in range(3):
            r = np.flatnonzero(block == k)
            if r.size == 0:
                continue
            jr, ur = j[r], uu[r]
            if k == 0:
                v = coef.nu_xi[r, :, jr] * np.sqrt(ur)
            elif k == 1:
                v = coef.nu_xixi[r, :, jr] * ur
            else:
                v = coef.D_tau[r, :, jr] * ur + coef.Q_tau[r, :, jr]
            out[r] = self._over(v, channels[r, None])
        r = np.flatnonzero(block == 3)
        if r.size:
            H0, H2, H4 = stability_terms(coef)
            out[r] = self._stability(H0[r], H2[r], H4[r], uu[r])
        return out

    def _peaks(self, coef: Coefficients, u: np.ndarray, xs: np.ndarray, live: np.ndarray,
               near: float) -> tuple[np.ndarray, ...]:  # fmt: skip
        """:meth:`_brackets` of the rows ``live`` at the samples ``xs`` (B, N) of ``coef``, by
        their :meth:`excess` at ``u`` (B,); the rows as indices into ``live``."""
        return self._brackets(xs[live], self.excess(coef, u)[live], near)

    def _brackets(self, xs: np.ndarray, E: np.ndarray, near: float) -> tuple[np.ndarray, ...]:
        """Near-active discrete local maxima of the excess ``E`` (B, N, C) over the samples at
        ``xs`` (B, N): (rows, lo, hi, channels), each (M,), the brackets between neighbours.
        Samples at ``xs = inf`` are absent (the padding of rows with fewer located points: so
        a row's brackets do not depend on the other rows of the batch)."""
        order = np.argsort(xs, axis=1, kind="stable")
        xs = np.take_along_axis(xs, order, axis=1)
        E = np.where(np.isinf(xs)[..., None], -np.inf, np.take_along_axis(E, order[..., None], 1))
        pad = np.full((E.shape[0], 1, E.shape[2]), -np.inf)
        left, right = _cat(pad, E[:, :-1]), _cat(E[:, 1:], pad)
        peak = (E >= left) & (E > right) & (E > -near)
        b, i, c = np.nonzero(peak)
        last = xs.shape[1] - 1
        lo = xs[b, np.maximum(i - 1, 0)]
        hi = np.minimum(xs[b, np.minimum(i + 1, last)], 1.0)
        return b, lo, hi, c

    def _zoom(
        self,
        cp: ControlPoints,
        u: np.ndarray,
        rows: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
        channels: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Located peaks (xi (M,), excess (M,)) of each bracket, on the continuous profile."""
        if rows.size == 0:
            return np.zeros(0), np.zeros(0)
        sub = take_rows(cp, rows)
        m = np.arange(rows.size)
        t = np.linspace(0.0, 1.0, ZOOM_POINTS)
        for _ in range(ZOOM_LEVELS):
            pts = lo[:, None] + (hi - lo)[:, None] * t
            coef = self._coefficients(self._at_xi(sub, pts))
            e = self.channel_excess(coef, u[rows], channels)  # (M, ZOOM_POINTS)
            j = np.argmax(e, axis=1)
            best_x, best_e = pts[m, j], e[m, j]
            lo = pts[m, np.maximum(j - 1, 0)]
            hi = pts[m, np.minimum(j + 1, ZOOM_POINTS - 1)]
        return best_x, best_e

    # -- the rounds -----------------------------------------------------------------------------
    def __call__(self, X: np.ndarray) -> Certificate:
        """Certify candidates ``X`` (B, d) in [-1, 1] (or one (d,)); see :class:`Certificate`."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        cp = self.par.decode(X)
        return self.controls(cp, self.par.sample(cp))

    def controls(
        self,
        cp: ControlPoints,
        prof: Profiles,
        knots: Profiles | None = None,
        base: Coefficients | None = None,
    ) -> Certificate:
        """Certify candidates given by their control points ``cp`` and their profiles ``prof``
        on the default grid (what :meth:`__call__` decodes and samples). Nothing here depends
        on the task but through ``cp`` and ``prof``, so candidates of several tasks of one
        family are certified in one batch (:mod:`wmm_gym.rpa.multitask`). ``knots``
        (``par.at_knots(cp, prof)``) and ``base`` (the dynamics coefficients of the grid then
        the knots, :func:`base_coefficients`) when the caller has them already."""
        par = self.par
        if knots is None:
            knots = par.at_knots(cp, prof)
        B, S = prof.q.shape[0], prof.xi.size
        if base is None:
            base = base_coefficients(self.robot, prof, knots, self.dynamics)
        base_xs = _cat(np.broadcast_to(prof.xi, (B, S)), knots.xi)
        T, J, ok = self._times(base)
        T_grid, J_grid = T.copy(), J.copy()
        ok = ok.copy()
        pts = np.zeros((B, 0))
        coef: Coefficients = base  # the grid's, the knots' and the located points' samples
        excess = np.full(B, -np.inf)
        over = np.zeros(B, dtype=bool)
        worst = np.zeros(B, dtype=int)
        peaks = np.zeros(B, dtype=int)
        rounds = 0
        for rnd in range(MAX_ROUNDS + 1):
            live = np.flatnonzero(ok)
            if live.size == 0:
                break
            u = np.where(ok, 1.0 / np.where(ok, T, 1.0) ** 2, 1.0)
            xs = _cat(base_xs, np.where(pts > 0, pts, np.inf))  # 0: padding (_scatter)
            b, lo, hi, c = self._peaks(coef, u, xs, live, NEAR if rnd == 0 else 1e-3)
            rows = live[b]
            xstar, estar = self._zoom(cp, u, rows, lo, hi, c)
            excess[:], over[:] = -np.inf, False
            np.maximum.at(excess, rows, estar)
            hit = estar >= excess[rows]
            worst[rows[hit]] = c[hit]
            over[rows[estar > self.tolerance[c]]] = True
            if rnd == MAX_ROUNDS or not np.any(estar > CONVERGED):
                break
            # rows stop one by one (so a row's T does not depend on the batch)
            unsettled = np.zeros(B, dtype=bool)  # the rows with a peak still moving
            unsettled[rows[estar > CONVERGED]] = True
            moving = unsettled[rows]
            pts = _cat(pts, _scatter(rows[moving], xstar[moving], B))
            peaks = np.count_nonzero(pts > 0, axis=1)
            coef = _join(base, _padded(self._coefficients(self._at_xi(cp, pts)), pts > 0, base))
            T, J, admissible = self._times(coef)
            rounds += 1
            ok &= admissible
        ok &= ~over
        return Certificate(
            T=np.where(ok, T, np.nan), J=np.where(ok, J, np.nan), feasible=ok,
            T_grid=T_grid, J_grid=J_grid, excess=excess, worst=worst, peaks=peaks, rounds=rounds,
        )  # fmt: skip

    def _times(self, coef: Coefficients) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(T, J, feasible) of the clipping of the samples ``coef`` (what the rounds read)."""
        clip = self._clip(coef)
        return clip.T, clip.J, clip.feasible

    def _clip(self, coef: Coefficients) -> clipping.ClipResult:
        checks = coef.D_tau.shape[1] - self.par.xi.size
        H = stability_terms(coef) if self.stability else None
        return self._clipper(checks)(
            coef.nu_xi, coef.nu_xixi, coef.D_tau, coef.Q_tau, H, H_scale=self.H_scale
        )


def base_coefficients(
    robot: RobotModel,
    prof: Profiles,
    knots: Profiles,
    coefficients: Dynamics = dynamics.coefficients,
) -> dynamics.DynamicsCoefficients:
    """The dynamics coefficients of the grid samples then the knots (what the evaluation
    clips), by ``coefficients`` (the reference's, or a compiled backend's). The samples are
    joined in the layout the function reads: coordinate-major as the profiles come (the
    reference reads one coordinate's samples at a time), or C-contiguous for a function
    marked ``reads_rows`` (a compiled kernel reading each sample's coordinates)."""
    cat = _cat_rows if getattr(coefficients, "reads_rows", False) else _cat
    return coefficients(
        robot, cat(prof.q, knots.q), cat(prof.q_xi, knots.q_xi), cat(prof.q_xixi, knots.q_xixi)
    )


def coefficient_rows(coef: Coefficients, rows: np.ndarray) -> _Joined:
    """Rows ``rows`` of dynamics coefficients (what clipping and the excess read)."""
    return _Joined(**{k: getattr(coef, k)[rows] for k in _fields(coef)})


def _scatter(rows: np.ndarray, values: np.ndarray, B: int) -> np.ndarray:
    """(B, R) array holding each row's ``values`` (R the most any row has), padded with 0 (the
    start, already a grid sample)."""
    counts = np.bincount(rows, minlength=B)
    out = np.zeros((B, int(counts.max(initial=0))))
    order = np.argsort(rows, kind="stable")
    r = rows[order]
    rank = np.arange(r.size) - np.searchsorted(r, r)
    out[r, rank] = values[order]
    return out


def _padded(extra: Coefficients, real: np.ndarray, base: Coefficients) -> _Joined:
    """``extra``'s coefficients (B, R, ...) where ``real`` (B, R), elsewhere (the padding of
    rows with fewer located points) exact copies of each row's first grid sample: a repeated
    sample changes no window, so a row's T does not depend on the other rows of the batch."""
    out: dict[str, np.ndarray] = {}
    for k in _fields(extra):
        e, b0 = getattr(extra, k), getattr(base, k)[:, :1]
        mask = real.reshape(real.shape + (1,) * (e.ndim - 2))
        out[k] = np.where(mask, e, b0)
    return _Joined(**out)


_COEFFICIENTS = ("nu_xi", "nu_xixi", "D_tau", "Q_tau", "H0", "H2", "H4", "G0", "G2")


def _fields(coef: Coefficients) -> tuple[str, ...]:
    """The fields of ``coef`` that clipping and excess read (G0, G2 of a polygon region)."""
    return tuple(k for k in _COEFFICIENTS if getattr(coef, k, None) is not None)


def _join(a: Coefficients, b: Coefficients) -> _Joined:
    """The coefficients of two sample sets side by side (only what clipping and excess read)."""
    return _Joined(**{k: _cat(getattr(a, k), getattr(b, k)) for k in _fields(a)})


@dataclass(frozen=True)
class _Joined:
    nu_xi: np.ndarray
    nu_xixi: np.ndarray
    D_tau: np.ndarray
    Q_tau: np.ndarray
    H0: np.ndarray
    H2: np.ndarray
    H4: np.ndarray
    G0: np.ndarray | None = None
    G2: np.ndarray | None = None


Coefficients = dynamics.DynamicsCoefficients | _Joined
"""Dynamics coefficients as computed, or rows of them joined (what clipping and excess read)."""


#: the kind of bound of each channel block, in :meth:`Certifier.excess` order
CHANNEL_KINDS = ("velocity", "acceleration", "torque", "stability")


def certified(
    certifier: Certifier,
    X: np.ndarray,
    ev: Evaluation,
    infeasible_cost: float,
    certify: Callable[[np.ndarray], Certificate] | None = None,
) -> Evaluation:
    """The evaluation ``ev`` of ``X`` (B, d) with ``T``, ``J`` and ``cost`` of its feasible rows
    replaced by the certified ones; rows the certification refutes (a peak between samples that
    no travel time can meet) become infeasible, cost ``infeasible_cost`` plus their excess, and
    the kind of their worst peak is named in ``violations``. Margins stay those of the grid.
    ``certify(rows)`` (default ``certifier(X[rows])``) gives the :class:`Certificate` of the
    rows ``rows`` (the multi-task evaluator's hook)."""
    rows = np.flatnonzero(ev.feasible)
    if rows.size == 0:
        return ev
    c = certifier(X[rows]) if certify is None else certify(rows)
    T, J, cost, feasible = ev.T.copy(), ev.J.copy(), ev.cost.copy(), ev.feasible.copy()
    T[rows], J[rows], feasible[rows] = c.T, c.J, c.feasible
    bad = ~c.feasible
    cost[rows] = np.where(bad, infeasible_cost + np.maximum(c.excess, 1e-9), c.J)
    violations = {k: v.copy() for k, v in ev.violations.items()}
    for r, w, e in zip(rows[bad], c.worst[bad], c.excess[bad], strict=True):
        kind = CHANNEL_KINDS[min(int(w) // certifier.n, 3)]
        violations[kind][r] = max(float(e), 1e-9)
    return replace(ev, cost=cost, T=T, J=J, feasible=feasible, violations=violations)
