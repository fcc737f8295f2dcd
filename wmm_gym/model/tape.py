"""A traced program. The dynamics are written once with ordinary operators on 3-tuples of
components. Tracing runs them on symbols (:class:`Sym`) and Python floats: constants fold (exact
zeros and ones of the robot description vanish, so vertical joint axes or diagonal inertias cost
no operation), constant factors and signs are carried along instead of computed, repeated sub-
expressions are shared, and what remains is a flat list of numpy ufunc calls. Replaying it on
blocks of samples into a few reused buffers keeps the working set in cache and allocates nothing
per call.

The dynamics (:mod:`wmm_gym.model.dynamics`) are traced into a :class:`Program` by a
:class:`Tape`; the compiled backend (:mod:`wmm_gym.compiled.dynamics`) encodes the same program
for its numba interpreter."""

from __future__ import annotations

import operator
from dataclasses import dataclass

import numpy as np

__all__ = ["Program", "Sym", "Tape"]


def _is_num(x) -> bool:
    return isinstance(x, (int, float))


class Sym:
    """A traced (block of samples,) array worth ``scale`` times the tape's slot ``slot``."""

    __slots__ = ("tape", "slot", "scale")

    def __init__(self, tape: Tape, slot: int, scale: float = 1.0):
        self.tape, self.slot, self.scale = tape, slot, scale

    def __array_ufunc__(self, ufunc, method, *inputs, **kwargs):
        """np.cos(sym), np.float64 * sym, ...: recorded like the operators."""
        if method != "__call__" or kwargs:
            return NotImplemented
        return self.tape.op(ufunc, *inputs)

    def __add__(self, o):
        return self.tape.op(np.add, self, o)

    def __radd__(self, o):
        return self.tape.op(np.add, o, self)

    def __sub__(self, o):
        return self.tape.op(np.subtract, self, o)

    def __rsub__(self, o):
        return self.tape.op(np.subtract, o, self)

    def __mul__(self, o):
        return self.tape.op(np.multiply, self, o)

    def __rmul__(self, o):
        return self.tape.op(np.multiply, o, self)

    def __truediv__(self, o):
        if not _is_num(o):
            raise TypeError("a traced value can only be divided by a constant")
        return self.tape.op(np.multiply, self, 1.0 / o)

    def __neg__(self):
        return self.tape.op(np.negative, self)


