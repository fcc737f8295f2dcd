"""The RPA fitness: one batched evaluation of candidate control-point vectors.

Data flow (the README): x (B, d) in [-1, 1] -> profiles (q, q_xi, q_xixi on the xi grid)
-> collision report of the checked samples -> dynamics coefficients (D_tau, Q_tau, H0, H2, H4)
on the grid and where lambda crosses the paths' knots -> clipping (admissible T windows, T*,
J(T*)) -> every constraint of the registry (:mod:`wmm_gym.rpa.constraints`, in its order:
joint bounds, curvature, collision, floor, MPP reach, the time-scaling kinds, rest at the ends,
duration) -> graded cost.

The graded cost (:func:`wmm_gym.rpa.constraints.graded_cost`): a feasible candidate costs
J(T*) (seconds). An infeasible one costs ``INFEASIBLE_COST`` plus a sum of normalised violation
magnitudes, so that it is worse than any feasible candidate yet decreases as the candidate
approaches feasibility.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np

from wmm_gym.geometry import collision
from wmm_gym.model import dynamics
from wmm_gym.model.kinematics import ee_state
from wmm_gym.rpa import certify as _certify
from wmm_gym.rpa import clipping, constraints, corridor
from wmm_gym.rpa import threads as threads_module
from wmm_gym.rpa.candidates import candidates
from wmm_gym.rpa.constraints import INFEASIBLE_COST
from wmm_gym.rpa.evaluation import Evaluation, concatenate
from wmm_gym.rpa.profiles import Profiles
from wmm_gym.tasks import Problem, load_problem

__all__ = [
    "BACKENDS",
    "BACKEND_VARIABLE",
    "CONSTRAINTS",
    "INFEASIBLE_COST",
    "Evaluation",
    "Evaluator",
    "THREADS_VARIABLE",
    "Trajectory",
    "default_backend",
]

#: Names of the constraints reported in ``Evaluation.margins`` / ``Evaluation.violations``
#: (the registry's, :data:`wmm_gym.rpa.constraints.NAMES`).
CONSTRAINTS = constraints.NAMES

#: The implementations of the evaluator's stages: the numpy reference and the compiled kernels.
BACKENDS = ("numpy", "compiled")

#: The environment variable naming the backend of evaluators built without one (every
#: evaluator of a process: the CLI's, the environments', the optimisers'); unset: "numpy".
BACKEND_VARIABLE = "WMM_GYM_BACKEND"

#: The environment variable giving the threads of evaluators built without ``threads``
#: (:func:`wmm_gym.rpa.threads.default_threads`); unset: 1.
THREADS_VARIABLE = threads_module.THREADS_VARIABLE


def default_backend() -> str:
    """The backend of an evaluator built without one: :data:`BACKEND_VARIABLE`'s value, else
    ``"numpy"``. The compiled kernels give the same numbers, but their first use on a machine
    compiles them (minutes of CPU, then cached), and they pay off on long searches: a user asks
    for them (``WMM_GYM_BACKEND=compiled``, or ``python -m wmm_gym.compiled`` to compile
    ahead)."""
    backend = os.environ.get(BACKEND_VARIABLE, "") or "numpy"
    if backend not in BACKENDS:
        raise ValueError(
            f"environment variable {BACKEND_VARIABLE}={backend!r}; expected one of "
            f"{', '.join(BACKENDS)} (or unset: numpy)"
        )
    return backend


@dataclass(frozen=True)
class Trajectory:
    """One candidate replayed at its travel time T, in docs/model.md's orders.

    ``t (S,)`` s; ``q, qd, qdd (S, 3 + na)``; ``tau (S, 2 + na)`` N m; ``nu (S, 2 + na)``
    actuated joint rates (wheel rates, arm rates); ``zmp (S, 2)`` relative to the MSP in P's
    axes (m); ``phi (S,)`` stability index; ``ee (S, 6)`` end-effector state.
    """

    T: float
    J: float
    feasible: bool
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    nu: np.ndarray
    zmp: np.ndarray
    phi: np.ndarray
    ee: np.ndarray
    evaluation: dict[str, Any] = field(default_factory=dict)


def _collision_model(backend: str, problem: Problem, threads: int) -> collision.CollisionModel:
    """The collision test of ``backend`` (the compiled one imports numba only when asked; its
    kernel's paths cut between ``threads`` too)."""
    if backend == "compiled":
        from wmm_gym.compiled.collision import CollisionModel

        return CollisionModel(problem, threads)
    return collision.CollisionModel(problem)


def _checked_rows(S: int, stride: int) -> np.ndarray:
    """Indices of the samples the collision test checks: every ``stride``-th and the last."""
    return np.unique(np.r_[np.arange(0, S, stride), S - 1])


class Evaluator:
    """Batched RPA fitness for one :class:`Problem` (section 5).

    Parameters
    ----------
    problem : a Problem, a shipped problem id (``"p2"``) or the path of a problem file.
    backend : ``"numpy"`` (the reference) or ``"compiled"`` (:mod:`wmm_gym.compiled`: the same
        numbers from numba kernels); None: :func:`default_backend`.
    threads : with the compiled backend, threads of this process evaluating (and certifying)
        a batch, its rows cut into contiguous chunks (:mod:`wmm_gym.rpa.threads`: the same
        numbers whatever the count); None: :data:`THREADS_VARIABLE`'s value, else 1. The numpy
        backend evaluates in one thread (its stages hold the GIL: threads would slow it down),
        so with it ``threads`` > 1 is an error and the variable is not read.
    """

    def __init__(
        self, problem: Problem | str, *, backend: str | None = None, threads: int | None = None
    ):
        if backend is None:
            backend = default_backend()
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {', '.join(BACKENDS)}; got {backend!r}")
        #: which implementation of the hot stages runs (:data:`BACKENDS`)
        self.backend = backend
        #: threads evaluating (and certifying) one batch, on contiguous chunks of its rows
        self.threads = 1 if threads is None else threads_module.check_threads(threads)
        if backend == "compiled" and threads is None:
            self.threads = threads_module.default_threads()
        elif backend != "compiled" and self.threads > 1:
            raise ValueError(f"threads={threads} needs backend='compiled' (the numpy backend's "
                             f"stages hold the GIL); got backend={backend!r}")  # fmt: skip
        #: ``coefficients(robot, q, q_xi, q_xixi)``: the dynamics coefficients of the backend
        self.coefficients: Callable[..., dynamics.DynamicsCoefficients] = dynamics.coefficients
        if backend == "compiled":
            from wmm_gym.compiled import dynamics as compiled_dynamics

            self.coefficients = compiled_dynamics.coefficients
        problem = load_problem(problem)
        self.robot = problem.robot
        self._geometry_problem = problem  # robot, floor, obstacles: unchanged by decimation
        #: the collision test of the problem, its geometry prepared once
        self.collision_model = _collision_model(backend, problem, self.threads)
        plan = corridor.plan(problem, self._path_free, self.config_free)
        #: the problem as evaluated (after adaptive decimation of Np, Na when enabled)
        self.problem = plan.problem
        self.corridor = plan
        self.parametrisation = plan.parametrisation
        self._x0 = np.asarray(plan.x0, dtype=float)
        self._collision_rows = _checked_rows(
            self.parametrisation.xi.size, self.problem.discretisation.collision_stride
        )
        # the bounds are also checked where lambda crosses the paths' knots (torque kinks)
        self._n_knots = self.parametrisation.knot_count  # and the motion knots (time-law kinks)
        Clipper = clipping.Clipper
        if self.backend == "compiled":  # numba kernels: profiles, clipping, checks
            from wmm_gym.compiled import checks
            from wmm_gym.compiled.clipping import Clipper
            from wmm_gym.compiled.profiles import CompiledProfiles

            self._compiled_checks = checks.measure
            self._compiled_profiles = CompiledProfiles(self.parametrisation)
        self._clipper = Clipper(
            self.parametrisation.xi, self.problem.limits, self.problem.cost, checks=self._n_knots
        )
        # normaliser of the stability excess, so that it reads as -Phi
        self._H_scale = constraints.stability_scale(self.robot)

    # -- public API ------------------------------------------------------------------------
    @property
    def dim(self) -> int:
        return self.parametrisation.dim

    @property
    def clipper(self) -> clipping.Clipper:
        """The :class:`~wmm_gym.rpa.clipping.Clipper` of the problem (its ``coefficients`` give
        the registry's time-scaling kinds their arrays, e.g. to check bounds between samples)."""
        return self._clipper

    def initial_guess(self) -> np.ndarray:
        """x (d,) of a collision-free corridor-following profile (deterministic)."""
        return self._x0.copy()

    def _path_free(self, q: np.ndarray) -> np.ndarray:
        """Collision-free (B,) on the checked samples, as :meth:`evaluate` checks them.

        With the clearances capped at 0: which paths collide does not depend on the cap (it
        only spares the pairs that cannot bring a margin below it), and pairs farther apart
        than 0 need not be computed."""
        rows = _checked_rows(q.shape[1], self._geometry_problem.discretisation.collision_stride)
        return ~self.collision_model.margins(q[:, rows], cap=0.0).collides

    def config_free(self, q: np.ndarray) -> np.ndarray:
        """Collision-free (...) configurations q (..., 3 + na): each a path of one sample,
        capped at 0 as in :meth:`_path_free` (the exact clearances are not needed)."""
        q = np.asarray(q, dtype=float)
        flat = q.reshape(-1, 1, q.shape[-1])
        free = ~self.collision_model.margins(flat, inflate=False, cap=0.0).collides
        return np.asarray(free.reshape(q.shape[:-1]))

    def evaluate(self, X: np.ndarray) -> Evaluation:
        """Evaluate candidates X (B, d) (or one (d,)); see :class:`Evaluation`.

        X is checked here, once (shape (B, d) or (d,), finite: ValueError otherwise) and clipped
        to [-1, 1]; the stages after it (profiles, collision, dynamics, clipping, the registry's
        constraints) trust their arrays.
        """
        return self._evaluate(self._check(X))

    def _evaluate(self, X: np.ndarray) -> Evaluation:
        """The evaluation of trusted X (B, d), its rows in :attr:`threads` chunks (the profiles,
        then the rest of the chain, per chunk; the collision test of the whole batch between
        them, whose refinement of doubtful steps shares one budget over the batch's paths);
        the compiled backend keeps each chunk's profiles and coefficients for
        :meth:`certify`."""
        parts = threads_module.chunks(len(X), self.threads)
        if len(parts) == 1:
            profiles = [self._profiles(X)]
            rest = [self._evaluate_rest(*profiles[0])]
        else:
            profiles = threads_module.run(lambda rows: self._profiles(X[rows]), parts)
            q = np.concatenate([prof.q[:, self._collision_rows] for _, prof, _ in profiles])
            report = self.collision_model.margins(q)
            rest = threads_module.run(
                lambda k: self._evaluate_rest(*profiles[k], collision.report_rows(
                    report, parts[k])), range(len(parts)))  # fmt: skip
        ev = rest[0][0] if len(rest) == 1 else concatenate([e for e, _ in rest])
        if self.backend == "compiled":  # what its certification reads again
            kept = [(rows, (*prof, coef)) for rows, prof, (_, coef)
                    in zip(parts, profiles, rest, strict=True)]  # fmt: skip
            self._recent = (X, ev, kept)
        return ev

    def _profiles(self, X: np.ndarray) -> tuple[Any, Profiles, Profiles]:
        """(control points, grid profiles, knot profiles) of trusted X (B, d)."""
        if self.backend == "compiled":
            out: tuple[Any, Profiles, Profiles] = self._compiled_profiles(X)
            return out
        cp = self.parametrisation.decode(X, trusted=True)  # checked by evaluate()
        prof = self.parametrisation.sample(cp)
        return cp, prof, self.parametrisation.at_knots(cp, prof)

    def _evaluate_rest(
        self, cp: Any, prof: Profiles, knots: Profiles,
        report: collision.CollisionReport | None = None,
    ) -> tuple[Evaluation, dynamics.DynamicsCoefficients]:  # fmt: skip
        """(evaluation, dynamics coefficients) of the rows of these profiles (their collision
        ``report`` if computed: by default, their own); nothing of the evaluator changes
        (chunks run concurrently)."""
        coef = _certify.base_coefficients(self.robot, prof, knots, self.coefficients)
        collide = None if report is None else (lambda q: report)
        return self._evaluate_profiles(prof, knots, collide=collide, coef=coef), coef

    def certify(self, X: np.ndarray, evaluation: Evaluation | None = None) -> Evaluation:
        """:meth:`evaluate` (or ``evaluation`` of X) with T, J and cost of the feasible rows
        certified between samples (see :mod:`wmm_gym.rpa.certify`), in :attr:`threads`
        chunks of those rows."""
        X = self._check(X)
        ev = self.evaluate(X) if evaluation is None else evaluation
        certifier = self.certifier  # built before any thread uses it

        def certify(rows: np.ndarray) -> _certify.Certificate:
            pieces = self._certify_pieces(X, ev, rows)
            return _certify.concatenate(threads_module.run(lambda job: job(), pieces))

        out: Evaluation = _certify.certified(certifier, X, ev, INFEASIBLE_COST, certify)
        return out

    def _certify_pieces(
        self, X: np.ndarray, ev: Evaluation, rows: np.ndarray
    ) -> list[Callable[[], _certify.Certificate]]:
        """The certificates of the rows ``rows`` (sorted) of X as jobs, each of a contiguous
        part of them: the chunks of the last evaluation when it was of X (whose profiles and
        coefficients they take: the same numbers, each row is computed alone), else
        :attr:`threads` chunks, computed anew."""
        hit = getattr(self, "_recent", None)
        if hit is not None and hit[1] is ev and hit[0].shape == X.shape and np.array_equal(
            hit[0], X
        ):
            jobs: list[Callable[[], _certify.Certificate]] = []
            for part, (cp, prof, knots, coef) in hit[2]:
                local = rows[(rows >= part.start) & (rows < part.stop)] - part.start
                if local.size:
                    jobs.append(partial(self.certifier.controls, _certify.take_rows(cp, local),
                                        _certify.take_rows(prof, local, ("xi",)),
                                        _certify.take_rows(knots, local),
                                        _certify.coefficient_rows(coef, local)))  # fmt: skip
            return jobs
        pieces = [rows[s] for s in threads_module.chunks(len(rows), self.threads)]
        if self.backend == "compiled":  # the rows' profiles by the compiled kernels
            return [partial(self._certify_compiled, X[r]) for r in pieces]
        return [partial(self.certifier, X[r]) for r in pieces]

    def _certify_compiled(self, X: np.ndarray) -> _certify.Certificate:
        return self.certifier.controls(*self._compiled_profiles(X))

    @property
    def certifier(self) -> _certify.Certifier:
        """The :class:`~wmm_gym.rpa.certify.Certifier` of this problem (built on first use)."""
        if getattr(self, "_certifier", None) is None:
            Certifier = _certify.Certifier
            if self.backend == "compiled":
                from wmm_gym.compiled.certify import Certifier
            self._certifier = Certifier(
                self.problem, self.parametrisation, self._H_scale, coefficients=self.coefficients,
                clipper=type(self._clipper),
                at_xi=self._compiled_profiles.at_xi if self.backend == "compiled" else None,
            )
        return self._certifier

    def trajectory(self, x: np.ndarray, samples: int | None = None) -> Trajectory:
        """Replay candidate x (d,) at its certified T on ``samples`` points (default: the
        problem's grid); an infeasible candidate at its least-violating T (``T_eval``, where its
        margins are reported; 1 s if it has none), with ``T`` nan."""
        X = self._check(x)
        if X.shape[0] != 1:
            raise ValueError(
                f"trajectory() takes one candidate of shape ({self.dim},); got {np.shape(x)}"
            )
        xi = None if samples is None else np.linspace(0.0, 1.0, int(samples))
        ev = self.certify(X)
        prof = self.parametrisation.profiles(X, xi=xi)
        coef = self.coefficients(self.robot, prof.q, prof.q_xi, prof.q_xixi)
        T = float(ev.T[0])
        T_eval = float(ev.T_eval[0]) if ev.T_eval is not None else math.nan
        Tr = T if np.isfinite(T) else (T_eval if np.isfinite(T_eval) else self._drawing_T(X))
        return Trajectory(
            T=T,
            J=float(ev.J[0]),
            feasible=bool(ev.feasible[0]),
            t=prof.xi * Tr,
            q=prof.q[0],
            qd=prof.q_xi[0] / Tr,
            qdd=prof.q_xixi[0] / Tr**2,
            tau=coef.tau(Tr)[0],
            nu=coef.nu_xi[0] / Tr,
            zmp=coef.zmp(Tr)[0],
            phi=coef.phi(Tr)[0],
            ee=ee_state(self.robot, prof.q[0]),
            evaluation=ev.row(0),
        )

    def _drawing_T(self, X: np.ndarray) -> float:
        """A finite T to draw an infeasible candidate (1, d) whose least violation of the
        time-scaling bounds is only reached as T -> inf (gravity beyond a torque bound, as
        p7's goal posture): the shortest T of a log scan (u = 1/T^2 in [1e-8, 100]) whose
        largest excess is within 0.1 % of the scan's least."""
        prof = self.parametrisation.profiles(X)
        coef = self.coefficients(self.robot, prof.q, prof.q_xi, prof.q_xixi)
        H = constraints.stability_terms(coef) if self.problem.stability else None
        c = self._clipper.coefficients(
            coef.nu_xi, coef.nu_xixi, coef.D_tau, coef.Q_tau, H, H_scale=self._H_scale
        )
        u = np.geomspace(1e-8, 1e2, 400)[None, :]
        with np.errstate(invalid="ignore", over="ignore"):
            total = np.max(
                [k.excess_fn(c, None)(u)[0] for k in constraints.TIME_SCALING if k.enabled(c)],
                axis=0,
            )
        near = np.nonzero(total <= np.nanmin(total) * (1 + 1e-3) + 1e-12)[0]
        return float(1.0 / np.sqrt(u[0, near.max()])) if near.size else 1.0

    # -- internals --------------------------------------------------------------------------
    def _check(self, X: Any) -> np.ndarray:
        """X as a (B, d) float array clipped to the box (:func:`candidates`)."""
        return candidates(X, self.dim)

    def _evaluate_profiles(
        self,
        prof: Profiles,
        knots: Profiles,
        collide: Callable[[np.ndarray], collision.CollisionReport] | None = None,
        coef: dynamics.DynamicsCoefficients | None = None,
    ) -> Evaluation:
        """The chain after the profiles (``prof`` on the grid, ``knots`` at the knot crossings):
        collision, dynamics and clipping, then every constraint of the registry in order.
        ``collide(q)`` (default: this problem's collision model) maps the checked samples
        (B, S', 3 + na) to a ``CollisionReport``; ``coef`` the dynamics coefficients of the
        grid then the knots if already computed (the multi-task evaluator's hooks)."""
        p, q = self.problem, prof.q
        q_checked = q[:, self._collision_rows]
        rep = self.collision_model.margins(q_checked) if collide is None else collide(q_checked)
        if coef is None:
            coef = _certify.base_coefficients(self.robot, prof, knots, self.coefficients)
        H = constraints.stability_terms(coef) if p.stability else None
        clip = self._clipper(
            coef.nu_xi, coef.nu_xixi, coef.D_tau, coef.Q_tau, H, H_scale=self._H_scale
        )
        stages = constraints.Stages(p, prof, rep, coef, clip)
        marg: dict[str, np.ndarray] = {}
        viol: dict[str, np.ndarray] = {}
        compiled = self._compiled_checks(stages) if self.backend == "compiled" else {}
        clip_margins, clip_violations = clip.margins, clip.violations  # (built per access)
        for kind in constraints.REGISTRY:
            if isinstance(kind, constraints.Check):
                marg[kind.name], viol[kind.name] = compiled.get(kind.name) or kind.measure(stages)
            else:  # a time-scaling kind: from the clipper
                marg[kind.name] = clip_margins[kind.name]
                viol[kind.name] = clip_violations[kind.name]
        _name_conflicts(clip, marg, viol)
        feasible = clip.feasible & np.logical_and.reduce(
            [viol[k.name] == 0 for k in constraints.CHECKS]
        )
        T = np.where(feasible, clip.T, np.nan)
        J = np.where(feasible, clip.J, np.nan)
        if feasible.all():  # no row is graded
            cost = J.copy()
        else:
            cost = np.where(feasible, J, constraints.graded_cost(viol, clip.violation))
        T_eval = np.where(np.isfinite(clip.T_eval) & (clip.T_eval > 0), clip.T_eval, np.nan)
        return Evaluation(
            cost=cost, T=T, J=J, feasible=feasible, margins=marg, violations=viol, T_eval=T_eval
        )


def _name_conflicts(clip: clipping.ClipResult, marg: dict[str, np.ndarray],
                    viol: dict[str, np.ndarray]) -> None:
    """Time-scaling kinds that each admit some T but not a common one: name those that fail at
    T_eval (their margins there), in place."""
    if clip.feasible.all():  # no row is left without a common T
        return
    joint_only = ~clip.feasible & (sum(clip.violations.values()) == 0)
    if joint_only.any():
        for k in constraints.KINDS:
            viol[k] = np.where(joint_only, np.maximum(-marg[k], 0.0), viol[k])
