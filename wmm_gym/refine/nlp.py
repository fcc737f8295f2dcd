"""IPOPT for the collocation's NLP: the solver, its stop on request, and compiled functions.

Stop on request. IPOPT runs in C, where Python's Ctrl-C (SIGINT) is only noted, never acted
on: a solve would run to its end. :func:`interrupt` sets a flag that an iteration callback
checks at every IPOPT iteration, so the solve returns within one iteration (status
``User_Requested_Stop``) and the collocation keeps its best converged mesh
(:class:`~wmm_gym.refine.collocation.CollocationInterrupted`). :func:`sigint_interrupts`
makes the first Ctrl-C call :func:`interrupt` (a second one raises ``KeyboardInterrupt`` at
once, as Python's default handler would).

Compiled functions. The NLP's functions (the constraints, their Jacobian, the Lagrangian's
Hessian) run on CasADi's virtual machine by default. With ``compiled=True`` and a C compiler
(``$CC`` or ``gcc``/``cc`` on the PATH), they are generated as C, compiled once into a shared
library kept under the cache folder (``$WMM_GYM_CACHE`` or ``~/.cache/wmm_gym``, file named
by a hash of the generated source and the compiler's flags, so an identical NLP is never
compiled twice), and loaded from there; without a compiler (or when compiling fails) the
virtual machine serves, with the same values. The choice depends on the machine's tools only,
never on time.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import signal
import subprocess
import tempfile
import threading
from pathlib import Path

import casadi as ca
import numpy as np

__all__ = ["interrupt", "interrupted", "clear_interrupt", "sigint_interrupts", "compiler"]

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
        return [1 if _FLAG.is_set() else 0]


_STOP: _StopCallback | None = None  # created on first use, kept alive (CasADi holds no ref)


def _stop_callback() -> _StopCallback:
    global _STOP
    if _STOP is None:
        _STOP = _StopCallback()
    return _STOP


# ---------------------------------------------------------------------------------------------
# Compiled NLP functions

_FLAGS = ("-O1", "-fPIC", "-shared")


def compiler() -> str | None:
    """The C compiler used for compiled NLP functions (``$CC``, else gcc or cc on the PATH),
    or None."""
    for name in (os.environ.get("CC"), "gcc", "cc"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def _cache_dir() -> Path:
    root = os.environ.get("WMM_GYM_CACHE") or Path.home() / ".cache" / "wmm_gym"
    return Path(root) / "nlp"


def _compiled(solver, cc: str) -> str | None:
    """The shared library of ``solver``'s NLP functions (from the cache, or compiled now), or
    None when compiling fails."""
    with tempfile.TemporaryDirectory(prefix="wmm_nlp_") as tmp:
        cwd = os.getcwd()
        os.chdir(tmp)  # CasADi writes the generated file beside the process
        try:
            solver.generate_dependencies("nlp.c")
        finally:
            os.chdir(cwd)
        src = Path(tmp, "nlp.c").read_bytes()
        key = hashlib.sha256(src + " ".join(_FLAGS).encode() + cc.encode()).hexdigest()[:32]
        lib = _cache_dir() / f"nlp_{key}.so"
        if lib.is_file():
            return str(lib)
        out = Path(tmp, "nlp.so")
        try:
            subprocess.run([cc, *_FLAGS, "nlp.c", "-o", str(out), "-lm"], cwd=tmp, check=True,
                           capture_output=True)
        except (OSError, subprocess.CalledProcessError):
            return None
        try:  # into the cache atomically: a concurrent run compiles the same bytes
            lib.parent.mkdir(parents=True, exist_ok=True)
            fd, part = tempfile.mkstemp(dir=lib.parent, suffix=".so.part")
            os.close(fd)
            shutil.copyfile(out, part)
            os.replace(part, lib)
        except OSError:  # no cache: load from here, once
            keep = Path(tempfile.mkdtemp(prefix="wmm_nlp_lib_")) / "nlp.so"
            shutil.copyfile(out, keep)
            return str(keep)
        return str(lib)


def solver(nlp: dict, opts: dict, *, compiled: bool = False, stop: bool = True):
    """IPOPT (through CasADi's nlpsol) of the NLP ``nlp`` with the options ``opts``; with
    ``compiled``, its functions compiled to C when a compiler exists; with ``stop``, an
    iteration callback that ends the solve after :func:`interrupt`."""
    opts = dict(opts)
    if stop:
        opts["iteration_callback"] = _stop_callback()
    cc = compiler() if compiled else None
    if cc is None:
        return ca.nlpsol("collocation", "ipopt", nlp, opts)
    plain = ca.nlpsol("collocation", "ipopt", nlp, {"expand": opts.get("expand", False)})
    lib = _compiled(plain, cc)
    if lib is None:
        return ca.nlpsol("collocation", "ipopt", nlp, opts)
    opts.pop("expand", None)
    return ca.nlpsol("collocation", "ipopt", lib, opts)


def same_values(a, b, x: np.ndarray, lam_g: np.ndarray) -> float:
    """The largest difference between two solvers' NLP functions (f, g, their derivatives, the
    Lagrangian's Hessian) at ``x`` with multipliers ``lam_g``: compiled against virtual."""
    worst = 0.0
    for name in ("nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l"):
        fa, fb = a.get_function(name), b.get_function(name)
        args = {"x": x, "p": np.zeros(0), "lam_f": 1.0, "lam_g": lam_g}
        vals = [args[fa.name_in(i)] for i in range(fa.n_in())]
        for u, v in zip(fa.call(vals), fb.call(vals), strict=True):
            d = np.abs(np.asarray(ca.DM(u)) - np.asarray(ca.DM(v)))
            worst = max(worst, float(d.max()) if d.size else 0.0)
    return worst
