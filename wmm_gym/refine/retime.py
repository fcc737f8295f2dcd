"""Time-optimal re-timing of a fixed geometric path (TOPP-RA; Pham and Pham 2018).

The RPA candidate fixes a geometric path q(s), s = lambda in [0, 1] (the argument of the platform
and arm splines, eqs. (6a), (11)); its motion profile lambda(xi) and travel time T are one
particular timing of it. Here the timing s(t) is chosen afresh, rest to rest, as fast as the
bounds allow. With the path velocity sd = ds/dt, x = sd^2 and u = sdd, every bound is linear in
(u, x) at each s:

- torque, eq. (3): ``tau = a(s) u + b(s) x + c(s)``, with ``a = D_tau(q, 0, q_s)`` (the inertial
  part of the accelerations q_s sdd), ``b = D_tau(q, q_s, q_ss)`` (q_ss sd^2 and every velocity
  product, quadratic in sd) and ``c = Q_tau`` (gravity), all from
  :func:`wmm_gym.model.dynamics.coefficients` (its D parts are linear in the second argument's
  derivative and quadratic in the first's);
- actuated accelerations: ``nu_dd = nu_s u + nu_ss x`` from
  :func:`wmm_gym.model.dynamics.actuated_rates`;
- actuated velocities: ``nu = nu_s sd``, a bound on x alone;
- zero-moment point (when ``problem.stability``): the ZMP inside a regular polygon of ``zmp_sides``
  sides inscribed in the stable ellipse, each side multiplied by the normal force F_z (linear in
  (u, x) like the torques) so that it reads ``n . (-N_y / a, N_x / b) <= cos(pi / K) F_z``, plus
  ``F_z >= 0``; the polygon is inside the ellipse, so Phi >= 0 follows. A polygon stability
  region gives its own edges (``h_i F_z + n_x N_y - n_y N_x >= 0``, h_i shrunk alike).

The reachability analysis (backward controllable sets, then a greedy forward pass) is toppra's, with
the constraints handed to it as one canonical linear constraint ``a u + b x + c = v, F v <= g`` in
the "interpolation" discretisation: stage i's (u_i, x_i) must satisfy the bounds at s_i and at
s_{i+1} (with x_{i+1} = x_i + 2 ds u_i), so that the motion, which holds sdd = u_i constant on
[s_i, s_{i+1}], meets them at both ends of every interval and, to second order in ds, inside.
The re-timed motion is then known exactly at any time (:meth:`Retiming.motion`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wmm_gym.model import dynamics
from wmm_gym.refine.types import Motion
from wmm_gym.rpa.profiles import assemble
from wmm_gym.tasks.problem import Problem

#: sides of the polygon inscribed in the stable ellipse (the ZMP condition)
ZMP_SIDES = 16


@dataclass(frozen=True)
class PathSamples:
    """The geometric path at K values of its parameter: ``s`` (K,), ``q, q_s, q_ss`` (K, 3 + na)."""

    s: np.ndarray
    q: np.ndarray
    q_s: np.ndarray
    q_ss: np.ndarray


class GeometricPath:
    """The path q(lambda) of one RPA candidate, evaluable at any lambda in [0, 1].

    Parameters
    ----------
    parametrisation : :class:`wmm_gym.rpa.profiles.Parametrisation` of the problem as evaluated
        (``Evaluator.parametrisation``).
    x : (d,) the candidate.

    The heading is the tangent's direction, made continuous along a fine reference grid that
    starts at the start heading (as :meth:`Parametrisation.sample` does along xi).
    """

    def __init__(self, parametrisation, x: np.ndarray):
        self.parametrisation = parametrisation
        self.cp = parametrisation.decode(np.asarray(x, dtype=float))
        self.x = np.asarray(x, dtype=float)
        ref = np.linspace(0.0, 1.0, 4001)
        P = parametrisation.platform.derivatives(self.cp.platform, ref[None])
        th = np.unwrap(np.arctan2(P[1, 1], P[1, 0])[0])
        self._ref_s, self._ref_theta = ref, th + parametrisation.start[2] - th[0]

    def __call__(self, s: np.ndarray) -> PathSamples:
        s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
        par = self.parametrisation
        lam = s[None]
        P = par.platform.derivatives(self.cp.platform, lam)
        theta = np.arctan2(P[1, 1], P[1, 0])
        ref = np.interp(s, self._ref_s, self._ref_theta)[None]
        theta = theta + 2 * np.pi * np.round((ref - theta) / (2 * np.pi))
        one = np.ones_like(lam)
        prof = assemble(par.arm, self.cp, s, lam, one, np.zeros_like(lam), P, theta)
        return PathSamples(s=s, q=prof.q[0], q_s=prof.q_xi[0], q_ss=prof.q_xixi[0])

    @property
    def goal_q(self) -> np.ndarray:
        """(3 + na,) the candidate's final configuration."""
        return self.cp.goal_q[0]


