"""Start the whole manip_learning_ros graph from config/graph.yaml.

    ros2 launch manip_learning_ros pipeline.launch.py            # with the PyBullet Baxter
    ros2 launch manip_learning_ros pipeline.launch.py use_sim:=false   # against the real robot
    ros2 launch manip_learning_ros pipeline.launch.py scene:=microwave  # the simulator's scene (chapter 4)
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from manip_learning_ros.ros.graph import load_graph


def generate_launch_description():
    use_sim = LaunchConfiguration('use_sim')
    actions = [DeclareLaunchArgument('use_sim', default_value='true',
                                     description='start the PyBullet Baxter instead of using the real robot'),
               DeclareLaunchArgument('scene', default_value='table_bowl',
                                     description='scene of the PyBullet Baxter (config/scenes/: table_bowl for '
                                     'chapters 2-3, microwave for chapter 4, empty)')]
    for spec in load_graph():
        scene = [{'scene': LaunchConfiguration('scene')}] if spec.simulation else []
        actions.append(Node(package='manip_learning_ros', executable=spec.executable, name=spec.name,
                            parameters=spec.parameter_files + scene, output='screen', emulate_tty=True,
                            condition=IfCondition(use_sim) if spec.simulation else None))
    return LaunchDescription(actions)
