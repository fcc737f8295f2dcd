"""Multi-task batched evaluation: B candidates of B different tasks of one family in one call.

Tasks of a family (:mod:`wmm_gym.tasks.families`) share the robot, the limits, the cost, the
stability setting and the node counts; they differ by their start, goal, obstacles and
corridor boxes. So of the evaluator's stages (:mod:`wmm_gym.rpa.evaluator`) only two depend on
the task:

- decoding x into control points (the corridor boxes, the start and goal): one call with each
  row's task's boxes, start and goal gathered (MPP goals decoded per task on its rows);
- the collision test (the obstacles): one pass, each task's obstacles against its own rows
  (:func:`wmm_gym.geometry.collision.group_margins`).

Everything else (the sampled profiles from the control points, the profiles at the knot
crossings, the batched dynamics, the clipping and the graded cost) runs once on the whole
(B, ...) batch with the first task's evaluator, whose bases, limits and clipper are those of
every task. Every stage computes each row independently of the others, so a row of a
multi-task batch is bit-for-bit the evaluation of that candidate by its own task's evaluator
(the tests check it).
"""

from __future__ import annotations

import functools
import threading
import weakref
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from wmm_gym.geometry import collision
from wmm_gym.rpa import certify as _certify
from wmm_gym.rpa import threads
from wmm_gym.rpa.evaluation import concatenate
from wmm_gym.rpa.evaluator import INFEASIBLE_COST, Evaluation, Evaluator
from wmm_gym.rpa.profiles import ControlPoints, Parametrisation, Profiles, assemble

Groups = list[tuple[int, np.ndarray]]  # (task, its rows) for every task of a batch

_REPORT_FIELDS = (
    "obstacle_margin",
    "floor_margin",
    "self_margin",
    "margin",
    "collides",
    "sample_margin",
    "max_step",
)


def _signature(ev: Evaluator) -> tuple[Any, ...]:
    """What must agree between the evaluators of one multi-task batch."""
    par, p = ev.parametrisation, ev.problem
    return (
        ev.robot.name,
        par.dim,
        par.nm,
        par.np_,
        par.na_nodes,
        par.is_mpp,
        par.free_vars,
        par.xi.size,
        tuple(par.path_knots()),
        p.stability,
        p.limits,
        p.cost,
        p.discretisation.collision_stride,
    )


def compatible(a: Evaluator, b: Evaluator) -> bool:
    """True when candidates of ``a``'s and ``b``'s tasks can share one multi-task batch: their
    :func:`_signature` agree (each evaluator's class of equal signatures found once)."""
    return a is b or _family(a) == _family(b)


def _family(ev: Evaluator) -> int:
    """The index of ``ev``'s signature among the distinct signatures met so far."""
    hit = _FAMILY.get(ev)
    if hit is None:
        sig = _signature(ev)
        with _FAMILY_LOCK:
            for k, known in enumerate(_SIGNATURES):
                if all(_equal(x, y) for x, y in zip(sig, known, strict=True)):
                    hit = k
                    break
            else:
                hit = len(_SIGNATURES)
                _SIGNATURES.append(sig)
            _FAMILY[ev] = hit
    return hit


_FAMILY: weakref.WeakKeyDictionary[Evaluator, int] = weakref.WeakKeyDictionary()
_SIGNATURES: list[tuple[Any, ...]] = []  # one per family met (a handful per process)
_FAMILY_LOCK = threading.Lock()


def merge_evaluations(parts: Sequence[tuple[Evaluation, np.ndarray]], n: int) -> Evaluation:
    """One :class:`Evaluation` of ``n`` rows from ``(evaluation, rows)`` parts (rows (k,)
    indices into the result)."""
    out: dict[str, Any] = {"margins": {}, "violations": {}}
    fields = ["cost", "T", "J", "feasible"]
    if all(ev.T_eval is not None for ev, _ in parts):
        fields.append("T_eval")
    for ev, rows in parts:
        for f in fields:
            v = getattr(ev, f)
            out.setdefault(f, np.empty(n, dtype=v.dtype))[rows] = v
        for d in ("margins", "violations"):
            for k, v in getattr(ev, d).items():
                out[d].setdefault(k, np.empty(n, dtype=v.dtype))[rows] = v
    return Evaluation(**out)


