"""The same input gives the same answer, bit for bit, on an idle machine and on a busy one:
every budget of the refinement counts work (IPOPT iterations, mesh levels, starts), never
seconds. Each test runs the same thing twice, once beside a CPU-bound process, and compares
every field (timing fields excepted)."""

from __future__ import annotations

import contextlib
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from tests.refine.test_collocation import straight_drive
from wmm_gym.refine.collocation import collocate

#: fields of a solution.json that measure time (they alone may differ between two runs)
TIMING_FIELDS = frozenset({"wall_time", "cpu_time", "seconds", "elapsed"})


@contextlib.contextmanager
def busy():
    """A process spinning on a core while the block runs (killed after it)."""
    spin = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        yield
    finally:
        spin.kill()
        spin.wait()


def differences(a, b, path="") -> list[str]:
    """The paths where two JSON values differ, timing fields left out."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = [f"{path}/{k}: only in one" for k in a.keys() ^ b.keys()]
        for k in a.keys() & b.keys():
            if k not in TIMING_FIELDS:
                out += differences(a[k], b[k], f"{path}/{k}")
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: lengths {len(a)} != {len(b)}"]
        pairs = enumerate(zip(a, b, strict=True))
        return [d for i, (u, v) in pairs for d in differences(u, v, f"{path}[{i}]")]
    same = a == b or (isinstance(a, float) and isinstance(b, float)
                      and math.isnan(a) and math.isnan(b))
    return [] if same else [f"{path}: {a!r} != {b!r}"]


def test_differences_sees_a_changed_bit_and_ignores_timing():
    a = {"x": [0.1, 0.2], "wall_time": 3.0, "s": {"seconds": 1.0, "T": 1.0}}
    b = {"x": [0.1, float(np.nextafter(0.2, 1.0))], "wall_time": 9.0,
         "s": {"seconds": 2.0, "T": 1.0}}
    assert differences(a, b) == ["/x[1]: 0.2 != 0.20000000000000004"]
    assert differences(a, {**a, "wall_time": 1.0}) == []


def test_collocation_gives_the_same_motion_under_load():
    """The straight drive, its mesh refined twice: the whole mesh history and the motion bit
    for bit the same beside a spinning process."""
    problem, warm, _ = straight_drive()
    kw = {"nodes": 8, "max_nodes": 32}
    first = collocate(problem, warm, **kw)
    with busy():
        second = collocate(problem, warm, **kw)
    assert first.motion is not None and len(first.mesh) >= 2
    assert first.mesh == second.mesh and first.message == second.message
    for name in ("t", "q", "qd", "qdd", "tau"):
        assert np.array_equal(getattr(first.motion, name), getattr(second.motion, name)), name


def _solve(out, problem="p1", *extra):
    cmd = [sys.executable, "-m", "experiments.cli", "solve", problem, "--no-figures",
           "--out", str(out), *extra]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=3600)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads((out / "solution.json").read_text()), done.stderr


@pytest.mark.slow
def test_a_solve_gives_the_same_solution_json_under_load(tmp_path):
    """``wmm-rpa solve p1`` (search and refinement, the collocation included) twice, the
    second beside a spinning process: the same solution.json but for its timing fields; and
    a line per refinement step on stderr (a pipe)."""
    args = ("p1", "--budget", "120", "--seed", "3")
    first, log = _solve(tmp_path / "idle", *args)
    with busy():
        second, _ = _solve(tmp_path / "busy", *args)
    assert first["refined"]["stage"] == "collocation", first["refined"]["reason"]
    assert differences(first, second) == []
    steps = [line for line in log.splitlines() if line.startswith("refine: ")]
    assert any("re-timed T" in s for s in steps) and any("collocation N = " in s for s in steps)


@pytest.mark.slow
@pytest.mark.parametrize("problem", ["p2", "p5a"])
def test_a_default_solve_gives_the_same_solution_json_under_load(tmp_path, problem):
    """``wmm-rpa solve P`` with its defaults (the search's budget, every refinement start),
    twice, the second beside a spinning process: the same solution.json but for timing."""
    first, _ = _solve(tmp_path / "idle", problem)
    with busy():
        second, _ = _solve(tmp_path / "busy", problem)
    assert differences(first, second) == []
