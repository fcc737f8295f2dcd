"""The clipping process (section 5.5): admissible travel times and the optimal one per candidate.

Under uniform time scaling q(t) = Q(t / T) every bound of section 4.1 becomes a condition on the
travel time T alone. With ``u = 1 / T^2`` (and ``s = 1 / T = sqrt(u)``) each time-scaling kind
of the registry (:data:`wmm_gym.rpa.constraints.TIME_SCALING`: velocity eq. (18a), acceleration
eq. (18b), torque eqs. (14), (18c), stability eqs. (20), (21), E/T) admits one interval of u per
candidate, or for stability a union of k windows (:mod:`wmm_gym.rpa.windows`). The clipper
iterates over the registry: it intersects the kinds' intervals in u (``u > 0``; ``u -> 0`` is
``T -> inf``), then with the stability windows; the windows are exact up to floating point
(closed, isolated admissible points included).

The cost J(T) of eq. (7) is a polynomial in u times T (:mod:`wmm_gym.rpa.cost`); its exact
minimum over the admissible windows gives T* and J(T*). Minimum time (alpha = 0) reduces to the
smallest admissible T.

Infeasible candidates (no admissible T) are graded (:mod:`wmm_gym.rpa.grading`): the least over
u of the largest normalised excess of all kinds, and of each kind alone. The margins (minus the
excess: negative when violated) are reported at the optimal T of feasible rows and at the
least-violating T (``T_eval``) of infeasible ones.

Contract: :class:`Clipper` checks ``limits``, ``cost`` and the grid once, when it is built;
calling it trusts its arrays (shapes (B, S, n) and (B, S), finite floats: the evaluator's
dynamics coefficients). The module-level functions (:func:`clip`, :func:`cost_polynomial`,
:func:`j_of_T`) are boundaries: they check their arrays (ValueError on bad shapes or NaN).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from wmm_gym.rpa.constraints import KINDS, TIME_SCALING, Bounds, Coefficients
from wmm_gym.rpa.cost import CostPolynomial, j_of_u, optimum
from wmm_gym.rpa.grading import LeastExcess, breakpoints
from wmm_gym.rpa.windows import T_windows, clean, compact, interval_T
from wmm_gym.tasks.problem import Cost, Limits

__all__ = [
    "KINDS",
    "BoundReport",
    "ClipResult",
    "Clipper",
    "clip",
    "cost_coefficients",
    "cost_polynomial",
    "j_of_T",
]


@dataclass(frozen=True)
class BoundReport:
    """What one kind of bound says about a batch of candidates.

    Attributes
    ----------
    windows : (B, K, 2) travel-time windows (s) admitted by this kind alone, sorted, nan-padded,
        an upper end may be inf; K = 1 for every kind but stability. All-nan rows: none.
    violation : (B,) >= 0, least over T of this kind's largest normalised excess; 0 when this kind
        alone admits some T.
    margin : (B,) least normalised slack of this kind's bounds at ``ClipResult.T_eval``
        (negative when violated, inf when the kind is off or has no finite bound).
    """

    windows: np.ndarray
    violation: np.ndarray
    margin: np.ndarray

    @property
    def T_lower(self) -> np.ndarray:
        """(B,) smallest travel time this kind admits (s), nan when none."""
        return self.windows[:, 0, 0]

    @property
    def T_upper(self) -> np.ndarray:
        """(B,) largest travel time this kind admits (s, may be inf), nan when none."""
        hi = self.windows[:, :, 1]
        out = np.full(hi.shape[0], np.nan)
        ok = ~np.all(np.isnan(hi), axis=1)
        out[ok] = np.nanmax(hi[ok], axis=1)
        return out


@dataclass(frozen=True)
class ClipResult:
    """Outcome of the clipping process for a batch of B candidates.

    Attributes
    ----------
    T : (B,) optimal travel time (s), nan where the admissible set is empty.
    J : (B,) cost eq. (7) at T (s), nan where the admissible set is empty.
    feasible : (B,) bool, the admissible set is not empty.
    windows : (B, K, 2) admissible travel-time windows (s), sorted, nan-padded (K >= 1), closed
        (an upper end may be inf, meaning T -> inf).
    violation : (B,) >= 0, 0 exactly where feasible; else the least over T of the largest
        normalised excess of all bounds (see :mod:`wmm_gym.rpa.grading`).
    T_eval : (B,) travel time at which the margins are given: T where feasible, the least-violating
        T elsewhere (inf when that is the limit T -> inf).
    reports : {kind: :class:`BoundReport`} per time-scaling kind, in the registry's order; each
        is also an attribute (``result.torque``).
    """

    T: np.ndarray
    J: np.ndarray
    feasible: np.ndarray
    windows: np.ndarray
    violation: np.ndarray
    T_eval: np.ndarray
    reports: dict[str, BoundReport]

    def __getattr__(self, name: str) -> BoundReport:
        reports = self.__dict__.get("reports")
        if reports is not None and name in reports:
            return reports[name]
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def bound(self, kind: str) -> BoundReport:
        """The :class:`BoundReport` of ``kind`` (one of :data:`KINDS`)."""
        if kind not in self.reports:
            raise ValueError(f"unknown bound kind {kind!r}; expected one of {KINDS}")
        return self.reports[kind]

    @property
    def violations(self) -> dict[str, np.ndarray]:
        """{kind: (B,) violation} for every kind of :data:`KINDS`."""
        return {k: r.violation for k, r in self.reports.items()}

    @property
    def margins(self) -> dict[str, np.ndarray]:
        """{kind: (B,) margin at T_eval} for every kind of :data:`KINDS`."""
        return {k: r.margin for k, r in self.reports.items()}


# ---------------------------------------------------------------------------------------------
# Validation (the boundaries: Clipper's construction and the module-level functions)


def _vector(name: str, value, n: int) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},) (one per actuated joint), got {a.shape}")
    if np.isnan(a).any():
        raise ValueError(f"{name} contains NaN: {a}")
    return a


def _bound_pair(name: str, lo, hi, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Checked (lo, hi, ref) of one kind: ref = max(|lo|, |hi|) over finite ends, else 1."""
    lo = _vector(f"limits.{name}_min", lo, n)
    hi = _vector(f"limits.{name}_max", hi, n)
    bad = lo > hi
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(
            f"limits.{name}_min[{i}] = {lo[i]} exceeds limits.{name}_max[{i}] = {hi[i]}"
        )
    mag = np.maximum(
        np.where(np.isfinite(lo), np.abs(lo), 0.0), np.where(np.isfinite(hi), np.abs(hi), 0.0)
    )
    ref = np.where(mag > 0.0, mag, 1.0)
    return lo, hi, ref


