"""The collocation's solvers reuse the derivative functions of an NLP graph solved before, and
the outcome of an identical solve (wmm_gym.refine.nlp): the oracle is a solver built from
scratch, which must give the same iterates to the bit."""

from __future__ import annotations

import numpy as np


def test_a_solver_of_a_graph_solved_before_reuses_its_derivatives_to_the_bit():
    from wmm_gym.refine import nlp
    from wmm_gym.refine import transcription as Tr
    from wmm_gym.tasks import load_problem

    model = Tr._Model(load_problem("p1"), 0.02)
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.max_iter": 8,
            "ipopt.mu_init": 1e-2}
    out = []
    for fresh in (True, False, True):
        nlp.clear_solutions()  # the derivatives' reuse, not the solve's, is tested here
        if fresh:
            nlp.clear_derivatives()
        tr = Tr._Transcription(model, 3, 0.0)
        x0 = np.linspace(0.1, 1.0, sum(tr.sizes))
        S = nlp.solver(tr.nlp, opts)
        x = np.array(S(x0=x0, lbg=tr.lbg, ubg=tr.ubg)["x"]).ravel()
        out.append((len(nlp._BUILT), x))
    assert [n for n, _ in out] == [1, 1, 1]
    assert np.array_equal(out[0][1], out[1][1]) and np.array_equal(out[1][1], out[2][1])


def _p1_nlp(N: int = 3):
    from wmm_gym.refine import transcription as Tr
    from wmm_gym.tasks import load_problem

    tr = Tr._Transcription(Tr._Model(load_problem("p1"), 0.02), N, 0.0)
    return tr, np.linspace(0.1, 1.0, sum(tr.sizes))


def test_an_identical_solve_is_handed_back_without_ipopt_and_to_the_bit():
    from wmm_gym.refine import nlp

    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.max_iter": 8,
            "ipopt.mu_init": 1e-2}
    tr, x0 = _p1_nlp()
    nlp.clear_solutions()
    nlp.clear_derivatives()
    first = nlp.solver(tr.nlp, opts)
    a = first(x0=x0, lbg=tr.lbg, ubg=tr.ubg)
    tr2, _ = _p1_nlp()  # the same NLP built again, as a second refinement of a start does
    again = nlp.solver(tr2.nlp, opts)
    b = again(x0=x0.copy(), lbg=tr2.lbg, ubg=tr2.ubg)
    assert again._solver is None  # no solver built, no IPOPT run
    for k in ("x", "f", "g", "lam_x", "lam_g"):
        assert np.array_equal(np.array(a[k]), np.array(b[k]))
    assert again.stats()["iter_count"] == first.stats()["iter_count"] == 8
    assert again.stats()["return_status"] == first.stats()["return_status"]
    # the oracle: a solver built from scratch
    nlp.clear_solutions()
    nlp.clear_derivatives()
    c = nlp.solver(tr2.nlp, opts)(x0=x0, lbg=tr2.lbg, ubg=tr2.ubg)
    assert np.array_equal(np.array(a["x"]), np.array(c["x"]))


def test_another_start_another_option_or_a_clock_cap_runs_ipopt():
    from wmm_gym.refine import nlp

    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.max_iter": 5,
            "ipopt.mu_init": 1e-2}
    tr, x0 = _p1_nlp()
    nlp.clear_solutions()
    a = nlp.solver(tr.nlp, opts)(x0=x0, lbg=tr.lbg, ubg=tr.ubg)
    other_x0 = x0.copy()
    other_x0[0] += 1e-12  # one bit of the initial point changed
    for o, x in (({**opts}, other_x0), ({**opts, "ipopt.max_iter": 4}, x0),
                 ({**opts, "ipopt.max_wall_time": 1e6}, x0)):
        S = nlp.solver(tr.nlp, o)
        b = S(x0=x, lbg=tr.lbg, ubg=tr.ubg)
        assert S._solver is not None  # IPOPT ran
        if "ipopt.max_wall_time" in o:  # the same solve, run (never remembered)
            assert np.array_equal(np.array(a["x"]), np.array(b["x"]))
            assert len(nlp._SOLVED) == 3


def test_the_solves_remembered_are_capped_in_size_oldest_first(monkeypatch):
    from wmm_gym.refine import nlp

    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.max_iter": 2}
    tr, x0 = _p1_nlp()
    nlp.clear_solutions()
    one = sum(v.nnz() for v in nlp.solver(tr.nlp, opts)(x0=x0, lbg=tr.lbg, ubg=tr.ubg).values())
    monkeypatch.setattr(nlp, "_KEEP_DOUBLES", one)
    (first,) = nlp._SOLVED
    nlp.solver(tr.nlp, opts)(x0=x0 + 0.5, lbg=tr.lbg, ubg=tr.ubg)
    assert len(nlp._SOLVED) == 1 and first not in nlp._SOLVED


def test_the_heartbeat_counts_ipopt_s_iterations_and_leaves_the_solve_unchanged():
    from wmm_gym.refine import nlp

    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.max_iter": 8,
            "ipopt.mu_init": 1e-2, "expand": True}
    tr, x0 = _p1_nlp()
    nlp.clear_solutions()
    nlp.clear_derivatives()
    quiet = nlp.solver(tr.nlp, opts)
    a = quiet(x0=x0, lbg=tr.lbg, ubg=tr.ubg)
    nlp.clear_solutions()
    nlp.clear_derivatives()
    lines: list[str] = []
    with nlp.heartbeat(lines.append, every=0.0):  # a line at every iteration
        told = nlp.solver(tr.nlp, opts)
        b = told(x0=x0, lbg=tr.lbg, ubg=tr.ubg)
    assert np.array_equal(np.array(a["x"]), np.array(b["x"]))
    n = told.stats()["iter_count"]
    # the set-up line once, then one per iteration callback: IPOPT calls it at iterations 0..n
    assert lines[0].startswith("expanding the NLP")
    assert lines[1:] == [f"IPOPT iteration {k}" for k in range(n + 1)]
    with nlp.heartbeat(lines.append, every=1e9):  # nothing within the interval
        nlp.clear_solutions()
        nlp.solver(tr.nlp, opts)(x0=x0, lbg=tr.lbg, ubg=tr.ubg)
    assert len(lines) == n + 2
