"""One run of a sweep: what to run (:class:`RunSpec`, grids, validation) and running it in a
worker (the cached evaluator, the result row). The sweep machinery (:mod:`experiments.sweep`)
and the variants (:mod:`experiments.two_step`) build on this module."""

from __future__ import annotations

import functools
import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

# --------------------------------------------------------------------------------------------
# What to run
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RunSpec:
    """One run of the grid.

    ``problem``: a shipped problem id or the absolute path of a problem file; ``optimiser``:
    a registered name; ``seed`` >= 0; ``budget`` >= 1 evaluations; ``variant``: a key of
    :data:`experiments.sweep.VARIANTS` (``"joint"``: one search over the whole x);
    ``options``: the optimiser's options, as sorted ``(name, value)`` pairs (JSON values).
    """

    problem: str
    optimiser: str
    seed: int
    budget: int
    variant: str = "joint"
    options: tuple[tuple[str, Any], ...] = field(default=())

    def key(self) -> str:
        """The identity of the run in ``runs.jsonl`` (a canonical JSON text)."""
        return _key(
            self.problem, self.optimiser, self.seed, self.budget, self.variant, dict(self.options)
        )

    @property
    def label(self) -> str:
        """Short human-readable name, e.g. ``p2/cmaes/s3`` (its parts made safe: it is
        printed and names Dask tasks)."""
        from experiments.solution_io import safe_name

        variant = "" if self.variant == "joint" else f"/{safe_name(self.variant)}"
        problem, optimiser = safe_name(Path(self.problem).stem), safe_name(self.optimiser)
        return f"{problem}{variant}/{optimiser}/s{self.seed}"


def _key(problem, optimiser, seed, budget, variant, options) -> str:
    return json.dumps(
        [str(problem), str(optimiser), int(seed), int(budget), str(variant), dict(options)],
        sort_keys=True,
        separators=(",", ":"),
    )


def row_key(row: Mapping[str, Any]) -> str:
    """The :meth:`RunSpec.key` of the run a row of ``runs.jsonl`` records."""
    return _key(
        row["problem"],
        row["optimiser"],
        row["seed"],
        row["budget"],
        row.get("variant", "joint"),
        row.get("requested_options", {}),
    )


MAX_SEEDS = 10_000
"""Most seeds of one sweep (``--seeds``), checked before the list is built."""
MAX_SEED = 2**32 - 1
"""Largest seed of a sweep (the optimisers seed 32-bit generators)."""
MAX_RUNS = 100_000
"""Most runs of one grid (problems x optimisers x seeds), checked before the grid is built."""


def parse_seeds(text: str | int) -> tuple[int, ...]:
    """Seeds from ``"5"`` (0..4), ``"3,7,11"`` (a list) or ``"10-14"`` (a range, inclusive):
    at most :data:`MAX_SEEDS` distinct seeds in [0, :data:`MAX_SEED`], counted before any
    list is built."""
    text = str(text).strip()
    expected = (
        f"expected a count N in [1, {MAX_SEEDS}] (seeds 0..N-1), a list '3,7,11' or a range "
        f"'10-14' of at most {MAX_SEEDS} distinct integers in [0, {MAX_SEED}]"
    )
    shown = text if len(text) <= 60 else text[:57] + "..."
    try:
        if "," in text:
            parts = [s for s in text.split(",") if s.strip()]
            if len(parts) > MAX_SEEDS:
                raise ValueError
            seeds = tuple(int(s) for s in parts)
        elif "-" in text.lstrip("-"):
            low, high = (int(s) for s in text.split("-", 1))
            if not 0 <= low <= high <= MAX_SEED or high - low + 1 > MAX_SEEDS:
                raise ValueError
            seeds = tuple(range(low, high + 1))
        else:
            count = int(text)
            if not 1 <= count <= MAX_SEEDS:
                raise ValueError
            seeds = tuple(range(count))
    except ValueError:  # not integers, too many digits, or beyond the bounds
        seeds = ()
    if not seeds or min(seeds) < 0 or max(seeds) > MAX_SEED or len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds {shown!r}: {expected}")
    return seeds


def parse_names(text: str | Sequence[str], what: str) -> tuple[str, ...]:
    """Names from a comma-separated text (or a sequence), stripped, in order, duplicates removed."""
    items = text.split(",") if isinstance(text, str) else list(text)
    names = tuple(dict.fromkeys(s.strip() for s in items if s.strip()))
    if not names:
        raise ValueError(f"{what}: expected a comma-separated list of names, got {text!r}")
    return names


def canonical_problem(spec: str) -> str:
    """``spec`` as the sweep records it: a shipped id as it is, an existing file as its absolute
    path, anything else unchanged (the loader will reject it)."""
    from wmm_gym.tasks import available_problems

    if str(spec) in available_problems():  # a shipped id wins, as in the loader
        return str(spec)
    path = Path(spec).expanduser()
    return str(path.resolve()) if path.is_file() else str(spec)


def grid(
    problems: Iterable[str],
    optimisers: Iterable[str],
    seeds: Iterable[int],
    budget: int,
    *,
    variant: str = "joint",
    options: Mapping[str, Any] | None = None,
) -> list[RunSpec]:
    """Every ``(problem, optimiser, seed)`` combination, problems outermost, as specs; at
    most :data:`MAX_RUNS` of them (``ValueError`` otherwise, before any is built)."""
    problems, optimisers, seeds = list(problems), list(optimisers), list(seeds)
    count = len(problems) * len(optimisers) * len(seeds)
    if count > MAX_RUNS:
        raise ValueError(
            f"a grid of {len(problems)} problems x {len(optimisers)} optimisers x {len(seeds)} "
            f"seeds = {count} runs; expected at most {MAX_RUNS}"
        )
    pairs = tuple(sorted((options or {}).items()))
    return [
        RunSpec(canonical_problem(p), o, int(s), int(budget), variant, pairs)
        for p in problems
        for o in optimisers
        for s in seeds
    ]


# --------------------------------------------------------------------------------------------
# One run (executes in a worker)
# --------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=8)
def cached_evaluator(problem: str) -> Any:
    """The evaluator of ``problem`` (id or path), built once per worker process."""
    from wmm_gym.rpa.evaluator import Evaluator

    return Evaluator(problem)


def result_row(spec: RunSpec, result: Any, **extra: Any) -> dict[str, Any]:
    """The ``runs.jsonl`` row of ``spec``'s ``result`` (an ``optimisers.Result``)."""
    import wmm_gym

    data = result.to_dict()
    return {
        "problem": spec.problem,
        "optimiser": spec.optimiser,
        "seed": spec.seed,
        "budget": spec.budget,
        "variant": spec.variant,
        "requested_options": dict(spec.options),
        "T": data["T"],
        "J": data["J"],
        "cost": data["cost"],
        "feasible": data["feasible"],
        "evaluations": data["evaluations"],
        "wall_time": data["wall_time"],
        "problem_id": data["problem_id"],
        "options": data["options"],
        "version": wmm_gym.__version__,
        **extra,
        "x": data["x"],
        "history": data["history"],
    }


def run_joint(spec: RunSpec) -> dict[str, Any]:
    """One search over the whole decision vector: ``optimisers.minimize`` from the initial guess."""
    import optimisers

    result = optimisers.minimize(
        spec.optimiser,
        cached_evaluator(spec.problem),
        budget=spec.budget,
        seed=spec.seed,
        **dict(spec.options),
    )
    return result_row(spec, result)
