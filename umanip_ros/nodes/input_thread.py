"""Subscriptions and timers served by a thread of their own, outside the executor.

An rclpy executor round costs a few tenths of a millisecond of Python (it rebuilds its wait set
from every entity of the node), more than relaying an input or reading a clock, so a round per
message at 1 kHz keeps a core busy, and every callback it runs holds the interpreter lock.
:class:`InputThread` waits on a wait set of only its own subscriptions and timers (as
``rclpy.wait_for_message`` does for one), takes one message from each that has one, calls back
and waits again: a backlog is worked through in order, and a backlog on one subscription (poses)
never holds up another (an input).  The executor never sees them (:class:`NotByTheExecutor`) and
keeps the rare work (buttons, services); on sim time :meth:`InputThread.take_clock` moves
``/clock`` (every cycle of the simulator) here too.
"""

from contextlib import ExitStack
import threading

from rclpy.callback_groups import CallbackGroup
from rclpy.exceptions import InvalidHandle
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

WAIT_NS = 1_000_000_000     # the longest single wait (ns); InputThread.stop wakes it before


class NotByTheExecutor(CallbackGroup):
    """A callback group whose entities no executor waits on or calls: a thread of ours does."""

    def can_execute(self, entity):
        return False

    def beginning_execution(self, entity):
        return False

    def ending_execution(self, entity):
        pass


def take_waiting(subscription):
    """The next message queued on ``subscription`` (taken as rclpy's executor takes it), or
    None; never waits."""
    try:
        with subscription.handle:
            taken = subscription.handle.take_message(subscription.msg_type, subscription.raw)
    except InvalidHandle:   # destroyed meanwhile (shutting down)
        return None
    return None if taken is None else taken[0]


class InputThread:
    """Callbacks of subscriptions and timers on ``node``, called by a thread of their own.

    :meth:`subscribe`, :meth:`timer` and :meth:`take_clock` before :meth:`start`; a
    subscription's callback gets each message as it arrives (with ``raw``: its bytes), a timer's
    is called at its period of the node's clock.  :meth:`stop` ends the thread at once; call it
    before the node is destroyed.  A callback's exception ends the thread, and the node's
    executor raises it (through a guard condition of the node).
    """

    def __init__(self, node, name='input'):
        self._node = node
        self._subscriptions, self._timers = [], []
        self._stop, self._error = threading.Event(), None
        self._wake = _rclpy.GuardCondition(node.context.handle)
        self._failed = node.create_guard_condition(self._raise_error)
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)

    def subscribe(self, msg_type, topic, callback, qos, raw=False):
        """Create a subscription whose ``callback(msg)`` this thread calls; returns it."""
        sub = self._node.create_subscription(msg_type, topic, callback, qos,
                                             callback_group=NotByTheExecutor(), raw=raw)
        self._subscriptions.append(sub)
        return sub

    def take_clock(self):
        """Serve the node's ``/clock`` (rclpy's time source subscribes it on sim time) in this
        thread, its QoS events too (with the executor they would wake it, for nothing, over
        and over), before :meth:`start`.  The subscription, or None on the wall clock."""
        sub = self._node._time_source._clock_sub   # where rclpy (Jazzy) keeps it
        if sub is not None:
            for entity in (sub, *sub.event_handlers):
                entity.callback_group = NotByTheExecutor()
            self._subscriptions.append(sub)
        return sub

    def timer(self, period_s, callback):
        """Create a timer whose ``callback()`` this thread calls; returns it."""
        timer = self._node.create_timer(period_s, callback, callback_group=NotByTheExecutor())
        self._timers.append(timer)
        return timer

    def start(self):
        self._thread.start()
        return self

    def stop(self):
        if self._stop.is_set():
            return
        self._stop.set()
        self._wake.trigger_guard_condition()
        if self._thread.ident is not None:
            self._thread.join(timeout=WAIT_NS / 1e9)
        self._wake.destroy_when_not_in_use()

    def _loop(self):
        subs, timers = list(self._subscriptions), list(self._timers)
        try:
            with ExitStack() as in_use:
                # Held for the whole loop: the node destroys them only after stop().
                for entity in (*subs, *timers):
                    in_use.enter_context(entity.handle)
                in_use.enter_context(self._wake)
                wait_set = _rclpy.WaitSet(len(subs), 1, len(timers), 0, 0, 0,
                                          self._node.context.handle)
                # The handles and their pointers once: a round costs what rcl does, little more.
                sub_handles = [(sub.handle, sub.handle.pointer, sub) for sub in subs]
                timer_handles = [(timer.handle, timer.handle.pointer, timer) for timer in timers]
                while not self._stop.is_set():
                    wait_set.clear_entities()
                    for handle, _, _ in sub_handles:
                        wait_set.add_subscription(handle)
                    for handle, _, _ in timer_handles:
                        wait_set.add_timer(handle)
                    wait_set.add_guard_condition(self._wake)
                    wait_set.wait(WAIT_NS)
                    if timer_handles:
                        due = wait_set.get_ready_entities('timer')
                        for handle, pointer, timer in timer_handles:
                            if pointer in due and handle.is_timer_ready():
                                handle.call_timer()
                                timer.callback()
                    ready = wait_set.get_ready_entities('subscription')
                    for handle, pointer, sub in sub_handles:
                        if pointer in ready:   # in use for the whole loop: no context here
                            taken = handle.take_message(sub.msg_type, sub.raw)
                            if taken is not None and not self._stop.is_set():
                                sub.callback(taken[0])
        except (InvalidHandle, _rclpy.RCLError, _rclpy.InvalidHandle) as err:
            if self._stop.is_set() or not self._node.context.ok():
                return      # shutting down: the context or an entity is gone
            self._fail(err)     # not shutting down: a silent end would leave the node deaf
        except Exception as err:
            self._fail(err)

    def _fail(self, err):
        # A callback (or rcl) failed: the node's executor raises it as one of its own, so the
        # node stops with the traceback instead of living on without its input.
        self._error = err
        self._failed.trigger()

    def _raise_error(self):
        raise self._error
