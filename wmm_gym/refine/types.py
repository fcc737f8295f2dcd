"""Data shared by the refinement stages: a motion sampled in time."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Motion:
    """A rest-to-rest motion sampled at increasing times, in MODEL.md's column orders.

    Attributes
    ----------
    t : (N,) sample times (s), increasing, ``t[0] = 0`` and ``t[-1] = T``.
    q, qd, qdd : (N, 3 + na) configurations (x, y, theta, qa...) and their first and second time
        derivatives (m, rad, per s and per s^2); the heading is continuous (unwrapped).
    tau : (N, 2 + na) actuator torques (right wheel, left wheel, qa...) (N m).
    T : travel time (s).

    The arrays are validated for shape and finiteness on construction (ValueError otherwise).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    T: float

    def __post_init__(self):
        t = np.asarray(self.t, dtype=float)
        if t.ndim != 1 or t.size < 2:
            raise ValueError(f"Motion.t has shape {t.shape}; expected (N,) with N >= 2")
        N = t.size
        arrays = {"q": self.q, "qd": self.qd, "qdd": self.qdd, "tau": self.tau}
        conv = {k: np.asarray(v, dtype=float) for k, v in arrays.items()}
        nq = conv["q"].shape[-1] if conv["q"].ndim == 2 else -1
        for k, a in conv.items():
            want = (N, nq - 1) if k == "tau" else (N, nq)
            if a.ndim != 2 or a.shape != want or nq < 3:
                raise ValueError(
                    f"Motion.{k} has shape {a.shape}; expected {want} (N = len(t) samples, "
                    "q, qd, qdd with 3 + na columns, tau with 2 + na)"
                )
        for k, a in {"t": t, **conv}.items():
            if not np.all(np.isfinite(a)):
                raise ValueError(f"Motion.{k} contains NaN or inf; expected finite values")
        if np.any(np.diff(t) <= 0):
            raise ValueError("Motion.t is not strictly increasing; expected sample times in order")
        T = float(self.T)
        if not (T > 0 and abs(t[-1] - T) <= 1e-9 * max(1.0, T) and abs(t[0]) <= 1e-12):
            raise ValueError(
                f"Motion.T is {T} with t spanning [{t[0]}, {t[-1]}]; expected t from 0 to T > 0"
            )
        object.__setattr__(self, "t", t)
        for k, a in conv.items():
            object.__setattr__(self, k, a)
        object.__setattr__(self, "T", T)

    @property
    def na(self) -> int:
        """Number of arm joints."""
        return self.q.shape[1] - 3

    def __len__(self) -> int:
        return self.t.size
