"""``policy``: a saved policy drives the robot from the end-effector pose.

At ``rate_hz`` the latest ``/lbr/state/pose`` becomes a ``/lbr/command/twist`` through the policy
saved at ``model_path`` (:func:`umanip_ros.core.policy.load_policy`): its base-frame action with
the plane and the tool held, clamped, in the driver's frame, and zero on a stale, missing or bad
pose (:class:`umanip_ros.core.robot.control.PolicyController`).  It starts disabled; ``~/enable``
(std_srvs/SetBool) first takes the arm from the relay (:mod:`umanip_ros.nodes.command_owner`),
disabling sends one zero and gives it back; while disabled it publishes nothing.  Details:
``docs/nodes_io.md``.
"""

import os
import sys

from geometry_msgs.msg import PoseStamped, Twist
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_srvs.srv import SetBool

from umanip_ros.core import checks
from umanip_ros.core.data.schema import COMMAND_TOPIC, POSE_TOPIC
from umanip_ros.core.errors import ConfigError
from umanip_ros.core.policy import load_policy
from umanip_ros.core.robot.control import PolicyController, sender_options, ZERO_REASONS, \
    ZERO_TWIST
from umanip_ros.nodes import convert
from umanip_ros.nodes.command_owner import CommandClaim
from umanip_ros.nodes.run import declare_parameters, defaults, run_node, SENDER_PARAMETERS
from umanip_ros.nodes.throttle import WarnThrottle

NODE_NAME = 'policy'
WARN_THROTTLE_S = 5.0
COMMAND_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
POSE_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)

PARAMETERS = {
    'model_path': ('', 'saved policy folder (config.json + weights.safetensors)'),
    'rate_hz': (100.0, 'command rate (Hz)'),
    'max_linear': (0.1, 'largest linear speed (norm) of the command, m/s'),
    'max_angular': (0.1, 'largest angular speed (norm) of the command, rad/s'),
    'pose_timeout': (0.1, 'a pose older than this (s) gives a zero command'),
    'enabled': (False, 'command the robot from start-up (taking it from relay_node first)'),
    'relay_node': ('/teleop_relay', 'relay to take the arm from while enabled; empty: none'),
    **SENDER_PARAMETERS,
}
DEFAULTS = defaults(PARAMETERS)


class PolicyRunner(Node):
    """The ``policy`` node; ``policy`` replaces the one at ``model_path`` (e.g. a fake in tests),
    ``kwargs`` go to :class:`rclpy.node.Node` (context, ...)."""

    def __init__(self, policy=None, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        p = declare_parameters(self, PARAMETERS)
        self._throttled = WarnThrottle(self.get_logger(), WARN_THROTTLE_S)
        period = 1.0 / checks.positive(p['rate_hz'], 'rate_hz')
        source = 'the given policy'
        if policy is None:
            if not p['model_path']:
                raise ConfigError("parameter 'model_path' is empty; expected a saved policy "
                                  'folder (config.json + weights.safetensors), e.g. the policy/ '
                                  'folder of a curation')
            source = os.path.abspath(os.path.expanduser(p['model_path']))
            policy = load_policy(source)
        self._controller = PolicyController(policy, p['max_linear'], p['max_angular'],
                                            p['pose_timeout'], **sender_options(p))
        self._enabled, self._status, self._switching = False, None, False
        #: Counters for tests (read them, do not write them).
        self.stats = {'published': 0, 'bad_poses': 0}
        self._claim = CommandClaim(self, p['relay_node'])
        self._pub = self.create_publisher(Twist, COMMAND_TOPIC, COMMAND_QOS)
        self.create_subscription(PoseStamped, POSE_TOPIC, self._on_pose, POSE_QOS)
        self.create_timer(period, self._on_timer)
        self.create_service(SetBool, '~/enable', self._on_enable)
        self._start = self.create_timer(0.0, self._enable_at_start) if p['enabled'] else None
        c = self._controller
        self.get_logger().info(
            f'{source}: {type(policy).__name__} from ({", ".join(c.state_names)}) of '
            f'{POSE_TOPIC} to ({", ".join(c.action_names)}) of {COMMAND_TOPIC} at '
            f'{p["rate_hz"]:g} Hz, at most {c.max_linear:g} m/s and {c.max_angular:g} rad/s; '
            + ('enabling' if p['enabled'] else 'disabled (call ~/enable)'))

    @property
    def enabled(self):
        return self._enabled

    def _on_pose(self, msg):
        problem = self._controller.pose(self.get_clock().now().nanoseconds,
                                        convert.pose_to_array(msg), msg.header.frame_id)
        if problem is not None:
            self.stats['bad_poses'] += 1
            self._throttled(f'{POSE_TOPIC}: ignoring a pose: {problem}; sending zero '
                            f'({self.stats["bad_poses"]} so far)')

    def _on_timer(self):
        if not self._enabled:
            return
        command, status = self._controller.command(self.get_clock().now().nanoseconds)
        self._publish(command)
        # Log changes only: at 100 Hz a line per command would drown everything else.
        acting, was_acting = status in ('ok', 'clamped'), self._status in ('ok', 'clamped')
        if status != self._status and not (acting and was_acting):
            if acting:
                self.get_logger().info('pose received: commanding the robot')
            else:
                self.get_logger().warning(f'{ZERO_REASONS[status]}: sending zero')
        self._status = status

    def _publish(self, command):
        self._pub.publish(convert.array_to_twist(command))
        self.stats['published'] += 1

    async def _switch(self, on, wait_for_relay=False):
        """Enable (after taking the arm from the relay) or disable (then give it back)."""
        if on == self._enabled or self._switching:
            return not self._switching, 'busy switching' if self._switching else \
                ('enabled' if on else 'disabled')
        self._switching = True
        if not on:
            # Stop the robot now rather than after its command timeout, then hand it back.
            self._enabled, self._status = False, None
            self._publish(ZERO_TWIST)
        ok, message = await self._claim.switch(on, wait_for_relay)
        if ok and on:
            self._enabled, self._status = True, None
        self._switching = False
        self.get_logger().info(f'{"enabled" if self._enabled else "disabled"}: {message}')
        return ok, ('enabled' if self._enabled else 'disabled') + f' ({message})'

    async def _on_enable(self, request, response):
        response.success, response.message = await self._switch(bool(request.data))
        return response

    async def _enable_at_start(self):
        self._start.cancel()
        ok, message = await self._switch(True, wait_for_relay=True)
        if not ok:
            self.get_logger().error(f'not enabled: {message}')


def main(args=None):
    return run_node(PolicyRunner, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
