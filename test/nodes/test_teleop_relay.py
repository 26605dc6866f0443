"""``teleop_relay`` over real DDS: rate, immediate relay, stale zeroing, recording, crash safety.

In-process tests spin the relay with a probe node that plays the space mouse (``/spacenav/twist``,
``/spacenav/joy``) and the pose publisher, and listens on ``/lbr/command/twist``.  The crash tests
run the relay as its own process, record two demonstrations and start a third, then stop it with
SIGINT, SIGTERM or SIGKILL and read what is on disk.
"""

import math
import signal
import threading
import time

import numpy as np
import pytest
import rclpy
import yaml
from geometry_msgs.msg import PoseStamped, Twist, Vector3
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Joy
from std_srvs.srv import Trigger

from umanip_ros.core import paths
from umanip_ros.core.data import bag_reader
from umanip_ros.core.data.cdr import twist_to_cdr
from umanip_ros.core.data.schema import (
    COMMAND_TOPIC, ONE_DEMONSTRATION_KEY, POSE_TOPIC, TOOL_DOWN_QUAT)
from umanip_ros.core.data.schema import SPACENAV_JOY_TOPIC as JOY_TOPIC
from umanip_ros.core.data.schema import SPACENAV_TWIST_TOPIC as TWIST_TOPIC
from umanip_ros.core.errors import BagFormatError, ConfigError
from umanip_ros.core.teleop.recording import RECORDING_DIR
from umanip_ros.nodes import convert
from umanip_ros.nodes.teleop_relay import TeleopRelay

RELAY = 'umanip_ros.nodes.teleop_relay'
SERVICES = ('start_demo', 'stop_demo', 'discard_demo')
SETTLE_S = 0.2


class Probe:
    """The space mouse, the pose source and the robot, on one test node."""

    def __init__(self, graph, name='probe'):
        self.graph = graph
        self.node = graph.probe(name)
        reliable = QoSProfile(depth=100)
        self.twist = self.node.create_publisher(Twist, TWIST_TOPIC, reliable)
        self.joy = self.node.create_publisher(Joy, JOY_TOPIC, 10)
        self.pose = self.node.create_publisher(PoseStamped, POSE_TOPIC, reliable)
        self.clients = {s: self.node.create_client(Trigger, f'/teleop_relay/{s}')
                        for s in SERVICES}
        self._lock = threading.Lock()
        self.commands = []  # (the relay's publish time in ns, (6,) array)
        self.node.create_subscription(Twist, COMMAND_TOPIC, self._on_command, reliable)

    def _on_command(self, msg, info):
        with self._lock:
            self.commands.append((info['source_timestamp'], convert.twist_to_array(msg)))

    def received(self):
        with self._lock:
            return list(self.commands)

    def wait_ready(self, timeout=30.0):
        self.graph.wait_for(
            lambda: all(c.service_is_ready() for c in self.clients.values())
            and self.twist.get_subscription_count() > 0 and self.pose.get_subscription_count() > 0
            and self.joy.get_subscription_count() > 0 and self.node.count_publishers(
                COMMAND_TOPIC) > 0, timeout, 'the relay to be discovered')

    def call(self, service, timeout=30.0):
        future = self.clients[service].call_async(Trigger.Request())
        self.graph.wait_for(future.done, timeout, f'an answer from ~/{service}')
        return future.result()

    def send_twist(self, vx, vy=0.0):
        msg = Twist()
        msg.linear.x, msg.linear.y = float(vx), float(vy)
        self.twist.publish(msg)

    def send_pose(self, x, z=0.3):
        # The tool pointing down, as the arm holds it.
        self.pose.publish(convert.array_to_pose([x, 0.0, z, *TOOL_DOWN_QUAT], time.time_ns()))

    def press(self, *held_states):
        """Publish a sequence of ``Joy.buttons`` states (a gesture ends with all released)."""
        for buttons in held_states:
            self.joy.publish(Joy(buttons=list(buttons)))
            time.sleep(0.02)


