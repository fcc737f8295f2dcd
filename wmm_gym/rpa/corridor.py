"""The corridor: milestones, node boxes, adaptive decimation and the initial guess (section 5.6).

A pre-processing phase of geometric calculations only, which biases the stochastic search:

1. :func:`milestones`: a broken line start -> milestones -> goal through the free floor, given by
   the problem or computed by a roadmap (visibility graph over obstacles inflated by the
   platform's circumscribed radius plus a margin, shortest path; a grid graph as fallback).
2. :func:`node_centres`: Np points evenly spread by arc length along that broken line, the centres
   of the boxes the platform nodes search (:class:`wmm_gym.rpa.profiles.Parametrisation`).
3. :func:`decimate`: the paper's adaptive decimation of Np and Na.
4. :func:`initial_guess`: a collision-free corridor-following x.

The task's nominal end (:mod:`wmm_gym.rpa.goal`) is worked out first, once.

:func:`plan` chains them. Collision tests are callables, so this module knows no collision code:
``is_free(q (B, S, 3 + na)) -> (B,) bool`` (the whole sampled path of each candidate is free) and
``config_free(q (..., 3 + na)) -> (...) bool`` (single configurations).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from wmm_gym.fields import FileFormatError
from wmm_gym.rpa import roadmap
from wmm_gym.rpa.goal import ConfigFree, NominalGoal, nominal_at, nominal_goal
from wmm_gym.rpa.profiles import ControlPoints, Parametrisation
from wmm_gym.rpa.roadmap import node_centres
from wmm_gym.tasks.problem import Problem

PathFree = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Corridor:
    """Everything :func:`plan` found: ``milestones`` (k, 2), ``centres`` (Np, 2), ``nominal``
    the task's nominal end (:class:`~wmm_gym.rpa.goal.NominalGoal`), ``problem`` (with the
    decimated Np and Na), ``parametrisation`` and
    the collision-free initial guess ``x0`` (d,)."""

    milestones: np.ndarray
    centres: np.ndarray
    nominal: NominalGoal
    problem: Problem
    parametrisation: Parametrisation
    x0: np.ndarray


def with_nodes(problem: Problem, np_: int, na: int) -> Problem:
    """The problem with ``discretisation.platform_nodes`` and ``na`` replaced."""
    disc = dataclasses.replace(problem.discretisation, platform_nodes=np_, arm_nodes=na)
    return dataclasses.replace(problem, discretisation=disc)


# -- decimation and initial guess -------------------------------------------------------------
def _control_points(
    par: Parametrisation,
    platform_nodes: np.ndarray,
    arm_nodes: np.ndarray,
    goal_q: np.ndarray,
    ee: np.ndarray,
) -> ControlPoints:
    """Control points (B = len(arm_nodes)) with the default motion, to encode."""
    B = len(arm_nodes)
    plat = np.zeros((B, par.np_ + 4, 2))
    plat[:, 2:-2] = platform_nodes
    arm = np.zeros((B, par.na_nodes + 2, par.robot.na))
    arm[:, 1:-1] = arm_nodes
    return ControlPoints(
        motion=np.ones((B, par.nm + 2)),
        platform=plat,
        arm=arm,
        goal_q=np.repeat(goal_q[None], B, 0),
        ee_goal=np.repeat(ee[None], B, 0),
        residual=np.zeros((B, 3)),
    )


def _along(path: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """Points (n, D) of ``path`` (K, D), sampled at lambda = linspace(0, 1, K), at ``lam`` (n,)."""
    grid = np.linspace(0.0, 1.0, len(path))
    columns = [np.interp(lam, grid, path[:, j]) for j in range(path.shape[1])]
    return np.stack(columns, axis=1) if columns else np.zeros((len(lam), 0))


def arm_path_of(par: Parametrisation, x: np.ndarray, samples: int = 101) -> np.ndarray:
    """(samples, na) the arm path of candidate ``x`` (d,) at lambda = linspace(0, 1, samples)."""
    cp = par.decode(x)
    lam = np.linspace(0.0, 1.0, samples)[None]
    return par.arm.derivatives(cp.arm, lam)[0, :, 0].T


def _reference_x(par: Parametrisation, arm_path: np.ndarray | None) -> np.ndarray:
    """x (d,) of the reference profile: platform nodes at the corridor centres, arm nodes on
    ``arm_path`` (K, na) (lambda-uniform samples; default the straight line to the nominal goal)
    at the arm spline's Greville abscissae, the default motion profile."""
    goal_q = par.nominal_goal_q
    if arm_path is None:
        arm_path = np.stack([par.start[3:], goal_q[3:]])
    nodes = _along(np.asarray(arm_path, dtype=float), par.arm.greville[1:-1])
    return np.asarray(
        par.encode(_control_points(par, par.centres[None], nodes[None], goal_q, par.nominal_ee))[0]
    )


