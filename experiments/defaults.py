"""Defaults of the command line and the reproduction, defined once: the default optimiser, the
problems reproduced and the evaluation budgets (planned from measured evaluation rates)."""

from __future__ import annotations

PAPER_PROBLEMS = ("p1", "p2", "p3", "p3-et", "p4", "p4-zmp", "p5a", "p5b", "p6", "p7")
"""The problems of the paper's section 6, in its order (ids of docs/problems.md)."""

DEFAULT_OPTIMISER = "cmaes"
"""The method of ``wmm-rpa solve`` and ``reproduce`` when ``--optimiser`` is not given (the best
of the registered methods on p1, p2 and p4 in a 20 000-evaluation sweep)."""

REPRODUCED_PROBLEMS = (*PAPER_PROBLEMS, "p7-carry")
"""What ``wmm-rpa reproduce`` runs by default: the paper's problems and ``p7-carry``, the
project's feasible variant of p7 (p7's goal posture needs more torque at rest than wmm3 has)."""

MEASURED_RATES: dict[str, float] = {
    "p1": 1550.0,
    "p2": 834.0,
    "p3": 723.0,
    "p3-et": 834.0,
    "p4": 960.0,
    "p4-zmp": 768.0,
    "p5a": 826.0,
    "p5b": 814.0,
    "p6": 303.0,
    "p7": 384.0,
    "p7-carry": 708.0,
}
"""Evaluations per second of cmaes on each problem (3000 evaluations from the initial guess,
one process with about a whole core of the 2-core development machine, load 1.2 to 1.6)."""

TARGET_SECONDS: dict[str, float] = {
    "p1": 35.0,
    "p2": 50.0,
    "p3": 50.0,
    "p3-et": 50.0,
    "p4": 50.0,
    "p4-zmp": 50.0,
    "p5a": 55.0,
    "p5b": 55.0,
    "p6": 85.0,
    "p7": 55.0,
    "p7-carry": 55.0,
}
"""Planned search time of each problem (s, one worker with a whole core); the two-step variant
gets p2's. The sum is 640 s. Measured: budgets planned for 760 s took 15 min of wall time on the
2-core machine shared with other jobs (load 3 to 4; 929 s of CPU), so these take about 13 min
there and about 7 min on 2 free cores."""

DEFAULT_BUDGETS: dict[str, int] = {
    p: int(5000 * max(1, round(MEASURED_RATES[p] * TARGET_SECONDS[p] / 5000)))
    for p in REPRODUCED_PROBLEMS
}
"""Evaluations per problem of the default reproduction: the planned time at the measured rate,
rounded to a multiple of 5000 (``--budget-scale`` multiplies them)."""

FALLBACK_BUDGET = 50_000
"""Budget of a problem outside :data:`DEFAULT_BUDGETS` (a user's file given to ``wmm-rpa
reproduce --problems`` or ``wmm-rpa solve`` without ``--budget``)."""
