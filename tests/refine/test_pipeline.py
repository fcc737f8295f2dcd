"""The refinement pipeline's fallbacks: a collocation that fails to converge, raises, or returns
a motion that breaks a bound leaves the verified re-timed result with its reason; a re-timing that
fails leaves the RPA result. Never a worse or an unverified result."""

import dataclasses
import sys
import types

import numpy as np
import pytest

import optimisers
from wmm_gym.model import dynamics
from wmm_gym.refine import pipeline
from wmm_gym.refine.retime import RetimingError
from wmm_gym.rpa.evaluator import Evaluator


@dataclasses.dataclass
class _Result:
    success: bool
    message: str
    motion: object
    J: float
    mesh: list


def _fake(monkeypatch, collocate):
    mod = types.ModuleType("wmm_gym.refine.collocation")
    mod.collocate = collocate
    mod.CollocationResult = _Result
    monkeypatch.setitem(sys.modules, "wmm_gym.refine.collocation", mod)


@pytest.fixture(scope="module")
def ev():
    return Evaluator("p1")


def test_collocation_not_converged_falls_back_to_retimed(ev, monkeypatch):
    _fake(monkeypatch, lambda problem, warm, **kw: _Result(False, "iteration limit", None, 0, []))
    R = pipeline.refine(ev, ev.initial_guess(), forward=False)
    assert R.stage == "retimed" and R.stages["retimed"].ok
    assert "did not converge: iteration limit" in R.reason
    assert R.T < R.rpa_T and R.J == pytest.approx(R.T)
    assert len(R.motion) == 1000 and np.allclose(np.diff(R.motion.t), R.T / 999)


