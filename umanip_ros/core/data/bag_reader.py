"""Reading demonstration bags into a :class:`Dataset`.

The schema (topics, types, field names, demonstration boundaries, time base) is defined in
``umanip_ros.core.data.schema``; this module only implements it with the ``rosbags`` library, so
it needs no ROS installation.  ``find_bags`` names the bags of a session, ``read_bag`` decodes
one bag's command and pose streams and ``read_dataset`` turns bags into aligned (state, action)
samples.

Any rosbag2 recording is an input, as ``ros2 bag record`` leaves it: a bag directory
(``metadata.yaml`` and one or more storage files, chunks and files compressed or not), or a
single ``.mcap`` / ``.db3`` file without ``metadata.yaml`` (rosbag2 opens those too).  Only the
topics that hold samples are decoded, with the ROS 2 Jazzy definitions, so other topics of any
type (service events, a lab's own messages) are carried along unread.  Commands may be ``Twist``
or ``TwistStamped``; a bag without poses gives them from its joint states when the
:class:`~umanip_ros.core.data.schema.BagSource` has the arm's kinematics.  A storage file that
cannot be read and has no ``metadata.yaml`` (what a crashed recorder leaves) is skipped with one
warning when a folder is searched.  Every bad input raises :class:`BagFormatError` with one line
naming the file (with line and column for ``metadata.yaml``) and the topic; with ``root`` every
file is resolved right before it is opened and refused outside it (the curator's data_root).
"""

from array import array
from dataclasses import dataclass
import logging
import os
from pathlib import Path, PurePath
import sqlite3
import struct
import time

import numpy as np
from rosbags.highlevel.anyreader import AnyReaderError
from rosbags.rosbag2 import Reader, ReaderError
from rosbags.serde import SerdeError
from rosbags.typesys import TypesysError
import yaml

from umanip_ros.core import checks
from umanip_ros.core.data.dataset import Dataset
from umanip_ros.core.data.schema import (
    BagSource, COMMAND_TYPES, CURATED_KEY, DEFAULT_ACTION, DEFAULT_STATE, field_columns,
    JOINT_STATE_TYPE, MAX_GAP_S, ONE_DEMONSTRATION_KEY, POSE_FIELDS, POSE_TYPE, STORAGE_SUFFIXES,
    TWIST_FIELDS, typestore)
from umanip_ros.core.errors import BagFormatError
from umanip_ros.core.files import refuse_outside

_LOG = logging.getLogger(__name__)

METADATA = 'metadata.yaml'
#: Storage files rosbags opens without ``metadata.yaml`` (rosbag2 does too).
SINGLE_FILE_ENDINGS = tuple(STORAGE_SUFFIXES.values())
_STORAGE_FILE_ENDINGS = SINGLE_FILE_ENDINGS + ('.mcap.zstd', '.db3.zstd')
_STORAGE_OF_SUFFIX = {suffix: storage for storage, suffix in STORAGE_SUFFIXES.items()}

# What rosbags and the CDR decoder raise on a damaged file; rosbags does not wrap all of it
# (a truncated file can surface as OSError or struct.error from deep inside a storage reader).
READ_ERRORS = (AnyReaderError, ReaderError, SerdeError, TypesysError, sqlite3.Error, OSError,
               ValueError, IndexError, KeyError, TypeError, AssertionError, struct.error)


def one_line(err, limit=240):
    """An error's text on one line (a parser's message can span many), at most ``limit`` long."""
    text = ' '.join(str(err).split())
    return text if len(text) <= limit else text[:limit - 3] + '...'


def read_error(path, err):
    return BagFormatError(f'{path}: cannot read the bag ({type(err).__name__}: {one_line(err)}); '
                          'expected a rosbag2 bag in MCAP or sqlite3 storage')


# ------------------------------------------------------------------------------------------------
# metadata.yaml


