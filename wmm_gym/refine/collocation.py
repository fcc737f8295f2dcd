"""Local optimal control of a whole motion: direct collocation (Hermite-Simpson) with IPOPT.

:func:`collocate` transcribes the motion on a mesh of N intervals of the free travel time
(:mod:`wmm_gym.refine.transcription`: states, controls, defects, path constraints at five
points per interval, separating lines and planes for the geometry, boundary conditions, the cost
of eq. (7)), solves it on a uniform mesh from the warm start given with its arm moved straight
(and from the warm start itself when that does not converge), and doubles the mesh of the
optimum, each solve warm-started from the previous one, until T changes by less than
``mesh_tol`` (relative) or the work budget ends (IPOPT iterations per solve and in total,
refined mesh levels: counts, so that the answer does not depend on the machine's speed or
load; a wall-clock cap is an option, off by default).
When the budget (or ``max_nodes``) leaves no room for a doubling, the intervals near a contact
are split instead (:func:`contact_mesh`, a non-uniform mesh). On refined meshes each point's
separating lines also hold the bodies at the next point (sweep rows), and the clearance kept at
a point is 1 mm plus twice the bend of the motion away from its chords there
(:func:`sweep_clearance`), not the fixed ``collision_tolerance`` of the first mesh (nor half the
motion to the neighbouring points, :func:`point_clearance`, the scheme without sweep rows). A
first-mesh optimum that passes deep into an obstacle between its points (a fast arm) is solved
once more from itself with sweep rows (:func:`_first_mesh`).
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from wmm_gym.geometry import collision
from wmm_gym.model import dynamics
from wmm_gym.refine import nlp
from wmm_gym.refine.lines import _body_points_np, _line_guess
from wmm_gym.refine.transcription import (
    _INNER,
    _POINTS,
    _dense_motion,
    _Model,
    _states_of_motion,
    _Transcription,
    uniform_mesh,
)
from wmm_gym.refine.types import Motion
from wmm_gym.refine.verify import contact_margins
from wmm_gym.tasks.problem import Problem

__all__ = ["CollocationInterrupted", "CollocationResult", "collocate", "interrupt"]

#: IPOPT's status of a solve stopped by :func:`interrupt`
_STOPPED = "User_Requested_Stop"
interrupt = nlp.interrupt


@dataclass(frozen=True)
class CollocationResult:
    """The outcome of :func:`collocate`.

    ``success``: IPOPT converged on the last mesh and T settled; ``message``: one line (IPOPT's
    status, the mesh history); ``motion``: the optimal motion sampled densely and uniformly in t
    (None when no mesh solved); ``J``: its cost of eq. (7) (s; T for minimum time); ``mesh``:
    (N, T) of every solved mesh in order.
    """

    success: bool
    message: str
    motion: Motion | None
    J: float
    mesh: list[tuple[int, float]]


class CollocationInterrupted(KeyboardInterrupt):
    """:func:`collocate` stopped by :func:`interrupt` (or Ctrl-C, see
    :func:`~wmm_gym.refine.nlp.sigint_interrupts`): ``result`` is the
    :class:`CollocationResult` of the meshes that converged before (its ``motion`` None when
    none did). A ``KeyboardInterrupt``, so a caller that does not look for it stops as on
    Ctrl-C."""

    def __init__(self, result: CollocationResult):
        super().__init__("collocation interrupted")
        self.result = result


def _interruptible(fun):
    """Run the collocation with Ctrl-C stopping IPOPT at its next iteration, and raise
    :class:`CollocationInterrupted` with the result when it was stopped."""

    @functools.wraps(fun)
    def run(*args, **kwargs):
        with nlp.sigint_interrupts():
            result = fun(*args, **kwargs)
        if nlp.interrupted():
            nlp.clear_interrupt()
            raise CollocationInterrupted(result)
        return result

    return run


# ---------------------------------------------------------------------------------------------
# Driver


def _feasible_clearance(problem: Problem, warm: Motion, clearance: float) -> float:
    """The clearance, reduced where the start or the warm start's end is closer than that to an
    obstacle, a wall or itself (so that the boundary conditions stay feasible)."""
    cm = collision.configuration_margin(problem, np.stack([problem.start, warm.q[-1]]))
    least = float(np.min(np.minimum(np.minimum(cm.obstacle, cm.floor), cm.self)))
    return float(max(0.0, min(clearance, 0.9 * least)))


def _goal_heading(problem: Problem, warm: Motion) -> float:
    """The goal heading (GPP) shifted by 2 pi k to the warm start's final heading (MPP: unused)."""
    th_end = float(warm.q[-1, 2])
    if problem.goal.kind != "config":
        return th_end
    g = float(problem.goal.q[2])
    return g + 2 * np.pi * round((th_end - g) / (2 * np.pi))


