"""End to end: iiwa_sim + ee_pose + scripted_teacher + teleop_relay as separate processes, faster
than real time.

``iiwa_sim`` owns ``/clock`` (``real_time_factor`` 4) and behaves like the FRI driver (twists read
in the flange frame, nothing held or clamped); ``scripted_teacher`` and ``teleop_relay`` run with
``use_sim_time``, the relay holding the scenario's plane and the tool pointing down.  The teacher
runs two demonstrations back to back; both must reach the goal without a contact, on different
routes, and the relay records them.
"""

import json
import threading
import time

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data
from std_msgs.msg import String

from umanip_ros.core.data import bag_reader
from umanip_ros.core.task.scenario import load_scenario
from umanip_ros.nodes import convert
from umanip_ros.nodes.executor import MultiThreadedExecutor

SCENARIO = 'one_obstacle'
DEMONSTRATIONS = 2

pytestmark = pytest.mark.slow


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
    node_processes('umanip_ros.nodes.ee_pose')
    node_processes('umanip_ros.nodes.teleop_relay', {
        'use_sim_time': True, 'output_dir': str(tmp_path), 'session': 'demos',
        'plane_z': scenario.height})
    node_processes('umanip_ros.nodes.scripted_teacher', {
        'scenario': SCENARIO, 'use_sim_time': True, 'autostart': True,
        'demonstrations': DEMONSTRATIONS, 'pause_s': 0.5})

    context = Context()
    rclpy.init(context=context)
    executor = MultiThreadedExecutor(num_threads=2, context=context)
    watch = Watch(context)
    executor.add_node(watch)
    # Spun in short rounds until the test is done: shutting an executor down under spin()
    # races with its wait set.
    stop = threading.Event()

    def spin():
        while not stop.is_set() and context.ok():
            executor.spin_once(timeout_sec=0.05)
    spinner = threading.Thread(target=spin, daemon=True)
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
        stop.set()
        spinner.join(timeout=5.0)
        executor.shutdown(timeout_sec=2.0)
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
    # The relay holds the plane by proportional feedback against the driver's damping, which
    # couples the planar command into vz: a few mm at full speed at the far edge of the plane.
    # A relay that held poses back (a deep queue, 4 times faster than real time on a busy
    # machine) acted on old ones: 6-9 mm, and now and then the stylus on the table.
    assert np.abs(poses[:, 2] - scenario.height).max() < 0.006
    # The relay recorded every demonstration: the teacher presses start only once its topics
    # have matched the relay's subscriptions, however soon after start-up it begins.  The stop
    # press reaches the relay a moment after the teacher's status.
    deadline = time.monotonic() + 10.0
    while len(list((tmp_path / 'demos').glob('demo_*/metadata.yaml'))) < DEMONSTRATIONS:
        assert time.monotonic() < deadline, logs(tmp_path)
        time.sleep(0.1)
    dataset = bag_reader.read_dataset(tmp_path / 'demos')
    assert dataset.n_episodes == DEMONSTRATIONS and len(dataset) > 500
