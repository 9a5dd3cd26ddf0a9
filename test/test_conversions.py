"""Message conversions that need no running graph."""
import numpy as np

from manip_learning_ros.ros import conversions as cv


def test_durations_round_to_the_nanosecond_and_stay_increasing():
    d = cv.sec_to_duration(23.9999999997)                  # a k / 30 s sum just below a whole second
    assert (d.sec, d.nanosec) == (24, 0)
    assert (cv.sec_to_duration(1.5).sec, cv.sec_to_duration(1.5).nanosec) == (1, 500_000_000)
    times = 2.0 + np.arange(700) / 30.0
    traj = cv.arrays_to_joint_trajectory(['j'], times, np.zeros((700, 1)))
    stamps = [cv.duration_to_sec(p.time_from_start) for p in traj.points]
    assert np.all(np.diff(stamps) > 0) and np.allclose(stamps, times, atol=1e-9)
