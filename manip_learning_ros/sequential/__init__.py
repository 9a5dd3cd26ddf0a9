"""Chapter 4: sequential tasks learned by practice and planned on a spatiotemporal roadmap.

Task models as data and the interface their implementations fill (task_model, Sec. 4.3.1), the microwave
(microwave, Sec. 4.4) and pick-and-place (pick_place, Sec. 4.3.3) implementations, episodes in the simulator
(episodes, eqs. 4.6-4.9), subgoal learning by practice (subgoal_learning, Sec. 4.3.2-4.3.3, Algorithm 3),
PRM* primitive planning and the spatiotemporal roadmap with re-planning (primitive_planning,
spatiotemporal_roadmap, Sec. 4.3.4, Algorithm 4).

Public API::

    from manip_learning_ros.sequential import load_task, EpisodeRunner, SubgoalPolicy, SpatiotemporalRoadmap
"""
from manip_learning_ros.sequential.episodes import EpisodeResult, EpisodeRunner
from manip_learning_ros.sequential.primitive_planning import PrimitivePlanner, SceneCollisionChecker
from manip_learning_ros.sequential.spatiotemporal_roadmap import SpatiotemporalRoadmap, run_closed_loop
from manip_learning_ros.sequential.subgoal_learning import SubgoalPolicy, learn_policy, learn_state
from manip_learning_ros.sequential.task_model import (PlanScene, PrimitiveOutcome, PrimitivePlanning,
                                                      TaskImplementation, TaskModel, load_task, random_states,
                                                      state_range, training_states)

__all__ = ['EpisodeResult', 'EpisodeRunner', 'PrimitivePlanner', 'SceneCollisionChecker', 'SpatiotemporalRoadmap',
           'run_closed_loop', 'SubgoalPolicy', 'learn_policy', 'learn_state', 'PlanScene', 'PrimitiveOutcome',
           'PrimitivePlanning', 'TaskImplementation', 'TaskModel', 'load_task', 'random_states', 'state_range',
           'training_states']