#: What the timing and recording tests need: a base-frame driver, the input passed on in m/s,
#: and a pose that stays fresh once sent (the plane at its height, the tool down: no hold).
PLAIN = {'twist_in_tip_frame': False, 'linear_scale': 1.0, 'pose_timeout': 1000.0,
         'plane_z': 0.3}


@pytest.fixture
def relay_graph(ros_graph, tmp_path):
    def make(**params):
        graph = ros_graph()
        values = {'output_dir': str(tmp_path), 'session': 's', **PLAIN, **params}
        relay = graph.add(TeleopRelay(context=graph.context, parameter_overrides=[
            Parameter(k, value=v) for k, v in values.items()]))
        probe = Probe(graph)
        probe.wait_ready()
        # Without a pose the relay sends zero: give it one.
        graph.wait_for(lambda: probe.send_pose(0.5) or relay._relay.sender.rotation is not None,
                       5.0, 'the relay to take a pose')
        # A pose sent a poll before may still be on its way: let it land before a test records.
        time.sleep(SETTLE_S)
        return graph, relay, probe
    return make


def test_yaml_matches_declared_defaults(ros_graph, declared_defaults, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the default output_dir is relative to the working directory
    graph = ros_graph()
    node = graph.add(TeleopRelay(context=graph.context))
    text = (paths.config_dir() / 'teleop_relay.yaml').read_text()
    assert yaml.safe_load(text) == {'teleop_relay': {'ros__parameters': declared_defaults(node)}}
    assert node.session.path == tmp_path / 'umanip_demos' / node.session.name


@pytest.mark.parametrize('params, name', [({'rate_hz': 0.0}, 'rate_hz'),
                                          ({'max_linear': -1.0}, 'max_linear'),
                                          ({'axes': ['vx', 'spin']}, 'axes'),
                                          ({'storage': 'csv'}, 'storage'),
                                          ({'session': '../x'}, 'session')])
def test_bad_configuration_raises_by_name(ros_graph, tmp_path, params, name):
    graph = ros_graph()
    overrides = [Parameter('output_dir', value=str(tmp_path)),
                 *(Parameter(k, value=v) for k, v in params.items())]
    with pytest.raises(ConfigError, match=name):
        TeleopRelay(context=graph.context, parameter_overrides=overrides)


def test_republishes_at_the_rate_and_zeroes_stale_input(relay_graph):
    graph, relay, probe = relay_graph(input_timeout=0.3)
    inputs = [0.05 + 0.005 * i for i in range(10)]
    for v in inputs:
        probe.send_twist(v)
        time.sleep(0.02)
    # Times are the relay's publish times (DDS source timestamps), so a slow test thread or a
    # late delivery cannot shift them.
    graph.wait_for(lambda: any(math.isclose(c[0], inputs[-1]) for _, c in probe.received()),
                   5.0, 'the last input relayed')
    t_last = min(t for t, c in probe.received() if math.isclose(c[0], inputs[-1]))
    graph.wait_for(lambda: any(t > t_last + 8e8 for t, _ in probe.received()), 5.0,
                   'commands 0.8 s after the last input')
    commands = probe.received()
    held = [c for t, c in commands if t_last + 2e7 < t < t_last + 2.5e8]
    late = [c for t, c in commands if t > t_last + 4e8]
    assert held and all(np.allclose(c, [inputs[-1], 0, 0, 0, 0, 0]) for c in held)
    assert late and not any(c.any() for c in late)
    # With no input the stream goes on at rate_hz (100 Hz).
    stamps = np.array([t for t, _ in commands if t > t_last + 4e8])
    assert len(stamps) >= 20
    assert 0.007 < np.median(np.diff(stamps)) / 1e9 < 0.013


def test_each_input_is_relayed_at_once_not_at_the_next_tick(relay_graph):
    graph, relay, probe = relay_graph(rate_hz=1.0)   # a tick a second: far slower than inputs
    sent = [0.01, 0.02, 0.03, 0.04, 0.05]
    for v in sent:
        probe.send_twist(v)
        time.sleep(0.05)
    graph.wait_for(lambda: {round(c[0], 6) for _, c in probe.received()} >= set(sent), 2.0,
                   'every input relayed')
    # The 1 Hz timer alone could have carried at most three of the five values by now.
    assert relay.stats['inputs'] == 5 and relay.stats['published'] >= 5


def test_inputs_are_relayed_without_an_executor(ros_context, tmp_path):
    # The input has a thread of its own: nothing spins the relay here, yet every input is
    # published on /lbr/command/twist, in order.  (The command topic keeps only the newest
    # sample, as the robot wants, so a subscriber may skip one of a quick burst.)
    context = ros_context()
    relay = TeleopRelay(context=context, parameter_overrides=[
        Parameter('output_dir', value=str(tmp_path)), Parameter('rate_hz', value=0.1),
        *(Parameter(k, value=v) for k, v in PLAIN.items())])
    # No pose is published here: hand the core one.
    relay._relay.pose([0.5, 0.0, 0.3, *TOOL_DOWN_QUAT], 'lbr_link_0', bytes)
    other = rclpy.create_node('robot_and_mouse', context=context)
    pub = other.create_publisher(Twist, TWIST_TOPIC, QoSProfile(depth=100))
    got = []
    other.create_subscription(Twist, COMMAND_TOPIC, lambda m: got.append(m.linear.x),
                              QoSProfile(depth=100))
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(other)                   # the test's node only
    try:
        deadline = time.monotonic() + 10.0
        while pub.get_subscription_count() == 0 or other.count_publishers(COMMAND_TOPIC) == 0:
            assert time.monotonic() < deadline, 'the relay was not discovered'
            time.sleep(0.01)
        sent = [round(0.01 + 0.001 * i, 6) for i in range(20)]
        for v in sent:
            pub.publish(Twist(linear=Vector3(x=v)))
        deadline = time.monotonic() + 10.0
        while (not got or round(got[-1], 6) != sent[-1]) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        received = [round(v, 6) for v in got]
        assert received and received[-1] == sent[-1]
        assert received == sorted(received) and set(received) <= set(sent)
        assert relay.stats['inputs'] == relay.stats['published'] == len(sent)
    finally:
        executor.shutdown()
        other.destroy_node()
        relay.destroy_node()


def test_inputs_and_commands_travel_as_bytes_that_rclpy_reads_and_writes(relay_graph):
    graph, relay, probe = relay_graph()
    v = [0.01, -0.02, 0.0, 0.0, 0.0, 0.0]
    assert twist_to_cdr(v) == serialize_message(convert.array_to_twist(v))
    # Bytes that the relay's own unpacking does not take (a writer's longer padding) are read
    # by rclpy's deserializer: the input is relayed all the same.
    relay._on_twist(serialize_message(convert.array_to_twist(v)) + bytes(8))
    graph.wait_for(lambda: any(np.allclose(c, v) for _, c in probe.received()), 5.0,
                   'the input relayed')
    assert relay.stats['inputs'] == 1 and relay.stats['bad_inputs'] == 0


def _dedup(values):
    return [v for i, v in enumerate(values) if i == 0 or v != values[i - 1]]


def test_recording_holds_every_message_sent(relay_graph, tmp_path):
    graph, relay, probe = relay_graph(input_timeout=1.0)
    reply = probe.call('start_demo')
    assert reply.success and 'demo_000' in reply.message
    n = 60
    inputs = [round(0.01 + 0.001 * i, 6) for i in range(n)]   # above the dead band
    for i, v in enumerate(inputs):
        probe.send_pose(0.5 + 0.001 * i)
        probe.send_twist(v)
        time.sleep(0.01)
    graph.wait_for(lambda: relay.stats['inputs'] == n and relay.stats['poses'] == n, 10.0,
                   'the relay to receive every message')
    reply = probe.call('stop_demo')
    assert reply.success and 'demo_000 recorded' in reply.message, reply.message
    streams = bag_reader.read_bag(tmp_path / 's' / 'demo_000')
    # Every pose sent, in order; every input relayed once and in order, the 100 Hz republish
    # repeating the latest one in between.
    np.testing.assert_allclose(streams.poses[:, 0], 0.5 + 0.001 * np.arange(n))
    relayed = _dedup([round(v, 6) for v in streams.commands[:, 0].tolist()])
    assert [v for v in relayed if v] == inputs
    assert f'{len(streams.commands)} commands, {n} poses' in reply.message
    assert len(bag_reader.read_dataset(tmp_path / 's')) > 0
    # As rosbag2 does: the profiles the publishers offered (the relay's own command publisher,
    # the probe's reliable pose publisher) as discovery reports them (DDS does not carry the
    # history depth: rosbag2's own bags say 0 too), and the distro.
    info = yaml.safe_load((tmp_path / 's' / 'demo_000' / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']
    offered = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles']
               for t in info['topics_with_message_count']}
    assert [(p['reliability'], p['durability']) for p in offered[COMMAND_TOPIC]] == \
        [('reliable', 'volatile')]
    assert [(p['reliability'], p['durability']) for p in offered[POSE_TOPIC]] == \
        [('reliable', 'volatile')]
    assert info['ros_distro'] == 'jazzy'
    assert info['custom_data'][ONE_DEMONSTRATION_KEY] == 'true'     # never split at a stall


def test_buttons_start_stop_and_discard(relay_graph, tmp_path):
    graph, relay, probe = relay_graph()
    probe.press([1, 0], [0, 0])                     # start
    graph.wait_for(lambda: relay.session.recording == 'demo_000', 5.0, 'a button start')
    for i in range(10):
        probe.send_pose(0.5)
        probe.send_twist(0.02)
        time.sleep(0.01)
    graph.wait_for(lambda: relay.session.counts()[1] == 10, 5.0,
                   'the poses')
    probe.press([0, 1], [0, 0])                     # stop: the bag goes into the session
    graph.wait_for(lambda: (tmp_path / 's' / 'demo_000' / 'metadata.yaml').is_file(), 10.0,
                   'demo_000 on disk')
    probe.press([1, 0], [0, 0])
    graph.wait_for(lambda: relay.session.recording == 'demo_001', 5.0, 'the second start')
    probe.press([1, 0], [1, 1], [0, 0])             # both: discard the one in progress
    graph.wait_for(lambda: relay.session.recording is None, 5.0, 'the discard')
    graph.wait_for(lambda: not (tmp_path / RECORDING_DIR / 's' / 'demo_001').exists(), 10.0,
                   'the discarded bag to go')
    assert [b.name for b in bag_reader.find_bags(tmp_path / 's')] == ['demo_000']


def test_services_refuse_what_cannot_be_done_and_bad_input_is_survived(relay_graph, tmp_path):
    graph, relay, probe = relay_graph()
    assert not probe.call('stop_demo').success
    reply = probe.call('discard_demo')
    assert not reply.success and 'no demonstration' in reply.message
    assert probe.call('start_demo').success
    assert 'already recording' in probe.call('start_demo').message
    probe.send_twist(float('nan'))
    probe.send_pose(float('nan'))
    probe.joy.publish(Joy(buttons=[]))           # motion-only Joy: no button information
    graph.wait_for(lambda: relay.stats['bad_inputs'] == 1 and relay.stats['bad_poses'] == 1,
                   5.0, 'the bad messages')

    def good_input_relayed():
        # Sent again until it shows: a stalled host can leave a pose older than pose_timeout
        # when its twist comes, and the relay rightly sends zero then.
        probe.send_pose(0.5)
        probe.send_twist(0.03)
        return any(math.isclose(c[0], 0.03) for _, c in probe.received())
    graph.wait_for(good_input_relayed, 5.0, 'a good input relayed after the bad one')
    reply = probe.call('discard_demo')
    assert reply.success and 'demo_000 discarded' in reply.message
    with pytest.raises(BagFormatError):
        bag_reader.find_bags(tmp_path / 's')          # nothing was kept


def test_the_driver_gets_its_frame_the_bag_the_teachers_command(relay_graph, tmp_path):
    # The defaults: full deflection (1.0, the space mouse driver's default scale) is 0.1 m/s,
    # the teacher commands vx and vy, the twist goes out in the flange frame.
    graph, relay, probe = relay_graph(twist_in_tip_frame=True, linear_scale=0.1, hold_gain=5.0)
    assert probe.call('start_demo').success
    for _ in range(20):
        probe.send_pose(0.5, z=0.29)                 # 1 cm below the plane
        probe.send_twist(1.0, 0.5)
        time.sleep(0.01)
    teacher = np.array([1.0, 0.5, 0.0]) * 0.1 / np.hypot(1.0, 0.5)   # clamped to 0.1 m/s
    graph.wait_for(lambda: any(c[0] < -0.05 for _, c in probe.received()), 5.0,
                   'a command in the flange frame')
    # Tool down: the driver moves along (-vx, vy, -vz) of what it gets; the relay adds 5/s of
    # the 1 cm to the plane and clamps the sum.
    held = teacher + [0.0, 0.0, 0.05]
    expected = np.array([-1.0, 1.0, -1.0]) * held * min(1.0, 0.1 / np.linalg.norm(held))
    sent = [c for _, c in probe.received() if c[0] < -0.05][-1]
    np.testing.assert_allclose(sent[:3], expected, atol=1e-9)
    assert math.isclose(np.linalg.norm(sent[:3]), 0.1)
    assert probe.call('stop_demo').success
    recorded = bag_reader.read_bag(tmp_path / 's' / 'demo_000').commands
    moving = recorded[np.any(recorded != 0.0, axis=1)]
    np.testing.assert_allclose(moving[-1], [*teacher, 0.0, 0.0, 0.0], atol=1e-12)


def test_it_falls_silent_while_another_source_drives(relay_graph):
    graph, relay, probe = relay_graph()
    set_owner = probe.node.create_client(SetParameters, '/teleop_relay/set_parameters')

    def owner(value):
        request = SetParameters.Request(parameters=[
            Parameter('command_owner', Parameter.Type.STRING, value).to_parameter_msg()])
        return graph.call(set_owner, request, 'set_parameters').results[0]

    graph.wait_for(lambda: len(probe.received()) > 5, 5.0, 'the relay\'s stream')
    assert owner('/policy').successful
    t_owned = time.time_ns()
    time.sleep(0.3)
    late = [c for t, c in probe.received() if t > t_owned]
    assert len(late) <= 1 and not any(c.any() for c in late)     # at most the handover's zero
    refused = owner('/replay')
    assert not refused.successful and '/policy' in refused.reason
    assert owner('').successful
    graph.wait_for(lambda: len([t for t, _ in probe.received() if t > t_owned]) > 5, 5.0,
                   'the relay\'s stream again')


# ------------------------------------------------------------------------------------------------
# Crash safety: the relay in its own process


def _record_demo(probe, n=15):
    reply = probe.call('start_demo')
    assert reply.success, reply.message
    for i in range(n):
        probe.send_pose(0.5 + 0.001 * i)
        probe.send_twist(0.02)
        time.sleep(0.01)
    return reply


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM, signal.SIGKILL],
                         ids=['SIGINT', 'SIGTERM', 'SIGKILL'])
