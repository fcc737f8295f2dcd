"""The Random-Profile Approach's fitness, in data-flow order: splines and the corridor roadmap,
control points -> sampled profiles (:mod:`.profiles`), initial guess and decimation
(:mod:`.corridor`), the constraint registry (:mod:`.constraints`: every bound's name, units,
windows in u, excess and grading), admissible windows in u (:mod:`.windows`), J(T)
(:mod:`.cost`), the grading of infeasible candidates (:mod:`.excess`, :mod:`.grading`), the
clipping process (:mod:`.clipping`), the batched evaluator (:mod:`.evaluator`)."""
