"""``iiwa_sim`` over real DDS: tracking, stopping, contact, reset, /clock, configuration.

The simulator owns time here (``publish_clock``, ``real_time_factor`` 4) and the probe nodes run
on sim time, so a few seconds of arm motion take about a second; ``ee_pose`` turns the joint
states into the ``/lbr/state/pose`` the measurements use, as on the real robot.
"""

import threading

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, qos_profile_sensor_data, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from umanip_ros.core import paths
from umanip_ros.core.data.schema import TOOL_DOWN_QUAT
from umanip_ros.core.errors import ConfigError
from umanip_ros.core.robot import iiwa7
from umanip_ros.core.robot.control import TaskCommand
from umanip_ros.core.task.scenario import load_scenario
from umanip_ros.nodes import convert
from umanip_ros.nodes.ee_pose import EndEffectorPublisher
from umanip_ros.nodes.iiwa_sim import IiwaSimulator

SCENARIO = 'one_obstacle'
RTF = 2.0


class PoseLog:
    """Every /lbr/state/pose as (t, position, quaternion), t in s of the stamp."""

    def __init__(self, node):
        self._lock = threading.Lock()
        self.rows = []
        node.create_subscription(PoseStamped, '/lbr/state/pose', self._on_pose,
                                 qos_profile_sensor_data)

    def _on_pose(self, msg):
        v = convert.pose_to_array(msg)
        with self._lock:
            self.rows.append((convert.time_to_ns(msg.header.stamp) * 1e-9, v[:3], v[3:]))

    def arrays(self, since=-np.inf):
        with self._lock:
            rows = [r for r in self.rows if r[0] >= since]
        if not rows:
            return np.zeros(0), np.zeros((0, 3)), np.zeros((0, 4))
        t, p, q = zip(*rows)
        return np.array(t), np.array(p), np.array(q)

    def last(self):
        with self._lock:
            return self.rows[-1] if self.rows else None


class TwistStream:
    """Publishes on /lbr/command/twist at 100 Hz of the probe's clock while ``twist`` is set: the
    twist as it is, or with ``poses`` what a sender (the relay, the policy node) makes of it, a
    base-frame task command with the plane and the tool held, in the driver's frame."""

    def __init__(self, node, poses=None, plane_z=None):
        self.node = node
        self.twist = None
        self.sent = []
        self._poses = poses
        self._sender = None if poses is None else TaskCommand(
            ('vx', 'vy'), pose_timeout_s=1.0, plane_z=plane_z)
        self._pub = node.create_publisher(Twist, '/lbr/command/twist', QoSProfile(depth=1))
        node.create_timer(0.01, self._tick)

    def _tick(self):
        if self.twist is None:
            return
        now = self.node.get_clock().now().nanoseconds
        twist = self.twist
        if self._sender is not None:
            t, p, q = self._poses.last()
            self._sender.pose(now, [*p, *q])
            twist = self._sender.command(now, twist)[0]
        self._pub.publish(convert.array_to_twist(twist))
        self.sent.append(now * 1e-9)

    def publish_once(self, twist):
        self._pub.publish(convert.array_to_twist(twist))


@pytest.fixture
def sim_graph(ros_graph):
    """Factory: iiwa_sim (owning the clock) + ee_pose + a sim-time probe, spinning."""

    def make(**params):
        params = {'scenario': SCENARIO, 'publish_clock': True, 'real_time_factor': RTF,
                  **params}
        graph = ros_graph()
        sim = graph.add(IiwaSimulator(
            context=graph.context,
            parameter_overrides=[Parameter(k, value=v) for k, v in params.items()]))
        graph.add(EndEffectorPublisher(
            context=graph.context, parameter_overrides=[Parameter('use_sim_time', value=True)]))
        probe = graph.probe('probe', sim_time=True)
        poses = PoseLog(probe)
        graph.wait_for(lambda: len(poses.rows) > 5, 10.0, 'poses from iiwa_sim + ee_pose')
        return graph, sim, probe, poses

    return make


