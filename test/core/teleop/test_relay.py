"""The relay's logic without ROS: commands sent at once and on ticks, zero when stale or without
a pose, the driver's frame and the hold on what is sent, the teacher's base-frame command in the
bag, one owner of the command topic, and a data set that does not depend on the driver's frame."""

import numpy as np
import pytest

from umanip_ros.core.data import bag_reader
from umanip_ros.core.data.bag_writer import pose_cdr
from umanip_ros.core.errors import ConfigError
from umanip_ros.core.robot.control import rotate_twist, TaskCommand
from umanip_ros.core.robot.world import IiwaWorld
from umanip_ros.core.teleop.recording import RecordingSession
from umanip_ros.core.teleop.relay import check_owner, Relay
from umanip_ros.core.teleop.shaping import CommandHold, CommandShaper

MS = 1_000_000
POSE = [0.5, 0.0, 0.3, 0.0, 1.0, 0.0, 0.0]      # tool down at z = 0.3


def make_relay(tmp_path, tip_frame=False, session='s'):
    clock = {'now': 0}
    sent = []
    recording = RecordingSession(tmp_path, session)
    sender = TaskCommand(('vx', 'vy'), pose_timeout_s=10.0, twist_in_tip_frame=tip_frame,
                         plane_z=0.3, hold_gain=5.0)
    relay = Relay(CommandShaper(), CommandHold(0.1), sender, recording, sent.append,
                  lambda: clock['now'])
    return relay, clock, sent, recording


def test_inputs_go_out_at_once_ticks_repeat_them_until_stale(tmp_path):
    relay, clock, sent, session = make_relay(tmp_path)
    try:
        # No pose yet: nothing to hold or rotate by, so zero.
        assert relay.input([0.5, 0.2, 0.0, 0.0, 0.0, 0.0]) is None
        assert not np.any(sent[-1]) and relay.status == 'no pose'
        assert relay.pose(POSE, 'lbr_link_0', lambda: b'') is None
        # Full deflection is 0.1 m/s (linear_scale 0.1); vz is not the teacher's.
        assert relay.input([0.5, 0.2, 0.3, 0.0, 0.0, 0.0]) is None
        np.testing.assert_allclose(sent[-1], [0.05, 0.02, 0, 0, 0, 0], atol=1e-12)
        # The first tick after an input records the command but does not send it again: the
        # input went out since the last tick.  The next one repeats it.
        session.start()
        clock['now'] = 40 * MS
        n_sent = len(sent)
        assert relay.tick() is False and len(sent) == n_sent
        clock['now'] = 50 * MS
        assert relay.tick() is False and len(sent) == n_sent + 1
        np.testing.assert_allclose(sent[-1], sent[-2], atol=1e-12)
        assert session.counts()[0] == 2                                 # both ticks recorded
        clock['now'] = 200 * MS
        assert relay.tick() is True and not np.any(sent[-1])             # stale: zero, once
        assert relay.tick() is False
        problem = relay.input([np.nan, 0, 0, 0, 0, 0])
        assert 'sending zero' in problem and not np.any(sent[-1])
        # An input that goes stale before the next tick: the tick's zero goes out at once.
        relay.input([0.5, 0.2, 0.0, 0.0, 0.0, 0.0])
        n_sent = len(sent)
        clock['now'] = 400 * MS
        assert relay.tick() is True and len(sent) == n_sent + 1 and not np.any(sent[-1])
        assert relay.stats == {'inputs': 4, 'bad_inputs': 1, 'published': 8, 'poses': 0,
                               'bad_poses': 0}
    finally:
        session.close()


def test_the_driver_gets_its_frame_and_the_hold_the_bag_the_teachers_command(tmp_path):
    relay, clock, sent, session = make_relay(tmp_path, tip_frame=True)
    try:
        relay.buttons([1, 0])
        relay.buttons([0, 0])                              # start
        low = [0.5, 0.0, 0.29, 0.0, 1.0, 0.0, 0.0]         # 1 cm below the plane
        relay.pose(low, 'lbr_link_0', lambda: pose_cdr(0, low))
        relay.input([0.5, 0.2, 0.0, 0.0, 0.0, 0.0])
        teacher = np.array([0.05, 0.02, 0.0, 0.0, 0.0, 0.0])
        held = teacher + [0.0, 0.0, 0.05, 0.0, 0.0, 0.0]   # 5/s of 1 cm up
        np.testing.assert_allclose(sent[-1], rotate_twist(held, np.diag([-1.0, 1.0, -1.0])),
                                   atol=1e-12)
        relay.buttons([0, 1])
        outcome = relay.buttons([0, 0])[1]                 # stop
        outcome.done.result(timeout=10)
    finally:
        session.close()
    streams = bag_reader.read_bag(tmp_path / 's' / 'demo_000')
    np.testing.assert_allclose(streams.commands[-1], teacher)


def test_commands_and_poses_are_recorded_only_during_a_demonstration(tmp_path):
    relay, clock, sent, session = make_relay(tmp_path)
    cdr = []
    try:
        assert relay.pose(POSE, 'lbr_link_0', lambda: cdr.append(1)) is None and not cdr
        assert relay.buttons([1, 0]) is None                 # decided on release
        assert relay.buttons([0, 0])[0] == 'start'
        assert session.recording == 'demo_000'
        assert 'frame_id' in relay.pose(POSE, 'world', lambda: b'')
        # The bad pose was dropped: zero until a good one comes.
        relay.input([0.5, 0.0, 0, 0, 0, 0])
        assert relay.status == 'no pose' and not np.any(sent[-1])
        assert session.counts() == (1, 0) and relay.stats['bad_poses'] == 1
    finally:
        session.close()
    assert bag_reader.find_bags([tmp_path / 's'])


