"""``teleop_relay``: the space mouse drives the robot, and demonstrations are recorded.

Every ``/spacenav/twist`` is shaped (dead band, axes, scale, speed clamp:
:class:`umanip_ros.core.teleop.shaping.CommandShaper`) and published on ``/lbr/command/twist`` at
once; a timer republishes the latest command at ``rate_hz`` (100 Hz) for the robot's controller,
which expects a steady stream, and sends zero once no input has come for ``input_timeout`` s or
after an input that is not finite.  While a demonstration is recorded, every published command and
every ``/lbr/state/pose`` goes into its bag
(:class:`umanip_ros.core.teleop.recording.RecordingSession`): ``<output_dir>/<session>/demo_NNN``.
The space mouse's buttons start, stop and discard demonstrations
(``umanip_ros.core.teleop.spacenav.ButtonGestures``), and so do the services ``~/start_demo``,
``~/stop_demo`` and ``~/discard_demo`` (std_srvs/Trigger).

Threads: the input has a thread of its own that waits on the ``/spacenav/twist`` subscription alone
and relays each message as it comes, without an executor round per message (the executor never sees
that subscription). The timer, poses and buttons share one mutually exclusive callback group of the
executor, and a lock keeps the timer and the input thread apart.  Nothing on the relay's path
touches the disk: messages are queued for the session's writer thread.  The services run in a group
of their own, and ``~/stop_demo`` / ``~/discard_demo`` answer once the writer has closed (or
deleted) the bag, so a script can read the bag right after; they are coroutines that wait without
holding the executor, so the timer goes on meanwhile, also under the single-threaded executor of
``rclpy.spin``. On SIGINT / SIGTERM the demonstration in progress is closed as a complete bag;
after ``kill -9`` only it is lost.
"""

import gc
import sys
import threading
import time

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, Twist
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.callback_groups import CallbackGroup, MutuallyExclusiveCallbackGroup
from rclpy.exceptions import InvalidHandle
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Joy
from std_srvs.srv import Trigger

from umanip_ros.core.data.schema import (
    COMMAND_TOPIC, DEFAULT_STORAGE, POSE_FRAME, POSE_TOPIC, SPACENAV_JOY_TOPIC,
    SPACENAV_TWIST_TOPIC, TWIST_FIELDS)
from umanip_ros.core import checks
from umanip_ros.core.errors import DataError, UmanipError
from umanip_ros.core.teleop.spacenav import ButtonGestures
from umanip_ros.core.teleop.recording import RecordingSession
from umanip_ros.core.teleop.shaping import CommandHold, CommandShaper
from umanip_ros.nodes import convert
from umanip_ros.nodes.run import run_node

NODE_NAME = 'teleop_relay'
WARN_THROTTLE_S = 5.0
# The writer closes a bag in milliseconds; this only bounds a service call on a dead disk.
CLOSE_TIMEOUT_S = 30.0

#: The robot's command: reliable, only the newest matters (the FRI driver subscribes depth 1).
COMMAND_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
#: The input: reliable, and deep enough (1 s at 1 kHz) that an executor held up by a busy
#: machine catches up instead of dropping commands that would then be missing from the bag.
INPUT_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
#: Poses are a sensor stream (best effort), with a queue deep for the same reason (1 s).
POSE_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT,
                      history=HistoryPolicy.KEEP_LAST)
#: The input thread looks at its stop flag at least this often (ns).
INPUT_WAIT_NS = 100_000_000
#: GIL switch interval of the relay process (Python's default is 5 ms): when the writer thread
#: holds the GIL, a new input waits at most this long for the relay's thread.
SWITCH_INTERVAL_S = 0.0005

DEFAULTS = {
    'rate_hz': 100.0,
    'input_timeout': 0.1,
    'linear_scale': 1.0,
    'angular_scale': 1.0,
    'dead_band': 0.005,
    'max_linear': 0.1,
    'max_angular': 0.1,
    'axes': list(TWIST_FIELDS),
    'output_dir': 'umanip_demos',
    'session': '',
    'storage': DEFAULT_STORAGE,
}

DESCRIPTIONS = {
    'rate_hz': 'republish rate of /lbr/command/twist (Hz)',
    'input_timeout': 's without /spacenav/twist after which the command is zero',
    'linear_scale': 'm/s of command per unit of /spacenav/twist linear',
    'angular_scale': 'rad/s of command per unit of /spacenav/twist angular',
    'dead_band': 'input components below this magnitude count as zero (input units)',
    'max_linear': 'largest linear speed (norm) of the command, m/s',
    'max_angular': 'largest angular speed (norm) of the command, rad/s',
    'axes': 'twist fields passed on (vx vy vz wx wy wz); the others are zero',
    'output_dir': 'folder of the recording sessions (relative: to the working directory)',
    'session': 'session folder name; empty: session_<YYYYmmdd_HHMMSS>',
    'storage': 'bag storage: mcap or sqlite3',
}