def sim_now(node):
    return node.get_clock().now().nanoseconds * 1e-9


def test_yaml_matches_declared_defaults(ros_graph, declared_defaults):
    graph = ros_graph()
    node = IiwaSimulator(context=graph.context)
    try:
        text = (paths.config_dir() / 'iiwa_sim.yaml').read_text()
        assert yaml.safe_load(text) == {'iiwa_sim': {'ros__parameters': declared_defaults(node)}}
        # Unset by default (the start region's centre), so neither side lists it.
        assert node.has_parameter('start_xy') and 'start_xy' not in declared_defaults(node)
    finally:
        node.destroy_node()


@pytest.mark.parametrize('params, message', [
    ({'rate_hz': 300.0}, 'rate_hz'),
    ({'real_time_factor': 2.0}, 'real_time_factor'),
    ({'scenario': 'no_such_scenario'}, 'no_such_scenario'),
    ({'scenario': 'over_or_around'}, r'is 3-D .*; the simulator'),
    ({'start_xy': [3.0, 0.0]}, 'start_xy'),
    ({'max_linear': -1.0}, 'max_linear'),
    ({'timeout_action': 'explode'}, 'timeout_action'),
    ({'damping': -0.1}, 'damping'),
])
def test_bad_configuration_raises_naming_the_parameter(ros_context, params, message):
    with pytest.raises(ConfigError, match=message):
        IiwaSimulator(context=ros_context(),
                      parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


def test_bad_configuration_exits_with_code_1(node_processes):
    proc = node_processes('umanip_ros.nodes.iiwa_sim', {'rate_hz': 300.0})
    assert proc.wait(timeout=30) == 1
    assert 'rate_hz' in proc.read_log()


def test_a_sender_drives_it_like_the_real_arm_and_the_arm_stops_after_the_timeout(sim_graph):
    graph, sim, probe, poses = sim_graph()
    scenario = load_scenario(SCENARIO)
    stream = TwistStream(probe, poses, plane_z=scenario.height)
    # Towards the first waypoint of a route: free of obstacles.
    heading = scenario.route_m(scenario.route_names[0])[0] - poses.last()[1][:2]
    command = np.concatenate([0.05 * heading / np.linalg.norm(heading), np.zeros(4)])
    t0 = sim_now(probe)
    stream.twist = command
    graph.wait_for(lambda: sim_now(probe) > t0 + 2.5, 20.0, '2.5 s of commands')
    stream.twist = None
    t_last = stream.sent[-1]
    graph.wait_for(lambda: sim_now(probe) > t_last + 1.0, 20.0, '1 s without commands')

    t, p, q = poses.arrays(since=t0)
    # The command's first 0.3 s are the start-up transient (and DDS matching).  A stalled
    # host can leave gaps in the stream, after which the arm stops at its command timeout
    # and starts again, as the driver does: those gaps and 0.3 s after each are left out.
    sent = np.array(stream.sent)
    moving = (t > sent[0] + 0.3) & (t <= t_last)
    for start, end in zip(sent[:-1][np.diff(sent) > 0.05], sent[1:][np.diff(sent) > 0.05]):
        moving &= (t < start) | (t > end + 0.3)
    assert moving.sum() > 50
    # Stamps are exact sim times, so differences between received poses are exact velocities.
    velocity = np.diff(p[moving, :2], axis=0) / np.diff(t[moving])[:, None]
    heading_error = np.degrees(np.arccos(velocity @ command[:2] / np.linalg.norm(velocity, axis=1)
                                         / np.linalg.norm(command[:2])))
    speed = np.linalg.norm(velocity, axis=1) / np.linalg.norm(command[:2])
    print(f'driver-like arm under a sender: heading off by {heading_error.mean():.1f} deg, speed '
          f'{speed.mean():.0%} of the command (the driver\'s damping 0.2)')
    # Along the command (the driver's damping bends and slows it), on the plane, tool down.
    assert heading_error.max() < 30.0 and 0.3 < speed.mean() < 1.0
    angle = Rotation.from_quat(q[moving]).inv() * Rotation.from_quat(TOOL_DOWN_QUAT)
    assert np.degrees(angle.magnitude()).max() < 1.0
    assert np.abs(p[moving, 2] - scenario.height).max() < 0.003

    # Stopped: no further motion once the 0.2 s command timeout and ~0.3 s have passed.
    after = t > t_last + 0.5
    assert after.sum() > 5
    drift = np.linalg.norm(p[after, :2] - p[after][0, :2], axis=1).max()
    assert drift < 0.0005
    speed = np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1) / np.diff(t)
    still = np.nonzero((t[1:] > t_last) & (speed < 0.002))[0]
    stopped_at = t[1:][still[0]] if len(still) else np.inf
    print(f'stopping: {stopped_at - t_last:.3f} s after the last command')
    assert stopped_at - t_last < 0.5


