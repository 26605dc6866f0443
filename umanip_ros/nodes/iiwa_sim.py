"""``iiwa_sim``: the pybullet iiwa 7 behind the KUKA FRI driver's twist interface.

It stands in for lbr_fri_ros2_stack with its twist controller: it takes ``/lbr/command/twist``
(reliable, depth 1; zero after ``command_timeout`` s without a command) and publishes
``/lbr/joint_states`` (joints lbr_A1..lbr_A7) at ``rate_hz``, stamped with the node's clock; all
the arithmetic is :class:`umanip_ros.core.robot.world.IiwaWorld`'s.  Simulation-only extras: the
arm's contacts with the table and the obstacles on ``/lbr/sim/contact`` (a DiagnosticArray, see
:func:`umanip_ros.nodes.convert.contacts_to_diagnostics`; sent on every change and every
``contact_period`` s), a ``~/reset`` service (std_srvs/Trigger) that puts the flange at
``start_xy`` (settable with set_parameters before the call), at a point drawn from the
scenario's start region (``reset_random``) or at its centre, and ``/clock``.  By default it
behaves like the real driver: a timer on the node's clock steps the simulation once per period
and there is no ``/clock``.  With ``publish_clock`` it owns time instead: a thread steps the
simulation, publishes ``/clock`` (the simulation's time) before each joint state, and paces
itself to ``real_time_factor`` (0 or less: as fast as it can), so nodes with ``use_sim_time``
run faster than real time.  Either way one period is one controller update and a fixed number
of physics steps, so the same commands at the same sim times give the same motion.
"""

import sys
import threading
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.exceptions import ParameterUninitializedException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from umanip_ros.core.data.schema import (
    CLOCK_TOPIC, COMMAND_TOPIC, CONTACT_TOPIC, JOINT_STATE_TOPIC)
from umanip_ros.core.robot import iiwa7
from umanip_ros.core.errors import ConfigError, UmanipError
from umanip_ros.core.task.scenario import load_scenario
from umanip_ros.core.robot.world import IiwaWorld
from umanip_ros.nodes import convert
from umanip_ros.nodes.run import run_node

NODE_NAME = 'iiwa_sim'
# Physics step of the simulator (s); the control period must be a whole number of them.
TIME_STEP = 0.002
# Behind real time by more than this (s of wall time), the paced loop stops trying to catch up.
MAX_LAG_S = 0.25
RCLError = _rclpy.RCLError


def _read_only(description):
    return ParameterDescriptor(description=description, read_only=True)