#: barrier parameter IPOPT starts from on a first mesh, per warm start (see :func:`_starts`)
_MU_ARM_BLENDED = 1e-1
_MU_WARM = 1e-3
#: and on a refined mesh, warm-started from the previous one's optimum
_MU_REFINE = 1e-4
#: margin (m) beyond which a body's floor rows and an obstacle pair's rows are left out at a
#: point on refined meshes (the first mesh keeps every row: its optimum moves far from the warm
#: start); re-solves allowed when the optimum comes close to a point left out
_DROP_REFINE = 0.3
_DROP_RETRIES = 2
#: the default work budget of a :func:`collocate` call: IPOPT iterations in all (every start,
#: mesh, repair and re-solve), and refined mesh levels after the first mesh
TOTAL_ITER = 1500
MESH_LEVELS = 4
#: a solve is not started with fewer iterations left than this (it could not converge)
_MIN_ITER = 15
#: a refined mesh is not started unless the iterations left are this many times the last
#: solve's (a warm-started refinement takes about as many as the mesh before it), a mesh split
#: near a contact only unless they are half that (most of its intervals are unchanged)
_NEXT_MESH_COST = 1.0
#: the first mesh's intervals at most (by default): p6's 129 (6 per second of its 21.6 s)
#: did not converge in 60 s from either start, 64 converged in 83 s (T 21.56 -> 9.24 s)
_FIRST_MAX = 64


#: arms of this many joints or more are solved on the SX graph when cold, and on meshes of at
#: most this many intervals (the first mesh's size, its repairs and re-solves) (see _expands)
_EXPAND_JOINTS = 5
_EXPAND_NODES = 80


def _expands(model: _Model, mu_init: float, N: int) -> bool:
    """Whether a solve runs on the NLP expanded to SX: a solve of an arm of ``_EXPAND_JOINTS``
    joints or more, cold or on a mesh of at most ``_EXPAND_NODES`` intervals. The SX graph's
    derivatives cost a fraction of the MX graph's per iteration but take long to set up. On a
    long chain a cold solve takes enough iterations to repay that, and so do the first mesh's
    re-solves with sweep rows and its repairs (they start from an optimum that breaks their
    new rows: hundreds of iterations on a six-joint arm); a warm refined mesh's few iterations
    on a graph several times larger do not, nor does a short chain's (whose MX derivatives are
    cheap)."""
    return model.na >= _EXPAND_JOINTS and (mu_init >= _MU_WARM or N <= _EXPAND_NODES)


def _solve(tr: _Transcription, x0, lbx, ubx, max_iter: int, verbose: bool, mu_init: float,
           seconds=None):
    opts = {
        # the MX graph, expanded to SX for a long chain's cold and first-mesh solves (_expands)
        "expand": _expands(tr.m, mu_init, tr.N),
        "print_time": verbose,
        "ipopt.max_iter": int(max_iter),
        "ipopt.print_level": 5 if verbose else 0,
        "ipopt.sb": "yes",
        "ipopt.linear_solver": "mumps",
        "ipopt.tol": 1e-8,
        "ipopt.acceptable_tol": 1e-6,
        "ipopt.mu_strategy": "monotone",
        "ipopt.mu_init": float(mu_init),
        # J is a few seconds against thousands of barrier terms: weigh it up so the barrier
        # does not push T up while mu is large
        "ipopt.obj_scaling_factor": 100.0,
    }
    if seconds is not None:  # IPOPT stops (not converged) when the wall time is spent
        opts["ipopt.max_wall_time"] = max(float(seconds), 1.0)
    if nlp.interrupted():  # asked to stop: no solve (building one would take seconds)
        return np.asarray(x0, float), False, _STOPPED, 0
    solver = nlp.solver(tr.nlp, opts)
    sol = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=tr.lbg, ubg=tr.ubg)
    stats = solver.stats()
    return (np.array(sol["x"]).ravel(), bool(stats["success"]), str(stats["return_status"]),
            int(stats.get("iter_count", max_iter)))