def _equal(x: Any, y: Any) -> bool:
    try:
        return bool(x == y)
    except ValueError:  # dataclasses holding arrays
        return all(
            np.array_equal(np.asarray(getattr(x, f)), np.asarray(getattr(y, f)))
            for f in x.__dataclass_fields__
        )


class MultiTaskEvaluator:
    """Batched RPA fitness over tasks of one family.

    Parameters
    ----------
    evaluators : the tasks' evaluators (all :func:`compatible` with the first; ``ValueError``
        otherwise).
    check : False skips the compatibility check (the caller has made it).

    ``evaluate(X, tasks)`` evaluates row i of ``X`` (B, d) with ``evaluators[tasks[i]]`` and
    returns one :class:`~wmm_gym.rpa.evaluator.Evaluation` of B rows, equal to the per-task
    evaluations.
    """

    def __init__(self, evaluators: Sequence[Evaluator], check: bool = True):
        self.evaluators = list(evaluators)
        if not self.evaluators:
            raise ValueError("MultiTaskEvaluator needs at least one evaluator")
        ref = self.evaluators[0]
        for k, ev in enumerate(self.evaluators[1:], start=1):
            if check and not compatible(ref, ev):
                raise ValueError(
                    f"evaluator {k} ({ev.problem.id!r}) is not of the family of evaluator 0 "
                    f"({ref.problem.id!r}): robot, limits, cost, stability and node counts "
                    "must agree"
                )
        self.reference = ref
        self.dim = ref.dim

    def evaluate(
        self, X: np.ndarray, tasks: Sequence[int] | np.ndarray, certify: bool = False
    ) -> Evaluation:
        """Evaluate candidates ``X`` (B, d), row i for task ``tasks[i]`` (indices into
        ``evaluators``). ``certify``: T, J and cost of the feasible rows certified between
        samples, all rows in one batch (reusing the evaluation's profiles), equal to each task's
        :meth:`Evaluator.certify` of its rows: the certification depends on a task only through
        the candidates' control points and profiles."""
        X, tasks = self._check(X, tasks)
        ref = self.reference
        parts = threads.chunks(len(X), ref.threads)
        if len(parts) == 1:
            groups = _groups(tasks)
            return self._rest(X, *self._profiles(X, tasks, groups),
                              lambda q: self._collide(q, groups), certify)  # fmt: skip
        if certify:
            ref.certifier  # noqa: B018 - built before the threads use it
        # the profiles, then the rest, per chunk of rows on threads (each row's numbers are its
        # own); the collision test of the whole batch between them (each task's refinement of
        # doubtful steps shares one budget over all its rows)
        profiles = threads.run(lambda r: self._profiles(X[r], tasks[r], _groups(tasks[r])), parts)
        q = np.concatenate([prof.q[:, ref._collision_rows] for _, prof, _ in profiles])
        report = self._collide(q, _groups(tasks))

        def rest(k: int) -> Evaluation:
            rows = parts[k]
            return self._rest(X[rows], *profiles[k],
                              lambda q: collision.report_rows(report, rows), certify)  # fmt: skip

        return concatenate(threads.run(rest, list(range(len(parts)))))

    def _rest(self, X: np.ndarray, cp: ControlPoints, prof: Profiles, knots: Profiles,
              collide: Callable[[np.ndarray], collision.CollisionReport],
              certify: bool) -> Evaluation:  # fmt: skip
        """The evaluation of the rows of these profiles after them (``collide`` their collision
        test), certified if ``certify``."""
        ref = self.reference
        coef = _certify.base_coefficients(ref.robot, prof, knots, ref.coefficients)
        ev = ref._evaluate_profiles(prof, knots, collide=collide, coef=coef)
        if not certify:
            return ev
        certifier = ref.certifier

        def certificate(rows: np.ndarray) -> _certify.Certificate:
            # the evaluation's knots and coefficients of these rows: the values the
            # certification would compute (row by row), computed once
            rows_prof = _certify.take_rows(prof, rows, shared=("xi",))
            return certifier.controls(
                _certify.take_rows(cp, rows), rows_prof, _certify.take_rows(knots, rows),
                _certify.coefficient_rows(coef, rows),
            )  # fmt: skip

        out: Evaluation = _certify.certified(certifier, X, ev, INFEASIBLE_COST, certificate)
        return out

    def _collide(self, q: np.ndarray, groups: Groups) -> collision.CollisionReport:
        """Collision margins of paths ``q``, the rows of each task by its collision model:
        the tasks sharing the first one's robot and floor in one
        :func:`~wmm_gym.geometry.collision.group_margins` call, any other on its own (the
        same numbers either way)."""
        models = [self.evaluators[u].collision_model for u, _ in groups]
        together = [k for k, m in enumerate(models) if collision.same_robot_and_floor(models[0], m)]
        if len(together) == len(groups):
            return collision.group_margins(models, [(k, r) for k, (_, r) in enumerate(groups)], q)
        rows = np.concatenate([groups[k][1] for k in together])
        local = np.cumsum([0] + [len(groups[k][1]) for k in together])
        parts = [(collision.group_margins(
            models, [(k, np.arange(local[i], local[i + 1])) for i, k in enumerate(together)],
            q[rows]), rows)]
        alone = sorted(set(range(len(groups))) - set(together))
        parts += [(models[k].margins(q[groups[k][1]]), groups[k][1]) for k in alone]
        out: dict[str, np.ndarray] = {}
        for rep, r in parts:
            for f in _REPORT_FIELDS:
                v = getattr(rep, f)
                if f not in out:
                    out[f] = np.empty((len(q),) + v.shape[1:], dtype=v.dtype)
                out[f][r] = v
        return collision.CollisionReport(**out)

    def _check(self, X: Any, tasks: Any) -> tuple[np.ndarray, np.ndarray]:
        X = self.reference._check(X)
        tasks = np.asarray(tasks, dtype=int).reshape(-1)
        if tasks.shape != (len(X),):
            raise ValueError(f"tasks must have shape ({len(X)},), got {tasks.shape}")
        if np.any((tasks < 0) | (tasks >= len(self.evaluators))):
            raise ValueError(f"task indices must be in [0, {len(self.evaluators)}), got {tasks}")
        return X, tasks

    def _profiles(self, X: np.ndarray, tasks: np.ndarray,
                  groups: Groups) -> tuple[ControlPoints, Profiles, Profiles]:
        """Control points (decoded by each row's task), profiles on the default grid and at
        the knots: by the compiled kernels when the reference evaluator is compiled (each
        row's task's constants gathered in the kernels: the bits of its own evaluator)."""
        goal = self._goals(X, tasks, groups)
        ref = self.reference
        if ref.backend == "compiled":
            out: tuple[ControlPoints, Profiles, Profiles] = ref._compiled_profiles(
                X, (tasks, self._task_constants), tuple(goal))
            return out
        starts = np.stack([self.evaluators[t].parametrisation.start for t in tasks])
        cp = self._decode(X, tasks, starts, goal)
        prof = _sample(ref.parametrisation, cp, starts)
        return cp, prof, ref.parametrisation.at_knots(cp, prof)

    @functools.cached_property
    def _task_constants(self) -> tuple[np.ndarray, ...]:
        """The compiled kernels' constants of every task (``task_constants``), stacked once
        from those each task's compiled evaluator holds."""
        own = [ev._compiled_profiles._own for ev in self.evaluators]
        return tuple(np.concatenate(parts) for parts in zip(*own, strict=True))

    def _goals(self, X: np.ndarray, tasks: np.ndarray,
               groups: Groups) -> list[np.ndarray]:  # fmt: skip
        """(goal_q, ee_goal, residual) of the rows, each by its task: fixed ones gathered, MPP
        ones decoded on the task's rows."""
        pars = [ev.parametrisation for ev in self.evaluators]
        ref = self.reference.parametrisation
        L = ref.layout
        if ref.is_mpp:
            goal: list[np.ndarray] = [np.empty((len(X), ref.nq)), np.empty((len(X), 6)),
                                      np.empty((len(X), 3))]  # fmt: skip
            for u, rows in groups:
                part = pars[u].goal.decode(X[rows][:, L.goal_arm], X[rows][:, L.goal_ee])
                for whole, v in zip(goal, part, strict=True):
                    whole[rows] = v
        else:
            goal = [np.stack([pars[t].nominal_goal_q for t in tasks]),
                    np.stack([pars[t].nominal_ee for t in tasks]),
                    np.zeros((len(X), 3))]  # fmt: skip
        return goal

    def _decode(self, X: np.ndarray, tasks: np.ndarray, starts: np.ndarray,
                goal: list[np.ndarray]) -> ControlPoints:
        """Control points of the rows, each by its task: one
        :meth:`~wmm_gym.rpa.profiles.Parametrisation.controls` call with the tasks' corridor
        boxes, ``starts`` (one per row) and goals (:meth:`_goals`) gathered per row."""
        pars = [ev.parametrisation for ev in self.evaluators]
        ref = self.reference.parametrisation
        lo, hi, p1 = (np.stack([getattr(p, f) for p in pars])[tasks]
                      for f in ("box_lo", "box_hi", "p1"))  # fmt: skip
        d1 = np.array([p.d1 for p in pars])[tasks, None]
        return ref.controls(X, lo, hi, starts, p1, d1, *goal)


