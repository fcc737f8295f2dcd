"""The dynamics and ZMP coefficients by numba kernels: the reference's traced program, replayed.

:func:`wmm_gym.model.dynamics.coefficients` traces the equations, per robot, into a flat program
of ufunc calls with the robot's constants folded (:class:`wmm_gym.model.tape.Program`) and
replays it with numpy on blocks of samples. Here the same program runs compiled, in two tiers:

- an interpreter: the program encoded as an opcode array, one robot-independent kernel with an
  outer loop over the steps and an inner loop over a block of samples (every step one tight loop
  the compiler vectorises, no Python call per step). It is compiled once for every robot
  (``cache=True``: a new process loads it from numba's cache); a new robot only costs the
  encoding of its program.
- generated code (:mod:`wmm_gym.compiled.codegen`): the program as straight-line source in a
  loop over the samples, its values in registers, several times faster than the interpreter on
  large programs, but compiled once per robot (seconds; then cached on disk). A robot switches
  to it when a compilation is cached already or after :data:`GENERATE_AFTER` of interpreted
  work.

Both perform the reference's operations in its order on the same operands (additions,
subtractions and multiplications are correctly rounded either way; cosine and sine come from the
C library, as numpy's do on common builds), so the coefficients agree to rounding, in practice
bit for bit, and both tiers give the same bits.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass

import numba
import numpy as np

from wmm_gym.compiled import codegen
from wmm_gym.model import dynamics as _ref
from wmm_gym.model.robot import RobotModel
from wmm_gym.model.stability_region import polygon_edges

__all__ = ["coefficients"]

_ADD, _SUB, _MUL, _COS, _SIN = range(5)
_OPCODES = {np.add: _ADD, np.subtract: _SUB, np.multiply: _MUL, np.cos: _COS, np.sin: _SIN}

_BLOCK_BYTES = 160 * 1024
"""Working set of one block (the program's rows times the block's samples): within a core's L2
cache, so that every step's loop reads and writes cached rows."""


@dataclass(frozen=True)
class _Code:
    """A traced program encoded for the kernel.

    ``steps`` (n, 4) int64: opcode, operand a, operand b (-1 for a unary step), result; operands
    index the rows [inputs, buffers] or, from ``rows`` on, ``consts``. ``outputs`` (k,) the row of
    each output, -1 for a constant one (its value in ``out_consts``).
    """

    steps: np.ndarray
    consts: np.ndarray
    rows: int
    outputs: np.ndarray
    out_consts: np.ndarray
    block: int