def _grid(xi) -> np.ndarray:
    xi = np.asarray(xi, dtype=float)
    if xi.ndim != 1 or xi.size < 2:
        raise ValueError(f"xi must have shape (S,) with S >= 2, got {xi.shape}")
    if not np.isfinite(xi).all():
        raise ValueError("xi contains NaN or inf; expected a finite grid on [0, 1]")
    if np.any(np.diff(xi) <= 0.0):
        raise ValueError("xi must be strictly increasing")
    if abs(xi[0]) > 1e-9 or abs(xi[-1] - 1.0) > 1e-9:
        raise ValueError(f"xi must run from 0 to 1, got [{xi[0]}, {xi[-1]}]")
    return xi


def _trapezoid_weights(xi: np.ndarray) -> np.ndarray:
    """(S,) weights of the trapezoid rule on the grid xi."""
    d = np.diff(xi)
    w = np.zeros(xi.size)
    w[:-1] += 0.5 * d
    w[1:] += 0.5 * d
    return w


def _batch(name: str, value, shape: tuple[int, ...], what: str) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {what} = {shape}, got {a.shape}")
    if not np.isfinite(a.sum()):  # one fast pass; the exact test only when it fails
        bad = ~np.isfinite(a)
        if bad.any():
            idx = tuple(int(i) for i in np.argwhere(bad)[0])
            raise ValueError(
                f"{name} contains NaN or inf at index {idx}; expected finite values of shape "
                f"{what} = {shape}"
            )
    return a


