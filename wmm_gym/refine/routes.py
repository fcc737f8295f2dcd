"""Starts from other basins than the search's: other routes around the obstacles and other
branches of the arm's goal configuration.

The search explores one corridor (:func:`wmm_gym.rpa.corridor.plan`: boxes about one route),
and the collocation polishes whichever basin it is handed; so the refinement is also started
from candidates the search could not reach (:func:`wmm_gym.refine.pipeline.refine`):

- :func:`homotopy_routes`: routes that pass some obstacle on another side than the corridor's:
  the shortest simple paths of a visibility graph over the obstacles inflated as the roadmap
  inflates them (networkx's k-shortest paths), kept when their winding numbers about the
  obstacles (:func:`signature`) differ from every route kept before;
- :func:`wide_routes`: the roadmap's route with a wider clearance (the same homotopy class,
  another shape: the shortest route hugs the corners, a wider one turns less sharply);
- :func:`branches`: for an end-effector goal, the goal arm configuration with an elbow of two
  parallel revolute axes flipped (the other solution of the same end-effector position);
- :func:`swung_arms`: the arm's path with one joint swung the other way first, towards the
  bound on the other side of its start from its goal, and back (the collocation keeps the side
  of an obstacle the arm passes it on: a joint turned straight to its goal can hold a link
  against the obstacle at the inside of a turn, so that the platform goes wide of it).

:func:`route_start` builds a candidate following a route the way the corridor builds its
initial guess (:func:`wmm_gym.rpa.corridor.initial_guess` in a parametrisation whose boxes
follow the route), with an evaluator of that parametrisation (:func:`with_parametrisation`):
a candidate's x means something only in its own parametrisation. This module calls only the
public functions of the roadmap and the corridor.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass
from itertools import islice

import networkx as nx
import numpy as np
import shapely
from shapely.geometry import LineString, box

from wmm_gym.rpa import corridor, roadmap
from wmm_gym.rpa.goal import NominalGoal
from wmm_gym.rpa.profiles import Parametrisation
from wmm_gym.tasks.problem import Problem

#: simple paths of the visibility graph examined for new homotopy classes (a count of work)
PATHS_EXAMINED = 40
#: clearances (m, beyond the platform's circumscribed radius) of the wider routes
WIDE_MARGINS = (0.3,)
#: a wider route is kept when some milestone of it is this far (m) from the corridor's line
WIDE_APART = 0.1
#: visibility graphs of more nodes than this are not searched (their edges grow as n^2)
MAX_NODES = 120
#: how far a swung joint goes towards its bound (the part of the way from mid-range), tried in
#: order until the path is collision-free
SWING_STRENGTHS = (0.9, 0.45)


@dataclass(frozen=True)
class Route:
    """A route: ``label`` (how it was found), ``milestones`` (k, 2) between start and goal,
    ``signature`` its winding numbers about the obstacles relative to the corridor's route."""

    label: str
    milestones: np.ndarray
    signature: tuple[int, ...]


def _line(problem: Problem, goal_xy: np.ndarray, ms: np.ndarray) -> np.ndarray:
    return np.vstack([problem.start[:2], np.asarray(ms, float).reshape(-1, 2), goal_xy])


def winding(loop: np.ndarray, point: np.ndarray) -> int:
    """Winding number of the closed broken line ``loop`` (k, 2) (first point not repeated)
    about ``point`` (2,)."""
    d = np.asarray(loop, float) - np.asarray(point, float)
    a = np.arctan2(d[:, 1], d[:, 0])
    turn = np.diff(np.r_[a, a[0]])
    turn = (turn + np.pi) % (2.0 * np.pi) - np.pi
    return int(np.rint(turn.sum() / (2.0 * np.pi)))


def signature(problem: Problem, line: np.ndarray, reference: np.ndarray) -> tuple[int, ...]:
    """Winding numbers about each obstacle's representative point of the loop ``line`` (start to
    goal) then ``reference`` (start to goal) backwards: all zero when the two lines pass every
    obstacle on the same side (homotopic among the obstacles)."""
    loop = np.vstack([line, reference[::-1][1:-1]])
    out = []
    for ob in problem.obstacles:
        shape = (shapely.Point(ob.center).buffer(ob.radius) if ob.kind == "circle"
                 else shapely.Polygon(ob.vertices))
        p = shape.representative_point()
        out.append(winding(loop, np.array([p.x, p.y])))
    return tuple(out)


