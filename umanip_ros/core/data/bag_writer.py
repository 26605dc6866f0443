"""Writing demonstration bags and curated bags (the schema of ``umanip_ros.core.data.schema``).

``DemoBagWriter`` writes one demonstration incrementally (the recorder uses it while recording),
``write_demonstration`` writes a whole one from arrays, and ``write_curated`` copies bags
leaving out the command messages of removed samples.  Every bag carries what rosbag2 writes:
the QoS profiles its topics' publishers offered and the ROS distribution
(``schema.ROS_DISTRO``), so ``ros2 bag play`` offers the same QoS again.  Every bad input raises
:class:`BagFormatError` naming the file and the topic.
"""

from collections import Counter
import functools
import logging
from pathlib import Path
import shutil
import struct
import threading

import numpy as np
from rosbags.rosbag2 import Reader, Writer, WriterError
from rosbags.rosbag2.metadata import parse_qos
from rosbags.serde import SerdeError
from rosbags.typesys import TypesysError

from umanip_ros.core.data.bag_reader import checked_metadata, METADATA, one_line, READ_ERRORS
from umanip_ros.core.data.cdr import finite_floats, twist_to_cdr
from umanip_ros.core.data.schema import (
    bag_name, COMMAND_TOPIC, COMMAND_TYPE, CURATED_KEY, DEFAULT_STORAGE, OFFERED_QOS,
    ONE_DEMONSTRATION_KEY, POSE_FRAME, POSE_TOPIC, POSE_TYPE, ROS_DISTRO, storage_plugin,
    STORAGE_SUFFIXES, STORAGES, typestore)
from umanip_ros.core.errors import BagFormatError, DataError

_LOG = logging.getLogger(__name__)

# rosbags writes its own name where rosbag2 writes the ROS distribution.
_ROSBAGS_DISTRO = 'ros_distro: rosbags'


def _with_distro(text):
    return text.replace(_ROSBAGS_DISTRO, f'ros_distro: {ROS_DISTRO}', 1)


class _Rosbag2Writer(Writer):
    """rosbags' writer, with the ROS distribution in ``metadata.yaml`` and in the copy of it
    inside the storage file, as rosbag2 writes them."""

    def close(self):
        storage_close = self.storage.close
        self.storage.close = lambda version, text: storage_close(version, _with_distro(text))
        super().close()
        tmp = self.metapath.with_suffix('.yaml.tmp')
        tmp.write_text(_with_distro(self.metapath.read_text('utf8')), 'utf8')
        tmp.replace(self.metapath)


def offered_qos(profiles):
    """rosbags QoS objects of profiles as ``metadata.yaml`` holds them (dicts, see
    ``schema.qos_profile``); a :class:`BagFormatError` for one that is not."""
    try:
        return parse_qos(list(profiles))
    except (KeyError, TypeError, AttributeError, ValueError) as err:
        raise BagFormatError(f'offered QoS profiles: expected rosbag2 profiles (history, depth, '
                             f'reliability, durability, deadline, ...), got {profiles!r} '
                             f'({err!r})') from err


def _stamp(t_ns):
    try:
        t = int(t_ns)
    except (TypeError, ValueError):
        t = -1
    if t < 0 or t != t_ns:
        raise DataError(f't_ns: expected a non-negative integer log time in ns, got {t_ns!r}')
    return t