def test_it_reads_the_twist_in_the_flange_frame_holds_nothing_and_clamps_nothing(sim_graph):
    graph, sim, probe, poses = sim_graph()
    stream = TwistStream(probe)
    start = poses.last()[1]
    # A base-frame command sent as it is: with the tool down the flange goes along -x, and
    # nothing keeps it on the plane.  0.3 m/s: the driver's 0.1 m/s limit does not apply.
    stream.twist = [0.3, 0.0, 0.0, 0.0, 0.0, 0.0]
    t0 = sim_now(probe)
    graph.wait_for(lambda: sim_now(probe) > t0 + 0.6, 20.0, '0.6 s of commands')
    stream.twist = None
    t, p, _ = poses.arrays(since=t0 + 0.3)
    velocity = (p[-1] - p[0]) / (t[-1] - t[0])
    print(f'raw base-frame (0.3, 0, 0) moved the flange along {np.round(velocity, 3)} m/s')
    assert velocity[0] < -0.1
    assert abs(p[-1, 2] - start[2]) > 0.002
    with sim.lock:
        assert not sim.sim.clamp and sim.sim.controller.twist_in_tip_frame


def test_an_older_driver_stops_its_controller_until_restarted(sim_graph):
    graph, sim, probe, poses = sim_graph(timeout_action='stop', twist_in_tip_frame=False)
    stream = TwistStream(probe)
    restart = probe.create_client(Trigger, '/iiwa_sim/restart_controller')

    def push(seconds):
        t0, x0 = sim_now(probe), poses.last()[1][0]
        stream.twist = [0.05, 0.0, 0.0, 0.0, 0.0, 0.0]
        graph.wait_for(lambda: sim_now(probe) > t0 + seconds, 20.0, 'commands')
        stream.twist = None
        return poses.last()[1][0] - x0

    assert push(0.5) > 0.005
    t = sim_now(probe)
    graph.wait_for(lambda: sim_now(probe) > t + 0.5, 20.0, 'the timeout')
    with sim.lock:
        assert not sim.sim.controller_active
    assert abs(push(0.5)) < 0.0005                # stopped: commands are ignored
    assert graph.call(restart, Trigger.Request(), 'restart_controller').success
    assert push(0.5) > 0.005


