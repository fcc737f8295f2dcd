"""The Random-Profile Approach's fitness, in data-flow order: splines and the corridor roadmap,
control points -> sampled profiles (:mod:`.profiles`), initial guess and decimation
(:mod:`.corridor`), admissible windows in T (:mod:`.clipping`), the batched evaluator
(:mod:`.evaluator`)."""
