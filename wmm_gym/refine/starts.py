"""Other candidates to refine beside the search's best: the refinement polishes whichever
basin it is handed, so it is started from several distinct ones and keeps the best verified
(:func:`wmm_gym.refine.pipeline.refine`).

:func:`candidates` offers, in this order (each kind only where it exists):

1. routes in other homotopy classes than the corridor's (:func:`wmm_gym.refine.routes.
   homotopy_routes`: they pass some obstacle on another side), each followed by a candidate
   built as the corridor builds its initial guess;
2. for an end-effector goal, the search's best goal arm configuration with an elbow flipped
   (:func:`wmm_gym.refine.routes.branches`), on a route to the platform pose it needs (under
   the stability constraint, only a goal the robot can stand still in);
3. the corridor's own initial guess (:func:`wmm_gym.rpa.corridor.initial_guess`: the same for
   every seed of the search, so that a basin it reaches is reached from any seed), for an
   end-effector goal preceded by the same construction to other final arm configurations of
   the nominal grid, the next one and one of each other arm branch (:func:`goal_starts`);
   for an end-effector goal under the stability constraint whose nominal goal the robot
   cannot stand still in, the corridor's on the route to one it can (:func:`corridor_start`);
4. that initial guess with one joint of the arm swung the other way first, joint 1 first
   (:func:`wmm_gym.refine.routes.swung_arms`, the first strength whose path is collision-free):
   on p4 the arm turned straight to its goal holds its second link against the triangle the
   platform turns about, and the platform goes wide of it;
5. the corridor's route with a wider clearance (:func:`wmm_gym.refine.routes.wide_routes`);
6. distinct members of the search's archive (the feasible incumbents it held on the way,
   ``optimisers.Result.archive``): those whose RPA cost is within :data:`WITHIN` of the best's,
   farthest first from the best and from each other (in x, the search's own coordinates).

A start of kinds 1, 2 and 5 has its own parametrisation (boxes about its route) and so its own
evaluator (:func:`wmm_gym.refine.routes.with_parametrisation`): its x means something only there.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import numpy as np

#: candidates refined by default, the search's best included: each is screened on its first
#: mesh and one refined in full, so every further start costs about a first mesh
STARTS = 3
#: candidates offered beyond those: each takes the place of a start whose path admits no timing
#: (its re-timing fails at once), so that such starts cost no collocation slot
SPARE = 2
#: other final arm configurations of an end-effector goal offered as starts
GOAL_STARTS = 2
#: accepted configurations of the nominal grid examined for them at most
GOAL_SCAN = 256
#: points of the re-timing that checks that a goal start's path admits a timing
TIMING_CHECK = 200
#: an archive member is a candidate when its RPA J is within this (relative) of the best's
WITHIN = 0.05
#: and at least this far (RMS over the coordinates of x, in [-1, 1]) from every start chosen
DISTINCT = 0.05


class Start(NamedTuple):
    """One start: ``label``; ``x`` the candidate; ``evaluator`` the evaluator whose
    parametrisation ``x`` is in (None: the search's); ``kind`` "route", "branch", "corridor",
    "goal", "swing", "wide" or "archive"; ``milestones`` (k, 2) the route its corridor follows
    (None: the search's)."""

    label: str
    x: np.ndarray
    evaluator: Any = None
    kind: str = "archive"
    milestones: np.ndarray | None = None


def archive_starts(x: np.ndarray, archive=(), n: int = STARTS - 1) -> list[Start]:
    """Up to ``n`` distinct archive members (kind 5 of the module), in the order chosen.

    ``archive``: (x, T, J) of feasible candidates (the search's incumbents, ``x`` among them:
    the best's J is the least of theirs)."""
    if n <= 0 or not len(archive):
        return []
    x = np.asarray(x, dtype=float)
    X = np.array([np.asarray(a[0], dtype=float) for a in archive])
    J = np.array([float(a[2]) for a in archive])
    best_J = float(np.min(J))
    keep = np.isfinite(J) & (J <= best_J * (1.0 + WITHIN))
    X, J = X[keep], J[keep]
    chosen: list[int] = []
    gap = np.sqrt(np.mean((X - x) ** 2, axis=1))  # RMS distance to the nearest start so far
    while len(chosen) < n and gap.size and gap.max() >= DISTINCT:
        i = int(np.argmax(gap))
        chosen.append(i)
        gap = np.minimum(gap, np.sqrt(np.mean((X - X[i]) ** 2, axis=1)))
    return [Start(f"archive (RPA J {J[i]:.4f})", X[i]) for i in chosen]


def _route_starts(evaluator, routes, nominal=None) -> list[Start]:
    from wmm_gym.refine.routes import route_start

    out = []
    for r in routes:
        try:
            ev, x = route_start(evaluator, r.milestones, nominal)
        except ValueError:  # no collision-free candidate follows it
            continue
        kind = "route" if any(r.signature) else "wide"
        out.append(Start(r.label, x, ev, kind, r.milestones))
    return out


def branch_starts(evaluator, x: np.ndarray) -> list[Start]:
    """For an end-effector goal: the search's best goal configuration with an elbow flipped
    (kind 2 of the module), each on the roadmap's route to the platform pose it needs."""
    from wmm_gym.refine.routes import branches
    from wmm_gym.rpa.constraints import stands_still
    from wmm_gym.rpa.goal import nominal_at

    par = evaluator.parametrisation
    if not par.is_mpp:
        return []
    cp = par.decode(np.asarray(x, dtype=float))
    qa, ee = cp.goal_q[0, 3:], cp.ee_goal[0]
    out = []
    for label, qa_b in branches(evaluator.robot, qa, par.qa_lo, par.qa_hi):
        nominal = nominal_at(evaluator.problem, qa_b, ee)
        if evaluator.problem.stability and not stands_still(evaluator.robot, nominal.q):
            continue  # no travel time ends at rest there
        route = _route_to(evaluator, nominal)
        if route is not None:
            out.append(Start(f"goal arm branch: {label}", route[1], route[0], "branch", route[2]))
    return out


def _route_to(evaluator, nominal):
    """(evaluator, x, milestones): the corridor's construction on the roadmap's route to the
    platform pose of ``nominal`` (a :class:`~wmm_gym.rpa.goal.NominalGoal`), in that route's
    parametrisation; None when there is no route or no collision-free candidate on it."""
    from wmm_gym.refine.routes import route_start
    from wmm_gym.rpa import roadmap

    try:
        ms = roadmap.milestones(evaluator.problem, nominal.xy)
        ev, x = route_start(evaluator, ms, nominal)
    except ValueError:
        return None
    return ev, x, ms


def _goal_accept(evaluator):
    """``accept(q (..., 3 + na)) -> (...) bool``: collision-free goal configurations and, under
    the stability constraint, ones the robot can stand still in (else no travel time ends
    there)."""
    from wmm_gym.rpa.constraints import stands_still

    problem, robot = evaluator.problem, evaluator.robot

    def accept(q: np.ndarray) -> np.ndarray:
        ok = np.asarray(evaluator.config_free(q), dtype=bool)
        return ok & stands_still(robot, q) if problem.stability else ok

    return accept


def standing_goal(evaluator):
    """(nominal goal, its route's milestones) of the refinement's route starts: the corridor's,
    unless, for an end-effector goal under the stability constraint, the robot cannot stand
    still in it (the grid configuration nearest the start's arm may tip it over), a goal no
    travel time reaches; then the first goal of the nominal grid that it can stand still in
    (:func:`~wmm_gym.rpa.goal.nominal_goals`) and the roadmap's route to it (the corridor's own
    when there is none)."""
    from wmm_gym.rpa import roadmap
    from wmm_gym.rpa.constraints import stands_still
    from wmm_gym.rpa.goal import nominal_goals

    problem, plan = evaluator.problem, evaluator.corridor
    if not (problem.is_mpp and problem.stability) or stands_still(evaluator.robot, plan.nominal.q):
        return plan.nominal, plan.milestones
    goals = nominal_goals(problem, _goal_accept(evaluator), 1)
    if not goals:
        return plan.nominal, plan.milestones
    try:
        return goals[0], roadmap.milestones(problem, goals[0].xy)
    except ValueError:  # no route to that pose
        return plan.nominal, plan.milestones


def corridor_start(evaluator, goal=None) -> Start:
    """The corridor's initial guess (kind 3 of the module): the evaluator's own, or the same
    construction on the route to ``goal`` ((nominal goal, milestones) of
    :func:`standing_goal`, its default) when that is another goal, in that route's
    parametrisation."""
    from wmm_gym.refine.routes import route_start

    nominal, ms = standing_goal(evaluator) if goal is None else goal
    own = Start("the corridor's initial guess", evaluator.initial_guess(), None, "corridor")
    if nominal is evaluator.corridor.nominal:
        return own
    try:
        ev, x = route_start(evaluator, ms, nominal)
    except ValueError:  # no collision-free candidate on that route
        return own
    return Start("the corridor's initial guess, to a goal it can stand still in", x, ev,
                 "corridor", ms)  # fmt: skip


def _goal_start(evaluator, nominal) -> Start | None:
    """The start of :func:`_route_to` to ``nominal``; None when there is none or its path admits
    no rest-to-rest timing (a re-timing on :data:`TIMING_CHECK` points: such a start would cost
    a slot and deliver nothing)."""
    from wmm_gym.refine.retime import GeometricPath, RetimingError, retime

    route = _route_to(evaluator, nominal)
    if route is None:
        return None
    ev, x, ms = route
    try:
        retime(evaluator.problem, GeometricPath(ev.parametrisation, x), grid=TIMING_CHECK)
    except RetimingError:
        return None
    steps = evaluator.robot.joint_steps
    arm = ", ".join(f"{np.rad2deg(v):.0f} deg" if st.revolute else f"{v:.3f} m"
                    for v, st in zip(nominal.qa, steps, strict=True))  # fmt: skip
    return Start(f"the corridor's initial guess, to the goal arm ({arm})", x, ev, "goal", ms)


def goal_starts(evaluator, goal, n: int = GOAL_STARTS) -> list[Start]:
    """For an end-effector goal: up to ``n`` other final arm configurations of the nominal grid
    (:func:`~wmm_gym.rpa.goal.nominal_goals`: collision-free and, under the stability
    constraint, ones the robot stands still in; the first :data:`GOAL_SCAN` in the grid's
    order), each by the corridor's construction on the roadmap's route to its platform pose
    (kind 3 of the module, :func:`_goal_start`): the first whose arm configuration differs
    from ``goal``'s ((nominal goal, milestones) of :func:`standing_goal`), then the first of
    each arm branch (:func:`~wmm_gym.refine.routes.elbow_sides`) that none of those is in.
    The grid's order (nearest the start's arm first) favours the start's branch; the search's
    basin depends on the goal branch it settles in, and these starts are the same for every
    seed."""
    from wmm_gym.refine.routes import elbow_sides
    from wmm_gym.rpa.goal import nominal_goals

    problem, robot = evaluator.problem, evaluator.robot
    if not problem.is_mpp or n <= 0:
        return []
    arms, sides = [goal[0].qa], {elbow_sides(robot, goal[0].qa)}
    out: list[Start] = []
    for nominal in nominal_goals(problem, _goal_accept(evaluator), GOAL_SCAN):
        if len(out) >= n:
            break
        side = elbow_sides(robot, nominal.qa)
        other_branch = 0 not in side and side not in sides  # a straight elbow is on none
        if any(np.allclose(nominal.qa, a) for a in arms) or (out and not other_branch):
            continue
        start = _goal_start(evaluator, nominal)
        if start is not None:
            out.append(start)
            arms.append(nominal.qa)
            sides.add(side)
    return out


def swing_starts(evaluator, x0: np.ndarray, milestones: np.ndarray | None = None) -> list[Start]:
    """``x0`` (a candidate of ``evaluator``'s parametrisation, whose route is ``milestones``:
    None for the search's) with one joint of its arm swung the other way (kind 4 of the
    module), one start per joint that moves, joint 1 first: the first of
    :data:`~wmm_gym.refine.routes.SWING_STRENGTHS` whose path is collision-free and, under the
    stability constraint, one the robot could stand still anywhere on (else no travel time
    follows it)."""
    from wmm_gym.refine.routes import _path_free, swung_arms
    from wmm_gym.rpa.constraints import stands_still

    par = evaluator.parametrisation
    cp = par.decode(np.asarray(x0, dtype=float))
    free = _path_free(evaluator)
    stability = evaluator.problem.stability
    out = []
    for j, alts in swung_arms(par, cp.arm[0]):
        for nodes in alts:
            arm = cp.arm.copy()
            arm[0, 1:-1] = nodes
            x = np.clip(par.encode(dataclasses.replace(cp, arm=arm))[0], -1.0, 1.0)
            q = par.profiles(x[None]).q
            if bool(np.asarray(free(q))[0]) and (not stability or stands_still(par.robot, q).all()):
                own = None if milestones is None else evaluator
                out.append(Start(f"the corridor's initial guess, joint {j + 1} swung the other "
                                 "way", x, own, "swing", milestones))
                break
    return out


def candidates(evaluator, x: np.ndarray, archive=(), n: int = STARTS - 1) -> list[Start]:
    """Up to ``n`` other starts than ``x`` (see the module), in the order of the module's
    kinds; ``evaluator`` None: archive members only."""
    if n <= 0:
        return []
    out: list[Start] = []
    if evaluator is not None:
        from wmm_gym.refine import routes

        problem = evaluator.problem
        goal = standing_goal(evaluator)  # every route start ends there
        nominal, ref = goal
        homotopy = routes.homotopy_routes(problem, nominal.xy, ref, n)
        out += _route_starts(evaluator, homotopy, nominal)
        if len(out) < n:
            out += branch_starts(evaluator, x)
        if len(out) < n:  # other goal arms before the corridor's own goal (none for GPP)
            out += goal_starts(evaluator, goal)
        corridor = corridor_start(evaluator, goal)
        if len(out) < n and not (corridor.evaluator is None and np.array_equal(corridor.x, x)):
            out.append(corridor)
        if len(out) < n:
            out += swing_starts(corridor.evaluator or evaluator, corridor.x, corridor.milestones)
        if len(out) < n:
            out += _route_starts(evaluator, routes.wide_routes(problem, nominal.xy, ref), nominal)
    out = out[:n]
    return out + archive_starts(x, archive, n - len(out))
