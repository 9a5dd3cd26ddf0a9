"""hand_tracker_ingest: markerless hand-tracker frames in, one Demonstration message per demonstration out.

Thesis section 2.3.1 (manip_learning_ros.demonstration.tracker_processing): camera-to-base transform, positions relative
to the demonstrator's body centre, moving-average smoothing, finger gap; palm dropouts interpolated up to
`max_gap`, hidden fingertips bridged from the hand geometry up to `max_finger_gap` (what was bridged goes
to /diagnostics), unrepairable demonstrations rejected with the reason, demonstrations outside the robot
workspace warned about. The set-up (extrinsics, body frame) follows tracker_sessions.resolve_setup for
replays and live frames alike: `setup_file` if set, else the kinect_extrinsics.yaml beside the replayed
recording, else the shipped one. Live frames (/hand_tracker/frames) are grouped by
demonstration index and closed when the index changes or no frame arrives for `end_of_demo_timeout`;
recorded sessions (CSV, JSON, MCAP) are replayed by the ~/replay_session service.
"""
import threading
import time

from rclpy.node import Node
from visualization_msgs.msg import MarkerArray

from manip_learning_msgs.msg import Demonstration, HandTrackerFrame
from manip_learning_msgs.srv import ReplaySession
from manip_learning_ros.ros import conversions as cv
from manip_learning_ros.ros.node_tools import DEMONSTRATIONS_QOS, LATCHED, Status, declare, guarded, serve, spin, \
    subscribe
from manip_learning_ros.demonstration.tracker_processing import ProcessingParams, process_session
from manip_learning_ros.demonstration.tracker_sessions import NO_DEMO_INDEX, load_demonstrations, resolve_setup, \
    session_from_messages


class HandTrackerIngestNode(Node):
    def __init__(self):
        super().__init__('hand_tracker_ingest')
        self.setup_file = declare(self, 'setup_file', '', 'YAML with the Kinect extrinsics and the demonstrator '
                                  'body frame (empty: the kinect_extrinsics.yaml beside a replayed recording, else '
                                  'the one shipped with the demonstrations)') or None
        defaults = ProcessingParams()
        self.params = ProcessingParams(
            rate=declare(self, 'rate', defaults.rate, 'nominal tracker frame rate (Hz)', 1.0, 240.0),
            smoothing_window=declare(self, 'smoothing_window', defaults.smoothing_window,
                                     'moving-average window (odd, frames)', 1, 61),
            max_gap=declare(self, 'max_gap', defaults.max_gap, 'longest palm dropout repaired by interpolation (s)',
                            0.0, 5.0),
            max_finger_gap=declare(self, 'max_finger_gap', defaults.max_finger_gap, 'longest fingertip dropout '
                                   'bridged from the hand geometry (s; tips hide at contact)', 0.0, 5.0),
            split_gap=declare(self, 'split_gap', defaults.split_gap, 'pause that separates two demonstrations (s)',
                              0.01, 60.0),
            min_duration=declare(self, 'min_duration', defaults.min_duration, 'shortest accepted demonstration (s)',
                                 0.1, 600.0),
            rest_split=declare(self, 'rest_split', 0.0, 'split recordings without demonstration indices at palm '
                               'rests this long (s; 0 = off)', 0.0, 60.0) or None,
            workspace_min=tuple(declare(self, 'workspace_min', list(defaults.workspace_min),
                                        'robot-frame corner below which a demonstration is warned about (m)')),
            workspace_max=tuple(declare(self, 'workspace_max', list(defaults.workspace_max),
                                        'robot-frame corner above which a demonstration is warned about (m)')))
        self.task = declare(self, 'task', '', 'task label given to live demonstrations (e.g. chop)')
        self.timeout = declare(self, 'end_of_demo_timeout', 1.0, 'live: no frame for this long ends a demo (s)',
                               0.1, 60.0)
        self.status = Status(self)
        self.extrinsics, self.body, used = resolve_setup(None, self.setup_file)
        self.pub = self.create_publisher(Demonstration, '/demonstrations', DEMONSTRATIONS_QOS)
        self.marker_pub = self.create_publisher(MarkerArray, '/visualization/demonstrations', LATCHED)
        self.max_frames = declare(self, 'max_demo_frames', 36000, 'live: a demonstration is ended after this many '
                                  'frames (bounds the buffer: 20 min at 30 Hz)', 100, 1_000_000)
        subscribe(self, HandTrackerFrame, '/hand_tracker/frames', self.on_frame, 1000)
        serve(self, ReplaySession, '~/replay_session', self.on_replay)
        self.create_timer(0.1, guarded(self, 'end_of_demo_timeout', self.check_timeout))
        self.lock = threading.Lock()
        self.buffer, self.last_frame = [], None
        self.status.report('ok', 'waiting for tracker frames', setup=used)

    def on_frame(self, msg):
        with self.lock:
            if self.buffer and (len(self.buffer) >= self.max_frames or (
                    msg.demonstration_index != self.buffer[-1].demonstration_index
                    and msg.demonstration_index != NO_DEMO_INDEX)):
                frames, self.buffer = self.buffer, []
            else:
                frames = None
            self.buffer.append(msg)
            self.last_frame = time.monotonic()
        if frames:
            self.ingest_live(frames)

    def check_timeout(self):
        with self.lock:
            if not self.buffer or time.monotonic() - self.last_frame < self.timeout:
                return
            frames, self.buffer = self.buffer, []
        self.ingest_live(frames)

    def ingest_live(self, frames):
        try:
            results = process_session(session_from_messages(frames, name='live'), self.extrinsics, self.body,
                                      self.params)
        except ValueError as exc:
            self.status.report('warn', f'live frames rejected: {exc}', frames=len(frames))
            return
        self.publish(results, self.task)

    def on_replay(self, request, response):
        try:
            results = load_demonstrations(request.path, self.setup_file, self.params)
        except (OSError, ValueError) as exc:
            raise ValueError(f'cannot replay {request.path}: {exc}') from exc
        response.accepted, reasons = self.publish(results, request.task)
        response.rejected, response.rejection_reasons = len(reasons), reasons
        response.success = response.accepted > 0
        response.message = f'{response.accepted} demonstration(s) published, {response.rejected} rejected'
        return response

    def publish(self, results, task):
        """Publish every accepted demonstration; report every rejection. Returns (accepted, reasons)."""
        accepted, reasons = 0, []
        for result in results:
            if result.ok:
                msg = cv.hand_demonstration_to_msg(result, task)
                msg.header.stamp = self.get_clock().now().to_msg()  # with the name: the demonstration's id
                self.pub.publish(msg)
                self.marker_pub.publish(cv.path_markers(f'demonstration/{result.name}', result.palm, (0.6, 0.2, 0.8)))
                accepted += 1
                bridged = ', '.join(f"{b['point']} {b['length']:.2f}s at {b['start']:.2f}s"
                                    for b in result.source.get('bridged', []))
                self.status.report('warn' if result.warnings else 'ok', f'demonstration {result.name} published'
                                   + ''.join(f'; {w}' for w in result.warnings), samples=len(result.stamps),
                                   duration=f'{result.duration:.2f}s', bridged=bridged or 'none',
                                   setup=result.source.get('setup', ''))
            else:
                reasons.append(f'{result.name}: {result.reason}')
                self.status.report('warn', f'demonstration {result.name} rejected: {result.reason}')
        return accepted, reasons


def main(args=None):
    spin(HandTrackerIngestNode, args)


if __name__ == '__main__':
    main()
