"""The one check of candidate arrays: x (B, d) in [-1, 1].

Every entry point that takes candidates from a caller (the evaluator, the parametrisation, the
optimisers' ask/tell contract, the environments' actions) validates them here, so a candidate
means the same thing everywhere and a mistake reads the same wherever it is made.
"""

from __future__ import annotations

from typing import Any

import numpy as np

_NUMERIC_KINDS = "iuf"  # integers and reals; complex, bool, strings, objects, dates are refused


def candidates(X: Any, dim: int, *, what: str = "candidates", tolerance: float | None = None,
               single: bool = False) -> np.ndarray:
    """``X`` as a new float array of candidates, clipped to ``[-1, 1]``.

    Parameters
    ----------
    X : (B, dim) candidates, or (dim,) read as one row.
    dim : the dimension d of the problem's search space.
    what : the name the error messages give the array.
    tolerance : None clips any finite value into the box; a number refuses values farther than
        that outside it (a caller's point that should already lie in the box).
    single : require and return one candidate (dim,).

    Raises
    ------
    ValueError naming ``what``: not an array of real numbers (strings, complex numbers,
    objects, dates), a wrong shape, NaN or inf, or values outside the box by more than
    ``tolerance``.
    """
    shape = f"({dim},)" if single else f"(B, {dim}) or ({dim},)"
    try:
        A = np.asarray(X)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} must be a numeric array of shape {shape}: {exc}") from None
    if A.dtype.kind not in _NUMERIC_KINDS:
        raise ValueError(
            f"{what} must be an array of real numbers of shape {shape}; got dtype {A.dtype}"
        )
    A = np.array(A, dtype=float)
    if single and A.shape != (dim,):
        raise ValueError(f"{what} must have shape {shape}, got {A.shape}")
    if A.ndim == 1 and not single:
        A = A[None, :]
    if not single and (A.ndim != 2 or A.shape[1] != dim):
        raise ValueError(f"{what} must have shape {shape}; got {A.shape}")
    bad = ~np.isfinite(A)
    if bad.any():
        where = np.argwhere(bad)[:5].tolist()
        raise ValueError(f"{what} must be finite: NaN or inf at indices {where}")
    if tolerance is not None:
        excess = np.abs(A) - 1.0
        if excess.max(initial=-1.0) > tolerance:
            where = np.argwhere(excess > tolerance)[:5]
            raise ValueError(
                f"{what} must lie in [-1, 1], got values {A[tuple(where.T)]} at indices "
                f"{where.tolist()}"
            )
    return np.clip(A, -1.0, 1.0, out=A)
