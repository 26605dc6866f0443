"""``scripted_teacher``: a scripted person demonstrating with a space mouse.

It publishes what the spacenav driver would while someone demonstrates: ``/spacenav/twist`` on
device events only (a jittered event process while the puck is pushed, noisy integer counts, one
zero message a static period after letting go) and ``/spacenav/joy`` with every twist and on each
button press: button 0 alone starts a demonstration, button 1 alone stops it, both discard it (see
:mod:`umanip_ros.core.teleop.spacenav`). It steers closed loop on ``/lbr/state/pose`` toward the
waypoints of the route it picked for the demonstration; routes, start points and the steering are
:class:`umanip_ros.core.teleop.teacher.ScriptedTeacher`'s, the sequence of presses and pushes is
:class:`umanip_ros.core.teleop.teleoperator.Operator`'s.  ``~/start_demo`` (std_srvs/Trigger)
starts the next demonstration; with ``autostart`` it runs ``demonstrations`` of them back to back.
Before each one it puts the arm at the planned start when a simulator is there: it sets the
simulator's ``start_xy`` parameter through ``<sim_node>/set_parameters``, calls
``<sim_node>/reset`` and waits for the pose to arrive there.  ``~/status`` (std_msgs/String, JSON,
latched) tells the demonstration index, route, state and counts.  Everything runs on the node's
clock, so with ``use_sim_time`` it follows a simulator's ``/clock``.
"""

import json
import sys

import numpy as np
from geometry_msgs.msg import PoseStamped, Twist
from rcl_interfaces.msg import ParameterDescriptor
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import Joy
from std_msgs.msg import String
from std_srvs.srv import Trigger

from umanip_ros.core.teleop import teleoperator as op
from umanip_ros.core.data.schema import POSE_TOPIC, SPACENAV_JOY_TOPIC, SPACENAV_TWIST_TOPIC
from umanip_ros.core.errors import ConfigError
from umanip_ros.core.task.scenario import load_scenario
from umanip_ros.core.teleop.spacenav import SpaceMouse
from umanip_ros.core.teleop.teacher import ScriptedTeacher
from umanip_ros.nodes import convert
from umanip_ros.nodes.run import run_node

NODE_NAME = 'scripted_teacher'
STATUS_PERIOD_S = 1.0
# Extra states of the node around the operator's: putting the arm at the start.
STATE_RESETTING = 'resetting'
STATE_SETTLING = 'settling'


def _param(description):
    return ParameterDescriptor(description=description, read_only=True)


