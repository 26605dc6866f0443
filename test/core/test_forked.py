"""A call in a forked child: its value or its error comes back, messages arrive in order both
ways and never hold the parent up, a dead child or parent is an error, torch works after the
fork."""

import os
import signal
import threading
import time

import numpy as np
import pytest

from umanip_ros.core import forked
from umanip_ros.core.errors import DataError, UmanipError


@pytest.fixture(autouse=True)
def _watchdog():
    """A hung child would hang the test: fail it after a minute instead."""
    def expire(*_):
        raise TimeoutError('a forked call did not come back within 60 s')
    before = signal.signal(signal.SIGALRM, expire)
    signal.alarm(60)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, before)


def test_the_child_sees_the_parents_objects_and_returns_its_value():
    lock = threading.Lock()             # does not pickle: it reaches the child by the fork
    data = np.arange(10.0)
    call = forked.ForkedCall(lambda inbox, d, lk: (float(d.sum()), lk.locked(), os.getpid()),
                             data, lock)
    total, locked, pid = call.result()
    assert (total, locked) == (45.0, False) and pid != os.getpid()
    assert not call._process.is_alive()


def test_an_error_in_the_child_is_raised_in_the_parent():
    def fail(inbox):
        raise DataError('bad samples in demo_003')
    with pytest.raises(DataError, match='bad samples in demo_003'):
        forked.ForkedCall(fail).result()


def test_a_bug_in_the_child_keeps_its_traceback():
    def divide(inbox):
        return 1 / 0
    with pytest.raises(ZeroDivisionError) as info:
        forked.ForkedCall(divide).result()
    assert 'in the worker process' in ''.join(info.value.__notes__)
    assert 'return 1 / 0' in ''.join(info.value.__notes__)


def test_a_child_that_dies_is_an_error_with_its_exit_code():
    with pytest.raises(UmanipError, match=r'the sums: .* without a result \(exit code 3\)'):
        forked.ForkedCall(lambda inbox: os._exit(3), name='the sums').result()


def test_a_result_that_does_not_pickle_is_an_error():
    with pytest.raises(UmanipError, match='could not be sent back'):
        forked.ForkedCall(lambda inbox: threading.Lock()).result()


def test_messages_arrive_in_order_and_a_large_one_does_not_wait_for_the_reader():
    go = forked.multiprocessing.get_context('fork').Event()

    def read(inbox):
        go.wait()                       # busy with something else while the parent sends
        return [inbox.get().shape, inbox.get()]
    call = forked.ForkedCall(read)
    sender = threading.Thread(target=lambda: [call.send(np.zeros(1_000_000)),
                                              call.send('done')])
    sender.start()
    sender.join(20)
    blocked = sender.is_alive()
    go.set()
    assert not blocked, 'send waited for the child to read an 8 MB message'
    assert call.result() == [(1_000_000,), 'done']


def test_what_the_child_tells_arrives_in_order_before_its_result():
    def work(inbox):
        inbox.tell(np.arange(1_000_000.0))    # more than the pipe holds: waits for receive
        inbox.tell('read')
        return inbox.get() * 2
    call = forked.ForkedCall(work)
    assert call.receive().shape == (1_000_000,)
    assert call.receive() == 'read'
    call.send(21)
    assert call.result() == 42


def test_receive_raises_what_the_child_raised_before_it_told():
    def fail(inbox):
        raise DataError('no bags in the session')
    call = forked.ForkedCall(fail)
    with pytest.raises(DataError, match='no bags in the session'):
        call.receive()


def test_receive_after_the_child_returned_is_an_error_and_result_keeps_the_value():
    call = forked.ForkedCall(lambda inbox: 7, name='the reader')
    with pytest.raises(UmanipError, match='the reader: .* returned before it sent'):
        call.receive()
    assert call.result() == 7


def test_result_drops_what_was_told_and_not_received():
    def work(inbox):
        inbox.tell('progress')
        return 'done'
    assert forked.ForkedCall(work).result() == 'done'


def test_the_child_learns_that_the_parent_has_gone():
    call = forked.ForkedCall(lambda inbox: inbox.get())
    call._inbox.close()                 # what the parent's death does to the pipe
    with pytest.raises(UmanipError, match='parent process ended'):
        call.result()


def test_cancel_stops_a_child_that_would_run_forever():
    call = forked.ForkedCall(lambda inbox: time.sleep(600))
    call.cancel()
    assert not call._process.is_alive()


def test_torch_works_in_a_child_forked_after_the_parent_used_its_threads():
    torch = pytest.importorskip('torch')
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        a = torch.randn(1500, 1500)
        (a @ a).sum()                   # the parent's OpenMP pool runs
        value = forked.ForkedCall(
            lambda inbox: (float((a @ a).sum()), torch.get_num_threads())).result()
    finally:
        torch.set_num_threads(before)
    assert value[1] == 1 and np.isfinite(value[0])


def test_no_fork_while_another_thread_runs():
    stop = threading.Event()
    thread = threading.Thread(target=stop.wait)
    thread.start()
    try:
        assert not forked.can_fork()
    finally:
        stop.set()
        thread.join()


def test_sending_to_a_child_that_died_leaves_the_error_to_result():
    call = forked.ForkedCall(lambda inbox: os._exit(4))
    call._process.join()
    call.send('anything')
    with pytest.raises(UmanipError, match=r'exit code 4'):
        call.result()


def _niceness_and_sum(inbox, values):
    return os.nice(0), float(sum(values)), os.getpid()


def _raise_data_error(inbox):
    raise DataError('no bags in the session')


def test_a_spawned_call_runs_beside_threads_at_a_lower_priority():
    # A parent with another thread may not fork; a spawned child starts afresh instead.
    stop = threading.Event()
    thread = threading.Thread(target=stop.wait, daemon=True)
    thread.start()
    try:
        assert not forked.can_fork()
        call = forked.ForkedCall(_niceness_and_sum, [1.0, 2.5], spawn=True, nice=5)
        niceness, total, pid = call.result()
        assert total == 3.5 and pid != os.getpid()
        assert niceness == min(os.nice(0) + 5, 19)
        with pytest.raises(DataError, match='no bags'):
            forked.ForkedCall(_raise_data_error, spawn=True).result()
    finally:
        stop.set()
        thread.join()
