"""Simulated annealing, the master routine of the paper's RPA (section 5.1)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from optimisers.base import Optimiser
from optimisers.registry import register

_STEP_MIN, _STEP_MAX = 1e-8, 1.0
_SCALE_MAX = 100.0  # of the correlated moves, relative to the states' spread


class SimulatedAnnealing(Optimiser):
    """Simulated annealing (Kirkpatrick et al. 1983) with a Metropolis chain, as in the RPA.

    The paper (section 5.1) runs the clipping as the fitness of a simulated-annealing master
    routine whose Metropolis algorithm "disrupts randomly the control points"; its parameters
    are those of Haddad et al. (2007a), not given in the text. This implementation:

    1. **Start.** The first proposal is ``x0``; it becomes the current state.
    2. **Neighbours.** A proposal perturbs ``n_perturb`` distinct coordinates of the current
       state (chosen uniformly), each by ``step * U(-1, 1)``, and reflects coordinates that
       leave ``[-1, 1]`` back into it. ``step`` is relative to the box half-width.
    3. **Calibration of the initial temperature.** The next ``calibration`` proposals are
       accepted only if they do not increase the cost (greedy). From their cost increases
       ``dC > 0`` over the state they perturb, ``T0 = -median(dC) / ln(accept0)``: a median
       uphill move is first accepted with probability ``accept0`` (after White 1984; the
       median, not the mean, because the graded cost of infeasible candidates can be much
       larger than the rest). If no proposal increased the cost, ``T0`` is the median of the
       nonzero ``|dC|``, and ``1e-8 (1 + |C|)`` if all were equal. ``t0`` given skips this.
    4. **Metropolis acceptance.** A proposal of cost increase ``dC`` over the current state is
       accepted with probability ``min(1, exp(-dC / T))``.
    5. **Cooling (geometric).** ``T`` is multiplied by ``cooling`` after every annealing
       proposal. Default: chosen from the budget so that ``T`` falls from ``T0`` to
       ``t_final * T0`` at the last evaluation; ``0.999`` when the budget is unknown.
    6. **Adaptive step.** Every ``adapt_every`` annealing proposals, with ``a`` the fraction
       of them the Metropolis test accepts against the state they perturb,
       ``step *= exp(adapt_gain * (a - target_accept))``, kept in ``[1e-8, 1]``: steps shrink
       as the temperature falls (after Corana et al. 1987).
    7. **Correlated moves (adaptive Metropolis, Haario, Saksman & Tamminen 2001).** Once the
       chain has made ``adaptive_after`` proposals, each proposal is, with probability
       ``p_adaptive``, a Gaussian move of all coordinates instead, ``x + s L z`` with ``z``
       standard normal and ``L L^T = C + 1e-12 I``, ``C`` the covariance of the chain's states
       with exponential forgetting (memory ``adaptive_memory`` proposals: after each proposal,
       ``m += w (x - m)``, ``C = (1 - w) C + w (x - m_old)(x - m_old)^T``, ``w`` = 1 /
       memory), reflected into the box like the others. ``s`` starts at ``2.4 / sqrt(d)``
       (Gelman et al. 1996) and adapts like ``step`` (every ``adapt_every`` such proposals,
       towards the acceptance ``adaptive_target``, within ``[1e-8, 100]``); these moves
       leave ``step``'s statistics alone. The RPA's control points are correlated (a
       platform node moves along the start-goal diagonal, x and y together), which moves of
       two coordinates follow badly.
    8. **Restarts from the best (optional).** After ``restart_after`` proposals without a new
       best, the current state jumps back to the best point and ``step`` to ``step0``; the
       temperature keeps its schedule.
    9. **Batches.** An ask of ``n`` points proposes ``n`` neighbours of the current state; the
       tell runs the Metropolis test on them one after the other, in order, against the
       current state, which can change within the batch. The calibration and the step
       adaptation judge each proposal against the state it perturbs, so they do not depend
       on the batch. ``batch = 1`` is the paper's plain sequential chain.

    Why the defaults (the paper gives none; the measurements behind them are listed in
    :mod:`experiments.bench_optimisers`): ``p_adaptive`` 0.5, because correlated moves follow
    the RPA's diagonal valleys that moves of two coordinates follow badly; ``n_perturb`` 2,
    because one coordinate moves too little and three break more constraints at once;
    ``accept0`` 0.3, because the classic 0.8 keeps the chain hot for most of a budget of tens of
    thousands of evaluations; ``batch`` 16, because one evaluator call of 16 candidates costs
    little more than one of 1, so the chain runs about ten times faster per evaluation.

    Options
    -------
    batch : int, default 16
        Proposals per ask (evaluator call).
    n_perturb : int, default 2
        Coordinates perturbed per proposal ("a few control points"), at most d.
    step0 : float in (0, 1], default 0.1
        Initial step.
    target_accept : float in (0, 1), default 0.44
        Acceptance rate the step adaptation aims at.
    adapt_every : int, default 20
        Annealing proposals per step adaptation.
    adapt_gain : float >= 0, default 1.0
        Gain of the step adaptation (0 keeps the step fixed).
    calibration : int, default 20
        Proposals used to calibrate ``T0`` (ignored when ``t0`` is given).
    accept0 : float in (0, 1), default 0.3
        Initial acceptance probability of a median uphill move.
    t0 : float > 0 or None, default None
        Initial temperature (in cost units); None: calibrated.
    t_final : float in (0, 1), default 1e-3
        Final temperature relative to ``T0`` (when ``cooling`` is None and the budget is known).
    cooling : float in (0, 1] or None, default None
        Cooling factor per proposal; None: from ``t_final`` and the budget.
    p_adaptive : float in [0, 1], default 0.5
        Probability of a correlated Gaussian move (0: coordinate moves only, the paper's).
    adaptive_after : int, default 500
        Proposals before the first correlated move.
    adaptive_memory : float >= 1, default 1000
        Memory (in proposals) of the covariance of the chain's states.
    adaptive_target : float in (0, 1), default 0.234
        Acceptance rate the scale of the correlated moves aims at (Roberts et al. 1997).
    restart_after : int or None, default None
        Proposals without improvement before a restart from the best; None: no restarts.
    """

    name = "sa"
    defaults = {
        "batch": 16,
        "n_perturb": 2,
        "step0": 0.1,
        "target_accept": 0.44,
        "adapt_every": 20,
        "adapt_gain": 1.0,
        "calibration": 20,
        "accept0": 0.3,
        "t0": None,
        "t_final": 1e-3,
        "cooling": None,
        "p_adaptive": 0.5,
        "adaptive_after": 500,
        "adaptive_memory": 1000.0,
        "adaptive_target": 0.234,
        "restart_after": None,
    }

    def __init__(self, dim: int, **kwargs: Any) -> None:
        super().__init__(dim, **kwargs)
        self._batch = self._int_option("batch")
        self._k = min(self._int_option("n_perturb"), self.dim)
        self.step0 = self._float_option("step0", 0.0, 1.0, open_low=True)
        self._target = self._float_option("target_accept", 0.0, 1.0, open_low=True, open_high=True)
        self._adapt_every = self._int_option("adapt_every")
        self._gain = self._float_option("adapt_gain", 0.0)
        self._accept0 = self._float_option("accept0", 0.0, 1.0, open_low=True, open_high=True)
        t_final = self._float_option("t_final", 0.0, 1.0, open_low=True, open_high=True)
        if self.options["t0"] is None:
            self._calibration = self._int_option("calibration")
            self.temperature = math.nan
        else:
            self._calibration = 0
            self.temperature = self._float_option("t0", 0.0, open_low=True)
        if self.options["cooling"] is not None:
            self.cooling = self._float_option("cooling", 0.0, 1.0, open_low=True)
        elif self.budget is not None:
            steps = max(self.budget - 1 - self._calibration, 1)
            self.cooling = t_final ** (1.0 / steps)
        else:
            self.cooling = 0.999
        self._restart_after = (
            None if self.options["restart_after"] is None else self._int_option("restart_after")
        )
        self._p_adaptive = self._float_option("p_adaptive", 0.0, 1.0)
        self._adaptive_after = self._int_option("adaptive_after", minimum=0)
        self._memory = self._float_option("adaptive_memory", 1.0)
        self._adaptive_target = self._float_option(
            "adaptive_target", 0.0, 1.0, open_low=True, open_high=True
        )
        self.adaptive_scale = 2.4 / math.sqrt(self.dim)
        self.state_mean = self.x0.copy()  # (d,) and (d, d): the chain's states, forgetting
        self.state_cov = np.zeros((self.dim, self.dim))
        self._adaptive_window = self._adaptive_accepted = 0
        self._kinds = np.zeros(0, dtype=bool)  # per point of the last ask: a correlated move?
        self.step = self.step0
        self.current: np.ndarray | None = None  # (d,) state of the chain, None before x0 is told
        self.current_cost = math.inf
        self.restarts = 0
        self._chain_best = (self.x0, math.inf)
        self._proposals = 0  # proposals told after x0
        self._uphill: list[float] = []  # calibration: cost differences
        self._window_accepted = 0
        self._window = 0
        self._since_best = 0

    def _batch_size(self) -> int:
        return self._batch

    def _neighbours(self, x: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
        """``(n, d)`` neighbours of ``x`` (d,): moves of ``n_perturb`` coordinates each or,
        once ``adaptive_after`` proposals are made, correlated moves with probability
        ``p_adaptive``; and which rows are correlated moves, ``(n,)`` bool."""
        if n == 0:
            return np.empty((0, self.dim)), np.zeros(0, dtype=bool)
        idx = np.argsort(self.rng.random((n, self.dim)), axis=1)[:, : self._k]
        Y = np.repeat(x[None, :], n, axis=0)
        Y[np.arange(n)[:, None], idx] += self.step * self.rng.uniform(-1.0, 1.0, (n, self._k))
        kinds = np.zeros(n, dtype=bool)
        if self._p_adaptive > 0.0 and self._proposals >= self._adaptive_after:
            kinds = self.rng.random(n) < self._p_adaptive
            L = np.linalg.cholesky(self.state_cov + 1e-12 * np.eye(self.dim))
            Z = self.rng.standard_normal((n, self.dim)) @ L.T
            Y = np.where(kinds[:, None], x + self.adaptive_scale * Z, Y)
        Y = np.where(Y > 1.0, 2.0 - Y, Y)  # reflect once (then clip: a correlated move can
        Y = np.where(Y < -1.0, -2.0 - Y, Y)  # overshoot by more than the box)
        return np.clip(Y, -1.0, 1.0), kinds

    def _ask(self, n: int) -> np.ndarray:
        if self.current is None:
            Y, kinds = self._neighbours(self.x0, n - 1)
            self._kinds = np.concatenate([[False], kinds])
            return np.vstack([self.x0[None, :], Y])
        Y, self._kinds = self._neighbours(self.current, n)
        return Y

    def _tell(self, X: np.ndarray, costs: np.ndarray) -> None:
        u = self.rng.random(len(costs))  # one uniform per proposal, used or not
        start = 0
        if self.current is None:
            self.current, self.current_cost = X[0], float(costs[0])
            self._chain_best = (X[0], float(costs[0]))
            start = 1
        base_cost = self.current_cost  # the batch's proposals are neighbours of this state
        for j in range(start, len(costs)):  # sequential by nature: the chain's state changes
            self._step_chain(X[j], float(costs[j]), float(u[j]), base_cost, self._kinds[j])

    def _metropolis(self, delta: float, u: float) -> bool:
        return delta <= 0.0 or u < math.exp(-delta / self.temperature)

    def _adapted(self, value: float, rate: float, target: float, high: float) -> float:
        return float(np.clip(value * math.exp(self._gain * (rate - target)), _STEP_MIN, high))

    def _step_chain(
        self, x: np.ndarray, cost: float, u: float, base_cost: float, correlated: bool
    ) -> None:
        """One proposal ``x`` of ``cost``, made from a state of cost ``base_cost`` (by a
        correlated move or not)."""
        if self._proposals < self._calibration:
            self._uphill.append(cost - base_cost)
            accept = cost <= self.current_cost
            if len(self._uphill) == self._calibration:
                self.temperature = self._calibrated_t0()
        else:
            accept = self._metropolis(cost - self.current_cost, u)
            moved = int(self._metropolis(cost - base_cost, u))  # judged against its origin
            self.temperature *= self.cooling
            if correlated:
                self._adaptive_window += 1
                self._adaptive_accepted += moved
                if self._adaptive_window == self._adapt_every:
                    rate = self._adaptive_accepted / self._adaptive_window
                    scale = self._adapted(
                        self.adaptive_scale, rate, self._adaptive_target, _SCALE_MAX
                    )
                    self.adaptive_scale = scale
                    self._adaptive_window = self._adaptive_accepted = 0
            else:
                self._window += 1
                self._window_accepted += moved
                if self._window == self._adapt_every:
                    rate = self._window_accepted / self._window
                    self.step = self._adapted(self.step, rate, self._target, _STEP_MAX)
                    self._window = self._window_accepted = 0
        self._proposals += 1
        if accept:
            self.current, self.current_cost = x, cost
        if self._p_adaptive > 0.0:  # the chain's states, with exponential forgetting
            w = 1.0 / self._memory
            delta = np.asarray(self.current) - self.state_mean
            self.state_mean = self.state_mean + w * delta
            self.state_cov = (1.0 - w) * self.state_cov + w * np.outer(delta, delta)
        if cost < self._chain_best[1]:
            self._chain_best = (x, cost)
            self._since_best = 0
        else:
            self._since_best += 1
        if self._restart_after is not None and self._since_best >= self._restart_after:
            self.current, self.current_cost = self._chain_best
            self.step = self.step0
            self._since_best = 0
            self.restarts += 1

    def _calibrated_t0(self) -> float:
        deltas = np.asarray(self._uphill)
        uphill = deltas[deltas > 0.0]
        if uphill.size:
            return float(-np.median(uphill) / math.log(self._accept0))
        nonzero = np.abs(deltas[deltas != 0.0])
        if nonzero.size:
            return float(np.median(nonzero))
        return 1e-8 * (1.0 + abs(self.current_cost))


register(SimulatedAnnealing.name, SimulatedAnnealing)