def _visibility_graph(problem: Problem, start: np.ndarray, goal: np.ndarray,
                      radius: float) -> tuple[nx.Graph, np.ndarray] | None:
    """The visibility graph (node 0 the start, 1 the goal, then the free vertices of the
    obstacles inflated by ``radius`` plus 1 cm) of segments inside the floor shrunk by
    ``radius`` and clear of the obstacles inflated by it; None when it has too many nodes."""
    W, H = problem.floor
    inner = box(radius, radius, W - radius, H - radius)
    blocked = roadmap.inflated_obstacles(problem, radius)
    grown = roadmap.inflated_obstacles(problem, radius + 0.01)
    polys = getattr(grown, "geoms", [grown])
    verts = [np.asarray(p.exterior.coords[:-1]) for p in polys if not p.is_empty]
    pts = np.vstack([start, goal] + verts)
    ok = shapely.covers(inner, shapely.points(pts)) & ~shapely.intersects(blocked,
                                                                          shapely.points(pts))
    ok[:2] = True  # the ends are where the robot is: connected even when inside the margin
    pts = pts[ok]
    if len(pts) > MAX_NODES:
        return None
    i, j = np.triu_indices(len(pts), 1)
    segs = shapely.linestrings(np.stack([pts[i], pts[j]], axis=1))
    free = shapely.covers(inner, segs) & ~shapely.intersects(blocked, segs)
    g = nx.Graph()
    g.add_nodes_from(range(len(pts)))
    length = np.linalg.norm(pts[i] - pts[j], axis=1)
    g.add_weighted_edges_from(
        (int(a), int(b), float(w)) for a, b, w in zip(i[free], j[free], length[free], strict=True)
    )
    return g, pts


def homotopy_routes(problem: Problem, goal_xy: np.ndarray, reference: np.ndarray,
                    n: int = 2) -> list[Route]:
    """Up to ``n`` routes from the start to ``goal_xy`` each in another homotopy class than
    ``reference`` (the corridor's milestones) and than each other, shortest first: among the
    first :data:`PATHS_EXAMINED` simple paths of the visibility graph (the platform's
    circumscribed radius plus the roadmap's margin), those whose :func:`signature` is new."""
    if n <= 0 or not problem.obstacles:
        return []
    start = np.asarray(problem.start[:2], float)
    goal = np.asarray(goal_xy, float)
    radius = roadmap.platform_radius(problem) + roadmap.MARGIN
    built = _visibility_graph(problem, start, goal, radius)
    if built is None:
        return []
    g, pts = built
    ref = _line(problem, goal, reference)
    seen = {signature(problem, ref, ref)}
    out: list[Route] = []
    try:
        paths = list(islice(nx.shortest_simple_paths(g, 0, 1, weight="weight"), PATHS_EXAMINED))
    except (nx.NetworkXNoPath, nx.NodeNotFound):
        return []
    for path in paths:
        line = pts[path]
        sig = signature(problem, line, ref)
        if sig in seen:
            continue
        seen.add(sig)
        sides = ", ".join(f"{s:+d}" for s in sig)
        out.append(Route(f"route around the obstacles (winding {sides})", line[1:-1], sig))
        if len(out) >= n:
            break
    return out


def wide_routes(problem: Problem, goal_xy: np.ndarray, reference: np.ndarray,
                margins=WIDE_MARGINS) -> list[Route]:
    """The roadmap's routes with the clearances ``margins`` (m) that pass the obstacles as
    ``reference`` does and differ from it by at least :data:`WIDE_APART` somewhere."""
    if problem.milestones is not None or not problem.obstacles:
        return []
    ref = _line(problem, goal_xy, reference)
    ref_line = LineString(ref)
    out = []
    for m in margins:
        try:
            ms = roadmap.milestones(problem, goal_xy=goal_xy, margin=float(m))
        except ValueError:  # no route with that clearance
            continue
        line = _line(problem, goal_xy, ms)
        sig = signature(problem, line, ref)
        apart = max((ref_line.distance(shapely.Point(p)) for p in ms), default=0.0)
        if any(sig) or apart < WIDE_APART:
            continue
        out.append(Route(f"wider route (clearance {m:g} m)", ms, sig))
    return out