def _groups(tasks: np.ndarray) -> Groups:
    """(task, its rows) for every task of ``tasks``."""
    return [(int(u), np.flatnonzero(tasks == u)) for u in np.unique(tasks)]


def _sample(par: Parametrisation, cp: ControlPoints, starts: np.ndarray) -> Profiles:
    """``par.sample(cp)`` on the default grid with a start configuration per row
    (``starts`` (B, 3 + na)): the only task-dependent step of sampling is the heading's branch,
    made continuous from each row's start heading exactly as
    :meth:`~wmm_gym.rpa.profiles.Parametrisation.sample` does."""
    xi, A, at0, at1 = par._grid
    lam, lam_xi, lam_xixi = par._lambda(cp.motion[:, 1:-1], A, at0, at1)
    P = par.platform.derivatives(cp.platform, lam)
    theta = np.unwrap(np.arctan2(P[1, 1], P[1, 0]), axis=1)
    theta += starts[:, 2:3] - theta[:, :1]
    return assemble(par.arm, cp, xi, lam, lam_xi, lam_xixi, P, theta)


def certified_batch(
    evaluators: Sequence[Evaluator], index: np.ndarray, X: np.ndarray
) -> Evaluation:
    """The certified evaluation of ``X`` (B, d), row i by ``evaluators[index[i]]``: one
    evaluator call for a single task, else one multi-task call (its rows cut between the first
    evaluator's ``threads``, :mod:`wmm_gym.rpa.threads`); evaluators that cannot share a batch
    with the first are called on their own rows and merged (the results agree)."""
    ref = evaluators[0]
    if len(evaluators) == 1:
        return ref.certify(X)
    if all(e is ref or compatible(ref, e) for e in evaluators):
        return MultiTaskEvaluator(evaluators, check=False).evaluate(X, index, certify=True)
    groups = ((e, np.flatnonzero(index == k)) for k, e in enumerate(evaluators))
    parts = [(e.certify(X[rows]), rows) for e, rows in groups if rows.size]
    return merge_evaluations(parts, len(X))