class IiwaSimulator(Node):
    """The ``iiwa_sim`` node; ``kwargs`` go to :class:`rclpy.node.Node` (context, overrides)."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        scenario = self.declare_parameter(
            'scenario', 'one_obstacle',
            _read_only('scenario name (config/scenarios) or path to a scenario file')).value
        rate_hz = self.declare_parameter(
            'rate_hz', 100.0, _read_only('control and joint-state rate (Hz)')).value
        max_linear = self.declare_parameter(
            'max_linear', 0.1, _read_only('commanded linear speed limit (m/s)')).value
        max_angular = self.declare_parameter(
            'max_angular', 0.1, _read_only('commanded angular speed limit (rad/s)')).value
        command_timeout = self.declare_parameter(
            'command_timeout', 0.2, _read_only('s without a command until zero')).value
        self.declare_parameter(
            'start_xy', Parameter.Type.DOUBLE_ARRAY,
            ParameterDescriptor(description='flange (x, y) in lbr_link_0 (m) for start-up and '
                                            '~/reset; unset: the start region centre'))
        self.declare_parameter(
            'reset_random', False,
            ParameterDescriptor(description='~/reset draws the start from the start region'))
        seed = self.declare_parameter(
            'seed', 0, _read_only('seed of the reset_random draws')).value
        self._rtf = self.declare_parameter(
            'real_time_factor', 1.0,
            _read_only('sim time / wall time with publish_clock; <= 0: as fast as possible')).value
        self._publish_clock = self.declare_parameter(
            'publish_clock', False, _read_only('own the time: step in a thread, publish /clock')
        ).value
        self._contact_period = self.declare_parameter(
            'contact_period', 1.0, _read_only('s between repeated contact reports')).value

        if not rate_hz > 0 or abs(round(1.0 / rate_hz / TIME_STEP) * TIME_STEP * rate_hz - 1.0) \
                > 1e-9:
            raise ConfigError(f'rate_hz: expected a rate whose period is a whole number of '
                              f'{TIME_STEP * 1e3:g} ms physics steps (e.g. 100, 50, 250), '
                              f'got {rate_hz!r}')
        if self._rtf != 1.0 and not self._publish_clock:
            raise ConfigError(f'real_time_factor: {self._rtf!r} needs publish_clock: true (other '
                              'nodes can only follow a faster clock on /clock)')
        if not self._contact_period > 0:
            raise ConfigError(f'contact_period: expected a positive number, got '
                              f'{self._contact_period!r}')
        self._scenario = load_scenario(scenario)
        self._rng = np.random.default_rng(seed)
        self._period = 1.0 / rate_hz
        start = self._start_point(random=False)
        self._sim = IiwaWorld.from_scenario(
            self._scenario, time_step=TIME_STEP, control_period=self._period,
            max_linear=max_linear, max_angular=max_angular, command_timeout=command_timeout)
        try:
            self._sim.reset(start)
        except ConfigError as err:
            self._sim.close()
            raise ConfigError(f'start_xy: {err}') from err
        self.add_on_set_parameters_callback(self._check_parameters)
        # The simulator is stepped by one thread and commanded and reset by others.
        self._lock = threading.Lock()
        self._last_contacts = None
        self._last_contact_report = -np.inf

        self._joint_pub = self.create_publisher(JointState, JOINT_STATE_TOPIC,
                                                qos_profile_sensor_data)
        self._contact_pub = self.create_publisher(DiagnosticArray, CONTACT_TOPIC, 10)
        self._clock_pub = (self.create_publisher(Clock, CLOCK_TOPIC, QoSProfile(depth=10))
                           if self._publish_clock else None)
        self.create_subscription(Twist, COMMAND_TOPIC, self._on_twist, QoSProfile(depth=1))
        self.create_service(Trigger, '~/reset', self._on_reset)

        self._stop = threading.Event()
        self._thread = None
        if self._publish_clock:
            self._thread = threading.Thread(target=self._run, name='iiwa_sim_step', daemon=True)
            self._thread.start()
        else:
            self.create_timer(self._period, self._cycle)
        self.get_logger().info(
            f'scenario {self._scenario.name}: flange at {np.round(self._sim.ee_pose()[0], 4)} m, '
            f'{rate_hz:g} Hz, ' + (f'publishing /clock at real_time_factor {self._rtf:g}'
                                   if self._publish_clock else 'on the node clock'))

    @property
    def sim(self):
        """The simulator (for tests: hold :attr:`lock` while using it)."""
        return self._sim

    @property
    def lock(self):
        return self._lock

    # -- parameters ----------------------------------------------------------------------------
    def _start_point(self, random):
        if random:
            return self._scenario.sample_starts(1, self._rng)[0]
        try:
            value = self.get_parameter('start_xy').value
        except ParameterUninitializedException:
            return self._scenario.start_center_m
        xy = np.asarray(value, dtype=np.float64)
        if xy.shape != (2,) or not np.all(np.isfinite(xy)):
            raise ConfigError(f'start_xy: expected two finite numbers (m), got {value!r}')
        return xy

    def _check_parameters(self, params):
        for p in params:
            if p.name == 'start_xy':
                xy = np.asarray(p.value if p.value is not None else [], dtype=np.float64)
                if xy.shape != (2,) or not np.all(np.isfinite(xy)):
                    return SetParametersResult(
                        successful=False,
                        reason=f'start_xy: expected two finite numbers (m), got {p.value!r}')
        return SetParametersResult(successful=True)

    # -- callbacks -----------------------------------------------------------------------------
    def _on_twist(self, msg):
        v = convert.twist_to_array(msg)
        if not np.all(np.isfinite(v)):
            self.get_logger().warning(f'{COMMAND_TOPIC}: ignoring a twist holding NaN or inf',
                                      throttle_duration_sec=2.0)
            return
        with self._lock:
            self._sim.set_twist(v)

    def _on_reset(self, request, response):
        try:
            xy = self._start_point(random=self.get_parameter('reset_random').value)
            with self._lock:
                self._sim.reset(xy)
                reached = self._sim.ee_pose()[0]
        except UmanipError as err:
            response.success = False
            response.message = f'reset failed: {err}'
            self.get_logger().error(response.message)
            return response
        response.success = True
        response.message = f'reset to [{xy[0]:.4f}, {xy[1]:.4f}]'
        self.get_logger().info(f'{response.message}: flange at {np.round(reached, 4)} m')
        return response

    # -- stepping ------------------------------------------------------------------------------
    def _cycle(self):
        """One control period: step, then publish /clock, the joint state and contacts."""
        with self._lock:
            self._sim.step()
            q = self._sim.joint_positions()
            dq = self._sim.joint_velocities()
            contacts = self._sim.contacts()
            sim_time = self._sim.time
        stamp_ns = (int(round(sim_time * 1e9)) if self._publish_clock
                    else self.get_clock().now().nanoseconds)
        if self._clock_pub is not None:
            self._clock_pub.publish(convert.ns_to_clock(stamp_ns))
        self._joint_pub.publish(convert.arrays_to_joint_state(iiwa7.JOINT_NAMES, q, dq, stamp_ns))
        pairs = sorted((c.link, c.body) for c in contacts)
        if pairs != self._last_contacts or \
                sim_time - self._last_contact_report >= self._contact_period - 1e-9:
            self._contact_pub.publish(convert.contacts_to_diagnostics(contacts, stamp_ns))
            self._last_contacts = pairs
            self._last_contact_report = sim_time

    def _run(self):
        """Step in a loop, paced to ``real_time_factor`` of wall time (<= 0: unpaced)."""
        wall0, sim0 = time.monotonic(), self._sim.time
        while not self._stop.is_set():
            try:
                self._cycle()
            except RCLError:
                # Shut down (Ctrl-C) between the check and a publish: the loop is over.
                if self.context.ok():
                    raise
                return
            if self._rtf > 0:
                delay = wall0 + (self._sim.time - sim0) / self._rtf - time.monotonic()
                if delay > 0:
                    self._stop.wait(delay)
                elif delay < -MAX_LAG_S:
                    wall0, sim0 = time.monotonic(), self._sim.time
            else:
                # Hand the interpreter to the executor's threads between cycles.
                time.sleep(0)

    def destroy_node(self):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        with self._lock:
            self._sim.close()
        return super().destroy_node()


def main(args=None):
    return run_node(IiwaSimulator, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
