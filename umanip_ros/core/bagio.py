"""Reading demonstration bags into a :class:`Dataset`, and writing demonstration and curated bags.

The schema (topics, types, field names, demonstration boundaries, time base) is defined in
``umanip_ros.core.bag_schema``; this module only implements it with the ``rosbags`` library, so it
needs no ROS installation.  ``read_dataset`` turns bags into aligned (state, action) samples,
``DemoBagWriter`` writes one demonstration incrementally (the recorder node uses it while
recording), ``write_demonstration`` writes a whole one from arrays, and ``write_curated`` copies
bags leaving out the command messages of removed samples.  Every bad input raises
:class:`BagFormatError` naming the file and the topic.
"""

from array import array
from collections import Counter
from dataclasses import dataclass
import logging
import os
from pathlib import Path
import shutil
import sqlite3
import struct
import threading

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.highlevel.anyreader import AnyReaderError
from rosbags.rosbag2 import ReaderError, Writer, WriterError
from rosbags.serde import SerdeError
from rosbags.typesys import TypesysError
import yaml

from umanip_ros.core.bag_schema import (
    COMMAND_TOPIC, COMMAND_TYPE, CURATED_KEY, DEFAULT_ACTION, DEFAULT_STATE, DEFAULT_STORAGE,
    field_columns, MAX_GAP_S, POSE_FIELDS, POSE_FRAME, POSE_TOPIC, POSE_TYPE, storage_plugin,
    STORAGE_PLUGINS, TWIST_FIELDS, typestore)
from umanip_ros.core.dataset import Dataset
from umanip_ros.core.errors import BagFormatError, ConfigError, DataError

_LOG = logging.getLogger(__name__)

METADATA = 'metadata.yaml'
_STORAGE_FILE_ENDINGS = ('.mcap', '.db3', '.mcap.zstd', '.db3.zstd')

# What rosbags and the CDR decoder raise on a damaged file; rosbags does not wrap all of it
# (a truncated file can surface as OSError or struct.error from deep inside a storage reader).
_READ_ERRORS = (AnyReaderError, ReaderError, SerdeError, TypesysError, sqlite3.Error, OSError,
                ValueError, IndexError, KeyError, TypeError, AssertionError, struct.error)


# ------------------------------------------------------------------------------------------------
# Finding bags


def _no_metadata_error(folder, storage_file):
    return BagFormatError(
        f'{folder}: holds {storage_file} but no {METADATA}; the recording was interrupted '
        f'before the bag was closed. Recover it with `ros2 bag reindex {folder}` on a ROS 2 '
        'install, or delete the folder')


def _bags_under(folder):
    """Bag directories in ``folder`` (itself included), refusing unfinished ones."""
    bags = []
    for dirpath, dirnames, filenames in os.walk(folder):
        if METADATA in filenames:
            bags.append(Path(dirpath).resolve())
            dirnames.clear()  # rosbag2 directories do not nest
            continue
        storage_files = sorted(f for f in filenames if f.endswith(_STORAGE_FILE_ENDINGS))
        if storage_files:
            raise _no_metadata_error(Path(dirpath), storage_files[0])
    return bags


def find_bags(paths):
    """The bag directories named by ``paths``.

    Parameters
    ----------
    paths : path or sequence of paths
        Each is a bag directory (it holds ``metadata.yaml``), a folder searched recursively for
        bag directories (e.g. a recording session), or a file inside a bag directory.

    Returns
    -------
    list of pathlib.Path
        Resolved bag directories, sorted, without duplicates.

    Raises
    ------
    BagFormatError
        A path does not exist, a folder holds no bag, or a folder holds a storage file
        (``.mcap`` / ``.db3``) without ``metadata.yaml`` (what a crashed recorder leaves).
    """
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    paths = list(paths)
    if not paths:
        raise BagFormatError('no bag paths given; expected bag directories or folders of bags')
    found = set()
    for arg in paths:
        path = Path(arg)
        if not path.exists():
            raise BagFormatError(f'{path}: no such bag directory or folder')
        if path.is_file():
            if not (path.parent / METADATA).is_file():
                if path.name.endswith(_STORAGE_FILE_ENDINGS):
                    raise _no_metadata_error(path.parent, path.name)
                raise BagFormatError(f'{path}: is a file; expected a bag directory (holding '
                                     f'{METADATA}) or a folder of bag directories')
            path = path.parent
        bags = _bags_under(path)
        if not bags:
            raise BagFormatError(f'{path}: no bags found; expected a bag directory (holding '
                                 f'{METADATA}) or a folder with bag directories in it')
        found.update(bags)
    return sorted(found)


