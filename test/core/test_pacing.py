"""Pacing against the wall clock: waits, the schedule shifted after a stall, the stepping loop."""

import threading
import time

import pytest

from umanip_ros.core.pacing import paced, Pacer, PacedThread, run_paced


def test_pacer_waits_for_each_due_time_and_shifts_the_rest_after_a_stall():
    pacer = Pacer(start=100.0, max_late_s=0.02)
    assert pacer.delay(0.5, now=100.2) == pytest.approx(0.3)
    assert pacer.delay(0.5, now=100.51) == 0.0 and pacer.stalls == 0    # a little late: keep
    assert pacer.delay(1.0, now=101.4) == 0.0                           # a stall of 0.4 s
    assert pacer.stalls == 1 and pacer.shift_s == pytest.approx(0.4)
    # The next message keeps its interval to the late one instead of following at once.
    assert pacer.delay(1.1, now=101.4) == pytest.approx(0.1)


def test_paced_yields_each_item_when_due_and_says_when_the_schedule_shifted():
    clock = {'now': 10.0}
    waits = []

    def wait(seconds):
        waits.append(seconds)
        clock['now'] += seconds
        return False

    pacer = Pacer(start=10.0, max_late_s=0.02)
    events = [(0.1, 'a'), (0.2, 'b'), (0.3, 'c')]
    out = []
    for item, shifted in paced(events, pacer, wait, clock=lambda: clock['now']):
        out.append((item, shifted))
        if item == 'a':
            clock['now'] += 0.5                          # the loop stalls after 'a'
    assert out == [('a', False), ('b', True), ('c', False)]
    assert waits == pytest.approx([0.1, 0.0, 0.1])
    assert list(paced(events, Pacer(0.0), lambda s: True)) == []    # stopped at once


def test_run_paced_keeps_the_real_time_factor_and_stops():
    sim = {'t': 0.0}

    def cycle():
        sim['t'] += 0.01
        return True

    stop = threading.Event()
    thread = threading.Thread(target=run_paced, args=(cycle, lambda: sim['t'], 2.0, stop))
    wall0 = time.monotonic()
    thread.start()
    time.sleep(0.5)
    stop.set()
    thread.join(2.0)
    assert not thread.is_alive()
    # Twice as fast as the wall clock, give or take a busy machine.
    assert 0.5 < sim['t'] / (time.monotonic() - wall0) < 2.5
    steps = {'n': 0}

    def three():
        steps['n'] += 1
        return steps['n'] < 3

    run_paced(three, lambda: 0.0, 0.0, threading.Event())   # unpaced, until the cycle says so
    assert steps['n'] == 3
    PacedThread(three, lambda: 0.0, 1.0).stop()             # never started: nothing to join
