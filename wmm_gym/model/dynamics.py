"""Batched inverse dynamics and ZMP coefficients under uniform time scaling.

Eqs. (3), (14), (19), (20) of the paper.

Pure functions of arrays and a :class:`RobotModel`, generic over any robot description
(differential-drive platform + two wheels + serial arm of revolute and prismatic joints of any
origin and axis, full inertia tensors), vectorised over
candidates and samples (B, S) with a Python loop over the arm links only.

Method (MODEL.md, "Inverse dynamics"): Kane's equations with the independent speeds
nu = (phidot_R, phidot_L, qadot). A forward recursion gives every body's centre-of-mass
acceleration a_i and the rate of change of its angular momentum dH_i/dt; the generalized
inertia-and-gravity forces are then projected on the partial velocities:

- the platform's forward speed v and yaw rate thetadot see the total force along P's x axis and the
  total moment about P's vertical axis, and map to the wheels by
  ``v = rw (phidot_R + phidot_L) / 2``, ``thetadot = rw (phidot_R - phidot_L) / (2 Lw)``;
- each wheel also sees its own spin term ``e_y . dH_wheel/dt = Iyw phiddot``;
- a revolute arm joint j sees ``z_j . (moment about joint j of all outboard bodies)``, a
  prismatic one ``z_j . (force on all outboard bodies)`` (its partial velocity is its axis z_j,
  and it adds no angular velocity).

The constraint forces of rolling without slip do no work on these speeds, so the result is the
actuator torque vector tau of eq. (3). Everything is computed in the platform frame's axes (the
heading only enters through the rotation of the platform's acceleration), which makes the arm part
depend on qa alone.

Uniform time scaling q(t) = Q(t / T) multiplies every acceleration and velocity product by
u = 1 / T^2, so tau = D_tau u + Q_tau (eq. 14), F = D_F u + Q_F, N = D_N u + Q_N (eq. 19), where the
D parts are the inertial terms evaluated with the xi-derivatives (T = 1) and the Q parts gravity.

Speed: the equations are written once on scalar components and traced, per robot, into a flat
program of numpy ufunc calls in which the robot's constants are folded (a vertical joint axis or a
diagonal inertia costs nothing); the program runs on cache-sized blocks of samples into reused
buffers. This measured about three times faster than evaluating the same equations eagerly on
whole (B, S) arrays (experiments/bench_dynamics.py compares it with Pinocchio).
"""

from __future__ import annotations

import functools
import operator
from dataclasses import dataclass

import numpy as np

from wmm_gym.model.robot import RobotModel
from wmm_gym.model.robot import snap as _const
from wmm_gym.model.stability_region import PolygonEdges, polygon_edges, polygon_index, polygon_terms
from wmm_gym.model.tape import Program, Tape

G = 9.81
"""Gravity (m/s^2), along -z of the world frame (MODEL.md)."""

__all__ = [
    "G",
    "DynamicsCoefficients",
    "actuated_rates",
    "coefficients",
    "static_torques",
]


# vector algebra on 3-tuples of components (floats, arrays or symbols)


def _vadd(*vs):
    return tuple(functools.reduce(operator.add, (v[i] for v in vs)) for i in range(3))


def _vsub(u, v):
    return (u[0] - v[0], u[1] - v[1], u[2] - v[2])


def _vscale(k, v):
    return (k * v[0], k * v[1], k * v[2])


def _dot(u, v):
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def _cross(u, v):
    return (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])


def _combine(cols, v):
    """sum_k v_k cols[k]: a matrix given by its columns times a vector."""
    return _vadd(*(_vscale(v[k], cols[k]) for k in range(3)))


def _apply(matrix, v):
    """A constant (3, 3) matrix (rows of floats) times a vector."""
    return tuple(_dot(row, v) for row in matrix)


def _point_acc(a_o, w, wd, r):
    """Acceleration of a point at offset r from point o of the same rigid body."""
    return _vadd(a_o, _cross(wd, r), _cross(w, _cross(w, r)))


def _euler_moment(inertia, w, wd):
    """dH/dt = I wd + w x (I w), all in the body's axes (I constant there)."""
    return _vadd(_apply(inertia, wd), _cross(w, _apply(inertia, w)))