class ScriptedTeacherNode(Node):
    """The ``scripted_teacher`` node; ``kwargs`` go to :class:`rclpy.node.Node`."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        declare = self.declare_parameter
        scenario = declare('scenario', 'one_obstacle', _param('scenario name or file')).value
        seed = declare('seed', -1, _param('route and noise seed; -1: the scenario\'s')).value
        n_demos = declare('demonstrations', 0, _param(
            'demonstrations per block of the route plan and for autostart; 0: the '
            'scenario\'s')).value
        self._autostart = declare('autostart', False, _param(
            'run the demonstrations back to back from start-up')).value
        self._next_index = declare('first_index', 0, _param('index of the first')).value
        self._sim_node = declare('sim_node', '/iiwa_sim', _param(
            'simulator node whose start_xy / reset put the arm at the start; "" for none')).value
        poll_rate_hz = declare('poll_rate_hz', 100.0, _param('driver poll rate (Hz)')).value
        mouse = dict(
            linear_scale=declare('linear_scale', 0.15, _param(
                'twist linear per normalised axis (driver linear_scale), m/s')).value,
            full_scale=declare('full_scale', 512.0, _param('counts per unit axis')).value,
            max_counts=declare('max_counts', 350, _param('puck saturation (counts)')).value,
            event_rate_hz=declare('event_rate_hz', 50.0, _param(
                'mean device event rate while moving (Hz)')).value,
            event_jitter=declare('event_jitter', 0.4, _param(
                'relative jitter of the event intervals, [0, 1)')).value,
            noise_counts=declare('noise_counts', 3.0, _param('axis noise std (counts)')).value,
            static_period=declare('static_period', 0.03, _param(
                's without events until the driver zeroes the output')).value)
        timing = dict(
            button_hold_s=declare('button_hold_s', 0.15, _param('button press length (s)')).value,
            reaction_s=declare('reaction_s', 0.3, _param(
                's between a button and moving or letting go and a button')).value,
            timeout_s=declare('timeout_s', 60.0, _param(
                'a demonstration still moving after this (s) is discarded')).value)
        self._pause_s = declare('pause_s', 1.0, _param('s between demonstrations')).value
        self._settle_tolerance = declare('settle_tolerance', 0.005, _param(
            'm from the start at which the arm counts as reset')).value
        self._settle_timeout = declare('settle_timeout', 5.0, _param(
            's to wait for the simulator and the reset before starting anyway')).value

        if not poll_rate_hz > 0:
            raise ConfigError(f'poll_rate_hz: expected a positive number, got {poll_rate_hz!r}')
        for name, value in (('demonstrations', n_demos), ('first_index', self._next_index)):
            if value < 0:
                raise ConfigError(f'{name}: expected an integer >= 0, got {value!r}')
        for name, value in (('pause_s', self._pause_s),
                            ('settle_tolerance', self._settle_tolerance),
                            ('settle_timeout', self._settle_timeout)):
            if not value > 0:
                raise ConfigError(f'{name}: expected a positive number, got {value!r}')
        self._scenario = load_scenario(scenario)
        teacher = ScriptedTeacher(self._scenario, seed=None if seed < 0 else seed,
                                  n_demonstrations=n_demos or None)
        self._demonstrations = teacher.n_demonstrations
        self._operator = op.Operator(
            teacher, SpaceMouse(seed=[teacher.seed, 0x6D6F757365], **mouse), **timing)

        self._xy = None
        self._pose_ns = -1
        self._phase = op.STATE_IDLE
        self._phase_since = None
        self._reset_ns = None
        self._await_start = False
        self._reset_pending = False
        self._completed = 0
        self._failed = 0
        self._remaining = self._demonstrations if self._autostart else 0
        self._next_start = None
        self._last_status = None
        self._last_status_ns = None

        self._twist_pub = self.create_publisher(Twist, SPACENAV_TWIST_TOPIC, 10)
        self._joy_pub = self.create_publisher(Joy, SPACENAV_JOY_TOPIC, 10)
        self._status_pub = self.create_publisher(
            String, '~/status', QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.create_subscription(PoseStamped, POSE_TOPIC, self._on_pose, qos_profile_sensor_data)
        self.create_service(Trigger, '~/start_demo', self._on_start_demo)
        self._set_params = self._reset = None
        if self._sim_node:
            self._set_params = self.create_client(SetParameters,
                                                  f'{self._sim_node}/set_parameters')
            self._reset = self.create_client(Trigger, f'{self._sim_node}/reset')
        self.create_timer(1.0 / poll_rate_hz, self._poll)
        self._publish_status(force=True)

    # -- inputs --------------------------------------------------------------------------------
    def _on_pose(self, msg):
        self._xy = convert.pose_to_array(msg)[:2]
        self._pose_ns = convert.time_to_ns(msg.header.stamp)

    def _on_start_demo(self, request, response):
        if self._busy():
            response.success = False
            response.message = (f'demonstration {self._operator.index} is {self._phase}; wait '
                                'for it to finish')
            return response
        index, route = self._start_next()
        response.success = True
        response.message = f'demonstration {index}, route {route}'
        return response

    # -- the demonstration cycle -----------------------------------------------------------------
    def _busy(self):
        return self._phase not in (op.STATE_IDLE, *op.FINISHED)

    def _now_s(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def _set_phase(self, phase):
        self._phase = phase
        self._phase_since = self._now_s()
        self._publish_status(force=True)

    def _start_next(self):
        index = self._next_index
        self._next_index += 1
        start, route = self._operator.begin(index)
        self.get_logger().info(f'demonstration {index}: route {route}, start '
                               f'{np.round(start, 4).tolist()}')
        self._await_start = self._set_params is not None
        self._reset_ns = None
        self._set_phase(STATE_RESETTING if self._await_start else STATE_SETTLING)
        return index, route

    def _request_reset(self):
        start = self._operator.start_xy
        request = SetParameters.Request()
        request.parameters = [Parameter('start_xy', Parameter.Type.DOUBLE_ARRAY,
                                        [float(start[0]), float(start[1])]).to_parameter_msg()]
        self._reset_pending = True
        self._set_params.call_async(request).add_done_callback(self._on_params_set)

    def _on_params_set(self, future):
        result = future.result()
        if result is None or not result.results[0].successful:
            reason = 'no reply' if result is None else result.results[0].reason
            self._give_up_reset(f'{self._sim_node}: start_xy not set ({reason})')
            return
        self._reset.call_async(Trigger.Request()).add_done_callback(self._on_reset)

    def _on_reset(self, future):
        result = future.result()
        if result is None or not result.success:
            self._give_up_reset(f'{self._sim_node}/reset failed '
                                f'({"no reply" if result is None else result.message})')
            return
        self._reset_pending = False
        self._reset_ns = self.get_clock().now().nanoseconds
        self._set_phase(STATE_SETTLING)

    def _give_up_reset(self, why):
        self.get_logger().warning(f'{why}; starting from where the arm is')
        self._reset_pending = False
        self._await_start = False
        self._set_phase(STATE_SETTLING)

    def _settled(self, now):
        if self._xy is None:
            return False
        if not self._await_start:
            return True
        if self._pose_ns >= self._reset_ns and \
                np.linalg.norm(self._xy - self._operator.start_xy) <= self._settle_tolerance:
            return True
        if now - self._phase_since > self._settle_timeout:
            self.get_logger().warning(
                f'the arm is not at the start {np.round(self._operator.start_xy, 4).tolist()} '
                f'after {self._settle_timeout} s; starting from {np.round(self._xy, 4).tolist()}')
            return True
        return False

    def _poll(self):
        now = self._now_s()
        if self._phase == STATE_RESETTING and not self._reset_pending:
            if self._set_params.service_is_ready() and self._reset.service_is_ready():
                self._request_reset()
            elif now - self._phase_since > self._settle_timeout:
                self._give_up_reset(f'no simulator at {self._sim_node}')
        if self._phase == STATE_SETTLING and self._settled(now):
            self._operator.go(now)
        if not self._busy():
            self._maybe_autostart(now)
        for out in self._operator.poll(now, self._xy):
            stamp = self.get_clock().now().nanoseconds
            if out.twist is not None:
                self._twist_pub.publish(convert.array_to_twist(out.twist))
            self._joy_pub.publish(convert.arrays_to_joy(out.axes, out.buttons, stamp))
        self._track_operator()
        self._publish_status()

    def _maybe_autostart(self, now):
        if self._remaining <= 0 or self._xy is None:
            return
        if self._next_start is None:
            self._next_start = now if self._phase == op.STATE_IDLE else now + self._pause_s
        if now >= self._next_start:
            self._next_start = None
            self._remaining -= 1
            self._start_next()

    def _track_operator(self):
        state = self._operator.state
        if state in (op.STATE_IDLE, op.STATE_READY) or state == self._phase:
            return
        if state == op.STATE_DONE:
            self._completed += 1
            self.get_logger().info(f'demonstration {self._operator.index} done')
        elif state == op.STATE_FAILED:
            self._failed += 1
            self.get_logger().warning(f'demonstration {self._operator.index} timed out; '
                                      'discarded')
        self._set_phase(state)

    def _publish_status(self, force=False):
        status = {'state': self._phase, 'index': self._operator.index,
                  'route': self._operator.route,
                  'start_xy': (None if self._operator.start_xy is None
                               else [round(float(v), 5) for v in self._operator.start_xy]),
                  'completed': self._completed, 'failed': self._failed,
                  'remaining': self._remaining, 'demonstrations': self._demonstrations}
        now_ns = self.get_clock().now().nanoseconds
        if not force and status == self._last_status and self._last_status_ns is not None and \
                now_ns - self._last_status_ns < STATUS_PERIOD_S * 1e9:
            return
        self._last_status, self._last_status_ns = status, now_ns
        self._status_pub.publish(String(data=json.dumps(status)))


def main(args=None):
    return run_node(ScriptedTeacherNode, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