def _encode(prog) -> _Code:
    rows = prog.n_inputs + prog.n_buffers
    steps = np.full((len(prog.steps), 4), -1, dtype=np.int64)
    for k, (f, args, out) in enumerate(prog.steps):
        if args[0] >= rows:  # the tape puts a constant second (Tape._add, _multiply)
            raise ValueError(f"step {k} of the traced program has a constant first operand")
        steps[k, 0] = _OPCODES[f]
        steps[k, 1 : 1 + len(args)] = args
        steps[k, 3] = out
    outputs = np.array([-1 if isinstance(o, float) else o for o in prog.outputs], dtype=np.int64)
    out_consts = np.array([o if isinstance(o, float) else 0.0 for o in prog.outputs])
    block = int(max(64, min(256, _BLOCK_BYTES // (8 * rows))))
    return _Code(steps, np.asarray(prog.consts, dtype=float), rows, outputs, out_consts, block)


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _step(op, d, x, y, m):  # pragma: no cover - compiled
    """d = x (op) y over m samples (rows), or the cosine or sine of x."""
    if op == _ADD:
        for i in range(m):
            d[i] = x[i] + y[i]
    elif op == _SUB:
        for i in range(m):
            d[i] = x[i] - y[i]
    elif op == _MUL:
        for i in range(m):
            d[i] = x[i] * y[i]
    elif op == _COS:
        for i in range(m):
            d[i] = np.cos(x[i])
    else:
        for i in range(m):
            d[i] = np.sin(x[i])


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _step_const(op, d, x, c, m):  # pragma: no cover - compiled
    """d = x (op) c over m samples, c a constant."""
    if op == _ADD:
        for i in range(m):
            d[i] = x[i] + c
    elif op == _SUB:
        for i in range(m):
            d[i] = x[i] - c
    else:
        for i in range(m):
            d[i] = x[i] * c


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _run(steps, consts, rows, outputs, out_consts, block, q, q1, q2, res):  # pragma: no cover
    """Replay the program on every sample: ``q, q1, q2`` (N, n) the inputs' columns, ``res``
    (k, N) the outputs; blocks of ``block`` samples in rows ``V`` (rows, block). Returns whether
    every input is finite."""
    N, n = q.shape
    V = np.empty((rows, block))
    nan_check = 0.0  # x * 0 is 0 for every finite x, nan for nan and inf
    for k in range(outputs.size):
        if outputs[k] < 0:
            res[k, :] = out_consts[k]
    for i0 in range(0, N, block):
        m = min(block, N - i0)
        for c in range(n):
            for i in range(m):
                V[c, i] = q[i0 + i, c]
                V[n + c, i] = q1[i0 + i, c]
                V[2 * n + c, i] = q2[i0 + i, c]
                nan_check += (V[c, i] + V[n + c, i] + V[2 * n + c, i]) * 0.0
        for s in range(steps.shape[0]):
            b = steps[s, 2]
            if b >= rows:  # a constant operand (always the second one, as traced)
                _step_const(steps[s, 0], V[steps[s, 3]], V[steps[s, 1]], consts[b - rows], m)
            else:  # b is -1 (the last row, unread) for a unary step
                _step(steps[s, 0], V[steps[s, 3]], V[steps[s, 1]], V[b], m)
        for k in range(outputs.size):
            r = outputs[k]
            if r >= 0:
                res[k, i0 : i0 + m] = V[r, :m]
    return nan_check == 0.0


GENERATE_AFTER = 5e8
"""Work (program steps times samples) the interpreter does for one robot before its generated
code (:mod:`wmm_gym.compiled.codegen`) is compiled, when no compilation of it is cached yet:
a search or a training run soon pays for the compilation, a short use never waits for it.
Both give the same bits, so when the switch happens does not change a result."""


class _Robot:
    """One robot's compiled dynamics: the encoded program, its fields, its polygon edges, and
    the generated kernel once compiled (``run``)."""

    def __init__(self, prog, names, widths, edges, nq: int):
        self.prog, self.code, self.names, self.widths = prog, _encode(prog), names, widths
        self.edges = edges
        self.nq = nq
        #: the first output row of each field
        self.start = dict(zip(names, np.cumsum([0, *widths[:-1]]).tolist(), strict=True))
        self.work = 0.0
        self.run: Callable | None = None
        self.source: str | None | bool = False  # False: not generated yet; None: cannot be

    def kernel(self, N: int) -> Callable | None:
        """The generated kernel if compiled (compiling it now if cached or due), else None."""
        if self.run is not None or self.source is None:
            return self.run
        self.work += N * len(self.prog.steps)
        cached = False
        if self.source is False:  # the first call: generate, and look for a cached compilation
            c = self.code
            self.source = codegen.source(
                c.steps, c.consts, c.rows, c.outputs, c.out_consts, self.nq
            )
            cached = self.source is not None and codegen.is_cached(self.source)
        if self.source is not None and (cached or self.work >= GENERATE_AFTER):
            with _LOAD_LOCK:  # threads of one batch (wmm_gym.rpa.threads) compile it once
                if self.run is None and self.source is not None:
                    self.run = codegen.load(self.source)
                    if self.run is None:
                        self.source = None  # the cache folder is not writable: interpret
        return self.run


_LOAD_LOCK = threading.Lock()


_ROBOTS: dict[int, _Robot] = {}


def _compiled(robot: RobotModel) -> _Robot:
    """The :class:`_Robot` of ``robot``'s dynamics, kept beside the reference's traced
    program."""
    prog, names, widths = _ref._program(robot, _ref._physics)
    hit = _ROBOTS.get(id(prog))
    if hit is None or hit.prog is not prog:
        if len(_ROBOTS) > 64:
            _ROBOTS.clear()
        hit = _Robot(prog, names, widths, polygon_edges(robot), robot.nq)
        _ROBOTS[id(prog)] = hit
    return hit


def _as_profile(robot: RobotModel, q, q_xi, q_xixi) -> list[np.ndarray]:
    """The three (B, S, 3 + na) float arrays, C-contiguous; anything else goes through the
    reference's checks (and its error messages)."""
    arrays = [q, q_xi, q_xixi]
    ok = all(type(a) is np.ndarray and a.dtype == np.float64 and a.ndim == 3 for a in arrays)
    if not (ok and q.shape[-1] == robot.nq and q.shape == q_xi.shape == q_xixi.shape):
        arrays = _ref._check_profile(robot, q=q, q_xi=q_xi, q_xixi=q_xixi)
    return [np.ascontiguousarray(a) for a in arrays]


def outputs(robot: RobotModel, q, q_xi, q_xixi, *, interpreted: bool = False
            ) -> tuple[np.ndarray, dict[str, int]]:  # fmt: skip
    """The kernel's outputs of :func:`coefficients` (same arguments and errors) before they
    become fields: ``res`` (k, B S), field f's column c of sample s of row b at
    ``res[start[f] + c, b S + s]`` (``start`` the second item; H0, H2, H4 one row each)."""
    res, rob = _outputs(robot, q, q_xi, q_xixi, interpreted)
    return res, rob.start


def outputs_into(rob: _Robot, robot: RobotModel, flat: tuple[np.ndarray, ...],
                 res: np.ndarray) -> dict[str, int]:  # fmt: skip
    """:func:`outputs` into ``res`` (k, N) from ``flat``: q, q_xi, q_xixi as C-contiguous
    (N, 3 + na) float arrays (a caller's own, so their types are not checked again), by
    ``rob`` (:func:`compiled_robot` of ``robot``); the same error for a non-finite input.
    Returns the fields' first rows."""
    run = rob.kernel(res.shape[1])
    if run is not None:
        finite = run(*flat, res)
    else:
        c = rob.code
        finite = _run(c.steps, c.consts, c.rows, c.outputs, c.out_consts, c.block, *flat, res)
    if not finite:
        q, q_xi, q_xixi = (a[None] for a in flat)
        _ref._check_profile(robot, q=q, q_xi=q_xi, q_xixi=q_xixi)  # raises, naming the input
    return rob.start


def compiled_robot(robot: RobotModel) -> _Robot:
    """The compiled dynamics of ``robot`` (its encoded program, output layout ``code``,
    fields' first rows ``start``), for :func:`outputs_into`."""
    return _compiled(robot)


def _outputs(robot: RobotModel, q, q_xi, q_xixi, interpreted: bool) -> tuple[np.ndarray, _Robot]:
    q, q_xi, q_xixi = _as_profile(robot, q, q_xi, q_xixi)
    rob = _compiled(robot)
    code = rob.code
    B, S, n = q.shape
    N = B * S
    res = np.empty((code.outputs.size, N))
    flat = [a.reshape(N, n) for a in (q, q_xi, q_xixi)]
    run = None if interpreted else rob.kernel(N)
    if run is not None:
        finite = run(*flat, res)
    else:
        args = (code.steps, code.consts, code.rows, code.outputs, code.out_consts, code.block)
        finite = _run(*args, *flat, res)
    if not finite:
        _ref._check_profile(robot, q=q, q_xi=q_xi, q_xixi=q_xixi)  # raises, naming the input
    return res, rob


def coefficients(
    robot: RobotModel, q, q_xi, q_xixi, *, interpreted: bool = False
) -> _ref.DynamicsCoefficients:
    """:func:`wmm_gym.model.dynamics.coefficients` (same arguments, the same
    :class:`~wmm_gym.model.dynamics.DynamicsCoefficients` to rounding, the same errors) by the
    compiled kernel; ``interpreted`` runs the interpreter even where generated code is compiled
    (the warm-up compiles both)."""
    res, rob = _outputs(robot, q, q_xi, q_xixi, interpreted)
    B, S = np.shape(q)[:2]
    out = _ref._fields(res, rob.names, rob.widths, B, S)
    return _ref.DynamicsCoefficients(
        **out, zmp_a=float(robot.zmp_a), zmp_b=float(robot.zmp_b), edges=rob.edges
    )


#: its inputs are best C-contiguous (:func:`wmm_gym.rpa.certify.base_coefficients` joins the
#: grid's and the knots' samples so)
coefficients.reads_rows = True  # type: ignore[attr-defined]