def test_a_stop_by_signal_keeps_every_completed_demonstration(ros_graph, node_processes,
                                                              tmp_path, sig):
    out = tmp_path / 'demos'
    proc = node_processes(RELAY, {'output_dir': str(out), 'session': 'crash'})
    graph = ros_graph()
    probe = Probe(graph)
    probe.wait_ready(timeout=60.0)
    for _ in range(2):
        _record_demo(probe)
        reply = probe.call('stop_demo')
        assert reply.success and 'recorded' in reply.message, reply.message
    _record_demo(probe)
    partial = out / RECORDING_DIR / 'crash' / 'demo_002'
    graph.wait_for(lambda: any(partial.glob('*.mcap')), 10.0, 'the third bag to be open')
    time.sleep(0.2)  # the third demonstration's messages reach the relay
    proc.send_signal(sig)
    code = proc.wait(timeout=30)
    session = out / 'crash'
    if sig == signal.SIGKILL:
        assert code == -signal.SIGKILL
        # Only the demonstration in progress is lost; it stays in the recording folder.
        assert [b.name for b in bag_reader.find_bags(session)] == ['demo_000', 'demo_001']
        assert (partial.is_dir() and not (partial / 'metadata.yaml').exists())
    else:
        assert code == 0, proc.read_log()
        # The open bag was closed with its metadata and joined the session.
        assert [b.name for b in bag_reader.find_bags(session)] == ['demo_000', 'demo_001',
                                                                   'demo_002']
        assert not partial.exists()
        assert len(bag_reader.read_bag(session / 'demo_002').poses) > 0
    dataset = bag_reader.read_dataset(session)
    assert dataset.n_episodes == len(bag_reader.find_bags(session))
    for bag in bag_reader.find_bags(session)[:2]:
        assert len(bag_reader.read_bag(bag).poses) == 15