def _consts(a) -> tuple:
    a = np.asarray(a, dtype=float)
    return tuple(_consts(r) for r in a) if a.ndim > 1 else tuple(_const(x) for x in a)


# ---------------------------------------------------------------------------------------------
# Input checks


def _check_profile(robot: RobotModel, **arrays) -> list[np.ndarray]:
    """Validate (B, S, 3 + na) arrays of equal shape, finite; return them as float arrays."""
    n = robot.nq
    out, shape = [], None
    for name, a in arrays.items():
        try:
            a = np.asarray(a, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(
                f"{name} is not a numeric array; expected shape (B, S, 3 + na) = (B, S, {n}) "
                f"for robot {robot.name!r}"
            ) from None
        if a.ndim != 3 or a.shape[-1] != n:
            raise ValueError(
                f"{name} has shape {a.shape}; expected (B, S, 3 + na) = (B, S, {n}) for robot "
                f"{robot.name!r} (columns x, y, theta, qa_1..qa_{robot.na})"
            )
        if shape is not None and a.shape != shape:
            raise ValueError(
                f"{name} has shape {a.shape} but q has {shape}; expected q, q_xi, q_xixi of "
                f"one shape (B, S, 3 + na) = (B, S, {n})"
            )
        shape = a.shape
        out.append(a)
    total = sum(float(np.sum(a)) for a in out)
    if not np.isfinite(total):  # cheap test first; locate the culprit only when it fails
        for name, a in zip(arrays, out, strict=True):
            bad = ~np.isfinite(a)
            if bad.any():
                idx = tuple(int(i) for i in np.argwhere(bad)[0])
                raise ValueError(
                    f"{name} contains NaN or inf (first at index {idx}: {a[idx]}); expected "
                    f"finite values of shape (B, S, 3 + na) = (B, S, {n})"
                )
    return out


def _u_of(T, lead: tuple[int, ...], extra_dims: int) -> np.ndarray | float:
    """u = 1 / T^2 for T scalar or (B,), shaped to broadcast against (B, S) + extra dims."""
    T = np.asarray(T, dtype=float)
    B = lead[0]
    if T.ndim == 0:
        pass
    elif T.shape == (B,):
        T = T.reshape((B,) + (1,) * (len(lead) - 1 + extra_dims))
    else:
        raise ValueError(f"T has shape {T.shape}; expected a scalar or shape (B,) = ({B},)")
    if not np.all(np.isfinite(T)) or np.any(T <= 0):
        raise ValueError(f"T is {T.ravel()[:6]}; expected finite travel times > 0 (s)")
    return 1.0 / (T * T)


# ---------------------------------------------------------------------------------------------
# Results


@dataclass(frozen=True)
class DynamicsCoefficients:
    """Torque and ZMP coefficients of a batch of profiles under uniform time scaling.

    With u = 1 / T^2 (T the travel time, s):

    - ``tau = D_tau u + Q_tau`` (N m), eq. (14), columns (right wheel, left wheel, qa...);
    - ``F = D_F u + Q_F`` (N), the total force sum m_i (a_i + g e_z), in P's axes;
    - ``N = D_N u + Q_N`` (N m), the moment sum (r_i - MSP) x m_i (a_i + g e_z) + dH_i/dt about
      the most stable point MSP (on the floor), in P's axes, eq. (19);
    - ``Phi a^2 b^2 F_z^2 = H0 + H2 u + H4 u^2``, eq. (20), so ``Phi >= 0`` iff that is >= 0;
    - the actuated rates of :func:`actuated_rates`, ``nu_xi / T`` (rad/s) and
      ``nu_xixi / T^2`` (rad/s^2), computed on the way.

    Attributes
    ----------
    D_tau, Q_tau : (B, S, 2 + na)
    D_F, Q_F, D_N, Q_N : (B, S, 3)
    H0, H2, H4 : (B, S)  (N^2 m^4)
    nu_xi, nu_xixi : (B, S, 2 + na) (rad)
    zmp_a, zmp_b : half-axes (m) of the stable ellipse about the MSP.
    """

    D_tau: np.ndarray
    Q_tau: np.ndarray
    D_F: np.ndarray
    Q_F: np.ndarray
    D_N: np.ndarray
    Q_N: np.ndarray
    H0: np.ndarray
    H2: np.ndarray
    H4: np.ndarray
    nu_xi: np.ndarray
    nu_xixi: np.ndarray
    zmp_a: float
    zmp_b: float
    G0: np.ndarray | None = None  # (B, S, k) of a polygon region (None: the ellipse)
    G2: np.ndarray | None = None
    edges: PolygonEdges | None = None

    @property
    def shape(self) -> tuple[int, int]:
        """(B, S)."""
        return self.H0.shape

    def tau(self, T) -> np.ndarray:
        """Actuator torques (B, S, 2 + na) (N m) at travel time T (scalar or (B,), s)."""
        return self.D_tau * _u_of(T, self.shape, 1) + self.Q_tau

    def force(self, T) -> np.ndarray:
        """Total force F (B, S, 3) (N) in P's axes at travel time T."""
        return self.D_F * _u_of(T, self.shape, 1) + self.Q_F

    def moment(self, T) -> np.ndarray:
        """Moment N about the MSP (B, S, 3) (N m) in P's axes at travel time T."""
        return self.D_N * _u_of(T, self.shape, 1) + self.Q_N

    def zmp(self, T) -> np.ndarray:
        """ZMP (x0, y0) (B, S, 2) (m) in P's axes relative to the MSP, eq. (4)."""
        u = _u_of(T, self.shape, 0)
        fz = self.D_F[..., 2] * u + self.Q_F[..., 2]
        nx = self.D_N[..., 0] * u + self.Q_N[..., 0]
        ny = self.D_N[..., 1] * u + self.Q_N[..., 1]
        return np.stack([-ny / fz, nx / fz], -1)

    def phi(self, T) -> np.ndarray:
        """Stability index Phi (B, S), eq. (5): 1 - (x0/a)^2 - (y0/b)^2, stable when >= 0."""
        if self.edges is not None:  # a polygon region's (stability_region.polygon_index)
            fz = self.D_F[..., 2] * _u_of(T, self.shape, 0) + self.Q_F[..., 2]
            return polygon_index(self.edges, fz, self.G2 * _u_of(T, self.shape, 1) + self.G0)
        p = self.zmp(T)
        return 1.0 - (p[..., 0] / self.zmp_a) ** 2 - (p[..., 1] / self.zmp_b) ** 2


# ---------------------------------------------------------------------------------------------
# Dynamics


def _platform_speeds(c, s, q_xi, q_xixi):
    """Forward speed v, its derivative, and P-axes acceleration of P's origin (xi-derivatives)."""
    xd, yd = q_xi[0], q_xi[1]
    xdd, ydd, thd = q_xixi[0], q_xixi[1], q_xi[2]
    v = xd * c + yd * s
    ax = xdd * c + ydd * s  # P's origin acceleration along P's x ...
    ay = ydd * c - xdd * s  # ... and y
    vdot = ax + thd * (yd * c - xd * s)  # d/dxi of v; the last factor (lateral speed) is 0
    return v, vdot, ax, ay


def _wheel_rates(robot: RobotModel, v, thd):
    """Nonholonomic relations: rw phidot_R = v + Lw thetadot, rw phidot_L = v - Lw thetadot."""
    rw, lw = robot.wheel_radius, robot.half_track
    return (v + lw * thd) / rw, (v - lw * thd) / rw


def actuated_rates(robot: RobotModel, q, q_xi, q_xixi) -> tuple[np.ndarray, np.ndarray]:
    """Independent speeds nu = (phidot_R, phidot_L, qadot) and their derivatives, at T = 1.

    Parameters
    ----------
    robot : the robot.
    q, q_xi, q_xixi : (B, S, 3 + na) profile and its xi-derivatives, columns (x, y, theta, qa...);
        the platform obeys the nonholonomic constraint (heading along the path tangent).

    Returns
    -------
    nu_xi, nu_xixi : (B, S, 2 + na) d nu / d xi and d^2 nu / d xi^2 (rad). At travel time T the
        rates are nu_xi / T (rad/s) and the accelerations nu_xixi / T^2 (rad/s^2).
    """
    out = _evaluate(robot, _rates, q, q_xi, q_xixi)
    return out["nu_xi"], out["nu_xixi"]


def _rates(robot: RobotModel, q, q1, q2, cs=None) -> dict[str, list]:
    """Components of nu_xi and nu_xixi (see :func:`actuated_rates`); ``cs`` the heading's
    (cos, sin) when already computed."""
    c, s = (np.cos(q[2]), np.sin(q[2])) if cs is None else cs
    v, vdot, _, _ = _platform_speeds(c, s, q1, q2)
    na = robot.na
    return {
        "nu_xi": [*_wheel_rates(robot, v, q1[2]), *q1[3 : 3 + na]],
        "nu_xixi": [*_wheel_rates(robot, vdot, q2[2]), *q2[3 : 3 + na]],
    }


_PER_SAMPLE = ("H0", "H2", "H4")  # (B, S) fields; the others are (B, S, k)


def _rigid_part(robot: RobotModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mass (1,), first moment m rho (3,) and inertia (3, 3) about P's origin (P's axes) of the
    platform and both wheels as one body moving with P (the wheels' spin excluded)."""
    rw, lw, mw = robot.wheel_radius, robot.half_track, robot.wheel_mass
    iw = np.diag(
        [robot.wheel_diameter_inertia, robot.wheel_spin_inertia, robot.wheel_diameter_inertia]
    )
    parts = [
        (robot.platform_mass, robot.platform_com, robot.platform_inertia),
        (mw, np.array([0.0, -lw, rw]), iw),
        (mw, np.array([0.0, lw, rw]), iw),
    ]
    mass = sum(m for m, _, _ in parts)
    m_rho = sum(m * r for m, r, _ in parts)
    # parallel-axis theorem: I_O = I_G + m (|r|^2 E - r r^T)
    I_O = sum(I + m * (r @ r * np.eye(3) - np.outer(r, r)) for m, r, I in parts)
    return np.array([mass]), m_rho, I_O


_NUMPY_TRIG = (np.cos, np.sin)  # traced symbols dispatch these ufuncs to their tape


def _platform_terms(robot: RobotModel, c, s, q1, q2) -> dict:
    """The platform and wheels: their inertial force and moments about P's origin (P's axes),
    and the wheels' own spin terms. Returns the motion of P (``w0``, ``wd0``, ``a0``, ``v``,
    ``thd``) with ``forces``, ``moments`` (lists of 3-tuples) and ``spin`` (R, L)."""
    thd, thdd = q1[2], q2[2]
    v, vdot, ax, ay = _platform_speeds(c, s, q1, q2)
    w0, wd0 = (0.0, 0.0, thd), (0.0, 0.0, thdd)  # platform angular velocity, acceleration
    a0 = (ax, ay, 0.0)  # acceleration of P's origin

    # platform and wheels turning with it: one rigid body of constant mass, first moment m rho
    # and inertia I_O about P's origin. M_O = m rho x a_O + I_O wd + w x I_O w.
    mass, m_rho, I_O = (_consts(x) for x in _rigid_part(robot))
    forces = [_vadd(_vscale(mass[0], a0), _cross(wd0, m_rho), _cross(w0, _cross(w0, m_rho)))]
    moments = [_vadd(_cross(m_rho, a0), _euler_moment(I_O, w0, wd0))]
    # the wheels' spin relative to P: dH/dt = Iyw phiddot e_y + Iyw phidot thetadot (e_z x e_y)
    # (MODEL.md; the rigid part Izw thetaddot e_z is in I_O). phidot_R + phidot_L = 2 v / rw.
    rw = robot.wheel_radius
    iyw = _const(robot.wheel_spin_inertia)
    phdd = _wheel_rates(robot, vdot, thdd)
    spin = [iyw * phdd[0], iyw * phdd[1]]
    moments.append(((-2.0 * iyw / rw) * (v * thd), (2.0 * iyw / rw) * vdot, 0.0))
    return {
        "w0": w0,
        "wd0": wd0,
        "a0": a0,
        "m_rho": m_rho,
        "forces": forces,
        "moments": moments,
        "spin": spin,
    }


def _arm_forward(robot: RobotModel, q, q1, q2, w0, wd0, a0, trig) -> list[tuple]:
    """Forward recursion of the arm's frames, velocities and accelerations in the z-aligned
    frames of :attr:`~wmm_gym.model.robot.RobotModel.joint_steps` (P's axes). Returns per link
    (revolute?, joint axis z, joint origin o, mass m, centre of mass r, inertial force f,
    moment about P's origin r x f + dH/dt)."""
    cos, sin = trig
    cols = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))  # columns of F_{j-1}
    o, w, wd, a_o = (0.0, 0.0, 0.0), w0, wd0, a0
    links = []
    for j, st in enumerate(robot.joint_steps):
        # A = F_{j-1} R: the joint frame, its z axis the joint axis, at o_{j-1} + F_{j-1} p
        A = tuple(_combine(cols, col) for col in st.R_cols)
        z = A[2]
        step = _combine(cols, _consts(st.p))
        qd, qdd = q1[3 + j], q2[3 + j]
        if st.revolute:
            a_o = _point_acc(a_o, w, wd, step)  # o_j is fixed on link j - 1
            o = _vadd(o, step)
            cq, sq = cos(q[3 + j]), sin(q[3 + j])
            cols = (
                _vadd(_vscale(cq, A[0]), _vscale(sq, A[1])),
                _vsub(_vscale(cq, A[1]), _vscale(sq, A[0])),
                z,
            )  # F_j = A Rot(z, q_j)
            wd = _vadd(wd, _vscale(qdd, z), _vscale(qd, _cross(w, z)))
            w = _vadd(w, _vscale(qd, z))
        else:  # o_j slides along z, fixed on link j - 1: relative and Coriolis accelerations
            step = _vadd(step, _vscale(q[3 + j], z))
            a_o = _vadd(
                _point_acc(a_o, w, wd, step), _vscale(qdd, z), _vscale(2.0 * qd, _cross(w, z))
            )
            o = _vadd(o, step)
            cols = A
        links.append((st.revolute, *_link_terms(st, cols, z, o, w, wd, a_o)))
    return links


