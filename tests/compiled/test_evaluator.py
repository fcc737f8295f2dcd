"""``Evaluator(p, backend="compiled")`` against ``backend="numpy"`` (the reference) on every
shipped problem: the same margins, T, J and cost to 1e-12 relative, the same feasibility and
certified T, whatever stages are compiled (an infeasible row's margins, taken at its
least-violating T, to 1e-6)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.compiled.shipped import shipped_problems
from wmm_gym.compiled import dynamics as compiled
from wmm_gym.envs.task import TaskPool
from wmm_gym.model import dynamics
from wmm_gym.rpa.evaluator import BACKEND_VARIABLE, Evaluation, Evaluator
from wmm_gym.rpa.multitask import MultiTaskEvaluator

RTOL = 1e-12


def _close(a: np.ndarray, b: np.ndarray, what: str, atol: float = 0.0,
           rtol: float = RTOL) -> None:
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape, what
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=what)
    np.testing.assert_array_equal(np.isinf(a), np.isinf(b), err_msg=what)
    ok = np.isfinite(a)
    np.testing.assert_allclose(b[ok], a[ok], rtol=rtol, atol=atol, err_msg=what)
    np.testing.assert_array_equal(b[np.isinf(a)], a[np.isinf(a)], err_msg=what)


#: An infeasible row's margins are taken at its least-violating T, which a grid-and-zoom search
#: finds: a rounding-level difference of its inputs moves it by far more than the rounding.
INFEASIBLE_RTOL = 1e-6


def assert_same(ref: Evaluation, out: Evaluation) -> None:
    np.testing.assert_array_equal(out.feasible, ref.feasible)
    f, i = ref.feasible, ~ref.feasible
    for name in ("cost", "T", "J", "T_eval"):
        _close(getattr(ref, name)[f], getattr(out, name)[f], name)
    _close(ref.cost[i], out.cost[i], "graded cost", atol=RTOL)
    _close(ref.T_eval[i], out.T_eval[i], "T_eval of infeasible rows", rtol=INFEASIBLE_RTOL)
    assert list(out.margins) == list(ref.margins)
    for name in ref.margins:
        # a margin near zero (a near contact) compares to its quantity's scale (m, N m: 1)
        _close(ref.margins[name][f], out.margins[name][f], f"margin {name}", atol=RTOL)
        _close(ref.violations[name][f], out.violations[name][f], f"violation {name}",
               atol=RTOL)
        for table, what in ((ref.margins, out.margins), (ref.violations, out.violations)):
            np.testing.assert_allclose(what[name][i], table[name][i], rtol=INFEASIBLE_RTOL,
                                       atol=INFEASIBLE_RTOL, err_msg=f"{name} of infeasible rows")


def candidates(ev: Evaluator, n: int, seed: int) -> np.ndarray:
    """The initial guess, then perturbations of it (feasible and infeasible ones) and uniform
    random points of the box."""
    rng = np.random.default_rng(seed)
    x0 = ev.initial_guess()
    near = np.clip(x0 + rng.normal(0.0, 0.15, (n, ev.dim)), -1.0, 1.0)
    return np.vstack([x0, near, rng.uniform(-1.0, 1.0, (2, ev.dim))])


@pytest.mark.parametrize("pid", shipped_problems())
def test_compiled_backend_evaluates_and_certifies_as_the_reference(pid):
    ref, out = Evaluator(pid, backend="numpy"), Evaluator(pid, backend="compiled")
    X = candidates(ref, 6, seed=sum(map(ord, pid)))
    e_ref, e_out = ref.evaluate(X), out.evaluate(X)
    assert_same(e_ref, e_out)
    c_ref, c_out = ref.certify(X, e_ref), out.certify(X, e_out)
    assert_same(c_ref, c_out)
    # certified T: the same to rounding (a numpy built with other vector sin/cos may differ
    # from numba's libm in the last bit)
    np.testing.assert_allclose(c_out.T, c_ref.T, rtol=1e-12, atol=0)
    assert_same(ref.certify(X[:1]), out.certify(X[0]))  # B = 1, one (d,) row


def test_multitask_evaluator_uses_the_backend():
    """The multi-task path (the vector env's) computes with its reference evaluator's backend."""
    problems = [task.problem for task in TaskPool("p2", seed=5, size=3)]
    refs = [Evaluator(p, backend="numpy") for p in problems]
    outs = [Evaluator(p, backend="compiled") for p in problems]
    X = np.vstack([candidates(ev, 2, seed=k) for k, ev in enumerate(refs)])
    tasks = np.repeat(np.arange(3), len(X) // 3)
    a = MultiTaskEvaluator(refs).evaluate(X, tasks, certify=True)
    b = MultiTaskEvaluator(outs).evaluate(X, tasks, certify=True)
    assert a.feasible.any()
    assert_same(a, b)


def test_unknown_backend_is_refused(monkeypatch):
    with pytest.raises(ValueError, match="backend must be one of numpy, compiled; got 'cuda'"):
        Evaluator("p2", backend="cuda")
    monkeypatch.setenv(BACKEND_VARIABLE, "cuda")
    with pytest.raises(ValueError, match=r"WMM_GYM_BACKEND='cuda'; expected one of numpy"):
        Evaluator("p2")


def test_default_backend_follows_the_environment(monkeypatch):
    monkeypatch.delenv(BACKEND_VARIABLE, raising=False)
    ev = Evaluator("p1")
    assert ev.backend == "numpy" and ev.coefficients is dynamics.coefficients
    assert ev.certifier.dynamics is dynamics.coefficients
    monkeypatch.setenv(BACKEND_VARIABLE, "compiled")
    assert Evaluator("p1").certifier.dynamics is compiled.coefficients
