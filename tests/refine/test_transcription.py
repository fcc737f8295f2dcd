"""The transcription's assembly of rows and bounds (wmm_gym.refine.transcription)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from wmm_gym.refine import transcription as Tr


def test_rows_and_bounds_of_different_sizes_are_refused():
    rows = Tr._Constraints()
    x = ca.MX.sym("x", 3)
    rows.add(x, np.zeros(3), np.ones(3))
    with pytest.raises(ValueError, match="3 rows against 2 lower"):
        rows.add(x, np.zeros(2), np.ones(3))
    with pytest.raises(ValueError, match="3 upper"):
        rows.add(x[:2], np.zeros(2), np.ones(3))
    assert len(rows.g) == 1 and np.concatenate(rows.hi).tolist() == [1.0, 1.0, 1.0]


def test_booles_weights_integrate_quartics_exactly_on_any_mesh():
    frac = np.array([0.1, 0.25, 0.4, 0.25])
    mesh = np.r_[0.0, np.cumsum(frac)]
    t = np.concatenate([mesh, *(mesh[:-1] + s * frac for s in Tr._INNER)])  # its order
    f = 3 * t**4 - 2 * t**3 + t - 0.5
    exact = 3 / 5 - 2 / 4 + 1 / 2 - 0.5
    assert f @ Tr._boole_weights(frac).sum(axis=1) / 90 == pytest.approx(exact, abs=1e-14)