class Tape:
    """Records ufunc calls on symbols, simplifying as it goes."""

    def __init__(self, n_inputs: int):
        self.n_inputs = n_inputs
        self.ops: list[tuple] = []  # (ufunc, operands (slot or ("c", float)), result slot)
        self.memo: dict[tuple, int] = {}
        self.inputs = [Sym(self, i) for i in range(n_inputs)]

    def _emit(self, f, *args) -> int:
        """The slot of f(*args), args being slots or ("c", value); shared when seen before."""
        key = (f.__name__, tuple(sorted(args, key=repr)) if f in (np.add, np.multiply) else args)
        if key not in self.memo:
            self.memo[key] = self.n_inputs + len(self.ops)
            self.ops.append((f, args, self.memo[key]))
        return self.memo[key]

    def slot_of(self, x: Sym) -> int:
        """Materialize x: the slot holding its value."""
        return x.slot if x.scale == 1.0 else self._emit(np.multiply, x.slot, ("c", x.scale))

    def op(self, f, *args):
        """The symbol (or constant) of ``f(*args)``."""
        if all(_is_num(a) for a in args):
            return float(f(*args))
        if f is np.negative:
            return Sym(self, args[0].slot, -args[0].scale)
        if f is np.multiply:
            return self._multiply(*args)
        if f in (np.add, np.subtract):
            a, b = args
            return self._add(a, -b if f is np.subtract else b)
        return Sym(self, self._emit(f, *(self.slot_of(a) for a in args)))

    def _multiply(self, a, b):
        """a * b: constant factors are carried in the scale, never computed."""
        if _is_num(a) or _is_num(b):
            k, x = (a, b) if _is_num(a) else (b, a)
            return 0.0 if k == 0 else Sym(self, x.slot, k * x.scale)
        return Sym(self, self._emit(np.multiply, a.slot, b.slot), a.scale * b.scale)

    def _add(self, a, b):
        """a + b (a subtraction arrives with b negated)."""
        if _is_num(a):
            a, b = b, a
        if _is_num(b):  # a + c = sa (x + c / sa)
            if b == 0:
                return a
            return Sym(self, self._emit(np.add, a.slot, ("c", b / a.scale)), a.scale)
        if a.slot == b.slot:
            k = a.scale + b.scale
            return 0.0 if k == 0 else Sym(self, a.slot, k)
        if b.slot < a.slot:
            a, b = b, a
        r = b.scale / a.scale  # a + b = sa (x + r y)
        if r == 1.0:
            slot = self._emit(np.add, a.slot, b.slot)
        elif r == -1.0:
            slot = self._emit(np.subtract, a.slot, b.slot)
        else:
            slot = self._emit(np.add, a.slot, self._emit(np.multiply, b.slot, ("c", r)))
        return Sym(self, slot, a.scale)

    def compile(self, outputs: list) -> Program:
        """A replayable program computing ``outputs`` (symbols or constants)."""
        out_slots = [self.slot_of(o) if isinstance(o, Sym) else float(o) for o in outputs]
        kept = self._live_ops(out_slots)
        last_use = _last_uses(kept, out_slots)
        consts, steps, where, n_buf = self._allocate(kept, last_use)
        base = self.n_inputs + n_buf
        steps = [(f, tuple(base - k - 1 if k < 0 else k for k in idx), o) for f, idx, o in steps]
        outs = tuple(where[o] if isinstance(o, int) else o for o in out_slots)
        return Program(self.n_inputs, n_buf, tuple(consts), tuple(steps), outs)

    def _live_ops(self, out_slots: list) -> list[tuple]:
        """The recorded ops some output needs, in order (dead code dropped)."""
        live = {o for o in out_slots if isinstance(o, int)}
        kept = []
        for f, args, slot in reversed(self.ops):
            if slot in live:
                kept.append((f, args, slot))
                live.update(a for a in args if isinstance(a, int))
        kept.reverse()
        return kept

    def _allocate(self, kept: list[tuple], last_use: dict[int, int]):
        """Linear-scan allocation of buffers (an operand's buffer may be reused by the result).

        Returns the constants, the steps (ufunc, operand indices, result index; constants as
        negative indices patched by :meth:`compile`), slot -> value-list index, and the number
        of buffers.
        """
        n_in = self.n_inputs
        consts: list[float] = []
        where: dict[int, int] = {i: i for i in range(n_in)}  # slot -> index in the value list
        free: list[int] = []
        n_buf = 0
        steps = []
        for i, (f, args, slot) in enumerate(kept):
            idx = []
            for a in args:
                if isinstance(a, int):
                    idx.append(where[a])
                else:
                    consts.append(a[1])
                    idx.append(-len(consts))
            for a in set(args):
                if isinstance(a, int) and a >= n_in and last_use[a] == i:
                    free.append(where[a])
            if free:
                where[slot] = free.pop()
            else:
                where[slot] = n_in + n_buf
                n_buf += 1
            steps.append((f, idx, where[slot]))
        return consts, steps, where, n_buf


def _last_uses(kept: list[tuple], out_slots: list) -> dict[int, int]:
    """Slot -> index of the last op reading it (outputs: one past the end)."""
    last_use = {}
    for i, (_, args, _) in enumerate(kept):
        for a in args:
            if isinstance(a, int):
                last_use[a] = i
    for o in out_slots:
        if isinstance(o, int):
            last_use[o] = len(kept)
    return last_use


@dataclass(frozen=True)
class Program:
    """Flat ufunc calls over a value list [inputs, buffers, constants]."""

    n_inputs: int
    n_buffers: int
    consts: tuple[float, ...]
    steps: tuple[tuple, ...]  # (ufunc, value-list indices of the operands, index of the result)
    outputs: tuple  # value-list index, or a float for a constant output

    def __post_init__(self):
        # itemgetter fetches a step's operands and result buffer in one C call
        calls = tuple((f, operator.itemgetter(*args, o)) for f, args, o in self.steps)
        object.__setattr__(self, "_calls", calls)

    def run(self, inputs: list, buffers: list, out_rows: list) -> None:
        """Evaluate on one block of m samples: ``inputs`` (n_inputs arrays (m,)), scratch
        ``buffers`` (n_buffers arrays (m,)); output k is written to ``out_rows[k]`` (m,) unless
        it is a constant."""
        vals = [*inputs, *buffers, *self.consts]
        for f, get in self._calls:
            f(*get(vals))
        for row, o in zip(out_rows, self.outputs, strict=True):
            if not isinstance(o, float):
                row[...] = vals[o]