def _check_arrays(S: int, n: int, nu_xi, nu_xixi, D_tau, Q_tau, H=None, H_scale=None):
    """The arrays of a :class:`Clipper` call as checked floats (ValueError naming the array,
    its expected shape and the first bad index otherwise); H_scale as given (checked)."""
    D_tau = np.asarray(D_tau, dtype=float)
    if D_tau.ndim != 3 or D_tau.shape[1:] != (S, n):
        raise ValueError(
            f"D_tau must have shape (B, S, n) = (B, {S}, {n}) (S from xi, n from limits), "
            f"got {D_tau.shape}"
        )
    shape, what = D_tau.shape, "(B, S, n)"
    D_tau = _batch("D_tau", D_tau, shape, what)
    Q_tau = _batch("Q_tau", Q_tau, shape, what)
    nu_xi = _batch("nu_xi", nu_xi, shape, what)
    nu_xixi = _batch("nu_xixi", nu_xixi, shape, what)
    if H is not None:
        if len(H) != 3:
            raise ValueError(f"H must be (H0, H2, H4) or None, got {len(H)} arrays")
        names = ("H0", "H2", "H4")
        hshape = np.shape(H[0])
        if len(hshape) == 3 and hshape[:2] == shape[:2]:  # a polygon region: (B, S, k)
            what, hshape = "(B, S, k)", tuple(hshape)
        else:
            what, hshape = "(B, S)", shape[:2]
        H = tuple(_batch(k, h, hshape, what) for k, h in zip(names, H, strict=True))
        if H_scale is not None:
            hs = _stability_scale(H, H_scale)
            if not (np.isfinite(hs).all() and np.all(hs > 0.0)):
                raise ValueError("H_scale must be finite and > 0")
    return nu_xi, nu_xixi, D_tau, Q_tau, H, H_scale


def _stability_scale(H, H_scale) -> np.ndarray:
    """(B, S) (or (B, S, k) for a polygon region) normaliser of the stability excess: H_scale
    (scalar, (B,) or (B, S)) broadcast, or by default each candidate's largest |H0| (1 where
    H0 = 0)."""
    shape = H[0].shape
    if H_scale is None:
        m = np.abs(H[0]).reshape(shape[0], -1).max(axis=1)
        m = m.reshape((-1,) + (1,) * (len(shape) - 1))
        return np.broadcast_to(np.where(m > 0.0, m, 1.0), shape)
    hs = np.asarray(H_scale, dtype=float)
    if hs.ndim >= 1:
        hs = hs.reshape(hs.shape + (1,) * (len(shape) - hs.ndim))
    try:
        return np.broadcast_to(hs, shape)
    except ValueError:
        raise ValueError(
            f"H_scale must be a scalar, (B,) or (B, S) = {shape}, got {np.shape(H_scale)}"
        ) from None


def _cost_model(limits_bounds: Bounds, wx: np.ndarray, cost: Cost) -> CostPolynomial:
    """The checked :class:`CostPolynomial` of ``cost`` (ValueError on a bad cost)."""
    b, n = limits_bounds, limits_bounds.t_lo.size
    alpha, beta = float(cost.alpha), float(cost.beta)
    for name, val in (("cost.alpha", alpha), ("cost.beta", beta)):
        if not 0.0 <= val <= 1.0:
            raise ValueError(f"{name} must lie in [0, 1], got {val}")
    w = np.asarray(cost.w, dtype=float)
    w = _vector("cost.w", np.zeros(n) if w.size == 0 else w, n)
    if np.any(w < 0.0) or not np.isfinite(w).all():
        raise ValueError(f"cost.w must be finite and >= 0, got {w}")
    need_E = (alpha > 0.0 and beta < 1.0) or b.et_max is not None
    need_P = alpha > 0.0 and beta > 0.0
    t_mag = np.maximum(np.abs(b.t_lo), np.abs(b.t_hi))  # tau_max_i of eq. (7)
    v_mag = np.maximum(np.abs(b.v_lo), np.abs(b.v_hi))  # qdot_max_i of eq. (7)
    checks = (
        (need_E or need_P, t_mag, "torque", "effort E", "tau", b.t_lo, b.t_hi),
        (need_P, v_mag, "velocity", "power P", "v", b.v_lo, b.v_hi),
    )
    for needed, mag, bound, term, sym, lo, hi in checks:
        bad = (w > 0.0) & ~(np.isfinite(mag) & (mag > 0.0))
        if needed and bad.any():
            i = int(np.argmax(bad))
            raise ValueError(
                f"cost.w[{i}] = {w[i]} > 0 (alpha = {alpha}, beta = {beta}) needs a finite "
                f"nonzero {bound} bound for the normalised {term} (eq. 7), got {sym}_min = "
                f"{lo[i]}, {sym}_max = {hi[i]}"
            )
    return CostPolynomial(wx, alpha, beta, w, t_mag, v_mag, b.et_max)


