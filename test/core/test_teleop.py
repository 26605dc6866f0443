"""The relay's command shaping and recording session, and the command safety of the policy node."""

import math
import time

import numpy as np
import pytest

from umanip_ros.core.data import bag_reader
from umanip_ros.core.data.schema import POSE_TYPE, typestore
from umanip_ros.core.robot.control import clamp_twist, PolicyController, Watchdog
from umanip_ros.core.errors import BagFormatError, ConfigError, DataError
from umanip_ros.core.teleop import (
    CommandHold, CommandShaper, default_session_name, RECORDING_DIR, RecordingSession)

MS = 1_000_000


# ------------------------------------------------------------------------------------------------
# Clamp and watchdog


def test_clamp_keeps_direction_and_limits_each_part():
    v = clamp_twist([0.3, 0.4, 0.0, 0.0, 0.0, 2.0], max_linear=0.1, max_angular=0.5)
    np.testing.assert_allclose(v, [0.06, 0.08, 0.0, 0.0, 0.0, 0.5])
    slow = [0.01, -0.02, 0.0, 0.05, 0.0, 0.0]
    np.testing.assert_array_equal(clamp_twist(slow, 0.1, 0.1), slow)


def test_watchdog_is_stale_before_any_input_after_the_timeout_and_on_a_clock_jump_back():
    dog = Watchdog(0.1)
    assert not dog.fresh(0)
    dog.feed(1000 * MS)
    assert dog.fresh(1000 * MS) and dog.fresh(1100 * MS)
    assert not dog.fresh(1101 * MS)
    assert not dog.fresh(999 * MS)   # the clock went back: stale until the next input
    with pytest.raises(ConfigError, match='timeout'):
        Watchdog(0.0)


# ------------------------------------------------------------------------------------------------
# Command shaping


def test_shaper_applies_dead_band_axes_scale_and_clamp_in_that_order():
    shaper = CommandShaper(linear_scale=2.0, angular_scale=0.5, dead_band=0.01, max_linear=0.1,
                           max_angular=1.0, axes=('vx', 'vy', 'wz'))
    out = shaper.shape([0.03, 0.005, 0.04, 0.2, 0.0, -0.4])
    # vy is in the dead band, vz and wx are not passed on, vx doubled, wz halved.
    np.testing.assert_allclose(out, [0.06, 0.0, 0.0, 0.0, 0.0, -0.2])
    fast = shaper.shape([0.3, 0.4, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(fast, [0.06, 0.08, 0.0, 0.0, 0.0, 0.0])
    assert math.isclose(np.linalg.norm(fast[:3]), 0.1)


def test_shaper_refuses_non_finite_input_and_bad_parameters_by_name():
    shaper = CommandShaper()
    with pytest.raises(DataError, match='finite'):
        shaper.shape([float('nan'), 0, 0, 0, 0, 0])
    for kwargs, name in (({'linear_scale': 0}, 'linear_scale'), ({'dead_band': -1}, 'dead_band'),
                         ({'max_angular': float('inf')}, 'max_angular'),
                         ({'axes': ['vx', 'vq']}, 'axes')):
        with pytest.raises(ConfigError, match=name):
            CommandShaper(**kwargs)


def test_hold_gives_the_latest_command_while_fresh_and_zero_after():
    hold = CommandHold(0.1)
    cmd = np.array([0.05, 0, 0, 0, 0, 0])
    assert not hold.current(0)[1]
    hold.update(10 * MS, cmd)
    np.testing.assert_array_equal(hold.current(60 * MS)[0], cmd)
    command, fresh = hold.current(111 * MS)
    assert not fresh and not command.any()
    hold.update(200 * MS, cmd)
    hold.clear()
    assert not hold.current(200 * MS)[0].any()


# ------------------------------------------------------------------------------------------------
# Recording session


def _pose_cdr(t_ns, x):
    ts = typestore()
    types = ts.types
    msg = types[POSE_TYPE](
        header=types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](sec=t_ns // 10 ** 9,
                                                       nanosec=t_ns % 10 ** 9),
            frame_id='lbr_link_0'),
        pose=types['geometry_msgs/msg/Pose'](
            position=types['geometry_msgs/msg/Point'](x=x, y=0.0, z=0.3),
            orientation=types['geometry_msgs/msg/Quaternion'](x=1.0, y=0.0, z=0.0, w=0.0)))
    return bytes(ts.serialize_cdr(msg, POSE_TYPE))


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


# ------------------------------------------------------------------------------------------------
# The policy node's logic


class _Fixed:
    """A stand-in policy: action = gain * state, names as the pipeline saves them."""

    state_names_ = ('x', 'y')
    action_names_ = ('vx', 'vy')
    n_features_in_, n_actions_ = 2, 2

    def __init__(self, gain=1.0):
        self.gain = gain

    def predict(self, state):
        return self.gain * np.asarray(state)


def test_policy_controller_maps_names_clamps_and_zeroes_when_stale_or_bad():
    ctl = PolicyController(_Fixed(gain=1.0), max_linear=0.1, max_angular=0.1,
                           pose_timeout_s=0.1)
    assert ctl.command(0)[1] == 'no pose'
    assert ctl.pose(0, [0.03, -0.04, 0.3, 1, 0, 0, 0]) is None
    twist, status = ctl.command(50 * MS)
    np.testing.assert_allclose(twist, [0.03, -0.04, 0, 0, 0, 0])
    assert status == 'ok'
    ctl.pose(60 * MS, [0.6, 0.8, 0.3, 1, 0, 0, 0])
    twist, status = ctl.command(70 * MS)
    np.testing.assert_allclose(twist, [0.06, 0.08, 0, 0, 0, 0])
    assert status == 'clamped'
    twist, status = ctl.command(161 * MS)
    assert status == 'stale' and not twist.any()
    assert 'finite' in ctl.pose(200 * MS, [float('nan'), 0, 0.3, 1, 0, 0, 0])
    assert ctl.command(200 * MS)[1] == 'no pose'
    assert 'frame_id' in ctl.pose(300 * MS, [0, 0, 0.3, 1, 0, 0, 0], frame_id='world')


def test_policy_controller_reads_other_state_and_action_names():
    class Yz(_Fixed):
        state_names_ = ('y', 'z')
        action_names_ = ('vz', 'wz')

    ctl = PolicyController(Yz(0.1), 1.0, 1.0, 0.1)
    ctl.pose(0, [9.0, 0.2, 0.3, 1, 0, 0, 0])
    np.testing.assert_allclose(ctl.command(0)[0], [0, 0, 0.02, 0, 0, 0.03])

    class Nameless(_Fixed):
        state_names_ = action_names_ = None
        n_features_in_ = 3

    with pytest.raises(ConfigError, match='state_names'):
        PolicyController(Nameless(), 1.0, 1.0, 0.1)

    class Unknown(_Fixed):
        action_names_ = ('vx', 'speed')

    with pytest.raises(ConfigError, match='action_names'):
        PolicyController(Unknown(), 1.0, 1.0, 0.1)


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