def with_parametrisation(evaluator, par: Parametrisation, x0: np.ndarray, milestones):
    """A copy of ``evaluator`` whose candidates mean ``par``'s (the same problem, robot,
    collision model and clipping: only the corridor and its boxes differ)."""
    if par.dim != evaluator.dim or par.knot_count != evaluator.parametrisation.knot_count:
        raise ValueError("the parametrisation's layout differs from the evaluator's")
    ev = copy.copy(evaluator)
    ev.parametrisation = par
    ev.corridor = dataclasses.replace(evaluator.corridor, milestones=np.asarray(milestones),
                                      centres=par.centres, parametrisation=par,
                                      x0=np.asarray(x0, float))
    ev._x0 = np.asarray(x0, float)
    ev._certifier = None  # built from the parametrisation on first use
    return ev


def _path_free(evaluator):
    """``is_free(q (B, S, nq))``: the sampled paths are collision-free (every stride-th sample
    and the last, as the evaluator checks them)."""
    stride = evaluator.problem.discretisation.collision_stride

    def free(q: np.ndarray) -> np.ndarray:
        rows = np.unique(np.r_[np.arange(0, q.shape[1], stride), q.shape[1] - 1])
        return ~evaluator.collision_model.margins(q[:, rows]).collides

    return free


def route_start(evaluator, milestones: np.ndarray, nominal: NominalGoal | None = None):
    """(evaluator, x): a collision-free candidate following ``milestones`` (the corridor's way:
    boxes about node centres on the route, :func:`wmm_gym.rpa.corridor.initial_guess`) and
    the evaluator of its parametrisation. ``nominal``: the task's nominal end (default the
    corridor's). Raises ValueError when no candidate is collision-free."""
    nominal = evaluator.corridor.nominal if nominal is None else nominal
    par = corridor.parametrisation(evaluator.problem, milestones, nominal,
                                   evaluator.parametrisation.np_)
    x = corridor.initial_guess(par, _path_free(evaluator), milestones)
    return with_parametrisation(evaluator, par, x, milestones), x


def _angle(v: np.ndarray) -> float:
    return float(np.arctan2(v[1], v[0]))


def _elbow_plane(robot, qa: np.ndarray, j: int):
    """(O, A, E, R, z0): axis j - 1, axis j and the end-effector in the plane normal to the
    parallel axes of revolute joints j - 1, j (2-D coordinates turning as the joints do), the
    joints' frames R and the axis z0; None when the axes are not parallel revolute ones or
    the elbow is degenerate (axis j or the end-effector on axis j - 1)."""
    from wmm_gym.model.kinematics import arm_ee_state, arm_frames

    steps = robot.joint_steps
    if not (steps[j - 1].revolute and steps[j].revolute):
        return None
    R, p = arm_frames(robot, qa)
    z0, z1 = R[j - 1] @ robot.links[j - 1].axis, R[j] @ robot.links[j].axis
    if abs(float(z0 @ z1)) < 1.0 - 1e-9:
        return None
    u = R[j - 1][:, 0] - (R[j - 1][:, 0] @ z0) * z0
    u = u / np.linalg.norm(u)
    v = np.cross(z0, u)
    E = arm_ee_state(robot, qa)[:3]
    flat = lambda w: np.array([w @ u, w @ v])  # noqa: E731
    O, A, E2 = flat(p[j - 1]), flat(p[j]), flat(E)
    if np.linalg.norm(E2 - O) < 1e-9 or np.linalg.norm(A - O) < 1e-9:
        return None
    return O, A, E2, R, z0