def _et_max(cost: Cost) -> float | None:
    if cost.et_max is None:
        return None
    et_max = float(cost.et_max)
    if not (np.isfinite(et_max) and et_max > 0.0):
        raise ValueError(f"cost.et_max must be a finite number > 0 or None, got {et_max}")
    return et_max


# ---------------------------------------------------------------------------------------------
# The clipper


class Clipper:
    """The clipping process for one problem's limits and cost on a fixed xi grid.

    Checks ``xi``, ``limits`` and ``cost`` once (ValueError on bad input) and precomputes the
    quadrature weights and the normalisations; calling it clips a batch (see :meth:`__call__`).

    Parameters
    ----------
    xi : (S,) strictly increasing grid from 0 to 1 (integrals over xi use the trapezoid rule).
    limits : :class:`Limits`; its v/a/tau bounds fix n = 2 + na.
    cost : :class:`Cost`; ``w`` of shape (n,) (or empty: all zero).
    checks : number of extra check-only samples that follow the grid's S in every array of a
        call (so arrays have S + checks samples): every bound holds there too, but they carry no
        weight in the integrals (the evaluator puts the paths' knots there, where torques have
        kinks).
    """

    def __init__(self, xi, limits: Limits, cost: Cost, checks: int = 0):
        self.xi = _grid(xi)
        if isinstance(checks, bool) or not isinstance(checks, (int, np.integer)) or checks < 0:
            raise ValueError(f"checks must be an integer >= 0, got {checks!r}")
        self.checks = int(checks)
        self.S = self.xi.size + self.checks
        self.wx = np.concatenate([_trapezoid_weights(self.xi), np.zeros(self.checks)])
        if np.ndim(limits.tau_max) != 1 or np.size(limits.tau_max) < 1:
            raise ValueError(f"limits.tau_max must have shape (n,), got {np.shape(limits.tau_max)}")
        self.n = n = int(np.size(limits.tau_max))
        v = _bound_pair("v", limits.v_min, limits.v_max, n)
        a = _bound_pair("a", limits.a_min, limits.a_max, n)
        t = _bound_pair("tau", limits.tau_min, limits.tau_max, n)
        self.bounds = Bounds(*v, *a, *t, et_max=_et_max(cost), S=self.S)
        self.cost = _cost_model(self.bounds, self.wx, cost)

    # -- cost ----------------------------------------------------------------------------------

    def effort_coefficients(self, D_tau: np.ndarray, Q_tau: np.ndarray) -> np.ndarray:
        """(B, 3) [e0, e2, e4] with E / T = e0 + e2 u + e4 u^2 (see :class:`CostPolynomial`)."""
        return self.cost.effort(D_tau, Q_tau)

    def power_coefficients(self, nu_xi, D_tau, Q_tau) -> np.ndarray:
        """(B, 3) [p2, p4, p6] with P / T = p2 u + p4 u^2 + p6 u^3."""
        return self.cost.power(nu_xi, D_tau, Q_tau)

    def polynomial(self, nu_xi, D_tau, Q_tau, E=None) -> np.ndarray:
        """(B, 4) [A0, A2, A4, A6] with J(T) = T (A0 + A2 u + A4 u^2 + A6 u^3), u = 1 / T^2."""
        return self.cost(nu_xi, D_tau, Q_tau, E=E)

    # -- clipping ------------------------------------------------------------------------------

    def coefficients(self, nu_xi, nu_xixi, D_tau, Q_tau, H=None, H_scale=None) -> Coefficients:
        """The batch's :class:`Coefficients` (arrays as for :meth:`__call__`, trusted), for the
        kinds of :data:`wmm_gym.rpa.constraints.TIME_SCALING`. Arrays of another number of
        samples than the clipper's S are accepted (e.g. a finer grid): the bounds are tiled to
        it, and E/T (an integral on the clipper's grid) is then left out."""
        B, S = D_tau.shape[:2]
        D2, Q2 = D_tau.reshape(B, -1), Q_tau.reshape(B, -1)
        E = self.cost.effort(D2, Q2) if self.cost.need_E and S == self.S else None
        bounds = self.bounds.resampled(S)
        if E is None and bounds.et_max is not None:
            bounds = replace(bounds, et_max=None)
        hs = None if H is None else _stability_scale(H, H_scale)
        return Coefficients(bounds, nu_xi, nu_xixi, D2, Q2, E, H, hs)

    def __call__(self, nu_xi, nu_xixi, D_tau, Q_tau, H=None, *, H_scale=None) -> ClipResult:
        """Clip a batch of B candidates. The arrays are trusted (see the module docstring).

        Parameters
        ----------
        nu_xi, nu_xixi : (B, S, n) xi-derivatives of the actuated joint positions (rad), so that
            velocities are nu_xi / T and accelerations nu_xixi / T^2.
        D_tau, Q_tau : (B, S, n) torque coefficients (N m), tau = D_tau / T^2 + Q_tau, eq. (14).
        H : (H0, H2, H4), each (B, S), stability H0 + H2 / T^2 + H4 / T^4 >= 0, eq. (20); for
            a polygon region (G0, G2, 0), each (B, S, k), one term per sample and edge
            (:func:`wmm_gym.rpa.constraints.stability_terms`); None when stability is off.
        H_scale : scalar, (B,) or (B, S) > 0, normaliser of the stability excess and margin
            (e.g. a^2 b^2 Q_Fz^2, so that they read as Phi:
            :func:`wmm_gym.rpa.constraints.stability_scale`); default the candidate's max |H0|.

        Returns
        -------
        ClipResult
        """
        c = self.coefficients(nu_xi, nu_xixi, D_tau, Q_tau, H, H_scale)
        raw, own, sets, win_u = self._windows(c)
        feasible = ~np.all(np.isnan(win_u[..., 0]), axis=1)
        A = self.cost(c.nu_xi, c.D2, c.Q2, E=c.E)
        u_opt, J = optimum(win_u, A, cubic=self.cost.need_P)
        violation, total, u_eval = self._grade(c, raw, own, sets, feasible, u_opt)
        margins = {k.name: k.margin(c, u_eval) for k in TIME_SCALING}
        with np.errstate(divide="ignore"):
            T_eval = 1.0 / np.sqrt(u_eval)
            T = np.where(feasible, 1.0 / np.sqrt(u_opt), np.nan)
        win_T = {k: T_windows(v) if k in sets else interval_T(*v) for k, v in own.items()}
        reports = {k: BoundReport(win_T[k], violation[k], margins[k]) for k in KINDS}
        return ClipResult(
            T=T,
            J=np.where(feasible, J, np.nan),
            feasible=feasible,
            windows=T_windows(win_u),
            violation=total,
            T_eval=T_eval,
            reports=reports,
        )

    def _windows(self, c: Coefficients):
        """The kinds' admissible u: (raw {single kind: (lo, hi)} (B,) as the kind gives it, own
        {kind: cleaned (lo, hi) or windows (B, K, 2)}, sets {windowed kind: its per-sample sets,
        None when off}, the common windows (B, K, 2))."""
        B = c.D2.shape[0]
        raw = {k.name: k.interval(c) for k in TIME_SCALING if k.single}
        own: dict = {k: clean(*v) for k, v in raw.items()}  # u intervals, nan where empty
        uL = np.maximum.reduce([v[0] for v in own.values()])
        uU = np.minimum.reduce([v[1] for v in own.values()])
        uL, uU = clean(uL, uU)
        win_u = np.stack([uL, uU], axis=-1)[:, None, :]
        sets = {}
        for kind in TIME_SCALING:
            if kind.single:
                continue
            if kind.enabled(c):  # eq. (21): per sample at most two admissible intervals of u
                own[kind.name], sets[kind.name] = kind.windows(c)
                lo = np.maximum(own[kind.name][..., 0], win_u[..., 0])
                hi = np.minimum(own[kind.name][..., 1], win_u[..., 1])
                win_u = compact(lo, hi, (lo <= hi) & (hi > 0.0))
            else:
                own[kind.name] = np.stack([np.zeros(B), np.full(B, np.inf)], -1)[:, None, :]
                sets[kind.name] = None
        return raw, own, sets, win_u

    def _grade(self, c: Coefficients, raw, own, sets, feasible, u_opt):
        """({kind: (B,) violation}, (B,) total violation, (B,) u of the margins)."""
        B = feasible.shape[0]
        alone = {
            k: ~np.isnan(v[0]) if k in raw else ~np.all(np.isnan(v[..., 0]), axis=1)
            for k, v in own.items()
        }
        violation = {k: np.zeros(B) for k in KINDS}
        total = np.zeros(B)
        u_eval = u_opt.copy()
        bad = np.nonzero(~feasible)[0]
        if bad.size:
            stab_u, st_sets = own["stability"], sets["stability"]
            search = LeastExcess(c, TIME_SCALING, bad, *breakpoints(raw, stab_u, st_sets, bad))
            v_b, u_b, per_kind = search(alone)
            total[bad] = np.where(v_b > 0.0, v_b, np.finfo(float).tiny)  # 0 only if feasible
            u_eval[bad] = u_b
            for k, (rows, val) in per_kind.items():
                violation[k][rows] = val
        return violation, total, u_eval


