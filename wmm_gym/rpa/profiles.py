"""Trajectory profiles from a point of the search box (paper sections 5.1-5.3).

``x in [-1, 1]^d  ->  control points  ->  Q(xi) = P(lambda(xi))`` sampled on the xi grid, with the
xi-derivatives the dynamics need. One :class:`Parametrisation` per problem and corridor; its
knots are fixed, so every spline is evaluated from precomputed piecewise-polynomial matrices,
vectorised over candidates and samples.

Models (choices of this project, where the paper leaves room):

- Motion profile lambda(xi), eqs. (10a)-(10c). The paper fits a clamped cubic spline through
  Nm + 2 nodes; a spline through free nodes is monotone only under constraints on the nodes. Here
  monotonicity holds by construction: the speed lambda' is proportional to a clamped B-spline
  s(xi) of degree min(3, Nm + 1) with Nm + 2 uniform coefficients ``(0, c_1 .. c_Nm, 0)``,
  ``c_j = exp(MOTION_LOG_RANGE * x_j) > 0``, and ``lambda = S(xi) / S(1)`` with S the
  antiderivative of s. Then lambda(0) = 0, lambda(1) = 1, lambda'(0) = lambda'(1) = 0,
  lambda' > 0 on ]0, 1[ for every x, and lambda'' = s' / S(1) is continuous.
  x = 0 gives the symmetric bell-shaped speed of equal coefficients.
- Platform path, eqs. (6a), (11): a clamped B-spline of order ``discretisation.platform_order``
  (default 5, so that the heading's second derivative and the torques are continuous) with
  uniform knots and Np + 4 control points ``P_0 = start, P_1 = P_0 + d0 u_s, P_{n-1} = G - d1 u_g,
  P_n = G`` (u_s, u_g the start and goal heading directions, G the goal position), so the tangent
  leaves along the start heading and arrives along the goal heading. ``d0``, ``d1`` are the
  corridor length times the first and last interior Greville abscissae (l / 3 with l the length
  over Np + 1 for order 4): with the nodes at the Greville fractions of a straight line (the
  corridor's node centres), this is the B-spline's linear precision, i.e. a straight path with
  uniform parametrisation. Each interior node searches a box: the square of half-width
  ``discretisation.corridor_half_width`` about its corridor centre intersected with the floor,
  mapped linearly from x (so encode is the exact inverse). The heading is the tangent's
  direction, so the nonholonomic constraint (11) holds by construction; the platform always
  drives forwards (reversing is not modelled).
- Arm path: per joint a clamped uniform B-spline of order min(order, Na + 2) with Na + 2 control
  points, the end ones at the start and goal arm configurations, the Na free ones mapped linearly
  from x to [qa_min, qa_max] (the problem's limits, the robot's joint bounds where those are
  infinite).
- MPP tasks (section 5.3): extra variables for the final arm configuration (joint ranges) and for
  the free end-effector components that move the platform: x in [0, W], y in [0, H], yaw in
  [-pi, pi]. The final platform pose follows from eq. (13); free z, pitch or roll need no variable
  (only their residual is zeroed); fixed ones are met by moving the final arm configuration onto
  them (:func:`~wmm_gym.model.kinematics.reach_target`, a few Gauss-Newton steps from the
  decoded one), since a random search over a spatial arm would not drive that residual to zero
  by itself; what remains (a target out of reach from there) is the Reach check's.

Layout of x (see :class:`Layout`): ``[motion (Nm) | platform (Np, 2) node-major, x then y |
arm (Na, na) node-major | goal_arm (na), MPP only | goal_ee (free ones among x, y, yaw), MPP
only]``. Values of x outside [-1, 1] are clipped to the box; NaN or inf raise ValueError.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import BSpline

from wmm_gym.rpa.candidates import candidates
from wmm_gym.rpa.goal import GoalMap, NominalGoal
from wmm_gym.rpa.splines import UniformBSpline, clamped_uniform_knots, platform_greville
from wmm_gym.tasks.problem import Discretisation, Problem

#: motion coefficients are exp(MOTION_LOG_RANGE * x): their ratio spans exp(2 * 2) ~ 55
MOTION_LOG_RANGE = 2.0


class MotionBasis:
    """The motion profile's linear maps (eqs. (10a)-(10c)): coefficients -> lambda and derivatives.

    lambda' is proportional to a clamped uniform B-spline s with coefficients (0, c_1..c_Nm, 0)
    of degree min(``degree``, Nm + 1); lambda = S / S(1) with S the antiderivative of s.
    The default degree 2 keeps lambda'' (so accelerations and torques) continuous while coming
    close to bang-bang: the least max |lambda''| with Nm = 3 is 4.15 (degree 2) against 4.50
    (degree 3) and the bang-bang 4.0 (degree 1, torque jumps).
    """

    def __init__(self, nm: int, degree: int = 2):
        if nm < 1:
            raise ValueError(f"discretisation.nm is {nm}; expected at least 1 free motion node")
        if degree < 1:
            raise ValueError(f"discretisation.motion_degree is {degree}; expected at least 1")
        self.nm = nm
        self.degree = min(degree, nm + 1)
        self.knots = clamped_uniform_knots(nm + 2, self.degree + 1)
        self._s = BSpline(self.knots, np.eye(nm + 2), self.degree)
        self._S = self._s.antiderivative()
        self._ds = self._s.derivative()
        self.total = self._S(1.0)[1:-1]  # (nm,) integral of each interior basis

    def matrices(self, xi: np.ndarray) -> np.ndarray:
        """(3, nm, S): rows map the interior coefficients to S, s, s' at ``xi``."""
        return np.stack([self._S(xi).T, self._s(xi).T, self._ds(xi).T])[:, 1:-1]