@dataclass(frozen=True)
class PathConstraints:
    """Canonical linear constraints ``a u + b x + c = v``, ``F v <= g``, ``xbound`` on x = sd^2.

    ``a, b, c`` (K, m); ``F`` (k, m), ``g`` (k,) the same at every s; ``xbound`` (K, 2);
    ``rows`` (k,) a name per row of F (e.g. ``"tau_max[2]"``, ``"zmp[5]"``).
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    F: np.ndarray
    g: np.ndarray
    xbound: np.ndarray
    rows: tuple[str, ...]

    def slack(self, u: np.ndarray, x: np.ndarray, at: slice | np.ndarray = slice(None)):
        """(K', k) ``g - F v`` at the grid points ``at`` for given (u, x) there (>= 0: met)."""
        v = self.a[at] * u[:, None] + self.b[at] * x[:, None] + self.c[at]
        return self.g - v @ self.F.T


def _bound_rows(lo, hi, offset, m, name, scale):
    """Rows of F, g for ``lo <= v[offset + j] <= hi`` (finite bounds only), scaled by ``scale``
    (a float or one per joint)."""
    F, g, rows = [], [], []
    scale = np.broadcast_to(np.asarray(scale, dtype=float), (len(hi),))
    for j in range(len(hi)):
        for sign, bound, tag in ((1.0, hi[j], "max"), (-1.0, lo[j], "min")):
            if np.isfinite(bound):
                r = np.zeros(m)
                r[offset + j] = sign
                F.append(r)
                g.append(sign * bound * scale[j])
                rows.append(f"{name}_{tag}[{j}]")
    return F, g, rows


def path_constraints(
    problem: Problem,
    path: PathSamples,
    *,
    zmp_sides: int = ZMP_SIDES,
    shrink: float = 0.0,
    tau_scale: np.ndarray | None = None,
) -> PathConstraints:
    """The bounds of ``problem`` on the path samples, in TOPP's canonical form (see the module).

    ``shrink`` in [0, 1): every torque, velocity and acceleration bound is multiplied by
    ``1 - shrink`` and the ZMP polygon shrunk alike (a safety margin for the verification).
    ``tau_scale`` (2 + na,) in (0, 1]: the torque bounds further multiplied per joint (the
    pipeline lowers the weighted joints' torques for effort costs and E/T bounds).
    """
    robot, lim = problem.robot, problem.limits
    q, q1, q2 = (a[None] for a in (path.q, path.q_s, path.q_ss))
    zero = np.zeros_like(q1)
    A = dynamics.coefficients(robot, q, zero, q1)  # inertial part of q_s sdd
    Bc = dynamics.coefficients(robot, q, q1, q2)  # q_ss sd^2 and the velocity products
    nu_s, nu_ss = dynamics.actuated_rates(robot, q, q1, q2)
    nu_s, nu_ss = nu_s[0], nu_ss[0]
    n, K = robot.ntau, path.s.size
    parts_a = [A.D_tau[0], nu_s]
    parts_b = [Bc.D_tau[0], nu_ss]
    parts_c = [Bc.Q_tau[0], np.zeros((K, n))]
    if problem.stability:
        # v tail: (F_z, N_x, N_y) in P's axes, the moment about the MSP
        parts_a.append(np.c_[A.D_F[0][:, 2], A.D_N[0][:, :2]])
        parts_b.append(np.c_[Bc.D_F[0][:, 2], Bc.D_N[0][:, :2]])
        parts_c.append(np.c_[Bc.Q_F[0][:, 2], Bc.Q_N[0][:, :2]])
    a, b, c = (np.concatenate(p, axis=1) for p in (parts_a, parts_b, parts_c))
    m = a.shape[1]
    keep = 1.0 - shrink
    tau_keep = keep * (1.0 if tau_scale is None else np.asarray(tau_scale, dtype=float))
    F, g, rows = _bound_rows(lim.tau_min, lim.tau_max, 0, m, "tau", tau_keep)
    for part in (_bound_rows(lim.a_min, lim.a_max, n, m, "acc", keep),):
        F += part[0]
        g += part[1]
        rows += part[2]
    edges = dynamics.polygon_edges(robot) if problem.stability else None
    if edges is not None:  # a polygon region: h_i Fz + n_x Ny - n_y Nx >= 0, h_i shrunk
        for k, (nx, ny, h) in enumerate(zip(edges.nx, edges.ny, edges.h, strict=True)):
            r = np.zeros(m)
            r[2 * n : 2 * n + 3] = [-h * keep, ny, -nx]
            F.append(r)
            g.append(0.0)
            rows.append(f"zmp[{k}]")
    elif problem.stability:
        za, zb = robot.zmp_a, robot.zmp_b
        half = np.pi / zmp_sides
        for k in range(zmp_sides):
            phi = (2 * k + 1) * half
            r = np.zeros(m)
            r[2 * n : 2 * n + 3] = [-np.cos(half) * keep, np.sin(phi) / zb, -np.cos(phi) / za]
            F.append(r)
            g.append(0.0)
            rows.append(f"zmp[{k}]")
        r = np.zeros(m)
        r[2 * n] = -1.0
        F.append(r)
        g.append(0.0)
        rows.append("Fz")
    # velocities: nu = nu_s sd within [v_min, v_max] bounds x = sd^2 from above
    xhi = np.full(K, np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for j in range(n):
            bound = np.where(nu_s[:, j] > 0, lim.v_max[j], lim.v_min[j]) * keep
            cap = np.where(np.abs(nu_s[:, j]) > 1e-12, (bound / nu_s[:, j]) ** 2, np.inf)
            cap = np.where(bound * nu_s[:, j] < 0, 0.0, cap)  # wrong-signed bound: no motion
            xhi = np.minimum(xhi, np.where(np.isfinite(bound), cap, np.inf))
    xbound = np.c_[np.zeros(K), np.minimum(xhi, 1e8)]
    return PathConstraints(a, b, c, np.array(F), np.array(g), xbound, tuple(rows))


@dataclass(frozen=True)
class Retiming:
    """A time-optimal timing s(t) of a path: ``s`` (K,) grid, ``x`` (K,) = sd^2 there,
    ``u`` (K - 1,) the constant sdd on each interval, ``t`` (K,) the times s is reached,
    ``T`` the travel time (s), ``constraints`` the :class:`PathConstraints` it meets,
    ``path`` the :class:`GeometricPath`."""

    s: np.ndarray
    x: np.ndarray
    u: np.ndarray
    t: np.ndarray
    T: float
    constraints: PathConstraints
    path: GeometricPath

    def state(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(s, sd, sdd) at ``times`` (M,): exact (sdd constant on each interval)."""
        times = np.clip(np.asarray(times, dtype=float), 0.0, self.T)
        i = np.clip(np.searchsorted(self.t, times, side="right") - 1, 0, self.u.size - 1)
        tau = times - self.t[i]
        sd0 = np.sqrt(np.maximum(self.x[i], 0.0))
        sdd = self.u[i]
        sd = np.maximum(sd0 + sdd * tau, 0.0)
        s = np.minimum(self.s[i] + sd0 * tau + 0.5 * sdd * tau**2, self.s[i + 1])
        return s, sd, sdd

    def motion(self, samples: int | np.ndarray = 1000) -> Motion:
        """The re-timed motion at ``samples`` uniform times (or at the given times)."""
        times = np.linspace(0.0, self.T, samples) if np.ndim(samples) == 0 else samples
        s, sd, sdd = self.state(times)
        return motion_of_path(self.path, self.path.parametrisation.robot, times, s, sd, sdd)


def motion_of_path(path, robot, times, s, sd, sdd) -> Motion:
    """The :class:`Motion` of path q(s) under the timing (s, sd, sdd) at ``times``."""
    p = path(s)
    qd = p.q_s * sd[:, None]
    qdd = p.q_s * sdd[:, None] + p.q_ss * (sd * sd)[:, None]
    coef = dynamics.coefficients(robot, p.q[None], qd[None], qdd[None])
    tau = coef.D_tau[0] + coef.Q_tau[0]
    times = np.asarray(times, dtype=float)
    return Motion(t=times, q=p.q, qd=qd, qdd=qdd, tau=tau, T=float(times[-1]))


class RetimingError(RuntimeError):
    """The path admits no rest-to-rest timing under the bounds (or toppra failed on it)."""


def solve_topp(con: PathConstraints, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(x (K,), u (K - 1,)) of the time-optimal rest-to-rest timing by toppra's reachability."""
    import toppra
    from toppra.constraint import DiscretizationType, LinearConstraint
    from toppra.constraint.linear_constraint import canlinear_colloc_to_interpolate

    class _Canonical(LinearConstraint):
        def __init__(self):
            super().__init__()
            self.identical = True
            self.discretization_type = DiscretizationType.Interpolation

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            # returns (a, b, c, F, g, ubound, xbound), the order toppra expects
            return canlinear_colloc_to_interpolate(
                con.a, con.b, con.c, con.F, con.g, None, con.xbound, gridpoints, identical=True
            )

    toppra.setup_logging("CRITICAL")
    dummy = toppra.SplineInterpolator(s, np.c_[s, s])
    algo = toppra.algorithm.TOPPRA([_Canonical()], dummy, gridpoints=s, solver_wrapper="seidel")
    sdd, sd, _ = algo.compute_parameterization(0.0, 0.0)
    if sd is None or not np.all(np.isfinite(sd)):
        raise RetimingError("toppra found no rest-to-rest timing of the path under the bounds")
    x = np.asarray(sd, dtype=float) ** 2
    x[0] = x[-1] = 0.0
    u = np.diff(x) / (2.0 * np.diff(s))  # consistent with x exactly
    return x, u


def retime(
    problem: Problem,
    path: GeometricPath,
    *,
    grid: int | np.ndarray = 1000,
    zmp_sides: int = ZMP_SIDES,
    shrink: float = 0.0,
    tau_scale: np.ndarray | None = None,
) -> Retiming:
    """Time-optimal rest-to-rest timing of ``path`` under ``problem``'s bounds.

    Parameters
    ----------
    problem : the problem as evaluated (``Evaluator.problem``): robot, limits, stability.
    path : the geometric path (:class:`GeometricPath`).
    grid : K, points of the uniform grid on s in [0, 1], or the grid itself (increasing values
        of [0, 1]); the ends and the paths' knots are added.
    zmp_sides, shrink, tau_scale : see :func:`path_constraints`.

    Raises
    ------
    RetimingError : no timing found.
    """
    if np.ndim(grid) == 0 and grid < 3:
        raise ValueError(f"grid is {grid}; expected at least 3 points")
    # the paths' knots are grid points: the torques have kinks there (the highest derivative
    # of the splines jumps), which a grid point between them would miss
    knots = path.parametrisation.path_knots()
    base = np.linspace(0.0, 1.0, int(grid)) if np.ndim(grid) == 0 else np.asarray(grid, float)
    s = np.union1d(np.clip(base, 0.0, 1.0), np.r_[0.0, knots, 1.0])
    s = s[np.r_[True, np.diff(s) > 1e-9]]
    con = path_constraints(
        problem, path(s), zmp_sides=zmp_sides, shrink=shrink, tau_scale=tau_scale
    )
    x, u = solve_topp(con, s)
    sd = np.sqrt(x)
    denom = sd[:-1] + sd[1:]
    if np.any(denom <= 0):
        raise RetimingError("the timing stops inside the path (zero speed between the ends)")
    t = np.r_[0.0, np.cumsum(2.0 * np.diff(s) / denom)]
    return Retiming(s=s, x=x, u=u, t=t, T=float(t[-1]), constraints=con, path=path)