@pytest.mark.slow
def test_collocation_breaking_a_bound_is_rejected(ev, monkeypatch):
    def too_fast(problem, warm, **kw):  # the warm start, 5 % faster: the torques exceed bounds
        k = 0.95
        qd, qdd = warm.qd / k, warm.qdd / k**2
        c = dynamics.coefficients(problem.robot, warm.q[None], qd[None], qdd[None])
        m = dataclasses.replace(warm, t=warm.t * k, T=warm.T * k, qd=qd, qdd=qdd,
                                tau=c.D_tau[0] + c.Q_tau[0])
        return _Result(True, "ok", m, m.T, [(len(m) // 10, m.T)])

    _fake(monkeypatch, too_fast)
    R = pipeline.refine(ev, ev.initial_guess(), forward=False)
    assert R.stage == "retimed"
    assert not R.stages["collocation"].ok and "torque" in R.stages["collocation"].reason
    assert R.T == pytest.approx(R.stages["retimed"].T)


def test_collocation_raising_and_retiming_failing_fall_back_to_rpa(ev, monkeypatch):
    def boom(problem, warm, **kw):
        raise RuntimeError("solver crashed")

    def no_timing(*a, **kw):
        raise RetimingError("no timing")

    _fake(monkeypatch, boom)
    monkeypatch.setattr(pipeline, "retime", no_timing)
    x = ev.initial_guess()
    R = optimisers.refine(ev, x, forward=False)
    assert R.stage == "rpa" and "no timing" in R.reason and "solver crashed" in R.reason
    assert R.T == R.rpa_T == pytest.approx(float(ev.evaluate(x).T[0]))


@pytest.mark.slow
def test_refine_result_of_an_optimiser(ev, monkeypatch):
    _fake(monkeypatch, lambda problem, warm, **kw: _Result(False, "off", None, 0, []))
    res = optimisers.minimize("random", ev, budget=64, seed=0)
    R = optimisers.refine(ev, res)
    assert R.rpa_J == pytest.approx(res.J)
    assert R.J <= R.rpa_J
    if R.stage == "retimed":
        assert R.stages["retimed"].verify.forward_deviation < 0.02


@pytest.mark.slow
def test_unsettled_collocation_is_verified_not_trusted(ev, monkeypatch):
    """A collocation whose mesh did not settle but returns a motion: the verification decides;
    the warm start itself comes back, so it is verified but not better, and rejected."""
    _fake(monkeypatch, lambda problem, warm, **kw: _Result(False, "mesh not settled", warm,
                                                           warm.T, [(len(warm) // 10, warm.T)]))
    R = pipeline.refine(ev, ev.initial_guess(), forward=False)
    assert R.stage == "retimed"
    assert "not below" in R.stages["collocation"].reason


def test_an_infeasible_candidate_keeps_its_rpa_motion_at_the_least_violating_T(evaluator):
    """p7 cannot end at rest (its goal posture needs 53.96 N m on a2, bound 45): nothing to
    refine; the motion written for it is its replay at the least-violating T, not a NaN T."""
    from wmm_gym.refine.pipeline import refine as refine_pipeline

    ev = evaluator("p7")
    x = ev.initial_guess()
    out = refine_pipeline(ev, x, collocation=False)
    assert out.stage == "rpa" and "infeasible" in out.reason
    tr = ev.trajectory(x)
    assert np.isfinite(out.motion.T) and out.motion.T == pytest.approx(float(tr.t[-1]))


def test_a_motion_a_little_too_fast_is_slowed_until_it_verifies(ev):
    """A verified time-optimal motion made 0.1 % faster breaks a torque bound; slowed
    uniformly (the same path) it verifies again, at a T between the two; 5 % too fast is
    beyond the slow-downs tried."""
    R = pipeline.refine(ev, ev.initial_guess(), collocation=False, forward=False)
    assert R.stage == "retimed"
    m, problem, opts = R.motion, ev.problem, {"forward": False}
    K = (len(m) - 1) // 10
    fast = pipeline.slow_motion(problem, m, 0.999)
    rep = pipeline.verify(problem, fast, mesh_points=K, **opts)
    assert not rep.ok and "torque" in rep.reason
    (slow, srep), k = pipeline.slowed_to_verify(problem, fast, K, opts, rep)
    assert srep.ok and k > 1.0 and slow.T == pytest.approx(fast.T * k)
    assert fast.T < slow.T <= m.T * 1.02
    np.testing.assert_array_equal(slow.q, fast.q)  # the same path
    faster = pipeline.slow_motion(problem, m, 0.95)
    rep = pipeline.verify(problem, faster, mesh_points=K, **opts)
    assert pipeline.slowed_to_verify(problem, faster, K, opts, rep) is None


def test_the_collocation_gets_a_budget_of_counts_and_a_clock_cap_only_when_asked(ev,
                                                                               monkeypatch):
    seen = []

    def record(problem, warm, **kw):
        seen.append(kw)
        return _Result(False, "off", None, 0, [])

    _fake(monkeypatch, record)
    budget = pipeline.Budget(max_iter=33, total_iter=77, mesh_levels=2, max_nodes=40)
    pipeline.refine(ev, ev.initial_guess(), budget=budget, forward=False)
    kw = seen[-1]
    assert (kw["max_iter"], kw["total_iter"], kw["mesh_levels"], kw["max_nodes"]) == (
        33, 77, 2, 40)
    assert "max_seconds" not in kw  # the default: no clock at all
    pipeline.refine(ev, ev.initial_guess(), budget=pipeline.Budget(max_seconds=500.0),
                    forward=False)
    assert 1.0 <= seen[-1]["max_seconds"] <= 500.0
    assert "total_iter" not in seen[-1]  # the collocation's own default


def test_the_best_verified_of_several_starts_is_kept(ev, monkeypatch):
    """Two starts (the initial guess and a random search's best), the collocation off: the
    result is the one of least verified J of the two refined alone (the oracle), its records
    say which was accepted and why the other was not, and every step was reported."""
    _fake(monkeypatch, lambda problem, warm, **kw: _Result(False, "off", None, 0, []))
    x0 = ev.initial_guess()
    x1 = optimisers.minimize("random", ev, budget=64, seed=1).x
    alone = [pipeline.refine_one(ev, x, forward=False) for x in (x0, x1)]
    lines = []
    R = pipeline.refine(ev, x0, starts=[("random", x1)], forward=False, report=lines.append)
    best = int(np.argmin([a.J for a in alone]))
    assert R.J == alone[best].J and np.array_equal(R.x, (x0, x1)[best])
    assert R.rpa_T == alone[0].rpa_T  # the search's answer stays the reference
    assert [r["accepted"] for r in R.starts] == [best == 0, best == 1]
    assert [r["start"] for r in R.starts] == ["search best", "random"]
    loser = R.starts[1 - best]
    assert "not below the accepted" in loser["reason"] and loser["T_retimed"] == pytest.approx(
        alone[1 - best].stages["retimed"].T)
    assert any(t.startswith("start 1/2 (search best): re-timed T =") for t in lines)
    assert any(t.startswith("start 2/2 (random): re-timed T =") for t in lines)


def test_the_archive_holds_the_feasible_incumbents_in_order(evaluator):
    ev = evaluator("p2")
    res = optimisers.minimize("cmaes", ev, budget=500, seed=0)
    assert res.feasible and len(res.archive) >= 2
    J = np.array([a[2] for a in res.archive])
    assert np.all(np.diff(J) < 0) and J[-1] == res.J and np.array_equal(res.archive[-1][0], res.x)
    X = np.array([a[0] for a in res.archive])
    cert = ev.certify(X)  # the oracle: the recorded values are the certified ones
    assert cert.feasible.all() and np.allclose(cert.J, J, rtol=0, atol=1e-12)


def test_candidates_are_the_farthest_archive_members_within_the_cost_window():
    from wmm_gym.refine import starts

    x = np.zeros(4)
    pts = [np.full(4, 0.3), np.full(4, 0.31), np.full(4, -0.2), np.full(4, 0.01), np.full(4, 0.9)]
    Js = [1.02, 1.01, 1.03, 1.001, 1.2]  # the last outside the 5 % window
    archive = [(p, J, J) for p, J in zip(pts, Js, strict=True)] + [(x, 1.0, 1.0)]
    got = starts.candidates(None, x, archive, 3)
    # brute force: greedy farthest-point order from x over the members in the window, the
    # ones nearer than DISTINCT to a start chosen left out
    assert [g[1][0] for g in got] == [0.31, -0.2]  # 0.3 and 0.01: too near a start chosen
    assert got[0][0] == "archive (RPA J 1.0100)"
    assert [g[0] for g in starts.candidates(None, x, archive, 1)] == [got[0][0]]
    assert starts.candidates(None, x, archive, 0) == []


@pytest.mark.slow
def test_only_the_start_of_the_best_first_mesh_is_refined_in_full(ev, monkeypatch):
    """A collocation that returns its warm start (first mesh T = the re-timed T): every start is
    screened on its first mesh alone (mesh_levels 0), then the one of least re-timed T (the
    oracle: each refined alone) is refined in full, once."""
    calls = []

    def echo(problem, warm, **kw):
        calls.append(kw.get("mesh_levels"))
        return _Result(False, "echo", warm, warm.T, [(len(warm) // 10, warm.T)])

    _fake(monkeypatch, echo)
    x0 = ev.initial_guess()
    x1 = optimisers.minimize("random", ev, budget=64, seed=1).x
    T = [pipeline.refine_one(ev, x, forward=False).stages["retimed"].T for x in (x0, x1)]
    for first, second in ((x0, x1), (x1, x0)):
        calls.clear()
        R = pipeline.refine(ev, first, starts=[("other", second)], forward=False)
        wins = T[second is x1] < T[second is not x1]
        assert calls == [0, 0, None]
        assert ("not refined further" in R.starts[1]["reason"]) == (not wins)
        assert ("not refined further" in R.starts[0]["reason"]) == (wins and not
                                                                    R.starts[0]["accepted"])


@pytest.mark.slow
def test_the_start_refined_in_full_is_not_re_timed_again(ev, monkeypatch):
    """The full refinement of the screened start takes its re-timing stage from the screening:
    one re-timing per start, and the same motion to the bit as a re-timing from scratch."""
    def echo(problem, warm, **kw):
        return _Result(False, "echo", warm, warm.T, [(len(warm) // 10, warm.T)])

    _fake(monkeypatch, echo)
    retime, calls = pipeline._retime_stage, []

    def counted(evaluator, x, **kw):
        calls.append(x.copy())
        return retime(evaluator, x, **kw)

    monkeypatch.setattr(pipeline, "_retime_stage", counted)
    x0 = ev.initial_guess()
    x1 = x0 + 0.01
    R = pipeline.refine(ev, x0, starts=[("other", x1)], forward=False)
    assert len(calls) == 2  # one per start, none for the full refinement
    alone = pipeline.refine_one(ev, R.x, forward=False)  # the oracle: from scratch
    assert R.stage == alone.stage and R.T == alone.T
    assert np.array_equal(R.motion.q, alone.motion.q)


def test_a_swung_arm_start_is_collocated_without_the_arm_blend(ev, monkeypatch):
    """The first mesh's arm-blended start would replace a swing start's arm motion (the point
    of that start) by a straight blend: the collocation of a start of kind "swing" is asked
    for its warm start alone, every other start's for the blend first."""
    from wmm_gym.refine import collocation as C
    from wmm_gym.refine.starts import Start

    seen = []

    def collocate(problem, warm, blend=True, **kw):
        seen.append(blend)
        return _Result(False, "not run", None, float("nan"), [])

    _fake(monkeypatch, collocate)
    x0 = ev.initial_guess()
    pipeline.refine(ev, x0, starts=[Start("swung", x0, None, "swing")], forward=False)
    assert seen[:2] == [True, False]
    warm = pipeline.rpa_motion(ev, x0, 50)
    assert [name for name, *_ in C._starts(warm, blend=False)] == ["warm"]
    assert [name for name, *_ in C._starts(warm)] == ["arm blended", "warm"]


def test_a_start_whose_path_has_no_timing_costs_no_collocation_slot(monkeypatch):
    """p5a's corridor guess ends where the robot tips over at rest: no travel time, its
    re-timing fails at once. With two starts to collocate, it does not count: the start after
    it is collocated in its place, the next one is left out and says why."""
    from wmm_gym.refine.starts import Start, corridor_start

    seen = []

    def collocate(problem, warm, **kw):
        seen.append(warm.T)
        return _Result(False, "not run", None, float("nan"), [])

    _fake(monkeypatch, collocate)
    ev5 = Evaluator("p5a")
    c = corridor_start(ev5)  # on the route to a goal the robot stands still in
    timeless = Start("timeless", ev5.initial_guess(), ev5, "corridor")
    others = [timeless, Start("second", c.x, c.evaluator, "corridor", c.milestones),
              Start("third", c.x, c.evaluator, "corridor", c.milestones)]
    R = pipeline.refine(c.evaluator, c.x, starts=others, forward=False, collocated=2)
    assert len(seen) == 2  # the search best and "second"
    rec = {r["start"]: r for r in R.starts}
    assert rec["timeless"]["T_retimed"] is None and "T_collocation" not in rec["timeless"]
    assert "T_collocation" in rec["second"]
    assert rec["third"]["reason"] == "not refined: 2 starts collocated before it"
    pipeline.refine(c.evaluator, c.x, starts=others, forward=False)  # no count: every start
    assert len(seen) == 2 + 3