@functools.cache
def _pose_factory():
    """``make(t_ns, pose7, frame_id)``: a typestore PoseStamped stamped ``t_ns``."""
    types = typestore().types
    header, stamp = types['std_msgs/msg/Header'], types['builtin_interfaces/msg/Time']
    pose_stamped, pose = types[POSE_TYPE], types['geometry_msgs/msg/Pose']
    point, quat = types['geometry_msgs/msg/Point'], types['geometry_msgs/msg/Quaternion']
    return lambda t, v, frame: pose_stamped(
        header=header(stamp=stamp(sec=t // 1_000_000_000, nanosec=t % 1_000_000_000),
                      frame_id=frame),
        pose=pose(position=point(x=v[0], y=v[1], z=v[2]),
                  orientation=quat(x=v[3], y=v[4], z=v[5], w=v[6])))


def pose_cdr(t_ns, pose7, frame_id=POSE_FRAME):
    """A pose (``x y z qx qy qz qw``) as the CDR bytes of a PoseStamped stamped ``t_ns``: what a
    subscriber receives, and what :meth:`RecordingSession.record_pose` takes."""
    msg = _pose_factory()(_stamp(t_ns), finite_floats(pose7, 7, 'pose7'), str(frame_id))
    return bytes(typestore().serialize_cdr(msg, POSE_TYPE))


class DemoBagWriter:
    """Writes one demonstration bag, message by message.

    The bag follows ``schema``: commands on ``COMMAND_TOPIC``, poses on ``POSE_TOPIC`` (both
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
    qos : dict, optional
        Per topic, the QoS profiles its publishers offered (``schema.qos_profile`` dicts),
        written into the bag's metadata; default: ``schema.OFFERED_QOS`` for the commands and
        poses, none for other topics.
    one_demonstration : bool
        Mark the bag as one demonstration (``schema.ONE_DEMONSTRATION_KEY``): a reader never
        splits it at a gap between commands.
    """

    def __init__(self, path, storage=DEFAULT_STORAGE, command_topic=COMMAND_TOPIC,
                 pose_topic=POSE_TOPIC, qos=None, one_demonstration=True):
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
        defaults = {command_topic: OFFERED_QOS[COMMAND_TOPIC], pose_topic: OFFERED_QOS[POSE_TOPIC]}
        self._qos = {topic: offered_qos(profiles)
                     for topic, profiles in {**defaults, **(qos or {})}.items()}
        self._writer = _Rosbag2Writer(self.path, version=9, storage_plugin=plugin)
        try:
            self._writer.open()
        except (WriterError, OSError) as err:
            raise BagFormatError(f'{self.path}: cannot create the bag ({err})') from err
        if one_demonstration:
            self._writer.set_custom_data(ONE_DEMONSTRATION_KEY, 'true')
        self._command_topic = command_topic
        self._pose_topic = pose_topic
        self._register(command_topic, COMMAND_TYPE)
        self._register(pose_topic, POSE_TYPE)
        self._make_pose = _pose_factory()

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
            conn = self._writer.add_connection(topic, msgtype, typestore=self._ts,
                                               offered_qos_profiles=self._qos.get(topic, ()))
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
        self._command(_stamp(t_ns), finite_floats(twist6, 6, 'twist6'))

    def write_pose(self, t_ns, pose7, frame_id=POSE_FRAME):
        """Write an end-effector pose (``x y z qx qy qz qw``), logged and stamped at ``t_ns``."""
        self._pose(_stamp(t_ns), finite_floats(pose7, 7, 'pose7'), str(frame_id))

    # The checked values go straight to these, so write_demonstration checks whole arrays once.
    def _command(self, t, v):
        self._write(self._command_topic, COMMAND_TYPE, t, twist_to_cdr(v))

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
                        pose_stamps_ns=None, one_demonstration=True):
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
    one_demonstration : bool
        Mark the bag as one demonstration (see :class:`DemoBagWriter`); False writes what
        ``ros2 bag record`` of a session would, split by a reader at gaps.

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
    with DemoBagWriter(path, storage, one_demonstration=one_demonstration) as writer:
        for t, command, row in zip(times[order].tolist(), is_command[order].tolist(),
                                   rows[order].tolist()):
            if command:
                writer._command(t, command_rows[row])
            else:
                writer._pose(t, pose_rows[row], POSE_FRAME)
    return Path(path)


def _storage_of(path, info):
    storage = (str(info.get('storage_identifier', '')) if info else
               {suffix: name for name, suffix in STORAGE_SUFFIXES.items()}.get(path.suffix, ''))
    if storage not in STORAGES:
        raise BagFormatError(f'{path}: storage {storage!r} cannot be written; expected one of '
                             f'{sorted(STORAGES)}')
    return storage


def _digest_of(conn):
    """The RIHS01 hash of a type the bag defines but does not hash (a bag of an older distro, or
    a single MCAP file: rosbags does not read its hashes), or None when it cannot be parsed."""
    from rosbags.typesys import get_types_from_msg, get_typestore, Stores
    store = get_typestore(Stores.ROS2_JAZZY)   # a fresh one: the bag's types stay out of ours
    try:
        store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        return store.hash_rihs01(conn.msgtype)
    except (TypesysError, KeyError, ValueError, TypeError):
        return None


