"""A multi-threaded executor without rclpy 7.1's re-queueing bug (ros2/rclpy#1452).

rclpy's :class:`rclpy.executors.MultiThreadedExecutor` (Jazzy, 7.1.6 on PyPI) hands every ready
callback to a thread pool as a task, and on its next round yields again every task that is not
executing yet, including those still waiting in the pool's queue.  Those are submitted again and
the round returns without waiting, so the spinning thread loops, the queue fills with duplicates
and the pool's threads starve: a 100 Hz timer beside one subscription falls far below its rate.
The fix upstream (ros2/rclpy#1547) is not in the Jazzy wheels.

:class:`MultiThreadedExecutor` here skips the tasks that sit in its pool's queue, so a round with
nothing new waits on the wait set as it should, and gives a pool thread up to
``HANDOVER_TIMEOUT_S`` to pick each new task up before the next round: with the skipping alone,
the spinning thread goes on holding the interpreter lock and the pool's threads still start the
tasks late.  Everything else is rclpy's.  :class:`NextRound` and :func:`until_done` let a
coroutine callback wait without holding the executor.
"""

import threading
import time

from rclpy import executors

#: Longest wait for a pool thread to pick a task up (all threads may be busy with long callbacks).
HANDOVER_TIMEOUT_S = 0.01


class _QueueTracking:
    """Wraps the executor's thread pool: remembers the tasks submitted and not yet run."""

    def __init__(self, pool):
        self._pool = pool
        self._lock = threading.Lock()
        self._queued = set()

    def is_queued(self, task):
        with self._lock:
            return task in self._queued

    def submit(self, task):
        with self._lock:
            self._queued.add(task)
        started = threading.Event()
        future = self._pool.submit(self._run, task, started)
        # Hand the task over before the next round: a spinning thread that goes on at once
        # holds the GIL and keeps the pool's threads from starting it.
        started.wait(HANDOVER_TIMEOUT_S)
        return future

    def _run(self, task, started):
        started.set()
        try:
            task()
        finally:
            # Only after the run: meanwhile the task counts as executing, and a coroutine that
            # suspended is due again, to be resumed on a later round.
            with self._lock:
                self._queued.discard(task)

    def __getattr__(self, name):
        return getattr(self._pool, name)


class MultiThreadedExecutor(executors.MultiThreadedExecutor):
    """:class:`rclpy.executors.MultiThreadedExecutor` that yields a queued task only once."""

    def __init__(self, num_threads=None, *, context=None):
        super().__init__(num_threads, context=context)
        self._executor = _QueueTracking(self._executor)

    def _wait_for_ready_callbacks(self, *args, **kwargs):
        for work in super()._wait_for_ready_callbacks(*args, **kwargs):
            if not self._executor.is_queued(work[0]):
                yield work


class NextRound:
    """Awaiting this suspends an rclpy task (a coroutine callback) until the executor's next
    round of callbacks, so that it waits without holding the executor."""

    def __await__(self):
        yield


async def until_done(future, timeout_s, wake):
    """Wait in an rclpy coroutine callback, without holding the executor, until ``future`` (a
    ``concurrent.futures.Future`` or an rclpy ``Future``; None: nothing to wait for) is done,
    ``timeout_s`` at most.

    ``wake()`` wakes the executor (``node.executor.wake``); it is called when ``future`` is done
    and at the timeout.  The coroutine goes on only in the executor's next round, and an
    executor that has nothing else to do (no timer, no message) would not come round again.
    """
    if future is None:
        return
    deadline = time.monotonic() + timeout_s
    alarm = threading.Timer(timeout_s, wake)
    alarm.daemon = True
    alarm.start()
    future.add_done_callback(lambda _: wake())
    try:
        while not future.done() and time.monotonic() < deadline:
            await NextRound()
    finally:
        alarm.cancel()
