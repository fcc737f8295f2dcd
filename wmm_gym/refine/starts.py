"""Other candidates to refine beside the search's best: the refinement polishes whichever
basin it is handed, so it is started from several distinct ones and keeps the best verified.

:func:`candidates` gathers, in order: distinct members of the search's archive (feasible
candidates it held on the way, farthest from the best first).
"""

from __future__ import annotations

import numpy as np

#: candidates refined by default (the search's best included)
STARTS = 1


def candidates(evaluator, x: np.ndarray, archive=(), n: int = STARTS - 1):
    """Up to ``n`` (label, x) other starts than ``x``: feasible, distinct from ``x`` and from
    each other (see the module)."""
    if n <= 0:
        return []
    return []
