"""The ``policy`` node over real DDS: clamp, watchdog, bad poses, ~/enable, bad models, and a
base-frame policy on the driver-like simulator that reads twists in the flange frame."""

import json
import math
import threading
import time

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import PoseStamped, Twist
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from std_srvs.srv import SetBool

from umanip_ros.core import paths
from umanip_ros.core.data.schema import COMMAND_TOPIC, POSE_TOPIC, TOOL_DOWN_QUAT
from umanip_ros.core.policy import BCPolicy, load_policy
from umanip_ros.core.robot.control import clamp_twist
from umanip_ros.core.task.scenario import load_scenario
from umanip_ros.nodes import convert
from umanip_ros.nodes.ee_pose import EndEffectorPublisher
from umanip_ros.nodes.iiwa_sim import IiwaSimulator
from umanip_ros.nodes.policy import DEFAULTS, PolicyRunner

MAX_LINEAR = 0.1


@pytest.fixture(scope='module')
def model(tmp_path_factory):
    """A tiny BC policy whose actions (about 1 m/s) are far above the speed limit."""
    rng = np.random.default_rng(0)
    states = rng.uniform([0.4, -0.2], [0.7, 0.2], size=(200, 2))
    actions = np.column_stack([1.0 + states[:, 1], -0.5 + 0 * states[:, 0]])
    policy = BCPolicy(hidden=(16,), steps=100, random_state=0).fit(
        states, actions, state_names=('x', 'y'), action_names=('vx', 'vy'))
    return policy.save(tmp_path_factory.mktemp('model') / 'policy')


class Probe:
    def __init__(self, graph):
        self.graph = graph
        self.node = graph.probe('probe')
        self.pose = self.node.create_publisher(PoseStamped, POSE_TOPIC, 10)
        self.enable = self.node.create_client(SetBool, '/policy/enable')
        self._lock = threading.Lock()
        self.commands = []  # (the policy node's publish time ns, (6,) array)
        self.node.create_subscription(Twist, COMMAND_TOPIC, self._on_command,
                                      QoSProfile(depth=100))

    def _on_command(self, msg, info):
        with self._lock:
            self.commands.append((info['source_timestamp'], convert.twist_to_array(msg)))

    def received(self, after=0):
        with self._lock:
            return [(t, c) for t, c in self.commands if t > after]

    def send_pose(self, x, y, frame='lbr_link_0'):
        self.pose.publish(convert.array_to_pose([x, y, 0.3, *TOOL_DOWN_QUAT], time.time_ns(),
                                                frame))

    def set_enabled(self, on):
        future = self.enable.call_async(SetBool.Request(data=on))
        self.graph.wait_for(future.done, 10.0, '~/enable to answer')
        return future.result()


@pytest.fixture
def policy_graph(ros_graph, model):
    def make(**params):
        graph = ros_graph()
        # A base-frame driver and the plane at the poses' height: the command is the action.
        values = {'model_path': str(model), 'pose_timeout': 0.2, 'enabled': True,
                  'relay_node': '', 'twist_in_tip_frame': False, 'plane_z': 0.3, **params}
        node = graph.add(PolicyRunner(context=graph.context, parameter_overrides=[
            Parameter(k, value=v) for k, v in values.items()]))
        probe = Probe(graph)
        graph.wait_for(lambda: probe.enable.service_is_ready()
                       and probe.pose.get_subscription_count() > 0
                       and probe.node.count_publishers(COMMAND_TOPIC) > 0, 10.0,
                       'the policy node to be discovered')
        return graph, node, probe
    return make


def test_yaml_matches_declared_defaults(ros_graph, declared_defaults, model):
    graph = ros_graph()
    node = graph.add(PolicyRunner(context=graph.context, parameter_overrides=[
        Parameter('model_path', value=str(model))]))
    text = (paths.config_dir() / 'policy.yaml').read_text()
    assert yaml.safe_load(text) == {'policy': {'ros__parameters': DEFAULTS}}
    assert declared_defaults(node) == {**DEFAULTS, 'model_path': str(model)}


