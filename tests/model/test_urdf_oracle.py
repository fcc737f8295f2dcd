"""Every shipped URDF robot against Pinocchio's own parse of the same file.

Pinocchio builds the model from the URDF (``buildModelFromUrdf``, urdfdom's parser: fixed
joints merged by Pinocchio, its own frames and inertias) on a free-flyer root. The project's
conventions map onto it: the platform frame P is found from Pinocchio's wheel joint placements
(origin on the floor below the axle's midpoint, y towards the left wheel); the free flyer's
velocity is P's planar motion (v, thetadot) seen in the root link's frame, constant in the
speeds nu = (phidot_R, phidot_L, qadot), so with S = d v_pin / d nu the actuator torques are
S^T rnea(q, S nu, S nudot) (the constraint forces do no work on nu). Torques, ZMP and the
end-effector pose must agree to 1e-9 relative over random states.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from experiments.pinocchio_models import random_states
from wmm_gym.model import dynamics as dyn
from wmm_gym.model import load_robot
from wmm_gym.model.kinematics import rot_z, world_frames
from wmm_gym.model.robot import ROBOTS_DIR

GRAVITY = 9.81
RTOL = 1e-9
URDF_ROBOTS = sorted(p.stem for p in ROBOTS_DIR.glob("*.toml") if "urdf" in p.read_text())


def close(actual, expected):
    expected = np.asarray(expected, dtype=float)
    scale = max(float(np.abs(expected).max()), 1e-300)
    np.testing.assert_allclose(actual, expected, rtol=RTOL, atol=RTOL * scale)


class UrdfOracle:
    """Pinocchio's model of a URDF robot, in the project's coordinates."""

    def __init__(self, robot, ee_link: str, wheels: tuple[str, str], locked=None):
        self.robot = robot
        self.locked = locked or {}  # joint name -> value (rad, m) held
        self.model = pin.buildModelFromUrdf(robot.source, pin.JointModelFreeFlyer())
        self.model.gravity = pin.Motion(np.array([0.0, 0.0, -GRAVITY, 0.0, 0.0, 0.0]))
        self.data = self.model.createData()
        m = self.model
        self.wheels = [m.getJointId(w) for w in wheels]
        self.arm = [m.getJointId(n) for n in robot.joint_names]
        self.ee = m.getFrameId(ee_link)
        # P in the root link's frame, from the wheel joints at the neutral configuration
        pin.computeJointJacobians(m, self.data, pin.neutral(m))
        c = [self.data.oMi[j].translation.copy() for j in self.wheels]
        axes = [  # the wheel joints' axes: their Jacobian columns' angular parts
            pin.getJointJacobian(m, self.data, j, pin.ReferenceFrame.WORLD)[3:, m.joints[j].idx_v]
            for j in self.wheels
        ]
        y = (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
        z = np.array([0.0, 0.0, 1.0])
        origin = (c[0] + c[1]) / 2 - robot.wheel_radius * z
        self.root_P = pin.SE3(np.column_stack([np.cross(y, z), y, z]), origin)
        self.P_root = self.root_P.inverse()
        self.sign = [float(np.sign(a @ y)) for a in axes]
        rw, lw = robot.wheel_radius, robot.half_track
        S = np.zeros((m.nv, robot.ntau))
        for col, (v, w) in enumerate(((rw / 2, rw / (2 * lw)), (rw / 2, -rw / (2 * lw)))):
            twist_P = pin.Motion(np.array([v, 0.0, 0.0]), np.array([0.0, 0.0, w]))
            S[:6, col] = self.root_P.act(twist_P).vector  # the same body twist in the root frame
            S[m.joints[self.wheels[col]].idx_v, col] = self.sign[col]
        for k, jid in enumerate(self.arm):
            S[m.joints[jid].idx_v, 2 + k] = 1.0
        self.S = S

    def q_pin(self, q):
        W_P = pin.SE3(rot_z(q[2]), np.array([q[0], q[1], 0.0]))
        root = W_P * self.P_root
        out = pin.neutral(self.model)
        out[:7] = pin.SE3ToXYZQUAT(root)
        for k, jid in enumerate(self.arm):
            out[self.model.joints[jid].idx_q] = q[3 + k]
        for name, value in self.locked.items():
            out[self.model.joints[self.model.getJointId(name)].idx_q] = value
        return out

    def tau(self, q, nu, nud):
        t = pin.rnea(self.model, self.data, self.q_pin(q), self.S @ nu, self.S @ nud)
        return self.S.T @ t

    def zmp(self, q, nu, nud):
        m, d = self.model, self.data
        qp = self.q_pin(q)
        dhg = pin.computeCentroidalMomentumTimeVariation(m, d, qp, self.S @ nu, self.S @ nud)
        com = pin.centerOfMass(m, d, qp)
        F = np.asarray(dhg.linear) + [0.0, 0.0, pin.computeTotalMass(m) * GRAVITY]
        M_O = np.cross(com, F) + np.asarray(dhg.angular)
        R = rot_z(q[2])
        msp = np.array([q[0], q[1], 0.0]) + R @ np.array([*self.robot.msp, 0.0])
        N = R.T @ (M_O - np.cross(msp, F))
        F = R.T @ F
        return np.array([-N[1] / F[2], N[0] / F[2]])

    def ee_pose(self, q):
        pin.framesForwardKinematics(self.model, self.data, self.q_pin(q))
        M = self.data.oMf[self.ee]
        return M.rotation.copy(), M.translation.copy()


@pytest.fixture(scope="module", params=URDF_ROBOTS)
def case(request):
    import tomllib

    path = ROBOTS_DIR / f"{request.param}.toml"
    table = tomllib.loads(path.read_text())
    robot = load_robot(request.param)
    return robot, UrdfOracle(robot, table["end_effector"], tuple(table["wheels"]))


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The test sample with a tilted prismatic joint, products of inertia, a root above the
    base and a head locked at 30 deg (urdfdom has no <capsule>: a cylinder here)."""
    from tests.model.urdf_samples import PARTS, TABLE, urdf_text, write
    from wmm_gym.model.urdf import load_urdf

    extra = """<link name="world"/><joint name="world_joint" type="fixed"><parent link="world"/>
      <child link="base_link"/><origin xyz="0.3 -0.2 0.08" rpy="0 0 0.7"/></joint>
    <link name="head"><inertial><origin xyz="0.05 0.01 0" rpy="0.1 0.2 0.3"/><mass value="0.5"/>
      <inertia ixx="0.002" ixy="0.0003" ixz="0" iyy="0.003" iyz="0" izz="0.004"/></inertial></link>
    <joint name="pan" type="revolute"><parent link="base_link"/><child link="head"/>
      <origin xyz="-0.1 0.05 0.3" rpy="0.2 0 0"/><axis xyz="0.6 0 0.8"/>
      <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>"""
    arm = PARTS["arm"].replace("capsule", "cylinder")
    path = write(tmp_path_factory.mktemp("tiny"), urdf_text(arm=arm, extra=extra))
    robot = load_urdf(path, **TABLE, locked={"pan": 30.0})
    return robot, UrdfOracle(robot, "tool", tuple(TABLE["wheels"]), {"pan": np.deg2rad(30.0)})