def parametrisation(
    problem: Problem, milestones: np.ndarray, nominal: NominalGoal, np_: int | None = None
) -> Parametrisation:
    """The parametrisation whose ``np_`` platform boxes (default
    ``discretisation.platform_nodes``) sit on the broken line start -> ``milestones`` -> the
    ``nominal`` goal's position."""
    np_ = problem.discretisation.platform_nodes if np_ is None else np_
    centres = node_centres(problem, milestones, np_, nominal.xy)
    return Parametrisation(problem, centres, nominal)


def default_parametrisation(problem: Problem) -> Parametrisation:
    """The parametrisation of ``problem`` on the roadmap's route to the default nominal goal
    (:func:`~wmm_gym.rpa.goal.nominal_at`), without decimation: for users and tests that need
    no collision oracle."""
    nominal = nominal_at(problem)
    return parametrisation(problem, roadmap.milestones(problem, nominal.xy), nominal)


def decimate(
    problem: Problem,
    is_free: PathFree,
    milestones: np.ndarray,
    nominal: NominalGoal,
    arm_path: np.ndarray | None = None,
) -> tuple[int, int]:
    """The paper's adaptive decimation of Np and Na (section 5.6).

    From ``discretisation.platform_nodes`` and ``arm_nodes``: Np platform nodes evenly spread on
    the broken line through ``milestones`` to the ``nominal`` goal; Na arm nodes on the selected
    arm path ``arm_path`` (K, na), samples at lambda = linspace(0, 1, K) (default the straight
    line from the start to the goal arm configuration), at the platform positions of the same
    lambda; the default motion profile. The generalized path is checked with ``is_free``. Each
    step tries, in this order, (Np - 1, Na - 1), (Np - 1, Na), (Np, Na - 1) within ``np_min``,
    ``na_min`` and keeps the first collision-free one; it stops when none is free or the
    minimums are reached.

    Returns
    -------
    (np_, na) : the last collision-free counts (the starting ones when even those collide).
    """
    disc = problem.discretisation

    def free(counts: list[tuple[int, int]]) -> np.ndarray:
        out = []
        for np_, na in counts:
            par = parametrisation(with_nodes(problem, np_, na), milestones, nominal, np_)
            out.append(par.profiles(_reference_x(par, arm_path)).q[0])
        return np.asarray(is_free(np.stack(out)), dtype=bool)

    cur = (disc.platform_nodes, disc.arm_nodes)
    if not free([cur])[0]:
        return cur
    while True:
        n, a = cur
        trials = [(n - 1, a - 1), (n - 1, a), (n, a - 1)]
        lowest = (disc.platform_nodes_min, disc.arm_nodes_min)
        trials = [t for t in trials if t[0] >= lowest[0] and t[1] >= lowest[1]]
        if not trials:
            return cur
        ok = free(trials)
        if not ok.any():
            return cur
        cur = trials[int(np.argmax(ok))]


def _fold_alternatives(par: Parametrisation, linear: np.ndarray) -> list[np.ndarray]:
    """Deterministic arm alternatives (Na, na) in the middle of the path (weights rising from
    the ends): one joint (joint 2 first) moved to 90 % of a bound, then halfway there; then all
    joints to mid-range."""
    lo, hi = par.qa_lo, par.qa_hi
    mid = 0.5 * (lo + hi)
    na = par.robot.na
    w = np.clip(2.5 * np.sin(np.pi * par.arm.greville[1:-1]), 0.0, 1.0)[:, None]
    joints = [1, 0] + list(range(2, na)) if na > 1 else list(range(na))
    out = []
    for strength in (0.9, 0.45):
        for j in joints:
            for bound in (hi[j], lo[j]):
                target = linear.copy()
                target[:, j] = mid[j] + strength * (bound - mid[j])
                out.append(linear + w * (target - linear))
    out.append(linear + w * (mid - linear))
    return out


def _fitted_nodes(par: Parametrisation, ms: np.ndarray, goal_q: np.ndarray) -> np.ndarray:
    """(Np, 2) platform nodes whose spline fits the broken line start -> ``ms`` -> goal by least
    squares (arc-length parameter, the four fixed control points kept): unlike nodes on the
    line, the spline then cuts the milestones' corners only a little."""
    pts = np.vstack([par.start[:2], np.asarray(ms, float).reshape(-1, 2), goal_q[:2]])
    u = np.linspace(0.0, 1.0, 20 * (par.np_ + 4))
    target = _along_arclength(pts, u)
    n = par.np_ + 4
    N = par.platform.derivatives(np.eye(n)[None], u[None])[0, :, 0].T  # (samples, n) basis values
    s, g = par.start, goal_q
    fixed = np.array([
        s[:2], s[:2] + par.d0 * np.array([np.cos(s[2]), np.sin(s[2])]),
        g[:2] - par.d1 * np.array([np.cos(g[2]), np.sin(g[2])]), g[:2],
    ])  # fmt: skip
    rhs = target - N[:, [0, 1, n - 2, n - 1]] @ fixed
    nodes = np.linalg.lstsq(N[:, 2:-2], rhs, rcond=None)[0]
    return np.asarray(np.clip(nodes, par.box_lo, par.box_hi))


