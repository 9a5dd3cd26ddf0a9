"""The robot: a PyBullet Baxter behind the Baxter SDK's joint interface, its scenes and kinematics.

``BaxterSimulation`` stands in for the real robot (joint commands, trajectories, grippers, contacts, perceived
task context); it composes ``joint_interface`` (names, JointCommand modes, error codes, input checks),
``joint_control`` (arm motors, gravity compensation), ``trajectories``, ``grasping`` and ``contacts``.
``BaxterArm`` gives FK/IK (pinocchio) and a symbolic FK (casadi), ``arm_motion`` turns a
generated hand path into a joint trajectory (thesis Sec. 2.4.3).

Public API::

    from manip_learning_ros.robot import BaxterSimulation, BaxterArm, Scene, cartesian_to_joint_path
"""
from manip_learning_ros.robot.arm_motion import PathNotExecutable, cartesian_to_joint_path, gap_to_gripper_percent
from manip_learning_ros.robot.baxter_simulation import BaxterSimulation
from manip_learning_ros.robot.contacts import ContactEvent
from manip_learning_ros.robot.joint_interface import TrajectoryRejected
from manip_learning_ros.robot.kinematics import BaxterArm, IKResult
from manip_learning_ros.robot.scenes import Scene, load_scene_spec, scene_names

__all__ = ['PathNotExecutable', 'cartesian_to_joint_path', 'gap_to_gripper_percent', 'BaxterSimulation',
           'ContactEvent', 'TrajectoryRejected', 'BaxterArm', 'IKResult', 'Scene', 'load_scene_spec',
           'scene_names']
