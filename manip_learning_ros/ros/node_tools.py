"""What every node of the graph shares: described, range-checked parameters; a diagnostics status topic;
latched QoS; services and subscriptions that validate their input and never let an exception kill the
node; a main() that spins until Ctrl-C and shuts down cleanly; and a way for a single-threaded node to
block in a callback."""
import atexit
import inspect
import os
import signal
import sys
import threading
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from manip_learning_ros.paths import share_path
from manip_learning_ros.ros.validation import check
from manip_learning_ros.storage import content_id

LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE)
# /demonstrations keeps the recent ones for learners that match late (learners skip ids they learned)
DEMONSTRATIONS_QOS = QoSProfile(depth=50, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                                reliability=ReliabilityPolicy.RELIABLE)
# /skills keeps the latest version of every skill for late joiners (the learner republishes them at start)
SKILLS_QOS = QoSProfile(depth=100, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE)
# /reward_weights keeps the last set of every manipulated-object type for late joiners
WEIGHTS_QOS = QoSProfile(depth=20, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE)


def declare(node, name, default, description, low=None, high=None, on_change=None):
    """Declare a parameter with a description and (for numbers) an enforced range; return its value.

    on_change(value) applies a new value set at runtime (`ros2 param set`); it raises ValueError to reject
    it, with the reason. Without on_change the parameter is read-only: a node reads it once, so accepting a
    change would be a silent no-op."""
    descriptor = ParameterDescriptor(description=description, read_only=on_change is None)
    if low is not None or high is not None:
        if isinstance(default, bool) or not isinstance(default, (int, float)):
            raise TypeError(f'range given for non-numeric parameter {name}')
        if isinstance(default, int):
            descriptor.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=0)]
        else:
            descriptor.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high),
                                                                  step=0.0)]
    value = node.declare_parameter(name, default, descriptor).value
    if on_change is not None:
        _runtime_parameters(node)[name] = on_change
    return value


def setter(obj, attribute):
    """on_change for declare: a new value replaces obj.<attribute>, which the node reads where it uses it."""
    return lambda value: setattr(obj, attribute, value)


def _runtime_parameters(node):
    """The node's {name: on_change} of parameters that can change at runtime, with the one on-set-parameters
    callback that applies them (registered with the first of them)."""
    handlers = getattr(node, '_runtime_parameter_handlers', None)
    if handlers is None:
        handlers = node._runtime_parameter_handlers = {}

        def apply(parameters):
            for parameter in parameters:
                if parameter.name in handlers:
                    try:
                        handlers[parameter.name](parameter.value)
                    except ValueError as exc:
                        return SetParametersResult(successful=False, reason=f'{parameter.name}: {exc}')
            return SetParametersResult(successful=True)
        node.add_on_set_parameters_callback(apply)
    return handlers


def demonstration_ids(msg):
    """The ids under which a learner recognises a Demonstration when it comes again: the content id of its
    task and data (storage.content_id; header and name left out, so a re-sent copy with a new stamp is
    recognised too), then name@stamp, the key of the seen-sets written before the learned files recorded
    their sources."""
    jt = msg.joint_trajectory
    content = content_id(msg.task, list(msg.times), [[p.x, p.y, p.z] for p in msg.palm], list(msg.finger_gap),
                         list(jt.joint_names), [list(p.positions) for p in jt.points],
                         [[p.time_from_start.sec, p.time_from_start.nanosec] for p in jt.points])
    return [content, f'{msg.name}@{msg.header.stamp.sec}.{msg.header.stamp.nanosec:09d}']