def _along_arclength(points: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """Points at the arc-length ``fractions`` (n,) of the broken line ``points`` (k, 2)."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    t = fractions * s[-1]
    return np.stack([np.interp(t, s, points[:, 0]), np.interp(t, s, points[:, 1])], axis=1)


def initial_guess(
    parametrisation: Parametrisation,
    is_free: PathFree,
    milestones: np.ndarray,
    rng: np.random.Generator | None = None,
    *,
    random_batches: int = 8,
    batch: int = 64,
) -> np.ndarray:
    """x (d,) of a collision-free profile following the corridor; deterministic.

    The motion profile is the default (x = 0); the goal variables are the parametrisation's
    nominal goal. Deterministic candidates, in order, checked in one batch: platform nodes at
    the corridor centres, then nodes fitted so that the spline follows the broken line through
    ``milestones`` (k, 2); each with the arm path interpolating start to goal, then the arm
    alternatives (one joint, joint 2 first, folded towards a bound in the middle of the path;
    all joints to mid-range). Then up to ``random_batches`` batches of ``batch`` random
    candidates from ``rng`` (default a fixed seed): arm nodes uniform in their ranges, platform
    nodes perturbed about the centres with a spread growing from 0.1 to 1 (in x units). The
    first free candidate is returned.

    Raises
    ------
    ValueError : no candidate was collision-free; the message names the problem file and what
        to change in it.
    """
    par = parametrisation
    problem = par.problem
    rng = np.random.default_rng(0) if rng is None else rng
    goal_q, ee = par.nominal_goal_q, par.nominal_ee
    linear = _along(np.stack([par.start[3:], goal_q[3:]]), par.arm.greville[1:-1])
    arms = np.stack([linear] + _fold_alternatives(par, linear))
    platforms = np.stack([par.centres, _fitted_nodes(par, milestones, goal_q)])
    plat = np.repeat(platforms, len(arms), axis=0)
    X = par.encode(_control_points(par, plat, np.tile(arms, (2, 1, 1)), goal_q, ee))
    X = np.clip(X, -1.0, 1.0)
    ok = np.asarray(is_free(par.profiles(X).q), dtype=bool)
    if ok.any():
        return np.asarray(X[int(np.argmax(ok))])
    L = par.layout
    for k in range(random_batches):
        Xr = np.repeat(X[:1], batch, axis=0)
        spread = 0.1 + 0.9 * k / max(random_batches - 1, 1)
        n_pl = L.platform.stop - L.platform.start
        Xr[:, L.platform] += spread * rng.standard_normal((batch, n_pl))
        Xr[:, L.arm] = rng.uniform(-1.0, 1.0, (batch, L.arm.stop - L.arm.start))
        Xr = np.clip(Xr, -1.0, 1.0)
        ok = np.asarray(is_free(par.profiles(Xr).q), dtype=bool)
        if ok.any():
            return np.asarray(Xr[int(np.argmax(ok))])
    raise FileFormatError(  # the problem file's fault: the message says what to change
        f"{_where(problem)}: no collision-free initial guess in "
        f"{len(X) + random_batches * batch} candidates; give 'milestones' in the problem file, "
        "widen discretisation.corridor_half_width or lower discretisation.collision_stride"
    )


def _where(problem: Problem) -> str:
    """The problem's file (printable) for messages, else its id."""
    src = problem.source or f"problem {problem.id!r}"
    return src if src.isprintable() else repr(src)


def plan(
    problem: Problem,
    is_free: PathFree,
    config_free: ConfigFree | None = None,
    rng: np.random.Generator | None = None,
) -> Corridor:
    """The whole pre-processing of section 5.6.

    Nominal goal (MPP tasks, with ``config_free``; else :func:`~wmm_gym.rpa.goal.nominal_at`),
    milestones, node centres, parametrisation and initial guess at
    ``discretisation.platform_nodes``, ``na``; then, when ``discretisation.decimate``, the
    decimation along the initial guess's arm path, and the decimated reference profile
    (collision-free by construction) as the initial guess. The goal and the milestones are
    worked out once here and handed to every step.
    """
    if problem.is_mpp and config_free is not None:
        nominal = nominal_goal(problem, config_free)
    else:
        nominal = nominal_at(problem)
    try:
        ms = roadmap.milestones(problem, nominal.xy)
    except ValueError as exc:  # no path on the floor: the problem file's fault
        raise FileFormatError(f"{_where(problem)}: {exc}") from None
    par = parametrisation(problem, ms, nominal)
    x0 = initial_guess(par, is_free, ms, rng)
    if problem.discretisation.decimate:
        arm_path = arm_path_of(par, x0)
        counts = decimate(problem, is_free, ms, nominal, arm_path)
        if counts != (problem.discretisation.platform_nodes, problem.discretisation.arm_nodes):
            problem = with_nodes(problem, *counts)
            par = parametrisation(problem, ms, nominal)
            x0 = _reference_x(par, arm_path)
    return Corridor(ms, par.centres, nominal, problem, par, x0)