# ---------------------------------------------------------------------------------------------
# Public functions


def clip(
    xi, nu_xi, nu_xixi, D_tau, Q_tau, limits: Limits, cost: Cost, H=None, *, H_scale=None
) -> ClipResult:
    """Clip a batch of candidates: admissible T windows, optimal T and J (section 5.5).

    Shorthand for ``Clipper(xi, limits, cost)(nu_xi, nu_xixi, D_tau, Q_tau, H, H_scale=...)``;
    see :class:`Clipper` and :meth:`Clipper.__call__` for the shapes. Checks its arrays
    (ValueError naming the array, its expected shape or its first NaN/inf index).
    """
    c = Clipper(xi, limits, cost)
    nu_xi, nu_xixi, D_tau, Q_tau, H, H_scale = _check_arrays(
        c.S, c.n, nu_xi, nu_xixi, D_tau, Q_tau, H, H_scale
    )
    return c(nu_xi, nu_xixi, D_tau, Q_tau, H, H_scale=H_scale)


def cost_coefficients(xi, D_tau, Q_tau, cost: Cost, limits: Limits):
    """Coefficients (C0, C2, C4), each (B,), of eq. (15): J = T (C0 + C2 / T^2 + C4 / T^4).

    Valid for beta = 0 only (ValueError otherwise; see :func:`cost_polynomial`). D_tau, Q_tau
    (B, S, n) as for :func:`clip`; normalisation by max(|tau_min|, |tau_max|) per joint.
    """
    if float(cost.beta) != 0.0:
        raise ValueError(
            f"eq. (15) holds for cost.beta = 0, got {cost.beta}; use cost_polynomial for beta > 0"
        )
    A = cost_polynomial(xi, np.zeros_like(np.asarray(D_tau, float)), D_tau, Q_tau, cost, limits)
    return A[:, 0], A[:, 1], A[:, 2]


