"""The roadmap on a floor at the problem files' limits: 256 obstacles of 64 vertices on a 30 m
square floor (wmm_gym.tasks.loader's MAX_OBSTACLES, MAX_POLYGON_VERTICES, MAX_FLOOR), drawn at
random as the roadmap benchmark draws them.

Oracle: shapely distances from the route to the obstacles as given (not the roadmap's inflated
polygons), and the work the visibility search may do (its edge budget), never a time.
"""

from __future__ import annotations

import numpy as np
from shapely.geometry import LineString, Polygon, box

from experiments.bench_roadmap import crowded_floor
from wmm_gym.rpa import roadmap
from wmm_gym.tasks.loader import MAX_FLOOR, MAX_OBSTACLES, MAX_POLYGON_VERTICES


def test_a_route_across_a_floor_at_the_limits_clears_every_obstacle_within_the_edge_budget():
    p = crowded_floor(MAX_OBSTACLES, MAX_POLYGON_VERTICES, seed=3, floor=MAX_FLOOR)
    radius = roadmap.platform_radius(p) + roadmap.MARGIN
    free = roadmap._Free(p, radius)
    start, goal = p.start[:2], p.goal.q[:2]
    tested = [0]
    roadmap._visibility_path(p, free, start, goal, tested=tested)
    nodes = len(roadmap._visibility_nodes(p, free, start, goal)[0])
    assert tested[0] <= roadmap.MAX_EDGE_TESTS + nodes  # the budget, overrun by one chunk at most
    ms = roadmap.milestones(p)
    route = LineString(np.vstack([start, ms, goal]))
    assert len(ms) >= 3  # no straight line across such a floor
    clearance = min(route.distance(Polygon(ob.vertices)) for ob in p.obstacles)
    assert clearance >= radius - 1e-9, clearance
    assert box(radius, radius, MAX_FLOOR - radius, MAX_FLOOR - radius).buffer(1e-9).covers(route)
    straight = np.linalg.norm(goal - start)
    assert route.length < 1.25 * straight  # a route around the obstacles, not a wander
