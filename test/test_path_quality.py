"""Whole-path measures of an adapted movement (adaptation/path_quality)."""
import numpy as np
import pytest

from manip_learning_ros.adaptation import path_quality as pq


def line(n=101):
    s = np.linspace(0.0, 1.0, n)
    return np.stack([s * 0.5, np.zeros(n), np.zeros(n)], axis=1)


def test_the_imitation_itself_is_perfect():
    P = line()
    s = pq.summary(P, P, np.array([[0.25, 0.0, 0.0, 0.05]]))
    assert s['length_ratio'] == pytest.approx(1.0)
    assert s['backtracks'] == 0 and s['max_deviation_m'] < 1e-12 and s['goal_error_m'] == 0.0


def test_a_loop_is_a_backtrack_and_lengthens_the_path():
    P_D = line()
    s = np.linspace(0.0, 1.0, 101)
    loop = 0.05 * np.exp(-((s - 0.5) / 0.1) ** 2)
    P = np.stack([s * 0.5 - 0.06 * np.sin(np.pi * (s - 0.4) / 0.2) * (np.abs(s - 0.5) < 0.1), loop, 0 * s], 1)
    assert pq.backtracks(P, P_D) == 1
    assert pq.length_ratio(P, P_D) > 1.1
    assert pq.progress(P_D, P_D) == pytest.approx(np.linspace(0.0, 0.5, 101))


def test_deviation_far_from_the_obstacle_is_excess():
    P_D = line()
    s = np.linspace(0.0, 1.0, 101)
    bump = np.stack([0 * s, 0.1 * np.exp(-((s - 0.5) / 0.05) ** 2), 0 * s], 1)
    near = np.array([[0.25, 0.0, 0.0, 0.05]])
    far = np.array([[0.25, 0.3, 0.0, 0.05]])
    assert pq.excess_deviation(P_D + bump, P_D, near) < 0.01     # detour only at the obstacle
    assert pq.excess_deviation(P_D + bump, P_D, far) == pytest.approx(0.1, abs=1e-3)


def test_deviation_where_the_imitation_is_free():
    P_D = line()
    s = np.linspace(0.0, 1.0, 101)
    bump = np.stack([0 * s, 0.1 * np.exp(-((s - 0.5) / 0.05) ** 2), 0 * s], 1)
    middle = np.abs(s - 0.5) <= 0.15    # where the imitation's arm would touch the object
    assert pq.deviation_where_free(P_D + bump, P_D, ~middle) < 0.002
    assert pq.deviation_where_free(P_D + bump, P_D, np.ones(101, bool)) == pytest.approx(0.1, abs=1e-3)
    assert pq.deviation_where_free(P_D + bump, P_D, np.zeros(101, bool)) == 0.0
    with pytest.raises(ValueError):
        pq.deviation_where_free(P_D, P_D, middle[:-1])


def test_side_is_judged_over_the_whole_passage():
    obstacle = np.array([0.25, 0.0, 0.0, 0.05])
    s = np.linspace(0.0, 1.0, 101)
    over = line() + np.stack([0 * s, 0 * s, 0.08 * np.sin(np.pi * s)], 1)
    beside = line() + np.stack([0 * s, 0.08 * np.sin(np.pi * s), 0 * s], 1)
    assert pq.passage_side(over, obstacle) == 'above'
    assert pq.passage_side(beside, obstacle) == 'around'
    dip = over.copy()
    dip[52, 2] = -0.01                                           # one step of the passage below the centre
    assert pq.passage_side(dip, obstacle) == 'through'
    assert pq.passage_side(line(), obstacle) == 'through'


def test_side_of_an_object_of_several_spheres():
    """A stack (a bottle): over it only if higher than every sphere's centre over its footprint."""
    stack = np.array([[0.25, 0.0, 0.0, 0.04], [0.25, 0.0, 0.06, 0.04], [0.25, 0.0, 0.12, 0.04]])
    s = np.linspace(0.0, 1.0, 101)
    high = line() + np.stack([0 * s, 0 * s, 0.2 * np.sin(np.pi * s)], 1)
    middle = line() + np.stack([0 * s, 0 * s, 0.1 * np.sin(np.pi * s)], 1)    # over the lower two only
    beside = line() + np.stack([0 * s, 0.1 * np.sin(np.pi * s), 0 * s], 1)
    assert pq.passage_side(high, stack) == 'above'
    assert pq.passage_side(middle, stack) == 'through'
    assert pq.passage_side(middle, stack[:2]) == 'above'
    assert pq.passage_side(beside, stack) == 'around'


def test_the_taut_string_over_lifted_points():
    """taut_heights / taut_length_ratio: over a 0.3 m lift on the middle fifth of a 1 m line, the shortest way is
    0.5 + 0.2 + 0.5 m (a straight climb from the start to the lift, across it, down to the goal); with a
    ceiling of 5 cm over the first 0.3 m it climbs only after it, steeper and longer."""
    s = np.linspace(0.0, 1.0, 101)
    P_D = np.stack([np.zeros(101), s, np.zeros(101)], axis=1)
    lift = np.where(np.abs(s - 0.5) <= 0.1 + 1e-9, 0.3, 0.0)
    z = pq.taut_heights(s, P_D[:, 2], lift)
    assert np.allclose(z, np.interp(s, [0.0, 0.4, 0.6, 1.0], [0.0, 0.3, 0.3, 0.0]), atol=1e-4)
    assert pq.taut_length_ratio(P_D, lift) == pytest.approx(1.2, abs=1e-4)
    assert pq.taut_length_ratio(P_D, np.zeros(101)) == pytest.approx(1.0)
    ceiling = np.where(s <= 0.3 + 1e-9, 0.05, np.inf)
    z = pq.taut_heights(s, P_D[:, 2], lift, ceiling)
    assert np.max(z[s <= 0.3]) <= 0.05 + 1e-9 and z[30] == pytest.approx(0.05, abs=1e-4)
    expected = np.hypot(0.3, 0.05) + np.hypot(0.1, 0.25) + 0.2 + 0.5
    assert pq.taut_length_ratio(P_D, lift, ceiling) == pytest.approx(expected, abs=1e-4)
