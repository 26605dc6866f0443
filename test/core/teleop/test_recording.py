"""The relay's recording session: one complete bag per demonstration, crash safety."""

import time

import numpy as np
import pytest

from umanip_ros.core.data import bag_reader
from umanip_ros.core.data.bag_writer import pose_cdr
from umanip_ros.core.errors import BagFormatError, ConfigError
from umanip_ros.core.teleop.recording import default_session_name, RECORDING_DIR, RecordingSession

MS = 1_000_000


# ------------------------------------------------------------------------------------------------
# Recording session


def _pose_cdr(t_ns, x):
    return pose_cdr(t_ns, [x, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0])


def _record(session, n, t0_ns, vx=0.05):
    for i in range(n):
        t = t0_ns + i * 10 * MS
        assert session.record_pose(t, _pose_cdr(t, 0.5 + 0.001 * i))
        assert session.record_command(t + MS, [vx, 0.0, 0.0, 0.0, 0.0, 0.0])


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_session_writes_one_readable_bag_per_demonstration(tmp_path, storage):
    session = RecordingSession(tmp_path, 'sess', storage=storage)
    assert not session.record_command(0, [0.0] * 6)   # not recording: nothing is kept
    assert session.start().ok and not session.start().ok
    _record(session, 20, 10 ** 18)
    stop = session.stop()
    assert stop.ok and '20 commands' in stop.message
    info = stop.done.result(timeout=10)
    assert (info.name, info.commands, info.poses) == ('demo_000', 20, 20)
    assert session.start().ok
    _record(session, 5, 2 * 10 ** 18)
    assert session.stop().done.result(timeout=10).path == tmp_path / 'sess' / 'demo_001'
    session.close()
    bags = bag_reader.find_bags(tmp_path / 'sess')
    assert [b.name for b in bags] == ['demo_000', 'demo_001']
    streams = bag_reader.read_bag(bags[0])
    assert len(streams.commands) == 20 and len(streams.poses) == 20
    np.testing.assert_allclose(streams.poses[:3, 0], [0.5, 0.501, 0.502])
    assert streams.storage == storage
    assert len(bag_reader.read_dataset(tmp_path / 'sess').sources) == 2
    # Nothing is left behind in the folder of demonstrations in progress.
    assert not list((tmp_path / RECORDING_DIR / 'sess').iterdir())


def test_a_demonstration_in_progress_is_outside_the_session_until_it_stops(tmp_path):
    session = RecordingSession(tmp_path, 's')
    session.start()
    _record(session, 3, 10 ** 18)
    session.stop().done.result(timeout=10)
    session.start()
    _record(session, 3, 2 * 10 ** 18)
    # While demo_001 is being recorded the session folder holds only demo_000, so it reads.
    deadline = time.monotonic() + 10
    while not (tmp_path / RECORDING_DIR / 's' / 'demo_001').is_dir():
        assert time.monotonic() < deadline
        time.sleep(0.01)
    assert [b.name for b in bag_reader.find_bags(tmp_path / 's')] == ['demo_000']
    assert session.close().done.result(timeout=10).name == 'demo_001'  # closed, kept on shutdown
    assert [b.name for b in bag_reader.find_bags(tmp_path / 's')] == ['demo_000', 'demo_001']


def test_discard_drops_the_demonstration_in_progress_or_else_the_last_one(tmp_path):
    session = RecordingSession(tmp_path, 's')
    assert not session.discard().ok                      # nothing recorded yet
    session.start()
    _record(session, 3, 10 ** 18)
    session.stop().done.result(timeout=10)
    session.start()
    _record(session, 3, 2 * 10 ** 18)
    outcome = session.discard()
    assert outcome.ok and 'demo_001' in outcome.message
    outcome.done.result(timeout=10)
    assert session.recording is None
    last = session.discard()                             # idle: the last recorded one goes
    assert last.ok and 'demo_000' in last.message
    assert last.done.result(timeout=10).discarded
    assert not session.discard().ok                      # only once
    session.start()                                      # the number is used again
    assert session.recording == 'demo_000'
    session.close()
    assert not (tmp_path / RECORDING_DIR / 's' / 'demo_001').exists()
    assert [b.name for b in bag_reader.find_bags(tmp_path / 's')] == ['demo_000']


def test_gestures_map_to_requests_and_a_session_continues_after_its_last_demo(tmp_path):
    session = RecordingSession(tmp_path, 's')
    assert session.apply('start').ok
    _record(session, 2, 10 ** 18)
    session.apply('stop').done.result(timeout=10)
    with pytest.raises(ConfigError, match='gesture'):
        session.apply('jump')
    session.close()
    again = RecordingSession(tmp_path, 's')
    again.start()
    assert again.recording == 'demo_001'
    again.close()


def test_session_names_and_folders_are_checked(tmp_path):
    assert default_session_name(0).startswith('session_19')
    with pytest.raises(ConfigError, match='session'):
        RecordingSession(tmp_path, '../escape')
    (tmp_path / 'file').write_text('x')
    with pytest.raises(ConfigError, match='output_dir'):
        RecordingSession(tmp_path / 'file', 's')
    with pytest.raises(ConfigError, match='storage'):
        RecordingSession(tmp_path, 's', storage='csv')


def test_a_failed_bag_loses_only_its_demonstration(tmp_path):
    lines = []
    session = RecordingSession(tmp_path, 's', log=lambda level, line: lines.append(level))
    session.start()
    _record(session, 2, 10 ** 18)
    session.record_command(-5, [0.0] * 6)                # a bad log time breaks this bag
    stop = session.stop()
    with pytest.raises(BagFormatError, match='incomplete'):
        stop.done.result(timeout=10)
    assert 'error' in lines
    session.start()
    _record(session, 2, 2 * 10 ** 18)
    assert session.stop().done.result(timeout=10).commands == 2
    session.close()
    assert [b.name for b in bag_reader.find_bags(tmp_path / 's')] == ['demo_001']


def test_recorded_commands_are_the_bag_commands(tmp_path):
    session = RecordingSession(tmp_path, 's')
    session.start()
    _record(session, 4, 10 ** 18, vx=0.07)
    session.close()
    streams = bag_reader.read_bag(tmp_path / 's' / 'demo_000')
    np.testing.assert_allclose(streams.commands[:, 0], 0.07)
    assert streams.command_stamps_ns[0] == 10 ** 18 + MS
    assert streams.pose_stamps_ns[0] == 10 ** 18


def test_a_leftover_of_a_crash_is_reported_and_never_overwritten(tmp_path):
    session = RecordingSession(tmp_path, 's')
    session.start()
    _record(session, 2, 10 ** 18)
    session.stop().done.result(timeout=10)
    session.close()
    leftover = tmp_path / RECORDING_DIR / 's' / 'demo_001'   # what kill -9 leaves
    leftover.mkdir(parents=True)
    (leftover / 'demo_001.mcap').write_bytes(b'\x89MCAP0\r\n')
    lines = []
    again = RecordingSession(tmp_path, 's', log=lambda level, line: lines.append((level, line)))
    assert lines and lines[0][0] == 'warn' and 'demo_001' in lines[0][1]
    again.start()
    assert again.recording == 'demo_002'
    again.close()
    assert (leftover / 'demo_001.mcap').read_bytes() == b'\x89MCAP0\r\n'
