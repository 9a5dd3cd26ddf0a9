"""Operator feedback trajectories (feedback_trajectories): nudges toward a preferred side of an obstacle."""
import numpy as np
import pytest

from manip_learning_ros.adaptation import path_quality
from manip_learning_ros.adaptation.feedback_trajectories import nudge, resample
from manip_learning_ros.robot.kinematics import BaxterArm
from manip_learning_ros.paths import share_path
from manip_learning_ros.adaptation.promp import ProMP
from manip_learning_ros.adaptation.transfer_demonstrations import load_demos, obstacle_situation

MARGIN = 0.04


@pytest.fixture(scope='module')
def situation():
    arm = BaxterArm()
    promp = ProMP().fit(load_demos(share_path('data', 'transfer_demos', 'train.json')))
    _, _, y_D, _, centre = obstacle_situation(np.random.default_rng(3), promp, arm, 0.1, depth=(0.2, 0.3))
    return arm, y_D, np.r_[centre, 0.1]


def elevation_at_passage(P, P_ref, obstacle):
    t = int(np.argmin(np.linalg.norm(P_ref - obstacle[:3], axis=1)))
    u = P[t] - obstacle[:3]
    return np.degrees(np.arctan2(u[2], np.linalg.norm(u[:2])))


@pytest.mark.parametrize('prefer', ['around', 'above'])
def test_nudge_clears_the_obstacle_on_the_preferred_side(situation, prefer):
    arm, y_D, obstacle = situation
    P_D = arm.fk_positions(y_D)
    assert np.min(np.linalg.norm(P_D - obstacle[:3], axis=1)) < obstacle[3]    # the imitation cuts it
    y_bar = nudge(arm, y_D, obstacle[None], prefer, margin=MARGIN)
    P = arm.fk_positions(y_bar)
    assert np.allclose(y_bar[[0, -1]], y_D[[0, -1]])
    assert np.min(np.linalg.norm(P - obstacle[:3], axis=1)) > obstacle[3]
    elevation = elevation_at_passage(P, P_D, obstacle)
    assert elevation >= 45.0 if prefer == 'above' else elevation < 45.0
    assert np.max(np.abs(np.diff(y_bar, axis=0))) < 0.1                         # smooth in joint space


def test_above_passes_over_the_centre_also_when_y_went_around(situation):
    """A trajectory that went around gets a feedback straight over the obstacle, not its detour lifted."""
    arm, y_D, obstacle = situation
    t = int(np.argmin(np.linalg.norm(arm.fk_positions(y_D) - obstacle[:3], axis=1)))
    y = nudge(arm, y_D, obstacle[None], 'around', margin=MARGIN)      # the robot went around
    assert np.linalg.norm(arm.fk_positions(y)[t, :2] - obstacle[:2]) > obstacle[3]
    P_bar = arm.fk_positions(nudge(arm, y, obstacle[None], 'above', margin=MARGIN))
    assert np.min(np.linalg.norm(P_bar - obstacle[:3], axis=1)) >= obstacle[3] + MARGIN - 5e-3
    assert np.linalg.norm(P_bar[t, :2] - obstacle[:2]) < 0.3 * obstacle[3]    # over the centre
    assert P_bar[t, 2] > obstacle[2] + obstacle[3]
    went = arm.fk_positions(y)[t, :2] - obstacle[:2]
    went /= np.linalg.norm(went)   # the side y went around
    assert np.min((P_bar[:, :2] - obstacle[:2]) @ went) > -0.01   # back over the centre, not 2 cm beyond it


def test_above_is_the_shortest_way_over_a_tall_obstacle(situation):
    """Over an obstacle far above the imitation, 'above' climbs from the start straight to where it clears
    the obstacle and from there to the goal (the taut string of path_quality.taut_heights), never below y."""
    arm, y_D, obstacle = situation
    P_D = arm.fk_positions(y_D)
    tall = obstacle + [0.0, 0.0, 0.06, 0.0]
    P = arm.fk_positions(nudge(arm, y_D, tall[None], 'above', margin=MARGIN))
    need = np.array([max(0.0, tall[2] + np.sqrt(max((tall[3] + MARGIN) ** 2 - np.sum((p[:2] - tall[:2]) ** 2), 0.0))
                         - p[2]) if np.linalg.norm(p[:2] - tall[:2]) < tall[3] + MARGIN else 0.0 for p in P_D])
    assert path_quality.length_ratio(P, P_D) <= 1.02 * path_quality.taut_length_ratio(P_D, need)
    assert np.min(P[:, 2] - P_D[:, 2]) > -2e-3 and np.min(np.linalg.norm(P - tall[:3], axis=1)) > tall[3]


def test_nudge_rejects_bad_requests(situation):
    arm, y_D, obstacle = situation
    with pytest.raises(ValueError, match='preference'):
        nudge(arm, y_D, obstacle[None], 'below')
    with pytest.raises(ValueError, match='no obstacle'):
        nudge(arm, y_D, np.zeros((0, 4)), 'above')
    with pytest.raises(ValueError, match='finite'):
        nudge(arm, y_D, np.array([[np.nan, 0, 0, 0.1]]), 'above')


def test_resample_checks_recordings():
    times = np.linspace(0.0, 2.0, 50)
    q = np.outer(times, np.ones(7))
    out = resample(times, q, 200)
    assert out.shape == (201, 7) and np.allclose(out[-1], 2.0)
    with pytest.raises(ValueError):
        resample(times[::-1], q, 200)
    with pytest.raises(ValueError):
        resample(times, q[:10], 200)


def test_above_lifts_a_path_that_crossed_the_obstacle_in_one_step(situation):
    """A path that jumps across the obstacle between two steps has no waypoint over it to lift: the nudge
    first spreads the jump over its neighbours (smooth_timing), so the correction passes over it."""
    arm, y_D, obstacle = situation
    t = int(np.argmin(np.linalg.norm(arm.fk_positions(y_D) - obstacle[:3], axis=1)))
    y = y_D[np.r_[np.arange(t - 30), np.arange(t + 30, len(y_D)), np.full(60, len(y_D) - 1)]]
    P = arm.fk_positions(y)
    assert np.max(np.linalg.norm(np.diff(P, axis=0), axis=1)) > 0.15    # the jump
    assert path_quality.passage_side(P, obstacle) == 'around'          # no waypoint over it
    P_bar = arm.fk_positions(nudge(arm, y, obstacle[None], 'above', margin=MARGIN))
    assert path_quality.passage_side(P_bar, obstacle) == 'above'
    assert np.max(np.linalg.norm(np.diff(P_bar, axis=0), axis=1)) < 0.05
    assert np.min(np.linalg.norm(P_bar - obstacle[:3], axis=1)) > obstacle[3]
