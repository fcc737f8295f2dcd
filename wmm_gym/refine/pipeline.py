"""The refinement pipeline: RPA best x -> re-time -> collocate -> verify -> the best verified.

Stages:

1. the RPA candidate itself, feasible by the evaluator (the fallback of last resort);
2. its path re-timed time-optimally (:mod:`~wmm_gym.refine.retime`); for a cost with an effort
   term (alpha > 0) or an E/T tolerance, the re-timing is time-optimal under the torque bounds
   of the effort-weighted joints lowered by a factor rho, then slowed uniformly in the path
   velocity (sd -> k sd, so sdd -> k^2 sdd), with (rho, k) of least J meeting every bound
   taken from grids (a heuristic two-parameter family, not the J-optimal timing);
   verified (:mod:`~wmm_gym.refine.verify`) on ``density`` times the grid; where the dense
   motion exceeds a bound between grid points the grid is refined there (midpoints) and the
   timing recomputed, a few times, then once more with the bounds shrunk by ``RETRY_SHRINK``;
3. direct collocation (:mod:`wmm_gym.refine.collocation`, when present) warm-started from the
   re-timed motion, densified and verified the same way.

The result is the verified stage of least J that is better than the RPA candidate's; every
stage that fails to converge, to verify or to improve leaves a one-line reason, and the result
falls back to the best verified one before it (re-timed, else RPA): never a worse or an
unverified motion.

:func:`refine` does this for the search's best and for other starts (distinct candidates,
:mod:`~wmm_gym.refine.starts`) and keeps the best verified: the collocation polishes
whichever basin it is handed. Every budget counts work (:class:`Budget`: IPOPT iterations,
mesh levels, starts), so the same input gives the same motion on any machine and under any
load; a wall-clock cap is an option, off by default.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np

from wmm_gym.model import dynamics
from wmm_gym.refine.retime import GeometricPath, Retiming, RetimingError, retime
from wmm_gym.refine.types import Motion
from wmm_gym.refine.verify import TAU_RTOL, VerifyReport, motion_cost, verify

#: grid of the first re-timing; the retry's grid and bound margin
GRID = 1000
RETRY_SHRINK = 3e-4
#: samples of the motions kept in results (>= 1,000, uniform in t)
OUTPUT_SAMPLES = 1000
#: the collocation's IPOPT iterations per solve by default (its total and mesh levels:
#: :data:`~wmm_gym.refine.collocation.TOTAL_ITER`, ``MESH_LEVELS``)
MAX_ITER = 500


@dataclass(frozen=True)
class StageReport:
    """One stage: ``name``; ``T``, ``J`` (nan when it produced nothing); ``ok`` verified (and
    better than the RPA candidate); ``reason`` one line when not ok; ``seconds``; ``verify``;
    ``mesh`` the collocation's meshes (N, T)."""

    name: str
    T: float = float("nan")
    J: float = float("nan")
    ok: bool = False
    reason: str = ""
    seconds: float = 0.0
    verify: VerifyReport | None = None
    mesh: tuple = ()  # the collocation's solved meshes, (N, T) in order


@dataclass(frozen=True)
class Refined:
    """A refined result.

    ``stage`` the accepted stage: "collocation", "retimed" or "rpa"; ``T``, ``J`` its travel
    time (s) and cost of eq. (7); ``reason`` one line: why the later stages were not accepted
    (empty when the last stage was); ``motion`` the accepted :class:`Motion` (uniform in t,
    ``OUTPUT_SAMPLES`` samples); ``rpa`` the RPA candidate's :class:`Motion`; ``rpa_T``,
    ``rpa_J``; ``x`` the RPA candidate; ``stages`` {name: :class:`StageReport`}; ``starts``
    one record per start refined (label, T per stage, accepted or why not).
    """

    stage: str
    T: float
    J: float
    reason: str
    motion: Motion
    rpa: Motion
    rpa_T: float
    rpa_J: float
    x: np.ndarray
    stages: dict[str, StageReport] = field(default_factory=dict)
    starts: tuple = ()  # one record (dict) per start refined: see :func:`refine`

    def summary(self) -> dict:
        """Plain values for JSON: the accepted stage, T, J, reason, and per-stage T, ok, seconds."""
        return {
            "stage": self.stage,
            "T": float(self.T),
            "J": float(self.J),
            "reason": self.reason,
            "stages": {
                k: {"T": s.T, "J": s.J, "ok": s.ok, "reason": s.reason, "seconds": s.seconds,
                    "forward_deviation": (s.verify.forward_deviation if s.verify else None),
                    "feedback_share": (s.verify.feedback_share if s.verify else None),
                    "mesh": [[int(n), float(t)] for n, t in s.mesh]}
                for k, s in self.stages.items()
            },
            "starts": [dict(r) for r in self.starts],
        }