# ------------------------------------------------------------------------------------------------
# Reading


@dataclass
class BagStreams:
    """The command and pose streams of one bag, decoded, in log-time order.

    Attributes
    ----------
    path : pathlib.Path
        The bag directory.
    command_stamps_ns : (N,) int64
        Log time of each command message.
    commands : (N, 6) float64
        ``TWIST_FIELDS`` of each command.
    pose_stamps_ns : (M,) int64
        Log time of each pose message.
    poses : (M, 7) float64
        ``POSE_FIELDS`` of each pose.
    storage : str
        ``'mcap'`` or ``'sqlite3'``.
    curated : bool
        Written by :func:`write_curated`: every command is a kept sample.
    """

    path: Path
    command_stamps_ns: np.ndarray
    commands: np.ndarray
    pose_stamps_ns: np.ndarray
    poses: np.ndarray
    storage: str
    curated: bool


def _bag_info(path):
    """The ``rosbag2_bagfile_information`` of a bag that rosbags has already opened."""
    try:
        with open(path / METADATA, encoding='utf8') as stream:
            return yaml.safe_load(stream)['rosbag2_bagfile_information']
    except (OSError, yaml.YAMLError, KeyError, TypeError) as err:
        raise BagFormatError(f'{path / METADATA}: cannot read the bag metadata ({err})') from err


def _check_connections(reader, path, expected):
    """The connections of each expected topic, checked against the expected type."""
    topics = sorted({c.topic for c in reader.connections})
    ts = typestore()
    found = {}
    for topic, msgtype in expected.items():
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            raise BagFormatError(f'{path}: topic {topic} is missing; expected {msgtype} messages '
                                 f'on it (the bag has {topics})')
        for conn in conns:
            if conn.msgtype != msgtype:
                raise BagFormatError(f'{path}: topic {topic} has type {conn.msgtype}; '
                                     f'expected {msgtype}')
            if conn.digest and conn.digest != ts.hash_rihs01(msgtype):
                raise BagFormatError(f'{path}: topic {topic}: the {msgtype} definition in the bag '
                                     f'(hash {conn.digest}) is not the ROS 2 Jazzy one')
        if not sum(c.msgcount for c in conns):
            raise BagFormatError(f'{path}: topic {topic} has no messages; expected {msgtype} '
                                 'messages on it')
        found[topic] = conns
    return found


def _decode_error(path, topic, msgtype, index, stamp, err):
    return BagFormatError(f'{path}: topic {topic}: message {index} (log time {stamp} ns) is not '
                          f'a valid {msgtype} ({err})')


def _check_finite(path, topic, stamps, values, fields):
    bad = ~np.isfinite(values).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise BagFormatError(f'{path}: topic {topic}: message {i} (log time {stamps[i]} ns) holds '
                             f'NaN or inf ({dict(zip(fields, values[i].tolist()))}); expected '
                             f'finite {", ".join(fields)}; {int(bad.sum())} such messages')


def _time_order(stamps, values):
    # Both storages yield log-time order already; this only guards against odd writers.
    if len(stamps) > 1 and np.any(np.diff(stamps) < 0):
        order = np.argsort(stamps, kind='stable')
        return stamps[order], values[order]
    return stamps, values