def test_commands_are_the_clamped_policy_action(policy_graph, model):
    graph, node, probe = policy_graph()
    xy = (0.55, 0.1)
    t0 = time.time_ns()
    for _ in range(10):
        probe.send_pose(*xy)
        time.sleep(0.02)
    graph.wait_for(lambda: any(c.any() for _, c in probe.received(t0)), 5.0, 'a command')
    action = load_policy(model).predict(np.array(xy))
    assert np.linalg.norm(action) > 2 * MAX_LINEAR          # the clamp has work to do
    expected = clamp_twist([*action, 0, 0, 0, 0], MAX_LINEAR, 0.1)
    moving = [c for _, c in probe.received(t0) if c.any()]
    for c in moving:
        np.testing.assert_allclose(c, expected, atol=1e-12)
    assert math.isclose(np.linalg.norm(moving[0][:3]), MAX_LINEAR)


def test_a_stale_or_bad_pose_gives_zero(policy_graph):
    graph, node, probe = policy_graph()
    for _ in range(5):
        probe.send_pose(0.55, 0.0)
        time.sleep(0.02)
    t_pose = time.time_ns()
    graph.wait_for(lambda: probe.received(t_pose + 6e8), 5.0, 'commands after the timeout')
    # Held while the pose is fresh (pose_timeout 0.2 s), zero once it is stale (with a margin
    # for the pose's delivery).
    assert any(c.any() for _, c in probe.received(t_pose + 5e7))
    late = probe.received(t_pose + 3.5e8)
    assert late and not any(c.any() for _, c in late)
    for bad in ({'x': float('nan'), 'y': 0.0}, {'x': 0.55, 'y': 0.0, 'frame': 'world'}):
        probe.send_pose(0.55, 0.0)
        graph.wait_for(lambda: any(c.any() for _, c in probe.received(time.time_ns() - 2e7)),
                       5.0, 'commands again after a good pose')
        before = node.stats['bad_poses']
        probe.send_pose(**bad)
        graph.wait_for(lambda: node.stats['bad_poses'] == before + 1, 5.0, 'the bad pose')
        t_bad = time.time_ns()
        graph.wait_for(lambda: len(probe.received(t_bad)) >= 5, 5.0, 'commands after it')
        assert not any(c.any() for _, c in probe.received(t_bad))


def test_enable_stops_and_starts_the_commands(policy_graph):
    graph, node, probe = policy_graph(enabled=False)
    probe.send_pose(0.55, 0.0)
    time.sleep(0.3)
    assert probe.received() == [] and node.stats['published'] == 0
    reply = probe.set_enabled(True)
    assert reply.success and reply.message.startswith('enabled') and node.enabled
    graph.wait_for(lambda: len(probe.received()) >= 5, 5.0, 'commands once enabled')
    reply = probe.set_enabled(False)
    assert reply.success and reply.message.startswith('disabled') and not node.enabled
    t_off = time.time_ns()
    time.sleep(0.3)
    assert not probe.received()[-1][1].any()     # the last command is the zero sent on disabling
    assert probe.received(t_off + 5e7) == []     # and nothing follows


def test_a_new_model_path_replaces_the_policy_while_disabled(policy_graph, tmp_path):
    graph, node, probe = policy_graph(enabled=False)
    # A slow policy: a constant (0.02, -0.01) m/s, under the clamp.
    rng = np.random.default_rng(1)
    states = rng.uniform([0.4, -0.2], [0.7, 0.2], size=(200, 2))
    slow = BCPolicy(hidden=(8,), steps=300, random_state=0).fit(
        states, np.tile([0.02, -0.01], (200, 1)), state_names=('x', 'y'),
        action_names=('vx', 'vy')).save(tmp_path / 'slow')
    params = probe.node.create_client(SetParameters, '/policy/set_parameters')

    def set_model(path):
        request = SetParameters.Request(parameters=[
            Parameter('model_path', value=str(path)).to_parameter_msg()])
        return graph.call(params, request, 'set_parameters').results[0]

    bad = set_model(tmp_path / 'nowhere')
    assert not bad.successful and 'no such policy directory' in bad.reason
    assert set_model(slow).successful
    assert node.get_parameter('model_path').value == str(slow)
    assert probe.set_enabled(True).success
    refused = set_model(tmp_path / 'nowhere')
    assert not refused.successful and 'disable it' in refused.reason
    t0 = time.time_ns()
    for _ in range(10):
        probe.send_pose(0.55, 0.1)
        time.sleep(0.02)
    graph.wait_for(lambda: any(c.any() for _, c in probe.received(t0)), 5.0, 'a command')
    expected = [*load_policy(slow).predict(np.array([0.55, 0.1])), 0, 0, 0, 0]
    assert abs(expected[0] - 0.02) < 0.005 and abs(expected[1] + 0.01) < 0.005
    for c in [c for _, c in probe.received(t0) if c.any()]:
        np.testing.assert_allclose(c, expected, atol=1e-12)


