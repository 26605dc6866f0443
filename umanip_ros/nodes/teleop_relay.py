"""``teleop_relay``: ``/spacenav/twist`` drives ``/lbr/command/twist``; demonstrations recorded.

The logic is :class:`umanip_ros.core.teleop.relay.Relay`'s; the inputs, poses and ticks have a
thread of their own (:mod:`umanip_ros.nodes.input_thread`), the buttons and ``~/start_demo``,
``~/stop_demo``, ``~/discard_demo`` record, ``command_owner`` hands the arm to another source
and back.  See ``docs/nodes_io.md``.
"""

import sys

from geometry_msgs.msg import PoseStamped, Twist
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Joy
from std_srvs.srv import Trigger

from umanip_ros.core import checks
from umanip_ros.core.data.cdr import twist_to_cdr
from umanip_ros.core.data.schema import (
    BASE_FRAME, COMMAND_TOPIC, EE_FRAME, POSE_TOPIC, SPACENAV_JOY_TOPIC, SPACENAV_TWIST_TOPIC)
from umanip_ros.core.robot.control import ZERO_REASONS
from umanip_ros.core.teleop.relay import PARAMETERS as RELAY_PARAMETERS, relay_from_parameters
from umanip_ros.nodes import qos, wire
from umanip_ros.nodes.executor import until_done
from umanip_ros.nodes.input_thread import InputThread
from umanip_ros.nodes.run import (
    clock_ns, core_logger, declare_parameters, refuse_bad_updates, run_node, SENDER_PARAMETERS)
from umanip_ros.nodes.throttle import WarnThrottle

NODE_NAME = 'teleop_relay'
WARN_THROTTLE_S = 5.0
# The writer closes a bag in milliseconds; this only bounds a service call on a dead disk.
CLOSE_TIMEOUT_S = 30.0
# Commands reliable depth 1, like the FRI driver's subscription.  The input and the poses 1 s deep,
# so that a relay held up by a busy machine catches up instead of losing them from the bag.  One
# subscription takes the poses for the hold and the bag: after a hold-up, the hold works through
# the queued poses (one a round, among the inputs) and is current again within a few rounds.
COMMAND_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
INPUT_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
POSE_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
#: GIL switch interval (Python's default 5 ms): the longest a new input waits for the writer.
SWITCH_INTERVAL_S = 0.0005
PARAMETERS = {**RELAY_PARAMETERS, **SENDER_PARAMETERS}


class TeleopRelay(Node):
    """The ``teleop_relay`` node; ``kwargs`` go to :class:`rclpy.node.Node` (context, ...)."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        p = declare_parameters(self, PARAMETERS, writable=('command_owner',))
        period = 1.0 / checks.positive(p['rate_hz'], 'rate_hz')
        self._log = core_logger(self)
        self._throttled = WarnThrottle(self.get_logger(), WARN_THROTTLE_S)
        relay_group = MutuallyExclusiveCallbackGroup()
        self._pub = self.create_publisher(Twist, COMMAND_TOPIC, COMMAND_QOS,
                                          callback_group=relay_group)
        self._relay = relay_from_parameters(
            p, lambda v: self._pub.publish(twist_to_cdr(v)),
            clock_ns(self), self._log,
            offered_qos=lambda: qos.offered_qos(self, (COMMAND_TOPIC, POSE_TOPIC)))
        self._relay.hand_over(p['command_owner'])
        refuse_bad_updates(self, {'command_owner': self._relay.hand_over})
        # Inputs, poses and ticks in a thread of their own, inputs and poses as bytes: their
        # numbers unpacked, no message object (core/data/cdr.py), a pose recorded as received;
        # the executor has buttons and services.
        self._input = InputThread(self, name='relay-input')
        self._input.subscribe(Twist, SPACENAV_TWIST_TOPIC, self._on_twist, INPUT_QOS, raw=True)
        self._input.subscribe(PoseStamped, POSE_TOPIC, self._on_pose, POSE_QOS, raw=True)
        self._input.timer(period, self._on_timer)
        self.create_subscription(Joy, SPACENAV_JOY_TOPIC, self._on_joy, 10,
                                 callback_group=relay_group)
        services, session = MutuallyExclusiveCallbackGroup(), self.session
        for name, request in (('start_demo', session.start), ('stop_demo', session.stop),
                              ('discard_demo', session.discard)):
            self.create_service(Trigger, f'~/{name}', self._service(name, request),
                                callback_group=services)
        self._input.start()
        frame = EE_FRAME if p['twist_in_tip_frame'] else BASE_FRAME
        self.get_logger().info(f'relaying {SPACENAV_TWIST_TOPIC} ({", ".join(p["axes"])}) to '
                               f'{COMMAND_TOPIC} in {frame} at {p["rate_hz"]:g} Hz; recording '
                               f'session {session.path}')

    @property
    def session(self):
        return self._relay.session

    stats = property(lambda self: self._relay.stats)   # counters (Relay.stats) for the tests

    def _warn(self, topic, problem):
        if problem is not None:
            self._throttled(f'{topic}: {problem}')

    def _on_twist(self, data):
        self._warn(SPACENAV_TWIST_TOPIC, self._relay.input(wire.twist_from_bytes(data)))

    def _on_timer(self):
        if self._relay.tick():
            self.get_logger().info(f'no {SPACENAV_TWIST_TOPIC} for '
                                   f'{self._relay.hold.watchdog.timeout_s:g} s: sending zero')
        if self._relay.status in ZERO_REASONS:
            self._warn(POSE_TOPIC, f'{ZERO_REASONS[self._relay.status]}: sending zero')

    def _on_pose(self, data):
        self._warn(POSE_TOPIC, self._relay.pose(*wire.pose_stamped_from_bytes(data)))

    def _on_joy(self, msg):
        done = self._relay.buttons(msg.buttons)
        if done is not None:
            gesture, outcome = done
            self._log('info' if outcome.ok else 'warn', f'button {gesture}: {outcome.message}')

    def _service(self, name, request):
        async def callback(_request, response):
            outcome = request()
            # Answer once the writer thread has finished the bag, so a script can read it next.
            await until_done(outcome.done, CLOSE_TIMEOUT_S, self.executor.wake)
            response.success, response.message = outcome.reply()
            if not response.success:
                self._log('warn', f'~/{name}: {response.message}')
            elif outcome.done is None:
                # A finished stop or discard is logged by the writer thread already.
                self._log('info', f'~/{name}: {response.message}')
            return response
        return callback

    def destroy_node(self):
        """Close the demonstration in progress (a complete bag) before the node goes."""
        self._input.stop()
        outcome = self.session.close()
        if outcome is not None:
            self.get_logger().info(f'shutting down: {outcome.message}')
        super().destroy_node()


def main(args=None):
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    return run_node(TeleopRelay, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
