"""An infeasible candidate is replayed (and drawn) at its least-violating travel time, not at a
placeholder: checked against a brute-force scan of T with the project's dynamics (test_dynamics
checks those against Pinocchio)."""

from __future__ import annotations

import numpy as np

from wmm_gym.model import dynamics


def _scan(ev, x, T):
    prof = ev.parametrisation.profiles(x[None])
    return dynamics.coefficients(ev.robot, prof.q, prof.q_xi, prof.q_xixi), T


def _excess(ev, coef, T):
    """The largest normalised excess at T of the torque bounds and the ZMP (-phi: for the
    planar wmm2 the evaluator's stability excess reads as -phi)."""
    lim = ev.problem.limits
    ref = np.maximum(np.abs(lim.tau_min), np.abs(lim.tau_max))
    tau = coef.tau(T)[0]
    torque = np.max(np.maximum(tau - lim.tau_max, lim.tau_min - tau) / ref)
    return max(torque, -coef.phi(T)[0].min()) if ev.problem.stability else torque


def test_stability_breaker_is_drawn_at_its_least_violating_T(evaluator):
    ev = evaluator("p4-zmp")
    x = ev.initial_guess()
    traj = ev.trajectory(x)
    assert not traj.feasible and traj.evaluation["failed"] == ["stability"]
    T_drawn = float(traj.t[-1])
    coef, Ts = _scan(ev, x, np.geomspace(0.5, 200.0, 4000))
    least = min(_excess(ev, coef, T) for T in Ts)
    assert least > 0  # no T makes it feasible
    assert _excess(ev, coef, T_drawn) <= least * (1 + 1e-3)
    assert not np.isclose(T_drawn, 1.0)


def test_gravity_breaker_is_drawn_at_a_finite_T_near_its_least_excess(evaluator):
    ev = evaluator("p7")  # the goal posture needs 53.96 N m on a2 at rest (bound 45)
    x = ev.initial_guess()
    traj = ev.trajectory(x)
    assert not traj.feasible and "torque" in traj.evaluation["failed"]
    T_drawn = float(traj.t[-1])
    assert np.isfinite(T_drawn) and T_drawn > 1.0
    lim = ev.problem.limits
    ref = np.maximum(np.abs(lim.tau_min), np.abs(lim.tau_max))

    def excess(T):
        tau = coef.tau(T)[0]
        return np.max(np.maximum(tau - lim.tau_max, lim.tau_min - tau) / ref)

    coef, Ts = _scan(ev, x, np.geomspace(0.5, 1e4, 3000))
    least = min(excess(T) for T in Ts)
    assert least > 0
    assert excess(T_drawn) <= least * (1 + 2e-3)
    np.testing.assert_allclose(np.abs(traj.tau).max(axis=0)[3], 53.96, atol=0.05)