def arm_blended(warm: Motion) -> Motion:
    """``warm`` with its arm moved straight (a cubic blend in time, rest to rest) from its
    first to its last configuration; platform unchanged. Torques are left as they were: only
    the states and controls serve as a warm start.

    The arm's motion selects the local optimum: on p2 the RPA's arm path (qa2 swung from
    one joint limit to the other) led IPOPT to T = 5.27 s on N = 80, this start to 5.19 s."""
    s = warm.t / warm.T
    b, bd, bdd = 3 * s**2 - 2 * s**3, (6 * s - 6 * s**2) / warm.T, (6 - 12 * s) / warm.T**2
    d = warm.q[-1, 3:] - warm.q[0, 3:]
    q, qd, qdd = warm.q.copy(), warm.qd.copy(), warm.qdd.copy()
    q[:, 3:] = warm.q[0, 3:] + b[:, None] * d
    qd[:, 3:], qdd[:, 3:] = bd[:, None] * d, bdd[:, None] * d
    return Motion(t=warm.t, q=q, qd=qd, qdd=qdd, tau=warm.tau, T=warm.T)


def _starts(warm: Motion, blend: bool = True) -> list[tuple[str, Motion, float]]:
    """The first mesh's warm starts (name, motion, IPOPT's initial barrier parameter), in the
    order tried until one converges: the arm-blended one first (its large mu_init solves fast,
    and its optimum was the better on every shipped problem where both converged), the warm
    start itself when the blend does not converge. Without ``blend`` (a warm start whose arm
    motion is the point of it, e.g. a joint swung the other way first) the warm start alone."""
    own = [("warm", warm, _MU_WARM)]
    return [("arm blended", arm_blended(warm), _MU_ARM_BLENDED), *own] if blend else own


def _points_guess(model: _Model, mesh: np.ndarray, guess: Motion):
    """States Z, controls A at the nodes of a mesh (node fractions of T) from a motion, the
    controls Am at the intervals' midpoints, and the separating lines L and row-group
    clearances (:func:`_line_guess`) at its points."""
    tk = guess.T * np.asarray(mesh, dtype=float)
    Z, A = _states_of_motion(guess, tk)
    inner = [_states_of_motion(guess, tk[:-1] + sg * np.diff(tk)) for sg in _INNER]
    L, gaps = _line_guess(model, np.hstack([Z, *(z for z, _ in inner)]))
    return Z, A, inner[1][1], L, gaps


def _dense_gaps(model: _Model, mesh: np.ndarray, motion: Motion) -> np.ndarray:
    """(groups, K) the least row-group clearance (:func:`_line_guess`) over the samples of
    ``motion`` in the mesh intervals each point of the mesh touches (transcription order: the
    nodes, then the inner points by ``_INNER``). A fast arm moves its links far between points,
    so a pair clear at every point may meet between them: leaving its rows out, or trusting an
    optimum that left them out, is decided on the samples, not on the points alone."""
    N = len(mesh) - 1
    tk = motion.T * np.asarray(mesh, dtype=float)
    g = _line_guess(model, motion.q.T)[1]  # (groups, S)
    j = np.clip(np.searchsorted(tk, motion.t, side="right") - 1, 0, N - 1)
    per = np.full((g.shape[0], N), np.inf)
    for k in range(N):  # the samples of interval k (and its end node's)
        at = (j == k) | (np.abs(motion.t - tk[k + 1]) <= 1e-12 * motion.T)
        if at.any():
            per[:, k] = g[:, at].min(axis=1)
    nodes = np.minimum(per[:, np.r_[0, 0:N]], per[:, np.r_[0:N, N - 1]])
    return np.hstack([nodes] + [per] * len(_INNER))


#: on refined meshes, the clearance at a point is this (m) plus ``_CLEAR_STEP`` times the
#: largest motion of a body point to a neighbouring point (from the guess): each point's bodies
#: grown by half the motion to the farther neighbour cover the motion between them (the
#: collision module's growth, MODEL.md's sampling argument); the millimetre is room for the
#: verification's own growth and for the optimum moving faster than its guess (p4 verified
#: with 4-5 mm of margin where the clearance kept was smallest)
_CLEAR_MIN = 1e-3
_CLEAR_STEP = 0.5