class Verified(NamedTuple):
    """A stage verified on the way (:func:`refine`'s ``keep``): ``stage`` "retimed" or
    "collocation", its ``T`` and ``J``, its ``motion`` (uniform in t, the output's samples) and
    the ``start`` it came from."""

    stage: str
    T: float
    J: float
    motion: Motion
    start: str


def rpa_motion(evaluator, x: np.ndarray, samples: int = OUTPUT_SAMPLES) -> Motion:
    """The RPA candidate's motion at ``samples`` uniform times (its own timing: its certified
    T, or for an infeasible candidate the least-violating T it is replayed at)."""
    tr = evaluator.trajectory(x, samples=samples)
    T = float(tr.T) if np.isfinite(tr.T) else float(tr.t[-1])
    return Motion(t=tr.t, q=tr.q, qd=tr.qd, qdd=tr.qdd, tau=tr.tau, T=T)


def slowed(r: Retiming, k: float) -> Retiming:
    """The timing with path velocity k sd (k in (0, 1]): x k^2, u k^2, times / k."""
    return Retiming(s=r.s, x=r.x * k * k, u=r.u * k * k, t=r.t / k, T=r.T / k,
                    constraints=r.constraints, path=r.path)


def _within_bounds(problem, m: Motion) -> bool:
    lim = problem.limits
    ref = np.maximum(np.abs(lim.tau_min), np.abs(lim.tau_max))
    tol = 1e-5 * ref
    return bool(np.all(m.tau <= lim.tau_max + tol) and np.all(m.tau >= lim.tau_min - tol))


def best_slowdown(problem, r: Retiming, samples: int = 1000) -> tuple[Retiming | None, float]:
    """The uniformly slowed timing of least J meeting the torque and E/T bounds, and its J
    (None, inf when no k in the grid meets them)."""
    c = problem.cost
    best, best_J = None, np.inf
    for k in np.r_[1.0, np.geomspace(1.0, 0.25, 31)[1:]]:
        cand = slowed(r, float(k))
        m = cand.motion(samples)
        J, et = motion_cost(problem, m)
        ok = _within_bounds(problem, m) and (c.et_max is None or et <= c.et_max * (1 - 1e-6))
        if ok and J < best_J:
            best, best_J = cand, J
    return best, best_J


def effort_aware(problem, path, grid: int, shrink: float) -> Retiming:
    """The re-timing of least J for costs with an effort term or an E/T bound (module doc):
    time-optimal under the torque bounds of the effort-weighted joints lowered by a factor rho
    (8 values of rho in [0.1, 1]), each then slowed uniformly by the best k."""
    w = np.asarray(problem.cost.w, dtype=float)
    w = np.zeros(problem.robot.ntau) if w.size == 0 else w
    best, best_J = None, np.inf
    for rho in np.geomspace(1.0, 0.1, 8):
        scale = np.where(w > 0, rho, 1.0)
        try:
            r = retime(problem, path, grid=grid, shrink=shrink, tau_scale=scale)
        except RetimingError:
            continue
        cand, J = best_slowdown(problem, r)
        if cand is not None and J < best_J:
            best, best_J = cand, J
    if best is None:
        raise RetimingError("no re-timing of the path meets the torque and E/T bounds")
    return best


def _violating_s(problem, r: Retiming, dense: Motion) -> np.ndarray:
    """Path parameters of the dense samples where a torque bound is exceeded by more than half
    the verification's tolerance or Phi < 0: where the grid is too coarse."""
    lim = problem.limits
    ref = np.maximum(np.abs(lim.tau_min), np.abs(lim.tau_max))
    exc = np.max(np.maximum(dense.tau - lim.tau_max, lim.tau_min - dense.tau) / ref, axis=1)
    bad = exc > 0.5 * TAU_RTOL
    if problem.stability:
        c = dynamics.coefficients(problem.robot, dense.q[None], dense.qd[None], dense.qdd[None])
        bad |= c.phi(1.0)[0] < 0.0
    return r.state(dense.t[bad])[0]


