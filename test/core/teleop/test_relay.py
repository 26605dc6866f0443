"""The relay's logic without ROS: commands sent at once and on ticks, zero when stale, recorded."""

import numpy as np

from umanip_ros.core.data import bag_reader
from umanip_ros.core.teleop.recording import RecordingSession
from umanip_ros.core.teleop.relay import Relay
from umanip_ros.core.teleop.shaping import CommandHold, CommandShaper

MS = 1_000_000
POSE = [0.5, 0.0, 0.3, 0.0, 1.0, 0.0, 0.0]


def make_relay(tmp_path):
    clock = {'now': 0}
    sent = []
    session = RecordingSession(tmp_path, 's')
    relay = Relay(CommandShaper(axes=('vx', 'vy')), CommandHold(0.1), session, sent.append,
                  lambda: clock['now'])
    return relay, clock, sent, session


def test_inputs_go_out_at_once_ticks_repeat_them_until_stale(tmp_path):
    relay, clock, sent, session = make_relay(tmp_path)
    try:
        assert relay.input([0.05, 0.02, 0.3, 0.0, 0.0, 0.0]) is None
        np.testing.assert_allclose(sent[-1], [0.05, 0.02, 0, 0, 0, 0])   # vz is not passed on
        clock['now'] = 50 * MS
        assert relay.tick() is False and np.allclose(sent[-1], sent[0])
        clock['now'] = 200 * MS
        assert relay.tick() is True and not np.any(sent[-1])             # stale: zero, once
        assert relay.tick() is False
        problem = relay.input([np.nan, 0, 0, 0, 0, 0])
        assert 'sending zero' in problem and not np.any(sent[-1])
        assert relay.stats == {'inputs': 2, 'bad_inputs': 1, 'published': 5, 'poses': 0,
                               'bad_poses': 0}
    finally:
        session.close()


def test_commands_and_poses_are_recorded_only_during_a_demonstration(tmp_path):
    relay, clock, sent, session = make_relay(tmp_path)
    cdr = []
    try:
        assert relay.pose(POSE, 'lbr_link_0', lambda: cdr.append(1)) is None and not cdr
        assert relay.buttons([1, 0]) is None                 # decided on release
        assert relay.buttons([0, 0])[0] == 'start'
        assert session.recording == 'demo_000'
        assert 'frame_id' in relay.pose(POSE, 'world', lambda: b'')
        relay.input([0.05, 0.0, 0, 0, 0, 0])
        assert session.counts() == (1, 0) and relay.stats['bad_poses'] == 1
    finally:
        session.close()
    assert bag_reader.find_bags([tmp_path / 's'])