class Status:
    """Publishes the node's state on /diagnostics (diagnostic_msgs) and logs changes of it.

    Rejected input (`rejected`) is counted per source (topic or service): the first rejection of a source
    in each REJECTION_PERIOD is reported at once, later ones of the period once at its end with the latest
    reason, each report with the source's running count (key `rejected`), so a faulty publisher at 100 Hz
    costs five diagnostics messages a second and no rejection goes unreported."""

    LEVELS = {'ok': DiagnosticStatus.OK, 'warn': DiagnosticStatus.WARN, 'error': DiagnosticStatus.ERROR}
    REJECTION_PERIOD = 0.2  # s

    def __init__(self, node):
        self.node = node
        self.pub = node.create_publisher(DiagnosticArray, '/diagnostics', 50)
        self.lock = threading.Lock()
        self.rejections = {}  # source -> {'count', 'reported', 'pending': (level, reason) or None}
        node.create_timer(self.REJECTION_PERIOD, self._flush_rejections)

    def rejected(self, source, reason, level='warn'):
        """Count and report one rejected message or request of `source` (see the class docstring)."""
        now = time.monotonic()
        with self.lock:
            entry = self.rejections.setdefault(source, {'count': 0, 'reported': -1e9, 'pending': None})
            entry['count'] += 1
            if now - entry['reported'] < self.REJECTION_PERIOD:
                entry['pending'] = (level, reason)
                return
            entry['reported'], entry['pending'], count = now, None, entry['count']
        self.report(level, f'{source}: rejected: {reason}', source=source, rejected=count)

    def _flush_rejections(self):
        due = []
        with self.lock:
            for source, entry in self.rejections.items():
                if entry['pending'] is not None:
                    due.append((source, entry['pending'], entry['count']))
                    entry['pending'], entry['reported'] = None, time.monotonic()
        for source, (level, reason), count in due:
            self.report(level, f'{source}: rejected: {reason}', source=source, rejected=count)

    def report(self, level, message, **values):
        status = DiagnosticStatus(level=self.LEVELS[level], name=self.node.get_name(), message=message,
                                  hardware_id='manip_learning_ros',
                                  values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.pub.publish(msg)
        text = message + (' ' + ' '.join(f'{k}={v}' for k, v in values.items()) if values else '')
        # one call site per severity: rclpy refuses a call site whose severity changes
        if level == 'ok':
            self.node.get_logger().info(text)
        elif level == 'warn':
            self.node.get_logger().warning(text)
        else:
            self.node.get_logger().error(text)


def wait_for(predicate, timeout, poll=0.005):
    """Poll predicate() until it is true or timeout (s of wall time) passes; returns its last value."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(poll)
    return bool(predicate())


def _failed(node, source, exc, reply=None, item=None):
    """Report an input that failed: a ValueError is a rejection (warn), any other exception an internal
    error; both on /diagnostics with the reason (and the input's name, if it has one), and in reply's
    success/message for a service."""
    if isinstance(exc, ValueError):
        level, reason = 'warn', str(exc) or type(exc).__name__
    else:
        level, reason = 'error', f'internal error {type(exc).__name__}: {exc}'
    name = getattr(item, 'name', None)
    if isinstance(name, str) and name:
        reason = f'{name[:64]!r}: {reason}'
    node.status.rejected(source, reason, level)
    if reply is not None:
        reply.success, reply.message = False, reason
    return reply


def serve(node, srv_type, name, callback, **kwargs):
    """node.create_service whose callback only sees requests that pass validation.check; a rejected
    request or an exception in the callback is answered with success = false and the reason, and
    reported on /diagnostics (Status.rejected). Plain and async callbacks; the node needs a `status`."""
    source = node.resolve_service_name(name)
    if inspect.iscoroutinefunction(callback):
        async def wrapped(request, response):
            try:
                check(request)
                return await callback(request, response)
            except Exception as exc:  # noqa: BLE001 - one request must not stop the node
                return _failed(node, source, exc, response, request)
    else:
        def wrapped(request, response):
            try:
                check(request)
                return callback(request, response)
            except Exception as exc:  # noqa: BLE001 - one request must not stop the node
                return _failed(node, source, exc, response, request)
    return node.create_service(srv_type, name, wrapped, **kwargs)


def subscribe(node, msg_type, topic, callback, qos, **kwargs):
    """node.create_subscription whose callback only sees messages that pass validation.check; a rejected
    message or an exception in the callback is reported on /diagnostics (Status.rejected), never raised
    into the executor."""
    def wrapped(msg):
        try:
            check(msg)
            callback(msg)
        except Exception as exc:  # noqa: BLE001 - one message must not stop the node
            _failed(node, topic, exc, item=msg)
    return node.create_subscription(msg_type, topic, wrapped, qos, **kwargs)


def guarded(node, source, function):
    """function wrapped like a subscription callback, without input validation (for timers)."""
    def wrapped(*args):
        try:
            function(*args)
        except Exception as exc:  # noqa: BLE001 - one failure must not stop the node
            _failed(node, source, exc)
    return wrapped


async def in_thread(node, function, *args):
    """Await function(*args) run in a thread of its own, for a callback of a node on a single-threaded
    executor that must block (e.g. on trajectory execution): the executor keeps taking the node's other
    messages meanwhile. Exceptions propagate to the awaiting callback. Give that callback a callback group
    of its own: its group stays busy while it awaits, so what the function waits for must be in another.
    On shutdown spin() gives these threads stop_timeout seconds to end after the node's close(); what they
    raise then (the node stopped under them) is dropped, nobody awaits it any more."""
    future = Future()
    workers = _workers(node)

    def work():
        try:
            future.set_result(function(*args))
        except Exception as exc:  # noqa: BLE001 - handed to the awaiting callback
            if workers.stopping.is_set():
                future.cancel()
            else:
                future.set_exception(exc)
        finally:
            workers.threads.discard(thread)
        executor = node.executor
        if executor is not None:  # None once the node is shut down
            executor.wake()

    thread = threading.Thread(target=work, daemon=True)
    workers.threads.add(thread)
    thread.start()
    return await future


class _Workers:
    """The in_thread threads of a node, and whether the node is shutting down."""

    def __init__(self):
        self.threads, self.stopping = set(), threading.Event()


def _workers(node):
    workers = getattr(node, '_in_thread_workers', None)
    if workers is None:
        workers = node._in_thread_workers = _Workers()
    return workers


def shipped_parameters(node_class):
    """The installed config/<node>.yaml of a node class (module manip_learning_ros.nodes.<node>_node), or
    None."""
    module = node_class.__module__.rsplit('.', 1)[-1]
    path = share_path('config', f"{module[:-len('_node')] if module.endswith('_node') else module}.yaml")
    return path if os.path.isfile(path) else None


_SHUTDOWN = threading.Event()  # set by SIGINT / SIGTERM (spin)


def shutdown_requested():
    """Whether SIGINT or SIGTERM asked this node's process to stop (see spin)."""
    return _SHUTDOWN.is_set()


def spin(node_class, args=None, threads=1, stop_timeout=1.0):
    """Create the node, spin it until SIGINT/SIGTERM, then shut down cleanly.

    Parameters: the node starts with those of its installed config/<node>.yaml (the shipped ones, keyed
    /** so that a renamed node gets them too); --params-file and -p on the command line override them.

    threads=1: a single-threaded executor; callbacks that must block go through in_thread. While an action
    client had a goal under way, rclpy's (Jazzy) multi-threaded executor took only 10-14 of 100 joint states
    per second (30 of 300), so the clock, the joint states and the action result came late. threads > 1: a
    multi-threaded executor, for an action server whose execute callbacks block (baxter_sim).

    Shutdown: SIGINT and SIGTERM (rclpy's own handlers are not installed) stop the spinning within 0.1 s while
    the context still works, so the node's close() can still talk to the graph (e.g. cancel its trajectory
    goals); a callback that runs long checks shutdown_requested() between its steps. close() (if the node
    has one) tells its background work to stop and releases what it holds; its in_thread workers get
    stop_timeout seconds to return; then the node is destroyed and the process ends (exit_now), without a
    traceback.
    """
    argv = list(args if args is not None else sys.argv)
    shipped = shipped_parameters(node_class)
    if shipped:
        argv[1:1] = ['--ros-args', '--params-file', shipped, '--']
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: _SHUTDOWN.set())
    node = None
    try:
        node = node_class()
        executor = SingleThreadedExecutor() if threads == 1 else MultiThreadedExecutor(num_threads=threads)
        executor.add_node(node)
        while rclpy.ok() and not _SHUTDOWN.is_set():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:  # noqa: BLE001 - once the context is shut down, what spin raises is the shutdown's
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            workers = _workers(node)
            workers.stopping.set()
            close = getattr(node, 'close', None)
            if close:
                close()
            deadline = time.monotonic() + stop_timeout
            for worker in list(workers.threads):
                worker.join(max(0.0, deadline - time.monotonic()))
            node.destroy_node()
        rclpy.try_shutdown()
    exit_now()


def exit_now():
    """End the process of a node that has shut down cleanly: run the atexit handlers, flush, and skip the
    interpreter's teardown of the native modules (pinocchio, casadi, pybullet; OMPL too when it was
    measured), which took 0.9-2.4 s on this machine under load (0.4 s for a node without them): it would
    push the exit after SIGINT past 2 s and frees nothing the end of the process does not. Processes the
    node started and left running get SIGTERM."""
    atexit._run_exitfuncs()
    sys.stdout.flush()
    sys.stderr.flush()
    for child in descendants(os.getpid()):  # what the node started and did not stop (e.g. the NLP's compiler)
        try:
            os.kill(child, signal.SIGTERM)
        except OSError:
            pass
    os._exit(0)


def descendants(pid):
    """PIDs of a process's children, their children, ... (Linux /proc; none elsewhere)."""
    found, parents = [], [pid]
    while parents:
        parent = parents.pop()
        try:
            tasks = os.listdir(f'/proc/{parent}/task')
        except OSError:
            continue
        for task in tasks:
            try:
                with open(f'/proc/{parent}/task/{task}/children') as fh:
                    children = [int(child) for child in fh.read().split()]
            except OSError:
                continue
            found += children
            parents += children
    return found