@pytest.mark.parametrize('case', ['missing', 'empty', 'corrupt', 'nested'])
def test_a_missing_or_bad_model_exits_with_code_1(node_processes, tmp_path, case):
    if case == 'missing':
        path, needle = tmp_path / 'nowhere', 'no such policy directory'
    elif case == 'empty':
        path, needle = '', 'model_path'
    else:
        path = tmp_path / case
        path.mkdir()
        if case == 'corrupt':
            text, needle = json.dumps({'format_version': 1, 'kind': 'bc'}), 'hyperparameters'
        else:
            # Deeper than Python's recursion limit: the JSON parser itself gives up.
            text, needle = '[' * 100_000 + ']' * 100_000, 'nested too deeply'
        (path / 'config.json').write_text(text)
    proc = node_processes('umanip_ros.nodes.policy', {'model_path': str(path) or "''"})
    assert proc.wait(timeout=60) == 1
    log = proc.read_log()
    assert 'cannot start' in log and needle in log, log
    assert 'Traceback' not in log, log


class _Towards:
    """A stand-in policy: always the same base-frame action, here towards the goal (-x)."""

    state_names_ = ('x', 'y')
    action_names_ = ('vx', 'vy')

    def predict(self, state):
        return np.array([-0.05, 0.0])


@pytest.mark.parametrize('tip_frame', [True, False], ids=['tip-frame sender', 'base-frame sender'])
def test_a_base_frame_policy_drives_the_tip_frame_driver_the_right_way(ros_graph, tip_frame):
    # The driver-like simulator reads twists in the flange frame (its default, as the current
    # driver's); the policy's action is in the base frame, the frame of the poses it learnt from.
    scenario = load_scenario('one_obstacle')
    graph = ros_graph()
    graph.add(IiwaSimulator(context=graph.context, parameter_overrides=[
        Parameter('scenario', value='one_obstacle'), Parameter('publish_clock', value=True),
        Parameter('real_time_factor', value=2.0)]))
    graph.add(EndEffectorPublisher(context=graph.context))
    probe = graph.probe('probe', sim_time=True)
    poses = []
    probe.create_subscription(PoseStamped, POSE_TOPIC,
                              lambda m: poses.append(convert.pose_to_array(m)), 10)
    graph.wait_for(lambda: poses, 10.0, 'poses')
    start = poses[-1]
    graph.add(PolicyRunner(policy=_Towards(), context=graph.context, parameter_overrides=[
        Parameter('use_sim_time', value=True), Parameter('enabled', value=True),
        Parameter('relay_node', value=''), Parameter('plane_z', value=scenario.height),
        Parameter('twist_in_tip_frame', value=tip_frame)]))
    t0 = probe.get_clock().now().nanoseconds
    graph.wait_for(lambda: probe.get_clock().now().nanoseconds > t0 + 2e9, 20.0, '2 s')
    moved = poses[-1][:3] - start[:3]
    print(f'{"tip" if tip_frame else "base"}-frame sender: the flange moved {np.round(moved, 4)}')
    if tip_frame:
        # Along the action, on the plane, the tool still down.
        assert moved[0] < -0.03 and abs(moved[1]) < 0.3 * abs(moved[0])
        assert abs(poses[-1][2] - scenario.height) < 0.003
        assert abs(abs(np.dot(poses[-1][3:], TOOL_DOWN_QUAT)) - 1.0) < 1e-4
    else:
        # What the issue saw on the arm: the driver mirrors x and z, the arm goes the wrong way
        # and even the hold drives it off the plane.
        assert moved[0] > 0.0 and abs(poses[-1][2] - scenario.height) > 0.005