def _yaml_error(path, err):
    mark = getattr(err, 'problem_mark', None)
    where = f'{path}:{mark.line + 1}:{mark.column + 1}' if mark is not None else str(path)
    problem = getattr(err, 'problem', None) or str(err)
    if isinstance(err, yaml.constructor.ConstructorError):
        return BagFormatError(f'{where}: {one_line(problem)}; expected plain YAML (no tags)')
    return BagFormatError(f'{where}: not valid YAML: {one_line(problem)}')


def _expect(ok, path, key, expected, value):
    if not ok:
        raise BagFormatError(f'{path}: {key}: expected {expected}, got {one_line(repr(value))}')


def bag_metadata(path):
    """The ``rosbag2_bagfile_information`` of the bag directory ``path``, checked.

    Raises
    ------
    BagFormatError
        Unreadable file, not YAML (the line and column are named), a tag such as
        ``!!python/object``, or a key missing or of the wrong type.
    """
    file = Path(path) / METADATA
    try:
        data = yaml.safe_load(file.read_text(encoding='utf8'))
    except (OSError, UnicodeDecodeError) as err:
        raise BagFormatError(f'{file}: cannot read the bag metadata ({one_line(err)})') from err
    except yaml.YAMLError as err:
        raise _yaml_error(file, err) from err
    info = data.get('rosbag2_bagfile_information') if isinstance(data, dict) else None
    _expect(isinstance(info, dict), file, 'rosbag2_bagfile_information', 'a mapping', info)
    key = 'rosbag2_bagfile_information.'
    for name, kind, expected in (('version', int, 'an integer'),
                                 ('storage_identifier', str, 'a storage name'),
                                 ('relative_file_paths', list, 'a list of file names'),
                                 ('topics_with_message_count', list, 'a list of topics')):
        _expect(isinstance(info.get(name), kind), file, key + name, expected, info.get(name))
    for name in info['relative_file_paths']:
        _expect(isinstance(name, str), file, key + 'relative_file_paths', 'file names', name)
    for i, entry in enumerate(info['topics_with_message_count']):
        meta = entry.get('topic_metadata') if isinstance(entry, dict) else None
        where = f'{key}topics_with_message_count[{i}]'
        _expect(isinstance(meta, dict) and isinstance(meta.get('name'), str)
                and isinstance(meta.get('type'), str), file, where,
                'topic_metadata with a name and a type', entry)
        qos = meta.get('offered_qos_profiles')
        if isinstance(qos, str) and qos:
            try:
                yaml.safe_load(qos)
            except yaml.YAMLError as err:
                raise BagFormatError(f'{file}: topic {meta["name"]}: offered_qos_profiles is not '
                                     f'valid YAML ({one_line(err)})') from err
    return info


def storage_files(path, info=None):
    """The storage files of a bag: its own path for a single file, else those of its metadata."""
    path = Path(path)
    if path.is_file():
        return [path]
    info = bag_metadata(path) if info is None else info
    # rosbag2 (and rosbags) open the named files in the bag directory itself.
    return [path / PurePath(name).name for name in info['relative_file_paths']]


def checked_metadata(path, root=None):
    """``bag_metadata(path)`` ({} for a single file); with ``root``, each file of the bag is
    refused before it is opened when it resolves outside that folder."""
    if root is not None and path.is_dir():
        refuse_outside(root, path / METADATA)
    info = bag_metadata(path) if path.is_dir() else {}
    if root is not None:
        for file in storage_files(path, info):
            refuse_outside(root, file)
    return info


# ------------------------------------------------------------------------------------------------
# Finding bags


def _unreadable(file):
    """Why a storage file without ``metadata.yaml`` cannot be read alone, or None."""
    if not file.name.endswith(SINGLE_FILE_ENDINGS):
        return f'a compressed storage file needs its {METADATA}'
    try:
        if file.stat().st_size == 0:
            return 'it is empty (0 bytes)'
        with Reader(file):
            pass
    except READ_ERRORS as err:
        return one_line(err)
    return None