def _refined_grid(s: np.ndarray, at: np.ndarray) -> np.ndarray:
    """``s`` with the midpoints of the intervals holding ``at`` and of their neighbours."""
    i = np.clip(np.searchsorted(s, at) - 1, 0, s.size - 2)
    i = np.unique(np.clip(np.r_[i - 1, i, i + 1], 0, s.size - 2))
    return np.union1d(s, 0.5 * (s[i] + s[i + 1]))


def _retime_once(evaluator, path, grid, shrink):
    problem = evaluator.problem
    c = problem.cost
    if c.alpha == 0.0 and c.et_max is None:
        return retime(problem, path, grid=grid, shrink=shrink)
    return effort_aware(problem, path, grid, shrink)


def _retime_stage(evaluator, x, *, grid, verify_opts, refinements: int = 4, say=None):
    """(StageReport, Retiming or None, dense Motion or None).

    The grid is refined (midpoints) where the dense motion exceeds a bound, up to
    ``refinements`` times, then once more with the bounds shrunk by ``RETRY_SHRINK``.
    ``say(text)`` is told every step."""
    say = say or (lambda text: None)
    problem = evaluator.problem
    path = GeometricPath(evaluator.parametrisation, x)
    s_grid, last = grid, ""
    plan = [0.0] * refinements + [RETRY_SHRINK]
    for k, shrink in enumerate(plan):
        size = s_grid if np.isscalar(s_grid) else len(s_grid)
        say(f"re-timing on a grid of {size} points" + (" (bounds shrunk)" if shrink else ""))
        try:
            r = _retime_once(evaluator, path, s_grid, shrink)
        except RetimingError as e:
            return StageReport("retimed", reason=str(e)), None, None
        K = r.s.size
        dense = r.motion(10 * K + 1)
        bad = _violating_s(problem, r, dense)
        if bad.size and k < len(plan) - 1:
            s_grid = _refined_grid(r.s, bad)
            last = f"re-timed motion (grid {K}) exceeds a bound between grid points"
            continue
        say(f"verifying the re-timed motion (T = {r.T:.4f} s, grid {K})")
        rep = verify(problem, dense, mesh_points=K, goal_q=path.goal_q, **verify_opts)
        J, _ = motion_cost(problem, dense)
        if rep.ok:
            return StageReport("retimed", r.T, J, True, "", 0.0, rep), r, dense
        last = f"re-timed motion (grid {K}) {rep.reason}"
        s_grid = r.s
    return StageReport("retimed", reason=last or "re-timing failed"), None, None


def densify(problem, m: Motion, factor: int) -> Motion:
    """``m`` at ``factor`` times its samples (every sample step split in ``factor`` equal
    ones: its own samples are kept), q by quintic Hermite interpolation of (q, qd, qdd) in t,
    torques recomputed by the project's dynamics."""
    from scipy.interpolate import BPoly

    sub = np.arange(factor) / factor
    t = np.r_[(m.t[:-1, None] + np.diff(m.t)[:, None] * sub).ravel(), m.T]
    y = np.stack([m.q, m.qd, m.qdd], axis=1)  # (N, 3, n)
    poly = BPoly.from_derivatives(m.t, y)
    q, qd, qdd = poly(t), poly.derivative(1)(t), poly.derivative(2)(t)
    coef = dynamics.coefficients(problem.robot, q[None], qd[None], qdd[None])
    return Motion(t=t, q=q, qd=qd, qdd=qdd, tau=coef.D_tau[0] + coef.Q_tau[0], T=m.T)


