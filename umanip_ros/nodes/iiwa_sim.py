"""``iiwa_sim``: the pybullet iiwa 7 (:class:`~umanip_ros.core.robot.world.IiwaWorld`) behind
the FRI driver's twist interface: ``/lbr/command/twist`` in, ``/lbr/joint_states`` out at
``rate_hz``.  Simulation only: contacts on ``/lbr/sim/contact``, ``~/reset``, and with
``publish_clock`` a thread that steps and publishes ``/clock``.  See ``docs/nodes_sim.md``.
"""

import sys

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from umanip_ros.core.data.schema import (
    CLOCK_TOPIC, COMMAND_TOPIC, CONTACT_TOPIC, JOINT_STATE_TOPIC)
from umanip_ros.core.errors import ConfigError, DataError, UmanipError
from umanip_ros.core.pacing import PacedThread
from umanip_ros.core.robot import iiwa7
from umanip_ros.core.robot.world import control_period, IiwaWorld, SharedWorld, TIME_STEP
from umanip_ros.core.task.scenario import load_scenario
from umanip_ros.nodes import convert
from umanip_ros.nodes.run import declare_parameters, refuse_bad_updates, run_node

NODE_NAME = 'iiwa_sim'
PARAMETERS = {
    'scenario': ('one_obstacle', 'scenario name (config/scenarios) or path to a scenario file'),
    'rate_hz': (100.0, 'control and joint-state rate (Hz)'),
    'max_linear': (0.1, 'commanded linear speed limit (m/s)'),
    'max_angular': (0.1, 'commanded angular speed limit (rad/s)'),
    'command_timeout': (0.2, 's without a command until zero'),
    'start_xy': (Parameter.Type.DOUBLE_ARRAY, 'flange (x, y) in lbr_link_0 (m) for start-up '
                                              'and ~/reset; unset: the start region centre'),
    'reset_random': (False, '~/reset draws the start from the start region'),
    'seed': (0, 'seed of the reset_random draws'),
    'real_time_factor': (1.0, 'sim time / wall time with publish_clock; <= 0: unpaced'),
    'publish_clock': (False, 'own the time: step in a thread, publish /clock'),
    'contact_period': (1.0, 's between repeated contact reports'),
}


class IiwaSimulator(Node):
    """The ``iiwa_sim`` node; ``make_world(scenario, **options)`` builds the world, ``kwargs`` go
    to :class:`rclpy.node.Node` (context, parameter overrides)."""

    def __init__(self, make_world=IiwaWorld.from_scenario, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        p = declare_parameters(self, PARAMETERS, writable=('start_xy', 'reset_random'))
        period = control_period(p['rate_hz'])
        self._rtf, self._publish_clock = p['real_time_factor'], p['publish_clock']
        if self._rtf != 1.0 and not self._publish_clock:
            raise ConfigError(f'real_time_factor: {self._rtf!r} needs publish_clock: true (other '
                              'nodes can only follow a faster clock on /clock)')
        self._scenario = load_scenario(p['scenario'])
        self._world = SharedWorld(make_world(
            self._scenario, time_step=TIME_STEP, control_period=period,
            max_linear=p['max_linear'], max_angular=p['max_angular'],
            command_timeout=p['command_timeout']), self._scenario, p['contact_period'], p['seed'])
        try:
            _, reached = self._world.reset(self._start_xy())
        except ConfigError as err:
            self._world.close()
            raise ConfigError(f'start_xy: {err}') from err
        refuse_bad_updates(self, {'start_xy': lambda xy: self._scenario.start_point(
            [] if xy is None else xy)})
        self._joint_pub = self.create_publisher(JointState, JOINT_STATE_TOPIC,
                                                qos_profile_sensor_data)
        self._contact_pub = self.create_publisher(DiagnosticArray, CONTACT_TOPIC, 10)
        self._clock_pub = (self.create_publisher(Clock, CLOCK_TOPIC, QoSProfile(depth=10))
                           if self._publish_clock else None)
        self.create_subscription(Twist, COMMAND_TOPIC, self._on_twist, QoSProfile(depth=1))
        self.create_service(Trigger, '~/reset', self._on_reset)
        self._stepper = None
        if self._publish_clock:
            self._stepper = PacedThread(self._paced_cycle, lambda: self._world.time, self._rtf,
                                        'iiwa_sim_step').start()
        else:
            self.create_timer(period, self._cycle)
        clock = f'/clock at x{self._rtf:g}' if self._publish_clock else 'the node clock'
        self.get_logger().info(f'scenario {self._scenario.name}: flange at '
                               f'{np.round(reached, 4)} m, {p["rate_hz"]:g} Hz on {clock}')

    @property
    def sim(self):
        """The :class:`IiwaWorld` (for tests: hold :attr:`lock` while using it)."""
        return self._world.world

    @property
    def lock(self):
        return self._world.lock

    def _start_xy(self):
        return self.get_parameter_or('start_xy').value   # None while unset

    def _on_twist(self, msg):
        try:
            self._world.command(convert.twist_to_array(msg))
        except DataError as err:
            self.get_logger().warning(f'{COMMAND_TOPIC}: ignoring a twist: {err}',
                                      throttle_duration_sec=2.0)

    def _on_reset(self, _request, response):
        try:
            xy, reached = self._world.reset(self._start_xy(),
                                            self.get_parameter('reset_random').value)
        except UmanipError as err:
            response.success, response.message = False, f'reset failed: {err}'
            self.get_logger().error(response.message)
            return response
        response.success, response.message = True, f'reset to [{xy[0]:.4f}, {xy[1]:.4f}]'
        self.get_logger().info(f'{response.message}: flange at {np.round(reached, 4)} m')
        return response

    def _cycle(self):
        """One control period: step, then publish /clock, the joint state and contacts."""
        sim_time, q, dq, contacts = self._world.step()
        stamp_ns = (int(round(sim_time * 1e9)) if self._publish_clock
                    else self.get_clock().now().nanoseconds)
        if self._clock_pub is not None:
            self._clock_pub.publish(convert.ns_to_clock(stamp_ns))
        self._joint_pub.publish(convert.arrays_to_joint_state(iiwa7.JOINT_NAMES, q, dq, stamp_ns))
        if contacts is not None:
            self._contact_pub.publish(convert.contacts_to_diagnostics(contacts, stamp_ns))

    def _paced_cycle(self):
        try:
            self._cycle()
        except _rclpy.RCLError:
            if self.context.ok():   # else shut down (Ctrl-C) during a publish: the loop is over
                raise
        return self.context.ok()

    def destroy_node(self):
        if self._stepper is not None:
            self._stepper.stop()
        self._world.close()
        return super().destroy_node()


def main(args=None):
    return run_node(IiwaSimulator, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
