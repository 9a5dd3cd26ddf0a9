"""ament_python package manip_learning_ros (see README.md)."""
import glob
import os

from setuptools import find_packages, setup

PACKAGE = 'manip_learning_ros'

# Executables (ros2 run manip_learning_ros <name>): one per node, and the operator tool.
NODES = {
    'baxter_sim': 'manip_learning_ros.nodes.baxter_sim_node:main',
    'hand_tracker_ingest': 'manip_learning_ros.nodes.hand_tracker_ingest_node:main',
    'segmenter_dmp_learner': 'manip_learning_ros.nodes.segmenter_dmp_learner_node:main',
    'promp_imitator': 'manip_learning_ros.nodes.promp_imitator_node:main',
    'mpc_adapter': 'manip_learning_ros.nodes.mpc_adapter_node:main',
    'coactive_feedback': 'manip_learning_ros.nodes.coactive_feedback_node:main',
    'subgoal_learner': 'manip_learning_ros.nodes.subgoal_learner_node:main',
    'sequential_planner': 'manip_learning_ros.nodes.sequential_planner_node:main',
    'feedback_tool': 'manip_learning_ros.nodes.feedback_tool:main',
}


def tree(folder):
    """data_files entries that install every file under folder to share/<package>/folder."""
    entries = {}
    for path in glob.glob(os.path.join(folder, '**', '*'), recursive=True):
        if os.path.isfile(path):
            entries.setdefault(os.path.join('share', PACKAGE, os.path.dirname(path)), []).append(path)
    return sorted(entries.items())


setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
    ] + tree('launch') + tree('config') + tree('models') + tree('data'),
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='manip_learning_ros maintainers',
    maintainer_email='maintainers@manip-learning-ros.org',
    description='Baxter skill learning from demonstrations and practice as a ROS 2 node graph.',
    license='Apache-2.0',
    entry_points={'console_scripts': [f'{name} = {target}' for name, target in NODES.items()]},
)
