"""Pacing a loop against the wall clock: bag playback and the simulator at a real-time factor.

:class:`Pacer` turns due times into waits and, when the loop falls behind (a busy machine),
shifts the rest of the schedule instead of catching up in a burst: a burst of velocity commands
would skip the motion they make, and a burst of simulation steps would run the simulated arm
faster than the nodes that follow it, while a shift keeps every interval.  :func:`paced` runs a
schedule of items with it; :func:`run_paced` steps a simulation at a real-time factor, and
:class:`PacedThread` does so in a thread of its own.
"""

import threading
import time

#: Unpaced, the loop hands the interpreter to the process's other threads this often (s): a
#: callback waiting for it waits no longer, and the yield, a system call that a busy machine
#: answers by running other processes first, costs no more than it must (once a cycle, it took
#: a fifth of the simulator's CPU time).
YIELD_S = 0.002


class Pacer:
    """How long to wait for each due time, keeping the intervals when the loop falls behind.

    Parameters
    ----------
    start : float
        Clock time (s) at which the schedule's time 0 falls.
    max_late_s : float
        An item more than this late goes at once and shifts every later one by its lateness.

    Attributes
    ----------
    shift_s : float
        How far the schedule has been shifted so far.
    stalls : int
        How many times it was shifted.
    """

    def __init__(self, start, max_late_s=0.02):
        self.start = float(start)
        self.max_late_s = float(max_late_s)
        self.shift_s = 0.0
        self.stalls = 0

    def delay(self, due_s, now):
        """Seconds to wait at clock time ``now`` for an item due at ``due_s``."""
        late = now - (self.start + self.shift_s + due_s)
        if late > self.max_late_s:
            self.shift_s += late
            self.stalls += 1
            return 0.0
        return max(0.0, -late)


def paced(events, pacer, wait, clock=time.monotonic):
    """Yield ``(item, shifted)`` for each ``(due_s, item)`` of ``events`` when it is due.

    ``wait(seconds)`` waits and returns True to stop (``threading.Event.wait``); ``shifted`` says
    that the schedule was shifted for this item (the loop had fallen behind).
    """
    for due_s, item in events:
        stalls = pacer.stalls
        if wait(pacer.delay(due_s, clock())):
            return
        yield item, pacer.stalls != stalls


def run_paced(cycle, sim_time, real_time_factor, stop, max_late_s=0.25):
    """Call ``cycle()`` until it returns False or ``stop`` is set, paced to the wall clock.

    ``sim_time()`` is the simulation's time (s); ``real_time_factor`` sim seconds pass per wall
    second, or as many as the machine manages when it is <= 0 (the interpreter is handed to the
    other threads every :data:`YIELD_S` of wall time).  Behind by more than ``max_late_s`` of
    wall time, the loop shifts its schedule instead of catching up.
    """
    if real_time_factor <= 0:
        next_yield = time.monotonic()
        while not stop.is_set() and cycle():
            now = time.monotonic()
            if now >= next_yield:
                time.sleep(0)
                next_yield = now + YIELD_S
        return
    sim0 = sim_time()
    pacer = Pacer(time.monotonic(), max_late_s)

    def dues():
        while cycle():
            yield (sim_time() - sim0) / real_time_factor, None

    for _ in paced(dues(), pacer, stop.wait):
        pass


class PacedThread:
    """:func:`run_paced` in a daemon thread of its own, from :meth:`start` until :meth:`stop`."""

    def __init__(self, cycle, sim_time, real_time_factor, name='paced'):
        self._stop = threading.Event()
        self._thread = threading.Thread(target=run_paced, name=name, daemon=True,
                                        args=(cycle, sim_time, real_time_factor, self._stop))

    def start(self):
        self._thread.start()
        return self

    def stop(self, timeout_s=5.0):
        """Stop after the cycle in progress; waits up to ``timeout_s`` for it."""
        self._stop.set()
        if self._thread.ident is not None:
            self._thread.join(timeout_s)
