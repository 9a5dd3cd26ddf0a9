"""passages.committed_weights: the chosen side's weights while the MPC adapts on its guide (thesis Sec. 3.4.2.2)."""
import numpy as np

from manip_learning_ros.adaptation.passages import committed_weights
from manip_learning_ros.adaptation.reward_features import WeightLayout


def test_the_guide_leads_on_the_chosen_side():
    lay = WeightLayout()
    w = lay.initial()
    w[lay.O[1]] = [0.0, 5.0, -30.0, 60.0]                       # obstacle 1: clear, above, beside, side
    above = committed_weights(w, lay, 'above', 1)
    assert list(above[lay.O[1]]) == [0.0, 0.0, 0.0, 0.0]   # over it the guide leads: no side, no pull to its axis
    around = committed_weights(w, lay, 'around right', 1)
    assert list(around[lay.O[1]]) == [0.0, 5.0, 0.0, 0.0]    # around it the guide leads: no push out beside it
    w[lay.O[1].start + 2] = 3.0
    assert committed_weights(w, lay, 'above', 1)[lay.O[1].start + 2] == 3.0    # a positive w_beside stays
    assert np.array_equal(committed_weights(w, lay, None, 1), w)
    assert np.array_equal(np.delete(above, lay.O[1]), np.delete(w, lay.O[1]))   # nothing else changes
