"""Chapter 2: learning hand movements from markerless demonstrations.

Ingest of hand-tracker sessions (Sec. 2.3.1), DMPs (Sec. 2.3.2), automatic segmentation (Sec. 2.3.3,
Algorithm 1), the learned skill model and its generation for new object locations (Sec. 2.3.4), action
grammar induction (Sec. 2.4.4) and synthetic FORTH-like sessions for tests (Sec. 2.4).

Public API::

    from manip_learning_ros.demonstration import DMP, learn_skill, generate, read_session, process_session
"""
from manip_learning_ros.demonstration.dmp import DMP
from manip_learning_ros.demonstration.grammar_induction import Grammar, induce_grammar, label_primitives
from manip_learning_ros.demonstration.hand_skill import GeneratedMotion, HandSkill, SkillLibrary, generate, learn_skill
from manip_learning_ros.demonstration.segmentation import SegmentationResult, segment_demonstration
from manip_learning_ros.demonstration.synthetic_demonstrations import DemonstratorStyle, generate_session
from manip_learning_ros.demonstration.tracker_processing import (BodyFrame, Demonstration, Extrinsics, IngestRejection,
                                                                 ProcessingParams, TrackerSession, process_session)
from manip_learning_ros.demonstration.tracker_sessions import (load_demonstrations, read_session, read_setup_yaml,
                                                               write_session)

__all__ = ['DMP', 'Grammar', 'induce_grammar', 'label_primitives', 'GeneratedMotion', 'HandSkill', 'SkillLibrary',
           'generate', 'learn_skill', 'SegmentationResult', 'segment_demonstration', 'DemonstratorStyle',
           'generate_session', 'BodyFrame', 'Demonstration', 'Extrinsics', 'IngestRejection', 'ProcessingParams',
           'TrackerSession', 'process_session', 'load_demonstrations', 'read_session', 'read_setup_yaml',
           'write_session']