def read_bag(path, command_topic=COMMAND_TOPIC, pose_topic=POSE_TOPIC, pose_frame=POSE_FRAME):
    """Decode the command and pose streams of one bag.

    Parameters
    ----------
    path : path
        A bag directory.
    command_topic, pose_topic : str
        Topics of the ``geometry_msgs/msg/Twist`` commands and ``PoseStamped`` poses.
    pose_frame : str or None
        Expected ``header.frame_id`` of every pose; None accepts any.

    Returns
    -------
    BagStreams

    Raises
    ------
    BagFormatError
        Missing or unreadable bag, empty bag, missing topic, wrong type, undecodable message,
        NaN / inf values, a pose in another frame.
    """
    path = Path(path)
    if not path.exists():
        raise BagFormatError(f'{path}: no such bag directory')
    if not (path / METADATA).is_file():
        storage_files = sorted(p.name for p in path.glob('*') if p.name.endswith(
            _STORAGE_FILE_ENDINGS)) if path.is_dir() else []
        if storage_files:
            raise _no_metadata_error(path, storage_files[0])
        raise BagFormatError(f'{path}: not a bag directory; expected {METADATA} in it')
    expected = {command_topic: COMMAND_TYPE, pose_topic: POSE_TYPE}
    ts = typestore()
    # Flat typed buffers: a million-message bag then costs 8 bytes a number, not a Python float.
    command_stamps, pose_stamps = array('q'), array('q')
    commands, poses = array('d'), array('d')
    index = {command_topic: 0, pose_topic: 0}
    try:
        with AnyReader([path], default_typestore=ts) as reader:
            if reader.message_count == 0:
                raise BagFormatError(f'{path}: the bag is empty; expected {COMMAND_TYPE} '
                                     f'messages on {command_topic} and {POSE_TYPE} messages on '
                                     f'{pose_topic}')
            conns = _check_connections(reader, path, expected)
            for conn, stamp, data in reader.messages(conns[command_topic] + conns[pose_topic]):
                topic = conn.topic
                try:
                    if topic == command_topic:
                        m = ts.deserialize_cdr(data, COMMAND_TYPE)
                        lin, ang = m.linear, m.angular
                        commands.extend((lin.x, lin.y, lin.z, ang.x, ang.y, ang.z))
                        command_stamps.append(stamp)
                    else:
                        m = ts.deserialize_cdr(data, POSE_TYPE)
                        if pose_frame is not None and m.header.frame_id != pose_frame:
                            raise BagFormatError(
                                f'{path}: topic {topic}: message {index[topic]} (log time '
                                f'{stamp} ns) has frame_id {m.header.frame_id!r}; expected '
                                f'{pose_frame!r}')
                        p, q = m.pose.position, m.pose.orientation
                        poses.extend((p.x, p.y, p.z, q.x, q.y, q.z, q.w))
                        pose_stamps.append(stamp)
                except (SerdeError, struct.error, ValueError, IndexError) as err:
                    raise _decode_error(path, topic, expected[topic], index[topic], stamp,
                                        err) from err
                index[topic] += 1
    except _READ_ERRORS as err:
        raise BagFormatError(f'{path}: cannot read the bag ({type(err).__name__}: {err}); '
                             'expected a rosbag2 bag in MCAP or sqlite3 storage') from err
    info = _bag_info(path)
    curated = str((info.get('custom_data') or {}).get(CURATED_KEY, '')).lower() == 'true'
    streams = []
    for topic, stamps, values, fields in ((command_topic, command_stamps, commands, TWIST_FIELDS),
                                          (pose_topic, pose_stamps, poses, POSE_FIELDS)):
        if not stamps:
            raise BagFormatError(f'{path}: topic {topic} has no messages; expected '
                                 f'{expected[topic]} messages on it')
        stamps = np.frombuffer(stamps, dtype=np.int64)
        values = np.frombuffer(values, dtype=np.float64).reshape(len(stamps), len(fields))
        _check_finite(path, topic, stamps, values, fields)
        streams.append(_time_order(stamps, values))
    (cmd_t, cmd), (pose_t, pose) = streams
    return BagStreams(path, cmd_t, cmd, pose_t, pose, str(info.get('storage_identifier', '')),
                      curated)


