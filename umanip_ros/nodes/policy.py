"""``policy``: a saved policy drives the robot from the end-effector pose.

At ``rate_hz`` the latest ``/lbr/state/pose`` becomes a ``/lbr/command/twist`` through the policy
saved at ``model_path`` (:func:`umanip_ros.core.policy.load_policy`), clamped, and zero on a
stale, missing or bad pose (:class:`umanip_ros.core.robot.control.PolicyController`).
``~/enable`` (std_srvs/SetBool) and the ``enabled`` parameter switch it; while disabled it
publishes nothing, so another node may command the robot, and disabling sends one zero first.
Details: ``docs/nodes_io.md``.
"""

import os
import sys

from geometry_msgs.msg import PoseStamped, Twist
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_srvs.srv import SetBool

from umanip_ros.core import checks
from umanip_ros.core.data.schema import COMMAND_TOPIC, POSE_TOPIC
from umanip_ros.core.errors import ConfigError
from umanip_ros.core.policy import load_policy
from umanip_ros.core.robot.control import PolicyController, ZERO_TWIST
from umanip_ros.nodes import convert
from umanip_ros.nodes.run import declare_parameters, defaults, run_node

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
    'enabled': (True, 'command the robot (start-up state; ~/enable changes it)'),
}
DEFAULTS = defaults(PARAMETERS)
# What a status means for the log: the ones that send zero are warnings.
_ZERO_REASONS = {'no pose': 'no valid pose yet', 'stale': 'the pose is stale',
                 'bad action': 'the policy gave a non-finite action'}


class PolicyRunner(Node):
    """The ``policy`` node; ``policy`` replaces the one at ``model_path`` (e.g. a fake in tests),
    ``kwargs`` go to :class:`rclpy.node.Node` (context, ...)."""

    def __init__(self, policy=None, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        p = declare_parameters(self, PARAMETERS, writable=('enabled',))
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
                                            p['pose_timeout'])
        self._enabled = bool(p['enabled'])
        self._status = None
        #: Counters for tests (read them, do not write them).
        self.stats = {'published': 0, 'bad_poses': 0}
        self.add_post_set_parameters_callback(self._apply_parameters)
        self._pub = self.create_publisher(Twist, COMMAND_TOPIC, COMMAND_QOS)
        self.create_subscription(PoseStamped, POSE_TOPIC, self._on_pose, POSE_QOS)
        self.create_timer(period, self._on_timer)
        self.create_service(SetBool, '~/enable', self._on_enable)
        c = self._controller
        self.get_logger().info(
            f'{source}: {type(policy).__name__} from ({", ".join(c.state_names)}) of '
            f'{POSE_TOPIC} to ({", ".join(c.action_names)}) of {COMMAND_TOPIC} at '
            f'{p["rate_hz"]:g} Hz, at most {c.max_linear:g} m/s and {c.max_angular:g} rad/s; '
            + ('enabled' if self._enabled else 'disabled (call ~/enable)'))

    @property
    def enabled(self):
        return self._enabled

    def _on_pose(self, msg):
        problem = self._controller.pose(self.get_clock().now().nanoseconds,
                                        convert.pose_to_array(msg), msg.header.frame_id)
        if problem is not None:
            self.stats['bad_poses'] += 1
            self.get_logger().warning(f'{POSE_TOPIC}: ignoring a pose: {problem}; sending zero '
                                      f'({self.stats["bad_poses"]} so far)',
                                      throttle_duration_sec=WARN_THROTTLE_S)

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
                self.get_logger().warning(f'{_ZERO_REASONS[status]}: sending zero')
        self._status = status

    def _publish(self, command):
        self._pub.publish(convert.array_to_twist(command))
        self.stats['published'] += 1

    def _on_enable(self, request, response):
        # Through the parameter, so that ~/enable and `ros2 param set` are one switch; rclpy
        # refuses a value that is not a bool.
        result = self.set_parameters([Parameter('enabled', value=bool(request.data))])[0]
        response.success = result.successful
        response.message = ('enabled' if self._enabled else 'disabled') if result.successful \
            else result.reason
        return response

    def _apply_parameters(self, params):
        for param in params:
            if param.name == 'enabled' and bool(param.value) != self._enabled:
                self._enabled = bool(param.value)
                self._status = None
                if not self._enabled:
                    # Stop the robot now rather than after its command timeout.
                    self._publish(ZERO_TWIST)
                self.get_logger().info('enabled' if self._enabled else
                                       'disabled: sent zero, publishing nothing')


def main(args=None):
    return run_node(PolicyRunner, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
