"""``scripted_teacher`` over real DDS, on sim time, in front of a point-mass robot.

The fake robot owns ``/clock`` (5 times faster than real time), publishes ``/lbr/state/pose``
every 10 ms of sim time, moves with the latest ``/spacenav/twist`` (zero once it is 0.2 s old,
as the relay does) and offers what ``iiwa_sim`` offers the teacher: a ``start_xy`` parameter
and a ``~/reset`` service.
"""

import json
import threading
import time

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import PoseStamped, Twist
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Joy
from std_msgs.msg import String
from std_srvs.srv import Trigger

from umanip_ros.core import paths
from umanip_ros.core.data.schema import TOOL_DOWN_QUAT
from umanip_ros.core.errors import ConfigError
from umanip_ros.core.task.scenario import load_scenario
from umanip_ros.core.teleop.spacenav import ButtonGestures
from umanip_ros.core.teleop.teacher import ScriptedTeacher
from umanip_ros.nodes import convert
from umanip_ros.nodes.scripted_teacher import ScriptedTeacherNode

SCENARIO = 'one_obstacle'
PERIOD = 0.01
RTF = 5.0
#: m/s per unit of /spacenav/twist: the relay's default linear_scale, so that the stand-in moves
#: as the arm does behind the relay (at 1 m/s per unit, ten times that, it ran up to a centimetre
#: past the goal's 2 cm radius before the teacher's zero reached it).
LINEAR_SCALE = 0.1
STALE_S = 0.2


class PointMassRobot(Node):
    """A stand-in robot with a clock, a pose, a start_xy parameter and a reset service."""

    def __init__(self, context, start_xy):
        super().__init__('fake_sim', context=context)
        self.declare_parameter('start_xy', Parameter.Type.DOUBLE_ARRAY)
        self.scenario = load_scenario(SCENARIO)
        self.xy = np.asarray(start_xy, dtype=np.float64)
        self.resets = []
        self.twists = []
        self.time_ns = 0
        self._held, self._held_ns = np.zeros(2), -10 ** 12
        self._lock = threading.Lock()
        self._clock_pub = self.create_publisher(Clock, '/clock', 10)
        self._pose_pub = self.create_publisher(PoseStamped, '/lbr/state/pose',
                                               qos_profile_sensor_data)
        self.create_subscription(Twist, '/spacenav/twist', self._on_twist, 10)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _on_twist(self, msg):
        with self._lock:
            self._held, self._held_ns = convert.twist_to_array(msg)[:2], self.time_ns
            self.twists.append((self.time_ns * 1e-9, convert.twist_to_array(msg)))

    def _on_reset(self, request, response):
        with self._lock:
            self.xy = np.array(self.get_parameter('start_xy').value)
            self.resets.append(self.xy.copy())
        response.success = True
        return response

    def _run(self):
        while not self._stop.is_set():
            with self._lock:
                self.time_ns += int(PERIOD * 1e9)
                if self.time_ns - self._held_ns <= STALE_S * 1e9:
                    self.xy = self.xy + LINEAR_SCALE * self._held * PERIOD
                pose = np.concatenate([self.xy, [self.scenario.height], TOOL_DOWN_QUAT])
                stamp = self.time_ns
            try:
                self._clock_pub.publish(convert.ns_to_clock(stamp))
                self._pose_pub.publish(convert.array_to_pose(pose, stamp))
            except rclpy_implementation.RCLError:
                # The context went away: the test is over.
                if self.context.ok():
                    raise
                return
            time.sleep(PERIOD / RTF)

    def destroy_node(self):
        self._stop.set()
        self._thread.join(timeout=5.0)
        return super().destroy_node()


class TeacherWatch:
    """Status, joy and twist messages as the test sees them."""

    def __init__(self, node, joy=True):
        self.node = node
        self.status = {}
        self.joys = []
        qos = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_subscription(String, '/scripted_teacher/status', self._on_status, qos)
        if joy:
            self.listen()

    def listen(self):
        self.node.create_subscription(Joy, '/spacenav/joy', self.joys.append, 50)

    def _on_status(self, msg):
        self.status = json.loads(msg.data)


@pytest.fixture
def teacher_graph(ros_graph):
    def make(joy=True, **params):
        scenario = load_scenario(SCENARIO)
        graph = ros_graph()
        robot = graph.add(PointMassRobot(graph.context, scenario.start_center_m))
        params = {'scenario': SCENARIO, 'use_sim_time': True, 'sim_node': '/fake_sim',
                  **params}
        teacher = graph.add(ScriptedTeacherNode(
            context=graph.context,
            parameter_overrides=[Parameter(k, value=v) for k, v in params.items()]))
        watch = TeacherWatch(graph.probe('watch', sim_time=True), joy)
        return graph, robot, teacher, watch
    return make