def _copy_connection(writer, conn, ts):
    """The copy of ``conn`` in ``writer``, or None when no definition of its type is known."""
    ext = conn.ext
    kwargs = {'serialization_format': ext.serialization_format,
              'offered_qos_profiles': ext.offered_qos_profiles}
    if conn.msgtype in ts.types and not conn.digest:
        # Old bags carry no definitions or hashes; the Jazzy typestore supplies them.
        return writer.add_connection(conn.topic, conn.msgtype, typestore=ts, **kwargs)
    digest = conn.digest or (_digest_of(conn) if conn.msgdef.data else None)
    if not digest:
        return None
    return writer.add_connection(conn.topic, conn.msgtype, msgdef=conn.msgdef.data,
                                 rihs01=digest, **kwargs)


def write_curated(dataset, keep, out_dir, command_topic=COMMAND_TOPIC, root=None):
    """Copy the dataset's bags, keeping only the kept samples on the command topic.

    For each source bag, ``out_dir/<bag name>`` is written in the source's storage format with
    every message of every topic copied unchanged (raw bytes, log times, topics, types, QoS),
    except the command messages that are not kept samples: removed samples and idle commands
    are left out.  A topic whose type neither the bag nor ROS 2 Jazzy defines in a form rosbags
    parses (a service event of a single MCAP file without ``metadata.yaml``) is left out with a
    warning.  The copy is marked curated (``schema.CURATED_KEY``), so
    :func:`bag_reader.read_dataset` gives back exactly the kept samples.  The sources are only
    read.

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
    root : path, optional
        Refuse a source file that resolves outside this folder.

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
    targets = [out_dir / bag_name(s) for s in sources]
    names = Counter(t.name for t in targets)
    if any(n > 1 for n in names.values()):
        raise BagFormatError(f'{out_dir}: several source bags are named '
                             f'{[n for n, c in names.items() if c > 1]}; curate them into '
                             'separate folders')
    for source, target in zip(sources, targets):
        source = Path(source)
        if not source.is_file() and not (source / METADATA).is_file():
            raise BagFormatError(f'{source}: not a bag; expected {METADATA} in it')
        if target.exists():
            raise BagFormatError(f'{target}: exists already; refusing to overwrite a curated bag')
    sample_source = np.asarray(dataset.sources, dtype=object)[dataset.episodes] \
        if len(dataset) else np.zeros(0, dtype=object)
    ts = typestore()
    for source, target in zip(sources, targets):
        kept = Counter(dataset.stamps_ns[keep & (sample_source == source)].tolist())
        n_kept = sum(kept.values())
        _write_curated_bag(Path(source), target, kept, command_topic, ts, root)
        _LOG.info('%s: %d kept samples written to %s', source, n_kept, target)
    return [t.resolve() for t in targets]


def _write_curated_bag(source, target, kept, command_topic, ts, root):
    info = checked_metadata(source, root)
    storage = _storage_of(source, info)
    custom = {str(k): str(v) for k, v in (info.get('custom_data') or {}).items()}
    custom[CURATED_KEY] = 'true'
    # Read again, a curated bag is split at its holes (the removed branches), stalls included.
    custom.pop(ONE_DEMONSTRATION_KEY, None)
    missing = Counter(kept)
    writer = _Rosbag2Writer(target, version=9, storage_plugin=storage_plugin(storage))
    try:
        writer.open()
    except (WriterError, OSError) as err:
        raise BagFormatError(f'{target}: cannot create the curated bag ({err})') from err
    try:
        with Reader(source) as reader:
            for key, value in custom.items():
                writer.set_custom_data(key, value)
            conns, left_out = {}, set()
            for conn in reader.connections:
                copy = _copy_connection(writer, conn, ts)
                if copy is None:
                    left_out.add(conn.topic)
                conns[conn.id] = copy
            for topic in sorted(left_out):
                _LOG.warning('%s: topic %s left out of the curated copy: neither the bag nor '
                             'ROS 2 Jazzy defines its type in a form rosbags can parse', source,
                             topic)
            for conn, stamp, data in reader.messages():
                if conn.topic == command_topic:
                    if not missing[stamp]:
                        continue
                    missing[stamp] -= 1
                if conns[conn.id] is not None:
                    writer.write(conns[conn.id], stamp, data)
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
    except (*READ_ERRORS, WriterError) as err:
        _discard(writer, target)
        raise BagFormatError(f'{source}: cannot copy the bag to {target} ({one_line(err)})') \
            from err


def _discard(writer, target):
    """Remove a curated bag that could not be finished (this module created it)."""
    writer.abort()
    shutil.rmtree(target, ignore_errors=True)