def _collocation_stage(problem, warm: Motion, *, verify_opts, budget, blend: bool = True):
    """StageReport and dense Motion (or None) of the collocation warm-started from ``warm``;
    ``budget`` the keywords of :func:`~wmm_gym.refine.collocation.collocate`'s budget (its
    ``report`` is told the verification too); ``blend`` its first mesh's arm-blended start."""
    say = budget.get("report") or (lambda text: None)
    try:
        from wmm_gym.refine.collocation import collocate
    except ImportError as e:
        return StageReport("collocation", reason=f"collocation unavailable ({e})"), None
    try:
        res = collocate(problem, warm, mesh_tol=1e-3, blend=blend, **budget)
    except Exception as e:  # noqa: BLE001 - a failing stage falls back, with its reason
        why = f"collocation raised {type(e).__name__}: {e}"
        return StageReport("collocation", reason=why), None
    mesh = tuple(res.mesh)
    if res.motion is None:
        why = f"collocation did not converge: {res.message}"
        return StageReport("collocation", reason=why, mesh=mesh), None
    # a converged mesh whose refinement did not settle is still a candidate: the verification
    # decides, and the note stays in the stage's report
    note = "" if res.success else f"accepted unsettled: {res.message}"
    N = int(res.mesh[-1][0]) if res.mesh else len(res.motion)
    factor = max(1, int(np.ceil(10 * N / max(len(res.motion) - 1, 1))))
    dense = densify(problem, res.motion, factor)
    # the collocation's own torques against the project's dynamics at its samples
    lim = problem.limits
    ref = np.maximum(np.abs(lim.tau_min), np.abs(lim.tau_max))
    gap = float(np.max(np.abs(dense.tau[::factor] - res.motion.tau) / ref))
    if not gap <= 1e-4:
        why = f"collocation torques differ from the project's dynamics by {gap:.3g} (relative)"
        return StageReport("collocation", dense.T, float("nan"), False, why, mesh=mesh), None
    # the collocation chooses its own final arm configuration for an MPP goal
    say(f"verifying its motion (T = {dense.T:.4f} s, N = {N})")
    rep = verify(problem, dense, mesh_points=N, **verify_opts)
    if not rep.ok:  # a bound of the dynamics broken by a little: the motion a little slower
        slow = slowed_to_verify(problem, dense, N, verify_opts, rep)
        if slow is not None:
            (dense, rep), k = slow
            note = "; ".join(filter(None, [note, f"slowed by {k:g} to verify"]))
    J, _ = motion_cost(problem, dense)
    if not rep.ok:
        return StageReport("collocation", dense.T, J, False, f"collocation {rep.reason}",
                           verify=rep, mesh=mesh), None
    return StageReport("collocation", dense.T, J, True, note, verify=rep, mesh=mesh), dense


#: uniform slow-downs (T times k) tried on a motion that fails only bounds of the dynamics
SLOWDOWNS = (1.0005, 1.001, 1.002, 1.005, 1.01, 1.02)
_DYNAMIC_CHECKS = frozenset({"torque", "velocity", "acceleration", "stability", "et"})


def slow_motion(problem, m: Motion, k: float) -> Motion:
    """``m`` uniformly slowed: times x k, rates / k, accelerations / k^2, torques recomputed by
    the project's dynamics (the same path, so the geometry is unchanged)."""
    qd, qdd = m.qd / k, m.qdd / (k * k)
    c = dynamics.coefficients(problem.robot, m.q[None], qd[None], qdd[None])
    return Motion(t=m.t * k, q=m.q, qd=qd, qdd=qdd, tau=c.D_tau[0] + c.Q_tau[0], T=m.T * k)


def slowed_to_verify(problem, m: Motion, mesh_points: int, verify_opts, rep):
    """((motion, its report), k) of the least slow-down in :data:`SLOWDOWNS` that verifies
    ``m``, when ``rep`` (its failed verification) names only bounds of the dynamics; else
    None."""
    failed = {k for k, v in rep.margins.items() if not v >= 0}
    if not failed or not failed <= _DYNAMIC_CHECKS:
        return None
    for k in SLOWDOWNS:
        cand = slow_motion(problem, m, k)
        r = verify(problem, cand, mesh_points=mesh_points, **verify_opts)
        if r.ok:
            return (cand, r), k
        if not {n for n, v in r.margins.items() if not v >= 0} <= _DYNAMIC_CHECKS:
            return None
    return None


def _resample(problem, m: Motion, samples: int, retiming: Retiming | None) -> Motion:
    if retiming is not None:
        return retiming.motion(samples)
    if len(m) == samples:
        return m
    t = np.linspace(0.0, m.T, samples)
    from scipy.interpolate import BPoly

    poly = BPoly.from_derivatives(m.t, np.stack([m.q, m.qd, m.qdd], axis=1))
    q, qd, qdd = poly(t), poly.derivative(1)(t), poly.derivative(2)(t)
    tau = np.stack([np.interp(t, m.t, m.tau[:, j]) for j in range(m.tau.shape[1])], 1)
    return Motion(t=t, q=q, qd=qd, qdd=qdd, tau=tau, T=m.T)