def test_yaml_matches_declared_defaults(ros_graph, declared_defaults):
    graph = ros_graph()
    node = graph.add(ScriptedTeacherNode(context=graph.context))
    text = (paths.config_dir() / 'scripted_teacher.yaml').read_text()
    assert yaml.safe_load(text) == {
        'scripted_teacher': {'ros__parameters': declared_defaults(node)}}


@pytest.mark.parametrize('params, name', [
    ({'poll_rate_hz': 0.0}, 'poll_rate_hz'),
    ({'static_period': 0.01}, 'static_period'),
    ({'demonstrations': -1}, 'demonstrations'),
    ({'scenario': 'no_such_scenario'}, 'no_such_scenario'),
    ({'scenario': 'over_or_around'}, r'is 3-D .*; the scripted teacher'),
])
def test_bad_configuration_raises(ros_graph, params, name):
    graph = ros_graph()
    with pytest.raises(ConfigError, match=name):
        ScriptedTeacherNode(context=graph.context,
                            parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


def test_start_demo_resets_presses_steers_to_the_goal_and_stops(teacher_graph):
    graph, robot, teacher, watch = teacher_graph()
    scenario = robot.scenario
    probe = watch.node
    start_demo = probe.create_client(Trigger, '/scripted_teacher/start_demo')
    graph.wait_for(lambda: start_demo.service_is_ready() and watch.status, 10.0, 'the teacher')
    assert watch.status['state'] == 'idle'

    future = start_demo.call_async(Trigger.Request())
    graph.wait_for(future.done, 10.0, 'start_demo reply')
    assert future.result().success and 'demonstration 0' in future.result().message
    # The simulator was put at the planned start through start_xy + reset.
    graph.wait_for(lambda: robot.resets, 10.0, 'a reset of the robot')
    planned, route = ScriptedTeacher(scenario, seed=0).begin(0)
    assert np.allclose(robot.resets[0], planned)
    graph.wait_for(lambda: watch.status.get('state') == 'moving', 10.0, 'moving')
    assert watch.status['route'] == route and watch.status['index'] == 0

    busy = start_demo.call_async(Trigger.Request())
    graph.wait_for(busy.done, 10.0, 'start_demo reply while busy')
    assert not busy.result().success

    graph.wait_for(lambda: watch.status.get('state') == 'done', 60.0, 'the demonstration done')
    assert watch.status['completed'] == 1
    assert scenario.in_goal(robot.xy)

    # Twists came on events: jittered, about 50 Hz, with one zero at the end.
    times = np.array([t for t, _ in robot.twists])
    gaps = np.diff(times)
    assert 0.012 < np.median(gaps) < 0.035 and gaps.std() > 0.002
    zeros = [k for k, (_, v) in enumerate(robot.twists) if not np.any(v)]
    assert zeros == [len(robot.twists) - 1]
    # The buttons: start, then stop, decoded as the relay will.
    decoder = ButtonGestures()
    gestures = [g for g in (decoder.update(j.buttons) for j in watch.joys) if g]
    assert gestures == ['start', 'stop']
    assert all(len(j.axes) == 6 for j in watch.joys)


def test_autostart_runs_the_demonstrations_back_to_back(teacher_graph):
    graph, robot, teacher, watch = teacher_graph(autostart=True, demonstrations=2, pause_s=0.5)
    graph.wait_for(lambda: watch.status.get('completed') == 2 and
                   watch.status.get('state') == 'done', 90.0, 'two demonstrations')
    assert watch.status['remaining'] == 0 and watch.status['failed'] == 0
    plan = ScriptedTeacher(robot.scenario, seed=0, n_demonstrations=2).route_plan(0)
    assert sorted(plan) == ['left', 'right']
    assert watch.status['route'] == plan[1]
    assert len(robot.resets) == 2


def test_without_a_simulator_it_starts_from_where_the_arm_is(teacher_graph):
    graph, robot, teacher, watch = teacher_graph(sim_node='/nobody', settle_timeout=0.5,
                                                 autostart=True, demonstrations=1)
    graph.wait_for(lambda: watch.status.get('state') == 'moving', 20.0, 'moving without a reset')
    assert robot.resets == []


def test_the_start_press_waits_for_a_listener_of_the_buttons(teacher_graph):
    # Nobody subscribes to /spacenav/joy: the teacher waits at the start, then presses once the
    # subscription has matched its publisher.
    graph, robot, teacher, watch = teacher_graph(joy=False, autostart=True, demonstrations=1)
    graph.wait_for(lambda: watch.status.get('state') == 'settling' and robot.resets, 20.0,
                   'the arm at the start')
    t0 = robot.time_ns
    graph.wait_for(lambda: robot.time_ns > t0 + 1.5e9, 10.0, '1.5 s of sim time')
    assert watch.status['state'] == 'settling'
    watch.listen()
    graph.wait_for(lambda: watch.status.get('state') == 'moving', 20.0, 'moving once heard')
    decoder = ButtonGestures()
    assert [g for g in (decoder.update(j.buttons) for j in watch.joys) if g] == ['start']
