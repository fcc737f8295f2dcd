"""IPOPT for the collocation's NLP: the solver and its stop on request.

Stop on request. IPOPT runs in C, where Python's Ctrl-C (SIGINT) is only noted, never acted
on: a solve would run to its end. :func:`interrupt` sets a flag that an iteration callback
checks at every IPOPT iteration, so the solve returns within one iteration (status
``User_Requested_Stop``) and the collocation keeps its best converged mesh
(:class:`~wmm_gym.refine.collocation.CollocationInterrupted`). :func:`sigint_interrupts`
makes the first Ctrl-C call :func:`interrupt` (a second one raises ``KeyboardInterrupt`` at
once, as Python's default handler would).

Progress. A solve of a long chain's mesh runs for minutes inside IPOPT; the same callback counts
its iterations, and within :func:`heartbeat` tells a reporter, at most every few seconds, how
many it has done, and once when a new graph is expanded and its derivatives built (the long
set-up before the first iteration). Only what is
printed depends on the clock, never the solve.

Derivatives built once. Building IPOPT's derivative functions (the Jacobian of the constraints,
the Hessian of the Lagrangian, their sparsity and colouring) costs most of a solver's set-up,
seconds to a minute on a long chain's NLP expanded to SX. The NLPs the collocation solves
again and again with other options (the first mesh from its two starts, with another initial
barrier parameter and iteration cap; the same mesh of another start of the refinement) have
the same expression graph: :func:`solver` keeps the derivative functions of the last few
graphs, keyed by a hash of the graph's serialization (and whether it is expanded), and hands
them to the next solver of the same graph. They are the functions CasADi would build again,
so the solve is the same to the bit.

Solves done once. A refinement of several starts screens each on its first mesh and then
refines the best in full, which begins with the very same first-mesh solves: same graph, same
options, same initial point and bounds. IPOPT is deterministic, so :func:`solver`'s solvers
remember the outcome (the solution and the statistics, iteration count included, so that the
work budgets count as before) of the last few solves and hand it back for an identical one
instead of running IPOPT again: the same bits, without the work. A solve stopped on request,
or run under a wall-clock cap (whose outcome depends on the load), is not remembered.

Compiled derivatives were weighed and left out: the C code CasADi generates for a mesh's
Hessian and Jacobian is large (the path functions' derivatives, inlined at every call), the
system compiler takes longer to build it than the solves it would speed up take, and every mesh
of a refinement is another graph, so a cache on disk would serve only a rerun of the same
command.
"""

from __future__ import annotations

import collections
import contextlib
import hashlib
import signal
import threading
import time
from collections.abc import Callable

import casadi as ca
import numpy as np

__all__ = ["interrupt", "interrupted", "clear_interrupt", "sigint_interrupts", "heartbeat"]

_FLAG = threading.Event()


def interrupt() -> None:
    """Ask the running (and any later) IPOPT solve of the collocation to stop at its next
    iteration. Safe from a signal handler or another thread."""
    _FLAG.set()


def interrupted() -> bool:
    """Whether :func:`interrupt` was called since the last :func:`clear_interrupt`."""
    return _FLAG.is_set()


def clear_interrupt() -> None:
    _FLAG.clear()


@contextlib.contextmanager
def sigint_interrupts():
    """Within: the first SIGINT calls :func:`interrupt` (the collocation stops at the next
    IPOPT iteration); another raises ``KeyboardInterrupt``. Outside the main thread, or when
    the caller installed its own SIGINT handler, nothing is changed (the caller's handler may
    call :func:`interrupt` itself)."""
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler):
        yield
        return

    def handle(signum, frame):
        if _FLAG.is_set():
            raise KeyboardInterrupt
        interrupt()

    previous = signal.signal(signal.SIGINT, handle)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


#: least seconds between two progress lines of one solve
HEARTBEAT_EVERY = 5.0


class _Beat:
    """The reporter of :func:`heartbeat`, its iteration count and the time of its last line."""

    def __init__(self, report: Callable[[str], None], every: float):
        self.report, self.every = report, float(every)
        self.iterations, self.last = 0, time.monotonic()

    def iteration(self) -> None:
        self.iterations += 1
        now = time.monotonic()
        if now - self.last >= self.every:
            self.last = now
            # IPOPT calls back at its iterations 0, 1, ...
            self.report(f"IPOPT iteration {self.iterations - 1}")

    def building(self) -> None:
        self.report("expanding the NLP to SX and building its derivatives")


_BEATS: list[_Beat] = []  # the innermost heartbeat last


@contextlib.contextmanager
def heartbeat(report: Callable[[str], None], every: float = HEARTBEAT_EVERY):
    """Within: ``report(text)`` is told the iterations of the running solve at most every
    ``every`` seconds (and when a solver's derivatives are built): a line of progress for
    solves that last minutes, without changing them."""
    _BEATS.append(_Beat(report, every))
    try:
        yield
    finally:
        _BEATS.pop()


