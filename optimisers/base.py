"""One ask/tell contract for every search method, the result types and the driver.

Every method searches the box ``[-1, 1]^d`` of the evaluator's decision vector and is a peer of
the others: the same evaluator, the same budget counted in evaluations (rows of ``x`` passed to
``evaluator.evaluate``), the same starting point and the same result type (STYLE item 7, after
pycma's ``OOOptimizer`` and nevergrad's ``base.py``).

- :class:`Optimiser`: public :meth:`~Optimiser.ask` / :meth:`~Optimiser.tell` validate and count;
  each method implements the small core ``_ask(n)``, ``_tell(X, costs)`` (and ``_batch_size``).
- :class:`Recorder`: the accounting of one run (incumbent, :class:`History`, wall time), reusable
  by drivers other than :func:`minimize` (e.g. an RL adapter) so every method reports alike.
- :func:`minimize`: the driver loop: ask, evaluate (one evaluator call per ask), tell, record,
  call back; it stops exactly at the budget (the last ask is truncated to what remains).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Mapping
from typing import Any, ClassVar, Protocol, cast

import numpy as np

from optimisers.registry import get as _get_factory
from optimisers.results import History as History  # re-exported: optimisers.base.History
from optimisers.results import Progress as Progress
from optimisers.results import Result as Result
from wmm_gym.rpa.candidates import candidates

BOX_TOLERANCE = 1e-9
"""Points at most this far outside ``[-1, 1]`` are clipped; farther ones are an error."""

MEMORY_LIMIT = 1 << 30
"""Bytes (1 GiB) one evaluator call of a batch may take, by :func:`candidate_bytes`'s estimate:
options asking for larger batches (``popsize``, ``batch``, ``n_envs``) are refused before the
method is built (a population of 10^8 would otherwise grow until the machine runs out)."""

BATCH_OPTIONS = ("batch", "popsize", "n_envs")
"""Options that are numbers of candidates evaluated together (one evaluator call)."""

RESERVED_OPTIONS = ("budget", "seed", "x0", "callback")
"""Arguments of :func:`minimize` itself, never options of a method."""


class EvaluatorLike(Protocol):
    """What the optimisers rely on from ``wmm_gym.rpa.evaluator.Evaluator``."""

    @property
    def dim(self) -> int: ...

    @property
    def problem(self) -> Any: ...

    def initial_guess(self) -> np.ndarray: ...

    def evaluate(self, X: np.ndarray) -> Any: ...


# --------------------------------------------------------------------------------------------
# The ask/tell contract
# --------------------------------------------------------------------------------------------


def _check_count(what: str, value: Any, minimum: int = 1) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{what} must be an integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise ValueError(f"{what} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _check_seed(seed: Any) -> int | None:
    if seed is None:
        return None
    return _check_count("seed", seed, minimum=0)


class Optimiser:
    """Base class of every search method over ``[-1, 1]^dim``.

    Parameters
    ----------
    dim : int
        Dimension d of the decision vector.
    x0 : (d,) array in [-1, 1], optional
        Starting point; every method's first asked point is ``x0``. Default: the centre 0.
    seed : int >= 0, optional
        Seed of the method's ``numpy.random.Generator`` (``self.rng``); the same seed gives the
        same sequence of asked points for the same told costs. None: fresh entropy.
    budget : int >= 1, optional
        Evaluations the run will use, for methods whose schedule depends on it (the annealing
        of ``sa``); None when unknown.
    **options
        The method's options: the keys of its ``defaults``; any other is a ``ValueError``.

    Notes
    -----
    Public protocol: ``X = opt.ask(n)`` returns ``(n, d)`` points in the box (``n`` defaults to
    :attr:`batch_size`); ``opt.tell(X, costs)`` gives back the costs ``(n,)`` of exactly that
    batch. Asks and tells alternate. :attr:`evaluations` counts the told points and
    :attr:`best_x`, :attr:`best_cost` track the lowest told cost.

    Subclasses set ``name`` and ``defaults`` and implement ``_ask(n) -> (n, d)`` (points in the
    box), ``_tell(X, costs)`` (X is the batch of the last ``_ask``) and, if their natural batch
    is not one point, ``_batch_size()``; ``_max_ask()`` bounds ``n`` when it must (e.g. the rest
    of a generation). When ``_tell`` runs, :attr:`evaluations` does not yet include the batch.
    """

    name: ClassVar[str] = "optimiser"
    defaults: ClassVar[Mapping[str, Any]] = {}

    def __init__(
        self,
        dim: int,
        *,
        x0: Any = None,
        seed: int | None = None,
        budget: int | None = None,
        **options: Any,
    ) -> None:
        self.dim = _check_count("dim", dim)
        self.x0 = (np.zeros(self.dim) if x0 is None else
                   candidates(x0, self.dim, what="x0", tolerance=BOX_TOLERANCE, single=True))
        self.x0.setflags(write=False)
        self.seed = _check_seed(seed)
        self.budget = None if budget is None else _check_count("budget", budget)
        self.rng = np.random.default_rng(self.seed)
        unknown = sorted(set(options) - set(self.defaults))
        if unknown:
            raise ValueError(
                f"unknown option{'s' if len(unknown) > 1 else ''} "
                f"{', '.join(repr(k) for k in unknown)} for optimiser {self.name!r}; "
                f"valid options: {', '.join(sorted(self.defaults)) or '(none)'}"
            )
        self.options: dict[str, Any] = {**self.defaults, **options}
        self.evaluations = 0
        self.best_x: np.ndarray | None = None
        self.best_cost = math.inf
        self._pending: np.ndarray | None = None

    # -- public contract ---------------------------------------------------------------------

    @property
    def batch_size(self) -> int:
        """The method's natural number of points for the next :meth:`ask` (>= 1)."""
        n = int(self._batch_size())
        if n < 1:
            raise RuntimeError(f"{self.name}._batch_size() returned {n}, expected >= 1")
        return n

    def ask(self, n: int | None = None) -> np.ndarray:
        """The next ``(n, d)`` points to evaluate, in ``[-1, 1]^d``."""
        if self._pending is not None:
            raise RuntimeError(
                f"{self.name}: ask() called again before tell() of the previous "
                f"{len(self._pending)} points"
            )
        n = self.batch_size if n is None else _check_count("n", n)
        limit = self._max_ask()
        if limit is not None and n > limit:
            raise ValueError(
                f"{self.name}: ask(n) can return at most {limit} points now (the rest of the "
                f"current generation), got n={n}"
            )
        X = np.array(self._ask(n), dtype=float)
        if X.shape != (n, self.dim) or not np.isfinite(X).all():
            raise RuntimeError(f"{self.name}._ask({n}) returned a bad array of shape {X.shape}")
        if np.abs(X).max(initial=0.0) > 1.0 + BOX_TOLERANCE:
            raise RuntimeError(f"{self.name}._ask({n}) returned points outside [-1, 1]")
        X = np.asarray(np.clip(X, -1.0, 1.0))
        X.setflags(write=False)
        self._pending = X
        return X.copy()

    def tell(self, X: Any, costs: Any) -> None:
        """Report ``costs`` ``(n,)`` (finite) of the batch ``X`` ``(n, d)`` of the last ask."""
        pending = self._pending
        if pending is None:
            raise RuntimeError(f"{self.name}: tell() called without a pending ask()")
        X = np.asarray(X, dtype=float)
        if X.shape != pending.shape or not np.array_equal(X, pending):
            raise ValueError(
                f"{self.name}: tell() must receive the {pending.shape} batch of the last ask(), "
                f"unchanged; got an array of shape {X.shape}"
            )
        costs = np.array(costs, dtype=float)
        if costs.shape != (len(pending),):
            raise ValueError(
                f"{self.name}: costs must have shape ({len(pending)},), got {costs.shape}"
            )
        bad = ~np.isfinite(costs)
        if bad.any():
            raise ValueError(
                f"{self.name}: costs must be finite, got {costs[bad][:5]} at rows "
                f"{np.flatnonzero(bad)[:5].tolist()}"
            )
        self._commit(costs)

    def _commit(self, costs: np.ndarray) -> None:
        """:meth:`tell` after its checks: ``costs`` (n,) finite float of the pending batch.
        :func:`minimize` calls this directly with the costs its :class:`Recorder` checked
        (validated once, where the evaluator's result enters)."""
        pending = self._pending
        if pending is None:
            raise RuntimeError(f"{self.name}: tell() without a pending ask()")
        self._tell(pending, costs)
        self._pending = None
        self.evaluations += len(costs)
        i = int(np.argmin(costs))
        if costs[i] < self.best_cost:
            self.best_cost, self.best_x = float(costs[i]), pending[i].copy()

    @classmethod
    def candidates_per_ask(cls, dim: int, options: Mapping[str, Any]) -> int:
        """The largest batch (candidates per evaluator call) the method's ``options`` (its
        defaults overridden) ask for in dimension ``dim``, known before it is built: the
        largest integer among :data:`BATCH_OPTIONS`, 1 when none is set. Values of other
        types count as 1 (the constructor rejects them). A method whose batch follows from
        its options otherwise (scipy's ``popsize`` is per dimension) overrides this."""
        merged = {**cls.defaults, **options}
        sizes = [
            int(v)
            for k in BATCH_OPTIONS
            if isinstance(v := merged.get(k), (int, np.integer)) and not isinstance(v, bool)
        ]
        return max(sizes, default=1)

    # -- core, per method --------------------------------------------------------------------

    def close(self) -> None:
        """Release what the method holds beyond memory (a worker thread, ...); :func:`minimize`
        calls it at the end of a run. Default: nothing."""

    def _batch_size(self) -> int:
        return 1

    def _max_ask(self) -> int | None:
        return None

    def _ask(self, n: int) -> np.ndarray:
        raise NotImplementedError

    def _tell(self, X: np.ndarray, costs: np.ndarray) -> None:
        raise NotImplementedError

    # -- option checks for subclasses -------------------------------------------------------

    def _int_option(self, key: str, minimum: int = 1) -> int:
        value = self.options[key]
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
            value = None
        if value is None or value < minimum:
            raise ValueError(
                f"option {key!r} of optimiser {self.name!r} must be an integer >= {minimum}, "
                f"got {self.options[key]!r}"
            )
        return int(value)

    def _float_option(
        self,
        key: str,
        low: float = -math.inf,
        high: float = math.inf,
        *,
        open_low: bool = False,
        open_high: bool = False,
    ) -> float:
        value = self.options[key]
        ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
            value, (bool, np.bool_)
        )
        if ok:
            value = float(value)
            ok = (
                math.isfinite(value)
                and (value > low if open_low else value >= low)
                and (value < high if open_high else value <= high)
            )
        if not ok:
            interval = f"{'(' if open_low else '['}{low}, {high}{')' if open_high else ']'}"
            raise ValueError(
                f"option {key!r} of optimiser {self.name!r} must be a number in {interval}, "
                f"got {self.options[key]!r}"
            )
        return float(value)

    def _choice_option(self, key: str, choices: tuple[str, ...]) -> str:
        value = self.options[key]
        if value not in choices:
            raise ValueError(
                f"option {key!r} of optimiser {self.name!r} must be one of "
                f"{', '.join(map(repr, choices))}, got {value!r}"
            )
        return str(value)

    def _uniform(self, n: int) -> np.ndarray:
        """``(n, d)`` points uniform in the box."""
        return self.rng.uniform(-1.0, 1.0, size=(n, self.dim))


