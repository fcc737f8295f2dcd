"""The collocation's IPOPT solves: stopping on request (wmm_gym.refine.nlp,
CollocationInterrupted) and the graph each solve runs on.

Oracles: IPOPT's own iteration count and status, the first solve's own result, for Ctrl-C a
child process's exit code and its kept result, and the options each solve is given.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from wmm_gym.refine import collocation as C
from wmm_gym.refine import nlp

from .test_collocation import straight_drive

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(autouse=True)
def _no_stale_flag():
    nlp.clear_interrupt()
    yield
    nlp.clear_interrupt()


def _rosenbrock(n: int = 200, on_eval=None):
    """A chained Rosenbrock NLP whose objective is a callback (``on_eval`` after each call)."""

    class F(ca.Callback):
        def __init__(self):
            ca.Callback.__init__(self)
            self.calls = 0
            self.construct("f", {"enable_fd": True})

        def get_sparsity_in(self, i):
            return ca.Sparsity.dense(n, 1)

        def eval(self, arg):
            self.calls += 1
            if on_eval is not None:
                on_eval(self.calls)
            x = np.asarray(arg[0]).ravel()
            return [float(np.sum(100 * (x[1:] - x[:-1] ** 2) ** 2 + (1 - x[:-1]) ** 2))]

    f = F()
    x = ca.MX.sym("x", n)
    return {"x": x, "f": f(x), "g": x[0]}, f


@pytest.mark.slow
def test_interrupt_stops_ipopt_at_its_next_iteration():
    opts = {"ipopt.max_iter": 500, "ipopt.print_level": 0, "print_time": False,
            "ipopt.hessian_approximation": "limited-memory"}
    problem, f = _rosenbrock()
    free = nlp.solver(problem, opts)
    free(x0=np.full(200, -1.0), lbg=-10, ubg=10)
    assert free.stats()["iter_count"] > 20  # room to stop early
    calls = []

    def stop_at_fifth(n):
        calls.append(n)
        if n == 5:
            nlp.interrupt()

    problem, f = _rosenbrock(on_eval=stop_at_fifth)
    s = nlp.solver(problem, opts)
    s(x0=np.full(200, -1.0), lbg=-10, ubg=10)
    st = s.stats()
    assert st["return_status"] == "User_Requested_Stop"
    assert st["iter_count"] <= 5 < free.stats()["iter_count"]


def test_an_interrupted_collocation_keeps_its_converged_meshes(monkeypatch):
    problem, warm, T_star = straight_drive()
    solve = C._solve
    seen = []

    def stop_after_first(*args, **kwargs):
        out = solve(*args, **kwargs)
        seen.append((out[2], float(out[0][0])))
        if out[1]:
            nlp.interrupt()  # as Ctrl-C would while the next solve runs
        return out

    monkeypatch.setattr(C, "_solve", stop_after_first)
    with pytest.raises(C.CollocationInterrupted) as info:
        C.collocate(problem, warm, nodes=12, max_nodes=96)
    res = info.value.result
    assert isinstance(info.value, KeyboardInterrupt) and not nlp.interrupted()
    # the first start converged; every later solve returned at once, unsolved
    assert seen[0][0] == "Solve_Succeeded" and {s for s, _ in seen[1:]} == {C._STOPPED}
    assert len(seen) >= 2 and res.motion is not None and not res.success
    assert res.mesh == [(12, seen[0][1])] and res.motion.T == seen[0][1]
    assert res.J == pytest.approx(T_star, rel=1e-2)


_CHILD = r"""
import json, sys
import numpy as np
sys.path.insert(0, {root!r})
from tests.refine.test_collocation import straight_drive
from wmm_gym.refine import collocation as C
problem, warm, _ = straight_drive()
solve = C._solve
def announce(*args, **kwargs):
    out = solve(*args, **kwargs)
    if out[1]:
        print("converged", flush=True)
    return out
C._solve = announce
try:
    C.collocate(problem, warm, nodes=24, max_nodes=100000, mesh_tol=1e-12)
except C.CollocationInterrupted as e:
    r = e.result
    print(json.dumps({{"mesh": r.mesh, "T": None if r.motion is None else r.motion.T}}))
    sys.exit(130)
print("finished", flush=True)
"""


@pytest.mark.slow
def test_ctrl_c_during_a_collocation_stops_it_and_keeps_the_result():
    env = dict(os.environ, OMP_NUM_THREADS="1")
    child = subprocess.Popen([sys.executable, "-c", _CHILD.format(root=str(ROOT))],
                             stdout=subprocess.PIPE, text=True, cwd=ROOT, env=env)
    try:
        lines = []
        while len(lines) < 2:  # both first-mesh starts converged: a finer mesh is being solved
            line = child.stdout.readline()
            assert line, "the child ended before converging twice"
            lines.append(line.strip())
        assert lines == ["converged", "converged"]
        child.send_signal(signal.SIGINT)
        t0 = time.monotonic()
        out, _ = child.communicate(timeout=60)
        took = time.monotonic() - t0
    finally:
        child.kill()
    assert child.returncode == 130, out
    kept = json.loads(out.strip().splitlines()[-1])
    assert len(kept["mesh"]) >= 1 and kept["T"] == pytest.approx(kept["mesh"][-1][1])
    assert took < 5.0  # one IPOPT iteration, not the rest of the mesh refinement
    print(f"stopped {took:.2f} s after SIGINT")


def test_long_chains_run_cold_and_first_mesh_solves_on_the_sx_graph(monkeypatch):
    """A long chain's cold solves (any mesh) and its solves on meshes of the first mesh's size
    (warm re-solves and repairs) are expanded to SX; its warm solves of larger (refined) meshes
    and every solve of a short chain are not."""
    from wmm_gym.refine import transcription as Tr
    from wmm_gym.tasks import load_problem

    seen = []

    class Stub:
        def __call__(self, **kw):
            return {"x": kw["x0"]}

        def stats(self):
            return {"success": True, "return_status": "Solve_Succeeded"}

    def record(problem, opts, **kw):
        seen.append(opts["expand"])
        return Stub()

    monkeypatch.setattr(nlp, "solver", record)
    data = Path(__file__).parent / "data"
    for name, na in (("p2", 2), (str(data / "ur5m-obstacles.toml"), 6)):
        model = Tr._Model(load_problem(name), 0.02)
        assert model.na == na
        for N in (2, C._EXPAND_NODES + 1):
            tr = Tr._Transcription(model, N, 0.0)
            for mu in (C._MU_ARM_BLENDED, C._MU_WARM, C._MU_REFINE):
                C._solve(tr, np.zeros(sum(tr.sizes)), None, None, 10, False, mu)
    assert seen == [False] * 6 + [True, True, True] + [True, True, False]