@pytest.fixture(params=["shipped", "tiny"])
def any_case(request, case, tiny):
    return case if request.param == "shipped" else tiny


def test_masses_match(case):
    robot, oracle = case
    assert robot.total_mass == pytest.approx(pin.computeTotalMass(oracle.model), rel=1e-12)


def test_torques_zmp_and_end_effector_match_pinocchio(any_case):
    robot, oracle = any_case
    rng = np.random.default_rng(7)
    q, q_xi, q_xixi, (v, vd, thd, thdd) = random_states(robot, rng, (2, 5))
    co = dyn.coefficients(robot, q, q_xi, q_xixi)
    rw, lw = robot.wheel_radius, robot.half_track
    for T in (0.7, 3.0):
        tau, zmp = np.empty(q.shape[:-1] + (robot.ntau,)), np.empty(q.shape[:-1] + (2,))
        for idx in np.ndindex(*q.shape[:-1]):
            nu = np.r_[(v[idx] + lw * thd[idx]) / rw, (v[idx] - lw * thd[idx]) / rw,
                       q_xi[idx][3:]] / T
            nud = np.r_[(vd[idx] + lw * thdd[idx]) / rw, (vd[idx] - lw * thdd[idx]) / rw,
                        q_xixi[idx][3:]] / T**2
            tau[idx] = oracle.tau(q[idx], nu, nud)
            zmp[idx] = oracle.zmp(q[idx], nu, nud)
        close(co.tau(T), tau)
        close(co.zmp(T), zmp)
    R, p = world_frames(robot, q)
    for idx in np.ndindex(*q.shape[:-1]):
        R_ee, p_ee = oracle.ee_pose(q[idx])
        close(R[idx][-1] @ robot.ee_rotation, R_ee)
        close(p[idx][-1] + R[idx][-1] @ robot.ee_offset, p_ee)