def cost_polynomial(xi, nu_xi, D_tau, Q_tau, cost: Cost, limits: Limits) -> np.ndarray:
    """(B, 4) [A0, A2, A4, A6] with J(T) = A0 T + A2 / T + A4 / T^3 + A6 / T^5, eq. (7)."""
    c = Clipper(xi, limits, cost)
    D_tau = np.asarray(D_tau, dtype=float)
    shape = D_tau.shape
    if D_tau.ndim != 3 or shape[1:] != (c.S, c.n):
        raise ValueError(f"D_tau must have shape (B, S, n) = (B, {c.S}, {c.n}), got {shape}")
    D_tau = _batch("D_tau", D_tau, shape, "(B, S, n)")
    Q_tau = _batch("Q_tau", Q_tau, shape, "(B, S, n)")
    nu_xi = _batch("nu_xi", nu_xi, shape, "(B, S, n)")
    return c.polynomial(nu_xi, D_tau, Q_tau)


def j_of_T(T, xi, nu_xi, D_tau, Q_tau, cost: Cost, limits: Limits) -> np.ndarray:
    """Cost J, eq. (7), at travel times T ((B,) or (B, m), s) of the B candidates; same shape."""
    A = cost_polynomial(xi, nu_xi, D_tau, Q_tau, cost, limits)
    T = np.asarray(T, dtype=float)
    if T.ndim not in (1, 2) or T.shape[0] != A.shape[0]:
        raise ValueError(f"T must have shape (B,) or (B, m) with B = {A.shape[0]}, got {T.shape}")
    if np.any(T < 0.0):
        raise ValueError(f"travel times T must be >= 0 s (nan allowed), got min {np.nanmin(T)}")
    with np.errstate(divide="ignore"):
        u = 1.0 / (T * T)
    return j_of_u(u, A)
