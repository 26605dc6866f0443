"""Any rosbag2 recording as input: rosbag2's own bags, ``ros2 bag record`` files, bad metadata,
interrupted recordings and the data_root sandbox of every file the reader opens."""

import logging
import shutil
from pathlib import Path

from mcap.writer import CompressionType, Writer as McapWriter
from mcap_ros2._dynamic import serialize_dynamic
import numpy as np
import pytest
import yaml

from umanip_ros import cli
from umanip_ros.core.data import bag_reader, bag_writer, schema
from umanip_ros.core.errors import BagFormatError, ConfigError
from umanip_ros.core.robot import iiwa7

ROSBAG2 = Path(__file__).resolve().parents[2] / 'data' / 'rosbag2'
T0 = 1_700_000_000_000_000_000
MS = 1_000_000


def _one_line_error(capsys, argv):
    """Run ``umanip`` and return its only stderr line (asserting exit status 1)."""
    assert cli.main(argv) == 1
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    return lines[0]


def _straight_demo(path, n=50, t0=T0):
    stamps = t0 + np.arange(n, dtype=np.int64) * 10 * MS
    poses = np.zeros((n, 7))
    poses[:, 0], poses[:, 4] = 0.01 * np.arange(n), 1.0
    commands = np.zeros((n, 6))
    commands[:, 0] = 0.1
    return bag_writer.write_demonstration(path, stamps, poses, commands)


# ------------------------------------------------------------------------------------------------
# rosbag2's own test bags


@pytest.mark.parametrize('bag, expected', [
    ('bag_with_topics_and_service_events', r"topic /lbr/command/twist is missing.*the bag has "
                                           r"\[.*'/test_service1/_service_event'"),
    ('talker', r"topic /lbr/command/twist is missing.*'/topic'"),
    ('wbag', r"topic /lbr/command/twist is missing.*'AAA', 'BBB'"),
    ('wrong_rmw_test', r"cannot read the bag.*wrong_format"),
])
def test_rosbag2_test_bags_fail_with_one_line(capsys, tmp_path, bag, expected):
    line = _one_line_error(capsys, ['curate', str(ROSBAG2 / bag), '--out', str(tmp_path / 'o')])
    assert line.startswith(f'umanip: error: {ROSBAG2 / bag}: ')
    assert __import__('re').search(expected, line), line


def test_topics_of_unknown_types_and_several_compressed_files_are_opened():
    # A known topic of the wrong type is named; reaching it means every file was opened and
    # the unknown types (test_msgs, service events) were never decoded.
    for bag, topic in (('bag_with_topics_and_service_events', '/test_topic1'),
                       ('wbag', 'CCC'), ('talker', '/topic')):
        with pytest.raises(BagFormatError, match=f'topic {topic} has type .*; expected '
                                                 'geometry_msgs/msg/Twist or .*TwistStamped'):
            bag_reader.read_bag(ROSBAG2 / bag, schema.BagSource(command_topic=topic))


def test_a_single_mcap_file_without_metadata_is_a_bag(tmp_path):
    shutil.copy(ROSBAG2 / 'talker' / 'talker.mcap', tmp_path / 'talker.mcap')
    assert bag_reader.find_bags(tmp_path) == [(tmp_path / 'talker.mcap').resolve()]
    with pytest.raises(BagFormatError, match="talker.mcap: topic /lbr/command/twist is missing"):
        bag_reader.read_bag(tmp_path / 'talker.mcap')


# ------------------------------------------------------------------------------------------------
# A recording made with ros2 bag record: the driver and the space mouse, nothing of ours


def _msgdef(msgtype):
    text, _ = schema.typestore().generate_msgdef(msgtype, ros_version=2)
    return text


QOS_V9 = yaml.safe_dump([schema.qos_profile('reliable', 10)])