def _interpolate_poses(stamps_ns, pose_stamps_ns, poses):
    """Poses linearly interpolated at ``stamps_ns`` (held constant outside the pose stream)."""
    # Relative times: absolute ns (~1.7e18) lose precision as float64.
    t0 = pose_stamps_ns[0]
    t = (stamps_ns - t0).astype(np.float64)
    tp = (pose_stamps_ns - t0).astype(np.float64)
    quats = poses[:, 3:7].copy()
    # q and -q are the same orientation; make neighbours agree before blending them.
    if len(quats) > 1:
        flips = np.sign(np.einsum('ij,ij->i', quats[1:], quats[:-1]))
        flips[flips == 0] = 1.0
        quats *= np.concatenate(([1.0], np.cumprod(flips)))[:, None]
    columns = np.concatenate((poses[:, :3], quats), axis=1)
    out = np.stack([np.interp(t, tp, columns[:, k]) for k in range(7)], axis=1)
    norms = np.linalg.norm(out[:, 3:7], axis=1, keepdims=True)
    np.divide(out[:, 3:7], norms, out=out[:, 3:7], where=norms > 0)
    return out


def demonstrations(streams, max_gap_s=MAX_GAP_S, drop_idle=True):
    """Split one bag's streams into demonstrations of paired samples.

    Parameters
    ----------
    streams : BagStreams
    max_gap_s : float
        A larger gap between two commands starts a new demonstration.
    drop_idle : bool
        Leave out the leading and trailing all-zero commands of each demonstration (never done
        for a curated bag, whose commands are all kept samples).

    Returns
    -------
    list of (stamps_ns (n,), poses (n, 7), twists (n, 6))
        One entry per demonstration with at least one sample, in time order.
    """
    t = streams.command_stamps_ns
    cmd = streams.commands
    pose_t = streams.pose_stamps_ns
    inside = (t >= pose_t[0]) & (t <= pose_t[-1])
    states = _interpolate_poses(t, pose_t, streams.poses)  # clamped outside, dropped below
    moving = np.any(cmd != 0.0, axis=1)
    trim = drop_idle and not streams.curated
    starts = np.flatnonzero(np.diff(t) > max_gap_s * 1e9) + 1
    demos = []
    for lo, hi in zip(np.concatenate(([0], starts)), np.concatenate((starts, [len(t)]))):
        if trim:
            active = np.flatnonzero(moving[lo:hi])
            if not active.size:
                continue
            lo, hi = lo + active[0], lo + active[-1] + 1
        idx = np.arange(lo, hi)[inside[lo:hi]]
        if idx.size:
            demos.append((t[idx], states[idx], cmd[idx]))
    return demos


def read_dataset(paths, state_names=DEFAULT_STATE, action_names=DEFAULT_ACTION,
                 command_topic=COMMAND_TOPIC, pose_topic=POSE_TOPIC, max_gap_s=MAX_GAP_S,
                 drop_idle=True, pose_frame=POSE_FRAME):
    """Read demonstration bags into one dataset.

    Parameters
    ----------
    paths : path or sequence of paths
        Bag directories or folders of them (see :func:`find_bags`).
    state_names : sequence of str
        Pose fields that make the state, out of ``POSE_FIELDS``.
    action_names : sequence of str
        Twist fields that make the action, out of ``TWIST_FIELDS``.
    command_topic, pose_topic : str
        Where the commands and poses are.
    max_gap_s : float
        A gap of more than this between two commands starts a new demonstration.
    drop_idle : bool
        Leave out leading and trailing all-zero commands of each demonstration.
    pose_frame : str or None
        Expected frame of the poses; None accepts any.

    Returns
    -------
    Dataset
        Episodes numbered 0.. over all bags in sorted order; ``sources[i]`` is the bag of
        episode i; ``stamps_ns`` are the commands' log times.

    Raises
    ------
    ConfigError
        Unknown field names or a bad ``max_gap_s``.
    BagFormatError
        A bag is missing, unreadable or off-schema, or no sample is left after pairing.
    """
    state_names, state_cols = field_columns(state_names, POSE_FIELDS, 'state_names')
    action_names, action_cols = field_columns(action_names, TWIST_FIELDS, 'action_names')
    try:
        max_gap_s = float(max_gap_s)
    except (TypeError, ValueError):
        max_gap_s = float('nan')
    if not np.isfinite(max_gap_s) or max_gap_s <= 0:
        raise ConfigError(f'max_gap_s: expected a positive number of seconds, got {max_gap_s}')
    bags = find_bags(paths)
    states, actions, episodes, stamps, sources = [], [], [], [], []
    for bag in bags:
        streams = read_bag(bag, command_topic, pose_topic, pose_frame)
        demos = demonstrations(streams, max_gap_s, drop_idle)
        if not demos:
            _LOG.warning('%s: no samples (no non-idle command within the pose stream on %s)',
                         bag, command_topic)
        for demo_t, demo_pose, demo_cmd in demos:
            episodes.append(np.full(len(demo_t), len(sources), dtype=np.int64))
            sources.append(str(bag))
            stamps.append(demo_t)
            states.append(demo_pose[:, state_cols])
            actions.append(demo_cmd[:, action_cols])
    if not sources:
        where = bags[0] if len(bags) == 1 else f'{len(bags)} bags ({bags[0]} .. {bags[-1]})'
        raise BagFormatError(f'{where}: no samples after pairing commands on {command_topic} '
                             f'with poses on {pose_topic}; expected non-idle commands within '
                             'the time span of the poses')
    return Dataset(np.concatenate(states), np.concatenate(actions), np.concatenate(episodes),
                   np.concatenate(stamps), state_names, action_names, sources)


