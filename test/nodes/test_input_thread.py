"""``InputThread`` over real DDS: a backlog on several subscriptions is worked through, in order;
on sim time it serves ``/clock`` and the executor stays idle.

The thread takes one message per subscription and round and waits again; a queue that filled
while it was held up must still come out whole, in order, and the subscriptions in turn.
"""

import threading
import time

from builtin_interfaces.msg import Time
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Int32

from umanip_ros.nodes.input_thread import InputThread, NotByTheExecutor

N = 300
QOS = QoSProfile(depth=N, reliability=ReliabilityPolicy.RELIABLE)


def test_a_backlog_on_two_subscriptions_comes_out_whole_and_in_order(ros_graph):
    graph = ros_graph()
    node = graph.add(Node('input_thread_test', context=graph.context))
    lock, got = threading.Lock(), {'a': [], 'b': []}

    def keep(topic):
        def callback(msg):
            with lock:
                got[topic].append(msg.data)
        return callback

    thread = InputThread(node, name='test-input')
    for topic in got:
        thread.subscribe(Int32, f'input_thread_{topic}', keep(topic), QOS)
    probe = graph.probe('input_thread_probe')
    pubs = {topic: probe.create_publisher(Int32, f'input_thread_{topic}', QOS) for topic in got}
    graph.wait_for(lambda: all(p.get_subscription_count() for p in pubs.values()), 10.0,
                   'the subscriptions to match')
    try:
        # Queued before the thread runs: a backlog of N on each.
        for k in range(N):
            for pub in pubs.values():
                pub.publish(Int32(data=k))
        thread.start()
        graph.wait_for(lambda: all(len(v) == N for v in got.values()), 10.0, 'every message')
        with lock:
            assert got == {'a': list(range(N)), 'b': list(range(N))}
        # And one more each after the backlog, as they come.
        for pub in pubs.values():
            pub.publish(Int32(data=N))
        graph.wait_for(lambda: all(len(v) == N + 1 for v in got.values()), 10.0, 'the last')
    finally:
        thread.stop()


class CountingExecutor(SingleThreadedExecutor):
    """Counts the entities it considers: a round considers each once, a busy loop endlessly."""

    considered = 0

    def can_execute(self, entity):
        self.considered += 1
        return super().can_execute(entity)


def test_the_sim_clock_is_served_by_the_thread_and_the_executor_stays_idle(ros_graph):
    graph = ros_graph()
    node = Node('input_clock_test', context=graph.context,
                parameter_overrides=[Parameter('use_sim_time', value=True)])
    thread = InputThread(node, name='test-clock')
    callers, ticks = [], []
    sub = thread.take_clock()
    assert sub is not None and sub.topic_name == '/clock'
    assert all(isinstance(e.callback_group, NotByTheExecutor) for e in (sub, *sub.event_handlers))
    set_clock = sub.callback
    sub.callback = lambda msg: (callers.append(threading.current_thread().name), set_clock(msg))
    thread.timer(0.01, lambda: ticks.append((threading.current_thread().name,
                                             node.get_clock().now().nanoseconds)))
    executor = CountingExecutor(context=graph.context)
    executor.add_node(node)
    spinning = threading.Event()
    spinning.set()

    def spin():
        while spinning.is_set():
            executor.spin_once(timeout_sec=0.05)
    spinner = threading.Thread(target=spin, daemon=True)
    probe = graph.probe('input_clock_probe')
    pub = probe.create_publisher(Clock, '/clock', QoSProfile(depth=10))
    graph.wait_for(lambda: pub.get_subscription_count() > 0, 10.0, 'the clock subscription')
    thread.start()
    spinner.start()
    try:
        rounds_before = executor.considered
        # 1.00 .. 1.50 s of sim time, 10 ms a message, five times faster than real time.
        for k in range(51):
            pub.publish(Clock(clock=Time(sec=1, nanosec=k * 10_000_000)))
            time.sleep(0.002)
        graph.wait_for(lambda: node.get_clock().now().nanoseconds == 1_500_000_000, 5.0,
                       'the last clock')
        time.sleep(0.2)
        considered = executor.considered - rounds_before
    finally:
        spinning.clear()
        spinner.join(timeout=5.0)
        thread.stop()
        executor.shutdown(timeout_sec=2.0)
        node.destroy_node()
    assert callers and set(callers) == {'test-clock'}
    # The timer ran on the sim clock, in the thread: 10 ms periods through the half second.
    assert ticks and {name for name, _ in ticks} == {'test-clock'}
    assert len(ticks) >= 25 and all(1e9 <= t <= 1.5e9 for _, t in ticks)
    # About 0.3 s of 50 ms rounds, each considering the node's few dozen entities once; a busy
    # executor (the clock's QoS events left with it) considers them hundreds of times as often.
    assert considered < 1000, considered


def test_take_clock_on_the_wall_clock_takes_nothing(ros_graph):
    graph = ros_graph()
    node = graph.add(Node('input_wall_clock_test', context=graph.context))
    assert InputThread(node, name='test-wall').take_clock() is None