def bag_candidates(folder, skip=()):
    """What may be a bag in ``folder`` (itself included), without opening anything.

    Yields ``(path, is_directory)``: bag directories (they hold ``metadata.yaml``; rosbag2
    directories do not nest, so nothing below one is searched) and storage files in folders
    without ``metadata.yaml``, in sorted order.  Subfolders named in ``skip`` are not
    searched.
    """
    for dirpath, dirnames, filenames in os.walk(folder):
        dirnames[:] = sorted(d for d in dirnames if d not in skip)
        if METADATA in filenames:
            dirnames.clear()
            yield Path(dirpath), True
            continue
        for name in sorted(f for f in filenames if f.endswith(_STORAGE_FILE_ENDINGS)):
            yield Path(dirpath) / name, False


def _bags_under(folder, skipped, root):
    """Bags in ``folder`` (itself included): bag directories, and readable storage files that
    have no ``metadata.yaml``; the unreadable ones are added to ``skipped``."""
    bags = []
    for path, is_directory in bag_candidates(folder):
        if is_directory:
            bags.append(path.resolve())
            continue
        if root is not None:
            refuse_outside(root, path)  # before it is opened to see whether it reads
        reason = _unreadable(path)
        if reason is None:
            bags.append(path.resolve())
            continue
        skipped.append(path)
        _LOG.warning('%s: skipped: no %s beside it and it cannot be read alone (%s); '
                     'an interrupted recording (the demonstration then in progress is '
                     'lost; completed ones are safe)', path, METADATA, reason)
    return bags


def find_bags(paths, root=None):
    """The bags named by ``paths``.

    Parameters
    ----------
    paths : path or sequence of paths
        Each is a bag directory (it holds ``metadata.yaml``), a single storage file
        (``.mcap`` / ``.db3``, with or without a ``metadata.yaml`` beside it), or a folder
        searched recursively for both (e.g. a recording session, or the folder of sessions).
    root : path, optional
        Refuse a storage file that resolves outside this folder before opening it.

    Returns
    -------
    list of pathlib.Path
        Resolved bag directories and single storage files, sorted, without duplicates.

    Raises
    ------
    BagFormatError
        A path does not exist, a folder holds no bag, or a named storage file cannot be read.
        Unreadable storage files found while searching are skipped with one warning each.
    ConfigError
        A storage file lies outside ``root``.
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
            if (path.parent / METADATA).is_file():
                found.add(path.parent.resolve())
                continue
            if not path.name.endswith(_STORAGE_FILE_ENDINGS):
                raise BagFormatError(f'{path}: is a file; expected a bag directory (holding '
                                     f'{METADATA}), a .mcap or .db3 file, or a folder of bags')
            if root is not None:
                refuse_outside(root, path)
            reason = _unreadable(path)
            if reason is not None:
                raise BagFormatError(f'{path}: cannot read the bag: no {METADATA} beside it '
                                     f'and {reason}; an interrupted recording?')
            found.add(path.resolve())
            continue
        skipped = []
        bags = _bags_under(path, skipped, root)
        if not bags:
            also = (f'; skipped {len(skipped)} unreadable storage file(s) without {METADATA} '
                    f'(first: {skipped[0]})') if skipped else ''
            raise BagFormatError(f'{path}: no bags found; expected a bag directory (holding '
                                 f'{METADATA}), .mcap or .db3 files, or a folder with bags in '
                                 f'it{also}')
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
        The bag directory or single storage file.
    command_stamps_ns : (N,) int64
        Log time of each command message.
    commands : (N, 6) float64
        ``TWIST_FIELDS`` of each command.
    pose_stamps_ns : (M,) int64
        Log time of each pose (or joint state) message.
    poses : (M, 7) float64
        ``POSE_FIELDS`` of each pose (from joint states by the source's kinematics if the bag
        has no pose topic).
    storage : str
        ``'mcap'`` or ``'sqlite3'``.
    curated : bool
        Written by :func:`write_curated`: every command is a kept sample.
    one_demonstration : bool
        Marked as one demonstration (``ONE_DEMONSTRATION_KEY``): never split at a gap.
    """

    path: Path
    command_stamps_ns: np.ndarray
    commands: np.ndarray
    pose_stamps_ns: np.ndarray
    poses: np.ndarray
    storage: str
    curated: bool
    one_demonstration: bool = False