def _time_ordered(mesh: np.ndarray, guess: Motion) -> tuple[np.ndarray, np.ndarray]:
    """Times (4N + 1,) of a mesh's points in time order, and the guess's q (4N + 1, nq) there."""
    tk = guess.T * np.asarray(mesh, dtype=float)
    t = np.r_[(tk[:-1, None] + np.diff(tk)[:, None] * np.r_[0.0, _INNER]).ravel(), tk[-1]]
    return t, _q_at(guess, t)


def _q_at(guess: Motion, t: np.ndarray) -> np.ndarray:
    return np.stack([np.interp(t, guess.t, guess.q[:, i]) for i in range(guess.q.shape[1])], 1)


def _transcription_order(c: np.ndarray) -> np.ndarray:
    """Per-point values in time order (4N + 1,) in the transcription's order (nodes, then
    the points at 1/4, 1/2, 3/4 of every interval)."""
    inner = c[:-1].reshape(-1, _POINTS)
    return np.r_[c[::_POINTS], inner[:, 1], inner[:, 2], inner[:, 3]]


def point_clearance(model: _Model, mesh: np.ndarray, guess: Motion) -> np.ndarray:
    """(K,) the clearance at every point of the mesh, in the transcription's order (nodes,
    then the points at 1/4, 1/2, 3/4 of every interval), from the guess's motion between the
    points in time order; never above the model's clearance."""
    _, q = _time_ordered(mesh, guess)
    step, step_rel = collision.motion_bounds(model.problem, q[None])
    L = np.max(np.concatenate([step[0], step_rel[0]], axis=1), axis=1)  # (4N,)
    near = np.maximum(np.r_[L, 0.0], np.r_[0.0, L])  # (4N + 1,) time order
    return _transcription_order(np.minimum(_CLEAR_MIN + _CLEAR_STEP * near, model.clearance))


#: with sweep rows (:class:`_Transcription`'s ``sweep``), the clearance at a point is
#: ``_CLEAR_MIN`` plus this times the largest bend of a body point's path away from its chord
#: between the point and the next (from the guess: the optimum moves faster than its guess)
_BEND_FACTOR = 2.0


def sweep_clearance(model: _Model, mesh: np.ndarray, guess: Motion) -> np.ndarray:
    """(K,) the clearance at every point of the mesh, in the transcription's order, when each
    point's separating lines also hold the bodies at the next point: 1 mm plus twice the
    guess's largest distance, at the middle of the step to the next point, of a body point
    (footprint corner, capsule end) from the chord between its places at the two points (the
    bend that the chord argument leaves uncovered); never above the model's clearance."""
    t, q = _time_ordered(mesh, guess)

    def points(q):  # (len, k, 3): the footprint's corners (at z = 0), the capsules' ends,
        # and each end's floor point at the other end's height (a corner of the capsule's
        # prism, which the rows against the platform hold)
        corners = _body_points_np(model, q)[-1][0]
        a, b = collision.capsule_endpoints(model.robot, q)
        flat = np.concatenate([corners, np.zeros(corners.shape[:2] + (1,))], axis=-1)
        ab = np.concatenate([a[..., :2], b[..., 2:]], axis=-1)
        ba = np.concatenate([b[..., :2], a[..., 2:]], axis=-1)
        return np.concatenate([flat, a, b, ab, ba], axis=1)

    P, Pm = points(q), points(_q_at(guess, 0.5 * (t[:-1] + t[1:])))
    bend = np.linalg.norm(Pm - 0.5 * (P[:-1] + P[1:]), axis=-1).max(axis=1)  # (4N,)
    c = _CLEAR_MIN + _BEND_FACTOR * np.r_[bend, bend[-1]]
    return _transcription_order(np.minimum(c, model.clearance))