@dataclass(frozen=True)
class Layout:
    """Slices of x, one per block of variables (empty slices for absent blocks).

    ``motion`` (Nm) motion coefficients; ``platform`` (Np * 2) interior platform nodes, node-major
    (x then y); ``arm`` (Na * na) free arm nodes, node-major; ``goal_arm`` (na) final arm
    configuration (MPP); ``goal_ee`` free end-effector components among (x, y, yaw), in that
    order (MPP).
    """

    motion: slice
    platform: slice
    arm: slice
    goal_arm: slice
    goal_ee: slice


@dataclass(frozen=True)
class ControlPoints:
    """Control points of B candidates.

    ``motion`` (B, Nm + 2) coefficients of lambda' (up to a factor; ends zero);
    ``platform`` (B, Np + 4, 2) platform path control points (m);
    ``arm`` (B, Na + 2, na) arm path control points (rad);
    ``goal_q`` (B, 3 + na) final configuration (x, y, theta, qa...);
    ``ee_goal`` (B, 6) end-effector target (x, y, z, yaw, pitch, roll) in W (for a GPP task the
    end-effector state of the goal configuration);
    ``residual`` (B, 3) what eq. (13) cannot reach: (z, pitch, roll) of the target minus those of
    the arm at ``goal_q`` on the fixed components (zero for GPP tasks and free components).
    """

    motion: np.ndarray
    platform: np.ndarray
    arm: np.ndarray
    goal_q: np.ndarray
    ee_goal: np.ndarray
    residual: np.ndarray


@dataclass(frozen=True)
class Profiles:
    """Sampled trajectory profiles Q(xi) = P(lambda(xi)) of B candidates on S samples.

    ``xi`` (S,); ``lam, lam_xi, lam_xixi`` (B, S) the motion profile and its xi-derivatives;
    ``q, q_xi, q_xixi`` (B, S, 3 + na) configurations (x, y, theta, qa...) and their
    xi-derivatives, ``q_xi = P_l lambda'``, ``q_xixi = P_ll lambda'^2 + P_l lambda''``
    (m, rad per unit xi); the heading is continuous (unwrapped) with ``q[:, 0, 2]`` exactly the
    start heading; ``curvature`` (B, S) signed curvature of the platform path (1/m, positive
    turning left); ``goal_q`` (B, 3 + na) the final configuration (``q[:, -1]`` equals it, the
    heading modulo 2 pi, when the grid ends at xi = 1); ``residual`` (B, 3) as in
    :class:`ControlPoints`.
    """

    xi: np.ndarray
    lam: np.ndarray
    lam_xi: np.ndarray
    lam_xixi: np.ndarray
    q: np.ndarray
    q_xi: np.ndarray
    q_xixi: np.ndarray
    curvature: np.ndarray
    goal_q: np.ndarray
    residual: np.ndarray


