"""Baxter kinematics: pinocchio FK vs pybullet, casadi FK vs pinocchio, IK round trips and failures."""
import casadi as ca
import numpy as np
import pybullet as pb
import pytest

from manip_learning_ros.robot.kinematics import LEFT_ARM_JOINTS, BaxterArm
from manip_learning_ros.paths import baxter_urdf_path


@pytest.fixture(scope='module')
def arm():
    return BaxterArm()


def test_joints_and_limits_come_from_the_urdf(arm):
    assert arm.joint_names == LEFT_ARM_JOINTS
    assert np.allclose(arm.lower[:2], [-1.70167993878, -2.147])
    assert np.allclose(arm.upper[3], 2.618)
    assert np.allclose(arm.velocity_limits, [1.5, 1.5, 1.5, 1.5, 4.0, 4.0, 4.0])


def test_pinocchio_fk_agrees_with_pybullet_on_100_configurations(arm):
    client = pb.connect(pb.DIRECT)
    try:
        robot = pb.loadURDF(baxter_urdf_path(), useFixedBase=True, physicsClientId=client)
        joints = {pb.getJointInfo(robot, i, physicsClientId=client)[1].decode(): i
                  for i in range(pb.getNumJoints(robot, physicsClientId=client))}
        links = {pb.getJointInfo(robot, i, physicsClientId=client)[12].decode(): i
                 for i in range(pb.getNumJoints(robot, physicsClientId=client))}
        gripper = links['left_gripper']
        rng = np.random.default_rng(0)
        worst = 0.0
        for _ in range(100):
            q = arm.random_configuration(rng, margin=0.0)
            for name, value in zip(arm.joint_names, q):
                pb.resetJointState(robot, joints[name], value, physicsClientId=client)
            state = pb.getLinkState(robot, gripper, computeForwardKinematics=True, physicsClientId=client)
            worst = max(worst, np.linalg.norm(np.array(state[4]) - arm.fk_position(q)))
        assert worst < 1e-6, worst
    finally:
        pb.disconnect(client)


def test_casadi_fk_agrees_with_pinocchio(arm):
    rng = np.random.default_rng(1)
    q_sym = ca.MX.sym('q', 7)
    f_mx = ca.Function('f', [q_sym], [arm.casadi_fk_position(q_sym)])
    for _ in range(50):
        q = arm.random_configuration(rng)
        assert np.allclose(np.array(f_mx(q)).ravel(), arm.fk_position(q), atol=1e-10)


def test_jacobian_matches_finite_differences(arm):
    q = arm.random_configuration(np.random.default_rng(2))
    J = arm.jacobian(q)[:3]
    eps = 1e-6
    numeric = np.column_stack([(arm.fk_position(q + eps * e) - arm.fk_position(q - eps * e)) / (2 * eps)
                               for e in np.eye(7)])
    assert np.allclose(J, numeric, atol=1e-6)


def test_ik_round_trips_on_random_reachable_poses(arm):
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = arm.random_configuration(rng, margin=0.2)
        p, R = arm.fk(q)
        result = arm.ik(p, R, rng=rng)
        assert result.success, result.reason
        p2, R2 = arm.fk(result.q)
        assert np.linalg.norm(p2 - p) < 1e-3
        assert np.allclose(R2, R, atol=1e-2)
        assert arm.within_limits(result.q)
        position_only = arm.ik(p, rng=rng)
        assert position_only.success and np.linalg.norm(arm.fk_position(position_only.q) - p) < 1e-3


def test_unreachable_poses_fail_cleanly(arm):
    far = arm.ik([2.5, 0.0, 0.0])
    assert not far.success and 'not reachable' in far.reason
    bad = arm.ik([np.nan, 0.0, 0.0])
    assert not bad.success and 'finite' in bad.reason
    with pytest.raises(ValueError, match='expected 7'):
        arm.fk([0.0] * 6)
    with pytest.raises(ValueError, match='NaN'):
        arm.fk([0.0] * 6 + [np.nan])