# --------------------------------------------------------------------------------------------
# Accounting and driver
# --------------------------------------------------------------------------------------------


def _evaluation_fields(evaluation: Any, n: int) -> tuple[np.ndarray, ...]:
    """``cost, T, J, feasible`` ``(n,)`` of an evaluator's result, checked."""
    out = []
    for name, dtype in (("cost", float), ("T", float), ("J", float), ("feasible", bool)):
        try:
            array = np.asarray(getattr(evaluation, name), dtype=dtype)
        except AttributeError:
            raise ValueError(f"the evaluator's result has no field {name!r}") from None
        if array.shape != (n,):
            raise ValueError(
                f"the evaluator returned {name} of shape {array.shape} for {n} candidates, "
                f"expected ({n},)"
            )
        out.append(array)
    bad = ~np.isfinite(out[0])
    if bad.any():
        raise ValueError(
            f"the evaluator returned non-finite costs {out[0][bad][:5]} at rows "
            f"{np.flatnonzero(bad)[:5].tolist()}"
        )
    return tuple(out)


class Recorder:
    """Accounting of one run: the incumbent, the :class:`History` and the wall time.

    The recorder is the one count of the run's budget: :attr:`evaluations` is the number of
    candidates evaluated, and a driver stops on it. ``budget`` (an integer >= 1) is trusted:
    the driver validated it where it entered.

    ``record(X, evaluation)`` after every evaluator call; ``result(...)`` at the end. The clock
    starts when the recorder is made. The incumbent is the feasible candidate of lowest cost,
    or the candidate of lowest cost while none is feasible.

    ``certify``, optional: ``certify(X) -> evaluation`` of the rows ``X`` with certified values
    (``Evaluator.certify``: T, J and cost checked between samples, never below the grid's). Then
    the incumbent, ``Result`` and ``History`` hold certified values only, while the optimiser is
    still told the grid costs. A feasible row counts only once certified; the ones certified
    are those that improve the least grid cost of the run so far (a few per improving call, so
    the cost stays small; every row below the certified incumbent's cost would let most of a
    converging population through, its grid costs being that close). They
    are queued and certified together, in one call once ``CERTIFY_BATCH`` rows are queued and at
    :meth:`result`; the calls since are then replayed in order. Between such calls
    :meth:`progress` reports the certified state after the last one (it lags by up to
    ``CERTIFY_BATCH`` queued rows).
    """

    CERTIFY_BATCH = 64
    #: feasible incumbents kept in the result's ``archive`` at most (the first ones)
    ARCHIVE = 512

    def __init__(self, budget: int, certify: Callable[[np.ndarray], Any] | None = None) -> None:
        self.budget = budget  # an int >= 1, validated where it entered (minimize, a driver)
        self._certify = certify
        self.evaluations = 0
        self._start = time.perf_counter()
        self._rows: list[tuple[int, float, float, float]] = []
        self._best_cost = math.inf
        self._best: tuple[np.ndarray, float, float, float, bool] | None = None
        # calls since the last certification: (history index, (X, cost, T, J, feasible) of the
        # rows kept now, queued rows X); and the state before them
        self._log: list[tuple[int, tuple[np.ndarray, ...], np.ndarray]] = []
        self._queued = 0
        # the feasible incumbents in order, (x, T, J): distinct candidates to refine
        self._archive: list[tuple[np.ndarray, float, float]] = []
        self._before: tuple[float, tuple[np.ndarray, float, float, float, bool] | None, int] = (
            self._best_cost, self._best, 0)
        self._grid_best = math.inf  # least grid cost of a feasible row so far

    def record(self, X: np.ndarray, evaluation: Any) -> np.ndarray:
        """Account for the evaluation of ``X`` ``(n, d)``; return its costs ``(n,)``."""
        cost, T, J, feasible = _evaluation_fields(evaluation, len(X))
        X = np.asarray(X, dtype=float)
        self.evaluations += len(X)
        now = (X, cost, T, J, feasible)
        if self._certify is not None:  # feasible rows count once certified
            later = feasible & (cost < self._grid_best)
            if feasible.any():
                self._grid_best = min(self._grid_best, float(cost[feasible].min()))
            now = tuple(a[~feasible] for a in now)
            self._log.append((len(self._rows), now, X[later]))
            self._queued += int(later.sum())
        self._consider(*now)
        self._rows.append(
            (self.evaluations, time.perf_counter() - self._start, self._best_cost, self.best_T)
        )
        if self._queued >= self.CERTIFY_BATCH:
            self._flush()
        return cost

    def _consider(self, X: np.ndarray, cost: np.ndarray, T: np.ndarray, J: np.ndarray,
                  feasible: np.ndarray) -> None:
        """Update the incumbent and the least cost with rows ``(X, cost, T, J, feasible)``."""
        if len(X) == 0:
            return
        self._best_cost = min(self._best_cost, float(cost.min()))
        candidates = np.flatnonzero(feasible) if feasible.any() else np.arange(len(X))
        i = int(candidates[np.argmin(cost[candidates])])
        if self._best is None or (bool(feasible[i]), -cost[i]) > (self._best[4], -self._best[1]):
            self._best = (X[i].copy(), float(cost[i]), float(T[i]), float(J[i]), bool(feasible[i]))
            if self._best[4] and len(self._archive) < self.ARCHIVE:
                self._archive.append((self._best[0], self._best[2], self._best[3]))

    def _flush(self) -> None:
        """Certify the queued rows in one call and replay the calls since the last flush."""
        if self._queued and self._certify is not None:
            queued = np.concatenate([q for _, _, q in self._log])
            out = _evaluation_fields(self._certify(queued), len(queued))
            self._best_cost, self._best, kept = self._before
            del self._archive[kept:]
            start = 0
            for k, now, q in self._log:
                rows = slice(start, start + len(q))
                start += len(q)
                self._consider(*now)
                self._consider(q, *(a[rows] for a in out))
                _, wall, _, _ = self._rows[k]
                self._rows[k] = (self._rows[k][0], wall, self._best_cost, self.best_T)
        self._log, self._queued = [], 0
        self._before = (self._best_cost, self._best, len(self._archive))

    @property
    def best_T(self) -> float:
        """Travel time of the best feasible candidate so far (``nan`` if none)."""
        return self._best[2] if self._best is not None and self._best[4] else math.nan

    def progress(self) -> Progress:
        """The state after the last :meth:`record`."""
        _, wall_time, best_cost, best_T = self._rows[-1]
        return Progress(self.evaluations, self.budget, wall_time, best_cost, best_T)

    def result(
        self,
        *,
        optimiser: str,
        seed: int | None,
        problem_id: str | None,
        options: Mapping[str, Any],
    ) -> Result:
        """The :class:`Result` of the run so far (at least one :meth:`record` needed)."""
        self._flush()
        if self._best is None:
            raise RuntimeError("Recorder.result() before any evaluation was recorded")
        x, cost, T, J, feasible = self._best
        columns = list(zip(*self._rows, strict=True))
        return Result(
            x=x,
            cost=cost,
            T=T,
            J=J,
            feasible=feasible,
            evaluations=self.evaluations,
            wall_time=time.perf_counter() - self._start,
            history=History(*(np.asarray(c) for c in columns)),
            optimiser=optimiser,
            seed=seed,
            problem_id=problem_id,
            options=dict(options),
            archive=tuple(self._archive),
        )