class _NotByTheExecutor(CallbackGroup):
    """A callback group whose entities no executor waits on or calls: a thread of ours does."""

    def can_execute(self, entity):
        return False

    def beginning_execution(self, entity):
        return False

    def ending_execution(self, entity):
        pass


def _take_waiting(subscription):
    """The next message already queued on ``subscription``, or None; never waits.

    It takes the message the way rclpy's executor does before calling back
    (``Subscription.handle.take_message``).
    """
    try:
        with subscription.handle:
            taken = subscription.handle.take_message(subscription.msg_type, subscription.raw)
    except InvalidHandle:   # destroyed meanwhile (shutting down)
        return None
    return None if taken is None else taken[0]


class _NextRound:
    """Awaiting this suspends an rclpy task until the executor's next round of callbacks."""

    def __await__(self):
        yield


class TeleopRelay(Node):
    """The ``teleop_relay`` node; ``kwargs`` go to :class:`rclpy.node.Node` (context, ...)."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        p = {name: self.declare_parameter(
            name, default, ParameterDescriptor(description=DESCRIPTIONS[name], read_only=True)
        ).value for name, default in DEFAULTS.items()}
        self._period_s = 1.0 / checks.positive(p['rate_hz'], 'rate_hz')
        self._shaper = CommandShaper(p['linear_scale'], p['angular_scale'], p['dead_band'],
                                     p['max_linear'], p['max_angular'], p['axes'])
        self._hold = CommandHold(p['input_timeout'])
        self._session = RecordingSession(p['output_dir'], p['session'], p['storage'],
                                         log=self._log_line)
        self._gestures = ButtonGestures()
        self._was_fresh = False
        #: Counters for tests and the benchmark (read them, do not write them).
        self.stats = {'inputs': 0, 'bad_inputs': 0, 'published': 0, 'poses': 0, 'bad_poses': 0}

        relay = MutuallyExclusiveCallbackGroup()
        services = MutuallyExclusiveCallbackGroup()
        self._pub = self.create_publisher(Twist, COMMAND_TOPIC, COMMAND_QOS, callback_group=relay)
        # The input has a thread of its own (see _input_loop); the lock keeps it and the
        # timer apart.
        self._relay_lock = threading.Lock()
        self._twist_sub = self.create_subscription(Twist, SPACENAV_TWIST_TOPIC, self._on_twist,
                                                   INPUT_QOS, callback_group=_NotByTheExecutor())
        self.create_subscription(PoseStamped, POSE_TOPIC, self._on_pose, POSE_QOS,
                                 callback_group=relay)
        self.create_subscription(Joy, SPACENAV_JOY_TOPIC, self._on_joy, 10, callback_group=relay)
        self.create_timer(self._period_s, self._on_timer, callback_group=relay)
        for name, request in (('start_demo', self._session.start),
                              ('stop_demo', self._session.stop),
                              ('discard_demo', self._session.discard)):
            self.create_service(Trigger, f'~/{name}', self._service(name, request),
                                callback_group=services)
        self._stop = threading.Event()
        self._input_thread = threading.Thread(target=self._input_loop, name='relay-input',
                                              daemon=True)
        self._input_thread.start()
        self.get_logger().info(
            f'relaying {SPACENAV_TWIST_TOPIC} to {COMMAND_TOPIC} at {p["rate_hz"]:g} Hz; '
            'recording '
            f'session {self._session.path}')

    @property
    def session(self):
        """The :class:`RecordingSession` (for tests and tools)."""
        return self._session

    # -- the relay ----------------------------------------------------------------------------

    def _now_ns(self):
        return self.get_clock().now().nanoseconds

    def _send(self, command, t_ns):
        self._pub.publish(convert.array_to_twist(command))
        self.stats['published'] += 1
        self._session.record_command(t_ns, command)

    def _input_loop(self):
        """Relay every input as it arrives, in this thread, outside the executor.

        An rclpy executor round costs 0.2-0.3 ms of Python (it rebuilds its wait set from every
        entity of the node), more than relaying an input; at 1 kHz those rounds took 70 % of a
        core and queued inputs behind one another.  This thread waits on a wait set that holds
        the input subscription alone (as ``rclpy.wait_for_message`` does) and takes every
        message that is there.
        """
        sub = self._twist_sub
        try:
            wait_set = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, self.context.handle)
            while not self._stop.is_set():
                with sub.handle:
                    wait_set.clear_entities()
                    wait_set.add_subscription(sub.handle)
                    wait_set.wait(INPUT_WAIT_NS)
                msg = _take_waiting(sub)
                while msg is not None and not self._stop.is_set():
                    self._on_twist(msg)
                    msg = _take_waiting(sub)
        except (InvalidHandle, _rclpy.RCLError, _rclpy.InvalidHandle):
            return      # shutting down: the context or the subscription is gone

    def _on_twist(self, msg):
        with self._relay_lock:
            self._relay(msg)

    def _relay(self, msg):
        t_ns = self._now_ns()
        self.stats['inputs'] += 1
        try:
            command = self._shaper.shape(convert.twist_to_array(msg))
        except DataError as err:
            self.stats['bad_inputs'] += 1
            self._hold.clear()
            self.get_logger().warning(f'{SPACENAV_TWIST_TOPIC}: {err}; sending zero '
                                      f'({self.stats["bad_inputs"]} bad inputs so far)',
                                      throttle_duration_sec=WARN_THROTTLE_S)
            self._send(np.zeros(6), t_ns)
            return
        self._hold.update(t_ns, command)
        self._was_fresh = True
        self._send(command, t_ns)

    def _on_timer(self):
        with self._relay_lock:
            self._tick()

    def _tick(self):
        t_ns = self._now_ns()
        command, fresh = self._hold.current(t_ns)
        if self._was_fresh and not fresh:
            self.get_logger().info(f'no {SPACENAV_TWIST_TOPIC} for '
                                   f'{self._hold.watchdog.timeout_s:g} s: '
                                   'sending zero')
        self._was_fresh = fresh
        self._send(command, t_ns)

    def _on_pose(self, msg):
        if self._session.recording is None:
            return
        t_ns = self._now_ns()
        pose = convert.pose_to_array(msg)
        if not np.isfinite(pose).all() or msg.header.frame_id != POSE_FRAME:
            self.stats['bad_poses'] += 1
            self.get_logger().warning(
                f'{POSE_TOPIC}: not recording a pose with frame_id {msg.header.frame_id!r} '
                f'(expected {POSE_FRAME!r}) and values {pose.tolist()} (expected finite) '
                f'({self.stats["bad_poses"]} so far)', throttle_duration_sec=WARN_THROTTLE_S)
            return
        self.stats['poses'] += 1
        self._session.record_pose(t_ns, serialize_message(msg))

    def _on_joy(self, msg):
        gesture = self._gestures.update(msg.buttons)
        if gesture is not None:
            outcome = self._session.apply(gesture)
            self._log_line('info' if outcome.ok else 'warn', f'button {gesture}: '
                                                             f'{outcome.message}')

    # -- services ---------------------------------------------------------------------------

    def _service(self, name, request):
        async def callback(_request, response):
            outcome = request()
            response.success, response.message = outcome.ok, outcome.message
            if outcome.ok and outcome.done is not None:
                # Answer once the writer thread has finished the bag, without blocking the
                # executor: each _NextRound gives it back until the next round of callbacks.
                deadline = time.monotonic() + CLOSE_TIMEOUT_S
                while not outcome.done.done() and time.monotonic() < deadline:
                    await _NextRound()
                try:
                    response.message = str(outcome.done.result(timeout=0))
                except (UmanipError, OSError, TimeoutError) as err:
                    response.success, response.message = False, f'{outcome.message}; {err}'
            if not response.success:
                self._log_line('warn', f'~/{name}: {response.message}')
            elif outcome.done is None:
                # A finished stop or discard is logged by the writer thread already.
                self._log_line('info', f'~/{name}: {response.message}')
            return response
        return callback

    def _log_line(self, level, line):
        # One call per severity: rclpy refuses a call site whose severity changes.
        logger = self.get_logger()
        if level == 'error':
            logger.error(line)
        elif level == 'warn':
            logger.warning(line)
        else:
            logger.info(line)

    def destroy_node(self):
        """Close the demonstration in progress (a complete bag) before the node goes."""
        self._stop.set()
        self._input_thread.join(timeout=2 * INPUT_WAIT_NS / 1e9)
        outcome = self._session.close()
        if outcome is not None:
            self._log_line('info', f'shutting down: {outcome.message}')
        super().destroy_node()


def _spin(node):
    # Everything built so far (modules, the node) lives for the whole run: frozen, a full
    # garbage collection no longer walks it, which took tens of ms every ~0.5 s at 1 kHz.
    gc.freeze()
    rclpy.spin(node)


def main(args=None):
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    return run_node(TeleopRelay, NODE_NAME, args, spin=_spin)


if __name__ == '__main__':
    sys.exit(main())
