"""Tests of the bag schema and bag I/O: round trips, pairing, splitting, errors, curation."""

import hashlib
import threading

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from rosbags.highlevel import AnyReader
import yaml

from umanip_ros.core.data import bag_reader, bag_writer, schema
from umanip_ros.core.errors import BagFormatError, ConfigError, DataError

T0 = 1_700_000_000_000_000_000  # a realistic epoch log time: float64 cannot hold it to the ns
MS = 1_000_000


def _poses(x, y, z=0.5):
    """(n, 7) poses at (x, y, z), tool pointing down (qx=1)."""
    n = len(x)
    out = np.zeros((n, 7))
    out[:, 0], out[:, 1], out[:, 2], out[:, 3] = x, y, z, 1.0
    return out


def _commands(vx, vy, wz=0.0):
    n = len(vx)
    out = np.zeros((n, 6))
    out[:, 0], out[:, 1], out[:, 5] = vx, vy, wz
    return out


def _straight_demo(path, n=50, storage='mcap', t0=T0, offset=0.0):
    """A demonstration at 100 Hz: poses and commands logged together, x moving, no idle."""
    stamps = t0 + np.arange(n, dtype=np.int64) * 10 * MS
    x = offset + 0.01 * np.arange(n)
    bag_writer.write_demonstration(path, stamps, _poses(x, -x), _commands(np.full(n, 0.1),
                                                                          np.full(n, -0.1)),
                                   storage=storage)
    return stamps, x


def _tree_hash(folder):
    return {p.relative_to(folder): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob('*')) if p.is_file()}


def _raw_messages(bag):
    with AnyReader([bag], default_typestore=schema.typestore()) as reader:
        return [(c.topic, c.msgtype, t, bytes(d)) for c, t, d in reader.messages()]


