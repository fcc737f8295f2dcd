"""The collision test with its hot loops compiled: a drop-in :class:`CollisionModel`.

It is :class:`wmm_gym.geometry.collision.CollisionModel` with the margins of a batch of paths
(``_path_margins``: the arm chain, the motion bounds between samples, the floor, obstacle and
self clearances of every sample) computed by numba kernels one path at a time
(:mod:`.collision_kernels`), so a small batch costs little more than its rows. Everything
around it is the reference's own code: the refinement of doubtful steps
(:meth:`~wmm_gym.geometry.collision.CollisionModel._refine`, whose sub-steps come back here),
the report, :func:`~wmm_gym.geometry.collision.group_margins` for the tasks of a family, and
the exact single-configuration test (``configuration``) and ``motion_bounds``. In one thread,
``margins`` runs the refinement (:mod:`.collision_refine`, the reference's rounds in one
kernel) and the report as kernels too, on arrays made once. The paths and the refinement's
sub-steps take their cosines and sines from the C library inside the kernels (numpy's, of
the same inputs, on common builds: the same bits).

Same margins as the reference to rounding; the one difference is that the kernels skip
checks that can lower neither a margin nor the sign of the raw clearances (which only feed
the refinement's "surely colliding" test): self pairs by bounding spheres, a capsule against
the platform by its height gap, both per window of samples too, so raw values above zero may
differ.
"""

from __future__ import annotations

import numpy as np

from wmm_gym.compiled import collision_kernels as kern
from wmm_gym.compiled import collision_refine as refining
from wmm_gym.geometry import collision as ref
from wmm_gym.geometry.shapes import ConvexPolygon, Prism
from wmm_gym.rpa import threads

__all__ = ["CollisionModel"]


def _edges(poly: ConvexPolygon) -> tuple[np.ndarray, np.ndarray]:
    verts = np.column_stack([poly.vx, poly.vy]).astype(float).reshape(-1, 2)
    return verts, np.asarray(poly.edges, dtype=float).reshape(-1, 9)


def obstacle_tables(obstacles: tuple[Prism, ...]) -> tuple:
    """The kernels' ``obs`` tables of prepared obstacles (:mod:`.collision_kernels`)."""
    head = np.zeros((len(obstacles), 11))
    first = np.zeros(len(obstacles), dtype=np.int64)
    count = np.zeros(len(obstacles), dtype=np.int64)
    verts, edges, at = [np.zeros((0, 2))], [np.zeros((0, 9))], 0
    for o, ob in enumerate(obstacles):
        head[o] = (ob.poly is None, ob.cx, ob.cy, ob.r, *ob.aabb, ob.zlo, ob.zhi, ob.tall)
        if ob.poly is not None:
            v, e = _edges(ob.poly)
            verts.append(v)
            edges.append(e)
            first[o], count[o] = at, len(v)
            at += len(v)
    return head, first, count, np.concatenate(verts), np.concatenate(edges)


def _signed_permutations(mats) -> tuple[np.ndarray, np.ndarray]:
    """Per matrix M, (perm, sign) with M[:, k] = sign[k] e_perm[k] when M is a signed
    permutation up to 1e-15 (as the reference folds its constants), perm -1 otherwise."""
    perm = -np.ones((len(mats), 3), dtype=np.int64)
    sign = np.ones((len(mats), 3))
    for j, M in enumerate(mats):
        M = np.asarray(M, dtype=float)
        big = np.abs(M) > 1e-15
        if np.all(big.sum(axis=0) == 1) and np.all(np.abs(np.abs(M[big]) - 1.0) < 1e-15):
            perm[j] = np.argmax(big, axis=0)
            sign[j] = np.sign(M[perm[j], np.arange(3)])
    return perm, sign


def _coordinate_axes(axes) -> tuple[np.ndarray, np.ndarray]:
    """Per unit axis a, (index, sign) with a = sign e_index when a is a coordinate axis up to
    1e-15, index -1 otherwise."""
    index = -np.ones(len(axes), dtype=np.int64)
    sign = np.ones(len(axes))
    for j, a in enumerate(axes):
        perm, sgn = _signed_permutations([np.column_stack([a, a, a])])
        if perm[0, 0] >= 0:
            index[j], sign[j] = perm[0, 0], sgn[0, 0]
    return index, sign