def _record(path, n=120, compression=CompressionType.ZSTD, pose=False, stamped=True):
    """An MCAP file as ``ros2 bag record`` writes one (written with the mcap library, not
    rosbags): JointState at 100 Hz, TwistStamped commands, a lab's own type and a service
    event topic.  Joints move A1 and A4 so that the flange's x and y change."""
    types = {'joint': schema.JOINT_STATE_TYPE, 'twist': 'geometry_msgs/msg/TwistStamped',
             'plain': 'geometry_msgs/msg/Twist', 'pose': schema.POSE_TYPE}
    path.parent.mkdir(parents=True, exist_ok=True)
    used = {'joint', 'pose' if pose else 'joint', 'twist' if stamped else 'plain'}
    types = {key: msgtype for key, msgtype in types.items() if key in used}
    with open(path, 'wb') as stream:
        writer = McapWriter(stream, compression=compression)
        writer.start(profile='ros2', library='rosbag2 (test)')
        channels, encoders = {}, {}
        for key, msgtype in types.items():
            sid = writer.register_schema(msgtype, 'ros2msg', _msgdef(msgtype).encode())
            encoders[key] = serialize_dynamic(msgtype, _msgdef(msgtype))[msgtype]
            channels[key] = sid
        lab = writer.register_schema('lab_msgs/msg/Gripper', 'ros2msg', b'float64 width\n')
        service = writer.register_schema('lab_srvs/srv/Grip_Event', 'ros2msg',
                                         b'bool ok\n---\nbool done\n')
        topic_of = {'joint': schema.JOINT_STATE_TOPIC,
                    'twist': '/spacenav/twist_stamped', 'plain': schema.COMMAND_TOPIC,
                    'pose': schema.POSE_TOPIC}
        # As ros2 bag record does: a channel for every topic that has a publisher.
        ids = {key: writer.register_channel(topic_of[key], 'cdr', sid,
                                            {'offered_qos_profiles': QOS_V9})
               for key, sid in channels.items()}
        lab_id = writer.register_channel('/gripper/state', 'cdr', lab,
                                         {'offered_qos_profiles': QOS_V9})
        srv_id = writer.register_channel('/grip/_service_event', 'cdr', service,
                                         {'offered_qos_profiles': QOS_V9})
        q = np.array(iiwa7.Q_REST)
        for i in range(n):
            t = T0 + i * 10 * MS
            stamp = {'sec': t // 10 ** 9, 'nanosec': t % 10 ** 9}
            q = q + np.array([0.002, 0, 0, 0.001, 0, 0, 0])
            names = [iiwa7.JOINT_NAMES[k] for k in (6, 5, 4, 3, 2, 1, 0)]  # any order
            joint = {'header': {'stamp': stamp, 'frame_id': ''}, 'name': names,
                     'position': q[::-1].tolist(), 'velocity': [], 'effort': []}
            writer.add_message(ids['joint'], t, encoders['joint'](joint), t)
            twist = {'linear': {'x': 0.05, 'y': -0.02 * (i % 3), 'z': 0.0},
                     'angular': {'x': 0.0, 'y': 0.0, 'z': 0.0}}
            if stamped:
                writer.add_message(ids['twist'], t + MS, encoders['twist'](
                    {'header': {'stamp': stamp, 'frame_id': 'lbr_link_0'}, 'twist': twist}),
                    t + MS)
            else:
                writer.add_message(ids['plain'], t + MS, encoders['plain'](twist), t + MS)
            if pose:
                position, quat = iiwa7.forward_kinematics(q)
                p = dict(zip('xyz', position.tolist()))
                o = dict(zip('xyzw', quat.tolist()))
                writer.add_message(ids['pose'], t, encoders['pose'](
                    {'header': {'stamp': stamp, 'frame_id': 'lbr_link_0'},
                     'pose': {'position': p, 'orientation': o}}), t)
            writer.add_message(lab_id, t, b'\x00\x01\x00\x00' + np.float64(0.04).tobytes(), t)
            writer.add_message(srv_id, t, b'\x00\x01\x00\x00\x01', t)
        writer.finish()
    return path


@pytest.mark.parametrize('compression', [CompressionType.ZSTD, CompressionType.LZ4,
                                         CompressionType.NONE])
def test_a_driver_and_space_mouse_recording_gives_states_by_forward_kinematics(tmp_path,
                                                                               compression):
    file = _record(tmp_path / 'rec_0.mcap', compression=compression)
    source = iiwa7.bag_source(command_topic='/spacenav/twist_stamped')
    ds = bag_reader.read_dataset(tmp_path, source=source)
    # Commands 1 ms after each joint state; the last one lies past the last joint state.
    assert len(ds) == 119 and ds.sources == [str(file.resolve())]
    np.testing.assert_allclose(ds.actions[:3], [[0.05, 0.0], [0.05, -0.02], [0.05, -0.04]])
    q = np.array(iiwa7.Q_REST) + np.outer(np.arange(1, 121), [0.002, 0, 0, 0.001, 0, 0, 0])
    xy = iiwa7.forward_kinematics(q)[0][:, :2]
    expected = xy[:-1] + 0.1 * (xy[1:] - xy[:-1])  # 1 ms of the 10 ms to the next state
    np.testing.assert_allclose(ds.states, expected, atol=1e-9)
    # Without kinematics the missing pose topic is named, with the joint states as the other way.
    with pytest.raises(BagFormatError, match='topic /lbr/state/pose is missing'):
        bag_reader.read_dataset(tmp_path, source=schema.BagSource(
            command_topic='/spacenav/twist_stamped'))


def test_umanip_curate_takes_the_topic_names(tmp_path, capsys, monkeypatch):
    _record(tmp_path / 'rec_1.mcap')
    line = _one_line_error(capsys, ['curate', str(tmp_path / 'rec_1.mcap'), '--out',
                                    str(tmp_path / 'o'), '--command-topic', '/nothing'])
    assert 'topic /nothing is missing' in line and '/spacenav/twist_stamped' in line
    seen = {}
    monkeypatch.setattr('umanip_ros.core.curation.pipeline.curate',
                        lambda *a, **kw: seen.update(kw) or 1 / 0)
    with pytest.raises(ZeroDivisionError):
        cli.main(['curate', 'x', '--out', 'y', '--command-topic', '/a', '--pose-topic', '/b',
                  '--joint-topic', '/c', '--jobs', '1'])   # one job: curate itself reads
    source = seen['source']
    assert source.topics() == {'command_topic': '/a', 'pose_topic': '/b', 'joint_topic': '/c'}
    assert source.joint_names == iiwa7.JOINT_NAMES and source.kinematics is iiwa7.pose_fields


def test_a_recording_is_curated_into_bags_of_its_own_kind(tmp_path):
    from umanip_ros.core.curation.params import CurationParams
    from umanip_ros.core.curation.pipeline import curate
    _record(tmp_path / 'in' / 'rec_0.mcap', pose=True, stamped=False)
    _record(tmp_path / 'in' / 'rec_1.mcap', stamped=True)
    source = iiwa7.bag_source(command_topic='/spacenav/twist_stamped')
    with pytest.raises(BagFormatError, match='rec_0.mcap: topic /spacenav/twist_stamped is '
                                             'missing'):
        curate([tmp_path / 'in'], tmp_path / 'o', source=source)
    out = tmp_path / 'out'
    summary = curate([tmp_path / 'in' / 'rec_1.mcap'], out, CurationParams(
        uncertainty_steps=50, policy_steps=50), train_raw=False, source=source)
    assert summary['source']['command_topic'] == '/spacenav/twist_stamped'
    copied = bag_reader.read_bag(out / 'bags' / 'rec_1', source)
    assert copied.curated and copied.storage == 'mcap'
    assert len(copied.command_stamps_ns) == summary['counts']['kept']
    topics = yaml.safe_load((out / 'bags' / 'rec_1' / 'metadata.yaml').read_text())
    names = {t['topic_metadata']['name'] for t in
             topics['rosbag2_bagfile_information']['topics_with_message_count']}
    # The lab's own type is copied; the service event's definition rosbags cannot parse, and a
    # single MCAP file holds no hash of it, so it is the one topic left out (with a warning).
    assert {'/gripper/state', schema.JOINT_STATE_TOPIC, '/spacenav/twist_stamped'} == names


# ------------------------------------------------------------------------------------------------
# Bad metadata: one line naming the file, the line and column


@pytest.mark.parametrize('text, expected', [
    ('x: [a', r'metadata.yaml:1:6: not valid YAML: expected'),
    ('rosbag2_bagfile_information: !!python/object/apply:os.system ["echo hi"]\n',
     r"metadata.yaml:1:30: could not determine a constructor for the tag "
     r"'tag:yaml.org,2002:python/object/apply:os.system'; expected plain YAML"),
    ('rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n'
     '  relative_file_paths: demo.mcap\n',
     r'metadata.yaml: rosbag2_bagfile_information.relative_file_paths: expected a list of '
     r"file names, got 'demo.mcap'"),
    ('[1, 2]\n', r'rosbag2_bagfile_information: expected a mapping, got None'),
])
def test_bad_metadata_is_one_line_with_its_place(tmp_path, capsys, text, expected):
    bag = _straight_demo(tmp_path / 'demo')
    (bag / 'metadata.yaml').write_text(text)
    line = _one_line_error(capsys, ['curate', str(bag), '--out', str(tmp_path / 'out')])
    assert __import__('re').search(expected, line), line
    assert line.startswith(f'umanip: error: {bag / "metadata.yaml"}')


def test_bad_qos_yaml_inside_metadata_is_one_line(tmp_path):
    bag = _straight_demo(tmp_path / 'demo')
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())
    info['rosbag2_bagfile_information']['topics_with_message_count'][0]['topic_metadata'][
        'offered_qos_profiles'] = '- history: [1\n'
    (bag / 'metadata.yaml').write_text(yaml.safe_dump(info))
    with pytest.raises(BagFormatError, match='offered_qos_profiles is not valid YAML') as err:
        bag_reader.read_bag(bag)
    assert '\n' not in str(err.value)


