"""The multi-threaded executor that does not re-queue waiting tasks (ros2/rclpy#1452), and
``until_done``, a coroutine callback's wait.

The pool's only thread is held by a slow callback while a 50 Hz timer comes due: rclpy's own
executor yields the timer's waiting task again on every round and submits it over and over
(7 times in 0.3 s when measured); ours submits it once, and it runs when the thread is free.
A service that waits with ``until_done`` answers under an executor that has nothing else to do.
"""

from concurrent.futures import Future
import threading
import time
from collections import Counter

import pytest
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_srvs.srv import Trigger

from umanip_ros.nodes.executor import MultiThreadedExecutor, until_done


@pytest.mark.filterwarnings('ignore:MultiThreadedExecutor is used with a single thread')
def test_a_waiting_task_is_submitted_once(ros_context):
    context = ros_context()
    executor = MultiThreadedExecutor(num_threads=1, context=context)
    node = Node('executor_probe', context=context)
    group = ReentrantCallbackGroup()   # nothing but the pool itself holds the tick back
    release, busy = threading.Event(), threading.Event()
    ticks = []

    def hold_the_thread():
        hold.cancel()                  # once
        busy.set()
        release.wait(5.0)

    hold = node.create_timer(0.001, hold_the_thread, callback_group=group)
    node.create_timer(0.02, lambda: ticks.append(time.monotonic()), callback_group=group)
    executor.add_node(node)

    submitted = Counter()
    pool_submit = executor._executor.submit

    def counting_submit(task):
        submitted[task] += 1
        return pool_submit(task)

    executor._executor.submit = counting_submit
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    try:
        assert busy.wait(5.0)
        time.sleep(0.3)                # the tick comes due meanwhile and waits in the queue
        rounds_while_held = sum(submitted.values())
        release.set()
        deadline = time.monotonic() + 5.0
        while len(ticks) < 10 and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        stop.set()
        release.set()
        thread.join(5.0)
        executor.shutdown(timeout_sec=2.0)
        node.destroy_node()
    assert max(submitted.values()) == 1, 'a task was submitted again while it waited'
    # While the thread was held: the hold and the tick, each handed over once.
    assert rounds_while_held == 2
    assert len(ticks) >= 10


@pytest.mark.parametrize('finish', ['done', 'timeout'])
def test_a_coroutine_service_waits_until_done_under_an_idle_executor(ros_context, finish):
    context = ros_context()
    node = Node('until_done_probe', context=context)
    work = Future()

    async def answer(_request, response):
        await until_done(work, 0.5, node.executor.wake)
        response.success = work.done()
        return response

    node.create_service(Trigger, '~/wait', answer)
    client = node.create_client(Trigger, '~/wait')
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    stop = threading.Event()

    def spin():                        # no timeout: a round only when something happens
        while not stop.is_set() and context.ok():
            executor.spin_once()

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    try:
        assert client.wait_for_service(timeout_sec=10.0)
        reply = client.call_async(Trigger.Request())
        time.sleep(0.2)
        if finish == 'done':
            work.set_result(None)      # from another thread, as the relay's bag writer does
        deadline = time.monotonic() + 5.0
        while not reply.done() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert reply.done(), 'the service never answered'
        assert reply.result().success == (finish == 'done')
    finally:
        stop.set()
        executor.wake()
        thread.join(5.0)
        executor.shutdown(timeout_sec=2.0)
        node.destroy_node()
