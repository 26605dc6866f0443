"""``InputThread`` over real DDS: a backlog on several subscriptions is worked through, in order.

The thread takes one message per subscription and round and waits again; a queue that filled
while it was held up must still come out whole, in order, and the subscriptions in turn.
"""

import threading

from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Int32

from umanip_ros.nodes.input_thread import InputThread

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