@dataclass
class _Run:
    """Working state of one :func:`collocate` call: the model, the budget and what it used.

    Every decision (another start, another mesh, a repair) is taken on counts: IPOPT
    iterations left of ``total_iter`` and refined mesh levels; ``max_seconds`` (None by
    default) adds a wall-clock cap, the one thing that makes the answer depend on the load."""

    model: _Model
    goal_theta: float
    max_iter: int
    verbose: bool
    per: int
    total_iter: int
    max_seconds: float | None = None
    report: Callable[[str], None] | None = None
    max_nodes: int = 320  # intervals at most, repairs included
    mesh: list = field(default_factory=list)
    best: tuple | None = None  # (T, J, dense motion, mesh, Z, A)
    iterations: int = 0  # IPOPT iterations used so far
    last_iter: int = 0  # the last solve's
    next_cost: float = 0.0  # the iterations the next mesh is expected to take
    derived: bool = False  # clearances from the guess's motion (refined meshes), else fixed
    sweep: bool = False  # on derived meshes: sweep rows and their clearance (sweep_clearance)
    t0: float = field(default_factory=time.perf_counter)

    def left(self) -> int:
        """IPOPT iterations left of the budget."""
        return self.total_iter - self.iterations

    def affords(self, iterations: float) -> bool:
        """Whether a solve expected to take ``iterations`` fits the budget (and the clock cap,
        when one is set: a second at least)."""
        if self.max_seconds is not None and self.seconds_left() <= 1.0:
            return False
        return self.left() >= max(_MIN_ITER, iterations)

    def seconds_left(self) -> float | None:
        if self.max_seconds is None:
            return None
        return self.max_seconds - (time.perf_counter() - self.t0)

    def _say(self, text: str) -> None:
        if self.report is not None:
            self.report(text)
        if self.verbose:
            print(f"collocation: {text} ({time.perf_counter() - self.t0:.1f} s)")

    def solve(self, mesh: np.ndarray, guess: Motion, mu_init: float, name: str = "",
              margin=None, share: float = 1.0):
        """Solve the mesh (node fractions of T) from ``guess``: (T, J, motion, mesh, Z, A) or
        None, and IPOPT's status.

        With a ``margin`` (m), the floor rows of a body and the rows of an obstacle pair are
        left out at the points where the guess keeps them farther apart than that, there and
        over its samples in the intervals the point touches (:func:`_dense_gaps`); if the
        optimum comes within half of it at a point left out (the same way), the mesh is
        solved again from there with the groups chosen anew (twice at most, then with every
        row). ``share``: of the iterations left, the part this solve may take (never more than
        ``max_iter``, re-solves included). ``self.last_iter`` its iterations."""
        N = len(mesh) - 1
        cap = min(self.max_iter, max(_MIN_ITER, int(share * self.left())))
        used = 0
        for attempt in range(_DROP_RETRIES + 2):
            Z, A, Am, L, gaps = _points_guess(self.model, mesh, guess)
            use = margin is not None and attempt <= _DROP_RETRIES
            drop = None
            if use:  # left out only where the guess keeps the pair apart between points too
                drop = np.minimum(gaps, _dense_gaps(self.model, mesh, guess)) > margin
            sweep = self.derived and self.sweep
            clear = None
            if self.derived:
                clear = (sweep_clearance if sweep else point_clearance)(self.model, mesh, guess)
            tr = _Transcription(self.model, N, self.goal_theta, drop, mesh, clear, sweep)
            lbx, ubx = tr.bounds(guess.T, L)
            budget = max(1, min(cap - used, self.left()))
            what = " ".join(filter(None, (f"N = {N}", name)))
            with nlp.heartbeat(lambda text, what=what: self._say(f"{what}: {text}")):
                x, ok, status, its = _solve(tr, tr.pack(guess.T, Z, A, Am, L), lbx, ubx,
                                            budget, self.verbose, mu_init, self.seconds_left())
            used += its
            self.iterations += its
            self.last_iter = used
            T, Zs, As, Ams = tr.values(x)
            kept = "all rows" if drop is None else f"{1 - drop.mean():.0%} of the groups"
            self._say(f"N = {N} {name} ({kept}): {status}, T = {T:.5f} s, {its} iterations "
                      f"({self.iterations} of {self.total_iter})")
            if not ok:
                return None, status
            motion = _dense_motion(self.model, T, Zs, As, self.per, mesh, Ams)
            if drop is not None and np.any(drop & (np.minimum(
                    _points_guess(self.model, mesh, motion)[4],
                    _dense_gaps(self.model, mesh, motion)) < 0.5 * margin)):
                if used >= cap or self.left() < _MIN_ITER:
                    return None, "iteration budget spent re-solving with the rows near"
                guess, mu_init = motion, _MU_REFINE
                continue
            return (T, float(tr.J_fun(x)), motion, mesh, Zs, As), status
        raise AssertionError("unreachable")


#: a mesh's optimum is re-solved with the intervals split where its dense motion exceeds a
#: torque, rate or acceleration bound by more than this (relative), or Phi < -this / 10 (half
#: the verification's tolerances), at most ``_REPAIRS`` times
_EXCESS = 5e-5
_REPAIRS = 4