def as_evaluator(problem: Any) -> EvaluatorLike:
    """``problem`` itself if it is an evaluator (has ``dim``, ``initial_guess``, ``evaluate``),
    else ``wmm_gym.rpa.evaluator.Evaluator`` built on it (a ``Problem``, a problem id or a path)."""
    if all(hasattr(problem, a) for a in ("dim", "initial_guess", "evaluate")):
        return cast(EvaluatorLike, problem)
    if isinstance(problem, (str, os.PathLike)) or hasattr(problem, "robot"):
        from wmm_gym.rpa.evaluator import Evaluator  # lazy: the optimisers need only the protocol

        return Evaluator(os.fspath(problem) if isinstance(problem, os.PathLike) else problem)
    raise ValueError(
        f"problem must be an evaluator (with dim, initial_guess() and evaluate(X)), a Problem, "
        f"a problem id or a path to a problem file; got {type(problem).__name__}"
    )


def _problem_id(evaluator: Any) -> str | None:
    problem_id = getattr(getattr(evaluator, "problem", None), "id", None)
    return None if problem_id is None else str(problem_id)


def candidate_bytes(evaluator: Any) -> int:
    """Estimated peak bytes one candidate takes in one evaluator call (the evaluator's arrays
    grow linearly with the batch), for :data:`MEMORY_LIMIT`.

    ``wmm_gym.tasks.loader.evaluation_bytes(problem, B) / B`` for a large batch B when the
    library provides it; else
    ``8 (S + 1) (4 n^2 + 8 n + 16) + 64 d`` bytes from the problem's ``samples`` S, the
    robot's ``nq`` = n coordinates and the dimension d: the batched Newton-Euler terms hold
    n x n matrices per sample (an upper bound of the shipped problems' measured peaks). An
    evaluator without a problem counts ``64 d``.
    """
    dim = int(getattr(evaluator, "dim", 1))
    problem: Any = getattr(evaluator, "problem", None)
    try:
        from wmm_gym.tasks.loader import evaluation_bytes  # the loader's own estimate, if any

        # per candidate: a large batch's estimate over its size (at batch 1 the evaluator's
        # construction, a fixed cost, dominates the estimate)
        return max(1, int(evaluation_bytes(problem, 4096)) // 4096)
    except (ImportError, AttributeError, TypeError):
        pass
    samples = getattr(getattr(problem, "discretisation", None), "samples", None)
    nq = getattr(getattr(problem, "robot", None), "nq", None)
    if not isinstance(samples, int) or not isinstance(nq, int):
        return 64 * dim
    return 8 * (samples + 1) * (4 * nq * nq + 8 * nq + 16) + 64 * dim


def check_options(method: str, evaluator: Any, options: Mapping[str, Any]) -> None:
    """Check ``options`` of ``method`` on ``evaluator`` before the method is built.

    Raises ``ValueError`` naming the option: a name of :data:`RESERVED_OPTIONS` (set by
    :func:`minimize`'s own arguments), a name the method does not have, or a batch
    (:meth:`Optimiser.candidates_per_ask`) whose evaluation would exceed :data:`MEMORY_LIMIT`.
    Option *values* are checked by the method's constructor.
    """
    factory = _get_factory(method)
    reserved = [k for k in RESERVED_OPTIONS if k in options]
    if reserved:
        name = reserved[0]
        flag = f"; --{name} on the command line" if name in ("budget", "seed") else ""
        raise ValueError(
            f"{name!r} is not an option of optimiser {method!r}: the run sets it "
            f"(minimize's {name} argument{flag})"
        )
    defaults: Mapping[str, Any] | None = getattr(factory, "defaults", None)
    unknown = sorted(set(options) - set(defaults)) if defaults is not None else []
    if unknown:
        raise ValueError(
            f"unknown option {', '.join(map(repr, unknown))} for optimiser {method!r}; "
            f"valid options: {', '.join(sorted(defaults or {})) or '(none)'}"
        )
    per_ask = getattr(factory, "candidates_per_ask", None)
    if per_ask is None:
        return
    batch = per_ask(int(evaluator.dim), options)
    per_candidate = candidate_bytes(evaluator)
    limit = max(1, MEMORY_LIMIT // per_candidate)
    if batch > limit:
        names = [k for k in BATCH_OPTIONS if k in {**(defaults or {}), **options}]
        raise ValueError(
            f"option {'/'.join(names) or 'batch'} of optimiser {method!r} asks for {batch} "
            f"candidates per evaluation; at most {limit} fit the memory limit of "
            f"{MEMORY_LIMIT / 2**30:.0f} GiB on this problem (about {per_candidate} bytes each)"
        )


def prepare(
    method: str,
    evaluator: Any,
    *,
    budget: int,
    seed: int,
    x0: Any = None,
    options: Mapping[str, Any] | None = None,
) -> Optimiser:
    """The optimiser :func:`minimize` runs: ``options`` checked (:func:`check_options`), then
    the method built on ``evaluator`` (``x0`` default: its initial guess). ``budget`` and
    ``seed`` are trusted (validated by the caller); the constructor checks the option values.
    A caller that validates a run before starting it builds it here, then closes it."""
    options = dict(options or {})
    check_options(method, evaluator, options)
    factory = _get_factory(method)
    if x0 is None:
        x0 = evaluator.initial_guess()
    optimiser: Optimiser = factory(int(evaluator.dim), x0=x0, seed=seed, budget=budget, **options)
    return optimiser


def minimize(
    method: str,
    problem: Any,
    *,
    budget: int,
    seed: int | None = None,
    x0: Any = None,
    callback: Callable[[Progress], bool | None] | None = None,
    **options: Any,
) -> Result:
    """Minimise the evaluator's cost with the search method ``method`` (see ``available()``).

    Parameters
    ----------
    method : str
        Registered name: ``"sa"``, ``"cmaes"``, ``"de"``, ``"random"``, ... (unknown names are a
        ``ValueError`` listing the choices).
    problem : evaluator, Problem, problem id or path
        An object with ``dim``, ``initial_guess()`` and ``evaluate(X)``, or what
        ``wmm_gym.rpa.evaluator.Evaluator`` accepts (then imported lazily and built).
    budget : int >= 1
        Evaluations of the evaluator (rows of ``X``) the run uses: exactly this many, the last
        batch truncated, unless ``callback`` stops the run.
    seed : int >= 0, optional
        Seeds all randomness of the method; the same seed gives the same result. None: a seed is
        drawn from fresh entropy and recorded in ``Result.seed``.
    x0 : (d,) array in [-1, 1], optional
        Starting point, the first point evaluated. Default: ``evaluator.initial_guess()``.
    callback : callable, optional
        ``callback(Progress)`` after every evaluator call; returning True stops the run.
    **options
        The method's options (see its class docstring); unknown ones, and batches over
        :data:`MEMORY_LIMIT`, are a ``ValueError`` (:func:`check_options`).

    Returns
    -------
    Result
        The best candidate, its evaluation, the evaluations used, the wall time of the search
        loop and the :class:`History`.
    """
    _get_factory(method)  # an unknown name fails before an evaluator is built
    budget = _check_count("budget", budget)  # validated here, once: the loop trusts it
    seed = _check_seed(seed)
    if seed is None:
        seed = int(np.random.SeedSequence().generate_state(1)[0])
    evaluator = as_evaluator(problem)
    optimiser = prepare(method, evaluator, budget=budget, seed=seed, x0=x0, options=options)
    recorder = Recorder(budget, certify=getattr(evaluator, "certify", None))
    try:
        while recorder.evaluations < budget:
            n = min(optimiser.batch_size, budget - recorder.evaluations)
            X = optimiser.ask(n)
            costs = recorder.record(X, evaluator.evaluate(X))  # one evaluator call per ask
            optimiser._commit(np.array(costs))  # checked by the recorder; X is the asked batch
            if callback is not None and callback(recorder.progress()) is True:
                break
    finally:
        optimiser.close()
    return recorder.result(
        optimiser=method,
        seed=seed,
        problem_id=_problem_id(evaluator),
        options=optimiser.options,
    )