def _link_terms(st, cols, z, o, w, wd, a_o) -> tuple:
    """One link's entry of :func:`_arm_forward` from its aligned frame ``cols`` (F_j's
    columns); ``st`` its :class:`~wmm_gym.model.robot.JointStep`."""
    rc = _combine(cols, _consts(st.com))  # centre of mass relative to o_j
    # Euler's equation in the link's axes, rotated back to P's
    wl, wdl = tuple(_dot(k, w) for k in cols), tuple(_dot(k, wd) for k in cols)
    dh = _combine(cols, _euler_moment(_consts(st.inertia), wl, wdl))
    m = _const(st.mass)
    r = _vadd(o, rc)
    f = _vscale(m, _point_acc(a_o, w, wd, rc))
    return (z, o, m, r, f, _vadd(_cross(r, f), dh))


def _arm_backward(links: list[tuple]):
    """Backward pass: the generalized inertial force of joint j over the outboard bodies
    k >= j, z_j . sum_k [(r_k - o_j) x F_k + dH_k/dt] (revolute) or z_j . sum_k F_k
    (prismatic), and its gravity part. Returns tau_D, tau_Q (lists), and the arm's total
    inertial force, moment about P's origin and first moment sum m_k r_k."""
    na = len(links)
    tau_D, tau_Q = [0.0] * na, [0.0] * na
    f_out = n_out = mr_out = (0.0, 0.0, 0.0)
    m_out = 0.0
    for j in range(na - 1, -1, -1):
        revolute, z, o, m, r, f, n = links[j]
        f_out = _vadd(f_out, f)
        n_out = _vadd(n_out, n)
        m_out += m
        mr_out = _vadd(mr_out, _vscale(m, r))
        if revolute:
            tau_D[j] = _dot(z, _vsub(n_out, _cross(o, f_out)))
            u = _vsub(mr_out, _vscale(m_out, o))  # sum m_k (r_k - o_j); gravity z_j . u x g e_z
            tau_Q[j] = G * (z[0] * u[1] - z[1] * u[0])
        else:
            tau_D[j] = _dot(z, f_out)
            tau_Q[j] = (G * m_out) * z[2]
    return tau_D, tau_Q, f_out, n_out, mr_out


