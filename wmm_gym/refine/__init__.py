"""Refinement of RPA trajectories: time-optimal re-timing, collocation, verification.

Stages: :mod:`~wmm_gym.refine.retime` re-times the best RPA path time-optimally
(TOPP-RA), :mod:`~wmm_gym.refine.collocation` optimises the whole motion locally (direct
collocation), :mod:`~wmm_gym.refine.verify` checks a refined motion with the project's own
dynamics and collision code and a forward simulation, and :mod:`~wmm_gym.refine.pipeline`
chains them, keeping the best verified result. Importing this package imports none of the
stages' heavy dependencies (toppra, casadi).
"""

from wmm_gym.refine.types import Motion

__all__ = ["Motion"]
