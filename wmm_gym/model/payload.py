"""Derived robots: the platform alone, its arm locked as a rigid payload.

The paper's two-step variant of Problem 2 (section 6.2) first plans the platform path "without
the arms". A robot without arm joints whose platform body carries the arm's links, rigidly, at
one posture (their masses, centres of mass and inertias lumped into the platform body by the
parallel-axis theorem) keeps the dynamics of the whole robot as long as the arm does not move,
and plans only what the platform can do. The arm's collision capsules are dropped with the links:
the platform-alone plan checks the platform's footprint only.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from wmm_gym.model.kinematics import arm_frames
from wmm_gym.model.robot import RobotModel


def locked_arm_robot(robot: RobotModel, qa: np.ndarray) -> RobotModel:
    """The platform of ``robot`` carrying its arm locked at ``qa`` (na,) rad, without arm joints.

    The platform body's mass becomes the platform's plus the links', its centre of mass their
    common centre of mass (in P), its inertia (P's axes, about that centre) the sum of each
    body's inertia rotated into P's axes plus its parallel-axis term. Wheels, footprint, height
    and the stable region are unchanged.
    """
    qa = np.asarray(qa, dtype=float)
    if qa.shape != (robot.na,):
        raise ValueError(f"qa has shape {qa.shape}; expected ({robot.na},) for {robot.name}")
    R, p = arm_frames(robot, qa)  # (na, 3, 3), (na, 3): link frames in P
    masses = [robot.platform_mass] + [lk.mass for lk in robot.links]
    coms = [np.asarray(robot.platform_com)] + [
        p[j] + R[j] @ lk.com for j, lk in enumerate(robot.links)
    ]
    inertias = [np.asarray(robot.platform_inertia)] + [
        R[j] @ lk.inertia @ R[j].T for j, lk in enumerate(robot.links)
    ]
    mass = float(sum(masses))
    com = sum(m * c for m, c in zip(masses, coms, strict=True)) / mass
    inertia = np.zeros((3, 3))
    for m, c, inert in zip(masses, coms, inertias, strict=True):
        d = c - com
        inertia += inert + m * (d @ d * np.eye(3) - np.outer(d, d))
    frozen = [np.array(a, dtype=float) for a in (com, inertia)]
    for a in frozen:
        a.setflags(write=False)
    return dataclasses.replace(
        robot,
        name=f"{robot.name}-platform",
        description=f"{robot.name}'s platform, arm locked at {np.rad2deg(qa).round(1)} deg",
        platform_mass=mass,
        platform_com=frozen[0],
        platform_inertia=frozen[1],
        links=(),
    )
