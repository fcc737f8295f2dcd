"""The collocation's solvers reuse the derivative functions of an NLP graph solved before
(wmm_gym.refine.nlp): the oracle is a solver built from scratch, which must give the same
iterates to the bit."""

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
        if fresh:
            nlp.clear_derivatives()
        tr = Tr._Transcription(model, 3, 0.0)
        x0 = np.linspace(0.1, 1.0, sum(tr.sizes))
        S = nlp.solver(tr.nlp, opts)
        out.append((len(nlp._BUILT), np.array(S(x0=x0, lbg=tr.lbg, ubg=tr.ubg)["x"]).ravel()))
    assert [n for n, _ in out] == [1, 1, 1]
    assert np.array_equal(out[0][1], out[1][1]) and np.array_equal(out[1][1], out[2][1])
