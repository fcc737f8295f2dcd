"""Robots of general joints for the tests: random chains and a Franka-Panda-like arm on a lift.

The random chains mix revolute and prismatic joints with random origins (xyz + rpy), random
axes (coordinate axes of either sign as well as arbitrary directions), random centres of mass
and full random inertia tensors (random principal moments a + b, a + c, b + c, which always obey
the triangle inequality, in random principal axes), on wmm2's platform.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial.transform import Rotation

from wmm_gym.model import load_robot
from wmm_gym.model.robot import Body, Link, RobotModel, rpy_matrix


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    return Rotation.random(random_state=rng).as_matrix()


def random_inertia(rng: np.random.Generator, scale: float = 0.05) -> np.ndarray:
    a, b, c = rng.uniform(0.05, 1.0, 3) * scale
    Q = random_rotation(rng)
    return Q @ np.diag([b + c, a + c, a + b]) @ Q.T


def random_axis(rng: np.random.Generator) -> np.ndarray:
    if rng.random() < 0.4:  # a coordinate axis, either sign
        return np.eye(3)[rng.integers(3)] * rng.choice([-1.0, 1.0])
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def random_link(rng: np.random.Generator, k: int) -> Link:
    prismatic = rng.random() < 0.35
    lo, hi = (-0.2, 0.4) if prismatic else (-np.pi, np.pi)
    return Link(
        name=f"j{k}",
        kind="prismatic" if prismatic else "revolute",
        origin_R=random_rotation(rng),
        origin_p=rng.uniform(-0.3, 0.3, 3),
        axis=random_axis(rng),
        mass=rng.uniform(0.5, 5.0),
        com=rng.uniform(-0.2, 0.2, 3),
        inertia=random_inertia(rng),
        q_min=lo,
        q_max=hi,
        tau_max=100.0,
        qd_max=np.inf,
        bodies=(Body(np.zeros(3), rng.uniform(-0.3, 0.3, 3), 0.04),),
    )


def random_robot(rng: np.random.Generator, na: int) -> RobotModel:
    """wmm2's platform (with a full platform inertia and an MSP off the axle) carrying ``na``
    random general links and a random end-effector frame."""
    base = load_robot("wmm2")
    return dataclasses.replace(
        base,
        name=f"random{na}",
        platform_inertia=np.array([[1.2, 0.05, -0.1], [0.05, 1.5, 0.08], [-0.1, 0.08, 3.0]]),
        msp=np.array([0.05, -0.03]),
        links=tuple(random_link(rng, k) for k in range(na)),
        ee_offset=rng.uniform(-0.2, 0.2, 3),
        ee_rotation=random_rotation(rng),
    )


# Franka Emika Panda: joint origins of its URDF, masses, centres of mass and inertia tensors as
# identified by Gaz et al. (IEEE RA-L 2019), torque bounds of its datasheet.
_PANDA = [  # xyz, rpy, mass, com, (ixx, ixy, ixz, iyy, iyz, izz), q limits (rad), tau max
    ((0, 0, 0.333), (0, 0, 0), 4.970684, (3.875e-3, 2.081e-3, -0.1750),
     (0.70337, -1.39e-4, 6.772e-3, 0.70661, 1.9169e-2, 9.117e-3), (-2.8973, 2.8973), 87.0),
    ((0, 0, 0), (-np.pi / 2, 0, 0), 0.646926, (-3.141e-3, -2.872e-2, 3.495e-3),
     (7.9620e-3, -3.925e-3, 1.0254e-2, 2.8110e-2, 7.04e-4, 2.5995e-2), (-1.7628, 1.7628), 87.0),
    ((0, -0.316, 0), (np.pi / 2, 0, 0), 3.228604, (2.7518e-2, 3.9252e-2, -6.6502e-2),
     (3.7242e-2, -4.761e-3, -1.1396e-2, 3.6155e-2, -1.2805e-2, 1.0830e-2), (-2.8973, 2.8973),
     87.0),
    ((0.0825, 0, 0), (np.pi / 2, 0, 0), 3.587895, (-5.317e-2, 1.04419e-1, 2.7454e-2),
     (2.5853e-2, 7.796e-3, -1.332e-3, 1.9552e-2, 8.641e-3, 2.8323e-2), (-3.0718, -0.0698),
     87.0),
    ((-0.0825, 0.384, 0), (-np.pi / 2, 0, 0), 1.225946, (-1.1953e-2, 4.1065e-2, -3.8437e-2),
     (3.5549e-2, -2.117e-3, -4.037e-3, 2.9474e-2, 2.29e-4, 8.627e-3), (-2.8973, 2.8973), 12.0),
    ((0, 0, 0), (np.pi / 2, 0, 0), 1.666555, (6.0149e-2, -1.4117e-2, -1.0517e-2),
     (1.964e-3, 1.09e-4, -1.158e-3, 4.354e-3, 3.41e-4, 5.433e-3), (-0.0175, 3.7525), 12.0),
    ((0.088, 0, 0), (np.pi / 2, 0, 0), 0.7355220, (1.0517e-2, -4.252e-3, 6.1597e-2),
     (1.2516e-2, -4.28e-4, -1.196e-3, 1.0027e-2, -7.41e-4, 4.815e-3), (-2.8973, 2.8973), 12.0),
]  # fmt: skip


def _tensor(ixx, ixy, ixz, iyy, iyz, izz) -> np.ndarray:
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def panda_on_lift() -> RobotModel:
    """A Panda arm on a 0.5 m vertical lift (8 joints: the lift, then the 7 revolute joints)
    on a 60 kg differential-drive base: a realistic spatial mobile manipulator."""
    base = load_robot("wmm2")
    lift = Link(
        name="lift",
        kind="prismatic",
        origin_R=np.eye(3),
        origin_p=np.array([0.15, 0.0, 0.40]),
        axis=np.array([0.0, 0.0, 1.0]),
        mass=8.0,
        com=np.array([0.0, 0.0, 0.05]),
        inertia=_tensor(0.08, 0.0, 0.0, 0.08, 0.0, 0.04),
        q_min=0.0,
        q_max=0.5,
        tau_max=600.0,
        qd_max=0.3,
        bodies=(Body(np.zeros(3), np.array([0.0, 0.0, 0.1]), 0.1),),
    )
    arm = [
        Link(
            name=f"panda_joint{k + 1}",
            kind="revolute",
            origin_R=rpy_matrix(rpy),
            origin_p=np.array(xyz, dtype=float),
            axis=np.array([0.0, 0.0, 1.0]),
            mass=m,
            com=np.array(com),
            inertia=_tensor(*inertia),
            q_min=lim[0],
            q_max=lim[1],
            tau_max=tau,
            qd_max=2.6,
            bodies=(Body(np.zeros(3), np.array(com) * 2, 0.06),),
            link_name=f"panda_link{k + 1}",
        )
        for k, (xyz, rpy, m, com, inertia, lim, tau) in enumerate(_PANDA)
    ]
    return dataclasses.replace(
        base,
        name="panda-lift",
        platform_mass=60.0,
        platform_inertia=_tensor(2.0, 0.0, 0.1, 2.5, 0.0, 3.5),
        links=(lift, *arm),
        ee_offset=np.array([0.0, 0.0, 0.107]),
        ee_rotation=rpy_matrix((0.0, 0.0, -np.pi / 4)),
    )
