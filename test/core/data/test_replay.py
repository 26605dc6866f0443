"""Reading a bag back for replay: order, raw bytes, topic selection, timing, rate and loop."""

from pathlib import Path

import numpy as np
import pytest

from umanip_ros.core.data import bag_writer
from umanip_ros.core.data.replay import BagPlayback, Playback
from umanip_ros.core.data.schema import COMMAND_TOPIC, COMMAND_TYPE, POSE_TOPIC, typestore
from umanip_ros.core.errors import BagFormatError, ConfigError

T0 = 1_700_000_000 * 10 ** 9
# Irregular command times (ms after T0) so that a schedule that ignores them shows.
COMMAND_MS = [0, 10, 30, 35, 100, 250]
POSE_MS = [5, 50, 200]


@pytest.fixture
def bag(tmp_path):
    stamps = T0 + np.array(COMMAND_MS, dtype=np.int64) * 10 ** 6
    pose_stamps = T0 + np.array(POSE_MS, dtype=np.int64) * 10 ** 6
    commands = np.zeros((len(stamps), 6))
    commands[:, 0] = np.arange(len(stamps)) * 0.01
    poses = np.tile([0.5, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0], (len(pose_stamps), 1))
    return bag_writer.write_demonstration(tmp_path / 'demo_000', stamps, poses, commands,
                                          pose_stamps_ns=pose_stamps)


def test_messages_come_in_log_time_order_as_the_recorded_bytes(bag):
    playback = BagPlayback(bag)
    assert playback.topics == {COMMAND_TOPIC: COMMAND_TYPE,
                               POSE_TOPIC: 'geometry_msgs/msg/PoseStamped'}
    assert playback.counts == {COMMAND_TOPIC: 6, POSE_TOPIC: 3}
    messages = list(playback.messages())
    stamps = [m.t_ns for m in messages]
    assert stamps == sorted(stamps) and len(stamps) == 9
    assert playback.start_ns == T0 and playback.end_ns == T0 + 250 * 10 ** 6
    commands = [m for m in messages if m.topic == COMMAND_TOPIC]
    vx = [typestore().deserialize_cdr(m.data, COMMAND_TYPE).linear.x for m in commands]
    np.testing.assert_allclose(vx, np.arange(6) * 0.01)
    assert playback.foreign == []


def test_topic_selection(bag):
    playback = BagPlayback(bag, topics=[COMMAND_TOPIC])
    assert {m.topic for m in playback.messages()} == {COMMAND_TOPIC}
    assert playback.message_count == 6
    with pytest.raises(ConfigError, match=r"'topics'.*/nope"):
        BagPlayback(bag, topics=['/nope'])


def test_due_times_follow_the_log_times_divided_by_the_rate(bag):
    playback = Playback(BagPlayback(bag, topics=[COMMAND_TOPIC]), rate=2.0)
    due = [d for d, _ in playback.events()]
    np.testing.assert_allclose(due, np.array(COMMAND_MS) / 1000 / 2.0)
    assert playback.duration_s == pytest.approx(0.125)


def test_loop_repeats_each_pass_one_period_later(bag):
    source = BagPlayback(bag, topics=[COMMAND_TOPIC])
    playback = Playback(source, rate=1.0, loop=True)
    # Span 250 ms over 6 messages: one mean interval is 50 ms, so a pass lasts 300 ms.
    assert playback.period_s == pytest.approx(0.3)
    events = playback.events()
    due = [next(events)[0] for _ in range(3 * len(COMMAND_MS))]
    expected = np.concatenate([np.array(COMMAND_MS) / 1000 + k * 0.3 for k in range(3)])
    np.testing.assert_allclose(due, expected)
    assert np.all(np.diff(due) >= 0)


def test_bad_rate_and_bad_bags_are_refused_by_name(bag, tmp_path):
    for rate in (0, -1.0, float('nan'), True):
        with pytest.raises(ConfigError, match='rate'):
            Playback(BagPlayback(bag), rate=rate)
    with pytest.raises(BagFormatError, match='no such'):
        BagPlayback(tmp_path / 'missing')
    bag_writer.write_demonstration(tmp_path / 'demo_001', [T0], [[0, 0, 0, 0, 0, 0, 1]],
                                   [[0] * 6])
    with pytest.raises(BagFormatError, match='2 bags'):
        BagPlayback(tmp_path)
    broken = tmp_path / 'broken'
    broken.mkdir()
    (broken / 'broken.mcap').write_bytes(b'\x89MCAP0\r\n' + b'\0' * 10)
    with pytest.raises(BagFormatError, match='metadata.yaml'):
        BagPlayback(broken)


def test_a_rosbag2_recording_of_unknown_types_plays_byte_for_byte():
    bag = Path(__file__).resolve().parents[2] / 'data' / 'rosbag2' / \
        'bag_with_topics_and_service_events'
    playback = BagPlayback(bag)
    messages = list(playback.messages())
    assert len(messages) == playback.message_count == 10
    assert playback.topics['/test_service1/_service_event'] == 'test_msgs/srv/BasicTypes_Event'
    assert '/test_topic1' in playback.foreign          # not a ROS 2 Jazzy type
    assert [m.t_ns for m in messages] == sorted(m.t_ns for m in messages)
