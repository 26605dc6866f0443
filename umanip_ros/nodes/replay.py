"""``replay``: publishes a recorded bag's topics with their original timing, then exits.

``ros2 bag play`` is not available as a wheel; this node stands in for it.  It plays ``bag_path``
once (or forever with ``loop``) at ``rate`` times the recorded speed, all topics or those in
``topics``, ``start_delay`` s after start-up.  Every message goes out as the CDR bytes it was
recorded as, on a reliable depth-10 publisher of its recorded type; a topic whose type is not
installed or not the Jazzy definition is skipped.  Timing: :class:`umanip_ros.core.data.replay.
Playback` and :class:`umanip_ros.core.pacing.Pacer`.  Details: ``docs/nodes_io.md``.
"""

import itertools
import os
import sys
import threading
import time

from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.task import Future

from umanip_ros.core import checks
from umanip_ros.core.data.replay import BagPlayback, Playback
from umanip_ros.core.data.schema import COMMAND_TOPIC
from umanip_ros.core.errors import ConfigError, UmanipError
from umanip_ros.core.pacing import paced, Pacer
from umanip_ros.nodes import convert
from umanip_ros.nodes.command_owner import CommandClaim
from umanip_ros.nodes.run import declare_parameters, defaults, run_node

NODE_NAME = 'replay'
REPLAY_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
WARN_THROTTLE_S = 5.0

PARAMETERS = {
    'bag_path': ('', 'the bag directory to play'),
    'rate': (1.0, 'speed factor: 2.0 plays twice as fast'),
    'loop': (False, 'start again after the last message, until stopped'),
    'start_delay': (1.0, 's between start-up and the first message (for discovery)'),
    'relay_node': ('/teleop_relay', f'relay to take the arm from while {COMMAND_TOPIC} plays; '
                                    'empty: none'),
    # No default: an empty list cannot carry its type in a parameter file.
    'topics': (Parameter.Type.STRING_ARRAY, 'topics to play; unset: every topic of the bag'),
}
DEFAULTS = defaults(PARAMETERS)


class BagReplayer(Node):
    """The ``replay`` node; ``kwargs`` go to :class:`rclpy.node.Node` (context, ...).

    Attributes
    ----------
    done : rclpy.task.Future
        Completed with the number of messages published when the playback ends.
    published : int
        Messages published so far.
    """

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        p = declare_parameters(self, PARAMETERS)
        topics = p['topics'] or []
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
                self._outputs[topic] = self.create_publisher(convert.message_class(msgtype),
                                                             topic, REPLAY_QOS)
            except ConfigError as err:
                if topic in topics:
                    raise ConfigError(f"parameter 'topics': cannot replay {topic}: {err}") from err
                self.get_logger().warning(f'skipping {topic}: {err}')
        if not self._outputs:
            raise ConfigError(f'{source.path}: none of its topics {sorted(source.topics)} can be '
                              'replayed')
        # Playing commands drives the arm: only once the relay has handed it over.
        self._claim = CommandClaim(self, p['relay_node']) if COMMAND_TOPIC in self._outputs \
            else None
        self.done = Future()
        self.published = 0
        self._stop = threading.Event()
        self.get_logger().info(
            f'replaying {source.path}: {sum(source.counts[t] for t in self._outputs)} '
            f'messages on {sorted(self._outputs)} over {self._playback.duration_s:.2f} s '
            f'(rate {self._playback.rate:g}{", looped" if self._playback.loop else ""}), '
            f'starting in {self._start_delay:g} s')
        # A thread of its own: each message waits for its due time, which a timer of the
        # executor could only approximate at its period.
        self._thread = threading.Thread(target=self._play, name='replay', daemon=True)
        self._thread.start()

    def _play(self):
        events = ((due, m) for due, m in self._playback.events() if m.topic in self._outputs)
        claimed, delay = False, self._start_delay
        try:
            # Open the bag and read its first message now: done after the claim, it made the
            # first message late and the next ones come in a burst.
            first = next(events, None)
            events = itertools.chain([] if first is None else [first], events)
            if self._claim is not None and not self._stop.wait(self._start_delay):
                claimed, message = self._claim.switch_blocking(True)
                if not claimed:
                    self.get_logger().error(f'not playing {COMMAND_TOPIC}: {message}')
                    return
                self.get_logger().info(message)
                delay = 0.0     # the recorded timing starts once the command topic is ours
            pacer = Pacer(time.monotonic() + delay)
            for message, shifted in paced(events, pacer, self._stop.wait):
                if shifted:
                    self.get_logger().warning(
                        f'fell behind the recorded timing; the rest of the playback is now '
                        f'{pacer.shift_s:.3f} s later ({pacer.stalls} stalls so far)',
                        throttle_duration_sec=WARN_THROTTLE_S)
                self._outputs[message.topic].publish(message.data)
                self.published += 1
            if not self._stop.is_set():
                self.get_logger().info(f'done: {self.published} messages published in '
                                       f'{time.monotonic() - pacer.start:.2f} s')
        except UmanipError as err:
            self.get_logger().error(f'playback stopped: {err}')
        finally:
            if claimed:
                self.get_logger().info(self._claim.switch_blocking(False)[1])
            self.done.set_result(self.published)

    def destroy_node(self):
        """Stop the playback, then the node."""
        self._stop.set()
        self._thread.join(timeout=5.0)
        super().destroy_node()


def main(args=None):
    return run_node(BagReplayer, NODE_NAME, args, done=lambda node: node.done)


if __name__ == '__main__':
    sys.exit(main())