def _physics(robot: RobotModel, q, q1, q2, trig=_NUMPY_TRIG) -> dict[str, list]:
    """The dynamics of one sample, written on components (floats, arrays or symbols).

    ``q, q1, q2`` are sequences of the 3 + na components of the profile and its xi-derivatives;
    ``trig`` the (cos, sin) functions for them (numpy's ufuncs by default, which traced symbols
    record; casadi's for casadi symbols). Returns the components of every output field of
    :class:`DynamicsCoefficients`. Vectors are 3-tuples in P's axes; "D" parts are inertial
    (at T = 1), "Q" parts gravity.
    """
    c, s = trig[0](q[2]), trig[1](q[2])
    plat = _platform_terms(robot, c, s, q1, q2)
    links = _arm_forward(robot, q, q1, q2, plat["w0"], plat["wd0"], plat["a0"], trig)
    tau_D, tau_Q, f_out, n_out, mr_out = _arm_backward(links)

    F_D = _vadd(*plat["forces"], f_out)
    N_D = _vadd(*plat["moments"], n_out)  # about P's origin
    mr = _vadd(plat["m_rho"], mr_out)  # sum m_i r_i
    F_Q = (0.0, 0.0, _const(robot.total_mass * G))
    N_Q = (G * mr[1], -G * mr[0], 0.0)  # sum r_i x m_i g e_z

    # wheels: partial velocities of v and thetadot, plus each wheel's own spin term
    rw, lw = robot.wheel_radius, robot.half_track
    kv, kt = 0.5 * rw, 0.5 * rw / lw
    spin = plat["spin"]
    tau_R = kv * F_D[0] + kt * N_D[2] + spin[0]
    tau_L = kv * F_D[0] - kt * N_D[2] + spin[1]

    # moments about the MSP: N - msp x F
    msp = (_const(robot.msp[0]), _const(robot.msp[1]), 0.0)
    N_D = _vsub(N_D, _cross(msp, F_D))
    N_Q = _vsub(N_Q, _cross(msp, F_Q))
    return {
        "D_tau": [tau_R, tau_L, *tau_D],
        "Q_tau": [0.0, 0.0, *tau_Q],
        "D_F": list(F_D),
        "Q_F": list(F_Q),
        "D_N": list(N_D),
        "Q_N": list(N_Q),
        **_stability_terms(robot, F_D, N_D, F_Q, N_Q),
        **_rates(robot, q, q1, q2, (c, s)),  # shares cos, sin, v with the above
    }