# ------------------------------------------------------------------------------------------------
# Round trips and pairing


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_round_trip_interpolates_the_pose_at_each_command(tmp_path, storage):
    n = 20
    stamps = T0 + np.arange(n, dtype=np.int64) * 10 * MS
    # Pose k at 10k + 7 ms: command j (at 10j ms) lies 30 % of the way from pose j-1 to pose j.
    pose_stamps = stamps[:-1] + 7 * MS
    k = np.arange(n - 1)
    pose_x, pose_y = 0.001 * k ** 2, -0.002 * k
    vx, vy = 0.1 + 0.001 * np.arange(n), np.full(n, -0.05)
    bag = bag_writer.write_demonstration(tmp_path / 'demo', stamps, _poses(pose_x, pose_y),
                                         _commands(vx, vy), storage=storage,
                                         pose_stamps_ns=pose_stamps)
    assert (bag / f'demo{schema.STORAGE_SUFFIXES[storage]}').is_file()

    ds = bag_reader.read_dataset(bag)

    # Command 0 precedes the first pose and command n-1 follows the last: both dropped.
    j = np.arange(1, n - 1)
    assert len(ds) == n - 2
    np.testing.assert_array_equal(ds.stamps_ns, stamps[j])
    np.testing.assert_array_equal(ds.actions, np.column_stack([vx[j], vy[j]]))
    # Hand computed for j = 2: x1 = 0.001, x2 = 0.004 -> 0.001 + 0.3 * 0.003; y -> -0.0026.
    np.testing.assert_allclose(ds.states[1], [0.0019, -0.0026], rtol=0, atol=1e-12)
    expected_x = pose_x[j - 1] + 0.3 * (pose_x[j] - pose_x[j - 1])
    np.testing.assert_allclose(ds.states[:, 0], expected_x, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(ds.episodes, np.zeros(n - 2))
    assert ds.state_names == ('x', 'y') and ds.action_names == ('vx', 'vy')
    assert ds.sources == [str(bag.resolve())]
    assert ds.stamps_ns.dtype == np.int64 and ds.episodes.dtype == np.int64


def _gapped_bag(path, one_demonstration):
    """30 commands, a 0.6 s gap, 30 more, a 0.4 s gap (not a split), 30 more."""
    stamps = T0 + np.concatenate([np.arange(30) * 10, 890 + np.arange(30) * 10,
                                  1580 + np.arange(30) * 10]).astype(np.int64) * MS
    pose_stamps = T0 + np.arange(0, 1880, 10, dtype=np.int64) * MS
    x = np.linspace(0.0, 1.0, len(pose_stamps))
    bag = bag_writer.write_demonstration(path, stamps, _poses(x, 0 * x),
                                         _commands(np.full(90, 0.1), np.zeros(90)),
                                         pose_stamps_ns=pose_stamps,
                                         one_demonstration=one_demonstration)
    return bag, stamps


def test_a_gap_between_commands_starts_a_new_demonstration(tmp_path):
    # A bag as `ros2 bag record` writes one: nothing says how many demonstrations it holds.
    bag, stamps = _gapped_bag(tmp_path / 'demo', one_demonstration=False)
    ds = bag_reader.read_dataset(bag)
    np.testing.assert_array_equal(np.bincount(ds.episodes), [30, 60])
    np.testing.assert_array_equal(ds.stamps_ns, stamps)
    assert ds.sources == [str(bag.resolve())] * 2
    assert bag_reader.read_dataset(bag, max_gap_s=1.0).n_episodes == 1
    assert bag_reader.read_dataset(bag, max_gap_s=0.3).n_episodes == 3
    with pytest.raises(ConfigError, match='max_gap_s'):
        bag_reader.read_dataset(bag, max_gap_s=0)


def test_a_bag_marked_as_one_demonstration_is_not_split_at_a_gap(tmp_path):
    """The recorder's bags (relay, offline writer) hold one demonstration each: a gap in one
    is the machine holding the recorder up, and must not turn one vote into two."""
    bag, stamps = _gapped_bag(tmp_path / 'demo', one_demonstration=True)
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['custom_data'] == {schema.ONE_DEMONSTRATION_KEY: 'true'}
    for max_gap_s in (0.5, 0.3):
        ds = bag_reader.read_dataset(bag, max_gap_s=max_gap_s)
        assert ds.n_episodes == 1 and len(ds) == 90
    np.testing.assert_array_equal(ds.stamps_ns, stamps)
    # A curated copy loses the mark: read again, it is split at its holes, as before.
    curated, = bag_writer.write_curated(ds, np.ones(90, bool), tmp_path / 'curated')
    info = yaml.safe_load((curated / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert schema.ONE_DEMONSTRATION_KEY not in info['custom_data']
    assert bag_reader.read_dataset(curated).n_episodes == 2


def test_leading_and_trailing_idle_commands_are_not_samples(tmp_path):
    n = 40
    stamps = T0 + np.arange(n, dtype=np.int64) * 10 * MS
    vx = np.full(n, 0.1)
    vx[:5] = 0.0      # not started yet
    vx[20] = 0.0      # a pause inside the demonstration is a sample
    vx[-7:] = 0.0     # let go
    cmd = _commands(vx, np.zeros(n))
    cmd[-7, 5] = 0.2  # only a rotation: the teacher still moves
    bag = bag_writer.write_demonstration(tmp_path / 'demo', stamps, _poses(np.arange(n), 0),
                                         cmd)
    ds = bag_reader.read_dataset(bag)
    np.testing.assert_array_equal(ds.stamps_ns, stamps[5:n - 6])
    assert ds.actions[20 - 5, 0] == 0.0
    assert len(bag_reader.read_dataset(bag, drop_idle=False)) == n


def test_a_session_folder_gives_one_demonstration_per_bag_in_sorted_order(tmp_path):
    session = tmp_path / 'session'
    _straight_demo(session / 'demo_001', offset=1.0)
    _straight_demo(session / 'demo_000', offset=0.0, storage='sqlite3')
    _straight_demo(session / 'later' / 'demo_002', offset=2.0)
    (session / 'notes.txt').write_text('not a bag')

    bags = bag_reader.find_bags([session, session / 'demo_000',
                                 session / 'demo_000' / 'metadata.yaml'])
    assert [b.name for b in bags] == ['demo_000', 'demo_001', 'demo_002']

    ds = bag_reader.read_dataset(session)
    assert ds.n_episodes == 3
    np.testing.assert_array_equal(np.bincount(ds.episodes), [50, 50, 50])
    assert ds.sources == [str(b) for b in bags]
    # Each episode is its own bag's demonstration (the offset tells them apart).
    np.testing.assert_allclose([ds.states[ds.episodes == e, 0][0] for e in range(3)],
                               [0.0, 1.0, 2.0])


def test_any_pose_and_twist_fields_can_be_selected(tmp_path):
    n = 10
    stamps = T0 + np.arange(n, dtype=np.int64) * 10 * MS
    x = np.arange(n) * 0.1
    commands = _commands(np.full(n, 0.1), 0.0, wz=np.linspace(0.1, 1, n))
    bag = bag_writer.write_demonstration(tmp_path / 'demo', stamps, _poses(x, 2 * x, z=0.3),
                                         commands)
    ds = bag_reader.read_dataset(bag, state_names=('z', 'x', 'y'), action_names=['wz'])
    assert ds.states.shape == (n, 3) and ds.actions.shape == (n, 1)
    np.testing.assert_allclose(ds.states, np.column_stack([np.full(n, 0.3), x, 2 * x]))
    np.testing.assert_allclose(ds.actions[:, 0], np.linspace(0.1, 1, n))
    assert ds.state_names == ('z', 'x', 'y') and ds.action_names == ('wz',)
    with pytest.raises(ConfigError, match=r"state_names.*'qw'.*\('x', 'y', 'w'\)"):
        bag_reader.read_dataset(bag, state_names=('x', 'y', 'w'))
    with pytest.raises(ConfigError, match='action_names.*vx'):
        bag_reader.read_dataset(bag, action_names=())


def test_orientations_interpolate_across_a_quaternion_sign_flip(tmp_path):
    # q and -q are the same tool-down orientation; blending them naively would give zero.
    stamps = T0 + np.array([0, 5, 10], dtype=np.int64) * MS
    poses = np.array([[0, 0, 0.5, 1, 0, 0, 0], [0, 0, 0.5, -1, 0, 0, 0.]])
    bag = bag_writer.write_demonstration(tmp_path / 'demo', stamps[[1]], poses,
                                         _commands([0.1], [0.0]), pose_stamps_ns=stamps[[0, 2]])
    ds = bag_reader.read_dataset(bag, state_names=('qx', 'qy', 'qz', 'qw', 'z'))
    np.testing.assert_allclose(np.abs(ds.states), [[1.0, 0.0, 0.0, 0.0, 0.5]])


def test_written_mcap_decodes_with_an_independent_reader(tmp_path):
    stamps, x = _straight_demo(tmp_path / 'demo', n=5)
    decoded = {}
    with open(tmp_path / 'demo' / 'demo.mcap', 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for mcap_schema, channel, message, msg in reader.iter_decoded_messages():
            decoded.setdefault(channel.topic, []).append((mcap_schema.name, message.log_time, msg))
    twists, poses = decoded[schema.COMMAND_TOPIC], decoded[schema.POSE_TOPIC]
    assert {s for s, _, _ in twists} == {'geometry_msgs/msg/Twist'}
    assert {s for s, _, _ in poses} == {'geometry_msgs/msg/PoseStamped'}
    assert [t for _, t, _ in twists] == stamps.tolist() == [t for _, t, _ in poses]
    assert [(m.linear.x, m.linear.y, m.angular.z) for _, _, m in twists] == [(0.1, -0.1, 0.0)] * 5
    assert [m.pose.position.x for _, _, m in poses] == x.tolist()
    assert [m.pose.position.y for _, _, m in poses] == (-x).tolist()
    last = poses[-1][2]
    assert last.header.frame_id == 'lbr_link_0'
    assert last.header.stamp.sec * 10 ** 9 + last.header.stamp.nanosec == stamps[-1]
    assert (last.pose.orientation.x, last.pose.orientation.w) == (1.0, 0.0)


# ------------------------------------------------------------------------------------------------
# DemoBagWriter


def test_demo_bag_writer_writes_other_topics_and_refuses_misuse(tmp_path):
    ts = schema.typestore()
    bool_msg = ts.types['std_msgs/msg/Bool'](data=True)
    with bag_writer.DemoBagWriter(tmp_path / 'demo') as writer:
        threads = [threading.Thread(target=lambda k=k: [
            writer.write_command(T0 + (2 * i + k) * 10 * MS, [0.1, 0, 0, 0, 0, 0])
            for i in range(200)]) for k in range(2)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        writer.write_pose(T0, [0, 0, 0.5, 1, 0, 0, 0])
        writer.write_pose(T0 + 4000 * MS, [1, 0, 0.5, 1, 0, 0, 0])
        writer.write_message('/gripper/closed', 'std_msgs/msg/Bool', T0, bool_msg)
        raw = ts.serialize_cdr(bool_msg, 'std_msgs/msg/Bool')
        writer.write_message('/gripper/closed', 'std_msgs/msg/Bool', T0 + MS, raw)
        with pytest.raises(BagFormatError, match='/gripper/closed.*std_msgs/msg/Bool'):
            writer.write_message('/gripper/closed', 'std_msgs/msg/String', T0, bool_msg)
        with pytest.raises(DataError, match='twist6'):
            writer.write_command(T0, [np.nan, 0, 0, 0, 0, 0])
        with pytest.raises(DataError, match='pose7'):
            writer.write_pose(T0, [0, 0, 0])
        assert writer.counts[schema.COMMAND_TOPIC] == 400
    assert writer.closed
    with pytest.raises(BagFormatError, match='closed'):
        writer.write_command(T0, np.zeros(6))
    ds = bag_reader.read_dataset(tmp_path / 'demo')
    assert len(ds) == 400 and np.all(np.diff(ds.stamps_ns) == 10 * MS)
    np.testing.assert_allclose(ds.states[:, 0], (ds.stamps_ns - T0) / (4000 * MS))
    topics = [m[0] for m in _raw_messages(tmp_path / 'demo')]
    assert topics.count('/gripper/closed') == 2
    with pytest.raises(BagFormatError, match='exists already'):
        bag_writer.DemoBagWriter(tmp_path / 'demo')
    with pytest.raises(ConfigError, match='storage'):
        bag_writer.DemoBagWriter(tmp_path / 'other', storage='rosbag1')


def test_a_sqlite3_writer_refuses_other_threads_clearly(tmp_path):
    errors = []

    def write():
        try:
            writer.write_command(T0, np.zeros(6))
        except BagFormatError as err:
            errors.append(str(err))

    with bag_writer.DemoBagWriter(tmp_path / 'demo', storage='sqlite3') as writer:
        thread = threading.Thread(target=write)
        thread.start()
        thread.join()
        writer.write_pose(T0, [0, 0, 0.5, 1, 0, 0, 0])
        writer.write_command(T0, [0.1, 0, 0, 0, 0, 0])
    assert len(errors) == 1 and 'thread' in errors[0] and str(tmp_path / 'demo') in errors[0]
    assert len(bag_reader.read_dataset(tmp_path / 'demo')) == 1


def test_demo_bag_writer_keeps_what_was_recorded_when_an_error_ends_the_recording(tmp_path):
    with pytest.raises(RuntimeError):
        with bag_writer.DemoBagWriter(tmp_path / 'demo') as writer:
            writer.write_pose(T0, [0, 0, 0.5, 1, 0, 0, 0])
            writer.write_command(T0, [0.1, 0, 0, 0, 0, 0])
            raise RuntimeError('the recorder node was stopped')
    assert len(bag_reader.read_dataset(tmp_path / 'demo')) == 1


# ------------------------------------------------------------------------------------------------
# Bad input


def _one_off_bag(path, pose_topic=schema.POSE_TOPIC, command=(0.1, 0, 0, 0, 0, 0),
                 pose_type=None, frame_id='lbr_link_0'):
    """A two-message bag that can break the schema in one way."""
    ts = schema.typestore()
    topic = '/unused' if pose_type else pose_topic
    with bag_writer.DemoBagWriter(path, pose_topic=topic) as writer:
        if pose_type:
            point = ts.types['geometry_msgs/msg/Point']
            quat = ts.types['geometry_msgs/msg/Quaternion']
            msg = ts.types[pose_type](position=point(x=0., y=0., z=0.5),
                                      orientation=quat(x=1., y=0., z=0., w=0.))
            writer.write_message(pose_topic, pose_type, T0, msg)
        else:
            writer.write_pose(T0, [0, 0, 0.5, 1, 0, 0, 0], frame_id=frame_id)
        vector3, twist = ts.types['geometry_msgs/msg/Vector3'], ts.types[schema.COMMAND_TYPE]
        msg = twist(linear=vector3(x=command[0], y=command[1], z=command[2]),
                    angular=vector3(x=command[3], y=command[4], z=command[5]))
        writer.write_message(schema.COMMAND_TOPIC, schema.COMMAND_TYPE, T0, msg)
    return path


def test_a_missing_path_is_named(tmp_path):
    with pytest.raises(BagFormatError, match=f'{tmp_path / "nowhere"}: no such'):
        bag_reader.read_dataset(tmp_path / 'nowhere')
    with pytest.raises(BagFormatError, match='no bags found'):
        bag_reader.find_bags(tmp_path)
    with pytest.raises(BagFormatError, match='no such bag'):
        bag_reader.read_bag(tmp_path / 'nowhere')


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_a_corrupt_storage_file_is_named(tmp_path, storage):
    bag = tmp_path / 'demo'
    _straight_demo(bag, storage=storage)
    storage_file = bag / f'demo{schema.STORAGE_SUFFIXES[storage]}'
    storage_file.write_bytes(np.random.default_rng(0).bytes(4096))
    with pytest.raises(BagFormatError, match=f'{bag}: cannot read the bag.*'
                                             f'{"magic" if storage == "mcap" else "database"}'):
        bag_reader.read_dataset(bag)


def test_a_truncated_mcap_and_a_broken_metadata_file_are_named(tmp_path):
    bag = tmp_path / 'demo'
    _straight_demo(bag)
    storage_file = bag / 'demo.mcap'
    storage_file.write_bytes(storage_file.read_bytes()[:1000])
    with pytest.raises(BagFormatError, match=f'{bag}: cannot read the bag'):
        bag_reader.read_dataset(bag)
    other = tmp_path / 'other'
    _straight_demo(other)
    (other / 'metadata.yaml').write_text('rosbag2_bagfile_information: [\n : :\n')
    with pytest.raises(BagFormatError, match=f'{other / "metadata.yaml"}:2:2: not valid YAML'):
        bag_reader.read_dataset(other)


def test_an_empty_bag_is_refused(tmp_path):
    with bag_writer.DemoBagWriter(tmp_path / 'demo'):
        pass
    with pytest.raises(BagFormatError, match=f'{tmp_path / "demo"}: the bag is empty'):
        bag_reader.read_dataset(tmp_path / 'demo')


def test_a_missing_topic_is_named(tmp_path):
    bag = _one_off_bag(tmp_path / 'demo', pose_topic='/lbr/pose')
    with pytest.raises(BagFormatError,
                       match=f'{bag}: topic /lbr/state/pose is missing; expected '
                             'geometry_msgs/msg/PoseStamped'):
        bag_reader.read_dataset(bag)
    source = schema.BagSource(pose_topic='/lbr/pose')
    assert len(bag_reader.read_dataset(bag, source=source)) == 1


def test_a_wrong_message_type_is_named(tmp_path):
    bag = _one_off_bag(tmp_path / 'demo', pose_type='geometry_msgs/msg/Pose')
    with pytest.raises(BagFormatError,
                       match=f'{bag}: topic /lbr/state/pose has type geometry_msgs/msg/Pose; '
                             'expected geometry_msgs/msg/PoseStamped'):
        bag_reader.read_dataset(bag)


def test_nan_values_are_named(tmp_path):
    bag = _one_off_bag(tmp_path / 'demo', command=(0.1, np.nan, 0, 0, 0, 0))
    with pytest.raises(BagFormatError,
                       match=f'{bag}: topic /lbr/command/twist: message 0 .*NaN.*vy'):
        bag_reader.read_dataset(bag)


def test_a_pose_in_another_frame_is_named(tmp_path):
    bag = _one_off_bag(tmp_path / 'demo', frame_id='world')
    with pytest.raises(BagFormatError, match=f"{bag}: topic /lbr/state/pose.*'world'.*lbr_link_0"):
        bag_reader.read_dataset(bag)
    assert len(bag_reader.read_dataset(bag, source=schema.BagSource(pose_frame=None))) == 1


def test_no_samples_after_pairing_is_an_error(tmp_path):
    bag = _one_off_bag(tmp_path / 'idle', command=(0, 0, 0, 0, 0, 0))
    with pytest.raises(BagFormatError, match=f'{bag}: no samples after pairing'):
        bag_reader.read_dataset(bag)


# ------------------------------------------------------------------------------------------------
# write_curated


def _session_for_curation(tmp_path):
    """Two bags (mcap, sqlite3), each with idle ends, a pause, and a joint-state topic."""
    ts = schema.typestore()
    joint_state = ts.types['sensor_msgs/msg/JointState']
    header, stamp = ts.types['std_msgs/msg/Header'], ts.types['builtin_interfaces/msg/Time']
    rng = np.random.default_rng(3)
    session = tmp_path / 'session'
    for name, storage in (('demo_000', 'mcap'), ('demo_001', 'sqlite3')):
        n = 120
        with bag_writer.DemoBagWriter(session / name, storage=storage) as writer:
            for i in range(n):
                t = T0 + i * 10 * MS
                moving = 5 <= i < n - 5 and i != 60  # idle ends and one pause at i = 60
                writer.write_pose(t, [0.01 * i, np.sin(i / 10), 0.5, 1, 0, 0, 0])
                writer.write_command(t + 2 * MS, np.r_[rng.normal(size=2), 0, 0, 0, 0]
                                     if moving else np.zeros(6))
                msg = joint_state(header=header(stamp=stamp(sec=i, nanosec=0), frame_id=''),
                                  name=[f'lbr_A{k}' for k in range(1, 8)],
                                  position=rng.normal(size=7), velocity=np.zeros(7),
                                  effort=np.zeros(0))
                writer.write_message('/lbr/joint_states', 'sensor_msgs/msg/JointState', t + MS,
                                     msg)
    return session


def test_write_curated_keeps_only_kept_commands_and_copies_the_rest(tmp_path):
    session = _session_for_curation(tmp_path)
    before = _tree_hash(session)
    ds = bag_reader.read_dataset(session)
    assert np.bincount(ds.episodes).tolist() == [110, 110]
    keep = np.ones(len(ds), bool)
    keep[ds.episodes == 0] = np.arange(110) >= 55  # what is left starts with the pause
    keep[np.flatnonzero(ds.episodes == 1)[20:90]] = False  # a 0.7 s hole splits demo_001
    keep[np.flatnonzero(ds.episodes == 1)[5]] = False

    out = bag_writer.write_curated(ds, keep, tmp_path / 'curated')

    assert [p.name for p in out] == ['demo_000', 'demo_001']
    assert (out[0] / 'demo_000.mcap').is_file() and (out[1] / 'demo_001.db3').is_file()
    assert _tree_hash(session) == before
    for source, curated in zip(bag_reader.find_bags(session), out):
        original, copied = _raw_messages(source), _raw_messages(curated)
        commands = [m for m in copied if m[0] == schema.COMMAND_TOPIC]
        kept = ds.stamps_ns[keep & (np.asarray(ds.sources)[ds.episodes] == str(source))]
        assert [m[2] for m in commands] == kept.tolist()
        assert set(commands) <= set(original)
        assert ([m for m in copied if m[0] != schema.COMMAND_TOPIC]
                == [m for m in original if m[0] != schema.COMMAND_TOPIC])

    again = bag_reader.read_dataset(tmp_path / 'curated')
    subset = ds.subset(keep)
    np.testing.assert_array_equal(again.stamps_ns, subset.stamps_ns)
    np.testing.assert_array_equal(again.states, subset.states)
    np.testing.assert_array_equal(again.actions, subset.actions)
    assert again.actions[0].tolist() == [0.0, 0.0]  # the pause, now first, is still a sample
    assert np.bincount(again.episodes).tolist() == [55, 19, 20]
    assert again.sources == [str(out[0]), str(out[1]), str(out[1])]


def test_write_curated_refuses_existing_output_and_a_wrong_mask(tmp_path):
    session = tmp_path / 'session'
    _straight_demo(session / 'demo_000')
    _straight_demo(session / 'demo_001')
    ds = bag_reader.read_dataset(session)
    out_dir = tmp_path / 'curated'
    (out_dir / 'demo_001').mkdir(parents=True)
    with pytest.raises(BagFormatError, match=f'{out_dir / "demo_001"}: exists already'):
        bag_writer.write_curated(ds, np.ones(len(ds), bool), out_dir)
    assert not (out_dir / 'demo_000').exists()  # checked before anything is written
    with pytest.raises(DataError, match=r'keep.*\(100,\)'):
        bag_writer.write_curated(ds, np.ones(len(ds) - 1, bool), tmp_path / 'elsewhere')
    with pytest.raises(DataError, match='keep'):
        bag_writer.write_curated(ds, np.ones(len(ds)), tmp_path / 'elsewhere')


# ------------------------------------------------------------------------------------------------
# What rosbag2 writes: offered QoS profiles and the ROS distro


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_written_bags_carry_the_offered_qos_and_the_distro(tmp_path, storage):
    latched = schema.qos_profile('reliable', 1, durability='transient_local')
    bag = tmp_path / 'demo'
    with bag_writer.DemoBagWriter(bag, storage, qos={'/gripper/closed': [latched]}) as writer:
        writer.write_pose(T0, [0, 0, 0.5, 1, 0, 0, 0])
        writer.write_command(T0, [0.1, 0, 0, 0, 0, 0])
        writer.write_message('/gripper/closed', 'std_msgs/msg/Bool', T0,
                             schema.typestore().types['std_msgs/msg/Bool'](data=True))
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['ros_distro'] == schema.ROS_DISTRO == 'jazzy'
    offered = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles']
               for t in info['topics_with_message_count']}
    assert offered == {schema.COMMAND_TOPIC: schema.OFFERED_QOS[schema.COMMAND_TOPIC],
                       schema.POSE_TOPIC: schema.OFFERED_QOS[schema.POSE_TOPIC],
                       '/gripper/closed': [latched]}
    assert offered[schema.COMMAND_TOPIC][0]['reliability'] == 'reliable'
    assert offered[schema.POSE_TOPIC][0]['reliability'] == 'best_effort'
    # Both readers still read it, and rosbags sees the profiles.
    assert len(bag_reader.read_dataset(bag)) == 1
    with AnyReader([bag], default_typestore=schema.typestore()) as reader:
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
        assert qos['/gripper/closed'][0].durability.name == 'TRANSIENT_LOCAL'
        assert qos[schema.COMMAND_TOPIC][0].depth == 1
    if storage == 'mcap':
        with open(bag / 'demo.mcap', 'rb') as stream:
            records = {m.name: m.metadata for m in make_reader(stream).iter_metadata()}
        assert 'ros_distro: jazzy' in records['rosbag2']['serialized_metadata']
    with pytest.raises(BagFormatError, match='offered QoS profiles'):
        bag_writer.DemoBagWriter(tmp_path / 'bad', qos={'/x': [{'depth': 1}]})


def test_curated_copies_keep_the_qos_and_say_jazzy(tmp_path):
    session = _session_for_curation(tmp_path)
    ds = bag_reader.read_dataset(session)
    out = bag_writer.write_curated(ds, np.ones(len(ds), bool), tmp_path / 'curated')
    for source, copy in zip(bag_reader.find_bags(session), out):
        before, after = (yaml.safe_load((b / 'metadata.yaml').read_text())[
            'rosbag2_bagfile_information'] for b in (source, copy))
        assert after['ros_distro'] == 'jazzy'
        assert ([t['topic_metadata']['offered_qos_profiles']
                 for t in before['topics_with_message_count']]
                == [t['topic_metadata']['offered_qos_profiles']
                    for t in after['topics_with_message_count']])


def test_a_curated_bag_whose_demonstration_was_removed_whole_still_reads(tmp_path):
    session = tmp_path / 'session'
    _straight_demo(session / 'demo_000')
    _straight_demo(session / 'demo_001', offset=1.0)
    ds = bag_reader.read_dataset(session)
    keep = ds.episodes == 1
    bag_writer.write_curated(ds, keep, tmp_path / 'curated')
    again = bag_reader.read_dataset(tmp_path / 'curated')
    assert len(again) == int(keep.sum()) and again.n_episodes == 1
    assert len(bag_reader.read_bag(tmp_path / 'curated' / 'demo_000').commands) == 0