def test_joint_states_are_reliable_like_the_broadcasters(sim_graph):
    graph, sim, probe, poses = sim_graph()
    (info,) = probe.get_publishers_info_by_topic('/lbr/joint_states')
    assert info.qos_profile.reliability == ReliabilityPolicy.RELIABLE
    reliable = []
    probe.create_subscription(JointState, '/lbr/joint_states', reliable.append,
                              QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    graph.wait_for(lambda: len(reliable) > 10, 10.0, 'joint states on a reliable subscription')


def test_contact_reported_driving_into_an_obstacle(sim_graph):
    graph, sim, probe, poses = sim_graph()
    reports = []
    probe.create_subscription(DiagnosticArray, '/lbr/sim/contact', reports.append, 10)
    # Periodic reports say no contact at the start.
    graph.wait_for(lambda: reports, 10.0, 'a contact report')
    assert convert.diagnostics_to_contacts(reports[-1]) == []
    assert reports[-1].status[0].level == reports[-1].status[0].OK

    scenario = load_scenario(SCENARIO)
    target = scenario.to_plane(scenario.obstacles[0].center)
    start = poses.last()[1][:2]
    direction = (target - start) / np.linalg.norm(target - start)
    stream = TwistStream(probe, poses, plane_z=scenario.height)
    stream.twist = np.concatenate([0.1 * direction, np.zeros(4)])

    def touching():
        return [r for r in reports if r.status[0].level == r.status[0].WARN]
    hits = graph.wait_for(touching, 20.0, 'a contact report while driving into obstacle_0')
    stream.twist = None
    contacts = convert.diagnostics_to_contacts(hits[0])
    assert {c['body'] for c in contacts} == {'obstacle_0'}
    values = {kv.key: kv.value for kv in hits[0].status[0].values}
    assert values['in_contact'] == 'true' and values['bodies'] == 'obstacle_0'
    # The contact lies on the obstacle's rim: within the box grown by the stylus radius.
    position = np.array(contacts[0]['position'])
    assert scenario.signed_distance(position[:2]) < 0.015


def test_reset_to_a_requested_point_and_to_random_starts(sim_graph):
    graph, sim, probe, poses = sim_graph()
    scenario = load_scenario(SCENARIO)
    set_params = probe.create_client(SetParameters, '/iiwa_sim/set_parameters')
    reset = probe.create_client(Trigger, '/iiwa_sim/reset')

    def set_param(name, kind, value):
        request = SetParameters.Request()
        request.parameters = [Parameter(name, kind, value).to_parameter_msg()]
        return graph.call(set_params, request, 'set_parameters').results[0]

    def reset_and_wait(expect):
        t_reset = sim_now(probe)
        reply = graph.call(reset, Trigger.Request(), 'reset')
        assert reply.success, reply.message

        def arrived():
            row = poses.last()
            return row is not None and row[0] > t_reset + 0.05 and \
                np.linalg.norm(row[1][:2] - expect(row[1][:2])) < 0.003
        graph.wait_for(arrived, 10.0, 'the pose at the reset point')
        return poses.last()[1]

    # A point off the start region's centre, reached within a few mm.
    target = scenario.start_center_m + np.array([-0.05, 0.04])
    assert set_param('start_xy', Parameter.Type.DOUBLE_ARRAY, target.tolist()).successful
    reached = reset_and_wait(lambda xy: target)
    assert np.linalg.norm(reached[:2] - target) < 0.003
    assert abs(reached[2] - scenario.height) < 0.002
    # At rest, /lbr/state/pose (ee_pose's kinematics) is pybullet's link pose.
    with sim.lock:
        position, quat = sim.sim.ee_pose()
    assert np.linalg.norm(poses.last()[1] - position) < 0.001
    assert np.abs(np.abs(np.dot(poses.last()[2], quat)) - 1.0) < 1e-6

    # Malformed and unreachable points are refused, and the node stays up.
    assert not set_param('start_xy', Parameter.Type.DOUBLE_ARRAY, [0.1]).successful
    assert set_param('start_xy', Parameter.Type.DOUBLE_ARRAY, [3.0, 0.0]).successful
    reply = graph.call(reset, Trigger.Request(), 'reset')
    assert not reply.success and 'not reachable' in reply.message

    # reset_random: points from the start region, different each time.
    assert set_param('reset_random', Parameter.Type.BOOL, True).successful
    points = []
    for _ in range(2):
        graph.call(reset, Trigger.Request(), 'reset')
        t_reset = sim_now(probe)
        graph.wait_for(lambda: poses.last()[0] > t_reset + 0.05, 10.0, 'a pose after reset')
        points.append(poses.last()[1][:2])
    assert all(scenario.in_start(p) for p in points)
    assert np.linalg.norm(points[0] - points[1]) > 1e-3


def test_clock_drives_sim_time_nodes(sim_graph):
    graph, sim, probe, poses = sim_graph(real_time_factor=4.0)
    clocks, states, ticks = [], [], []
    # Deep reliable queues: a busy executor falls behind without losing messages.
    probe.create_subscription(Clock, '/clock', lambda m: clocks.append(m.clock),
                              QoSProfile(depth=10_000))
    probe.create_subscription(JointState, '/lbr/joint_states', states.append,
                              QoSProfile(depth=10_000))
    period_ns = 100_000_000

    def tick():
        # The clock is set by the probe's /clock subscription, which shares the timer's
        # (mutually exclusive) callback group: it cannot move between these two reads.
        now = probe.get_clock().now().nanoseconds
        ticks.append((now, now + timer.time_until_next_call()))

    t0 = sim_now(probe)
    timer = probe.create_timer(period_ns * 1e-9, tick)
    graph.wait_for(lambda: sim_now(probe) > t0 + 3.0, 30.0, '3 s of sim time')
    # A 10 Hz timer on sim time is scheduled on simulated time: each call falls due on one
    # grid of 0.1 s of sim time, and fires once the simulated clock has reached it. A busy
    # host may skip periods (rcl skips the missed ones), but never ticks faster than sim time.
    now, due = np.array(list(ticks)).T
    assert len(now) >= 5 and np.all(due < 10**15)  # seconds of sim time, not of the epoch
    assert np.all(np.diff(due) > 0) and np.all(np.diff(due) % period_ns == 0)
    assert np.all(now[1:] >= due[:-1]) and np.all(now < due)
    assert len(now) - 1 <= (now[-1] - now[0]) / period_ns + 1
    # Joint states carry the simulation's time (whole 10 ms periods), which /clock announces.
    stamps = np.array([convert.time_to_ns(s.header.stamp) for s in states])
    clock_values = np.array([convert.time_to_ns(c) for c in clocks])
    assert np.all(stamps % 10_000_000 == 0) and np.all(clock_values % 10_000_000 == 0)
    assert len(np.intersect1d(stamps, clock_values)) > 0
    assert list(states[-1].name) == list(iiwa7.JOINT_NAMES)
    assert len(states[-1].velocity) == iiwa7.N_JOINTS


def test_default_mode_is_the_driver_real_time_without_clock(ros_graph):
    graph = ros_graph()
    graph.add(IiwaSimulator(context=graph.context,
                            parameter_overrides=[Parameter('scenario', value=SCENARIO)]))
    probe = graph.probe('probe')
    states = []
    probe.create_subscription(JointState, '/lbr/joint_states', states.append,
                              qos_profile_sensor_data)
    graph.wait_for(lambda: len(states) > 30, 10.0, 'joint states at 100 Hz')
    assert probe.count_publishers('/clock') == 0
    stamps = np.array([convert.time_to_ns(s.header.stamp) for s in states]) * 1e-9
    now = probe.get_clock().now().nanoseconds * 1e-9
    # Stamped with the (wall) node clock, about 10 ms apart.
    assert abs(stamps[-1] - now) < 1.0
    assert 0.005 < np.median(np.diff(stamps)) < 0.02


def test_bad_twists_are_ignored(sim_graph):
    graph, sim, probe, poses = sim_graph()
    stream = TwistStream(probe)
    before = poses.last()[1]
    stream.publish_once([float('nan'), 0.0, 0.0, 0.0, 0.0, 0.0])
    t = sim_now(probe)
    graph.wait_for(lambda: poses.last()[0] > t + 0.3, 10.0, 'poses after a NaN twist')
    assert np.linalg.norm(poses.last()[1] - before) < 0.0005