def _stability_terms(robot: RobotModel, F_D, N_D, F_Q, N_Q) -> dict[str, list]:
    """Eq. (20): Phi a^2 b^2 Fz^2 = H0 + H2 u + H4 u^2 (N about the MSP); a polygon's G0, G2."""
    a2, b2 = robot.zmp_a**2, robot.zmp_b**2

    def h(f1, n1, f2, n2):
        return a2 * b2 * (f1[2] * f2[2]) - a2 * (n1[0] * n2[0]) - b2 * (n1[1] * n2[1])

    return {
        "H0": [h(F_Q, N_Q, F_Q, N_Q)],
        "H2": [2.0 * h(F_D, N_D, F_Q, N_Q)],
        "H4": [h(F_D, N_D, F_D, N_D)],
        **polygon_terms(robot, F_D, N_D, F_Q, N_Q, _const),
    }


_PROGRAMS: dict[tuple, tuple] = {}
_BLOCK = 4096  # samples per block: keeps the program's buffers in cache (measured: 2048-8192)


def _program(robot: RobotModel, equations) -> tuple[Program, tuple[str, ...], tuple[int, ...]]:
    """The traced program of ``equations(robot, q, q_xi, q_xixi) -> {field: components}``, with
    its field names and their numbers of components; cached per robot object (equal robots
    unpickled in one process are one object: :class:`RobotModel`'s ``__reduce__``). Inputs:
    the 3 (3 + na) columns of q, q_xi, q_xixi."""
    key = (id(robot), equations)
    hit = _PROGRAMS.get(key)
    if hit is not None and hit[0] is robot:
        return hit[1:]
    n = robot.nq
    tape = Tape(3 * n)
    x = tape.inputs
    fields = equations(robot, x[:n], x[n : 2 * n], x[2 * n :])
    prog = tape.compile([c for comps in fields.values() for c in comps])
    names, widths = tuple(fields), tuple(len(c) for c in fields.values())
    if len(_PROGRAMS) > 64:
        _PROGRAMS.clear()
    _PROGRAMS[key] = (robot, prog, names, widths)
    return prog, names, widths