def _violations(model: _Model, motion: Motion, per: int) -> np.ndarray:
    """(N,) bool: the intervals (``per`` samples each) where the dense motion exceeds a bound
    between the points by more than the verification would forgive (:data:`_EXCESS`)."""
    lim = model.problem.limits
    coef = dynamics.coefficients(model.robot, motion.q[None], motion.qd[None],
                                 motion.qdd[None])
    bad = np.zeros(len(motion), bool)
    for v, lo, hi in ((motion.tau, lim.tau_min, lim.tau_max),
                      (coef.nu_xi[0], lim.v_min, lim.v_max),
                      (coef.nu_xixi[0], lim.a_min, lim.a_max)):
        ref = np.maximum(np.abs(lo), np.abs(hi))
        ref = np.where(np.isfinite(ref) & (ref > 0), ref, 1.0)
        with np.errstate(invalid="ignore"):
            over = np.maximum(v - hi, lo - v) / ref
        bad |= np.nan_to_num(over, nan=-1.0).max(axis=1) > _EXCESS
    if model.problem.stability:
        bad |= coef.phi(1.0)[0] < -0.1 * _EXCESS
    N = (len(motion) - 1) // per
    idx = np.arange(N)[:, None] * per + np.arange(per + 1)
    return bad[idx].any(axis=1)


def _repaired(run: _Run, out: tuple) -> tuple:
    """The optimum ``out`` re-solved with the intervals split where it exceeds a bound between
    the points (:func:`_violations`), while iterations are left; the last that converged."""
    for _ in range(_REPAIRS):
        bad = _violations(run.model, out[2], run.per)
        if not bad.any():
            break
        mesh = _split(out[3], bad)
        if not run.affords(_MIN_ITER) or len(mesh) - 1 > run.max_nodes:
            break
        fixed, _ = run.solve(mesh, out[2], _MU_REFINE, "repair", _DROP_REFINE)
        if fixed is None:
            break
        out = fixed
    return out


def _first_mesh(run: _Run, N: int, warm: Motion, swept: bool = False,
                blend: bool = True) -> str:
    """Solve the first mesh from its starts (:func:`_starts`) in turn until one converges,
    while iterations are left; ``run.best`` that optimum. Returns the message of a failure
    (empty when one converged).

    ``swept``: a best optimum that passes deep into an obstacle between its points
    (:func:`_outruns`: the fixed clearance at the points is less than a fast arm moves between
    them) is solved again from itself with sweep rows and the clearance of its own bend
    (:func:`sweep_clearance`), and so are its repairs."""
    msgs, cost = [], 0
    for name, start, mu in _starts(warm, blend):
        if not run.affords(_MIN_ITER):
            msgs.append(f"iteration budget spent before the {name} start")
            break
        out, status = run.solve(uniform_mesh(N), start, mu, name, None)  # every row
        if out is None:
            msgs.append(f"IPOPT: {status} on N = {N} from the {name} start")
        else:
            run.best, cost = out, run.last_iter
            break
    if run.best is None:
        return "; ".join(msgs)
    if swept and _outruns(run.model, run.best[2]):
        run.derived = run.sweep = True  # the repairs too
        out, status = run.solve(run.best[3], run.best[2], _MU_REFINE, "swept")
        if out is not None:
            run.best = out
        else:
            run._say(f"the first mesh with sweep rows: {status}")
    run.best = _repaired(run, run.best)
    run.mesh.append((len(run.best[3]) - 1, run.best[0]))
    # the first refinement, warm from this optimum, takes about as many as a cold solve here
    run.next_cost = _NEXT_MESH_COST * cost
    return ""


#: a first-mesh optimum whose bodies pass deeper than this part of the clearance into an
#: obstacle (or each other) between its points is solved again with sweep rows
_OUTRUN = 0.5


def _outruns(model: _Model, motion: Motion) -> bool:
    """Whether the dense ``motion`` passes deeper than ``_OUTRUN`` times the clearance kept at
    the points into an obstacle or itself, by the verification's certified check
    (:func:`~wmm_gym.refine.verify.contact_margins`) at the motion's own density: its bodies
    outrun the clearance between the points (a fast arm), and the refined meshes would have
    to move it far. Shallower contacts are left to the refined meshes' sweep rows."""
    rep = contact_margins(model.problem, motion)
    return bool(min(rep.obstacle_margin[0], rep.self_margin[0]) < -_OUTRUN * model.clearance)