def _selected(reader, path, source, curated):
    """``{'command'|'pose'|'joints': (topic, [connections])}`` of the streams to decode (a
    curated bag's commands may be none: its whole demonstration was removed)."""
    conns = reader.connections
    topics = sorted({c.topic for c in conns})
    by_topic = {t: [c for c in conns if c.topic == t] for t in topics}
    wanted = {'command': (source.command_topic, COMMAND_TYPES)}
    has_poses = sum(c.msgcount for c in by_topic.get(source.pose_topic, ()))
    if source.command_topic not in by_topic or has_poses or source.kinematics is None:
        wanted['pose'] = (source.pose_topic, (POSE_TYPE,))
    elif source.joint_topic in by_topic:
        wanted['joints'] = (source.joint_topic, (JOINT_STATE_TYPE,))
    else:
        raise BagFormatError(f'{path}: topics {source.pose_topic} and {source.joint_topic} are '
                             f'missing; expected {POSE_TYPE} poses, or {JOINT_STATE_TYPE} '
                             f'messages to compute them from (the bag has {topics})')
    ts = typestore()
    selected = {}
    for kind, (topic, types) in wanted.items():
        expected = ' or '.join(types)
        if topic not in by_topic:
            raise BagFormatError(f'{path}: topic {topic} is missing; expected {expected} '
                                 f'messages on it (the bag has {topics})')
        for conn in by_topic[topic]:
            if conn.msgtype not in types:
                raise BagFormatError(f'{path}: topic {topic} has type {conn.msgtype}; '
                                     f'expected {expected}')
            if conn.digest and conn.digest != ts.hash_rihs01(conn.msgtype):
                raise BagFormatError(f'{path}: topic {topic}: the {conn.msgtype} definition in '
                                     f'the bag (hash {conn.digest}) is not the ROS 2 Jazzy one')
        if not sum(c.msgcount for c in by_topic[topic]) and not (curated and kind == 'command'):
            raise BagFormatError(f'{path}: topic {topic} has no messages; expected {expected} '
                                 'messages on it')
        selected[kind] = (topic, by_topic[topic])
    return selected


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


class _Decoder:
    """Decodes the selected streams of one bag into flat typed buffers."""

    def __init__(self, path, source, selected):
        self.path, self.source, self.selected = path, source, selected
        self.ts = typestore()
        self.kind_of = {id(c): kind for kind, (_, conns) in selected.items() for c in conns}
        # Flat typed buffers: a million-message bag costs 8 bytes a number, not a Python float.
        self.stamps = {kind: array('q') for kind in selected}
        self.values = {kind: array('d') for kind in selected}
        self.index = dict.fromkeys(selected, 0)

    def add(self, conn, stamp, data):
        kind = self.kind_of[id(conn)]
        topic = self.selected[kind][0]
        try:
            m = self.ts.deserialize_cdr(data, conn.msgtype)
            self.values[kind].extend(getattr(self, kind)(m, topic, stamp))
        except (SerdeError, struct.error, ValueError, IndexError) as err:
            raise BagFormatError(f'{self.path}: topic {topic}: message {self.index[kind]} (log '
                                 f'time {stamp} ns) is not a valid {conn.msgtype} '
                                 f'({one_line(err)})') from err
        self.stamps[kind].append(stamp)
        self.index[kind] += 1

    def command(self, m, _topic, _stamp):
        twist = m if hasattr(m, 'linear') else m.twist
        lin, ang = twist.linear, twist.angular
        return lin.x, lin.y, lin.z, ang.x, ang.y, ang.z

    def pose(self, m, topic, stamp):
        frame = self.source.pose_frame
        if frame is not None and m.header.frame_id != frame:
            raise BagFormatError(f'{self.path}: topic {topic}: message {self.index["pose"]} (log '
                                 f'time {stamp} ns) has frame_id {m.header.frame_id!r}; '
                                 f'expected {frame!r}')
        p, q = m.pose.position, m.pose.orientation
        return p.x, p.y, p.z, q.x, q.y, q.z, q.w

    def joints(self, m, topic, stamp):
        names, positions = list(m.name), np.asarray(m.position, dtype=np.float64)
        missing = [n for n in self.source.joint_names if n not in names]
        if missing or len(positions) != len(names):
            raise BagFormatError(
                f'{self.path}: topic {topic}: message {self.index["joints"]} (log time {stamp} '
                f'ns) has joints {names} and {len(positions)} positions; expected positions of '
                f'{list(self.source.joint_names)}')
        return positions[[names.index(n) for n in self.source.joint_names]].tolist()

    def arrays(self, kind, width):
        stamps = np.frombuffer(self.stamps[kind], dtype=np.int64)
        values = np.frombuffer(self.values[kind], dtype=np.float64).reshape(len(stamps), width)
        return stamps, values


