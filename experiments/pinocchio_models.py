"""Pinocchio models of the robots, built generically from a :class:`RobotModel`.

The oracle shares nothing with ``wmm_gym.model.dynamics`` but the robot description:

- the platform is a planar root joint (x, y, theta) carrying the platform's inertia;
- the two wheels are revolute-Y joints, children of the platform, at (0, -+Lw, rw) in P;
- the arm is a chain of Pinocchio's revolute or prismatic joints about or along each link's
  axis (Pinocchio's aligned joints for a coordinate axis, its unaligned ones otherwise), each
  placed at the link's joint origin (origin_R, origin_p) in its parent's frame, and carrying
  the link's inertia (mass, centre of mass, full tensor) in the link frame.

Pinocchio's planar joint velocity is (v_x, v_y, omega) in the platform's own axes, so with the
rolling constraints v_x = v, v_y = 0, omega = thetadot, and the map S from the independent speeds
nu = (phidot_R, phidot_L, qadot) to Pinocchio's velocity vector is constant. Since the constraint
forces do no work on the speeds nu, the actuator torques are ``S^T rnea(q, S nu, S nudot)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from wmm_gym.model.robot import RobotModel

GRAVITY = 9.81


def _rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass
class PinRobot:
    """A Pinocchio model of a robot plus the index bookkeeping of its joints."""

    robot: RobotModel
    model: pin.Model
    data: pin.Data
    base: int  # joint id of the planar root
    wheels: tuple[int, int]  # joint ids (right, left)
    arm: tuple[int, ...]  # joint ids of the arm joints, in order
    S: np.ndarray  # (nv, 2 + na): d v_pin / d nu

    # -- configuration and velocity vectors ---------------------------------------------------
    def q_pin(self, q: np.ndarray, wheel_angles=(0.0, 0.0)) -> np.ndarray:
        """Pinocchio configuration of Omega = (x, y, theta, qa...) (wheel angles are free)."""
        m = self.model
        out = pin.neutral(m)
        iq = m.joints[self.base].idx_q
        out[iq : iq + 4] = [q[0], q[1], np.cos(q[2]), np.sin(q[2])]
        for jid, ang in zip(self.wheels, wheel_angles, strict=True):
            out[m.joints[jid].idx_q] = ang
        for k, jid in enumerate(self.arm):
            out[m.joints[jid].idx_q] = q[3 + k]
        return out

    def nu_of(self, v: float, thd: float, qad: np.ndarray) -> np.ndarray:
        """Independent speeds nu = (phidot_R, phidot_L, qadot) from (v, thetadot, qadot)."""
        rw, lw = self.robot.wheel_radius, self.robot.half_track
        return np.concatenate([[(v + lw * thd) / rw, (v - lw * thd) / rw], qad])

    # -- oracles ------------------------------------------------------------------------------
    def tau(self, q: np.ndarray, nu: np.ndarray, nud: np.ndarray, wheel_angles=(0.0, 0.0)):
        """Actuator torques (2 + na,): S^T (M a + c + g) at the pinocchio state of (q, nu, nud)."""
        qp = self.q_pin(q, wheel_angles)
        tau_pin = pin.rnea(self.model, self.data, qp, self.S @ nu, self.S @ nud)
        return self.S.T @ tau_pin

    def force_moment(self, q, nu, nud, wheel_angles=(0.0, 0.0)):
        """Total force F and moment N about the MSP, both (3,) in P's axes, from the centroidal
        momentum rate: F = dh_lin + m g e_z, M_O = c x F + dh_ang (dh_ang about the CoM)."""
        m, d = self.model, self.data
        qp = self.q_pin(q, wheel_angles)
        dhg = pin.computeCentroidalMomentumTimeVariation(m, d, qp, self.S @ nu, self.S @ nud)
        com = pin.centerOfMass(m, d, qp)
        mass = pin.computeTotalMass(m)
        F = np.asarray(dhg.linear) + [0.0, 0.0, mass * GRAVITY]
        M_O = np.cross(com, F) + np.asarray(dhg.angular)
        R = _rot_z(q[2])
        msp = np.array([q[0], q[1], 0.0]) + R @ np.array([*self.robot.msp, 0.0])
        N = M_O - np.cross(msp, F)
        return R.T @ F, R.T @ N

    def arm_placements(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World rotations (na, 3, 3) and origins (na, 3) of the arm's link frames."""
        pin.forwardKinematics(self.model, self.data, self.q_pin(q))
        Rs = np.array([self.data.oMi[j].rotation for j in self.arm])
        ps = np.array([self.data.oMi[j].translation for j in self.arm])
        return Rs, ps

    def ee_placement(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World rotation (3, 3) and position (3,) of the end-effector frame."""
        pin.forwardKinematics(self.model, self.data, self.q_pin(q))
        last = self.data.oMi[self.arm[-1] if self.arm else self.base]
        ee = last * pin.SE3(np.array(self.robot.ee_rotation), np.array(self.robot.ee_offset))
        return np.array(ee.rotation), np.array(ee.translation)

    def com(self, q: np.ndarray) -> np.ndarray:
        return np.asarray(pin.centerOfMass(self.model, self.data, self.q_pin(q)))


def _joint_model(lk):
    """Pinocchio's joint model of a link's joint: aligned for +-e_x, e_y, e_z (the axis sign
    of an aligned joint folded into an unaligned one), unaligned otherwise."""
    revolute = lk.kind == "revolute"
    for k, name in enumerate("XYZ"):
        if np.array_equal(lk.axis, np.eye(3)[k]):
            return getattr(pin, f"JointModel{'R' if revolute else 'P'}{name}")()
    axis = np.array(lk.axis, dtype=float)
    if revolute:
        return pin.JointModelRevoluteUnaligned(axis)
    return pin.JointModelPrismaticUnaligned(axis)


def build(robot: RobotModel) -> PinRobot:
    """The Pinocchio model of ``robot`` (generic: any platform, wheels and arm of revolute and
    prismatic joints)."""
    model = pin.Model()
    model.gravity = pin.Motion(np.array([0.0, 0.0, -GRAVITY, 0.0, 0.0, 0.0]))
    base = model.addJoint(0, pin.JointModelPlanar(), pin.SE3.Identity(), "platform")
    model.appendBodyToJoint(
        base,
        pin.Inertia(
            robot.platform_mass, np.array(robot.platform_com), np.array(robot.platform_inertia)
        ),
        pin.SE3.Identity(),
    )
    rw, lw = robot.wheel_radius, robot.half_track
    wheel_inertia = np.diag(
        [robot.wheel_diameter_inertia, robot.wheel_spin_inertia, robot.wheel_diameter_inertia]
    )
    wheels = []
    for name, y in (("wheel_R", -lw), ("wheel_L", lw)):
        jid = model.addJoint(
            base, pin.JointModelRY(), pin.SE3(np.eye(3), np.array([0.0, y, rw])), name
        )
        model.appendBodyToJoint(
            jid, pin.Inertia(robot.wheel_mass, np.zeros(3), wheel_inertia), pin.SE3.Identity()
        )
        wheels.append(jid)
    arm, parent = [], base
    for lk in robot.links:
        placement = pin.SE3(np.array(lk.origin_R), np.array(lk.origin_p))
        jid = model.addJoint(parent, _joint_model(lk), placement, lk.name)
        model.appendBodyToJoint(
            jid, pin.Inertia(lk.mass, np.array(lk.com), np.array(lk.inertia)), pin.SE3.Identity()
        )
        arm.append(jid)
        parent = jid

    # S = d v_pin / d nu: v_x = rw (phR + phL) / 2, v_y = 0, omega = rw (phR - phL) / (2 Lw)
    S = np.zeros((model.nv, robot.ntau))
    iv = model.joints[base].idx_v
    S[iv + 0, :2] = [rw / 2, rw / 2]
    S[iv + 2, :2] = [rw / (2 * lw), -rw / (2 * lw)]
    for col, jid in enumerate([*wheels, *arm]):
        S[model.joints[jid].idx_v, col] = 1.0
    return PinRobot(robot, model, model.createData(), base, tuple(wheels), tuple(arm), S)


def random_states(robot: RobotModel, rng: np.random.Generator, shape: tuple[int, ...]):
    """Random instants of motions obeying the nonholonomic constraints.

    Returns q, q_xi, q_xixi of shape ``shape + (3 + na,)`` (the profile's derivatives at T = 1),
    and the ground truth (v, vdot, thetadot, thetaddot) each of shape ``shape``. The platform's
    heading is the tangent direction: x' = v cos(theta), y' = v sin(theta), so
    x'' = vdot cos - v thetadot sin, y'' = vdot sin + v thetadot cos.
    """
    na = robot.na
    th = rng.uniform(-np.pi, np.pi, shape)
    v, vd = rng.normal(0.0, 1.0, shape), rng.normal(0.0, 2.0, shape)
    thd, thdd = rng.normal(0.0, 1.0, shape), rng.normal(0.0, 2.0, shape)
    qa = rng.uniform(robot.qa_min, robot.qa_max, shape + (na,))
    qad, qadd = rng.normal(0.0, 1.0, shape + (na,)), rng.normal(0.0, 2.0, shape + (na,))
    c, s = np.cos(th), np.sin(th)
    xy = rng.uniform(0.0, 8.0, shape + (2,))
    q = np.concatenate([xy, th[..., None], qa], -1)
    q_xi = np.concatenate([np.stack([v * c, v * s, thd], -1), qad], -1)
    q_xixi = np.concatenate(
        [np.stack([vd * c - v * thd * s, vd * s + v * thd * c, thdd], -1), qadd], -1
    )
    return q, q_xi, q_xixi, (v, vd, thd, thdd)
