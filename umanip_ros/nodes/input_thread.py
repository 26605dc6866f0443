"""A subscription served by a thread of its own, outside the executor: the relay's input path.

An rclpy executor round costs a few tenths of a millisecond of Python (it rebuilds its wait set
from every entity of the node), more than relaying an input, so at a 1 kHz input rate a round per
message keeps a core busy and queues inputs behind one another.  :class:`InputThread` waits on a
wait set that holds its one subscription alone (as ``rclpy.wait_for_message`` does) and takes
every message that is there; the executor never sees that subscription
(:class:`NotByTheExecutor`).
"""

import threading

from rclpy.callback_groups import CallbackGroup
from rclpy.exceptions import InvalidHandle
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

#: The thread looks at its stop flag at least this often (ns).
WAIT_NS = 100_000_000


class NotByTheExecutor(CallbackGroup):
    """A callback group whose entities no executor waits on or calls: a thread of ours does."""

    def can_execute(self, entity):
        return False

    def beginning_execution(self, entity):
        return False

    def ending_execution(self, entity):
        pass


def take_waiting(subscription):
    """The next message already queued on ``subscription``, or None; never waits.

    It takes the message the way rclpy's executor does before calling back
    (``Subscription.handle.take_message``).
    """
    try:
        with subscription.handle:
            taken = subscription.handle.take_message(subscription.msg_type, subscription.raw)
    except InvalidHandle:   # destroyed meanwhile (shutting down)
        return None
    return None if taken is None else taken[0]


class InputThread:
    """``callback(msg)`` for every message on ``topic`` as it arrives, in a thread of its own.

    It creates the subscription on ``node`` (``msg_type``, ``topic``, ``qos``; with ``raw`` the
    callback gets the serialized bytes); :meth:`start` starts the thread, :meth:`stop` ends it
    within :data:`WAIT_NS`.
    """

    def __init__(self, node, msg_type, topic, callback, qos, name='input', raw=False):
        self.subscription = node.create_subscription(msg_type, topic, callback, qos,
                                                     callback_group=NotByTheExecutor(), raw=raw)
        self._context = node.context
        self._callback = callback
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)

    def start(self):
        self._thread.start()
        return self

    def stop(self):
        self._stop.set()
        if self._thread.ident is not None:
            self._thread.join(timeout=2 * WAIT_NS / 1e9)

    def _loop(self):
        sub = self.subscription
        try:
            wait_set = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, self._context.handle)
            while not self._stop.is_set():
                with sub.handle:
                    wait_set.clear_entities()
                    wait_set.add_subscription(sub.handle)
                    wait_set.wait(WAIT_NS)
                msg = take_waiting(sub)
                while msg is not None and not self._stop.is_set():
                    self._callback(msg)
                    msg = take_waiting(sub)
        except (InvalidHandle, _rclpy.RCLError, _rclpy.InvalidHandle):
            return      # shutting down: the context or the subscription is gone
