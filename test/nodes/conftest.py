"""Shared fixtures for the node tests: rclpy contexts and spinning graphs.

Every test gets its own ``rclpy.Context`` (on the run's ``ROS_DOMAIN_ID``, see
``test/conftest.py``), so nothing leaks between tests.  :class:`Graph` spins the nodes under test
and the test's own probe nodes in a ``MultiThreadedExecutor`` (the package's, see
``umanip_ros/nodes/executor.py``) on a background thread; tests wait for what they expect with
:meth:`Graph.wait_for`, a bounded polling loop.  ``declared_defaults`` reads a node's declared
parameter defaults, for the tests that compare them with ``config/<node>.yaml``.  Nodes in
processes of their own: ``node_processes`` in ``test/conftest.py``.
"""

import threading
import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from umanip_ros.nodes.executor import MultiThreadedExecutor


def wait_until(predicate, timeout, what, period=0.01):
    """Poll ``predicate`` until it returns something truthy; fail after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f'timed out after {timeout} s waiting for {what}')
        time.sleep(period)


class Graph:
    """Nodes of one context, spun by a multi-threaded executor in a background thread."""

    def __init__(self):
        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = MultiThreadedExecutor(num_threads=4, context=self.context)
        self.nodes = []
        self._thread = None
        self._stop = threading.Event()

    def add(self, node):
        """Spin ``node`` (built with ``context=graph.context``); returns it."""
        self.nodes.append(node)
        self.executor.add_node(node)
        if self._thread is None:
            self._thread = threading.Thread(target=self._spin, daemon=True)
            self._thread.start()
        return node

    def probe(self, name, sim_time=False):
        """A plain node for the test's own publishers and subscriptions, spinning."""
        overrides = [Parameter('use_sim_time', value=True)] if sim_time else []
        return self.add(Node(name, context=self.context, parameter_overrides=overrides))

    def _spin(self):
        while not self._stop.is_set() and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except rclpy.executors.ExternalShutdownException:
                return

    def wait_for(self, predicate, timeout=10.0, what='the condition'):
        return wait_until(predicate, timeout, what)

    def call(self, client, request, what, timeout=10.0):
        """Call a service once it is there; its response (fails after ``timeout`` s each)."""
        self.wait_for(client.service_is_ready, timeout, f'the {what} service')
        future = client.call_async(request)
        self.wait_for(future.done, timeout, f'the {what} reply')
        return future.result()

    def close(self):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self.executor.shutdown(timeout_sec=2.0)
        for node in reversed(self.nodes):
            node.destroy_node()
        self.context.try_shutdown()


@pytest.fixture
def ros_context():
    """Factory of initialised ``rclpy.Context`` objects, all shut down after the test."""
    contexts = []

    def make():
        context = Context()
        rclpy.init(context=context)
        contexts.append(context)
        return context

    yield make
    for context in contexts:
        context.try_shutdown()


@pytest.fixture
def ros_graph():
    """Factory of :class:`Graph` objects, all closed after the test."""
    graphs = []

    def make():
        graph = Graph()
        graphs.append(graph)
        return graph

    yield make
    for graph in graphs:
        graph.close()


@pytest.fixture
def declared_defaults():
    """``defaults(node)``: the parameters ``node`` declares with a value, less rclpy's own."""

    def defaults(node):
        builtin = Node('builtin_parameters', context=node.context)
        own = set(builtin._parameters)
        builtin.destroy_node()
        return {name: p.value for name, p in node._parameters.items()
                if name not in own and p.type_ != Parameter.Type.NOT_SET}

    return defaults