def elbow_sides(robot, qa: np.ndarray) -> tuple[int, ...]:
    """The arm branch of ``qa``: for each elbow of two revolute joints j - 1, j with parallel
    axes, the side (+1, -1; 0 when straight) of the line from axis j - 1 to the end-effector
    that axis j lies on (:func:`_elbow_flip` moves it to the other side)."""
    out = []
    for j in range(1, robot.na):
        plane = _elbow_plane(robot, np.asarray(qa, float), j)
        if plane is None:
            continue
        O, A, E2 = plane[:3]
        d, a = E2 - O, A - O
        cross = float(d[0] * a[1] - d[1] * a[0])
        out.append(0 if abs(cross) < 1e-9 * float(np.linalg.norm(d) * np.linalg.norm(a))
                   else int(np.sign(cross)))  # fmt: skip
    return tuple(out)


def _elbow_flip(robot, qa: np.ndarray, j: int) -> np.ndarray | None:
    """``qa`` with the elbow of revolute joints j - 1, j (parallel axes) mirrored about the line
    from axis j - 1 to the end-effector (the end-effector's position kept), or None when the
    axes are not parallel revolute ones."""
    plane = _elbow_plane(robot, qa, j)
    if plane is None:
        return None
    O, A, E2, R, z0 = plane
    delta = 2.0 * (_angle(E2 - O) - _angle(A - O))
    c, s = np.cos(delta), np.sin(delta)
    rot = np.array([[c, -s], [s, c]])
    A1, E1 = O + rot @ (A - O), O + rot @ (E2 - O)
    eps = _angle(E2 - A1) - _angle(E1 - A1)
    sign = lambda k: float(np.sign(z0 @ (R[k] @ robot.links[k].axis)))  # noqa: E731
    new = np.array(qa, float)
    new[j - 1] += sign(j - 1) * delta
    new[j] += sign(j) * eps
    return (new + np.pi) % (2.0 * np.pi) - np.pi


def branches(robot, qa: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """Other branches (label, qa') of the goal arm configuration ``qa``: for each elbow of two
    revolute joints j - 1, j with parallel axes, the configuration with that elbow mirrored
    about the line from axis j - 1 to the end-effector (:func:`_elbow_flip`: the end-effector's
    position kept, its orientation turned), when within [lo, hi] and not ``qa`` itself."""
    from wmm_gym.model.kinematics import arm_ee_state

    qa = np.asarray(qa, float)
    out = []
    for j in range(1, robot.na):
        new = _elbow_flip(robot, qa, j)
        if new is None or np.max(np.abs(new - qa)) < 1e-3:
            continue
        if not (np.all(new >= lo) and np.all(new <= hi)):
            continue
        if np.allclose(arm_ee_state(robot, new)[:3], arm_ee_state(robot, qa)[:3], atol=1e-6):
            out.append((f"elbow {j}-{j + 1} flipped", new))
    return out


def swung_arms(par: Parametrisation, arm: np.ndarray) -> list[tuple[int, list[np.ndarray]]]:
    """For each joint j whose goal differs from its start: (j, interior arm control points
    (Na, na) for each of :data:`SWING_STRENGTHS`), ``arm``'s (the (Na + 2, na) control points
    of a candidate, ends included) with joint j moved towards the bound on the other side of
    its start from its goal (strength s: to mid-range plus s times the way to that bound), by
    weights rising from the ends of the path (as the corridor folds a joint), the other joints
    unchanged."""
    arm = np.asarray(arm, float)
    inner, q0, q1 = arm[1:-1], arm[0], arm[-1]
    lo, hi = par.qa_lo, par.qa_hi
    w = np.clip(2.5 * np.sin(np.pi * par.arm.greville[1:-1]), 0.0, 1.0)
    out = []
    for j in range(arm.shape[1]):
        d = q1[j] - q0[j]
        if abs(d) < 1e-6:  # a joint that returns where it started has no other way
            continue
        bound = lo[j] if d > 0 else hi[j]
        mid = 0.5 * (lo[j] + hi[j])
        alts = []
        for s in SWING_STRENGTHS:
            nodes = inner.copy()
            nodes[:, j] += w * (mid + s * (bound - mid) - inner[:, j])
            alts.append(nodes)
        out.append((j, alts))
    return out