@dataclass(frozen=True)
class Budget:
    """The refinement's work budget: counts, so that the result does not depend on the
    machine's speed or load. ``max_iter`` IPOPT iterations per solve; ``total_iter`` and
    ``mesh_levels`` of each start's collocation (None: the collocation's defaults);
    ``max_nodes`` its largest mesh; ``max_seconds`` an optional wall-clock cap on the whole
    refinement (None, the default: none; with one the result depends on the load)."""

    max_iter: int = MAX_ITER
    total_iter: int | None = None
    mesh_levels: int | None = None
    max_nodes: int = 320
    max_seconds: float | None = None

    def collocation(self, seconds_left: float | None, report) -> dict:
        """The keywords of :func:`~wmm_gym.refine.collocation.collocate`."""
        kw = {"max_iter": self.max_iter, "max_nodes": self.max_nodes, "report": report}
        if self.total_iter is not None:
            kw["total_iter"] = self.total_iter
        if self.mesh_levels is not None:
            kw["mesh_levels"] = self.mesh_levels
        if seconds_left is not None:
            kw["max_seconds"] = max(seconds_left, 1.0)
        return kw


def refine_one(
    evaluator,
    x: np.ndarray,
    *,
    collocation: bool = True,
    grid: int = GRID,
    budget: Budget = Budget(),
    samples: int = OUTPUT_SAMPLES,
    forward: bool = True,
    report=None,
    deadline: float | None = None,
    infeasible: bool = False,
    retimed: dict | None = None,
    keep=None,
    blend: bool = True,
) -> Refined:
    """Refine one candidate ``x`` (see the module and :func:`refine`): re-time, collocate,
    verify. ``report(text)`` is told every step; ``deadline`` (perf_counter time) the clock
    cap's end, if any; ``infeasible``: refine an infeasible candidate too (its path re-timed:
    a non-uniform timing may meet the bounds where no uniform scaling does; a start built from
    a route rather than found by the search); ``retimed``: a dict that keeps the re-timing
    stage by candidate, so that a candidate refined again (in full after its screening) is
    not re-timed and verified again; ``keep(motion, stage, T, J)`` is told every stage
    verified and better than the RPA candidate (its motion at ``samples`` uniform times);
    ``blend`` False: the collocation's first mesh keeps the re-timed arm motion (a start whose
    arm motion is the point of it: :func:`~wmm_gym.refine.collocation.collocate`)."""
    say = report or (lambda text: None)
    x = np.asarray(x, dtype=float)
    problem = evaluator.problem
    e = evaluator.certify(x)  # the RPA score as reported everywhere: certified
    rpa = rpa_motion(evaluator, x, samples)
    rpa_T, rpa_J = float(e.T[0]), float(e.J[0])
    stages = {"rpa": StageReport("rpa", rpa_T, rpa_J, bool(e.feasible[0]),
                                 "" if e.feasible[0] else "RPA candidate infeasible")}
    if not e.feasible[0] and not infeasible:
        say("RPA candidate infeasible: nothing to refine")
        return Refined("rpa", rpa_T, rpa_J, "the RPA candidate is infeasible: nothing to refine",
                       rpa, rpa, rpa_T, rpa_J, x, stages)
    say(f"RPA T = {rpa_T:.4f} s, J = {rpa_J:.4f}" if e.feasible[0] else
        "RPA candidate infeasible: its path re-timed")
    opts = {"forward": forward}
    best = ("rpa", rpa_J if e.feasible[0] else np.inf, rpa, None)
    reasons = []
    t0 = time.perf_counter()
    key = (x.tobytes(), repr(grid), forward)
    if retimed is not None and key in retimed:
        rep, r, dense = retimed[key]
        say("re-timed as before")
    else:
        rep, r, dense = _retime_stage(evaluator, x, grid=grid, verify_opts=opts, say=say)
        rep = _timed(rep, t0)
        if retimed is not None:
            retimed[key] = rep, r, dense
    if rep.ok and not rep.J < best[1]:
        rep = _replace(rep, ok=False, reason=f"re-timed J {rep.J:.4f} not below RPA's {rpa_J:.4f}")
    stages["retimed"] = rep
    if rep.ok and keep is not None:  # before anything a Ctrl-C could cut short
        keep(_resample(problem, dense, samples, r), "retimed", rep.T, rep.J)
    say(f"re-timed T = {rep.T:.4f} s" + (" (verified)" if rep.ok else f": {rep.reason}"))
    if rep.ok:
        best = ("retimed", rep.J, dense, r)
    else:
        reasons.append(rep.reason)
    if collocation and not (best[0] == "rpa" and not e.feasible[0]):  # no motion to warm-start
        t0 = time.perf_counter()
        warm = best[2] if best[0] == "retimed" else rpa
        left = None if deadline is None else deadline - t0
        crep, cdense = _collocation_stage(
            problem, warm, verify_opts=opts,
            budget=budget.collocation(left, lambda text: say(f"collocation {text}")),
            blend=blend,
        )
        crep = _timed(crep, t0)
        if crep.ok and not crep.J < best[1]:
            why = f"collocation J {crep.J:.4f} not below {best[0]}'s {best[1]:.4f}"
            crep = _replace(crep, ok=False, reason=why)
        stages["collocation"] = crep
        if crep.ok and keep is not None:
            keep(_resample(problem, cdense, samples, None), "collocation", crep.T, crep.J)
        say(f"collocation T = {crep.T:.4f} s" + (" (verified)" if crep.ok else
                                                  f": {crep.reason}"))
        if crep.ok:
            best = ("collocation", crep.J, cdense, None)
        else:
            reasons.append(crep.reason)
    name, J, m, r_best = best
    motion = rpa if name == "rpa" else _resample(problem, m, samples, r_best)
    return Refined(name, float(motion.T), float(J), "; ".join(reasons), motion, rpa, rpa_T,
                   rpa_J, x, stages)


