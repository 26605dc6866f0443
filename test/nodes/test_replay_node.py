"""The ``replay`` node over real DDS: timing, rate, topic selection, loop, exit codes.

(Named ``test_replay_node.py``: ``test/core/test_replay.py`` has the other basename, and the test
folders are not packages.)
"""

import threading

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import PoseStamped, Twist
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, qos_profile_sensor_data

from umanip_ros.core import paths
from umanip_ros.core.data import bag_writer
from umanip_ros.core.data.schema import COMMAND_TOPIC, POSE_TOPIC
from umanip_ros.core.errors import UmanipError
from umanip_ros.nodes import convert
from umanip_ros.nodes.replay import BagReplayer, DEFAULTS

T0 = 1_700_000_000 * 10 ** 9
# Irregular command times (ms): a player that ignored them would show.
COMMAND_MS = np.array([0, 40, 60, 200, 230, 400, 410, 600])
POSE_MS = np.array([10, 300])


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    stamps = T0 + COMMAND_MS * 10 ** 6
    commands = np.zeros((len(stamps), 6))
    commands[:, 0] = 0.01 * np.arange(1, len(stamps) + 1)
    poses = np.array([[0.5, 0.1, 0.3, 1.0, 0.0, 0.0, 0.0], [0.6, 0.2, 0.3, 1.0, 0.0, 0.0, 0.0]])
    return bag_writer.write_demonstration(tmp_path_factory.mktemp('bags') / 'demo_000', stamps,
                                          poses, commands, pose_stamps_ns=T0 + POSE_MS * 10 ** 6)


class Listener:
    """Records what arrives on the command and pose topics, with the replayer's publish times."""

    def __init__(self, node):
        self._lock = threading.Lock()
        self.commands, self.poses = [], []
        node.create_subscription(Twist, COMMAND_TOPIC, self._on_command, QoSProfile(depth=100))
        # Best effort, as the relay and the policy node subscribe: the replay must match it.
        node.create_subscription(PoseStamped, POSE_TOPIC, self._on_pose, qos_profile_sensor_data)

    def _on_command(self, msg, info):
        with self._lock:
            self.commands.append((info['source_timestamp'], msg.linear.x))

    def _on_pose(self, msg):
        with self._lock:
            self.poses.append((convert.time_to_ns(msg.header.stamp), msg.pose.position.x))


@pytest.fixture
def replay_graph(ros_graph, bag):
    def make(**params):
        graph = ros_graph()
        listener = Listener(graph.probe('listener'))
        values = {'bag_path': str(bag), 'start_delay': 0.5, **params}
        node = graph.add(BagReplayer(context=graph.context, parameter_overrides=[
            Parameter(k, value=v) for k, v in values.items()]))
        return graph, node, listener
    return make


def test_yaml_matches_declared_defaults(ros_graph, declared_defaults, bag):
    graph = ros_graph()
    node = graph.add(BagReplayer(context=graph.context, parameter_overrides=[
        Parameter('bag_path', value=str(bag))]))
    text = (paths.config_dir() / 'replay.yaml').read_text()
    assert yaml.safe_load(text) == {'replay': {'ros__parameters': DEFAULTS}}
    assert declared_defaults(node) == {**DEFAULTS, 'bag_path': str(bag)}


def test_messages_keep_their_recorded_timing_at_the_rate(replay_graph):
    graph, node, listener = replay_graph(rate=2.0)
    graph.wait_for(node.done.done, 10.0, 'the playback to end')
    graph.wait_for(lambda: len(listener.commands) == len(COMMAND_MS), 5.0, 'every command')
    stamps, values = zip(*listener.commands)
    np.testing.assert_allclose(values, 0.01 * np.arange(1, len(COMMAND_MS) + 1))
    # The intervals between the replayer's publish times are the recorded ones over the rate
    # (the median error is robust to the odd scheduling hiccup of a busy machine), and the
    # whole playback lasts the recorded 0.6 s over the rate: 0.3 s, not 0.6 s.
    intervals = np.diff(stamps) / 1e9
    expected = np.diff(COMMAND_MS) / 1000 / 2.0
    assert np.median(np.abs(intervals - expected)) < 0.005, (intervals, expected)
    assert 0.29 < (stamps[-1] - stamps[0]) / 1e9 < 0.45, (intervals, expected)
    # The poses came too, with their recorded header stamps.
    graph.wait_for(lambda: len(listener.poses) == 2, 5.0, 'the poses')
    assert [t for t, _ in listener.poses] == list(T0 + POSE_MS * 10 ** 6)
    assert node.done.result() == len(COMMAND_MS) + len(POSE_MS)


def test_topic_selection_and_loop(replay_graph):
    graph, node, listener = replay_graph(topics=[COMMAND_TOPIC], rate=4.0, loop=True)
    n = len(COMMAND_MS)
    graph.wait_for(lambda: len(listener.commands) >= 2 * n + 1, 10.0, 'two passes')
    assert not node.done.done()
    values = [v for _, v in listener.commands[:2 * n]]
    np.testing.assert_allclose(values, np.tile(0.01 * np.arange(1, n + 1), 2))
    stamps = np.array([t for t, _ in listener.commands[:n + 1]])
    # Pass two starts one mean interval (over the rate) after the end of pass one.
    seam = (stamps[n] - stamps[n - 1]) / 1e9
    assert seam > 600 / (n - 1) / 1000 / 4.0 - 0.01
    assert listener.poses == []


def test_bad_configuration_raises_by_name(ros_graph, bag, tmp_path):
    graph = ros_graph()
    for params, match in (({'bag_path': str(tmp_path / 'missing')}, 'no such'),
                          ({'bag_path': ''}, 'bag_path'),
                          ({'bag_path': str(bag), 'rate': 0.0}, 'rate'),
                          ({'bag_path': str(bag), 'topics': ['/nope']}, 'topics'),
                          ({'bag_path': str(bag), 'start_delay': -1.0}, 'start_delay')):
        with pytest.raises(UmanipError, match=match):
            BagReplayer(context=graph.context, parameter_overrides=[
                Parameter(k, value=v) for k, v in params.items()])


def test_the_process_exits_0_when_done_and_1_on_a_bad_bag(node_processes, bag, tmp_path):
    done = node_processes('umanip_ros.nodes.replay',
                          {'bag_path': str(bag), 'start_delay': 0.1, 'rate': 4.0})
    assert done.wait(timeout=60) == 0, done.read_log()
    assert 'done: 10 messages' in done.read_log()
    bad = node_processes('umanip_ros.nodes.replay', {'bag_path': str(tmp_path / 'missing')})
    assert bad.wait(timeout=60) == 1
    assert 'cannot start' in bad.read_log() and 'missing' in bad.read_log()