@_interruptible
def collocate(
    problem: Problem,
    warm: Motion,
    *,
    max_iter: int = 1000,
    total_iter: int = TOTAL_ITER,
    mesh_levels: int = MESH_LEVELS,
    mesh_tol: float = 1e-3,
    verbose: bool = False,
    nodes: int | None = None,
    max_nodes: int = 320,
    clearance: float | None = None,
    samples_per_interval: int = 20,
    max_seconds: float | None = None,
    local: bool = True,
    derived_clearance: bool = True,
    sweep: bool = True,
    sweep_first: bool = True,
    report: Callable[[str], None] | None = None,
    blend: bool = True,
) -> CollocationResult:
    """Optimise a motion locally by direct collocation, warm-started from ``warm``.

    The first mesh is solved from ``warm`` with its arm motion replaced by a straight blend
    (:func:`arm_blended`), and from ``warm`` itself when that does not converge (``blend``
    False: from ``warm`` alone, for a warm start whose arm motion is to be kept); the optimum
    is refined.

    Parameters
    ----------
    problem : the problem as evaluated (``Evaluator(p).problem``).
    warm : a feasible or nearly feasible motion from the start to the goal (e.g. the RPA
        result, re-timed).
    max_iter : IPOPT iterations per solve (a start, a mesh, a repair).
    total_iter : IPOPT iterations of the whole call; a solve is started only while the
        iterations left cover it (:meth:`_Run.affords`), and is capped at them.
    mesh_levels : refined meshes (doublings or contact splits) after the first mesh at most.
    mesh_tol : stop refining the mesh when T changes by less than this (relative).
    verbose : print IPOPT's log and the mesh history.
    nodes : intervals of the first mesh (default: about 6 per second of ``warm.T``, 24 to 64).
    max_nodes : the mesh is not refined beyond this many intervals, nor repaired beyond them
        (the repair is left out: the verification judges the optimum as it is).
    clearance : clearance (m) kept to the obstacles and between the robot's bodies at the
        collocation points of the first mesh (and the most kept on refined ones); default
        ``problem.collision_tolerance``, which leaves room for the motion between the points and
        for the collision module's certified (grown) margins.
    samples_per_interval : uniform samples per mesh interval of the returned motion.
    max_seconds : a wall-clock cap of the whole call (None, the default: none, so that the
        result depends on the counts alone); a mesh whose solve runs out of it ends the
        refinement, the last converged mesh (if any) is returned unsettled.
    local : split the intervals near a contact (:func:`contact_mesh`) when a doubling does not
        fit the budget or ``max_nodes``.
    derived_clearance : on refined meshes, the clearance at each point from the motion to its
        neighbours; else ``clearance`` everywhere.
    sweep : with ``derived_clearance``, every point's separating lines also hold the bodies
        at the next point, and the clearance covers only the bend of the motion between them
        (:func:`sweep_clearance`); else the clearance covers half the motion to the farther
        neighbouring point (:func:`point_clearance`).
    sweep_first : with ``derived_clearance`` and ``sweep``, a first-mesh optimum that passes
        deeper than half the clearance into an obstacle between its points (:func:`_outruns`:
        the fixed ``clearance`` is less than a fast arm moves between them; p7-carry's by 21
        mm) is solved again from itself with sweep rows, and so are its repairs
        (:func:`_first_mesh`).

    report : called with one line after every solve (mesh size, T, IPOPT's status and
        iterations).

    Returns
    -------
    CollocationResult; ``motion`` is the last converged mesh's solution (None if none did).
    """
    if not isinstance(warm, Motion):
        raise ValueError(f"warm must be a wmm_gym.refine.types.Motion, got {type(warm).__name__}")
    if mesh_tol <= 0 or max_iter < 1 or total_iter < 1 or mesh_levels < 0:
        raise ValueError(
            "mesh_tol must be > 0, max_iter and total_iter >= 1, mesh_levels >= 0; got "
            f"{mesh_tol}, {max_iter}, {total_iter}, {mesh_levels}")
    if clearance is None:
        clearance = float(problem.collision_tolerance)
    model = _Model(problem, _feasible_clearance(problem, warm, clearance),
                   np.stack([problem.start, warm.q[-1]]))
    run = _Run(model, _goal_heading(problem, warm), int(max_iter), verbose,
               samples_per_interval, int(total_iter), max_seconds, report, int(max_nodes))
    N = int(nodes) if nodes else min(_FIRST_MAX, max(24, int(round(6 * warm.T))))
    msg = _first_mesh(run, N, warm, sweep_first and derived_clearance and sweep, blend)
    ok = not msg
    if ok:
        N = len(run.best[3]) - 1
    run.derived, run.sweep = derived_clearance, sweep
    doubled = False  # the last mesh doubled the one before (T's change measures the error)
    while ok:
        # a doubling that changes T by less than the tolerance settles the mesh; so does a
        # split near the contacts (made when no doubling fits): the splits after it would
        # refine the same few intervals again
        if len(run.mesh) > 1 and _settled(run.mesh, mesh_tol):
            where = "" if doubled else " (intervals near a contact split)"
            msg = (f"converged: T changed by < {mesh_tol:g} from N = {run.mesh[-2][0]} to "
                   f"{N}{where}")
            break
        mesh, doubling = _split(run.best[3], np.ones(len(run.best[3]) - 1, bool)), True
        if local:  # and the intervals near a contact split once more
            mesh = contact_mesh(mesh, run.best[2], model)
        if len(run.mesh) - 1 >= mesh_levels:
            ok, msg = False, f"mesh not settled at N = {N} after {mesh_levels} refined levels"
            break
        fits = run.affords(run.next_cost)
        if local and (not fits or len(mesh) - 1 > max_nodes):
            # no budget (or room) for the doubling: the intervals near a contact split instead,
            # a few intervals that lower the clearance there (a cheaper mesh)
            split = contact_mesh(run.best[3], run.best[2], model)
            if len(split) - 1 > N:  # (else: no contact, the doubling stays the candidate)
                mesh, doubling = split, False
                fits = run.affords(0.5 * run.next_cost)
        if len(mesh) - 1 > max_nodes:
            ok, msg = False, f"mesh not settled at N = {N} (max_nodes = {max_nodes})"
            break
        if not fits:
            cap = "" if max_seconds is None else f" or of {max_seconds:g} s"
            ok, msg = False, (f"budget of {total_iter} IPOPT iterations{cap} too short for "
                              f"N = {len(mesh) - 1} ({run.left()} left)")
            break
        N = len(mesh) - 1
        out, status = run.solve(mesh, run.best[2], _MU_REFINE, margin=_DROP_REFINE)
        if out is None:
            ok, msg = False, f"IPOPT: {status} on N = {N}"
            break
        out = _repaired(run, out)
        run.best, doubled, N = out, doubling, len(out[3]) - 1
        run.mesh.append((N, out[0]))
        run.next_cost = _NEXT_MESH_COST * run.last_iter
    history = ", ".join(f"N={n}: T={t:.5f}" for n, t in run.mesh)
    if run.best is None:
        return CollocationResult(False, msg, None, math.nan, run.mesh)
    return CollocationResult(ok, f"{msg} [{history}]", run.best[2], run.best[1], run.mesh)


