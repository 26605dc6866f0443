"""``run_node``, the life cycle of every node process: how it stops, in what order, and how not.

A small node of the test's own runs under ``run_node`` in a process of its own; it publishes
from a 1 kHz timer of its executor and one of an input thread (both always busy, as the
simulator's and the relay's are) and reports, as it is
destroyed, whether its context is still valid, then publishes once more.  Stopped by SIGINT or
SIGTERM it must exit 0 with no traceback, destroyed before its context is shut down: rclpy's own
signal handlers shut the context down under the spinning executor and the live node.  A callback
that fails, in the executor or in an input thread, still stops the node with its traceback.
"""

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest

REPO = Path(__file__).resolve().parents[2]
NODE = '''
import sys

from rclpy.node import Node
from std_msgs.msg import String

from umanip_ros.nodes.input_thread import InputThread
from umanip_ros.nodes.run import run_node


class Busy(Node):
    def __init__(self):
        super().__init__('run_node_probe')
        self.pub = self.create_publisher(String, 'run_node_probe', 10)
        self.create_timer(0.001, lambda: self._tick('executor'))
        self.input = InputThread(self)
        self.input.timer(0.001, lambda: self._tick('input thread'))
        self.input.start()
        self.get_logger().info('up')

    def _tick(self, where):
        if FAIL == where:
            raise RuntimeError(f'a callback failed in the {where}')
        if FAIL == 'rcl' and where == 'input thread':     # an rcl error, not at shutdown
            from rclpy.impl.implementation_singleton import rclpy_implementation
            raise rclpy_implementation.RCLError('an rcl call failed in the input thread')
        self.pub.publish(String(data='tick'))

    def destroy_node(self):
        self.input.stop()
        print(f'destroyed; context ok: {self.context.ok()}', flush=True)
        self.pub.publish(String(data='a last word'))
        super().destroy_node()


sys.exit(run_node(Busy, 'run_node_probe'))
'''


def _start(fail=None):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (str(REPO), os.environ.get('PYTHONPATH')) if p))
    return subprocess.Popen([sys.executable, '-c', f'FAIL = {fail!r}\n' + NODE], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_a_stop_signal_stops_spinning_then_destroys_then_shuts_down(sig):
    proc = _start()
    try:
        first = proc.stdout.readline()
        assert 'up' in first, first + proc.communicate(timeout=30)[0]
        time.sleep(0.3)
        proc.send_signal(sig)
        out = first + proc.communicate(timeout=30)[0]
    finally:
        proc.kill()
    assert proc.returncode == 0, out
    assert 'destroyed; context ok: True' in out, out
    assert 'Traceback' not in out, out


@pytest.mark.parametrize('where, error', [
    ('executor', 'RuntimeError: a callback failed in the executor'),
    ('input thread', 'RuntimeError: a callback failed in the input thread'),
    # An rcl error ends the input thread quietly only while the node shuts down.
    ('rcl', 'RCLError: an rcl call failed in the input thread'),
])
def test_a_failing_callback_still_shows_its_traceback_and_exits_1(where, error):
    proc = _start(fail=where)
    try:
        out = proc.communicate(timeout=60)[0]
    finally:
        proc.kill()
    assert proc.returncode == 1, out
    assert error in out, out
    # The node and the context were shut down in order before the error was raised.
    assert 'destroyed; context ok: True' in out, out


def test_clock_ns_reads_the_nodes_clock_simulated_time_included(ros_context):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock

    from umanip_ros.nodes.convert import ns_to_clock
    from umanip_ros.nodes.run import clock_ns
    context = ros_context()
    node = rclpy.create_node('clock_ns_test', context=context)
    executor = SingleThreadedExecutor(context=context)
    try:
        now = clock_ns(node)
        before = node.get_clock().now().nanoseconds
        assert before <= now() <= node.get_clock().now().nanoseconds
        node.set_parameters([Parameter('use_sim_time', value=True)])
        pub = node.create_publisher(Clock, '/clock', 10)
        executor.add_node(node)
        deadline = time.monotonic() + 10.0
        while now() != 42_000_000_123 and time.monotonic() < deadline:
            pub.publish(ns_to_clock(42_000_000_123))
            executor.spin_once(timeout_sec=0.05)
        assert now() == 42_000_000_123 == node.get_clock().now().nanoseconds
    finally:
        executor.shutdown()
        node.destroy_node()
