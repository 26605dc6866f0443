"""``scripted_teacher``: a scripted person on a space mouse (``/spacenav/twist`` and ``joy``)
steering on ``/lbr/state/pose``; ``~/start_demo``, ``~/status``.  The logic is
:func:`umanip_ros.core.teleop.teleoperator.scripted_cycle`'s.  See ``docs/nodes_sim.md``.
"""

import json
import sys

from geometry_msgs.msg import PoseStamped, Twist
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Joy
from std_msgs.msg import String
from std_srvs.srv import Trigger

from umanip_ros.core import checks
from umanip_ros.core.data.schema import POSE_TOPIC, SPACENAV_JOY_TOPIC, SPACENAV_TWIST_TOPIC
from umanip_ros.core.errors import UmanipError
from umanip_ros.core.task.scenario import load_scenario
from umanip_ros.core.teleop import spacenav
from umanip_ros.core.teleop.teleoperator import scripted_cycle
from umanip_ros.nodes import convert
from umanip_ros.nodes.qos import LATCHED
from umanip_ros.nodes.run import core_logger, declare_parameters, run_node

NODE_NAME = 'scripted_teacher'
PARAMETERS = {
    'scenario': ('one_obstacle', 'scenario name or file'),
    'seed': (-1, "route and noise seed; -1: the scenario's"),
    'demonstrations': (0, "per block of the route plan and for autostart; 0: the scenario's"),
    'autostart': (False, 'run the demonstrations back to back from start-up'),
    'first_index': (0, 'index of the first'),
    'sim_node': ('/iiwa_sim', 'simulator whose start_xy + reset put the arm at the start'),
    'poll_rate_hz': (100.0, 'driver poll rate (Hz)'),
    'linear_scale': (spacenav.LINEAR_SCALE, 'twist linear per normalised axis (driver)'),
    'command_scale': (spacenav.COMMAND_SCALE, "m/s at the robot per unit of twist (relay's)"),
    'full_scale': (spacenav.FULL_SCALE, 'counts per unit axis'),
    'max_counts': (spacenav.MAX_COUNTS, 'puck saturation (counts)'),
    'event_rate_hz': (50.0, 'mean device event rate while moving (Hz)'),
    'event_jitter': (0.4, 'relative jitter of the event intervals, [0, 1)'),
    'noise_counts': (3.0, 'axis noise std (counts)'),
    'static_period': (0.03, 's without events until the driver zeroes the output'),
    'button_hold_s': (0.15, 'button press length (s)'),
    'reaction_s': (0.3, 's between a button and moving or letting go and a button'),
    'timeout_s': (60.0, 'a demonstration still moving after this (s) is discarded'),
    'pause_s': (1.0, 's between demonstrations'),
    'settle_tolerance': (0.005, 'm from the start at which the arm counts as reset'),
    'settle_timeout': (5.0, 's to wait for the simulator and the reset before starting anyway'),
    'listen_timeout': (30.0, 's to wait for a listener (the relay) before pressing start anyway'),
}
# Which of them go to the space mouse, the hand (Operator) and the DemonstrationCycle.
MOUSE = ('linear_scale', 'command_scale', 'full_scale', 'max_counts', 'event_rate_hz',
         'event_jitter', 'noise_counts', 'static_period')
HAND = ('button_hold_s', 'reaction_s', 'timeout_s')
CYCLE = ('pause_s', 'settle_tolerance', 'settle_timeout', 'listen_timeout')


class ScriptedTeacherNode(Node):
    """The ``scripted_teacher`` node; ``kwargs`` go to :class:`rclpy.node.Node`."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        p = declare_parameters(self, PARAMETERS)
        n_demos = checks.integer(p['demonstrations'], 'demonstrations', low=0)
        self._cycle = scripted_cycle(
            load_scenario(p['scenario']), None if p['seed'] < 0 else p['seed'], n_demos or None,
            {k: p[k] for k in MOUSE}, {k: p[k] for k in HAND}, autostart=p['autostart'],
            first_index=p['first_index'], simulator=p['sim_node'], log=core_logger(self),
            **{k: p[k] for k in CYCLE})
        self._twist_pub = self.create_publisher(Twist, SPACENAV_TWIST_TOPIC, 10)
        self._joy_pub = self.create_publisher(Joy, SPACENAV_JOY_TOPIC, 10)
        self._status_pub = self.create_publisher(String, '~/status', LATCHED)
        self.create_subscription(PoseStamped, POSE_TOPIC, self._on_pose, qos_profile_sensor_data)
        self.create_service(Trigger, '~/start_demo', self._on_start_demo)
        sim = p['sim_node']   # '': no simulator to reset, and no clients
        self._set_params = sim and self.create_client(SetParameters, f'{sim}/set_parameters')
        self._reset = sim and self.create_client(Trigger, f'{sim}/reset')
        self.create_timer(1.0 / checks.positive(p['poll_rate_hz'], 'poll_rate_hz'), self._poll)
        self._publish_status()

    def _now_ns(self):
        return self.get_clock().now().nanoseconds

    def _on_pose(self, msg):
        self._cycle.pose(convert.time_to_ns(msg.header.stamp), convert.pose_to_array(msg))

    def _on_start_demo(self, _request, response):
        try:
            index, route = self._cycle.start(self._now_ns())
            response.success, response.message = True, f'demonstration {index}, route {route}'
        except UmanipError as err:
            response.success, response.message = False, str(err)
        self._publish_status()
        return response

    def _poll(self):
        ready = bool(self._reset) and self._set_params.service_is_ready() and \
            self._reset.service_is_ready()
        # Matched by the publishers: before, a press is lost however long the relay has run.
        heard = all(pub.get_subscription_count() for pub in (self._joy_pub, self._twist_pub))
        outputs, reset = self._cycle.poll(self._now_ns(), ready, heard)
        if reset:
            self._request_reset()
        for out in outputs:
            if out.twist is not None:
                self._twist_pub.publish(convert.array_to_twist(out.twist))
            self._joy_pub.publish(convert.arrays_to_joy(out.axes, out.buttons, self._now_ns()))
        self._publish_status()

    def _request_reset(self):
        # start_xy, then ~/reset: the simulator puts the arm at the planned start.
        xy = [float(v) for v in self._cycle.operator.start_xy]
        request = SetParameters.Request(parameters=[
            Parameter('start_xy', Parameter.Type.DOUBLE_ARRAY, xy).to_parameter_msg()])
        self._set_params.call_async(request).add_done_callback(self._on_params_set)

    def _on_params_set(self, future):
        result = future.result()
        if result is not None and result.results[0].successful:
            return self._reset.call_async(Trigger.Request()).add_done_callback(self._on_reset)
        reason = 'no reply' if result is None else result.results[0].reason
        self._reset_failed(f': start_xy not set ({reason})')

    def _on_reset(self, future):
        result = future.result()
        if result is not None and result.success:
            self._cycle.reset_done(self._now_ns())
            self._publish_status()
        else:
            reason = 'no reply' if result is None else result.message
            self._reset_failed(f'/reset failed ({reason})')

    def _reset_failed(self, why):
        self._cycle.reset_failed(f'{self._cycle.simulator}{why}', self._now_ns())
        self._publish_status()

    def _publish_status(self):
        status = self._cycle.status(self._now_ns())
        if status is not None:
            self._status_pub.publish(String(data=json.dumps(status)))


def main(args=None):
    return run_node(ScriptedTeacherNode, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