def test_ctrl_c_pressed_again_while_closing_still_exits_0_with_the_bag_closed(
        ros_graph, node_processes, tmp_path):
    out = tmp_path / 'demos'
    proc = node_processes(RELAY, {'output_dir': str(out), 'session': 'impatient'})
    graph = ros_graph()
    probe = Probe(graph)
    probe.wait_ready(timeout=60.0)
    _record_demo(probe)
    partial = out / RECORDING_DIR / 'impatient' / 'demo_000'
    graph.wait_for(lambda: any(partial.glob('*.mcap')), 10.0, 'the bag to be open')
    time.sleep(0.2)  # the demonstration's messages reach the relay
    # Ctrl-C, then Ctrl-C again and again every 10 ms until the relay is gone: some land
    # while it closes the bag, some after.
    proc.send_signal(signal.SIGINT)
    deadline = time.monotonic() + 30.0
    while proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
        proc.send_signal(signal.SIGINT)
    code = proc.wait(timeout=5)
    log = proc.read_log()
    assert code == 0, log
    assert 'Traceback' not in log, log
    assert [b.name for b in bag_reader.find_bags(out / 'impatient')] == ['demo_000']
    assert len(bag_reader.read_bag(out / 'impatient' / 'demo_000').poses) == 15


def test_poses_travel_as_bytes_and_others_are_read_and_recorded_in_plain_cdr(relay_graph,
                                                                             tmp_path):
    """A pose is read from its bytes and recorded as received; bytes the relay's own reading
    does not take (here, encapsulation options it does not know) go through rclpy's
    deserializer for the hold and are recorded serialized again, in plain CDR."""
    graph, relay, probe = relay_graph()
    assert probe.call('start_demo').success
    plain = serialize_message(convert.array_to_pose([0.5, 0.0, 0.3, *TOOL_DOWN_QUAT], 1))
    optioned = b'\x00\x01\x00\x01' + serialize_message(
        convert.array_to_pose([0.6, 0.0, 0.3, *TOOL_DOWN_QUAT], 2))[4:]
    for data in (plain, optioned):
        relay._on_pose(data)        # the hold's and the recording's subscription
    assert relay.stats['bad_poses'] == 0 and relay.stats['poses'] == 2
    assert relay._relay.sender.rotation is not None
    assert probe.call('stop_demo').success
    streams = bag_reader.read_bag(tmp_path / 's' / 'demo_000')
    np.testing.assert_allclose(streams.poses[:, 0], [0.5, 0.6])