def read_bag(path, source=None, root=None):
    """Decode the command and pose streams of one bag.

    Parameters
    ----------
    path : path
        A bag directory, or a single ``.mcap`` / ``.db3`` file.
    source : BagSource, optional
        Topics and kinematics (default: the schema's topics, no kinematics).
    root : path, optional
        Refuse any file of the bag that resolves outside this folder.

    Returns
    -------
    BagStreams

    Raises
    ------
    BagFormatError
        Missing or unreadable bag, bad metadata, empty bag, missing topic, wrong type,
        undecodable message, NaN / inf values, a pose in another frame.
    ConfigError
        A file of the bag lies outside ``root``.
    """
    path = Path(path)
    source = source or BagSource()
    if not path.exists():
        raise BagFormatError(f'{path}: no such bag directory')
    if path.is_dir() and not (path / METADATA).is_file():
        raise BagFormatError(f'{path}: not a bag directory; expected {METADATA} in it (a folder '
                             'of bags or storage files is read with read_dataset)')
    info = checked_metadata(path, root)
    custom = info.get('custom_data') or {}
    curated, one = (str(custom.get(key, '')).lower() == 'true'
                    for key in (CURATED_KEY, ONE_DEMONSTRATION_KEY))
    try:
        with Reader(path) as reader:
            if reader.message_count == 0:
                raise BagFormatError(f'{path}: the bag is empty; expected commands on '
                                     f'{source.command_topic} and poses on {source.pose_topic}')
            selected = _selected(reader, path, source, curated)
            decoder = _Decoder(path, source, selected)
            for conn, stamp, data in reader.messages(
                    [c for _, conns in selected.values() for c in conns]):
                decoder.add(conn, stamp, data)
    except READ_ERRORS as err:
        raise read_error(path, err) from err
    streams = {}
    for kind, fields in (('command', TWIST_FIELDS), ('pose', POSE_FIELDS),
                         ('joints', source.joint_names)):
        if kind not in selected:
            continue
        topic = selected[kind][0]
        if not decoder.stamps[kind] and not (curated and kind == 'command'):
            raise BagFormatError(f'{path}: topic {topic} has no messages')
        stamps, values = decoder.arrays(kind, len(fields))
        _check_finite(path, topic, stamps, values, fields)
        if kind == 'joints':
            values = np.asarray(source.kinematics(values), dtype=np.float64).reshape(-1, 7)
        streams['command' if kind == 'command' else 'pose'] = _time_order(stamps, values)
    (cmd_t, cmd), (pose_t, pose) = streams['command'], streams['pose']
    storage = (str(info.get('storage_identifier', '')) if info
               else _STORAGE_OF_SUFFIX[path.suffix])
    return BagStreams(path, cmd_t, cmd, pose_t, pose, storage, curated, one)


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
        A larger gap between two commands starts a new demonstration, unless the bag is marked
        as one demonstration.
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
    starts = (np.zeros(0, dtype=np.int64) if streams.one_demonstration
              else np.flatnonzero(np.diff(t) > max_gap_s * 1e9) + 1)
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