def _entries(matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The non-zero entries of a matrix in row then column order: (row, column) pairs and
    their weights."""
    rows, cols = np.nonzero(matrix)
    rc = np.column_stack([rows, cols]).astype(np.int64).reshape(-1, 2)
    return rc, np.asarray(matrix, dtype=float)[rows, cols]


def _pair_reach(start: np.ndarray, end: np.ndarray, radius: np.ndarray, pairs) -> np.ndarray:
    """Per self pair (i, j): the half lengths of both segments plus both radii and the sphere
    test's slack, the reach of the bounding spheres about the segments' midpoints when the
    pair is in contact (a capsule's length is the same in every frame)."""
    half = 0.5 * np.sqrt(((end - start) ** 2).sum(axis=1))
    pairs = np.array(pairs, dtype=np.int64).reshape(-1, 2)
    i, j = pairs[:, 0], pairs[:, 1]
    return half[i] + half[j] + radius[i] + radius[j] + kern.SPHERE_SLACK


def _robot_tables(model: ref.CollisionModel) -> tuple:
    """The kernels' ``rob`` and ``reach`` tables of a model's robot."""
    robot = model.robot
    links = robot.links
    na = len(links)
    kind = np.array([lk.kind == "prismatic" for lk in links], dtype=np.int64)
    origin_p = np.array([lk.origin_p for lk in links], dtype=float).reshape(na, 3)
    origin_R = np.array([lk.origin_R for lk in links], dtype=float).reshape(na, 3, 3)
    axis = np.array([lk.axis for lk in links], dtype=float).reshape(na, 3)
    owner = np.array([o for o, _ in model.capsules], dtype=np.int64)
    start = np.array([b.start for _, b in model.capsules], dtype=float).reshape(-1, 3)
    end = np.array([b.end for _, b in model.capsules], dtype=float).reshape(-1, 3)
    radius = np.array(model.radii, dtype=float)
    fp_v, fp_e = _edges(model.footprint)
    rob = (
        kind, origin_p, origin_R, axis, owner, start, end, radius, fp_v, fp_e,
        np.array(model.fp_height, dtype=float),
        np.array(model.self_platform, dtype=np.int64),
        np.array(model.self_pairs, dtype=np.int64).reshape(-1, 2),
        np.array(model.floor, dtype=float),
        *_signed_permutations([lk.origin_R for lk in links]),
        *_coordinate_axes([lk.axis for lk in links]),
        _pair_reach(start, end, radius, model.self_pairs),
    )  # fmt: skip
    r = model.reach
    coef = np.ascontiguousarray(r.coef, dtype=float)
    reach = (
        *_entries(r.groups), *_entries(r.groups[1:, 1:]), *_entries(coef.T),
        *_entries(coef[1:, 1:].T), coef, np.array(r.dynamic, dtype=np.int64).reshape(-1, 2),
        np.array(r.owner, dtype=np.int64),
    )  # fmt: skip
    return rob, reach


class CollisionModel(ref.CollisionModel):
    """:class:`wmm_gym.geometry.collision.CollisionModel` with compiled path margins (the
    module docstring): same constructor, methods and results. ``threads`` (its evaluator's):
    the kernel's paths cut into that many chunks on threads of the process (each path's
    margins are its own: the same bits)."""

    def __init__(self, problem: ref.Problem, threads: int = 1):
        super().__init__(problem)
        self.threads = threads
        self._rob, self._reach = _robot_tables(self)
        self._obs = obstacle_tables(self.obstacles)
        self._scenes: dict[int, tuple] = {}  # id(model) -> (model, its obstacle tables)

    def _scene(self, model: ref.CollisionModel) -> tuple:
        if isinstance(model, CollisionModel):  # prepared by the model itself
            return model._obs
        hit = self._scenes.get(id(model))
        if hit is None or hit[0] is not model:
            hit = (model, obstacle_tables(model.obstacles))
            self._scenes[id(model)] = hit
        return hit[1]

    def margins(self, q: np.ndarray, *, inflate: bool = True, refine: bool = True,
                cap: float = ref.CLEARANCE_CAP) -> ref.CollisionReport:  # fmt: skip
        """As the reference's (same arguments and report): in one thread, the path margins,
        their refinement and the report each one kernel call on arrays made once."""
        q = ref._check_q(self.problem, q, 3)
        B, S, _ = q.shape
        if len(threads.chunks(B, self.threads)) > 1:  # the paths' chunks on threads
            out: ref.CollisionReport = super().margins(q, inflate=inflate, refine=refine,
                                                       cap=cap)  # fmt: skip
            return out
        q = np.ascontiguousarray(q)
        cap = float(cap)
        covered = bool(inflate) and S > 1
        K = np.empty((3, B, S - 1 if covered else S))
        raw, step, max_step = np.empty((B, S)), np.empty((B, max(S - 1, 0))), np.empty(B)
        gid = np.zeros(B, dtype=np.int64)
        glo, ghi = np.zeros(1, dtype=np.int64), np.array([len(self.obstacles)], dtype=np.int64)
        kern.path_margins(q, bool(inflate), cap, gid, glo, ghi, self._rob, self._reach,
                          self._obs, K, raw, step, max_step)
        if covered and refine:
            budget = np.array([ref._refine_budget(B, S)], dtype=np.int64)
            refining.refine(q, K, raw, step, cap, float(self.problem.collision_tolerance), gid,
                            glo, ghi, budget, _LINS, ref._REFINE_LEVELS, ref._REFINE_SPLIT,
                            self._rob, self._reach, self._obs)  # fmt: skip
        fields = (np.empty(B), np.empty(B), np.empty(B), np.empty(B), np.empty(B, dtype=bool),
                  np.empty((B, S)))  # fmt: skip
        if K.shape[2]:
            refining.report(K, covered, *fields)
        else:  # no samples: the reference's reductions raise
            return ref._report(list(K), step if covered else None, max_step)
        obstacle, floor, slf, margin, collides, sample = fields
        return ref.CollisionReport(
            obstacle_margin=obstacle, floor_margin=floor, self_margin=slf, margin=margin,
            collides=collides, sample_margin=sample, max_step=max_step,
        )  # fmt: skip

    def _tables(self, groups, B: int) -> tuple:
        """(obs, glo, ghi, gid): the obstacle tables of ``groups`` ``((model, paths), ...)``
        (None: this model's, every path of B) one after the other, group g's obstacles
        glo[g] .. ghi[g], path p's group gid[p]."""
        gid = np.zeros(B, dtype=np.int64)
        if groups is None:
            return self._obs, np.array([0]), np.array([len(self.obstacles)]), gid
        tables = [self._scene(m) for m, _ in groups]
        counts = [len(t[0]) for t in tables]
        ghi = np.cumsum(counts).astype(np.int64)
        glo = ghi - np.asarray(counts, dtype=np.int64)
        shift = np.r_[0, np.cumsum([len(t[3]) for t in tables])[:-1]]
        obs = (
            np.concatenate([t[0] for t in tables]).reshape(-1, 11),
            np.concatenate([t[1] + d for t, d in zip(tables, shift, strict=True)]),
            np.concatenate([t[2] for t in tables]),
            np.concatenate([t[3] for t in tables]),
            np.concatenate([t[4] for t in tables]),
        )
        for g, (_, paths) in enumerate(groups):
            gid[np.asarray(paths, dtype=int)] = g
        return obs, glo, ghi, gid

    def _path_margins(self, q: np.ndarray, inflate: bool, cap: float, groups=None):
        """As the reference's (same arguments and results), by :func:`.path_margins`."""
        q = np.ascontiguousarray(q, dtype=float)
        B, S, _ = q.shape
        obs, glo, ghi, gid = self._tables(groups, B)
        covered = inflate and S > 1
        glo, ghi = glo.astype(np.int64), ghi.astype(np.int64)

        def paths(rows: slice) -> tuple[np.ndarray, ...]:
            n = rows.stop - rows.start
            out = (np.empty((3, n, S - 1 if covered else S)), np.empty((n, S)),
                   np.empty((n, max(S - 1, 0))), np.empty(n))  # fmt: skip
            kern.path_margins(q[rows], bool(inflate), float(cap), gid[rows], glo, ghi,
                              self._rob, self._reach, obs, *out)
            return out

        parts = threads.run(paths, threads.chunks(B, self.threads))
        if len(parts) == 1:
            kinds, raw, step, max_step = parts[0]
        else:
            kinds = np.concatenate([p[0] for p in parts], axis=1)
            raw, step, max_step = (np.concatenate([p[k] for p in parts]) for k in (1, 2, 3))
        return [kinds[0], kinds[1], kinds[2]], raw, (step if covered else None), max_step

    def _refine(self, q, kinds, raw, step, cap: float, groups=None) -> None:
        """As the reference's (same arguments, the same margins in place), by
        :func:`.collision_refine.refine` in one call."""
        q = np.ascontiguousarray(q, dtype=float)
        B, S, _ = q.shape
        obs, glo, ghi, gid = self._tables(groups, B)
        sizes = [B] if groups is None else [len(paths) for _, paths in groups]
        budget = np.array([ref._refine_budget(n, S) for n in sizes], dtype=np.int64)
        K = np.stack(kinds)
        refining.refine(q, K, np.ascontiguousarray(raw, dtype=float),
               np.ascontiguousarray(step, dtype=float), float(cap),
               float(self.problem.collision_tolerance), gid, glo, ghi, budget, _LINS,
               ref._REFINE_LEVELS, ref._REFINE_SPLIT, self._rob, self._reach, obs)  # fmt: skip
        for m, k in zip(kinds, K, strict=True):
            m[...] = k


def _linspaces(split: int) -> np.ndarray:
    """Row e: ``np.linspace(0, 1, 2**e + 1)`` (the reference's sub-steps), zero padded, for
    every power of two up to ``split`` rounded up."""
    top = max(int(np.ceil(np.log2(split))), 1)
    out = np.zeros((top + 1, 2**top + 1))
    for e in range(top + 1):
        out[e, : 2**e + 1] = np.linspace(0.0, 1.0, 2**e + 1)
    return out


_LINS = _linspaces(ref._REFINE_SPLIT)