def refine(
    evaluator,
    x: np.ndarray,
    *,
    collocation: bool = True,
    grid: int = GRID,
    budget: Budget = Budget(),
    samples: int = OUTPUT_SAMPLES,
    forward: bool = True,
    starts=(),
    report=None,
    keep=None,
    collocated: int | None = None,
) -> Refined:
    """Refine the RPA candidate ``x`` of ``evaluator`` and the other ``starts`` (see the
    module); the best verified result.

    Parameters
    ----------
    evaluator : :class:`wmm_gym.rpa.evaluator.Evaluator` of the problem.
    x : (d,) the RPA candidate (feasible: else nothing is refined and the reason says so).
    collocation : run the collocation stage.
    grid : re-timing grid points.
    budget : :class:`Budget`, the work (and optional clock) budget; every start gets the
        collocation's budget in full.
    samples : samples of the returned motions (uniform in t, at least 1,000 for output).
    forward : run the forward simulation in the verification.
    starts : other candidates to refine the same way: (label, x) in ``evaluator``'s
        parametrisation, or :class:`~wmm_gym.refine.starts.Start` (label, x, its own evaluator,
        kind, route: other routes, arm branches, members of the search's archive,
        :func:`~wmm_gym.refine.starts.candidates`). With the collocation and several starts,
        each (``x`` too) is first collocated on its first mesh alone, and the one of least
        first-mesh T is refined in full (the basin shows on the first mesh; the refined meshes
        cost most): one full refinement whatever the number of starts. The one of least
        verified J is returned, ``x`` first on ties.
    report : called with one line per refinement step (start, stage, mesh size, T).
    keep : called with a :class:`Verified` for every stage verified on the way (better than
        its start's RPA candidate), so that a caller interrupted mid-refinement still holds
        the best verified motion so far.
    collocated : with the collocation, the starts are taken in order until this many (``x``
        included) have reached the collocation; a start whose path admits no timing (its
        re-timing fails, in a moment) does not count, and the later ones are recorded as not
        refined. None: every start.

    Returns
    -------
    Refined
        Its ``rpa``, ``rpa_T``, ``rpa_J`` are ``x``'s (the search's answer), its ``x`` the
        accepted start's (in that start's parametrisation: its record gives the route), its
        ``starts`` one record per start (:meth:`Refined.summary`).
    """
    all_starts = [_start(("search best", x), evaluator)] + [_start(s, evaluator) for s in starts]
    deadline = None if budget.max_seconds is None else time.perf_counter() + budget.max_seconds
    t_start = time.perf_counter()
    screen = collocation and len(all_starts) > 1
    results = []
    runs = []
    reached = 0  # starts that reached the collocation
    for k, (label, xs, ev_k, about) in enumerate(all_starts):
        tag = f"start {k + 1}/{len(all_starts)} ({label})"
        if deadline is not None and time.perf_counter() >= deadline and results:
            results.append((label, None, f"not refined: the {budget.max_seconds:g} s cap spent"))
            runs.append(None)
            continue
        if collocation and collocated is not None and reached >= collocated:
            results.append((label, None, f"not refined: {collocated} starts collocated before it"))
            runs.append(None)
            continue

        def say(text, tag=tag):
            if report is not None:
                report(f"{tag}: {text} ({time.perf_counter() - t_start:.0f} s)")

        def kept(motion, stage, T, J, label=label):
            if keep is not None:
                keep(Verified(stage, float(T), float(J), motion, label))

        kw = {"collocation": collocation, "grid": grid, "samples": samples,
              "forward": forward, "report": say, "deadline": deadline, "infeasible": k > 0,
              "retimed": {}, "keep": kept,  # retimed: this start's own, for its full refinement
              # a swung arm is the point of its start: not blended away on the first mesh
              "blend": about["kind"] != "swing"}
        runs.append((ev_k, xs, kw))
        # with several starts each is screened on its first mesh (the basin shows there; the
        # refined meshes cost most), and only the best of them is refined in full below
        once = replace(budget, mesh_levels=0) if screen else budget
        results.append((label, refine_one(ev_k, xs, budget=once, **kw), ""))
        reached += "collocation" in results[-1][1].stages
    if screen:
        results = _refine_best_screened(results, runs, budget)
    first = results[0][1]
    chosen = first
    for _, R, _ in results[1:]:
        if R is not None and R.stage != "rpa" and R.J < chosen.J:
            chosen = R
    records = []
    for (label, R, why), (*_, about) in zip(results, all_starts, strict=True):
        rec = {"start": label, **about, "accepted": R is chosen}
        if R is not None:
            rec.update({f"T_{k}": _finite(st.T) for k, st in R.stages.items()})
            rec.update({"stage": R.stage, "T": _finite(R.T), "J": _finite(R.J)})
            if R is not chosen and not why:
                why = (f"nothing verified beyond its RPA candidate ({R.reason})"
                       if R.stage == "rpa" else
                       f"J {R.J:.4f} not below the accepted {chosen.J:.4f}")
        rec["reason"] = "" if R is chosen else why
        records.append(rec)
    return _replace(chosen, rpa=first.rpa, rpa_T=first.rpa_T, rpa_J=first.rpa_J,
                    starts=tuple(records))


