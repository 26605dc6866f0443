"""``policy``: a saved policy drives the robot from the end-effector pose.

At ``rate_hz`` the latest ``/lbr/state/pose`` becomes a ``/lbr/command/twist`` through the policy
saved at ``model_path`` (:func:`umanip_ros.core.policy.load_policy`): its base-frame action with
the plane and the tool held, clamped, in the driver's frame, and zero on a stale, missing or bad
pose (:class:`umanip_ros.core.robot.control.PolicyController`).  It starts disabled; ``~/enable``
(std_srvs/SetBool) first takes the arm from the relay (:mod:`umanip_ros.nodes.command_owner`),
disabling sends one zero and gives it back; while disabled it publishes nothing, and a new
``model_path`` replaces the policy.  The poses (as bytes), the ticks and, on sim time, ``/clock``
have a thread of their own (:mod:`.input_thread`).  Details: ``docs/nodes_io.md``.
"""

import os
import sys

from geometry_msgs.msg import PoseStamped, Twist
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_srvs.srv import SetBool

from umanip_ros.core import checks
from umanip_ros.core.data.cdr import twist_to_cdr
from umanip_ros.core.data.schema import COMMAND_TOPIC, POSE_TOPIC
from umanip_ros.core.policy import load_policy
from umanip_ros.core.robot.control import PolicyController, PolicyGate, sender_options
from umanip_ros.nodes import wire
from umanip_ros.nodes.command_owner import CommandClaim
from umanip_ros.nodes.input_thread import InputThread
from umanip_ros.nodes.run import (
    clock_ns, core_logger, declare_parameters, defaults, refuse_bad_updates, run_node,
    SENDER_PARAMETERS)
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
    """The ``policy`` node; ``policy`` (a fake in tests) replaces the one at ``model_path``."""

    def __init__(self, policy=None, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        p = declare_parameters(self, PARAMETERS, writable=('model_path',))
        self._throttled = WarnThrottle(self.get_logger(), WARN_THROTTLE_S)
        period = 1.0 / checks.positive(p['rate_hz'], 'rate_hz')
        self._limits = (p['max_linear'], p['max_angular'], p['pose_timeout']), sender_options(p)
        self._gate = PolicyGate(self._load(p['model_path'], policy), self._publish)
        self._switching = False
        self.stats = {'published': 0, 'bad_poses': 0}   # counters for tests (read only)
        self._claim = CommandClaim(self, p['relay_node'])
        self._pub = self.create_publisher(Twist, COMMAND_TOPIC, COMMAND_QOS)
        self._now, self._log = clock_ns(self), core_logger(self)
        self._input = InputThread(self, name='policy-input')
        self._input.subscribe(PoseStamped, POSE_TOPIC, self._on_pose, POSE_QOS, raw=True)
        self._input.timer(period, self._on_timer)
        self._input.take_clock()
        self.create_service(SetBool, '~/enable', self._on_enable)
        self._start = self.create_timer(0.0, self._enable_at_start) if p['enabled'] else None
        refuse_bad_updates(self, {'model_path': self._swap})
        self._input.start()
        state = 'enabling' if p['enabled'] else 'disabled (call ~/enable)'
        self._describe(p['model_path'] if policy is None else 'the given policy',
                       f', at {p["rate_hz"]:g} Hz; {state}')

    enabled = property(lambda self: self._gate.enabled)

    def _load(self, model_path, policy=None):
        """The controller of ``policy``, or of the policy saved at ``model_path``."""
        if policy is None:
            if not model_path:
                checks.fail('model_path', 'a saved policy folder (config.json + '
                            'weights.safetensors), e.g. the policy/ folder of a curation', '')
            policy = load_policy(os.path.abspath(os.path.expanduser(model_path)))
        limits, options = self._limits
        return PolicyController(policy, *limits, **options)

    def _swap(self, model_path):
        """A new ``model_path`` (refused while enabled): its policy drives from now on."""
        self._gate.swap(lambda: self._load(model_path))
        self._describe(model_path, '; disabled')

    def _describe(self, source, more=''):
        self.get_logger().info(f'{source}: {self._gate.controller.describe()}{more}')

    def _on_pose(self, data):
        problem = self._gate.pose(self._now(), *wire.pose_stamped_from_bytes(data)[:2])
        if problem is not None:
            self.stats['bad_poses'] += 1
            self._throttled(f'{POSE_TOPIC}: ignoring a pose: {problem}; sending zero '
                            f'({self.stats["bad_poses"]} so far)')

    def _on_timer(self):
        change = self._gate.tick(self._now())
        if change is not None:
            self._log(*change)

    def _publish(self, command):
        self._pub.publish(twist_to_cdr(command))
        self.stats['published'] += 1

    async def _switch(self, on, wait_for_relay=False):
        """Enable (after taking the arm from the relay) or disable (then give it back)."""
        if on == self.enabled or self._switching:
            return not self._switching, 'busy switching' if self._switching else \
                ('enabled' if on else 'disabled')
        self._switching = True
        if not on:
            self._gate.enable(False)   # stop the robot now, then hand it back
        ok, message = await self._claim.switch(on, wait_for_relay)
        if ok and on:
            self._gate.enable(True)
        self._switching = False
        self.get_logger().info(f'{"enabled" if self.enabled else "disabled"}: {message}')
        return ok, ('enabled' if self.enabled else 'disabled') + f' ({message})'

    async def _on_enable(self, request, response):
        response.success, response.message = await self._switch(bool(request.data))
        return response

    async def _enable_at_start(self):
        self._start.cancel()
        ok, message = await self._switch(True, wait_for_relay=True)
        if not ok:
            self.get_logger().error(f'not enabled: {message}')

    def destroy_node(self):
        self._input.stop()
        return super().destroy_node()


def main(args=None):
    return run_node(PolicyRunner, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
