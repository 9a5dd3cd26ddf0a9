"""Record ROS topics into an MCAP file that `ros2 bag` and Foxglove open (rosbag2's MCAP layout).

Messages are taken serialized (CDR) straight from rclpy and written with schemas in the `ros2msg`
encoding: the type's .msg text followed by the definitions it depends on, as rosbag2 writes them.
"""
import importlib
import os
import re
import threading

from mcap.writer import Writer
from rclpy.qos import QoSProfile

_PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32', 'uint32',
               'int64', 'uint64', 'string', 'wstring'}
_SEPARATOR = '=' * 80


def get_message(type_name):
    """Message class of 'package/msg/Name'."""
    package, _, name = type_name.partition('/msg/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


def _msg_file(type_name):
    package, _, name = type_name.partition('/msg/')
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        path = os.path.join(prefix, 'share', package, 'msg', name + '.msg')
        if os.path.isfile(path):
            return path
    raise FileNotFoundError(f'no definition of {type_name} on AMENT_PREFIX_PATH')


def message_definition(type_name):
    """Full ros2msg definition of e.g. 'sensor_msgs/msg/JointState', dependencies appended once each."""
    seen, parts, queue = set(), [], [type_name]
    while queue:
        current = queue.pop(0)
        if current in seen:
            continue
        seen.add(current)
        text = open(_msg_file(current)).read()
        if current != type_name:
            parts.append(f'{_SEPARATOR}\nMSG: {current.replace("/msg/", "/")}\n')
        parts.append(text if text.endswith('\n') else text + '\n')
        package = current.split('/')[0]
        for line in text.splitlines():
            tokens = line.split('#')[0].split()
            if len(tokens) < 2:
                continue
            field_type = re.sub(r'\[.*\]$', '', tokens[0]).split('<=')[0]  # arrays and bounded strings
            if field_type in _PRIMITIVES:  # constants are always of a primitive type
                continue
            if field_type == 'Header':
                field_type = 'std_msgs/Header'
            dep = field_type if '/' in field_type else f'{package}/{field_type}'
            queue.append(dep.replace('/', '/msg/', 1) if '/msg/' not in dep else dep)
    return ''.join(parts)


class McapRecorder:
    """Subscribes to topics (name -> type string) and writes every message to an MCAP file."""

    def __init__(self, node, path, topics, qos=None):
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        self._file = open(path, 'wb')
        self._writer = Writer(self._file)
        self._writer.start(profile='ros2', library='manip_learning_ros')
        self._lock = threading.Lock()
        self._clock = node.get_clock()
        self.counts = {}
        for topic, type_name in topics.items():
            schema = self._writer.register_schema(name=type_name.replace('/msg/', '/'), encoding='ros2msg',
                                                  data=message_definition(type_name).encode())
            channel = self._writer.register_channel(topic=topic, message_encoding='cdr', schema_id=schema)
            self.counts[topic] = 0
            node.create_subscription(get_message(type_name), topic,
                                     lambda data, c=channel, t=topic: self._write(c, t, data),
                                     qos or QoSProfile(depth=100), raw=True)

    def _write(self, channel, topic, data):
        now = self._clock.now().nanoseconds
        with self._lock:
            if self._file.closed:
                return
            self._writer.add_message(channel_id=channel, log_time=now, publish_time=now, data=bytes(data),
                                     sequence=self.counts[topic])
            self.counts[topic] += 1

    def close(self):
        with self._lock:
            if not self._file.closed:
                self._writer.finish()
                self._file.close()