def read_dataset(paths, state_names=DEFAULT_STATE, action_names=DEFAULT_ACTION, source=None,
                 max_gap_s=MAX_GAP_S, drop_idle=True, root=None):
    """Read demonstration bags into one dataset.

    Parameters
    ----------
    paths : path or sequence of paths
        Bags or folders of them (see :func:`find_bags`).
    state_names : sequence of str
        Pose fields that make the state, out of ``POSE_FIELDS``.
    action_names : sequence of str
        Twist fields that make the action, out of ``TWIST_FIELDS``.
    source : BagSource, optional
        Where the commands and poses are (default: the schema's topics).
    max_gap_s : float
        A gap of more than this between two commands starts a new demonstration (in a bag not
        marked as one demonstration).
    drop_idle : bool
        Leave out leading and trailing all-zero commands of each demonstration.
    root : path, optional
        Refuse any file that resolves outside this folder (see :func:`read_bag`).

    Returns
    -------
    Dataset
        Episodes numbered 0.. over all bags in sorted order; ``sources[i]`` is the bag of
        episode i; ``stamps_ns`` are the commands' log times.

    Raises
    ------
    ConfigError
        Unknown field names, a bad ``max_gap_s``, or a file outside ``root``.
    BagFormatError
        A bag is missing, unreadable or off-schema, or no sample is left after pairing.
    """
    state_names, state_cols = field_columns(state_names, POSE_FIELDS, 'state_names')
    action_names, action_cols = field_columns(action_names, TWIST_FIELDS, 'action_names')
    max_gap_s = checks.positive(max_gap_s, 'max_gap_s')
    source = source or BagSource()
    bags = find_bags(paths, root)
    states, actions, episodes, stamps, sources = [], [], [], [], []
    for bag in bags:
        streams = read_bag(bag, source, root)
        demos = demonstrations(streams, max_gap_s, drop_idle)
        if not demos:
            _LOG.warning('%s: no samples (no non-idle command within the pose stream on %s)',
                         bag, source.command_topic)
        for demo_t, demo_pose, demo_cmd in demos:
            episodes.append(np.full(len(demo_t), len(sources), dtype=np.int64))
            sources.append(str(bag))
            stamps.append(demo_t)
            states.append(demo_pose[:, state_cols])
            actions.append(demo_cmd[:, action_cols])
    if not sources:
        where = bags[0] if len(bags) == 1 else f'{len(bags)} bags ({bags[0]} .. {bags[-1]})'
        raise BagFormatError(f'{where}: no samples after pairing commands on '
                             f'{source.command_topic} with poses on {source.pose_topic}; '
                             'expected non-idle commands within the time span of the poses')
    return Dataset(np.concatenate(states), np.concatenate(actions), np.concatenate(episodes),
                   np.concatenate(stamps), state_names, action_names, sources)


def read_session(paths, state_names=DEFAULT_STATE, action_names=DEFAULT_ACTION, source=None,
                 root=None):
    """What a curation reads first: ``(bags, dataset, seconds)``, the bags that ``paths`` name
    (:func:`find_bags`), their :func:`read_dataset` and the wall time both took.

    A function of its own so that ``umanip curate`` can run it in a second process while it
    imports torch and scikit-learn (:func:`umanip_ros.core.curation.pipeline.curate`'s
    ``inputs``).
    """
    t = time.monotonic()
    bags = find_bags(paths, root)
    dataset = read_dataset(bags, state_names=tuple(state_names),
                           action_names=tuple(action_names), source=source, root=root)
    return bags, dataset, time.monotonic() - t