# ------------------------------------------------------------------------------------------------
# Interrupted recordings


def test_interrupted_recordings_are_skipped_with_one_warning_each(tmp_path, caplog):
    demos = tmp_path / 'umanip_demos'
    _straight_demo(demos / 'session_1' / 'demo_000')
    _straight_demo(demos / 'session_1' / 'demo_001')
    # What kill -9 of the relay leaves: the demonstration in progress, never written (0 bytes),
    # and a recorder that died after writing a chunk but before its summary.
    partial = demos / '.recording' / 'session_1' / 'demo_002'
    partial.mkdir(parents=True)
    (partial / 'demo_002.mcap').write_bytes(b'')
    truncated = demos / '.recording' / 'session_2' / 'demo_000'
    truncated.mkdir(parents=True)
    whole = (demos / 'session_1' / 'demo_000' / 'demo_000.mcap').read_bytes()
    (truncated / 'demo_000.mcap').write_bytes(whole[:len(whole) // 2])
    with caplog.at_level(logging.WARNING):
        ds = bag_reader.read_dataset(demos)
    assert ds.n_episodes == 2
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 2 and all('skipped' in w and 'interrupted recording' in w
                                      for w in warnings)
    assert str(partial / 'demo_002.mcap') in warnings[0] and '0 bytes' in warnings[0]
    # Named on their own they are errors, not silently empty results.
    with pytest.raises(BagFormatError, match=r'no bags found.*skipped 1 unreadable'):
        bag_reader.find_bags(partial)
    with pytest.raises(BagFormatError, match='demo_002.mcap: cannot read the bag'):
        bag_reader.find_bags(partial / 'demo_002.mcap')


def test_a_complete_bag_that_lost_its_metadata_reads_from_its_storage_file(tmp_path):
    bag = _straight_demo(tmp_path / 'session' / 'demo_000')
    before = bag_reader.read_dataset(bag)
    (bag / 'metadata.yaml').unlink()
    after = bag_reader.read_dataset(tmp_path / 'session')
    np.testing.assert_array_equal(after.states, before.states)
    np.testing.assert_array_equal(after.stamps_ns, before.stamps_ns)
    assert after.sources == [str((bag / 'demo_000.mcap').resolve())]


# ------------------------------------------------------------------------------------------------
# The data_root sandbox covers every file the reader opens


def test_every_file_of_a_bag_is_resolved_inside_the_root(tmp_path):
    root, outside = tmp_path / 'root', tmp_path / 'outside'
    real = _straight_demo(outside / 'demo')
    linked = root / 'session' / 'demo_000'
    linked.mkdir(parents=True)
    shutil.copy(real / 'metadata.yaml', linked / 'metadata.yaml')
    (linked / 'demo.mcap').symlink_to(real / 'demo.mcap')
    with pytest.raises(ConfigError, match=r'demo_000/demo.mcap \(a link to .*outside/demo/'
                                          r'demo.mcap\) is outside data_root'):
        bag_reader.read_dataset(root / 'session', root=root)
    assert len(bag_reader.read_dataset(root / 'session')) == 50   # no root, no sandbox

    (linked / 'demo.mcap').unlink()
    shutil.copy(real / 'demo.mcap', linked / 'demo.mcap')
    (linked / 'metadata.yaml').unlink()
    (linked / 'metadata.yaml').symlink_to(real / 'metadata.yaml')
    with pytest.raises(ConfigError, match='metadata.yaml .*is outside data_root'):
        bag_reader.read_bag(linked, root=root)

    lone = root / 'lone'
    lone.mkdir()
    (lone / 'rec.mcap').symlink_to(real / 'demo.mcap')
    with pytest.raises(ConfigError, match='rec.mcap .*is outside data_root'):
        bag_reader.find_bags(lone, root=root)
    (linked / 'metadata.yaml').unlink()
    shutil.copy(real / 'metadata.yaml', linked / 'metadata.yaml')
    assert len(bag_reader.read_dataset(root / 'session', root=root)) == 50
