"""Other candidates to refine beside the search's best: the refinement polishes whichever
basin it is handed, so it is started from several distinct ones and keeps the best verified
(:func:`wmm_gym.refine.pipeline.refine`).

:func:`candidates` picks distinct members of the search's archive (the feasible incumbents it
held on the way, ``optimisers.Result.archive``): those whose RPA cost is within
:data:`WITHIN` of the best's, farthest first from the best and from each other (in x, the
search's own coordinates).
"""

from __future__ import annotations

import numpy as np

#: candidates refined by default, the search's best included
STARTS = 2
#: an archive member is a candidate when its RPA J is within this (relative) of the best's
WITHIN = 0.05
#: and at least this far (RMS over the coordinates of x, in [-1, 1]) from every start chosen
DISTINCT = 0.05


def candidates(evaluator, x: np.ndarray, archive=(), n: int = STARTS - 1):
    """Up to ``n`` (label, x) other starts than ``x`` (see the module), in the order chosen.

    ``archive``: (x, T, J) of feasible candidates (the search's incumbents, ``x`` among them:
    the best's J is the least of theirs)."""
    if n <= 0 or not len(archive):
        return []
    x = np.asarray(x, dtype=float)
    X = np.array([np.asarray(a[0], dtype=float) for a in archive])
    J = np.array([float(a[2]) for a in archive])
    best_J = float(np.min(J))
    keep = np.isfinite(J) & (J <= best_J * (1.0 + WITHIN))
    X, J = X[keep], J[keep]
    chosen: list[int] = []
    gap = np.sqrt(np.mean((X - x) ** 2, axis=1))  # RMS distance to the nearest start so far
    while len(chosen) < n and gap.size and gap.max() >= DISTINCT:
        i = int(np.argmax(gap))
        chosen.append(i)
        gap = np.minimum(gap, np.sqrt(np.mean((X - X[i]) ** 2, axis=1)))
    return [(f"archive (RPA J {J[i]:.4f})", X[i]) for i in chosen]
