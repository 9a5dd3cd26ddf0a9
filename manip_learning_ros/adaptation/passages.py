"""Which side of an obstacle an adapted movement passes, chosen on whole passages (thesis Sec. 3.4.2.2-3.4.3).

The MPC of Eq. 3.12 optimises a window of T_p = 11 steps of a T = 200 step movement: where the window
first meets an obstacle in the imitation's way, the side the path takes (over it, or around it on the left
or the right of the motion) is decided by the local shape of the sphere constraint there, not by the
reward f(y; w) of Eq. 3.21, which only the whole passage shows.  Measured (evidence_ch3, leaking bottle):
with w_O_beside raised to 55 by three "around" corrections, 9 of 10 new paths still went over the bowl;
the beside reward's gradient at the window's end points back along the motion (away from the obstacle's
centre), not across it.

So before the first step the adapter compares candidate passages on the whole movement, with the
weights in use: for the obstacle nearest to the imitation, the imitation moved over it and around it on
either side along the shortest way (a taut string, feedback_trajectories.taut_lift: vertical over it until
the gripper's rigid body spheres, hand and fingers, are BODY_MARGIN over the object, nudge; across the motion
around it until they are BODY_MARGIN beside its spheres, around_guide), IK keeping the imitation's posture,
and at most GUIDE_BACK = 1.5 cm off the imitation where the imitation's whole arm is FREE_REACH = 2 cm clear
of the (grown) spheres; each is scored by f(y_c; w) = w^T phi(y_c) (reward_features.trajectory_features,
Eq. 3.21).  Candidates in which a body sphere of the arm (kinematics.BODY_SPHERES) is inside an obstacle,
or whose waypoints IK cannot reach, are nudged again with MARGIN_RETRIES more margin or left out.  The best
one is the passage the MPC follows: it is the reference of the MPC's imitation terms (mpc_adapter) and the
chosen side's own obstacle weights are 0 while the MPC adapts (committed_weights): over it w_above and
w_side, around it w_beside and w_side.  Tracking the imitation at its own time instead, the MPC stalled in
front of the object while the imitation went through it and then jumped past it (evidence_ch3 bottle at
7e2b01b: 8 of 10 learned paths with a 23-25 cm step, 3 of 10 backtracking); around it the former guide (the
imitation nudged 5 cm outside the objects' cylinders, smoothed) made the paths 1.17-1.48x long; over it
the paths climbed in walls, and a learned w_above raised them 2-3 cm above the guide.  A negative w_beside
(an "above" correction's "not beside it") is raised to 0 over the object: pulling the path toward the
obstacle's axis below its top, with w_above 84, it made ipopt fail (maximum iterations) at steps 59-78 in
9 of 10 knife situations over boxes (evidence_ch3).  All the weights still count in the choice of the
passage.  With the initial weights (w_E = 0) the
shorter detour wins, as in thesis Fig. 3.5b; the learned obstacle weights then pick the preferred side
(Fig. 3.5c), the learned w_side which side around it.  The comparison is over rough passages (not optimised), so a side wins only by what its
features are worth under w: a learned preference must outweigh the longer detour's imitation cost.
"""
import numpy as np

from manip_learning_ros.adaptation.feedback_trajectories import (clearing_step, displace, nearest_approach, nudge,
                                                                 preferred_direction, taut_lift)
from manip_learning_ros.adaptation.reward_features import reward, trajectory_features

CANDIDATES = (('above', None), ('around left', 1), ('around right', -1))
GUIDE_MARGIN = 0.05   # m: an imitation whose gripper point is this far outside every obstacle needs no passage
BODY_MARGIN = 0.005   # m between the candidates' fingers and hand and the obstacle spheres
MARGIN_RETRIES = (0.0, 0.02)   # m added to the margin when a candidate's arm enters an obstacle (a finger at a
# corner of a taut passage, feedback_trajectories.taut_lift)
GUIDE_BACK = 0.015    # m: the candidates stay this close to the imitation where its arm is FREE_REACH clear
FREE_REACH = 0.02     # m between the imitation's arm and the (grown) obstacle spheres where no detour is needed


def passage_candidates(arm, y_D, obstacles, margin=GUIDE_MARGIN, p_D=None):
    """[(label, joint path (T+1, d))] of the imitation y_D moved over / left / right of the obstacle
    nearest to it (module docstring); [] if the imitation's gripper point is already `margin` clear of
    every obstacle.
    A candidate whose arm enters an obstacle is nudged again with MARGIN_RETRIES more margin; candidates
    whose IK fails or whose arm still enters an obstacle are left out."""
    obstacles = np.asarray(obstacles, dtype=float).reshape(-1, 4)
    p_D = arm.fk_positions(y_D) if p_D is None else p_D
    if not len(obstacles) or np.min(np.linalg.norm(p_D[:, None, :] - obstacles[None, :, :3], axis=2)
                                    - obstacles[None, :, 3]) >= margin:
        return []
    out = []
    free = np.array([np.min(arm.body_clearance(q, obstacles)) >= FREE_REACH for q in y_D])
    ceiling = np.where(free, GUIDE_BACK, np.inf)
    for label, side in CANDIDATES:
        for extra in MARGIN_RETRIES:
            try:
                if label == 'above':   # over it, the gripper's body spheres set the lift, not the margin
                    y_c = nudge(arm, y_D, obstacles, 'above', margin=BODY_MARGIN + extra, positions=p_D,
                                body_margin=BODY_MARGIN + extra, ceiling=ceiling)
                else:
                    y_c = around_guide(arm, y_D, obstacles, BODY_MARGIN + extra, side, p_D, ceiling)
            except ValueError:   # a waypoint out of reach
                break
            if min(np.min(arm.body_clearance(q, obstacles)) for q in y_c) >= 0.0:
                out.append((label, y_c))
                break
    return out


def around_guide(arm, y_D, obstacles, margin, side, p_D, ceiling):
    """The imitation y_D moved across its motion where it passes the nearest obstacle (to the left: side +1)
    along the shortest way around the obstacle spheres (a taut string in the top view, feedback_trajectories.
    taut_lift, over what the gripper's rigid body spheres need to be margin outside them), at most ceiling off
    the imitation where that is more than they need."""
    t_star, k, obs = nearest_approach(p_D, obstacles)
    u = preferred_direction(p_D, t_star, obs[k], 'around', side)
    rigid = [i for i, label in enumerate(arm.body_labels) if label not in ('elbow', 'forearm', 'wrist')]
    need = np.zeros(len(y_D))
    for t, q in enumerate(y_D):
        need[t] = max(clearing_step(c, u, o, rho + margin) for c, rho in zip(arm.body_points(q)[rigid],
                                                                               arm.body_radii[rigid]) for o in obs)
    return displace(arm, y_D, taut_lift(p_D, need, u, ceiling)[:, None] * u[None, :])


def committed_weights(w, layout, label, k):
    """The weights the MPC uses on passage `label` of obstacle k, whose guide is the MPC's reference
    (mpc_adapter): around it w_Ok_beside and w_Ok_side 0; over it w_Ok_above and w_Ok_side 0 and w_Ok_beside
    at least 0 (module docstring)."""
    w = np.array(w, dtype=float)
    if label == 'above':
        beside = layout.obstacle(k, 'beside')
        w[[layout.obstacle(k, 'above'), layout.obstacle(k, 'side')]] = 0.0
        w[beside] = max(w[beside], 0.0)
    elif label is not None:
        w[[layout.obstacle(k, 'beside'), layout.obstacle(k, 'side')]] = 0.0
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
