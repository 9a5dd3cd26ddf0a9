"""Which side of an obstacle an adapted movement passes, chosen on whole passages (thesis Sec. 3.4.2.2-3.4.3).

The MPC of Eq. 3.12 optimises a window of T_p = 11 steps of a T = 200 step movement: where the window
first meets an obstacle in the imitation's way, the side the path takes (over it, or around it on the left
or the right of the motion) is decided by the local shape of the sphere constraint there, not by the
reward f(y; w) of Eq. 3.21, which only the whole passage shows.  Measured (evidence_ch3, leaking bottle):
with w_O_beside raised to 55 by three "around" corrections, 9 of 10 new paths still went over the bowl;
the beside reward's gradient at the window's end points back along the motion (away from the obstacle's
centre), not across it.

So before the first step the adapter compares candidate passages on the whole movement, with the
weights in use: for the obstacle nearest to the imitation, the imitation nudged over it and around it on
either side (feedback_trajectories.nudge: the smallest smooth displacement of the gripper path that puts
it `margin` outside the obstacle, IK keeping the imitation's posture), each scored by f(y_c; w) = w^T
phi(y_c) (reward_features.trajectory_features, Eq. 3.21).  Candidates in which a body sphere of the arm
(kinematics.BODY_SPHERES) is inside an obstacle, or whose waypoints IK cannot reach, are left out.  The
best one is the passage the MPC then follows: started on it alone (mpc_adapter), the window slid off the
obstacle on whichever side the sphere's surface led it where the window first met it (measured: 2 of 3
knife paths with the initial weights went around when the best candidate went above), so while it adapts
around an obstacle the MPC also uses at least W_COMMIT = 20 for w_beside (committed_weights: never above
a learned weight), which makes that side the local optimum too; over it the candidate itself is the
reference of the MPC's imitation terms (mpc_adapter) and w_above is 0.  The 'above' candidate lifts the
imitation along the shortest way over the object (feedback_trajectories.taut_lift) until the gripper's
rigid body spheres (hand, fingers) are BODY_MARGIN over it; a candidate whose arm still enters an obstacle
is nudged again with MARGIN_RETRIES more margin.  The
signed w_side (reward_features: the left / right of the imitation's motion where it passes the obstacle,
the direction the candidates 'around left / right' are nudged in) is not raised so: with w_beside 30 and
w_side committed to -20 on 'around right' the path stayed out longer, 3.3 cm off the imitation 5 cm past
the obstacle against 1.1 cm (test_mpc_adapter's imitation).  Over the obstacle w_side is 0 while the MPC
adapts: it only says which side around it, and an "above" correction of a path that went around on the
right raises it toward the left (the feedback's side feature, 0, exceeds the path's), which pulled the knife's
MPC around the left of a 32 cm box although the passage chosen was over it (evidence_ch3; 1.58x long);
and a negative w_beside (an "above" correction's "not beside it") is raised to 0 there: pulling the path
toward the obstacle's axis below its top, with w_above 84, it made ipopt fail (maximum iterations) at
steps 59-78 in 9 of 10 knife situations over boxes (evidence_ch3).  Both still count in the choice of
the passage.  With the initial weights (w_E = 0) the
shorter detour wins, as in thesis Fig. 3.5b; the learned obstacle weights then pick the preferred side
(Fig. 3.5c), the learned w_side which side around it.  The comparison is over rough passages (not optimised), so a side wins only by what its
features are worth under w: a learned preference must outweigh the longer detour's imitation cost.
"""
import numpy as np

from manip_learning_ros.adaptation.feedback_trajectories import nudge
from manip_learning_ros.adaptation.reward_features import reward, trajectory_features

CANDIDATES = (('above', None), ('around left', 1), ('around right', -1))
GUIDE_MARGIN = 0.05   # m between the candidate's gripper point and the obstacle sphere
BODY_MARGIN = 0.005   # m between the 'above' candidate's fingers and hand and the obstacle spheres
MARGIN_RETRIES = (0.0, 0.02)   # m added to the margin when a candidate's arm enters an obstacle (a finger at a
# corner of the taut 'above' lift, feedback_trajectories.taut_lift)
W_COMMIT = 20.0       # least weight of the chosen side's obstacle feature while the MPC adapts (module docstring)


def passage_candidates(arm, y_D, obstacles, margin=GUIDE_MARGIN, p_D=None):
    """[(label, joint path (T+1, d))] of the imitation y_D nudged over / left / right of the obstacle
    nearest to it; [] if the imitation's gripper point is already `margin` clear of every obstacle.
    A candidate whose arm enters an obstacle is nudged again with MARGIN_RETRIES more margin; candidates
    whose IK fails or whose arm still enters an obstacle are left out."""
    obstacles = np.asarray(obstacles, dtype=float).reshape(-1, 4)
    p_D = arm.fk_positions(y_D) if p_D is None else p_D
    if not len(obstacles) or np.min(np.linalg.norm(p_D[:, None, :] - obstacles[None, :, :3], axis=2)
                                    - obstacles[None, :, 3]) >= margin:
        return []
    out = []
    for label, side in CANDIDATES:
        for extra in MARGIN_RETRIES:
            try:
                above = label == 'above'   # over it, the gripper's body spheres set the lift, not the margin
                y_c = nudge(arm, y_D, obstacles, label.split()[0], margin=(BODY_MARGIN if above else margin) + extra,
                            side=side, positions=p_D, body_margin=BODY_MARGIN + extra if above else None)
            except ValueError:   # a waypoint out of reach
                break
            if min(np.min(arm.body_clearance(q, obstacles)) for q in y_c) >= 0.0:
                out.append((label, y_c))
                break
    return out


def committed_weights(w, layout, label, k):
    """The weights the MPC uses on passage `label` of obstacle k: around it, w with w_Ok_beside at least
    W_COMMIT; over it (where the guide is the MPC's reference, mpc_adapter) w_Ok_above and the signed
    w_Ok_side 0 and w_Ok_beside at least 0 (module docstring)."""
    w = np.array(w, dtype=float)
    if label == 'above':
        beside = layout.obstacle(k, 'beside')
        w[[layout.obstacle(k, 'above'), layout.obstacle(k, 'side')]] = 0.0
        w[beside] = max(w[beside], 0.0)
    elif label is not None:
        beside = layout.obstacle(k, 'beside')
        w[beside] = max(w[beside], W_COMMIT)
    return w


def best_passage(arm, y_D, sigma_D, obstacles, w, layout, p_D=None, groups=None):
    """(label, guide path or None, {label: f(y_c; w)}) of the candidate passage with the highest reward
    (module docstring); (None, None, {}) when no obstacle is in the way or no candidate is free.  groups:
    the weight slot of each obstacle sphere (reward_features.check_groups)."""
    p_D = arm.fk_positions(y_D) if p_D is None else p_D
    scores = {}
    best = (None, None)
    for label, y_c in passage_candidates(arm, y_D, obstacles, p_D=p_D):
        scores[label] = reward(w, trajectory_features(y_c, y_D, sigma_D, obstacles, arm, layout, p_D=p_D,
                                                      groups=groups))
        if best[0] is None or scores[label] > scores[best[0]]:
            best = (label, y_c)
    return best[0], best[1], scores
