"""How a node process stops: a stop signal is a request, and the shutdown goes in order.

rclpy's own signal handlers (``rclpy.init``'s default) shut every context down at once when
SIGINT or SIGTERM comes, from a thread of their own, while the executor still spins and the
node's timers and threads still publish: the executor's next wait set fails (``RCLError: failed
to initialize wait set: the given context is not valid``), a publish fails (``publisher's context
is invalid``), and a second Ctrl-C raises ``KeyboardInterrupt`` in whatever the node is doing to
shut down (closing a bag).  :class:`StopRequest` replaces them: the first SIGINT or SIGTERM asks
the spinning to stop, and :func:`umanip_ros.nodes.run.run_node` then shuts the executor down,
destroys the node and shuts the context down, in that order; a signal that comes meanwhile is
logged and changes nothing.
"""

import signal
import threading

from rclpy.executors import ExternalShutdownException
import rclpy.logging

#: What stops a node: Ctrl-C, and what ``kill``, a launch system or the demo sends.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: How often the main thread, which runs Python's signal handlers, wakes while the node spins
#: (s): a signal that the kernel hands to another thread does not wake it.
SIGNAL_POLL_S = 0.1


class StopRequest:
    """The request to stop a node: the first stop signal makes it, later ones are only logged.

    It installs itself as the handler of :data:`STOP_SIGNALS`; :meth:`spin` spins an executor
    until the request.
    """

    def __init__(self, node_name):
        self._node_name = node_name
        self._requested = threading.Event()
        self._repeated = False
        self._lock = threading.Lock()
        self._executor = None
        for sig in STOP_SIGNALS:
            signal.signal(sig, self._on_signal)

    @property
    def requested(self):
        return self._requested.is_set()

    def request(self):
        """Stop spinning (thread-safe; once is enough)."""
        with self._lock:
            if self._requested.is_set():
                return
            self._requested.set()
            if self._executor is not None:
                # A task is work: the executor's wait returns, and the spinning loop ends.
                self._executor.create_task(lambda: None)

    def _on_signal(self, signum, _frame):
        if self.requested and not self._repeated:
            self._repeated = True
            rclpy.logging.get_logger(self._node_name).info(
                f'{signal.Signals(signum).name} again: already shutting down; this and any '
                'further stop signal change nothing')
        self.request()

    def ignore_signals(self):
        """Ignore the stop signals from now on: all that is left is the interpreter's exit,
        which would otherwise restore the default handlers first, and a Ctrl-C then would kill
        the process (status -2)."""
        for sig in STOP_SIGNALS:
            signal.signal(sig, signal.SIG_IGN)

    def spin(self, executor, done=None):
        """Spin ``executor`` in a thread until the request, ``done`` or an external shutdown.

        Returns the exception a callback raised, which ended the spinning, or None.
        """
        errors = []

        def loop():
            try:
                while not self._requested.is_set() and executor.context.ok():
                    executor.spin_once()
            except ExternalShutdownException:
                pass
            except BaseException as err:    # handed to the main thread, raised after shutdown
                errors.append(err)

        with self._lock:
            self._executor = executor
        if done is not None:
            done.add_done_callback(lambda _: self.request())
        thread = threading.Thread(target=loop, name=f'{self._node_name}_spin')
        thread.start()
        while thread.is_alive():
            thread.join(SIGNAL_POLL_S)
        with self._lock:
            self._executor = None   # shut down next: a later request must not wake it
        return errors[0] if errors else None