def mpp_free_variables(problem: Problem) -> tuple[int, ...]:
    """Indices (into the 6 end-effector components) of the MPP goal variables, in x order
    (:attr:`Problem.free_goal_components`)."""
    return problem.free_goal_components


def check_discretisation(disc: Discretisation) -> None:
    """ValueError naming the field unless the discretisation can build a parametrisation."""
    if disc.platform_order < 3:
        raise ValueError(
            f"discretisation.platform_order is {disc.platform_order}; expected >= 3 (C1 heading)"
        )
    if disc.order < 2:
        raise ValueError(f"discretisation.order is {disc.order}; expected >= 2")
    if disc.arm_nodes < 0 or disc.platform_nodes < 0:
        raise ValueError(
            f"discretisation np_={disc.platform_nodes}, na={disc.arm_nodes}; expected >= 0 nodes"
        )
    if not disc.corridor_half_width > 0:
        raise ValueError(
            f"discretisation.corridor_half_width is {disc.corridor_half_width}; expected > 0"
        )
    if disc.samples < 2:
        raise ValueError(f"discretisation.samples is {disc.samples}; expected >= 2")


def build_layout(
    nm: int, np_: int, na_nodes: int, na: int, is_mpp: bool, n_free: int
) -> tuple[Layout, int]:
    """The :class:`Layout` of x and its length d: motion (nm), platform (2 np_), arm
    (na na_nodes), then for MPP tasks goal_arm (na) and goal_ee (n_free)."""
    sizes = [nm, 2 * np_, na * na_nodes]
    sizes += [na, n_free] if is_mpp else [0, 0]
    ends = np.cumsum([0] + sizes)
    layout = Layout(*(slice(int(a), int(b)) for a, b in zip(ends[:-1], ends[1:], strict=True)))
    return layout, int(ends[-1])


def assemble(
    arm: UniformBSpline, cp: ControlPoints, xi: np.ndarray, lam: np.ndarray, lam_xi: np.ndarray,
    lam_xixi: np.ndarray, P: np.ndarray, theta: np.ndarray
) -> Profiles:
    """Profiles from lambda and its xi-derivatives (B, S), the platform path P (4, 2, B, S) and
    its heading there, and the arm path (basis ``arm``, control points ``cp.arm``): the chain
    rule of eq. (9) and the path's curvature."""
    B, S, na = lam.shape[0], lam.shape[1], cp.arm.shape[2]
    (x, y), (xl, yl), (xll, yll), (xlll, ylll) = P
    n2 = np.maximum(xl * xl + yl * yl, 1e-300)
    cross = xl * yll - yl * xll
    th_l = cross / n2
    # d/dlambda of (x' y'' - y' x'') / |P'|^2; the x'' y'' terms cancel
    th_ll = ((xl * ylll - yl * xlll) - 2.0 * th_l * (xl * xll + yl * yll)) / n2
    curvature = th_l / np.sqrt(n2)

    Qa = arm.derivatives(cp.arm, lam)  # (3, na, B, S)

    l1, l1sq, l2 = lam_xi, lam_xi * lam_xi, lam_xixi
    q = np.empty((3 + na, B, S))  # filled coordinate-major, returned as (B, S, 3 + na) views
    q_xi = np.empty_like(q)
    q_xixi = np.empty_like(q)
    q[0], q[1], q[2] = x, y, theta
    q[3:] = Qa[0]
    # chain rule: q_xi = P_l lambda', q_xixi = P_ll lambda'^2 + P_l lambda''
    np.multiply(xl, l1, out=q_xi[0])
    np.multiply(yl, l1, out=q_xi[1])
    np.multiply(th_l, l1, out=q_xi[2])
    np.multiply(Qa[1], l1, out=q_xi[3:])
    q_xixi[0] = xll * l1sq + xl * l2
    q_xixi[1] = yll * l1sq + yl * l2
    q_xixi[2] = th_ll * l1sq + th_l * l2
    q_xixi[3:] = Qa[2] * l1sq + Qa[1] * l2
    q, q_xi, q_xixi = (np.moveaxis(a, 0, -1) for a in (q, q_xi, q_xixi))
    return Profiles(
        xi=xi,
        lam=lam,
        lam_xi=lam_xi,
        lam_xixi=lam_xixi,
        q=q,
        q_xi=q_xi,
        q_xixi=q_xixi,
        curvature=curvature,
        goal_q=cp.goal_q,
        residual=cp.residual,
    )


