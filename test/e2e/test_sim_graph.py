"""End to end: iiwa_sim + ee_pose + scripted_teacher as separate processes, faster than real time.

``iiwa_sim`` owns ``/clock`` (``real_time_factor`` 4), ``ee_pose`` and ``scripted_teacher`` run
with ``use_sim_time``, and a tiny relay in the test forwards ``/spacenav/twist`` to
``/lbr/command/twist`` at 100 Hz of sim time, holding the last value and zeroing it once it is
0.2 s old (the real relay is the teleop node's).  The teacher runs two demonstrations back to
back; both must reach the goal without a contact, on different routes.
"""

import json
import threading
import time

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data
from std_msgs.msg import String

from umanip_ros.core.task.scenario import load_scenario
from umanip_ros.nodes import convert
from umanip_ros.nodes.executor import MultiThreadedExecutor

SCENARIO = 'one_obstacle'
DEMONSTRATIONS = 2
STALE_S = 0.2

pytestmark = pytest.mark.slow


class Relay(Node):
    """/spacenav/twist -> /lbr/command/twist at 100 Hz of the node's clock, zero when stale."""

    def __init__(self, context):
        super().__init__('test_relay', context=context,
                         parameter_overrides=[Parameter('use_sim_time', value=True)])
        self._last, self._last_ns = None, None
        self._pub = self.create_publisher(Twist, '/lbr/command/twist', QoSProfile(depth=1))
        self.create_subscription(Twist, '/spacenav/twist', self._on_twist, 10)
        self.create_timer(0.01, self._tick)

    def _on_twist(self, msg):
        self._last, self._last_ns = msg, self.get_clock().now().nanoseconds

    def _tick(self):
        fresh = self._last is not None and \
            self.get_clock().now().nanoseconds - self._last_ns <= STALE_S * 1e9
        self._pub.publish(self._last if fresh else Twist())


class Watch(Node):
    """The teacher's status, the contact reports and the poses."""

    def __init__(self, context):
        super().__init__('test_watch', context=context,
                         parameter_overrides=[Parameter('use_sim_time', value=True)])
        self.lock = threading.Lock()
        self.status, self.routes, self.contacts, self.poses = {}, {}, [], []
        self.create_subscription(
            String, '/scripted_teacher/status', self._on_status,
            QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.create_subscription(DiagnosticArray, '/lbr/sim/contact', self._on_contact, 10)
        self.create_subscription(PoseStamped, '/lbr/state/pose', self._on_pose,
                                 qos_profile_sensor_data)

    def _on_status(self, msg):
        with self.lock:
            self.status = json.loads(msg.data)
            if self.status['index'] is not None:
                self.routes[self.status['index']] = self.status['route']

    def _on_contact(self, msg):
        with self.lock:
            self.contacts.append(msg)

    def _on_pose(self, msg):
        with self.lock:
            self.poses.append(convert.pose_to_array(msg)[:3])


def logs(tmp_path):
    return '\n'.join(f'--- {p.name}\n{p.read_text()[-3000:]}' for p in tmp_path.glob('*.log'))


def test_teacher_demonstrations_reach_the_goal_without_contact(node_processes, tmp_path):
    scenario = load_scenario(SCENARIO)
    node_processes('umanip_ros.nodes.iiwa_sim', {'scenario': SCENARIO, 'publish_clock': True,
                                                 'real_time_factor': 4.0})
    node_processes('umanip_ros.nodes.ee_pose', {'use_sim_time': True})
    node_processes('umanip_ros.nodes.scripted_teacher', {
        'scenario': SCENARIO, 'use_sim_time': True, 'autostart': True,
        'demonstrations': DEMONSTRATIONS, 'pause_s': 0.5})

    context = Context()
    rclpy.init(context=context)
    executor = MultiThreadedExecutor(num_threads=2, context=context)
    relay, watch = Relay(context), Watch(context)
    executor.add_node(relay)
    executor.add_node(watch)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        deadline = time.monotonic() + 120.0
        while True:
            with watch.lock:
                status = dict(watch.status)
            if status.get('completed', 0) + status.get('failed', 0) >= DEMONSTRATIONS and \
                    status.get('state') in ('done', 'failed'):
                break
            assert time.monotonic() < deadline, \
                f'the demonstrations did not finish in 120 s; status {status}\n{logs(tmp_path)}'
            time.sleep(0.05)
        sim_s = watch.get_clock().now().nanoseconds * 1e-9
        with watch.lock:
            contacts = list(watch.contacts)
            poses = np.array(watch.poses)
            routes = dict(watch.routes)
    finally:
        executor.shutdown(timeout_sec=2.0)
        spinner.join(timeout=5.0)
        relay.destroy_node()
        watch.destroy_node()
        context.try_shutdown()

    print(f'{DEMONSTRATIONS} demonstrations in {sim_s:.1f} s of sim time; routes {routes}')
    assert status['completed'] == DEMONSTRATIONS and status['failed'] == 0, status
    assert sorted(routes.values()) == ['left', 'right']
    # Contact reports came (periodically), and none of them reports a contact.
    assert contacts
    touching = [convert.diagnostics_to_contacts(c) for c in contacts
                if c.status[0].level != c.status[0].OK]
    assert not touching, touching[:3]
    assert scenario.in_goal(poses[-1, :2])
    assert np.abs(poses[:, 2] - scenario.height).max() < 0.003