def _evaluate(robot: RobotModel, equations, q, q_xi, q_xixi) -> dict[str, np.ndarray]:
    """Validate the profile and run the traced ``equations`` over it, block by block.

    Returns each field as (B, S) (the per-sample scalars H0, H2, H4) or (B, S, k), the latter a
    view of one component-major array, so that ``field[..., i]`` is contiguous.
    """
    q, q_xi, q_xixi = _check_profile(robot, q=q, q_xi=q_xi, q_xixi=q_xixi)
    prog, names, widths = _program(robot, equations)
    B, S, n = q.shape
    N = B * S
    flat = [a.reshape(N, n) for a in (q, q_xi, q_xixi)]
    res = np.empty((len(prog.outputs), N))
    for k, o in enumerate(prog.outputs):
        if isinstance(o, float):
            res[k] = o
    m = max(1, min(N, _BLOCK))
    buffers = [np.empty(m) for _ in range(prog.n_buffers)]
    for i0 in range(0, N, m):  # blocks of samples (cache-sized), not one sample at a time
        i1 = min(N, i0 + m)
        cols = [a[i0:i1, c] for a in flat for c in range(n)]
        bufs = buffers if i1 - i0 == m else [b[: i1 - i0] for b in buffers]
        prog.run(cols, bufs, list(res[:, i0:i1]))
    return _fields(res, names, widths, B, S)


