"""One owner of ``/lbr/command/twist`` over real DDS: relay, policy node and replay take turns.

The relay relays a steady space-mouse stream the whole time; the policy node is switched on and
off through ``~/enable``, and a replay plays recorded commands.  What arrives on the command
topic is told apart by its values (the relay's ``vx`` against the policy's ``vy`` and the
replay's ``-vx``): it must come in runs, one source after the other, never interleaved.
"""

import threading
import time

import numpy as np
from geometry_msgs.msg import Twist
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from std_srvs.srv import SetBool

from umanip_ros.core.data.bag_writer import write_demonstration
from umanip_ros.core.data.schema import (
    COMMAND_TOPIC, POSE_TOPIC, SPACENAV_TWIST_TOPIC, TOOL_DOWN_QUAT)
from umanip_ros.nodes import convert
from umanip_ros.nodes.policy import PolicyRunner
from umanip_ros.nodes.replay import BagReplayer
from umanip_ros.nodes.teleop_relay import TeleopRelay

# A base-frame driver, the relay's input passed on in m/s, poses that stay fresh.
SENDER = {'twist_in_tip_frame': False, 'plane_z': 0.3}


class _Sideways:
    """A stand-in policy whose action (vy only) tells its commands from the relay's (vx)."""

    state_names_ = ('x', 'y')
    action_names_ = ('vx', 'vy')

    def predict(self, state):
        return np.array([0.0, 0.04])


def source(twist):
    """Who sent a command: 'relay' (+vx), 'policy' (vy), 'replay' (-vx), or None for a zero."""
    if twist[1] > 1e-6:
        return 'policy'
    if twist[0] > 1e-6:
        return 'relay'
    if twist[0] < -1e-6:
        return 'replay'
    return None


class Arm:
    """The test's space mouse and pose source, and the arm's command subscription."""

    def __init__(self, graph):
        self.node = graph.probe('arm')
        self._lock = threading.Lock()
        self.commands = []
        self.node.create_subscription(Twist, COMMAND_TOPIC, self._on_command,
                                      QoSProfile(depth=100))
        mouse = self.node.create_publisher(Twist, SPACENAV_TWIST_TOPIC, 100)
        pose = self.node.create_publisher(type(convert.array_to_pose(np.zeros(7), 0)),
                                          POSE_TOPIC, 10)
        self.node.create_timer(0.01, lambda: mouse.publish(
            convert.array_to_twist([0.03, 0, 0, 0, 0, 0])))
        self.node.create_timer(0.02, lambda: pose.publish(convert.array_to_pose(
            [0.5, 0.0, 0.3, *TOOL_DOWN_QUAT], time.time_ns())))

    def _on_command(self, msg):
        with self._lock:
            self.commands.append(source(convert.twist_to_array(msg)))

    def runs(self):
        """The sources in the order their commands arrived, repeats and zeros merged."""
        with self._lock:
            sources = [s for s in self.commands if s is not None]
        return [s for i, s in enumerate(sources) if i == 0 or s != sources[i - 1]]


def relay_and_arm(graph, tmp_path):
    graph.add(TeleopRelay(context=graph.context, parameter_overrides=[
        Parameter(k, value=v) for k, v in {'output_dir': str(tmp_path), 'session': 's',
                                           'linear_scale': 1.0, **SENDER}.items()]))
    arm = Arm(graph)
    graph.wait_for(lambda: 'relay' in arm.runs(), 10.0, 'the relay driving the arm')
    return arm


def test_relay_and_policy_take_turns_and_never_interleave(ros_graph, tmp_path):
    graph = ros_graph()
    arm = relay_and_arm(graph, tmp_path)
    policy = graph.add(PolicyRunner(policy=_Sideways(), context=graph.context,
                                    parameter_overrides=[Parameter(k, value=v)
                                                         for k, v in SENDER.items()]))
    enable = arm.node.create_client(SetBool, '/policy/enable')
    assert not policy.enabled                         # it starts disabled
    time.sleep(0.3)
    assert arm.runs() == ['relay']
    for turn in range(3):
        reply = graph.call(enable, SetBool.Request(data=True), 'enable')
        assert reply.success and 'took the arm from /teleop_relay' in reply.message
        graph.wait_for(lambda: arm.runs()[-1] == 'policy', 5.0, 'the policy driving')
        time.sleep(0.3)
        reply = graph.call(enable, SetBool.Request(data=False), 'disable')
        assert reply.success and 'gave the arm back' in reply.message
        graph.wait_for(lambda: arm.runs()[-1] == 'relay', 5.0, 'the relay driving again')
        time.sleep(0.2)
    # Six hand-overs and not one more: the streams came one after the other.
    assert arm.runs() == ['relay', 'policy'] * 3 + ['relay']
    assert policy.stats['published'] > 60


def test_a_second_source_is_refused_while_one_drives(ros_graph, tmp_path):
    graph = ros_graph()
    arm = relay_and_arm(graph, tmp_path)
    bag = tmp_path / 'commands'
    n = 40
    stamps = 10 ** 9 + np.arange(n) * 10 ** 7
    write_demonstration(bag, stamps, np.tile([0.5, 0.0, 0.3, *TOOL_DOWN_QUAT], (n, 1)),
                        np.tile([-0.02, 0, 0, 0, 0, 0], (n, 1)))
    replay = graph.add(BagReplayer(context=graph.context, parameter_overrides=[
        Parameter('bag_path', value=str(bag)), Parameter('topics', value=[COMMAND_TOPIC]),
        Parameter('start_delay', value=0.5), Parameter('rate', value=0.5)]))
    graph.wait_for(lambda: 'replay' in arm.runs(), 10.0, 'the replay driving')
    # While the replay holds the arm, the policy cannot take it.
    policy = graph.add(PolicyRunner(policy=_Sideways(), context=graph.context,
                                    parameter_overrides=[Parameter(k, value=v)
                                                         for k, v in SENDER.items()]))
    reply = graph.call(arm.node.create_client(SetBool, '/policy/enable'),
                       SetBool.Request(data=True), 'enable')
    assert not reply.success and '/replay' in reply.message and not policy.enabled
    graph.wait_for(replay.done.done, 10.0, 'the end of the playback')
    assert replay.done.result() == n
    graph.wait_for(lambda: arm.runs()[-1] == 'relay', 5.0, 'the relay driving again')
    assert arm.runs() == ['relay', 'replay', 'relay']
    # By hand, too: `ros2 param set /teleop_relay command_owner ...` follows the same rule.
    owner = arm.node.create_client(SetParameters, '/teleop_relay/set_parameters')
    request = SetParameters.Request(parameters=[
        Parameter('command_owner', Parameter.Type.STRING, '/someone').to_parameter_msg()])
    assert graph.call(owner, request, 'set_parameters').results[0].successful
    request.parameters[0].value.string_value = '/else'
    result = graph.call(owner, request, 'set_parameters').results[0]
    assert not result.successful and '/someone' in result.reason
