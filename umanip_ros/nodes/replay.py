"""``replay``: publishes a recorded bag's topics with their original timing.

``ros2 bag play`` is not available as a wheel; this node stands in for it.  It plays the bag at
``bag_path`` (a bag directory, MCAP or sqlite3) once, or forever with ``loop``, at ``rate`` times
the recorded speed, all topics or those listed in ``topics``, starting ``start_delay`` s after
start-up so that subscribers have been discovered; then it exits (code 0).  Use it to send a
demonstration's commands to the robot (``topics:=[/lbr/command/twist]``, simulated or real) or to
feed a recording to the other nodes.

Every message goes out exactly as it was recorded: its CDR bytes are published as a serialized
message (rclpy's ``Publisher.publish(bytes)``) on a publisher of the recorded type, so any type
whose Python message package is installed can be replayed (the bag schema's
``geometry_msgs/Twist`` and ``PoseStamped`` always are) and headers keep their recorded stamps,
like ``ros2 bag play``.  A topic whose type is not installed, or whose definition in the bag is
not the ROS 2 Jazzy one, is skipped with a warning (an error if ``topics`` names it).  Every
topic is published reliable with depth 10, which matches reliable and best-effort subscribers.
Timing (:class:`umanip_ros.core.data.replay.Playback`) follows the bag's log times on the steady
clock of this machine; if the player falls behind by more than 20 ms (a busy machine), the rest
of the playback is shifted later rather than sent in a burst, and a warning says so.  ``/clock``
is not published.
"""

import importlib
import os
import sys
import threading
import time

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.task import Future

from umanip_ros.core import checks
from umanip_ros.core.errors import ConfigError, UmanipError
from umanip_ros.core.data.replay import BagPlayback, Pacer, Playback
from umanip_ros.nodes.run import run_node

NODE_NAME = 'replay'
REPLAY_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
# A message later than this shifts the rest of the playback (see core.replay.Pacer).
MAX_LATE_S = 0.02
WARN_THROTTLE_S = 5.0

DEFAULTS = {
    'bag_path': '',
    'rate': 1.0,
    'loop': False,
    'start_delay': 1.0,
}
DESCRIPTIONS = {
    'bag_path': 'the bag directory to play',
    'topics': 'topics to play; unset: every topic of the bag',
    'rate': 'speed factor: 2.0 plays twice as fast',
    'loop': 'start again after the last message, until stopped',
    'start_delay': 's between start-up and the first message (for discovery)',
}


def message_class(msgtype):
    """The rclpy message class of a type name such as ``geometry_msgs/msg/Twist``."""
    package, _, name = msgtype.rpartition('/')
    try:
        return getattr(importlib.import_module(package.replace('/', '.')), name)
    except (ImportError, AttributeError, ValueError) as err:
        raise ConfigError(f'message type {msgtype} is not installed ({err})') from err


class BagReplayer(Node):
    """The ``replay`` node; ``kwargs`` go to :class:`rclpy.node.Node` (context, ...).

    Attributes
    ----------
    done : rclpy.task.Future
        Completed with the number of messages published when the playback ends.
    """

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        p = {name: self.declare_parameter(name, default, ParameterDescriptor(
            description=DESCRIPTIONS[name], read_only=True)).value
            for name, default in DEFAULTS.items()}
        # No default: an empty list cannot carry its type in a parameter file.
        topics = self.declare_parameter('topics', Parameter.Type.STRING_ARRAY, ParameterDescriptor(
            description=DESCRIPTIONS['topics'], read_only=True)).value or []
        if not p['bag_path']:
            raise ConfigError("parameter 'bag_path' is empty; expected a bag directory to play")
        self._start_delay = checks.non_negative(p['start_delay'], 'start_delay')
        source = BagPlayback(os.path.expanduser(p['bag_path']), topics)
        self._playback = Playback(source, p['rate'], p['loop'])
        self._outputs = {}  # topic -> publisher (rclpy's Node has a _publishers of its own)
        for topic, msgtype in source.topics.items():
            try:
                if topic in source.foreign:
                    raise ConfigError(f'{msgtype} in the bag is not the ROS 2 Jazzy definition')
                self._outputs[topic] = self.create_publisher(message_class(msgtype), topic,
                                                             REPLAY_QOS)
            except ConfigError as err:
                if topic in topics:
                    raise ConfigError(f"parameter 'topics': cannot replay {topic}: {err}") from err
                self.get_logger().warning(f'skipping {topic}: {err}')
        if not self._outputs:
            raise ConfigError(f'{source.path}: none of its topics {sorted(source.topics)} can be '
                              'replayed')
        self.done = Future()
        #: Messages published so far.
        self.published = 0
        self._stop = threading.Event()
        self.get_logger().info(
            f'replaying {source.path}: {sum(source.counts[t] for t in self._outputs)} '
            f'messages on {sorted(self._outputs)} over {self._playback.duration_s:.2f} s '
            f'(rate {self._playback.rate:g}{", looped" if self._playback.loop else ""}), '
            f'starting in {self._start_delay:g} s')
        self._thread = threading.Thread(target=self._play, name='replay', daemon=True)
        self._thread.start()

    def _play(self):
        # A thread of its own: each message waits for its due time, which a timer of the
        # executor could only approximate at its period.
        pacer = Pacer(time.monotonic() + self._start_delay, MAX_LATE_S)
        try:
            for due_s, message in self._playback.events():
                publisher = self._outputs.get(message.topic)
                if publisher is None:
                    continue
                stalls = pacer.stalls
                if self._stop.wait(pacer.delay(due_s, time.monotonic())):
                    break
                if pacer.stalls != stalls:
                    self.get_logger().warning(
                        f'fell behind the recorded timing; the rest of the playback is now '
                        f'{pacer.shift_s:.3f} s later ({pacer.stalls} stalls so far)',
                        throttle_duration_sec=WARN_THROTTLE_S)
                publisher.publish(message.data)
                self.published += 1
            else:
                self.get_logger().info(f'done: {self.published} messages published in '
                                       f'{time.monotonic() - pacer.start:.2f} s')
        except UmanipError as err:
            self.get_logger().error(f'playback stopped: {err}')
        finally:
            self.done.set_result(self.published)

    def destroy_node(self):
        """Stop the playback, then the node."""
        self._stop.set()
        self._thread.join(timeout=5.0)
        super().destroy_node()


def _until_done(node):
    rclpy.spin_until_future_complete(node, node.done)


def main(args=None):
    return run_node(BagReplayer, NODE_NAME, args, spin=_until_done)


if __name__ == '__main__':
    sys.exit(main())
