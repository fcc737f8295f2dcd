"""The self-collision pairs of a robot whose file states none: found from its geometry.

A URDF robot loaded without ``disabled_pairs`` or an SRDF (``RobotModel.disabled_pairs_stated``
False) gets the pairs of rigid parts that are in contact over the whole joint range, as
MoveIt's setup assistant finds them (:func:`wmm_gym.geometry.self_pairs.find_disabled_pairs`:
a fixed number of configurations drawn with a fixed seed, so the answer is deterministic).
This happens here, in the tasks layer, because the model layer that reads the URDF cannot
import the geometry. The answer is kept in memory per geometry: every problem and family task
of one robot pays for it once per process.
"""

from __future__ import annotations

import pickle
from dataclasses import replace

from wmm_gym.geometry.self_pairs import find_disabled_pairs
from wmm_gym.model.robot import RobotModel

_FOUND: dict[bytes, frozenset] = {}
_MAX_CACHED = 64


def _geometry_key(robot: RobotModel) -> bytes:
    """What :func:`find_disabled_pairs` reads: the links (placements, bounds, bodies) and the
    platform's shapes."""
    return pickle.dumps(
        (robot.links, robot.footprint, robot.platform_height, robot.platform_bodies),
        protocol=5,
    )


def with_found_pairs(robot: RobotModel) -> RobotModel:
    """``robot`` itself when its file states its disabled pairs; else the same robot with the
    pairs always in contact (the adjacent ones included) as its ``disabled_pairs``
    (``disabled_pairs_stated`` stays False: they were found, not stated)."""
    if robot.disabled_pairs_stated:
        return robot
    key = _geometry_key(robot)
    found = _FOUND.get(key)
    if found is None:
        found = find_disabled_pairs(robot)
        if len(_FOUND) >= _MAX_CACHED:
            _FOUND.pop(next(iter(_FOUND)))
        _FOUND[key] = found
    return robot if robot.disabled_pairs == found else replace(robot, disabled_pairs=found)
