"""The shipped problems as test parameters: the end-effector goal of the 8-joint robot
(mm7-reach, whose every decode runs the reach's Gauss-Newton steps) with ``-m slow`` only."""

from __future__ import annotations

import pytest

from wmm_gym.tasks import available_problems

SLOW = {"mm7-reach"}


def shipped_problems() -> list:
    return [pytest.param(p, marks=pytest.mark.slow) if p in SLOW else p
            for p in available_problems()]
