"""A call in a forked child process, for the second core of a job that has two halves.

``ForkedCall(fn, *args)`` starts ``fn(inbox, *args)`` in a child forked from this process: the
child sees every object the parent held at the fork (a data set) without copying or pickling
it.  What the parent has later (a fitted resolver) it sends with :meth:`ForkedCall.send`, and
the child takes it from its :class:`Inbox`; what the child has for the parent before it ends
(the data it read) it sends with :meth:`Inbox.tell`, and the parent takes it with
:meth:`ForkedCall.receive`.  :meth:`ForkedCall.result` waits for the child and returns what
``fn`` returned or raises what it raised; :meth:`ForkedCall.cancel` stops it.
The child leaves through ``os._exit`` (multiprocessing's fork start), so none of the parent's
clean-up runs twice.

Two rules make the fork safe:

- Fork only from a process with one thread (:func:`can_fork`): a forked child inherits no
  thread but every lock, and a lock held by another thread at the fork is never released in
  the child.  The ``umanip`` command line has one thread; a ROS node's executor does not.
- The child runs torch on one thread: the GNU OpenMP pool of torch's CPU build hangs in a
  child forked after the parent used it, and on one thread torch never enters it.

A process with threads starts its child with ``spawn=True`` instead (a fresh interpreter, the
arguments pickled), and work that should only take a spare core with ``nice``: the demo trains
its mixture-density policy so while the trials run.
"""

import multiprocessing
import os
import queue
import sys
import threading
import traceback

from umanip_ros.core.errors import UmanipError

_FORK = 'fork'
# What the child sends back: messages (Inbox.tell), then its outcome.
_TOLD, _RETURNED, _RAISED = 'told', 'returned', 'raised'


def can_fork():
    """Whether a :class:`ForkedCall` may start here: a POSIX fork, this process runs one thread,
    and the machine has a second core to run the child on."""
    return (_FORK in multiprocessing.get_all_start_methods() and threading.active_count() == 1
            and (os.cpu_count() or 1) > 1)


class Inbox:
    """What the parent sends a forked child (:meth:`ForkedCall.send`), in the order sent.

    A thread of the child takes every message off the pipe as it arrives, so the parent never
    waits for the child to read, whatever the child is busy with.
    """

    def __init__(self, connection, parent=None):
        self._connection = connection
        self._parent = parent
        self._messages = queue.SimpleQueue()
        threading.Thread(target=self._drain, name='inbox', daemon=True).start()

    def _drain(self):
        while True:
            try:
                message = (True, self._connection.recv())
            except (EOFError, OSError):
                message = (False, 'the parent process ended before the worker could finish')
            except Exception as err:    # a message that does not unpickle here
                message = (False, f'a message from the parent could not be read: {err!r}')
            self._messages.put(message)
            if not message[0]:
                return

    def get(self):
        """The next message; raises if the parent ended without sending one."""
        ok, message = self._messages.get()
        if not ok:
            raise UmanipError(message)
        return message

    def tell(self, message):
        """Send the parent ``message`` (it must pickle) before this call returns; the parent
        takes it with :meth:`ForkedCall.receive`."""
        self._parent.send((_TOLD, message))


class ForkedCall:
    """``fn(inbox, *args)`` running in a forked child process.

    Parameters
    ----------
    fn : callable
        Runs in the child, given the :class:`Inbox` of what the parent sends and ``args``; its
        return value and any exception it raises must pickle.
    *args
        Handed over by the fork, not pickled.
    name : str, optional
        Names the child in error messages (default ``fn``'s name).
    spawn : bool, optional
        Start a fresh interpreter instead of forking, for a parent with threads (a ROS graph):
        ``fn`` must be importable and ``args`` must pickle.
    nice : int, optional
        Lower the child's priority by this much (``os.nice``): work that may wait for a spare
        core.
    """

    def __init__(self, fn, *args, name=None, spawn=False, nice=0):
        context = multiprocessing.get_context('spawn' if spawn else _FORK)
        self.name = name or getattr(fn, '__name__', 'worker')
        self._results, results_end = context.Pipe(duplex=False)
        inbox_end, self._inbox = context.Pipe(duplex=False)
        # A fork copies the parent's ends, which the child must close; a spawn gets none.
        parent_ends = () if spawn else (self._results, self._inbox)
        self._process = context.Process(
            target=_child, args=(results_end, inbox_end, parent_ends, fn, args, nice),
            name=self.name, daemon=True)
        self._process.start()
        self._outcome = None
        results_end.close()
        inbox_end.close()

    def send(self, message):
        """Send ``message`` (it must pickle) to the child's :class:`Inbox`."""
        try:
            self._inbox.send(message)
        except BrokenPipeError:     # the child has ended: result() says how
            pass

    def receive(self):
        """The next message the child sent with :meth:`Inbox.tell`.  Raises what the child
        raised if it failed first, and an error if it returned or died first."""
        tag, value = self._next()
        if tag == _TOLD:
            return value
        self._outcome = tag, value
        if tag == _RAISED:
            self.result()
        raise UmanipError(f'{self.name}: the worker process returned before it sent what '
                          'was expected of it')

    def result(self):
        """Wait for the child; return what ``fn`` returned, or raise what it raised.
        Messages it sent that were not received are dropped."""
        try:
            tag, value = self._outcome or self._next()
            while tag == _TOLD:
                tag, value = self._next()
        finally:
            self._close()
        self._process.join()
        if tag == _RETURNED:
            return value
        raise value

    def _next(self):
        try:
            return self._results.recv()
        except (EOFError, OSError):
            self._process.join()
            raise UmanipError(f'{self.name}: the worker process ended without a result '
                              f'(exit code {self._process.exitcode})') from None

    def cancel(self):
        """Stop the child if it still runs, and wait until it has."""
        if self._process.is_alive():
            self._process.terminate()
        self._process.join()
        self._close()

    def _close(self):
        self._results.close()
        self._inbox.close()


def _child(send, inbox_end, parent_ends, fn, args, nice=0):
    for end in parent_ends:     # the fork copied them; the parent's alone must hold them
        end.close()
    if nice:
        os.nice(nice)
    torch = sys.modules.get('torch')
    if torch is not None:
        torch.set_num_threads(1)
    try:
        outcome = (_RETURNED, fn(Inbox(inbox_end, send), *args))
    except BaseException as err:    # KeyboardInterrupt too: the parent decides what it means
        if not isinstance(err, (UmanipError, KeyboardInterrupt)):   # a bug: keep where it was
            err.add_note(f'in the worker process {os.getpid()}:\n{traceback.format_exc()}')
        outcome = (_RAISED, err)
    try:
        send.send(outcome)
    except Exception as err:    # a result or an exception that does not pickle
        send.send((_RAISED, UmanipError(f'{outcome[1]!r} (could not be sent back: {err})')))
    finally:
        send.close()
