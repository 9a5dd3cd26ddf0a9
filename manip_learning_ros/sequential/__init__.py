"""Chapter 4: sequential tasks learned by practice and planned on a spatiotemporal roadmap.

Task models and their primitives (Sec. 4.3.1, 4.4), episodes in the simulator, subgoal learning by practice
(Sec. 4.3.2-4.3.3, Algorithm 3), PRM* primitive planning and the spatiotemporal roadmap with re-planning
(Sec. 4.3.4, Algorithm 4).

Public API::

    from manip_learning_ros.sequential import load_task, EpisodeRunner, SubgoalPolicy, SpatiotemporalRoadmap
"""
from manip_learning_ros.sequential.primitive_planning import PrimitivePlanner, SceneCollisionChecker
from manip_learning_ros.sequential.sequential_tasks import EpisodeResult, EpisodeRunner, TaskModel, load_task, training_states
from manip_learning_ros.sequential.spatiotemporal_roadmap import SpatiotemporalRoadmap, run_closed_loop
from manip_learning_ros.sequential.subgoal_learning import SubgoalPolicy, learn_policy, learn_state

__all__ = ['PrimitivePlanner', 'SceneCollisionChecker', 'EpisodeResult', 'EpisodeRunner', 'TaskModel', 'load_task',
           'training_states', 'SpatiotemporalRoadmap', 'run_closed_loop', 'SubgoalPolicy', 'learn_policy',
           'learn_state']