class _StopCallback(ca.Callback):
    """IPOPT's iteration callback: a non-zero return stops the solve. It reads none of the
    iterate (empty inputs: nothing is copied per iteration), so one serves every NLP."""

    def __init__(self):
        ca.Callback.__init__(self)
        self.construct("collocation_stop", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "stop"

    def get_sparsity_in(self, i):
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        if _BEATS:
            _BEATS[-1].iteration()
        return [1 if _FLAG.is_set() else 0]


_STOP: _StopCallback | None = None  # created on first use, kept alive (CasADi holds no ref)


def _stop_callback() -> _StopCallback:
    global _STOP
    if _STOP is None:
        _STOP = _StopCallback()
    return _STOP


#: nlpsol's options of the derivative functions it would build, and their names in a solver
_DERIVATIVES = (("grad_f", "nlp_grad_f"), ("jac_g", "nlp_jac_g"), ("hess_lag", "nlp_hess_l"))
#: graphs whose derivative functions are kept (a long chain's take hundreds of megabytes)
_KEEP = 2
_BUILT: collections.OrderedDict[tuple, dict] = collections.OrderedDict()


#: the function classes whose serialization is all they compute (a Python callback's or a
#: shared library's is their name: their graphs are neither keyed nor remembered)
_PURE = frozenset({"SXFunction", "MXFunction", "Map"})


def _graph_key(nlp: dict, expand: bool) -> tuple | None:
    """The NLP's expression graph (x -> f, g) as a hash of its serialization, and ``expand``;
    None for a graph that calls a function other than CasADi's own (:data:`_PURE`)."""
    graph = ca.Function("nlp", [nlp["x"]], [nlp["f"], nlp["g"]])
    if any(f.class_name() not in _PURE for f in graph.find_functions()):
        return None
    return hashlib.sha256(graph.serialize().encode()).hexdigest(), bool(expand)


def clear_derivatives() -> None:
    """Forget the derivative functions kept (:func:`solver`)."""
    _BUILT.clear()


#: solves whose outcome is kept: every first-mesh solve (starts, repairs, re-solves) of every
#: start screened, to be handed back when the best start is refined in full; and at most this
#: many doubles in all (the oldest are forgotten first)
_KEEP_SOLVES = 64
_KEEP_DOUBLES = 8_000_000
_SOLVED: collections.OrderedDict[str, tuple[dict, dict]] = collections.OrderedDict()
#: IPOPT statuses not remembered: their outcome depends on when the stop came
_UNREPEATABLE = ("User_Requested_Stop", "Maximum_WallTime_Exceeded", "Maximum_CpuTime_Exceeded")


def clear_solutions() -> None:
    """Forget the solves remembered (:class:`_Remembering`)."""
    _SOLVED.clear()


class _Remembering:
    """An nlpsol solver, built on its first use, that hands back the outcome of an identical
    solve done before (module doc) instead of building one and running IPOPT again; called and
    asked for ``stats()`` as the solver."""

    def __init__(self, build, key: tuple | None, opts: dict):
        self._build, self._solver, self._stats = build, None, None
        # a clock cap makes the outcome depend on the load: such solves are not remembered
        timed = any(k in opts for k in ("ipopt.max_wall_time", "ipopt.max_cpu_time"))
        self._key = None if timed or key is None else repr(key) + repr(sorted(
            (k, v) for k, v in opts.items() if k != "iteration_callback"))

    def _nlpsol(self):
        if self._solver is None:
            self._solver = self._build()
        return self._solver

    def __call__(self, **args):
        key = None if self._key is None else hashlib.sha256(self._key.encode() + b"".join(
            name.encode() + np.ascontiguousarray(np.asarray(args[name], float)).tobytes()
            for name in sorted(args))).hexdigest()
        done = _SOLVED.get(key) if key is not None else None
        if done is not None:
            _SOLVED.move_to_end(key)
            self._stats = dict(done[1])
            return {k: ca.DM(v) for k, v in done[0].items()}
        out = self._nlpsol()(**args)
        self._stats = self._nlpsol().stats()
        if key is not None and not _FLAG.is_set() and (
                self._stats.get("return_status") not in _UNREPEATABLE):
            _SOLVED[key] = ({k: ca.DM(v) for k, v in out.items()}, dict(self._stats))
            while len(_SOLVED) > _KEEP_SOLVES or sum(
                    sum(v.nnz() for v in o.values()) for o, _ in _SOLVED.values()) > _KEEP_DOUBLES:
                _SOLVED.popitem(last=False)
        return out

    def stats(self) -> dict:
        return dict(self._stats) if self._stats is not None else self._nlpsol().stats()

    def get_function(self, name: str):
        return self._nlpsol().get_function(name)


def solver(nlp: dict, opts: dict, *, stop: bool = True):
    """IPOPT (through CasADi's nlpsol) of the NLP ``nlp`` with the options ``opts``; with
    ``stop``, an iteration callback that ends the solve after :func:`interrupt`. The
    derivative functions of an NLP of the same graph solved before are reused, and a solve
    identical to one done before is not done again (module doc)."""
    opts = dict(opts)
    if stop:
        opts["iteration_callback"] = _stop_callback()
    key = _graph_key(nlp, opts.get("expand", False))
    return _Remembering(lambda: _nlpsol(nlp, opts, key), key, opts)


def _nlpsol(nlp: dict, opts: dict, key: tuple | None):
    """nlpsol's IPOPT solver, with the derivative functions of the graph ``key`` if kept."""
    built = None if key is None else _BUILT.get(key)
    if built is not None:
        _BUILT.move_to_end(key)
        return ca.nlpsol("collocation", "ipopt", nlp, {**opts, **built})
    if _BEATS and opts.get("expand"):  # the long set-up (tens of seconds on a long chain)
        _BEATS[-1].building()
    if key is None:
        return ca.nlpsol("collocation", "ipopt", nlp, opts)
    sol = ca.nlpsol("collocation", "ipopt", nlp, opts)
    _BUILT[key] = {opt: sol.get_function(name) for opt, name in _DERIVATIVES}
    while len(_BUILT) > _KEEP:
        _BUILT.popitem(last=False)
    return sol
