"""An independent replay of a motion in the pymunk physics engine: contacts and least separation.

The verification layer: the same motion is checked again by another code than the project's own
geometry (:mod:`wmm_gym.geometry`), so a bug in one shows as a disagreement.

The pymunk scene
----------------
- every obstacle is a static shape (a ``Poly`` of its vertices, or a ``Circle``) with its height
  range ``z_min .. z_max``;
- the platform is a kinematic body carrying its footprint (a ``Poly``), height range
  ``robot.platform_height``; each collision capsule (a link's, several a link, and the
  platform's own) a kinematic body carrying the capsule projected on the floor: a ``Segment``
  between the projected capsule ends with the capsule's radius, height range the ends' heights
  +- the radius (exact for the planar arms, conservative for tilted links, as the project's
  own model);
- the bodies are driven along the motion: the configuration is interpolated linearly between
  the motion's samples at a fine time step, such that no body point moves more than
  ``resolution`` (default a quarter of ``problem.collision_tolerance``) from one step to the
  next: ``step <= resolution / top speed``;
- a body and an obstacle are only compared while their height ranges overlap (a per-pair
  check: a spatial link's height range changes as it moves).

At each step, pymunk's ``Space.shape_query`` gives the obstacles a body touches, with the
contact points and depths; for the separated pairs near a body (``Space.bb_query``), the 2-D
distance of convex shapes is the least distance of a vertex of one to the other (pymunk's
``point_query``, which counts a segment's radius). The report gives, per (body, obstacle) pair,
the first time of contact and the deepest penetration, and the least separation over the motion.

Tolerance of the representation: the shapes are the project's own footprints, exact (convex
polygons, circles and capsules as pymunk represents them, in double precision), so a
configuration's separation agrees with :func:`wmm_gym.geometry.collision.configuration_margin`
to rounding for separated pairs; penetration depths come from pymunk's own contact solver
(GJK/EPA) and agree to ``1e-6`` m. Between steps the replay can miss at most ``resolution``.
The floor's walls and the robot's self-collisions are not replayed.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from wmm_gym.geometry.chain import capsule_endpoints, capsule_layout
from wmm_gym.tasks import Problem

NEAR = 0.5
"""Distance (m) within which separated pairs are measured: a least separation above it is
reported as ``NEAR`` (as the project caps its clearances)."""

MAX_STEPS = 20_000
"""Most replay steps, so that any motion is replayed in bounded time: one that would need more
is replayed at the coarser step this allows (the report's ``resolution`` says how fine)."""


@dataclass
class Contact:
    """A body touching an obstacle: ``body`` ("platform", "link j"), ``obstacle`` (index into
    ``problem.obstacles``), ``time`` of the first contact (s), ``depth`` the deepest
    penetration over the motion (m)."""

    body: str
    obstacle: int
    time: float
    depth: float


@dataclass
class ReplayReport:
    """What the replay found. ``contacts`` one per touching (body, obstacle) pair, by time;
    ``first_contact`` the earliest contact time (nan if none); ``least_separation`` (m, negative
    in contact, at most :data:`NEAR`), ``least_time`` (s), ``least_body``, ``least_obstacle``
    (-1 when no obstacle came within :data:`NEAR`); ``steps`` and ``step`` (s) of the replay,
    ``resolution`` (m) the most any body point moved in one step; ``engine`` pymunk's
    version."""

    contacts: list[Contact] = field(default_factory=list)
    first_contact: float = math.nan
    least_separation: float = NEAR
    least_time: float = math.nan
    least_body: str = ""
    least_obstacle: int = -1
    steps: int = 0
    step: float = math.nan
    resolution: float = math.nan
    engine: str = ""

    @property
    def collides(self) -> bool:
        """Whether any body touched an obstacle."""
        return bool(self.contacts)

    def to_dict(self) -> dict[str, Any]:
        """Plain values for JSON (``None`` for nan)."""
        def plain(v: Any) -> Any:
            return None if isinstance(v, float) and not math.isfinite(v) else v

        out = {k: plain(v) for k, v in asdict(self).items() if k != "contacts"}
        out["contacts"] = [{k: plain(v) for k, v in asdict(c).items()} for c in self.contacts]
        return out

    def summary(self) -> str:
        """One line for a person."""
        head = f"pymunk replay ({self.steps} steps of {1e3 * self.step:.3g} ms, at most " \
               f"{1e3 * self.resolution:.3g} mm of motion each): "
        if self.contacts:
            first = min(self.contacts, key=lambda c: c.time)
            return head + (
                f"{len(self.contacts)} contact(s); first at t = {first.time:.3f} s, {first.body} "
                f"with obstacle {first.obstacle}, deepest {max(c.depth for c in self.contacts):.4f}"
                " m"
            )
        if self.least_obstacle < 0:
            return head + f"no contact; no obstacle within {NEAR} m"
        return head + (
            f"no contact; least separation {self.least_separation:.4f} m ({self.least_body} "
            f"and obstacle {self.least_obstacle} at t = {self.least_time:.3f} s)"
        )


def body_names(problem: Problem) -> list[str]:
    """The replayed bodies: ``"platform"`` (its footprint), then each capsule
    (:func:`~wmm_gym.geometry.chain.capsule_layout`): ``"link j"`` (``"link j, capsule k"``
    when the link has several), ``"platform capsule k"``."""
    layout = capsule_layout(problem.robot)
    count: dict[int, int] = {}
    for owner, _ in layout:
        count[owner] = count.get(owner, 0) + 1
    seen: dict[int, int] = {}
    out = ["platform"]
    for owner, _ in layout:
        seen[owner] = seen.get(owner, 0) + 1
        if owner == 0:
            out.append(f"platform capsule {seen[0]}")
        else:
            out.append(f"link {owner}" + (f", capsule {seen[owner]}" if count[owner] > 1 else ""))
    return out


class _Scene:
    """The pymunk space of a problem: static obstacles, kinematic robot bodies."""

    def __init__(self, problem: Problem):
        import pymunk

        self.pymunk = pymunk
        self.problem = problem
        robot = problem.robot
        self.space = pymunk.Space()
        self.obstacles: dict[Any, int] = {}
        self.heights: list[tuple[float, float]] = []
        for k, ob in enumerate(problem.obstacles):
            if ob.kind == "circle":
                shape = pymunk.Circle(self.space.static_body, float(ob.radius),
                                      tuple(map(float, ob.center)))
            else:
                shape = pymunk.Poly(self.space.static_body,
                                    [tuple(map(float, v)) for v in ob.vertices])
            self.space.add(shape)
            self.obstacles[shape] = k
            self.heights.append((float(ob.z_min), float(ob.z_max)))
        # the robot's shapes share a group: queries made with their filter skip one another
        self.filter = pymunk.ShapeFilter(group=1)
        self.platform = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        foot = pymunk.Poly(self.platform, [tuple(map(float, v)) for v in robot.footprint])
        foot.filter = self.filter
        self.space.add(self.platform, foot)
        self.shapes: list[Any] = [foot]
        self.radii = [0.0]
        for _, capsule in capsule_layout(robot):
            body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
            r = float(capsule.radius)
            seg = pymunk.Segment(body, (0.0, 0.0), (1e-9, 0.0), r)
            seg.filter = self.filter
            self.space.add(body, seg)
            self.shapes.append(seg)
            self.radii.append(r)

    def place(self, q: np.ndarray, a: np.ndarray, b: np.ndarray) -> list[tuple[float, float]]:
        """Move the robot to ``q`` (3 + na,) whose capsules' world ends are ``a``, ``b``
        (nc, 3); return each body's height range."""
        robot = self.problem.robot
        self.platform.position = (float(q[0]), float(q[1]))
        self.platform.angle = float(q[2])
        self.space.reindex_shapes_for_body(self.platform)
        heights = [tuple(map(float, robot.platform_height))]
        if len(self.shapes) > 1:
            for j, seg in enumerate(self.shapes[1:]):
                seg.unsafe_set_endpoints(tuple(a[j, :2]), tuple(b[j, :2]))
                self.space.reindex_shapes_for_body(seg.body)
                r = self.radii[j + 1]
                heights.append((min(a[j, 2], b[j, 2]) - r, max(a[j, 2], b[j, 2]) + r))
        return heights

    def separations(self, heights: list[tuple[float, float]]) -> list[tuple[int, int, float]]:
        """``(body, obstacle, separation)`` of the height-overlapping pairs within
        :data:`NEAR`: negative in contact (minus the penetration depth)."""
        out = []
        for i, shape in enumerate(self.shapes):
            lo, hi = heights[i]
            touching = {}
            for info in self.space.shape_query(shape):
                k = self.obstacles.get(info.shape)
                if k is None or not _overlap((lo, hi), self.heights[k]):
                    continue
                if isinstance(info.shape, self.pymunk.Circle):  # signed: exact inside too
                    touching[k] = self._distance(shape, self.radii[i], info.shape)
                else:
                    points = info.contact_point_set.points
                    touching[k] = min((p.distance for p in points), default=0.0)
            for k, depth in touching.items():
                out.append((i, k, min(float(depth), 0.0)))
            bb = shape.cache_bb()
            near = self.pymunk.BB(bb.left - NEAR, bb.bottom - NEAR, bb.right + NEAR, bb.top + NEAR)
            for other in self.space.bb_query(near, self.filter):
                k = self.obstacles.get(other)
                if k is None or k in touching or not _overlap((lo, hi), self.heights[k]):
                    continue
                out.append((i, k, self._distance(shape, self.radii[i], other)))
        return out

    def _distance(self, body: Any, radius: float, obstacle: Any) -> float:
        """2-D distance of two separated convex shapes: the least distance of a vertex (a
        segment's end, a circle's centre) of one to the other, the other's radius subtracted
        (signed, so exact inside too, when ``obstacle`` is a circle)."""
        ends, own_r = _vertices(body)
        theirs, their_r = _vertices(obstacle)
        d = min(obstacle.point_query(p).distance for p in ends) - own_r
        d = min(d, min(body.point_query(p).distance for p in theirs) - their_r)
        return float(d)


def _vertices(shape: Any) -> tuple[list[Any], float]:
    """World vertices of a shape and the radius they stand for (a segment's, a circle's)."""
    import pymunk

    if isinstance(shape, pymunk.Segment):
        return [shape.a, shape.b], float(shape.radius)
    if isinstance(shape, pymunk.Circle):
        return [shape.body.local_to_world(shape.offset)], float(shape.radius)
    return [shape.body.local_to_world(v) for v in shape.get_vertices()], 0.0


def _overlap(a: tuple[float, float], b: tuple[float, float]) -> bool:
    return a[0] < b[1] and b[0] < a[1]


def separations(problem: Problem, q: np.ndarray) -> np.ndarray:
    """(n,) least separation (m) of each configuration of ``q`` (n, 3 + na) from the obstacles,
    as the replay measures it (:data:`NEAR` when none is nearer)."""
    scene = _Scene(problem)
    q = np.asarray(q, dtype=float)
    a, b = capsule_endpoints(problem.robot, q)
    out = np.full(len(q), NEAR)
    for n, qi in enumerate(q):
        seps = scene.separations(scene.place(qi, a[n], b[n]))
        if seps:
            out[n] = min(NEAR, min(s for _, _, s in seps))
    return out


def _point_speeds(problem: Problem, t: np.ndarray, q: np.ndarray) -> float:
    """The top speed (m/s) of the robot's body points between samples: the footprint's
    vertices and the capsules' ends (the radius turning with the link's heading)."""
    robot = problem.robot
    c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
    foot = np.asarray(robot.footprint)
    xs = q[:, :1] + c[:, None] * foot[None, :, 0] - s[:, None] * foot[None, :, 1]
    ys = q[:, 1:2] + s[:, None] * foot[None, :, 0] + c[:, None] * foot[None, :, 1]
    pts = [np.stack([xs, ys], -1)]
    layout = capsule_layout(robot)
    if layout:
        a, b = capsule_endpoints(robot, q)
        pts += [a[..., :2], b[..., :2]]
    moves = np.concatenate([np.linalg.norm(np.diff(p, axis=0), axis=-1) for p in pts], axis=1)
    r = max((body.radius for _, body in layout), default=0.0)
    turn = np.abs(np.diff(q[:, 2])) * r
    dt = np.diff(t)
    return float(np.max((moves.max(axis=1) + turn) / dt, initial=0.0))


def replay(problem: Problem, motion: Any, *, resolution: float | None = None) -> ReplayReport:
    """Drive the robot along ``motion`` (anything with ``t`` (N,) and ``q`` (N, 3 + na), e.g.
    a :class:`wmm_gym.refine.types.Motion`) in a pymunk scene of ``problem`` (see the
    module) and report its contacts and least separation from the obstacles."""
    import pymunk

    t = np.asarray(motion.t, dtype=float)
    q = np.asarray(motion.q, dtype=float)
    res = float(problem.collision_tolerance) / 4 if resolution is None else float(resolution)
    speed = _point_speeds(problem, t, q)
    T = float(t[-1] - t[0])
    n = int(min(MAX_STEPS, max(2, math.ceil(T * speed / res) + 1)))
    fine = np.linspace(t[0], t[-1], n)
    qf = np.stack([np.interp(fine, t, q[:, j]) for j in range(q.shape[1])], axis=1)
    scene = _Scene(problem)
    names = body_names(problem)
    report = ReplayReport(steps=n, step=T / (n - 1), resolution=speed * T / (n - 1),
                          engine=f"pymunk {pymunk.version}")
    contacts: dict[tuple[int, int], Contact] = {}
    a, b = capsule_endpoints(problem.robot, qf)
    for tk, qk, ak, bk in zip(fine, qf, a, b, strict=True):
        for i, k, sep in scene.separations(scene.place(qk, ak, bk)):
            if sep < report.least_separation:
                report.least_separation, report.least_time = sep, float(tk)
                report.least_body, report.least_obstacle = names[i], k
            if sep < 0:
                c = contacts.setdefault((i, k), Contact(names[i], k, float(tk), 0.0))
                c.depth = max(c.depth, -sep)
    report.contacts = sorted(contacts.values(), key=lambda c: c.time)
    if report.contacts:
        report.first_contact = report.contacts[0].time
    return report