def _fields(res: np.ndarray, names, widths, B: int, S: int) -> dict[str, np.ndarray]:
    """The program's outputs ``res`` (k, B S) as fields (see :func:`_evaluate`)."""
    out, k = {}, 0
    for name, w in zip(names, widths, strict=True):
        block = res[k : k + w].reshape(w, B, S)
        out[name] = block[0] if name in _PER_SAMPLE else block.transpose(1, 2, 0)
        k += w
    return out


def coefficients(robot: RobotModel, q, q_xi, q_xixi) -> DynamicsCoefficients:
    """Torque (eq. 14) and ZMP (eqs. 19, 20) coefficients of a batch of profiles.

    Parameters
    ----------
    robot : the robot.
    q, q_xi, q_xixi : (B, S, 3 + na) profile Q(xi) and its first and second xi-derivatives,
        columns (x, y, theta, qa...) (m, rad). The platform must obey the nonholonomic
        constraint (heading theta along the path tangent: -x' sin(theta) + y' cos(theta) = 0);
        this is assumed, not checked.

    Returns
    -------
    DynamicsCoefficients with D_tau, Q_tau (B, S, 2 + na), D_F, Q_F, D_N, Q_N (B, S, 3) in P's
    axes (N about the MSP), H0, H2, H4 (B, S), and nu_xi, nu_xixi (B, S, 2 + na) as
    :func:`actuated_rates` returns them. The (B, S, k) arrays are views of one component-major
    block: ``D_tau[..., i]`` is contiguous.

    Raises
    ------
    ValueError : inputs not of one shape (B, S, 3 + na), or containing NaN or inf.
    """
    out = _evaluate(robot, _physics, q, q_xi, q_xixi)
    ab = {"zmp_a": float(robot.zmp_a), "zmp_b": float(robot.zmp_b), "edges": polygon_edges(robot)}
    return DynamicsCoefficients(**out, **ab)


def static_torques(robot: RobotModel, q) -> np.ndarray:
    """Torques holding the robot at rest in configuration q: Q_tau of eq. (14).

    Parameters
    ----------
    q : (..., 3 + na) configurations (x, y, theta, qa...).

    Returns
    -------
    (..., 2 + na) gravity torques (N m); the wheel columns are zero on the flat floor.
    """
    q = np.asarray(q, dtype=float)
    if q.ndim < 1 or q.shape[-1] != robot.nq:
        raise ValueError(
            f"q has shape {q.shape}; expected (..., 3 + na) = (..., {robot.nq}) for robot "
            f"{robot.name!r}"
        )
    flat = q.reshape(1, -1, robot.nq)
    zero = np.zeros_like(flat)
    return coefficients(robot, flat, zero, zero).Q_tau.reshape(q.shape[:-1] + (robot.ntau,))
