"""``iiwa_sim``: the pybullet iiwa 7 (:class:`~umanip_ros.core.robot.world.IiwaWorld`) behind
the FRI driver's twist interface, and as faithful as the driver by default: ``/lbr/command/twist``
in, ``/lbr/joint_states`` out at ``rate_hz`` (reliable, as the joint_state_broadcaster).
Simulation only: contacts on ``/lbr/sim/contact``, ``~/reset``, ``~/restart_controller``, and
with ``publish_clock`` a thread that steps and publishes ``/clock``.  See ``docs/nodes_sim.md``.
"""

import sys

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, qos_profile_system_default
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from umanip_ros.core.data.schema import (
    CLOCK_TOPIC, COMMAND_TOPIC, CONTACT_TOPIC, JOINT_STATE_TOPIC)
from umanip_ros.core.errors import ConfigError, DataError
from umanip_ros.core.pacing import PacedThread
from umanip_ros.core.robot import iiwa7
from umanip_ros.core.robot.world import (
    control_period, IiwaWorld, SharedWorld, SIM_PARAMETERS, TIME_STEP, world_options)
from umanip_ros.nodes import convert
from umanip_ros.nodes.input_thread import NotByTheExecutor, take_waiting
from umanip_ros.nodes.run import core_logger, declare_parameters, refuse_bad_updates, run_node

NODE_NAME = 'iiwa_sim'
PARAMETERS = {**SIM_PARAMETERS, 'start_xy': (
    Parameter.Type.DOUBLE_ARRAY, 'flange (x, y) (m) of start-up and ~/reset; unset: start centre')}
# The message of the older driver's controller when it stops on a timeout.
STOPPED = 'No twist command received within {:.3f} s. Stopping the controller.'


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
        self._world, reached = SharedWorld.start(
            make_world, p['scenario'], self._start_xy(), p['contact_period'], p['seed'],
            time_step=TIME_STEP, control_period=period, **world_options(p))
        scenario = self._world.scenario
        refuse_bad_updates(self, {'start_xy': lambda xy: scenario.start_point(
            [] if xy is None else xy)})
        # One message of each kind, refilled every cycle: building them costs more than sending.
        self._joint_state = convert.arrays_to_joint_state(iiwa7.JOINT_NAMES, [], [], 0)
        self._joint_pub = self.create_publisher(type(self._joint_state), JOINT_STATE_TOPIC,
                                                qos_profile_system_default)
        self._contact_pub = self.create_publisher(DiagnosticArray, CONTACT_TOPIC, 10)
        self._clock_msg, self._clock_pub = Clock(), (self.create_publisher(
            Clock, CLOCK_TOPIC, QoSProfile(depth=10)) if self._publish_clock else None)
        # The cycle takes the newest command itself, as the driver's update reads its buffer:
        # no executor round (and no hand-over of the interpreter) per command.
        self._commands = self.create_subscription(Twist, COMMAND_TOPIC, lambda msg: None,
                                                  QoSProfile(depth=1),
                                                  callback_group=NotByTheExecutor())
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_service(Trigger, '~/restart_controller', self._on_restart)
        self._stepper, self._log = None, core_logger(self)
        if self._publish_clock:
            self._stepper = PacedThread(self._paced_cycle, lambda: self._world.time, self._rtf,
                                        'iiwa_sim_step').start()
        else:
            self.create_timer(period, self._cycle)
        clock = f'/clock at x{self._rtf:g}' if self._publish_clock else 'the node clock'
        self.get_logger().info(f'scenario {scenario.name}: flange at {np.round(reached, 4)} m, '
                               f'{p["rate_hz"]:g} Hz on {clock}; {self._world.describe()}')

    @property
    def sim(self):   # the IiwaWorld, for tests: hold the lock while using it
        return self._world.world

    @property
    def lock(self):
        return self._world.lock

    def _start_xy(self):
        return self.get_parameter_or('start_xy').value   # None while unset

    def _take_command(self):
        msg = take_waiting(self._commands)
        if msg is None:
            return
        try:
            self._world.command(convert.twist_to_array(msg))
        except DataError as err:
            self.get_logger().warning(f'{COMMAND_TOPIC}: ignoring a twist: {err}',
                                      throttle_duration_sec=2.0)

    def _on_reset(self, _request, response):
        response.success, response.message = self._world.reset_reply(
            self._start_xy(), self.get_parameter('reset_random').value)
        self._log('info' if response.success else 'error', response.message)
        return response

    def _on_restart(self, _request, response):
        self._world.restart_controller()
        response.success, response.message = True, 'twist controller active'
        return response

    def _cycle(self):
        """One control period: take the command, step, publish /clock, joint state, contacts."""
        self._take_command()
        sim_time, q, dq, contacts, stopped = self._world.step()
        stamp_ns = (int(round(sim_time * 1e9)) if self._publish_clock
                    else self.get_clock().now().nanoseconds)
        stamp = self._joint_state.header.stamp
        stamp.sec, stamp.nanosec = divmod(stamp_ns, 10 ** 9)
        if self._clock_pub is not None:
            self._clock_msg.clock = stamp
            self._clock_pub.publish(self._clock_msg)
        self._joint_state.position, self._joint_state.velocity = q.tolist(), dq.tolist()
        self._joint_pub.publish(self._joint_state)
        if contacts is not None:
            self._contact_pub.publish(convert.contacts_to_diagnostics(contacts, stamp_ns))
        if stopped:
            self.get_logger().error(STOPPED.format(self.sim.command_timeout))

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