class Parametrisation:
    """The map x in [-1, 1]^d <-> control points -> sampled profiles of one problem.

    Parameters
    ----------
    problem : the problem (robot, start, goal, floor, limits, discretisation).
    centres : (Np, 2) corridor centres of the interior platform nodes, inside the floor
        (:func:`wmm_gym.rpa.corridor.parametrisation` places them on the roadmap's route). Np is
        ``len(centres)``; Na is ``discretisation.arm_nodes``.
    nominal : the task's nominal end (:class:`~wmm_gym.rpa.goal.NominalGoal`, worked out once
        by the corridor), which fixes the platform path's end, d0, d1 and the encoding of a
        goal.

    Attributes
    ----------
    dim : d, the length of x. ``layout`` : :class:`Layout`. ``np_, na_nodes, nm`` : node counts.
    ``nominal`` : the :class:`~wmm_gym.rpa.goal.NominalGoal`; ``nominal_goal_q`` (3 + na,) and
    ``nominal_ee`` (6,) its configuration and end-effector state.
    ``box_lo, box_hi`` : (Np, 2) the boxes of the platform nodes (m).
    ``qa_lo, qa_hi`` : (na,) the joint ranges of the arm nodes (rad).
    ``d0, d1`` : distances of P_1 and P_{n-1} from the start and goal positions (m).
    """

    def __init__(
        self,
        problem: Problem,
        centres: np.ndarray,
        nominal: NominalGoal,
    ):
        check_discretisation(problem.discretisation)
        self.problem = problem
        self.robot = problem.robot
        self.nq = problem.robot.nq
        self.start = np.asarray(problem.start, dtype=float)
        self.qa_lo, self.qa_hi = problem.arm_range
        if np.any(self.qa_hi <= self.qa_lo):
            raise ValueError(
                f"arm joint ranges qa_min={self.qa_lo.tolist()}, qa_max={self.qa_hi.tolist()}; "
                "expected qa_min < qa_max"
            )
        self._init_goal(nominal)
        self._init_corridor(centres)
        self._init_bases()
        self.layout, self.dim = build_layout(
            self.nm, self.np_, self.na_nodes, self.robot.na, self.is_mpp, len(self.free_vars)
        )

    def _init_goal(self, nominal: NominalGoal) -> None:
        """The final configuration's map (:class:`~wmm_gym.rpa.goal.GoalMap`) and its nominal
        values."""
        self.goal = GoalMap(self.problem, nominal)
        self.is_mpp, self.free_vars = self.goal.is_mpp, self.goal.free_vars
        self.nominal = nominal
        self.nominal_goal_q, self.nominal_ee = nominal.q, nominal.ee
        if self.nominal_goal_q.shape != (self.nq,) or self.start.shape != (self.nq,):
            raise ValueError(
                f"start has shape {self.start.shape}, goal {self.nominal_goal_q.shape}; "
                f"expected ({self.nq},) for robot {self.robot.name}"
            )

    def _init_corridor(self, centres: np.ndarray) -> None:
        """The platform nodes' boxes about their corridor centres, and d0, d1 (eq. (6a))."""
        problem, disc = self.problem, self.problem.discretisation
        centres = np.asarray(centres, dtype=float).reshape(-1, 2)
        W, H = problem.floor
        if not np.all(np.isfinite(centres)) or np.any(centres < 0) or np.any(centres > [W, H]):
            raise ValueError(
                f"corridor centres {centres.tolist()}; expected finite points inside the floor "
                f"[0, {W}] x [0, {H}]"
            )
        self.centres = centres
        self.np_ = len(centres)
        hw = disc.corridor_half_width
        self.box_lo = np.maximum(centres - hw, 0.0)
        self.box_hi = np.minimum(centres + hw, [W, H])
        if np.any(self.box_hi <= self.box_lo):
            raise ValueError(
                f"a corridor box is empty: centres {centres.tolist()} on the floor edge"
            )
        pts = np.vstack([self.start[:2], centres, self.nominal_goal_q[:2]])
        length = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
        g = platform_greville(self.np_, disc.platform_order)
        self.d0 = max(length * g[1], 1e-3)
        self.d1 = max(length * (1.0 - g[-2]), 1e-3)

    def _init_bases(self) -> None:
        """The motion, platform and arm spline bases and the default xi grid."""
        disc = self.problem.discretisation
        self.nm = disc.nm
        self.na_nodes = disc.arm_nodes
        self.motion = MotionBasis(disc.nm, disc.motion_degree)
        self.platform = UniformBSpline(
            self.np_ + 4, min(disc.platform_order, self.np_ + 4), n_der=3
        )
        self.arm = UniformBSpline(self.na_nodes + 2, min(disc.order, self.na_nodes + 2), n_der=2)
        self.xi = np.linspace(0.0, 1.0, disc.samples)
        self._grid = self._motion_grid(self.xi)

    # -- x <-> control points ---------------------------------------------------------------
    def decode(self, X: np.ndarray, *, trusted: bool = False) -> ControlPoints:
        """Control points of the candidates ``X`` (B, d) (or (d,), as B = 1), clipped to the box.

        ``trusted``: X is already a finite (B, d) float array in [-1, 1] (the evaluator checked
        it at its boundary), so it is not checked again."""
        X = X if trusted else candidates(X, self.dim, what="x")
        L = self.layout
        goal = self.goal.decode(X[:, L.goal_arm], X[:, L.goal_ee])
        return self.controls(X, self.box_lo, self.box_hi, self.start, self.p1, self.d1, *goal)

    @functools.cached_property
    def p1(self) -> np.ndarray:
        """(2,) the second platform control point, d0 ahead of the start (eq. (6a))."""
        s = self.start
        return np.asarray(s[:2] + self.d0 * np.array([np.cos(s[2]), np.sin(s[2])]))

    def controls(self, X: np.ndarray, box_lo: np.ndarray, box_hi: np.ndarray, start: np.ndarray,
                 p1: np.ndarray, d1: np.ndarray | float, goal_q: np.ndarray,
                 ee_goal: np.ndarray, residual: np.ndarray) -> ControlPoints:
        """The control points of candidates ``X`` (B, d) in [-1, 1] of tasks that share this
        one's bases and joint ranges and have the corridor boxes ``box_lo, box_hi`` (Np, 2),
        the ``start`` (3 + na,), ``p1`` (2,) (:attr:`p1`), ``d1`` and the decoded goal
        (``goal_q`` (B, 3 + na), ``ee_goal``, ``residual``): each its task's own, or one per
        row ((B, Np, 2), (B, 3 + na), (B, 2), (B, 1)) for the rows of several tasks. Row for
        row the same numbers either way (:mod:`wmm_gym.rpa.multitask`)."""
        B, L, na = len(X), self.layout, self.robot.na
        motion = np.zeros((B, self.nm + 2))
        motion[:, 1:-1] = np.exp(MOTION_LOG_RANGE * X[:, L.motion])
        nodes = X[:, L.platform].reshape(B, self.np_, 2)
        nodes = box_lo + 0.5 * (nodes + 1.0) * (box_hi - box_lo)
        arm_free = X[:, L.arm].reshape(B, self.na_nodes, na)
        arm_free = self.qa_lo + 0.5 * (arm_free + 1.0) * (self.qa_hi - self.qa_lo)

        platform = np.empty((B, self.np_ + 4, 2))  # eq. (6a): four fixed control points
        start = np.asarray(start)
        platform[:, 0] = start[..., :2]
        platform[:, 1] = p1
        platform[:, 2:-2] = nodes
        g_dir = np.stack([np.cos(goal_q[:, 2]), np.sin(goal_q[:, 2])], axis=1)
        platform[:, -2] = goal_q[:, :2] - d1 * g_dir
        platform[:, -1] = goal_q[:, :2]

        arm = np.empty((B, self.na_nodes + 2, na))
        arm[:, 0] = start[..., 3:]
        arm[:, 1:-1] = arm_free
        arm[:, -1] = goal_q[:, 3:]
        return ControlPoints(motion, platform, arm, goal_q, ee_goal, residual)

    def encode(self, cp: ControlPoints) -> np.ndarray:
        """x (B, d) of control points: the exact inverse of :meth:`decode` on the box.

        Only the free control points are read (fixed ones follow from start and goal); the motion
        coefficients must be positive. Points outside their boxes give x outside [-1, 1]
        (not clipped).
        """
        B, L = len(cp.platform), self.layout
        c = np.asarray(cp.motion, dtype=float)[:, 1:-1]
        if c.shape != (B, self.nm) or np.any(~(c > 0)) or not np.all(np.isfinite(c)):
            raise ValueError(
                f"motion coefficients of shape {np.shape(cp.motion)}; "
                f"expected ({B}, {self.nm + 2}) "
                "with positive finite interior values"
            )
        X = np.empty((B, self.dim))
        X[:, L.motion] = np.log(c) / MOTION_LOG_RANGE
        nodes = np.asarray(cp.platform, dtype=float)[:, 2:-2]
        X[:, L.platform] = (
            2.0 * (nodes - self.box_lo) / (self.box_hi - self.box_lo) - 1.0
        ).reshape(B, -1)
        span = self.qa_hi - self.qa_lo
        arm = np.asarray(cp.arm, dtype=float)[:, 1:-1]
        X[:, L.arm] = (2.0 * (arm - self.qa_lo) / span - 1.0).reshape(B, -1)
        if self.is_mpp:
            X[:, L.goal_arm], X[:, L.goal_ee] = self.goal.encode(cp.goal_q, cp.ee_goal)
        return X

    # -- sampled profiles -------------------------------------------------------------------
    def _motion_grid(self, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return xi, self.motion.matrices(xi), (xi == 0.0), (xi == 1.0)

    def _lambda(self, c: np.ndarray, A: np.ndarray, at0: np.ndarray,
                at1: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """lambda, lambda', lambda'' (B, S) of the interior motion coefficients c (B, Nm)."""
        # eqs. (10a)-(10c): lambda = S(xi) / S(1), lambda' = s / S(1), lambda'' = s' / S(1)
        lam, lam_xi, lam_xixi = self._motion_values(c, A)
        lam[:, at0] = 0.0
        lam[:, at1] = 1.0
        np.clip(lam, 0.0, 1.0, out=lam)
        return lam, lam_xi, lam_xixi

    def path_knots(self) -> np.ndarray:
        """(K,) interior knots, in lambda, of the platform and arm splines.

        At these the path's highest derivative jumps, so torques and the stability index have
        kinks there, possibly their peaks: the evaluator checks the bounds there too.
        """
        kp = self.platform.knots[self.platform.order : -self.platform.order]
        ka = self.arm.knots[self.arm.order : -self.arm.order]
        return np.union1d(kp, ka)

    def motion_knots(self) -> np.ndarray:
        """(Km,) interior knots, in xi, of the motion profile's speed spline lambda'.

        The third xi-derivative of lambda jumps there (lambda'' has a kink), so the torques have
        kinks in xi there, and their peaks often sit exactly there (1/3 and 2/3 for Nm = 3): the
        evaluator checks the bounds there too.
        """
        order = self.motion.degree + 1
        return np.unique(self.motion.knots[order:-order])

    @property
    def knot_count(self) -> int:
        """Columns of :meth:`at_knots`: the path-knot crossings (at least one) and the motion
        knots."""
        return max(len(self.path_knots()), 1) + len(self.motion_knots())

    def _motion_rows(self, cp: ControlPoints, xs: np.ndarray) -> tuple[np.ndarray, ...]:
        """lambda, lambda', lambda'' (B, K) of the candidates at per-row points ``xs`` (B, K)."""
        B, K = xs.shape
        A = self.motion.matrices(xs.ravel()).reshape(3, -1, B, K)
        return self._motion_values(cp.motion[:, 1:-1], A)

    def _motion_values(self, c: np.ndarray,
                       A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """S / S(1), s / S(1), s' / S(1) of the interior coefficients ``c`` (B, Nm) from the
        basis rows ``A`` (3, Nm, B or 1, K): lambda and its xi-derivatives."""
        # explicit sums over the few coefficients: the same bits whatever the batch size (a
        # matrix product's rounding may depend on it)
        total = c[:, 0, None] * self.motion.total[0]
        for j in range(1, c.shape[1]):
            total = total + c[:, j, None] * self.motion.total[j]
        inv = 1.0 / total
        out = []
        for r in range(3):
            acc = c[:, 0, None] * A[r, 0]
            for j in range(1, c.shape[1]):
                acc = acc + c[:, j, None] * A[r, j]
            out.append(acc * inv)
        return out[0], out[1], out[2]

    def _crossings(self, cp: ControlPoints, prof: Profiles, kappa: np.ndarray) -> np.ndarray:
        """xi (B, K) where lambda crosses each ``kappa`` (K,): bracketed on ``prof``'s grid,
        refined by Newton's method on lambda(xi) - kappa."""
        lam_g, xi_g = prof.lam, prof.xi
        S = xi_g.size
        idx = np.clip((lam_g[:, :, None] < kappa).sum(axis=1), 1, S - 1)  # (B, K)
        l0 = np.take_along_axis(lam_g, idx - 1, axis=1)
        l1 = np.take_along_axis(lam_g, idx, axis=1)
        x0, x1 = xi_g[idx - 1], xi_g[idx]
        xs = x0 + (kappa - l0) / np.maximum(l1 - l0, 1e-300) * (x1 - x0)
        for _ in range(4):
            lam, lam_xi, _ = self._motion_rows(cp, xs)
            xs = np.clip(xs - (lam - kappa) / np.maximum(lam_xi, 1e-300), x0, x1)
        return np.asarray(xs)

    def at_xi(self, cp: ControlPoints, xs: np.ndarray, lam: np.ndarray | None = None) -> Profiles:
        """Profiles of the candidates at their own points ``xs`` (B, K) of [0, 1] (row b at
        ``xs[b]``); ``xi`` of the result is (B, K).

        ``lam`` (B, K), when given, replaces lambda(xs) where it is not nan (exact values at
        knot crossings). The
        heading is the tangent's direction in (-pi, pi] (not unwrapped: torques and the ZMP do not
        depend on its branch). The caller passes points of [0, 1] (not checked).
        """
        lam_c, lam_xi, lam_xixi = self._motion_rows(cp, xs)
        lam_c = np.clip(lam_c, 0.0, 1.0)
        lam = lam_c if lam is None else np.where(np.isnan(lam), lam_c, lam)
        P = self.platform.derivatives(cp.platform, lam)
        theta = np.arctan2(P[1, 1], P[1, 0])
        return assemble(self.arm, cp, xs, lam, lam_xi, lam_xixi, P, theta)

    def at_knots(self, cp: ControlPoints, prof: Profiles) -> Profiles:
        """Profiles of the candidates at every kink of the time law: first the xi where lambda
        crosses each of :meth:`path_knots` (one column at lambda = 1/2 when there are none),
        then each of :meth:`motion_knots`.

        ``prof`` is the candidates' profile on a grid (its lambda brackets each crossing).
        ``xi`` of the result is (B, :attr:`knot_count`); headings as in :meth:`at_xi`.
        """
        kappa = self.path_knots()
        if kappa.size == 0:
            kappa = np.array([0.5])
        B = prof.lam.shape[0]
        xs = self._crossings(cp, prof, kappa)
        lam = np.broadcast_to(kappa, (B, kappa.size))
        km = self.motion_knots()
        if km.size:  # lambda there from at_xi's own motion rows (nan: not given)
            xs = np.concatenate([xs, np.broadcast_to(km, (B, km.size))], axis=1)
            lam = np.concatenate([lam, np.full((B, km.size), np.nan)], axis=1)
        return self.at_xi(cp, xs, np.ascontiguousarray(lam))

    def _unwrapped(self, theta: np.ndarray) -> np.ndarray:
        """Heading samples (B, S) from lambda = 0 on, made continuous with theta(0) = start's."""
        theta = np.unwrap(theta, axis=1)
        theta += self.start[2] - theta[:, :1]
        return theta

    def profiles(self, X: np.ndarray, xi: np.ndarray | None = None) -> Profiles:
        """Sampled profiles of the candidates ``X`` (B, d) on ``xi`` (S,) (default: the
        ``discretisation.samples`` uniform points on [0, 1]). See :meth:`evaluate`."""
        return self.sample(self.decode(X), xi)

    def sample(self, cp: ControlPoints, xi: np.ndarray | None = None) -> Profiles:
        """Sampled profiles of the candidates with control points ``cp``.

        Parameters
        ----------
        cp : control points of B candidates (from :meth:`decode`).
        xi : (S,) non-decreasing points of [0, 1]; default the problem's uniform grid.

        The heading is unwrapped along the default grid (merged with ``xi`` when given), which
        must be fine enough that it turns less than pi between neighbouring samples (at a
        near-cusp of the path it may not: such candidates have huge curvature anyway).
        """
        custom = xi is not None
        if not custom:
            xi, A, at0, at1 = self._grid
        else:
            xi = np.asarray(xi, dtype=float)
            if xi.ndim != 1 or len(xi) < 1 or np.any(~np.isfinite(xi)):
                raise ValueError(f"xi has shape {xi.shape}; expected (S,) finite values")
            if np.any(xi < 0) or np.any(xi > 1) or np.any(np.diff(xi) < 0):
                raise ValueError(
                    f"xi spans [{xi.min()}, {xi.max()}] with steps down to {np.diff(xi).min()}; "
                    "expected a non-decreasing grid on [0, 1]"
                )
            xi, A, at0, at1 = self._motion_grid(xi)
        c = cp.motion[:, 1:-1]
        lam, lam_xi, lam_xixi = self._lambda(c, A, at0, at1)

        # platform path and its lambda-derivatives; heading from the tangent, eq. (11)
        P = self.platform.derivatives(cp.platform, lam)  # (4, 2, B, S): P, P_l, P_ll, P_lll
        theta = np.arctan2(P[1, 1], P[1, 0])
        if custom:  # the branch of the heading, unwrapped on the union with the default grid
            xi_all = np.union1d(self._grid[0], xi)
            lam_all = self._lambda(c, *self._motion_grid(xi_all)[1:])[0]
            P_all = self.platform.derivatives(cp.platform, lam_all)
            ref = self._unwrapped(np.arctan2(P_all[1, 1], P_all[1, 0]))
            ref = ref[:, np.searchsorted(xi_all, xi)]
            theta += 2 * np.pi * np.round((ref - theta) / (2 * np.pi))
            theta[:, at0] = self.start[2]
        else:
            theta = self._unwrapped(theta)
        return assemble(self.arm, cp, xi, lam, lam_xi, lam_xixi, P, theta)