# ------------------------------------------------------------------------------------------------
# Writing


def _vector(values, size, what):
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if v.shape != (size,) or not np.all(np.isfinite(v)):
        raise DataError(f'{what}: expected {size} finite numbers, got {values!r}')
    return v


def _stamp(t_ns):
    try:
        t = int(t_ns)
    except (TypeError, ValueError):
        t = -1
    if t < 0 or t != t_ns:
        raise DataError(f't_ns: expected a non-negative integer log time in ns, got {t_ns!r}')
    return t


class DemoBagWriter:
    """Writes one demonstration bag, message by message.

    The bag follows ``bag_schema``: commands on ``COMMAND_TOPIC``, poses on ``POSE_TOPIC`` (both
    registered when the bag is opened), anything else through :meth:`write_message`.  The
    ``t_ns`` of each call is the message's log time.  Use it as a context manager; leaving the
    block closes the bag (``metadata.yaml`` is written) even when an exception ends it, so what
    was recorded stays readable.  Threads: a lock serialises the write and close calls, so the
    callbacks of a multi-threaded executor may share one MCAP writer; a sqlite3 writer must be
    written and closed by the thread that created it (sqlite's rule; other threads get a
    :class:`BagFormatError`).  One writer is one recording; after :meth:`close` every write
    raises :class:`BagFormatError`.

    Parameters
    ----------
    path : path
        The bag directory to create; it must not exist.
    storage : str
        ``'mcap'`` (default) or ``'sqlite3'``.
    command_topic, pose_topic : str
        Topic names of the commands and poses.
    """

    def __init__(self, path, storage=DEFAULT_STORAGE, command_topic=COMMAND_TOPIC,
                 pose_topic=POSE_TOPIC):
        self.path = Path(path)
        self.storage = storage
        plugin = storage_plugin(storage)
        if self.path.exists():
            raise BagFormatError(f'{self.path}: exists already; a bag is written to a new path')
        self._ts = typestore()
        self._lock = threading.Lock()
        self._owner = threading.get_ident() if storage == 'sqlite3' else None
        self._connections = {}
        self._counts = Counter()
        self._writer = Writer(self.path, version=9, storage_plugin=plugin)
        try:
            self._writer.open()
        except (WriterError, OSError) as err:
            raise BagFormatError(f'{self.path}: cannot create the bag ({err})') from err
        self._command_topic = command_topic
        self._pose_topic = pose_topic
        self._register(command_topic, COMMAND_TYPE)
        self._register(pose_topic, POSE_TYPE)
        twist, vector3 = self._ts.types[COMMAND_TYPE], self._ts.types['geometry_msgs/msg/Vector3']
        self._make_twist = lambda v: twist(linear=vector3(x=v[0], y=v[1], z=v[2]),
                                           angular=vector3(x=v[3], y=v[4], z=v[5]))
        types = self._ts.types
        header, stamp = types['std_msgs/msg/Header'], types['builtin_interfaces/msg/Time']
        pose_stamped, pose = types[POSE_TYPE], types['geometry_msgs/msg/Pose']
        point, quat = types['geometry_msgs/msg/Point'], types['geometry_msgs/msg/Quaternion']
        self._make_pose = lambda t, v, frame: pose_stamped(
            header=header(stamp=stamp(sec=t // 1_000_000_000, nanosec=t % 1_000_000_000),
                          frame_id=frame),
            pose=pose(position=point(x=v[0], y=v[1], z=v[2]),
                      orientation=quat(x=v[3], y=v[4], z=v[5], w=v[6])))

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close()
        return False

    @property
    def closed(self):
        """Whether :meth:`close` has finished the bag."""
        return self._writer is None

    @property
    def counts(self):
        """Messages written so far, by topic."""
        return dict(self._counts)

    def _register(self, topic, msgtype):
        conn = self._connections.get(topic)
        if conn is not None:
            if conn.msgtype != msgtype:
                raise BagFormatError(f'{self.path}: topic {topic} has type {conn.msgtype}; '
                                     f'cannot write {msgtype} on it')
            return conn
        try:
            conn = self._writer.add_connection(topic, msgtype, typestore=self._ts)
        except (WriterError, TypesysError, KeyError) as err:
            raise BagFormatError(f'{self.path}: cannot add topic {topic} of type {msgtype} '
                                 f'({err}); expected a ROS 2 Jazzy message type') from err
        self._connections[topic] = conn
        return conn

    def _check_thread(self):
        if self._owner is not None and threading.get_ident() != self._owner:
            raise BagFormatError(f'{self.path}: a sqlite3 bag must be written and closed by the '
                                 'thread that created its writer; use MCAP storage to write '
                                 'from several threads')

    def _write(self, topic, msgtype, t, data):
        self._check_thread()
        with self._lock:
            if self._writer is None:
                raise BagFormatError(f'{self.path}: the bag is closed; cannot write on {topic}')
            conn = self._register(topic, msgtype)
            self._writer.write(conn, t, data)
            self._counts[topic] += 1

    def _serialize(self, msg, msgtype):
        return self._ts.serialize_cdr(msg, msgtype)

    def write_command(self, t_ns, twist6):
        """Write a velocity command (``vx vy vz wx wy wz``) logged at ``t_ns``."""
        self._command(_stamp(t_ns), _vector(twist6, 6, 'twist6').tolist())

    def write_pose(self, t_ns, pose7, frame_id=POSE_FRAME):
        """Write an end-effector pose (``x y z qx qy qz qw``), logged and stamped at ``t_ns``."""
        self._pose(_stamp(t_ns), _vector(pose7, 7, 'pose7').tolist(), str(frame_id))

    # The checked values go straight to these, so write_demonstration checks whole arrays once.
    def _command(self, t, v):
        self._write(self._command_topic, COMMAND_TYPE, t,
                    self._serialize(self._make_twist(v), COMMAND_TYPE))

    def _pose(self, t, v, frame_id):
        self._write(self._pose_topic, POSE_TYPE, t,
                    self._serialize(self._make_pose(t, v, frame_id), POSE_TYPE))

    def write_message(self, topic, msgtype, t_ns, msg):
        """Write any message: a typestore message object, or its CDR bytes as they came in.

        The topic is registered on first use; it keeps the type it was registered with.
        """
        t = _stamp(t_ns)
        registered = self._connections.get(topic)
        if registered is not None and registered.msgtype != msgtype:
            raise BagFormatError(f'{self.path}: topic {topic} has type {registered.msgtype}; '
                                 f'cannot write {msgtype} on it')
        if isinstance(msg, (bytes, bytearray, memoryview)):
            data = bytes(msg)
        else:
            try:
                data = self._serialize(msg, msgtype)
            except (SerdeError, TypesysError, KeyError, AttributeError, struct.error) as err:
                raise BagFormatError(f'{self.path}: cannot serialise the message for {topic} as '
                                     f'{msgtype} ({err})') from err
        self._write(topic, msgtype, t, data)

    def close(self):
        """Finish the bag and write ``metadata.yaml``; closing twice does nothing."""
        self._check_thread()
        with self._lock:
            writer, self._writer = self._writer, None
            if writer is not None:
                try:
                    writer.close()
                except (WriterError, OSError) as err:
                    raise BagFormatError(f'{self.path}: cannot close the bag ({err})') from err


def write_demonstration(path, stamps_ns, poses, commands, storage=DEFAULT_STORAGE,
                        pose_stamps_ns=None):
    """Write a whole demonstration bag from arrays.

    Parameters
    ----------
    path : path
        The bag directory to create; it must not exist.
    stamps_ns : (T,) int
        Log times of the commands.
    poses : (P, 7) float
        ``x y z qx qy qz qw`` at ``pose_stamps_ns`` (default: at ``stamps_ns``, then P = T).
    commands : (T, 6) float
        ``vx vy vz wx wy wz`` at ``stamps_ns``.
    storage : str
        ``'mcap'`` or ``'sqlite3'``.
    pose_stamps_ns : (P,) int, optional
        Log times of the poses.

    Returns
    -------
    pathlib.Path
        The bag directory.
    """
    stamps = np.asarray(stamps_ns)
    pose_stamps = stamps if pose_stamps_ns is None else np.asarray(pose_stamps_ns)
    commands = np.asarray(commands, dtype=np.float64)
    poses = np.asarray(poses, dtype=np.float64)
    for name, arr, shape in (('stamps_ns', stamps, (len(commands),)),
                             ('commands', commands, (len(stamps), 6)),
                             ('pose_stamps_ns', pose_stamps, (len(poses),)),
                             ('poses', poses, (len(pose_stamps), 7))):
        if arr.shape != shape or not np.all(np.isfinite(arr)):
            raise DataError(f'{name}: expected finite values of shape {shape}, got shape '
                            f'{arr.shape}')
    for name, arr in (('stamps_ns', stamps), ('pose_stamps_ns', pose_stamps)):
        if arr.size and (not np.issubdtype(arr.dtype, np.integer) or arr.min() < 0):
            raise DataError(f'{name}: expected non-negative integer ns, got dtype {arr.dtype}')
    # Poses first at equal times, so a command never precedes the pose logged with it.
    times = np.concatenate((pose_stamps, stamps)).astype(np.int64)
    is_command = np.concatenate((np.zeros(len(pose_stamps), bool), np.ones(len(stamps), bool)))
    rows = np.concatenate((np.arange(len(pose_stamps)), np.arange(len(stamps))))
    order = np.lexsort((is_command, times))
    command_rows, pose_rows = commands.tolist(), poses.tolist()
    with DemoBagWriter(path, storage) as writer:
        for t, command, row in zip(times[order].tolist(), is_command[order].tolist(),
                                   rows[order].tolist()):
            if command:
                writer._command(t, command_rows[row])
            else:
                writer._pose(t, pose_rows[row], POSE_FRAME)
    return Path(path)


def _storage_of(path, info):
    storage = str(info.get('storage_identifier', ''))
    if storage not in STORAGE_PLUGINS:
        raise BagFormatError(f'{path}: storage {storage!r} cannot be written; expected one of '
                             f'{sorted(STORAGE_PLUGINS)}')
    return storage


def _copy_connection(writer, conn, ts):
    ext = conn.ext
    kwargs = {'serialization_format': ext.serialization_format,
              'offered_qos_profiles': ext.offered_qos_profiles}
    if conn.msgdef.data and conn.digest:
        return writer.add_connection(conn.topic, conn.msgtype, msgdef=conn.msgdef.data,
                                     rihs01=conn.digest, **kwargs)
    # Old bags carry no definitions; the Jazzy typestore supplies them.
    return writer.add_connection(conn.topic, conn.msgtype, typestore=ts, **kwargs)


def write_curated(dataset, keep, out_dir, command_topic=COMMAND_TOPIC):
    """Copy the dataset's bags, keeping only the kept samples on the command topic.

    For each source bag, ``out_dir/<bag directory name>`` is written in the source's storage
    format with every message of every topic copied unchanged (raw bytes, log times, topics,
    types, QoS), except the command messages that are not kept samples: removed samples and
    idle commands are left out.  The copy is marked curated (``bag_schema.CURATED_KEY``), so
    :func:`read_dataset` gives back exactly the kept samples.  The sources are only read.

    Parameters
    ----------
    dataset : Dataset
        Read from bags with :func:`read_dataset` (``sources`` name the bags).
    keep : (N,) bool
        Which samples are kept.
    out_dir : path
        Folder for the curated bags (created if needed).
    command_topic : str
        The command topic the dataset was read from.

    Returns
    -------
    list of pathlib.Path
        The curated bag directories, in the order of ``dataset.sources``.

    Raises
    ------
    DataError
        ``keep`` does not match the dataset.
    BagFormatError
        A source is not a bag, a target exists already, two sources share a name, or a bag no
        longer holds the dataset's commands.
    """
    keep = np.asarray(keep)
    if keep.dtype != bool or keep.shape != (len(dataset),):
        raise DataError(f'keep: expected a boolean mask of shape ({len(dataset)},), got dtype '
                        f'{keep.dtype} shape {keep.shape}')
    sources = list(dict.fromkeys(dataset.sources))
    if not sources or any(not s for s in sources):
        raise BagFormatError('write_curated: every demonstration of the dataset must name its '
                             'source bag (read it with read_dataset)')
    out_dir = Path(out_dir)
    targets = [out_dir / Path(s).name for s in sources]
    names = Counter(t.name for t in targets)
    if any(n > 1 for n in names.values()):
        raise BagFormatError(f'{out_dir}: several source bags are named '
                             f'{[n for n, c in names.items() if c > 1]}; curate them into '
                             'separate folders')
    for source, target in zip(sources, targets):
        if not (Path(source) / METADATA).is_file():
            raise BagFormatError(f'{source}: not a bag directory; expected {METADATA} in it')
        if target.exists():
            raise BagFormatError(f'{target}: exists already; refusing to overwrite a curated bag')
    sample_source = np.asarray(dataset.sources, dtype=object)[dataset.episodes] \
        if len(dataset) else np.zeros(0, dtype=object)
    ts = typestore()
    for source, target in zip(sources, targets):
        kept = Counter(dataset.stamps_ns[keep & (sample_source == source)].tolist())
        n_kept = sum(kept.values())
        _write_curated_bag(Path(source), target, kept, command_topic, ts)
        _LOG.info('%s: %d kept samples written to %s', source, n_kept, target)
    return [t.resolve() for t in targets]


def _write_curated_bag(source, target, kept, command_topic, ts):
    info = _bag_info(source)
    storage = _storage_of(source, info)
    custom = {str(k): str(v) for k, v in (info.get('custom_data') or {}).items()}
    custom[CURATED_KEY] = 'true'
    missing = Counter(kept)
    writer = Writer(target, version=9, storage_plugin=storage_plugin(storage))
    try:
        writer.open()
    except (WriterError, OSError) as err:
        raise BagFormatError(f'{target}: cannot create the curated bag ({err})') from err
    try:
        with AnyReader([source], default_typestore=ts) as reader:
            for key, value in custom.items():
                writer.set_custom_data(key, value)
            conns = {}
            for conn in reader.connections:
                key = (conn.topic, conn.msgtype, repr(conn.ext))
                if key not in conns:
                    conns[key] = _copy_connection(writer, conn, ts)
            for conn, stamp, data in reader.messages():
                if conn.topic == command_topic:
                    if not missing[stamp]:
                        continue
                    missing[stamp] -= 1
                writer.write(conns[(conn.topic, conn.msgtype, repr(conn.ext))], stamp, data)
            left = +missing
            if left:
                raise BagFormatError(
                    f'{source}: topic {command_topic} has no message at {sum(left.values())} '
                    f'kept sample times (e.g. {min(left)} ns); expected the bag the dataset '
                    'was read from, read with the same command_topic')
        writer.close()
    except BagFormatError:
        _discard(writer, target)
        raise
    except (*_READ_ERRORS, WriterError) as err:
        _discard(writer, target)
        raise BagFormatError(f'{source}: cannot copy the bag to {target} ({err})') from err


def _discard(writer, target):
    """Remove a curated bag that could not be finished (this module created it)."""
    writer.abort()
    shutil.rmtree(target, ignore_errors=True)