def test_the_hold_and_the_bag_can_take_a_pose_each_on_its_own(tmp_path):
    # The node gives every pose to both; a caller that takes them apart gets a pose for the bag
    # that does not move the hold, and one for the hold that is not recorded.
    relay, clock, sent, session = make_relay(tmp_path)
    cdr = []
    low = [0.5, 0.0, 0.29, 0.0, 1.0, 0.0, 0.0]         # 1 cm below the plane
    try:
        session.start()
        assert relay.pose(low, 'lbr_link_0', lambda: cdr.append(1), record=False) is None
        assert not cdr and session.counts()[1] == 0
        assert relay.pose(POSE, 'lbr_link_0', lambda: cdr.append(1) or b'',
                          feedback=False) is None
        assert cdr == [1] and session.counts()[1] == 1
        relay.input([0.0, 0.0, 0, 0, 0, 0])
        np.testing.assert_allclose(sent[-1], [0, 0, 0.05, 0, 0, 0], atol=1e-12)   # from low
        # A bad pose for the bag is neither recorded nor held against the feedback.
        assert 'not recording' in relay.pose([np.nan] * 7, 'lbr_link_0', lambda: cdr.append(2),
                                             feedback=False)
        assert 'not recording' in relay.pose(POSE, 'world', lambda: cdr.append(2),
                                             feedback=False)
        assert cdr == [1] and relay.stats['bad_poses'] == 0
        relay.input([0.0, 0.0, 0, 0, 0, 0])
        assert relay.status == 'ok'
    finally:
        session.close()


def test_while_another_source_drives_the_relay_sends_and_records_nothing(tmp_path):
    relay, clock, sent, session = make_relay(tmp_path)
    try:
        relay.pose(POSE, 'lbr_link_0', lambda: b'')
        session.start()
        relay.input([0.5, 0.0, 0, 0, 0, 0])
        assert sent[-1][0] == pytest.approx(0.05)
        relay.hand_over('/policy')
        assert not np.any(sent[-1])                  # one zero as it hands over
        n_sent, n_recorded = len(sent), session.counts()[0]
        relay.input([0.5, 0.0, 0, 0, 0, 0])
        relay.tick()
        assert len(sent) == n_sent and session.counts()[0] == n_recorded
        assert relay.status == 'silent'
        # A second source is refused while the first holds the topic; the first may give it back.
        with pytest.raises(ConfigError, match='/policy'):
            relay.hand_over('/replay')
        relay.hand_over('/policy')                   # claiming again is harmless
        relay.hand_over('')
        relay.tick()
        assert len(sent) == n_sent + 1 and sent[-1][0] == pytest.approx(0.05)
    finally:
        session.close()


def test_owner_rules():
    assert check_owner('', '/policy') == '/policy'
    assert check_owner('/policy', '') == ''
    assert check_owner('/policy', '/policy') == '/policy'
    with pytest.raises(ConfigError, match='driven by /replay'):
        check_owner('/replay', '/policy')
    with pytest.raises(ConfigError, match='name'):
        check_owner('', 3)


def _record_on_the_arm(tmp_path, tip_frame):
    """Demonstrate on the driver-like arm through the relay, the pose measured every cycle."""
    relay, clock, sent, session = make_relay(tmp_path, tip_frame, session=f'tip_{tip_frame}')
    world = IiwaWorld(plane_height=0.3, start_xy=(0.55, 0.0), twist_in_tip_frame=tip_frame)
    relay._send = world.set_twist
    try:
        relay.buttons([1, 0])
        relay.buttons([0, 0])
        for k in range(150):
            clock['now'] = int(round(world.time * 1e9))
            pose = np.concatenate(world.ee_pose())
            relay.pose(pose, 'lbr_link_0', lambda: pose_cdr(clock['now'], pose))
            if k % 3 == 0:   # the space mouse's events come slower than the control rate
                relay.input([-0.6, 0.4 * np.sin(k / 20.0), 0.0, 0.0, 0.0, 0.0])
            else:
                relay.tick()
            world.step()
        relay.buttons([0, 1])
        relay.buttons([0, 0])[1].done.result(timeout=10)
    finally:
        session.close()
        world.close()
    return bag_reader.read_dataset(session.path, state_names=('x', 'y', 'z'),
                                   action_names=('vx', 'vy', 'vz', 'wx', 'wy', 'wz'))


def test_the_data_set_does_not_depend_on_the_drivers_frame(tmp_path):
    # The same teacher through the relay, once to a driver reading the flange frame and once to
    # one reading the base frame, the relay set to match: the arm moves the same way, and the
    # bags hold the same states and the same (base-frame) teacher's commands.
    tip = _record_on_the_arm(tmp_path, tip_frame=True)
    base = _record_on_the_arm(tmp_path, tip_frame=False)
    assert len(tip) == len(base) > 100
    np.testing.assert_allclose(tip.states, base.states, atol=1e-6)
    np.testing.assert_array_equal(tip.actions, base.actions)
    assert np.all(tip.actions[:, 2:] == 0.0) and np.any(tip.actions[:, 0] < 0)
    # It moved, along -x as the teacher pushed, and stayed on the plane.
    assert tip.states[-1, 0] < tip.states[0, 0] - 0.01
    np.testing.assert_allclose(tip.states[:, 2], 0.3, atol=3e-3)
