"""Batched collision test: the robot's bodies against prism obstacles, the floor and itself.

Shapes (docs/model.md, "Obstacles and workspace" and each robot's collision shapes)
-----------------------------------------------------------------------------
Every body and obstacle is a *vertical prism*: a convex floor footprint times a height interval.

- the platform: ``robot.footprint`` (convex polygon in P) x ``robot.platform_height``;
- each capsule (:class:`~wmm_gym.model.robot.Body`: a segment swept by a sphere) of every arm
  link (a link may have several) and of the platform (``platform_bodies``, fixed in P), taken
  as its 2-D projection (a stadium) times the segment's z range +- the radius (exact for the
  planar arms, conservative for tilted links);
- an obstacle: a convex polygon or a circle times ``z_min .. z_max``. A floor-standing obstacle
  (``z_min <= 0``) reaches down for ever: a body can only leave it sideways or over the top.

Signed clearance of two prisms ``FA x IA`` and ``FB x IB``, with ``d`` the 2-D signed distance
of the footprints (positive: their distance; negative: minus the penetration depth, the shortest
translation that separates them) and ``h`` the signed gap of the height intervals::

    clearance = hypot(max(d, 0), max(h, 0))   if d > 0 or h > 0   (Euclidean distance)
              = max(d, h)                       otherwise          (minus the penetration depth)

It is exact in both regimes, continuous and monotone, so an optimiser can climb out of a
collision. 2-D distances are closed form: separating axes (edge normals of both shapes) for the
penetration depth of convex polygons and segments, vertex-edge distances when separated,
point-segment distances for circles and capsules.

The floor [0, W] x [0, H]: ``floor_margin`` is the smallest distance of any body to the walls
(negative: that far outside), and for the links' capsules also to the ground plane z = 0 (the
platform stands on it). Self-collision: every body of every pair of rigid parts (the platform,
each link) that are neither adjacent (one joint between them) nor disabled
(``robot.disabled_pairs``, by :func:`~.self_pairs.link_names`;
:func:`~.self_pairs.find_disabled_pairs` finds those always in contact): capsules against the
platform prism, and against each other as true 3-D capsules; pairs whose heights never change
and never meet (the planar arms at z = 0.65 above a platform 0.45 m tall) are left out once.

Between samples: growth, then sub-steps where in doubt
------------------------------------------------------
Between two consecutive samples ``q_k``, ``q_k+1`` the configuration is taken to move linearly.
Then every point of body b moves at most ``L_b = |dxy| + sum_i |dW_i| c_i,b + sum_j |dqa_j|``:
``dW_i`` the increments of the angles of groups of parallel revolute axes accumulated along the
chain (for the planar arms the world headings theta, theta + qa_1, ...), ``dqa_j`` the slides of
the prismatic joints before b, ``c_i,b`` static lengths (the distances
between parallel axes, bounds on body points' distances to an axis;
:func:`.motion.reach_coefficients`), refined per step for a spatial arm. Each point is within
``L_b / 2`` of where it is at the nearer sample, so the motion is collision-free if both
samples are with the body grown by ``delta_b,k = max(L_b,k-1, L_b,k) / 2`` at sample k (its
footprint by a disc, its height range at both ends). This is rigorous under the linear model
whatever the sampling (a smooth profile departs from it by second-order terms), and a thin
obstacle between two samples is caught.
Growth alone is conservative when steps are long, so a path left in doubt (some step not
certified, but no sample surely in collision) has its doubtful steps split into sub-steps,
checked the same way, recursively, until certified, surely colliding, or the motion of a
sub-step is at most ``problem.collision_tolerance``: then the margin errs by at most half that
tolerance (within a budget of extra configurations), always on the safe side.
``CollisionReport.max_step`` reports the largest ``L``.

Speed
-----
Everything is numpy over the B * S rows (samples), with loops over bodies, obstacles and edges
only. Obstacle and self clearances above ``cap`` (default :data:`CLEARANCE_CAP`) are reported
as ``cap``. For each (body, obstacle) pair, bounding boxes first drop the rows where the pair
cannot lower the running minimum of that row; the separating-axis gap then settles the
overlapping rows exactly, and the exact separated distance is computed only on the rows where
it can still matter. Axis-aligned rectangles (footprints, most obstacles) take closed forms.
Paths of several tasks of one robot and floor (a task family) are checked in one pass by
:func:`group_margins`: the bodies, their motion bounds, the floor and self margins once for all
paths, each task's obstacles against its own paths only, the same numbers as one call per task.
There the loop runs over the places in the tasks' obstacle lists, not over tasks: the k-th
obstacles of all tasks that share a layout (circle, or polygon of so many vertices; box or not;
tall or not) are one stack with one obstacle per row (:func:`~.shapes.stack`), and the doubtful
steps of all tasks are refined together, each task within its own budget.

Modules
-------
:mod:`.shapes` (polygons and obstacles prepared once), :mod:`.distances` (closed-form kernels),
:mod:`.chain` (the capsules' kinematics), :mod:`.bodies` (bodies placed at n configurations and
their clearance to an obstacle), :mod:`.motion` (motion bounds between samples); this module
holds :class:`CollisionModel`, which owns a problem's prepared geometry, and the function API
(:func:`collision_margins`, :func:`configuration_margin`, :func:`motion_bounds`) that builds
one per call. A caller checking many batches of one problem (the evaluator) holds its own
:class:`CollisionModel`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import shapely

from wmm_gym.geometry.bodies import Capsule, Platform, pair_clearance, take
from wmm_gym.geometry.chain import ArmChain, arm_chain, capsule_endpoints, capsule_layout
from wmm_gym.geometry.distances import segment_segment_3d
from wmm_gym.geometry.motion import growth, reach_coefficients, steps
from wmm_gym.geometry.self_pairs import body_names, self_checks
from wmm_gym.geometry.shapes import ConvexPolygon, Prism, rows_of, stack
from wmm_gym.geometry.shapes import Scene as Problem

__all__ = [
    "CLEARANCE_CAP",
    "CollisionModel",
    "CollisionReport",
    "ConfigurationMargin",
    "capsule_endpoints",
    "collision_margins",
    "configuration_margin",
    "group_margins",
    "motion_bounds",
    "report_rows",
    "same_robot_and_floor",
]

CLEARANCE_CAP = 0.5
"""Obstacle and self clearances (m) above which :func:`collision_margins` reports the cap."""


# -------------------------------------------------------------------------------------------
# Results
# -------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CollisionReport:
    """Clearances of a batch of sampled paths (m; positive = free, negative = penetration).

    Attributes
    ----------
    obstacle_margin : (B,) smallest clearance over samples, bodies and obstacles, at most ``cap``.
    floor_margin : (B,) smallest distance of any body to the floor's walls (and of the links'
        capsules to the ground plane); negative: outside by that much.
    self_margin : (B,) smallest clearance between bodies of the robot, at most ``cap``.
    margin : (B,) the smallest of the three.
    collides : (B,) bool, ``margin < 0`` (NaN inputs count as colliding).
    sample_margin : (B, S) the smallest of the three kinds over the motion through each sample
        (its two steps; at the sample alone without ``inflate``).
    max_step : (B,) largest bound ``L`` on any body point's motion between two samples (m).
    """

    obstacle_margin: np.ndarray
    floor_margin: np.ndarray
    self_margin: np.ndarray
    margin: np.ndarray
    collides: np.ndarray
    sample_margin: np.ndarray
    max_step: np.ndarray


@dataclass(frozen=True)
class ConfigurationMargin:
    """Clearances of single configurations (shape ``...`` of the input without its last axis).

    ``obstacle``, ``floor``, ``self`` (m) as in :class:`CollisionReport` (exact, no cap);
    ``collides`` bool; ``obstacle_index`` index into ``problem.obstacles`` of the closest
    obstacle (-1 without obstacles); ``body`` index into ``body_names`` of the body closest to
    it; ``floor_body`` the body closest to the floor's boundary.
    """

    obstacle: np.ndarray
    floor: np.ndarray
    self: np.ndarray
    collides: np.ndarray
    obstacle_index: np.ndarray
    body: np.ndarray
    floor_body: np.ndarray
    body_names: tuple[str, ...]



# -------------------------------------------------------------------------------------------
# The prepared geometry of one problem
# -------------------------------------------------------------------------------------------
class CollisionModel:
    """The collision test of one problem, its geometry prepared once.

    Build it once per problem and keep it while checking many batches (the evaluator does);
    the functions :func:`collision_margins`, :func:`configuration_margin` and
    :func:`motion_bounds` build one per call. The problem is frozen, so the model never goes
    stale.

    Parameters
    ----------
    problem : Problem
        Robot (footprint, platform height, links' capsules), floor, obstacles and
        ``collision_tolerance``.

    Attributes
    ----------
    problem : the problem.
    body_names : ``("platform", "link 1", ...)``, the bodies' order in every result: the
        footprint prism, then the capsules (:func:`~.self_pairs.body_names`).
    floor : (W, H) of the floor [0, W] x [0, H] (m).
    obstacles : tuple of :class:`~.shapes.Prism`, in the order of ``problem.obstacles``.
    footprint, fp_height, platform_prism : the platform's footprint in P
        (:class:`~.shapes.ConvexPolygon`), its height range (m) and both as a prism (the
        obstacle the links are checked against for self-collision).
    capsules : ``(owner, body)`` of every capsule (:func:`~.chain.capsule_layout`: the links'
        bodies, then the platform's), ``radii`` theirs.
    reach : :class:`~.motion.Reach`, the motion-bound coefficients.
    self_platform, self_pairs : capsules (indices into ``capsules``) checked against the
        platform prism, and capsule pairs checked against each other.
    """

    def __init__(self, problem: Problem):
        robot = problem.robot
        self.problem = problem
        self.robot = robot
        self.floor = (float(problem.floor[0]), float(problem.floor[1]))
        self.obstacles = tuple(Prism.from_obstacle(ob) for ob in problem.obstacles)
        self.footprint = ConvexPolygon.make(robot.footprint)
        self.fp_height = (float(robot.platform_height[0]), float(robot.platform_height[1]))
        h0, h1 = self.fp_height
        self.platform_prism = Prism(self.footprint, 0.0, 0.0, 0.0, self.footprint.aabb, h0, h1,
                                    False)
        self.capsules = capsule_layout(robot)
        self.radii = tuple(body.radius for _, body in self.capsules)
        self.reach = reach_coefficients(robot)
        self.self_platform, self.self_pairs = self_checks(robot)
        self.body_names = body_names(robot)
        #: (body, obstacle, row) triples whose bounding boxes were compared: the collision
        #: test's work, which its spatial index keeps near the pairs that are close
        self.box_tests = 0
        self._tree: tuple | None = None  # (obstacles, STRtree of their boxes): see _index

    # -- public --------------------------------------------------------------------------------
    def margins(
        self,
        q: np.ndarray,
        *,
        inflate: bool = True,
        refine: bool = True,
        cap: float = CLEARANCE_CAP,
    ) -> CollisionReport:
        """Clearances of a batch of sampled paths: see :func:`collision_margins`."""
        q = _check_q(self.problem, q, 3)
        kinds, raw, step, max_step = self._path_margins(q, inflate, float(cap))
        if step is not None and refine:
            self._refine(q, kinds, raw, step, float(cap))
        return _report(kinds, step, max_step)

    def configuration(self, q: np.ndarray) -> ConfigurationMargin:
        """Exact clearances of single configurations: see :func:`configuration_margin`."""
        q = _check_q(self.problem, q, None)
        lead = q.shape[:-1]
        qT = np.ascontiguousarray(q.reshape(-1, q.shape[-1]).T)
        rows = _rows(self, qT, None, None, np.inf, track=True)
        margin = np.minimum(np.minimum(rows.obstacle, rows.floor), rows.self)
        return ConfigurationMargin(
            obstacle=rows.obstacle.reshape(lead),
            floor=rows.floor.reshape(lead),
            self=rows.self.reshape(lead),
            collides=~(margin >= 0.0).reshape(lead),
            obstacle_index=rows.obstacle_index.reshape(lead),
            body=rows.body.reshape(lead),
            floor_body=rows.floor_body.reshape(lead),
            body_names=self.body_names,
        )

    def motion_bounds(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Motion bounds between consecutive samples: see :func:`motion_bounds`."""
        q = _check_q(self.problem, q, 3)
        q3 = np.ascontiguousarray(np.moveaxis(q, 2, 0))
        chain = arm_chain(self.robot, q3.reshape(q3.shape[0], -1)[3:])
        step, step_rel = steps(self.reach, q3, chain)
        return np.moveaxis(step, 0, 2), np.moveaxis(step_rel, 0, 2)

    # -- paths ---------------------------------------------------------------------------------
    def _path_margins(self, q: np.ndarray, inflate: bool, cap: float, groups=None):
        """Margins of paths q (B, S, 3 + na); ``groups`` ``((model, paths), ...)``: each path
        checked against the obstacles of its group's model (default: this model's, all paths).

        Returns ``kinds``: the obstacle, floor and self margins, per step (B, S - 1) when the
        motion between samples is covered (``inflate`` and S > 1), else per sample (B, S);
        ``raw`` (B, S) upper bounds on the clearances at the samples without growth (negative:
        surely in collision); ``step`` (B, S - 1) the largest motion bound of each step, or None
        when not covered; ``max_step`` (B,).
        """
        B, S, nq = q.shape
        q3 = np.ascontiguousarray(np.moveaxis(q, 2, 0))  # (3 + na, B, S): one row per sample
        qT = q3.reshape(nq, B * S)
        chain = arm_chain(self.robot, qT[3:])
        delta = delta_rel = step = None
        max_step = np.zeros(B)
        if S > 1:
            step_b, step_rel = steps(self.reach, q3, chain)
            max_step = step_b.max(axis=(0, 2))
            if inflate:
                step = step_b.max(axis=0)
                delta = growth(step_b).reshape(len(step_b), B * S)
                delta_rel = growth(step_rel).reshape(len(step_rel), B * S)
        scenes = None if groups is None else tuple(
            (m.obstacles, (np.asarray(paths)[:, None] * S + np.arange(S)).ravel())
            for m, paths in groups
        )
        rows = _rows(self, qT, delta, delta_rel, cap, track=False, chain=chain, scenes=scenes)
        kinds = [m.reshape(B, S) for m in (rows.obstacle, rows.floor, rows.self)]
        if step is not None:  # each step's margin: both ends grown by at least half its bound
            kinds = [np.minimum(m[:, 1:], m[:, :-1]) for m in kinds]
        return kinds, rows.raw.reshape(B, S), step, max_step

    def _refine(self, q, kinds, raw, step, cap: float, groups=None) -> None:
        """Raise the step margins ``kinds`` (obstacle, floor, self; (B, S - 1) each, in place) of
        the paths in doubt by checking their doubtful steps in sub-steps, recursively.

        A step's refined margin is the minimum over the pieces it ends up split into, each piece's
        margin covering its motion (grown by half its own motion bound): a lower bound still.

        ``groups`` ``((model, paths), ...)`` as in :meth:`_path_margins` (default: this model,
        every path): each group's pieces are checked against its own obstacles and kept within
        its own budget, in its own order, so a group's margins are those it would get alone.
        """
        B, S, _ = q.shape
        tol = self.problem.collision_tolerance
        if groups is None:
            groups = ((self, np.arange(B)),)
        gid = np.zeros(B, dtype=int)  # each path's group
        for g, (_, paths) in enumerate(groups):
            gid[paths] = g
        sure = np.any(raw < 0.0, axis=1)  # (B,) some sample surely collides: no doubt left
        total = np.minimum(np.minimum(kinds[0], kinds[1]), kinds[2])
        b_idx, k_idx = np.nonzero(~sure[:, None] & (total < 0.0))
        if b_idx.size == 0:
            return
        # pieces still to split: the step they belong to, their span [t0, t1] of it, motion
        # bound, and current margins
        owner = np.arange(b_idx.size)
        t0, t1, bound = np.zeros(b_idx.size), np.ones(b_idx.size), step[b_idx, k_idx]
        margins = [m[b_idx, k_idx] for m in kinds]
        best = [np.full(b_idx.size, np.inf) for _ in kinds]  # over the pieces that are final
        # extra configurations at most, per group
        budget = np.array([_refine_budget(len(paths), S) for _, paths in groups])
        for level in range(_REFINE_LEVELS):
            last = level + 1 == _REFINE_LEVELS
            # as many pieces as the deficit suggests: a piece's margin is about its clearance
            # (margin + bound / 2 here) less half its own bound; never finer than the tolerance
            slack = np.minimum(np.minimum(margins[0], margins[1]), margins[2]) + bound / 2
            want = np.where(slack > 0, 0.625 * bound / np.maximum(slack, 1e-12), np.inf)
            n_split = np.clip(np.minimum(np.ceil(want), np.ceil(bound / tol)), 2, _REFINE_SPLIT)
            n_split = (2 ** np.ceil(np.log2(n_split))).astype(int)  # a few sizes: 2, 4, 8
            g = gid[b_idx[owner]]
            cost = _group_cumsum(n_split + 1, g)
            go = cost <= budget[g]
            spent = np.zeros_like(budget)
            np.maximum.at(spent, g[go], cost[go])  # each group's go is a prefix of its pieces
            budget -= spent
            for bst, m in zip(best, margins, strict=True):  # left as they are: final
                np.minimum.at(bst, owner[~go], m[~go])
            nxt = [[] for _ in range(7)]
            for ns in np.unique(n_split[go]):
                sel = np.flatnonzero(go & (n_split == ns))
                o = owner[sel]
                t = t0[sel, None] + (t1 - t0)[sel, None] * np.linspace(0.0, 1.0, ns + 1)
                qa, qb = q[b_idx[o], k_idx[o]], q[b_idx[o], k_idx[o] + 1]
                sub = qa[:, None] + (qb - qa)[:, None] * t[..., None]
                sub_kinds, sub_raw, sub_step, _ = self._path_margins(
                    sub, True, cap, _pieces_groups(self, groups, g[sel])
                )
                sure[b_idx[o][np.any(sub_raw < 0.0, axis=1)]] = True
                sub_total = np.minimum(np.minimum(sub_kinds[0], sub_kinds[1]), sub_kinds[2])
                again = (sub_total < 0.0) & (sub_step > tol) & ~sure[b_idx[o]][:, None] & (not last)
                for bst, m in zip(best, sub_kinds, strict=True):
                    np.minimum.at(bst, o, np.where(again, np.inf, m).min(axis=1))
                ii, jj = np.nonzero(again)
                for lst, v in zip(
                    nxt,
                    [o[ii], t[ii, jj], t[ii, jj + 1], sub_step[ii, jj]]
                    + [m[ii, jj] for m in sub_kinds],
                    strict=True,
                ):
                    lst.append(v)
            if sum(a.size for a in nxt[0]) == 0:
                break  # (after the last round nothing is left: every piece is final)
            owner, t0, t1, bound, *margins = (np.concatenate(a) for a in nxt)
        for m, bst in zip(kinds, best, strict=True):
            m[b_idx, k_idx] = np.maximum(m[b_idx, k_idx], bst)


def _group_cumsum(values: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Running sums of ``values`` within each group ``g`` (both (k,)), in their order."""
    order = np.argsort(g, kind="stable")
    v, gs = values[order], g[order]
    cs = np.cumsum(v)
    start = np.r_[True, gs[1:] != gs[:-1]]
    before = np.maximum.accumulate(np.where(start, cs - v, 0))  # the sum before each group
    out = np.empty_like(cs)
    out[order] = cs - before
    return out


def _pieces_groups(model: CollisionModel, groups, g: np.ndarray):
    """The groups ``((model, pieces), ...)`` of pieces whose groups (indices into ``groups``)
    are ``g``; None when there is one group, of ``model`` itself (its own obstacles)."""
    if len(groups) == 1 and groups[0][0] is model:
        return None
    return [(groups[k][0], np.flatnonzero(g == k)) for k in np.unique(g)]


def report_rows(report: CollisionReport, rows: slice) -> CollisionReport:
    """The paths ``rows`` of a report (each path's fields are its own)."""
    return CollisionReport(**{f.name: getattr(report, f.name)[rows]
                              for f in dataclasses.fields(report)})  # fmt: skip


def _report(kinds, step, max_step) -> CollisionReport:
    """The report of step (or sample) margins ``kinds`` (obstacle, floor, self)."""
    obstacle, floor, slf = (m.min(axis=1) for m in kinds)
    sample = np.minimum(np.minimum(kinds[0], kinds[1]), kinds[2])
    if step is not None:  # a sample takes the worse of its two steps
        per_step = sample
        sample = np.empty((per_step.shape[0], per_step.shape[1] + 1))
        sample[:, 0], sample[:, -1] = per_step[:, 0], per_step[:, -1]
        np.minimum(per_step[:, 1:], per_step[:, :-1], out=sample[:, 1:-1])
    margin = np.minimum(np.minimum(obstacle, floor), slf)
    return CollisionReport(
        obstacle_margin=obstacle,
        floor_margin=floor,
        self_margin=slf,
        margin=margin,
        collides=~(margin >= 0.0),
        sample_margin=sample,
        max_step=max_step,
    )


def same_robot_and_floor(a: CollisionModel, b: CollisionModel) -> bool:
    """Whether ``a`` and ``b`` check the same robot (object: equal robots unpickled in one
    process are one) on the same floor with the same tolerance (they may differ in their
    obstacles): :func:`group_margins` can serve both in one batch."""
    return a is b or (
        a.floor == b.floor
        and a.problem.collision_tolerance == b.problem.collision_tolerance
        and a.robot is b.robot
    )


def group_margins(models, groups, q: np.ndarray, *, cap: float = CLEARANCE_CAP) -> CollisionReport:
    """Clearances of paths ``q`` (B, S, 3 + na) checked by several models of one robot and
    floor (:func:`same_robot_and_floor`), e.g. the tasks of a family: ``groups``
    ``((k, paths), ...)``, the paths (indices into q, disjoint, covering every path) checked
    against ``models[k]``'s obstacles. Equal, path for path, to ``models[k].margins(q[paths])``:
    the bodies, their motion bounds, the floor and self margins are computed once for every
    path, the obstacle pairs per group, and the doubtful steps refined per group."""
    ref = models[0]
    for k, _ in groups:
        if not same_robot_and_floor(ref, models[k]):
            raise ValueError(
                f"model {k} ({models[k].problem.id!r}) does not share the robot, floor and "
                f"collision tolerance of model 0 ({ref.problem.id!r})"
            )
    q = _check_q(ref.problem, q, 3)
    groups = [(models[k], np.asarray(paths, dtype=int)) for k, paths in groups]
    kinds, raw, step, max_step = ref._path_margins(q, True, float(cap), groups)
    if step is not None:
        # the groups with a doubtful step and no sample surely colliding (the others would
        # return from _refine at once)
        total = np.minimum(np.minimum(kinds[0], kinds[1]), kinds[2])
        doubt = ~np.any(raw < 0.0, axis=1) & np.any(total < 0.0, axis=1)
        if doubt.any():
            ref._refine(q, kinds, raw, step, float(cap), groups)
    return _report(kinds, step, max_step)


# -------------------------------------------------------------------------------------------
# Margins of n rows (configurations)
# -------------------------------------------------------------------------------------------
_REFINE_SPLIT = 8  # at most this many sub-steps per step and level of refinement
_REFINE_LEVELS = 4


def _refine_budget(B: int, S: int) -> int:
    """Extra configurations :meth:`CollisionModel._refine` may check for B paths of S samples."""
    return max(B * S, 4096)


@dataclass(frozen=True)
class _Rows:
    """Per row: grown clearances of each kind, and ``raw`` an upper bound on the clearance
    without growth (exact where computed; negative: surely in collision)."""

    obstacle: np.ndarray
    floor: np.ndarray
    self: np.ndarray
    raw: np.ndarray
    obstacle_index: np.ndarray | None = None
    body: np.ndarray | None = None
    floor_body: np.ndarray | None = None


def _full(v, n: int) -> np.ndarray:
    return np.full(n, v) if isinstance(v, float) else v


def _lower(running: np.ndarray, idx, values: np.ndarray) -> None:
    """``running[idx] = min(running[idx], values)`` in place (``idx`` None: every row)."""
    if idx is None:
        np.minimum(running, values, out=running)
    else:
        running[idx] = np.minimum(running[idx], values)


def _place(model: CollisionModel, qT: np.ndarray, chain: ArmChain) -> list:
    """The platform and each capsule placed at the configurations ``qT`` (3 + na, n)."""
    x, y = qT[0], qT[1]
    c, s = np.cos(qT[2]), np.sin(qT[2])
    bodies = [Platform.make(x, y, c, s, model.footprint, model.fp_height)]
    for k, r in enumerate(model.radii):
        (apx, apy, az), (bpx, bpy, bz) = chain.a[k], chain.b[k]
        ax, ay = x + c * apx - s * apy, y + s * apx + c * apy
        bx, by = x + c * bpx - s * bpy, y + s * bpx + c * bpy
        bodies.append(Capsule.make(ax, ay, bx, by, az, bz, r))
    return bodies


def _floor_rows(model: CollisionModel, bodies, grow, raw: np.ndarray, track: bool):
    """Floor margins (n,) of the grown bodies: the walls (exact from the bounding boxes of
    convex bodies), the ground for the links' capsules; lowers ``raw`` in place. With ``track``
    also the closest body per row."""
    W, H = model.floor
    n = raw.shape[0]
    floor, floor_body = None, (np.zeros(n, dtype=int) if track else None)
    for b, body in enumerate(bodies):
        xlo, xhi, ylo, yhi = body.aabb
        m = np.minimum(np.minimum(xlo, W - xhi), np.minimum(ylo, H - yhi))
        if b > 0 and model.capsules[b - 1][0] > 0:  # a link's, not fixed on the platform
            m = np.minimum(m, body.z[0])
        np.minimum(raw, m, out=raw)
        m -= grow[b]
        if floor is None:
            floor = m
        else:
            if track:
                floor_body[m < floor] = b
            np.minimum(floor, m, out=floor)
    return floor, floor_body


def _grown_box(body, dl) -> tuple:
    """The body's bounding box and height range (xlo, xhi, ylo, yhi, zlo, zhi) grown by dl."""
    xlo, xhi, ylo, yhi = body.aabb
    zlo, zhi = body.z
    if isinstance(dl, float) and dl == 0.0:
        return xlo, xhi, ylo, yhi, zlo, zhi
    return xlo - dl, xhi + dl, ylo - dl, yhi + dl, zlo - dl, zhi + dl


def _obstacle_rows(model: CollisionModel, bodies, grow, cap: float, raw: np.ndarray,
                   track: bool, scenes=None):
    """Obstacle margins (n,) of the grown bodies, at most ``cap``; lowers ``raw`` in place.

    ``scenes``: ``((obstacles, rows), ...)``, each row checked against the obstacles of the
    scene it belongs to (rows: indices, None for all); default ``model.obstacles`` for all rows.
    Every row meets its scene's obstacles in their order, those of several scenes at one place
    in their lists stacked into one (:func:`_slots`), so the loop runs over places, not scenes.
    Bounding boxes cull the rows where a (body, obstacle) pair cannot lower the running minimum.
    With ``track`` also the closest obstacle (-1: none) and body per row.
    """
    n = raw.shape[0]
    obst = np.full(n, cap)
    ob_idx = np.full(n, -1, dtype=int) if track else None
    ob_body = np.zeros(n, dtype=int) if track else None
    scenes = ((model.obstacles, None),) if scenes is None else scenes
    slots = _slots(scenes)
    index = _index(model, scenes, cap)
    for b, body in enumerate(bodies):
        dl = grow[b]
        box = _grown_box(body, dl)
        near_rows = None if index is None else _near(index, box, cap, scenes[0][1], n)
        for o, ob, part in slots:
            if near_rows is not None:  # the rows the index left: the others are culled below
                part = near_rows[o]
                if part.size == 0:
                    continue
            model.box_tests += n if part is None else len(part)
            xlo, xhi, ylo, yhi, zlo, zhi = (take(v, part) for v in box)
            dz = -np.inf if ob.tall else np.maximum(ob.zlo - zhi, zlo - ob.zhi)
            gap = np.maximum(
                np.maximum(ob.aabb[0] - xhi, xlo - ob.aabb[1]),
                np.maximum(ob.aabb[2] - yhi, ylo - ob.aabb[3]),
            )
            running = take(obst, part)
            near = gap < running
            if not ob.tall:
                near &= dz < running
            loc = np.flatnonzero(near)  # rows of the slot's part
            if loc.size == 0:
                continue
            if part is None and loc.size == n:
                loc = None
            idx = loc if part is None else part[loc]
            cur = take(obst, idx)
            m, u = pair_clearance(body, idx, rows_of(ob, loc), dl, take(dz, loc), cur)
            _lower(raw, idx, u)
            if track:
                better = m < cur
                rows = np.flatnonzero(better) if idx is None else idx[better]
                ob_idx[rows], ob_body[rows] = o, b
            _lower(obst, idx, m)
    return obst, ob_idx, ob_body


_INDEXED = 16
"""Obstacles from which a scene's rows are looked up in a spatial index of the obstacles'
bounding boxes (:func:`_near`) before the pairs' box test: on a crowded floor each body is
near a few obstacles only, and testing every (body, obstacle) pair on every row dominated."""


def _index(model: CollisionModel, scenes, cap: float):
    """The STRtree of the bounding boxes of the one scene's obstacles, built on first use;
    None (every pair tested) for several scenes, an infinite ``cap`` or few obstacles."""
    if len(scenes) != 1 or not np.isfinite(cap) or len(scenes[0][0]) < _INDEXED:
        return None
    obstacles = scenes[0][0]
    if model._tree is None or model._tree[0] is not obstacles:
        boxes = np.array([ob.aabb for ob in obstacles], dtype=float)  # xlo, xhi, ylo, yhi
        tree = shapely.STRtree(shapely.box(boxes[:, 0], boxes[:, 2], boxes[:, 1], boxes[:, 3]))
        model._tree = (obstacles, tree)
    return model._tree[1]


def _near(tree, box, cap: float, part, n: int) -> list[np.ndarray]:
    """For each obstacle of ``tree``, the rows (of ``part``; None: all n) whose bounding box
    ``box`` (per row, grown already) widened by ``cap`` meets the obstacle's box, in
    increasing order: the only rows where the box gap, a lower bound of the pair's clearance,
    can be below a running minimum that starts at ``cap``. Widened by a little more, so that
    rounding never drops a row; rows with non-finite boxes are kept for every obstacle."""
    rows = np.arange(n) if part is None else np.asarray(part)
    xlo, xhi, ylo, yhi = (np.broadcast_to(take(v, part), rows.shape) for v in box[:4])
    w = cap + 1e-9 * (1.0 + abs(cap) + np.maximum(np.abs(xlo) + np.abs(xhi),
                                                    np.abs(ylo) + np.abs(yhi)))  # fmt: skip
    hit, obstacle = tree.query(shapely.box(xlo - w, ylo - w, xhi + w, yhi + w),
                               predicate="intersects")  # fmt: skip
    order = np.lexsort((hit, obstacle))
    found = rows[hit[order]]
    bounds = np.searchsorted(obstacle[order], np.arange(len(tree.geometries) + 1))
    out = [found[bounds[o] : bounds[o + 1]] for o in range(len(bounds) - 1)]
    bad = ~np.isfinite(xlo + xhi + ylo + yhi)
    if bad.any():
        out = [np.union1d(r, rows[bad]) for r in out]
    return out


def _slots(scenes) -> list[tuple[int, Prism, np.ndarray | None]]:
    """``(o, obstacle, rows)`` in the order the rows meet them: for each place o in the
    scenes' obstacle lists, the o-th obstacles of the scenes, those of one layout stacked
    (:func:`~wmm_gym.geometry.shapes.stack`, its rows the scenes' rows one after the other).
    A row meets the obstacles of its own scene in their order, as a scene alone would."""
    if len(scenes) == 1:
        obstacles, rows = scenes[0]
        return [(o, ob, rows) for o, ob in enumerate(obstacles)]
    groups: dict[tuple, list] = {}
    for obstacles, rows in scenes:
        for o, ob in enumerate(obstacles):
            groups.setdefault((o, ob.layout), []).append((ob, rows))
    out = []
    for (o, _), members in sorted(groups.items(), key=lambda kv: kv[0][0]):  # stable in o
        obs, rows = zip(*members, strict=True)
        out.append((o, stack(obs, [len(r) for r in rows]), np.concatenate(rows)))
    return out


def _self_rows(model: CollisionModel, chain: ArmChain, delta_rel, cap: float, raw: np.ndarray):
    """Self-collision margins (n,), in P, at most ``cap``: capsules against the platform prism
    and against each other (3-D capsules), as :func:`_self_checks` pairs them, grown by
    ``delta_rel`` (nc, n) or not (None); lowers ``raw`` in place."""
    n = raw.shape[0]
    slf = np.full(n, cap)
    h0, h1 = model.fp_height
    for j in model.self_platform:
        (apx, apy, az), (bpx, bpy, bz) = chain.a[j], chain.b[j]
        link = Capsule.make(*(_full(v, n) for v in (apx, apy, bpx, bpy)), az, bz, model.radii[j])
        dr = 0.0 if delta_rel is None else delta_rel[j]
        dz = np.maximum(h0 - (link.z[1] + dr), (link.z[0] - dr) - h1)
        m, u = pair_clearance(link, None, model.platform_prism, dr, dz, slf)
        np.minimum(slf, m, out=slf)
        np.minimum(raw, u, out=raw)
    for i, j in model.self_pairs:
        d = segment_segment_3d(chain.a[i], chain.b[i], chain.a[j], chain.b[j])
        d = np.broadcast_to(d, (n,)) - model.radii[i] - model.radii[j]
        np.minimum(raw, d, out=raw)
        if delta_rel is not None:
            d = d - delta_rel[i] - delta_rel[j]
        np.minimum(slf, d, out=slf)
    return slf


def _rows(
    model: CollisionModel,
    qT: np.ndarray,
    delta,
    delta_rel,
    cap: float,
    track: bool,
    chain: ArmChain | None = None,
    scenes=None,
) -> _Rows:
    """Clearances of n configurations ``qT`` (3 + na, n).

    ``delta`` (nb, n) growth of each body (footprint, capsules) or None; ``delta_rel`` (nb - 1,
    n) growth of each capsule relative to the platform (self-collision) or None; ``track``: also
    return which obstacle and bodies are closest; ``chain``: the arm chain of these rows if
    already computed; ``scenes`` the obstacles of each group of rows (:func:`_obstacle_rows`).
    """
    if chain is None:
        chain = arm_chain(model.robot, qT[3:])
    bodies = _place(model, qT, chain)
    grow = [0.0 if delta is None else delta[b] for b in range(len(bodies))]
    raw = np.full(qT.shape[1], np.inf)
    floor, floor_body = _floor_rows(model, bodies, grow, raw, track)
    obst, ob_idx, ob_body = _obstacle_rows(model, bodies, grow, cap, raw, track, scenes)
    slf = _self_rows(model, chain, delta_rel, cap, raw)
    return _Rows(obst, floor, slf, raw, ob_idx, ob_body, floor_body)


def _check_q(problem: Problem, q, ndim: int | None) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    nq = problem.robot.nq
    if q.ndim < 1 or q.shape[-1] != nq or (ndim is not None and q.ndim != ndim):
        want = "(B, S, 3 + na)" if ndim == 3 else "(..., 3 + na)"
        raise ValueError(
            f"q has shape {q.shape}; expected {want} with 3 + na = {nq} for robot "
            f"{problem.robot.name!r}"
        )
    return q



# -------------------------------------------------------------------------------------------
# Function API: one CollisionModel per call
# -------------------------------------------------------------------------------------------
def collision_margins(
    problem: Problem,
    q: np.ndarray,
    *,
    inflate: bool = True,
    refine: bool = True,
    cap: float = CLEARANCE_CAP,
) -> CollisionReport:
    """Clearances of a batch of sampled paths against the obstacles, the floor and the robot itself.

    Builds a :class:`CollisionModel` of ``problem`` for this call; to check many batches of one
    problem, build the model once and call :meth:`CollisionModel.margins`.

    Parameters
    ----------
    problem : the problem (robot, floor, obstacles, ``collision_tolerance``).
    q : (B, S, 3 + na) configurations (x m, y m, theta rad, qa rad...) along each path.
    inflate : cover the motion between samples, not only the samples: grow each body at each
        sample by half the larger motion bound of the two steps next to it (module docstring).
        False: the samples alone.
    refine : where that growth leaves a path in doubt (a step not certified, but no sample
        surely in collision), split the doubtful steps into sub-steps (linear in q), check
        those likewise, and repeat on the sub-steps still in doubt until their motion bound is
        at most ``problem.collision_tolerance`` (at most 4 rounds of at most 8 sub-steps, and
        at most max(B * S, 4096) extra configurations in all). The margins stay guaranteed
        lower bounds.
    cap : obstacle and self clearances above it are reported as ``cap`` (m); ``inf`` for exact
        values everywhere (slower).

    Returns
    -------
    CollisionReport
    """
    return CollisionModel(problem).margins(q, inflate=inflate, refine=refine, cap=cap)


def configuration_margin(problem: Problem, q: np.ndarray) -> ConfigurationMargin:
    """Exact clearances of single configurations ``q`` (..., 3 + na) (m, m, rad, rad...).

    No inflation and no cap; used to check start and goal configurations.
    """
    return CollisionModel(problem).configuration(q)


def motion_bounds(problem: Problem, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounds on how far body points move between consecutive samples (q moving linearly).

    Parameters
    ----------
    q : (B, S, 3 + na) sampled configurations.

    Returns
    -------
    step : (B, S - 1, nb) bound ``L`` for each body (``body_names``: the footprint, then the
        capsules), in W (m).
    step_rel : (B, S - 1, nb - 1) the same for each capsule relative to the platform (m).
    """
    return CollisionModel(problem).motion_bounds(q)
