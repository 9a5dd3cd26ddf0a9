"""Contact sensing of the simulated Baxter (pybullet, ROS-free).

Contacts between any arm/gripper link and any scene body (objects, table, floor) are logged per step
and per (link, body, body link) with the summed normal force; the object name tells planned contacts
(grasped object, handle) from collisions.
"""
import collections
import dataclasses

import numpy as np
import pybullet as pb

CONTACT_LOG_LENGTH = 200000  # events kept until a reader clears the log


@dataclasses.dataclass
class ContactEvent:
    """One robot-scene contact during one physics step: sim `time` (s), `limb`, `robot_link`, `object_name`,
    `object_link`, `position` (3,) m in `base` (of the strongest contact point), `normal_force` (N, summed over
    its contact points)."""
    time: float
    limb: str
    robot_link: str
    object_name: str
    object_link: str
    position: np.ndarray
    normal_force: float


class ContactLog:
    """This step's raw pybullet contact points of the arms (`now`) and the log of ContactEvents (`events`,
    bounded to CONTACT_LOG_LENGTH). `limb_of_link` maps the arm/gripper link indices to their limb,
    `link_name` every link index to its name."""

    def __init__(self, client, robot, limb_of_link, link_name):
        self.client, self.robot, self.limb_of_link, self.link_name = client, robot, limb_of_link, link_name
        self.reset()

    def reset(self):
        """Empty the log and this step's contacts."""
        self.events = collections.deque(maxlen=CONTACT_LOG_LENGTH)
        self.now = []

    def record(self, scene, time):
        """Read the contacts after a physics step at sim `time` (s) and log one event per (link, body, body link)."""
        points = pb.getContactPoints(bodyA=self.robot, physicsClientId=self.client)
        self.now = [c for c in points if c[3] in self.limb_of_link and c[2] != self.robot]
        agg = {}
        for c in self.now:
            key = (c[3], c[2], c[4])
            if key not in agg:
                agg[key] = [0.0, c[6], -1.0]
            agg[key][0] += c[9]
            if c[9] > agg[key][2]:
                agg[key][1], agg[key][2] = c[6], c[9]
        for (link, body, blink), (force, pos, _) in agg.items():
            obj = scene.object_by_body(body)
            name = scene.body_name(body) or f'body{body}'
            olink = obj.link_names.get(blink, str(blink)) if obj is not None else ''
            self.events.append(ContactEvent(time, self.limb_of_link[link], self.link_name[link], name,
                                            olink, np.array(pos), float(force)))

    def query(self, since=None, objects=None, min_force=0.0):
        """Logged ContactEvents after sim time `since` (s), with objects in `objects` (names) and a normal
        force >= min_force (N)."""
        return [ev for ev in self.events if (since is None or ev.time > since)
                and (objects is None or ev.object_name in objects) and ev.normal_force >= min_force]