def _split(mesh: np.ndarray, which: np.ndarray) -> np.ndarray:
    """The mesh (node fractions) with the intervals ``which`` (N,) bool split in two."""
    mid = 0.5 * (mesh[:-1] + mesh[1:])
    return np.sort(np.r_[mesh, mid[which]])


def _interval_min(values: np.ndarray, N: int) -> np.ndarray:
    """(N,) the least of per-point ``values`` (K,) (transcription order) on every interval."""
    nodes, inner = values[: N + 1], values[N + 1 :].reshape(len(_INNER), N)
    return np.minimum(np.minimum(nodes[:-1], nodes[1:]), inner.min(axis=0))


def contact_mesh(mesh: np.ndarray, motion: Motion, model: _Model) -> np.ndarray:
    """The mesh with the intervals split where the optimum ``motion`` comes within twice its
    clearance (:func:`point_clearance`) of an obstacle, a wall or itself, unless that
    clearance is already within twice ``_CLEAR_MIN``: the clearance there halves with the
    motion between the points."""
    N = len(mesh) - 1
    gap = _points_guess(model, mesh, motion)[4].min(axis=0)
    clear = point_clearance(model, mesh, motion)
    near = np.where(clear > 2 * _CLEAR_MIN, gap - 2.0 * clear, np.inf)
    return _split(mesh, _interval_min(near, N) < 0.0)


def _settled(mesh: list, tol: float) -> bool:
    return abs(mesh[-1][1] - mesh[-2][1]) <= tol * mesh[-2][1]
