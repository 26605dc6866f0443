"""Reading demonstration bags into a :class:`Dataset`.

The schema (topics, types, field names, demonstration boundaries, time base) is defined in
``umanip_ros.core.data.schema``; this module only implements it with the ``rosbags`` library, so
it needs no ROS installation.  ``find_bags`` names the bags of a session, ``read_bag`` decodes
one bag's command and pose streams and ``read_dataset`` turns bags into aligned (state, action)
samples.  Every bad input raises :class:`BagFormatError` naming the file and the topic.
"""

from array import array
from dataclasses import dataclass
import logging
import os
from pathlib import Path
import sqlite3
import struct

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.highlevel.anyreader import AnyReaderError
from rosbags.rosbag2 import ReaderError
from rosbags.serde import SerdeError
from rosbags.typesys import TypesysError
import yaml

from umanip_ros.core import checks
from umanip_ros.core.data.dataset import Dataset
from umanip_ros.core.data.schema import (
    COMMAND_TOPIC, COMMAND_TYPE, CURATED_KEY, DEFAULT_ACTION, DEFAULT_STATE, field_columns,
    MAX_GAP_S, POSE_FIELDS, POSE_FRAME, POSE_TOPIC, POSE_TYPE, TWIST_FIELDS, typestore)
from umanip_ros.core.errors import BagFormatError

_LOG = logging.getLogger(__name__)

METADATA = 'metadata.yaml'
_STORAGE_FILE_ENDINGS = ('.mcap', '.db3', '.mcap.zstd', '.db3.zstd')

# What rosbags and the CDR decoder raise on a damaged file; rosbags does not wrap all of it
# (a truncated file can surface as OSError or struct.error from deep inside a storage reader).
READ_ERRORS = (AnyReaderError, ReaderError, SerdeError, TypesysError, sqlite3.Error, OSError,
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


def bag_info(path):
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
    except READ_ERRORS as err:
        raise BagFormatError(f'{path}: cannot read the bag ({type(err).__name__}: {err}); '
                             'expected a rosbag2 bag in MCAP or sqlite3 storage') from err
    info = bag_info(path)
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
    max_gap_s = checks.positive(max_gap_s, 'max_gap_s')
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