def _refine_best_screened(results, runs, budget: Budget) -> list:
    """``results`` with the start of least first-mesh T (the first on ties) refined in full,
    the others' reasons saying why not; unchanged when no first mesh converged (a full
    refinement starts with the same first mesh)."""
    T = [_first_mesh_T(R) if R is not None else float("inf") for _, R, _ in results]
    if not np.isfinite(min(T)):
        return results
    k = int(np.argmin(T))
    ev_k, xs, kw = runs[k]
    kw["report"](f"its first mesh (T = {T[k]:.4f} s) is the best of the starts': refined in full")
    out = list(results)
    out[k] = (results[k][0], refine_one(ev_k, xs, budget=budget, **kw), "")
    for i, (label, R, why) in enumerate(results):
        if i != k and R is not None and not why:
            out[i] = (label, R, f"first mesh T {T[i]:.4f} s not below {results[k][0]}'s "
                                f"{T[k]:.4f} s: not refined further")
    return out


def _start(s, evaluator) -> tuple:
    """(label, x, evaluator, record fields) of a start given as (label, x) or as a
    :class:`~wmm_gym.refine.starts.Start` (its own evaluator, kind and route)."""
    label, xs, *rest = s
    own = rest[0] if rest and rest[0] is not None else evaluator
    kind = rest[1] if len(rest) > 1 else ("search" if label == "search best" else "archive")
    about: dict = {"kind": kind}
    if len(rest) > 2 and rest[2] is not None:  # the route its x's corridor follows
        about["milestones"] = np.asarray(rest[2], dtype=float).tolist()
    return str(label), np.asarray(xs, dtype=float), own, about


def _first_mesh_T(R: Refined) -> float:
    """T of the first mesh the collocation solved for ``R`` (inf when none)."""
    st = R.stages.get("collocation")
    return float(st.mesh[0][1]) if st is not None and st.mesh else float("inf")


def _finite(v: float) -> float | None:
    return float(v) if np.isfinite(v) else None


def _replace(rep: StageReport, **kw) -> StageReport:
    return replace(rep, **kw)


def _timed(rep: StageReport, t0: float) -> StageReport:
    return _replace(rep, seconds=time.perf_counter() - t0)
